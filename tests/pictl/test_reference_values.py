"""Public reference values of the PI (docs/math.md; JIDT's Gaussian estimator agrees).

The printed six-decimal values are checked to their rounding; the same quantities against their
exact closed forms (or an independent Kronecker solve) to 1e-12 relative.
"""

import math
from fractions import Fraction

import numpy as np
import pytest

import pictl


@pytest.mark.parametrize("tau, expected", [(1, 0.830366), (2, 0.533702), (3, 0.379047)])
def test_ar1(tau: int, expected: float) -> None:
    assert pictl.predictive_information([[0.9]], [[1.0]], tau) == pytest.approx(expected, abs=5e-7)
    exact = -0.5 * np.log1p(-(0.9 ** (2 * tau)))
    assert pictl.predictive_information([[0.9]], [[1.0]], tau) == pytest.approx(exact, rel=1e-14)


@pytest.mark.parametrize("tau, expected", [(1, 1.660731), (2, 1.067404), (3, 0.758093)])
def test_rotation(tau: int, expected: float) -> None:
    R = 0.9 * pictl.rotation(np.pi / 6)
    got = pictl.predictive_information(R, 0.01 * np.eye(2), tau)
    assert got == pytest.approx(expected, abs=5e-7)
    assert got == pytest.approx(-np.log1p(-(0.81**tau)), rel=1e-13)  # normal R: I_tau = -ln(1 - 0.81^tau) in 2-D
    Sigma = pictl.stationary_covariance(R, 0.01 * np.eye(2))
    np.testing.assert_allclose(Sigma, 0.052632 * np.eye(2), atol=5e-7)
    np.testing.assert_allclose(Sigma, 0.01 / 0.19 * np.eye(2), rtol=1e-13, atol=1e-16)


def _exact_pi_2x2(R: list[list[float]]) -> float:
    """I_1 = 1/2 ln det Sigma for D = I, Sigma from the Kronecker system solved in rationals."""
    r = [[Fraction(x) for x in row] for row in R]
    A = [[Fraction(int(i == j)) for j in range(4)] for i in range(4)]
    for i in range(2):
        for j in range(2):
            for k in range(2):
                for m in range(2):
                    A[2 * i + j][2 * k + m] -= r[i][k] * r[j][m]
    b = [Fraction(1), Fraction(0), Fraction(0), Fraction(1)]
    for c in range(4):  # Gauss-Jordan
        p = next(i for i in range(c, 4) if A[i][c] != 0)
        A[c], A[p], b[c], b[p] = A[p], A[c], b[p], b[c]
        for i in range(4):
            if i != c and A[i][c] != 0:
                f = A[i][c] / A[c][c]
                A[i] = [x - f * y for x, y in zip(A[i], A[c], strict=True)]
                b[i] -= f * b[c]
    s = [b[i] / A[i][i] for i in range(4)]
    det = s[0] * s[3] - s[1] * s[2]
    return 0.5 * (math.log(det.numerator) - math.log(det.denominator))


def test_eq20_erratum_counterexample() -> None:
    R = [[0.5, 0.8], [0.0, 0.3]]
    assert pictl.predictive_information(R, np.eye(2)) == pytest.approx(0.508176, abs=5e-7)
    assert pictl.predictive_information(R, np.eye(2)) == pytest.approx(_exact_pi_2x2(R), rel=1e-12)
    assert pictl.isotropic_pi(R) == pytest.approx(1.579126, abs=5e-7)
    Ra = np.array(R)
    assert pictl.isotropic_pi(R) == pytest.approx(-0.5 * np.log(np.linalg.det(np.eye(2) - Ra @ Ra.T)), rel=1e-12)
