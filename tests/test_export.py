"""pms.export / `pms export-coefficients`: coefficient files that compile and read back exactly."""

from __future__ import annotations

import argparse
import re
import subprocess
from pathlib import Path

import numpy as np
import pms
import pytest
from pms.cli import export as export_cli
from pms.export import controller_parts, export_coefficients

COEFFS = Path(__file__).resolve().parents[1] / "crates" / "pms-core" / "examples" / "coeffs"


def cli(argv):
    parser = argparse.ArgumentParser()
    export_cli.add_parser(parser.add_subparsers(dest="command"))
    return export_cli.run(parser.parse_args(["export-coefficients", *argv]))


def body(text: str) -> str:
    """The file without its provenance comment (version, source name)."""
    return "\n".join(line for line in text.splitlines() if not line.startswith("// Generated"))


def test_cli_reproduces_the_checked_in_example_coefficients(tmp_path, capsys):
    """The Rust example (examples/firmware_loop.rs) checks these coefficients reproduce
    pms.closed_loop bit for bit; here: the CLI writes exactly that file from the saved design."""
    out = tmp_path / "demo.rs"
    assert (
        cli(
            [
                str(COEFFS / "demo_controller.json"),
                "--plant",
                str(COEFFS / "demo_plant.json"),
                "-o",
                str(out),
            ]
        )
        == 0
    )
    assert "wrote" in capsys.readouterr().out
    assert body(out.read_text()) == body((COEFFS / "demo.rs").read_text())


def rust_consts(text: str) -> dict[str, list[float]]:
    """name → the float literals of a `pub const` item (parsed with Python's float())."""
    out = {}
    for m in re.finditer(
        r"pub const (\w+): [^=]+= (.*?);\n(?=pub const|//|#|\n|$)", text, re.DOTALL
    ):
        nums = re.findall(r"-?\d+\.\d*(?:e[-+]?\d+)?|-?\d+e[-+]?\d+", m.group(2))
        out[m.group(1)] = [float(x) for x in nums]
    return out


def test_rust_numbers_read_back_bit_exact():
    c, p = pms.load(COEFFS / "demo_controller.json"), pms.load(COEFFS / "demo_plant.json")
    consts = rust_consts(export_coefficients(c, plant=p))
    parts = controller_parts(c)
    assert consts["PREFILTER_SOS"] == np.asarray(parts["prefilter"].sos).ravel().tolist()
    assert consts["HYST_WEIGHTS"] == np.asarray(parts["hysteresis"].weights).ravel().tolist()
    assert consts["PLANT_LINEAR_A"] == np.asarray(p.linear.A).ravel().tolist()
    assert consts["FEEDBACK_D"] == [parts["feedback"].D]


def test_c_header_compiles_and_reads_back_bit_exact(tmp_path):
    c, p = pms.load(COEFFS / "demo_controller.json"), pms.load(COEFFS / "demo_plant.json")
    (tmp_path / "coeffs.h").write_text(export_coefficients(c, plant=p, language="c"))
    (tmp_path / "main.c").write_text(
        '#include <stdio.h>\n#include "coeffs.h"\nint main(void) {\n'
        '  for (int i = 0; i < PMS_HYST_N * PMS_HYST_N; i++) printf("%a\\n", PMS_HYST_WEIGHTS[i]);\n'
        "  for (int i = 0; i < PMS_PLANT_LINEAR_ORDER * PMS_PLANT_LINEAR_ORDER; i++)\n"
        '    printf("%a\\n", PMS_PLANT_LINEAR_A[i]);\n'
        '  printf("%a\\n%a\\n", PMS_U_MIN, PMS_FEEDBACK_D);\n  return 0;\n}\n'
    )
    exe = tmp_path / "main"
    subprocess.run(
        ["cc", "-std=c99", "-Wall", "-Werror", "-o", str(exe), str(tmp_path / "main.c")],
        check=True,
        capture_output=True,
        timeout=60,
    )
    got = [
        float.fromhex(s)
        for s in subprocess.run(
            [str(exe)], capture_output=True, text=True, check=True
        ).stdout.split()
    ]
    want = (
        np.asarray(c.hysteresis_inverse.forward.weights).ravel().tolist()
        + np.asarray(p.linear.A).ravel().tolist()
        + [c.u_min, c.feedback.D]
    )
    assert got == want


