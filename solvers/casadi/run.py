"""One IPOPT start of the CasADi backend: run, restart after numerical failures, judge the point."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

import pictl
from pictl import Budget, LinearLoop, Objective, PictlError
from solvers._result import Status
from solvers.casadi.options import CasadiOptions
from solvers.casadi.outcome import IPOPT_TEXT, Start, first_line
from solvers.casadi.problem import Controller, Weights

if TYPE_CHECKING:  # pragma: no cover
    from solvers.casadi.model import Model

__all__ = ["run_start"]

Array = NDArray[np.float64]


def _ipopt_once(
    model: Model,
    loop: LinearLoop,
    ctrl: Controller,
    weights: Weights,
    lb: Array,
    ub: Array,
    ub_budget: tuple[float, ...],
    x_theta: Array,
) -> tuple[Array, dict[str, Any]]:
    """One IPOPT run from the controller ``x_theta`` (with the consistent ``Sigma``); may raise."""
    T, V, D = loop.T, loop.V, loop.noise_covariance
    tri = model.tri
    tau_max = model.spec.tau_max
    S0 = pictl.stationary_covariance(T + V @ ctrl.matrix(x_theta), D)
    # Scale the covariances by the start's mean variance: (Sigma, D) -> (Sigma, D) / s leaves R
    # and the PI unchanged, multiplies Tr Sigma and E|a|^2 by 1/s (their weights by s), and makes
    # IPOPT's absolute tolerances and its filter bound theta_max comparable across loops.
    scale = float(np.trace(S0)) / loop.n
    x0 = np.concatenate([x_theta, tri.pack(S0 / scale)])
    lbx = np.concatenate([lb, np.full(tri.size, -np.inf)])
    ubx = np.concatenate([ub, np.full(tri.size, np.inf)])
    kinds = model.spec.budgets
    ub_scaled = [u / scale if k in ("state", "motor") else u for k, u in zip(kinds, ub_budget, strict=True)]
    lbg = np.concatenate([np.zeros(model.n_eq), np.full(len(ub_budget), -np.inf)])
    ubg = np.concatenate([np.zeros(model.n_eq), np.asarray(ub_scaled, dtype=float)])
    w = weights.vector(tau_max)
    w[tau_max : tau_max + 2] *= scale
    p = model.pack_params(T, V, D / scale, w)
    sol = model.solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    return np.asarray(sol["x"], dtype=float).reshape(-1), dict(model.solver.stats())


#: IPOPT outcomes after which a start is re-run from its last iterate (projected back onto the
#: Lyapunov manifold by recomputing Sigma), at most _RESTARTS times.
_RESTART_ON = (
    "Invalid_Number_Detected",
    "Restoration_Failed",
    "Error_In_Step_Computation",
    "Search_Direction_Becomes_Too_Small",
)
_RESTARTS = 2


def run_start(
    model: Model,
    loop: LinearLoop,
    objective: Objective,
    constraints: tuple[Budget, ...],
    ctrl: Controller,
    weights: Weights,
    lb: Array,
    ub: Array,
    ub_budget: tuple[float, ...],
    index: int,
    origin: str,
    x_theta: Array,
    opts: CasadiOptions,
    bounded: bool,
) -> Start:
    T, V = loop.T, loop.V
    its = 0
    restarts = 0
    while True:
        try:
            x, stats = _ipopt_once(model, loop, ctrl, weights, lb, ub, ub_budget, x_theta)
        except Exception as exc:  # noqa: BLE001 - anything raised inside casadi/IPOPT becomes a status
            return Start(
                index, origin, Status.FAILED, "exception", f"CasADi/IPOPT raised {first_line(exc)}", iterations=its
            )
        rs = str(stats.get("return_status", "unknown"))
        its += int(stats.get("iter_count", 0) or 0)
        theta = x[: ctrl.n_theta]
        if rs not in _RESTART_ON or restarts >= _RESTARTS or not np.all(np.isfinite(theta)):
            break
        try:
            if pictl.spectral_radius(T + V @ ctrl.matrix(theta)) >= 0.999:
                break
        except PictlError:
            break
        restarts += 1
        x_theta = np.clip(theta, lb, ub)
    out = Start(index, origin, Status.FAILED, rs, "", iterations=its, stats=stats)
    if restarts:
        stats["restarts"] = restarts
    try:
        C = ctrl.matrix(theta)
    except PictlError as exc:
        out.message = f"IPOPT returned parameters outside the parameterisation's domain: {exc}"
        return out
    R = T + V @ C
    out.C, out.theta = C, theta
    out.rho = float(pictl.spectral_radius(R)) if np.all(np.isfinite(R)) else math.inf
    diverged = rs == "Diverging_Iterates" or out.rho >= 1.0 - 1e-6
    if diverged and not bounded:
        out.status = Status.UNBOUNDED
        out.message = f"the iterates ran to the stability boundary (rho(R) = {out.rho:.8g}): PI grows without limit"
        return out
    if rs in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
        try:
            ev = pictl.evaluate(loop, C)
            out.value = objective.evaluate(ev)
            out.Sigma = ev.Sigma
        except PictlError as exc:
            out.message = f"IPOPT reported {rs} but the returned controller is not usable: {exc}"
            return out
        for b in constraints:
            slack = b.slack(loop, C)
            if slack < -1e-6 * max(1.0, abs(b.limit)):
                out.value = None
                out.message = f"IPOPT reported {rs} but the budget {b!r} is violated by {-slack:.3g}"
                return out
        out.status = Status.LOCAL_OPTIMUM
        out.message = "converged" if rs == "Solve_Succeeded" else "converged to IPOPT's acceptable (looser) tolerance"
        return out
    if rs == "Infeasible_Problem_Detected":
        out.status = Status.INFEASIBLE
        out.message = IPOPT_TEXT[rs]
        return out
    out.message = IPOPT_TEXT.get(rs, f"IPOPT returned {rs}").format(max_iter=opts.ipopt_max_iter)
    if out.rho is not None and out.rho < 1.0:
        try:
            out.last_value = objective.value(loop, C)
            out.message += f"; its last iterate (stable, value {out.last_value:.8g}) is in stats['starts']"
        except PictlError:
            pass
    return out
