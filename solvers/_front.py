"""The front door :func:`maximize`: validate, pick a backend, return a :class:`Result`."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

from pictl import Budget, LinearLoop, MotorPower, Objective, PictlError, StatePower, least_power
from solvers._checks import check_problem
from solvers._registry import choose
from solvers._result import ROUNDING, Result, Status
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
    scaled, k = normalised(objective)
    return certified_or_demoted(rescaled(be.solve(loop, scaled, cons, opts), loop, objective, k))


def certified_or_demoted(result: Result) -> Result:
    """``optimal`` only with a finite certificate, and no bound below the value: the status says what is known.

    A value above its bound by more than ``ROUNDING * (1 + |bound|)`` would mean the bound is no
    bound: the result is then ``failed`` (a bug to report), its bound kept in ``stats``.
    """
    b, v = result.bound, result.value
    if b is not None and v is not None and math.isfinite(b) and v > b + ROUNDING * (1.0 + abs(b)):
        return dataclasses.replace(
            result, status=Status.FAILED, bound=None, stats={**result.stats, "invalid_bound": b},
            message=result.message + f"; the value {v:.12g} exceeds the bound {b:.12g}: inconsistent, bound dropped",
        )
    if result.status is Status.OPTIMAL and not result.certified:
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
