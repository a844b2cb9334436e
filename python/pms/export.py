"""Export a composite controller (and optionally a plant) as Rust / C coefficient source.

The output is for firmware built on ``pms-core``: no parser runs on the target, the file is
compiled in (``include!("coeffs.rs")`` in Rust, ``#include "coeffs.h"`` in C). Every number is
written with ``repr`` — the shortest decimal that reads back to the same double in Rust and in C
(both round correctly) — so the firmware steps bit-for-bit the coefficients Python designed.

Rust layout (every block always present, so code compiled against the file never depends on which
blocks a design has; a missing block has ``KIND_NONE`` and empty arrays)::

    pub const U_MIN: f64; U_MAX; INNER: bool; ANTI_WINDUP: bool; PREVIEW: usize; FS_HZ: f64
    pub const <B>_KIND: u8;              // KIND_NONE | KIND_SOS | KIND_SS
    pub const <B>_SOS: &[[f64; 6]];      // rows [b0 b1 b2 1 a1 a2] (normalised)
    pub const <B>_A: &[f64];             // row-major n × n; _B, _C: &[f64] (n); _D: f64
    pub const <B>_L: &[f64];             // anti-windup tracking gain (n), or empty: none
    for <B> in PREFILTER, INVERSE, FEEDBACK, PLANT_LINEAR
    pub const <H>_PRESENT: bool; <H>_N: usize; <H>_U_MIN, <H>_U_MAX, <H>_OFFSET: f64;
    pub const <H>_LINEAR: bool; <H>_WEIGHTS: [f64; <H>_N * <H>_N] (row-major, lower triangle)
    for <H> in HYST (the controller's Γ̂, whose inverse it runs) and PLANT_HYST
    pub const PLANT_PRESENT: bool; PLANT_U_MIN, PLANT_U_MAX: f64

The C header uses the same names with a ``PMS_`` prefix (``#define`` for scalars,
``static const double`` arrays, only for the blocks present since C has no empty arrays;
``PMS_<B>_TRACKING`` says whether ``PMS_<B>_L`` exists).

Creep sections: a ZOH creep pole at 20 kHz is 1 − 7e-7, which f32 cannot hold (its spacing near
1 is 6e-8, and the DC gain of the section is then wrong by up to ~10 %). Firmware that steps in
f32 must keep those sections in f64 or re-express them in delta-operator form; see
docs/reliability.md. The exported numbers are f64.
"""

# Bad input is reported as ValueError throughout the library.
# ruff: noqa: TRY004
from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

import pms
from pms._core import CompositeController, ModalFilter, Plant, SosFilter, StateSpaceFilter
from pms.errors import InvalidArgument
from pms.hysteresis import Preisach
from pms.io import FORMAT_VERSION

__all__ = ["controller_parts", "export_coefficients", "write_coefficients"]

_BLOCKS = ("prefilter", "inverse", "feedback")


def _num(x: float) -> str:
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"cannot export a non-finite coefficient ({x})")
    s = repr(x)
    # Rust and C both need a '.' or an exponent for a float literal: repr gives one always.
    return s


