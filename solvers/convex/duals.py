"""Lagrange duals evaluated exactly: the motor-power relaxation's, and the least-power program's.

**Motor power** (``docs/math.md``, Sec 7a). The lifted relaxation of
``w PI() - lam StatePower() - mu MotorPower()`` with budgets ``Tr S <= P_s``, ``E|a|^2 <= P_m``

    maximise  w/2 log det S - w/2 log det D - lam Tr S - mu (Tr X + Tr Sk)
    s.t.      S = T S T^T + V Y T^T + T Y^T V^T + V X V^T + D,   [[X, Y], [Y^T, S]] >= 0

(``Y = C S``, ``X >= C S C^T``) has, for a symmetric multiplier ``K`` of the equality and
``eta_s, eta_m >= 0`` of the budgets, with ``mu' = mu + eta_m`` and ``lam' = lam + eta_s``,

    W11 = mu' I + V^T K V,   W12 = V^T K T,   W22 = W12^T W11^-1 W12   (the least PSD completion),
    M   = lam' I - K + T^T K T - W22,
    g   = -w/2 log det(2 M / w) - w n / 2 - <K, D> - w/2 log det D - mu Tr Sk + eta_s P_s + eta_m (P_m - Tr Sk),

an upper bound on the relaxation (weak duality) whenever ``W11 > 0`` and ``M > 0``; the
relaxation bounds every controller. :func:`relaxation_bound` evaluates ``g`` in double
precision after checking both (``W22`` is lifted by a rounding-level multiple of ``I`` so that
the multiplier block is PSD, which only lowers ``M``). Dual points come from a candidate
controller (the Stein equation ``K = R^T K R + lam' I + mu' C^T C - w/2 Sigma^-1`` of the
closed loop, exact at a stationary point), from a covariance (the Riccati equation
``K = T^T K T - T^T K V W11^-1 V^T K T + lam' I - w/2 S^-1``), or from the conic solver's
multipliers; every one is checked, the least valid bound is kept.

**No PI term** (``w = 0``, ``- lam StatePower()``): ``K = lam (X - X V (V^T X V)^+ V^T X)`` with
``X = R^T X R + I`` at the candidate, shrunk until ``Z = lam I - K + T^T K T >= 0``, gives the
bound ``-lam (Tr D + <T^T K T, D> / lam)`` of the exact program.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from pictl import AccuracyWarning, Budget, LinearLoop, PictlError, SchurLyapunov, StatePower, evaluate
from solvers.convex.problem import ConvexSpec

__all__ = [
    "MotorCertificate", "certify_motor", "excess_allowance", "floor_bound", "lifted_certificate", "relaxation_bound",
]

Array = NDArray[np.float64]

#: ``W22`` is lifted by this multiple of ``(1 + |W22|)`` so that the multiplier block is PSD in floating point.
_LIFT = 1e-13


@dataclass(frozen=True)
class MotorCertificate:
    """The least valid bound found for the motor-power relaxation.

    Attributes
    ----------
    bound : float
        ``g`` at the best dual point (inf when none was valid).
    valid : bool
    reason : str
        Which dual point gave the bound, or why none did.
    K : ndarray or None
    eta : tuple of float
        ``(eta_s, eta_m)``.
    seconds : float
    """

    bound: float
    valid: bool
    reason: str
    K: Array | None = None
    eta: tuple[float, float] = (0.0, 0.0)
    seconds: float = 0.0


def _weight(spec: ConvexSpec, scale: float) -> float:
    """The PI weight of the dual: ``w``, or for ``w = 0`` a small one (on ``S >= D``, adding
    ``eps/2 (log det S - log det D) >= 0`` only raises the objective, so its dual still bounds)."""
    return spec.w if spec.w > 0 else 1e-9 * max(1.0, scale)


def relaxation_bound(
    loop: LinearLoop, K: Array, spec: ConvexSpec, eta_s: float = 0.0, eta_m: float = 0.0, *, w: float | None = None
) -> tuple[float, str]:
    """The dual value ``g(K, eta)`` of the lifted motor-power relaxation, with its checks.

    Parameters
    ----------
    loop : pictl.LinearLoop
    K : ndarray (n, n)
        Multiplier of the covariance equation (symmetrised here).
    spec : ConvexSpec
        ``w, lam, mu`` and the budgets.
    eta_s, eta_m : float
        Budget multipliers (>= 0; ignored without the budget).
    w : float, optional
        PI weight used in the dual (default ``spec.w``; must be > 0).

    Returns
    -------
    (bound, reason)
        ``inf`` and a reason when the point is not dual feasible.
    """
    T, V, D = loop.T, loop.V, loop.noise_covariance
    n, m = V.shape
    w = spec.w if w is None else w
    eta_s = eta_s if spec.state_budget is not None else 0.0
    eta_m = eta_m if spec.motor_budget is not None else 0.0
    if not (w > 0 and eta_s >= 0 and eta_m >= 0 and np.all(np.isfinite(K))):
        return float("inf"), f"needs w > 0, eta >= 0 and a finite K (w = {w:g}, eta = {eta_s:g}, {eta_m:g})"
    Ks = 0.5 * (K + K.T)
    W11 = (spec.mu + eta_m) * np.eye(m) + V.T @ Ks @ V
    W11 = 0.5 * (W11 + W11.T)
    try:
        L = np.linalg.cholesky(W11)
    except np.linalg.LinAlgError:
        return float("inf"), "W11 = mu' I + V^T K V is not positive definite"
    G = sla.solve_triangular(L, V.T @ Ks @ T, lower=True)
    W22 = G.T @ G
    W22 = 0.5 * (W22 + W22.T) + _LIFT * (1.0 + float(np.abs(W22).max(initial=0.0))) * np.eye(n)
    M = (spec.lam + eta_s) * np.eye(n) - Ks + T.T @ Ks @ T - W22
    M = 0.5 * (M + M.T)
    try:
        LM = np.linalg.cholesky(2.0 * M / w)
    except np.linalg.LinAlgError:
        return float("inf"), "M = lam' I - K + T^T K T - W22 is not positive definite"
    trSk = float(np.trace(loop.motor_noise))
    g = (-w * float(np.sum(np.log(np.diag(LM)))) - 0.5 * w * n - float(np.sum(Ks * D))
         - 0.5 * w * float(loop.noise_logdet) - spec.mu * trSk)
    if spec.state_budget is not None:
        g += eta_s * spec.state_budget
    if spec.motor_budget is not None:
        g += eta_m * (spec.motor_budget - trSk)
    return float(g), ""


def _stein_family(loop: LinearLoop, C: Array, spec: ConvexSpec, w: float) -> tuple[Array, Array, Array] | None:
    """``K(eta) = K0 + eta_s Ks + eta_m Km`` from the Stein equation of ``R = T + V C``.

    Only a candidate: the dual point built from it is repaired to feasibility and its value
    evaluated exactly, so an :class:`pictl.AccuracyWarning` of these solves (a local optimum
    near the stability boundary) is not shown.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AccuracyWarning)
        try:
            ev = evaluate(loop, C)
            lyap = SchurLyapunov(loop.closed_loop(C))
        except (PictlError, np.linalg.LinAlgError, ValueError):
            return None
        Sinv = np.linalg.inv(ev.Sigma)
        CtC = C.T @ C
        K0 = lyap.solve_adjoint(spec.lam * np.eye(loop.n) + spec.mu * CtC - 0.25 * w * (Sinv + Sinv.T))
        return K0, lyap.solve_adjoint(np.eye(loop.n)), lyap.solve_adjoint(CtC)


