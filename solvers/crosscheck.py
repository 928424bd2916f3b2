"""Cross-check of a learning rule against the exact optimum: where can it settle, does it get there, is that optimal?

The toolbox's "verifying learning-rule fixed points", answered from the rule's own stationary
points rather than from an iteration that may never converge:

1. the rule's domain first (:func:`pictl.learning.rule_domain`): where Eq. 27/29 are undefined
   for every controller, that is the answer, in milliseconds, and no backend runs unless asked;
2. a short, time-bounded run of the mean iteration from the start;
3. the paired exact objective solved by the backends (at scale the cvxpy certificate first,
   then one CasADi start from its controller; multistarts only where no certificate exists);
4. the rule's stationary points found directly (:func:`pictl.learning.stationary_points`, from
   the iteration's end point, the optimum's controller and seeded starts inside the domain),
   each with its stability under the rule and what it is for the exact objective;
5. an attracting point is confirmed by a short iteration from nearby.

PI is invariant under orthogonal changes of ``C`` that leave ``Sigma`` alone (Sec 6.3), so points
and optimum are compared on ``Sigma`` and ``R R^T``, never on ``C``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl import InvalidParameterError, LinearLoop, Objective, Parameterization, PictlError
from pictl.checks import check_int, check_positive
from pictl.learning import (
    FixedPoint,
    Rule,
    RuleStationaryPoint,
    Stability,
    StationaryPoints,
    StopReason,
    Verdict,
    find_fixed_point,
    in_domain,
    judge,
    rule_domain,
    stationary_points,
)
from pictl.learning.stationary import merge_stationary_points
from pictl.loop import check_loop
from pictl.lyapunov import stationary_covariance
from solvers._crosscheck_result import Conclusion, CrossCheck, rel_distance
from solvers._front import maximize
from solvers._options import parameterization_or_none
from solvers._result import Result, Status

__all__ = ["Conclusion", "CrossCheck", "crosscheck"]

Array = NDArray[np.float64]

#: Share of the time limit the first run of the mean iteration may take.
ITERATION_SHARE = 0.1
#: Share of the time limit the first stationary-point search may take.
ROOT_SHARE = 0.5
#: A backend runs only while at least this share of the time limit is left (neither backend's route
#: can be stopped from outside once started; IPOPT gets the time left as ``max_wall_time``).
BACKEND_SHARE = 0.25
#: Most steps of the iteration that confirms an attracting point.
CONFIRM_STEPS = 500


def _reference(casadi: Result | None, cvx: Result | None) -> tuple[Result | None, bool]:
    if cvx is not None and cvx.certified and cvx.C is not None:
        return cvx, True
    best = None
    for r in (casadi, cvx):
        if r is not None and r.ok and r.value is not None and (best is None or r.value > best.value):  # type: ignore[operator]
            best = r
    return best, False


def _remaining(end: float | None) -> float | None:
    return None if end is None else end - time.perf_counter()


def _iteration_text(fp: FixedPoint) -> str:
    """What the mean iteration did, in one phrase."""
    if fp.reason == StopReason.CONVERGED:
        return f"converged in {fp.steps} steps (|dC| = {fp.step_norm:.3g})"
    if fp.reason == StopReason.DIVERGED:
        return f"left the domain after {fp.steps} steps ({fp.message})"
    if fp.reason == StopReason.CYCLING:
        return f"cycles after {fp.steps} steps ({fp.message})"
    h = fp.history
    how = ""
    if h.size >= 20 and h[-1] > 0 and h[h.size // 2] > 0:
        k = h.size - 1 - h.size // 2
        rate = float(np.exp(np.log(h[-1] / h[h.size // 2]) / k))
        how = f", {'decaying' if rate < 1.0 else 'growing'} at rate {rate:.6g} per step"
    stop = "the time limit" if fp.reason == StopReason.TIME else "max_steps"
    return f"still moving after {fp.steps} steps ({stop}): |dC| = {fp.step_norm:.3g}{how}"


def _classify(verdict: Verdict | None, opt: float | None, certified: bool, tol: float) -> Conclusion:
    """What a stationary point of the rule is for the exact objective."""
    if verdict is None:
        return Conclusion.STATIONARY
    if not verdict.stationary:
        return Conclusion.NOT_STATIONARY
    scale = max(1.0, abs(opt)) if opt is not None else 1.0
    if opt is not None and verdict.value >= opt - tol * scale:
        return Conclusion.GLOBAL_OPTIMUM if certified else Conclusion.LOCAL_OPTIMUM
    if verdict.kind == "maximum":
        return Conclusion.LOCAL_OPTIMUM
    return Conclusion.STATIONARY


def _class_text(cls: Conclusion, v: Verdict, opt: float | None, tol: float, where: str, objective: str) -> str:
    """The sentence for what a stationary point of the rule is for the exact objective."""
    if cls is Conclusion.NOT_STATIONARY:
        return (
            f"the rule's stationary point is not a stationary point of {objective}{where}: relative gradient "
            f"{v.relative_gradient:.3g} (R normal: {v.normal}); the rule follows Eq. 20, exact only for normal R"
        )
    if cls is Conclusion.GLOBAL_OPTIMUM:
        return "the rule's stationary point attains the certified global optimum"
    if cls is Conclusion.LOCAL_OPTIMUM:
        if opt is not None and v.value >= opt - tol * max(1.0, abs(opt)):
            return "the rule's stationary point matches the best local optimum found (no certified bound available)"
        below = "" if opt is None else f", {opt - v.value:.3g} below the optimum"
        return f"the rule's stationary point is a local maximum{where}{below}"
    if opt is None:
        return f"the rule's stationary point is stationary ({v.kind}), not a maximum"
    return f"the rule's stationary point is stationary ({v.kind}) but below the optimum"


def _reach_text(p: RuleStationaryPoint, confirmation: str) -> str:
    """The sentence for whether the rule's mean iteration reaches the point."""
    if p.stability is Stability.ATTRACTING:
        neutral = f", {p.neutral_directions} neutral directions" if p.neutral_directions else ""
        return f"it attracts the rule's mean iteration (rate {p.rate:.6g}{neutral}){confirmation}"
    lead = p.eigenvalues[0]
    kind = "saddle" if p.stability is Stability.SADDLE else "repelling point"
    imag = "" if abs(lead.imag) < 1e-12 else f"{lead.imag:+.3g}j"
    text = (
        f"it is a {kind} of the rule's mean iteration: {p.unstable_directions} unstable directions "
        f"(leading eigenvalue {lead.real:.8g}{imag})"
    )
    if p.flow_stable:
        text += (
            f"; the rule's flow attracts there, so the rule with eps (and lam) scaled by less than "
            f"{p.step_limit:.3g} would converge"
        )
    return text


