"""The CasADi backend object: exact local optima of any pictl objective, multistart IPOPT.

Route ``"ipopt"``: the NLP of :mod:`solvers.casadi.model` (controller and the upper
triangle of ``Sigma`` as variables, the Lyapunov equation as constraints, exact Hessians)
solved by IPOPT from several stable starts. casadi is imported only when a solve runs.
"""

from __future__ import annotations

from pictl import Budget, LinearLoop, Objective
from solvers._checks import check_problem
from solvers._result import Result
from solvers.casadi.options import CasadiOptions
from solvers.casadi.problem import unsupported_budget, unsupported_term

__all__ = ["CASADI", "CasadiBackend"]


class CasadiBackend:
    """Multistart CasADi + IPOPT (:mod:`solvers.casadi.solve`)."""

    name = "casadi"
    packages: tuple[str, ...] = ("casadi",)
    Options = CasadiOptions

    def can_pose(
        self, loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], options: CasadiOptions
    ) -> str | None:
        """None if the NLP can be posed: any combination of PI(tau), StatePower, MotorPower, WeightDecay
        with budgets on the last three (penalty signs and the parameterisation are checked by ``solve``)."""
        return unsupported_term(objective) or unsupported_budget(tuple(constraints))

    def solve(
        self, loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], options: CasadiOptions
    ) -> Result:
        """See :func:`solvers.casadi.solve.solve` (imported here: it imports casadi)."""
        from solvers.casadi.solve import solve  # lazy: it imports casadi

        return solve(loop, objective, check_problem(loop, objective, constraints), options)


#: The registered instance.
CASADI = CasadiBackend()
