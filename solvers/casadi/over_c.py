"""CasADi + IPOPT over C only: the backend's route ``"ipopt-cspace"`` and the solver under it.

:func:`solve_cspace` is the multistart solve, :func:`solve_in_cspace` the backend's route that
returns a :class:`solvers.Result` (the exact pictl value at the returned C, never IPOPT's number).
The lifted CasADi model (:mod:`solvers.casadi.model`) carries ``Sigma`` as ``n(n+1)/2``
extra unknowns with the Lyapunov equation as constraints. Here IPOPT sees only the entries
of C (or a parameterisation's ``theta``): a :class:`casadi.Callback` evaluates the objective
and the budget terms with pictl's Schur-Lyapunov route (Eq. 13, 16, 36), and its Jacobian
is a second Callback returning pictl's exact adjoint gradients (one Schur factorisation
serves value and gradients at a point). IPOPT runs with
``hessian_approximation = limited-memory``; budgets ``term <= limit`` are IPOPT inequality
constraints with their exact gradients. Every start is presolved by pictl's local routes over C
(:func:`solvers._local.local_optimum`, with the budgets), so IPOPT mostly confirms a KKT point.

Outside the stable region (spectral radius of R >= 1) the callbacks return NaN, which IPOPT
treats as an evaluation error at a trial point and answers by shortening the step.
IPOPT's output goes to a captured log (printed only with ``verbose=True``).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

import pictl
from pictl import Budget, InvalidParameterError, LinearLoop, Objective, Parameterization, PictlError
from solvers._evaluator import Evaluator
from solvers._local import local_optimum, random_stabilizing_starts
from solvers._native import captured_output, interrupts_noted
from solvers._newton_cg import preferred_method
from solvers._result import LocalOptimum, Result, Status
from solvers.casadi.callback import DenseCallback
from solvers.casadi.options import CasadiOptions
from solvers.casadi.outcome import BACKEND

__all__ = ["ROUTE", "SUCCESS_STATUSES", "CasadiCSpaceOutcome", "StartOutcome", "solve_cspace", "solve_in_cspace"]

Array = NDArray[np.float64]

#: IPOPT return statuses counted as a successful start.
SUCCESS_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass(frozen=True)
class StartOutcome:
    """One IPOPT run.

    Attributes
    ----------
    value : float or None
        Exact pictl objective at the end point (None if it is not a stable loop).
    C : ndarray
    x : ndarray
        The decision vector at the end (``C.ravel()`` or ``theta``).
    return_status : str
        IPOPT's ``return_status``.
    success : bool
        ``return_status`` in :data:`SUCCESS_STATUSES`, a stable end point and feasible budgets.
    iterations : int
    seconds : float
    """

    value: float | None
    C: Array
    x: Array
    return_status: str
    success: bool
    iterations: int
    seconds: float


@dataclass(frozen=True)
class CasadiCSpaceOutcome:
    """Best of a multistart IPOPT run in controller space.

    Attributes
    ----------
    C : ndarray or None
        Best successful controller (None when every start failed).
    theta : ndarray or None
        Its parameters when a parameterisation was given.
    value : float or None
        Exact pictl objective at ``C``.
    success : bool
        At least one start succeeded.
    message : str
    starts : tuple of StartOutcome
    failed_starts : int
    seconds : float
    log : str
        IPOPT's captured output (empty unless ``capture_log=True``).
    """

    C: Array | None
    theta: Array | None
    value: float | None
    success: bool
    message: str
    starts: tuple[StartOutcome, ...]
    failed_starts: int
    seconds: float
    log: str = ""


class _Values(DenseCallback):
    """``x -> (-f(x), term_1(x), ..., term_b(x))``; NaN outside the stable region."""

    def __init__(self, name: str, ev: Evaluator) -> None:
        self._ev = ev
        self._nx = ev.size
        self._nb = len(ev.constraints)
        self._jac: _Jacobian | None = None
        super().__init__(name, [(self._nx, 1)], [(1, 1), (self._nb, 1)])

    def eval(self, arg: Sequence[Any]) -> list[Any]:
        x = np.asarray(arg[0], dtype=float).reshape(-1)
        f = self._ev.value(x)
        b = self._ev.budget_values(x) if f is not None else None
        if f is None or b is None:
            return [ca.DM(np.nan), ca.DM(np.full((self._nb, 1), np.nan))]
        return [ca.DM(-f), ca.DM(np.asarray(b).reshape(-1, 1))]

    def has_jacobian(self) -> bool:
        return True

    def get_jacobian(self, name: str, inames: Sequence[str], onames: Sequence[str], opts: Mapping[str, Any]) -> Any:
        self._jac = _Jacobian(name, self._ev, list(inames), list(onames), dict(opts))
        return self._jac


class _Jacobian(DenseCallback):
    """``(x, f, g) -> (d(-f)/dx, dg/dx)`` from pictl's adjoint gradients."""

    def __init__(self, name: str, ev: Evaluator, inames: list[str], onames: list[str], opts: dict[str, Any]) -> None:
        self._ev = ev
        self._nx = ev.size
        self._nb = len(ev.constraints)
        self._inames, self._onames = inames, onames
        # one block per (output, input) pair: (-f, x) and (g, x)
        super().__init__(name, [(self._nx, 1), (1, 1), (self._nb, 1)], [(1, self._nx), (self._nb, self._nx)], opts)

    def get_name_in(self, i: int) -> str:
        return self._inames[i]

    def get_name_out(self, i: int) -> str:
        return self._onames[i]

    def eval(self, arg: Sequence[Any]) -> list[Any]:
        x = np.asarray(arg[0], dtype=float).reshape(-1)
        nan_f = ca.DM(np.full((1, self._nx), np.nan))
        nan_g = ca.DM(np.full((self._nb, self._nx), np.nan))
        r = self._ev.value_grad(x)
        if r is None:
            return [nan_f, nan_g]
        rows = []
        for b in self._ev.constraints:
            rb = self._ev.value_grad(x, b.term)
            if rb is None:
                return [nan_f, nan_g]
            rows.append(rb[1])
        jg = np.array(rows).reshape(self._nb, self._nx)
        return [ca.DM(-r[1].reshape(1, -1)), ca.DM(jg)]


