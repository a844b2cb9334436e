"""Recorded data in and out (CSV). The identified model is written with ``pms.save``.

CSV: comma-separated text, one header line naming the columns, then one row per sample.
Columns ``u`` (V, the amplifier command as played) and ``y`` (µm, the measured displacement) are
required, in any order; other columns are ignored; lines starting with ``#`` are comments. The
sampling rate is not in the file (give ``--fs``). Example::

    # pms identification record, fs = 20000 Hz
    u,y
    -20.0,0.0012
    -20.0,-0.0031
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["read_csv", "write_csv"]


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