def test_parts_dict_and_missing_blocks():
    text = export_coefficients(
        {
            "u_min": -20.0,
            "u_max": 120.0,
            "feedback": pms.StateSpaceFilter([[1.0]], [0.01], [1.0], 0.5),
        }
    )
    assert "pub const PREFILTER_KIND: u8 = KIND_NONE;" in text
    assert "pub const HYST_PRESENT: bool = false;" in text
    assert "pub const PLANT_PRESENT: bool = false;" in text
    assert "pub const FEEDBACK_KIND: u8 = KIND_SS;" in text
    hdr = export_coefficients({"u_min": 0.0, "u_max": 1.0}, language="c")
    assert "#define PMS_PREFILTER_KIND PMS_KIND_NONE" in hdr and "#define PMS_HYST_PRESENT 0" in hdr


@pytest.mark.parametrize(
    ("obj", "kw", "match"),
    [
        ({"u_min": 1.0, "u_max": 0.0}, {}, "u_max must be > u_min"),
        ({"u_min": 0.0}, {}, "need 'u_max'"),
        ({"u_min": 0.0, "u_max": 1.0, "gain": 2}, {}, "unknown controller part 'gain'"),
        ({"u_min": 0.0, "u_max": 1.0, "prefilter": 3.0}, {}, "prefilter must be"),
        ({"u_min": 0.0, "u_max": 1.0, "preview": -1}, {}, "preview"),
        ({"u_min": 0.0, "u_max": 1.0}, {"language": "fortran"}, "language"),
        ({"u_min": 0.0, "u_max": 1.0}, {"plant": "plant"}, "plant must be"),
        (42, {}, "expected a CompositeController"),
    ],
)
def test_bad_arguments(obj, kw, match):
    with pytest.raises(ValueError, match=match):
        export_coefficients(obj, **kw)


def test_cli_rejects_a_file_that_is_not_a_plant(tmp_path):
    f = tmp_path / "f.json"
    pms.save(pms.SosFilter([[1.0, 0, 0, 1.0, 0, 0]]), f)
    with pytest.raises(ValueError, match="not a pms.Plant"):
        cli([str(COEFFS / "demo_controller.json"), "--plant", str(f), "-o", "-"])


def test_export_of_a_composite_design_records_preview_and_rate():
    d = pms.design_composite(pms.PMSModel.paper(), feedback="pid_notch")
    text = export_coefficients(d)
    assert f"pub const PREVIEW: usize = {d.preview};" in text
    assert f"pub const FS_HZ: f64 = {d.fs!r};" in text
    consts = rust_consts(text)
    assert consts["INVERSE_SOS"] == np.asarray(d.core.inverse_filter.sos).ravel().tolist()


def test_tracking_gain_is_exported():
    """A K with an anti-windup tracking gain: firmware must get L too, or it would run
    conditional integration instead (which can lock an oscillating K at a limit)."""
    c = pms.load(COEFFS / "demo_controller.json")
    parts = controller_parts(c)
    K = parts["feedback"]
    L = [0.1 + 0.2] * K.order
    tracked = pms.CompositeController(
        prefilter=parts["prefilter"],
        inverse_filter=parts["inverse_filter"],
        hysteresis_inverse=parts["hysteresis"].inverse(),
        feedback=pms.StateSpaceFilter(K.A, K.B, K.C, K.D, tracking=L),
        u_min=parts["u_min"],
        u_max=parts["u_max"],
    )
    consts = rust_consts(export_coefficients(tracked))
    assert consts["FEEDBACK_L"] == L
    assert rust_consts(export_coefficients(c))["FEEDBACK_L"] == []
    header = export_coefficients(tracked, language="c")
    assert "#define PMS_FEEDBACK_TRACKING 1" in header
    assert f"PMS_FEEDBACK_L[{K.order}] = {{{', '.join(repr(x) for x in L)}}}" in header
    assert "#define PMS_FEEDBACK_TRACKING 0" in export_coefficients(c, language="c")
