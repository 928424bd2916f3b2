"""The paper's case studies (Sec 4.1-4.3, 6): every closed form against the exact route."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import pictl
from pictl import cases

gains = st.floats(0.0, 0.95)
angles = st.floats(-np.pi, np.pi)
asym = st.floats(-0.95, 0.95)


def test_magic_circle_matrix() -> None:
    for w in (0.1, 0.5, 1.0, 1.9):
        M = cases.magic_circle(w)
        assert np.linalg.det(M) == pytest.approx(1.0)
        lam = np.linalg.eigvals(M)
        lam = lam[np.argmax(lam.imag)]
        assert lam.real == pytest.approx(1 - w * w / 2)
        assert lam.imag == pytest.approx(w * np.sqrt(1 - w * w / 4))
    assert cases.magic_circle(np.array([0.1, 0.2])).shape == (2, 2, 2)


def test_oscillator_noise() -> None:
    np.testing.assert_allclose(cases.oscillator_noise(0.3, sigma=2.0), np.diag([2.8, 5.2]))


@given(c=gains, phi=angles, m=asym, sigma=st.floats(0.1, 3.0))
def test_random_world_det_sigma_against_lyapunov(c: float, phi: float, m: float, sigma: float) -> None:
    Sigma = pictl.stationary_covariance(c * pictl.rotation(phi), cases.oscillator_noise(m, sigma))
    assert cases.random_world_det_sigma(c, phi, m, sigma) == pytest.approx(np.linalg.det(Sigma), rel=1e-9)


@given(c=gains, phi=angles, m=asym)
def test_random_world_pi_decomposition_eq23_24(c: float, phi: float, m: float) -> None:
    R = c * pictl.rotation(phi)
    D = cases.oscillator_noise(m)
    res = cases.random_world_pi(c, phi, m)
    assert res.total == pytest.approx(pictl.predictive_information(R, D), rel=1e-9, abs=1e-13)
    assert res.isotropic == pytest.approx(pictl.isotropic_pi(R), rel=1e-12, abs=1e-15)
    assert res.isotropic == pytest.approx(-np.log(1 - c * c), rel=1e-12, abs=1e-15)
    assert res.total == pytest.approx(res.isotropic + res.anisotropy, rel=1e-14, abs=1e-15)
    assert res.anisotropy >= -1e-15  # the dynamics can only shrink the effective asymmetry
    ms = cases.effective_asymmetry(c, phi, m)
    assert abs(ms) <= abs(m) + 1e-15
    # |D*| / |D| with D* = diag(1 - m*, 1 + m*)
    assert res.anisotropy == pytest.approx(0.5 * np.log((1 - ms**2) / (1 - m**2)), abs=1e-14)


def test_random_world_pi_extremes_over_phi() -> None:
    # Sec 4.1: with anisotropic noise the PI is largest at phi = pi/2 (period-4 rotation), least at 0 and pi
    c, m = 0.6, 0.8
    phi = np.linspace(0, np.pi, 1801)
    y = cases.random_world_landscape(phi, c, m)
    np.testing.assert_allclose(y, cases.random_world_pi(c, phi, m).total, rtol=1e-10)
    assert phi[np.argmax(y)] == pytest.approx(np.pi / 2, abs=1e-12)
    assert y[0] == pytest.approx(y.min()) and y[-1] == pytest.approx(y.min())
    maxima = cases.landscape_maxima(phi, y, lambda p: cases.random_world_pi(c, p, m).total)
    assert len(maxima) == 1 and maxima[0][0] == pytest.approx(np.pi / 2, abs=1e-6)


def test_random_world_landscape_multistep() -> None:
    phi = np.array([0.0, 0.7, np.pi / 2])
    for tau in (2, 3):
        y = cases.random_world_landscape(phi, 0.8, 0.5, tau)
        expected = pictl.predictive_information(0.8 * pictl.rotation(phi), cases.oscillator_noise(0.5), tau)
        np.testing.assert_allclose(y, expected)
        assert np.all(y < cases.random_world_landscape(phi, 0.8, 0.5, tau - 1))


@given(c=st.floats(0.0, 0.5), phi=angles, w=st.floats(0.0, 0.45), omega=angles)
def test_resonance_closed_form(c: float, phi: float, w: float, omega: float) -> None:
    R = c * pictl.rotation(phi) + w * pictl.rotation(omega)
    mu = cases.resonance_mu(c, phi, w, omega)
    np.testing.assert_allclose(R @ R.T, mu * np.eye(2), atol=1e-14)  # Eq. 25
    exact = pictl.predictive_information(R, np.eye(2))
    # the full 2-D value is -ln(1 - mu); the paper's Eq. 26 prints the per-dimension -1/2 ln(1 - mu)
    assert cases.resonance_pi(c, phi, w, omega) == pytest.approx(exact, rel=1e-10, abs=1e-14)
    assert cases.resonance_pi(c, phi, w, omega) == pytest.approx(-np.log(1 - mu), rel=1e-12, abs=1e-15)


def test_resonance_peaks_at_phi_equal_omega() -> None:
    phi = np.linspace(-np.pi, np.pi, 2001)
    y = np.asarray(cases.resonance_pi(0.4, phi, 0.3, 0.9))
    assert phi[np.argmax(y)] == pytest.approx(0.9, abs=np.pi / 1000)
    assert y.max() == pytest.approx(-np.log(1 - 0.7**2), rel=1e-5)


def test_magic_circle_pi_exact_route() -> None:
    phi = np.linspace(-np.pi, np.pi, 9)
    R = 0.2 * pictl.rotation(phi) + 0.1 * cases.magic_circle(0.5)
    np.testing.assert_allclose(cases.magic_circle_pi(phi, 0.2, 0.1, 0.5), pictl.predictive_information(R, np.eye(2)))


def test_magic_circle_optimum_at_omega_half() -> None:
    o = cases.magic_circle_optimum(0.5)
    # with these conventions the maximum sits at phi* = -0.52 (the paper prints +0.52)
    assert o.phi_star == pytest.approx(-0.52, abs=0.005)  # the paper's rounding (it prints +0.52)
    assert o.phi_star == pytest.approx(-0.5174063790498868, abs=1e-7)
    assert o.eig_P[0] == pytest.approx(0.87, abs=0.005)
    assert o.eig_P[1] == pytest.approx(0.49, abs=0.005)
    assert o.eig_M == pytest.approx((0.875, 0.5 * np.sqrt(1 - 1 / 16)))
    assert o.pi_star == pytest.approx(float(cases.magic_circle_pi(o.phi_star, 0.2, 0.1, 0.5)))
    grid = cases.magic_circle_pi(np.linspace(-np.pi, np.pi, 4001), 0.2, 0.1, 0.5)
    assert o.pi_star >= np.nanmax(grid) - 1e-12
    assert o.pi_star > float(cases.magic_circle_pi(0.52, 0.2, 0.1, 0.5)) + 0.01
    assert 0 < o.frequency_deviation < 0.05
    P = cases.normalized_operator(0.2 * pictl.rotation(o.phi_star) + 0.1 * cases.magic_circle(0.5))
    assert np.linalg.det(P) == pytest.approx(1.0)


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_isotropic_fixed_point_pi(n: int) -> None:
    eps, lam = 0.01, 0.002
    gamma = 1 - lam / eps
    Q, _ = np.linalg.qr(np.random.default_rng(n).standard_normal((n, n)))
    R = np.sqrt(gamma) * Q  # R R^T = gamma I: the fixed point of rule Eq. 29
    exact = pictl.predictive_information(R, 0.3 * np.eye(n))
    assert cases.isotropic_fixed_point_pi(n, eps, lam) == pytest.approx(exact, rel=1e-10)
    assert cases.isotropic_fixed_point_pi(n, eps, lam) == pytest.approx(0.5 * n * np.log(5.0))
    if n == 2:
        assert exact == pytest.approx(1.609438, abs=1e-6)  # ln 5 (the paper's per-dimension value doubled)


def test_landscape_maxima_grid_and_refined() -> None:
    x = np.linspace(-np.pi, np.pi, 301)

    def f(p: np.ndarray) -> np.ndarray:
        return np.cos(3 * p)

    coarse = cases.landscape_maxima(x, f(x))
    assert len(coarse) == 3  # interior maxima at -2pi/3, 0, 2pi/3 (the endpoints are not interior)
    refined = cases.landscape_maxima(x, f(x), f)
    np.testing.assert_allclose([p for p, _ in refined], [-2 * np.pi / 3, 0.0, 2 * np.pi / 3], atol=1e-7)
    np.testing.assert_allclose([v for _, v in refined], 1.0, atol=1e-12)


def test_rotation_reexported() -> None:
    assert cases.rotation is pictl.rotation


# -- fuzz review: bad arguments of the case formulas are PictlErrors ------------------------


@pytest.mark.parametrize(
    "call",
    [
        lambda: cases.magic_circle("abc"),
        lambda: cases.magic_circle(1j),
        lambda: cases.resonance_mu(0.3, "x", 0.5, 1.0),
        lambda: cases.resonance_pi(0.3, 0.1, None, 1.0),
        lambda: cases.effective_asymmetry(1.0, 0.1, 0.5),  # c_phi divides by c^2 - 1
        lambda: cases.effective_asymmetry(0.3, 0.1, 10**400),
        lambda: cases.random_world_landscape(np.linspace(0, 1, 3), "c", 0.5),
        lambda: cases.magic_circle_pi(np.linspace(0, 1, 3), 0.2, 0.1, 0.5, tau=0),
        lambda: cases.magic_circle_optimum(0.5, grid=2.5),
        lambda: cases.magic_circle_optimum(0.5, grid="x"),
        lambda: cases.magic_circle_optimum(0.5, c=50.0, w=0.1),  # unstable for every phi
        lambda: cases.normalized_operator("abc"),
        lambda: cases.normalized_operator(np.eye(2) * 1j),
        lambda: cases.isotropic_fixed_point_pi("2", 0.01, 0.002),
        lambda: cases.isotropic_fixed_point_pi(float("nan"), 0.01, 0.002),
        lambda: cases.landscape_maxima([0.0, 1.0, 2.0], [1.0, 2.0]),
        lambda: cases.landscape_maxima(0.5, 0.5),
        lambda: cases.landscape_maxima([0.0, 1.0, 2.0], [0.0, 1.0, 0.0], f=3),
        lambda: cases.oscillator_noise(0.5, sigma=1e300),
    ],
)
def test_case_formulas_reject_bad_arguments(call) -> None:
    with pytest.raises(pictl.PictlError):
        call()


def test_case_formulas_reject_overflowing_scalars() -> None:
    with pytest.raises(pictl.InvalidParameterError, match="sigma must be at most"):
        cases.random_world_det_sigma(0.3, 0.1, 0.5, 1e300)
    with pytest.raises(pictl.InvalidParameterError, match="n must be at most"):
        cases.isotropic_fixed_point_pi(10**400, 0.01, 0.002)
