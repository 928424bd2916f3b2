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


# -- python-control in and out (issue 11) ---------------------------------------------------


def test_from_statespace_keeps_dt() -> None:
    A, B = np.array([[0.9, 0.1], [0.0, 0.7]]), np.array([[0.0], [1.0]])
    assert pictl.LinearLoop.from_statespace(control.ss(A, B, np.eye(2), 0, dt=0.1), np.eye(2)).dt == 0.1
    assert pictl.LinearLoop.from_statespace(control.ss(A, B, np.eye(2), 0, dt=True), np.eye(2)).dt is None
    assert pictl.LinearLoop(A, B, np.eye(2)).dt is None
    assert repr(pictl.LinearLoop(A, B, np.eye(2), dt=0.5)) == "LinearLoop(n=2, m=1, dt=0.5)"


def test_from_statespace_refuses_outputs_that_are_not_the_state() -> None:
    A, B = np.array([[0.9, 0.1], [0.0, 0.7]]), np.array([[0.0], [1.0]])
    with pytest.raises(pictl.PictlError, match=r"sys.C must be the 2 x 2 identity.*similarity_transform"):
        pictl.LinearLoop.from_statespace(control.ss(A, B, [[1.0, 0.0]], 0, dt=0.1), np.eye(2))
    with pytest.raises(pictl.PictlError, match="not the identity"):
        pictl.LinearLoop.from_statespace(control.ss(A, B, 2 * np.eye(2), 0, dt=0.1), np.eye(2))
    with pytest.raises(pictl.PictlError, match="sys.D must be zero"):
        pictl.LinearLoop.from_statespace(control.ss(A, B, np.eye(2), [[0.0], [0.3]], dt=0.1), np.eye(2))
    # the transform the message suggests works
    Tm = np.array([[1.0, 1.0], [0.0, 2.0]])
    sys = control.ss(A, B, Tm, 0, dt=0.1)
    loop = pictl.LinearLoop.from_statespace(control.similarity_transform(sys, Tm), np.eye(2))
    np.testing.assert_allclose(loop.T, Tm @ A @ np.linalg.inv(Tm), atol=1e-12)


def test_from_statespace_refuses_complex() -> None:
    from types import SimpleNamespace

    sys = SimpleNamespace(A=np.array([[0.5j]]), B=np.array([[1.0]]), C=np.eye(1), D=np.zeros((1, 1)), dt=1.0)
    with pytest.raises(pictl.PictlError, match="sys.A is complex"):
        pictl.LinearLoop.from_statespace(sys, [[1.0]])  # type: ignore[arg-type]
    sys.A = np.array([[0.5 + 0j]])  # complex dtype, zero imaginary part: accepted
    assert pictl.LinearLoop.from_statespace(sys, [[1.0]]).T[0, 0] == 0.5  # type: ignore[arg-type]


@pytest.mark.parametrize("dt", [None, 0.25])
def test_closed_loop_statespace_round_trip(dt: float | None) -> None:
    loop = make_loop() if dt is None else pictl.LinearLoop(make_loop().T, make_loop().V, make_loop().sensor_noise,
                                                            make_loop().motor_noise, dt=dt)
    C = np.array([[-0.2, 0.1, -0.05]])
    sys = loop.closed_loop_statespace(C)
    Sigma = pictl.stationary_covariance(loop.closed_loop(C), loop.noise_covariance)
    assert sys.dt == (True if dt is None else dt)
    np.testing.assert_allclose(sys.A, loop.closed_loop(C))
    np.testing.assert_allclose(sys.B @ sys.B.T, loop.noise_covariance, rtol=1e-12)
    np.testing.assert_allclose(control.dlyap(sys.A, sys.B @ sys.B.T), Sigma, rtol=1e-10)
    assert control.norm(sys, 2) ** 2 == pytest.approx(pictl.StatePower().value(loop, C), rel=1e-9)
    np.testing.assert_allclose(np.sort_complex(control.poles(sys)), np.sort_complex(np.linalg.eigvals(sys.A)))
    # and back in: the closed loop with C = 0 of the StateSpace's own loop is the same R
    back = pictl.LinearLoop.from_statespace(sys, loop.noise_covariance)
    np.testing.assert_allclose(back.T, loop.closed_loop(C))
    assert back.dt == loop.dt
    # forced_response runs on it: one impulse of the first noise input decays through R
    resp = control.forced_response(sys, T=np.arange(5) if dt is None else dt * np.arange(5),
                                   U=np.vstack([np.eye(1, 5), np.zeros((2, 5))]))
    np.testing.assert_allclose(resp.states[:, 1], sys.B[:, 0], atol=1e-12)


def test_closed_loop_statespace_gramian_is_sigma() -> None:
    loop = make_loop()
    C = np.array([[-0.2, 0.1, -0.05]])
    Sigma = pictl.stationary_covariance(loop.closed_loop(C), loop.noise_covariance)
    np.testing.assert_allclose(control.gram(loop.closed_loop_statespace(C), "c"), Sigma, rtol=1e-9)


def test_subnormal_two_by_two_noise_gives_the_scale_error() -> None:
    """The 2 x 2 check normalised a subnormal matrix by 2^1030, which overflowed (OverflowError)."""
    with pytest.raises(pictl.SingularNoiseError, match=r"has scale 1e-310 \(largest entry\), below 1e-250"):
        pictl.LinearLoop(0.5 * np.eye(2), np.eye(2), 1e-310 * np.eye(2))
    loop = pictl.LinearLoop(0.5 * np.eye(2), np.eye(2), np.eye(2), motor_noise=1e-310 * np.eye(2))
    assert pictl.PI().value(loop, np.zeros((2, 2))) == pytest.approx(-np.log(0.75), rel=1e-15)


def test_noise_whose_sum_overflows_the_entry_range_is_refused_at_construction() -> None:
    """Sr and V Sk V^T each within range, D = 2e100 beyond it: the error came later, naming Q."""
    msg = r"noise covariance D = V Sk V\^T \+ Sr has an entry of magnitude 2e\+100"
    with pytest.raises(pictl.NonFiniteError, match=msg):
        pictl.LinearLoop(0.5 * np.eye(2), np.eye(2, 1), 1e100 * np.eye(2), [[1e100]])