def _confirm(rule: Rule, loop: LinearLoop, p: RuleStationaryPoint, seed: int, tol: float, end: float | None) -> str:
    """A short iteration from a small push off an attracting point: does it come back?"""
    x = p.theta if p.theta is not None else p.C
    rng = np.random.default_rng(seed)
    d = rng.standard_normal(np.shape(x))
    push = 1e-6 * max(1.0, float(np.linalg.norm(x))) / max(float(np.linalg.norm(d)), 1e-300)
    start = x + push * d
    if p.theta is None and not in_domain(rule, loop, start):  # pragma: no cover - on the domain's edge
        return ""
    wanted = np.ceil(np.log(1e-3) / np.log(max(p.rate, 1e-12))) if 0 < p.rate < 1 else 20
    steps = int(min(CONFIRM_STEPS, max(20, wanted)))
    limit = _remaining(end)
    fp = find_fixed_point(rule, loop, start, tol=tol, max_steps=steps,
                          time_limit=None if limit is None else max(limit, 0.05))
    h = fp.history
    if h.size < 2 or h[0] <= 0:
        return f"; confirmed: a push of {push:.1e} returns in {fp.steps} steps"
    observed = float(np.exp(np.log(max(h[-1], 1e-300) / h[0]) / (h.size - 1)))
    verdict = "confirmed" if observed < 1.0 else "NOT confirmed"
    return (
        f"; {verdict} by {fp.steps} steps from a push of {push:.1e}: |dC| shrank by {h[-1] / h[0]:.3g} "
        f"(observed rate {observed:.6g})"
    )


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
    max_steps: int = 2000,
    parameterization: Parameterization | None = None,
    time_limit: float | None = 60.0,
    random_starts: int = 2,
    solve_if_undefined: bool = False,
) -> CrossCheck:
    """Where can ``rule`` settle on ``loop``, does its mean iteration get there, and is that the optimum?

    Parameters
    ----------
    loop : pictl.LinearLoop
    rule : pictl.learning.Rule
        For example ``pictl.learning.eq29(eps=0.01, lam=0.002)``.
    objective : pictl.Objective, optional
        The exact objective to judge against; default ``rule.paired_objective(loop)``
        (for Eq. 29: ``PI() - lam / (2 eps sigma^2) * StatePower()``).
    C0 : array_like, optional
        Start of the mean iteration (must lie in the rule's domain). Default ``C = 0`` where it
        does, else the domain's centre (``-V^+ T`` for Eq. 27/29, a stabilising controller
        otherwise); :attr:`CrossCheck.start` says which.
    backends : sequence of {"casadi", "cvxpy"}
        Which solvers to run.
    starts : int, default 8
        CasADi starts (the iteration's end point among them) where no certificate exists; with a
        certified cvxpy optimum over all ``C``, CasADi starts once, from its controller.
    seed : int, default 0
    tol : float, default 1e-5
        Relative tolerance for "the point attains the optimum".
    fixed_point_tol : float, default 1e-10
        ``|dC|_F`` (``|F|_F``) below which the iteration has converged and a point is stationary.
    max_steps : int, default 2000
        Limit of the first run of the mean iteration (which also stops at ``0.1 time_limit``);
        where it does not converge, the stationary points answer.
    parameterization : pictl.Parameterization, optional
        Judge in the parameters of ``C = C(theta)``; default the rule's own ``parameterization``.
    time_limit : float or None, default 60
        Seconds for the whole check (None: no limit). At the limit the check returns what it
        knows; :attr:`CrossCheck.complete` is False and the message names what did not finish.
    random_starts : int, default 2
        Seeded random starts of the root finder inside the rule's domain.
    solve_if_undefined : bool, default False
        Run the backends even when the rule is undefined on every controller.

    Returns
    -------
    CrossCheck
        Printable as a table (``str``) and as a dict (``to_dict``).

    Raises
    ------
    PictlError
        Bad arguments or a rule without a paired objective and none given.
    UnstableLoopError, RuleDomainError
        ``C0`` lies outside the rule's domain.
    """
    t0 = time.perf_counter()
    check_loop(loop)
    tol = check_positive("tol", tol)
    fixed_point_tol = check_positive("fixed_point_tol", fixed_point_tol)
    max_steps = check_int("max_steps", max_steps, 1)
    starts = check_int("starts", starts, 1)
    random_starts = check_int("random_starts", random_starts, 0)
    if time_limit is not None:
        time_limit = check_positive("time_limit", time_limit)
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
    if not isinstance(solve_if_undefined, (bool, np.bool_)):
        raise InvalidParameterError(f"solve_if_undefined must be True or False, got {solve_if_undefined!r:.40}")
    par = parameterization_or_none("parameterization", parameterization)
    if par is None:
        par = getattr(rule, "parameterization", None)
    end = None if time_limit is None else t0 + time_limit
    timings: dict[str, float] = {}
    domain = rule_domain(rule, loop)
    if domain.empty:
        return _undefined(loop, rule, objective, domain, backends, solve_if_undefined, par, t0)

    C_start: ArrayLike
    if C0 is None:
        zero = np.zeros((loop.m, loop.n))
        if in_domain(rule, loop, zero) or domain.center is None:
            C_start, start = zero, "C = 0"
        else:
            C_start = domain.center
            start = "-V^+ T (the least |R|_2; C = 0 lies outside the domain)" if domain.kind == "contractive loop" \
                else "a stabilising controller (C = 0 does not stabilise the loop)"
    else:
        C_start, start = C0, "C0 given"

    # 1. the mean iteration, time-bounded
    t = time.perf_counter()
    share = None if time_limit is None else ITERATION_SHARE * time_limit
    fp = find_fixed_point(rule, loop, C_start, tol=fixed_point_tol, max_steps=max_steps, time_limit=share)
    timings["iteration"] = time.perf_counter() - t
    x_fp = fp.theta if par is not None and fp.theta is not None else fp.C
    fp_inside = _inside(rule, loop, x_fp, par)
    st0 = rule.init(C_start)
    x0 = st0.theta if par is not None and st0.theta is not None else st0.C
    x_start = x_fp if fp_inside else x0
    skipped: list[str] = []

    # 2. the rule's stationary points from the iteration's end point and the default starts
    sp: StationaryPoints | None = None
    left = _remaining(end)
    if left is None or left > 0:
        ok = [(x_fp, f"the mean iteration's end point ({fp.steps} steps)")] if fp_inside else []
        limit = None if left is None or time_limit is None else min(left, ROOT_SHARE * time_limit)
        sp = _search(rule, loop, objective, ok, seed, fixed_point_tol, random_starts, limit)
    else:
        skipped.append("the stationary-point search")

    # 3. the backends: the certificate first, then CasADi (each only with time enough left)
    t = time.perf_counter()
    cvx_res = casadi_res = None
    for name in ("cvxpy", "casadi"):
        if name not in backends:
            continue
        left = _remaining(end)
        if left is not None and time_limit is not None and left < BACKEND_SHARE * time_limit:
            skipped.append(f"the {'cvxpy' if name == 'cvxpy' else 'CasADi'} solve ({left:.2g} s were left)")
            continue
        if name == "cvxpy":
            cvx_res = _solve(loop, objective, "cvxpy")
            continue
        extra: dict[str, Any] = {} if par is None else {"parameterization": par}
        if left is not None:
            extra["ipopt"] = {"max_wall_time": max(left, 0.1)}
        C_cert = cvx_res.C if cvx_res is not None and cvx_res.certified else None
        if C_cert is not None and par is None:
            casadi_res = _solve(loop, objective, "casadi", starts=1, seed=seed, initial=[np.asarray(C_cert)], **extra)
        else:
            casadi_res = _solve(loop, objective, "casadi", starts=starts, seed=seed, initial=[x_start], **extra)
    timings["backends"] = time.perf_counter() - t
    ref, certified = _reference(casadi_res, cvx_res)
    opt_sigma = None if ref is None or ref.Sigma is None else np.asarray(ref.Sigma)

    # 4. one more start of the root finder: the optimum's controller
    left = _remaining(end)
    if sp is not None and ref is not None and ref.C is not None and par is None and (left is None or left > 0):
        if _inside(rule, loop, np.asarray(ref.C), None):
            label = f"the {'certified ' if certified else ''}optimum's controller ({ref.backend})"
            more = _search(rule, loop, objective, [(np.asarray(ref.C), label)], seed, fixed_point_tol, 0, left)
            sp = merge_stationary_points(sp, more, loop)
    if sp is not None:
        timings["root finding"] = sp.seconds - sp.stability_seconds
        timings["stability"] = sp.stability_seconds
        if not sp.complete:
            skipped.append("the stationary-point search (" + sp.message.split("; ")[-1] + ")")

    cc = _conclude(loop, rule, objective, fp, sp, casadi_res, cvx_res, ref, certified, opt_sigma, par, tol,
                   fixed_point_tol, seed, end, timings, skipped, domain, start, t0)
    return dataclasses.replace(cc, problem=(loop, rule, objective, np.asarray(x0)))


