"""Motor-power problems: a convex relaxation (an upper bound), controller recovery, local polish.

The relaxation (:func:`solvers.convex.conic.solve_motor_relaxation`) gives a bound and a
relaxed covariance; candidate controllers (``Y Sigma^-1``, the Gram completion of the
relaxed ``Sigma``) are evaluated exactly and the best is polished locally by the shared
local route over C (:func:`solvers._local.local_optimum`, pictl's exact gradient). The bound is the relaxation's
Lagrange dual evaluated exactly (:mod:`solvers.convex.duals`), never the conic solver's
objective (kept as ``stats["relaxation_value"]``); the status is
:func:`solvers._result.gap_status` of value and bound: ``optimal`` only where the gap closes.
Routes: ``"lifted+clarabel"`` (or ``lmi``/``scs``),
with ``+cspace`` when the polished controller is the answer.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from pictl import Budget, LinearLoop, Objective, stabilizing_controller
from solvers._newton_cg import preferred_method
from solvers._result import Result, Status, gap_status, tolerance
from solvers.convex.conic import solve_motor_relaxation
from solvers.convex.duals import MotorCertificate, certify_motor, excess_allowance
from solvers.convex.gram import complete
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

__all__ = ["solve_motor"]

Array = NDArray[np.float64]


def solve_motor(
    loop: LinearLoop,
    objective: Objective,
    cons: tuple[Budget, ...],
    spec: ConvexSpec,
    coords: VCoordinates,
    opts: ConvexOptions,
    t0: float,
) -> Result:
    const = constant(loop, spec)
    stats: dict[str, Any] = {
        "spec": spec_stats(spec),
        "formulation": f"motor-power relaxation ({opts.relaxation})",
        "method": "conic",
        "solver": opts.solver,
    }
    out = solve_motor_relaxation(coords, spec, float(np.trace(loop.motor_noise)), opts)
    stats.update(cvxpy_status=out.cvxpy_status, solver_stats=out.stats)
    candidates: list[tuple[str, Array]] = []
    bound: float | None = None
    notes: list[str] = []
    relax = f"{opts.relaxation}+{opts.solver}"
    if out.status.ok and out.Sigma_t is not None and out.value is not None:
        bound = out.value + const
        notes.append(f"relaxation value {bound:.10g} ({out.message}; the solver's objective, not used as the bound)")
        S = out.Sigma_t
        if out.Y is not None:
            try:
                Ct = sla.solve(S, out.Y.T, assume_a="pos").T  # Y Sigma^-1
                candidates.append(("C = Y Sigma^-1", Ct @ coords.Q.T))
            except (np.linalg.LinAlgError, ValueError):
                pass
        try:
            candidates.append(("Gram completion of the relaxed Sigma", complete(coords, S).C))
        except np.linalg.LinAlgError:
            pass
    elif out.status is Status.UNBOUNDED:
        notes.append(f"the relaxation is unbounded ({out.message}) and gives no bound; the exact problem may be "
                     "unbounded too")
        C0 = stabilizing_controller(loop)
        if C0 is not None:
            candidates.append(("stabilising start (pictl.stabilizing_controller)", C0))
    else:
        status, msg = conic_failure(out, "the motor-power relaxation", "")
        return result(status, msg, loop, None, None, None, out.iterations, t0, stats, relax)
    best_C: Array | None = None
    best_v = -np.inf
    best_name = ""
    polisher = ""
    tried: dict[str, float | None] = {}
    for name, C in candidates:
        v = evaluate_exact(loop, objective, C)
        tried[name] = v
        if v is not None and budget_violation(loop, cons, C) <= opts.verify_tol and v > best_v:
            best_C, best_v, best_name = C, v, name
    duals = [] if out.duals is None else [out.duals]
    eta0 = (0.0, 0.0) if out.duals is None else (out.duals[1], out.duals[2])
    covs = [] if out.Sigma_t is None else [coords.Q @ out.Sigma_t @ coords.Q.T]
    scale = 1.0 if bound is None else abs(bound)

    def certificate(controllers: list[Array]) -> MotorCertificate:
        return certify_motor(loop, spec, controllers=controllers, covariances=covs, multipliers=duals, eta0=eta0,
                             scale=scale)

    cert = certificate([] if best_C is None else [best_C])
    closed = cert.valid and best_C is not None and cert.bound - best_v <= tolerance(cert.bound, opts.verify_tol)
    if closed:
        notes.append(f"{best_name} already attains the dual bound")
    # A candidate that attains the bound is polished too when there is no budget and its value is
    # accurate: from the conic solver's covariance it is stationary only to about 1e-5 (12 of 12
    # small loops with PI - 0.1 SP - 0.2 MP failed judge's 1e-6); the polish is kept only if the
    # bound still closes at its end point. With budgets such a candidate is kept as it is: a
    # polish's end point may cross a budget by a rounding amount that no projection undoes when two
    # budgets bind (a review found certified answers turned failed that way).
    if (best_C is not None and opts.polish and not (closed and cons)
            and (not closed or evaluates_accurately(loop, objective, best_C))):
        if closed:  # Newton-CG, capped: from a candidate at the bound a polish is a few steps
            Cp, pmsg = polish(loop, objective, cons, best_C, method=preferred_method(objective),
                              max_iter=POLISH_NEWTON_ITER)
        else:
            Cp, pmsg = polish(loop, objective, cons, best_C)
        if not closed:
            notes.append(pmsg)
        if Cp is not None:
            v = evaluate_exact(loop, objective, Cp)
            tried["polished"] = v
            if v is not None and v > best_v and budget_violation(loop, cons, Cp) <= opts.verify_tol:
                new = certificate([Cp])
                if not closed or (new.valid and new.bound - v <= tolerance(new.bound, opts.verify_tol)):
                    best_C, best_v, best_name, polisher, cert = Cp, v, "polished", "cspace", new
                    if closed:
                        notes.append(pmsg)
    stats["candidates"] = tried
    stats["relaxation_value"] = bound
    stats["dual_certificate"] = cert.reason
    route = relax + (f"+{polisher}" if polisher else "")
    dual = cert.bound if cert.valid else None  # the conic objective is no dual value: only g counts
    if dual is not None and best_C is not None:
        dual += excess_allowance(loop, best_C, spec, cert.eta)
    if best_C is None:
        return result(Status.FAILED, "; ".join(notes + ["no recovered controller is stable and within budget"]),
                       loop, None, None, dual, out.iterations, t0, stats, route)
    if dual is None:
        stats["gap"] = None
        return result(Status.LOCAL_OPTIMUM, "; ".join(notes + [f"best exact value {best_v:.10g} ({best_name}); no "
                                                                f"valid dual point ({cert.reason})"]),
                       loop, best_C, best_v, None, out.iterations, t0, stats, route)
    gap = dual - best_v
    rel = gap / max(1.0, abs(dual))
    stats.update(gap=gap, relative_gap=rel)
    summary = (f"best exact value {best_v:.10g} ({best_name}), Lagrange dual bound {dual:.10g} from the "
               f"{cert.reason}, gap {gap:.3g} (relative {rel:.3g})")
    msg = "; ".join([*notes, summary])
    status = gap_status(best_v, dual, budget_violation(loop, cons, best_C), opts.verify_tol)
    if status is Status.FAILED:
        return result(Status.FAILED, msg + "; the exact value EXCEEDS the dual bound: inconsistent", loop,
                       best_C, best_v, None, out.iterations, t0, stats, route)
    if status is Status.OPTIMAL:
        msg += "; the relaxation is tight here: global optimum"
    else:
        msg += "; the relaxation is not tight here: the value is a local optimum, the bound an upper bound"
    return result(status, msg, loop, best_C, best_v, dual, out.iterations, t0, stats, route)
