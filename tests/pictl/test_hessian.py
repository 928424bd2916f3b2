"""Exact Hessian-vector products (pictl.hessian): against finite differences of the exact gradient."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import random_spd

import pictl
from pictl.hessian import HessianAtPoint
from pictl.sylvester import LEAF

TERMS = [
    pictl.PI(),
    pictl.PI(2),
    pictl.PI(3),
    pictl.PI(4),
    pictl.StatePower(),
    pictl.MotorPower(),
    pictl.WeightDecay(),
    pictl.PI() - 0.1 * pictl.StatePower(),
    pictl.PI(2) - 0.05 * pictl.MotorPower() - 0.2 * pictl.WeightDecay() + 0.5 * pictl.PI(),
]


def loop_and_controller(seed: int, n: int, m: int) -> tuple[pictl.LinearLoop, np.ndarray]:
    """A seeded random loop with anisotropic motor noise and a controller with rho(R) < 0.8."""
    base = pictl.random_loop(n, m, seed=seed, spectral_radius=0.5)
    rng = np.random.default_rng([seed, 2])
    loop = pictl.LinearLoop(base.T, base.V, base.sensor_noise, random_spd(rng, m, spread=1.0))
    C = 0.3 * rng.standard_normal((m, n)) / np.sqrt(n)
    while pictl.spectral_radius(loop.closed_loop(C)) > 0.8:
        C *= 0.8
    return loop, C


def taylor_slope(K: pictl.Objective, loop: pictl.LinearLoop, C: np.ndarray, E: np.ndarray, hv: np.ndarray) -> float:
    """Log-log slope of |g(C + t E) - g(C) - t H E| over t = 1e-2 .. 1e-3 (2 for a correct product)."""
    g0 = K.gradient(loop, C)
    ts = np.array([1e-2, 3e-3, 1e-3])
    rem = [float(np.linalg.norm(K.gradient(loop, C + t * E) - g0 - t * hv)) for t in ts]
    return float(np.polyfit(np.log(ts), np.log(rem), 1)[0])


@pytest.mark.parametrize("shape", [(4, 2), (6, 6), (7, 1)])
@pytest.mark.parametrize("K", TERMS, ids=repr)
def test_product_matches_finite_differences_of_the_gradient(K: pictl.Objective, shape: tuple[int, int]) -> None:
    n, m = shape
    loop, C = loop_and_controller(n + 10 * m, n, m)
    rng = np.random.default_rng([n, m, 3])
    E = rng.standard_normal((m, n))
    E /= np.linalg.norm(E)
    hv = K.hessian_vector_product(loop, C, E)
    h = 1e-5
    fd = (K.gradient(loop, C + h * E) - K.gradient(loop, C - h * E)) / (2 * h)
    assert np.linalg.norm(hv - fd) <= 1e-7 * max(float(np.linalg.norm(fd)), 1.0)
    if not isinstance(K, pictl.WeightDecay):  # Tr C^T C is quadratic: its remainder is round-off
        assert taylor_slope(K, loop, C, E, hv) == pytest.approx(2.0, abs=0.1)


@pytest.mark.parametrize("K", [pictl.PI(), pictl.PI(3) - 0.1 * pictl.MotorPower()], ids=repr)
def test_product_is_symmetric_and_linear(K: pictl.Objective) -> None:
    loop, C = loop_and_controller(5, 5, 2)
    hess = K.hessian_at(loop, C)
    rng = np.random.default_rng(11)
    E, F = rng.standard_normal((2, 2, 5))
    hE, hF = hess.product(E), hess.product(F)
    assert float(np.sum(F * hE)) == pytest.approx(float(np.sum(E * hF)), rel=1e-10)
    np.testing.assert_allclose(hess.product(2.0 * E - F), 2.0 * hE - hF, rtol=1e-10, atol=1e-12)
    assert hess.products == 3
    v, g = K.value_and_gradient(loop, C)
    assert hess.value == pytest.approx(v, rel=1e-14)
    np.testing.assert_allclose(hess.gradient, g, rtol=1e-13, atol=1e-14)


def test_product_on_the_blocked_route() -> None:
    # n > LEAF: the Stein solves go through the recursive blocked Sylvester scheme
    n, m = LEAF + 6, 3
    loop, C = loop_and_controller(1, n, m)
    K = pictl.PI(2) - 0.1 * pictl.StatePower()
    E = np.random.default_rng(4).standard_normal((m, n)) / np.sqrt(n * m)
    hv = K.hessian_vector_product(loop, C, E)
    h = 1e-5
    fd = (K.gradient(loop, C + h * E) - K.gradient(loop, C - h * E)) / (2 * h)
    assert np.linalg.norm(hv - fd) <= 1e-7 * float(np.linalg.norm(fd))


def test_rotation_hessian_closed_form() -> None:
    # PI of c U(phi) with T = 0, D = I is -ln(1 - c^2): d2/dc2 = 2 (1 + c^2) / (1 - c^2)^2, nothing in phi
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    c = 0.6
    rot = pictl.Rotation()
    hc = pictl.PI().parameter_hessian_vector_product(loop, rot, [c, 1.1], [1.0, 0.0])
    hp = pictl.PI().parameter_hessian_vector_product(loop, rot, [c, 1.1], [0.0, 1.0])
    np.testing.assert_allclose(hc, [2 * (1 + c * c) / (1 - c * c) ** 2, 0.0], atol=1e-11)
    np.testing.assert_allclose(hp, [0.0, 0.0], atol=1e-11)


def test_parameter_product_matches_finite_differences() -> None:
    loop = pictl.LinearLoop(np.array([[0.1, 0.2], [-0.3, 0.05]]), np.eye(2), pictl.cases.oscillator_noise(0.4))
    rot = pictl.Rotation()
    K = pictl.PI(2) - 0.1 * pictl.StatePower() - 0.05 * pictl.MotorPower()
    theta, v = np.array([0.5, 0.7]), np.array([0.3, -0.8])
    hv = K.parameter_hessian_vector_product(loop, rot, theta, v)
    h = 1e-5
    up, down = K.parameter_gradient(loop, rot, theta + h * v)[1], K.parameter_gradient(loop, rot, theta - h * v)[1]
    fd = (up - down) / (2 * h)
    np.testing.assert_allclose(hv, fd, rtol=1e-7, atol=1e-9)
    loop2, C = loop_and_controller(3, 3, 2)
    full = pictl.FullMatrix(2, 3)
    d = np.arange(6.0) / 6.0
    np.testing.assert_allclose(K.parameter_hessian_vector_product(loop2, full, C.ravel(), d),
                               K.hessian_vector_product(loop2, C, d.reshape(2, 3)).ravel(), rtol=1e-13)


def test_errors_are_typed() -> None:
    loop, C = loop_and_controller(2, 3, 1)
    K = pictl.PI()
    with pytest.raises(pictl.ShapeError, match="dC"):
        K.hessian_vector_product(loop, C, np.ones((2, 3)))
    with pytest.raises(pictl.UnstableLoopError):
        K.hessian_vector_product(loop, C + 100.0, np.ones((1, 3)))

    class NoSecond:  # a parameterisation without jacobian_derivative
        names = ("a",)

        def check_params(self, theta: object) -> np.ndarray:
            return np.atleast_1d(np.asarray(theta, dtype=float))

        def matrix(self, theta: object) -> np.ndarray:
            return self.check_params(theta)[0] * np.ones((1, 3))

        def jacobian(self, theta: object) -> np.ndarray:
            return np.ones((1, 1, 3))

    with pytest.raises(pictl.InvalidParameterError, match="controller"):
        K.parameter_hessian_vector_product(loop, NoSecond(), [0.01], [1.0])
    with pytest.raises(pictl.ShapeError, match="dtheta"):
        K.parameter_hessian_vector_product(loop, pictl.FullMatrix(1, 3),
                                           C.ravel(), [1.0])


def test_a_term_without_second_derivatives_says_so() -> None:
    class Plain(pictl.Term):
        def _term(self, ev, need_grad):  # type: ignore[no-untyped-def]
            return 0.0, None, None, None

    loop, C = loop_and_controller(2, 3, 1)
    with pytest.raises(pictl.InvalidParameterError, match="second derivatives"):
        HessianAtPoint(Plain() + pictl.PI(), pictl.evaluate(loop, C))


def test_parameter_derivatives_check_the_controller_and_direction() -> None:
    """A string controller gave AttributeError, a string or complex dtheta numpy's errors."""
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    K = pictl.PI()
    with pytest.raises(pictl.InvalidParameterError, match="controller must be a parameterisation of the controller"):
        K.parameter_gradient(loop, "rot", [0.1, 0.2])  # type: ignore[arg-type]
    with pytest.raises(pictl.InvalidParameterError, match="controller must be a parameterisation"):
        K.parameter_hessian_vector_product(loop, 3, [0.1, 0.2], [1.0, 0.0])  # type: ignore[arg-type]
    for bad in ("ab", [1j, 0.0]):
        with pytest.raises(pictl.ShapeError, match="dtheta must be"):
            K.parameter_hessian_vector_product(loop, pictl.Rotation(), [0.1, 0.2], bad)  # type: ignore[arg-type]
