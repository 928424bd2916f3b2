"""Exact predictive information of the linear loop (Eq. 15, 16, 21, 34-38).

All functions accept a single matrix ``(n, n)`` or a stack ``(..., n, n)``;
2 x 2 stacks take closed-form paths (the paper's landscapes are 2 x 2).
Information is in nats.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, ShapeError
from pictl._validation import _to_float_array, as_square_stack, check_covariance, check_loop, check_tau
from pictl.loop import LinearLoop
from pictl.lyapunov import _raise_unstable, check_stable, spectral_radius, stationary_covariance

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
    """``ln det X`` of a symmetric positive definite matrix or stack.

    Parameters
    ----------
    X : array_like, shape (..., n, n)
        Symmetric matrix or stack.

    Returns
    -------
    float or ndarray of shape (...)
        ``ln det X``; NaN for every matrix that is not positive definite.

    Notes
    -----
    1 x 1 and 2 x 2 stacks use closed forms, larger ones Cholesky.
    """
    X = _to_float_array("X", X)  # NaN entries allowed: they give NaN (used by on_unstable="nan")
    if X.ndim < 2 or X.shape[-1] != X.shape[-2] or X.shape[-1] == 0:
        raise ShapeError(f"X must be a square matrix or a stack (..., n, n) with n >= 1, got shape {X.shape}")
    if X.shape[-2:] == (1, 1):
        x = X[..., 0, 0]
        with np.errstate(invalid="ignore", divide="ignore"):
            out = np.log(np.where(x > 0, x, np.nan))
    elif X.shape[-2:] == (2, 2):
        det = X[..., 0, 0] * X[..., 1, 1] - X[..., 0, 1] * X[..., 1, 0]
        with np.errstate(invalid="ignore", divide="ignore"):
            out = np.log(np.where((det > 0) & (X[..., 0, 0] > 0), det, np.nan))
    else:
        try:
            L = np.linalg.cholesky(X)
            out = 2.0 * np.sum(np.log(np.diagonal(L, axis1=-2, axis2=-1)), axis=-1)
        except np.linalg.LinAlgError:  # some matrix is not positive definite: find which
            w = np.linalg.eigvalsh(0.5 * (X + np.swapaxes(X, -1, -2)))
            pd = w[..., 0] > 0
            with np.errstate(invalid="ignore", divide="ignore"):
                out = np.where(pd, np.sum(np.log(np.where(pd[..., None], w, 1.0)), axis=-1), np.nan)
    return float(out) if np.ndim(out) == 0 else out


def _check_noise(D: ArrayLike, name: str = "D") -> Array:
    """``D`` as a symmetric positive definite stack, or a :class:`NoiseCovarianceError`."""
    return check_covariance(name, as_square_stack(name, D), definite=True, singular_error=True)


def _pair(R: ArrayLike, D: ArrayLike) -> tuple[Array, Array]:
    R = as_square_stack("R", R)
    D = _check_noise(D)
    if R.shape[-1] != D.shape[-1]:
        raise ShapeError(f"R is {R.shape[-2:]} but D is {D.shape[-2:]}: both must be n x n with the same n")
    return R, D


def _conditional(R: Array, D: Array, tau: int) -> Array:
    # Sigma_{t+tau|t} = sum_{k<tau} R^k D R^kT (Eq. 34), by the recursion Om_k = D + R Om_{k-1} R^T.
    Om = np.broadcast_to(D, np.broadcast_shapes(R.shape, D.shape)).copy()
    Rt = np.swapaxes(R, -1, -2)
    for _ in range(tau - 1):
        Om = D + R @ Om @ Rt
    return 0.5 * (Om + np.swapaxes(Om, -1, -2))


def conditional_covariance(R: ArrayLike, D: ArrayLike, tau: int = 1) -> Array:
    """Covariance of ``s[t+tau]`` given ``s[t]``: ``sum_{k<tau} R^k D R^kT`` (Eq. 34).

    Equals ``Sigma - R^tau Sigma R^tauT`` (the tau-step Lyapunov equation of the
    appendix) but is summed directly, so it stays accurate near the stability boundary.

    Parameters
    ----------
    R : array_like, shape (..., n, n)
        Closed-loop operator(s).
    D : array_like, shape (..., n, n)
        Effective noise covariance(s), positive definite, broadcastable against ``R``.
    tau : int, default 1
        Lead time, an integer >= 1 (``tau = 1`` gives ``D``).

    Returns
    -------
    ndarray, shape (..., n, n)
        Symmetric conditional covariance ``Sigma_{t+tau|t}``.
    """
    tau = check_tau(tau)
    R, D = _pair(R, D)
    return _conditional(R, D, tau)


# -- closed forms for stacks of 2 x 2 loops ---------------------------------------
#
# Whiten the noise, D = L L^T, Rw = L^{-1} R L (PI is invariant under this change of
# coordinates). With t = tr R, p = det R (both invariant), h = (1 + p)^2 - t^2 and
# g2 = |Rw|_F^2 - 2 p = (Rw11 - Rw22)^2 + (Rw12 + Rw21)^2 >= 0 (zero iff Rw is normal),
# Cayley-Hamilton on the Lyapunov operator gives
#     det Sigma / det D = (1 + g2 / h) / (1 - p)^2,
# so  I_1 = -ln(1 - p) + 1/2 ln(1 + g2 / h)   (Eq. 16; reduces to Eq. 20 when g2 = 0).
# Stability (spectral radius < 1) is the Jury test 1 + p - |t| > 0, 1 - p > 0.

_CHUNK = 8192  # stack entries per block: keeps every temporary in cache


def _whitening_coefficients(D: Array) -> tuple[Array | float, ...]:
    # L = [[l1, 0], [l2, l3]]: Rw11 - Rw22 = u + k1 b, Rw12 + Rw21 = k2 u + k3 b + k4 c, u = a - d.
    l1 = np.sqrt(D[..., 0, 0])
    l2 = D[..., 0, 1] / l1
    l3 = np.sqrt((D[..., 0, 0] * D[..., 1, 1] - D[..., 0, 1] ** 2) / D[..., 0, 0])
    coeffs = (2.0 * l2 / l1, -l2 / l3, (l3 * l3 - l2 * l2) / (l1 * l3), l1 / l3)
    return tuple(float(k) if np.ndim(k) == 0 else np.ascontiguousarray(k).reshape(-1) for k in coeffs)


def _pi1_2x2_flat(R4: Array, coeffs: tuple[Array | float, ...], out: Array, stable: NDArray[np.bool_]) -> None:
    """One-step PI of each row ``(a, b, c, d)`` of ``R4`` into ``out``; Jury test into ``stable``."""
    N = R4.shape[0]
    per_entry = any(np.ndim(k) for k in coeffs)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for s in range(0, N, _CHUNK):
            e = min(s + _CHUNK, N)
            blk = R4[s:e]
            a, b, c, d = blk[:, 0], blk[:, 1], blk[:, 2], blk[:, 3]
            if per_entry:
                k1, k2, k3, k4 = (k[s:e] if np.ndim(k) else k for k in coeffs)
            else:
                k1, k2, k3, k4 = coeffs
            u = a - d
            x = k1 * b
            x += u  # Rw11 - Rw22
            y = k2 * u
            y += k3 * b
            y += k4 * c  # Rw12 + Rw21
            t = a + d
            p = a * d
            p -= b * c
            q = 1.0 - p
            p += 1.0
            hp = p + t
            p -= t  # p now holds 1 + det - tr
            ok = stable[s:e]
            np.greater(p, 0.0, out=ok)
            ok &= hp > 0.0
            ok &= q > 0.0
            p *= hp  # h
            x *= x
            y *= y
            x += y
            x += p  # h + g2
            q *= q
            q *= p  # h (1 - det)^2
            x /= q
            o = out[s:e]
            np.log(x, out=o)
            o *= 0.5


def _logdet_ratio_2x2_flat(R4: Array, D4: Array, tau: int, out: Array) -> None:
    """``ln(det Om_tau / det D)`` for each row, ``Om_tau = sum_{k<tau} R^k D R^kT`` (Eq. 34)."""
    N = R4.shape[0]
    per_entry = D4.shape[0] > 1
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for s in range(0, N, _CHUNK):
            e = min(s + _CHUNK, N)
            blk = R4[s:e]
            a, b, c, d = blk[:, 0], blk[:, 1], blk[:, 2], blk[:, 3]
            Db = D4[s:e] if per_entry else D4[0]
            y11, y12, y22 = Db[..., 0], Db[..., 1], Db[..., 3]
            o11, o12, o22 = y11, y12, y22
            for _ in range(tau - 1):
                x1 = a * o11 + b * o12
                x2 = a * o12 + b * o22
                z1 = c * o11 + d * o12
                z2 = c * o12 + d * o22
                o11, o12, o22 = y11 + a * x1 + b * x2, y12 + c * x1 + d * x2, y22 + c * z1 + d * z2
            np.log((o11 * o22 - o12 * o12) / (y11 * y22 - y12 * y12), out=out[s:e])


def _pi_2x2(R: Array, D: Array, tau: int, on_unstable: str) -> Array | float:
    batch = np.broadcast_shapes(R.shape[:-2], D.shape[:-2])
    R4 = np.broadcast_to(R, batch + (2, 2)).reshape(-1, 4)
    N = R4.shape[0]
    if D.ndim == 2:
        D4 = D.reshape(1, 4)
    else:
        D4 = np.broadcast_to(D, batch + (2, 2)).reshape(-1, 4)
    coeffs = _whitening_coefficients(D4.reshape(-1, 2, 2) if D4.shape[0] > 1 else D4[0].reshape(2, 2))
    if N == 1 and tau == 1:  # a single loop: plain floats, no array overhead
        (a, b, c, d), (k1, k2, k3, k4) = R4[0].tolist(), (float(k) for k in coeffs)
        t, p = a + d, a * d - b * c
        hm, hp, q = 1.0 + p - t, 1.0 + p + t, 1.0 - p
        if hm > 0.0 and hp > 0.0 and q > 0.0:
            x, y = (a - d) + k1 * b, k2 * (a - d) + k3 * b + k4 * c
            h = hm * hp
            val = 0.5 * math.log((h + x * x + y * y) / (h * q * q))
            return val if not batch else np.full(batch, val)
    out = np.empty(N)
    stable = np.empty(N, dtype=bool)
    _pi1_2x2_flat(R4, coeffs, out, stable)
    if tau > 1:
        ratio = np.empty(N)
        _logdet_ratio_2x2_flat(R4, D4, tau, ratio)
        out -= 0.5 * ratio
    if not stable.all():
        if on_unstable == "raise":
            bad = ~stable
            rho = np.asarray(spectral_radius(R4.reshape(-1, 2, 2)[bad]))
            worst = float(np.max(rho))
            if not batch:
                _raise_unstable(np.asarray(worst), np.asarray(True))
            full = np.zeros(N)
            full[bad] = np.maximum(rho, 1.0)
            _raise_unstable(full.reshape(batch), bad.reshape(batch))
        out[~stable] = np.nan
    res = out.reshape(batch)
    return float(res) if not batch else res


def _pi_1x1(R: Array, D: Array, tau: int, on_unstable: str) -> Array | float:
    r = np.broadcast_to(R[..., 0, 0], np.broadcast_shapes(R.shape, D.shape)[:-2])
    stable = np.abs(r) < 1.0
    if not np.all(stable):
        if on_unstable == "raise":
            check_stable(np.abs(r))
        r = np.where(stable, r, 0.0)
    # Sigma = D / (1 - r^2), Om_tau = D (1 - r^(2 tau)) / (1 - r^2): I_tau = -1/2 ln(1 - r^(2 tau))
    out = -0.5 * np.log1p(-((r * r) ** tau))
    out = np.where(stable, out, np.nan)
    return float(out) if np.ndim(out) == 0 else out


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

    Raises
    ------
    ShapeError, NonFiniteError
        ``R`` or ``D`` is not a finite square stack, or their sizes differ.
    NoiseCovarianceError
        ``D`` is asymmetric or indefinite (:class:`SingularNoiseError` if singular).
    UnstableLoopError
        A loop has spectral radius >= 1 and ``on_unstable="raise"``.
    InvalidParameterError
        ``tau`` is not an integer >= 1, or ``on_unstable`` is unknown.

    Notes
    -----
    Stacks of 2 x 2 loops use a closed form: with ``t = tr R``, ``p = det R``,
    ``h = (1 + p)^2 - t^2`` and the whitened ``Rw = L^{-1} R L`` (``D = L L^T``),
    ``I_1 = -ln(1 - p) + 1/2 ln(1 + (|Rw|_F^2 - 2 p) / h)``; it reduces to Eq. 20 when
    ``Rw`` is normal. Stacks are processed in cache-sized blocks (about 20 ns per loop).

    Examples
    --------
    >>> import numpy as np, pictl
    >>> round(pictl.predictive_information([[0.9]], [[1.0]]), 6)
    0.830366
    """
    tau = check_tau(tau)
    if not isinstance(on_unstable, str) or on_unstable not in ("raise", "nan"):
        raise InvalidParameterError(f"on_unstable must be 'raise' or 'nan', got {on_unstable!r}")
    R, D = _pair(R, D)
    n = R.shape[-1]
    if n == 2:
        return _pi_2x2(R, D, tau, on_unstable)
    if n == 1:
        return _pi_1x1(R, D, tau, on_unstable)
    Sigma = stationary_covariance(R, D, on_unstable=on_unstable)
    Om = D if tau == 1 else _conditional(R, D, tau)
    out = 0.5 * (np.asarray(logdet_spd(Sigma)) - np.asarray(logdet_spd(Om)))
    return float(out) if np.ndim(out) == 0 else out


