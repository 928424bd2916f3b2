"""Parameterised controllers ``C = C(theta)`` and their Jacobians.

The paper's case studies use ``C = c U(phi)`` with a rotation ``U`` (Sec 4.1):
:class:`Rotation`. :class:`FullMatrix` is the unconstrained ``C`` seen as a flat
parameter vector. Any object with ``matrix``, ``jacobian`` and ``check_params`` can
be used (:class:`Parameterization` protocol).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import NonFiniteError, ShapeError
from pictl.checks import as_matrix, as_real_array, check_int

__all__ = ["Parameterization", "Rotation", "FullMatrix", "rotation"]

Array = NDArray[np.float64]


def rotation(phi: ArrayLike) -> Array:
    """Rotation matrix ``U(phi) = [[cos, -sin], [sin, cos]]`` (Sec 4.1); stacks for array ``phi``."""
    phi = as_real_array("phi", phi)
    c, s = np.cos(phi), np.sin(phi)
    out = np.empty(phi.shape + (2, 2))
    out[..., 0, 0] = c
    out[..., 0, 1] = -s
    out[..., 1, 0] = s
    out[..., 1, 1] = c
    return out


@runtime_checkable
class Parameterization(Protocol):
    """What a parameterised controller provides."""

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names."""
        ...

    def check_params(self, theta: ArrayLike) -> Array:
        """Validate and return the parameter vector."""
        ...

    def matrix(self, theta: ArrayLike) -> Array:
        """Controller matrix ``C(theta)``, shape (m, n)."""
        ...

    def jacobian(self, theta: ArrayLike) -> Array:
        """``dC/dtheta``, shape (p, m, n)."""
        ...


def _vector(name: str, theta: ArrayLike, size: int) -> Array:
    arr = as_real_array(name, theta).reshape(-1)
    if arr.size != size:
        raise ShapeError(f"{name} must have {size} entries, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} contains NaN or infinite entries")
    return arr


class Rotation:
    """The paper's controller ``C = c U(phi)`` (Sec 4.1), parameters ``(c, phi)``; 2 x 2."""

    names = ("c", "phi")

    def check_params(self, theta: ArrayLike) -> Array:
        return _vector("theta (c, phi)", theta, 2)

    def matrix(self, theta: ArrayLike) -> Array:
        c, phi = self.check_params(theta)
        return c * rotation(phi)

    def jacobian(self, theta: ArrayLike) -> Array:
        c, phi = self.check_params(theta)
        U = rotation(phi)
        dU = rotation(phi + np.pi / 2)  # d/dphi U(phi) = U(phi + pi/2)
        return np.stack([U, c * dU])

    def jacobian_derivative(self, theta: ArrayLike, dtheta: ArrayLike) -> Array:
        """Derivative of :meth:`jacobian` along ``dtheta``, shape (2, 2, 2) (for Hessians over theta)."""
        c, phi = self.check_params(theta)
        dc, dphi = _vector("dtheta (c, phi)", dtheta, 2)
        U, dU = rotation(phi), rotation(phi + np.pi / 2)  # U'' = -U
        return np.stack([dphi * dU, dc * dU - c * dphi * U])

    def __repr__(self) -> str:
        return "Rotation()"


class FullMatrix:
    """An unconstrained ``m x n`` controller flattened row-major into ``theta``."""

    def __init__(self, m: int, n: int) -> None:
        m, n = check_int("FullMatrix m", m, None), check_int("FullMatrix n", n, None)
        if m < 1 or n < 1:
            raise ShapeError(f"FullMatrix needs m, n >= 1, got ({m}, {n})")
        self.m, self.n = m, n

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f"C[{i},{j}]" for i in range(self.m) for j in range(self.n))

    def check_params(self, theta: ArrayLike) -> Array:
        return _vector("theta", theta, self.m * self.n)

    def matrix(self, theta: ArrayLike) -> Array:
        return as_matrix("C", self.check_params(theta).reshape(self.m, self.n))

    def jacobian(self, theta: ArrayLike) -> Array:
        self.check_params(theta)
        return np.eye(self.m * self.n).reshape(self.m * self.n, self.m, self.n)

    def jacobian_derivative(self, theta: ArrayLike, dtheta: ArrayLike) -> Array:
        """Derivative of :meth:`jacobian` along ``dtheta``: zero (``C`` is linear in ``theta``)."""
        self.check_params(theta)
        _vector("dtheta", dtheta, self.m * self.n)
        return np.zeros((self.m * self.n, self.m, self.n))

    def __repr__(self) -> str:
        return f"FullMatrix({self.m}, {self.n})"
