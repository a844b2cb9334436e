"""The density basis of the identified Γ̂ (pms.identify.density) and the slowed operating record."""

from __future__ import annotations

import numpy as np
import pms
import pytest
from pms.identify import signals
from pms.identify.density import DensityBasis, width_knots

U_MIN, U_MAX = -20.0, 120.0


@pytest.fixture(scope="module")
def basis():
    return DensityBasis.make(60, U_MIN, U_MAX)


def _wander(n=3000, seed=3):
    rng = np.random.default_rng(seed)
    u = np.cumsum(rng.standard_normal(n)) * 2.0 + 50.0
    return np.clip(u, U_MIN, U_MAX)


def test_columns_are_the_operator_of_the_coefficients(basis):
    """Γ(θ, c) from a fresh state is c + columns(u) @ θ, to rounding."""
    rng = np.random.default_rng(0)
    theta = rng.uniform(0.0, 1.0, basis.size)
    u = _wander()
    H = basis.operator(theta, offset=0.7)
    got = 0.7 + basis.columns(u) @ theta
    np.testing.assert_allclose(H.apply(u), got, rtol=0, atol=1e-10 * np.abs(got).max())


def test_weights_are_non_negative_lower_triangular_and_fine_near_the_diagonal(basis):
    rng = np.random.default_rng(1)
    w = basis.weights(rng.uniform(0.0, 1.0, basis.size))
    assert w.shape == (60, 60)
    assert np.all(w >= 0) and np.all(np.triu(w, 1) == 0)
    # the diagonal cells have their own coefficients: one of them alone touches only them
    k = int(np.flatnonzero(basis.kind == 0)[3])
    e = np.zeros(basis.size)
    e[k] = 1.0
    wk = basis.weights(e)
    assert np.count_nonzero(wk - np.diag(np.diag(wk))) == 0 and np.diag(wk).sum() > 0
    knots = width_knots(200)
    assert list(knots[:4]) == [1.0, 2.0, 3.0, 4.0] and knots[-1] == 199.0
    assert basis.size < 60 * 61 // 2 / 3  # far fewer coefficients than cells


def test_a_constant_density_is_in_the_span(basis):
    """θ = 1 everywhere is the uniform density: each off-diagonal cell holds h², a diagonal
    cell h²/2 (hats sum to one in both directions)."""
    w = basis.weights(np.ones(basis.size))
    h = (U_MAX - U_MIN) / 60
    i, j = np.tril_indices(60)
    expect = np.where(i == j, 0.5, 1.0) * h * h
    np.testing.assert_allclose(w[i, j], expect, rtol=1e-12)


def test_penalty_takes_differences_between_neighbours(basis):
    L = basis.penalty()
    assert L.shape[1] == basis.size and L.shape[0] > basis.size
    np.testing.assert_allclose(L @ np.ones(basis.size), 0.0, atol=1e-12)
    assert np.all(np.sum(L != 0, axis=1) == 2)


def test_bad_grid_is_refused():
    with pytest.raises(ValueError, match="at least 8 cells"):
        DensityBasis.make(4, U_MIN, U_MAX)


def test_stretched_record_gives_the_same_hysteresis_output():
    """A rate-independent Γ on the slowed copy outputs, at every factor-th sample, exactly what
    it outputs on the original."""
    e = signals.operating(20000.0, u_min=U_MIN, u_max=U_MAX, periods=2, seed=3)
    head = e.u[:6000]
    from dataclasses import replace

    s = signals.stretched(replace(e, u=head), 7)
    assert s.u.size == (head.size - 1) * 7 + 1
    H = pms.Preisach.gaussian(50, U_MIN, U_MAX, output_span=80.0, width=10.0)
    a, b = H.copy(), H.copy()
    a.reset()
    b.reset()
    np.testing.assert_allclose(b.apply(s.u)[::7], a.apply(head), rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="positive integer"):
        signals.stretched(e, 0)
