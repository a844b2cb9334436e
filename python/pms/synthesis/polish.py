"""Fixed-order µ polish of a low-order controller (a K step of D-K with the order held).

Reducing a µ-synthesis controller (balanced truncation, frequency-weighted refit) keeps its shape
but not its µ. The polish takes the reduced controller as a start and tunes its poles, zeros and
gain directly: with the D-scales d(ω) of the current loop frozen frequency by frequency (no
rational fit is needed, the controller order does not depend on them), it minimises a smooth
max over the grid (a high power mean) of σ̄(D M(K, jω) D⁻¹), an upper bound of µ; then the
D-scales are recomputed and the step repeated. Every accepted step is checked: the closed loop
must stay stable and the honestly recomputed µ peak must go down.

The controller is parametrised as

    K(s) = g · Π (s² + a_i s + b_i) [· (s + c)] / ((s + p_slow) · Π (s² + α_j s + β_j) [· (s + γ)])

with every a, b, c, α, β, γ = exp(θ) > 0: K stays stable and minimum phase (its zeros and poles
cannot cross into the right half plane), and the slow pole p_slow (the integral action w1 asks
for) is kept as it is.
"""

from __future__ import annotations

import control
import numpy as np
from scipy.optimize import minimize
from scipy.special import logsumexp

from .dk import check_omega, freqresp
from .hinf import as_statespace, controller_statespace, lft_lower
from .mu import _index_maps, check_blocks, mu_upper_bound

__all__ = ["polish_controller", "polish_statespace"]


def _pair_up(roots, tol):
    """Group roots (all with Re < 0) into quadratic factors [a, b] (s² + a s + b) and at most
    one linear factor c (s + c); None if a root is not in the open left half plane."""
    roots = list(roots)
    if any(r.real >= -tol for r in roots):
        return None
    cplx = [r for r in roots if r.imag > tol]
    real = sorted(r.real for r in roots if abs(r.imag) <= tol)
    quads = [[-2 * r.real, abs(r) ** 2] for r in cplx]
    while len(real) >= 2:
        r1, r2 = real.pop(0), real.pop(0)
        quads.append([-(r1 + r2), r1 * r2])
    lin = [-real[0]] if real else []
    return quads, lin


