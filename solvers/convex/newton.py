"""A certified interior-point (barrier Newton) solver for the exact convex program.

In V-coordinates (range(V) = first r axes, fixed rows ``B = T~[r:, :]``) the program is

    maximise   f(S) = w/2 log det S - lam Tr S
    subject to S - D >= 0,   A(S) := S_bb - B S B^T = D_bb,   [Tr S <= P]

A conic solver needs a 2n x 2n PSD cone for ``log det``; here the log-determinant is
handled natively. Each Newton step of the barrier function
``t f(S) + log det(S - D) [+ log(P - Tr S)]`` costs O(n^3 + q^2 n^2) with q = k(k+1)/2,
k = n - r: both Hessian terms are Kronecker products, simultaneously diagonalised by
``S^{-1}`` and ``(S - D)^{-1}``, so the Hessian is inverted in closed form and only the
q x q Schur complement of the equality constraints is factorised.

At the end a dual point (``Lambda = (S - D)^{-1}/t``, the equality multipliers, the budget
multiplier) is turned into the Lagrange dual value, a certified upper bound on the
optimum (weak duality), whatever the accuracy of the centring.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from pictl import SchurLyapunov
from pictl.controllability import riccati_gain
from solvers.convex.problem import VCoordinates

__all__ = ["NewtonOutcome", "NewtonStop", "interior_start", "newton_solve"]

_T0 = 1.0
_MU = 20.0
_CENTER = 1e-3

Array = NDArray[np.float64]


class NewtonStop(enum.StrEnum):
    """Why :func:`newton_solve` stopped."""

    #: The duality gap reached the requested tolerance.
    CONVERGED = "converged"
    #: No strictly feasible start was found.
    NO_INTERIOR = "no_interior"
    #: The Newton-step limit was reached first.
    MAX_ITER = "max_iter"
    #: The line search could make no more progress in floating point.
    NUMERICAL = "numerical"


@dataclass(frozen=True)
class NewtonOutcome:
    """Result of :func:`newton_solve`.

    Attributes
    ----------
    ok : bool
        Converged to the requested duality gap.
    reason : NewtonStop
        Why it stopped (``CONVERGED`` when ok).
    message : str
    Sigma_t : ndarray or None
        Optimal covariance in V-coordinates.
    primal : float
        ``f`` at ``Sigma_t``.
    bound : float
        Lagrange dual value at the final dual point (certified upper bound), or inf.
    iterations : int
        Newton steps taken.
    """

    ok: bool
    reason: NewtonStop
    message: str
    Sigma_t: Array | None
    primal: float
    bound: float
    iterations: int


def _chol(M: Array) -> Array | None:
    try:
        return np.asarray(np.linalg.cholesky(M), dtype=np.float64)
    except np.linalg.LinAlgError:
        return None


def _logdet_chol(L: Array) -> float:
    return float(2.0 * np.sum(np.log(np.diag(L))))


def _inv_chol(L: Array) -> Array:
    Li = sla.solve_triangular(L, np.eye(L.shape[0]), lower=True)
    M = Li.T @ Li
    return 0.5 * (M + M.T)


def interior_start(coords: VCoordinates, budget: float | None) -> Array | None:
    """A strictly feasible covariance: stationary under a stabilising, invertible closed loop.

    Tries LQR gains (:func:`pictl.controllability.riccati_gain`) for a few control weights; the
    stationary covariance ``S`` of an invertible stable ``R`` has ``S - D = R S R^T > 0``.
    Returns None when none is strictly feasible (for example when every feasible
    ``S - D`` is singular, or the budget is too tight for these starts).
    """
    n, r = coords.n, coords.r
    Tt, Dt = coords.T, coords.D
    Vt = np.zeros((n, r))
    Vt[:r, :] = np.eye(r)
    rng = np.random.default_rng(20120501)
    for rho in (1.0, 1e-2, 1e2, 1e-4):
        G = riccati_gain(Tt, Vt, np.eye(n), rho * np.eye(r))
        if G is None:
            continue
        K = -G
        for jitter in (0.0, 1e-3, 1e-2):
            Rt = Tt - Vt @ K
            if jitter:
                Rt = Rt + jitter * Vt @ rng.standard_normal((r, n))
            try:
                ly = SchurLyapunov(Rt)
            except ValueError:
                continue
            if ly.spectral_radius >= 1.0 - 1e-9:
                continue
            S = ly.solve(Dt)
            S = 0.5 * (S + S.T)
            X = S - Dt
            X = 0.5 * (X + X.T)
            Ld = np.linalg.cholesky(Dt)
            Xw = sla.solve_triangular(Ld, sla.solve_triangular(Ld, X, lower=True).T, lower=True)
            if np.linalg.eigvalsh(0.5 * (Xw + Xw.T))[0] <= 1e-9:
                continue
            if budget is not None and np.trace(S) >= budget * (1.0 - 1e-9):
                continue
            return S
    return None


def newton_solve(
    coords: VCoordinates,
    w: float,
    lam: float,
    budget: float | None,
    *,
    tol: float = 1e-9,
    max_iter: int = 300,
    verbose: bool = False,
) -> NewtonOutcome:
    """Barrier Newton method for the exact convex program (see the module docstring).

    Parameters
    ----------
    coords : VCoordinates
    w : float
        PI weight (> 0).
    lam : float
        State-power penalty (>= 0).
    budget : float or None
        ``Tr Sigma <= budget``.
    tol : float
        Target relative duality gap ``(bound - primal) / max(1, |primal|)``.
    max_iter : int
        Total Newton-step limit.
    verbose : bool
        Print one line per barrier weight (steps so far, ``t``, primal value, gap ``nu/t``).
    """
    n, r = coords.n, coords.r
    k = n - r
    Dt = coords.D
    B = coords.B
    bb = Dt[r:, r:]
    iu = np.triu_indices(k)
    offdiag = iu[0] != iu[1]
    q = iu[0].size
    tp, tq = np.triu_indices(n)
    tw = np.where(tp == tq, 1.0, 2.0)  # <X, Y> of symmetric matrices from their upper triangles
    I = np.eye(n)
    nu_bar = n + (1 if budget is not None else 0)
    b_norm2 = float(np.linalg.norm(B, 2)) ** 2 if k else 0.0
    S = interior_start(coords, budget)
    if S is None:
        return NewtonOutcome(
            False, NewtonStop.NO_INTERIOR, "no strictly feasible start found (Sigma - D may be singular on the whole "
            "feasible set, or the budget is too tight for the LQR starts)", None, np.nan, np.inf, 0
        )

    def A_op(M: Array) -> Array:
        return M[r:, r:] - B @ M @ B.T

    def AT_op(M: Array) -> Array:
        out = -(B.T @ M @ B)
        out[r:, r:] += M
        return out

    def inner_E(N: Array) -> Array:  # <E_ij, N> for the basis E_ij of symmetric k x k matrices
        return np.where(offdiag, N[iu] + N.T[iu], N[iu])

    def from_coef(m: Array) -> Array:
        M = np.zeros((k, k))
        M[iu] = m
        return M + np.triu(M, 1).T

    if k:
        # minimum-norm correction onto the affine set A(S) = D_bb (Gram matrix of A A^T, independent of t)
        Psi0 = np.zeros((q, n, n))
        for a_, (i_, j_) in enumerate(zip(*iu, strict=False)):
            E = np.zeros((k, k))
            E[i_, j_] = 1.0
            E[j_, i_] = 1.0
            Psi0[a_] = AT_op(E)
        P0f = Psi0.reshape(q, n * n)
        gram_cf = sla.cho_factor(P0f @ P0f.T, lower=True)

    def _project(Sm: Array) -> Array:
        if not k:
            return Sm
        y = sla.cho_solve(gram_cf, inner_E(bb - A_op(Sm)))
        out = Sm + (P0f.T @ y).reshape(n, n)
        return 0.5 * (out + out.T)

    def f_val(Ls: Array, trS: float) -> float:
        return 0.5 * w * _logdet_chol(Ls) - lam * trS

    def phi(Ls: Array, Lx: Array, trS: float, t: float) -> float:
        v = -t * f_val(Ls, trS) - _logdet_chol(Lx)
        if budget is not None:
            v -= np.log(budget - trS)
        return v

    def factor(Sm: Array) -> tuple[Array, Array] | None:
        Ls = _chol(Sm)
        if Ls is None:
            return None
        Lx = _chol(Sm - Dt)
        if Lx is None:
            return None
        if budget is not None and np.trace(Sm) >= budget:
            return None
        return Ls, Lx

    def newton_system(Sm: Array, Ls: Array, Lx: Array, t: float) -> tuple[Array, Array, float]:
        """Newton direction, equality multiplier (k x k) and decrement^2 at Sm."""
        Si = _inv_chol(Ls)
        Xi = _inv_chol(Lx)
        trS = float(np.trace(Sm))
        sb = 1.0 / (budget - trS) if budget is not None else 0.0
        g = -t * (0.5 * w * Si - lam * I) - Xi + sb * I
        c1 = 0.5 * t * w
        gam, U = np.linalg.eigh(Ls.T @ Xi @ Ls)
        Sc = Ls @ U
        Om = c1 + np.outer(gam, gam)

        def H0inv(G: Array) -> Array:
            Z = Sc @ ((Sc.T @ G @ Sc) / Om) @ Sc.T
            return 0.5 * (Z + Z.T)

        beta = sb * sb
        if budget is not None:
            h = H0inv(I)
            denom = 1.0 + beta * float(np.trace(h))

            def Hinv(G: Array) -> Array:
                Z = H0inv(G)
                return Z - (beta * float(np.trace(Z)) / denom) * h
        else:
            Hinv = H0inv
        res = bb - A_op(Sm)
        if k:
            L1 = Sc[r:, :]
            L2 = B @ Sc
            # Psi_ij = A^T(E_ij) in the congruence basis, upper triangle (p <= q) only: it is symmetric
            a1, b1, a2, b2 = L1[iu[0]], L1[iu[1]], L2[iu[0]], L2[iu[1]]
            Pt = a1[:, tp] * b1[:, tq] - a2[:, tp] * b2[:, tq]
            Pt[offdiag] += a1[offdiag][:, tq] * b1[offdiag][:, tp] - a2[offdiag][:, tq] * b2[offdiag][:, tp]
            K = Pt @ (Pt * (tw / Om[tp, tq])[None, :]).T
            if budget is not None:
                a = inner_E(A_op(h))
                K -= np.outer(a, a) * (beta / denom)
            rhs = inner_E(A_op(Hinv(-g)) - res)
            try:
                cf = sla.cho_factor(0.5 * (K + K.T), lower=True)
                mcoef = sla.cho_solve(cf, rhs)
            except np.linalg.LinAlgError:
                mcoef = np.linalg.lstsq(K, rhs, rcond=None)[0]
            M = from_coef(mcoef)
            rhs_full = -g - AT_op(M)
        else:
            M = np.zeros((0, 0))
            rhs_full = -g
        Delta = Hinv(rhs_full)
        dec2 = float(np.sum(rhs_full * Delta))
        return Delta, M, dec2

    mu = float(_MU)
    iters = 0
    fact = factor(_project(S))
    if fact is not None:
        S = _project(S)
    else:
        fact = factor(S)
    if fact is None:  # pragma: no cover - interior_start checked the same conditions
        return NewtonOutcome(False, NewtonStop.NO_INTERIOR, "start point left the domain", None, np.nan, np.inf, 0)
    Ls, Lx = fact
    # barrier weight: t * |f| about the barrier parameter, so the first centring is short
    t = float(_T0) * nu_bar / max(1.0, abs(f_val(Ls, float(np.trace(S)))))
    def dual_value(Lx: Array, M: Array, tM: float, trS: float) -> float:
        # the dual point of the barrier at parameter tM (valid for any Lambda >= 0, eta >= 0, G > 0)
        Lam = _inv_chol(Lx) / tM
        eta = (1.0 / (budget - trS)) / tM if budget is not None else 0.0
        Mdual = -M / tM if k else np.zeros((0, 0))
        G = (lam + eta) * I - Lam - (AT_op(Mdual) if k else 0.0)
        Lg = _chol(0.5 * (G + G.T))
        if Lg is None:
            return float(np.inf)
        return float(
            0.5 * w * (n * np.log(0.5 * w) - _logdet_chol(Lg))
            - 0.5 * w * n
            - float(np.sum(Lam * Dt))
            - (float(np.sum(Mdual * bb)) if k else 0.0)
            + (eta * budget if budget is not None else 0.0)
        )

    converged = False
    last_M = np.zeros((k, k))
    t_M = t  # the barrier parameter last_M belongs to
    centred = np.inf  # the best dual value at a completed centring (a stop mid-centring keeps it)
    while iters < max_iter:
        # centring
        inner_ok = False
        while iters < max_iter:
            Delta, M, dec2 = newton_system(S, Ls, Lx, t)
            iters += 1
            last_M, t_M = M, t
            infeas = float(np.linalg.norm(bb - A_op(S)))
            eq_scale = max(1.0, float(np.linalg.norm(bb)), float(np.linalg.norm(S)) * max(1.0, b_norm2))
            final = nu_bar / t <= tol * max(1.0, abs(f_val(Ls, float(np.trace(S)))))
            ctol = 1e-8 if final else _CENTER
            if dec2 / 2.0 <= ctol and infeas <= 1e-11 * eq_scale:
                inner_ok = True
                break
            trS = float(np.trace(S))
            ph0 = phi(Ls, Lx, trS, t)
            slope = -dec2
            step = 1.0
            accepted = False
            while step > 1e-12:
                Sn = S + step * Delta
                Sn = 0.5 * (Sn + Sn.T)
                fn = factor(Sn)
                if fn is not None:
                    ph1 = phi(fn[0], fn[1], float(np.trace(Sn)), t)
                    if infeas > 1e-11 * eq_scale or ph1 <= ph0 + 0.01 * step * slope + 1e-12 * abs(ph0):
                        accepted = True
                        break
                step *= 0.5
            if not accepted:
                # no decrease representable in floating point: centred to working precision
                inner_ok = dec2 / 2.0 <= 1e-6 and infeas <= 1e-9 * eq_scale
                break
            Sp = _project(Sn)
            fp = factor(Sp)
            if fp is not None:
                S, fn = Sp, fp
            else:  # pragma: no cover - the correction is at rounding level
                S = Sn
            if fn is None:  # pragma: no cover - accepted steps are in the domain
                break
            Ls, Lx = fn
        if not inner_ok and iters >= max_iter:
            break
        primal = f_val(Ls, float(np.trace(S)))
        gap = nu_bar / t
        if verbose:
            print(f"newton: {iters:4d} steps  t = {t:.3e}  f = {primal:.10g}  gap bound nu/t = {gap:.3e}")
        if gap <= tol * max(1.0, abs(primal)) and inner_ok:
            converged = True
            break
        if not inner_ok:
            break
        centred = min(centred, dual_value(Lx, last_M, t_M, float(np.trace(S))))
        t *= mu
    # dual point and Lagrange dual value at the end (with the barrier parameter its M belongs to); a run
    # stopped before its target also keeps the best completed centring's (a stop mid-centring). A
    # converged run reports its own end point only: when that is not dual feasible the caller falls
    # back to the conic route rather than verifying a loose bound from early in the path.
    trS = float(np.trace(S))
    primal = f_val(Ls, trS)
    bound = dual_value(Lx, last_M, t_M, trS)
    if not converged:
        bound = min(bound, centred)
    gap_rel = (bound - primal) / max(1.0, abs(primal))
    if converged:
        return NewtonOutcome(
            True,
            NewtonStop.CONVERGED,
            f"barrier Newton method: {iters} steps, duality gap {bound - primal:.3g} (relative {gap_rel:.3g})",
            S,
            primal,
            bound,
            iters,
        )
    reason = NewtonStop.MAX_ITER if iters >= max_iter else NewtonStop.NUMERICAL
    return NewtonOutcome(
        False,
        reason,
        f"Newton solver stopped ({reason}) after {iters} steps with duality gap {bound - primal:.3g} "
        f"(relative {gap_rel:.3g}, target {tol:g})",
        S,
        primal,
        bound,
        iters,
    )
