"""Cross-check of learning-rule fixed points against both backends (issue: solvers/)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import pictl
from pictl import learning
from solvers.crosscheck import crosscheck


def test_eq29_full_actuation_isotropic_is_the_global_optimum() -> None:
    # V = I, D = sigma^2 I: Eq. 29 is the exact gradient of its paired objective (R normal there).
    sigma2, eps, lam = 0.5, 0.01, 0.002
    T = 0.3 * pictl.rotation(0.4)
    loop = pictl.LinearLoop(T, np.eye(2), sigma2 * np.eye(2))
    rule = learning.eq29(eps=eps, lam=lam)
    cc = crosscheck(loop, rule, starts=3, seed=1)
    assert cc.conclusion == "global optimum", str(cc)
    assert cc.optimum_certified
    # closed form: Sigma* = eps sigma^2 / lam I, K* = n/2 ln(eps/lam) - lam' n Sigma*, lam' = lam/(2 eps sigma^2)
    lam_p = lam / (2 * eps * sigma2)
    k_star = np.log(eps / lam) - lam_p * 2 * (eps * sigma2 / lam)
    assert cc.rule_value == pytest.approx(k_star, abs=1e-7)
    assert cc.casadi is not None and cc.casadi.value == pytest.approx(k_star, abs=1e-5)
    assert cc.cvxpy is not None and cc.cvxpy.value == pytest.approx(k_star, abs=1e-5)
    assert cc.cvxpy.bound == pytest.approx(k_star, abs=1e-5)
    assert cc.sigma_distance is not None and cc.sigma_distance < 1e-5
    assert cc.rrt_distance is not None and cc.rrt_distance < 1e-5
    assert cc.ok


def test_eq29_under_actuated_is_not_stationary_and_below_the_optimum() -> None:
    loop = pictl.paper.under_actuated_loop()  # n = 3, m = 1, D = I
    rule = learning.eq29(eps=0.01, lam=0.002)
    cc = crosscheck(loop, rule, starts=3, seed=0)
    assert cc.fixed_point.converged
    assert cc.conclusion == "not stationary", str(cc)
    assert cc.gradient_norm is not None and cc.gradient_norm > 1e-2
    assert cc.cvxpy is not None and cc.cvxpy.status.value == "optimal"
    assert cc.cvxpy.value is not None and cc.rule_value is not None
    assert cc.cvxpy.value > cc.rule_value + 1e-3
    # CasADi's best, started from the fixed point among others, agrees with the certified optimum
    assert cc.casadi is not None and cc.casadi.value == pytest.approx(cc.cvxpy.value, abs=1e-5)
    table = str(cc)
    assert "not stationary" in table and "cvxpy optimum" in table
    d = json.loads(json.dumps(cc.to_dict()))
    assert d["verdict"] == "not stationary" and d["cvxpy"]["status"] == "optimal"


def test_bad_arguments() -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    rule = learning.eq29(eps=0.01, lam=0.002)
    with pytest.raises(pictl.PictlError, match="backends must name"):
        crosscheck(loop, rule, backends=("gurobi",))
    with pytest.raises(pictl.PictlError, match="tol must be > 0"):
        crosscheck(loop, rule, tol=0.0)
    unstable = pictl.LinearLoop(1.2 * np.eye(2), np.eye(2), np.eye(2))
    with pytest.raises(pictl.UnstableLoopError, match="start from a stable C0"):
        crosscheck(unstable, rule, C0=np.zeros((2, 2)))


def test_parameterized_rule_is_judged_in_its_parameters() -> None:
    # Gradient ascent on (c, phi) of C = c U(phi), anisotropic noise, T = 0 (Sec 4.1): phi -> pi/2.
    # Within the parameterisation the fixed point is a maximum; over all C the optimum is higher.
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.diag([0.5, 1.5]))
    K = pictl.PI() - 0.3 * pictl.StatePower()
    rule = learning.gradient_ascent(K, eps=0.05, parameterization=pictl.Rotation())
    cc = crosscheck(loop, rule, C0=[0.3, 0.1], starts=3)
    assert cc.parameterization == "Rotation()"
    # the rule's stationary point (found directly, however slowly the iteration crawls there)
    assert cc.point is not None and cc.point.theta is not None
    assert cc.point.theta[1] == pytest.approx(np.pi / 2, abs=1e-6)
    assert cc.stability == "attracting"
    assert cc.casadi is not None and cc.casadi.value == pytest.approx(cc.rule_value, abs=1e-7)
    assert cc.cvxpy is not None and cc.cvxpy.value == pytest.approx(-0.34533334, abs=1e-6)
    assert cc.conclusion == "local optimum" and "over Rotation()" in cc.message
    assert cc.rule_value is not None and cc.cvxpy.value - cc.rule_value == pytest.approx(0.0216, abs=1e-3)


def test_parameterized_rule_reaching_the_global_optimum() -> None:
    loop = pictl.LinearLoop(0.4 * pictl.rotation(0.8), np.eye(2), np.eye(2))
    K = pictl.PI() - 0.3 * pictl.StatePower()
    rule = learning.gradient_ascent(K, eps=0.05, parameterization=pictl.Rotation())
    cc = crosscheck(loop, rule, C0=[0.1, 0.0], starts=3)
    assert cc.conclusion == "global optimum", str(cc)
    assert cc.sigma_distance is not None and cc.sigma_distance < 1e-6


@pytest.mark.parametrize("rule", ["eq29", None, 3, pictl.PI()])
def test_crosscheck_rejects_a_rule_that_is_not_a_rule(rule: object) -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    with pytest.raises(pictl.PictlError, match="rule must be a pictl.learning rule"):
        crosscheck(loop, rule)


@pytest.mark.parametrize("backends", [None, 3, "casadi", object()])
def test_crosscheck_rejects_backends_that_are_not_a_sequence(backends: object) -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    with pytest.raises(pictl.PictlError, match="backends must be a sequence"):
        crosscheck(loop, learning.eq29(0.01, 0.002), backends=backends)


# -- verdicts from the rule's own stationary points ------------------------------------------------


def test_a_rule_undefined_on_every_controller_is_reported_without_a_solve() -> None:
    loop = pictl.random_loop(50, 5, seed=3)  # |W T|_2 = 1.398: R R^T >= 1.955 for every C
    cc = crosscheck(loop, learning.eq29(eps=0.01, lam=0.002))
    assert cc.conclusion == "rule undefined on this loop"
    assert cc.cvxpy is None and cc.casadi is None and cc.stationary_points is None
    assert "1.39842" in cc.message and "1.95559" in cc.message and "solve_if_undefined" in cc.message
    assert cc.domain is not None and cc.domain.empty
    assert not cc.conclusion.good
    d = json.loads(json.dumps(cc.to_dict()))
    assert d["verdict"] == "rule undefined on this loop" and d["domain"]["empty"] is True


def test_the_start_is_chosen_inside_the_domain_and_named() -> None:
    loop = pictl.LinearLoop(1.2 * np.eye(2), np.eye(2), np.eye(2))  # C = 0 is unstable
    cc = crosscheck(loop, learning.eq29(eps=0.01, lam=0.002), starts=2)
    assert cc.start.startswith("-V^+ T")
    assert cc.conclusion == "global optimum", str(cc)
    assert cc.stability == "attracting"


def test_a_rule_whose_stationary_point_it_cannot_reach() -> None:
    # Eq. 29 with eps = 0.05 on the under-actuated loop: its stationary point is a saddle of the mean
    # iteration (one eigenvalue -4.28: the steps overshoot); scaled by 2/1.056/5 = 0.379 the rule converges.
    loop = pictl.paper.under_actuated_loop()
    cc = crosscheck(loop, learning.eq29(eps=0.05, lam=0.01), starts=2)
    assert cc.conclusion == "stationary point unstable under the rule", str(cc)
    p = cc.point
    assert p is not None and p.stability == "saddle" and p.unstable_directions == 1
    assert p.eigenvalues[0].real == pytest.approx(-4.2803, abs=1e-3)
    assert p.flow_stable and p.step_limit == pytest.approx(0.3788, abs=1e-3)
    assert cc.classes[cc.primary] == "not stationary"
    assert "saddle of the rule's mean iteration: 1 unstable directions" in cc.message
    # the same rule with eps scaled below the step limit converges to the same point
    slow = crosscheck(loop, learning.eq29(eps=0.05 * 0.3, lam=0.01 * 0.3), starts=2)
    assert slow.stability == "attracting" and slow.fixed_point.converged
    assert slow.conclusion == "not stationary"


class _Drift:
    """A rule-like object whose mean update never vanishes (no stationary point)."""

    name = "drift"
    stochastic = False
    eps = 0.01

    def init(self, C0: object) -> learning.RuleState:
        return learning.RuleState.of(C0)

    def update(self, state: learning.RuleState, obs: object) -> tuple[np.ndarray, learning.RuleState]:
        raise NotImplementedError

    def expected_update(self, loop: pictl.LinearLoop, C: object) -> np.ndarray:
        return np.full((loop.m, loop.n), 1e-3)

    def expected_step(self, loop: pictl.LinearLoop, state: learning.RuleState) -> tuple[np.ndarray, learning.RuleState]:
        dC = self.expected_update(loop, state.C)
        return dC, state.advance(state.C + dC)

    def paired_objective(self, loop: pictl.LinearLoop) -> pictl.Objective:
        return pictl.PI() - 0.1 * pictl.StatePower()


def test_no_stationary_point_carries_its_evidence() -> None:
    loop = pictl.LinearLoop(0.3 * np.eye(2), np.eye(2), np.eye(2))
    cc = crosscheck(loop, _Drift(), starts=2, random_starts=1)
    assert cc.conclusion == "no stationary point found", str(cc)
    assert cc.stationary_points is not None and len(cc.stationary_points) == 0
    assert "least |F| 0.002" in cc.message  # |F|_F = 1e-3 sqrt(4) at every start


def test_a_time_limit_names_what_did_not_finish() -> None:
    loop = pictl.paper.under_actuated_loop()
    cc = crosscheck(loop, learning.eq29(eps=0.01, lam=0.002), time_limit=1e-4)
    assert cc.conclusion == "not converged" and not cc.complete
    assert "did not finish" in cc.message and "the cvxpy solve" in cc.message
    assert cc.fixed_point.reason in ("time limit", "converged", "steps")


def test_a_stationary_point_that_is_not_a_maximum() -> None:
    # Eq. 29 ascends K; judged against -K its attracting fixed point is a minimum (no backend poses -K).
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    rule = learning.eq29(0.01, 0.002)
    cc = crosscheck(loop, rule, -1.0 * rule.paired_objective(loop), starts=2)
    assert cc.conclusion == "stationary but not optimal", str(cc)
    assert cc.verdict is not None and cc.verdict.kind == "minimum"
    assert cc.cvxpy is not None and cc.cvxpy.status == "not_supported"
    assert cc.casadi is not None and cc.casadi.status == "not_supported"
    # C = 0 is itself a (repelling) root: the iteration sits there, the verdict is about the attracting one
    assert "at stationary point 1 (repelling), not at point 0" in cc.message
    assert "confirmed by" in cc.message and "observed rate 0.599999" in cc.message


def test_the_json_carries_every_stationary_point() -> None:
    loop = pictl.paper.under_actuated_loop()
    cc = crosscheck(loop, learning.eq29(eps=0.01, lam=0.002), starts=2)
    d = json.loads(json.dumps(cc.to_dict()))
    pts = d["stationary_points"]
    assert len(pts) == len(cc.stationary_points or ()) >= 3
    assert {p["stability"] for p in pts} >= {"attracting", "saddle"}
    assert all(len(p["leading_eigenvalues"][0]) == 2 for p in pts)
    assert d["stability"] == "attracting" and set(d["timings"]) >= {"iteration", "backends", "root finding"}
    assert "point 0 <-" in str(cc)


def test_bad_starts_are_named() -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    with pytest.raises(pictl.NonFiniteError, match="C0"):
        crosscheck(loop, learning.eq29(0.01, 0.002), C0=np.array([[np.nan, 0.0], [0.0, 0.0]]))
    par_rule = learning.gradient_ascent(pictl.PI() - 0.3 * pictl.StatePower(), 0.05, pictl.Rotation())
    with pytest.raises(pictl.PictlError, match="theta|parameters|C0"):
        crosscheck(loop, par_rule, C0=[0.3, 0.1, 0.2])
    with pytest.raises(pictl.InvalidParameterError, match="time_limit"):
        crosscheck(loop, learning.eq29(0.01, 0.002), time_limit=0.0)
    with pytest.raises(pictl.RuleDomainError, match="C0 lies outside the domain of eq29"):
        crosscheck(loop, learning.eq29(0.01, 0.002), C0=np.array([[0.9, 0.5], [0.0, 0.0]]))


def test_a_crosscheck_shows_itself() -> None:
    loop = pictl.paper.under_actuated_loop()
    cc = crosscheck(loop, learning.eq29(eps=0.01, lam=0.002), starts=2)
    r = repr(cc)
    assert r.startswith("CrossCheck(rule=eq29, conclusion=not stationary, stability=attracting, value=0.703941")
    assert "certified=yes" in r
    html = cc._repr_html_()
    assert "CrossCheck of eq29: not stationary" in html and "stationary points of the rule" in html
    assert "0.954619" in html and "saddle" in html
    sp = cc.stationary_points
    assert sp is not None and repr(sp).startswith(f"StationaryPoints(points={len(sp)}")
    assert repr(sp[0]).startswith("RuleStationaryPoint(stability=attracting, rate=0.954619, unstable=0")


def test_the_plot_draws_the_rules_path_the_optimum_and_the_stationary_points() -> None:
    from matplotlib.figure import Figure

    loop = pictl.paper.under_actuated_loop()
    rule = learning.eq29(eps=0.01, lam=0.002)
    cc = crosscheck(loop, rule, starts=2)
    ax = Figure().subplots()
    assert cc.plot(ax=ax) is ax
    sp = cc.stationary_points
    assert sp is not None
    lines = ax.lines
    assert len(lines) == 2 + min(5, len(sp))  # the path, the optimum, the points
    t, K = lines[0].get_data()
    assert t[0] == 0 and K[0] == pytest.approx(rule.paired_objective(loop).value(loop, np.zeros((1, 3))), rel=1e-12)
    assert K[-1] == pytest.approx(cc.rule_value, rel=1e-6)  # the path ends at the attracting point
    assert lines[1].get_ydata()[0] == pytest.approx(cc.optimum_value, rel=1e-12)
    assert [ln.get_ydata()[0] for ln in lines[2:]] == pytest.approx([p.value for p in sp.points[:5]], rel=1e-12)
    assert ax.get_xscale() == "symlog" and len(ax.figure.axes) == 2  # the Sigma distance on a twin axis


def test_crosscheck_refuses_a_value_that_is_no_parameterisation() -> None:
    loop = pictl.random_loop(3, 2, seed=0, spectral_radius=0.5)
    with pytest.raises(pictl.InvalidParameterError, match="parameterization must be a parameterisation"):
        crosscheck(loop, learning.eq29(0.01, 0.002), parameterization="x")  # type: ignore[arg-type]


def test_solve_if_undefined_must_be_a_bool() -> None:
    loop = pictl.random_loop(3, 2, seed=0, spectral_radius=0.5)
    with pytest.raises(pictl.InvalidParameterError, match="solve_if_undefined must be True or False"):
        crosscheck(loop, learning.eq29(0.01, 0.002), solve_if_undefined="no")  # type: ignore[arg-type]


def test_the_plot_checks_its_arguments() -> None:
    loop = pictl.paper.under_actuated_loop()
    cc = crosscheck(loop, learning.eq29(eps=0.01, lam=0.002), starts=1)
    for kw, match in (({"steps": "x"}, "steps must be"), ({"points": "x"}, "points must be"),
                      ({"ax": "x"}, "ax must be a matplotlib Axes")):
        with pytest.raises(pictl.InvalidParameterError, match=match):
            cc.plot(**kw)  # type: ignore[arg-type]
