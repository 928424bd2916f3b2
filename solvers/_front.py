"""The front door :func:`maximize`: validate, pick a backend, return a :class:`Result`."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

from pictl import Budget, LinearLoop, Objective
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
    scaled, k = normalised(objective)
    return certified_or_demoted(rescaled(be.solve(loop, scaled, cons, opts), loop, objective, k))


def certified_or_demoted(result: Result) -> Result:
    """``optimal`` only with a finite certificate: otherwise the status says what is known."""
    if result.status is Status.OPTIMAL and (result.bound is None or not math.isfinite(result.bound)):
        return dataclasses.replace(
            result, status=Status.LOCAL_OPTIMUM,
            message=result.message + "; no finite bound certifies it, so it is reported as a local optimum",
        )
    return result