class _Param:
    """θ ↔ K(s) for the factored form in the module docstring."""

    def __init__(self, K):
        tf = control.tf(K)
        num = np.atleast_1d(np.squeeze(np.array(tf.num[0][0], float)))
        den = np.atleast_1d(np.squeeze(np.array(tf.den[0][0], float)))
        num = np.trim_zeros(num, "f")
        poles, zeros = np.roots(den), np.roots(num)
        scale = max(np.max(np.abs(poles)), 1.0)
        slow = poles[np.argmax(poles.real)]
        if abs(slow.imag) > 0 or slow.real >= 0 or slow.real < -1e-3 * scale:
            raise ValueError("the controller has no slow real (integral-action) pole to keep")
        self.p_slow = -float(slow.real)
        rest = np.delete(poles, np.argmax(poles.real))
        tol = 1e-9 * scale
        zp, pp = _pair_up(zeros, tol), _pair_up(rest, tol)
        if zp is None or pp is None:
            raise ValueError("the controller has right-half-plane poles or zeros")
        self.nzq, self.nzl = len(zp[0]), len(zp[1])
        self.npq, self.npl = len(pp[0]), len(pp[1])
        g = num[0] / den[0]
        self.sign = np.sign(g)
        # θ = log of [|g|, zero quadratics (a, b)…, zero linears c…, pole quadratics, pole linears]
        self.theta0 = np.log(
            np.array(
                [abs(g)]
                + [x for q in zp[0] for x in q]
                + list(zp[1])
                + [x for q in pp[0] for x in q]
                + list(pp[1])
            )
        )

    def _split(self, th):
        i = 1
        zq = th[i : i + 2 * self.nzq].reshape(-1, 2)
        i += 2 * self.nzq
        zl = th[i : i + self.nzl]
        i += self.nzl
        pq = th[i : i + 2 * self.npq].reshape(-1, 2)
        i += 2 * self.npq
        pl = th[i : i + self.npl]
        return self.sign * np.exp(th[0]), np.exp(zq), np.exp(zl), np.exp(pq), np.exp(pl)

    def response(self, th, s):
        g, zq, zl, pq, pl = self._split(th)
        k = g / (s + self.p_slow)
        for a, b in zq:
            k = k * (s * s + a * s + b)
        for c in zl:
            k = k * (s + c)
        for a, b in pq:
            k = k / (s * s + a * s + b)
        for c in pl:
            k = k / (s + c)
        return k

    def polys(self, th):
        g, zq, zl, pq, pl = self._split(th)
        num = np.array([g])
        for a, b in zq:
            num = np.polymul(num, [1.0, a, b])
        for c in zl:
            num = np.polymul(num, [1.0, c])
        den = np.array([1.0, self.p_slow])
        for a, b in pq:
            den = np.polymul(den, [1.0, a, b])
        for c in pl:
            den = np.polymul(den, [1.0, c])
        return num, den

    def arrays(self, th, w0):
        """A controllable-canonical realisation built in the scaled variable s/w0 (keeps the
        coefficients O(1)), then unscaled: (A, B, C, D) as arrays."""
        num, den = self.polys(th)
        n = len(den) - 1
        sc = w0 ** np.arange(n + 1)  # coefficient of s^(n-k) times w0^(n-k), normalised
        dh = den * sc[::-1] / (den[0] * w0**n)
        nh = np.concatenate([np.zeros(n + 1 - len(num)), num]) * sc[::-1] / (den[0] * w0**n)
        Dk = nh[0]
        rest = nh[1:] - Dk * dh[1:]
        A = np.zeros((n, n))
        A[0] = -dh[1:]
        A[1:, :-1] = np.eye(n - 1)
        B = np.zeros((n, 1))
        B[0, 0] = 1.0
        return w0 * A, w0 * B, rest[None, :], np.array([[Dk]])

    def ss(self, th):
        """A real modal (block-diagonal) realisation: series connections with it stay well
        conditioned, unlike the companion form whose entries reach 1e14 for this K."""
        _, den = self.polys(th)
        w0 = float(max(np.max(np.abs(np.roots(den))), 1.0))
        A, B, C, D = self.arrays(th, w0)
        lam, V = np.linalg.eig(A)
        cols, done = [], np.zeros(len(lam), bool)
        for i in np.argsort(lam.real):
            if done[i]:
                continue
            done[i] = True
            if abs(lam[i].imag) > 1e-12 * abs(lam[i]):
                j = int(np.argmin(np.where(done, np.inf, np.abs(lam - np.conj(lam[i])))))
                done[j] = True
                cols += [V[:, i].real, V[:, i].imag]
            else:
                cols.append(V[:, i].real)
        T = np.column_stack(cols)
        Am = np.linalg.solve(T, A @ T)
        Bm = np.linalg.solve(T, B)
        Cm = C @ T
        # state scaling: equal input and output coupling of every state
        sc = np.sqrt(np.abs(Cm[0]) / np.maximum(np.abs(Bm[:, 0]), 1e-300))
        sc = np.where(np.isfinite(sc) & (sc > 0), sc, 1.0)
        Am = Am * sc[:, None] / sc[None, :]
        return control.ss(Am, Bm * sc[:, None], Cm / sc[None, :], D)