def _riccati(loop: LinearLoop, Sigma: Array, spec: ConvexSpec, w: float, eta_s: float, eta_m: float) -> Array | None:
    """``K`` of the Riccati equation whose dual point is optimal when ``Sigma`` is the relaxation's optimum."""
    Sinv = np.linalg.inv(0.5 * (Sigma + Sigma.T))
    Q = (spec.lam + eta_s) * np.eye(loop.n) - 0.25 * w * (Sinv + Sinv.T)
    mu = spec.mu + eta_m
    if not mu > 0:  # the exact program (no motor term): the cheap-control limit, regularised
        mu = 1e-10 * float(np.abs(Q).max())
    try:
        K = sla.solve_discrete_are(loop.T, loop.V, Q, mu * np.eye(loop.m))
    except (np.linalg.LinAlgError, ValueError):
        return None
    return K if np.all(np.isfinite(K)) else None


def _best_eta(
    f: Callable[[float, float], float], eta0: tuple[float, float], spec: ConvexSpec
) -> tuple[float, tuple[float, float]]:
    """Least ``f(eta_s, eta_m)`` by a coordinate search from ``eta0`` (any point is a valid bound).

    Per budget: ``eta0``, 0 and a logarithmic grid over ``[1e-10, 10 (eta0 + 1)]`` (a budget
    that is barely active needs a small positive multiplier to make ``W11`` definite), then a
    bounded scalar search around the best grid point.
    """
    eta = [max(0.0, eta0[0]), max(0.0, eta0[1])]

    def safe(e: list[float]) -> float:
        v = float(f(*e))
        return v if np.isfinite(v) else float("inf")

    best = safe(eta)
    for _ in range(2):
        for i, present in enumerate((spec.state_budget is not None, spec.motor_budget is not None)):
            if not present:
                continue

            def along(x: float, i: int = i) -> float:
                e = list(eta)
                e[i] = x
                return safe(e)

            grid = np.concatenate([[0.0], np.geomspace(1e-10, 10.0 * (eta[i] + 1.0), 21)])
            vals = np.array([along(float(x)) for x in grid])
            k = int(np.argmin(vals))
            if np.isfinite(vals[k]):
                lo, hi = float(grid[max(k - 1, 0)]), float(grid[min(k + 1, grid.size - 1)])
                from scipy.optimize import minimize_scalar  # loaded when used: it slows `import solvers`

                r = minimize_scalar(lambda x: min(along(x), 1e300), bounds=(lo, hi), method="bounded",
                                    options={"xatol": 1e-12 * (1.0 + hi)})
                for x, v in ((float(grid[k]), float(vals[k])), (float(r.x), along(float(r.x)))):
                    if v < best:
                        best, eta[i] = v, x
    return best, (eta[0], eta[1])


