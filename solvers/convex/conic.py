"""cvxpy formulations: the exact log-det program and the motor-power relaxations.

Everything is posed in V-coordinates (:class:`VCoordinates`), where the linear
equality of the exact program is the bb-block ``S_bb - B S B^T = D_bb``. Equalities on
symmetric matrix expressions are imposed on the upper triangle and the diagonal only
(``cp.upper_tri`` + ``cp.diag``): the redundant lower-triangle rows made Clarabel fail at
n = 20.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from solvers._native import NativeFailure, run_native
from solvers._result import Status
from solvers.convex.options import ConvexOptions
from solvers.convex.problem import ConvexSpec, VCoordinates

__all__ = ["STATUS_MAP", "ConicOutcome", "solve_exact", "solve_motor_relaxation"]

Array = NDArray[np.float64]

#: cvxpy status -> solvers.Status
STATUS_MAP: dict[str, Status] = {
    "optimal": Status.OPTIMAL,
    "optimal_inaccurate": Status.OPTIMAL_INACCURATE,
    "infeasible": Status.INFEASIBLE,
    "infeasible_inaccurate": Status.INFEASIBLE,
    "unbounded": Status.UNBOUNDED,
    "unbounded_inaccurate": Status.UNBOUNDED,
    "user_limit": Status.FAILED,
    "solver_error": Status.FAILED,
    "infeasible_or_unbounded": Status.FAILED,
}


@dataclass
class ConicOutcome:
    """What a cvxpy solve produced.

    Attributes
    ----------
    status : Status
        ``OPTIMAL``, ``OPTIMAL_INACCURATE``, ``INFEASIBLE``, ``UNBOUNDED`` or ``FAILED``.
    cvxpy_status : str or None
    message : str
    value : float or None
        Optimal value of the program (without the constant ``-w/2 log det D``).
    Sigma_t : ndarray or None
        Optimal covariance, V-coordinates.
    Y : ndarray or None
        ``C~ Sigma~`` (relaxations only), V-coordinates.
    stats : dict
    """

    status: Status
    cvxpy_status: str | None
    message: str
    value: float | None = None
    Sigma_t: Array | None = None
    Y: Array | None = None
    iterations: int | None = None
    stats: dict[str, Any] = field(default_factory=dict)
    #: The solver's multipliers ``(K, eta_s, eta_m)`` of the relaxation (original coordinates; the
    #: sign convention is not relied on: :func:`solvers.convex.duals.certify_motor` checks both).
    duals: tuple[Array, float, float] | None = None


def _solver_kwargs(opts: ConvexOptions) -> tuple[str, dict[str, Any]]:
    kw: dict[str, Any] = {"verbose": opts.verbose}
    if opts.solver == "clarabel":
        if opts.max_iter is not None:
            kw["max_iter"] = opts.max_iter
        if opts.tol is not None:
            kw.update(tol_gap_abs=opts.tol, tol_gap_rel=opts.tol, tol_feas=opts.tol)
        return "CLARABEL", kw
    if opts.max_iter is not None:
        kw["max_iters"] = opts.max_iter
    if opts.tol is not None:
        kw.update(eps_abs=opts.tol, eps_rel=opts.tol)
    return "SCS", kw


def _sym_equal_zero(cp: Any, E: Any) -> list[Any]:
    """``E == 0`` for a symmetric expression, on the diagonal and the strict upper triangle."""
    cons = [cp.diag(E) == 0]
    if E.shape[0] > 1:
        cons.append(cp.upper_tri(E) == 0)
    return cons


def _run(cp: Any, prob: Any, opts: ConvexOptions) -> tuple[str | None, str, dict[str, Any], float]:
    """Solve ``prob``; every exception becomes a failed status with its message."""
    name, kw = _solver_kwargs(opts)
    t0 = time.perf_counter()

    def call() -> None:
        with warnings.catch_warnings():
            # cvxpy warns when a solver reports an inaccurate solution; the status says so already
            warnings.filterwarnings("ignore", message=".*[Ss]olution may be inaccurate.*", category=UserWarning)
            prob.solve(solver=name, **kw)

    try:  # Clarabel's Rust panics and cvxpy's errors become a status; its output stays off the terminal
        run_native(call, verbose=opts.verbose, what=f"{name} inside cvxpy")
    except NativeFailure as exc:
        stats: dict[str, Any] = {"solver": name, "native_output": exc.output}
        return None, str(exc), stats, time.perf_counter() - t0
    elapsed = time.perf_counter() - t0
    st = prob.solver_stats
    stats = {
        "solver": name,
        "cvxpy_status": prob.status,
        "solve_time": getattr(st, "solve_time", None),
        "setup_time": getattr(st, "setup_time", None),
        "num_iters": getattr(st, "num_iters", None),
        "compile_and_solve_time": elapsed,
    }
    return prob.status, f"{name} via cvxpy: {prob.status}", stats, elapsed


def solve_exact(coords: VCoordinates, spec: ConvexSpec, opts: ConvexOptions) -> ConicOutcome:
    """The exact convex program (no motor terms) with cvxpy.

    maximise ``w/2 log det S - lam Tr S`` over symmetric S with ``S - D >= 0``,
    ``S_bb - B S B^T = D_bb`` and ``Tr S <= P`` if there is a state budget.
    """
    import cvxpy as cp

    n, r = coords.n, coords.r
    s = _scale(coords)  # Sigma = s * S: the program in units of the average noise variance
    Dn = coords.D / s
    S = cp.Variable((n, n), symmetric=True)
    cons = [S - Dn >> 0]
    if n - r:
        E = S[r:, r:] - coords.B @ S @ coords.B.T - Dn[r:, r:]
        cons += _sym_equal_zero(cp, E)
    if spec.state_budget is not None:
        cons.append(cp.trace(S) <= spec.state_budget / s)
    obj = -(spec.lam * s) * cp.trace(S)
    if spec.w > 0:
        obj = 0.5 * spec.w * cp.log_det(S) + obj
    prob = cp.Problem(cp.Maximize(obj), cons)
    status, msg, stats, _ = _run(cp, prob, opts)
    return _outcome(status, msg, stats, prob, S, None, s, 0.5 * spec.w * n * np.log(s))


def _scale(coords: VCoordinates) -> float:
    """Average noise variance ``Tr D / n``: the programs are posed for ``Sigma / s``."""
    return float(np.trace(coords.D)) / coords.n


def solve_motor_relaxation(
    coords: VCoordinates, spec: ConvexSpec, Sk_trace: float, opts: ConvexOptions
) -> ConicOutcome:
    """Convex relaxation (upper bound) of a problem with motor-power terms.

    With ``Y = C~ Sigma~`` (``C~ = C Q``, V-coordinates) the motor power is
    ``Tr(C~ Sigma~ C~^T) + Tr Sk = Tr(Y Sigma~^-1 Y^T) + Tr Sk``.

    ``relaxation="lifted"`` (default): a variable ``Z >= Y Sigma^-1 Y^T`` (the LMI
    ``[[Z, Y], [Y^T, Sigma]] >= 0``) stands for ``C Sigma C^T`` and enters the covariance
    equation linearly, ``Sigma = T Sigma T^T + V Y T^T + T Y^T V^T + V Z V^T + D``. The slack
    ``Z - Y Sigma^-1 Y^T`` acts as extra motor noise and is charged as motor power: the
    optimum over stochastic controllers, a valid and tighter bound.

    ``relaxation="lmi"``: ``[[Sigma - D, T Sigma + V Y], [(T Sigma + V Y)^T, Sigma]] >= 0``
    with ``matrix_frac`` for the motor power (``Sigma >= R Sigma R^T + D``).
    """
    import cvxpy as cp

    n = coords.n
    s = _scale(coords)  # Sigma = s S, Y = s Y', Z = s Z'
    Tt, Dt = coords.T, coords.D / s
    Vt = coords.Vt
    m = Vt.shape[1]
    S = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((m, n))
    cons: list[Any] = []
    eq: list[Any] = []
    if opts.relaxation == "lifted":
        Z = cp.Variable((m, m), symmetric=True)
        TY = Tt @ Y.T @ Vt.T
        E = S - (Tt @ S @ Tt.T + TY + TY.T + Vt @ Z @ Vt.T + Dt)
        eq = _sym_equal_zero(cp, E)
        cons += eq
        cons.append(cp.bmat([[Z, Y], [Y.T, S]]) >> 0)
        motor = s * cp.trace(Z) + Sk_trace
    else:
        RS = Tt @ S + Vt @ Y
        cons.append(cp.bmat([[S - Dt, RS], [RS.T, S]]) >> 0)
        motor = s * cp.matrix_frac(Y.T, S) + Sk_trace
    budgets: list[Any] = [None, None]
    if spec.state_budget is not None:
        budgets[0] = cp.trace(S) <= spec.state_budget / s
        cons.append(budgets[0])
    if spec.motor_budget is not None:
        budgets[1] = motor <= spec.motor_budget
        cons.append(budgets[1])
    obj = -(spec.lam * s) * cp.trace(S)
    if spec.w > 0:
        obj = obj + 0.5 * spec.w * cp.log_det(S)
    if spec.mu > 0:
        obj = obj - spec.mu * motor
    prob = cp.Problem(cp.Maximize(obj), cons)
    status, msg, stats, _ = _run(cp, prob, opts)
    out = _outcome(status, msg, stats, prob, S, Y, s, 0.5 * spec.w * n * np.log(s))
    if out.Sigma_t is not None and eq:
        out.duals = _multipliers(eq, budgets, coords.Q, s)
    return out


def _multipliers(eq: list[Any], budgets: list[Any], Q: Array, s: float) -> tuple[Array, float, float] | None:
    """The equality multiplier as a symmetric matrix in original units, and the budget multipliers."""
    d = eq[0].dual_value
    if d is None:
        return None
    d = np.atleast_1d(np.asarray(d, dtype=float)).ravel()
    n = d.size
    Kt = np.diag(d)
    if len(eq) > 1:
        u = eq[1].dual_value
        if u is None:
            return None
        iu = np.triu_indices(n, 1)
        Kt[iu] = 0.5 * np.asarray(u, dtype=float).ravel()
        Kt[(iu[1], iu[0])] = Kt[iu]
    etas = [0.0 if c is None or c.dual_value is None else float(np.asarray(c.dual_value).ravel()[0])
            for c in budgets]
    return Q @ Kt @ Q.T / s, etas[0] / s, etas[1]


def _outcome(
    status: str | None, msg: str, stats: dict[str, Any], prob: Any, S: Any, Y: Any, scale: float, offset: float
) -> ConicOutcome:
    """Map a solved problem back: ``Sigma = scale * S``, ``Y = scale * Y'``, value + ``offset``."""
    if status is None:
        return ConicOutcome(Status.FAILED, None, msg, stats=stats)
    mapped = STATUS_MAP.get(status, Status.FAILED)
    if status == "user_limit":
        msg += " (the solver stopped at its iteration or time limit; raise max_iter)"
    it = stats.get("num_iters")
    out = ConicOutcome(mapped, status, msg, iterations=None if it is None else int(it), stats=stats)
    if mapped in (Status.OPTIMAL, Status.OPTIMAL_INACCURATE):
        val = prob.value
        Sv = S.value
        if val is None or Sv is None or not np.isfinite(val) or not np.all(np.isfinite(Sv)):
            out.status = Status.FAILED
            out.message = msg + " but returned no finite solution"
            return out
        out.value = float(val) + offset
        out.Sigma_t = 0.5 * scale * (np.asarray(Sv) + np.asarray(Sv).T)
        if Y is not None and Y.value is not None:
            out.Y = scale * np.asarray(Y.value, dtype=float)
    return out
