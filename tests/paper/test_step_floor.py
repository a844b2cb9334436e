"""The floor a bench's output step sets under the scored error (pms.paper.reproduce.step_floor)."""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
from pms import benches
from pms.paper.reproduce import step_floor, targets

FS = 20000.0


def _run(n: int, u: float = 40.0, limits=(-20.0, 120.0)):
    """A stand-in for a ClosedLoopResult: what step_floor reads (e, u, u_limits, settled)."""
    return SimpleNamespace(
        e=np.zeros(n), u=np.full(n, u), u_limits=limits, settled=lambda: slice(n // 2, n)
    )


@pytest.fixture(scope="module")
def bench():
    return benches.named()["two_modes_disturbed"]  # a 0.5 µm step at 60 ms


def test_no_floor_without_a_step_in_the_scored_half(bench):
    n = round(0.1 * FS)
    assert step_floor(benches.named()["delay_1"], _run(n), FS) is None  # no disturbance
    assert step_floor(bench, _run(round(0.5 * FS)), FS) is None  # step before 0.25 s
    assert step_floor(bench, _run(round(0.1 * FS)), FS) is not None
    no_step = dataclasses.replace(
        bench, disturbance=dataclasses.replace(bench.disturbance, step_um=0.0)
    )
    assert step_floor(no_step, _run(n), FS) is None


def test_floor_between_no_headroom_and_the_stage_delay(bench):
    n = round(0.1 * FS)
    k0, window = round(0.06 * FS), (n - n // 2) / FS
    # no headroom: the step stays for the rest of the window
    stuck = step_floor(bench, _run(n, limits=(40.0, 40.0 + 1e-12)), FS)
    assert stuck["floor_rms_um"] == pytest.approx(0.5 * np.sqrt((n - k0) / FS / window), rel=1e-6)
    full = step_floor(bench, _run(n), FS)
    # nothing removes the step before the stage's own delay and ZOH: ≥ 2 samples of it
    assert 0.5 * np.sqrt(2 / FS / window) < full["floor_rms_um"] < stuck["floor_rms_um"]
    # two_modes_disturbed (1.5 samples of delay, modes at 1.8 / 4.2 kHz): measured 0.0500 µm
    # over the sine's 50 ms half; within 10 %
    assert full["floor_rms_um"] == pytest.approx(0.050, rel=0.1)


def test_targets_say_infeasible_only_when_the_floor_leaves_no_room():
    rows = {"composite_ref": {"rms_um": 0.08, "fault": False}}
    hit = targets(rows, "sine600", {"floor_rms_um": 0.06})
    assert hit["target_met"] is False and hit["target_feasible"] is False
    room = targets(rows, "sine600", {"floor_rms_um": 0.01})
    assert room["target_met"] is False and room["target_feasible"] is True
    assert "target_feasible" not in targets(rows, "sine600")