def state_entropy(Sigma: ArrayLike) -> Array | float:
    """Differential entropy ``H(S) = 1/2 ln det Sigma + n/2 ln(2 pi e)`` in nats.

    The paper prints the constant as ``n/2 ln 2 pi e^2``; the Gaussian constant is
    ``n/2 ln(2 pi e)``. Constants cancel in the PI either way.

    Parameters
    ----------
    Sigma : array_like, shape (..., n, n)
        Covariance(s) of a Gaussian state.

    Returns
    -------
    float or ndarray of shape (...)
        NaN where ``Sigma`` is not positive definite.
    """
    Sigma = as_square_stack("Sigma", Sigma)
    out = np.asarray(logdet_spd(Sigma)) * 0.5 + Sigma.shape[-1] * _GAUSS
    return float(out) if np.ndim(out) == 0 else out


def conditional_entropy(R: ArrayLike, D: ArrayLike, tau: int = 1) -> Array | float:
    """``H(S_{t+tau} | S_t) = 1/2 ln det Sigma_{t+tau|t} + n/2 ln(2 pi e)`` (Eq. 15, 35).

    Parameters
    ----------
    R, D, tau
        As in :func:`conditional_covariance`.

    Returns
    -------
    float or ndarray of shape (...)
        In nats; ``tau = 1`` gives the entropy of the noise ``N(0, D)``.
    """
    Om = conditional_covariance(R, D, tau)
    out = 0.5 * np.asarray(logdet_spd(Om)) + Om.shape[-1] * _GAUSS
    return float(out) if np.ndim(out) == 0 else out


