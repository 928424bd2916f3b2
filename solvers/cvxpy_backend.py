"""Certified global optima of one-step PI with state-power terms (the exact convex program).

For ``K = w PI() - lam StatePower()`` (``w > 0``, ``lam >= 0``), optionally with a budget
``StatePower() <= P``, the maximum over controllers C equals the maximum of the concave
program (``notes/math.md``, "Exact convex reformulation")

    maximise   w/2 log det Sigma - w/2 log det D - lam Tr Sigma
    subject to Sigma - D >= 0,   W (Sigma - D - T Sigma T^T) W^T = 0,   [Tr Sigma <= P]

where the rows of W span the orthogonal complement of range(V). The backend

1. solves it, by default with a barrier Newton method that treats ``log det`` natively
   (``method="newton"``; about 0.7 s at n = 50 where Clarabel through cvxpy needs the
   2n x 2n PSD cone of ``log_det`` and takes 15 s), falling back to cvxpy with Clarabel
   or SCS (``method="conic"``) when the Newton solver cannot certify its answer;
2. recovers a controller C attaining the optimal Sigma by Gram completion
   (:mod:`solvers._gram_completion`; among all such C the one with the least motor power);
3. verifies: the exact pictl objective at C, ``objective.value(loop, C)``, must equal the
   convex optimum (``Result.bound``) within ``verify_tol``.

A motor-power penalty or budget is handled by a convex relaxation (an upper bound):
the controllers it yields are evaluated exactly, polished locally (CasADi when
:mod:`solvers.casadi_backend` is importable, else scipy with pictl's exact gradient),
and the status is ``optimal`` only where the bound-to-value gap closes.

Options of :func:`solve` (all keyword, all optional)
----------------------------------------------------
method : {"auto", "newton", "conic"}
    ``auto`` (default): Newton, then cvxpy if Newton cannot certify. Motor-power
    problems always use cvxpy.
solver : {"clarabel", "scs"}
    Conic solver for cvxpy (default Clarabel).
tol : float
    Convergence tolerance: relative duality gap for Newton (default 1e-9); passed to
    Clarabel as ``tol_gap_abs/tol_gap_rel/tol_feas`` and to SCS as ``eps_abs/eps_rel``.
max_iter : int
    Iteration limit (Newton steps; Clarabel ``max_iter``; SCS ``max_iters``).
verify_tol : float
    Relative tolerance between the exact value and the bound for ``optimal`` (default 1e-6).
relaxation : {"lifted", "lmi"}
    Motor-power relaxation (see :func:`solvers._cvx_conic.solve_motor_relaxation`).
polish : bool
    Polish motor-power problems locally (default True).
verbose : bool
    Solver output.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from pictl import Budget, LinearLoop, Objective, PictlError, evaluate
from solvers._blas_threads import single_blas_thread
from solvers._checks import check_problem
from solvers._cvx_conic import ConicOutcome, solve_exact, solve_motor_relaxation
from solvers._cvx_newton import newton_solve
from solvers._cvx_problem import (
    KNOWN_OPTIONS,
    ConvexSpec,
    Options,
    VCoordinates,
    analyse,
    parse_options,
    stabilizable,
    v_coordinates,
)
from solvers._gram_completion import complete
from solvers._result import Result, Status

__all__ = ["KNOWN_OPTIONS", "can_pose", "solve"]

Array = NDArray[np.float64]

BACKEND = "cvxpy"

UNBOUNDED_MESSAGE = (
    "PI without a state-power penalty or budget is unbounded: as the spectral radius of R = T + V C "
    "approaches 1 the stationary covariance Sigma grows without limit and so does 1/2 log det Sigma. "
    "Add a penalty (pictl.PI() - lam * pictl.StatePower(), lam > 0) or a budget (pictl.StatePower() <= P)."
)


#: Why the convex route does not take ``parameterization=`` (the front door's ``auto`` then picks CasADi).
PARAMETERIZATION_MESSAGE = (
    "the convex route optimises over the full controller C (its optimum is a certified upper bound "
    "for any parameterisation); it cannot restrict C to {par!r}: use backend='casadi'"
)


def can_pose(loop: LinearLoop, objective: Objective, constraints: Sequence[Budget] = ()) -> str | None:
    """None if the convex route can pose the problem, else the reason it cannot.

    Parameters
    ----------
    loop : pictl.LinearLoop
    objective : pictl.Objective
    constraints : sequence of pictl.Budget

    Returns
    -------
    str or None
    """
    return analyse(loop, objective, tuple(constraints)).reason


def solve(
    loop: LinearLoop,
    objective: Objective,
    constraints: Sequence[Budget] = (),
    **options: Any,
) -> Result:
    """Globally maximise ``objective`` over controllers C (see the module docstring).

    Parameters
    ----------
    loop : pictl.LinearLoop
    objective : pictl.Objective
        ``w PI() - lam StatePower() - mu MotorPower()`` with ``w, lam, mu >= 0``.
    constraints : sequence of pictl.Budget
        ``StatePower() <= P`` and/or ``MotorPower() <= P``.
    **options
        See the module docstring.

    Returns
    -------
    Result
        ``value`` is the exact pictl objective at ``C``; ``bound`` the convex optimum
        (exact program) or the relaxation's optimum (motor power).

    Raises
    ------
    InvalidParameterError
        Unknown or invalid options.
    PictlError
        Arguments of the wrong type.
    """
    t0 = time.perf_counter()
    cons = check_problem(loop, objective, constraints)
    options = dict(options)
    par = options.pop("parameterization", None)
    opts = parse_options(options)
    if par is not None:
        return Result(Status.NOT_SUPPORTED, PARAMETERIZATION_MESSAGE.format(par=par), BACKEND,
                      solve_time=time.perf_counter() - t0)
    spec = analyse(loop, objective, cons)
    if spec.reason is not None:
        return Result(Status.NOT_SUPPORTED, f"the convex route cannot pose this problem: {spec.reason}", BACKEND,
                      solve_time=time.perf_counter() - t0)
    ok, why = stabilizable(loop)
    if not ok:
        return Result(Status.INFEASIBLE, why, BACKEND, solve_time=time.perf_counter() - t0)
    if spec.unbounded and np.any(loop.V != 0):  # with V = 0 the loop is fixed and so is its PI
        return Result(Status.UNBOUNDED, UNBOUNDED_MESSAGE, BACKEND, solve_time=time.perf_counter() - t0,
                      stats={"spec": _spec_stats(spec)})
    coords = v_coordinates(loop)
    with single_blas_thread():
        if spec.motor:
            return _solve_motor(loop, objective, cons, spec, coords, opts, t0)
        return _solve_state(loop, objective, cons, spec, coords, opts, t0)


# -- helpers -------------------------------------------------------------------------------------------


def _spec_stats(spec: ConvexSpec) -> dict[str, Any]:
    return {
        "pi_weight": spec.w,
        "state_penalty": spec.lam,
        "motor_penalty": spec.mu,
        "state_budget": spec.state_budget,
        "motor_budget": spec.motor_budget,
    }


def _constant(loop: LinearLoop, spec: ConvexSpec) -> float:
    """``-w/2 log det D``: the part of the objective the programs leave out."""
    return -0.5 * spec.w * float(np.linalg.slogdet(loop.noise_covariance)[1])


def _evaluate(loop: LinearLoop, objective: Objective, C: Array) -> float | None:
    try:
        v = objective.value(loop, C)
    except (PictlError, np.linalg.LinAlgError, ValueError):
        return None
    return v if np.isfinite(v) else None


def _budget_violation(loop: LinearLoop, cons: tuple[Budget, ...], C: Array) -> float:
    """Largest relative budget violation at C (0 when every budget holds)."""
    worst = 0.0
    for c in cons:
        try:
            slack = c.slack(loop, C)
        except (PictlError, np.linalg.LinAlgError, ValueError):
            return np.inf
        worst = max(worst, -slack / max(1.0, abs(c.limit)))
    return worst


def _result(
    status: Status,
    message: str,
    loop: LinearLoop,
    C: Array | None,
    value: float | None,
    bound: float | None,
    iterations: int | None,
    t0: float,
    stats: dict[str, Any],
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
        value=value,
        C=C,
        R=R,
        Sigma=Sigma,
        bound=bound,
        iterations=iterations,
        solve_time=time.perf_counter() - t0,
        stats=stats,
    )


def _conic_failure(out: ConicOutcome, what: str, prefix: str) -> tuple[Status, str]:
    if out.status == "infeasible":
        return Status.INFEASIBLE, f"{prefix}{what} is infeasible ({out.message}): no stabilising controller meets the budgets"
    if out.status == "unbounded":
        return Status.UNBOUNDED, f"{prefix}{what} is unbounded ({out.message})"
    return Status.FAILED, f"{prefix}{out.message}"


# -- the exact program -----------------------------------------------------------------------------------


def _solve_state(
    loop: LinearLoop,
    objective: Objective,
    cons: tuple[Budget, ...],
    spec: ConvexSpec,
    coords: VCoordinates,
    opts: Options,
    t0: float,
) -> Result:
    const = _constant(loop, spec)
    stats: dict[str, Any] = {"spec": _spec_stats(spec), "formulation": "exact convex program", "rank_V": coords.r}
    notes: list[str] = []
    Sigma_t: Array | None = None
    bound: float | None = None
    iterations: int | None = None
    solver_ok = True
    if opts.method in ("auto", "newton") and spec.w > 0:
        nw = newton_solve(
            coords,
            spec.w,
            spec.lam,
            spec.state_budget,
            tol=opts.tol if opts.tol is not None else 1e-9,
            max_iter=opts.max_iter if opts.max_iter is not None else 500,
        )
        stats["newton"] = {"ok": nw.ok, "reason": nw.reason, "message": nw.message, "iterations": nw.iterations}
        if nw.ok and nw.Sigma_t is not None:
            Sigma_t, bound, iterations = nw.Sigma_t, nw.bound + const, nw.iterations
            stats.update(method="newton", solver="newton (barrier interior point)")
            notes.append(nw.message)
        elif opts.method == "newton":
            return _result(Status.FAILED, f"{nw.message}; method='newton' has no fallback (try method='conic')",
                           loop, None, None, None, nw.iterations, t0, stats)
        else:
            notes.append(f"Newton solver could not certify ({nw.message}); fell back to cvxpy")
    elif opts.method == "newton":
        return _result(Status.NOT_SUPPORTED, "method='newton' needs a PI term with positive weight; use "
                       "method='conic'", loop, None, None, None, None, t0, stats)
    if Sigma_t is None:
        out = solve_exact(coords, spec, opts)
        stats.update(method="conic", solver=opts.solver, cvxpy_status=out.cvxpy_status, solver_stats=out.stats)
        iterations = out.iterations
        prefix = "; ".join(notes) + "; " if notes else ""
        if out.status not in ("optimal", "optimal_inaccurate") or out.Sigma_t is None or out.value is None:
            status, msg = _conic_failure(out, "the convex program", prefix)
            return _result(status, msg, loop, None, None, None, iterations, t0, stats)
        Sigma_t, bound = out.Sigma_t, out.value + const
        solver_ok = out.status == "optimal"
        notes.append(out.message)
    if bound is None:  # pragma: no cover - both routes set Sigma_t and bound together
        return _result(Status.FAILED, "no bound", loop, None, None, None, iterations, t0, stats)
    return _verify(loop, objective, cons, coords, Sigma_t, bound, solver_ok, iterations, notes, stats, opts, t0)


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
    opts: Options,
    t0: float,
) -> Result:
    stats["program_value"] = bound
    try:
        comp = complete(coords, Sigma_t)
    except np.linalg.LinAlgError as exc:
        return _result(Status.FAILED, "; ".join(notes) + f"; Gram completion failed ({exc}): the solver's Sigma is "
                       "not positive definite", loop, None, None, None, iterations, t0, stats)
    stats.update(completion_residual=comp.residual, completion_psd_clip=comp.psd_clip)
    C = comp.C
    value = _evaluate(loop, objective, C)
    if value is None:
        return _result(Status.FAILED, "; ".join(notes) + "; the recovered controller does not give a stable loop",
                       loop, C, None, None, iterations, t0, stats)
    gap = bound - value
    scale = max(1.0, abs(bound))
    viol = _budget_violation(loop, cons, C)
    stats.update(gap=gap, relative_gap=gap / scale, budget_violation=viol)
    what = (f"verified: the exact objective at the recovered C is {value:.10g}, the convex optimum {bound:.10g} "
            f"(gap {gap:.3g}, relative {gap / scale:.3g})")
    tight = abs(gap) <= opts.verify_tol * scale and viol <= opts.verify_tol
    loose = abs(gap) <= max(1e-3, np.sqrt(opts.verify_tol)) * scale and viol <= 1e-3
    msg = "; ".join(notes + [what])
    if tight and solver_ok:
        status = Status.OPTIMAL
    elif tight or loose:
        status = Status.OPTIMAL_INACCURATE
        if not tight:
            msg += f"; the match is looser than verify_tol={opts.verify_tol:g}"
        if viol > opts.verify_tol:
            msg += f"; a budget is exceeded by {viol:.3g} (relative)"
        if not solver_ok:
            msg += "; the solver reported an inaccurate solution"
    else:
        msg += ("; the recovered controller does NOT attain the convex optimum within tolerance (solver "
                "inaccurate or stopped early)" if gap > 0 else "; the exact value EXCEEDS the bound: inconsistent")
        # the program value is not trustworthy here: keep it in stats["program_value"], not as a bound
        return _result(Status.FAILED, msg, loop, C, value, None, iterations, t0, stats)
    return _result(status, msg, loop, C, value, bound, iterations, t0, stats)


# -- motor power: relaxation, recovery, polish -------------------------------------------------------------


def _solve_motor(
    loop: LinearLoop,
    objective: Objective,
    cons: tuple[Budget, ...],
    spec: ConvexSpec,
    coords: VCoordinates,
    opts: Options,
    t0: float,
) -> Result:
    const = _constant(loop, spec)
    stats: dict[str, Any] = {
        "spec": _spec_stats(spec),
        "formulation": f"motor-power relaxation ({opts.relaxation})",
        "method": "conic",
        "solver": opts.solver,
    }
    out = solve_motor_relaxation(coords, spec, float(np.trace(loop.motor_noise)), opts)
    stats.update(cvxpy_status=out.cvxpy_status, solver_stats=out.stats)
    candidates: list[tuple[str, Array]] = []
    bound: float | None = None
    notes: list[str] = []
    if out.status in ("optimal", "optimal_inaccurate") and out.Sigma_t is not None and out.value is not None:
        bound = out.value + const
        notes.append(f"relaxation bound {bound:.10g} ({out.message})")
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
    elif out.status == "unbounded":
        notes.append(f"the relaxation is unbounded ({out.message}) and gives no bound; the exact problem may be "
                     "unbounded too")
        C0 = _lqr_controller(loop)
        if C0 is not None:
            candidates.append(("LQR start", C0))
    else:
        status, msg = _conic_failure(out, "the motor-power relaxation", "")
        return _result(status, msg, loop, None, None, None, out.iterations, t0, stats)
    best_C: Array | None = None
    best_v = -np.inf
    best_name = ""
    tried: dict[str, float | None] = {}
    for name, C in candidates:
        v = _evaluate(loop, objective, C)
        tried[name] = v
        if v is not None and _budget_violation(loop, cons, C) <= opts.verify_tol and v > best_v:
            best_C, best_v, best_name = C, v, name
    closed = bound is not None and best_C is not None and bound - best_v <= opts.verify_tol * max(1.0, abs(bound))
    if closed:
        notes.append(f"{best_name} already attains the bound: no polish needed")
    elif best_C is not None and opts.polish:
        Cp, pmsg = _polish(loop, objective, cons, best_C)
        notes.append(pmsg)
        if Cp is not None:
            v = _evaluate(loop, objective, Cp)
            tried["polished"] = v
            if v is not None and v > best_v and _budget_violation(loop, cons, Cp) <= opts.verify_tol:
                best_C, best_v, best_name = Cp, v, "polished"
    stats["candidates"] = tried
    if best_C is None:
        return _result(Status.FAILED, "; ".join(notes + ["no recovered controller is stable and within budget"]),
                       loop, None, None, bound, out.iterations, t0, stats)
    if bound is None:
        stats["gap"] = None
        return _result(Status.LOCAL_OPTIMUM, "; ".join(notes + [f"best exact value {best_v:.10g} ({best_name})"]),
                       loop, best_C, best_v, None, out.iterations, t0, stats)
    gap = bound - best_v
    scale = max(1.0, abs(bound))
    stats.update(gap=gap, relative_gap=gap / scale)
    summary = f"best exact value {best_v:.10g} ({best_name}), gap to the bound {gap:.3g} (relative {gap / scale:.3g})"
    msg = "; ".join([*notes, summary])
    if gap < -opts.verify_tol * scale:
        return _result(Status.FAILED, msg + "; the exact value EXCEEDS the relaxation bound: inconsistent", loop,
                       best_C, best_v, bound, out.iterations, t0, stats)
    if gap <= opts.verify_tol * scale:
        status = Status.OPTIMAL if out.status == "optimal" else Status.OPTIMAL_INACCURATE
        msg += "; the relaxation is tight here: global optimum"
    else:
        status = Status.LOCAL_OPTIMUM
        msg += "; the relaxation is not tight here: the value is a local optimum, the bound an upper bound"
    return _result(status, msg, loop, best_C, best_v, bound, out.iterations, t0, stats)


def _lqr_controller(loop: LinearLoop) -> Array | None:
    """A stabilising controller (discrete LQR with unit weights), or None."""
    try:
        X = sla.solve_discrete_are(loop.T, loop.V, np.eye(loop.n), np.eye(loop.m))
        return -np.linalg.solve(np.eye(loop.m) + loop.V.T @ X @ loop.V, loop.V.T @ X @ loop.T)
    except (np.linalg.LinAlgError, ValueError):
        return None


def _polish(loop: LinearLoop, objective: Objective, cons: tuple[Budget, ...], C0: Array) -> tuple[Array | None, str]:
    """Local polish from C0: the CasADi backend if it imports, else scipy with the exact gradient."""
    note = ""
    casadi_backend: Any = None
    try:
        from solvers import casadi_backend  # concurrent work: may be missing or incomplete
    except Exception as exc:  # noqa: BLE001 - any import-time failure means: no CasADi polish
        note = f"CasADi backend unavailable ({type(exc).__name__})"
    if casadi_backend is not None:
        try:
            res = casadi_backend.solve(loop, objective, cons, initial=[C0], starts=1)
            if res.ok and res.C is not None:
                return np.asarray(res.C, dtype=float), f"polished with CasADi ({res.status.value})"
            note = f"CasADi polish returned {res.status.value}: {res.message}"
        except Exception as exc:  # noqa: BLE001 - a failing polish must not lose the certified bound
            note = f"CasADi polish failed ({type(exc).__name__}: {exc})"
    Cp, smsg = _scipy_polish(loop, objective, cons, C0)
    return Cp, f"{note}; {smsg}"


def _scipy_polish(
    loop: LinearLoop, objective: Objective, cons: tuple[Budget, ...], C0: Array, maxiter: int = 300
) -> tuple[Array | None, str]:
    """scipy.optimize (L-BFGS-B, or SLSQP with budgets) on the exact objective and gradient."""
    from scipy.optimize import minimize

    m, n = loop.m, loop.n
    big = 1e12

    def fun(x: Array) -> tuple[float, Array]:
        try:
            v, g = objective.value_and_gradient(loop, x.reshape(m, n))
        except (PictlError, np.linalg.LinAlgError, ValueError):
            return big, np.zeros_like(x)
        return -v, -g.ravel()

    def slack(c: Budget) -> Any:
        def f(x: Array) -> float:
            try:
                return float(c.slack(loop, x.reshape(m, n)))
            except (PictlError, np.linalg.LinAlgError, ValueError):
                return -big

        return f

    def slack_jac(c: Budget) -> Any:
        def f(x: Array) -> Array:
            try:
                return -c.term.gradient(loop, x.reshape(m, n)).ravel()
            except (PictlError, np.linalg.LinAlgError, ValueError):
                return np.zeros_like(x)

        return f

    try:
        if cons:
            res = minimize(fun, C0.ravel(), jac=True, method="SLSQP", options={"maxiter": maxiter, "ftol": 1e-12},
                           constraints=[{"type": "ineq", "fun": slack(c), "jac": slack_jac(c)} for c in cons])
        else:
            res = minimize(fun, C0.ravel(), jac=True, method="L-BFGS-B",
                           options={"maxiter": maxiter, "ftol": 1e-15, "gtol": 1e-10})
    except (ValueError, np.linalg.LinAlgError, FloatingPointError) as exc:
        return None, f"scipy polish failed ({type(exc).__name__}: {exc})"
    return np.asarray(res.x).reshape(m, n), f"polished with scipy {'SLSQP' if cons else 'L-BFGS-B'} ({res.message})"