def _presolved(loop: LinearLoop, objective: Objective, par: Parameterization | None, xs: Array) -> Array:
    """End point of a local run from ``xs``: over C Newton-CG or L-BFGS-B then Newton-CG
    (:func:`solvers._newton_cg.preferred_method`), over theta L-BFGS-B."""
    if par is None:
        out = local_optimum(loop, objective, C0=xs.reshape(loop.m, loop.n), method=preferred_method(objective))
        return np.asarray(out.C, dtype=float).ravel()
    out = local_optimum(loop, objective, parameterization=par, theta0=xs)
    assert out.theta is not None
    return np.asarray(out.theta, dtype=float)


#: IPOPT options of a start on a presolved optimum with budgets: the presolve's point and
#: multipliers as they are, a barrier of 1e-9 (the point is on the budget's boundary; a larger
#: barrier first walks back into the interior). Measured on ``PI()`` under ``Tr Sigma <= P``:
#: 2 IPOPT iterations at n = 50 and 100, m = 10, against 509 and 752 from the cold start.
WARM_BUDGET_OPTIONS: dict[str, Any] = {
    "warm_start_init_point": "yes",
    "mu_init": 1e-9,
    "warm_start_bound_push": 1e-9,
    "warm_start_bound_frac": 1e-9,
    "warm_start_mult_bound_push": 1e-9,
    "warm_start_slack_bound_push": 1e-9,
    "warm_start_slack_bound_frac": 1e-9,
    "acceptable_iter": 3,
}


