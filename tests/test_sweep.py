"""pms.sweep: the same results, in order, on threads, processes and a serial loop; errors."""

from __future__ import annotations

import multiprocessing
import threading
import time
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pms
import pytest


def robustness_run(p: dict) -> float:
    """One Monte-Carlo run: the composite loop on a bench whose Γ and gain are perturbed,
    with seeded sensor noise; returns the settled RMS tracking error (µm). Module level so a
    process pool can pickle it."""
    n, lo, hi = 20, -20.0, 120.0
    model = pms.Preisach.gaussian(n, lo, hi, output_span=80.0, width=18.5)
    bench = pms.Preisach(model.weights * p["hyst"], lo, hi)
    # G: one lag (strictly proper, 2 kHz) scaled by the gain perturbation.
    a = np.exp(-2 * np.pi * 2000.0 / 20_000.0)
    plant = pms.Plant(bench, pms.StateSpaceFilter([[a]], [[1 - a]], [[p["gain"]]], [[0.0]]), lo, hi)
    # K: an integrator, 5 V/µm per second at 20 kHz (V per µm of error).
    ctl = pms.CompositeController(
        hysteresis_inverse=model.inverse(),
        feedback=pms.StateSpaceFilter([[1.0]], [[1.0]], [[300.0 / 20_000.0]], [[0.0]]),
        u_min=lo,
        u_max=hi,
    )
    m = 4000
    t = np.arange(m) / 20_000.0
    r = 40.0 + 20.0 * np.sin(2 * np.pi * 20.0 * t)
    noise = 0.01 * np.random.default_rng(p["seed"]).standard_normal(m)
    y, _, r_f = pms.closed_loop(plant, ctl, r, noise)
    e = (r_f - y)[m // 2 :]
    return float(np.sqrt(np.mean(e**2)))


PARAMS = [
    {"seed": s, "hyst": h, "gain": g}
    for s, (h, g) in enumerate(
        [(1.0, 1.0), (0.9, 1.05), (1.1, 0.95), (0.95, 0.9), (1.05, 1.1), (1.0, 0.8)]
    )
]


@pytest.fixture(scope="module")
def serial():
    return [robustness_run(p) for p in PARAMS]


def test_runs_differ_so_the_comparison_means_something(serial):
    assert len(set(serial)) == len(serial)
    assert all(np.isfinite(serial)) and max(serial) < 5.0


def test_default_threads_match_serial(serial):
    assert pms.sweep(robustness_run, PARAMS) == serial


def test_thread_pool_matches_serial_and_is_not_shut_down(serial):
    with ThreadPoolExecutor(max_workers=2) as ex:
        assert pms.sweep(robustness_run, PARAMS, executor=ex) == serial
        assert ex.submit(lambda: 7).result() == 7  # the caller's executor is left running


def test_process_pool_matches_serial(serial):
    # spawn: a fresh interpreter per worker, the strictest test of picklability.
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=2, mp_context=ctx) as ex:
        assert pms.sweep(robustness_run, PARAMS, executor=ex) == serial


def _slow_identity(p):
    time.sleep(0.002 * (10 - p))  # later params finish first
    return p * p


def test_results_keep_the_order_of_params():
    with ThreadPoolExecutor(max_workers=4) as ex:
        assert pms.sweep(_slow_identity, range(10), executor=ex) == [p * p for p in range(10)]


class InlineExecutor(Executor):
    """A minimal third-party executor (what a Dask or Ray adapter looks like to pms.sweep)."""

    def submit(self, fn, /, *args, **kwargs):
        f = Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except Exception as exc:  # noqa: BLE001 - handed to the future, as executors do
            f.set_exception(exc)
        return f


def test_any_executor_with_submit(serial):
    assert pms.sweep(robustness_run, PARAMS, executor=InlineExecutor()) == serial


def _fails_on_three(p):
    if p == 3:
        raise ZeroDivisionError("boom")
    return p


@pytest.mark.parametrize("kind", ["threads", "inline", "processes"])
def test_exception_propagates_naming_the_param(kind):
    if kind == "threads":
        ex = ThreadPoolExecutor(2)
    elif kind == "inline":
        ex = InlineExecutor()
    else:
        ex = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
    with ex, pytest.raises(ZeroDivisionError, match="boom") as info:
        pms.sweep(_fails_on_three, [0, 1, 2, 3, 4], executor=ex)
    assert any("params[3] = 3" in note for note in info.value.__notes__)


def test_failure_cancels_what_has_not_started():
    calls = []
    lock = threading.Lock()

    def fn(p):
        with lock:
            calls.append(p)
        time.sleep(0.01)
        if p == 0:
            raise RuntimeError("first run fails")
        return p

    with ThreadPoolExecutor(1) as ex, pytest.raises(RuntimeError):
        pms.sweep(fn, range(50), executor=ex)
    assert len(calls) < 50


def test_progress_callback_and_empty_params():
    seen = []
    out = pms.sweep(abs, [-1, -2, -3], progress=lambda done, total: seen.append((done, total)))
    assert out == [1, 2, 3]
    assert seen == [(1, 3), (2, 3), (3, 3)]
    assert pms.sweep(abs, []) == []


def test_progress_true_prints_to_stderr(capsys):
    pms.sweep(abs, [1, 2], progress=True)
    assert "2/2" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"fn": 3, "params": [1]}, "fn must be callable"),
        ({"fn": abs, "params": 5}, "params must be iterable"),
        ({"fn": abs, "params": "abc"}, "not a str"),
        ({"fn": abs, "params": [1], "executor": object()}, "submit"),
        ({"fn": abs, "params": [1], "progress": 3}, "progress must be"),
    ],
)
def test_bad_input_is_a_value_error_and_runs_nothing(kwargs, message):
    calls = []
    if kwargs["fn"] is abs:
        kwargs["fn"] = lambda p: calls.append(p)
    with pytest.raises(ValueError, match=message):
        pms.sweep(kwargs.pop("fn"), kwargs.pop("params"), **kwargs)
    assert calls == []
