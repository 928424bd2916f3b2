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
    assert cc.fixed_point.theta is not None and cc.fixed_point.theta[1] == pytest.approx(np.pi / 2, abs=1e-6)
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
