"""pms.save / pms.load: bit-exact round trips for every kind, and every corruption →
ModelFileError (a ValueError) naming the field."""

from __future__ import annotations

import dataclasses
import json
import struct

import control
import numpy as np
import pms
import pms.io
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from kinds import FS, bits, controller, preisach, sos, ss, ss_tracked
from pms import CompositeController, Plant, Preisach, SosFilter
from pms.errors import InvalidArgument, ModelFileError


def same_float(a: float, b: float) -> bool:
    return struct.pack("<d", a) == struct.pack("<d", b)


def roundtrip(obj, tmp_path):
    p = tmp_path / "obj.json"
    pms.save(obj, p)
    return pms.load(p)


# ------------------------------------------------------------------ round trips
@pytest.mark.parametrize("interp", ["linear", "step"])
def test_preisach_roundtrip_bit_exact(tmp_path, interp):
    h = preisach(interp)
    g = roundtrip(h, tmp_path)
    assert isinstance(g, Preisach)
    assert bits(g.weights) == bits(h.weights)
    for k in ("u_min", "u_max", "offset"):
        assert same_float(getattr(g, k), getattr(h, k)), k
    assert g.interpolation == interp
    u = np.random.default_rng(3).uniform(-30, 130, 500)
    assert bits(g.apply(u)) == bits(preisach(interp).apply(u))


def test_preisach_inverse_roundtrip(tmp_path):
    hi = preisach().inverse()
    gi = roundtrip(hi, tmp_path)
    assert isinstance(gi, pms.PreisachInverse)
    y = np.random.default_rng(4).uniform(-5, 90, 300)
    assert bits(gi.apply(y)) == bits(preisach().inverse().apply(y))


def test_filters_roundtrip_bit_exact(tmp_path):
    x = np.random.default_rng(5).normal(size=400)
    for make in (sos, ss, ss_tracked):
        f = make()
        g = roundtrip(f, tmp_path)
        assert type(g) is type(f)
        if isinstance(f, SosFilter):
            assert bits(g.sos) == bits(f.sos)
        else:
            for k in ("A", "B", "C"):
                assert bits(getattr(g, k)) == bits(getattr(f, k))
            assert same_float(g.D, f.D)
            assert (g.tracking is None) == (f.tracking is None)
            if f.tracking is not None:
                assert bits(g.tracking) == bits(f.tracking)
        assert bits(g.apply(x)) == bits(make().apply(x))


def test_filter_saved_mid_run_loads_at_rest(tmp_path):
    f = sos()
    f.apply(np.ones(50))
    g = roundtrip(f, tmp_path)
    assert bits(g.apply(np.ones(10))) == bits(sos().apply(np.ones(10)))


def test_plant_and_controller_roundtrip(tmp_path):
    plant = Plant(preisach(), ss(), -20.0, 120.0)
    p2 = roundtrip(plant, tmp_path)
    assert isinstance(p2, Plant) and (p2.u_min, p2.u_max) == (-20.0, 120.0)
    for kw in (
        {},
        {"prefilter": None, "inverse_filter": None},
        {"feedback": None},
        {"hysteresis_inverse": None, "inner": False, "anti_windup": True},
    ):
        c = controller(**kw)
        c2 = roundtrip(c, tmp_path)
        assert isinstance(c2, CompositeController)
        assert (c2.inner, c2.anti_windup, c2.u_min, c2.u_max) == (
            c.inner,
            c.anti_windup,
            c.u_min,
            c.u_max,
        )
        for part in ("prefilter", "inverse_filter", "feedback", "hysteresis_inverse"):
            assert (getattr(c2, part) is None) == (getattr(c, part) is None), part
        r = 40.0 + 30.0 * np.sin(np.arange(2000) / 50.0)
        out1 = pms.closed_loop(Plant(preisach(), ss(), -20.0, 120.0), controller(**kw), r)
        out2 = pms.closed_loop(p2.copy(), c2, r)
        for a, b in zip(out1, out2):
            assert bits(a) == bits(b)


