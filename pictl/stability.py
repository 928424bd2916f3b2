"""Stability of the closed loop: the one home of pictl's stability tests (Eq. 12, 13).

The loop ``s[t+1] = R s[t] + xi`` has a stationary distribution iff the spectral radius of
``R`` is below 1. :func:`spectral_radius` computes it (closed forms for 1 x 1 and 2 x 2
stacks), :func:`stable_2x2` is the Jury test without square roots, :func:`stable_mask` the
test for any stack and :func:`check_stable` raises :class:`~pictl.UnstableLoopError`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import UnstableLoopError
from pictl.checks import as_square_stack

__all__ = ["check_stable", "spectral_radius", "stable_2x2", "stable_mask"]

Array = NDArray[np.float64]


def spectral_radius(R: ArrayLike) -> Array | float:
    """Largest eigenvalue modulus of ``R`` (or of each matrix of a stack ``(..., n, n)``).

    The loop has a stationary distribution (Eq. 12, 13) iff this is below 1.

    Parameters
    ----------
    R : array_like, shape (..., n, n)
        Closed-loop operator(s).

    Returns
    -------
    float or ndarray of shape (...)

    Notes
    -----
    1 x 1 and 2 x 2 stacks use closed forms (the roots of ``z^2 - tr R z + det R``),
    larger ones ``numpy.linalg.eigvals``.
    """
    R = as_square_stack("R", R)
    if R.shape[-2:] == (1, 1):
        out = np.abs(R[..., 0, 0])
    elif R.shape[-2:] == (2, 2):
        tr = R[..., 0, 0] + R[..., 1, 1]
        det = R[..., 0, 0] * R[..., 1, 1] - R[..., 0, 1] * R[..., 1, 0]
        disc = tr * tr / 4.0 - det
        sq = np.sqrt(np.abs(disc))
        real_rad = np.abs(tr) / 2.0 + sq  # max(|tr/2 + sq|, |tr/2 - sq|)
        cplx_rad = np.sqrt(np.abs(det))
        out = np.where(disc >= 0, real_rad, cplx_rad)
    else:
        out = np.max(np.abs(np.linalg.eigvals(R)), axis=-1)
    return float(out) if np.ndim(out) == 0 else out


def stable_2x2(t: Array | float, p: Array | float) -> NDArray[np.bool_] | bool:
    """Jury test: both roots of ``z^2 - t z + p`` lie strictly inside the unit circle.

    For a 2 x 2 matrix with trace ``t`` and determinant ``p`` this is
    ``|p| < 1`` and ``|t| < 1 + p``, i.e. spectral radius < 1, without square roots.
    """
    e = 1.0 + p
    return (e - t > 0.0) & (e + t > 0.0) & (1.0 - p > 0.0)


def stable_mask(R: ArrayLike) -> NDArray[np.bool_]:
    """Which matrices of ``R`` (one ``(n, n)`` or a stack ``(..., n, n)``) have spectral radius < 1.

    Parameters
    ----------
    R : array_like, shape (..., n, n)
        Closed-loop operator(s).

    Returns
    -------
    ndarray of bool, shape (...)

    Notes
    -----
    1 x 1: ``|r| < 1``; 2 x 2: the Jury test :func:`stable_2x2` (no square roots);
    larger: ``|R|_F < 1`` suffices, :func:`spectral_radius` is computed only for the rest.
    """
    R = as_square_stack("R", R)
    n = R.shape[-1]
    if n == 1:
        return np.asarray(np.abs(R[..., 0, 0]) < 1.0)
    if n == 2:
        tr = R[..., 0, 0] + R[..., 1, 1]
        det = R[..., 0, 0] * R[..., 1, 1] - R[..., 0, 1] * R[..., 1, 0]
        return np.asarray(stable_2x2(tr, det))
    ok = np.asarray(np.sum(R * R, axis=(-2, -1)) < 1.0)
    if not np.all(ok):
        rest = ~ok
        ok[rest] = np.asarray(spectral_radius(R[rest])) < 1.0
    return ok


def check_stable(rho: Array | float, what: str = "closed loop R") -> None:
    """Raise :class:`UnstableLoopError` if any spectral radius in ``rho`` is >= 1.

    Parameters
    ----------
    rho : float or ndarray
        Spectral radius (or radii of a stack).
    what : str
        What the radius belongs to, for the message.

    Raises
    ------
    UnstableLoopError
        Carrying the largest radius; for a stack the message gives the count and the
        index of the first unstable matrix.
    """
    rho_arr = np.asarray(rho, dtype=float)
    if rho_arr.size and not np.all(rho_arr < 1.0):
        _raise_unstable(rho_arr, ~(rho_arr < 1.0), what)


def _raise_unstable(rho: ArrayLike, bad: ArrayLike, what: str = "closed loop R") -> None:
    bad = np.asarray(bad, dtype=bool)
    rho = np.asarray(rho, dtype=float)
    worst = float(np.max(np.where(np.isnan(rho), np.inf, rho)[bad])) if bad.ndim else float(rho)
    if rho.ndim == 0:
        raise UnstableLoopError(
            f"{what} is unstable: spectral radius {worst:.6g} >= 1, so no stationary covariance exists (Eq. 13)",
            worst,
        )
    count = int(np.count_nonzero(bad))
    first = tuple(int(i) for i in np.argwhere(bad)[0])
    raise UnstableLoopError(
        f"{what}: {count} of {bad.size} matrices are unstable (first at index {first}); "
        f"largest spectral radius {worst:.6g} >= 1, so no stationary covariance exists (Eq. 13). "
        "Pass on_unstable='nan' to mark them NaN instead.",
        worst,
    )