def _presolved_with_budgets(
    loop: LinearLoop, objective: Objective, cons: tuple[Budget, ...], limits: Array, xs: Array
) -> tuple[Array, Array] | None:
    """A local optimum under the budgets from ``xs`` and its multipliers, or None when none was found.

    :func:`solvers._local.local_optimum` with ``method="auto"`` (Newton on the multiplier of one
    budget, SLSQP or the augmented Lagrangian for several) under the limits IPOPT sees
    (``limits``: each budget's limit less IPOPT's bound relaxation, so that a point IPOPT accepts
    as it is meets every budget exactly); its end point counts only when the local route reports
    convergence (first-order conditions, every budget met) and it meets the budgets exactly.
    """
    tight = tuple(b.term <= float(lim) for b, lim in zip(cons, limits, strict=True))
    try:
        out = local_optimum(loop, objective, tight, C0=xs.reshape(loop.m, loop.n))
    except PictlError:
        return None
    C = np.asarray(out.C, dtype=float)
    if (not out.converged or len(out.multipliers) != len(cons)
            or any(float(b.term.value(loop, C)) > b.limit for b in cons)):
        return None
    return C.ravel(), np.asarray(out.multipliers, dtype=float)


def _run_ipopt(solver: Any, x0: Array, args: dict[str, Any], verbose: bool) -> tuple[Array, str, int, str]:
    """One IPOPT run: ``(x, return status, iterations, captured output)``; a CasADi error is a status."""
    with captured_output(not verbose) as printed:
        try:
            sol = solver(x0=x0, **args)
            xf = np.asarray(sol["x"], dtype=float).reshape(-1)
            stats = dict(solver.stats())
            status = str(stats.get("return_status", "unknown"))
            iters = int(stats.get("iter_count", 0))
        except RuntimeError as exc:  # CasADi wraps callback/IPOPT errors
            xf, status, iters = x0, f"exception: {exc}", 0
    return xf, status, iters, printed.text


