"""The loop model s' = T s + V a + rho, a = C s + kappa (Eq. 6-10)."""

from __future__ import annotations

import control
import numpy as np
import pytest

import pictl


def make_loop() -> pictl.LinearLoop:
    T = np.array([[0.5, 0.2, 0.0], [0.0, 0.3, 0.1], [0.1, 0.0, 0.2]])
    V = np.array([[1.0], [0.0], [2.0]])
    Sr = np.diag([0.1, 0.2, 0.3])
    Sk = np.array([[0.5]])
    return pictl.LinearLoop(T, V, Sr, Sk)


def test_noise_covariance_and_closed_loop() -> None:
    loop = make_loop()
    assert (loop.n, loop.m) == (3, 1)
    D = loop.V @ loop.motor_noise @ loop.V.T + loop.sensor_noise  # Eq. 9
    np.testing.assert_allclose(loop.noise_covariance, D)
    np.testing.assert_allclose(loop.noise_covariance[2, 2], 0.3 + 4 * 0.5)
    np.testing.assert_allclose(loop.noise_covariance[0, 2], 1.0 * 2.0 * 0.5)
    C = np.array([[0.1, -0.2, 0.3]])
    np.testing.assert_allclose(loop.closed_loop(C), loop.T + loop.V @ C)  # Eq. 10
    np.testing.assert_allclose(loop.closed_loop(C)[2], [0.3, -0.4, 0.8])
    assert loop.noise_logdet == pytest.approx(np.linalg.slogdet(D)[1], rel=1e-13)


def test_motor_noise_defaults_to_zero() -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.ones((2, 3)), np.eye(2))
    np.testing.assert_array_equal(loop.motor_noise, np.zeros((3, 3)))
    np.testing.assert_array_equal(loop.noise_covariance, np.eye(2))


def test_motor_noise_alone_can_make_d_definite() -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.zeros((2, 2)), 0.5 * np.eye(2))
    np.testing.assert_allclose(loop.noise_covariance, 0.5 * np.eye(2))


def test_arrays_are_frozen_copies() -> None:
    T, V, Sr = np.zeros((2, 2)), np.eye(2), np.eye(2)
    loop = pictl.LinearLoop(T, V, Sr)
    # the caller's arrays stay writable and unshared
    assert T.flags.writeable and V.flags.writeable and Sr.flags.writeable
    T[0, 0] = 5.0
    assert loop.T[0, 0] == 0.0
    for arr in (loop.T, loop.V, loop.sensor_noise, loop.motor_noise, loop.noise_covariance):
        assert not arr.flags.writeable
        with pytest.raises(ValueError):
            arr[0, 0] = 1.0


def test_tiny_asymmetry_is_symmetrised_silently() -> None:
    Sr = np.array([[1.0, 0.3], [0.3 + 1e-12, 2.0]])
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), Sr, Sr)
    np.testing.assert_array_equal(loop.sensor_noise, loop.sensor_noise.T)
    np.testing.assert_array_equal(loop.motor_noise, loop.motor_noise.T)
    assert loop.sensor_noise[0, 1] == pytest.approx(0.3 + 0.5e-12, abs=1e-15)


def test_with_model_keeps_noise() -> None:
    loop = make_loop()
    other = loop.with_model(0.5 * loop.T, 2.0 * loop.V)
    np.testing.assert_array_equal(other.sensor_noise, loop.sensor_noise)
    np.testing.assert_array_equal(other.motor_noise, loop.motor_noise)
    np.testing.assert_allclose(other.noise_covariance, 4 * loop.V @ loop.motor_noise @ loop.V.T + loop.sensor_noise)


def test_to_dict_round_trip() -> None:
    loop = make_loop()
    d = loop.to_dict()
    assert set(d) == {"T", "V", "sensor_noise", "motor_noise", "dt"}
    again = pictl.LinearLoop(**d)
    np.testing.assert_array_equal(again.noise_covariance, loop.noise_covariance)
    np.testing.assert_array_equal(again.T, loop.T)
    assert repr(loop) == "LinearLoop(n=3, m=1)"


@pytest.mark.parametrize("dt", [0.1, True])
def test_from_statespace_discrete(dt: float | bool) -> None:
    A = np.array([[0.9, 0.1], [0.0, 0.7]])
    B = np.array([[0.0], [1.0]])
    sys = control.ss(A, B, np.eye(2), np.zeros((2, 1)), dt=dt)
    loop = pictl.LinearLoop.from_statespace(sys, 0.1 * np.eye(2), [[0.2]])
    np.testing.assert_array_equal(loop.T, A)
    np.testing.assert_array_equal(loop.V, B)
    np.testing.assert_allclose(loop.noise_covariance, 0.1 * np.eye(2) + 0.2 * B @ B.T)


def test_from_statespace_of_c2d_system() -> None:
    sys = control.c2d(control.ss([[-1.0, 0.0], [1.0, -2.0]], [[1.0], [0.0]], np.eye(2), 0), 0.1)
    loop = pictl.LinearLoop.from_statespace(sys, np.eye(2))
    np.testing.assert_allclose(loop.T, sys.A)
    assert pictl.spectral_radius(loop.T) == pytest.approx(np.exp(-0.1), rel=1e-10)


@pytest.mark.parametrize("dt", [0, None])
def test_from_statespace_refuses_continuous_time(dt: float | None) -> None:
    sys = control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])  # continuous (dt = 0)
    if dt is None:
        sys = control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]], dt=None)
    with pytest.raises(pictl.PictlError, match="discrete-time StateSpace"):
        pictl.LinearLoop.from_statespace(sys, [[1.0]])


def test_from_statespace_refuses_non_statespace() -> None:
    with pytest.raises(pictl.PictlError, match="control.StateSpace"):
        pictl.LinearLoop.from_statespace(np.eye(2), np.eye(2))  # type: ignore[arg-type]