def test_pms_model_roundtrip(tmp_path):
    m = pms.PMSModel.paper()
    m2 = roundtrip(m, tmp_path)
    assert isinstance(m2, pms.PMSModel)
    for f in dataclasses.fields(m):
        if not f.init or f.name == "hysteresis":
            continue
        a, b = getattr(m, f.name), getattr(m2, f.name)
        assert bits(np.atleast_1d(a)) == bits(np.atleast_1d(b)), f.name
    assert bits(m2.hysteresis.weights) == bits(m.hysteresis.weights)


def test_pms_model_codec_follows_the_dataclass_fields():
    """The model's kind stores exactly its init fields (not its cache): a field added to
    PMSModel is saved without editing pms.io."""
    m = pms.PMSModel.paper()
    m.zoh_matrices(FS)  # fill the cache
    stored = doc_of(m)["object"]
    assert stored["__pms__"] == "pms_model"
    assert set(stored) - {"__pms__"} == {f.name for f in dataclasses.fields(m) if f.init}


def test_pms_model_file_without_a_defaulted_field_loads_with_its_default():
    doc = doc_of(pms.PMSModel.paper())
    del doc["object"]["noise_rms"]  # as a file written before the field existed would be
    m = load_doc(doc)
    default = {f.name: f.default for f in dataclasses.fields(pms.PMSModel)}["noise_rms"]
    assert m.noise_rms == default == 0.0


def test_control_objects_roundtrip(tmp_path):
    s = control.tf("s")
    systems = [
        control.tf([1.0 / 3.0, 2.0], [1.0, 0.1 + 0.2, 7.0]),
        control.tf([[[1.0], [2.0, 1.0]]], [[[1.0, 3.0], [1.0, 0.5, 1e-300]]]),
        control.tf([0.5, 0.25], [1.0, -0.9], 1 / FS),
        control.ss(350 * np.pi / (s + 1e-4) * (s + 7) / (s + 70)),
        control.ss(
            [[-1.0, 2.0], [0.0, -3.0]], [[1.0, 0.0], [0.0, 1.0]], [[1.0, 1.0]], [[0.0, 0.5]]
        ),
        control.ss([], [], [], [[2.0]]),
        control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], True),
    ]
    for sys_ in systems:
        g = roundtrip(sys_, tmp_path)
        assert type(g) is type(sys_)
        assert g.dt == sys_.dt
        if isinstance(sys_, control.StateSpace):
            for k in "ABCD":
                assert bits(getattr(g, k)) == bits(getattr(sys_, k)), k
        else:
            for a_row, b_row in zip(sys_.num + sys_.den, g.num + g.den):
                for a, b in zip(a_row, b_row):
                    assert bits(a) == bits(b)


def test_generic_values_roundtrip(tmp_path):
    v = {
        "floats": [0.1 + 0.2, -0.0, 5e-324, 1.7976931348623157e308, float("nan"), float("-inf")],
        "ints": (1, -(2**70), True, None),
        3: np.arange(6, dtype=np.int64).reshape(2, 3),
        "c": 1 / 3 - 2j,
        "arr": np.array([[1 / 3, np.nan], [-0.0, np.inf]]),
        "carr": np.array([1 + 1j / 3, -0.0j]),
        "bools": np.array([True, False]),
        "empty": np.zeros((0, 3)),
        "__pms__": "not a tag here",
    }
    g = roundtrip(v, tmp_path)
    assert set(g) == set(v)
    assert all(
        same_float(a, b) or (np.isnan(a) and np.isnan(b)) for a, b in zip(v["floats"], g["floats"])
    )
    assert g["ints"] == v["ints"] and isinstance(g["ints"], tuple)
    assert g[3].dtype == np.int64 and np.array_equal(g[3], v[3])
    assert same_float(g["c"].real, v["c"].real) and same_float(g["c"].imag, v["c"].imag)
    for k in ("arr", "carr", "empty"):
        assert g[k].dtype == v[k].dtype and g[k].shape == v[k].shape
        assert g[k].tobytes() == v[k].tobytes(), k
    assert g["bools"].dtype == bool and list(g["bools"]) == [True, False]
    assert g["__pms__"] == "not a tag here"


