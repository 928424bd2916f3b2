"""Exact zero-order-hold discretisation of a continuous-time linear world with process noise.

A continuous-time world ``ds = (A s + B a) dt + dW`` with a Wiener process of intensity
``Q`` (``E dW dW^T = Q dt``) and a motor value ``a`` held constant over each sampling
interval ``dt`` (zero-order hold) is, at the sampling instants, exactly the discrete
loop of the paper (Eq. 6-8) ``s[k+1] = T s[k] + V a[k] + rho[k]`` with

* ``T = expm(A dt)``,
* ``V = (integral_0^dt expm(A s) ds) B``, read off the block exponential
  ``expm([[A, B], [0, 0]] dt) = [[T, V], [0, I]]``,
* ``Sr = Cov(rho) = integral_0^dt expm(A s) Q expm(A^T s) ds``, by Van Loan's method
  (C. F. Van Loan, "Computing integrals involving the matrix exponential", IEEE TAC 23,
  1978): ``expm([[-A, Q], [0, A^T]] h) = [[F11, F12], [0, F22]]`` gives the integral over
  ``h`` as ``F22^T F12``; taken over a short ``h = dt / 2^k`` and scaled and squared to
  ``dt`` (stiff ``A`` would overflow ``expm(-A dt)``).

Motor noise ``kappa`` is drawn once per step and held with the motor value, so its
covariance ``Sk`` is a per-step covariance and enters ``D = V Sk V^T + Sr`` (Eq. 9) as is.
Nothing here imports python-control.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, ShapeError
from pictl._lazy import sla
from pictl.checks import as_matrix, check_covariance

__all__ = ["ZOHModel", "zoh_discretize", "zoh_matrices", "van_loan_noise", "check_dt"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ZOHModel:
    """The exact sampled model of a continuous-time world.

    Attributes
    ----------
    T : ndarray, shape (n, n)
        ``expm(A dt)``.
    V : ndarray, shape (n, m)
        ``integral_0^dt expm(A s) ds B``.
    sensor_noise : ndarray, shape (n, n)
        Van Loan's ``integral_0^dt expm(A s) Q expm(A^T s) ds``.
    dt : float
        Sampling interval.
    """

    T: Array
    V: Array
    sensor_noise: Array
    dt: float


def check_dt(dt: object, name: str = "dt") -> float:
    """Return ``dt`` as a finite float > 0, or raise :class:`pictl.InvalidParameterError`."""
    if isinstance(dt, (bool, np.bool_)) or not isinstance(dt, (int, float, np.integer, np.floating)):
        raise InvalidParameterError(f"{name} must be a sampling interval in seconds (a number > 0), got {dt!r:.40}")
    try:
        v = float(dt)
    except OverflowError:  # an int beyond the float range
        v = math.inf
    if not math.isfinite(v) or v <= 0:
        raise InvalidParameterError(f"{name} must be a finite sampling interval > 0 (seconds), got {dt!r:.40}")
    return v


def _check_A_B(A: ArrayLike, B: ArrayLike) -> tuple[Array, Array]:
    A_arr = as_matrix("A", A)
    n = A_arr.shape[0]
    if A_arr.shape[1] != n or n < 1:
        raise ShapeError(f"A must be square (n, n) with n >= 1, got shape {A_arr.shape}")
    B_arr = as_matrix("B", B)
    if B_arr.shape[0] != n or B_arr.shape[1] < 1:
        raise ShapeError(f"B must have shape (n, m) with n = {n} rows (like A) and m >= 1, got {B_arr.shape}")
    return A_arr, B_arr


def zoh_matrices(A: ArrayLike, B: ArrayLike, dt: float) -> tuple[Array, Array]:
    """``T = expm(A dt)`` and ``V = integral_0^dt expm(A s) ds B`` (zero-order hold).

    Both come from one block exponential ``expm([[A, B], [0, 0]] dt) = [[T, V], [0, I]]``,
    which stays exact for singular ``A`` (integrators), where ``A^-1 (T - I) B`` does not exist.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Continuous-time state matrix.
    B : array_like, shape (n, m)
        Continuous-time input matrix.
    dt : float
        Sampling interval (> 0).

    Returns
    -------
    T, V : ndarray
    """
    A_arr, B_arr = _check_A_B(A, B)
    h = check_dt(dt)
    n, m = B_arr.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A_arr * h
    M[:n, n:] = B_arr * h
    E = sla.expm(M)
    return E[:n, :n].copy(), E[:n, n:].copy()


#: Largest ``|A h|`` (1-norm) of the first step of the doubling in :func:`van_loan_noise`.
_VAN_LOAN_STEP = 0.5


def van_loan_noise(A: ArrayLike, Q: ArrayLike, dt: float) -> Array:
    """Covariance ``integral_0^dt expm(A s) Q expm(A^T s) ds`` of the noise gathered over one step.

    Van Loan's block exponential ``expm([[-A, Q], [0, A^T]] h) = [[F11, F12], [0, F22]]``
    (integral ``F22^T F12``) holds ``expm(-A h)``, which overflows or loses every digit when
    ``|A| h`` is large (a stiff stable ``A``: ``exp(40)`` at ``A = -40``, ``dt = 1``). So it is
    used only on a short step ``h = dt / 2^k`` with ``|A h|_1 <= 1/2``, and the integral is
    scaled and squared exactly, for any ``A`` (Hurwitz or not)::

        S(2h) = S(h) + expm(A h) S(h) expm(A h)^T,     expm(2 A h) = expm(A h)^2.

    Every step adds positive semidefinite terms, so nothing cancels: the result is accurate
    to about ``(k + 1)`` roundings of its norm (measured against the continuous Lyapunov route
    ``Sc - T Sc T^T`` and quadrature, ``tests/pictl/test_discretization.py``).

    Parameters
    ----------
    A : array_like, shape (n, n)
        Continuous-time state matrix.
    Q : array_like, shape (n, n)
        Intensity of the process noise (``E dW dW^T = Q dt``), symmetric positive semidefinite.
    dt : float
        Sampling interval (> 0).

    Returns
    -------
    ndarray, shape (n, n)

    Raises
    ------
    InvalidParameterError
        ``dt``: the integral overflows double precision (an unstable ``A`` over a long ``dt``).
    """
    A_arr = as_matrix("A", A)
    n = A_arr.shape[0]
    if A_arr.shape[1] != n or n < 1:
        raise ShapeError(f"A must be square (n, n) with n >= 1, got shape {A_arr.shape}")
    Q_arr = check_covariance("process_noise", as_matrix("process_noise", Q, n, n))
    h = check_dt(dt)
    norm = float(np.linalg.norm(A_arr, 1)) * h
    k = max(0, math.ceil(math.log2(norm / _VAN_LOAN_STEP))) if norm > _VAN_LOAN_STEP else 0
    h0 = math.ldexp(h, -k)  # dt / 2^k, exact
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A_arr * h0
    M[:n, n:] = Q_arr * h0
    M[n:, n:] = A_arr.T * h0
    E = sla.expm(M)
    S = E[n:, n:].T @ E[:n, n:]
    F = E[n:, n:].T  # expm(A h0)
    with np.errstate(over="ignore", invalid="ignore"):
        for _ in range(k):
            S = S + F @ S @ F.T
            S = 0.5 * (S + S.T)
            F = F @ F
    if not np.all(np.isfinite(S)):
        raise InvalidParameterError(
            f"dt: the noise integral over dt = {h:g} overflows double precision (A has an eigenvalue with real part "
            f"{float(np.max(np.linalg.eigvals(A_arr).real)):.6g} > 0: the state grows by exp({norm:.3g}) per step)"
        )
    S = 0.5 * (S + S.T)
    # a-posteriori check of the identity A S + S A^T = T Q T^T - Q (T = expm(A dt)), which the
    # exact integral satisfies for every A: its relative residual is the backward error
    res = A_arr @ S + S @ A_arr.T + Q_arr - F @ Q_arr @ F.T
    scale = 2.0 * float(np.linalg.norm(A_arr)) * float(np.linalg.norm(S)) + 2.0 * float(np.linalg.norm(Q_arr)) + 1e-300
    backward = float(np.linalg.norm(res)) / scale
    if not backward <= NOISE_ACCURACY:
        raise InvalidParameterError(
            f"dt: the noise integral over dt = {h:g} is not accurate in double precision (relative residual "
            f"{backward:.1e} > {NOISE_ACCURACY:g}; |A| dt = {norm:.3g}: the world is too stiff for this dt)"
        )
    return S


#: Largest relative residual of the noise integral's defining identity that is accepted.
NOISE_ACCURACY = 1e-9


def zoh_discretize(A: ArrayLike, B: ArrayLike, process_noise: ArrayLike, dt: float) -> ZOHModel:
    """Exact sampled model ``(T, V, Sr)`` of ``ds = (A s + B a) dt + dW`` under zero-order hold.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    process_noise : array_like, shape (n, n)
        Intensity ``Q`` of the Wiener process (a covariance per unit time).
    dt : float
        Sampling interval in seconds (> 0).

    Returns
    -------
    ZOHModel

    Raises
    ------
    ShapeError, NonFiniteError, NoiseCovarianceError, InvalidParameterError
        Bad matrices or a bad ``dt``.

    Examples
    --------
    >>> import numpy as np
    >>> z = zoh_discretize([[0.0]], [[1.0]], [[2.0]], 0.5)   # integrator: T = 1, V = dt, Sr = Q dt
    >>> float(z.T[0, 0]), float(z.V[0, 0]), float(z.sensor_noise[0, 0])
    (1.0, 0.5, 1.0)
    """
    h = check_dt(dt)
    T, V = zoh_matrices(A, B, h)
    Sr = van_loan_noise(A, process_noise, h)
    return ZOHModel(T, V, Sr, h)
