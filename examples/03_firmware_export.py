"""Design a controller, export its coefficients for firmware, load it back.

The composite controller is designed in Python and saved with ``pms.save`` (versioned JSON,
every float bit-exact). ``pms export-coefficients`` turns the saved design into a Rust file
(``pub const`` items for ``include!`` in firmware built on the ``pms-core`` crate) and a C
header, numbers in full precision. The script checks that the exported feedback sections are the
design's own doubles, and that the controller loaded back from the file steps bit-identically to
the one designed. Outputs go into the directory given as the first argument (default: a new
temporary directory).

    python examples/03_firmware_export.py [OUT_DIR]
"""

import re
import sys
import tempfile
from pathlib import Path

import numpy as np
import pms
import pms.cli  # the `pms` command's entry point (`import pms` does not load the CLI)

out = Path(sys.argv[1] if len(sys.argv) > 1 else tempfile.mkdtemp(prefix="pms-example-"))
out.mkdir(parents=True, exist_ok=True)

# 1. Design for the paper's model at 20 kHz (a few seconds: D-K iteration).
model = pms.PMSModel.paper()
fs = 20_000
design = pms.design_composite(model, fs=fs, reference_hz=600)
print(
    f"designed {design.name}: preview {design.preview} samples, feedback {design.core.feedback!r}"
)

# 2. Save the design: the controller's coefficients plus what firmware needs beside them
#    (fs, preview, input range).
saved = out / "design.json"
pms.save(design, saved)

# 3. Export for firmware with the `pms` command line. `pms.cli.main` is the `pms` entry point,
#    so this is `pms export-coefficients design.json -o coeffs.rs` (and `-o coeffs.h`, a C
#    header) typed in a shell, run here without starting a new interpreter.
for name in ("coeffs.rs", "coeffs.h"):
    status = pms.cli.main(["export-coefficients", str(saved), "-o", str(out / name)])
    assert status == 0, f"pms export-coefficients failed ({status})"

# 4. The Rust file holds the design's doubles exactly: read FEEDBACK_SOS back and compare.
rust = (out / "coeffs.rs").read_text()
block = re.search(r"pub const FEEDBACK_SOS: &\[\[f64; 6\]\] = &\[(.*?)\];", rust, re.DOTALL).group(
    1
)
rows = re.findall(r"\[([^\]]*)\]", block)
exported = np.array([[float(x) for x in row.split(",")] for row in rows])
assert np.array_equal(exported, design.core.feedback.sos), "exported feedback differs"
print(f"FEEDBACK_SOS: {exported.shape[0]} sections, equal to the design's to the last bit")

# 5. Load the design back and step both controllers on the same reference and measurements.
loaded = pms.load(saved)
k = np.arange(2000)
r = 40 + 10 * np.sin(2 * np.pi * 600 * k / fs)
y_meas = r + 0.01 * np.random.default_rng(0).standard_normal(k.size)  # any measurement will do
design.reset()
loaded.reset()
u_designed = np.array([design.step(ri, yi) for ri, yi in zip(r, y_meas)])
u_loaded = np.array([loaded.step(ri, yi) for ri, yi in zip(r, y_meas)])
print(
    f"{k.size} steps, u in [{u_designed.min():.2f}, {u_designed.max():.2f}] V; loaded "
    f"controller bit-identical: {np.array_equal(u_designed, u_loaded)}"
)