@dataclasses.dataclass(frozen=True)
class Design:
    name: str
    gain: float
    filt: object
    history: list
    extra: dict = dataclasses.field(default_factory=dict)
    cache: dict = dataclasses.field(default_factory=dict, init=False)


def test_dataclass_roundtrip(tmp_path):
    d = Design("k", 1 / 3, sos(), [{"mu": 0.97}, {"mu": 0.95}], {"k_h": (0.5, 0.7)})
    g = roundtrip(d, tmp_path)
    assert isinstance(g, Design) and g.name == "k" and same_float(g.gain, 1 / 3)
    assert bits(g.filt.sos) == bits(d.filt.sos)
    assert g.history == d.history and g.extra == d.extra


@pms.io.register("test_io.Gadget")
class Gadget:
    def __init__(self, w: np.ndarray, label: str):
        if np.any(w < 0):
            raise ValueError("w must be >= 0")
        self.w, self.label = w, label

    def __pms_encode__(self) -> dict:
        return {"w": self.w, "label": self.label}

    @classmethod
    def __pms_decode__(cls, d: dict) -> Gadget:
        return cls(d["w"], d["label"])


def test_protocol_registration_roundtrip(tmp_path):
    g = roundtrip(Gadget(np.array([1 / 3, 2.0]), "x"), tmp_path)
    assert isinstance(g, Gadget) and g.label == "x" and bits(g.w) == bits([1 / 3, 2.0])
    with pytest.raises(InvalidArgument, match="already registered"):
        pms.io.register("test_io.Gadget")(type("Other", (Gadget,), {}))
    with pytest.raises(TypeError):
        pms.io.register("test_io.nothing")(type("Bare", (), {}))


def test_value_kinds_are_reserved():
    for kind in ("ndarray", "dataclass", "tuple", "__pms__"):
        with pytest.raises(InvalidArgument, match="reserved"):
            pms.io.register_codec(kind, Gadget, lambda g: {}, lambda r: None)


def test_protocol_decode_errors_name_the_object():
    text = pms.io.dumps({"g": Gadget(np.array([1.0]), "x")}).replace("1.0", "-1.0")
    with pytest.raises(ModelFileError, match=r"object\.g: w must be >= 0"):
        pms.io.loads(text)


class Knob:
    def __init__(self, turns: float):
        if not 0 <= turns <= 10:
            raise ValueError(f"turns must be in [0, 10], got {turns}")
        self.turns = turns


pms.io.register_codec(
    "test_io.Knob", Knob, lambda k: {"turns": k.turns}, lambda r: Knob(r.float("turns"))
)


def test_register_codec_decoder_errors_are_model_file_errors():
    text = pms.io.dumps([Knob(3.0)]).replace("3.0", "11.0")
    with pytest.raises(ModelFileError, match=r"object\[0\]: turns must be in \[0, 10\]"):
        pms.io.loads(text)


def test_unsavable_object_leaves_file_untouched(tmp_path):
    p = tmp_path / "m.json"
    pms.save(sos(), p)
    before = p.read_bytes()
    with pytest.raises(InvalidArgument, match=r"object\[1\].*cannot save.*object"):
        pms.save([1.0, object()], p)
    assert p.read_bytes() == before
    assert [x.name for x in tmp_path.iterdir()] == ["m.json"]  # no temp file left


def test_file_is_plain_versioned_json(tmp_path):
    p = tmp_path / "h.json"
    pms.save(preisach(), p)
    doc = json.loads(p.read_text())
    assert doc["format"] == "pms" and doc["format_version"] == pms.io.FORMAT_VERSION
    assert doc["object"]["__pms__"] == "preisach"


# ------------------------------------------------------------------ corruption
def doc_of(obj) -> dict:
    return json.loads(pms.io.dumps(obj))


