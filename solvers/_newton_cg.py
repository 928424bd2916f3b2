"""A second-order local route over C: trust-region Newton with preconditioned Steihaug CG.

Every product with the Hessian is exact (:meth:`pictl.Objective.hessian_at`, two Stein solves on
the Schur factors of ``R = T + V C`` that the value and gradient already paid for, Eq. 13), so a
Newton step costs one Schur factorisation plus a few triangular solves per CG iteration. The
trust region lives in the norm of the preconditioner (:func:`preconditioner`): for one-step PI
with state and motor power a sum of two Kronecker products approximating the Hessian's own terms,

    M[dC] = 2 (mu I - V^T G V) dC Sigma + w (V^T Sigma^{-1} V) dC (Sigma R^T Sigma^{-1} R Sigma)

(:class:`KroneckerSumPreconditioner`, ``docs/math.md`` Sec 3; at the optima of ``PI - lam
StatePower`` at n = 50 it cuts the condition number 3-65x against the form below; certified
optima at n = 100-200 took 0.11-0.33x the L-BFGS-B baseline's time against 0.26-0.39x), else

    M[dC] = (V^T Q V) dC Sigma,   Q = R^T Q R + I,

the Kronecker part of the Hessian of the state-power term (:class:`Preconditioner`; positive
definite; measured at n = 30, m = 3 it cuts the condition number of the bulk of the Hessian at
the optimum by about 4x). The first step is Newton's own (CG without a trust region, to its
tolerance or to negative curvature) and its length sets the radius (never below the
gradient-sized radius a start would otherwise have after a success, never above it after a
failure), so a warm start near an optimum is not held to a few short steps. A trial point
outside the stable region (spectral radius >= 1, Eq. 13 has no solution), or so close to it that
the Lyapunov solve misses pictl's accuracy target, is rejected and the radius shrinks, so every
iterate is stable and accurately evaluated. Negative curvature (the objective is not
concave in C far from the optimum) ends the CG on the trust-region boundary (Steihaug-Toint).
In the end game (gradient within ``FLOOR_GTOL`` of ``gtol``) a step whose predicted increase is
at the rounding of the value (``NOISE``) is accepted when it shrinks the gradient's max-norm and
does not lower the value beyond that rounding: the values can no longer judge it, the gradient can
(and the trust radius stays: the ratio of two rounding errors says nothing of the model).

The stopping test is L-BFGS-B's: the max-norm of the gradient at most ``gtol``. A run whose trial
points keep missing the accuracy target (``STALL_INACCURATE`` of them: an optimum beyond what
double precision evaluates in C, at the stability boundary) stops with a message starting with
``STALLED``, so that the caller hands over to a lifted route instead of creeping on.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar, cast

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from pictl import AccuracyWarning, HessianAtPoint, LinearLoop, LoopEvaluation, Objective, PictlError, evaluate

__all__ = ["STALLED", "KroneckerSumPreconditioner", "Metric", "NewtonOutcome", "Preconditioner", "evaluate_trial",
           "newton_cg", "preconditioner", "preferred_method", "stationarity_tol", "steihaug"]

Array = NDArray[np.float64]

RADIUS0 = 1.0
ETA_MAX = 0.5
#: Newton-CG gives up once this many trial points missed the Lyapunov accuracy target: the
#: iterates creep along the stability boundary (an optimum with 1 - rho beyond what double
#: precision evaluates, for example under a tiny state-power penalty), where the lifted routes are
#: the ones that reach it (measured: n = 30, m = 3, lam = 1e-6: 359 iterations over 30 s, 39 such
#: trial points, had gained 74 of the 103 nats to the optimum; the lifted Newton route took 7 s).
STALL_INACCURATE = 10
#: The words that start the message of a run stopped by ``STALL_INACCURATE``.
STALLED = "stalled at the stability boundary"
#: CG stops once the model's gradient at the step is below this fraction of ``gtol``.
ENOUGH = 0.1
#: A predicted increase below this times ``1 + |f|`` is at the rounding of the value (a few
#: hundred ulps of it): such a step is judged by the gradient it leads to, not by the values.
NOISE = 1e-13
#: ... only within this factor of ``gtol`` (far from a stationary point, a tiny predicted increase
#: relative to a huge value is the stability boundary's business, not rounding).
FLOOR_GTOL = 1000.0

#: The eigenvalues of ``V^T Q V`` are floored at this fraction of the largest: an exactly
#: rank-deficient V (two actuators that move the state alike) leaves it singular up to rounding,
#: where its Cholesky factor fails or amplifies the rounding of the gradient. Measured on two
#: loops (n = 8, m = 3) with a third actuator ``v_0 + eps z``, eps in 0..1e-3, for ``PI - 0.1 SP``
#: with and without motor power: 3 of 24 runs missed gtol = 1e-9 at 1e-12, 8 at 1e-15 (rounding),
#: 3 at 1e-10, 2 at 1e-8 and 3 at 1e-6; at eps = 1e-6 the floors 1e-8 and 1e-6 took 400-1000
#: iterations where 1e-12 took 18-48 (one miss): a floor that high shortens the long, paying steps
#: along the actuators' difference.
EIG_FLOOR = 1e-12
#: :class:`KroneckerSumPreconditioner` stands aside when ``V^T Sigma^-1 V`` has a condition number
#: beyond ``1 / KRON_RCOND``: its generalised eigenvectors, and with them the agreement of
#: ``apply`` and ``solve``, degrade (a review measured ``|M^-1 M - I|`` 1.5e-6 at a condition
#: number of 2.5e7, 1.8e-4 at 2.5e9, 3.7e-3 at 8.2e9).
KRON_RCOND = 1e-6
#: ... and beyond this spectral radius of R, where ``Sigma R^T Sigma^-1 R Sigma`` misses how a change
#: of Sigma carries through ``R dSigma R^T`` (about ``1 / (1 - rho^2)`` for a normal R, more for a
#: non-normal one, so the switch is a measured rule, not a bound), which ``V^T Q V`` holds. On 30
#: random loops near the stability boundary (n = 8-20, m = n/2..n, ``PI - lam StatePower`` with
#: lam log-uniform in 1e-4..1e-2, Newton-CG from C = 0, gtol 1e-9, 500 iterations; 2026-12-25)
#: 18 runs converged with the Kronecker-sum form throughout (12 ending below the best value of
#: the three variants), 18 with :class:`Preconditioner` throughout (8 below) and 19 with this
#: switch (1 below), in 1.03x the time of the second.
RHO_KRON = 0.99

_F = TypeVar("_F", bound=Callable[..., Any])

_ERRORS = (PictlError, np.linalg.LinAlgError, ValueError, FloatingPointError)


@dataclass(frozen=True)
class NewtonOutcome:
    """End of a trust-region Newton run (maximisation).

    Attributes
    ----------
    C : ndarray (m, n)
    value : float
    grad_max : float
        Max-norm of the gradient at ``C``.
    iterations : int
        Newton (outer) iterations.
    products : int
        Hessian-vector products (CG iterations).
    evaluations : int
        Points evaluated (accepted or not).
    converged : bool
        ``grad_max <= gtol``.
    message : str
    stalled : bool
        Stopped by ``STALL_INACCURATE`` (the message then starts its reason with :data:`STALLED`).
    evaluation : pictl.LoopEvaluation or None
        The loop at ``C`` when ``C`` is an accepted trial point, whose value met pictl's accuracy
        target (:func:`evaluate_trial`); None when the run ended at its start. A caller's end check
        reuses its Schur factorisation and forward solve. Not pickled or copied (None after
        unpickling, ``copy.copy`` and ``copy.deepcopy``).
    """

    C: Array
    value: float
    grad_max: float
    iterations: int
    products: int
    evaluations: int
    converged: bool
    message: str
    stalled: bool = False
    evaluation: LoopEvaluation | None = field(default=None, repr=False, compare=False)

    def __getstate__(self) -> dict[str, Any]:
        """Pickled without :attr:`evaluation`, a cache of the factorisation (large; LAPACK handles do not pickle)."""
        return {**self.__dict__, "evaluation": None}


def preferred_method(objective: Objective) -> str:
    """The faster unconstrained local route over C for ``objective``, by measurement (bench/bench_scale.py).

    ``"newton-cg"`` when every PI term is one-step (n = 100-200: 0.25-0.5x the time of L-BFGS-B),
    else ``"lbfgs+newton-cg"``: for ``PI(2)`` at n = 100, m = 50 Newton-CG from the start took
    2.1x L-BFGS-B's time (a long non-concave phase of about 200 trust-region steps with 5300
    Hessian-vector products), L-BFGS-B alone stalled at a gradient of 7.9e-7 after 2369
    iterations (34 s), and L-BFGS-B to 1e-3 then Newton-CG reached 1.8e-10 in 26 s.
    """
    one_step = objective.weights().tau_max == 1
    return "newton-cg" if one_step else "lbfgs+newton-cg"


class Preconditioner:
    """``M[dC] = A dC Sigma`` with ``A = V^T Q V`` and its inverse (Cholesky of both factors).

    With a rank-deficient ``V`` (actuators that move the state alike) ``A`` is singular: the
    directions of C that ``V`` annihilates leave ``R`` unchanged. Its eigenvalues are then
    floored at ``EIG_FLOOR`` times the largest, which leaves its eigenvectors (and so the range
    of ``V^T``) as they are.
    """

    def __init__(self, ev: LoopEvaluation) -> None:
        V = ev.loop.V
        Q = ev.lyap.solve_adjoint(np.eye(ev.loop.n))
        A = V.T @ Q @ V
        self.A = 0.5 * (A + A.T)
        self.S = ev.Sigma
        e, Ue = np.linalg.eigh(self.A)
        floor = EIG_FLOOR * max(float(e[-1]), 1e-300)
        if not e[0] > floor:
            self.A = (Ue * np.maximum(e, floor)) @ Ue.T
        self._a = sla.cho_factor(self.A, lower=True, check_finite=False)
        self._s = sla.cho_factor(self.S, lower=True, check_finite=False)

    def apply(self, X: Array) -> Array:
        return np.asarray(self.A @ X @ self.S, dtype=np.float64)

    def solve(self, X: Array) -> Array:
        Y = sla.cho_solve(self._a, X, check_finite=False)
        return np.asarray(sla.cho_solve(self._s, Y.T, check_finite=False).T, dtype=np.float64)


class KroneckerSumPreconditioner:
    """``M[dC] = A1 dC Sigma + A2 dC B2``: Kronecker terms of the Hessian of ``w PI - lam SP - mu MP``.

    Differentiating the gradient ``2 V^T G R Sigma + C_bar`` (``G`` the adjoint state, ``C_bar =
    -2 mu C Sigma`` from motor power) along ``dC`` gives ``2 (V^T G V - mu I) dC Sigma`` among
    other terms, and the curvature of ``(w/2) ln det Sigma`` gives ``(w/2) <Sigma^{-1} dSigma
    Sigma^{-1}, dSigma>`` with ``dSigma = X + X^T + R dSigma R^T``, ``X = V dC Sigma R^T`` (Eq. 13).
    The approximation drops the propagation ``R dSigma R^T`` (it grows like ``1 / (1 - rho^2)``
    for a normal R, ``rho`` its spectral radius, and more for a non-normal one: 6.4 against 2.4 at
    the optimum of the tests' ``random_loop(12, 2, seed=5)``; hence the switch ``RHO_KRON`` in
    :func:`preconditioner`) and, of ``(w/2) <Sigma^{-1} (X + X^T) Sigma^{-1}, X + X^T> = w <dC,
    A2 dC B2> + w tr(Sigma^{-1} X Sigma^{-1} X)``, the second term, which is no Kronecker product
    (measured -4 % to +41 % of the first). The Kronecker parts make the negated Hessian's
    approximation

        A1 = 2 (mu I - V^T G V),   A2 = w V^T Sigma^{-1} V,   B2 = Sigma R^T Sigma^{-1} R Sigma.

    Both pairs are diagonalised together (``A1 u = a A2 u``, ``B2 v = b Sigma v``), so that
    ``M = (A2 U (x) Sigma W) diag(a_i + b_j) (U^T A2 (x) W^T Sigma)`` and its inverse cost four
    small products. The generalised eigenvalues ``a`` are floored at ``FLOOR`` times the largest of
    ``a`` and ``b``. The floor is not only a safeguard away from an optimum, where ``A1`` need not
    be positive definite: at a stationary point of ``w PI - lam StatePower`` (``mu = 0``) with ``R``
    invertible the gradient ``2 V^T G R Sigma = 0`` makes ``V^T G`` vanish, so ``A1`` is zero
    there, and with ``k`` zero singular values of ``R`` its rank is at most ``k``: the floor
    stands in for ``A1`` on the other ``m - k`` directions (measured at the optima of
    ``random_loop(50, 5, seed=2012, spectral_radius=0.8)``: k = 4 / 5 / 5 at lam = 0.12 / 0.15 /
    0.2 with 1 / 1 / 0 eigenvalues floored; ``random_loop(10, 4, seed=1)``, lam = 0.1: k = 0, all
    4 floored).

    Measured at the optima of ``PI - lam StatePower`` on ``random_loop(50, 5, seed=2012,
    spectral_radius=0.8)`` (the benchmark's loop; lam = 0.12, 0.15, 0.2) the condition number of
    ``M^{-1} H`` on the range of H (4 / 0 / 0 exactly flat directions left out) is 169 / 67 / 16,
    against 498 / 4360 / 103 with :class:`Preconditioner`.

    Parameters
    ----------
    hess : pictl.HessianAtPoint
        The point (its adjoint state and Schur factors).
    w : float
        Weight of ``PI()`` (> 0).
    mu : float
        Motor-power penalty (``K = ... - mu MotorPower()``).
    """

    FLOOR = 1e-3

    def __init__(self, hess: HessianAtPoint, w: float, mu: float = 0.0) -> None:
        ev = hess.ev
        Vs = ev.V_schur
        L = ev.Y_cho[0]  # Y = U^T Sigma U = L L^T
        A1 = 2.0 * (mu * np.eye(ev.loop.m) - Vs.T @ hess.adjoint_schur @ Vs)
        A2 = w * (Vs.T @ ev.Y_inv @ Vs)
        A2 = 0.5 * (A2 + A2.T)
        e2 = np.linalg.eigvalsh(A2)
        if not e2[0] > KRON_RCOND * e2[-1]:  # (nearly) rank-deficient V: Preconditioner's floor instead
            raise np.linalg.LinAlgError(f"V^T Sigma^-1 V has a condition number beyond {1 / KRON_RCOND:g}")
        X = sla.solve_triangular(L, ev.lyap.S @ L, lower=True, check_finite=False)  # L^-1 S L
        b, Wt = np.linalg.eigh(X.T @ X)  # B2 relative to Y: (L^-1 S L)^T (L^-1 S L)
        a, Ua = sla.eigh(0.5 * (A1 + A1.T), A2, check_finite=False)
        b = np.maximum(b, 0.0)
        a = np.maximum(a, self.FLOOR * max(float(a[-1]), float(b[-1]), 1e-300))
        self.d = a[:, None] + b[None, :]
        Ws = sla.solve_triangular(L, Wt, lower=True, trans="T", check_finite=False)  # W^T Y W = I
        U = ev.lyap.U
        self._Ua = Ua
        self._W = U @ Ws
        self._Fa = A2 @ Ua
        self._Fb = U @ (L @ Wt)  # Sigma W = U Y Ws = U L Wt

    def apply(self, X: Array) -> Array:
        return np.asarray(self._Fa @ (((self._Fa.T @ X) @ self._Fb) * self.d) @ self._Fb.T, dtype=np.float64)

    def solve(self, X: Array) -> Array:
        return np.asarray(self._Ua @ (((self._Ua.T @ X) @ self._W) / self.d) @ self._W.T, dtype=np.float64)


#: The preconditioners of the Newton steps (the trust region lives in their norm).
Metric = Preconditioner | KroneckerSumPreconditioner


def preconditioner(objective: Objective, hess: HessianAtPoint) -> Metric:
    """The preconditioner of the Newton steps at ``hess``'s point.

    :class:`KroneckerSumPreconditioner` for ``w PI() - lam StatePower() - mu MotorPower()`` with
    ``w > 0`` (the terms whose Hessian it approximates) at spectral radii of R up to ``RHO_KRON``
    and a well-conditioned ``V^T Sigma^-1 V`` (``KRON_RCOND``), else :class:`Preconditioner`.
    """
    wts = objective.weights()
    if (wts.w > 0 and set(wts.pi) == {1} and wts.decay == 0 and not wts.unknown
            and hess.ev.lyap.spectral_radius <= RHO_KRON):
        try:
            return KroneckerSumPreconditioner(hess, wts.w, -wts.motor)
        except (np.linalg.LinAlgError, ValueError):  # V^T Sigma^-1 V ill-conditioned (V nearly rank deficient)
            pass
    return Preconditioner(hess.ev)


def evaluate_trial(loop: LinearLoop, objective: Objective, C: Array) -> tuple[LoopEvaluation, float] | str:
    """The trial point evaluated, or why not: ``"inaccurate"`` below pictl's accuracy target, else ``"unstable"``.

    A trial point so close to the stability boundary that the Lyapunov solve misses its accuracy
    target (:class:`pictl.AccuracyWarning`) is rejected like an unstable one, so the radius
    shrinks and every iterate's value is accurate to 1e-9.
    """
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", AccuracyWarning)
            ev = LoopEvaluation(loop, C)
            v = float(objective.evaluate(ev))
    except AccuracyWarning:
        return "inaccurate"
    except _ERRORS:
        return "unstable"
    return (ev, v) if np.isfinite(v) else "unstable"


def steihaug(
    hess: HessianAtPoint, prec: Metric, g: Array, radius: float, tol: float, max_cg: int,
    enough: float = 0.0,
) -> tuple[Array, Array, bool, int]:
    """Approximately minimise ``-<g, p> - <p, H p> / 2`` (H the objective's Hessian) within ``|p|_M <= radius``.

    CG stops when the preconditioned residual is at most ``tol``, or when the model's gradient
    at ``p`` has max-norm at most ``enough`` (the step then reaches the outer stopping test, and
    further CG iterations would only polish below it).

    With ``radius = inf`` there is no trust region: CG solves ``-H p = g`` and ``on_boundary``
    reports negative curvature (``p`` is then the last iterate before it).

    Returns ``(p, Hp, on_boundary, cg_iterations)``; ``Hp`` is the objective's Hessian applied to ``p``.
    """
    # minimise q(p) = <r0, p> + <p, B p> / 2 with r0 = -g, B = -H (the negated objective)
    p = np.zeros_like(g)
    Bp = np.zeros_like(g)
    r = -g
    z = prec.solve(r)
    d = -z
    rz = float(np.sum(r * z))
    k = 0
    for k in range(1, max_cg + 1):
        Bd = -hess.product(d)
        dBd = float(np.sum(d * Bd))
        if dBd <= 0.0:
            if not np.isfinite(radius):  # no trust region: report the negative curvature, at p
                return p, -Bp, True, k
            tau = _to_boundary(prec, p, d, radius)
            return p + tau * d, -(Bp + tau * Bd), True, k
        alpha = rz / dBd
        p_new = p + alpha * d
        if np.isfinite(radius) and float(np.sum(p_new * prec.apply(p_new))) >= radius * radius:
            tau = _to_boundary(prec, p, d, radius)
            return p + tau * d, -(Bp + tau * Bd), True, k
        p, Bp = p_new, Bp + alpha * Bd
        r = r + alpha * Bd
        z = prec.solve(r)
        rz_new = float(np.sum(r * z))
        if rz_new <= tol * tol or float(np.max(np.abs(r))) <= enough:
            break
        d = -z + (rz_new / rz) * d
        rz = rz_new
    return p, -Bp, False, k


def _to_boundary(prec: Metric, p: Array, d: Array, radius: float) -> float:
    """``tau >= 0`` with ``|p + tau d|_M = radius``."""
    Mp, Md = prec.apply(p), prec.apply(d)
    a = float(np.sum(d * Md))
    b = 2.0 * float(np.sum(p * Md))
    c = float(np.sum(p * Mp)) - radius * radius
    disc = max(b * b - 4.0 * a * c, 0.0)
    return (-b + np.sqrt(disc)) / (2.0 * a) if a > 0 else 0.0


def _steering_quietly(fn: _F) -> _F:
    """Run ``fn`` with :class:`pictl.AccuracyWarning` silenced.

    Gradients, Hessian-vector products and the preconditioner only steer the Newton steps, so
    their accuracy warnings near the stability boundary are not shown; every accepted value is
    checked to pictl's accuracy target (:func:`evaluate_trial` turns the warning into a rejection).
    """

    @functools.wraps(fn)
    def run(*args: Any, **kwargs: Any) -> Any:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", AccuracyWarning)
            return fn(*args, **kwargs)

    return cast(_F, run)


@_steering_quietly
def newton_cg(
    loop: LinearLoop,
    objective: Objective,
    C0: Array,
    *,
    gtol: float = 1e-9,
    max_iter: int = 500,
    max_cg: int | None = None,
    start: LoopEvaluation | None = None,
) -> NewtonOutcome:
    """Maximise ``objective`` over C from a stabilising ``C0`` by trust-region Newton-CG.

    Parameters
    ----------
    loop : pictl.LinearLoop
    objective : pictl.Objective
        Any objective whose terms have second derivatives (all of pictl's).
    C0 : ndarray (m, n)
        Start; must give a stable loop.
    gtol : float
        Stop when the gradient's max-norm is at most this.
    max_iter : int
        Newton iterations.
    max_cg : int, optional
        CG iterations per Newton step (default ``m n``).
    start : pictl.LoopEvaluation, optional
        ``loop`` already evaluated at ``C0`` (its Schur factorisation is reused); ignored unless
        it is of this loop and exactly this ``C0``.

    Returns
    -------
    NewtonOutcome

    Raises
    ------
    pictl.PictlError
        ``C0`` does not give a stable loop (from the first evaluation).
    """
    m, n = loop.m, loop.n
    cg_cap = m * n if max_cg is None else max_cg
    ev = evaluate(loop, C0, reuse=start)
    moved = False
    hess = HessianAtPoint(objective, ev)
    f, C = hess.value, np.array(C0, dtype=float)
    prec = preconditioner(objective, hess)
    g = hess.gradient
    gnorm = float(np.sqrt(np.sum(g * prec.solve(g))))
    # the first step is Newton's own (CG to its tolerance or to negative curvature, no trust region);
    # its length sets the radius (a radius from the gradient's length held warm starts, whose
    # gradient is small, to several short steps before the full Newton step fitted)
    radius = np.inf
    start_radius = RADIUS0 * max(gnorm, 1e-3)  # what a gradient-sized first radius would be
    products = evaluations = inaccurate = 0
    stalled = False
    it = 0
    msg = "iteration limit"
    for it in range(1, max_iter + 1):
        gmax = float(np.max(np.abs(g))) if g.size else 0.0
        if gmax <= gtol:
            msg = f"gradient max-norm {gmax:.2e} <= gtol"
            it -= 1
            break
        # forcing sequence: superlinear convergence (eta ~ sqrt of the gradient's norm)
        tol = min(ETA_MAX, np.sqrt(gnorm)) * gnorm
        p, Hp, boundary, k = steihaug(hess, prec, g, radius, tol, cg_cap, ENOUGH * gtol)
        products += k
        if not np.isfinite(radius) and not np.any(p):
            # negative curvature at once: no Newton step to measure; the gradient-sized radius
            radius = start_radius
            p, Hp, boundary, k = steihaug(hess, prec, g, radius, tol, cg_cap, ENOUGH * gtol)
            products += k
        pred = float(np.sum(g * p) + 0.5 * np.sum(p * Hp))  # model increase
        evaluated = evaluate_trial(loop, objective, C + p)
        evaluations += 1
        trial = None if isinstance(evaluated, str) else evaluated
        if evaluated == "inaccurate":
            inaccurate += 1
            if inaccurate >= STALL_INACCURATE:
                msg = (f"{STALLED} ({inaccurate} trial points below the Lyapunov "
                       f"accuracy target, spectral radius {ev.lyap.spectral_radius:.9g})")
                stalled = True
                break
        ratio = -np.inf if trial is None or not pred > 0 else (trial[1] - f) / pred
        pnorm = float(np.sqrt(np.sum(p * prec.apply(p))))
        at_floor: HessianAtPoint | None = None
        if (trial is not None and not ratio > 1e-4 and 0.0 < pred <= NOISE * (1.0 + abs(f))
                and gmax <= FLOOR_GTOL * gtol):
            # the end game: the model's increase is below the rounding of f, so the values cannot
            # judge the step; the gradient can (the step counts when it shrinks its max-norm)
            try:
                at_floor = HessianAtPoint(objective, trial[0])
            except _ERRORS:  # pragma: no cover - the value at this point was finite
                at_floor = None
            if at_floor is not None and not (trial[1] >= f - NOISE * (1.0 + abs(f))
                                             and float(np.max(np.abs(at_floor.gradient))) < gmax):
                at_floor = None
        if not np.isfinite(radius):
            # after the first step: its length if it succeeded (or the gradient judged it), a
            # quarter of it if not, bounded by the gradient-sized radius a start would otherwise
            # have (never below it after a success: a tiny first step must not cap the next;
            # never above it after a failure)
            if not np.isfinite(pnorm):
                radius = start_radius
            elif ratio >= 0.25 or at_floor is not None:
                radius = max(pnorm, start_radius)
            else:
                radius = min(0.25 * pnorm, start_radius)
        elif at_floor is not None:
            pass  # judged by the gradient: the noisy ratio says nothing of the model, the radius stays
        elif ratio < 0.25:
            radius = 0.25 * pnorm
        elif ratio > 0.75 and boundary:
            radius = 2.0 * radius
        if trial is not None and (ratio > 1e-4 or at_floor is not None):
            ev, f = trial
            C = C + p
            moved = True
            try:
                hess = at_floor if at_floor is not None else HessianAtPoint(objective, ev)
                prev_prec, prec = prec, preconditioner(objective, hess)
            except _ERRORS as exc:  # pragma: no cover - the value at this point was finite
                msg = f"stopped: {exc}"
                break
            if type(prec) is not type(prev_prec) and np.isfinite(radius) and pnorm > 0:
                # the trust region's norm changed form: carry the radius over in the new norm,
                # measured along the step just taken (the two norms differ 3-20x on a switch)
                radius *= float(np.sqrt(np.sum(p * prec.apply(p)))) / pnorm
            g = hess.gradient
            gnorm = float(np.sqrt(np.sum(g * prec.solve(g))))
        elif radius < 1e-14 * (1.0 + float(np.sqrt(np.sum(C * prec.apply(C))))):
            msg = "trust region collapsed (no further increase representable)"
            break
    gmax = float(np.max(np.abs(g))) if g.size else 0.0
    return NewtonOutcome(C, float(f), gmax, it, products, evaluations, gmax <= gtol,
                         f"trust-region Newton-CG: {msg}; {it} iterations, {products} Hessian-vector products",
                         stalled, ev if moved else None)


def stationarity_tol(gtol: float, value: float, budgets: bool = False) -> float:
    """The gradient max-norm at which the local routes over C accept a stationary point.

    ``10 max(gtol, 1e-8) (1 + |value|)`` (L-BFGS-B's test with a margin), at least
    ``1e-6 (1 + |value|)`` with budgets (the augmented Lagrangian's KKT test). The one rule of
    :func:`solvers._local.local_optimum`'s end check and of the multiplier route's penalised solves.
    """
    return max(10.0 * max(gtol, 1e-8), 1e-6 if budgets else 0.0) * (1.0 + abs(value))
