"""The one result type every backend returns, and the one rule that makes a result certified.

:func:`gap_status` turns a value, a bound, a budget violation and a tolerance into a
:class:`Status`; every route calls it, and :attr:`Result.certified` reads the outcome. The
tolerance is ``verify_tol * max(1, |bound|)`` (:func:`tolerance`) everywhere.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pictl.display import cell, html_fields, repr_fields
from pictl.records import plain

__all__ = [
    "FEAS_TOL", "POLISH_SUFFIXES", "ROUNDING", "ROUTES", "LocalOptimum", "Result", "Status", "gap_status",
    "known_route", "tolerance",
]

Array = NDArray[np.float64]

#: A value may exceed a valid bound by at most ``ROUNDING * (1 + |bound|)`` (double-precision
#: evaluation of the exact value and of the dual value); more is an inconsistency.
ROUNDING = 1e-12
#: Relative budget violation up to which a controller counts as meeting its budgets.
FEAS_TOL = 1e-9


class Status(enum.StrEnum):
    """Outcome of a solve (a string enum: ``Status.OPTIMAL == "optimal"``)."""

    OPTIMAL = "optimal"
    OPTIMAL_INACCURATE = "optimal_inaccurate"
    LOCAL_OPTIMUM = "local_optimum"
    UNBOUNDED = "unbounded"
    INFEASIBLE = "infeasible"
    NOT_SUPPORTED = "not_supported"
    FAILED = "failed"
    #: The backend's packages are not installed (the command line's rows for such backends).
    NOT_AVAILABLE = "not_available"

    @property
    def ok(self) -> bool:
        """Whether a controller was found that the value refers to."""
        return self in (Status.OPTIMAL, Status.OPTIMAL_INACCURATE, Status.LOCAL_OPTIMUM)

    @property
    def meaning(self) -> str:
        """What this status claims, in one sentence."""
        return _MEANING[self.value]


_MEANING: dict[str, str] = {
    "optimal": "a global optimum: a valid upper bound (a weak-duality value evaluated at a dual-feasible point) "
               "lies within verify_tol * max(1, |bound|) of the exact value, every budget met",
    "optimal_inaccurate": "a valid bound close to the value, but only within a looser tolerance, or the solver "
                          "reported an inaccurate solution",
    "local_optimum": "a controller whose first-order conditions were checked; any bound given is valid but "
                     "not within tolerance of the value",
    "unbounded": "the objective has no finite supremum over stabilising controllers",
    "infeasible": "no stabilising controller meets the budgets",
    "not_supported": "this backend cannot pose the problem with the options given",
    "failed": "the solve did not reach a trustworthy answer (the message says why)",
    "not_available": "the backend's packages are not installed",
}


def tolerance(bound: float, verify_tol: float) -> float:
    """The absolute gap ``verify_tol`` allows at ``bound``: ``verify_tol * max(1, |bound|)``."""
    return verify_tol * max(1.0, abs(bound))


def gap_status(
    value: float | None,
    bound: float | None,
    violation: float,
    verify_tol: float,
    solver_ok: bool = True,
    *,
    loose_tol: float | None = None,
) -> Status:
    """The one certification rule: what a value, a bound and a budget violation prove.

    Parameters
    ----------
    value : float or None
        The exact objective at the controller (recomputed by pictl).
    bound : float or None
        A valid upper bound on the objective over every feasible controller, or None.
    violation : float
        Largest relative budget violation at the controller (0 when every budget holds).
    verify_tol : float
        Relative tolerance (:func:`tolerance`).
    solver_ok : bool
        False when the solver that produced the controller reported an inaccurate solution.
    loose_tol : float, optional
        A looser relative tolerance that still earns ``optimal_inaccurate``.

    Returns
    -------
    Status
        ``FAILED`` without a finite value, with a budget broken beyond ``verify_tol`` (beyond
        ``1e-3`` with ``loose_tol``) or with a value above ``bound`` by more than
        ``ROUNDING * (1 + |bound|)`` (inconsistent); ``OPTIMAL`` with ``|bound - value| <=
        tolerance``, budgets met to ``FEAS_TOL`` and ``solver_ok``; ``OPTIMAL_INACCURATE`` when
        only the tolerance, or ``loose_tol``, is met; else ``LOCAL_OPTIMUM`` (the caller demotes
        it to ``FAILED`` where no first-order condition was checked).
    """
    if value is None or not math.isfinite(value):
        return Status.FAILED
    if violation > (max(1e-3, verify_tol) if loose_tol is not None else verify_tol):
        return Status.FAILED
    if bound is None or not math.isfinite(bound):
        return Status.LOCAL_OPTIMUM
    gap = bound - value
    if gap < -ROUNDING * (1.0 + abs(bound)):
        return Status.FAILED
    tol = tolerance(bound, verify_tol)
    if abs(gap) <= tol:
        return Status.OPTIMAL if solver_ok and violation <= FEAS_TOL else Status.OPTIMAL_INACCURATE
    if loose_tol is not None and abs(gap) <= tolerance(bound, loose_tol):
        return Status.OPTIMAL_INACCURATE
    return Status.LOCAL_OPTIMUM


#: Every route a :class:`Result` can name, and what it is. ``A->B``: route A ran first and did
#: not certify, B gave the answer. A motor-power relaxation route may end in ``+cspace`` when
#: the local polish over C (:func:`solvers._local.local_optimum`) gave the controller. The exact
#: program's routes (``newton``, ``clarabel``, ``scs``) polish their recovered controller by
#: Newton-CG over C (option ``polish``); the message says when it moved C.
ROUTES: dict[str, str] = {
    "newton": "barrier Newton method on the exact log-det program, certified by its duality gap (the "
              "recovered controller polished by Newton-CG over C)",
    "clarabel": "the exact log-det program through cvxpy and Clarabel, certified by the Lagrange dual at the "
                "recovered controller (polished like newton's)",
    "scs": "the exact log-det program through cvxpy and SCS, certified like clarabel",
    "newton->clarabel": "Newton could not certify; the Clarabel route gave the answer",
    "newton->scs": "Newton could not certify; the SCS route gave the answer",
    "cspace+dual": "a local solve over the entries of C (trust-region Newton-CG on exact Hessian-vector products "
                   "for one-step PI, else L-BFGS-B handing over to Newton-CG; with one budget the same on the "
                   "penalised objective and Newton on the budget's multiplier, with several SLSQP or an augmented "
                   "Lagrangian), certified "
                   "by the Lagrange dual of the convex program (motor power: of its lifted relaxation)",
    "cspace+dual->newton": "the controller-space route did not certify; the Newton route gave the answer",
    "cspace+dual->newton->clarabel": "neither the controller-space route nor Newton certified; Clarabel answered",
    "cspace+dual->newton->scs": "as cspace+dual->newton->clarabel, with SCS",
    "cspace+dual->clarabel": "the controller-space route did not certify; the Clarabel route gave the answer",
    "cspace+dual->scs": "the controller-space route did not certify; the SCS route gave the answer",
    "lifted+clarabel": "motor power: the lifted relaxation through Clarabel, bounded by its Lagrange dual "
                       "evaluated exactly",
    "lifted+scs": "as lifted+clarabel, with SCS",
    "lmi+clarabel": "motor power: the LMI relaxation through Clarabel (bound: the lifted relaxation's dual)",
    "lmi+scs": "as lmi+clarabel, with SCS",
    "ipopt": "CasADi multistart IPOPT on the Lyapunov-constrained NLP (exact Hessians)",
    "ipopt-cspace": "CasADi IPOPT over C only, pictl's exact gradients through callbacks, after a presolve "
                    "over C (Newton-CG for one-step PI, else L-BFGS-B then Newton-CG; with budgets the local route "
                    "with budgets, IPOPT then warm on its point and multipliers)",
    "bnb": "best-first branch and bound over a box of at most 3 parameters, every box bounded rigorously "
           "(Stein supersolutions and a second-order Taylor enclosure), certified when the gap closes; local "
           "maxima from a grid scan, each certified on its basin's box",
    "none": "decided without a solve (infeasible budget, unsupported problem, ...)",
}
#: Suffixes a motor-power relaxation route may carry.
POLISH_SUFFIXES: tuple[str, ...] = ("+cspace",)


def known_route(route: str) -> bool:
    """Whether ``route`` is one of :data:`ROUTES`, possibly with a polish suffix."""
    for suffix in POLISH_SUFFIXES:
        if route.endswith(suffix) and route[: -len(suffix)].split("+")[0] in ("lifted", "lmi"):
            route = route[: -len(suffix)]
    return route in ROUTES


@dataclass(frozen=True)
class LocalOptimum:
    """One local optimum found by a multistart run."""

    value: float
    C: Array
    start: int


@dataclass(frozen=True)
class Result:
    """Outcome of :func:`solvers.maximize`.

    Attributes
    ----------
    status : Status
    message : str
        Readable explanation (why it failed, what was verified).
    value : float or None
        Exact pictl objective recomputed at ``C`` (never only the solver's number).
    C, R, Sigma : ndarray or None
        Controller, closed loop ``T + V C`` and stationary covariance.
    bound : float or None
        A valid upper bound on the objective over every feasible controller: a weak-duality
        value evaluated in double precision at a dual-feasible point, where the route gives
        one (``value <= bound + ROUNDING * (1 + |bound|)``).
    backend : str
    route : str
        What actually ran (the table :data:`ROUTES`):

{routes}
    iterations : int or None
    solve_time : float
        Wall time in seconds.
    stats : dict
        The solver's raw statistics.
    local_optima : tuple of LocalOptimum
        Every local optimum found (multistart backends, on request).
    """

    status: Status
    message: str
    backend: str
    value: float | None = None
    route: str = "none"
    C: Array | None = None
    R: Array | None = None
    Sigma: Array | None = None
    bound: float | None = None
    iterations: int | None = None
    solve_time: float = 0.0
    stats: dict[str, Any] = field(default_factory=dict)
    local_optima: tuple[LocalOptimum, ...] = ()

    @property
    def ok(self) -> bool:
        """``status.ok``."""
        return self.status.ok

    @property
    def certified(self) -> bool:
        """Whether this is a certified global optimum: status ``optimal`` with a finite bound."""
        return self.status is Status.OPTIMAL and self.bound is not None and math.isfinite(self.bound)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (:func:`pictl.records.plain`: arrays as nested lists, NaN as None)."""
        out: dict[str, Any] = plain({
            "status": self.status.value,
            "message": self.message,
            "backend": self.backend,
            "route": self.route,
            "value": self.value,
            "bound": self.bound,
            "C": self.C,
            "R": self.R,
            "Sigma": self.Sigma,
            "iterations": self.iterations,
            "solve_time": self.solve_time,
            "local_optima": [{"value": o.value, "C": o.C, "start": o.start} for o in self.local_optima],
        })
        return out

    def __str__(self) -> str:
        v = "-" if self.value is None else f"{self.value:.6g}"
        b = "-" if self.bound is None else f"{self.bound:.6g}"
        return f"[{self.backend}/{self.route}] {self.status.value}: value={v} bound={b} ({self.message})"

    def _fields(self) -> list[tuple[str, object]]:
        gap = None if self.value is None or self.bound is None else cell(self.bound - self.value, 2)
        return [("status", self.status), ("value", self.value), ("bound", self.bound), ("gap", gap),
                ("backend", self.backend), ("route", self.route), ("iterations", self.iterations),
                ("time (s)", round(self.solve_time, 4))]

    def __repr__(self) -> str:
        fields = [f for f in self._fields() if f[0] != "iterations" and (f[1] is not None or f[0] == "value")]
        text = repr_fields("Result", [("time_s" if k == "time (s)" else k, v) for k, v in fields])
        return text if self.ok else f"{text[:-1]}, message={self.message!r})"

    def _repr_html_(self) -> str:
        """Jupyter's view: status, value, bound, gap, backend, route, iterations, time, message."""
        shape = [("C shape", "x".join(map(str, np.shape(self.C))))] if self.C is not None else []
        return html_fields("Result", self._fields() + shape + [("message", self.message)])

def _route_lines() -> str:
    return "\n".join(f'        - ``"{name}"``: {what}' for name, what in ROUTES.items())


Result.__doc__ = (Result.__doc__ or "").replace("{routes}", _route_lines())