def _search(
    rule: Rule, loop: LinearLoop, objective: Objective, given: list[tuple[Array, str]], seed: int, tol: float,
    random_starts: int, limit: float | None,
) -> StationaryPoints:
    return stationary_points(
        rule, loop, starts=[g for g, _ in given], labels=[lab for _, lab in given], seed=seed, tol=tol,
        time_limit=limit, random_starts=random_starts, objective=objective, iterate_steps=0,
    )


def _solve(loop: LinearLoop, objective: Objective, backend: str, **options: Any) -> Result:
    """``maximize``, with a backend's refusal of the objective kept as a ``not_supported`` result."""
    try:
        return maximize(loop, objective, backend, **options)
    except PictlError as exc:
        return Result(Status.NOT_SUPPORTED, f"{backend} refused the problem: {exc}", backend)


def _value_key(value: float | None) -> float:
    return -np.inf if value is None else float(value)


def _inside(rule: Rule, loop: LinearLoop, x: Array, par: Parameterization | None) -> bool:
    C = np.asarray(par.matrix(x)) if par is not None else x
    return bool(np.all(np.isfinite(C))) and in_domain(rule, loop, C)


def _undefined(
    loop: LinearLoop, rule: Rule, objective: Objective, domain: Any, backends: Sequence[str], solve: bool,
    par: Parameterization | None, t0: float,
) -> CrossCheck:
    cvx_res = _solve(loop, objective, "cvxpy") if solve and "cvxpy" in backends else None
    casadi_res = _solve(loop, objective, "casadi") if solve and "casadi" in backends else None
    ref, certified = _reference(casadi_res, cvx_res)
    fp = FixedPoint(False, np.zeros((loop.m, loop.n)), 0, StopReason.DIVERGED, float("inf"), np.empty(0),
                    domain.message)
    note = "" if solve else "; no backend was run (solve_if_undefined=True runs them)"
    return CrossCheck(
        rule=rule.name, objective=repr(objective), fixed_point=fp, verdict=None, rule_value=None,
        casadi=casadi_res, cvxpy=cvx_res, optimum_value=None if ref is None else ref.value,
        optimum_certified=certified, gradient_norm=None, sigma_distance=None, rrt_distance=None,
        conclusion=Conclusion.RULE_UNDEFINED, message=domain.message + note,
        parameterization=None if par is None else repr(par), iteration="not run: the rule is undefined on this loop",
        domain=domain, start="none", timings={"total": time.perf_counter() - t0},
    )


