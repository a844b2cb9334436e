"""µ upper bound: known answers, invariances, SLICOT AB13MD as the reference, bad input."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pms.synthesis import mu_upper_bound
from slycot import ab13md


def _rand(rng, nw, p, q):
    return rng.normal(size=(nw, p, q)) + 1j * rng.normal(size=(nw, p, q))


@pytest.mark.parametrize(
    "blocks",
    [
        [(1, 1), (1, 1)],
        [(2, 2), (1, 1)],
        [(1, 1), (1, 1), (1, 1)],
        [(2, 2), (1, 1), (2, 2)],
        [(1, 1)] * 5,
        [(1, 1), (2, 2), (1, 1), (1, 1)],
        [(3, 3), (2, 2)],
    ],
)
def test_within_one_percent_of_ab13md(blocks):
    rng = np.random.default_rng(sum(r * 7 + c for r, c in blocks))
    n = sum(r for r, _ in blocks)
    M = _rand(rng, 12, n, n)
    mu, d = mu_upper_bound(M, blocks)
    nblock = np.array([r for r, _ in blocks])
    ref = np.array([ab13md(M[k], nblock, np.full(len(blocks), 2))[0] for k in range(len(M))])
    assert np.all(np.abs(mu / ref - 1) < 0.01)
    # the scales really achieve the bound: σ̄(D M D⁻¹) = µ
    dl = np.concatenate([np.full(c, 1.0) * d[:, [i]] for i, (_, c) in enumerate(blocks)], 1)
    dr = np.concatenate([np.full(r, 1.0) * d[:, [i]] for i, (r, _) in enumerate(blocks)], 1)
    S = dl[:, :, None] * M / dr[:, None, :]
    np.testing.assert_allclose(np.linalg.norm(S, 2, axis=(1, 2)), mu, rtol=1e-9)
    assert np.allclose(d[:, -1], 1.0)


def test_non_square_blocks_match_zero_padding():
    """A (rows × cols) block equals a square block on M padded with zero rows/columns."""
    rng = np.random.default_rng(3)
    blocks = [(1, 1), (3, 2)]  # the piezo structure: M is 3 × 4
    M = _rand(rng, 10, 3, 4)
    mu, _ = mu_upper_bound(M, blocks)
    Mp = np.zeros((10, 4, 4), complex)
    Mp[:, :3, :] = M  # one zero row makes the 3 × 2 block square (3 × 3)
    ref = np.array([ab13md(Mp[k], np.array([1, 3]), np.array([2, 2]))[0] for k in range(10)])
    np.testing.assert_allclose(mu, ref, rtol=0.01)


def test_single_full_block_is_sigma_max():
    rng = np.random.default_rng(0)
    M = _rand(rng, 5, 3, 4)
    mu, d = mu_upper_bound(M, [(4, 3)])
    np.testing.assert_allclose(mu, np.linalg.norm(M, 2, axis=(1, 2)), rtol=1e-12)
    assert d.shape == (5, 1)


def test_diagonal_matrix_scalar_blocks_is_max_abs():
    rng = np.random.default_rng(1)
    diag = rng.normal(size=(6, 4)) + 1j * rng.normal(size=(6, 4))
    M = np.zeros((6, 4, 4), complex)
    M[:, range(4), range(4)] = diag
    mu, _ = mu_upper_bound(M, [(1, 1)] * 4)
    np.testing.assert_allclose(mu, np.abs(diag).max(1), rtol=1e-9)


def test_rank_one_scalar_blocks():
    """For M = a bᴴ and scalar blocks, µ = Σ |a_i b_i| (and the D bound is exact)."""
    rng = np.random.default_rng(2)
    for nb in (2, 3, 4):
        a = rng.normal(size=nb) + 1j * rng.normal(size=nb)
        b = rng.normal(size=nb) + 1j * rng.normal(size=nb)
        M = np.outer(a, b.conj())[None]
        mu, _ = mu_upper_bound(M, [(1, 1)] * nb)
        np.testing.assert_allclose(mu[0], np.sum(np.abs(a * b)), rtol=1e-3)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31 - 1), st.lists(st.floats(-3, 3), min_size=3, max_size=3))
def test_diagonal_scaling_invariance(seed, logs):
    rng = np.random.default_rng(seed)
    blocks = [(1, 1), (2, 2), (1, 1)]
    M = _rand(rng, 3, 4, 4)
    dvec = np.exp(np.repeat(logs, [1, 2, 1]))
    Ms = dvec[None, :, None] * M / dvec[None, None, :]
    np.testing.assert_allclose(
        mu_upper_bound(Ms, blocks)[0], mu_upper_bound(M, blocks)[0], rtol=1e-4
    )


def test_lower_bounds_hold():
    """µ ≥ spectral radius (Δ = δI is allowed) and ≤ σ̄."""
    rng = np.random.default_rng(5)
    M = _rand(rng, 20, 4, 4)
    mu, _ = mu_upper_bound(M, [(1, 1), (2, 2), (1, 1)])
    rho = np.max(np.abs(np.linalg.eigvals(M)), axis=1)
    assert np.all(mu >= rho * (1 - 1e-9))
    assert np.all(mu <= np.linalg.norm(M, 2, axis=(1, 2)) * (1 + 1e-9))


def test_bad_input():
    M = np.ones((3, 2, 2), complex)
    with pytest.raises(ValueError, match="shape"):
        mu_upper_bound(np.ones((2, 2)), [(1, 1), (1, 1)])
    with pytest.raises(ValueError, match="no frequencies"):
        mu_upper_bound(np.ones((0, 2, 2)), [(1, 1), (1, 1)])
    with pytest.raises(ValueError, match="non-finite"):
        bad = M.copy()
        bad[1, 0, 0] = np.nan
        mu_upper_bound(bad, [(1, 1), (1, 1)])
    with pytest.raises(ValueError, match="do not fit"):
        mu_upper_bound(M, [(2, 2), (1, 1)])
    with pytest.raises(ValueError, match="positive"):
        mu_upper_bound(M, [(0, 1), (2, 1)])
    with pytest.raises(ValueError, match="empty"):
        mu_upper_bound(M, [])


def test_decoupled_blocks_do_not_break_the_three_block_search():
    """Only block 1 → block 3 and block 2 → block 3 couplings, 1e8–1e11 in size: the optimal
    scales run off to ±∞ (true µ = 0), and BFGS's line search probed log-scales where e^x
    overflowed, so the SVD did not converge (LinAlgError in the structure polish of the
    identified two_modes_disturbed 20 Hz design). The log-scales are clipped at ±30: the bound
    is then tiny next to σ̄ (measured 0.080 against 8.6e11)."""
    M = np.zeros((1, 4, 5), complex)
    M[0, 0, 2:] = [4.81e11, 5.50e11j, -4.46e11]
    M[0, 1, 2:] = [1.42e8j, 4.68e8, 3.80e8]
    mu, d = mu_upper_bound(M, [(1, 1), (1, 1), (3, 2)])
    assert np.all(np.isfinite(d)) and np.all(d > 0)
    assert mu[0] < 1e-10 * np.linalg.norm(M[0], 2)