def controller_parts(obj: Any) -> dict[str, Any]:
    """The blocks of a controller as a dict.

    ``obj``: a ``pms.CompositeController``; a design object with a ``core`` attribute holding
    one (``pms.composite.CompositeDesign``; its ``preview`` and ``fs`` are used when present);
    or a dict with keys ``prefilter``, ``inverse_filter``, ``hysteresis`` (a ``pms.Preisach`` Γ̂,
    whose inverse the controller runs), ``feedback``, ``u_min``, ``u_max`` and optionally
    ``inner``, ``anti_windup``, ``preview``, ``fs``.
    """
    preview, fs = 0, None
    if not isinstance(obj, (CompositeController, dict)) and hasattr(obj, "core"):
        preview = getattr(obj, "preview", 0) or 0
        fs = getattr(obj, "fs", None)
        obj = obj.core
    if isinstance(obj, CompositeController):
        if obj.inner_feedback is not None:
            raise ValueError(
                "inner_feedback: the coefficient export has no block for the inner feedback R "
                "(the resonant tone terms beside an outer K); design without reject_tones_hz "
                "(or with variant='inner', where they are part of K) to export"
            )
        if obj.observer_model is not None:
            raise ValueError(
                "observer_model, observer_filter: the coefficient export has no block for the "
                "internal-model channel (Ĝ on Γ̂(u), Q on d̂ = y − ŷ); design without "
                "observer= to export"
            )
        hi = obj.hysteresis_inverse
        parts = {
            "prefilter": obj.prefilter,
            "inverse_filter": obj.inverse_filter,
            "hysteresis": None if hi is None else hi.forward,
            "feedback": obj.feedback,
            "u_min": obj.u_min,
            "u_max": obj.u_max,
            "inner": obj.inner,
            "anti_windup": obj.anti_windup,
            "preview": preview,
            "fs": fs,
        }
    elif isinstance(obj, dict):
        unknown = set(obj) - {
            "prefilter",
            "inverse_filter",
            "hysteresis",
            "feedback",
            "u_min",
            "u_max",
            "inner",
            "anti_windup",
            "preview",
            "fs",
        }
        if unknown:
            raise ValueError(f"unknown controller part {min(unknown)!r}")
        for k in ("u_min", "u_max"):
            if k not in obj:
                raise ValueError(f"controller parts need {k!r}")
        parts = {
            "prefilter": None,
            "inverse_filter": None,
            "hysteresis": None,
            "feedback": None,
            "inner": False,
            "anti_windup": True,
            "preview": 0,
            "fs": None,
        }
        parts.update(obj)
    else:
        raise ValueError(
            "expected a CompositeController, a design with a .core controller or a dict of "
            f"parts, got {type(obj).__name__}"
        )
    for k in ("prefilter", "inverse_filter", "feedback"):
        v = parts[k]
        if v is not None and not isinstance(v, (SosFilter, StateSpaceFilter)):
            raise ValueError(f"{k} must be a SosFilter or StateSpaceFilter, got {type(v).__name__}")
    h = parts["hysteresis"]
    if h is not None and not isinstance(h, Preisach):
        raise ValueError(f"hysteresis must be a pms.Preisach, got {type(h).__name__}")
    for k in ("u_min", "u_max"):
        if not math.isfinite(float(parts[k])):
            raise ValueError(f"{k} must be finite, got {parts[k]}")
    if not float(parts["u_max"]) > float(parts["u_min"]):
        raise ValueError(f"u_max must be > u_min, got [{parts['u_min']}, {parts['u_max']}]")
    p = parts["preview"]
    if isinstance(p, bool) or int(p) != p or p < 0:
        raise ValueError(f"preview must be a non-negative integer, got {p!r}")
    parts["preview"] = int(p)
    return parts


# ------------------------------------------------------------------ Rust
def _rs_list(xs: Iterable[float]) -> str:
    return ", ".join(_num(x) for x in xs)


def _as_exportable(f: Any) -> Any:
    """SosFilter / StateSpaceFilter as they are; a ModalFilter (the bench plant's fast form) as
    its block-diagonal state space (firmware simulates a plant densely; see docs/numerics.md)."""
    if isinstance(f, ModalFilter):
        return StateSpaceFilter(*f.state_space())
    if f is not None and not isinstance(f, (SosFilter, StateSpaceFilter)):
        raise InvalidArgument(f"cannot export a {type(f).__name__} as a linear block")
    return f


def _rs_lti(name: str, f: Any) -> list[str]:
    f = _as_exportable(f)
    kind, sos, a, b, c, d, l = "KIND_NONE", [], [], [], [], 0.0, []
    if isinstance(f, SosFilter):
        kind, sos = "KIND_SOS", np.asarray(f.sos).tolist()
    elif isinstance(f, StateSpaceFilter):
        kind = "KIND_SS"
        a = np.asarray(f.A).ravel().tolist()
        b = np.asarray(f.B).ravel().tolist()
        c = np.asarray(f.C).ravel().tolist()
        d = f.D
        l = [] if f.tracking is None else np.asarray(f.tracking).tolist()
    rows = "".join(f"\n    [{_rs_list(r)}]," for r in sos)
    lines = [
        f"pub const {name}_KIND: u8 = {kind};",
        f"pub const {name}_SOS: &[[f64; 6]] = &[{rows}{chr(10) if sos else ''}];",
        f"pub const {name}_A: &[f64] = &[{_rs_list(a)}];",
        f"pub const {name}_B: &[f64] = &[{_rs_list(b)}];",
        f"pub const {name}_C: &[f64] = &[{_rs_list(c)}];",
        f"pub const {name}_D: f64 = {_num(d)};",
        "/// Anti-windup tracking gain L (empty: none; else `StateSpaceCoeffs::with_tracking`).",
        f"pub const {name}_L: &[f64] = &[{_rs_list(l)}];",
    ]
    return lines


