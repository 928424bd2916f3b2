"""Extra controller parameterisations for learning, and recovering parameters from a matrix.

:class:`FixedGainRotation` is the paper's ``C = c U(phi)`` with the strength
``c`` held fixed, so that only the frequency ``phi`` learns (Sec 4.2.1: "valid as
long as we keep the strength factor c fixed"). :func:`params_from_matrix` inverts
:class:`pictl.Rotation`, :class:`pictl.FullMatrix` and :class:`FixedGainRotation`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, NonFiniteError, ShapeError
from pictl.checks import as_matrix, as_real_array, check_nonnegative
from pictl.controllers import FullMatrix, Parameterization, Rotation, rotation

__all__ = ["FixedGainRotation", "params_from_matrix", "rotation_params"]

Array = NDArray[np.float64]


class FixedGainRotation:
    """``C = c U(phi)`` with a fixed strength ``c`` (Sec 4.2.1); the only parameter is ``phi``.

    Parameters
    ----------
    c : float
        Fixed strength, >= 0.
    """

    names = ("phi",)

    def __init__(self, c: float) -> None:
        self.c = check_nonnegative("c", c)

    def check_params(self, theta: ArrayLike) -> Array:
        """Validate ``theta = (phi,)`` and return it as a float vector."""
        arr = as_real_array("theta (phi,)", theta).reshape(-1)
        if arr.size != 1:
            raise ShapeError(f"theta (phi,) must have 1 entry, got {arr.size}")
        if not np.all(np.isfinite(arr)):
            raise NonFiniteError("theta (phi,) contains NaN or infinite entries")
        return arr

    def matrix(self, theta: ArrayLike) -> Array:
        """``C = c U(phi)``, shape (2, 2)."""
        (phi,) = self.check_params(theta)
        return self.c * rotation(phi)

    def jacobian(self, theta: ArrayLike) -> Array:
        """``dC/dphi = c U(phi + pi/2)``, shape (1, 2, 2)."""
        (phi,) = self.check_params(theta)
        return (self.c * rotation(phi + np.pi / 2))[None]

    def jacobian_derivative(self, theta: ArrayLike, dtheta: ArrayLike) -> Array:
        """Derivative of :meth:`jacobian` along ``dtheta``: ``-c U(phi) dphi``, shape (1, 2, 2) (Hessians over phi)."""
        (phi,) = self.check_params(theta)
        (dphi,) = self.check_params(dtheta)
        return (-self.c * dphi * rotation(phi))[None]

    def params_from_matrix(self, C: ArrayLike) -> Array:
        """``phi`` of ``C = c U(phi)``; raises if ``C`` is not of that form with this ``c``."""
        c, phi = rotation_params(C)
        if not np.isclose(c, self.c, rtol=1e-8, atol=1e-12):
            raise InvalidParameterError(
                f"C0 has strength c = {c:.6g}, but this parameterisation fixes c = {self.c:.6g}"
            )
        return np.array([phi])

    def __repr__(self) -> str:
        return f"FixedGainRotation(c={self.c:g})"


def rotation_params(C: ArrayLike) -> tuple[float, float]:
    """``(c, phi)`` with ``C = c U(phi)``, ``c >= 0``; raises if ``C`` is not a scaled rotation."""
    M = as_matrix("C0", C, 2, 2)
    c = float(np.hypot(M[0, 0], M[1, 0]))
    phi = float(np.arctan2(M[1, 0], M[0, 0]))
    if not np.allclose(c * rotation(phi), M, rtol=1e-8, atol=1e-12 * max(1.0, c)):
        raise InvalidParameterError(
            "C0 is not of the form c U(phi) (Sec 4.1): pass the parameter vector (c, phi) instead"
        )
    return c, phi


def params_from_matrix(parameterization: Parameterization, C: ArrayLike) -> Array:
    """Parameters ``theta`` with ``parameterization.matrix(theta) == C``.

    Supports any object with a ``params_from_matrix`` method, :class:`pictl.Rotation`
    and :class:`pictl.FullMatrix`.

    Raises
    ------
    InvalidParameterError
        If ``C`` is not representable, or the parameterisation cannot be inverted
        (then pass the parameter vector itself).
    """
    inverse = getattr(parameterization, "params_from_matrix", None)
    if callable(inverse):
        return np.asarray(inverse(C), dtype=float)
    if isinstance(parameterization, Rotation):
        return np.array(rotation_params(C))
    if isinstance(parameterization, FullMatrix):
        return as_matrix("C0", C, parameterization.m, parameterization.n).reshape(-1).copy()
    raise InvalidParameterError(
        f"cannot recover the parameters of {parameterization!r} from a matrix: pass the parameter vector theta0"
    )
