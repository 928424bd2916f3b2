"""One budget through its multiplier: Newton-CG on ``f - eta term``, ``eta`` by Newton on the budget.

A local maximum of ``f(C)`` subject to one budget ``g(C) = term(C) <= P`` with the budget active
is a stationary point of the penalised objective ``f - eta g`` (Eq. 28 with the multiplier as the
penalty) at the multiplier ``eta > 0`` for which ``g(C(eta)) = P``. Along the path of penalised
optima the implicit-function theorem gives

    dC/deta = H^{-1} grad g,   dg/deta = <grad g, H^{-1} grad g> < 0,

with ``H`` the (negative definite) Hessian of ``f - eta g`` at ``C(eta)``: one conjugate-gradient
solve on pictl's exact Hessian-vector products (:class:`pictl.HessianAtPoint`). So ``eta`` is
found by Newton's method on ``phi(eta) = g(C(eta)) / P - 1`` in ``log eta`` (steps capped at a
factor of 10, bisection inside the bracket once both signs are seen), each penalised problem is
solved by trust-region Newton-CG (:func:`solvers._newton_cg.newton_cg`) from the tangent
prediction ``C + dC/deta d eta``, and early penalised solves stop at a looser gradient test.

Measured (bench/bench_scale.py, ``--only budget``): ``PI()`` under ``StatePower() <= P`` at
n = 100, m = 10 in 4 penalised solves, against 3171 L-BFGS-B iterations of the augmented
Lagrangian. For the convex case (one-step PI, state-power budget) the point is the global
optimum, which the caller's certificate checks; otherwise it is a KKT point.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pictl import Budget, HessianAtPoint, LinearLoop, LoopEvaluation, Objective, evaluate, spectral_radius
from solvers._newton_cg import NewtonOutcome, preconditioner, stationarity_tol, steihaug

__all__ = ["BUDGET_RTOL", "MultiplierOutcome", "penalty_newton"]

Array = NDArray[np.float64]

#: The budget is met when ``|g / P - 1|`` is at most this (and the last penalised solve was at ``gtol``).
BUDGET_RTOL = 1e-10
#: Penalised solves while ``eta`` is still far from its value stop at this gradient max-norm (at most).
LOOSE_GTOL = 1e-4
#: Newton steps in ``log eta`` are capped at this (a factor of 10).
STEP_CAP = math.log(10.0)
#: The tangent solve stops at this relative residual (in the preconditioner's norm): the multiplier's
#: Newton step needs a few digits of ``dg/deta`` only.
TANGENT_RTOL = 1e-3
#: A penalised solve at the looser tolerance brackets the multiplier only where ``|phi|`` exceeds this.
SURE_SIGN = 1e-3
#: Multiplier updates at most.
MAX_OUTER = 40
#: Failed penalised solves tolerated (each moves the multiplier by a factor of 10, or inside its
#: bracket, the way the failed end point says; near the root it is solved again at the final tolerance).
MAX_FAILURES = 8
#: Above this multiple of ``(|f| + 1) / limit`` with the budget still broken, it is called infeasible.
ETA_CEIL = 1e10
#: Below this multiple of the first ``eta`` (or of ``(|f| + 1) / limit``) the budget is taken as
#: inactive and ``eta = 0`` is tried.
ETA_FLOOR = 1e-12

#: A penalised solve from a start at a gradient tolerance: ``inner(objective, C, gtol)``.
InnerSolve = Callable[[Objective, Array, float], NewtonOutcome]


@dataclass(frozen=True)
class MultiplierOutcome:
    """End of :func:`penalty_newton`.

    Attributes
    ----------
    C : ndarray (m, n)
        The last penalised optimum.
    eta : float
        Its multiplier (the penalty on the budgeted term).
    phi : float
        ``term(C) / limit - 1`` there (<= 0: the budget holds).
    iterations : int
        Newton-CG iterations over all penalised solves.
    products : int
        Hessian-vector products (penalised solves and the tangent solves).
    solves : int
        Penalised solves.
    evaluations : int
        Points evaluated by the penalised solves.
    converged : bool
        The last penalised solve met ``gtol`` and the budget holds to :data:`BUDGET_RTOL`
        (or ``eta = 0`` and the budget holds).
    message : str
    stalled : bool
        The route stopped because the penalised optima reach the stability boundary (a supremum
        there, not a stationary point): the lifted routes are the ones to try.
    """

    C: Array
    eta: float
    phi: float
    iterations: int
    products: int
    solves: int
    evaluations: int
    converged: bool
    message: str
    stalled: bool = False


def _tangent(loop: LinearLoop, penalised: Objective, budget: Budget, C: Array,
             at: LoopEvaluation | None = None) -> tuple[Array | None, float, int]:
    """``(dC/deta, dg/deta, products)`` at a penalised optimum; ``dC/deta`` is None where the Hessian
    is not negative definite.

    Solves ``H p = -grad g`` (``dC/deta = -p``) by the Newton route's preconditioned CG
    (:func:`solvers._newton_cg.steihaug` without a trust region) to the relative residual
    :data:`TANGENT_RTOL` in the preconditioner's norm. ``at``: the loop already evaluated at ``C``
    (the penalised solve's end point), whose factorisation serves the Hessian and ``grad g``.
    """
    ev = evaluate(loop, C, reuse=at)
    hess = HessianAtPoint(penalised, ev)
    prec = preconditioner(penalised, hess)
    b = np.asarray(budget.term.value_and_gradient_on(ev)[1], dtype=float)
    size = math.sqrt(float(np.sum(b * prec.solve(b))))
    p, _, negative, k = steihaug(hess, prec, b, math.inf, TANGENT_RTOL * size, b.size)
    if negative:
        return None, float("nan"), k
    return -p, -float(np.sum(b * p)), k


def _reciprocal_step(phi: float, dphi: float) -> tuple[float, bool]:
    """The step in ``log eta`` to the root of ``phi`` from the model ``g / P = a / eta + b``, and
    whether the model has a root.

    ``phi = g / P - 1`` and ``dphi = d phi / d log eta < 0`` fix ``a`` and ``b``; a power budget
    grows like ``1 / eta`` as the penalty vanishes, which the model follows and a Newton step in
    ``log eta`` does not (from a multiplier at half its value that step undershoots by about half).
    Where the model has no root (``b >= 1``: the term levels off above the limit as ``eta`` grows)
    the Newton step in ``log eta``.
    """
    a = -dphi  # a / eta in units of P
    b = phi + 1.0 - a
    if b < 1.0:
        return math.log(a / (1.0 - b)), True
    return -phi / dphi, False


def _between(lo: float, hi: float | None, guess: float) -> float:
    """A multiplier strictly inside the bracket ``(lo, hi)`` (``guess`` without an upper end)."""
    if hi is None:
        return guess
    return math.sqrt(lo * hi) if lo > 0.0 else 0.5 * hi


def _up(eta: float, hi: float | None) -> float:
    """A larger multiplier after a failed solve: 10x, or halfway (geometrically) to ``hi``."""
    return math.sqrt(eta * hi) if hi is not None and hi > eta else 10.0 * eta


def _down(eta: float, lo: float | None) -> float:
    """A smaller multiplier after a failed solve: 0.1x, or halfway (geometrically) to ``lo``."""
    if lo is None or lo >= eta:
        return 0.1 * eta
    return math.sqrt(lo * eta) if lo > 0.0 else 0.5 * eta


def _stable(loop: LinearLoop, C: Array) -> bool:
    return bool(float(spectral_radius(loop.closed_loop(C))) < 1.0)


def _infeasible(phi: float, eta: float, how: str) -> str:
    """The words for a budget the term stays above as the multiplier grows."""
    return (f"the budgeted term stays {phi:.2e} (relative) above the limit {how} (at multiplier {eta:.3g}): "
            "the budget looks infeasible (below the least power a stabilising controller reaches)")


def penalty_newton(
    loop: LinearLoop,
    objective: Objective,
    budget: Budget,
    C0: Array,
    inner: InnerSolve,
    *,
    gtol: float,
    eta0: float | None = None,
) -> MultiplierOutcome:
    """Maximise ``objective`` subject to one budget by Newton on its multiplier (module docstring).

    Parameters
    ----------
    loop : pictl.LinearLoop
    objective : pictl.Objective
        Any objective with second derivatives over C (all of pictl's).
    budget : pictl.Budget
        ``term <= limit`` with ``limit > 0``.
    C0 : ndarray (m, n)
        A stabilising start.
    inner : callable
        ``inner(penalised_objective, C, gtol) -> NewtonOutcome``: one penalised solve.
    gtol : float
        Gradient max-norm of the last penalised solve.
    eta0 : float, optional
        First multiplier (a warm start); default the least-squares multiplier
        ``<grad f, grad g> / |grad g|^2`` at ``C0`` (exact at a penalised optimum of a related
        problem), else ``(|f| + 1) / limit`` (for example at ``C = 0`` under a motor-power budget,
        where the term and its gradient vanish).

    Returns
    -------
    MultiplierOutcome

    Raises
    ------
    pictl.PictlError
        ``C0`` does not give a stable loop.
    """
    P = float(budget.limit)
    term = budget.term
    f0, gf = objective.value_and_gradient(loop, C0)
    scale = (abs(float(f0)) + 1.0) / P  # a multiplier of the objective's size per unit of the limit
    if eta0 is None or not eta0 > 0.0:
        _, gg = term.value_and_gradient(loop, C0)
        ls = float(np.sum(gf * gg)) / max(float(np.sum(gg * gg)), 1e-300)
        # the least-squares multiplier, unless it is rounding noise (a start where the budget is slack)
        eta0 = ls if np.isfinite(ls) and ls * P >= 1e-6 * (1.0 + abs(float(f0))) else scale
    eta = first = float(eta0)
    floor = ETA_FLOOR * min(first, scale)
    C = np.array(C0, dtype=float)
    good = C.copy()  # the last penalised optimum (or the start): where a failed solve restarts
    best: tuple[Array, float, float] | None = None  # (C, eta, phi) of the last usable penalised solve
    lo: float | None = None  # largest eta known too small (the budget broken there, or a stall)
    hi: float | None = None  # smallest positive eta seen with the budget slack
    stalled_lo = False  # lo comes from a solve stalled at the stability boundary
    iterations = products = solves = evaluations = failures = capped_down = no_root = 0
    phi = float("inf")
    tight = False  # the next penalised solve at the final tolerance
    retry: float | None = None  # the eta of a failed solve being tried once more
    last = "no penalised solve ran"

    def done(ok: bool, why: str, stalled: bool = False) -> MultiplierOutcome:
        if best is None:
            return MultiplierOutcome(np.array(C0, dtype=float), 0.0, float("nan"), iterations, products, solves,
                                     evaluations, False, f"{why}; no usable penalised solve; last: {last}", stalled)
        Cb, eb, pb = best
        return MultiplierOutcome(Cb, eb, pb, iterations, products, solves, evaluations, ok,
                                 f"{why} after {solves} penalised solves; last: {last}", stalled)

    for _ in range(MAX_OUTER):
        exact = tight or eta == 0.0 or abs(phi) <= 1e-6
        g_k = gtol if exact else max(gtol, min(LOOSE_GTOL, 1e-2 * abs(phi)))
        penalised = objective - eta * term if eta > 0.0 else objective
        out = inner(penalised, C, g_k)
        solves += 1
        iterations += out.iterations
        products += out.products
        evaluations += out.evaluations
        last = out.message
        # the end point's own evaluation when the solve moved (its factorisation serves the term,
        # the tangent and the budget's gradient)
        end = out.evaluation
        phi_end = float(term.evaluate(evaluate(loop, out.C, reuse=end))) / P - 1.0
        if not _usable(out, g_k):
            failures += 1
            if failures > MAX_FAILURES:
                return done(False, f"{failures} penalised solves failed (eta {eta:.6g})", out.stalled)
            C = good.copy()
            tight = False
            if out.stalled:  # the penalised optimum lies at the stability boundary: eta must grow
                lo, stalled_lo = (eta, True) if lo is None or eta >= lo else (lo, stalled_lo)
                eta = _up(max(eta, first) if eta == 0.0 else eta, hi)
            elif phi_end > SURE_SIGN and eta > 0.0:  # an end point (not an optimum) breaking the budget
                eta = _up(eta, hi)
            elif phi_end < -SURE_SIGN and eta > 0.0:  # an end point with the budget slack
                eta = _down(eta, lo)
            elif retry == eta:
                return done(False, f"the penalised solve at eta {eta:.6g} failed twice")
            else:  # near the root, or slack at eta = 0: once more from the last penalised optimum, tightly
                retry, tight = eta, True
            continue
        C = out.C
        good = C.copy()
        phi = phi_end
        best = (C, eta, phi)
        retry = None
        if eta == 0.0:
            if phi <= 0.0:
                return done(True, "the budget is inactive (multiplier 0)")
            lo, stalled_lo = 0.0, False  # the unpenalised optimum breaks the budget
            eta = _between(lo, hi, first)
            tight = False
            continue
        if abs(phi) <= BUDGET_RTOL:
            if exact:
                return done(True, f"multiplier {eta:.12g} meets the budget to {abs(phi):.1e} (relative)")
            tight = True  # the same eta once more at the final tolerance
            continue
        if exact or abs(phi) > SURE_SIGN:  # a loosely solved point near the root brackets nothing
            if phi > 0.0:
                if lo is None or eta >= lo:
                    lo, stalled_lo = eta, False
            else:
                hi = eta if hi is None else min(hi, eta)
            if lo is not None and hi is not None and not lo < hi:  # phi not monotone (another local optimum)
                lo, hi = (eta, None) if phi > 0.0 else (None, eta)
        if lo is not None and hi is not None and hi <= lo * (1.0 + 1e-9):
            why = ("the budget is slack at every multiplier above the one where the penalised optimum reaches "
                   "the stability boundary: the supremum lies there, not at a stationary point") if stalled_lo \
                else f"the bracket of the multiplier closed at {eta:.6g} without meeting the budget"
            return done(False, why, stalled_lo)
        if phi > 0.0 and eta > ETA_CEIL * scale:
            return done(False, _infeasible(phi, eta, "as the multiplier grows"))
        dC, dg, k = _tangent(loop, penalised, budget, C, end)
        products += k
        dphi = eta * dg / P  # d phi / d log eta (NaN where the Hessian is not negative definite)
        if dC is not None and dphi < 0.0:
            step, has_root = _reciprocal_step(phi, dphi)
            no_root = no_root + 1 if phi > SURE_SIGN and not has_root else 0
            if no_root >= 2:
                return done(False, _infeasible(phi, eta, "and levels off as the multiplier grows"))
            inactive = has_root and phi < 0.0 and eta * math.exp(step) < floor
            capped_down = 0
        else:  # not concave here, or the term does not move with eta: a factor of 2 the way the sign says
            step = math.log(2.0) if phi > 0.0 else -math.log(2.0)
            capped_down = capped_down + 1 if phi < 0.0 else 0
            inactive = capped_down >= 2
        new = eta * math.exp(max(-STEP_CAP, min(STEP_CAP, step)))
        tight = False
        if lo is not None and hi is not None and not lo < new < hi:
            new = _between(lo, hi, new)
            tight = abs(phi) <= SURE_SIGN  # a bisection point near the root must give a sign that counts
        if lo is None and (inactive or new < floor):
            new = 0.0  # the budget looks inactive: try the unpenalised problem
        pred = None if dC is None else C + dC * (new - eta)
        if pred is not None and _stable(loop, pred):
            C = pred
        elif abs(phi) <= 1e-6:
            # no tangent to follow: a step along grad g to the budget (the Lagrangian's gradient moves
            # by its Hessian times a step of relative size |phi|, below what the penalised solve resolves)
            gg = np.asarray(term.gradient(loop, C), dtype=float)
            corr = C - (phi * P / max(float(np.sum(gg * gg)), 1e-300)) * gg
            if _stable(loop, corr):
                C = corr
        eta = new
    return done(False, f"no multiplier met the budget in {MAX_OUTER} updates (last |g/P - 1| {abs(phi):.2e}, "
                       f"eta {eta:.6g})")


def _usable(out: NewtonOutcome, gtol: float) -> bool:
    """A penalised solve whose end point is a stationary point of the penalised (unconstrained) problem.

    Met ``gtol``, or stopped short of it (a trust region collapsed at the rounding floor) within
    :func:`solvers._newton_cg.stationarity_tol` without budgets, the rule
    :func:`solvers._local.local_optimum` applies to an unconstrained end point; never one stopped
    at the stability boundary.
    """
    if out.stalled:
        return False
    return out.converged or out.grad_max <= stationarity_tol(gtol, out.value)
