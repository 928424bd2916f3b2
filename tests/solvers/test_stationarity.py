"""The front door's first-order check of every ``local_optimum`` over C (solvers/_stationarity.py)."""

from __future__ import annotations

import numpy as np
import pytest

import pictl
import solvers
from solvers import Result, Status
from solvers._stationarity import kkt_residual, stationary_or_polished


def _loop() -> pictl.LinearLoop:
    return pictl.random_loop(4, 2, seed=28, spectral_radius=0.9)


def test_kkt_residual_is_the_gradient_without_active_budgets() -> None:
    loop = _loop()
    K = pictl.PI() - 0.1 * pictl.StatePower()
    C = np.zeros((2, 4))
    g = K.gradient(loop, C)
    assert kkt_residual(loop, K, (), C) == float(np.max(np.abs(g)))
    assert kkt_residual(loop, K, (pictl.StatePower() <= 1e6,), C) == float(np.max(np.abs(g)))  # inactive


def test_kkt_residual_vanishes_at_a_budgeted_optimum() -> None:
    """At the certified optimum of PI() under a binding state budget the gradient of PI is a
    nonnegative multiple of the budget's: the residual is at rounding, the multiplier positive."""
    loop = _loop()
    free = solvers.maximize(loop, pictl.PI() - 0.1 * pictl.StatePower(), "cvxpy")
    budget = pictl.StatePower() <= pictl.StatePower().value(loop, free.C)
    r = solvers.maximize(loop, pictl.PI(), "cvxpy", constraints=[budget])
    assert r.status is Status.OPTIMAL, r.message
    g = np.max(np.abs(pictl.PI().gradient(loop, r.C)))
    assert g > 1e-2  # the budget binds
    assert kkt_residual(loop, pictl.PI(), (budget,), np.asarray(r.C)) <= 1e-6 * g


def test_a_relaxation_candidate_that_is_not_stationary_is_polished_or_failed() -> None:
    """A review found the LMI relaxation's candidate returned as a local optimum with a gradient of
    11.06 (a step of 1e-3 along it gained 0.406)."""
    loop = _loop()
    K = pictl.PI() - 0.01 * pictl.StatePower() - 0.1 * pictl.MotorPower()
    raw = solvers.maximize(loop, K, "cvxpy", relaxation="lmi", polish=False)
    assert raw.status is Status.FAILED and raw.C is not None
    assert "do not hold at the returned controller: KKT residual 11.1" in raw.message, raw.message
    r = solvers.maximize(loop, K, "cvxpy", relaxation="lmi")  # the route's own polish closes the gap
    assert r.status is Status.OPTIMAL and r.route == "lmi+clarabel+cspace", r.message
    assert r.value == pytest.approx(4.735598597805, rel=1e-9) and r.value > raw.value
    assert kkt_residual(loop, K, (), np.asarray(r.C)) <= 1e-6 * (1 + abs(r.value))
    # the front door's own polish, from the unpolished candidate, reaches the same point (a local
    # optimum: the relaxation's bound 5.744 does not close there, only the route's new dual point does)
    claimed = Result(Status.LOCAL_OPTIMUM, "a candidate", "cvxpy", value=raw.value, route="lmi+clarabel", C=raw.C,
                     bound=raw.bound)
    again = stationary_or_polished(loop, K, (), claimed, object())
    assert again.status is Status.LOCAL_OPTIMUM and again.route == "lmi+clarabel+cspace", again.message
    assert again.value == pytest.approx(r.value, rel=1e-9)


def test_ipopt_on_the_lifted_program_is_checked_over_c() -> None:
    """IPOPT's KKT test holds on the lifted program, not always over C (a review: gradient 0.0624 at
    an anisotropic-noise loop's answer); the answer is polished over C."""
    rng = np.random.default_rng(1000003 * 1485 + 17)  # the review's draws, in its order
    rng.choice(9, p=np.array([6, 6, 5, 4, 3, 2, 2, 1, 1]) / 30)
    rng.integers(1, 9)
    rng.uniform()
    rng.choice(5, p=[0.35, 0.15, 0.15, 0.15, 0.2])
    rng.integers(0, 2**31)
    base = pictl.random_loop(8, 6, seed=1562870698, spectral_radius=0.9341746775207866)
    Q, _ = np.linalg.qr(rng.standard_normal((8, 8)))
    Sr = Q @ np.diag(10 ** rng.uniform(-3, 1, 8)) @ Q.T
    loop = pictl.LinearLoop(base.T, base.V, 0.5 * (Sr + Sr.T))
    K = pictl.PI(2) - 0.03078284640256089 * pictl.StatePower()
    r = solvers.maximize(loop, K, "casadi", starts=2, seed=386, method="lifted")
    assert r.status is Status.LOCAL_OPTIMUM and r.route == "ipopt+cspace", r.message
    assert "KKT residual 0.0624" in r.message and r.value == pytest.approx(11.431669694063, rel=1e-9)
    assert kkt_residual(loop, K, (), np.asarray(r.C)) <= 1e-6 * (1 + abs(r.value))


def test_parameterised_answers_are_left_to_their_backend() -> None:
    """Over theta the conditions are those of theta: a rotation's optimum need not be stationary in C."""
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    K = pictl.PI() - 0.1 * pictl.StatePower()
    C = 0.3 * pictl.rotation(0.4)
    claimed = Result(Status.LOCAL_OPTIMUM, "over theta", "casadi", value=float(K.value(loop, C)), route="ipopt", C=C)

    class Options:
        parameterization = pictl.Rotation()

    assert stationary_or_polished(loop, K, (), claimed, Options()) is claimed
    assert stationary_or_polished(loop, K, (), claimed, object()).route == "ipopt+cspace"
