"""Pickling: every kind pms.save writes pickles through the same codec, bit-exact and at rest;
the pms dataclasses holding them pickle as dataclasses and run identically afterwards."""

from __future__ import annotations

import copy
import dataclasses
import pickle
import sys
import types

import control
import numpy as np
import pms
import pms.io
import pytest
from kinds import FS, bits, controller, plant, preisach, sos, ss, ss_tracked
from pms import CompositeController, Plant, Preisach, PreisachInverse, SosFilter, StateSpaceFilter
from pms.errors import ModelFileError
from pms.io.pickling import PICKLED_CLASSES, _reduce

RNG = np.random.default_rng(11)
U = RNG.uniform(-30.0, 130.0, 400)  # volts, beyond the range on purpose
Y = 1.9 + 1.5 * np.sin(np.arange(400) / 15.0)  # µm, inside the output range of preisach()
X = RNG.normal(size=400)
R = 40.0 + 30.0 * np.sin(np.arange(1500) / 40.0)  # µm reference


def run(obj):
    """What the object does, on fixed inputs (advancing it)."""
    if isinstance(obj, (Preisach, Plant)):
        return [obj.apply(U)]
    if isinstance(obj, PreisachInverse):
        return [obj.apply(Y)]
    if isinstance(obj, (SosFilter, StateSpaceFilter)):
        return [obj.apply(X)]
    if isinstance(obj, CompositeController):
        return list(pms.closed_loop(plant(), obj, R))
    if isinstance(obj, pms.PMSModel):
        return [obj.simulate(U, FS, noise=True, seed=3)]
    raise AssertionError(type(obj))


MAKERS = {
    "preisach_linear": preisach,
    "preisach_step": lambda: preisach("step"),
    "preisach_inverse": lambda: preisach().inverse(),
    "sos_filter": sos,
    "state_space_filter": ss,
    "state_space_filter_tracked": ss_tracked,
    "plant": plant,
    "composite_controller": controller,
    "composite_controller_bare": lambda: controller(
        prefilter=None, inverse_filter=None, hysteresis_inverse=None, feedback=None
    ),
    "pms_model": pms.PMSModel.paper,
}


def roundtrip(obj, protocol=pickle.HIGHEST_PROTOCOL):
    return pickle.loads(pickle.dumps(obj, protocol=protocol))


# ------------------------------------------------------------------ every kind, bit-exact
@pytest.mark.parametrize("kind", list(MAKERS))
def test_pickle_roundtrip_is_bit_exact(kind):
    obj = MAKERS[kind]()
    twin = roundtrip(obj)
    assert type(twin) is type(obj)
    assert pms.io.dumps(twin) == pms.io.dumps(obj)
    for a, b in zip(run(obj), run(twin), strict=True):
        assert bits(a) == bits(b)


@pytest.mark.parametrize("protocol", range(pickle.HIGHEST_PROTOCOL + 1))
def test_every_pickle_protocol(protocol):
    obj = controller()
    assert pms.io.dumps(roundtrip(obj, protocol)) == pms.io.dumps(obj)


def test_the_pickle_is_the_file():
    """The reducer carries pms.io.dumps(obj) to pms.io._unpickle, by the package's name."""
    for make in MAKERS.values():
        obj = make()
        fn, (text,) = _reduce(obj)
        assert fn is pms.io._unpickle and text == pms.io.dumps(obj)
    data = pickle.dumps(sos())
    assert b"pms.io" in data and b"_unpickle" in data and b"pms.io.pickling" not in data
    assert set(PICKLED_CLASSES) >= {
        Preisach,
        PreisachInverse,
        SosFilter,
        StateSpaceFilter,
        Plant,
        CompositeController,
        pms.PMSModel,
    }


def test_control_objects_pickle():
    """python-control's StateSpace does not pickle by itself (lambdas); pms's reducer carries
    all of it, names included, and copy / deepcopy / .copy() keep working as before."""
    s = control.ss(
        [[-1.0, 2.0], [0.0, -3.0]],
        [[1.0], [1.0 / 3.0]],
        [[1.0, 0.1 + 0.2]],
        [[0.0]],
        inputs="u",
        outputs="y",
        states=["a", "b"],
        name="G",
    )
    t = control.tf([1.0 / 3.0, 2.0], [1.0, 0.3, 7.0], 1 / FS)
    for sys_ in (s, t, control.ss(t)):
        twin = roundtrip(sys_)
        assert type(twin) is type(sys_) and twin.dt == sys_.dt
        assert pms.io.dumps(twin) == pms.io.dumps(sys_)
    twin = roundtrip(s)
    assert (twin.name, twin.input_labels, twin.output_labels, twin.state_labels) == (
        "G",
        ["u"],
        ["y"],
        ["a", "b"],
    )
    x, u = np.array([0.5, -1.0]), np.array([2.0])
    assert bits(twin.updfcn(0.0, x, u, {})) == bits(s.updfcn(0.0, x, u, {}))
    assert bits(twin.outfcn(0.0, x, u, {})) == bits(s.outfcn(0.0, x, u, {}))
    for c in (copy.deepcopy(s), s.copy(), copy.copy(s)):
        assert c.input_labels == ["u"] and c.state_labels == ["a", "b"]
        assert bits(c.A) == bits(s.A)
    assert s.copy().name == "G$copy"
    assert copy.deepcopy(s).A is not s.A


