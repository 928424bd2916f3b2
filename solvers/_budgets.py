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

__all__ = ["PROJECT_MAX", "meet_budgets", "project_onto_budgets", "zero_budget"]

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
    return _broken(loop, constraints, C)[0]


def _broken(loop: LinearLoop, constraints: tuple[Budget, ...], C: np.ndarray) -> tuple[float, Budget | None]:
    """:func:`_violation` and the first budget ``C`` breaks (None when it meets all, or does not stabilise).

    Each term is evaluated once.
    """
    try:
        values = [c.term.value(loop, C) for c in constraints]
    except PictlError:
        return float("inf"), None
    viol = max((v - c.limit) / max(c.limit, 1e-300) for v, c in zip(values, constraints, strict=True))
    return viol, next((c for v, c in zip(values, constraints, strict=True) if v > c.limit), None)


def project_onto_budgets(
    loop: LinearLoop, constraints: tuple[Budget, ...], C: np.ndarray
) -> tuple[np.ndarray, float] | None:
    """``(C(t), t)``: ``C`` moved onto the budgets it breaks by a hair, else None; ``(C, 1)`` when it meets them all.

    ``C(t) = C_0 + t (C - C_0)``, ``C_0`` the least-power controller of the first broken budget
    (which must meet every budget), at the largest feasible ``t`` of the crossing nearest to
    ``t = 1``: steps ``1 - t`` of 1e-15, doubling, until a feasible point, then bisection between
    it and the last infeasible one. Feasibility need not be monotone along the segment, and a
    bisection over all of ``[0, 1]`` could land at another crossing (a review found ``t = 0.67``
    and the value -956.8 for 14.41). Only violations up to :data:`PROJECT_MAX` (relative) of
    state- or motor-power budgets are projected.
    """
    viol, broken = _broken(loop, constraints, C)
    if viol <= 0.0:
        return C, 1.0
    if broken is None or viol > PROJECT_MAX or not isinstance(broken.term, StatePower | MotorPower):
        return None
    try:
        C0 = pictl.least_power(loop, broken.term)[1]
    except PictlError:
        return None
    if _violation(loop, constraints, C0) > 0.0:
        return None

    def feasible(t: float) -> bool:
        return _violation(loop, constraints, C0 + t * (C - C0)) <= 0.0

    hi, step = 1.0, 1e-15  # C(hi) breaks a budget
    while step < 1.0 and not feasible(1.0 - step):
        hi, step = 1.0 - step, 2.0 * step
    lo = max(1.0 - step, 0.0)  # C(lo) meets every budget (C(0) = C_0 does)
    while hi - lo > 1e-16 * hi:
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if feasible(mid):
            lo = mid
        else:
            hi = mid
    return C0 + lo * (C - C0), lo


def meet_budgets(loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], result: Result,
                 verify_tol: float = 1e-6) -> Result:
    """``result`` if its controller meets every budget exactly; else projected onto them, or ``failed``.

    Every status that claims a controller (``optimal``, ``optimal_inaccurate``, ``local_optimum``)
    is judged.

    The projection is :func:`project_onto_budgets` (violations up to :data:`PROJECT_MAX`, moved by
    a hair towards the least-power controller), and the value is recomputed there: a value that
    falls by more than ``verify_tol * (1 + |value|)`` makes the answer ``failed`` (the point is no
    longer the one whose conditions were checked), and ``optimal`` stays only while the bound is
    within ``verify_tol * (1 + |value|)`` of the new value.
    """
    if not constraints or result.C is None or not result.status.ok:
        return result
    C = np.asarray(result.C, dtype=float)
    viol, broken = _broken(loop, constraints, C)
    if viol <= 0.0:
        return result
    what = ("its controller does not stabilise the loop" if broken is None
            else f"the exact value breaks the budget {broken!r} by {viol:.2g} (relative)")
    fail = dataclasses.replace(result, status=Status.FAILED, message=f"{result.message}; but {what}: "
                               "not a feasible controller")
    projected = project_onto_budgets(loop, constraints, C)
    if projected is None:
        return fail
    Cp, t = projected
    ev = pictl.evaluate(loop, Cp)
    value = float(objective.evaluate(ev))
    if result.value is not None and value < result.value - verify_tol * (1.0 + abs(result.value)):
        return dataclasses.replace(fail, message=fail.message + (
            f" (projected onto it, the value falls from {result.value:.10g} to {value:.10g}: no answer by a hair)"))
    status = result.status
    if status is Status.OPTIMAL and (result.bound is None or result.bound - value > verify_tol * (1.0 + abs(value))):
        status = Status.LOCAL_OPTIMUM
    note = (f"; projected onto the budget {broken!r} (the solver's answer broke it by {viol:.2g} relative; "
            f"t = 1 - {1.0 - t:.1e} towards the least-power controller), value {value:.10g}")
    return dataclasses.replace(result, status=status, C=Cp, R=ev.R, Sigma=ev.Sigma, value=value,
                               message=result.message + note)
