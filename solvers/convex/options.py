"""Options of the convex (``"cvxpy"``) backend."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pictl.checks import as_matrix
from solvers._options import C_INT_MAX, Choice, Custom, Flag, Integer, Real, option, parameterization_or_none

__all__ = ["PARAMETERIZATION_MESSAGE", "ConvexOptions"]


def _initial(name: str, value: Any) -> Any:
    """None, or a finite real matrix (its shape is checked against the loop when the route runs)."""
    return None if value is None else as_matrix(name, value)


#: Why the convex route does not take ``parameterization=`` (the front door's ``auto`` then picks CasADi).
PARAMETERIZATION_MESSAGE = (
    "the convex route optimises over the full controller C (its optimum is a certified upper bound "
    "for any parameterisation); it cannot restrict C to {par!r}: use backend='casadi'"
)


@dataclass(frozen=True)
class ConvexOptions:
    """Options of the convex backend (``solvers.maximize(..., backend="cvxpy", **options)``).

    Attributes
    ----------
    method : {"auto", "cspace", "newton", "conic"}
        ``auto`` (default): by size, the certified controller-space route (a local solve over
        C with a Lagrange dual certificate, route ``"cspace+dual"``) when the lifted program
        has more than 105 equality rows, else the barrier Newton method on the exact program;
        each falls back to the next (Newton, then cvxpy) when it cannot certify. ``cspace``,
        ``newton``, ``conic`` run that route first. Motor-power problems always use cvxpy.
    initial : array_like or None
        A start for the controller-space route (for example the previous optimum of a
        related problem: a warm start). It must stabilise the loop: an unstable start raises
        :class:`pictl.UnstableLoopError` before any solve, as in the CasADi backend.
    solver : {"clarabel", "scs"}
        Conic solver used through cvxpy (default Clarabel).
    tol : float or None
        Convergence tolerance: relative duality gap for Newton (default 1e-9); passed to
        Clarabel as ``tol_gap_abs/tol_gap_rel/tol_feas`` and to SCS as ``eps_abs/eps_rel``.
    max_iter : int or None
        Iteration limit (Newton steps, default 500; Clarabel ``max_iter``; SCS ``max_iters``).
    verify_tol : float
        Relative tolerance between the exact value at the recovered C and the bound (1e-6).
    relaxation : {"lifted", "lmi"}
        Motor-power relaxation (:func:`solvers.convex.conic.solve_motor_relaxation`).
    polish : bool
        Polish the recovered C locally (default True): motor-power problems by the local route
        over C (a candidate that already attains the bound only without budgets, by Newton-CG,
        kept when the bound still closes), the exact program's (state power, with or without its
        budget) by Newton-CG over C, which raises the completion's C from about 1e-5 to the local
        route's stationarity. A polished end point past a budget by a hair counts where it is
        projected onto it; the exact program keeps it only where it meets the budget exactly.
    verbose : bool
        Solver output: Newton's outer iterations, or the conic solver's log.
    parameterization : None
        Only None: the convex route optimises over the full C (``can_pose`` says so otherwise).
    """

    method: str = option(
        "auto",
        "'auto' (default: certified route chosen by size, with fallbacks), 'cspace', 'newton' or 'conic'",
        Choice(("auto", "cspace", "newton", "conic")),
    )
    initial: Any = option(None, "None or an (m, n) controller: start of the controller-space route (a warm start)",
                          Custom(_initial, "None or an (m, n) real array"))
    solver: str = option("clarabel", "conic solver used by cvxpy: 'clarabel' (default) or 'scs'",
                         Choice(("clarabel", "scs")))
    tol: float | None = option(
        None, "convergence tolerance (> 0); default: 1e-9 relative duality gap for Newton, the solver's own defaults",
        Real(positive=True, optional=True),
    )
    max_iter: int | None = option(None, "iteration limit (int >= 1) for the Newton solver and the conic solver",
                                  Integer(1, C_INT_MAX, optional=True))
    verify_tol: float = option(
        1e-6, "relative tolerance (> 0, default 1e-6) between the exact value at the recovered C and the bound",
        Real(positive=True),
    )
    relaxation: str = option("lifted", "motor-power relaxation: 'lifted' (default, tighter) or 'lmi'",
                             Choice(("lifted", "lmi")))
    polish: bool = option(True, "bool (default True): polish the recovered C locally (motor power; state-power "
                          "penalties)", Flag())
    verbose: bool = option(False, "bool (default False): solver output (Newton iterations or the conic log)", Flag())
    parameterization: Any = option(
        None, "None only: the convex route optimises over the full C (use backend='casadi' for C(theta))",
        Custom(parameterization_or_none, "None"),
    )
