"""The built-in kinds: the pms classes, python-control's systems.

Each decoder reads the stored fields as JSON values (:class:`pms.io.Reader`: numbers, rank,
finiteness, booleans, the objects it must call a method on) and hands them to the class's own
constructor, which decides whether they make a valid object; :meth:`Reader.build` re-raises a
refusal with the field's path. No decoder repeats a check its constructor makes.

Files hold *designs* (coefficients), not running state: filters, Preisach operators, plants and
controllers load at rest (and so do pickled copies, which use these codecs).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from pms._core import (
    CompositeController,
    ModalFilter,
    Plant,
    Preisach,
    PreisachInverse,
    RepetitiveController,
    SosFilter,
    StateSpaceFilter,
)
from pms.io.reader import Reader, as_float, as_matrix, build_dataclass
from pms.io.registry import register_codec
from pms.plant import PMSModel

__all__: list[str] = []


# ----------------------------------------------------------------------------- hysteresis
def _enc_preisach(h: Preisach) -> dict:
    return {
        "weights": np.asarray(h.weights, dtype=np.float64).tolist(),
        "u_min": float(h.u_min),
        "u_max": float(h.u_max),
        "offset": float(h.offset),
        "interpolation": str(h.interpolation),
    }


def _dec_preisach(r: Reader) -> Preisach:
    w = r.matrix("weights", ndim=2)
    u_min, u_max, offset = r.float("u_min"), r.float("u_max"), r.float("offset")
    interp = r.str("interpolation")
    r.done()
    return r.build(lambda: Preisach(w, u_min, u_max, offset=offset, interpolation=interp))


def _enc_preisach_inverse(h: PreisachInverse) -> dict:
    return {"forward": h.forward}


def _dec_preisach_inverse(r: Reader) -> PreisachInverse:
    fwd = r.instance("forward", (Preisach,))  # its method is called here
    r.done()
    return fwd.inverse()


# ----------------------------------------------------------------------------- linear filters
def _enc_sos(f: SosFilter) -> dict:
    return {"sos": np.asarray(f.sos, dtype=np.float64).tolist()}


def _dec_sos(r: Reader) -> SosFilter:
    sos = r.matrix("sos", ndim=2)
    r.done()
    return r.build(lambda: SosFilter(sos), field="sos")


def _enc_ss(f: StateSpaceFilter) -> dict:
    d = {
        "A": np.asarray(f.A, dtype=np.float64).tolist(),
        "B": np.asarray(f.B, dtype=np.float64).ravel().tolist(),
        "C": np.asarray(f.C, dtype=np.float64).ravel().tolist(),
        "D": float(f.D),
    }
    if f.tracking is not None:  # written only when set: files without it stay as they were
        d["tracking"] = np.asarray(f.tracking, dtype=np.float64).tolist()
    return d


def _dec_ss(r: Reader) -> StateSpaceFilter:
    A = r.matrix("A", ndim=2)
    B = r.matrix("B", ndim=1)
    C = r.matrix("C", ndim=1)
    D = r.float("D")
    L = r.matrix("tracking", ndim=1) if r.has("tracking") else None
    r.done()
    # the constructor's refusals that name no field (unstable, order too high) are about A
    return r.build(lambda: StateSpaceFilter(A, B, C, D, tracking=L), field="A")


def _enc_modal(f: ModalFilter) -> dict:
    return {
        "real": np.asarray(f.real, dtype=np.float64).tolist(),
        "pairs": np.asarray(f.pairs, dtype=np.float64).tolist(),
        "D": float(f.D),
    }


def _dec_modal(r: Reader) -> ModalFilter:
    real = r.matrix("real", ndim=2) if r.raw("real") else np.zeros((0, 2))
    pairs = r.matrix("pairs", ndim=2) if r.raw("pairs") else np.zeros((0, 4))
    D = r.float("D")
    r.done()
    return r.build(lambda: ModalFilter(real, pairs, D), field="real")


# ----------------------------------------------------------------------------- plant, controller
def _enc_plant(p: Plant) -> dict:
    return {"hysteresis": p.hysteresis, "linear": p.linear, "u_min": p.u_min, "u_max": p.u_max}


def _dec_plant(r: Reader) -> Plant:
    h, lin = r.value("hysteresis"), r.value("linear")
    u_min, u_max = r.float("u_min"), r.float("u_max")
    r.done()
    return r.build(lambda: Plant(h, lin, u_min, u_max))


def _enc_composite(c: CompositeController) -> dict:
    hi = c.hysteresis_inverse
    return {
        "prefilter": c.prefilter,
        "inverse_filter": c.inverse_filter,
        "hysteresis": None if hi is None else hi.forward,
        "feedback": c.feedback,
        "inner_feedback": c.inner_feedback,
        "observer_model": c.observer_model,
        "observer_filter": c.observer_filter,
        "u_min": c.u_min,
        "u_max": c.u_max,
        "inner": c.inner,
        "anti_windup": c.anti_windup,
    }


def _dec_composite(r: Reader) -> CompositeController:
    f, g, k = r.value("prefilter"), r.value("inverse_filter"), r.value("feedback")
    # files from before the inner feedback have no such field: none
    r_fb = r.value("inner_feedback") if r.has("inner_feedback") else None
    # ... nor those from before the internal-model channel
    o_m = r.value("observer_model") if r.has("observer_model") else None
    o_f = r.value("observer_filter") if r.has("observer_filter") else None
    h = r.optional("hysteresis", (Preisach,))  # its method is called here
    u_min, u_max = r.float("u_min"), r.float("u_max")
    inner, aw = r.bool("inner"), r.bool("anti_windup")  # the binding would take 0 / 1 as well
    r.done()
    return r.build(
        lambda: CompositeController(
            prefilter=f,
            inverse_filter=g,
            hysteresis_inverse=None if h is None else h.inverse(),
            feedback=k,
            u_min=u_min,
            u_max=u_max,
            inner=inner,
            anti_windup=aw,
            inner_feedback=r_fb,
            observer_model=o_m,
            observer_filter=o_f,
        )
    )


# ----------------------------------------------------------------------------- PMSModel
# Driven by dataclasses.fields: a field added to PMSModel is saved and loaded without touching
# this file (files without it load with its default). PMSModel.__post_init__ validates.
def _enc_model(m: PMSModel) -> dict:
    # tuples of floats (creep_zeros, creep_poles) as plain JSON lists, as format 1 has always
    # written them; the model turns any sequence back into a tuple. Every field is written; a
    # file without a field that has a default (one written before the field existed) loads
    # with the default.
    return {
        f.name: list(v) if isinstance(v, tuple) else v
        for f in dataclasses.fields(m)
        if f.init
        for v in (getattr(m, f.name),)
    }


def _dec_model(r: Reader) -> PMSModel:
    stored = {k: r.raw(k) for k in r.fields()}
    return build_dataclass(PMSModel, stored, r.path, typed=True)


# ----------------------------------------------------------------------------- python-control
def _enc_dt(dt: Any) -> Any:
    # python-control: 0 continuous, True discrete with unspecified period, float period, None
    if dt is None or isinstance(dt, bool):
        return dt
    return float(dt)


def _dec_dt(r: Reader) -> Any:
    v = r.raw("dt")
    if v is None or isinstance(v, bool):
        return v
    return as_float(v, r.sub("dt"))


def _enc_control_ss(s: Any) -> dict:
    return {
        "A": np.asarray(s.A, dtype=np.float64).tolist(),
        "B": np.asarray(s.B, dtype=np.float64).tolist(),
        "C": np.asarray(s.C, dtype=np.float64).tolist(),
        "D": np.asarray(s.D, dtype=np.float64).tolist(),
        "dt": _enc_dt(s.dt),
    }


def _dec_control_ss(r: Reader) -> Any:
    import control

    A, B, C, D = (r.matrix(k, ndim=2) for k in "ABCD")
    dt = _dec_dt(r)
    r.done()
    # JSON keeps no shape for an empty matrix: a system without states has B (0, m), C (p, 0)
    n_out, n_in = D.shape
    if A.size == 0:
        A = np.zeros((0, 0))
        B = np.zeros((0, n_in)) if B.size == 0 else B
        C = np.zeros((n_out, 0)) if C.size == 0 else C
    return r.build(lambda: control.ss(A, B, C, D, dt))


def _enc_control_tf(t: Any) -> dict:
    def coeffs(lst: Any) -> list:
        return [[np.asarray(c, dtype=np.float64).tolist() for c in row] for row in lst]

    return {"num": coeffs(t.num), "den": coeffs(t.den), "dt": _enc_dt(t.dt)}


def _dec_control_tf(r: Reader) -> Any:
    import control

    def coeffs(key: str) -> list:
        v = r.raw(key)
        p = r.sub(key)
        if not isinstance(v, list) or not v or not all(isinstance(row, list) and row for row in v):
            raise r.error(key, "must be a non-empty [outputs][inputs][coefficients] list")
        if len({len(row) for row in v}) != 1:
            raise r.error(key, "every output must have the same number of inputs")
        return [
            [as_matrix(c, f"{p}[{i}][{j}]", ndim=1) for j, c in enumerate(row)]
            for i, row in enumerate(v)
        ]

    num, den = coeffs("num"), coeffs("den")
    # python-control broadcasts mismatched num / den lists instead of refusing them
    if (len(num), len(num[0])) != (len(den), len(den[0])):
        raise r.error("den", "must have the same outputs × inputs as num")
    dt = _dec_dt(r)
    r.done()
    siso = len(num) * len(num[0]) == 1
    return r.build(
        lambda: control.tf(num[0][0], den[0][0], dt) if siso else control.tf(num, den, dt)
    )


# ----------------------------------------------------------------------------- registration
register_codec("preisach", Preisach, _enc_preisach, _dec_preisach)
register_codec("preisach_inverse", PreisachInverse, _enc_preisach_inverse, _dec_preisach_inverse)
register_codec("sos_filter", SosFilter, _enc_sos, _dec_sos)
register_codec("state_space_filter", StateSpaceFilter, _enc_ss, _dec_ss)
register_codec("modal_filter", ModalFilter, _enc_modal, _dec_modal)
register_codec("plant", Plant, _enc_plant, _dec_plant)
register_codec("composite_controller", CompositeController, _enc_composite, _dec_composite)
register_codec("pms_model", PMSModel, _enc_model, _dec_model)
# python-control's classes by the names it gives them (exact types, as for the others)
register_codec("control.StateSpace", "control.statesp.StateSpace", _enc_control_ss, _dec_control_ss)
register_codec(
    "control.TransferFunction", "control.xferfcn.TransferFunction", _enc_control_tf, _dec_control_tf
)


# ----------------------------------------------------------------------------- repetitive control
def _enc_repetitive(rc: RepetitiveController) -> dict:
    # the learned table is the design's product (what a scan has learned), so it is kept; the
    # history is not (the controller loads reset: its next step is phase 0)
    return {
        "period": int(rc.period),
        "taps": np.asarray(rc.taps, dtype=np.float64).tolist(),
        "gain": float(rc.gain),
        "lead": int(rc.lead),
        "ahead": int(rc.ahead),
        "c_max": float(rc.c_max),
        "table": np.asarray(rc.table, dtype=np.float64).tolist(),
        "guard": float(rc.guard),
    }


def _dec_repetitive(r: Reader) -> RepetitiveController:
    period, lead, ahead = r.int("period"), r.int("lead"), r.int("ahead")
    taps = r.matrix("taps", ndim=1)
    gain, c_max = r.float("gain"), r.float("c_max")
    table = r.matrix("table", ndim=1)
    guard = r.float("guard", finite=False) if r.has("guard") else float("inf")  # older: none
    r.done()
    return r.build(
        lambda: RepetitiveController(
            period, taps, gain=gain, lead=lead, ahead=ahead, c_max=c_max, table=table, guard=guard
        )
    )


register_codec("repetitive_controller", RepetitiveController, _enc_repetitive, _dec_repetitive)
