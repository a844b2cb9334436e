"""Recorded data in (CSV) and the identified model out (versioned JSON).

CSV: comma-separated text, one header line naming the columns, then one row per sample.
Columns ``u`` (V, the amplifier command as played) and ``y`` (µm, the measured displacement) are
required, in any order; other columns are ignored; lines starting with ``#`` are comments. The
sampling rate is not in the file (give ``--fs``). Example::

    # pms identification record, fs = 20000 Hz
    u,y
    -20.0,0.0012
    -20.0,-0.0031

Model JSON (``"format": "pms.PMSModel", "version": 1``): every field of ``pms.PMSModel``, the
hysteresis as ``n``, ``u_min``, ``u_max``, ``offset``, ``interpolation`` and the lower triangle
of its weights in ``np.tril_indices(n)`` order. Floats are written with ``repr`` (shortest
round-trip form), so a model read back is bit-identical.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = [
    "FORMAT",
    "VERSION",
    "load_model",
    "model_from_dict",
    "model_to_dict",
    "read_csv",
    "save_model",
    "write_csv",
]

FORMAT = "pms.PMSModel"
VERSION = 1


def read_csv(path) -> dict[str, np.ndarray]:
    """Columns of a CSV with a header line, as float arrays; ``u`` and ``y`` must be present."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    with path.open() as fh:
        lines = []
        for raw in fh:  # the header and one data line are enough to check the layout
            ln = raw.strip()
            if ln and not ln.startswith("#"):
                lines.append(ln)
                if len(lines) == 2:
                    break
    if not lines:
        raise ValueError(f"{path}: empty file, expected a header line with columns u and y")
    names = [c.strip() for c in lines[0].split(",")]
    for need in ("u", "y"):
        if need not in names:
            raise ValueError(f"{path}: no column named {need!r} in the header {names}")
    if len(lines) < 2:
        raise ValueError(f"{path}: header only, no samples")
    # The header is the first non-comment line; numpy parses the rest (fast, C).
    with path.open() as fh:
        skip = 0
        for raw in fh:
            skip += 1
            if raw.strip() and not raw.strip().startswith("#"):
                break
    try:
        data = np.loadtxt(path, delimiter=",", comments="#", skiprows=skip, ndmin=2)
    except ValueError as exc:
        raise ValueError(f"{path}: unreadable data ({exc})") from None
    if data.shape[1] != len(names):
        raise ValueError(f"{path}: every row must have {len(names)} values like the header")
    return {n: data[:, k].copy() for k, n in enumerate(names)}


def write_csv(path, columns: dict[str, np.ndarray], *, comment: str | None = None) -> None:
    """Write equal-length columns with a header line (floats in full precision)."""
    names = list(columns)
    arrays = [np.asarray(columns[n], dtype=float) for n in names]
    if len({a.size for a in arrays}) != 1:
        raise ValueError("write_csv: columns differ in length")
    header = ",".join(names)
    if comment:
        header = "\n".join(f"# {c}" for c in comment.splitlines()) + "\n" + header
    # %.17g round-trips every float64.
    np.savetxt(
        path, np.column_stack(arrays), fmt="%.17g", delimiter=",", header=header, comments=""
    )


def model_to_dict(model) -> dict:
    H = model.hysteresis
    w = np.asarray(H.weights)
    n = w.shape[0]
    return {
        "format": FORMAT,
        "version": VERSION,
        "units": {"tau": "s", "wn": "rad/s", "creep": "rad/s", "u": "V", "y": "um"},
        "tau": float(model.tau),
        "amp_wn": float(model.amp_wn),
        "amp_zeta": float(model.amp_zeta),
        "mech_wn": float(model.mech_wn),
        "mech_zeta": float(model.mech_zeta),
        "gain": float(model.gain),
        "creep_zeros": [float(v) for v in model.creep_zeros],
        "creep_poles": [float(v) for v in model.creep_poles],
        "u_min": float(model.u_min),
        "u_max": float(model.u_max),
        "noise_rms": float(model.noise_rms),
        "hysteresis": {
            "n": int(n),
            "u_min": float(H.u_min),
            "u_max": float(H.u_max),
            "offset": float(H.offset),
            "interpolation": str(H.interpolation),
            "weights_tril": [float(v) for v in w[np.tril_indices(n)]],
        },
    }


def model_from_dict(d: dict):
    import pms
    from pms.plant import PMSModel

    if d.get("format") != FORMAT:
        raise ValueError(f"not a pms model file (format {d.get('format')!r}, want {FORMAT!r})")
    if d.get("version") != VERSION:
        raise ValueError(f"model file version {d.get('version')!r} is not supported ({VERSION})")
    try:
        h = d["hysteresis"]
        n = int(h["n"])
        tril = np.asarray(h["weights_tril"], dtype=float)
        if tril.size != n * (n + 1) // 2:
            raise ValueError(f"weights_tril has {tril.size} values, n={n} needs {n * (n + 1) // 2}")
        w = np.zeros((n, n))
        w[np.tril_indices(n)] = tril
        H = pms.Preisach(
            w, h["u_min"], h["u_max"], offset=h["offset"], interpolation=h["interpolation"]
        )
        return PMSModel(
            tau=d["tau"],
            amp_wn=d["amp_wn"],
            amp_zeta=d["amp_zeta"],
            mech_wn=d["mech_wn"],
            mech_zeta=d["mech_zeta"],
            gain=d["gain"],
            creep_zeros=tuple(d["creep_zeros"]),
            creep_poles=tuple(d["creep_poles"]),
            hysteresis=H,
            u_min=d["u_min"],
            u_max=d["u_max"],
            noise_rms=d["noise_rms"],
        )
    except KeyError as exc:
        raise ValueError(f"model file lacks the field {exc.args[0]!r}") from None


def save_model(model, path) -> None:
    """Write ``model`` (a ``pms.PMSModel``) as versioned JSON."""
    Path(path).write_text(json.dumps(model_to_dict(model), indent=1) + "\n")


def load_model(path):
    """Read a model written by :func:`save_model`."""
    try:
        d = json.loads(Path(path).read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    return model_from_dict(d)
