"""Budgets met by the exact value: the zero budget, and the guard every backend's answer passes.

A status is a claim: ``optimal`` or ``local_optimum`` with a controller means that the exact pictl
value of every budget term at that controller is within its limit, not within a solver's
tolerance. :func:`meet_budgets` checks that after any backend and, where an answer breaks a budget
by a hair (IPOPT's or Clarabel's constraint tolerance), projects the controller onto the budget
along the segment towards the least-power controller (:func:`pictl.least_power`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

import pictl
from pictl import Budget, LinearLoop, MotorPower, Objective, PictlError, StatePower
from solvers._result import Result, Status

__all__ = ["PROJECT_MAX", "meet_budgets", "zero_budget"]

#: Largest relative budget violation that is projected away (larger ones make the answer ``failed``).
PROJECT_MAX = 1e-5


def zero_budget(loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], backend: str) -> Result:
    """A budget of 0 (at least power 0: ``MotorPower() <= 0`` with ``Sk = 0`` on a stable world).

    ``Tr(C Sigma C^T) = 0`` with ``Sigma > 0``, and ``Tr(C^T C) = 0``, hold only for ``C = 0``:
    the feasible set is that one controller, so it is the global optimum (value = bound) when
    ``T`` is stable and every budget holds there exactly, and the problem is infeasible otherwise.
    (A zero state-power budget is below its floor ``Tr D > 0`` and refused before.)
    """
    C = np.zeros((loop.m, loop.n))
    try:
        value = float(objective.value(loop, C))
        broken = [c for c in constraints if c.term.value(loop, C) > c.limit]
    except PictlError as exc:  # T unstable: C = 0, the only candidate, has no stationary distribution
        return Result(Status.INFEASIBLE, f"a zero budget allows only C = 0, and C = 0 does not stabilise the loop "
                      f"({exc})", backend, route="none")
    if broken:
        return Result(Status.INFEASIBLE, f"a zero budget allows only C = 0, which breaks {broken[0]!r}", backend,
                      route="none")
    ev = pictl.evaluate(loop, C)
    return Result(Status.OPTIMAL, "a zero budget allows only C = 0 (the least-power controller): it is the optimum",
                  backend, value=value, route="none", C=C, R=ev.R, Sigma=ev.Sigma, bound=value)


def _violation(loop: LinearLoop, constraints: tuple[Budget, ...], C: np.ndarray) -> float:
    """Largest relative violation ``(term - limit) / limit`` (inf when ``C`` does not stabilise)."""
    try:
        return max((c.term.value(loop, C) - c.limit) / max(c.limit, 1e-300) for c in constraints)
    except PictlError:
        return float("inf")


def meet_budgets(loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], result: Result,
                 verify_tol: float = 1e-6) -> Result:
    """``result`` if its controller meets every budget exactly; else projected onto them, or ``failed``.

    The projection ``C(t) = C_0 + t (C - C_0)`` (``C_0`` the least-power controller of the
    first broken budget, which meets it) takes the largest ``t`` in ``[0, 1]`` (bisection) at
    which every budget holds exactly; it is used for violations up to :data:`PROJECT_MAX`
    (relative), and the value is recomputed there. ``optimal`` stays only while the bound is
    within ``verify_tol * (1 + |value|)`` of the new value.
    """
    if not constraints or result.C is None or result.status not in (Status.OPTIMAL, Status.LOCAL_OPTIMUM):
        return result
    C = np.asarray(result.C, dtype=float)
    viol = _violation(loop, constraints, C)
    if viol <= 0.0:
        return result
    broken = next(c for c in constraints if c.term.value(loop, C) > c.limit)
    fail = dataclasses.replace(result, status=Status.FAILED, message=result.message + (
        f"; but the exact value breaks the budget {broken!r} by {viol:.2g} (relative): not a feasible controller"))
    if viol > PROJECT_MAX or not isinstance(broken.term, StatePower | MotorPower):
        return fail
    try:
        C0 = pictl.least_power(loop, broken.term)[1]
    except PictlError:
        return fail
    if _violation(loop, constraints, C0) > 0.0:
        return fail
    lo, hi = 0.0, 1.0  # C(lo) meets every budget, C(hi) does not
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _violation(loop, constraints, C0 + mid * (C - C0)) <= 0.0:
            lo = mid
        else:
            hi = mid
    Cp = C0 + lo * (C - C0)
    value = float(objective.value(loop, Cp))
    ev = pictl.evaluate(loop, Cp)
    status = result.status
    if status is Status.OPTIMAL and (result.bound is None or result.bound - value > verify_tol * (1.0 + abs(value))):
        status = Status.LOCAL_OPTIMUM
    note = (f"; projected onto the budget {broken!r} (the solver's answer broke it by {viol:.2g} relative; "
            f"t = 1 - {1.0 - lo:.1e} towards the least-power controller), value {value:.10g}")
    return dataclasses.replace(result, status=status, C=Cp, R=ev.R, Sigma=ev.Sigma, value=value,
                               message=result.message + note)
