"""Cross-check of a learning rule's fixed point against the exact optimum.

The toolbox's "verifying learning-rule fixed points": run a rule (Eq. 27-32) to
its fixed point, solve the rule's paired exact objective with both backends, and
say what the fixed point is: the global optimum, a local optimum, stationary but
not optimal, or not stationary at all (the paper's rules are gradients of Eq. 20,
exact only where ``R`` is normal).

PI is invariant under orthogonal changes of ``C`` that leave ``Sigma`` alone
(Sec 6.3), so fixed point and optimum are compared on ``Sigma`` and ``R R^T``,
never on ``C``.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl import InvalidParameterError, LinearLoop, Objective, Parameterization, PictlError, UnstableLoopError
from pictl._validation import check_int, check_loop, check_positive
from pictl.learning import FixedPoint, Rule, Verdict, find_fixed_point, judge
from pictl.lyapunov import spectral_radius, stationary_covariance
from solvers._front import maximize
from solvers._result import Result

__all__ = ["Conclusion", "CrossCheck", "crosscheck"]

Array = NDArray[np.float64]

class Conclusion(enum.StrEnum):
    """What a learning rule's fixed point is, best first (a string enum: ``== "global optimum"`` works)."""

    GLOBAL_OPTIMUM = "global optimum"
    LOCAL_OPTIMUM = "local optimum"
    STATIONARY = "stationary but not optimal"
    NOT_STATIONARY = "not stationary"
    NOT_CONVERGED = "not converged"

    @property
    def good(self) -> bool:
        """The fixed point is an optimum (global, or the best local one found)."""
        return self in (Conclusion.GLOBAL_OPTIMUM, Conclusion.LOCAL_OPTIMUM)