def _sigma_max(M):
    """σ̄ of each M[k] from the largest eigenvalue of the smaller Gram matrix, in closed form
    for sizes ≤ 3 (the batched SVD is the polish's bottleneck otherwise)."""
    if M.shape[1] > M.shape[2]:
        M = np.conj(np.swapaxes(M, 1, 2))
    H = M @ np.conj(np.swapaxes(M, 1, 2))
    n = H.shape[1]
    if n == 1:
        return np.sqrt(H[:, 0, 0].real)
    if n == 2:
        a, c = H[:, 0, 0].real, H[:, 1, 1].real
        b2 = np.abs(H[:, 0, 1]) ** 2
        return np.sqrt(0.5 * (a + c) + np.sqrt(0.25 * (a - c) ** 2 + b2))
    if n == 3:
        # trigonometric solution of the characteristic cubic of a Hermitian 3×3 matrix
        a, b, c = H[:, 0, 0].real, H[:, 1, 1].real, H[:, 2, 2].real
        x, y, z = H[:, 0, 1], H[:, 0, 2], H[:, 1, 2]
        q = (a + b + c) / 3
        p1 = np.abs(x) ** 2 + np.abs(y) ** 2 + np.abs(z) ** 2
        p2 = (a - q) ** 2 + (b - q) ** 2 + (c - q) ** 2 + 2 * p1
        p = np.sqrt(p2 / 6)
        ps = np.where(p > 0, p, 1.0)
        aa, bb, cc = (a - q) / ps, (b - q) / ps, (c - q) / ps
        xx, yy, zz = x / ps, y / ps, z / ps
        det = (
            aa * bb * cc
            + 2 * (xx * zz * np.conj(yy)).real
            - aa * np.abs(zz) ** 2
            - bb * np.abs(yy) ** 2
            - cc * np.abs(xx) ** 2
        )
        phi = np.arccos(np.clip(det / 2, -1.0, 1.0)) / 3
        lam = q + 2 * p * np.cos(phi)
        return np.sqrt(np.maximum(lam, 0.0))
    return np.sqrt(np.maximum(np.linalg.eigvalsh(H)[:, -1], 0.0))


def _closed(Pj, Kj, nz, nw):
    """F_l(P, K)(jω) for a SISO K from P's response: P11 + P12 K (1 − P22 K)⁻¹ P21."""
    P11, P12, P21, P22 = Pj[:, :nz, :nw], Pj[:, :nz, nw:], Pj[:, nz:, :nw], Pj[:, nz:, nw:]
    f = (Kj / (1.0 - P22[:, 0, 0] * Kj))[:, None, None]
    return P11 + P12 * f * P21


def _stable(P, K):
    cl = lft_lower(P, K, 1, 1)
    return not cl.nstates or bool(np.max(np.linalg.eigvals(np.asarray(cl.A)).real) < 0)


class _LoopPoles:
    """Closed-loop A of F_l(P, K) for a SISO K = (Ak, Bk, Ck, Dk), without building systems."""

    def __init__(self, P):
        A, B, C, D = (np.asarray(x, float) for x in (P.A, P.B, P.C, P.D))
        self.A, self.B2, self.C2, self.D22 = A, B[:, -1:], C[-1:], float(D[-1, -1])

    def stable(self, Ak, Bk, Ck, Dk):
        e = 1.0 - float(Dk[0, 0]) * self.D22
        if abs(e) < 1e-12:
            return False
        Ux, Uk = Dk @ self.C2 / e, Ck / e
        Yx, Yk = self.C2 + self.D22 * Ux, self.D22 * Uk
        Acl = np.block([[self.A + self.B2 @ Ux, self.B2 @ Uk], [Bk @ Yx, Ak + Bk @ Yk]])
        return bool(np.max(np.linalg.eigvals(Acl).real) < 0)


