"""Certified global optima of one-step PI with state-power terms (the exact convex program).

For ``K = w PI() - lam StatePower()`` (``w > 0``, ``lam >= 0``), optionally with a budget
``StatePower() <= P``, the maximum over controllers C equals the maximum of the concave
program (``docs/math.md``, "Exact convex reformulation")

    maximise   w/2 log det Sigma - w/2 log det D - lam Tr Sigma
    subject to Sigma - D >= 0,   W (Sigma - D - T Sigma T^T) W^T = 0,   [Tr Sigma <= P]

where the rows of W span the orthogonal complement of range(V). The backend

1. solves it, by default with a barrier Newton method that treats ``log det`` natively
   and certifies its answer with a duality gap (route ``"newton"``; about 0.7 s at n = 50
   where Clarabel through cvxpy needs the 2n x 2n PSD cone of ``log_det`` and takes 15 s),
   falling back to cvxpy with Clarabel or SCS (route ``"newton->clarabel"``; ``method="conic"``
   runs only the conic route, ``"clarabel"`` or ``"scs"``) when Newton cannot certify;
2. recovers a controller C attaining the optimal Sigma by Gram completion
   (:mod:`solvers.convex.gram`; among all such C the one with the least motor power) and
   polishes it by Newton-CG over C (option ``polish``: the completion's C is accurate to about
   1e-5 where ``Sigma - D`` is singular; under a budget the polish must meet it exactly);
3. verifies: the exact pictl objective at C, ``objective.value(loop, C)``, must equal the
   bound within ``verify_tol`` (:func:`solvers._result.gap_status`); the bound is a Lagrange
   dual value evaluated exactly (Newton's final dual point, or the dual built at the recovered
   C for the conic routes), never a solver's printed objective.

A motor-power penalty or budget is handled by a convex relaxation (an upper bound), see
:mod:`solvers.convex.motor`; at scale by the controller-space route with the relaxation's dual.
Options: :class:`solvers.convex.options.ConvexOptions`.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from pictl import Budget, LinearLoop, Objective, UnstableLoopError, spectral_radius, uncontrollable_modes
from solvers._blas_threads import single_blas_thread
from solvers._result import Result, Status
from solvers.convex.exact import solve_state
from solvers.convex.local_dual import solve_cspace_route
from solvers.convex.motor import solve_motor
from solvers.convex.options import PARAMETERIZATION_MESSAGE, ConvexOptions
from solvers.convex.outcome import BACKEND, spec_stats
from solvers.convex.problem import analyse, v_coordinates
from solvers.convex.routes import plan

__all__ = ["UNBOUNDED_MESSAGE", "solve"]

UNBOUNDED_MESSAGE = (
    "PI without a state-power penalty or budget is unbounded: as the spectral radius of R = T + V C "
    "approaches 1 the stationary covariance Sigma grows without limit and so does 1/2 log det Sigma. "
    "Add a penalty (pictl.PI() - lam * pictl.StatePower(), lam > 0) or a budget (pictl.StatePower() <= P)."
)

def solve(loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], opts: ConvexOptions) -> Result:
    """Globally maximise ``objective`` over controllers C (see the module docstring).

    Parameters
    ----------
    loop : pictl.LinearLoop
    objective : pictl.Objective
        ``w PI() - lam StatePower() - mu MotorPower()`` with ``w, lam, mu >= 0``.
    constraints : tuple of pictl.Budget
        ``StatePower() <= P`` and/or ``MotorPower() <= P``.
    opts : ConvexOptions

    Returns
    -------
    Result
        ``value`` is the exact pictl objective at ``C``; ``bound`` the convex optimum
        (exact program) or the relaxation's optimum (motor power); ``route`` what ran.
    """
    t0 = time.perf_counter()
    if opts.initial is not None:  # checked whichever route runs (ShapeError naming the expected shape)
        C0 = loop.check_controller(opts.initial, "initial")
        rho = float(spectral_radius(loop.closed_loop(C0)))
        if not rho < 1.0:  # as the CasADi backend answers a start that does not stabilise
            raise UnstableLoopError(f"initial gives an unstable closed loop (spectral radius {rho:.6g} >= 1): "
                                    "a start must be a stabilising controller", rho)
    if opts.parameterization is not None:
        return Result(Status.NOT_SUPPORTED, PARAMETERIZATION_MESSAGE.format(par=opts.parameterization), BACKEND,
                      solve_time=time.perf_counter() - t0)
    spec = analyse(loop, objective, constraints)
    if spec.reason is not None:
        return Result(Status.NOT_SUPPORTED, f"the convex route cannot pose this problem: {spec.reason}", BACKEND,
                      solve_time=time.perf_counter() - t0)
    bad = uncontrollable_modes(loop, unstable_only=True)
    if bad.size:
        lam = complex(bad[0])
        why = (f"T has the eigenvalue {lam:.6g} (|.| = {abs(lam):.6g} >= 1) that V cannot reach: "
               "no controller makes the loop stable, so there is no stationary distribution")
        return Result(Status.INFEASIBLE, why, BACKEND, solve_time=time.perf_counter() - t0)
    if spec.unbounded and np.any(loop.V != 0):  # with V = 0 the loop is fixed and so is its PI
        return Result(Status.UNBOUNDED, UNBOUNDED_MESSAGE, BACKEND, solve_time=time.perf_counter() - t0,
                      stats={"spec": spec_stats(spec)})
    with single_blas_thread():
        route = plan(loop, opts, spec.motor)  # the one decision by size (solvers/convex/routes.py)
        if route.first == "relaxation":
            return solve_motor(loop, objective, constraints, spec, v_coordinates(loop), opts, t0)
        first = None
        if route.first == "cspace":  # motor power at scale: the local route in C + the relaxation's dual
            first, _ = solve_cspace_route(loop, objective, constraints, opts, t0)
            if first.certified or route.fallback is None:
                return first
        lifted = _never_infeasible(solve_state(loop, objective, constraints, spec, v_coordinates(loop), opts, t0),
                                   constraints)
        if first is None:
            return _unused_initial(lifted, opts)
        return _after(first, lifted) if lifted.ok or not first.ok else first


def _unused_initial(res: Result, opts: ConvexOptions) -> Result:
    """Say so when ``initial=`` was given but the route that ran has no use for a start."""
    if opts.initial is None:
        return res
    return dataclasses.replace(res, message=res.message + f"; initial= is used only by the controller-space route "
                               f"(method='cspace'): the {res.route} route ran without it")


def _never_infeasible(res: Result, constraints: tuple[Budget, ...]) -> Result:
    """Without budgets a stabilisable loop always has feasible controllers: a numerical
    "infeasible" from the conic solver becomes ``failed``."""
    if constraints or res.status is not Status.INFEASIBLE:
        return res
    return dataclasses.replace(res, status=Status.FAILED, message="the problem has no constraints and the loop is "
                               "stabilisable, so it is feasible; the solver's infeasibility claim is numerical: "
                               + res.message)


def _after(first: Result, lifted: Result) -> Result:
    """The lifted fallback's result, saying that the controller-space route ran first (and how it ended)."""
    note = f"the controller-space route did not certify ({first.status.value}: {first.message}); then: "
    return dataclasses.replace(lifted, message=note + lifted.message, route=f"{first.route}->{lifted.route}")