def _rs_hyst(name: str, h: Preisach | None) -> list[str]:
    if h is None:
        return [
            f"pub const {name}_PRESENT: bool = false;",
            f"pub const {name}_N: usize = 1;",
            f"pub const {name}_U_MIN: f64 = 0.0;",
            f"pub const {name}_U_MAX: f64 = 1.0;",
            f"pub const {name}_OFFSET: f64 = 0.0;",
            f"pub const {name}_LINEAR: bool = true;",
            f"pub const {name}_WEIGHTS: [f64; 1] = [0.0];",
        ]
    w = np.asarray(h.weights, dtype=np.float64)
    n = w.shape[0]
    body = "".join(f"\n    {_rs_list(row)}," for row in w)
    return [
        f"pub const {name}_PRESENT: bool = true;",
        f"pub const {name}_N: usize = {n};",
        f"pub const {name}_U_MIN: f64 = {_num(h.u_min)};",
        f"pub const {name}_U_MAX: f64 = {_num(h.u_max)};",
        f"pub const {name}_OFFSET: f64 = {_num(h.offset)};",
        f"pub const {name}_LINEAR: bool = {'true' if h.interpolation == 'linear' else 'false'};",
        f"/// Row-major {n} × {n}; relay (i, j) switches up at U_MIN + (i+1)h, down at U_MIN + jh.",
        f"pub const {name}_WEIGHTS: [f64; {n * n}] = [{body}\n];",
    ]


def _header(source: str | None, comment: str) -> list[str]:
    src = f" from {source}" if source else ""
    return [
        (
            f"{comment} Generated by `pms export-coefficients` (pms {pms.__version__}, format "
            f"{FORMAT_VERSION}){src}."
        ),
        f"{comment} Do not edit: regenerate from the saved design. Units: µm, V, s.",
    ]


def _rust(parts: dict, plant: Plant | None, source: str | None) -> str:
    fs = parts.get("fs")
    out = _header(source, "//")
    out += [
        "#[allow(dead_code)]",
        "pub const KIND_NONE: u8 = 0;",
        "#[allow(dead_code)]",
        "pub const KIND_SOS: u8 = 1;",
        "#[allow(dead_code)]",
        "pub const KIND_SS: u8 = 2;",
        f"pub const FORMAT_VERSION: u32 = {FORMAT_VERSION};",
        "/// Sample rate the design was made for (0.0 = not recorded).",
        f"pub const FS_HZ: f64 = {_num(fs if fs is not None else 0.0)};",
        f"pub const U_MIN: f64 = {_num(parts['u_min'])};",
        f"pub const U_MAX: f64 = {_num(parts['u_max'])};",
        f"pub const INNER: bool = {'true' if parts['inner'] else 'false'};",
        f"pub const ANTI_WINDUP: bool = {'true' if parts['anti_windup'] else 'false'};",
        "/// Samples of reference preview (advance r by this many samples).",
        f"pub const PREVIEW: usize = {parts['preview']};",
        "",
        "// F (prefilter), Ĝ⁻¹F (inverse), K (feedback)",
    ]
    out += _rs_lti("PREFILTER", parts["prefilter"])
    out += _rs_lti("INVERSE", parts["inverse_filter"])
    out += _rs_lti("FEEDBACK", parts["feedback"])
    out += ["", "// Γ̂ (the controller runs its inverse)"]
    out += _rs_hyst("HYST", parts["hysteresis"])
    out += ["", "// The simulated plant (for bench / HIL tests; absent on real hardware)"]
    out += [f"pub const PLANT_PRESENT: bool = {'true' if plant is not None else 'false'};"]
    out += [f"pub const PLANT_U_MIN: f64 = {_num(plant.u_min if plant else parts['u_min'])};"]
    out += [f"pub const PLANT_U_MAX: f64 = {_num(plant.u_max if plant else parts['u_max'])};"]
    out += _rs_lti("PLANT_LINEAR", None if plant is None else plant.linear)
    out += _rs_hyst("PLANT_HYST", None if plant is None else plant.hysteresis)
    return "\n".join(out) + "\n"


# ------------------------------------------------------------------ C
def _c_lti(name: str, f: Any) -> list[str]:
    f = _as_exportable(f)
    p = f"PMS_{name}"
    if isinstance(f, SosFilter):
        sos = np.asarray(f.sos)
        rows = ",\n".join(f"    {{{_rs_list(r)}}}" for r in sos)
        return [
            f"#define {p}_KIND PMS_KIND_SOS",
            f"#define {p}_N_SECTIONS {len(sos)}",
            f"static const double {p}_SOS[{len(sos)}][6] = {{\n{rows}\n}};",
        ]
    if isinstance(f, StateSpaceFilter):
        n = f.order
        lines = [f"#define {p}_KIND PMS_KIND_SS", f"#define {p}_ORDER {n}"]
        if n:
            lines += [
                f"static const double {p}_A[{n * n}] = {{{_rs_list(np.ravel(f.A))}}};",
                f"static const double {p}_B[{n}] = {{{_rs_list(np.ravel(f.B))}}};",
                f"static const double {p}_C[{n}] = {{{_rs_list(np.ravel(f.C))}}};",
            ]
        lines.append(f"#define {p}_D ({_num(f.D)})")
        # anti-windup tracking gain: x += L (u applied − u wanted) while u is clipped
        if f.tracking is not None and n:
            lines += [
                f"#define {p}_TRACKING 1",
                f"static const double {p}_L[{n}] = {{{_rs_list(np.ravel(f.tracking))}}};",
            ]
        else:
            lines.append(f"#define {p}_TRACKING 0")
        return lines
    return [f"#define {p}_KIND PMS_KIND_NONE"]


