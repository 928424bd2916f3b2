"""The report's LQR case: the LQR gain beside the PI optimum at the same budget (issues 11 and 19).

For the paper's loops and the continuous-time example of the README, the LQR gain of
:func:`pictl.lqr_controller` (``Q = I``, ``R = I``) is put beside the controller of largest PI that
spends no more: the certified optimum under the LQR's state power ``Tr Sigma``, and the optimum
under its motor power ``E|a|^2``. The figure draws each loop's PI-versus-state-power curve
(:meth:`solvers.Tradeoff.plot`) with the LQR gain and ``C = 0`` marked.
"""

from __future__ import annotations

from typing import Any

import matplotlib
import numpy as np
from matplotlib.figure import Figure

import pictl
from pictl import PI, LinearLoop, MotorPower, StatePower
from pictl.paper import under_actuated_loop
from solvers._front import maximize
from solvers._result import Result
from solvers.app._report_types import CaseContext, CaseResult, Comparison
from solvers.app.figures import STYLE
from solvers.tradeoff import tradeoff

__all__ = ["LQR_LOOPS", "lqr_case", "lqr_loops"]

#: Budget rows: the term whose LQR value is the budget, and its name in the table.
_BUDGETS = ((StatePower(), "Tr Σ"), (MotorPower(), "E|a|²"))
#: Levels of each figure panel's trade-off curve.
LEVELS = 8
#: The loops of the case, by title (built by :func:`lqr_loops`).
LQR_LOOPS = (
    "Sec 4.1 random world T = 0, D = diag(0.5, 1.5) + motor noise",
    "Sec 4.2 resonance world T = 0.5 U(1), V = I, D = I",
    "Sec 6.1 full actuation V = I, D = I",
    "Sec 6 under-actuated loop n = 3, m = 1",
    "continuous-time damped joint (README), dt = 0.1 s",
)


def lqr_loops() -> dict[str, LinearLoop]:
    """The loops of :data:`LQR_LOOPS`: the paper's (Sec 4.1, 4.2, 6.1, 6) and the README's sampled joint."""
    eye = np.eye(2)
    loops = (
        LinearLoop(np.zeros((2, 2)), eye, np.diag([0.5, 1.5]), 0.05 * eye),
        LinearLoop(0.5 * pictl.rotation(1.0), eye, eye),
        LinearLoop([[0.2, -0.1], [0.1, 0.2]], eye, eye),
        under_actuated_loop(),
        LinearLoop.from_continuous([[0.0, 1.0], [-4.0, -0.4]], [[0.0], [1.0]], 0.05 * eye, 0.1),
    )
    return dict(zip(LQR_LOOPS, loops, strict=True))


def _metrics(loop: LinearLoop, C: Any) -> dict[str, float]:
    C = np.asarray(C, dtype=float)
    return {"pi": float(PI().value(loop, C)), "state_power": float(StatePower().value(loop, C)),
            "motor_power": float(MotorPower().value(loop, C))}


def _text(m: dict[str, float]) -> str:
    def f(x: float) -> str:
        return f"{round(x, 4) + 0.0:.4f}"  # + 0.0: no "-0.0000"

    return f"PI {f(m['pi'])}, Tr Σ {f(m['state_power'])}, E|a|² {f(m['motor_power'])}"


