"""Huge and tiny weights and budgets (solvers/_scaling.py and the front door)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import pictl
import solvers
from solvers._front import certified_or_demoted
from solvers._result import Result, Status


def loop2() -> pictl.LinearLoop:
    return pictl.LinearLoop(np.diag([0.6, -0.2]), [[1.0], [0.3]], np.diag([1.0, 2.0]))


@pytest.mark.parametrize("k", [1e-250, 1e-9, 1e9, 1e150, 1e250])
def test_uniformly_scaled_weights_give_the_same_controller(k: float) -> None:
    loop = loop2()
    base = solvers.maximize(loop, pictl.PI() - 0.2 * pictl.StatePower(), backend="cvxpy")
    big = solvers.maximize(loop, k * pictl.PI() - (0.2 * k) * pictl.StatePower(), backend="cvxpy")
    assert base.status is Status.OPTIMAL and big.status is Status.OPTIMAL
    np.testing.assert_allclose(big.C, base.C, atol=1e-6)
    assert big.value == pytest.approx(k * base.value, rel=1e-6)
    assert big.bound is not None and math.isfinite(big.bound) and big.bound >= big.value * (1 - 1e-9) - 1e-12


@pytest.mark.parametrize(
    ("objective", "constraints", "match"),
    [
        (1e150 * pictl.PI() - 3.0 * pictl.StatePower(), [], "StatePower penalty"),
        (pictl.PI() - 1e-30 * pictl.StatePower(), [], "StatePower penalty"),
        (pictl.PI(), [pictl.StatePower() <= 1e40], "budget StatePower"),
        (pictl.PI(), [pictl.MotorPower() <= 1e30], "budget MotorPower"),
        (pictl.PI() - 1e-40 * pictl.MotorPower(), [pictl.StatePower() <= 10.0], "MotorPower penalty"),
    ],
)
@pytest.mark.parametrize("backend", ["cvxpy", "casadi"])
def test_unresolvable_ranges_are_refused_before_solving(objective, constraints, match, backend) -> None:
    with pytest.raises(pictl.InvalidParameterError, match=match):
        solvers.maximize(loop2(), objective, backend=backend, constraints=constraints)


@pytest.mark.parametrize("lam", [1e4, 1e7, 1e10])
def test_huge_penalty_is_certified_with_a_finite_bound(lam: float) -> None:
    loop = loop2()
    r = solvers.maximize(loop, pictl.PI() - lam * pictl.StatePower(), backend="cvxpy")
    assert r.status in (Status.OPTIMAL, Status.OPTIMAL_INACCURATE)
    assert r.bound is not None and math.isfinite(r.bound)
    # the penalty dominates: Tr Sigma >= Tr D bounds the value, and the same problem posed with
    # weights of order one (PI / lam - StatePower) has the same maximiser
    assert r.value < -lam * np.trace(loop.noise_covariance) + 5.0
    small = solvers.maximize(loop, (1.0 / lam) * pictl.PI() - pictl.StatePower(), backend="cvxpy")
    assert r.value == pytest.approx(lam * small.value, rel=1e-7)
    assert abs(r.bound - r.value) <= 1e-6 * (1 + abs(r.value))


def test_optimal_without_a_finite_bound_is_demoted() -> None:
    for bound in (None, math.inf, math.nan):
        r = certified_or_demoted(Result(Status.OPTIMAL, "solver said so", "cvxpy", value=1.0, bound=bound))
        assert r.status is Status.LOCAL_OPTIMUM and "no finite bound" in r.message
    ok = Result(Status.OPTIMAL, "certified", "cvxpy", value=1.0, bound=1.0)
    assert certified_or_demoted(ok) is ok


@pytest.mark.parametrize("backend", ["cvxpy", "casadi"])
@pytest.mark.parametrize("term", [pictl.StatePower(), pictl.MotorPower()])
def test_a_budget_below_the_least_power_is_infeasible(backend: str, term: pictl.Term) -> None:
    loop = pictl.random_loop(6, 2, seed=23, spectral_radius=1.2)  # unstable world: motor power is needed too
    floor, C = pictl.least_power(loop, term)
    assert term.value(loop, C) == pytest.approx(floor, rel=1e-12)
    res = solvers.maximize(loop, pictl.PI(), backend=backend, constraints=[term <= 0.9 * floor])
    assert res.status is Status.INFEASIBLE and "least value" in res.message
    ok = solvers.maximize(loop, pictl.PI(), backend=backend, constraints=[term <= 1.5 * floor])
    assert ok.ok and term.value(loop, ok.C) <= 1.5 * floor * (1 + 1e-6)
