"""D-K never accepts a K step worse than the bound it was computed for (issue 13).

The case: the cover synthesis plant of the identified delay_2_mode member (paper weights, creep
in the plant; ``data/delay_2_mode_cover_plant.json``, 19 states). The first D fit (order 2) has
zeros at ±54922j with real part −2e-6; on that scaled plant SB10AD's controllers fail the norm
check down to γ = 440, and the γ-440 controller's scaled closed loop has ‖·‖∞ 11.0 where the
current K gives 1.70 in the same scaling. The old D-K took that step (µ 1.457 after it, 0.874 in
the end); now it is rejected and the D step falls back on a first-order fit (µ 0.908 after it).
"""

from __future__ import annotations

from itertools import pairwise
from pathlib import Path

import numpy as np
import pms
import pytest
from pms.synthesis import dk_iteration

BLOCKS = [(1, 1), (3, 2)]
#: design_feedback's D-K grid for the paper weights (0.01 Hz – 10 kHz, 160 points)
OMEGA = np.logspace(np.log10(2 * np.pi * 0.01), np.log10(2 * np.pi * 1e4), 160)


@pytest.fixture(scope="module")
def plant():
    return pms.load(Path(__file__).parent / "data" / "delay_2_mode_cover_plant.json")


def _dk(P, **kw):
    return dk_iteration(
        P, nmeas=1, ncon=1, blocks=BLOCKS, omega=OMEGA, d_order=2, progress=False, **kw
    )


def test_failed_hinf_step_is_rejected_and_falls_back(plant):
    res = _dk(plant, max_iter=2)
    first, second = res.history[:2]
    assert first["mu_peak"] == pytest.approx(1.701, abs=0.005)
    # the order-2 fit's K step is rejected, with the numbers that say why
    rej = first["rejected"]
    assert rej and rej[0]["step"] == "fit" and rej[0]["d_orders"] == [2]
    assert rej[0]["norm"] > 5 * rej[0]["bound"]  # measured 11.0 against 1.70
    # the accepted step is a lower-order fallback that meets its bound
    assert first["step"].startswith("fallback") and first["d_orders"] == [1]
    assert first["next_norm"] <= first["next_bound"] * 1.02
    # and µ after it is what the bound promised (measured 0.908; the old D-K: 1.457)
    assert second["mu_peak"] <= first["next_bound"] * 1.02
    assert second["mu_peak"] < 0.93


def test_every_accepted_step_meets_its_bound(plant):
    """The whole run: no accepted K step's scaled norm above its bound, every rejection logged
    (measured: best µ 0.805 in 4 iterations; the old D-K ended at 0.874 after 7)."""
    res = _dk(plant, max_iter=8)
    for h in res.history:
        if np.isfinite(h["next_norm"]):
            assert h["next_norm"] <= h["next_bound"] * 1.02
        for r in h["rejected"]:
            assert r["norm"] > r["bound"] * 1.02
    assert res.mu_peak < 0.82
    best = [h["best_mu"] for h in res.history]
    assert all(b1 <= b0 for b0, b1 in pairwise(best))


def test_a_post_processed_k_worse_than_the_last_is_rejected(plant):
    """The µ check: a K whose µ (after ``post``) exceeds the last accepted K's is not accepted,
    not returned, and the D step starts again from the last accepted K at a lower order."""
    calls = []

    def post(K):
        calls.append(K)
        return K if len(calls) == 1 else 3.0 * K  # every K step after the first made worse

    res = _dk(plant, max_iter=4, post=post)
    h = res.history
    assert h[1]["k_rejected"] and "last accepted K" in h[1]["k_rejected"]
    assert h[1]["mu_peak"] > h[0]["mu_peak"]
    assert res.mu_peak == h[0]["mu_peak"]  # the rejected K is never the result
    assert res.K is calls[0]
    # the fallback from the first K's analysis is below the order of the rejected step
    assert max(h[1]["d_orders"], default=0) < max(h[0]["d_orders"])


def test_reject_tol_bad_input(plant):
    with pytest.raises(ValueError, match="reject_tol"):
        _dk(plant, reject_tol=-0.1)
    with pytest.raises(ValueError, match="reject_tol"):
        _dk(plant, reject_tol=float("nan"))


def test_last_resort_is_the_failed_step_with_the_lower_mu():
    """The 600 Hz reference-aware cover plant of the same member (21 states): SB10AD passes the
    norm check for no γ below ≈ 10 here, so every K step of the first D step fails its bound
    (constant D included). The last resort is the failed step whose loop has the lowest µ, taken
    because that µ is below the current K's (measured 2.000 → 1.661; stopping would keep 2.000)."""
    P = pms.load(Path(__file__).parent / "data" / "delay_2_mode_cover_plant_600hz.json")
    w = np.sort(np.append(OMEGA, 2 * np.pi * 600.0 * np.linspace(0.9, 1.1, 21)))
    res = dk_iteration(
        P, nmeas=1, ncon=1, blocks=BLOCKS, omega=w, d_order=2, max_iter=2, progress=False
    )
    first, second = res.history
    assert first["mu_peak"] == pytest.approx(2.000, abs=0.01)
    assert "failed its bound" in first["step"]
    assert all(r["norm"] > r["bound"] * 1.02 for r in first["rejected"])
    chosen = min(first["rejected"], key=lambda r: r["mu"])
    assert second["mu_peak"] == pytest.approx(chosen["mu"], rel=1e-6)
    assert second["mu_peak"] < 0.9 * first["mu_peak"]
