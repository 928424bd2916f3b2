"""Public reference values of the PI (docs/math.md; JIDT's Gaussian estimator agrees)."""

import numpy as np
import pytest

import pictl


@pytest.mark.parametrize("tau, expected", [(1, 0.830366), (2, 0.533702), (3, 0.379047)])
def test_ar1(tau: int, expected: float) -> None:
    assert pictl.predictive_information([[0.9]], [[1.0]], tau) == pytest.approx(expected, abs=1e-6)
    assert pictl.predictive_information([[0.9]], [[1.0]], tau) == pytest.approx(-0.5 * np.log(1 - 0.9 ** (2 * tau)))


@pytest.mark.parametrize("tau, expected", [(1, 1.660731), (2, 1.067404), (3, 0.758093)])
def test_rotation(tau: int, expected: float) -> None:
    R = 0.9 * pictl.rotation(np.pi / 6)
    assert pictl.predictive_information(R, 0.01 * np.eye(2), tau) == pytest.approx(expected, abs=1e-6)
    Sigma = pictl.stationary_covariance(R, 0.01 * np.eye(2))
    np.testing.assert_allclose(Sigma, 0.052632 * np.eye(2), atol=1e-6)


def test_eq20_erratum_counterexample() -> None:
    R = np.array([[0.5, 0.8], [0.0, 0.3]])
    assert pictl.predictive_information(R, np.eye(2)) == pytest.approx(0.508176, abs=1e-6)
    assert pictl.isotropic_pi(R) == pytest.approx(1.579126, abs=1e-6)
