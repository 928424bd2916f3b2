"""The paper's closed forms for PI, kept as named approximations (Eq. 19, 20, Sec 3.2.5).

They are exact only under conditions the paper does not always state:
Eq. 19/20 need isotropic noise ``D = sigma^2 I`` **and** a normal ``R``
(``R R^T = R^T R``). For ``R = [[0.5, 0.8], [0, 0.3]]``, ``D = I`` the exact PI is
0.508176 while Eq. 20 gives 1.579126. The trace form is a small-``R`` expansion.
Use :func:`pictl.predictive_information` for exact values.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, UnstableLoopError
from pictl.checks import as_square_stack, check_nonnegative, check_positive
from pictl.information import logdet_spd
from pictl.lyapunov import spectral_radius

__all__ = ["is_normal", "isotropic_pi", "isotropic_state_covariance", "isotropic_state_power", "trace_pi"]

Array = NDArray[np.float64]


def is_normal(R: ArrayLike, rtol: float = 1e-10) -> bool | Array:
    """Whether ``R R^T = R^T R`` within ``rtol`` (relative to ``|R|_F^2``).

    Eq. 19/20 are exact only for normal ``R`` (and isotropic noise).

    Parameters
    ----------
    R : array_like, shape (..., n, n)
        Matrix or stack.
    rtol : float, default 1e-10
        Tolerance on ``|R R^T - R^T R|_F / |R|_F^2``.

    Returns
    -------
    bool or ndarray of bool, shape (...)
    """
    R = as_square_stack("R", R)
    rtol = check_nonnegative("rtol", rtol)
    Rt = np.swapaxes(R, -1, -2)
    comm = np.linalg.norm(R @ Rt - Rt @ R, axis=(-2, -1))
    scale = np.linalg.norm(R, axis=(-2, -1)) ** 2
    out = comm <= rtol * np.maximum(scale, 1e-300)
    return bool(out) if np.ndim(out) == 0 else out


def _i_minus_rrt(R: Array) -> Array:
    """``I - R R^T``, checked positive definite (largest singular value of ``R`` below 1)."""
    eye = np.eye(R.shape[-1])
    M = eye - R @ np.swapaxes(R, -1, -2)
    n = R.shape[-1]
    if n == 1:
        ok = M[..., 0, 0] > 0
    elif n == 2:
        ok = (M[..., 0, 0] > 0) & (M[..., 0, 0] * M[..., 1, 1] - M[..., 0, 1] * M[..., 1, 0] > 0)
    else:
        ok = np.linalg.eigvalsh(M)[..., 0] > 0
    if not np.all(ok):
        worst = float(np.max(np.linalg.norm(R, ord=2, axis=(-2, -1))))
        raise UnstableLoopError(
            "Eq. 19/20 need all eigenvalues of R R^T below 1, but the largest singular value of R "
            f"is {worst:.6g} (Eq. 20 is undefined there even if R itself is stable)",
            float(np.max(spectral_radius(R))),
        )
    return M


def isotropic_pi(R: ArrayLike) -> Array | float:
    """Eq. 20: ``I ~ -1/2 ln det(I - R R^T)``.

    Exact only when ``D = sigma^2 I`` and ``R`` is normal; otherwise an approximation
    that can be far off (see module notes).

    Parameters
    ----------
    R : array_like, shape (..., n, n)
        Closed-loop operator(s), with all singular values below 1.

    Returns
    -------
    float or ndarray of shape (...)
        In nats.

    Raises
    ------
    UnstableLoopError
        If a singular value of ``R`` is >= 1 (Eq. 20 is undefined there).
    """
    R = as_square_stack("R", R)
    out = -0.5 * np.asarray(logdet_spd(_i_minus_rrt(R)))
    return float(out) if np.ndim(out) == 0 else out


def isotropic_state_covariance(R: ArrayLike, sigma2: float = 1.0) -> Array:
    """Eq. 19: ``Sigma ~ sigma^2 (I - R R^T)^{-1}`` (exact only for normal ``R``).

    Parameters
    ----------
    R : array_like, shape (..., n, n)
        Closed-loop operator(s), with all singular values below 1.
    sigma2 : float, default 1.0
        Noise variance of ``D = sigma^2 I``.

    Returns
    -------
    ndarray, shape (..., n, n)
    """
    s2 = check_positive("sigma2", sigma2)
    R = as_square_stack("R", R)
    return np.asarray(s2 * np.linalg.inv(_i_minus_rrt(R)), dtype=np.float64)


def isotropic_state_power(R: ArrayLike, sigma2: float = 1.0) -> Array | float:
    """``Tr Sigma`` from Eq. 19, ``sigma^2 Tr (I - R R^T)^{-1}`` (the appendix's penalty, Eq. 28).

    Parameters
    ----------
    R, sigma2
        As in :func:`isotropic_state_covariance`.

    Returns
    -------
    float or ndarray of shape (...)
    """
    out = np.trace(isotropic_state_covariance(R, sigma2), axis1=-2, axis2=-1)
    return float(out) if np.ndim(out) == 0 else out


def trace_pi(R: ArrayLike) -> Array | float:
    """Sec 3.2.5 trace approximation ``I ~ 1/2 Tr(R R^T)``, for strongly damped ``R``.

    The leading term of ``-1/2 ln det(I - R R^T)`` for small ``R`` (isotropic noise);
    far off once ``R`` is not small (``0.95 U(phi)``: 0.90 against the exact 2.33).

    Parameters
    ----------
    R : array_like, shape (..., n, n)
        Closed-loop operator(s).

    Returns
    -------
    float or ndarray of shape (...)
        In nats.
    """
    R = as_square_stack("R", R)
    if R.shape[-1] < 1:
        raise InvalidParameterError("R must be at least 1 x 1")
    out = 0.5 * np.sum(R * R, axis=(-2, -1))
    return float(out) if np.ndim(out) == 0 else out
