"""The least state power and the least motor power any stabilising controller achieves.

``min_C Tr Sigma(C)`` and ``min_C E|a|^2`` (Eq. 13, 28) are LQR problems with one weight zero,
solved by the discrete algebraic Riccati equation. They are the floors below which a budget
``StatePower() <= P`` or ``MotorPower() <= P`` is infeasible, and where trade-off curves start.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pictl._errors import InvalidParameterError
from pictl.controllability import riccati_gain, stabilizable
from pictl.loop import LinearLoop, check_loop
from pictl.objectives import MotorPower, StatePower
from pictl.stability import spectral_radius

__all__ = ["least_power"]

Array = NDArray[np.float64]


def _range_basis(V: Array) -> Array:
    """Orthonormal basis of range(V) (n x r)."""
    U, s, _ = np.linalg.svd(V, full_matrices=False)
    r = int(np.sum(s > 1e-12 * max(1.0, float(s[0]) if s.size else 1.0)))
    return U[:, :r]


def least_power(loop: LinearLoop, term: StatePower | MotorPower) -> tuple[float, Array]:
    """The smallest budget any stabilising controller meets, and a controller attaining it.

    Parameters
    ----------
    loop : pictl.LinearLoop
    term : pictl.StatePower or pictl.MotorPower

    Returns
    -------
    P_min : float
        ``min_C Tr Sigma(C)`` (the minimum-variance controller; Eq. 13) or
        ``min_C E|a|^2 = Tr(C Sigma C^T) + Tr Sk`` over stabilising ``C``.
    C : ndarray, shape (m, n)
        The minimiser.

    Raises
    ------
    InvalidParameterError
        ``loop`` is not stabilisable (:func:`pictl.stabilizable`), so no budget is feasible, or
        the Riccati equation could not be solved.

    Notes
    -----
    ``StatePower``: with ``U`` an orthonormal basis of range(V), ``V C`` ranges over ``U G``, and
    the stationary ``E|s|^2`` is the average cost of an LQR with state weight I and motor weight
    0 on ``(T, U)``; its Riccati gain ``G`` gives ``C = V^+ U G``. ``MotorPower``: ``C = 0`` when
    ``T`` is stable (then ``E|a|^2 = Tr Sk`` is the least possible), else the LQR with state
    weight 0 and motor weight I: the minimal-energy stabilising controller (it mirrors the
    unstable poles into the unit disc). With an eigenvalue of ``T`` on the unit circle the
    infimum is not attained; a tiny state weight (1e-9) then gives a controller just above it.
    """
    loop = check_loop(loop)
    if not isinstance(term, (StatePower, MotorPower)):
        raise InvalidParameterError(f"term must be pictl.StatePower() or pictl.MotorPower(), got {term!r:.60}")
    if not stabilizable(loop):
        raise InvalidParameterError(
            "loop: (T, V) is not stabilisable (pictl.stabilizable): no controller gives a stationary loop, so no "
            f"budget on {term!r} is feasible"
        )
    T, V, n, m = loop.T, loop.V, loop.n, loop.m
    C: Array | None
    if isinstance(term, StatePower):
        U = _range_basis(V)
        G = riccati_gain(T, U, np.eye(n), np.zeros((U.shape[1], U.shape[1])))
        if G is None:  # pragma: no cover - a tiny motor weight as a fallback
            G = riccati_gain(T, U, np.eye(n), 1e-9 * np.eye(U.shape[1]))
        C = None if G is None else np.linalg.pinv(V) @ U @ G
    elif float(spectral_radius(T)) < 1.0:
        C = np.zeros((m, n))
    else:
        C = None
        for q in (0.0, 1e-9, 1e-6):
            C = riccati_gain(T, V, q * np.eye(n), np.eye(m))
            if C is not None:
                break
    if C is None:
        raise InvalidParameterError(f"loop: the Riccati equation for the least {term!r} could not be solved")
    return float(term.value(loop, C)), C
