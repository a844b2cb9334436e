"""Issue 11 on the bench family: the targets, measured as ``pms reproduce`` runs them (each
bench identified from its own recording). Slow: run with ``pytest -m slow``.

Measured on 2026-12-15 (`pms reproduce --out /tmp/r6/rep1` at 11:50 UTC, noise seed 0; D-K on
the paper bench, one H∞ solve on the members), RMS in µm of the scored error on the true y:

    bench            square20 ff / composite   sine600 ff / composite_ref
    paper_like       0.007 / 0.020             0.009 / 0.004
    narrow_density   0.020 / 0.008             0.015 / 0.005
    delay_1          0.020 / 0.009             0.015 / 0.004

Targets: square20 composite ≤ 0.10, sine600 composite_ref ≤ 0.05. The tolerances below are the
measured values with a margin of about 50 % (2× where the value is below 0.01 µm, the LVDT
noise's RMS), so that a 2× regression fails. What misses is in the family report, not asserted
here: on the paper bench the paper's composite (outer loop, paper weights: 0.020 / 0.019) does
not beat the feed-forward alone (0.007 / 0.009); two_modes_disturbed's sine, where the output
step lands in the scored half and alone leaves at least 0.050 µm (the report's floor).
"""

from __future__ import annotations

import pytest
from pms.paper.reproduce import reproduce_family

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def paper_bench():
    return reproduce_family(["paper_like"], figures=False, learning=False).reports["paper_like"]


@pytest.fixture(scope="module")
def members():
    fam = reproduce_family(
        ["narrow_density", "delay_1"], method="mixsyn", figures=False, learning=False, jobs=2
    )
    return fam.reports


def _rms(rep, scenario, controller):
    return rep.row(scenario, controller)["rms_um"]


def test_paper_bench_targets(paper_bench):
    rep = paper_bench
    assert _rms(rep, "sine600", "composite_ref") <= 0.008  # target 0.05; achieved 0.004
    assert _rms(rep, "square20", "composite") <= 0.03  # target 0.10; achieved 0.020
    assert _rms(rep, "square20", "feedforward") <= 0.012  # achieved 0.007
    # achieved 0.009; 0.003 before closed_loop's lead-in, whose start went rail to rail and
    # wiped the Preisach memories of Γ and Γ̂ alike (the smooth start leaves their mismatch)
    assert _rms(rep, "sine600", "feedforward") <= 0.012
    # the reference-aware composites beat feedback alone; the inner one is at the noise floor
    c = _rms(rep, "sine600", "composite_ref")
    assert c < _rms(rep, "sine600", "feedback")
    assert _rms(rep, "sine600", "composite_inner_ref") <= 0.006  # achieved 0.003
    for r in rep.rows:
        assert not r["fault"]
        assert rep.bench["u_min_V"] <= r["u_min_V"] <= r["u_max_V"] <= rep.bench["u_max_V"]


@pytest.mark.parametrize(
    ("name", "square", "sine"),
    [("narrow_density", 0.008, 0.005), ("delay_1", 0.009, 0.004)],
)
def test_members_meet_the_targets(members, name, square, sine):
    """On members unlike the model (a narrow density component; the same with a sample of
    delay) the composite tracks the square to ≤ 0.10 µm and the reference-aware composite
    the sine to ≤ 0.05, both better than feed-forward alone and feedback alone."""
    rep = members[name]
    sq = _rms(rep, "square20", "composite")
    sn = _rms(rep, "sine600", "composite_ref")
    assert sq <= 2 * square
    assert sn <= 2 * sine
    for scenario, c in (("square20", sq), ("sine600", sn)):
        assert c < _rms(rep, scenario, "feedforward")
        assert c < _rms(rep, scenario, "feedback")
    for r in rep.rows:
        assert not r["fault"]
        assert rep.bench["u_min_V"] <= r["u_min_V"] <= r["u_max_V"] <= rep.bench["u_max_V"]


@pytest.fixture(scope="module")
def disturbed():
    fam = reproduce_family(["two_modes_disturbed"], method="mixsyn", figures=False, learning=False)
    return fam.reports["two_modes_disturbed"]


def test_identified_tones_are_rejected_by_every_composite(disturbed):
    """two_modes_disturbed (0.2 µm at 120 Hz, 0.05 µm at 73 Hz, a 0.5 µm step): every
    composite gets a resonant term at each identified tone; in the paper's outer loop they run
    as the inner feedback path R (into Γ̂⁻¹'s target) beside K in volts, and on the square
    the two outer composites run the internal-model channel (the step). Square RMS(F r − y),
    µm (noise seed 0): outer composite 0.188 → 0.034 (tones through R) → 0.019 (and the
    channel), composite_ref 0.237 → 0.039 → 0.023; inner 0.022 / inner_ref 0.017. Bounds:
    1.5× the measured value; the issue's target is 0.10."""
    rep = disturbed
    for name in ("composite", "composite_ref", "composite_inner", "composite_inner_ref"):
        info = rep.designs[f"square20/{name}"]
        assert sorted(round(f) for f in info["tones_rejected_hz"]) == [73, 120]
        assert max(info["S_at_tones_after"]) < 0.1
        # the outer loop runs them as its inner feedback path, the inner variant in its K
        assert info["inner_feedback"] == (not name.startswith("composite_inner"))
    for name in ("composite", "composite_ref"):
        assert rep.designs[f"square20/{name}"]["observer"]
    assert _rms(rep, "square20", "composite") <= 0.03  # measured 0.019
    assert _rms(rep, "square20", "composite_ref") <= 0.035  # measured 0.023
    assert _rms(rep, "square20", "composite_inner") <= 0.035  # measured 0.022
    assert _rms(rep, "square20", "composite_inner_ref") <= 0.026  # measured 0.017
    for scenario, name in (("square20", "composite"), ("sine600", "composite_ref")):
        c = _rms(rep, scenario, name)
        assert c < _rms(rep, scenario, "feedforward")
        assert c < _rms(rep, scenario, "feedback")
    # the sine misses the 0.05 target: the 0.5 µm step at 60 ms lands in the scored half, and
    # no causal controller leaves less than the floor from it alone (measured 0.0500 µm); no
    # controller row is below it, and composite_ref (measured 0.089) is held within 1.3×
    floor = rep.floors["sine600"]["floor_rms_um"]
    assert floor == pytest.approx(0.050, rel=0.1)
    assert "square20" not in rep.floors  # its step is long past when the scoring starts
    assert all(r["rms_um"] >= floor for r in rep.rows if r["scenario"] == "sine600")
    assert _rms(rep, "sine600", "composite_ref") <= 0.116
    for r in rep.rows:
        assert not r["fault"]
        assert rep.bench["u_min_V"] <= r["u_min_V"] <= r["u_max_V"] <= rep.bench["u_max_V"]