def certify_motor(
    loop: LinearLoop,
    spec: ConvexSpec,
    *,
    controllers: Sequence[Array] = (),
    covariances: Sequence[Array] = (),
    multipliers: Sequence[tuple[Array, float, float]] = (),
    eta0: tuple[float, float] = (0.0, 0.0),
    scale: float = 1.0,
) -> MotorCertificate:
    """The least valid relaxation bound over dual points built from the given sources.

    Parameters
    ----------
    loop : pictl.LinearLoop
    spec : ConvexSpec
        With a motor term or budget.
    controllers : sequence of ndarray (m, n)
        Stabilising candidates (Stein dual points; the budget multipliers are searched).
    covariances : sequence of ndarray (n, n)
        Relaxed covariances (Riccati dual points at ``eta0`` and nearby).
    multipliers : sequence of (K, eta_s, eta_m)
        Dual points from a solver, either sign of ``K`` tried.
    eta0 : (float, float)
        Start of the budget-multiplier search.
    scale : float
        Size of the objective (for the small PI weight when ``w = 0``).
    """
    t0 = time.perf_counter()
    w = _weight(spec, scale)
    best: tuple[float, str, Array | None, tuple[float, float]] = (float("inf"), "no dual point was valid", None,
                                                                  (0.0, 0.0))
    reasons: list[str] = []

    def keep(g: float, what: str, K: Array | None, eta: tuple[float, float]) -> None:
        nonlocal best
        if np.isfinite(g) and g < best[0]:
            best = (g, what, K, eta)

    for j, C in enumerate(controllers):
        fam = _stein_family(loop, np.asarray(C, dtype=float), spec, w)
        if fam is None:
            reasons.append(f"controller {j}: not stabilising")
            continue
        K0, Ks, Km = fam

        def g_c(es: float, em: float, K0: Array = K0, Ks: Array = Ks, Km: Array = Km) -> float:
            return relaxation_bound(loop, K0 + es * Ks + em * Km, spec, es, em, w=w)[0]

        g, eta = _best_eta(g_c, eta0, spec)
        keep(g, f"Stein dual point of candidate controller {j}", K0 + eta[0] * Ks + eta[1] * Km, eta)
    for j, S in enumerate(covariances):

        def g_s(es: float, em: float, S: Array = S) -> float:
            K = _riccati(loop, S, spec, w, es, em)
            return float("inf") if K is None else relaxation_bound(loop, K, spec, es, em, w=w)[0]

        g, eta = _best_eta(g_s, eta0, spec)
        K = _riccati(loop, S, spec, w, *eta)
        keep(g, f"Riccati dual point of relaxed covariance {j}", K, eta)
    for j, (K, es, em) in enumerate(multipliers):
        for sign in (1.0, -1.0):
            g, _ = relaxation_bound(loop, sign * K, spec, es, em, w=w)
            keep(g, f"solver multipliers {j}", sign * K, (es, em))
    secs = time.perf_counter() - t0
    if not np.isfinite(best[0]):
        return MotorCertificate(float("inf"), False, "; ".join(reasons) or best[1], seconds=secs)
    return MotorCertificate(best[0], True, f"{best[1]} (eta = {best[3][0]:.3g}, {best[3][1]:.3g})", K=best[2],
                            eta=best[3], seconds=secs)


