"""The front door :func:`maximize`: validate, pick a backend, return a :class:`Result`."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

from pictl import Budget, LinearLoop, MotorPower, Objective, PictlError, StatePower, least_power
from solvers._budgets import meet_budgets, zero_budget
from solvers._checks import check_problem
from solvers._registry import choose
from solvers._result import Result, Status
from solvers._scaling import check_ranges, normalised, rescaled

__all__ = ["certified_or_demoted", "maximize"]


def maximize(
    loop: LinearLoop,
    objective: Objective,
    backend: str = "auto",
    *,
    constraints: Sequence[Budget] = (),
    **options: Any,
) -> Result:
    """Find the controller ``C`` that maximises ``objective`` on ``loop``.

    Parameters
    ----------
    loop : pictl.LinearLoop
    objective : pictl.Objective
        For example ``pictl.PI() - 0.1 * pictl.StatePower()``.
    backend : {"auto", "casadi", "cvxpy"}
        ``cvxpy``: the certified convex route; by default a barrier Newton method on the
        exact log-det program with a duality-gap certificate, cvxpy + Clarabel as its
        conic fallback (``method="conic"`` forces it). ``casadi``: multistart CasADi +
        IPOPT (exact local optima of any objective). ``auto`` (default) takes cvxpy when
        it can pose the problem with the options given, else CasADi: options only CasADi
        takes (``starts``, ``initial``, ``parameterization``, ...) select CasADi.
    constraints : sequence of pictl.Budget
        Budgets such as ``pictl.StatePower() <= 2.0``.
    **options
        Options of the chosen backend: the fields of ``solvers.casadi.CasadiOptions`` or
        ``solvers.convex.ConvexOptions``.

    Returns
    -------
    Result
        Always a result with a status and the ``route`` that ran; failures carry a message.

    Raises
    ------
    PictlError
        Bad arguments before any solve; :class:`pictl.InvalidParameterError` for an unknown
        or ill-typed option (the message lists the valid ones).
    """
    cons = check_problem(loop, objective, constraints)
    check_ranges(loop, objective, cons)
    be, opts = choose(backend, loop, objective, cons, options)
    below = _below_floor(loop, cons)
    if below is not None:
        return Result(Status.INFEASIBLE, below, be.name, route="none")
    if any(c.limit == 0.0 for c in cons):
        return zero_budget(loop, objective, cons, be.name)
    scaled, k = normalised(objective)
    res = rescaled(be.solve(loop, scaled, cons, opts), loop, objective, k)
    return certified_or_demoted(meet_budgets(loop, objective, cons, res, getattr(opts, "verify_tol", 1e-6)))


def certified_or_demoted(result: Result) -> Result:
    """``optimal`` only with a finite certificate: otherwise the status says what is known."""
    if result.status is Status.OPTIMAL and (result.bound is None or not math.isfinite(result.bound)):
        return dataclasses.replace(
            result, status=Status.LOCAL_OPTIMUM,
            message=result.message + "; no finite bound certifies it, so it is reported as a local optimum",
        )
    return result


#: A budget this far (relative) below the least achievable value is infeasible (the Riccati floor
#: of :func:`pictl.least_power` is exact to far better than this).
_FLOOR_RTOL = 1e-6


def _below_floor(loop: LinearLoop, constraints: tuple[Budget, ...]) -> str | None:
    """Why a state- or motor-power budget cannot be met by any stabilising controller, or None."""
    for c in constraints:
        if not isinstance(c.term, StatePower | MotorPower):
            continue
        try:
            floor, _ = least_power(loop, c.term)
        except PictlError:  # not stabilisable, or no Riccati solution: the backend reports it
            return None
        if c.limit < floor * (1.0 - _FLOOR_RTOL):
            return (f"budget {c.term!r} <= {c.limit:.6g} is below {floor:.6g}, the least value any stabilising "
                    "controller achieves (pictl.least_power, a Riccati solution): no controller meets it")
    return None
