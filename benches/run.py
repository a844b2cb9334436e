"""The pms benchmark suite: Rust core vs reference implementations, side by side, in one run.

    python benches/run.py [--quick] [--json FILE] [--markdown FILE] [--only SECTION ...]

Every number is min / median / max over repeats, measured in this one process on this machine;
ratios compare medians of cases timed round-robin on the same input. Beside each wall-clock
number is the median from the thread's CPU time: on a shared machine wall clock includes time
spent waiting for a core, so pass/fail verdicts use the CPU-time medians where there are
some (for the latency and the sweep rows, wall clock: that is what they are about). Rows:

* Preisach Γ (forward) and Γ⁻¹ (inverse), ns/step at N = 50, 100, 200, 1000, against the naive
  numpy relay grid, the pure-Python staircase of bench_preisach.py and the numba relay plane of
  _compiled.py (step model: the same computation; each reference is checked against the Rust
  output before it is timed).
* SosFilter vs scipy.signal.sosfilt on the same sections (1-12 and the fixture's); the plant's
  linear stepper (ModalFilter, what PMSModel.discrete_linear builds; StateSpaceFilter, the
  dense ZOH) vs scipy.signal.lfilter on the same sampled system as one polynomial, a numba
  state-space loop and scipy.signal.dlsim, at order 10 (the paper plant) and 14 (+ two modes).
  numba is optional (``pip install -e '.[bench]'``); without it those rows say
  "numba not installed, skipped".
* The closed loop (plant + composite controller of _refs.loop_fixture) in steps/s and as a
  real-time factor at 20 kHz, vs the pure-Python loop _refs.PyLoop (checked equal first).
* Latency of one composite step over 10⁶ steps (crates/pms-core/examples/latency.rs).
* Thread speed-up of a pms.sweep of closed loops, 1 vs all cores.
* The piezo D-K design (pms.synthesis.design_feedback) and `pms reproduce`, when present.

--quick runs shorter signals and fewer repeats (under two minutes once the latency example is
built). The machine may be shared: read the spread, and the load average printed in the header.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

# Single-threaded BLAS before numpy loads (as bench_preisach.py): BLAS threads in the numpy
# references would oversubscribe a shared machine and distort their times.
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

import _compiled
import numpy as np
import pms
import scipy
from _refs import (
    FS,
    PyLoop,
    loop_fixture,
    modal_plant,
    plant_dense_zoh,
    rust_loop,
    square_reference,
    write_fixture,
)
from bench_preisach import NumpyRelayGrid, PyStaircase, drive
from scipy import signal


# ------------------------------------------------------------------------------ results
@dataclass
class Stats:
    """min / median / max of the repeats, in the row's unit."""

    med: float
    lo: float
    hi: float
    n: int
    cpu: float | None = None  # median of the same quantity from this thread's CPU time

    @classmethod
    def of(cls, values, cpu=None) -> Stats:
        v = np.asarray(values, dtype=float)
        c = None if cpu is None else float(np.median(cpu))
        return cls(float(np.median(v)), float(v.min()), float(v.max()), int(v.size), c)

    def text(self, digits: int = 3) -> str:
        f = _num
        return f"{f(self.med, digits)} [{f(self.lo, digits)}-{f(self.hi, digits)}]"


def _num(x: float, digits: int = 3) -> str:
    if x == 0 or not np.isfinite(x):
        return f"{x:g}"
    if abs(x) >= 10**digits:
        return f"{x:,.0f}"
    return f"{x:.{max(0, digits - 1 - int(np.floor(np.log10(abs(x)))))}f}"


@dataclass
class Ref:
    name: str
    stats: Stats
    ratio: float  # how many times better the pms number is (>1: pms faster), wall medians
    cpu_ratio: float | None = None  # the same from the CPU-time medians


@dataclass
class Row:
    section: str
    name: str
    unit: str
    stats: Stats | None
    refs: list[Ref] = field(default_factory=list)
    target: str = ""
    ok: bool | None = None
    note: str = ""


