"""Controllability and stabilisability of a loop (PBH tests) and a stabilising controller.

One tolerance policy serves every consumer (both backends, the learning experiments, the
trade-off curves): an eigenvalue ``lam`` of ``T`` counts as *unstable* when
``|lam| >= 1 - UNIT_CIRCLE_TOL``, and as *uncontrollable* when the smallest singular value
of the PBH matrix ``[T - lam I, V]`` is at most ``PBH_RTOL`` times
``max(1, ||T||_2, ||V||_2)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pictl._errors import InvalidParameterError
from pictl._lazy import sla
from pictl.loop import LinearLoop, check_loop
from pictl.lyapunov import spectral_radius

__all__ = [
    "PBH_RTOL",
    "UNIT_CIRCLE_TOL",
    "controllable",
    "riccati_gain",
    "stabilizable",
    "stabilizing_controller",
    "uncontrollable_modes",
]

Array = NDArray[np.float64]

#: Relative threshold on the smallest singular value of ``[T - lam I, V]``.
PBH_RTOL = 1e-10
#: Eigenvalues with modulus at least ``1 - UNIT_CIRCLE_TOL`` count as unstable.
UNIT_CIRCLE_TOL = 1e-12


def uncontrollable_modes(loop: LinearLoop, *, unstable_only: bool = False) -> NDArray[np.complex128]:
    """Eigenvalues of ``T`` that no controller ``C`` can move (PBH test).

    Parameters
    ----------
    loop : LinearLoop
    unstable_only : bool
        Report only modes with ``|lam| >= 1 - UNIT_CIRCLE_TOL`` (those that make the loop
        unstabilisable).

    Returns
    -------
    ndarray of complex
        The uncontrollable eigenvalues (empty when there are none).
    """
    loop = check_loop(loop)
    if not isinstance(unstable_only, (bool, np.bool_)):
        raise InvalidParameterError(f"unstable_only must be True or False, got {unstable_only!r:.40}")
    T, V = loop.T, loop.V
    n = T.shape[0]
    scale = max(1.0, float(np.linalg.norm(T, 2)), float(np.linalg.norm(V, 2)))
    bad: list[complex] = []
    for lam in np.linalg.eigvals(T):
        if unstable_only and abs(lam) < 1.0 - UNIT_CIRCLE_TOL:
            continue
        M = np.hstack([T - lam * np.eye(n), V.astype(complex)])
        smin = float(np.linalg.svd(M, compute_uv=False)[-1])
        if smin <= PBH_RTOL * scale:
            bad.append(complex(lam))
    return np.asarray(bad, dtype=complex)


def controllable(loop: LinearLoop) -> bool:
    """Whether ``(T, V)`` is controllable: every eigenvalue of ``T`` passes the PBH test.

    Then the closed-loop poles of ``R = T + V C`` (Eq. 10) can be placed anywhere.
    """
    return uncontrollable_modes(loop).size == 0


def stabilizable(loop: LinearLoop) -> bool:
    """Whether some controller ``C`` makes ``R = T + V C`` stable (spectral radius < 1).

    PBH test on the eigenvalues of ``T`` on or outside the unit circle; only then does a
    stationary covariance (Eq. 13) and a finite PI (Eq. 16) exist for some ``C``.
    """
    return uncontrollable_modes(loop, unstable_only=True).size == 0


def riccati_gain(T: Array, B: Array, Q: Array, R: Array) -> Array | None:
    """The LQR gain ``G = -(R + B^T X B)^-1 B^T X T`` of the stabilising DARE solution (``T + B G`` stable), or None."""
    try:
        X = sla.solve_discrete_are(T, B, Q, R)
        G = -np.linalg.solve(R + B.T @ X @ B, B.T @ X @ T)
    except (np.linalg.LinAlgError, ValueError):
        return None
    if not np.all(np.isfinite(G)) or float(spectral_radius(T + B @ G)) >= 1.0:
        return None
    return G


def stabilizing_controller(loop: LinearLoop) -> Array | None:
    """A controller ``C`` (shape (m, n)) with spectral radius of ``T + V C`` below 1.

    ``C = 0`` when ``T`` is already stable, else the discrete LQR gain with unit weights
    (``scipy.linalg.solve_discrete_are``), in pictl's sign convention ``a = C s``.

    Returns
    -------
    ndarray or None
        None when the loop is not stabilisable (or the Riccati solve fails numerically).
    """
    loop = check_loop(loop)
    T, V = loop.T, loop.V
    n, m = V.shape
    if float(spectral_radius(T)) < 1.0:
        return np.zeros((m, n))
    if not stabilizable(loop):
        return None
    for rho in (1.0, 1e-2, 1e2):
        C = riccati_gain(T, V, np.eye(n), rho * np.eye(m))
        if C is not None:
            return C
    return None