def _row(title: str, loop: LinearLoop, lqr: dict[str, float], term: StatePower | MotorPower, name: str,
         best: Result) -> tuple[Comparison, dict[str, Any]]:
    key = "state_power" if isinstance(term, StatePower) else "motor_power"
    budget = lqr[key]
    quantity = f"{title}: LQR gain vs the PI optimum at {name} ≤ {budget:.4f}"
    if not best.ok or best.C is None:
        return Comparison(quantity, "not in the paper", f"LQR: {_text(lqr)}; optimum: {best.status.value}", False,
                          f"no PI-optimal controller found: {best.message}"), {"status": best.status.value}
    opt = _metrics(loop, best.C)
    certified = best.bound is not None
    gain = opt["pi"] - lqr["pi"]
    agrees = bool(gain >= -1e-7 * max(1.0, abs(lqr["pi"])) and opt[key] <= budget * (1 + 1e-6) + 1e-12)
    how = ("certified global optimum" if certified else "local optimum") + f", route {best.route}"
    least = float(pictl.least_power(loop, term)[0])
    if budget <= least * (1 + 1e-4) + 1e-12:
        note = (f"The LQR's {name} = {budget:.4f} is the least any stabilising controller achieves ({least:.4f}, "
                f"pictl.least_power): at this budget the LQR gain is the only feasible controller, so the optimum "
                f"({how}) is the LQR gain itself.")
    else:
        note = (f"At the same {name} budget the PI optimum ({how}) gains {gain:.4f} nats over the LQR gain, which "
                f"minimises the quadratic cost Tr Σ + E|a|² (Q = R = I) instead of the PI; the least {name} of any "
                f"stabilising controller is {least:.4f}.")
    return (Comparison(quantity, "not in the paper (LQR: C = -K of control.dlqr)", f"LQR: {_text(lqr)}; "
                       f"PI optimum: {_text(opt)}", agrees, note),
            {"budget": budget, "optimum": opt, "certified": certified, "route": best.route})


def lqr_case(ctx: CaseContext) -> CaseResult:
    """LQR gain beside the PI optimum at the LQR's state power and at its motor power."""
    comps: list[Comparison] = []
    data: list[dict[str, Any]] = []
    curves = []
    for title, loop in lqr_loops().items():
        C_lqr = pictl.lqr_controller(loop)
        lqr = _metrics(loop, C_lqr)
        entry: dict[str, Any] = {"loop": title, "lqr": lqr, "C_lqr": C_lqr.tolist()}
        for term, name in _BUDGETS:
            budget = lqr["state_power" if isinstance(term, StatePower) else "motor_power"]
            best = maximize(loop, PI(), constraints=[term <= budget * (1 + 1e-9)])
            comp, row = _row(title, loop, lqr, term, name, best)
            comps.append(comp)
            entry["state_budget" if isinstance(term, StatePower) else "motor_budget"] = row
        data.append(entry)
        curves.append((title, tradeoff(loop, StatePower(), levels=LEVELS, include=[C_lqr]), C_lqr))
    path = ctx.figure_path("lqr.png")
    if path is not None:
        with matplotlib.rc_context(STYLE):
            fig = Figure(figsize=(15, 8.5), layout="constrained")
            axes = fig.subplots(2, 3).ravel()
            for ax, (title, curve, C_lqr) in zip(axes, curves, strict=False):
                curve.plot(ax, controllers={"LQR": C_lqr})
                ax.set_title(title, fontsize=9)
                ax.legend(fontsize=7, loc="best")
            axes[-1].axis("off")
            fig.suptitle("PI against the state-power budget (certified points), the LQR gain (Q = R = I) and C = 0")
            fig.savefig(path, bbox_inches="tight")
    summary = (
        "The LQR gain of `pictl.lqr_controller` (C = -K of `control.dlqr`, Q = I, R = I) beside the controller of "
        "largest one-step PI that spends no more: the optimum of `solvers.maximize(loop, PI(), constraints="
        "[StatePower() <= P])` with P the LQR's Tr Σ (certified by the convex route), and the same under its "
        "motor power E|a|². The paper has no LQR comparison, so the paper column says so; a row agrees when the "
        "optimum's PI is at least the LQR's within the budget. The figure draws each loop's PI-versus-Tr Σ curve "
        f"({LEVELS} certified points, automatic levels reaching the LQR point)."
    )
    return CaseResult("lqr", "LQR beside the PI optimum", {"lqr": data}, comps, summary, path)
