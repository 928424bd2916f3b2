"""The convex backend object, registered as ``"cvxpy"``.

Default route: the barrier Newton method on the exact log-det program, certified by a
duality gap; cvxpy + Clarabel (or SCS) is the conic route, its fallback and the reference
the tests cross-check it against. cvxpy is imported only when a conic route runs, the routes
(and scipy.optimize) only when a solve runs, so `import solvers` and `pictl --help` stay fast.
"""

from __future__ import annotations

from pictl import Budget, LinearLoop, Objective
from solvers._checks import check_problem
from solvers._result import Result
from solvers.convex.options import PARAMETERIZATION_MESSAGE, ConvexOptions
from solvers.convex.problem import analyse

__all__ = ["CONVEX", "ConvexBackend"]


class ConvexBackend:
    """Certified global optima of one-step PI with state/motor-power terms (:mod:`solvers.convex.solve`)."""

    name = "cvxpy"
    packages: tuple[str, ...] = ("cvxpy", "clarabel")
    Options = ConvexOptions

    def can_pose(
        self, loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], options: ConvexOptions
    ) -> str | None:
        """None if the convex route can pose the problem, else the reason it cannot."""
        if options.parameterization is not None:
            return PARAMETERIZATION_MESSAGE.format(par=options.parameterization)
        return analyse(loop, objective, tuple(constraints)).reason

    def solve(
        self, loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], options: ConvexOptions
    ) -> Result:
        """See :func:`solvers.convex.solve.solve` (imported here: its routes load scipy.optimize)."""
        from solvers.convex.solve import solve

        return solve(loop, objective, check_problem(loop, objective, constraints), options)


#: The registered instance.
CONVEX = ConvexBackend()
