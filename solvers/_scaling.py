"""Huge or tiny weights and budgets made harmless before any backend runs.

Two facts make this possible (``docs/math.md``, Sec 2):

- the maximiser of ``k * K`` is that of ``K`` for any ``k > 0``, so the objective's weights are
  divided by the largest of them when that is far from 1 (the solvers then see weights of order
  one) and the result's bound and local optima are scaled back, its value recomputed exactly;
- the PI is invariant under ``(Sigma, D) -> (c Sigma, c D)``, so only dimensionless ratios matter:
  a state-power weight ``lam`` against the PI weight ``w`` as ``lam s / w`` and a state budget
  ``P`` as ``P / (n s)``, with ``s = Tr D / n`` the noise scale (motor terms likewise, against the
  motor scale of :func:`motor_scale`). When such a ratio puts the optimum's spectral radius within
  about 1e-12 of 1, double precision cannot represent the optimal controller: that request is
  refused with an :class:`pictl.InvalidParameterError` that says which term and by how much.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pictl import Budget, InvalidParameterError, LinearLoop, MotorPower, Objective, StatePower
from solvers._result import LocalOptimum, Result

__all__ = ["RESOLVABLE", "check_ranges", "motor_scale", "normalised", "rescaled"]

#: Largest dimensionless budget (or inverse penalty) whose optimum double precision resolves.
RESOLVABLE = 1e12
#: Weights within this factor of 1 are passed on unchanged.
_NEAR_ONE = 1e3


def motor_scale(loop: LinearLoop) -> float:
    """Natural size of the motor power ``E|a|^2``: ``Tr Sk`` plus ``n s / sigma_min(V)^2``-like terms.

    ``a = C s`` moves the state by ``V a``; a motor power of ``n s / ||V||^2`` moves it by about the
    noise scale ``s = Tr D / n``.
    """
    s = float(np.trace(loop.noise_covariance)) / loop.n
    v2 = float(np.linalg.norm(loop.V, 2)) ** 2
    return float(np.trace(loop.motor_noise)) + loop.n * s / max(v2, 1e-300)


def check_ranges(loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...]) -> None:
    """Refuse penalties and budgets whose optimum lies beyond double precision.

    Raises
    ------
    InvalidParameterError
        Naming the term, its dimensionless size and the supported range.
    """
    s = float(np.trace(loop.noise_covariance)) / loop.n
    ms = motor_scale(loop)
    weights = objective.weights()
    w, lam, mu = weights.pi_total, weights.lam, weights.mu
    if w > 0:
        for name, weight, scale in (("StatePower", lam, s), ("MotorPower", mu, ms)):
            if weight > 0 and weight * scale / w < 1.0 / RESOLVABLE:
                raise InvalidParameterError(
                    f"objective: the {name} penalty is {weight * scale / w:.3g} times the PI weight in the "
                    f"loop's own units (weight x {'Tr D / n' if name == 'StatePower' else 'motor scale'}), "
                    f"below 1/{RESOLVABLE:.0e}: the optimum would put the spectral radius of R within double "
                    "precision of 1. Use a larger penalty or a budget."
                )
    for c in constraints:
        budget_scale = loop.n * s if isinstance(c.term, StatePower) else ms if isinstance(c.term, MotorPower) else None
        if budget_scale is not None and c.limit / budget_scale > RESOLVABLE:
            raise InvalidParameterError(
                f"constraints: the budget {c.term!r} <= {c.limit:.6g} is {c.limit / budget_scale:.3g} times the "
                f"loop's own scale ({budget_scale:.3g}), above {RESOLVABLE:.0e}: the optimum would put the spectral "
                "radius of R within double precision of 1. Give a budget within that range."
            )


def normalised(objective: Objective) -> tuple[Objective, float]:
    """``(objective / k, k)`` with ``k`` the largest absolute weight, when that is far from 1."""
    k = max((abs(weight) for weight, _ in objective.terms), default=1.0)
    if k == 0.0 or 1.0 / _NEAR_ONE <= k <= _NEAR_ONE:
        return objective, 1.0
    return objective * (1.0 / k), k


def rescaled(result: Result, loop: LinearLoop, objective: Objective, k: float) -> Result:
    """Undo :func:`normalised` on a backend's result: value recomputed, bound and optima times ``k``."""
    if k == 1.0:
        return result
    value = result.value
    if result.C is not None and value is not None:
        value = float(objective.value(loop, result.C))
    bound = None if result.bound is None else result.bound * k
    optima = tuple(LocalOptimum(o.value * k, o.C, o.start) for o in result.local_optima)
    note = f"; the objective's weights were divided by {k:.3g} for the solver and scaled back"
    stats = dict(result.stats)
    if isinstance(stats.get("maxima"), list):  # bnb: the local maxima and the gap in the caller's units
        stats["maxima"] = [{**x, "value": x["value"] * k} for x in stats["maxima"]]
        stats["gap"] = stats.get("gap", 0.0) * k
    return dataclasses.replace(result, value=value, bound=bound, local_optima=optima, stats=stats,
                               message=result.message + note)
