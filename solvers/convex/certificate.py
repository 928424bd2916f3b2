"""Lagrange dual certificate of the convex program, for a candidate controller from any method.

For ``f = w PI() - lam StatePower()`` (tau = 1, ``w > 0``, ``lam >= 0``), optionally with a
budget ``Tr Sigma <= P``, the global maximum over C equals that of the concave program
(``docs/math.md``, Sec 6-7)

    maximise  f(S) = w/2 log det S - w/2 log det D - lam Tr S
    s.t.      S - D >= 0,   W (S - D - T S T^T) W^T = 0,   [Tr S <= P].

Multipliers: ``K = W^T Lam W`` (any symmetric K with ``K = P K P``, P the projector onto
range(V)^perp), ``Z >= 0`` for ``S >= D`` and ``eta >= 0`` for the budget. With
``M = (lam + eta) I - K + T^T K T - Z > 0`` weak duality gives, for every feasible S,

    f(S) <= g(K, Z, eta) = -w/2 log det(2 M / w) - w n / 2 - <K + Z, D> - w/2 log det D + eta P.

So ANY such (K, Z, eta) certifies an upper bound; a good one is built from the candidate's
Sigma: stationarity ``M = w/2 Sigma^{-1}`` turns into the Stein equation
``K - T^T K T = (lam + eta) I - w/2 Sigma^{-1} - Z`` (linear in Z and eta). With few motors
the optimum has a singular R, ``Sigma - D = R Sigma R^T`` is singular and Z lives on its
null space N: ``Z = N Y N^T``. Y and eta are fitted by least squares to ``K V = 0``, Y is
projected onto the PSD cone, K onto ``P K P``, and the bound is then minimised over
(Y, eta) by a few damped Newton steps (g is convex in them).

Without a binding budget a cheaper dual point comes first: from the candidate's adjoint state
``G = R^T G R + w/2 Sigma^{-1} - lam I``, ``K = -(G + N Y N^T)`` (``R^T N = 0`` ends the Stein series
of Z after one term), so ``K V = 0`` is a least-squares fit of Y with no Stein solve per entry and
no cap on the null-space dimension (``docs/math.md``, Sec 7). When its gap is at rounding level
it is the answer; otherwise the better of it and the fitted family is.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from pictl import (
    AccuracyWarning,
    LinearLoop,
    LoopEvaluation,
    PictlError,
    SchurLyapunov,
    UnstableLoopError,
    evaluate,
)

__all__ = ["Certificate", "certify", "dual_bound"]

Array = NDArray[np.float64]

#: Largest null-space dimension fitted with a dense basis (d(d+1)/2 Stein solves). Measured at
#: n = 200, m = 20: 14 candidates are needed (gap 1.8e-9 in 11 s; capped at 12 the gap stays 4e-4).
MAX_NULL_DIM = 24
#: Eigenvalues of Sigma - D below this (relative to the largest) are null-space candidates.
NULL_RTOL = 1e-3

#: The adjoint-state dual point is returned at once when its gap is below this (relative to
#: ``max(1, |value|)``): the fitted family (a Stein solve per entry of Y) could only gain rounding.
DIRECT_ENOUGH = 1e-10


@dataclass(frozen=True)
class Certificate:
    """A dual point and the upper bound it certifies.

    Attributes
    ----------
    bound : float
        ``g(K, Z, eta)``: an upper bound on ``w PI() - lam StatePower()`` over every feasible
        controller (inf when no valid dual point was found); when the candidate exceeds the
        budget, plus ``eta (Tr Sigma - P)``, so that it bounds the candidate's value too.
    value : float
        The primal value ``f(Sigma(C))`` of the candidate.
    gap : float
        ``bound - value`` (>= 0 up to rounding when the candidate is feasible).
    valid : bool
        Whether the dual point passed the checks (``M > 0``, ``Z >= 0``, ``eta >= 0``).
    reason : str
        Why the certificate failed, or a summary when it holds.
    K, Z : ndarray or None
        The multipliers (``K = P K P``, ``Z >= 0``).
    eta : float
        Budget multiplier.
    null_dim : int
        Dimension of the null space of ``Sigma - D`` used for Z.
    stein_solves : int
    seconds : float
    """

    bound: float
    value: float
    gap: float
    valid: bool
    reason: str
    K: Array | None = None
    Z: Array | None = None
    eta: float = 0.0
    null_dim: int = 0
    stein_solves: int = 0
    seconds: float = 0.0


def dual_bound(
    loop: LinearLoop, K: ArrayLike, Z: ArrayLike, *, w: float, lam: float, eta: float = 0.0,
    budget: float | None = None,
) -> tuple[float, str]:
    """The Lagrange dual value ``g(K, Z, eta)`` for any dual point, with its validity checks.

    ``K`` is projected onto ``P K P`` (P the orthogonal projector onto range(V)^perp) and
    symmetrised, ``Z`` symmetrised; the bound is returned only when ``Z >= 0`` (up to rounding:
    smallest eigenvalue at least ``-n eps max(1, |Z|)``, as a low-rank ``Z`` has), ``eta >= 0``
    and ``M = (lam + eta) I - K + T^T K T - Z`` is positive definite (weak duality then makes
    it an upper bound on the convex program, hence on the objective over every C).

    Returns
    -------
    (bound, reason)
        ``bound = inf`` and a reason when the point is not dual feasible.
    """
    n = loop.n
    Za: Array = np.asarray(Z, dtype=float)
    Zs: Array = 0.5 * (Za + Za.T)
    if eta < 0 or (eta > 0 and budget is None):
        return float("inf"), f"eta = {eta:g}: a budget multiplier must be >= 0 and needs a budget"
    if n:
        ez = np.linalg.eigvalsh(Zs)
        # a low-rank Z = N Y N^T (as certify builds it) has zero eigenvalues that come out as -1e-17
        if float(ez[0]) < -n * np.finfo(float).eps * max(float(np.max(np.abs(ez))), 1.0):
            return float("inf"), f"Z is not positive semidefinite (smallest eigenvalue {float(ez[0]):.3g})"
    g, _Kp, why = _dual_value(loop, _projector(loop.V), np.asarray(K, dtype=float), Zs, w, lam, eta, budget)
    return g, why


def _dual_value(
    loop: LinearLoop, P: Array, K: Array, Z: Array, w: float, lam: float, eta: float, budget: float | None,
) -> tuple[float, Array, str]:
    """``g`` at ``(P sym(K) P, Z, eta)`` for a symmetric ``Z >= 0`` (the caller's to check), with that K."""
    T = loop.T
    Kp: Array = P @ (0.5 * (K + K.T)) @ P
    M = (lam + eta) * np.eye(loop.n) - Kp + T.T @ Kp @ T - Z
    g, why = _g(0.5 * (M + M.T), Kp, Z, loop.noise_covariance, w, eta, budget, float(loop.noise_logdet))
    return g, Kp, why


def _psd_part(Y: Array) -> Array:
    """The projection of a symmetric matrix onto the PSD cone (negative eigenvalues set to 0)."""
    lam_y, U = np.linalg.eigh(0.5 * (Y + Y.T))
    return np.asarray((U * np.clip(lam_y, 0.0, None)) @ U.T, dtype=np.float64)


def _g(M: Array, K: Array, Z: Array, D: Array, w: float, eta: float, budget: float | None,
       logdet_D: float) -> tuple[float, str]:
    n = M.shape[0]
    try:
        L = np.linalg.cholesky(2.0 * M / w)
    except np.linalg.LinAlgError:
        return float("inf"), "M = (lam + eta) I - K + T^T K T - Z is not positive definite"
    logdet = 2.0 * float(np.sum(np.log(np.diag(L))))
    g = -0.5 * w * logdet - 0.5 * w * n - float(np.sum((K + Z) * D)) - 0.5 * w * logdet_D
    if budget is not None:
        g += eta * budget
    return g, ""


def _projector(V: Array) -> Array:
    """Orthogonal projector onto the orthogonal complement of range(V)."""
    n = V.shape[0]
    U, s, _ = np.linalg.svd(V, full_matrices=True)
    tol = max(V.shape) * np.finfo(float).eps * (s[0] if s.size else 0.0)
    r = int(np.sum(s > tol))
    Up = U[:, r:]
    return Up @ Up.T if r < n else np.zeros((n, n))


class _Stein:
    """``K = T^T K T + F`` (the adjoint Stein equation of the world matrix T)."""

    def __init__(self, T: Array) -> None:
        self.T = T
        self.count = 0
        self._lyap: SchurLyapunov | None = None  # T's Schur factorisation, made at the first solve

    def __call__(self, F: Array) -> Array:
        self.count += 1
        F = 0.5 * (F + F.T)
        if self.count == 1:
            try:
                self._lyap = SchurLyapunov(self.T)
            except UnstableLoopError:
                pass  # an unstable T: scipy's solver below
        if self._lyap is not None:
            return self._lyap.solve_adjoint(F)
        X = sla.solve_discrete_lyapunov(self.T.T, F)
        return 0.5 * (X + X.T)


def certify(
    loop: LinearLoop,
    C: ArrayLike,
    *,
    w: float = 1.0,
    lam: float = 0.0,
    budget: float | None = None,
    refine_steps: int = 8,
    null_rtol: float = NULL_RTOL,
    evaluation: LoopEvaluation | None = None,
) -> Certificate:
    """Certify a candidate controller: a dual point built from ``Sigma(C)`` and its bound.

    Parameters
    ----------
    loop : pictl.LinearLoop
    C : array_like (m, n)
        Candidate (any method); must give a stable loop.
    w : float
        Weight of PI (> 0).
    lam : float
        State-power penalty (>= 0).
    budget : float, optional
        ``Tr Sigma <= budget``; its multiplier is fitted when the candidate is on the budget.
    refine_steps : int
        Damped Newton steps minimising the bound over (Y, eta).
    null_rtol : float
        Eigenvalues of ``Sigma - D`` below ``null_rtol * max`` are candidates for Z's support.
    evaluation : pictl.LoopEvaluation, optional
        ``loop`` already evaluated at ``C`` (a local route's end point): its Schur factorisation
        and stationary covariance are reused, and an accuracy warning of that forward solve is not
        issued again (whoever made it has seen it). Ignored unless it is of this loop and exactly
        this ``C`` (:meth:`pictl.LoopEvaluation.is_at`).

    Returns
    -------
    Certificate
        ``valid`` False with a reason when no dual feasible point was found (then the
        bound is inf). The bound is rigorous (weak duality) for whatever dual point was found.
    """
    t0 = time.perf_counter()
    if not w > 0 or lam < 0:
        return Certificate(float("inf"), float("nan"), float("inf"), False,
                           f"the certificate needs w > 0 and lam >= 0, got w = {w:g}, lam = {lam:g}")
    try:
        ev = evaluate(loop, C, reuse=evaluation)
        S = ev.Sigma
        value = 0.5 * w * (ev.logdet_Sigma - ev.logdet_D) - lam * float(np.trace(S))
    except (PictlError, np.linalg.LinAlgError) as exc:
        return Certificate(float("inf"), float("nan"), float("inf"), False, f"C: {exc}")
    T, V, D = loop.T, loop.V, loop.noise_covariance
    n = loop.n
    I = np.eye(n)
    Pj = _projector(V)
    logdet_D = float(loop.noise_logdet)
    stein = _Stein(T)
    Sinv = np.linalg.inv(S)
    Sinv = 0.5 * (Sinv + Sinv.T)
    # null space of S - D (= R S R^T), the support of Z
    X = S - D
    ev_x, U_x = np.linalg.eigh(0.5 * (X + X.T))
    scale = max(float(abs(ev_x[-1])), 1e-300)
    dmax = min(int(np.sum(ev_x <= null_rtol * scale)), MAX_NULL_DIM, int(V.shape[1]))
    N = U_x[:, :dmax]
    trS = float(np.trace(S))
    use_eta = budget is not None and trS >= budget * (1.0 - 1e-6)
    direct = None if use_eta else _adjoint_candidate(ev, Sinv, ev_x, U_x, null_rtol * scale, Pj, w, lam)
    if direct is not None and direct[0] - value <= DIRECT_ENOUGH * max(1.0, abs(value)):
        g, K, Z, d = direct
        return Certificate(g, value, g - value, True,
                           f"dual bound from the adjoint state, null-space dimension {d}, eta = 0",
                           K=K, Z=Z, eta=0.0, null_dim=d, stein_solves=1, seconds=time.perf_counter() - t0)
    # affine family: K = K0 + sum_j theta_j K_j, Z = sum_j theta_j Z_j, M = M0 + sum_j theta_j M_j
    K0 = stein(lam * I - 0.5 * w * Sinv)
    dirs_K: list[Array] = []
    dirs_Z: list[Array] = []
    pairs: list[tuple[int, int]] = []
    for i in range(dmax):
        for j in range(i + 1):
            E = np.outer(N[:, i], N[:, j])
            Zij = E + E.T if i != j else E  # Z = N Y N^T with Y[i, j] = Y[j, i] = theta
            dirs_Z.append(Zij)
            dirs_K.append(-stein(Zij))
            pairs.append((i, j))
    if use_eta:
        dirs_Z.append(np.zeros((n, n)))
        dirs_K.append(stein(I))
    best: tuple[float, Array, Array, float, int] | None = None
    reasons: list[str] = []
    ndir_y = len(pairs)
    # null-space dimensions tried: none, all candidates, and every place where the spectrum of
    # Sigma - D jumps by more than 10x (each is a valid bound; the smallest is kept)
    dims = {0, dmax}
    for k in range(1, dmax + 1):
        if k < ev_x.size and ev_x[k] > 10.0 * max(ev_x[k - 1], 1e-300 * scale):
            dims.add(k)
    for d in sorted(dims):
        idx = [k for k, (i, j) in enumerate(pairs) if i < d] + ([ndir_y] if use_eta else [])
        theta = _fit_kv(K0, [dirs_K[k] for k in idx], V)
        theta = _project_theta(theta, [pairs[k] for k in idx if k < ndir_y], d, use_eta)
        out = _refine(K0, [dirs_K[k] for k in idx], [dirs_Z[k] for k in idx], theta, T, D, Pj, w, lam,
                      budget if use_eta else None, logdet_D, [pairs[k] for k in idx if k < ndir_y], d, use_eta,
                      refine_steps)
        if out is None:
            reasons.append(f"null dim {d}: M not positive definite")
            continue
        g, K, Z, eta = out
        if best is None or g < best[0]:
            best = (g, K, Z, eta, d)
    if direct is not None and (best is None or direct[0] < best[0]):
        best = (direct[0], direct[1], direct[2], 0.0, direct[3])
    secs = time.perf_counter() - t0
    if best is None:
        return Certificate(float("inf"), value, float("inf"), False,
                           "no dual feasible point: " + "; ".join(reasons), null_dim=dmax,
                           stein_solves=stein.count, seconds=secs)
    g, K, Z, eta, d = best
    if budget is not None and trS > budget:  # still a bound, and one the candidate's own value respects
        g += eta * (trS - budget)
    return Certificate(g, value, g - value, True,
                       f"dual bound with null-space dimension {d} (of {dmax} candidates), eta = {eta:.6g}",
                       K=K, Z=Z, eta=eta, null_dim=d, stein_solves=stein.count, seconds=secs)


def _adjoint_candidate(
    ev: LoopEvaluation, Sinv: Array, ev_x: Array, U_x: Array, null_tol: float, Pj: Array,
    w: float, lam: float,
) -> tuple[float, Array, Array, int] | None:
    """A dual point from the adjoint state of the candidate, with Z of any null-space dimension.

    With ``G = R^T G R + w/2 Sigma^{-1} - lam I`` (one adjoint Stein solve on the candidate's own
    Schur factors), ``K = -(G + Z)`` satisfies the stationarity ``M = w/2 Sigma^{-1}``: when
    ``K V = 0``, ``T^T K T = R^T K R``, and for ``Z = N Y N^T`` with ``N`` spanning the null space of
    ``Sigma - D = R Sigma R^T`` (so ``R^T N = 0``) the Stein series of ``Z`` stops after its first
    term. ``K V = 0`` then asks ``N Y (N^T V) = -G V``: Y by least squares, projected onto the PSD
    cone, K onto ``P K P``, and the bound evaluated exactly at the resulting point (valid whatever
    the fit's residual). No Stein solve per entry of Y, so the null-space dimension is not capped
    (measured at n = 200, m = 20, dimension 13: 0.08 s against 8.9 s for the fitted family).

    Returns ``(g, K, Z, d)`` for the best dimension tried, or None when no M was positive definite.
    """
    n, V = ev.loop.n, ev.loop.V
    try:
        with warnings.catch_warnings():  # G only steers the dual point; the bound is evaluated exactly
            warnings.simplefilter("ignore", AccuracyWarning)
            G = ev.lyap.solve_adjoint(0.5 * w * Sinv - lam * np.eye(n))
    except PictlError:
        return None
    GV = G @ V
    dmax = min(int(np.sum(ev_x <= null_tol)), V.shape[1])
    dims = {0, dmax} | {k for k in range(1, dmax + 1) if k < ev_x.size and ev_x[k] > 10.0 * max(ev_x[k - 1], 0.0)}
    best: tuple[float, Array, Array, int] | None = None
    for d in sorted(dims):
        if d:
            N = U_x[:, :d]
            Z = N @ _psd_part(-(N.T @ GV) @ np.linalg.pinv(N.T @ V)) @ N.T
            Z = 0.5 * (Z + Z.T)
        else:
            Z = np.zeros((n, n))
        g, K, _ = _dual_value(ev.loop, Pj, -(G + Z), Z, w, lam, 0.0, None)
        if np.isfinite(g) and (best is None or g < best[0]):
            best = (g, K, Z, d)
    return best


def _fit_kv(K0: Array, dirs: list[Array], V: Array) -> Array:
    """Least-squares ``theta`` making ``(K0 + sum theta_j K_j) V`` smallest."""
    if not dirs:
        return np.zeros(0)
    A = np.column_stack([(Kj @ V).ravel() for Kj in dirs])
    b = -(K0 @ V).ravel()
    theta = np.linalg.lstsq(A, b, rcond=None)[0]
    return np.asarray(theta, dtype=np.float64)


def _y_matrix(theta: Array, pairs: list[tuple[int, int]], d: int) -> Array:
    Y = np.zeros((d, d))
    for t, (i, j) in zip(theta, pairs, strict=False):
        Y[i, j] = Y[j, i] = t
    return Y


def _project_theta(theta: Array, pairs: list[tuple[int, int]], d: int, use_eta: bool) -> Array:
    """Project Y onto the PSD cone and eta onto eta >= 0."""
    out = theta.copy()
    if d:
        Yp = _psd_part(_y_matrix(theta, pairs, d))
        for k, (i, j) in enumerate(pairs):
            out[k] = Yp[i, j]
    if use_eta:
        out[-1] = max(out[-1], 0.0)
    return out


def _refine(
    K0: Array, dK: list[Array], dZ: list[Array], theta: Array, T: Array, D: Array, Pj: Array,
    w: float, lam: float, budget: float | None, logdet_D: float, pairs: list[tuple[int, int]],
    d: int, use_eta: bool, steps: int,
) -> tuple[float, Array, Array, float] | None:
    """Minimise ``g`` over the projected affine family by damped Newton; None if never dual feasible."""
    n = T.shape[0]
    I = np.eye(n)
    PK0 = Pj @ K0 @ Pj
    Kd = [Pj @ Kj @ Pj for Kj in dK]
    Md = [-Kj + T.T @ Kj @ T - Zj for Kj, Zj in zip(Kd, dZ, strict=True)]
    if use_eta:
        Md[-1] = Md[-1] + I
    M0 = lam * I - PK0 + T.T @ PK0 @ T
    lin = np.array([-float(np.sum((Kj + Zj) * D)) for Kj, Zj in zip(Kd, dZ, strict=True)])
    if use_eta:
        assert budget is not None
        lin[-1] += budget

    def assemble(th: Array) -> tuple[Array, Array, Array, float]:
        K = PK0 + sum((t * Kj for t, Kj in zip(th, Kd, strict=True)), np.zeros((n, n)))
        Z = sum((t * Zj for t, Zj in zip(th, dZ, strict=True)), np.zeros((n, n)))
        M = M0 + sum((t * Mj for t, Mj in zip(th, Md, strict=True)), np.zeros((n, n)))
        eta = float(th[-1]) if use_eta else 0.0
        return 0.5 * (K + K.T), 0.5 * (Z + Z.T), 0.5 * (M + M.T), eta

    def gval(th: Array) -> tuple[float, Array, Array, float, Array]:
        K, Z, M, eta = assemble(th)
        g, _ = _g(M, K, Z, D, w, eta, budget if use_eta else None, logdet_D)
        return g, K, Z, eta, M

    def feasible(th: Array) -> bool:
        if d and float(np.linalg.eigvalsh(_y_matrix(th, pairs, d))[0]) < 0.0:
            return False
        return not (use_eta and th[-1] < 0.0)

    g, K, Z, eta, M = gval(theta)
    if not np.isfinite(g):
        # shrink the fitted Z/eta towards 0 until M > 0
        for s in (0.5, 0.25, 0.1, 0.0):
            g, K, Z, eta, M = gval(s * theta)
            if np.isfinite(g):
                theta = s * theta
                break
        else:
            return None
    for _ in range(steps if theta.size else 0):
        Minv = np.linalg.inv(M)
        A = [Minv @ Mj for Mj in Md]
        grad = np.array([-0.5 * w * float(np.trace(Aj)) for Aj in A]) + lin
        H = np.array([[0.5 * w * float(np.sum(Ai * Aj.T)) for Aj in A] for Ai in A])
        try:
            step = -np.linalg.solve(H + 1e-14 * np.trace(H) * np.eye(len(A)), grad)
        except np.linalg.LinAlgError:
            break
        dec = -float(grad @ step)
        if not dec > 1e-16 * (1.0 + abs(g)):
            break
        t = 1.0
        while t > 1e-8:
            th = theta + t * step
            if feasible(th):
                g2, K2, Z2, eta2, M2 = gval(th)
                if np.isfinite(g2) and g2 <= g - 0.25 * t * dec:
                    theta, g, K, Z, eta, M = th, g2, K2, Z2, eta2, M2
                    break
            t *= 0.5
        else:
            break
    return g, K, Z, eta
