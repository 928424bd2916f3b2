"""Parameterised controllers: the paper's C = c U(phi) (Sec 4.1) and the full matrix."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import pictl

angles = st.floats(-10.0, 10.0)


@given(a=angles, b=angles)
def test_rotation_group_properties(a: float, b: float) -> None:
    U = pictl.rotation(a)
    np.testing.assert_allclose(U @ U.T, np.eye(2), atol=1e-15)
    assert np.linalg.det(U) == pytest.approx(1.0)
    np.testing.assert_allclose(U @ pictl.rotation(b), pictl.rotation(a + b), atol=1e-13)
    np.testing.assert_allclose(U @ [1.0, 0.0], [np.cos(a), np.sin(a)], atol=1e-15)  # counter-clockwise


def test_rotation_stacks() -> None:
    phi = np.linspace(0, np.pi, 6).reshape(2, 3)
    U = pictl.rotation(phi)
    assert U.shape == (2, 3, 2, 2)
    np.testing.assert_allclose(U[1, 2], pictl.rotation(np.pi))
    np.testing.assert_allclose(pictl.rotation(np.pi / 2), [[0.0, -1.0], [1.0, 0.0]], atol=1e-16)


@given(c=st.floats(-2.0, 2.0), phi=angles)
def test_rotation_controller_matrix_and_jacobian(c: float, phi: float) -> None:
    rot = pictl.Rotation()
    theta = np.array([c, phi])
    np.testing.assert_allclose(rot.matrix(theta), c * pictl.rotation(phi))
    J = rot.jacobian(theta)
    assert J.shape == (2, 2, 2)
    h = 1e-6
    for p in range(2):
        e = np.eye(2)[p] * h
        fd = (rot.matrix(theta + e) - rot.matrix(theta - e)) / (2 * h)
        np.testing.assert_allclose(J[p], fd, atol=1e-8)


def test_rotation_controller_metadata() -> None:
    rot = pictl.Rotation()
    assert rot.names == ("c", "phi")
    assert isinstance(rot, pictl.Parameterization)
    assert repr(rot) == "Rotation()"
    np.testing.assert_array_equal(rot.check_params([[0.5], [1.0]]), [0.5, 1.0])


def test_full_matrix() -> None:
    fm = pictl.FullMatrix(2, 3)
    theta = np.arange(6.0)
    np.testing.assert_array_equal(fm.matrix(theta), [[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]])  # row-major
    J = fm.jacobian(theta)
    assert J.shape == (6, 2, 3)
    np.testing.assert_array_equal(np.einsum("pij,ij->p", J, fm.matrix(theta)), theta)
    assert fm.names == ("C[0,0]", "C[0,1]", "C[0,2]", "C[1,0]", "C[1,1]", "C[1,2]")
    assert isinstance(fm, pictl.Parameterization)
    assert repr(fm) == "FullMatrix(2, 3)"


# -- fuzz review ---------------------------------------------------------------------------


@pytest.mark.parametrize("phi", ["abc", 1j, [[0.1, 0.2], [0.3]], float("nan"), float("inf"), None, 10**400])
def test_rotation_rejects_bad_angles(phi) -> None:
    with pytest.raises(pictl.PictlError, match="phi"):
        pictl.rotation(phi)


@pytest.mark.parametrize("m", ["2", None, float("nan"), float("inf"), 1.5, [2], True])
def test_full_matrix_sizes_must_be_integers(m) -> None:
    with pytest.raises(pictl.InvalidParameterError, match="FullMatrix m"):
        pictl.FullMatrix(m, 2)
    assert pictl.FullMatrix(2.0, 3).m == 2


@pytest.mark.parametrize("theta", [np.array([0.5, 0.1]) * (1 + 1j), ["0.5", "0.1"], [True, False]])
def test_parameter_vectors_must_be_real(theta) -> None:
    with pytest.raises(pictl.ShapeError, match="theta"):
        pictl.Rotation().matrix(theta)