ROWS: list[Row] = []


def add(section, name, unit, stats, refs=(), target="", ok=None, note="", lower_is_better=True):
    """Record and print one row; ratios from the medians (wall, and CPU time)."""
    rr = []
    for rname, rstats in refs:
        if stats is None or rstats is None:
            continue
        ratio = rstats.med / stats.med if lower_is_better else stats.med / rstats.med
        cpu_ratio = None
        if stats.cpu and rstats.cpu:
            cpu_ratio = rstats.cpu / stats.cpu if lower_is_better else stats.cpu / rstats.cpu
        rr.append(Ref(rname, rstats, float(ratio), cpu_ratio))
    row = Row(section, name, unit, stats, rr, target, ok, note)
    ROWS.append(row)
    print(_format(row), flush=True)
    return row


def _format(row: Row) -> str:
    value = row.stats.text() if row.stats else "-"
    refs = "; ".join(
        f"{r.name} {_num(r.stats.med)} ({_num(r.ratio)}x"
        + (f", cpu {_num(r.cpu_ratio)}x)" if r.cpu_ratio else ")")
        for r in row.refs
    )
    verdict = {True: "MET", False: "MISSED", None: ""}[row.ok]
    tgt = f"target {row.target} {verdict}".strip() if row.target else ""
    parts = [f"  {row.name:<30} {value:>30} {row.unit:<10}"]
    if row.stats and row.stats.cpu:
        parts.append(f"(cpu {_num(row.stats.cpu)})")
    if refs:
        parts.append(f"| {refs}")
    if tgt:
        parts.append(f"| {tgt}")
    if row.note:
        parts.append(f"| {row.note}")
    return " ".join(parts)


def header(title: str) -> None:
    print(f"\n== {title}", flush=True)


@dataclass
class Case:
    """One timed thing: fn() processes `steps` samples; `setup` (untimed) runs before it."""

    fn: Callable[[], object]
    steps: int
    setup: Callable[[], object] | None = None


def interleaved(cases: list[Case], repeats: int, scale: float = 1e9) -> list[Stats]:
    """Time every case `repeats` times, round-robin (A B C A B C ...), so that the cases being
    compared see the same load on a shared machine. Stats of seconds/step × scale (ns/step by
    default), wall clock, with the median from this thread's CPU time beside it (the gap
    between the two is time spent waiting for a core)."""
    wall = [[] for _ in cases]
    cpu = [[] for _ in cases]
    for _ in range(repeats):
        for k, c in enumerate(cases):
            if c.setup is not None:
                c.setup()
            c0, t0 = time.thread_time(), time.perf_counter()
            c.fn()
            t1, c1 = time.perf_counter(), time.thread_time()
            wall[k].append((t1 - t0) / c.steps * scale)
            cpu[k].append((c1 - c0) / c.steps * scale)
    return [Stats.of(w, c) for w, c in zip(wall, cpu)]


def best(s: Stats) -> float:
    """The number a verdict uses: the CPU-time median if there is one, else the wall median."""
    return s.cpu if s.cpu else s.med


def throughput(stats_ns: Stats) -> Stats:
    """ns/step → steps/s (min and max swap)."""
    cpu = None if not stats_ns.cpu else 1e9 / stats_ns.cpu
    return Stats(1e9 / stats_ns.med, 1e9 / stats_ns.hi, 1e9 / stats_ns.lo, stats_ns.n, cpu)


# ----------------------------------------------------------------------------- sections
U_MIN, U_MAX = -20.0, 120.0