def load_doc(doc) -> object:
    return pms.io.loads(json.dumps(doc))


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "empty"),
        ("   \n", "empty"),
        ("{", "bad JSON"),
        ("not json", "bad JSON"),
        ("[1, 2]", "top level"),
        ('{"format": "other", "format_version": 1, "object": null}', "format"),
        ('{"format": "pms", "object": null}', "format_version"),
        ('{"format": "pms", "format_version": "1", "object": null}', "format_version"),
        ('{"format": "pms", "format_version": 99, "object": null}', "format_version: 99"),
        ('{"format": "pms", "format_version": 1}', "object: missing"),
        ('{"format": "pms", "format_version": 1, "object": null, "x": 1}', "'x'"),
        ('{"format": "pms", "format_version": 1, "object": NaN}', "NaN"),
        ('{"format": "pms", "format_version": 1, "object": 1e400}', "overflows"),
        ('{"format": "pms", "format": "pms", "format_version": 1, "object": 1}', "duplicate"),
        ('{"format": "pms", "format_version": 1, "object": {"__pms__": "warp"}}', "unknown kind"),
        ('{"format": "pms", "format_version": 1, "object": {"__pms__": 3}}', r"object\.__pms__"),
        (
            '{"format": "pms", "format_version": 1, "object": ' + "[" * 100000 + "]" * 100000 + "}",
            "deeply|JSON",
        ),
    ],
)
def test_bad_files(tmp_path, text, match):
    p = tmp_path / "bad.json"
    p.write_text(text)
    with pytest.raises(ModelFileError, match=match):
        pms.load(p)


def test_non_utf8_and_directory(tmp_path):
    p = tmp_path / "bin.json"
    p.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ModelFileError, match="UTF-8"):
        pms.load(p)
    with pytest.raises(ModelFileError, match="directory"):
        pms.load(tmp_path)