def polish_controller(
    P,
    K,
    blocks,
    omega,
    *,
    rounds: int = 4,
    power: float = 500.0,
    max_nfev: int = 800,
    extra_stable=None,
):
    """Tune a SISO controller's poles, zeros and gain (order kept) to lower µ of F_l(P, K).

    Parameters
    ----------
    P : StateSpace, the generalised plant (last input u, last output y; SISO K: u = K y).
    K : the start: stable, minimum phase apart from one slow real pole (kept), stabilising.
    blocks : µ-structure of F_l(P, K).
    omega : grid (rad/s) on which µ is minimised and checked (use a dense one).
    rounds : D-scale updates; power : the power mean that smooths the max over ω.
    extra_stable : callable K → bool, an extra acceptance test (e.g. stability over a gain
        range); a candidate failing it is rejected.

    Returns (K, mu) with mu the µ bound of the returned controller on ``omega``; the start is
    returned unchanged when no step lowers the µ peak.
    """
    P = as_statespace(P)
    w = check_omega(omega)
    K = as_statespace(K, "K")
    if K.ninputs != 1 or K.noutputs != 1:
        raise ValueError("polish_controller handles SISO controllers")
    nz, nw = P.noutputs - 1, P.ninputs - 1
    blocks = check_blocks(blocks, nz, nw)
    par = _Param(K)
    Pj = freqresp(P, w)
    s = 1j * w
    th = par.theta0.copy()
    Kbest = par.ss(th)
    loop = _LoopPoles(P)
    w0 = float(np.max(np.abs(K.poles())))
    if not _stable(P, Kbest):
        raise ValueError("the start controller does not stabilise P")
    mu, d = mu_upper_bound(_closed(Pj, par.response(th, s), nz, nw), blocks)
    best_peak = float(mu.max())
    row_blk, col_blk = _index_maps(blocks)

    def cost(t, dl, dr, ref):
        # a loop that the candidate does not stabilise has no meaningful µ: reject it
        if not loop.stable(*par.arrays(t, w0)):
            return np.inf
        M = _closed(Pj, par.response(t, s), nz, nw) * dl / dr
        # power mean of σ̄/ref, (mean sv^p)^(1/p), in log-sum-exp form (no overflow for large p)
        lsv = np.log(np.maximum(_sigma_max(M), 1e-300) / ref)
        return float((logsumexp(power * lsv) - np.log(lsv.size)) / power)

    for _ in range(rounds):
        args = (d[:, row_blk][:, :, None], d[:, col_blk][:, None, :], best_peak)
        r = minimize(
            cost,
            th,
            args=args,
            method="Nelder-Mead",
            options={"maxfev": max_nfev, "xatol": 1e-4, "fatol": 1e-6, "adaptive": True},
        )
        cand = par.ss(r.x)
        if not _stable(P, cand) or (extra_stable is not None and not extra_stable(cand)):
            break
        mu_c, d_c = mu_upper_bound(_closed(Pj, par.response(r.x, s), nz, nw), blocks)
        if mu_c.max() >= best_peak * (1 - 1e-4):
            break
        th, Kbest, mu, d, best_peak = r.x, cand, mu_c, d_c, float(mu_c.max())
    return Kbest, mu


# --------------------------------------------------------------------------------------------
# MIMO: the joint K–D polish of a state-space controller (any order, any block structure)


def _real_modal(K):
    """A real modal realisation of K: A block diagonal (1×1 real poles, 2×2 [[σ, ω], [−ω, σ]]
    pairs), states scaled so that each has equal input and output coupling. Returns (A, B, C,
    D, pairs) with pairs the first index of each 2×2 block."""
    A, B, C, D = (np.asarray(x, float) for x in (K.A, K.B, K.C, K.D))
    lam, V = np.linalg.eig(A)
    cols, pairs, done = [], [], np.zeros(len(lam), bool)
    for i in np.argsort(lam.real):
        if done[i]:
            continue
        done[i] = True
        if abs(lam[i].imag) > 1e-12 * max(abs(lam[i]), 1e-300):
            j = int(np.argmin(np.where(done, np.inf, np.abs(lam - np.conj(lam[i])))))
            done[j] = True
            pairs.append(len(cols))
            # V[:, i] = a + jb with λ = σ + jω: A [a b] = [a b] [[σ, ω], [−ω, σ]]
            cols += [V[:, i].real, V[:, i].imag]
        else:
            cols.append(V[:, i].real)
    T = np.column_stack(cols) if cols else np.zeros((0, 0))
    if T.size and np.linalg.cond(T) > 1e12:
        raise ValueError("the controller's A is not diagonalisable (defective modes)")
    Am = np.linalg.solve(T, A @ T) if T.size else A
    Bm = np.linalg.solve(T, B) if T.size else B
    Cm = C @ T if T.size else C
    sc = np.sqrt(np.linalg.norm(Cm, axis=0) / np.maximum(np.linalg.norm(Bm, axis=1), 1e-300))
    sc = np.where(np.isfinite(sc) & (sc > 0), sc, 1.0)
    for p in pairs:  # one scale per pair keeps its block [[σ, ω], [−ω, σ]]
        sc[p] = sc[p + 1] = np.sqrt(sc[p] * sc[p + 1])
    Am = Am * sc[:, None] / sc[None, :]
    Bm, Cm = Bm * sc[:, None], Cm / sc[None, :]
    # exact block-diagonal form (drop the rounding off the blocks)
    n = Am.shape[0]
    mask = np.eye(n, dtype=bool)
    for p in pairs:
        mask[p, p + 1] = mask[p + 1, p] = True
    return np.where(mask, Am, 0.0), Bm, Cm, D, pairs


