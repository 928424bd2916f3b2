"""What :func:`solvers.crosscheck` returns: the conclusion enum and the :class:`CrossCheck` record."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from pictl import InvalidParameterError, LinearLoop, Objective
from pictl.checks import check_int
from pictl.display import html_fields, log_time_axis, new_axes, repr_fields
from pictl.learning import (
    FixedPoint,
    Rule,
    RuleDomain,
    RuleStationaryPoint,
    Stability,
    StationaryPoints,
    Verdict,
    expected_path,
)
from pictl.lyapunov import stationary_covariance
from pictl.records import plain
from solvers._result import Result

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

__all__ = ["Conclusion", "CrossCheck"]

#: Colours of the stationary points in :meth:`CrossCheck.plot`, by stability.
_STABILITY_COLOURS = {"attracting": "tab:green", "saddle": "tab:orange", "repelling": "tab:red"}


class Conclusion(enum.StrEnum):
    """What a learning rule's stationary point is, best first (a string enum: ``== "global optimum"`` works).

    The first four say what the point the rule settles at is for the exact objective; the
    others say why there is no such point.
    """

    #: The rule settles at (an attracting stationary point that is) the certified global optimum.
    GLOBAL_OPTIMUM = "global optimum"
    #: ... at a local maximum, or at the best optimum found when none is certified.
    LOCAL_OPTIMUM = "local optimum"
    #: ... at a stationary point of the exact objective that is no maximum or lies below the optimum.
    STATIONARY = "stationary but not optimal"
    #: ... at a point where the exact objective's gradient does not vanish (Eq. 20 is exact only for normal R).
    NOT_STATIONARY = "not stationary"
    #: The rule has stationary points, but none attracts its mean iteration (saddles, repellers).
    UNSTABLE = "stationary point unstable under the rule"
    #: The root finder found no stationary point (the evidence: the least |F| each start reached).
    NO_STATIONARY_POINT = "no stationary point found"
    #: No controller lies in the rule's domain (Eq. 27/29: |W^T T|_2 >= 1).
    RULE_UNDEFINED = "rule undefined on this loop"
    #: The time limit stopped the search before any stationary point was found.
    NOT_CONVERGED = "not converged"

    @property
    def good(self) -> bool:
        """The rule settles at an optimum (global, or the best local one found)."""
        return self in (Conclusion.GLOBAL_OPTIMUM, Conclusion.LOCAL_OPTIMUM)


def _num(x: float | None, fmt: str = ".8g") -> str:
    return "-" if x is None else format(x, fmt)


def _res(r: Result | None) -> str:
    if r is None:
        return "not run"
    v = "-" if r.value is None else f"{r.value:.8g}"
    b = "" if r.bound is None else f", bound {r.bound:.8g}"
    return f"{v} ({r.status.value}{b})"


@dataclass(frozen=True)
class CrossCheck:
    """Outcome of :func:`solvers.crosscheck`.

    Attributes
    ----------
    rule, objective : str
        Names of the rule and of its paired objective.
    fixed_point : FixedPoint
        What the rule's mean iteration did from the start (a short, time-bounded run).
    verdict : Verdict or None
        :func:`pictl.learning.judge` of the stationary point the conclusion is about (the
        iteration's end point when no stationary point was found).
    rule_value : float or None
        Exact objective at that point.
    casadi, cvxpy : Result or None
        The backends' results (None when not run).
    optimum_value : float or None
        Reference optimum: cvxpy's certified optimum when it is ``optimal``, else the best
        CasADi local optimum.
    optimum_certified : bool
    gradient_norm : float or None
        Exact ``|dK/dC|`` at that point.
    sigma_distance, rrt_distance : float or None
        ``|X - X_opt|_F / |X_opt|_F`` for ``X = Sigma`` and ``X = R R^T``.
    conclusion : Conclusion
    message : str
        Why, including what the iteration did and whether the rule reaches the point.
    parameterization : str or None
        ``repr`` of the parameterisation the rule ascends (``C = C(theta)``), if any.
    stationary_points : StationaryPoints or None
        The rule's stationary points with their stability (None when not searched).
    primary : int or None
        Index in ``stationary_points`` of the point the conclusion is about.
    classes : tuple of Conclusion
        What each stationary point is for the exact objective (same order).
    stability : Stability or None
        Stability of the primary point under the rule.
    iteration : str
        What the mean iteration did (converged in N steps, left a saddle, still moving at rate r).
    domain : RuleDomain or None
    start : str
        Where the iteration started (``"C0 given"``, ``"C = 0"``, ``"-V^+ T ..."``).
    timings : dict
        Seconds per phase: ``iteration``, ``backends``, ``root finding``, ``stability``,
        ``confirmation``, ``total``.
    complete : bool
        Every phase ran (False when the time limit cut one; the message names it).
    problem : tuple or None
        ``(loop, rule, objective, start)``: what :meth:`plot` re-runs the rule's path on.
    """

    rule: str
    objective: str
    fixed_point: FixedPoint
    verdict: Verdict | None
    rule_value: float | None
    casadi: Result | None
    cvxpy: Result | None
    optimum_value: float | None
    optimum_certified: bool
    gradient_norm: float | None
    sigma_distance: float | None
    rrt_distance: float | None
    conclusion: Conclusion
    message: str
    parameterization: str | None = None
    stationary_points: StationaryPoints | None = None
    primary: int | None = None
    classes: tuple[Conclusion, ...] = ()
    stability: Stability | None = None
    iteration: str = ""
    domain: RuleDomain | None = None
    start: str = ""
    timings: dict[str, float] = field(default_factory=dict)
    complete: bool = True
    problem: tuple[LinearLoop, Rule, Objective, np.ndarray] | None = field(default=None, repr=False, compare=False)

    @property
    def ok(self) -> bool:
        """The rule settles at the global optimum."""
        return self.conclusion is Conclusion.GLOBAL_OPTIMUM

    @property
    def point(self) -> RuleStationaryPoint | None:
        """The stationary point the conclusion is about (None if there is none)."""
        if self.stationary_points is None or self.primary is None:
            return None
        return self.stationary_points[self.primary]

    def plot(self, ax: Axes | None = None, *, steps: int | None = None, points: int = 5) -> Axes:
        """The rule's path: the exact objective along the mean iteration, the optimum and the stationary points.

        Re-runs the mean iteration from the check's start (``steps``, default the check's own
        count, at least 200) on a logarithmic step axis. Horizontal lines: the optimum (solid,
        certified or the best found) and the first ``points`` stationary points of the rule
        (dotted, coloured by stability: green attracting, orange saddle, red repelling). A second
        axis on the right draws the relative distance of ``Sigma`` to the optimum's; matplotlib is
        imported here.

        Returns
        -------
        matplotlib Axes
            Its first line is the objective along the path, then the optimum and the points.
        """
        if self.problem is None:
            raise InvalidParameterError("this CrossCheck carries no problem to re-run (it was built by hand)")
        points = check_int("points", points, 0)
        loop, rule, objective, start = self.problem
        n_steps = max(200, self.fixed_point.steps) if steps is None else check_int("steps", steps, 1)
        path = expected_path(rule, loop, start, n_steps, record_every=max(1, n_steps // 400))
        K = np.array([objective.value(loop, C) for C in path.C])
        ax = new_axes(ax)
        t = np.asarray(path.times, dtype=float)
        ax.plot(t, K, color="tab:blue", lw=1.6, label=f"K along {self.rule}'s mean iteration")
        if self.optimum_value is not None:
            ax.axhline(self.optimum_value, color="k", lw=1.0,
                       label="certified optimum" if self.optimum_certified else "best optimum found")
        sp = self.stationary_points
        for k, p in enumerate(() if sp is None else sp.points[:points]):
            if p.value is not None:
                ax.axhline(p.value, color=_STABILITY_COLOURS[str(p.stability)], ls=":", lw=1.4,
                           label=f"stationary point {k} ({p.stability})" + (" <- verdict" if k == self.primary else ""))
        log_time_axis(ax, t)
        ax.set_xlabel("step of the mean iteration")
        ax.set_ylabel(f"K = {self.objective}")
        ax.set_title(f"{self.rule}: {self.conclusion}", fontsize=10)
        ref = self.cvxpy if self.optimum_certified else None
        sig = None if ref is None else ref.Sigma
        if sig is not None:
            S = np.asarray(sig)
            dist = [float(np.linalg.norm(stationary_covariance(loop.closed_loop(C), loop.noise_covariance) - S))
                    / max(float(np.linalg.norm(S)), 1e-300) for C in path.C]
            bx = ax.twinx()
            bx.semilogy(t, np.maximum(dist, 1e-16), color="tab:gray", lw=1.0, ls="--")
            bx.set_ylabel(r"$\|\Sigma - \Sigma^*\| / \|\Sigma^*\|$ (dashed)", color="tab:gray")
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
        return ax

    def rows(self) -> list[tuple[str, str]]:
        """The table as ``(quantity, value)`` rows."""
        fp = self.fixed_point
        over = "" if self.parameterization is None else f" over {self.parameterization}"
        rows = [
            ("rule", self.rule),
            ("paired objective K", self.objective + ("" if not over else f", judged{over}")),
            ("rule's domain", "-" if self.domain is None else self.domain.message),
            ("mean iteration", self.iteration or f"{fp.reason} after {fp.steps} steps (|dC| = {fp.step_norm:.3g})"),
        ]
        sp = self.stationary_points
        if sp is not None:
            rows.append(("stationary points", sp.message))
            for k, p in enumerate(sp):
                cls = self.classes[k] if k < len(self.classes) else "-"
                mark = " <-" if k == self.primary else ""
                rows.append((f"  point {k}{mark}", f"{cls}; {p.summary()}"))
        rows += [
            ("K at that point", _num(self.rule_value)),
            ("CasADi best" + over, _res(self.casadi)),
            ("cvxpy optimum" + (" over all C" if over else ""), _res(self.cvxpy)),
            ("|grad K| there", _num(self.gradient_norm, ".3g")),
            ("Hessian there", "-" if self.verdict is None else self.verdict.kind),
            ("Sigma distance to the optimum", _num(self.sigma_distance, ".3g")),
            ("R R^T distance to the optimum", _num(self.rrt_distance, ".3g")),
            ("time", ", ".join(f"{k} {v:.2f} s" for k, v in self.timings.items())),
            ("verdict", self.conclusion),
        ]
        return rows

    def __repr__(self) -> str:
        n = None if self.stationary_points is None else len(self.stationary_points)
        return repr_fields("CrossCheck", [("rule", self.rule), ("conclusion", self.conclusion),
                                          ("stability", self.stability), ("value", self.rule_value),
                                          ("optimum", self.optimum_value), ("certified", self.optimum_certified),
                                          ("stationary_points", n), ("seconds", self.timings.get("total"))])

    def _repr_html_(self) -> str:
        table = html_fields(f"CrossCheck of {self.rule}: {self.conclusion}", self.rows(), self.message)
        sp = self.stationary_points
        return table if sp is None or not len(sp) else table + sp._repr_html_()

    def __str__(self) -> str:
        rows = self.rows()
        w = max(len(k) for k, _ in rows)
        lines = [f"{k.ljust(w)} | {v}" for k, v in rows]
        return "\n".join(lines + [f"{''.ljust(w)} | {self.message}"])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (:func:`pictl.records.plain`: arrays as nested lists, NaN as None)."""
        fp = self.fixed_point
        sp = self.stationary_points
        out: dict[str, Any] = plain({
            "rule": self.rule,
            "objective": self.objective,
            "fixed_point": {
                "converged": fp.converged,
                "reason": fp.reason,
                "steps": fp.steps,
                "step_norm": fp.step_norm,
                "C": fp.C.tolist(),
            },
            "iteration": self.iteration,
            "start": self.start,
            "domain": None
            if self.domain is None
            else {"kind": str(self.domain.kind), "floor": self.domain.floor, "empty": self.domain.empty,
                  "message": self.domain.message},
            "stationary_points": None
            if sp is None
            else [dict(p.to_dict(), objective_class=str(c)) for p, c in zip(sp, self.classes, strict=False)],
            "stationary_search": None
            if sp is None
            else {"message": sp.message, "complete": sp.complete,
                  "starts": [{"label": s.label, "least_residual": s.residual, "root": s.root,
                              "iterations": s.iterations, "message": s.message} for s in sp.starts]},
            "primary": self.primary,
            "stability": None if self.stability is None else str(self.stability),
            "rule_value": self.rule_value,
            "casadi": None if self.casadi is None else self.casadi.to_dict(),
            "cvxpy": None if self.cvxpy is None else self.cvxpy.to_dict(),
            "optimum_value": self.optimum_value,
            "optimum_certified": self.optimum_certified,
            "gradient_norm": self.gradient_norm,
            "hessian": None if self.verdict is None else self.verdict.kind,
            "sigma_distance": self.sigma_distance,
            "rrt_distance": self.rrt_distance,
            "verdict": self.conclusion,
            "message": self.message,
            "parameterization": self.parameterization,
            "timings": dict(self.timings),
            "complete": self.complete,
        })
        return out


def rel_distance(a: np.ndarray, b: np.ndarray) -> float:
    """``|a - b|_F / |b|_F``."""
    return float(np.linalg.norm(a - b)) / max(float(np.linalg.norm(b)), 1e-300)
