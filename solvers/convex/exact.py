"""The exact convex program: solve it (barrier Newton or cvxpy), recover C, verify.

Routes (``Result.route``): ``"newton"`` (the default), ``"clarabel"`` / ``"scs"``
(``method="conic"``), ``"newton->clarabel"`` (Newton could not certify its answer and the
conic fallback gave it).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from pictl import Budget, LinearLoop, Objective
from solvers._newton_cg import preferred_method
from solvers._result import FEAS_TOL, Result, Status, gap_status, tolerance
from solvers.convex.certificate import certify
from solvers.convex.conic import solve_exact
from solvers.convex.duals import certify_motor, excess_allowance, floor_bound
from solvers.convex.gram import complete
from solvers.convex.newton import NewtonOutcome, NewtonStop, newton_solve
from solvers.convex.options import ConvexOptions
from solvers.convex.outcome import (
    POLISH_NEWTON_ITER,
    budget_violation,
    conic_failure,
    constant,
    evaluate_exact,
    evaluates_accurately,
    polish,
    result,
    spec_stats,
)
from solvers.convex.problem import ConvexSpec, VCoordinates

__all__ = ["solve_state"]

Array = NDArray[np.float64]


def solve_state(
    loop: LinearLoop,
    objective: Objective,
    cons: tuple[Budget, ...],
    spec: ConvexSpec,
    coords: VCoordinates,
    opts: ConvexOptions,
    t0: float,
) -> Result:
    const = constant(loop, spec)
    stats: dict[str, Any] = {"spec": spec_stats(spec), "formulation": "exact convex program", "rank_V": coords.r}
    notes: list[str] = []
    Sigma_t: Array | None = None
    bound: float | None = None
    iterations: int | None = None
    solver_ok = True
    route = opts.solver
    dual_from: ConvexSpec | None = None
    if opts.method in ("auto", "newton") and spec.w > 0:
        try:
            nw = newton_solve(
                coords,
                spec.w,
                spec.lam,
                spec.state_budget,
                tol=opts.tol if opts.tol is not None else 1e-9,
                max_iter=opts.max_iter if opts.max_iter is not None else 500,
                verbose=opts.verbose,
            )
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:  # overflow deep inside: a failed start
            nw = NewtonOutcome(False, NewtonStop.NUMERICAL, f"Newton solver failed ({type(exc).__name__}: {exc})",
                               None, float("nan"), float("inf"), 0)
        stats["newton"] = {"ok": nw.ok, "reason": nw.reason, "message": nw.message, "iterations": nw.iterations}
        if nw.ok and nw.Sigma_t is not None and np.isfinite(nw.bound):
            Sigma_t, bound, iterations, route = nw.Sigma_t, nw.bound + const, nw.iterations, "newton"
            stats.update(method="newton", solver="newton (barrier interior point)")
            notes.append(nw.message)
        else:
            early = _stopped_early(loop, objective, cons, coords, nw, const, stats, opts, t0)
            if early is not None:
                return early
            if opts.method == "newton":
                return result(Status.FAILED, f"{nw.message}; method='newton' has no fallback (try method='conic')",
                              loop, None, None, None, nw.iterations, t0, stats, "newton")
            notes.append(f"Newton solver could not certify ({nw.message}); fell back to cvxpy")
            route = f"newton->{opts.solver}"
    elif opts.method == "newton":
        return result(Status.NOT_SUPPORTED, "method='newton' needs a PI term with positive weight; use "
                       "method='conic'", loop, None, None, None, None, t0, stats, "none")
    if Sigma_t is None:
        out = solve_exact(coords, spec, opts)
        stats.update(method="conic", solver=opts.solver, cvxpy_status=out.cvxpy_status, solver_stats=out.stats)
        iterations = out.iterations
        prefix = "; ".join(notes) + "; " if notes else ""
        if not out.status.ok or out.Sigma_t is None or out.value is None:
            status, msg = conic_failure(out, "the convex program", prefix)
            return result(status, msg, loop, None, None, None, iterations, t0, stats, route)
        Sigma_t, bound = out.Sigma_t, out.value + const
        solver_ok = out.status is Status.OPTIMAL
        notes.append(out.message)
        dual_from = spec  # the conic objective is not a dual value: certify the recovered C exactly
    if bound is None:  # pragma: no cover - both routes set Sigma_t and bound together
        return result(Status.FAILED, "no bound", loop, None, None, None, iterations, t0, stats, route)
    return _verify(loop, objective, cons, coords, Sigma_t, bound, solver_ok, iterations, notes, stats, opts, t0, route,
                   dual_from)


def _stopped_early(
    loop: LinearLoop,
    objective: Objective,
    cons: tuple[Budget, ...],
    coords: VCoordinates,
    nw: NewtonOutcome,
    const: float,
    stats: dict[str, Any],
    opts: ConvexOptions,
    t0: float,
) -> Result | None:
    """The answer from a Newton run that stopped before its own target, when it is still certified.

    The barrier method's dual point is dual feasible at every step (``Lambda``, ``G`` positive
    definite), so its bound is valid whenever it is finite; the one rule (:func:`gap_status` on the
    exact value at the recovered controller) decides. None when that is not ``optimal`` (the
    caller falls back as before).
    """
    if nw.Sigma_t is None or not np.isfinite(nw.bound):
        return None
    early = dict(stats, method="newton", solver="newton (barrier interior point)")
    res = _verify(loop, objective, cons, coords, nw.Sigma_t, nw.bound + const, True, nw.iterations,
                  [f"{nw.message}; its dual point is feasible at every step"], early, opts, t0, "newton")
    return res if res.status is Status.OPTIMAL else None


def _polished(
    loop: LinearLoop, objective: Objective, cons: tuple[Budget, ...], C: Array, value: float, notes: list[str],
    stats: dict[str, Any],
) -> tuple[Array, float]:
    """The recovered C after a polish over C, when that raised the exact value and meets every budget (else C).

    The Gram completion attains the program's Sigma, which the barrier method gives to its
    tolerance; where ``Sigma - D`` is singular (the optimum of most state-power penalties with few
    motors) the completion's factor is the square root of that, so C comes out only to about 1e-5:
    on 144 small loops (n = 4-12, ``PI - lam StatePower``, lam = 0.05-0.3) 49 recovered
    controllers had a gradient ratio above ``judge``'s 1e-6 (up to 6e-5) and values 1e-9 below the
    local route's; under a state budget the KKT residual was 1e-6 to 4e-5. The polish fixes what
    C can still gain (Newton-CG over C; with a budget Newton-CG on the penalised objective and
    Newton on the multiplier, its end point projected onto the budget by a hair by
    :func:`solvers.convex.outcome.polish`, and kept only where it meets it exactly); along
    the directions that keep Sigma (a singular R's family of optima) the gradient vanishes and C
    stays the completion's choice.
    """
    if not evaluates_accurately(loop, objective, C):
        stats["polish"] = "not polished: the value at the recovered C misses pictl's accuracy target"
        return C, value
    Cp, note = polish(loop, objective, cons, C, method="auto" if cons else preferred_method(objective),
                      max_iter=POLISH_NEWTON_ITER)
    vp = None if Cp is None else evaluate_exact(loop, objective, Cp)
    stats["polish"] = note
    if (Cp is None or vp is None or not vp >= value or np.array_equal(Cp, C)
            or budget_violation(loop, cons, Cp) > 0.0):
        return C, value
    notes.append(note)
    return Cp, vp


def _verify(
    loop: LinearLoop,
    objective: Objective,
    cons: tuple[Budget, ...],
    coords: VCoordinates,
    Sigma_t: Array,
    bound: float,
    solver_ok: bool,
    iterations: int | None,
    notes: list[str],
    stats: dict[str, Any],
    opts: ConvexOptions,
    t0: float,
    route: str,
    dual_from: ConvexSpec | None = None,
) -> Result:
    stats["program_value"] = bound
    try:
        comp = complete(coords, Sigma_t)
    except np.linalg.LinAlgError as exc:
        return result(Status.FAILED, "; ".join(notes) + f"; Gram completion failed ({exc}): the solver's Sigma is "
                       "not positive definite", loop, None, None, None, iterations, t0, stats, route)
    stats.update(completion_residual=comp.residual, completion_psd_clip=comp.psd_clip)
    C = comp.C
    value = evaluate_exact(loop, objective, C)
    if value is None:
        return result(Status.FAILED, "; ".join(notes) + "; the recovered controller does not give a stable loop",
                       loop, C, None, None, iterations, t0, stats, route)
    if opts.polish:
        C, value = _polished(loop, objective, cons, C, value, notes, stats)
    if dual_from is not None:  # weak duality at a dual point built from C, evaluated exactly (docs/math.md, Sec 7)
        bound, why = float("inf"), "no valid dual point"
        if dual_from.w > 0:
            cert = certify(loop, C, w=dual_from.w, lam=dual_from.lam, budget=dual_from.state_budget)
            if cert.valid:
                bound, why = cert.bound, cert.reason
        else:  # no PI term: the least-power dual
            bound, why = floor_bound(loop, C, dual_from.lam), "least-power dual at the recovered C"
        # the lifted program's dual (mu = 0: the same optimum), from C and from the solver's Sigma
        lifted = certify_motor(loop, dual_from, controllers=[C], covariances=[coords.Q @ Sigma_t @ coords.Q.T],
                               scale=abs(value))
        if lifted.valid and lifted.bound < bound:
            bound, why = lifted.bound + excess_allowance(loop, C, dual_from, lifted.eta), lifted.reason
        stats["dual_certificate"] = why
        notes.append(f"Lagrange dual at the recovered C: {why}")
    if not np.isfinite(bound):
        return result(Status.FAILED, "; ".join(notes) + f"; the solver gave no finite bound ({bound}), so the "
                      "controller cannot be certified", loop, C, value, None, iterations, t0, stats, route)
    gap = bound - value
    scale = max(1.0, abs(bound))
    viol = budget_violation(loop, cons, C)
    stats.update(gap=gap, relative_gap=gap / scale, budget_violation=viol)
    what = (f"verified: the exact objective at the recovered C is {value:.10g}, the dual bound {bound:.10g} "
            f"(gap {gap:.3g}, relative {gap / scale:.3g})")
    status = gap_status(value, bound, viol, opts.verify_tol, solver_ok, loose_tol=max(1e-3, np.sqrt(opts.verify_tol)))
    msg = "; ".join(notes + [what])
    if status is Status.OPTIMAL_INACCURATE:
        if abs(gap) > tolerance(bound, opts.verify_tol):
            msg += f"; the match is looser than verify_tol={opts.verify_tol:g}"
        if viol > FEAS_TOL:
            msg += f"; a budget is exceeded by {viol:.3g} (relative)"
        if not solver_ok:
            msg += "; the solver reported an inaccurate solution"
    elif status is not Status.OPTIMAL:  # no first-order check here: an open gap is a failure
        msg += ("; the recovered controller does NOT attain the convex optimum within tolerance (solver "
                "inaccurate or stopped early)" if gap > 0 else "; the exact value EXCEEDS the bound: inconsistent")
        # the program value is not trustworthy here: keep it in stats["program_value"], not as a bound
        return result(Status.FAILED, msg, loop, C, value, None, iterations, t0, stats, route)
    return result(status, msg, loop, C, value, bound, iterations, t0, stats, route)
