"""Controller parameterisations for learning: the fixed-gain rotation and parameter recovery."""

from __future__ import annotations

import numpy as np
import pytest

import pictl
from pictl import learning as L


def test_fixed_gain_rotation() -> None:
    p = L.FixedGainRotation(0.3)
    theta = np.array([0.7])
    np.testing.assert_allclose(p.matrix(theta), 0.3 * pictl.rotation(0.7))
    h = 1e-7
    fd = (p.matrix(theta + h) - p.matrix(theta - h)) / (2 * h)
    np.testing.assert_allclose(p.jacobian(theta)[0], fd, atol=1e-8)
    np.testing.assert_allclose(L.params_from_matrix(p, 0.3 * pictl.rotation(0.7)), [0.7])
    with pytest.raises(pictl.InvalidParameterError):
        L.params_from_matrix(p, 0.5 * pictl.rotation(0.7))
    np.testing.assert_allclose(L.params_from_matrix(pictl.FullMatrix(2, 2), np.eye(2)), [1, 0, 0, 1])


def test_rotation_params() -> None:
    c, phi = L.rotation_params(0.7 * pictl.rotation(-2.0))
    assert c == pytest.approx(0.7) and phi == pytest.approx(-2.0)
    with pytest.raises(pictl.InvalidParameterError, match="c U\\(phi\\)"):
        L.rotation_params(np.diag([1.0, 2.0]))
    with pytest.raises(pictl.InvalidParameterError, match="theta0"):
        L.params_from_matrix(object(), np.eye(2))  # type: ignore[arg-type]


@pytest.mark.parametrize("theta", [1 + 2j, {}, [["a"]], object(), 10**400])
def test_fixed_gain_rotation_rejects_non_numeric_theta(theta: object) -> None:
    p = L.FixedGainRotation(0.3)
    with pytest.raises(pictl.PictlError, match="theta"):
        p.matrix(theta)
    with pytest.raises(pictl.PictlError, match="theta"):
        p.jacobian(theta)
