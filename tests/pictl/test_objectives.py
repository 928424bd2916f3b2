"""Objectives (Eq. 16, 28, 32, 36): values, algebra, exact adjoint gradients."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from helpers import random_spd
from hypothesis import given, settings
from hypothesis import strategies as st

import pictl
from pictl.sylvester import LEAF


def random_loop(seed: int, n: int, m: int, rho: float = 0.7) -> tuple[pictl.LinearLoop, np.ndarray]:
    """:func:`pictl.random_loop` (rho(T) = 0.5) with anisotropic motor noise, and a controller with rho(R) <= rho."""
    base = pictl.random_loop(n, m, seed=seed, spectral_radius=0.5)
    rng = np.random.default_rng([seed, 1])
    loop = pictl.LinearLoop(base.T, base.V, base.sensor_noise, random_spd(rng, m, spread=1.0))
    C = 0.3 * rng.standard_normal((m, n)) / np.sqrt(n)
    r = pictl.spectral_radius(loop.closed_loop(C))
    if r > rho:  # shrink towards C = 0 (where rho(R) = 0.5) until inside
        for _ in range(60):
            C *= 0.8
            if pictl.spectral_radius(loop.closed_loop(C)) <= rho:
                break
    return loop, C


OBJECTIVES = [
    pictl.PI(),
    pictl.PI(2),
    pictl.PI(3),
    pictl.StatePower(),
    pictl.MotorPower(),
    pictl.WeightDecay(),
    pictl.PI() - 0.1 * pictl.StatePower(),
    pictl.PI(2) - 0.05 * pictl.MotorPower() - 0.2 * pictl.WeightDecay() + 0.5 * pictl.PI(),
]


# -- values ---------------------------------------------------------------------------


def test_values_match_their_definitions() -> None:
    loop, C = random_loop(0, 4, 2)
    R = loop.closed_loop(C)
    D = loop.noise_covariance
    Sigma = sla.solve_discrete_lyapunov(R, D)
    assert pictl.PI().value(loop, C) == pytest.approx(pictl.predictive_information(R, D), rel=1e-11)
    assert pictl.PI(3).value(loop, C) == pytest.approx(pictl.predictive_information(R, D, 3), rel=1e-10)
    assert pictl.StatePower().value(loop, C) == pytest.approx(np.trace(Sigma), rel=1e-11)
    motor = np.trace(C @ Sigma @ C.T) + np.trace(loop.motor_noise)
    assert pictl.MotorPower().value(loop, C) == pytest.approx(motor, rel=1e-11)
    assert pictl.WeightDecay().value(loop, C) == pytest.approx(np.sum(C * C), rel=1e-14)
    K = pictl.PI() - 0.1 * pictl.StatePower() + 2 * pictl.WeightDecay()
    expected = pictl.predictive_information(R, D) - 0.1 * np.trace(Sigma) + 2 * np.sum(C * C)
    assert K.value(loop, C) == pytest.approx(expected, rel=1e-11)


def test_motor_power_by_simulation_identity() -> None:
    # E|a|^2 with a = C s + kappa: Tr(C Sigma C^T) + Tr Sk; at C = 0 only the motor noise remains
    loop, _ = random_loop(1, 3, 2)
    assert pictl.MotorPower().value(loop, np.zeros((2, 3))) == pytest.approx(np.trace(loop.motor_noise))


def test_value_and_gradient_agree_with_separate_calls() -> None:
    loop, C = random_loop(2, 5, 2)
    K = pictl.PI(2) - 0.3 * pictl.StatePower() + 0.1 * pictl.MotorPower()
    v, g = K.value_and_gradient(loop, C)
    assert v == K.value(loop, C)
    np.testing.assert_array_equal(g, K.gradient(loop, C))
    assert g.shape == (2, 5)


# -- algebra ----------------------------------------------------------------------------


def test_combination_algebra() -> None:
    K = pictl.PI() - 0.1 * pictl.StatePower()
    assert isinstance(K, pictl.Combination)
    assert K.terms == ((1.0, pictl.PI()), (-0.1, pictl.StatePower()))
    assert K.weights().state == -0.1 and K.weights().motor == 0.0
    merged = pictl.PI() + pictl.PI() + 2 * pictl.PI(2)
    assert merged.terms == ((2.0, pictl.PI()), (2.0, pictl.PI(2)))
    assert (pictl.PI() - pictl.PI()).terms == ()
    assert (-K).terms == ((-1.0, pictl.PI()), (0.1, pictl.StatePower()))
    assert (K / 2).terms == ((0.5, pictl.PI()), (-0.05, pictl.StatePower()))
    assert pictl.PI(2) == pictl.PI(2) and pictl.PI(1) != pictl.PI(2)
    assert hash(pictl.StatePower()) == hash(pictl.StatePower())
    assert repr(K) == "PI() - 0.1 * StatePower()"
    assert repr(pictl.PI(3) + 2 * pictl.WeightDecay()) == "PI(tau=3) + 2 * WeightDecay()"


def test_empty_combination_is_zero() -> None:
    loop, C = random_loop(3, 3, 1)
    K = pictl.StatePower() - pictl.StatePower()
    v, g = K.value_and_gradient(loop, C)
    assert v == 0.0
    np.testing.assert_array_equal(g, np.zeros_like(C))


def test_budget() -> None:
    loop, C = random_loop(4, 3, 2)
    b = pictl.StatePower() <= 50.0
    assert isinstance(b, pictl.Budget)
    assert b.limit == 50.0 and b.term == pictl.StatePower()
    assert b.slack(loop, C) == pytest.approx(50.0 - pictl.StatePower().value(loop, C))
    assert repr(b) == "StatePower() <= 50"


# -- gradients ------------------------------------------------------------------------------


@settings(max_examples=100)
@given(
    seed=st.integers(0, 2**31 - 1),
    nm=st.sampled_from([(2, 1), (3, 1), (3, 2), (4, 2), (5, 3), (6, 2)]),
    k=st.integers(0, len(OBJECTIVES) - 1),
)
def test_gradient_matches_finite_differences_under_actuated(seed: int, nm: tuple[int, int], k: int) -> None:
    n, m = nm  # m < n: under-actuated; noises anisotropic
    loop, C = random_loop(seed, n, m)
    K = OBJECTIVES[k]
    check = pictl.check_gradient(K, loop, C, seed=seed)
    assert check.rel_error < 1e-6
    # 2 for a correct gradient (a wrong one gives 1); up to 3 when the curvature along the
    # random direction happens to be small compared with the third derivative
    assert 1.85 < check.taylor_slope < 3.1
    assert check.ok


@pytest.mark.parametrize("K", OBJECTIVES, ids=repr)
def test_gradient_fully_and_over_actuated(K: pictl.Objective) -> None:
    for seed, (n, m) in enumerate([(2, 2), (3, 4)]):
        loop, C = random_loop(100 + seed, n, m)
        g = K.gradient(loop, C)
        np.testing.assert_allclose(g, pictl.finite_difference_gradient(K, loop, C), rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("n, m", [(LEAF + 6, 20), (LEAF + 6, LEAF + 6)])
def test_directional_derivative_at_larger_n(n: int, m: int) -> None:
    # n > LEAF runs the blocked Lyapunov recursion in both the forward and the adjoint solve
    loop, C = random_loop(n + m, n, m, rho=0.9)
    H = np.random.default_rng(5).standard_normal(C.shape)
    H /= np.linalg.norm(H)
    for K in (pictl.PI() - 0.01 * pictl.StatePower(), pictl.PI(2) - 0.01 * pictl.MotorPower()):
        g = K.gradient(loop, C)
        h = 1e-5
        fd = (K.value(loop, C + h * H) - K.value(loop, C - h * H)) / (2 * h)
        assert float(np.sum(g * H)) == pytest.approx(fd, rel=1e-6)


def test_exact_gradient_equals_eq20_gradient_only_for_normal_r() -> None:
    # full actuation V = I, T = 0, D = s2 I: R = C. For normal R the exact dI/dR = P R Sigma with
    # P = I/s2 reduces to the gradient of Eq. 20, (I - R R^T)^{-1} R (the paper's rules rely on this).
    s2 = 0.5
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), s2 * np.eye(2))
    for C, normal in ((0.8 * pictl.rotation(0.6), True), (np.array([[0.5, 0.8], [0.0, 0.3]]), False)):
        eq20 = np.linalg.solve(np.eye(2) - C @ C.T, C)
        g = pictl.PI().gradient(loop, C)
        assert np.allclose(g, eq20, rtol=1e-10) is normal
        np.testing.assert_allclose(g, pictl.finite_difference_gradient(pictl.PI(), loop, C), rtol=1e-7)


def test_adjoint_formula_for_pi() -> None:
    # dI1/dR = P R Sigma with P = R^T P R + Sigma^{-1} (notes), checked with scipy's solver
    loop, C = random_loop(7, 4, 4)
    R = loop.closed_loop(C)
    Sigma = sla.solve_discrete_lyapunov(R, loop.noise_covariance)
    P = sla.solve_discrete_lyapunov(R.T, np.linalg.inv(Sigma))
    expected = loop.V.T @ (P @ R @ Sigma)
    np.testing.assert_allclose(pictl.PI().gradient(loop, C), expected, rtol=1e-9, atol=1e-12)
    Q = sla.solve_discrete_lyapunov(R.T, np.eye(4))
    np.testing.assert_allclose(pictl.StatePower().gradient(loop, C), loop.V.T @ (2 * Q @ R @ Sigma), rtol=1e-9)


# -- parameterised controllers ------------------------------------------------------------


@given(c=st.floats(0.05, 0.9), phi=st.floats(-np.pi, np.pi), m=st.floats(-0.8, 0.8))
def test_parameter_gradient_rotation(c: float, phi: float, m: float) -> None:
    # the paper's C = c U(phi) on a random world with oscillator noise (Sec 4.1)
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), pictl.cases.oscillator_noise(m))
    rot = pictl.Rotation()
    K = pictl.PI() - 0.1 * pictl.StatePower()
    theta = np.array([c, phi])
    val, g = K.parameter_gradient(loop, rot, theta)
    assert val == pytest.approx(K.value(loop, rot.matrix(theta)))
    h = 1e-6
    fd = [
        (K.value(loop, rot.matrix(theta + h * e)) - K.value(loop, rot.matrix(theta - h * e))) / (2 * h)
        for e in np.eye(2)
    ]
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-8)


def test_parameter_gradient_rotation_closed_form() -> None:
    # PI of c U(phi) with D = I is -ln(1 - c^2): d/dc = 2c/(1 - c^2), d/dphi = 0
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    _, g = pictl.PI().parameter_gradient(loop, pictl.Rotation(), [0.6, 1.1])
    np.testing.assert_allclose(g, [2 * 0.6 / (1 - 0.36), 0.0], atol=1e-12)


def test_parameter_gradient_full_matrix_is_flattened_gradient() -> None:
    loop, C = random_loop(9, 3, 2)
    K = pictl.PI() - 0.2 * pictl.MotorPower()
    val, g = K.parameter_gradient(loop, pictl.FullMatrix(2, 3), C.ravel())
    assert val == pytest.approx(K.value(loop, C))
    np.testing.assert_allclose(g, K.gradient(loop, C).ravel(), rtol=1e-14)


# -- fuzz review ---------------------------------------------------------------------------


@pytest.mark.parametrize("terms", [None, 3.0, "ab", ((1.0,),), ((1.0, "PI"),), [[1.0, pictl.PI(), 2]]])
def test_combination_rejects_malformed_terms(terms) -> None:
    with pytest.raises(pictl.InvalidParameterError, match="Combination needs"):
        pictl.Combination(terms)


@pytest.mark.parametrize("term, limit", [(float("nan"), 1.0), ("x", 1.0), (pictl.StatePower(), float("nan")),
                                         (pictl.StatePower(), float("inf")), (pictl.StatePower(), -1.0)])
def test_budget_constructor_checks_term_and_limit(term, limit) -> None:
    with pytest.raises(pictl.InvalidParameterError, match="budget"):
        pictl.Budget(term, limit)
    assert pictl.Budget(pictl.StatePower(), 2).limit == 2.0
