"""The front door :func:`maximize`: validate, pick a backend, return a :class:`Result`."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

from pictl import (
    PI,
    Budget,
    Combination,
    LinearLoop,
    MotorPower,
    Objective,
    PictlError,
    StatePower,
    least_power,
)
from solvers._budgets import meet_budgets, zero_budget
from solvers._checks import check_problem
from solvers._registry import available, choose
from solvers._result import ROUNDING, Result, Status, gap_status
from solvers._scaling import check_ranges, normalised, rescaled
from solvers._stationarity import stationary_or_polished

__all__ = ["certified_or_demoted", "maximize", "one_step_relaxation", "with_one_step_bound"]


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
    backend : {"auto", "casadi", "cvxpy", "bnb"}
        ``cvxpy``: the certified convex route; by default a barrier Newton method on the
        exact log-det program with a duality-gap certificate, cvxpy + Clarabel as its
        conic fallback (``method="conic"`` forces it). ``casadi``: multistart CasADi +
        IPOPT (exact local optima of any objective). ``auto`` (default) takes cvxpy when
        it can pose the problem with the options given, else CasADi: options only CasADi
        takes (``starts``, ``initial``, ``parameterization``, ...) select CasADi.
        ``bnb``: certified global maxima over a ``box`` of at most 3 parameters of a
        ``parameterization`` by branch and bound (:mod:`solvers.bnb`); never chosen by ``auto``.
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
    if any(c.limit == 0.0 for c in cons):
        return zero_budget(loop, objective, cons, be.name)
    scaled, k = normalised(objective)
    res = rescaled(be.solve(loop, scaled, cons, opts), loop, objective, k)
    res = stationary_or_polished(loop, objective, cons, res, opts)
    res = certified_or_demoted(meet_budgets(loop, objective, cons, res, getattr(opts, "verify_tol", 1e-6)))
    return with_one_step_bound(loop, objective, cons, res)


def one_step_relaxation(objective: Objective) -> Objective | None:
    """The one-step objective that bounds ``objective`` on every stabilising C, or None.

    Every ``PI(tau)`` term with weight ``w >= 0`` becomes ``w PI(1)`` (``PI(tau) <= PI(1)``, data
    processing along the Markov chain; ``docs/math.md``, Sec 7b), ``- c WeightDecay()`` with
    ``c >= 0`` is dropped (it is <= 0), state- and motor-power terms stay. None when no term has
    ``tau >= 2``, a PI weight is negative, or another term is left that cannot be bounded so.
    """
    weights = objective.weights()
    if weights.tau_max == 1 or weights.unknown or weights.decay > 0 or min(weights.pi.values()) < 0:
        return None
    return Combination(((weights.pi_total, PI()), (weights.state, StatePower()), (weights.motor, MotorPower())))


def with_one_step_bound(loop: LinearLoop, objective: Objective, cons: tuple[Budget, ...], res: Result) -> Result:
    """Attach the certified one-step optimum as the bound of a multi-step result (issue 16, item 2).

    The bound is the one-step problem's valid bound (a dual value) with the same penalties and
    budgets; the status stays ``local_optimum`` unless the gap closes (``gap_status``).
    """
    one = one_step_relaxation(objective)
    if one is None or not res.ok or res.value is None or res.bound is not None or not available().get("cvxpy"):
        return res
    ref = maximize(loop, one, "cvxpy", constraints=cons)
    if ref.bound is None or not math.isfinite(ref.bound):
        note = f"; the one-step problem gave no bound ({ref.status.value}: {ref.message})"
        return dataclasses.replace(res, message=res.message + note)
    gap = ref.bound - res.value
    status = gap_status(res.value, ref.bound, 0.0, 1e-6)
    stats = {**res.stats, "one_step": {"objective": repr(one), "status": ref.status.value, "route": ref.route,
                                       "bound": ref.bound, "value": ref.value, "gap": gap}}
    note = (f"; bound {ref.bound:.10g} from the one-step problem {one!r} ({ref.route}, {ref.status.value}): "
            f"PI(tau) <= PI(1) for every C, gap {gap:.3g}")
    return dataclasses.replace(res, bound=ref.bound, stats=stats, message=res.message + note,
                               status=Status.OPTIMAL if status is Status.OPTIMAL else res.status)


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