def bench_preisach(q: bool) -> None:
    header("Preisach Γ / Γ⁻¹ (ns/step; Rust on a quasi-static drive with nested reversals)")
    m = 200_000 if q else 1_000_000
    reps = 3 if q else 5
    u = drive(m)
    fwd_all, inv_all = [], []
    for n in (50, 100, 200, 1000):
        ops, outs = {}, {}
        for mode in ("step", "linear"):
            H = pms.Preisach.gaussian(
                n, U_MIN, U_MAX, output_span=80.0, width=15.0, interpolation=mode
            )
            outs[mode] = H.copy().apply(u)
            ops[mode] = (H, H.inverse())
        w = ops["step"][0].weights
        y_step = outs["step"]
        # Reference lengths: ~0.05-0.3 s per repeat.
        m_grid = max(60, int((1e6 if q else 4e6) / (n * n)))
        m_ginv = max(8, m_grid // 40)
        m_py = 5_000 if q else 20_000
        # Each reference must compute what Rust computed (checked here), then it is timed.
        np.testing.assert_allclose(NumpyRelayGrid(w).apply(u[:m_grid]), y_step[:m_grid], atol=1e-9)
        np.testing.assert_allclose(PyStaircase(w).apply(u[:m_py]), y_step[:m_py], atol=1e-9)
        m_nb = m if _compiled.AVAILABLE else 0
        if _compiled.AVAILABLE:
            for exact in (True, False):
                y_nb = _compiled.RelayPlane(w, U_MIN, U_MAX, exact).apply(u)
                np.testing.assert_allclose(y_nb, y_step, atol=1e-9)
        hs = pms.Preisach(w, U_MIN, U_MAX, interpolation="step").inverse()
        np.testing.assert_allclose(
            PyStaircase(w).inverse(y_step[:m_py]), hs.apply(y_step[:m_py]), atol=1e-9
        )
        box = {}

        def ref(method, x, cls, box=box, w=w):
            return Case(
                lambda: getattr(box["ref"], method)(x),
                len(x),
                lambda: box.__setitem__("ref", cls(w)),
            )

        cases = []
        for mode in ("step", "linear"):
            H, Hi = ops[mode]
            y = outs[mode]
            cases += [
                Case(lambda H=H: H.apply(u), m, H.reset),
                Case(lambda Hi=Hi, y=y: Hi.apply(y), m, Hi.reset),
            ]
        cases += [
            ref("apply", u[:m_grid], NumpyRelayGrid),
            ref("apply", u[:m_py], PyStaircase),
            ref("inverse", y_step[:m_ginv], NumpyRelayGrid),
            ref("inverse", y_step[:m_py], PyStaircase),
        ]
        if m_nb:
            for exact in (True, False):
                cases.append(
                    Case(
                        lambda box=box, exact=exact: box[exact].apply(u),
                        m,
                        lambda box=box, exact=exact, w=w: box.__setitem__(
                            exact, _compiled.RelayPlane(w, U_MIN, U_MAX, exact)
                        ),
                    )
                )
        timed = interleaved(cases, reps)
        s_fwd, s_inv, l_fwd, l_inv, g_fwd, p_fwd, g_inv, p_inv = timed[:8]
        nb_refs = (
            [("numba relay plane", timed[8]), ("numba plane, incremental Σ", timed[9])]
            if m_nb
            else []
        )
        for idx, s, lin, refs in (
            (0, s_fwd, l_fwd, (g_fwd, p_fwd)),
            (1, s_inv, l_inv, (g_inv, p_inv)),
        ):
            (fwd_all if idx == 0 else inv_all).extend([s, lin])
            limit = 30.0 if idx == 0 else 200.0
            tgt = f"<= {limit:.0f} ns"
            ok_n = best(s) <= limit
            if idx == 0 and n == 100:
                tgt += ", >= 300x grid"
                ok_n = ok_n and best(refs[0]) / best(s) >= 300
            op = "Γ⁻¹" if idx else "Γ"
            add(
                "preisach",
                f"{op} N={n} step",
                "ns/step",
                s,
                [("numpy grid", refs[0]), ("py staircase", refs[1])]
                + (nb_refs if idx == 0 else []),
                tgt,
                ok_n,
                note=(_compiled.SKIPPED if idx == 0 and not m_nb else ""),
            )
            add(
                "preisach",
                f"{op} N={n} linear",
                "ns/step",
                lin,
                target=tgt.split(",")[0],
                ok=best(lin) <= limit,
            )
    for label, st in (("forward", fwd_all), ("inverse", inv_all)):
        meds = [x.med for x in st]
        cpus = [x.cpu for x in st]
        print(
            f"  flatness in N ({label}): max/min of the medians {max(meds) / min(meds):.2f} "
            f"(CPU time {max(cpus) / min(cpus):.2f})",
            flush=True,
        )


def bench_lti(q: bool, fx: dict) -> None:
    header("LTI steppers vs scipy / numba (ns/sample; same coefficients, same input)")
    m = 200_000 if q else 1_000_000
    reps = 5 if q else 9
    # The SOS rows take ~6 ms a repeat, and pms and sosfilt differ by only 1.1-1.8x there
    # (both at the latency of one section's recursion for few sections): 9 repeats left a
    # median that moved ±10 % between rows of the same computation on a loaded machine (the
    # fixture's 3- and 5-section rows missed while the 3- and 5-section rows met). 25 cost
    # ~2 s more.
    sos_reps = 9 if q else 25
    x = np.random.default_rng(1).standard_normal(m)
    filters = [
        (f"SosFilter {k} section{'s' * (k > 1)}", signal.butter(2 * k, 0.1, output="sos"))
        for k in range(1, 13)
    ]
    filters += [
        (f"SosFilter F ({len(fx['prefilter'])} sec, fixture)", fx["prefilter"]),
        (f"SosFilter Ĝ⁻¹F ({len(fx['inverse_filter'])} sec, fixture)", fx["inverse_filter"]),
    ]
    for label, sos in filters:
        f = pms.SosFilter(sos)
        np.testing.assert_allclose(
            f.copy().apply(x[:10_000]), signal.sosfilt(sos, x[:10_000]), rtol=1e-9, atol=1e-12
        )
        rust, ref = interleaved(
            [
                Case(lambda f=f: f.apply(x), m, f.reset),
                Case(lambda sos=sos: signal.sosfilt(sos, x), m),
            ],
            sos_reps,
        )
        add(
            "lti",
            label,
            "ns/sample",
            rust,
            [("scipy sosfilt", ref)],
            ">= 1.1x sosfilt",
            best(ref) >= 1.1 * best(rust),
        )
    _compiled.warm_up()
    a, b, c, d = fx["plant"]
    m_ref = 20_000 if q else 100_000
    for order, extra in ((10, False), (14, True)):
        g = modal_plant(extra, fx["fs"])
        # the dense ZOH of the same plant (block-triangular realisation): the fixture's at 10
        A, B, C, D = (a, b, c, d) if not extra else plant_dense_zoh(True, fx["fs"])
        ss = pms.StateSpaceFilter(A, B, C, D)
        ym = g.copy().apply(x[:100_000])
        yd = ss.copy().apply(x[:100_000])
        np.testing.assert_allclose(ym, yd, rtol=0, atol=1e-9 * np.abs(yd).max())
        nb_ok = _compiled.AVAILABLE
        if nb_ok:
            np.testing.assert_allclose(
                _compiled.SSLoop(A, B, C, D).apply(x[:100_000]), yd, rtol=0, atol=1e-12
            )
        num, den = signal.ss2tf(A, B, C, D)
        # lfilter's one polynomial cannot hold the creep poles: the rounded denominator has a
        # root outside the unit circle and the output diverges (checked below); timed for speed.
        rho = float(np.abs(np.roots(den)).max())
        box = {}
        cases = [
            Case(lambda g=g: g.apply(x), m, g.reset),
            Case(lambda ss=ss: ss.apply(x), m, ss.reset),
            Case(lambda num=num, den=den: signal.lfilter(num[0], den, x), m),
            Case(lambda A=A, B=B, C=C, D=D: signal.dlsim((A, B, C, D, 1.0 / FS), x[:m_ref]), m_ref),
        ]
        if nb_ok:
            cases.append(
                Case(
                    lambda box=box: box["nb"].apply(x),
                    m,
                    lambda box=box, A=A, B=B, C=C, D=D: box.__setitem__(
                        "nb", _compiled.SSLoop(A, B, C, D)
                    ),
                )
            )
        # all 9 repeats at order 14 too (4 left its 1.2x verdict to the spread: ~5 s more)
        timed = interleaved(cases, reps)
        t_modal, t_dense, t_lf, t_dl = timed[:4]
        nb = [("numba SS loop", timed[4])] if nb_ok else []
        lf_note = f"lfilter: tf of G, max |root| {rho:.4f} (diverges; speed only)"
        need = 1.0 if order == 10 else 1.2
        add(
            "lti",
            f"plant stepper ModalFilter, order {order}",
            "ns/sample",
            t_modal,
            [("lfilter on tf(G)", t_lf)] + nb + [("scipy dlsim", t_dl)],
            f">= {need:.1f}x lfilter",
            best(t_lf) >= need * best(t_modal),
            note=lf_note + ("" if nb_ok else "; " + _compiled.SKIPPED),
        )
        add(
            "lti",
            f"StateSpaceFilter (dense), order {order}",
            "ns/sample",
            t_dense,
            [("lfilter on tf(G)", t_lf)] + nb,
            note="the general dense stepper on the same system",
        )


def bench_loop(q: bool, fx_step: dict, fx_lin: dict) -> None:
    header("Closed loop: plant (Γ N=50 + order-10 G) + composite controller (F, Ĝ⁻¹F, Γ̂⁻¹, K)")
    m = 200_000 if q else 1_000_000
    m_py = 4_000 if q else 20_000
    reps = 3 if q else 5
    r = square_reference(m)
    noise = 0.01 * np.random.default_rng(2).standard_normal(m)
    # The pure-Python loop computes the same thing: checked equal before timing.
    plant, ctl = rust_loop(fx_step)
    y, u, _ = pms.closed_loop(plant, ctl, r[:m_py], noise[:m_py], preview=3)
    yp, up = PyLoop(fx_step).run(r[:m_py], noise[:m_py], preview=3)
    dev = max(np.abs(yp - y).max(), np.abs(up - u).max())
    assert dev <= 1e-9, f"pure-Python loop deviates from Rust by {dev}"
    box = {}
    cases = []
    for label, fx, modal in (
        ("step", fx_step, False),
        ("linear", fx_lin, False),
        ("linear, modal G", fx_lin, True),
    ):
        p0, c0 = rust_loop(fx, modal=modal)
        cases.append(
            Case(
                lambda label=label: pms.closed_loop(*box[label], r, noise, preview=3),
                m,
                lambda p0=p0, c0=c0, label=label: box.__setitem__(label, (p0.copy(), c0.copy())),
            )
        )
    cases.append(
        Case(
            lambda: box["py"].run(r[:m_py], noise[:m_py], preview=3),
            m_py,
            lambda: box.__setitem__("py", PyLoop(fx_step)),
        )
    )
    step_ns, lin_ns, mod_ns, py_ns = interleaved(cases, reps)
    py_tp = throughput(py_ns)
    for label, ns in (("step", step_ns), ("linear", lin_ns), ("linear, modal G", mod_ns)):
        tp = throughput(ns)
        modal = "modal" in label
        add(
            "loop",
            f"closed loop, Γ {label}",
            "steps/s",
            tp,
            [("pure-Python loop", py_tp)] if label == "step" else [],
            ">= 12e6 steps/s" if modal else ">= 2e6 steps/s",
            best(tp) >= (12e6 if modal else 2e6),
            lower_is_better=False,
            note=(
                f"max |Δ| vs Python {dev:.1e}"
                if label == "step"
                else "G as PMSModel.discrete_plant builds it"
                if modal
                else "dense G (the fixture's ZOH matrices)"
            ),
        )
        if modal:
            continue
        rt = Stats(tp.med / FS, tp.lo / FS, tp.hi / FS, tp.n, tp.cpu and tp.cpu / FS)
        add(
            "loop",
            f"real-time factor @20 kHz, {label}",
            "x",
            rt,
            target=">= 100x",
            ok=best(rt) >= 100,
        )
    add("loop", "pure-Python loop (step)", "steps/s", py_tp, note=f"{m_py} steps per repeat")


def _cargo() -> str | None:
    return shutil.which("cargo") or (
        str(Path.home() / ".cargo/bin/cargo")
        if (Path.home() / ".cargo/bin/cargo").exists()
        else None
    )


def bench_latency(q: bool, fx_lin: dict) -> None:
    header("Composite step latency (Rust, 10⁶ individually timed steps, Γ linear N=50)")
    cargo = _cargo()
    if cargo is None:
        add("latency", "composite step", "ns", None, note="cargo not found: not measured")
        return
    t0 = time.perf_counter()
    build = subprocess.run(
        [cargo, "build", "--release", "-q", "-p", "pms-core", "--example", "latency"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    if build.returncode != 0:
        add(
            "latency",
            "composite step",
            "ns",
            None,
            note="cargo build failed: " + build.stderr.strip().splitlines()[-1],
        )
        return
    print(f"  (example built / up to date in {time.perf_counter() - t0:.1f} s)")
    exe = ROOT / "target" / "release" / "examples" / "latency"
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "fixture.txt")
        write_fixture(fx_lin, path)
        runs = []
        for _ in range(3 if q else 5):
            out = subprocess.run(
                [str(exe), path, "1000000"], capture_output=True, text=True, check=True
            ).stdout
            line = next(ln for ln in out.splitlines() if ln.startswith("latency_ns"))
            runs.append({k: float(v) for k, v in (t.split("=") for t in line.split()[1:])})
    get = lambda k: Stats.of([r[k] for r in runs])
    timer = get("timer_p50").med
    note = f"over {len(runs)} runs; includes the timer ({timer:.0f} ns)"
    add("latency", "composite step p50", "ns", get("p50"), note=note)
    add("latency", "composite step p99", "ns", get("p99"))
    p999 = get("p99.9")
    add("latency", "composite step p99.9", "ns", p999, target="<= 500 ns", ok=p999.med <= 500)
    add(
        "latency",
        "composite step max",
        "ns",
        get("max"),
        note="max: OS preemption on a shared machine dominates",
    )


def _sweep_run(p):
    """One robustness run of the sweep benchmark: perturbed bench, nominal controller."""
    fx, m, scale, gain = p
    plant, ctl = rust_loop(fx, weight_scale=scale, gain_scale=gain)
    r = square_reference(m)
    y, _, r_f = pms.closed_loop(plant, ctl, r, preview=3)
    return float(np.sqrt(np.mean((r_f - y)[m // 2 :] ** 2)))


def _probe(_):
    """GIL-free C work (hashlib releases the GIL on large buffers): what the cores give now."""
    hashlib.sha256(_PROBE_DATA).digest()


_PROBE_DATA = b"\x5a" * 20_000_000


def bench_sweep(q: bool, fx_lin: dict) -> None:
    cores = os.cpu_count() or 1
    header(f"pms.sweep of closed loops: 1 thread vs {cores} (this machine's cores)")
    m = 300_000 if q else 1_000_000
    n_runs = 2 * cores if q else 4 * cores
    reps = 3 if q else 5
    rng = np.random.default_rng(3)
    params = [
        (fx_lin, m, float(s), float(g))
        for s, g in zip(rng.uniform(0.9, 1.1, n_runs), rng.uniform(0.95, 1.05, n_runs))
    ]
    serial = [_sweep_run(p) for p in params[:2]]  # warm-up (and a check below)
    times = {key: [] for key in ("s1", "sn", "p1", "pn")}
    for _ in range(reps):
        # Interleaved: the probe shows how many cores the machine actually gives right now.
        for workers, s_key, p_key in ((1, "s1", "p1"), (cores, "sn", "pn")):
            with ThreadPoolExecutor(workers) as ex:
                t0 = time.perf_counter()
                res = pms.sweep(_sweep_run, params, executor=ex)
                times[s_key].append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                list(ex.map(_probe, range(2 * cores)))
                times[p_key].append(time.perf_counter() - t0)
            assert res[:2] == serial
    t = {k: np.array(v) for k, v in times.items()}
    speed = Stats.of(t["s1"] / t["sn"])
    probe = Stats.of(t["p1"] / t["pn"])
    add("sweep", f"{n_runs} runs x {m} steps, 1 thread", "s", Stats.of(t["s1"]))
    add("sweep", f"{n_runs} runs x {m} steps, {cores} threads", "s", Stats.of(t["sn"]))
    add(
        "sweep",
        f"thread speed-up ({cores} cores)",
        "x",
        speed,
        target=">= 1.7x",
        ok=speed.med >= 1.7,
        note="per repeat t1/tN",
    )
    add(
        "sweep",
        "same, GIL-free C probe (sha256)",
        "x",
        probe,
        note="what the cores allowed at that moment: the sweep cannot beat it",
    )


def bench_design(q: bool) -> None:
    header("Design and reproduction (end to end)")
    synthesis = getattr(pms, "synthesis", None)
    if synthesis is None:
        try:
            from pms import synthesis  # noqa: PLW0621
        except ImportError:
            synthesis = None
    model_cls = getattr(pms, "PMSModel", None)
    if synthesis is not None and hasattr(synthesis, "design_feedback") and model_cls is not None:
        model = model_cls.paper()
        ts = []
        for _ in range(1 if q else 3):
            t0 = time.perf_counter()
            synthesis.design_feedback(model)
            ts.append(time.perf_counter() - t0)
            if ts[-1] > 60:
                break
        add(
            "design",
            "piezo D-K design (design_feedback)",
            "s",
            Stats.of(ts),
            note="PMSModel.paper(), default options",
        )
    else:
        add("design", "piezo D-K design", "s", None, note="not available yet")
    exe = shutil.which("pms", path=os.path.dirname(sys.executable)) or shutil.which("pms")
    try:
        from pms import cli

        parser = cli.build_parser()
        commands = next(a for a in parser._actions if a.dest == "command").choices or {}
        has_reproduce = "reproduce" in commands
    except Exception:  # noqa: BLE001 - any failure: the command is not usable yet
        has_reproduce = False
    if not has_reproduce or exe is None:
        add("design", "pms reproduce", "s", None, note="not available yet")
        return
    args = ["--no-figures", "--duration-scale", "0.25", "--method", "mixsyn"] if q else []
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        try:
            run = subprocess.run(
                [exe, "reproduce", "--out", tmp, *args],
                capture_output=True,
                text=True,
                cwd=tmp,
                check=False,
                timeout=3600,
            )
        except subprocess.TimeoutExpired:
            add("design", "pms reproduce", "s", None, note="did not finish within an hour")
            return
        dt = time.perf_counter() - t0
    if run.returncode != 0:
        tail = (run.stderr.strip().splitlines() or ["?"])[-1]
        add("design", "pms reproduce", "s", None, note=f"failed ({run.returncode}): {tail}")
        return
    add(
        "design",
        "pms reproduce" + (" " + " ".join(args) if args else ""),
        "s",
        Stats.of([dt]),
        note="one run, end to end (a new process)",
    )


# --------------------------------------------------------------------------------- main
SECTIONS = ("preisach", "lti", "loop", "latency", "sweep", "design")


def machine() -> dict:
    info = {
        "date_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
        "host": platform.node(),
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "load_avg": os.getloadavg() if hasattr(os, "getloadavg") else None,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "pms": pms.__version__,
        "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"),
        "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
    }
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                info["cpu"] = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return info


def markdown(meta: dict, rows: list[Row]) -> str:
    load = ", ".join(f"{x:.1f}" for x in meta["load_avg"] or [])
    intro = (
        f"Measured {meta['date_utc']} UTC on {meta['cpu']} ({meta['cores']} cores, load average "
        f"{load} at the start), Python {meta['python']}, numpy {meta['numpy']}, scipy "
        f"{meta['scipy']}{' (quick run)' if meta.get('quick') else ''}. "
        "Values: median [min-max] over repeats."
    )
    out = [
        intro,
        "",
        "| measurement | pms: median [min-max] | pms: CPU time | unit | reference: median (pms ×) "
        + "| target |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        value = r.stats.text() if r.stats else "—"
        refs = "; ".join(
            f"{x.name}: {_num(x.stats.med)} (**{_num(x.ratio)}×**"
            + (f", CPU {_num(x.cpu_ratio)}×)" if x.cpu_ratio else ")")
            for x in r.refs
        )
        verdict = {True: " ✔", False: " ✘", None: ""}[r.ok]
        tgt = (r.target + verdict) if r.target else ""
        name = r.name + (f" ({r.note})" if r.note else "")
        cpu = _num(r.stats.cpu) if r.stats and r.stats.cpu else ""
        out.append(f"| {name} | {value} | {cpu} | {r.unit} | {refs} | {tgt} |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs (under two minutes)")
    ap.add_argument("--json", metavar="FILE", help="write all rows and the machine as JSON")
    ap.add_argument("--markdown", metavar="FILE", help="write the table as Markdown")
    ap.add_argument("--only", nargs="+", choices=SECTIONS, help="run only these sections")
    args = ap.parse_args(argv)
    meta = machine()
    meta["quick"] = args.quick
    print(
        f"pms benchmark suite {'(quick) ' if args.quick else ''}- {meta['date_utc']} UTC, "
        f"{meta['cpu']}, {meta['cores']} cores, load {meta['load_avg']}"
    )
    print(
        f"python {meta['python']}, numpy {meta['numpy']}, scipy {meta['scipy']}, "
        f"OPENBLAS_CORETYPE={meta['OPENBLAS_CORETYPE']}; values: median [min-max]"
    )
    t_start = time.perf_counter()
    want = set(args.only or SECTIONS)
    fx_step = loop_fixture(50, "step")
    fx_lin = loop_fixture(50, "linear")
    if "preisach" in want:
        bench_preisach(args.quick)
    if "lti" in want:
        bench_lti(args.quick, fx_lin)
    if "loop" in want:
        bench_loop(args.quick, fx_step, fx_lin)
    if "latency" in want:
        bench_latency(args.quick, fx_lin)
    if "sweep" in want:
        bench_sweep(args.quick, fx_lin)
    if "design" in want:
        bench_design(args.quick)
    meta["elapsed_s"] = time.perf_counter() - t_start
    meta["load_avg_end"] = os.getloadavg() if hasattr(os, "getloadavg") else None
    missed = [r.name for r in ROWS if r.ok is False]
    print(
        f"\n{sum(r.ok is True for r in ROWS)} targets met, {len(missed)} missed"
        f"{': ' + ', '.join(missed) if missed else ''}; {meta['elapsed_s']:.0f} s, "
        f"load at the end {meta['load_avg_end']}"
    )
    if args.json:
        Path(args.json).write_text(
            json.dumps({"machine": meta, "rows": [asdict(r) for r in ROWS]}, indent=1)
        )
    if args.markdown:
        Path(args.markdown).write_text(markdown(meta, ROWS))
    return 0


if __name__ == "__main__":
    sys.exit(main())