def _sym_sqrt(Sigma: Array) -> tuple[Array, Array]:
    """Symmetric square root of an SPD stack and its inverse (closed form for 2 x 2)."""
    if Sigma.shape[-2:] == (2, 2):
        # sqrt(S) = (S + s I) / sqrt(tr S + 2 s), s = sqrt(det S); inverse = adj(sqrt S) / s
        det = Sigma[..., 0, 0] * Sigma[..., 1, 1] - Sigma[..., 0, 1] * Sigma[..., 1, 0]
        s = np.sqrt(np.maximum(det, 0.0))
        k = np.sqrt(Sigma[..., 0, 0] + Sigma[..., 1, 1] + 2.0 * s)
        sq = (Sigma + s[..., None, None] * np.eye(2)) / k[..., None, None]
        adj = np.empty_like(sq)
        adj[..., 0, 0] = sq[..., 1, 1]
        adj[..., 1, 1] = sq[..., 0, 0]
        adj[..., 0, 1] = -sq[..., 0, 1]
        adj[..., 1, 0] = -sq[..., 1, 0]
        return sq, adj / s[..., None, None]
    w, Q = np.linalg.eigh(Sigma)
    w = np.maximum(w, 0.0)
    sq = (Q * np.sqrt(w)[..., None, :]) @ np.swapaxes(Q, -1, -2)
    isq = (Q / np.sqrt(w)[..., None, :]) @ np.swapaxes(Q, -1, -2)
    return sq, isq