@dataclass(frozen=True)
class CrossCheck:
    """Outcome of :func:`crosscheck`.

    Attributes
    ----------
    rule, objective : str
        Names of the rule and of its paired objective.
    fixed_point : FixedPoint
        Where the rule's expected update ends.
    verdict : Verdict
        :func:`pictl.learning.judge` of the fixed point (gradient, Hessian, gap).
    rule_value : float or None
        Exact objective at the fixed point (None if it did not converge to a stable point).
    casadi, cvxpy : Result or None
        The backends' results (None when not run).
    optimum_value : float or None
        Reference optimum: cvxpy's certified optimum when it is ``optimal``, else
        the best CasADi local optimum.
    optimum_certified : bool
        Whether :attr:`optimum_value` is a certified global optimum.
    gradient_norm : float
        Exact ``|dK/dC|`` at the fixed point.
    sigma_distance, rrt_distance : float or None
        ``|X_fp - X_opt|_F / |X_opt|_F`` for ``X = Sigma`` and ``X = R R^T``.
    conclusion : Conclusion
    message : str
        Why.
    parameterization : str or None
        ``repr`` of the parameterisation the rule ascends (``C = C(theta)``), if any:
        the fixed point is then judged in ``theta`` and CasADi optimises over ``theta``,
        while cvxpy's optimum over all ``C`` stays the global reference.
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

    @property
    def ok(self) -> bool:
        """The fixed point is the global optimum."""
        return self.conclusion is Conclusion.GLOBAL_OPTIMUM

    def rows(self) -> list[tuple[str, str]]:
        """The table as ``(quantity, value)`` rows."""

        def num(x: float | None, fmt: str = ".8g") -> str:
            return "-" if x is None else format(x, fmt)

        def res(r: Result | None) -> str:
            if r is None:
                return "not run"
            v = "-" if r.value is None else f"{r.value:.8g}"
            b = "" if r.bound is None else f", bound {r.bound:.8g}"
            return f"{v} ({r.status.value}{b})"

        fp = self.fixed_point
        over = "" if self.parameterization is None else f" over {self.parameterization}"
        return [
            ("rule", self.rule),
            ("paired objective K", self.objective + ("" if not over else f", judged{over}")),
            ("fixed point", f"{fp.reason} after {fp.steps} steps (|dC| = {fp.step_norm:.3g})"),
            ("K at the fixed point", num(self.rule_value)),
            ("CasADi best" + over, res(self.casadi)),
            ("cvxpy optimum" + (" over all C" if over else ""), res(self.cvxpy)),
            ("|grad K| at the fixed point", num(self.gradient_norm, ".3g")),
            ("Hessian at the fixed point", "-" if self.verdict is None else self.verdict.kind),
            ("Sigma distance to the optimum", num(self.sigma_distance, ".3g")),
            ("R R^T distance to the optimum", num(self.rrt_distance, ".3g")),
            ("verdict", self.conclusion),
        ]

    def __str__(self) -> str:
        rows = self.rows()
        w = max(len(k) for k, _ in rows)
        lines = [f"{k.ljust(w)} | {v}" for k, v in rows]
        return "\n".join(lines + [f"{''.ljust(w)} | {self.message}"])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        fp = self.fixed_point
        return {
            "rule": self.rule,
            "objective": self.objective,
            "fixed_point": {
                "converged": fp.converged,
                "reason": fp.reason,
                "steps": fp.steps,
                "step_norm": fp.step_norm,
                "C": fp.C.tolist(),
            },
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
        }


def _rel(a: Array, b: Array) -> float:
    return float(np.linalg.norm(a - b)) / max(float(np.linalg.norm(b)), 1e-300)


def _reference(casadi: Result | None, cvx: Result | None) -> tuple[Result | None, bool]:
    if cvx is not None and cvx.certified and cvx.C is not None:
        return cvx, True
    best = None
    for r in (casadi, cvx):
        if r is not None and r.ok and r.value is not None and (best is None or r.value > best.value):  # type: ignore[operator]
            best = r
    return best, False


def crosscheck(
    loop: LinearLoop,
    rule: Rule,
    objective: Objective | None = None,
    *,
    C0: ArrayLike | None = None,
    backends: Sequence[str] = ("casadi", "cvxpy"),
    starts: int = 8,
    seed: int = 0,
    tol: float = 1e-5,
    fixed_point_tol: float = 1e-10,
    max_steps: int = 200000,
    parameterization: Parameterization | None = None,
) -> CrossCheck:
    """Run ``rule`` to its fixed point and compare it with the exact optimum of its objective.

    Parameters
    ----------
    loop : pictl.LinearLoop
    rule : pictl.learning.Rule
        For example ``pictl.learning.eq29(eps=0.01, lam=0.002)``.
    objective : pictl.Objective, optional
        The exact objective to judge against; default ``rule.paired_objective(loop)``
        (for Eq. 29: ``PI() - lam / (2 eps sigma^2) * StatePower()``).
    C0 : array_like, optional
        Start of the rule; default ``C = 0`` (needs a stable ``T``).
    backends : sequence of {"casadi", "cvxpy"}
        Which solvers to run; the CasADi run also starts from the fixed point.
    starts : int, default 8
        Random CasADi starts (plus the fixed point).
    seed : int, default 0
    tol : float, default 1e-5
        Relative tolerance for "the fixed point attains the optimum".
    fixed_point_tol, max_steps
        Passed to :func:`pictl.learning.find_fixed_point`.
    parameterization : pictl.Parameterization, optional
        Judge the fixed point in the parameters of ``C = C(theta)``; default the
        rule's own ``parameterization`` attribute (a ``gradient`` rule on
        ``pictl.Rotation()``), else the full ``C``. A fixed point of the parameter
        dynamics need not be stationary over the full ``C``.

    Returns
    -------
    CrossCheck
        Printable as a table (``str``) and as a dict (``to_dict``).

    Raises
    ------
    PictlError
        Bad arguments, a rule without a paired objective and none given, or an
        unstable start.
    """
    check_loop(loop)
    tol = check_positive("tol", tol)
    fixed_point_tol = check_positive("fixed_point_tol", fixed_point_tol)
    max_steps = check_int("max_steps", max_steps, 1)
    if not isinstance(rule, Rule):
        raise InvalidParameterError(f"rule must be a pictl.learning rule (init/update/...), got {type(rule).__name__}")
    if isinstance(backends, (str, bytes)) or not isinstance(backends, Sequence):
        raise InvalidParameterError(
            f"backends must be a sequence naming 'casadi' and/or 'cvxpy' (e.g. ['casadi']), got {backends!r:.40}"
        )
    for b in backends:
        if b not in ("casadi", "cvxpy"):
            raise InvalidParameterError(f"backends must name 'casadi' and/or 'cvxpy', got {b!r}")
    if objective is None:
        objective = rule.paired_objective(loop)
        if objective is None:
            raise PictlError(f"rule {rule.name!r} has no paired exact objective: pass objective=")
    if not isinstance(objective, Objective):
        raise PictlError(f"objective must be a pictl.Objective, got {type(objective).__name__}")
    if C0 is None:
        if float(spectral_radius(loop.T)) >= 1.0:
            raise UnstableLoopError(
                "C0 = 0 does not stabilise the loop (T is unstable): pass a stabilising C0",
                float(spectral_radius(loop.T)),
            )
        C0 = np.zeros((loop.m, loop.n))
    par = parameterization if parameterization is not None else getattr(rule, "parameterization", None)
    fp = find_fixed_point(rule, loop, C0, tol=fixed_point_tol, max_steps=max_steps)
    x_fp = fp.theta if par is not None and fp.theta is not None else fp.C

    casadi_res = None
    if "casadi" in backends:
        extra: dict[str, Any] = {} if par is None else {"parameterization": par}
        casadi_res = maximize(loop, objective, "casadi", starts=starts, seed=seed, initial=[x_fp], **extra)
    cvx_res = maximize(loop, objective, "cvxpy") if "cvxpy" in backends else None
    ref, certified = _reference(casadi_res, cvx_res)
    opt_value = None if ref is None else ref.value
    opt_sigma = None if ref is None or ref.Sigma is None else np.asarray(ref.Sigma)

    try:
        verdict = judge(
            loop, objective, x_fp, optimum_value=opt_value, optimum_sigma=opt_sigma, parameterization=par
        )
    except UnstableLoopError:
        verdict = None
    rule_value = None if verdict is None else verdict.value
    sig_d = rrt_d = None
    if verdict is not None and ref is not None and ref.R is not None and opt_sigma is not None:
        R_fp = loop.closed_loop(fp.C)
        sig_d = _rel(stationary_covariance(R_fp, loop.noise_covariance), opt_sigma)
        Ro = np.asarray(ref.R)
        rrt_d = _rel(R_fp @ R_fp.T, Ro @ Ro.T)

    scale = max(1.0, abs(opt_value)) if opt_value is not None else 1.0
    if not fp.converged or verdict is None:
        conclusion = Conclusion.NOT_CONVERGED
        message = f"the rule did not reach a fixed point ({fp.reason}: {fp.message})"
    elif not verdict.stationary:
        conclusion = Conclusion.NOT_STATIONARY
        where = "" if par is None else f" over {par!r}"
        message = (
            f"the rule's fixed point is not a stationary point of {objective!r}{where}: relative gradient "
            f"{verdict.relative_gradient:.3g} (R normal: {verdict.normal}); the rule follows Eq. 20, "
            "exact only for normal R"
        )
    elif opt_value is not None and rule_value is not None and rule_value >= opt_value - tol * scale:
        conclusion = Conclusion.GLOBAL_OPTIMUM if certified else Conclusion.LOCAL_OPTIMUM
        message = (
            "the fixed point attains the certified global optimum"
            if certified
            else "the fixed point matches the best local optimum found (no certified bound available)"
        )
    elif verdict.kind == "maximum":
        conclusion = Conclusion.LOCAL_OPTIMUM
        where = "" if par is None else f" over {par!r}"
        message = (
            f"a local maximum{where}, {opt_value - rule_value:.3g} below the optimum"
            if opt_value is not None and rule_value is not None
            else f"a local maximum{where}"
        )
    else:
        conclusion = Conclusion.STATIONARY
        message = f"stationary ({verdict.kind}) but below the optimum"
    return CrossCheck(
        rule=rule.name,
        objective=repr(objective),
        fixed_point=fp,
        verdict=verdict,
        rule_value=rule_value,
        casadi=casadi_res,
        cvxpy=cvx_res,
        optimum_value=opt_value,
        optimum_certified=certified,
        gradient_norm=None if verdict is None else verdict.gradient_norm,
        sigma_distance=sig_d,
        rrt_distance=rrt_d,
        conclusion=conclusion,
        message=message,
        parameterization=None if par is None else repr(par),
    )
