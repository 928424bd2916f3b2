"""Input checks shared by the pictl modules (shape, finiteness, covariance tests)."""

from __future__ import annotations

import numbers

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import (
    InvalidParameterError,
    NoiseCovarianceError,
    NonFiniteError,
    ShapeError,
)

__all__ = [
    "as_matrix",
    "as_square_stack",
    "check_covariance",
    "check_tau",
    "check_positive",
    "check_nonnegative",
    "SYMMETRY_RTOL",
]

#: Relative tolerance under which an asymmetric covariance is symmetrised silently.
SYMMETRY_RTOL = 1e-8


def _to_float_array(name: str, value: ArrayLike) -> NDArray[np.float64]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a real numeric array, got {type(value).__name__}: {exc}") from None
    return arr


def as_matrix(
    name: str,
    value: ArrayLike,
    rows: int | None = None,
    cols: int | None = None,
) -> NDArray[np.float64]:
    """Return ``value`` as a finite 2-D float array, checking its shape.

    Parameters
    ----------
    name : str
        Argument name used in error messages.
    value : array_like
        The matrix.
    rows, cols : int, optional
        Required number of rows / columns.

    Raises
    ------
    ShapeError
        Not 2-D, or the wrong size.
    NonFiniteError
        Contains NaN or infinity.
    """
    arr = _to_float_array(name, value)
    if arr.ndim != 2:
        raise ShapeError(f"{name} must be a 2-D matrix, got an array of shape {arr.shape}")
    want_r = "any" if rows is None else rows
    want_c = "any" if cols is None else cols
    if (rows is not None and arr.shape[0] != rows) or (cols is not None and arr.shape[1] != cols):
        raise ShapeError(f"{name} must have shape ({want_r}, {want_c}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} contains NaN or infinite entries")
    return arr


def as_square_stack(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """Return ``value`` as a finite float array of shape ``(..., n, n)``."""
    arr = _to_float_array(name, value)
    if arr.ndim < 2 or arr.shape[-1] != arr.shape[-2]:
        raise ShapeError(f"{name} must be a square matrix or a stack (..., n, n), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} contains NaN or infinite entries")
    return arr


def check_covariance(
    name: str,
    value: NDArray[np.float64],
    *,
    definite: bool = False,
) -> NDArray[np.float64]:
    """Check that ``value`` is a symmetric positive (semi)definite matrix (or stack).

    Asymmetry up to :data:`SYMMETRY_RTOL` relative to the largest entry is removed
    by symmetrisation; more raises.

    Raises
    ------
    NoiseCovarianceError
        Asymmetric beyond tolerance, or with a negative eigenvalue (or a non-positive
        one when ``definite``).
    """
    scale = float(np.max(np.abs(value))) if value.size else 0.0
    asym = float(np.max(np.abs(value - np.swapaxes(value, -1, -2)))) if value.size else 0.0
    if asym > SYMMETRY_RTOL * max(scale, 1e-300):
        raise NoiseCovarianceError(
            f"{name} must be symmetric: largest |{name} - {name}^T| entry is {asym:.3g} "
            f"(relative {asym / max(scale, 1e-300):.3g}, tolerance {SYMMETRY_RTOL:g})"
        )
    sym = 0.5 * (value + np.swapaxes(value, -1, -2))
    eig = np.linalg.eigvalsh(sym)
    lo = float(np.min(eig)) if eig.size else 0.0
    tol = 1e-12 * max(scale, 1e-300)
    if lo < -tol:
        raise NoiseCovarianceError(
            f"{name} must be positive semidefinite, but its smallest eigenvalue is {lo:.3g}"
        )
    if definite and lo <= tol:
        raise NoiseCovarianceError(f"{name} must be positive definite, but its smallest eigenvalue is {lo:.3g}")
    return sym


def check_tau(tau: object) -> int:
    """Return ``tau`` as an int >= 1, or raise :class:`InvalidParameterError`."""
    if isinstance(tau, bool) or not isinstance(tau, numbers.Integral):
        if isinstance(tau, numbers.Real) and float(tau).is_integer() and not isinstance(tau, bool):
            tau = int(tau)  # 2.0 is accepted as 2
        else:
            raise InvalidParameterError(f"tau must be an integer >= 1, got {tau!r}")
    if int(tau) < 1:
        raise InvalidParameterError(f"tau must be an integer >= 1, got {tau!r}")
    return int(tau)


def _check_real(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InvalidParameterError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not np.isfinite(v):
        raise InvalidParameterError(f"{name} must be finite, got {value!r}")
    return v


def check_positive(name: str, value: object) -> float:
    """Return ``value`` as a finite float > 0, or raise :class:`InvalidParameterError`."""
    v = _check_real(name, value)
    if v <= 0:
        raise InvalidParameterError(f"{name} must be > 0, got {value!r}")
    return v


def check_nonnegative(name: str, value: object) -> float:
    """Return ``value`` as a finite float >= 0, or raise :class:`InvalidParameterError`."""
    v = _check_real(name, value)
    if v < 0:
        raise InvalidParameterError(f"{name} must be >= 0, got {value!r}")
    return v
