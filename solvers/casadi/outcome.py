"""Outcomes of the CasADi backend: one :class:`Start` per IPOPT run, aggregated into a :class:`Result`."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pictl import LinearLoop
from solvers._result import LocalOptimum, Result, Status
from solvers.casadi.options import CasadiOptions
from solvers.casadi.problem import Controller

__all__ = ["BACKEND", "IPOPT_TEXT", "ROUTE", "Start", "aggregate", "first_line"]

Array = NDArray[np.float64]
BACKEND = "casadi"
#: The route every CasADi solve runs: multistart IPOPT on the Lyapunov-constrained NLP.
ROUTE = "ipopt"

#: Readable explanations of IPOPT's return codes.
IPOPT_TEXT: dict[str, str] = {
    "Maximum_Iterations_Exceeded": "IPOPT stopped at its iteration limit (max_iter={max_iter}) before converging",
    "Maximum_CpuTime_Exceeded": "IPOPT stopped at its CPU-time limit before converging",
    "Maximum_WallTime_Exceeded": "IPOPT stopped at its wall-time limit before converging",
    "Restoration_Failed": "IPOPT's feasibility restoration failed (it could not reduce the constraint violation)",
    "Error_In_Step_Computation": "IPOPT could not compute a search step (singular or ill-conditioned KKT system)",
    "Search_Direction_Becomes_Too_Small": "IPOPT's search direction became too small to make progress",
    "Invalid_Number_Detected": "IPOPT met NaN or infinity in a function evaluation it could not recover from",
    "Not_Enough_Degrees_Of_Freedom": "the problem has fewer degrees of freedom than equality constraints",
    "Diverging_Iterates": "IPOPT's iterates diverged (grew without limit)",
    "User_Requested_Stop": "the solve was stopped by a callback",
    "Feasible_Point_Found": "IPOPT found a feasible point but did not optimise",
    "Infeasible_Problem_Detected": "IPOPT converged to a point of local infeasibility",
    "Insufficient_Memory": "IPOPT ran out of memory",
    "Internal_Error": "IPOPT reported an internal error",
    "Invalid_Option": "an IPOPT option was rejected",
}



@dataclass
class Start:
    """What one IPOPT start produced."""

    index: int
    origin: str
    status: Status
    return_status: str
    message: str
    value: float | None = None
    C: Array | None = None
    theta: Array | None = None
    Sigma: Array | None = None
    rho: float | None = None
    iterations: int = 0
    stats: dict[str, Any] = field(default_factory=dict)
    last_value: float | None = None  # exact value at the last iterate of a start that did not converge


def first_line(exc: BaseException, limit: int = 300) -> str:
    """``Type: message`` of an exception on one line, cut at ``limit`` characters."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:limit]}{'...' if len(text) > limit else ''}"


def _val(s: Start) -> float:
    """Value of a start that converged (``-inf`` for one that did not)."""
    return -math.inf if s.value is None else float(s.value)


def _distinct(oks: list[Start]) -> list[Start]:
    """The distinct optima among converged starts, best first.

    Two starts count as one optimum when their values agree within 1e-6 (relative) and
    the spectra of their ``Sigma`` within 1e-4 (relative): optima of PI objectives come in
    families (orthogonal changes of ``C`` that keep ``Sigma``'s spectrum), so comparing ``C``
    or ``Sigma`` entrywise would list one family many times.
    """
    out: list[tuple[Start, Array]] = []
    for st in sorted(oks, key=_val, reverse=True):
        spec = np.asarray(np.linalg.eigvalsh(st.Sigma) if st.Sigma is not None else np.zeros(0), dtype=float)
        v = _val(st)
        dup = any(
            abs(v - _val(o)) <= 1e-6 * (1.0 + abs(v))
            and spec.shape == so.shape
            and float(np.max(np.abs(spec - so), initial=0.0)) <= 1e-4 * (1.0 + float(np.max(np.abs(so), initial=0.0)))
            for o, so in out
        )
        if not dup:
            out.append((st, spec))
    return [o for o, _ in out]


