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
from solvers.casadi.problem import Controller, weight_vector

if TYPE_CHECKING:  # pragma: no cover
    from solvers.casadi.model import Model

__all__ = ["run_start"]

Array = NDArray[np.float64]


def _ipopt_once(
    model: Model,
    loop: LinearLoop,
    ctrl: Controller,
    weights: pictl.Weights,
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
    w = weight_vector(weights, tau_max)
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
    weights: pictl.Weights,
    lb: Array,
    ub: Array,
    ub_budget: tuple[float, ...],
    index: int,
    origin: str,
    x_theta: Array,
    opts: CasadiOptions,
    bounded: bool,
) -> Start:
    for tightening in range(_TIGHTEN + 1):
        out, violation = _run_once(model, loop, (objective, constraints, ctrl, weights), (lb, ub, ub_budget),
                                   (index, origin, x_theta), opts, bounded)
        if violation is None or tightening == _TIGHTEN or out.theta is None:
            break
        # IPOPT meets a budget only to its constraint tolerance (bounds relaxed by 1e-8, the
        # Lyapunov rows to constr_viol_tol): re-solve from the point with each violated budget
        # tightened by twice its exact violation, so that the exact pictl value meets it.
        ub_budget = tuple(u - 2.0 * v - 1e-12 * max(1.0, abs(b.limit))
                          for u, v, b in zip(ub_budget, violation, constraints, strict=True))
        x_theta = np.clip(out.theta, lb, ub)
    return out


#: Re-solves with tightened budgets after IPOPT returned a point whose exact value breaks one.
_TIGHTEN = 3


def _run_once(
    model: Model,
    loop: LinearLoop,
    problem: tuple[Objective, tuple[Budget, ...], Controller, pictl.Weights],
    bounds: tuple[Array, Array, tuple[float, ...]],
    start: tuple[int, str, Array],
    opts: CasadiOptions,
    bounded: bool,
) -> tuple[Start, tuple[float, ...] | None]:
    """One start (with restarts after numerical failures); the exact budget violations when IPOPT
    converged to a point that breaks a budget, else None."""
    objective, constraints, ctrl, weights = problem
    lb, ub, ub_budget = bounds
    index, origin, x_theta = start
    T, V = loop.T, loop.V
    its = 0
    restarts = 0
    while True:
        try:
            x, stats = _ipopt_once(model, loop, ctrl, weights, lb, ub, ub_budget, x_theta)
        except Exception as exc:  # noqa: BLE001 - anything raised inside casadi/IPOPT becomes a status
            return Start(
                index, origin, Status.FAILED, "exception", f"CasADi/IPOPT raised {first_line(exc)}", iterations=its
            ), None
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
        return out, None
    R = T + V @ C
    out.C, out.theta = C, theta
    out.rho = float(pictl.spectral_radius(R)) if np.all(np.isfinite(R)) else math.inf
    diverged = rs == "Diverging_Iterates" or out.rho >= 1.0 - 1e-6
    if diverged and not bounded:
        out.status = Status.UNBOUNDED
        out.message = f"the iterates ran to the stability boundary (rho(R) = {out.rho:.8g}): PI grows without limit"
        return out, None
    if rs in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
        try:
            ev = pictl.evaluate(loop, C)
            out.value = objective.evaluate(ev)
            out.Sigma = ev.Sigma
        except PictlError as exc:
            out.message = f"IPOPT reported {rs} but the returned controller is not usable: {exc}"
            return out, None
        slacks = [b.slack(loop, C) for b in constraints]
        if any(sl < 0.0 for sl in slacks):  # feasible means: the exact pictl value meets the budget
            out.value = None
            worst = int(np.argmin(slacks))
            b = constraints[worst]
            out.message = (f"IPOPT reported {rs} but the exact value breaks the budget {b!r} by {-slacks[worst]:.3g} "
                           f"({-slacks[worst] / max(abs(b.limit), 1e-300):.2g} relative), also after tightening it")
            return out, tuple(max(0.0, -sl) for sl in slacks)
        out.status = Status.LOCAL_OPTIMUM
        out.message = "converged" if rs == "Solve_Succeeded" else "converged to IPOPT's acceptable (looser) tolerance"
        return out, None
    if rs == "Infeasible_Problem_Detected":
        out.status = Status.INFEASIBLE
        out.message = IPOPT_TEXT[rs]
        return out, None
    out.message = IPOPT_TEXT.get(rs, f"IPOPT returned {rs}").format(max_iter=opts.ipopt_max_iter)
    if out.rho is not None and out.rho < 1.0:
        try:
            out.last_value = objective.value(loop, C)
            out.message += f"; its last iterate (stable, value {out.last_value:.8g}) is in stats['starts']"
        except PictlError:
            pass
    return out, None
