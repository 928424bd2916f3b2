"""Exact zero-order hold and Van Loan's noise integral (pictl.discretization) against independent computations."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import quad_vec

import pictl
from pictl.discretization import check_dt, van_loan_noise, zoh_discretize, zoh_matrices

A2 = np.array([[0.0, 1.0], [-4.0, -0.8]])  # a damped oscillator (an arm joint with a spring)
B2 = np.array([[0.0], [1.0]])
Q2 = np.array([[0.02, 0.01], [0.01, 0.3]])


def test_integrator_closed_form() -> None:
    z = zoh_discretize([[0.0]], [[1.0]], [[2.0]], 0.5)
    assert z.T[0, 0] == pytest.approx(1.0)
    assert z.V[0, 0] == pytest.approx(0.5)
    assert z.sensor_noise[0, 0] == pytest.approx(1.0)  # Q dt
    # double integrator: V = [dt^2/2, dt], Sr = q [[dt^3/3, dt^2/2], [dt^2/2, dt]]
    dt, q = 0.3, 1.7
    z = zoh_discretize([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[0.0, 0.0], [0.0, q]], dt)
    np.testing.assert_allclose(z.V, [[dt**2 / 2], [dt]], rtol=1e-12)
    np.testing.assert_allclose(z.sensor_noise, q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]]), rtol=1e-12)


def test_zoh_matches_control_c2d() -> None:
    dt = 0.05
    T, V = zoh_matrices(A2, B2, dt)
    sysd = control.c2d(control.ss(A2, B2, np.eye(2), 0), dt, method="zoh")
    np.testing.assert_allclose(T, sysd.A, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(V, sysd.B, rtol=1e-10, atol=1e-14)


def test_van_loan_matches_quadrature() -> None:
    rng = np.random.default_rng(7)
    A = rng.standard_normal((3, 3)) - 1.0 * np.eye(3)
    G = rng.standard_normal((3, 2))
    Q = G @ G.T  # rank 2: a singular intensity is allowed
    dt = 0.4
    ref, err = quad_vec(lambda s: sla.expm(A * s) @ Q @ sla.expm(A.T * s), 0.0, dt, epsabs=1e-13, epsrel=1e-12)
    assert err < 1e-10
    np.testing.assert_allclose(van_loan_noise(A, Q, dt), ref, rtol=1e-9, atol=1e-12)
    B = rng.standard_normal((3, 2))
    refV, _ = quad_vec(lambda s: sla.expm(A * s), 0.0, dt, epsabs=1e-13, epsrel=1e-12)
    np.testing.assert_allclose(zoh_matrices(A, B, dt)[1], refV @ B, rtol=1e-9, atol=1e-12)


def test_stationary_covariance_of_sampled_loop_equals_continuous_lyapunov() -> None:
    # open loop (C = 0): the sampled chain's stationary covariance is the continuous one, A P + P A^T + Q = 0
    loop = pictl.LinearLoop.from_continuous(A2, B2, Q2, dt=0.1)
    P = sla.solve_continuous_lyapunov(A2, -Q2)
    np.testing.assert_allclose(pictl.stationary_covariance(loop.T, loop.noise_covariance), P, rtol=1e-9)


def test_euler_maruyama_stationary_covariance() -> None:
    """Fine-step simulation of ds = (A s + B a) dt + dW with a = C s[k] + kappa held over each step."""
    dt, sub, Sk = 0.2, 40, np.array([[0.05]])
    loop = pictl.LinearLoop.from_continuous(A2, B2, Q2, dt, motor_noise=Sk)
    C = pictl.lqr_controller(loop)
    Sigma = pictl.stationary_covariance(loop.closed_loop(C), loop.noise_covariance)
    rng = np.random.default_rng(2026)
    N, h = 20000, dt / sub
    L = np.linalg.cholesky(Q2 * h)
    s = np.zeros((N, 2))
    for _ in range(40):  # 40 sampling steps: rho(R)^40 is negligible
        a = s @ C.T + rng.standard_normal((N, 1)) * np.sqrt(Sk[0, 0])
        for _ in range(sub):
            s = s + h * (s @ A2.T + a @ B2.T) + rng.standard_normal((N, 2)) @ L.T
    emp = np.cov(s.T)
    # sampling error ~ sqrt(2 / N) = 1 %, Euler-Maruyama bias O(h) = O(0.5 %)
    np.testing.assert_allclose(emp, Sigma, rtol=0.05, atol=0.03 * np.max(np.abs(Sigma)))
    # and it is NOT the covariance of the naive Euler discretisation T = I + A dt, Sr = Q dt
    naive = pictl.LinearLoop(np.eye(2) + A2 * dt, B2 * dt, Q2 * dt, Sk)
    Sn = pictl.stationary_covariance(naive.closed_loop(C), naive.noise_covariance)
    assert np.max(np.abs(Sn - Sigma)) > 5 * np.max(np.abs(emp - Sigma))


def test_from_continuous_keeps_dt_and_motor_noise() -> None:
    loop = pictl.LinearLoop.from_continuous(A2, B2, Q2, 0.05, motor_noise=[[0.1]])
    assert loop.dt == 0.05
    np.testing.assert_allclose(loop.motor_noise, [[0.1]])
    np.testing.assert_allclose(loop.noise_covariance, loop.V @ [[0.1]] @ loop.V.T + van_loan_noise(A2, Q2, 0.05))
    assert loop.with_model(loop.T, loop.V).dt == 0.05
    assert loop.to_dict()["dt"] == 0.05
    assert pictl.LinearLoop(**loop.to_dict()).dt == 0.05


def test_from_continuous_statespace() -> None:
    sys = control.ss(A2, B2, np.eye(2), np.zeros((2, 1)))
    a = pictl.LinearLoop.from_continuous_statespace(sys, Q2, 0.1)
    b = pictl.LinearLoop.from_continuous(A2, B2, Q2, 0.1)
    np.testing.assert_array_equal(a.T, b.T)
    np.testing.assert_array_equal(a.noise_covariance, b.noise_covariance)
    with pytest.raises(pictl.PictlError, match="continuous-time"):
        pictl.LinearLoop.from_continuous_statespace(control.c2d(sys, 0.1), Q2, 0.1)
    with pytest.raises(pictl.PictlError, match="similarity_transform"):
        pictl.LinearLoop.from_continuous_statespace(control.ss(A2, B2, [[1.0, 0.0]], 0), Q2, 0.1)


@pytest.mark.parametrize("dt", [0.0, -1.0, float("nan"), float("inf"), True, "0.1", None, 10**400])
def test_bad_dt(dt: object) -> None:
    with pytest.raises(pictl.InvalidParameterError, match="dt"):
        check_dt(dt)
    with pytest.raises(pictl.InvalidParameterError, match="dt"):
        pictl.LinearLoop.from_continuous(A2, B2, Q2, dt)  # type: ignore[arg-type]


def test_bad_matrices() -> None:
    with pytest.raises(pictl.ShapeError, match="A must be square"):
        zoh_discretize(np.ones((2, 3)), B2, Q2, 0.1)
    with pytest.raises(pictl.ShapeError, match="B must have shape"):
        zoh_discretize(A2, np.ones((3, 1)), Q2, 0.1)
    with pytest.raises(pictl.NoiseCovarianceError, match="process_noise"):
        zoh_discretize(A2, B2, -np.eye(2), 0.1)
    with pytest.raises(pictl.SingularNoiseError):  # no noise reaches the velocity-free direction... nor any
        pictl.LinearLoop.from_continuous(A2, B2, np.zeros((2, 2)), 0.1)


# -- issue 17, item 1: stiff and coupled A; the sampled model against independent routes ------------


def _lyapunov_route(A: np.ndarray, Q: np.ndarray, dt: float) -> np.ndarray:
    """``Sc - T Sc T^T`` with ``A Sc + Sc A^T + Q = 0`` (exact for Hurwitz A)."""
    Sc = sla.solve_continuous_lyapunov(A, -Q)
    T = sla.expm(A * dt)
    return Sc - T @ Sc @ T.T


def _quadrature(A: np.ndarray, Q: np.ndarray, dt: float) -> np.ndarray:
    def f(s: float) -> np.ndarray:
        E = sla.expm(A * s)
        return E @ Q @ E.T

    return quad_vec(f, 0.0, dt, epsabs=1e-15, epsrel=1e-13, points=list(np.linspace(0.0, dt, 50)[1:-1]))[0]


STIFF = [
    (np.array([[-40.0, 0.0], [1.0, -1.0]]), np.eye(2), 1.0),  # the reproducer
    (np.array([[-30.0, 0.0], [1.0, -1.0]]), np.diag([1.0, 1e-6]), 1.0),
    (np.diag([-1e4, -1.0]), np.eye(2), 0.1),  # decoupled, stiff
    (np.array([[-200.0, 3.0, 0.0], [1.0, -1.0, 0.5], [0.0, 2.0, -0.3]]), np.diag([1.0, 0.5, 2.0]), 2.0),
]


@pytest.mark.parametrize(("A", "Q", "dt"), STIFF, ids=["-40 coupled", "-30 coupled Q 1e-6", "diag -1e4", "3x3 -200"])
def test_stiff_noise_integral_matches_lyapunov_route_and_quadrature(A: np.ndarray, Q: np.ndarray, dt: float) -> None:
    S = van_loan_noise(A, Q, dt)
    for ref in (_lyapunov_route(A, Q, dt), _quadrature(A, Q, dt)):
        assert np.linalg.norm(S - ref) <= 1e-12 * np.linalg.norm(ref)


def test_stiff_coupled_reproducer_numbers() -> None:
    # A = [[-40, 0], [1, -1]], Q = I, dt = 1: sensor_noise[0, 1] was -0.015200 (Van Loan over the whole dt)
    A, B = np.array([[-40.0, 0.0], [1.0, -1.0]]), np.array([[1.0], [0.0]])
    loop = pictl.LinearLoop.from_continuous(A, B, np.eye(2), 1.0)
    ref = _lyapunov_route(A, np.eye(2), 1.0)
    assert loop.sensor_noise[0, 1] == pytest.approx(ref[0, 1], rel=1e-12)
    assert loop.sensor_noise[0, 1] == pytest.approx(0.000304878048780488, rel=1e-9)
    pi_ref = pictl.predictive_information(sla.expm(A), ref)
    assert pictl.PI().value(loop, np.zeros((1, 2))) == pytest.approx(pi_ref, rel=1e-12)
    assert pi_ref == pytest.approx(0.07271162334283682, rel=1e-9)


def test_long_dt_on_a_stable_world_gives_the_stationary_covariance() -> None:
    A, Q = np.array([[-1.0, 0.5], [0.0, -2.0]]), np.eye(2)
    S = van_loan_noise(A, Q, 1e6)  # expm(A dt) = 0: the noise of one step is the stationary covariance
    Sc = sla.solve_continuous_lyapunov(A, -Q)
    np.testing.assert_allclose(S, Sc, rtol=1e-14, atol=0)


def test_overflowing_noise_integral_is_refused_naming_dt() -> None:
    with pytest.raises(pictl.InvalidParameterError, match=r"^dt: the noise integral over dt = 1000 overflows"):
        van_loan_noise([[1.0]], [[1.0]], 1e3)


def _van_loan_whole_step(A: np.ndarray, Q: np.ndarray, dt: float) -> np.ndarray:
    """Van Loan's block exponential over the whole dt, written independently (accurate for small |A| dt)."""
    n = A.shape[0]
    M = np.block([[-A, Q], [np.zeros((n, n)), A.T]]) * dt
    E = sla.expm(M)
    return E[n:, n:].T @ E[:n, n:]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("dt", [0.01, 0.3, 1.0])
def test_sampled_model_against_control_c2d_and_van_loan(seed: int, dt: float) -> None:
    # T and V against python-control's zero-order hold, the noise against Van Loan written out here
    rng = np.random.default_rng(seed)
    n, m = 3, 2
    A = rng.standard_normal((n, n)) - 0.5 * np.eye(n)
    B = rng.standard_normal((n, m))
    G = rng.standard_normal((n, n))
    Q = G @ G.T / n + 0.1 * np.eye(n)
    loop = pictl.LinearLoop.from_continuous(A, B, Q, dt)
    d = control.c2d(control.ss(A, B, np.eye(n), np.zeros((n, m))), dt, method="zoh")
    np.testing.assert_allclose(loop.T, d.A, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(loop.V, d.B, rtol=1e-12, atol=1e-14)
    ref = _van_loan_whole_step(A, Q, dt)
    assert np.linalg.norm(loop.sensor_noise - ref) <= 1e-12 * np.linalg.norm(ref)
    assert np.linalg.norm(loop.sensor_noise - _quadrature(A, Q, dt)) <= 1e-12 * np.linalg.norm(ref)