def solve_cspace(
    loop: LinearLoop,
    objective: Objective,
    constraints: Sequence[Budget] = (),
    *,
    C0: ArrayLike | None = None,
    parameterization: Parameterization | None = None,
    theta0: ArrayLike | None = None,
    starts: int = 1,
    seed: int = 0,
    tol: float = 1e-9,
    max_iter: int = 3000,
    memory: int = 6,
    presolve: bool = False,
    verbose: bool = False,
    capture_log: bool = False,
    ipopt: Mapping[str, Any] | None = None,
) -> CasadiCSpaceOutcome:
    """Maximise ``objective`` over C with IPOPT (exact first derivatives, L-BFGS Hessian).

    Parameters
    ----------
    loop : pictl.LinearLoop
    objective : pictl.Objective
        Any pictl objective.
    constraints : sequence of pictl.Budget
        ``term <= limit`` as IPOPT inequalities.
    C0 : array_like, optional
        First start (default :func:`pictl.stabilizing_controller`).
    parameterization : pictl.Parameterization, optional
        Optimise ``theta`` (``theta0`` is then the only start used).
    theta0 : array_like, optional
    starts : int
        Number of starts: ``C0`` and ``starts - 1`` random stabilising perturbations of it
        (:func:`solvers._local.random_stabilizing_starts`, seeded with ``seed``).
    seed : int
    tol : float
        IPOPT ``tol``.
    max_iter : int
        IPOPT ``max_iter`` per start.
    memory : int
        ``limited_memory_max_history``. Measured at n = 30, m = 15 (450 unknowns): IPOPT's own
        work per iteration is about 26 ms with 6 pairs and 78 ms with 20 (its low-rank
        augmented-system solves), while a pictl evaluation costs about 3 ms; hence 6.
    presolve : bool
        Run :func:`solvers._local.local_optimum` from each start first and hand its end point to
        IPOPT, which then only checks (and if needed improves) the KKT point. Without budgets:
        over C Newton-CG for one-step PI, else L-BFGS-B then Newton-CG; over theta L-BFGS-B.
        With budgets, over C: the local route with budgets (Newton on the multiplier of one
        budget) under the limits IPOPT sees; when it converges, IPOPT starts warm on its point and
        multipliers (:data:`WARM_BUDGET_OPTIONS`), else (and when the warm run does not end on a
        point that meets every budget exactly) cold from the start as without a presolve; over
        theta or with a zero limit, cold. IPOPT's
        per-iteration overhead makes the pure IPOPT route several times slower than the local
        routes over C; this keeps IPOPT's status reporting at about their cost.
    verbose : bool
        Let IPOPT print (``print_level`` 5).
    capture_log : bool
        Keep IPOPT's output in :attr:`CasadiCSpaceOutcome.log` (printed at ``print_level`` 5).
    ipopt : mapping, optional
        Further IPOPT options (override the defaults).

    Returns
    -------
    CasadiCSpaceOutcome
        ``success`` False when every start failed; each start's IPOPT status is kept.

    Raises
    ------
    InvalidParameterError
        ``starts < 1``, a missing ``theta0``, or a loop that cannot be stabilised.
    """
    t0 = time.perf_counter()
    if isinstance(starts, bool) or not isinstance(starts, int) or starts < 1:
        raise InvalidParameterError(f"starts must be an integer >= 1, got {starts!r:.40}")
    cons = tuple(constraints)
    ev = Evaluator(loop, objective, cons, parameterization)
    if parameterization is not None:
        if theta0 is None:
            raise InvalidParameterError("theta0: a parameterised solve needs its starting parameters")
        x_starts = [parameterization.check_params(theta0).astype(float)]
    else:
        base = None if C0 is None else loop.check_controller(C0)
        cs = random_stabilizing_starts(loop, starts - 1, seed=seed, C0=base) if starts > 1 else []
        if base is None:
            base = random_stabilizing_starts(loop, 1, seed=seed, scale=0.0)[0]
        x_starts = [np.asarray(C, dtype=float).ravel() for C in [base, *cs]]
    opts: dict[str, Any] = {
        "hessian_approximation": "limited-memory",
        "limited_memory_max_history": memory,
        "limited_memory_initialization": "scalar2",
        "tol": tol,
        "acceptable_tol": max(tol, 1e-7),
        "max_iter": max_iter,
        "print_level": 5 if (verbose or capture_log) else 0,
        "sb": "yes",
    }
    if presolve and not cons:
        opts["acceptable_iter"] = 3  # IPOPT starts at an L-BFGS-B optimum: confirm it, do not grind on
    user = {k.removeprefix("ipopt."): v for k, v in (ipopt or {}).items()}
    opts.update(user)
    cb = _Values("pictl_cspace", ev)
    x = ca.MX.sym("x", ev.size)
    fg = cb(x)
    nlp = {"x": x, "f": fg[0], "g": fg[1]}
    built: dict[bool, Any] = {}

    def solver_for(warm: bool) -> Any:
        """The IPOPT solver, cold or in warm-start mode (built on first use; the user's options win)."""
        if warm not in built:
            o = {**opts, **WARM_BUDGET_OPTIONS, **user} if warm else opts
            built[warm] = ca.nlpsol("pictl_cspace_nlp", "ipopt", nlp,
                                    {"ipopt": o, "print_time": False, "error_on_fail": False,
                                     "show_eval_warnings": False, "calc_lam_p": False})
        return built[warm]

    # IPOPT relaxes each bound by bound_relax_factor * max(1, |bound|): offset it, so that a
    # budget is met by the exact value (a start whose exact value breaks one is no success)
    relax = float(opts.get("bound_relax_factor", 1e-8))
    ubg = np.array([b.limit - relax * max(1.0, abs(b.limit)) for b in cons])
    # over theta, and with a limit at or below the relaxation (a term held at its floor, a degenerate
    # KKT point), IPOPT starts cold
    budget_presolve = presolve and bool(cons) and parameterization is None and bool(np.all(ubg > 0.0))

    def judged(xf: Array, status: str) -> tuple[float | None, bool]:
        """The exact value at ``xf`` and whether the start succeeded (every budget met exactly)."""
        value = ev.value(xf)
        return value, status in SUCCESS_STATUSES and value is not None and ev.violation(xf) <= 0.0
    lbg = np.full(len(cons), -np.inf)
    results: list[StartOutcome] = []
    log_parts: list[str] = []
    with interrupts_noted() as interrupts:  # IPOPT swallows Ctrl-C as a failed start: raised after each one
        for xs in x_starts:
            t1 = time.perf_counter()
            args: dict[str, Any] = {"lbg": lbg, "ubg": ubg}
            x_cold = xs
            if budget_presolve:
                pre = _presolved_with_budgets(loop, objective, cons, ubg, xs)
                if pre is not None:
                    xs, args["lam_g0"] = pre
            elif presolve and not cons:
                xs = _presolved(loop, objective, parameterization, xs)
            xf, status, iters, text = _run_ipopt(solver_for("lam_g0" in args), xs, args, verbose)
            value, ok = judged(xf, status)
            if not ok and "lam_g0" in args:  # the warm start did not end feasible: IPOPT from the start, cold
                interrupts.check()
                xf, status, iters, more = _run_ipopt(solver_for(False), x_cold, {"lbg": lbg, "ubg": ubg}, verbose)
                text += more
                value, ok = judged(xf, status)
            interrupts.check()
            if capture_log:
                log_parts.append(text)
            results.append(StartOutcome(value, np.array(ev.matrix(xf)), xf.copy(), status, bool(ok), iters,
                                        time.perf_counter() - t1))
    good = [r for r in results if r.success and r.value is not None]
    failed = len(results) - len(good)
    secs = time.perf_counter() - t0
    statuses = ", ".join(sorted({r.return_status for r in results}))
    log = "".join(log_parts)
    if not good:
        return CasadiCSpaceOutcome(None, None, None, False,
                                   f"every IPOPT start failed ({statuses})", tuple(results), failed, secs, log)
    best = max(good, key=lambda r: r.value)  # type: ignore[arg-type, return-value]
    theta = None if parameterization is None else best.x
    msg = (f"IPOPT in controller space (limited-memory Hessian): best of {len(results)} start(s), "
           f"{failed} failed; statuses: {statuses}")
    return CasadiCSpaceOutcome(best.C, theta, best.value, True, msg, tuple(results), failed, secs, log)


