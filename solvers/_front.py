"""The front door :func:`maximize`: validate, pick a backend, return a :class:`Result`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from pictl import Budget, LinearLoop, Objective
from solvers._checks import check_problem
from solvers._registry import choose
from solvers._result import Result

__all__ = ["maximize"]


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
    be, opts = choose(backend, loop, objective, cons, options)
    return be.solve(loop, objective, cons, opts)
