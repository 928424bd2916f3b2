"""The cross-check of a rule's fixed point as a table and a JSON-ready dict (``pictl check`` and the report)."""

from __future__ import annotations

from typing import Any

import numpy as np

from pictl import LinearLoop, Objective
from solvers import CrossCheck, Result, crosscheck

__all__ = ["cross_check", "report_of"]


def _res_dict(r: Result) -> dict[str, Any]:
    """The stable per-backend keys of a :class:`solvers.Result`."""
    return {"status": r.status.value, "route": r.route, "value": r.value, "bound": r.bound, "C": r.C,
            "message": r.message}


def cross_check(
    loop: LinearLoop, rule: Any, objective: Objective, C0: np.ndarray | None, time_limit: float | None = 60.0
) -> dict[str, Any]:
    """The rule's stationary points against both backends: classes, stability, values, Sigma distance, verdict.

    A thin wrapper of :func:`solvers.crosscheck`, which also judges a rule that ascends the
    parameters of ``C = C(theta)`` (``"gradient"`` with ``parameterization = "rotation"``) in those
    parameters (CasADi over ``theta``, cvxpy over the full ``C`` as the global reference).

    Returns
    -------
    dict
        ``verdict`` (a :class:`solvers.Conclusion`), ``rows`` (quantity, value), ``message``,
        ``rule_value``, ``optimum_value``, ``optimum_certified``, ``gradient_norm``, ``hessian``,
        ``sigma_distance``, ``fixed_point``, ``stationary_points`` (each with its class, stability,
        residual, unstable directions and leading eigenvalues) and ``backends`` (per backend: status,
        value, bound, C, message).
    """
    return report_of(crosscheck(loop, rule, objective, C0=C0, starts=4, seed=0, time_limit=time_limit))


def report_of(cc: CrossCheck) -> dict[str, Any]:
    """The JSON-ready dict of a :class:`solvers.CrossCheck` with its table rows and per-backend keys."""
    d = cc.to_dict()
    d["rows"] = [list(r) for r in cc.rows()]
    d["backends"] = {k: _res_dict(r) for k, r in (("casadi", cc.casadi), ("cvxpy", cc.cvxpy)) if r is not None}
    del d["casadi"], d["cvxpy"]
    return d