# ------------------------------------------------------------------ designs, not running state
def test_pickles_carry_the_design_not_the_running_state():
    """Like pms.save: a used filter / operator / plant / controller unpickles at rest;
    copy.deepcopy still copies the running state."""
    for kind in ("preisach_linear", "preisach_inverse", "sos_filter", "plant"):
        used = MAKERS[kind]()
        run(used)  # memory / filter state now non-trivial
        twin, clone = roundtrip(used), copy.deepcopy(used)
        fresh_out, used_out = run(MAKERS[kind]()), run(used)
        assert bits(fresh_out[0]) != bits(used_out[0]), kind  # the state matters
        assert bits(run(twin)[0]) == bits(fresh_out[0]), kind  # at rest
        assert bits(run(clone)[0]) == bits(used_out[0]), kind  # state copied
    c = controller()
    for k in range(200):
        c.step(40.0 + 0.1 * k, 0.0)
    assert c.last_u != 0.0
    twin = roundtrip(c)
    assert twin.last_u == 0.0
    for a, b in zip(run(twin), run(controller()), strict=True):
        assert bits(a) == bits(b)


def test_pms_model_pickle_leaves_its_cache_behind():
    m = pms.PMSModel.paper()
    m.zoh_matrices(FS)
    assert m._cache
    data = pickle.dumps(m)
    assert b"_cache" not in data and b"zoh" not in data
    twin = pickle.loads(data)
    assert twin._cache == {} and pms.io.dumps(twin) == pms.io.dumps(m)
    for a, b in zip(twin.zoh_matrices(FS), m.zoh_matrices(FS), strict=True):
        assert bits(a) == bits(b)
    for c in (copy.copy(m), copy.deepcopy(m)):  # the same reducer: a fresh, equal model
        assert c._cache == {} and pms.io.dumps(c) == pms.io.dumps(m)


@pytest.fixture(scope="module")
def design():
    return pms.design_composite(pms.PMSModel.paper(), reference_hz=600)


def test_composite_design_pickles_and_runs_identically(design):
    data = pickle.dumps(design)
    twin = pickle.loads(data)
    assert type(twin) is type(design)
    assert type(twin.feedback_design) is type(design.feedback_design)
    assert pms.io.dumps(twin) == pms.io.dumps(design)
    bench = dataclasses.replace(pms.PMSModel.paper(), gain=1.05)
    r = 40.0 + 10.0 * np.sin(2 * np.pi * 600.0 * np.arange(2000) / FS)
    a = pms.simulate_closed_loop(bench, design, r, FS, noise=True, seed=4)
    b = pms.simulate_closed_loop(pickle.loads(pickle.dumps(bench)), twin, r, FS, noise=True, seed=4)
    for f in ("y", "u", "e", "r_f"):
        assert bits(getattr(a, f)) == bits(getattr(b, f)), f
    # and the result pickles too
    assert pms.io.dumps(roundtrip(a)) == pms.io.dumps(a)


# ------------------------------------------------------------------ robustness
class _Forged:
    def __init__(self, text: str):
        self.text = text

    def __reduce__(self):
        return pms.io._unpickle, (self.text,)


def test_unpickling_validates_like_loading():
    text = pms.io.dumps(preisach()).replace("0.30000000000000004", "-0.5", 1)
    with pytest.raises(ModelFileError, match=r"<pickle>|object\.weights: must be non-negative"):
        pickle.loads(pickle.dumps(_Forged(text)))
    with pytest.raises(ModelFileError, match="format_version"):
        pickle.loads(
            pickle.dumps(_Forged(text.replace('"format_version": 1', '"format_version": 9')))
        )


def test_dataclass_resolves_through_an_alias_module(monkeypatch):
    """Files (and so pickles) name a class by module + attribute: a class that moved loads
    through the alias module its old name points at."""
    from pms.composite import ClosedLoopResult as cls

    alias = types.ModuleType("pms._moved_for_test")
    alias.Result = cls
    monkeypatch.setitem(sys.modules, alias.__name__, alias)
    obj = cls(*(np.arange(2.0) for _ in range(6)), fs=FS, controller="x", fault=False)
    name = f"{cls.__module__}.{cls.__qualname__}"
    text = pms.io.dumps({"r": obj}).replace(name, f"{alias.__name__}.Result")
    assert f"{alias.__name__}.Result" in text
    back = pickle.loads(pickle.dumps(_Forged(text)))["r"]
    assert type(back) is cls and pms.io.dumps(back) == pms.io.dumps(obj)