# -- the backend's route (a Result) -----------------------------------------------------------------------

ROUTE = "ipopt-cspace"

#: IPOPT iterations per start at least (the limited-memory Hessian needs more than the lifted NLP).
_MIN_ITER = 3000



def solve_in_cspace(
    loop: LinearLoop,
    objective: Objective,
    constraints: tuple[Budget, ...],
    opts: CasadiOptions,
    user_starts: list[Array],
    t0: float,
) -> Result:
    """Multistart IPOPT over C from the user's starts and random stabilising ones."""
    # the NLP's variables are vec(C) in column-major order (solvers.casadi.problem.Controller)
    C0 = user_starts[0].reshape(loop.m, loop.n, order="F") if user_starts else None
    out = solve_cspace(
        loop, objective, constraints, C0=C0, starts=opts.starts, seed=opts.seed, tol=opts.tol,
        max_iter=max(opts.ipopt_max_iter, _MIN_ITER), presolve=True, verbose=opts.verbose,
        capture_log=False, ipopt={k: v for k, v in opts.ipopt if k != "max_iter"},
    )
    summary = [{"status": s.return_status, "value": s.value, "iterations": s.iterations, "seconds": s.seconds}
               for s in out.starts]
    stats = {"starts": summary, "failed_starts": out.failed_starts, "formulation": "controller space"}
    if not out.success or out.C is None:
        return Result(Status.FAILED, f"{ROUTE}: {out.message}", BACKEND, route=ROUTE, stats=stats,
                      solve_time=time.perf_counter() - t0)
    value = float(objective.value(loop, out.C))  # the exact value at the returned C, never IPOPT's number
    optima = tuple(
        LocalOptimum(float(s.value), s.C, k) for k, s in enumerate(out.starts) if s.success and s.value is not None
    ) if opts.return_all else ()
    R = loop.closed_loop(out.C)
    return Result(
        Status.LOCAL_OPTIMUM, f"{ROUTE}: {out.message}", BACKEND, route=ROUTE, value=value, C=out.C,
        R=R, Sigma=pictl.stationary_covariance(R, loop.noise_covariance),
        iterations=sum(s.iterations for s in out.starts),
        solve_time=time.perf_counter() - t0, stats=stats, local_optima=optima,
    )
