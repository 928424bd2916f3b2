"""The paper's closed forms as approximations: where they hold and where they do not."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given
from hypothesis import strategies as st

import pictl


def random_normal_matrix(rng: np.random.Generator, n: int, smax: float) -> np.ndarray:
    """Q B Q^T with orthogonal Q and B block-diagonal (scaled rotations, reals): a normal matrix."""
    blocks: list[np.ndarray] = []
    k = 0
    while k < n:
        if n - k >= 2 and rng.random() < 0.6:
            blocks.append(rng.uniform(0, smax) * pictl.rotation(rng.uniform(-np.pi, np.pi)))
            k += 2
        else:
            blocks.append(np.array([[rng.uniform(-smax, smax)]]))
            k += 1
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return Q @ sla.block_diag(*blocks) @ Q.T


NONNORMAL = np.array([[0.5, 0.8], [0.0, 0.3]])  # the notes' counterexample to Eq. 19/20


@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 6), smax=st.floats(0.05, 0.98), s2=st.floats(0.01, 10.0))
def test_eq19_eq20_exact_for_normal_r_and_isotropic_noise(seed: int, n: int, smax: float, s2: float) -> None:
    R = random_normal_matrix(np.random.default_rng(seed), n, smax)
    assert pictl.is_normal(R)
    D = s2 * np.eye(n)
    exact = pictl.predictive_information(R, D)
    assert pictl.isotropic_pi(R) == pytest.approx(exact, rel=1e-9, abs=1e-13)
    Sigma = pictl.stationary_covariance(R, D)
    np.testing.assert_allclose(pictl.isotropic_state_covariance(R, s2), Sigma, rtol=1e-9, atol=1e-13 * s2)
    assert pictl.isotropic_state_power(R, s2) == pytest.approx(np.trace(Sigma), rel=1e-9)


def test_eq20_differs_for_the_non_normal_counterexample() -> None:
    assert not pictl.is_normal(NONNORMAL)
    exact = pictl.predictive_information(NONNORMAL, np.eye(2))
    approx = pictl.isotropic_pi(NONNORMAL)
    assert exact == pytest.approx(0.508176, abs=1e-6)
    assert approx == pytest.approx(1.579126, abs=1e-6)
    assert approx > 3 * exact
    Sigma = pictl.stationary_covariance(NONNORMAL, np.eye(2))
    assert np.max(np.abs(pictl.isotropic_state_covariance(NONNORMAL) - Sigma)) > 0.5
    assert pictl.isotropic_state_power(NONNORMAL) != pytest.approx(np.trace(Sigma), rel=0.05)


def test_eq20_differs_for_normal_r_with_anisotropic_noise() -> None:
    R = 0.8 * pictl.rotation(1.0)
    D = np.diag([0.2, 1.8])
    exact = pictl.predictive_information(R, D)
    assert abs(pictl.isotropic_pi(R) - exact) > 0.05
    # ... while the closed form of Sec 4.1 (which includes the noise) is exact there
    assert pictl.cases.random_world_pi(0.8, 1.0, 0.8).total == pytest.approx(exact, rel=1e-12)


def test_trace_approximation_close_for_strongly_damped_r() -> None:
    rng = np.random.default_rng(1)
    for n in (2, 3, 5):
        R = random_normal_matrix(rng, n, 0.05) + 0.02 * rng.standard_normal((n, n))  # small, also non-normal
        exact = pictl.predictive_information(R, np.eye(n))
        approx = pictl.trace_pi(R)
        assert approx == pytest.approx(0.5 * np.sum(R * R))
        assert abs(approx - exact) / exact < 0.01


def test_trace_approximation_far_for_large_r() -> None:
    R = 0.95 * pictl.rotation(0.3)
    exact = pictl.predictive_information(R, np.eye(2))  # -ln(1 - 0.9025)
    assert exact == pytest.approx(-np.log(1 - 0.95**2))
    assert pictl.trace_pi(R) == pytest.approx(0.9025)
    assert abs(pictl.trace_pi(R) - exact) / exact > 0.5


def test_approximations_on_stacks() -> None:
    c = np.array([0.1, 0.5, 0.9])
    R = c[:, None, None] * pictl.rotation(np.array([0.2, 1.0, 2.0]))
    np.testing.assert_allclose(pictl.isotropic_pi(R), -np.log(1 - c**2), rtol=1e-12)
    np.testing.assert_allclose(pictl.trace_pi(R), c**2, rtol=1e-14)
    np.testing.assert_array_equal(pictl.is_normal(np.stack([R[0], NONNORMAL])), [True, False])
    np.testing.assert_allclose(pictl.isotropic_state_power(R, 2.0), 2 * 2.0 / (1 - c**2), rtol=1e-12)
    R3 = np.stack([np.kron(np.eye(2), r)[:3, :3] for r in R])  # 3x3 normal (block diagonal)
    np.testing.assert_allclose(pictl.isotropic_pi(R3), pictl.predictive_information(R3, np.eye(3)), rtol=1e-10)


# -- fuzz review ---------------------------------------------------------------------------


@pytest.mark.parametrize("rtol", ["x", None, -1.0, float("nan"), [1e-10], 10**400])
def test_is_normal_checks_rtol(rtol) -> None:
    with pytest.raises(pictl.InvalidParameterError, match="rtol"):
        pictl.is_normal(0.5 * np.eye(2), rtol)
