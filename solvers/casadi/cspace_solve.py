"""The CasADi backend's controller-space route: IPOPT over C only (route ``"ipopt-cspace"``).

The decision variables are the ``n m`` entries of C; the objective, its exact gradient and
the budgets with theirs come from pictl's Schur-Lyapunov route through CasADi callbacks
(:mod:`solvers.casadi.cspace`), and IPOPT runs with a limited-memory Hessian. Without
budgets each start is first polished by L-BFGS-B, so that IPOPT confirms a KKT point
rather than grinding towards it (bench/bench_scale.py).
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

import pictl
from pictl import Budget, LinearLoop, Objective
from solvers._result import LocalOptimum, Result, Status
from solvers.casadi.cspace import solve_cspace
from solvers.casadi.options import CasadiOptions
from solvers.casadi.outcome import BACKEND

__all__ = ["ROUTE", "solve_in_cspace"]

ROUTE = "ipopt-cspace"

#: IPOPT iterations per start at least (the limited-memory Hessian needs more than the lifted NLP).
_MIN_ITER = 3000

Array = NDArray[np.float64]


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
        max_iter=max(opts.ipopt_max_iter, _MIN_ITER), presolve=not constraints, verbose=opts.verbose,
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