def test_truncated_files_of_each_kind():
    for obj in (
        preisach(),
        sos(),
        ss(),
        controller(),
        pms.PMSModel.paper(),
        control.tf([1.0], [1.0, 1.0]),
        np.arange(5.0),
    ):
        text = pms.io.dumps(obj)
        for cut in (1, len(text) // 3, len(text) // 2, len(text) - 3):
            with pytest.raises(ModelFileError):
                pms.io.loads(text[:cut])


def _set(doc: dict, path: list, value) -> dict:
    d = doc
    for k in path[:-1]:
        d = d[k]
    if value is _DELETE:
        del d[path[-1]]
    else:
        d[path[-1]] = value
    return doc


_DELETE = object()


@pytest.mark.parametrize(
    ("make", "path", "value", "match"),
    [
        (preisach, ["weights", 2, 1], -0.5, r"object\.weights: must be non-negative"),
        (
            preisach,
            ["weights", 2, 1],
            {"__pms__": "float", "value": "nan"},
            r"object\.weights\[2\]\[1\]: must be finite",
        ),
        (preisach, ["weights", 1, 3], 0.5, r"object\.weights: must have a zero strict upper"),
        (preisach, ["weights", 1, 3], "0.5", r"object\.weights\[1\]\[3\]: must be a number"),
        (preisach, ["weights", 3], [0.0], r"object\.weights: rows of unequal length"),
        (preisach, ["weights"], [], r"object\.weights: must be a non-empty square"),
        (preisach, ["u_max"], -30.0, r"object\.u_max: u_max \(-30\) must be greater than u_min"),
        (preisach, ["u_min"], True, r"object\.u_min: must be a number"),
        (preisach, ["offset"], _DELETE, r"object: missing field 'offset'"),
        (preisach, ["interpolation"], "cubic", r"object: unknown interpolation \"cubic\""),
        (preisach, ["interpolation"], 3, r"object\.interpolation: must be a string"),
        (preisach, ["colour"], "red", r"object: unknown field 'colour'"),
        (sos, ["sos", 0, 5], 1.5, r"object\.sos: unstable"),
        (sos, ["sos", 0, 4], 10**400, r"object\.sos\[0\]\[4\]: .* out of the double range"),
        (lambda: np.arange(2.0), ["data", 1], -(10**400), r"object\.data\[1\]: .* double range"),
        (sos, ["sos", 1, 3], 0.0, r"object\.sos: a section has a0 = 0"),
        (sos, ["sos", 0], [1.0, 2.0], r"object\.sos: rows of unequal length"),
        (sos, ["sos"], [[1.0, 2.0]], r"object\.sos: must have shape \(n_sections, 6\)"),
        (sos, ["sos"], [], r"object\.sos: must have shape \(n_sections, 6\), got \[0, 0\]"),
        (
            sos,
            ["sos"],
            [[1.0, 0, 0, 1.0, 0, 0]] * (pms._core.MAX_SECTIONS + 1),
            r"object\.sos: too many sections",
        ),
        (ss, ["A", 0, 0], 3.0, r"object\.A: unstable"),
        (ss, ["B"], [1.0], r"object\.B: must have shape \(2,\)"),
        (ss, ["D"], None, r"object\.D: must be a number"),
        (ss_tracked, ["tracking"], [1.0], r"object\.tracking: must have shape \(2,\)"),
        (ss_tracked, ["tracking", 0], "x", r"object\.tracking"),
        (controller, ["feedback", "A", 0, 0], 1.5, r"object\.feedback\.A: unstable"),
        (
            controller,
            ["prefilter", "sos", 0, 0],
            {"__pms__": "float", "value": "inf"},
            r"object\.prefilter\.sos\[0\]\[0\]: must be finite",
        ),
        (
            controller,
            ["hysteresis", "weights", 0, 0],
            -1.0,
            r"object\.hysteresis\.weights: must be non-negative",
        ),
        (controller, ["prefilter"], 1.0, r"object\.prefilter: must be a SosFilter or"),
        (controller, ["hysteresis"], 1.0, r"object\.hysteresis: must be Preisach or null"),
        (controller, ["inner"], "yes", r"object\.inner: must be true or false"),
        (
            controller,
            ["u_min"],
            200.0,
            r"object\.u_min: u_min and u_max must be finite with u_min <",
        ),
        (controller, ["inner"], 1, r"object\.inner: must be true or false"),
        (pms.PMSModel.paper, ["tau"], -1.0, r"object\.tau: must be >= 0"),
        (pms.PMSModel.paper, ["mech_zeta"], 0.0, r"object\.mech_zeta: must be > 0"),
        (pms.PMSModel.paper, ["creep_poles"], [1.0], r"object\.creep_zeros: .*must pair up"),
        (pms.PMSModel.paper, ["creep_poles", 1], "x", r"object\.creep_poles\[1\]: must be a num"),
        (pms.PMSModel.paper, ["tau"], True, r"object\.tau: must be a number, got True"),
        (pms.PMSModel.paper, ["tau"], "1", r"object\.tau: must be a number"),
        (pms.PMSModel.paper, ["gain"], _DELETE, r"object: missing field 'gain'"),
        (pms.PMSModel.paper, ["colour"], 1.0, r"object: unknown field 'colour'"),
        (pms.PMSModel.paper, ["u_min"], 130.0, r"object\.u_max: must be > u_min"),
        (pms.PMSModel.paper, ["creep_zeros", 2], -0.1, r"object\.creep_zeros\[2\]: must be > 0"),
        (
            pms.PMSModel.paper,
            ["mech_wn"],
            {"__pms__": "float", "value": "inf"},
            r"object\.mech_wn: must be finite",
        ),
        (pms.PMSModel.paper, ["hysteresis"], None, r"object\.hysteresis: must be a pms\.Preisach"),
        (
            lambda: control.tf([1.0], [1.0, 2.0]),
            ["den", 0, 0],
            [0.0, 0.0],
            r"object: Input 1, output 1 has a zero denominator",
        ),
        (lambda: control.tf([1.0], [1.0, 2.0]), ["dt"], -1.0, r"object: invalid timebase"),
        (lambda: control.tf([1.0], [1.0, 2.0]), ["dt"], "0", r"object\.dt: must be a number"),
        (
            lambda: control.ss([[1.0]], [[1.0]], [[1.0]], [[0.0]]),
            ["B"],
            [[1.0, 2.0]],
            r"object: Incompatible dimensions",
        ),
        (lambda: np.arange(4.0), ["data"], [1.0], r"object\.data: must have 4 entries"),
        (lambda: np.arange(4.0), ["dtype"], "float16", r"object\.dtype: must be one of"),
        (lambda: np.arange(4.0), ["shape"], [-4], r"object\.shape: must be a list of non-neg"),
        (lambda: (1, 2), ["items"], 3, r"object\.items: must be a list"),
        (
            lambda: Design("a", 1.0, None, []),
            ["class"],
            "os.path.join",
            r"object\.class: .*not a (pms class|dataclass)",
        ),
        (
            lambda: Design("a", 1.0, None, []),
            ["fields", "gain2"],
            1.0,
            r"object\.fields: unknown field 'gain2'",
        ),
    ],
)
def test_corrupted_field_is_named(make, path, value, match):
    doc = doc_of(make())
    _set(doc["object"], path, value)
    with pytest.raises(ModelFileError, match=match):
        load_doc(doc)


def test_foreign_module_is_not_imported():
    doc = doc_of(Design("a", 1.0, None, []))
    doc["object"]["class"] = "antigravity.Thing"
    with pytest.raises(ModelFileError, match="not a pms class"):
        load_doc(doc)
    import sys

    assert "antigravity" not in sys.modules


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_random_corruption_gives_value_error_or_a_valid_object(data):
    """Flip, drop or insert bytes anywhere: load either succeeds or raises ModelFileError."""
    obj = data.draw(st.sampled_from(["preisach", "sos", "ss", "controller"]))
    text = pms.io.dumps(
        {"preisach": preisach, "sos": sos, "ss": ss, "controller": controller}[obj]()
    )
    b = bytearray(text.encode())
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(b) - 1))
        op = data.draw(st.sampled_from(["flip", "drop", "insert"]))
        c = data.draw(st.sampled_from(list(b'0123456789.-e"[]{},:nt ')))
        if op == "flip":
            b[i] = c
        elif op == "drop":
            del b[i]
        else:
            b.insert(i, c)
    try:
        out = pms.io.loads(b.decode("utf-8", errors="strict"))
    except ModelFileError:
        return
    # a still-valid file must give a working object
    assert out is not None