class _SSProblem:
    """µ-bound pieces of F_l(P, K) on a grid for K = (A(θ_A), B, C, D) in real modal form, with
    their gradients: log σ̄(D_l M D_r⁻¹) at each frequency with respect to K's parameters and
    the per-frequency log-scales."""

    def __init__(self, P, K, blocks, w, nmeas, ncon, tune_poles):
        self.A0, B, C, D, self.pairs = _real_modal(K)
        self.n, self.nmeas, self.ncon, self.tune_poles = self.A0.shape[0], nmeas, ncon, tune_poles
        Pj = freqresp(P, w)
        nz, nw = P.noutputs - nmeas, P.ninputs - ncon
        self.P11, self.P12 = Pj[:, :nz, :nw], Pj[:, :nz, nw:]
        self.P21, self.P22 = Pj[:, nz:, :nw], Pj[:, nz:, nw:]
        self.s = 1j * w
        self.rb, self.cb = _index_maps(blocks)
        self.nb, self.nw = len(blocks), w.size
        n = self.n
        # pole parameters: the diagonal of A (σ of every block) and ω of each pair
        self.iw = np.array(self.pairs, dtype=int)
        pa = [np.diag(self.A0), self.A0[self.iw, self.iw + 1]] if tune_poles else []
        self.theta0 = np.concatenate(pa + [B.ravel(), C.ravel(), D.ravel()])
        self.npole = (n + self.iw.size) if tune_poles else 0
        self.nth = self.theta0.size
        # poles slower than the grid's lowest frequency are held: the grid cannot see where
        # they are (moving an integrator-like pole would be judged on its gain alone)
        self.held = np.zeros(self.nth, bool)
        if tune_poles:
            mag = np.abs(np.diag(self.A0)).copy()
            for p in self.iw:
                mag[p] = mag[p + 1] = np.hypot(self.A0[p, p], self.A0[p, p + 1])
            self.held[:n] = mag < w.min()
            self.held[n : self.npole] = mag[self.iw] < w.min()

    def split(self, th):
        n, m, c = self.n, self.nmeas, self.ncon
        i = self.npole
        if self.tune_poles:
            A = np.diag(th[:n])
            A[self.iw, self.iw + 1] = th[n:i]
            A[self.iw + 1, self.iw] = -th[n:i]
        else:
            A = self.A0
        B = th[i : i + n * m].reshape(n, m)
        C = th[i + n * m : i + n * m + c * n].reshape(c, n)
        D = th[i + n * m + c * n :].reshape(c, m)
        return A, B, C, D

    def ss(self, th):
        return control.ss(*self.split(th))

    def _parts(self, th):
        A, B, C, D = self.split(th)
        Phi = self._resolvent(A)
        X = Phi @ B
        Kj = C @ X + D
        R = np.linalg.solve(np.eye(self.nmeas) - self.P22 @ Kj, self.P21)
        Lt = np.linalg.solve(
            np.swapaxes(np.eye(self.ncon) - Kj @ self.P22, 1, 2), np.swapaxes(self.P12, 1, 2)
        )
        M = self.P11 + self.P12 @ Kj @ R
        return M, Phi, X, np.swapaxes(Lt, 1, 2), R, C

    def _resolvent(self, A):
        """(jωI − A)⁻¹ on the grid in closed form for the block-diagonal A."""
        s, n = self.s, self.n
        Phi = np.zeros((s.size, n, n), complex)
        single = np.ones(n, bool)
        for p in self.iw:
            q = p + 1
            single[[p, q]] = False
            a, b = s - A[p, p], s - A[q, q]
            det = a * b - A[p, q] * A[q, p]
            Phi[:, p, p], Phi[:, q, q] = b / det, a / det
            Phi[:, p, q], Phi[:, q, p] = A[p, q] / det, A[q, p] / det
        i = np.flatnonzero(single)
        Phi[:, i, i] = 1.0 / (s[:, None] - np.diag(A)[i][None, :])
        return Phi

    def closed(self, th):
        return self._parts(th)[0]

    def eval(self, th, x):
        """(log σ̄ per frequency, ∂/∂θ (nω, nθ), ∂/∂x (nω, nb − 1)) with x the free log-scales."""
        M, Phi, X, L, R, C = self._parts(th)
        xf = np.concatenate([x, np.zeros((self.nw, 1))], 1)
        dl, dr = np.exp(xf[:, self.rb]), np.exp(-xf[:, self.cb])
        U, s, Vh = np.linalg.svd(M * dl[:, :, None] * dr[:, None, :])
        u, v, sig = U[:, :, 0], np.conj(Vh[:, 0, :]), s[:, 0]
        # dσ̄ = Re(uᴴ D_l dM D_r⁻¹ v), dM = L dK R: dσ̄ = Re Σ G ∘ dK with G = conj(a) bᵀ
        a = (np.swapaxes(L, 1, 2) @ np.conj(dl * u)[:, :, None])[:, :, 0]  # conj(Lᴴ D_l u)
        b = (R @ (dr * v)[:, :, None])[:, :, 0]
        G = a[:, :, None] * b[:, None, :]
        YtG = np.swapaxes(C @ Phi, 1, 2) @ G  # (CΦ)ᵀ G
        grads = []
        if self.tune_poles:
            gA = (YtG @ np.swapaxes(X, 1, 2)).real  # (CΦ)ᵀ G (ΦB)ᵀ
            diag = np.einsum("kii->ki", gA)
            om = gA[:, self.iw, self.iw + 1] - gA[:, self.iw + 1, self.iw]
            grads += [diag, om]
        grads += [
            YtG.real.reshape(self.nw, -1),
            (G @ np.swapaxes(X, 1, 2)).real.reshape(self.nw, -1),  # G (ΦB)ᵀ
            G.real.reshape(self.nw, -1),
        ]
        gth = np.concatenate(grads, 1) / sig[:, None]
        gx = np.stack(
            [
                np.sum(np.abs(u[:, self.rb == k]) ** 2, 1)
                - np.sum(np.abs(v[:, self.cb == k]) ** 2, 1)
                for k in range(self.nb - 1)
            ],
            1,
        )
        return np.log(sig), gth, gx


