"""Shared pieces of the convex backend's routes: exact evaluation, budget checks, the Result."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pictl import Budget, LinearLoop, Objective, PictlError, evaluate
from solvers._budgets import project_onto_budgets
from solvers._local import MAX_ITER, local_optimum
from solvers._newton_cg import evaluate_trial
from solvers._result import Result, Status
from solvers.convex.conic import ConicOutcome
from solvers.convex.problem import ConvexSpec

__all__ = ["BACKEND", "POLISH_NEWTON_ITER", "budget_violation", "conic_failure", "constant", "evaluate_exact",
           "evaluates_accurately", "polish", "result", "spec_stats"]

Array = NDArray[np.float64]

BACKEND = "cvxpy"


def spec_stats(spec: ConvexSpec) -> dict[str, Any]:
    return {
        "pi_weight": spec.w,
        "state_penalty": spec.lam,
        "motor_penalty": spec.mu,
        "state_budget": spec.state_budget,
        "motor_budget": spec.motor_budget,
    }


def constant(loop: LinearLoop, spec: ConvexSpec) -> float:
    """``-w/2 log det D``: the part of the objective the programs leave out."""
    return -0.5 * spec.w * float(np.linalg.slogdet(loop.noise_covariance)[1])


def evaluate_exact(loop: LinearLoop, objective: Objective, C: Array) -> float | None:
    try:
        v = objective.value(loop, C)
    except (PictlError, np.linalg.LinAlgError, ValueError):
        return None
    return v if np.isfinite(v) else None


def evaluates_accurately(loop: LinearLoop, objective: Objective, C: Array) -> bool:
    """Whether the exact value at ``C`` meets pictl's accuracy target (:func:`solvers._newton_cg.evaluate_trial`).

    A polish that was not part of a route before asks this first: the local routes judge their
    steps by values, and near the stability boundary, where the Lyapunov solve misses the target,
    Newton-CG only creeps until it stalls (measured: ``PI - 1e-6 StatePower`` at n = 30, m = 3,
    spectral radius 0.993, 8 s on a 10 s solve for no gain).
    """
    return not isinstance(evaluate_trial(loop, objective, C), str)


#: Newton-CG steps of a polish of a recovered or relaxed controller that was not polished before
#: (measured: 1-3 from the Gram completion's C; 40-50 on fully actuated loops at spectral radius
#: 0.99999, where the trust region collapses or this cap ends it after 0.3-0.5 s).
POLISH_NEWTON_ITER = 50


def budget_violation(loop: LinearLoop, cons: tuple[Budget, ...], C: Array) -> float:
    """Largest relative budget violation at C (0 when every budget holds)."""
    worst = 0.0
    for c in cons:
        try:
            slack = c.slack(loop, C)
        except (PictlError, np.linalg.LinAlgError, ValueError):
            return np.inf
        worst = max(worst, -slack / max(1.0, abs(c.limit)))
    return worst


def result(
    status: Status,
    message: str,
    loop: LinearLoop,
    C: Array | None,
    value: float | None,
    bound: float | None,
    iterations: int | None,
    t0: float,
    stats: dict[str, Any],
    route: str,
) -> Result:
    R = Sigma = None
    if C is not None:
        R = loop.closed_loop(C)
        try:
            Sigma = evaluate(loop, C).Sigma
        except (PictlError, np.linalg.LinAlgError, ValueError):
            Sigma = None
    return Result(
        status=status,
        message=message,
        backend=BACKEND,
        route=route,
        value=value,
        C=C,
        R=R,
        Sigma=Sigma,
        bound=bound,
        iterations=iterations,
        solve_time=time.perf_counter() - t0,
        stats=stats,
    )


def conic_failure(out: ConicOutcome, what: str, prefix: str) -> tuple[Status, str]:
    if out.status is Status.INFEASIBLE:
        return (
            Status.INFEASIBLE,
            f"{prefix}{what} is infeasible ({out.message}): no stabilising controller meets the budgets",
        )
    if out.status is Status.UNBOUNDED:
        return Status.UNBOUNDED, f"{prefix}{what} is unbounded ({out.message})"
    return Status.FAILED, f"{prefix}{out.message}"


def polish(
    loop: LinearLoop, objective: Objective, cons: tuple[Budget, ...], C0: Array, method: str = "auto",
    max_iter: int | None = None,
) -> tuple[Array | None, str]:
    """Local polish from ``C0``: :func:`solvers._local.local_optimum` on pictl's exact gradient, ``gtol = 1e-10``.

    The shared local route over C (``method``: by default L-BFGS-B without budgets, Newton on the
    multiplier of one budget, SLSQP or the augmented Lagrangian with several), so that this
    backend needs no other backend; ``max_iter`` caps each inner solve (default the route's own
    limit). An end point past a budget by a hair is returned where it projects onto the budgets
    (:func:`solvers._budgets.project_onto_budgets`), None when it does not. Returns the polished
    controller (None when the route raised or its end point could not be projected) and a note for
    the message.
    """
    try:
        out = local_optimum(loop, objective, cons, C0=C0, gtol=1e-10, method=method,
                            max_iter=MAX_ITER if max_iter is None else max_iter)
    except PictlError as exc:
        return None, f"local polish over C failed ({type(exc).__name__}: {exc})"
    C = np.asarray(out.C, dtype=float)
    projected = project_onto_budgets(loop, cons, C) if cons else (C, 1.0)
    return None if projected is None else projected[0], f"polished by the local route over C ({out.message})"