@pytest.fixture(scope="module")
def designs():
    m = pms.PMSModel.paper()
    fd = pms.design_feedback(m, method="mixsyn")
    return m, fd, pms.design_composite(m, feedback_design=fd)


def test_feedback_and_composite_designs_roundtrip(tmp_path, designs):
    m, fd, d = designs
    fd2 = roundtrip(fd, tmp_path)
    assert type(fd2) is type(fd)
    assert same_float(fd2.mu_peak, fd.mu_peak) and same_float(fd2.gamma, fd.gamma)
    assert fd2.omega.tobytes() == fd.omega.tobytes() and fd2.mu.tobytes() == fd.mu.tobytes()
    assert type(fd2.hysteresis) is type(fd.hysteresis)
    d2 = roundtrip(d, tmp_path)
    assert type(d2) is pms.CompositeDesign
    assert (d2.variant, d2.preview, d2.travel) == (d.variant, d.preview, d.travel)
    assert same_float(d2.group_delay_s, d.group_delay_s)
    assert isinstance(d2.model, pms.PMSModel) and d2.model.tau == m.tau
    r = 40.0 + 10.0 * np.sin(2 * np.pi * 600.0 * np.arange(3000) / FS)
    fresh = m.discrete_plant(FS)
    a = pms.closed_loop(fresh.copy(), d.core.copy(), r, None, d.preview)
    b = pms.closed_loop(fresh.copy(), d2.core, r, None, d2.preview)
    for x, y in zip(a, b):
        assert bits(x) == bits(y)
