"""The front door's check of a ``local_optimum``: the first-order conditions at the returned controller.

A status is a claim: ``local_optimum`` says that the first-order (KKT) conditions of the problem
over C hold at the controller returned, whatever the backend's own formulation checked (IPOPT's
KKT test on the lifted program, a conic solver's candidate). :func:`stationary_or_polished`
measures them with pictl's exact gradients (:func:`kkt_residual`) and, where they miss, polishes
the controller by the shared local route over C (:func:`solvers._local.local_optimum`); a result
that still misses them is ``failed``, with the residual in its message.

Problems posed over a parameterisation, or with parameters bounded or held fixed, are left as the
backend judged them: their first-order conditions are those of theta, not of C.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

import pictl
from pictl import Budget, LinearLoop, LoopEvaluation, Objective, PictlError
from solvers._result import Result, Status, gap_status

__all__ = ["ACTIVE_RTOL", "KKT_RTOL", "kkt_residual", "stationary_or_polished"]

#: ``local_optimum`` needs a KKT residual (max-norm over C) of at most this times ``1 + |value|``.
#: Measured on 537 random problems (n = 2-10; a review's audit): IPOPT's answers on the lifted
#: program reach 1e-7 with budgets and up to 5e-3 without (7 of 216 above 1e-6); every other route
#: reaches 1e-7 or below.
KKT_RTOL = 1e-6
#: A budget whose term is within this (relative) of its limit counts as active.
ACTIVE_RTOL = 1e-6


def kkt_residual(loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], C: np.ndarray,
                 reuse: LoopEvaluation | None = None) -> float:
    """Max-norm of ``grad K - sum_i mu_i grad g_i`` at ``C``, ``mu >= 0`` by least squares over the active budgets.

    Maximising ``K`` subject to ``g_i(C) <= limit_i``, a local optimum has ``grad K = sum_i mu_i
    grad g_i`` with ``mu_i >= 0`` on the active budgets (within :data:`ACTIVE_RTOL` of their
    limit); the multipliers are the nonnegative least-squares fit (``scipy.optimize.nnls``).
    ``reuse``: an evaluation of ``loop`` at ``C`` made before (:func:`pictl.evaluate`).
    """
    ev = pictl.evaluate(loop, C, reuse=reuse)  # one factorisation serves the objective and every budget
    g = np.asarray(objective.value_and_gradient_on(ev)[1], dtype=float).ravel()
    active = [b for b in constraints if b.term.evaluate(ev) >= b.limit * (1.0 - ACTIVE_RTOL)]
    if not active:
        return float(np.max(np.abs(g))) if g.size else 0.0
    from scipy.optimize import nnls  # loaded where used: `import solvers` stays free of scipy.optimize

    A = np.column_stack([np.asarray(b.term.value_and_gradient_on(ev)[1], dtype=float).ravel() for b in active])
    scale = np.maximum(np.max(np.abs(A), axis=0), 1e-300)  # columns of order 1 for the fit
    mu, _ = nnls(A / scale, g)
    r = g - (A / scale) @ mu
    return float(np.max(np.abs(r))) if r.size else 0.0


def _restricted(options: Any) -> bool:
    """The problem is posed over parameters theta (or some are bounded or held fixed)."""
    return any(getattr(options, name, None) for name in ("parameterization", "fixed", "bounds"))


def stationary_or_polished(loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], result: Result,
                           options: Any) -> Result:
    """``result`` if it is no ``local_optimum`` over C or meets its first-order conditions; else polished, or failed.

    The polish is :func:`solvers._local.local_optimum` from the returned controller (Newton-CG or
    L-BFGS-B without budgets, the budget routes with them); its end point replaces the answer
    when it meets the first-order conditions and its value is not below the answer's (the route
    gains ``+cspace``; the bound, valid for every controller, stays, and the answer is ``optimal``
    where its gap closes at the polished value (:func:`solvers._result.gap_status`)). The budgets are judged
    afterwards by the front door's exact guard (:func:`solvers._budgets.meet_budgets`). With the
    option ``polish=False`` (the backend's answer as it is) a result that misses them is ``failed``.
    """
    if result.status is not Status.LOCAL_OPTIMUM or result.C is None or result.value is None or _restricted(options):
        return result
    C = np.asarray(result.C, dtype=float)
    tol = KKT_RTOL * (1.0 + abs(result.value))
    try:
        res0 = kkt_residual(loop, objective, constraints, C)
    except PictlError as exc:
        return dataclasses.replace(result, status=Status.FAILED, message=(
            f"{result.message}; but the first-order conditions cannot be evaluated at its controller ({exc})"))
    if res0 <= tol:
        return result
    what = (f"the first-order conditions over C do not hold at the returned controller: KKT residual {res0:.3g} "
            f"(tolerance {tol:.2g})")
    if getattr(options, "polish", True) is False:  # the caller asked for the backend's answer as it is
        return dataclasses.replace(result, status=Status.FAILED, message=(
            f"{result.message}; but {what} (not polished: polish=False)"))
    # the local routes (scipy.optimize, scipy.linalg) load only when a polish runs: `import solvers` stays light
    from solvers._local import local_optimum
    from solvers._newton_cg import preferred_method

    method = "auto" if constraints else preferred_method(objective)
    try:
        out = local_optimum(loop, objective, constraints, C0=C, gtol=1e-10, method=method)
        polished = np.asarray(out.C, dtype=float)
        res1 = kkt_residual(loop, objective, constraints, polished, out.evaluation) if out.converged else np.inf
    except PictlError as exc:
        return dataclasses.replace(result, status=Status.FAILED, message=(
            f"{result.message}; but {what}, and a polish by the local route over C failed ({exc})"))
    if res1 <= KKT_RTOL * (1.0 + abs(out.value)) and out.value >= result.value - tol:
        ev = pictl.evaluate(loop, polished, reuse=out.evaluation)
        value = float(out.value)
        # the bound holds for every controller: at the polished value its gap may close (the budgets
        # are judged exactly after this, by meet_budgets, which demotes an answer it has to move)
        closes = gap_status(value, result.bound, 0.0, getattr(options, "verify_tol", 1e-6)) is Status.OPTIMAL
        note = ", within the bound's tolerance: optimal" if closes else ""
        return dataclasses.replace(
            result, status=Status.OPTIMAL if closes else Status.LOCAL_OPTIMUM, C=polished, R=ev.R, Sigma=ev.Sigma,
            value=value, route=f"{result.route}+cspace",
            message=f"{result.message}; {what}: polished by the local route over C ({out.message}), value "
                    f"{value:.10g}{note}")
    return dataclasses.replace(result, status=Status.FAILED, message=(
        f"{result.message}; but {what}, and a polish by the local route over C did not reach them ({out.message})"))
