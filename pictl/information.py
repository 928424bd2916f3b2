"""Exact predictive information of the linear loop (Eq. 15, 16, 21, 34-38).

All functions accept a single matrix ``(n, n)`` or a stack ``(..., n, n)``;
2 x 2 stacks take closed-form paths (the paper's landscapes are 2 x 2).
Information is in nats.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import NoiseCovarianceError, ShapeError
from pictl._validation import SYMMETRY_RTOL, as_square_stack, check_covariance, check_tau
from pictl.loop import LinearLoop
from pictl.lyapunov import spectral_radius, stationary_covariance

__all__ = [
    "predictive_information",
    "conditional_covariance",
    "state_entropy",
    "conditional_entropy",
    "whitened_operator",
    "pi_from_whitened",
    "logdet_spd",
    "LoopAnalysis",
    "analyze",
]

Array = NDArray[np.float64]
_GAUSS = 0.5 * np.log(2.0 * np.pi * np.e)  # entropy constant per dimension


def logdet_spd(X: ArrayLike) -> Array | float:
    """``ln det X`` of a symmetric positive definite matrix or stack (Cholesky; 2 x 2 closed form)."""
    X = np.asarray(X, dtype=float)
    if X.shape[-2:] == (2, 2):
        det = X[..., 0, 0] * X[..., 1, 1] - X[..., 0, 1] * X[..., 1, 0]
        with np.errstate(invalid="ignore", divide="ignore"):
            out = np.log(np.where(det > 0, det, np.nan))
    else:
        try:
            L = np.linalg.cholesky(X)
            out = 2.0 * np.sum(np.log(np.diagonal(L, axis1=-2, axis2=-1)), axis=-1)
        except np.linalg.LinAlgError:
            sign, out = np.linalg.slogdet(X)
            out = np.where(sign > 0, out, np.nan)
    return float(out) if np.ndim(out) == 0 else out


def _check_noise(D: ArrayLike, name: str = "D") -> Array:
    D = as_square_stack(name, D)
    if D.shape[-2:] == (2, 2):
        scale = np.max(np.abs(D))
        if np.max(np.abs(D[..., 0, 1] - D[..., 1, 0])) > SYMMETRY_RTOL * max(scale, 1e-300):
            raise NoiseCovarianceError(f"{name} must be symmetric")
        D = 0.5 * (D + np.swapaxes(D, -1, -2))
        det = D[..., 0, 0] * D[..., 1, 1] - D[..., 0, 1] ** 2
        if not (np.all(D[..., 0, 0] > 0) and np.all(det > 0)):
            raise NoiseCovarianceError(
                f"{name} must be positive definite (else the predictive information is infinite, Eq. 16)"
            )
        return D
    return check_covariance(name, D, definite=True)


def _pair(R: ArrayLike, D: ArrayLike) -> tuple[Array, Array]:
    R = as_square_stack("R", R)
    D = _check_noise(D)
    if R.shape[-1] != D.shape[-1]:
        raise ShapeError(f"R is {R.shape[-2:]} but D is {D.shape[-2:]}: both must be n x n with the same n")
    return R, D


def _conditional(R: Array, D: Array, tau: int) -> Array:
    # Sigma_{t+tau|t} = sum_{k<tau} R^k D R^kT (Eq. 34), by the recursion Om_k = D + R Om_{k-1} R^T.
    Om = np.broadcast_to(D, np.broadcast_shapes(R.shape, D.shape)).copy()
    for _ in range(tau - 1):
        Om = D + R @ Om @ np.swapaxes(R, -1, -2)
    return 0.5 * (Om + np.swapaxes(Om, -1, -2))


def conditional_covariance(R: ArrayLike, D: ArrayLike, tau: int = 1) -> Array:
    """Covariance of ``s[t+tau]`` given ``s[t]``: ``sum_{k<tau} R^k D R^kT`` (Eq. 34).

    Equals ``Sigma - R^tau Sigma R^tauT`` (the tau-step Lyapunov equation of the
    appendix) but is summed directly, so it stays accurate near the stability boundary.
    """
    R, D = _pair(R, D)
    return _conditional(R, D, check_tau(tau))


def predictive_information(
    R: ArrayLike,
    D: ArrayLike,
    tau: int = 1,
    *,
    on_unstable: str = "raise",
) -> Array | float:
    """Exact predictive information ``I(S_{t+tau}; S_t)`` in nats (Eq. 16, 36).

    ``I_tau = 1/2 ln det Sigma - 1/2 ln det Sigma_{t+tau|t}``, with ``Sigma`` the
    stationary covariance (Eq. 13) and ``Sigma_{t+tau|t}`` from Eq. 34. For
    ``tau = 1`` this is Eq. 16, ``1/2 ln det Sigma - 1/2 ln det D``.

    Parameters
    ----------
    R : array_like, shape (..., n, n)
        Closed-loop operator(s) ``R = T + V C``.
    D : array_like, shape (..., n, n)
        Effective noise covariance(s), positive definite, broadcastable against ``R``.
    tau : int, default 1
        Lead time, an integer >= 1.
    on_unstable : {"raise", "nan"}
        Unstable loops raise :class:`UnstableLoopError` or give NaN.

    Returns
    -------
    float or ndarray of shape (...)

    Examples
    --------
    >>> import numpy as np, pictl
    >>> round(pictl.predictive_information([[0.9]], [[1.0]]), 6)
    0.830366
    """
    tau = check_tau(tau)
    R, D = _pair(R, D)
    Sigma = stationary_covariance(R, D, on_unstable=on_unstable)
    Om = D if tau == 1 else _conditional(R, D, tau)
    out = 0.5 * (np.asarray(logdet_spd(Sigma)) - np.asarray(logdet_spd(Om)))
    return float(out) if np.ndim(out) == 0 else out


def state_entropy(Sigma: ArrayLike) -> Array | float:
    """Differential entropy ``H(S) = 1/2 ln det Sigma + n/2 ln(2 pi e)`` in nats.

    The paper prints the constant as ``n/2 ln 2 pi e^2``; the Gaussian constant is
    ``n/2 ln(2 pi e)``. Constants cancel in the PI either way.
    """
    Sigma = as_square_stack("Sigma", Sigma)
    out = np.asarray(logdet_spd(Sigma)) * 0.5 + Sigma.shape[-1] * _GAUSS
    return float(out) if np.ndim(out) == 0 else out


def conditional_entropy(R: ArrayLike, D: ArrayLike, tau: int = 1) -> Array | float:
    """``H(S_{t+tau} | S_t) = 1/2 ln det Sigma_{t+tau|t} + n/2 ln(2 pi e)`` (Eq. 15, 35)."""
    Om = conditional_covariance(R, D, tau)
    out = 0.5 * np.asarray(logdet_spd(Om)) + Om.shape[-1] * _GAUSS
    return float(out) if np.ndim(out) == 0 else out


def _sym_sqrt(Sigma: Array) -> tuple[Array, Array]:
    w, Q = np.linalg.eigh(Sigma)
    w = np.maximum(w, 0.0)
    sq = (Q * np.sqrt(w)[..., None, :]) @ np.swapaxes(Q, -1, -2)
    isq = (Q / np.sqrt(w)[..., None, :]) @ np.swapaxes(Q, -1, -2)
    return sq, isq


def whitened_operator(R: ArrayLike, Sigma: ArrayLike, tau: int = 1) -> Array:
    """Pre-whitened operator ``W_tau = Sigma^{-1/2} R^tau Sigma^{1/2}`` (Eq. 21, 38).

    ``Sigma^{1/2}`` is the symmetric square root of the stationary covariance.
    """
    tau = check_tau(tau)
    R = as_square_stack("R", R)
    Sigma = as_square_stack("Sigma", Sigma)
    sq, isq = _sym_sqrt(Sigma)
    return isq @ np.linalg.matrix_power(R, tau) @ sq


def pi_from_whitened(W: ArrayLike) -> Array | float:
    """``I = -1/2 ln det(I - W W^T)`` (Eq. 21 for tau = 1, Eq. 37 for ``W_tau``)."""
    W = as_square_stack("W", W)
    eye = np.eye(W.shape[-1])
    out = -0.5 * np.asarray(logdet_spd(eye - W @ np.swapaxes(W, -1, -2)))
    return float(out) if np.ndim(out) == 0 else out


@dataclass(frozen=True)
class LoopAnalysis:
    """Information-theoretic summary of a loop under one controller.

    Attributes
    ----------
    tau : int
        Lead time of ``pi``.
    pi : float
        Exact ``I(S_{t+tau}; S_t)`` in nats (Eq. 16/36).
    state_entropy : float
        ``H(S)`` in nats.
    conditional_entropy : float
        ``H(S_{t+tau} | S_t)`` in nats (Eq. 15/35).
    spectral_radius : float
        Largest eigenvalue modulus of ``R``.
    stability_margin : float
        ``1 - spectral_radius``.
    R, Sigma : ndarray
        Closed loop and stationary covariance.
    """

    tau: int
    pi: float
    state_entropy: float
    conditional_entropy: float
    spectral_radius: float
    stability_margin: float
    R: Array
    Sigma: Array


def analyze(loop: LinearLoop, C: ArrayLike, tau: int = 1) -> LoopAnalysis:
    """PI, entropies and stability margin of ``loop`` under controller ``C``."""
    tau = check_tau(tau)
    R = loop.closed_loop(C)
    D = loop.noise_covariance
    rho = float(spectral_radius(R))
    Sigma = stationary_covariance(R, D)
    h = float(state_entropy(Sigma))
    hc = float(conditional_entropy(R, D, tau))
    return LoopAnalysis(tau, h - hc, h, hc, rho, 1.0 - rho, R, Sigma)