def _start_summary(s: Start) -> dict[str, Any]:
    return {
        "start": s.index,
        "origin": s.origin,
        "status": s.status.value,
        "return_status": s.return_status,
        "value": s.value,
        "iterations": s.iterations,
        "rho": s.rho,
        "message": s.message,
        "last_value": s.last_value,
        "C": s.C,
    }


def aggregate(
    outcomes: list[Start],
    loop: LinearLoop,
    ctrl: Controller,
    opts: CasadiOptions,
    cache: dict[str, Any],
    bounded: bool,
    missing: int,
    t0: float,
) -> Result:
    n_st = len(outcomes)
    extra: dict[str, Any] = {
        "starts": [_start_summary(s) for s in outcomes],
        **cache,
        "total_iterations": int(sum(s.iterations for s in outcomes)),
    }
    if missing:
        extra["starts_not_found"] = missing
    oks = [s for s in outcomes if s.status is Status.LOCAL_OPTIMUM and s.value is not None]
    unb = [s for s in outcomes if s.status is Status.UNBOUNDED]

    def finish(status: Status, message: str, best: Start | None = None, **kw: Any) -> Result:
        stats = dict(best.stats) if best is not None else (dict(outcomes[0].stats) if outcomes else {})
        stats.update(extra)
        if best is not None and best.theta is not None and ctrl.user is not None:
            stats["theta"] = ctrl.user_theta(best.theta)
        return Result(
            status,
            message,
            BACKEND,
            route=ROUTE,
            iterations=None if best is None else best.iterations,
            solve_time=time.perf_counter() - t0,
            stats=stats,
            **kw,
        )

    if unb and not bounded:
        first_unb = unb[0]
        best_txt = ""
        if oks:
            b = max(oks, key=_val)
            best_txt = f" The best finite stationary point found had value {_val(b):.6g} (start {b.index})."
        return finish(
            Status.UNBOUNDED,
            f"the objective appears unbounded above: from start {first_unb.index} {first_unb.message} (Eq. 13: "
            f"Sigma diverges as rho(R) -> 1); {len(unb)} of {n_st} starts diverged.{best_txt} Add a "
            "StatePower/MotorPower penalty or budget, or bound the controller parameters.",
            first_unb,
        )
    if oks:
        best = max(oks, key=_val)
        C = np.asarray(best.C)
        note = ""
        if best.return_status == "Solved_To_Acceptable_Level":
            note = " IPOPT stopped at its acceptable (looser) tolerance at this start: the optimum is less accurate."
        msg = (
            f"IPOPT converged to a local optimum (KKT point) from {len(oks)} of {n_st} starts; the best, value "
            f"{_val(best):.10g}, came from start {best.index} ({best.origin}). IPOPT is a local method: global "
            f"optimality is not certified.{note}"
        )
        local: tuple[LocalOptimum, ...] = ()
        if opts.return_all:
            local = tuple(LocalOptimum(_val(o), np.asarray(o.C), o.index) for o in _distinct(oks))
        return finish(
            Status.LOCAL_OPTIMUM,
            msg,
            best,
            value=_val(best),
            C=C,
            R=loop.T + loop.V @ C,
            Sigma=best.Sigma,
            local_optima=local,
        )
    if all(s.status is Status.INFEASIBLE for s in outcomes):
        return finish(
            Status.INFEASIBLE,
            f"IPOPT converged to a point of local infeasibility from all {n_st} starts (for this non-convex problem "
            "that is strong evidence, not a certificate, that the budgets cannot be met)",
            outcomes[0],
        )
    counts: dict[str, int] = {}
    for s in outcomes:
        counts[s.return_status] = counts.get(s.return_status, 0) + 1
    first = outcomes[0]
    summary = ", ".join(f"{k} x{v}" for k, v in sorted(counts.items()))
    return finish(
        Status.FAILED,
        f"IPOPT found no local optimum from {n_st} start(s): {first.message} (start {first.index}); "
        f"return statuses: {summary}",
        first,
    )