def _conclude(
    loop: LinearLoop, rule: Rule, objective: Objective, fp: FixedPoint, sp: StationaryPoints | None,
    casadi_res: Result | None, cvx_res: Result | None, ref: Result | None, certified: bool,
    opt_sigma: Array | None, par: Parameterization | None, tol: float, fixed_point_tol: float, seed: int,
    end: float | None, timings: dict[str, float], skipped: list[str], domain: Any, start: str, t0: float,
) -> CrossCheck:
    opt_value = None if ref is None else ref.value
    where = "" if par is None else f" over {par!r}"
    iteration = _iteration_text(fp)
    points = list(sp) if sp is not None else []
    classes = tuple(_classify(p.verdict, opt_value, certified, tol) for p in points)
    primary: int | None = None
    nearest: int | None = None
    if points:
        Sfp = None
        try:
            Sfp = stationary_covariance(loop.closed_loop(fp.C), loop.noise_covariance)
        except PictlError:
            Sfp = None

        def dist(k: int) -> float:
            return float("inf") if Sfp is None else rel_distance(Sfp, points[k].Sigma)

        attracting = [k for k, p in enumerate(points) if p.stability is Stability.ATTRACTING]
        nearest = min(range(len(points)), key=dist) if Sfp is not None else None
        if fp.converged and nearest is not None and points[nearest].stability is Stability.ATTRACTING:
            primary = nearest
        elif attracting:
            primary = max(attracting, key=lambda k: _value_key(points[k].value))
        else:
            primary = min(range(len(points)), key=dist)
    t = time.perf_counter()
    confirmation = ""
    p = None if primary is None else points[primary]
    elsewhere = fp.converged and primary is not None and nearest is not None and nearest != primary
    if elsewhere and nearest is not None:
        iteration += f", at stationary point {nearest} ({points[nearest].stability}), not at point {primary}"
    if p is not None and p.stability is Stability.ATTRACTING and (not fp.converged or elsewhere):
        left = _remaining(end)
        if left is None or left > 0:
            confirmation = _confirm(rule, loop, p, seed, fixed_point_tol, end)
        else:
            skipped.append("the confirming iteration")
    timings["confirmation"] = time.perf_counter() - t

    verdict: Verdict | None
    if p is not None:
        verdict = p.verdict
        if verdict is not None and opt_value is not None:
            x_p = p.theta if par is not None and p.theta is not None else p.C
            verdict = judge(loop, objective, x_p, optimum_value=opt_value, optimum_sigma=opt_sigma,
                            parameterization=par)
        if p.stability is Stability.ATTRACTING:
            conclusion = classes[primary]  # type: ignore[index]
        else:
            conclusion = Conclusion.UNSTABLE
        cls = classes[primary]  # type: ignore[index]
        what = _class_text(cls, verdict, opt_value, tol, where, repr(objective)) if verdict else ""
        message = f"{what}; {_reach_text(p, confirmation)}; the iteration from {start} {iteration}"
        if p.stability is not Stability.ATTRACTING:
            message += f"; none of the {len(points)} stationary points found attracts the iteration"
        C_pt = p.C
    else:
        try:
            verdict = judge(loop, objective, fp.theta if par is not None and fp.theta is not None else fp.C,
                            optimum_value=opt_value, optimum_sigma=opt_sigma, parameterization=par)
        except PictlError:
            verdict = None
        C_pt = fp.C
        if sp is None or (not sp.points and not sp.complete and not sp.starts):
            conclusion = Conclusion.NOT_CONVERGED
            message = "the time limit stopped the check before any stationary point was found; "
            message += f"the iteration {iteration}"
        else:
            conclusion = Conclusion.NO_STATIONARY_POINT
            message = f"no stationary point of the rule found ({sp.evidence()}); the iteration from {start} {iteration}"
    sig_d = rrt_d = None
    if verdict is not None and ref is not None and ref.R is not None and opt_sigma is not None:
        try:
            R_pt = loop.closed_loop(C_pt)
            sig_d = rel_distance(stationary_covariance(R_pt, loop.noise_covariance), opt_sigma)
            Ro = np.asarray(ref.R)
            rrt_d = rel_distance(R_pt @ R_pt.T, Ro @ Ro.T)
        except PictlError:
            pass
    if skipped:
        message += "; time limit reached: " + ", ".join(skipped) + " did not finish"
    timings["total"] = time.perf_counter() - t0
    return CrossCheck(
        rule=rule.name, objective=repr(objective), fixed_point=fp, verdict=verdict,
        rule_value=None if verdict is None else verdict.value, casadi=casadi_res, cvxpy=cvx_res,
        optimum_value=opt_value, optimum_certified=certified,
        gradient_norm=None if verdict is None else verdict.gradient_norm, sigma_distance=sig_d, rrt_distance=rrt_d,
        conclusion=conclusion, message=message, parameterization=None if par is None else repr(par),
        stationary_points=sp, primary=primary, classes=classes, stability=None if p is None else p.stability,
        iteration=iteration, domain=domain, start=start, timings=timings, complete=not skipped,
    )