def _c_hyst(name: str, h: Preisach | None) -> list[str]:
    p = f"PMS_{name}"
    if h is None:
        return [f"#define {p}_PRESENT 0"]
    w = np.asarray(h.weights, dtype=np.float64)
    n = w.shape[0]
    body = ",\n".join(f"    {_rs_list(row)}" for row in w)
    return [
        f"#define {p}_PRESENT 1",
        f"#define {p}_N {n}",
        f"#define {p}_U_MIN ({_num(h.u_min)})",
        f"#define {p}_U_MAX ({_num(h.u_max)})",
        f"#define {p}_OFFSET ({_num(h.offset)})",
        f"#define {p}_LINEAR {1 if h.interpolation == 'linear' else 0}",
        f"static const double {p}_WEIGHTS[{n * n}] = {{\n{body}\n}};",
    ]


def _c(parts: dict, plant: Plant | None, source: str | None) -> str:
    fs = parts.get("fs")
    out = _header(source, "//")
    out += [
        "#ifndef PMS_COEFFS_H",
        "#define PMS_COEFFS_H",
        "#define PMS_KIND_NONE 0",
        "#define PMS_KIND_SOS 1",
        "#define PMS_KIND_SS 2",
        f"#define PMS_FORMAT_VERSION {FORMAT_VERSION}",
        f"#define PMS_FS_HZ ({_num(fs if fs is not None else 0.0)})",
        f"#define PMS_U_MIN ({_num(parts['u_min'])})",
        f"#define PMS_U_MAX ({_num(parts['u_max'])})",
        f"#define PMS_INNER {1 if parts['inner'] else 0}",
        f"#define PMS_ANTI_WINDUP {1 if parts['anti_windup'] else 0}",
        f"#define PMS_PREVIEW {parts['preview']}",
    ]
    out += _c_lti("PREFILTER", parts["prefilter"])
    out += _c_lti("INVERSE", parts["inverse_filter"])
    out += _c_lti("FEEDBACK", parts["feedback"])
    out += _c_hyst("HYST", parts["hysteresis"])
    out.append(f"#define PMS_PLANT_PRESENT {1 if plant is not None else 0}")
    if plant is not None:
        out += [
            f"#define PMS_PLANT_U_MIN ({_num(plant.u_min)})",
            f"#define PMS_PLANT_U_MAX ({_num(plant.u_max)})",
        ]
        out += _c_lti("PLANT_LINEAR", plant.linear)
        out += _c_hyst("PLANT_HYST", plant.hysteresis)
    out.append("#endif /* PMS_COEFFS_H */")
    return "\n".join(out) + "\n"


def export_coefficients(
    controller: Any,
    *,
    plant: Plant | None = None,
    language: str = "rust",
    source: str | None = None,
) -> str:
    """The coefficient source text for ``controller`` (see :func:`controller_parts`).

    ``plant``: an optional ``pms.Plant`` exported too (for bench / hardware-in-the-loop runs).
    ``language``: ``"rust"`` (``pub const`` items for ``include!``) or ``"c"`` (a header).
    """
    parts = controller_parts(controller)
    if plant is not None and not isinstance(plant, Plant):
        raise ValueError(f"plant must be a pms.Plant, got {type(plant).__name__}")
    if language == "rust":
        return _rust(parts, plant, source)
    if language == "c":
        return _c(parts, plant, source)
    raise ValueError(f"language must be 'rust' or 'c', got {language!r}")


def write_coefficients(controller: Any, path: str, **kwargs: Any) -> None:
    """Write :func:`export_coefficients` to ``path`` (language from a ``.h`` / ``.rs`` suffix
    unless given)."""
    if "language" not in kwargs:
        kwargs["language"] = "c" if str(path).endswith((".h", ".c")) else "rust"
    text = export_coefficients(controller, **kwargs)
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)