def floor_bound(loop: LinearLoop, C: Array, lam: float) -> float:
    """A dual bound on ``max -lam Tr Sigma`` (the exact program without a PI term) from a candidate C.

    ``inf`` when C does not stabilise the loop or ``lam <= 0``.
    """
    if not lam > 0:
        return float("inf")
    try:
        X = SchurLyapunov(loop.closed_loop(C)).solve_adjoint(np.eye(loop.n))
    except (PictlError, np.linalg.LinAlgError, ValueError):
        return float("inf")
    T, V, D = loop.T, loop.V, loop.noise_covariance
    XV = X @ V
    Kp = X - XV @ np.linalg.pinv(V.T @ XV) @ XV.T
    Kp = 0.5 * (Kp + Kp.T)
    P = np.eye(loop.n) - V @ np.linalg.pinv(V)  # K = P K P exactly (K V = 0 up to rounding)
    Kp = P @ Kp @ P
    H = T.T @ Kp @ T - Kp
    lo = float(np.linalg.eigvalsh(0.5 * (H + H.T))[0])
    t = 1.0 if lo >= -(1.0 - 1e-12) else (1.0 - 1e-12) / -lo  # Z = lam (I + t H) >= 0
    return float(-lam * (np.trace(D) + t * float(np.sum((T.T @ Kp @ T) * D))))


def excess_allowance(loop: LinearLoop, C: Array, spec: ConvexSpec, eta: tuple[float, float]) -> float:
    """``eta_s (Tr Sigma - P_s)_+ + eta_m (E|a|^2 - P_m)_+`` at C: added to a dual bound, it still
    bounds every feasible controller and also the value at C when C slightly exceeds a budget."""
    try:
        ev = evaluate(loop, C)
    except (PictlError, np.linalg.LinAlgError, ValueError):
        return float("inf")
    out = 0.0
    if spec.state_budget is not None:
        out += eta[0] * max(0.0, float(np.trace(ev.Sigma)) - spec.state_budget)
    if spec.motor_budget is not None:
        motor = float(np.trace(C @ ev.Sigma @ C.T) + np.trace(loop.motor_noise))
        out += eta[1] * max(0.0, motor - spec.motor_budget)
    return out


def lifted_certificate(
    loop: LinearLoop, spec: ConvexSpec, cons: Sequence[Budget], C: Array, multipliers: Sequence[float], value: float
) -> MotorCertificate:
    """The lifted program's dual at a local optimum ``C`` (budget multipliers start the search).

    The bound includes :func:`excess_allowance`, so it bounds the value at C as well.
    """
    eta = [0.0, 0.0]
    for c, mult in zip(cons, multipliers, strict=False):
        eta[0 if isinstance(c.term, StatePower) else 1] = abs(float(mult))
    out = certify_motor(loop, spec, controllers=[C], eta0=(eta[0], eta[1]), scale=abs(value))
    if not out.valid:
        return out
    return MotorCertificate(out.bound + excess_allowance(loop, C, spec, out.eta), True, f"lifted dual: {out.reason}",
                            K=out.K, eta=out.eta, seconds=out.seconds)
