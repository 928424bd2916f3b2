"""The front door :func:`maximize`: validate, pick a backend, return a :class:`Result`."""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np

from pictl import Budget, InvalidParameterError, LinearLoop, Objective
from solvers._checks import check_problem
from solvers._registry import backend_module
from solvers._result import Result

__all__ = ["maximize", "check_options"]


def check_options(options: dict[str, Any]) -> None:
    """Reject non-finite numeric options before any solver runs."""
    for key, val in options.items():
        if isinstance(val, bool) or val is None or isinstance(val, str):
            continue
        if isinstance(val, numbers.Real):
            try:
                finite = bool(np.isfinite(float(val)))
            except OverflowError:  # an int beyond the float range
                finite = False
            if not finite:
                raise InvalidParameterError(f"option {key!r} must be finite, got {val!r:.40}")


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
        ``auto`` uses the certified convex route (cvxpy) when it can pose the
        problem with the options given, else CasADi + IPOPT: options only CasADi
        takes (``starts``, ``initial``, ``parameterization``, ...) select CasADi.
    constraints : sequence of pictl.Budget
        Budgets such as ``pictl.StatePower() <= 2.0``.
    **options
        Backend options (see the backend modules).

    Returns
    -------
    Result
        Always a result with a status; failures carry a message.

    Raises
    ------
    PictlError
        Bad arguments (wrong types, non-finite options), before any solve.
    """
    constraints = check_problem(loop, objective, constraints)
    check_options(options)
    if isinstance(backend, str) and backend == "auto":
        cv = backend_module("cvxpy")
        convex_options = set(cv.KNOWN_OPTIONS)
        if set(options) <= convex_options and cv.can_pose(loop, objective, constraints) is None:
            return cv.solve(loop, objective, constraints, **options)
        backend = "casadi"
    mod = backend_module(backend)
    return mod.solve(loop, objective, constraints, **options)