def whitened_operator(R: ArrayLike, Sigma: ArrayLike, tau: int = 1) -> Array:
    """Pre-whitened operator ``W_tau = Sigma^{-1/2} R^tau Sigma^{1/2}`` (Eq. 21, 38).

    ``Sigma^{1/2}`` is the symmetric square root of the stationary covariance, so
    :func:`pi_from_whitened` of the result is ``I_tau`` (Eq. 37).

    Parameters
    ----------
    R : array_like, shape (..., n, n)
        Closed-loop operator(s).
    Sigma : array_like, shape (..., n, n)
        Their stationary covariance(s), symmetric positive definite.
    tau : int, default 1
        Lead time.

    Returns
    -------
    ndarray, shape (..., n, n)
    """
    tau = check_tau(tau)
    R = as_square_stack("R", R)
    Sigma = check_covariance("Sigma", as_square_stack("Sigma", Sigma), definite=True)
    if R.shape[-1] != Sigma.shape[-1]:
        raise ShapeError(f"R is {R.shape[-2:]} but Sigma is {Sigma.shape[-2:]}: both must be n x n with the same n")
    sq, isq = _sym_sqrt(Sigma)
    return isq @ np.linalg.matrix_power(R, tau) @ sq


def pi_from_whitened(W: ArrayLike) -> Array | float:
    """``I = -1/2 ln det(I - W W^T)`` (Eq. 21 for tau = 1, Eq. 37 for ``W_tau``).

    Parameters
    ----------
    W : array_like, shape (..., n, n)
        Whitened operator(s) from :func:`whitened_operator`.

    Returns
    -------
    float or ndarray of shape (...)
        In nats; NaN where ``I - W W^T`` is not positive definite.
    """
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
    pi_rate : float or None
        ``pi / (tau dt)`` in nats per second (the PI per second of lead time) where the
        loop's sampling interval ``loop.dt`` is known, else None.
    """

    tau: int
    pi: float
    state_entropy: float
    conditional_entropy: float
    spectral_radius: float
    stability_margin: float
    R: Array
    Sigma: Array
    pi_rate: float | None = None


def analyze(loop: LinearLoop, C: ArrayLike, tau: int = 1) -> LoopAnalysis:
    """PI, entropies and stability margin of ``loop`` under controller ``C``.

    Parameters
    ----------
    loop : LinearLoop
        World and noise.
    C : array_like, shape (m, n)
        Controller.
    tau : int, default 1
        Lead time of the PI (Eq. 36).

    Returns
    -------
    LoopAnalysis

    Raises
    ------
    UnstableLoopError
        If ``R = T + V C`` has spectral radius >= 1.
    """
    tau = check_tau(tau)
    check_loop(loop)
    R = loop.closed_loop(C)
    D = loop.noise_covariance
    rho = float(spectral_radius(R))
    Sigma = stationary_covariance(R, D)
    h = float(state_entropy(Sigma))
    hc = float(conditional_entropy(R, D, tau))
    rate = None if loop.dt is None else (h - hc) / (tau * loop.dt)
    return LoopAnalysis(tau, h - hc, h, hc, rho, 1.0 - rho, R, Sigma, rate)
