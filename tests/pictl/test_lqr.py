"""pictl.lqr_controller against control.dlqr, in pictl's sign convention C = -K."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg as sla

import pictl


def test_matches_dlqr_with_sign_flipped() -> None:
    loop = pictl.random_loop(4, 2, seed=3, spectral_radius=1.3)  # an unstable world
    Q = np.diag([1.0, 2.0, 0.5, 3.0])
    R = np.array([[1.0, 0.2], [0.2, 0.5]])
    C = pictl.lqr_controller(loop, Q, R)
    K, _, _ = control.dlqr(loop.T, loop.V, Q, R)
    np.testing.assert_allclose(C, -K, rtol=1e-12)
    # independent: the Riccati solution from scipy, K = (R + V^T X V)^-1 V^T X T
    X = sla.solve_discrete_are(loop.T, loop.V, Q, R)
    np.testing.assert_allclose(C, -np.linalg.solve(R + loop.V.T @ X @ loop.V, loop.V.T @ X @ loop.T), rtol=1e-8)
    assert pictl.spectral_radius(loop.closed_loop(C)) < 1


def test_defaults_are_identity_and_stabilise_unstable_world() -> None:
    loop = pictl.LinearLoop([[1.2, 0.3], [0.0, 0.9]], [[1.0], [0.5]], np.eye(2))
    C = pictl.lqr_controller(loop)
    np.testing.assert_allclose(C, pictl.lqr_controller(loop, np.eye(2), np.eye(1)))
    assert pictl.spectral_radius(loop.closed_loop(C)) < 1
    # the LQR minimises the average cost Tr(Q Sigma) + Tr(R C Sigma C^T): a perturbation costs more
    def cost(Cx: np.ndarray) -> float:
        S = pictl.stationary_covariance(loop.closed_loop(Cx), loop.noise_covariance)
        return float(np.trace(S) + np.trace(Cx @ S @ Cx.T))

    rng = np.random.default_rng(0)
    assert all(cost(C) < cost(C + 1e-2 * rng.standard_normal(C.shape)) for _ in range(5))


def test_bad_weights() -> None:
    loop = pictl.LinearLoop([[0.5, 0.0], [0.0, 0.4]], [[1.0], [0.0]], np.eye(2))
    with pytest.raises(pictl.ShapeError, match="Q"):
        pictl.lqr_controller(loop, np.eye(3))
    with pytest.raises(pictl.ShapeError, match="R"):
        pictl.lqr_controller(loop, np.eye(2), np.eye(2))
    with pytest.raises(pictl.InvalidParameterError, match="R must be positive definite"):
        pictl.lqr_controller(loop, np.eye(2), [[0.0]])
    with pytest.raises(pictl.InvalidParameterError, match="Q must be positive semidefinite"):
        pictl.lqr_controller(loop, -np.eye(2))
    with pytest.raises(pictl.InvalidParameterError, match="Q must be symmetric"):
        pictl.lqr_controller(loop, [[1.0, 0.5], [0.0, 1.0]])
    with pytest.raises(pictl.NonFiniteError):
        pictl.lqr_controller(loop, [[np.nan, 0.0], [0.0, 1.0]])


def test_unstabilisable_loop() -> None:
    loop = pictl.LinearLoop([[1.5, 0.0], [0.0, 0.4]], [[0.0], [1.0]], np.eye(2))
    with pytest.raises(pictl.UnstableLoopError, match="not stabilisable"):
        pictl.lqr_controller(loop)


def test_least_power_is_a_minimum_over_stabilising_controllers() -> None:
    loop = pictl.random_loop(4, 2, seed=3, spectral_radius=0.9)
    rng = np.random.default_rng(0)
    for term in (pictl.StatePower(), pictl.MotorPower()):
        floor, C = pictl.least_power(loop, term)
        assert term.value(loop, C) == pytest.approx(floor, rel=1e-12)
        for _ in range(30):  # no random stabilising controller nearby does better
            Cr = C + 0.05 * rng.standard_normal(C.shape)
            if pictl.spectral_radius(loop.closed_loop(Cr)) < 1:
                assert term.value(loop, Cr) >= floor - 1e-12
    with pytest.raises(pictl.InvalidParameterError, match="term"):
        pictl.least_power(loop, pictl.PI())