def _loop_stable(P, K, nmeas, ncon):
    cl = lft_lower(P, K, nmeas, ncon)
    return not cl.nstates or bool(np.max(np.linalg.eigvals(np.asarray(cl.A)).real) < 0)


def polish_statespace(
    P,
    K,
    blocks,
    omega,
    *,
    nmeas: int,
    ncon: int,
    rounds: int = 3,
    box: float = 0.2,
    maxiter: int = 60,
    tune_poles: bool = True,
    extra_stable=None,
):
    """Tune a (MIMO) state-space controller, order kept, to lower the µ bound of F_l(P, K).

    D-K alternates a K step for rational D-scales and a D step for a fixed K; at its fixed
    point µ(ω) is flat, yet neither step alone can lower it. The polish moves both at once:
    with K in real modal form (poles σ ± jω of A and every entry of B, C, D free) and the
    log D-scale of every block at every grid frequency free (no rational fit: the controller
    order does not depend on them), it solves the epigraph problem

        min t  subject to  log σ̄(D_l(ω_k) F_l(P, K)(jω_k) D_r(ω_k)⁻¹) ≤ t  for every ω_k

    by SLSQP with exact gradients (∂σ̄ = Re uᴴ D_l dM D_r⁻¹ v, dM = P12 (I − K P22)⁻¹ dK
    (I − P22 K)⁻¹ P21), each parameter of K held in a box of ±``box`` (relative) around the
    round's start. After each round the loop is checked (stable, ``extra_stable`` if given) and
    µ recomputed with optimal scales; a round is accepted only if µ falls, otherwise the box
    is halved.

    Parameters
    ----------
    P : StateSpace, the generalised plant (inputs [w; u], outputs [z; y]).
    K : StateSpace, a stabilising start (e.g. D-K's best controller), diagonalisable A.
    blocks : µ-structure of F_l(P, K); omega : grid (rad/s) on which µ is minimised; use one
        denser than the design grid and check the result on an independent one.
    rounds, box, maxiter : SLSQP rounds, trust box, iterations per round.
    tune_poles : also move K's poles (else A is kept); poles slower than ``omega.min()`` are
        held either way (the grid cannot place them).

    Returns (K, mu): the polished controller (or the start unchanged if no round lowered µ)
    and its µ bound on ``omega``.
    """
    P = as_statespace(P)
    w = check_omega(omega)
    K = controller_statespace(K, nmeas, ncon)
    nz, nw = P.noutputs - nmeas, P.ninputs - ncon
    blocks = check_blocks(blocks, nz, nw)
    if not isinstance(rounds, (int, np.integer)) or rounds < 1:
        raise ValueError(f"rounds must be a positive integer, got {rounds!r}")
    if not (np.isfinite(box) and box > 0):
        raise ValueError(f"box must be a positive relative step, got {box!r}")
    if not isinstance(maxiter, (int, np.integer)) or maxiter < 1:
        raise ValueError(f"maxiter must be a positive integer, got {maxiter!r}")
    if not _loop_stable(P, K, nmeas, ncon):
        raise ValueError("the start controller does not stabilise P")
    pr = _SSProblem(P, K, blocks, w, nmeas, ncon, tune_poles)
    th = pr.theta0.copy()
    mu, d = mu_upper_bound(pr.closed(th), blocks)
    best_th, best_peak = th, float(mu.max())
    nb1, nth = pr.nb - 1, pr.nth
    rows = np.arange(pr.nw)

    # SLSQP variables: z = [δ (K's parameters θ = θ_round + δ, |δ_i| ≤ box·|θ_i|), the free
    # log-scales x at every frequency, t]. (Normalising δ by |θ| was tried: SLSQP then moves
    # the small parameters too far and the rounds fail on the aircraft case.)
    cache = {}
    rnd = {}

    def evaluate(z):  # SLSQP asks for the constraint and its Jacobian at the same points
        key = z.tobytes()
        if key not in cache:
            cache.clear()
            th_z = rnd["th"] + z[:nth]
            cache[key] = pr.eval(th_z, z[nth : nth + pr.nw * nb1].reshape(pr.nw, nb1))
        return cache[key]

    def cons(z):
        return z[-1] - evaluate(z)[0]

    def cons_jac(z):
        _, gth, gx = evaluate(z)
        J = np.zeros((pr.nw, z.size))
        J[:, :nth] = -gth
        for k in range(nb1):
            J[rows, nth + rows * nb1 + k] = -gx[:, k]
        J[:, -1] = 1.0
        return J

    def obj_grad(z):
        g = np.zeros_like(z)
        g[-1] = 1.0
        return g

    def track(z):
        # SLSQP may end on an infeasible iterate: keep the best bound actually visited
        peak = float(np.max(evaluate(z)[0]))
        if peak < rnd["best"][0]:
            rnd["best"] = (peak, z.copy())

    x = np.log(d[:, :-1])
    for _ in range(rounds):
        rnd["th"] = th
        scale = np.maximum(np.abs(th), 1e-3 * np.max(np.abs(th)))
        z0 = np.concatenate([np.zeros(nth), x.ravel(), [np.log(best_peak)]])
        rnd["best"] = (np.log(best_peak), z0)
        step = np.where(pr.held, 0.0, box * scale)
        lb = np.concatenate([-step, x.ravel() - 3.0, [-np.inf]])
        ub = np.concatenate([step, x.ravel() + 3.0, [np.inf]])
        r = minimize(
            lambda z: z[-1],
            z0,
            jac=obj_grad,
            method="SLSQP",
            bounds=list(zip(lb, ub)),
            constraints=[{"type": "ineq", "fun": cons, "jac": cons_jac}],
            options={"maxiter": maxiter, "ftol": 1e-10},
            callback=track,
        )
        # candidates: where SLSQP ended and the best bound it visited; each is judged by its
        # honestly recomputed µ (optimal scales) on a stable loop
        ok = False
        for zc in (r.x, rnd["best"][1]):
            th_c = th + zc[:nth]
            cand = pr.ss(th_c)
            if not _loop_stable(P, cand, nmeas, ncon) or (
                extra_stable is not None and not extra_stable(cand)
            ):
                continue
            mu_c, d_c = mu_upper_bound(pr.closed(th_c), blocks)
            if float(mu_c.max()) < best_peak * (1 - 1e-5):
                ok = True
                mu, best_peak, best_th, d_new = mu_c, float(mu_c.max()), th_c, d_c
        if not ok:
            box /= 2.0
            continue
        th, x = best_th, np.log(d_new[:, :-1])
    return pr.ss(best_th), mu
