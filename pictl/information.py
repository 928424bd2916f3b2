"""Exact predictive information of the linear loop (Eq. 15, 16, 21, 34-38).

All functions accept a single matrix ``(n, n)`` or a stack ``(..., n, n)``;
2 x 2 stacks take closed-form paths (the paper's landscapes are 2 x 2).
Information is in nats.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, ShapeError
from pictl.checks import (
    _to_float_array,
    as_square_stack,
    broadcast_batch,
    check_covariance,
    check_symmetric,
    check_tau,
    noise_scale,
)
from pictl.closed_forms_2x2 import boundary_factors_2x2
from pictl.lyapunov import stationary_covariance
from pictl.stability import _raise_unstable, check_stable, spectral_radius

__all__ = [
    "predictive_information",
    "conditional_covariance",
    "state_entropy",
    "conditional_entropy",
    "whitened_operator",
    "pi_from_whitened",
    "logdet_spd",
]

Array = NDArray[np.float64]
_GAUSS = 0.5 * np.log(2.0 * np.pi * np.e)  # entropy constant per dimension
#: ``x^T Om x < WITNESS x^T Sigma x`` for some ``x`` proves that the whitened form has a singular value
#: with ``s^2 > 1 - WITNESS > 1/2``: the PI is at least ``-ln(WITNESS) / 2 = 0.399`` nats and the
#: log-determinant difference is the accurate form.
WITNESS = 0.45


def logdet_spd(X: ArrayLike) -> Array | float:
    """``ln det X`` of a symmetric positive definite matrix or stack.

    Parameters
    ----------
    X : array_like, shape (..., n, n)
        Symmetric matrix or stack.

    Returns
    -------
    float or ndarray of shape (...)
        ``ln det X``; NaN for every matrix that is not positive definite (or has a non-finite entry).

    Raises
    ------
    ShapeError
        ``X`` is not a square matrix or stack.
    InvalidParameterError
        ``X`` is asymmetric beyond :data:`pictl.checks.SYMMETRY_RTOL` (relative to its largest entry).

    Notes
    -----
    1 x 1 and 2 x 2 stacks use closed forms, larger ones Cholesky.
    """
    X = _to_float_array("X", X)  # NaN entries allowed: they give NaN (used by on_unstable="nan")
    if X.ndim < 2 or X.shape[-1] != X.shape[-2] or X.shape[-1] == 0:
        raise ShapeError(f"X must be a square matrix or a stack (..., n, n) with n >= 1, got shape {X.shape}")
    if np.isinf(X).any():  # an infinite entry gives NaN, as a NaN one does
        X = np.where(np.isinf(X), np.nan, X)
    if X.shape[-2:] == (1, 1):
        x = X[..., 0, 0]
        with np.errstate(invalid="ignore", divide="ignore"):
            out = np.log(np.where(x > 0, x, np.nan))
        return float(out) if np.ndim(out) == 0 else out
    check_symmetric("X", X)
    with np.errstate(invalid="ignore"):
        amax = np.max(np.abs(X), axis=(-2, -1))
        # zero and non-finite matrices are not rescaled (they give NaN below)
        extreme = bool(np.any(np.isfinite(amax) & (amax > 0) & ((amax < 2.0**-400) | (amax > 2.0**400))))
    if extreme:  # scale-free: ln det X = ln det(X / s) + n ln s with s a power of two (exact)
        s = np.where(np.isfinite(amax) & (amax > 0), noise_scale(np.where(np.isfinite(X), X, 0.0)), 1.0)
        inner = np.asarray(logdet_spd(X / s[..., None, None]))
        out = inner + X.shape[-1] * np.log(s)
        return float(out) if np.ndim(out) == 0 else out
    if X.shape[-2:] == (2, 2):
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


def _pair(R: ArrayLike, D: ArrayLike) -> tuple[Array, Array, Array]:
    """``R``, ``D`` normalised by its power-of-two scale, and that scale (batch shape of ``D``).

    The predictive information does not depend on the noise scale, and covariances are
    linear in it: every routine works with the normalised ``D`` (entries of order 1), so
    noise covariances of any scale (1e-300 or 1e100) neither underflow nor overflow.
    """
    R = as_square_stack("R", R)
    D = _check_noise(D)
    if R.shape[-1] != D.shape[-1]:
        raise ShapeError(f"R is {R.shape[-2:]} but D is {D.shape[-2:]}: both must be n x n with the same n")
    broadcast_batch("R", R, "D", D)
    scale = noise_scale(D)
    if np.all(scale == 1.0):
        return R, D, scale
    return R, D / scale[..., None, None], scale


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
    R, D, scale = _pair(R, D)
    Om = _conditional(R, D, tau)
    return Om if np.all(scale == 1.0) else Om * scale[..., None, None]


# -- closed forms for stacks of 2 x 2 loops ---------------------------------------
#
# Whiten the noise, D = L L^T, Rw = L^{-1} R L (PI is invariant under this change of
# coordinates). With t = tr R, p = det R (both invariant), h = (1 + p)^2 - t^2 and
# g2 = |Rw|_F^2 - 2 p = (Rw11 - Rw22)^2 + (Rw12 + Rw21)^2 >= 0 (zero iff Rw is normal),
# Cayley-Hamilton on the Lyapunov operator gives
#     det Sigma / det D = (1 + g2 / h) / (1 - p)^2,
# so  I_1 = -ln(1 - p) + 1/2 ln(1 + g2 / h)   (Eq. 16; reduces to Eq. 20 when g2 = 0).
# Stability (spectral radius < 1) is the Jury test 1 + p - |t| > 0, 1 - p > 0 (lyapunov.stable_2x2).

_CHUNK = 8192  # stack entries per block: keeps every temporary in cache
_EPS = float(np.finfo(float).eps)


def _whitening_coefficients(D: Array) -> tuple[Array | float, ...]:
    # L = [[l1, 0], [l2, l3]]: Rw11 - Rw22 = u + k1 b, Rw12 + Rw21 = k2 u + k3 b + k4 c, u = a - d.
    l1 = np.sqrt(D[..., 0, 0])
    l2 = D[..., 0, 1] / l1
    l3 = np.sqrt((D[..., 0, 0] * D[..., 1, 1] - D[..., 0, 1] ** 2) / D[..., 0, 0])
    coeffs = (2.0 * l2 / l1, -l2 / l3, (l3 * l3 - l2 * l2) / (l1 * l3), l1 / l3)
    return tuple(float(k) if np.ndim(k) == 0 else np.ascontiguousarray(k).reshape(-1) for k in coeffs)


def _pi_2x2_flat(R4: Array, coeffs: tuple[Array | float, ...], tau: int, out: Array, stable: NDArray[np.bool_]) -> None:
    """``tau``-step PI of each row ``(a, b, c, d)`` of ``R4`` into ``out``; Jury test into ``stable``.

    ``I_tau = 1/2 ln[(h + g2) / (h (1 - p)^2)] - 1/2 ln(det Om_tau / det D)`` (Eq. 16, 36),
    evaluated with one logarithm per loop; see :func:`_omega_ratio_2x2` for the second term.
    """
    N = R4.shape[0]
    per_entry = any(np.ndim(k) for k in coeffs)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for s in range(0, N, _CHUNK):
            e = min(s + _CHUNK, N)
            blk = R4[s:e]
            a, b, c, d = blk[:, 0], blk[:, 1], blk[:, 2], blk[:, 3]
            if per_entry:
                k1, k2, k3, k4 = (k[s:e] if isinstance(k, np.ndarray) else k for k in coeffs)
            else:
                k1, k2, k3, k4 = coeffs
            u = a - d
            x = k1 * b
            x += u  # Rw11 - Rw22
            y = k2 * u
            y += k3 * b
            y += k4 * c  # Rw12 + Rw21
            # 1 + det - tr, 1 + det + tr and 1 - det. Plainly they carry an absolute error of
            # about eps * size (size bounds every product); where a factor of the chunk falls
            # below 1e-6 size (near the stability boundary or strongly non-normal), the chunk is
            # recomputed without cancellation (relative error 1e-13 instead of up to 1e-10).
            am = a * d
            am -= b * c  # det
            q = 1.0 - am
            am += 1.0
            t = a + d
            ap = am + t
            am -= t
            lo = min(float(am.min()), float(ap.min()), float(q.min()))
            big = max(float(blk.max()), -float(blk.min()))
            if not lo >= 1e-6 * ((1.0 + 2.0 * big) ** 2 + big * big):  # also catches NaN
                am, ap, q = boundary_factors_2x2(a, b, c, d)
            ok = stable[s:e]
            np.greater(am, 0.0, out=ok)
            ok &= ap > 0.0
            ok &= q > _EPS  # |det| within rounding of 1: spectral radius 1 in double precision
            am *= ap  # h
            x *= x
            y *= y
            x += y  # g2
            if tau > 1:
                ratio = _omega_ratio_2x2(t, q, x, tau)
            x += am  # h + g2
            q *= q
            q *= am  # h (1 - det)^2
            if tau > 1:
                q *= ratio
            x /= q
            o = out[s:e]
            np.log(x, out=o)
            o *= 0.5


def _omega_ratio_2x2(t: Array, q: Array, g2: Array, tau: int) -> Array:
    """``det Om_tau / det D`` for 2 x 2 loops, ``Om_tau = sum_{k<tau} R^k D R^kT`` (Eq. 34).

    Closed form in the whitened coordinates (``Rw = L^{-1} R L``, ``D = L L^T``): by
    Cayley-Hamilton ``Rw^k = f_k Rw - p f_{k-1} I`` with the Lucas sequence
    ``f_0 = 0, f_1 = 1, f_{k+1} = t f_k - p f_{k-1}`` (``t = tr R``, ``p = det R = 1 - q``), and

        det(Om_tau) / det(D) = alpha^2 + g2 W,   alpha = sum_{k<tau} p^k,
        W = sum_{d=1}^{tau-1} f_d^2 sum_{j<tau-d} p^(2j),

    where ``g2 = |Rw|_F^2 - 2 p`` (zero iff ``Rw`` is normal). Every term of ``W`` is
    non-negative, so there is no cancellation near the stability boundary; for
    ``tau = 2`` it is ``(1 + p)^2 + g2``. Larger ``tau`` take ``tau - 1`` steps of a few
    vector operations (``W_{k+1} = F_k + p^2 W_k``, ``F_k = sum_{d<=k} f_d^2``).
    """
    p = 1.0 - q
    if tau == 2:
        out = p + 1.0
        out *= out
        out += g2
        return out
    p2 = p * p
    f_prev = np.zeros_like(t)
    f = np.ones_like(t)
    F = np.zeros_like(t)  # sum of f_d^2 for d <= k
    W = np.zeros_like(t)
    alpha = np.ones_like(t)
    tmp = np.empty_like(t)
    for _ in range(tau - 1):
        np.multiply(f, f, out=tmp)
        F += tmp
        W *= p2
        W += F
        alpha *= p
        alpha += 1.0
        np.multiply(t, f, out=tmp)
        f_prev *= p
        tmp -= f_prev
        f_prev, f, tmp = f, tmp, f_prev  # recycle the buffers
    alpha *= alpha
    W *= g2
    alpha += W
    return alpha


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
        bc = b * c
        hm, hp, q = (1.0 - a) * (1.0 - d) - bc, (1.0 + a) * (1.0 + d) - bc, 1.0 - a * d + bc
        big = max(abs(a), abs(d), abs(b), abs(c))
        if not min(hm, hp, q) >= 1e-6 * ((1.0 + 2.0 * big) ** 2 + big * big):  # near the boundary
            hm, hp, q = (float(v) for v in boundary_factors_2x2(a, b, c, d))
        if hm > 0.0 and hp > 0.0 and q > _EPS:
            x, y = (a - d) + k1 * b, k2 * (a - d) + k3 * b + k4 * c
            h = hm * hp
            val = 0.5 * math.log((h + x * x + y * y) / (h * q * q))
            return val if not batch else np.full(batch, val)
    out = np.empty(N)
    stable = np.empty(N, dtype=bool)
    _pi_2x2_flat(R4, coeffs, tau, out, stable)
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
    R, D, _ = _pair(R, D)  # scale-free: PI does not depend on the scale of D
    n = R.shape[-1]
    if n == 2:
        return _pi_2x2(R, D, tau, on_unstable)
    if n == 1:
        return _pi_1x1(R, D, tau, on_unstable)
    Sigma = stationary_covariance(R, D, on_unstable=on_unstable)
    out = whitened_pi(R, Sigma, D, tau)
    return float(out) if np.ndim(out) == 0 else out


def whitened_pi(R: Array, Sigma: Array, D: Array, tau: int) -> Array | float:
    """``I_tau`` (Eq. 36) as ``-1/2 sum_i log1p(-s_i^2)``, ``s_i`` the singular values of ``L^-1 R^tau L``.

    ``Sigma = L L^T`` (Cholesky). ``L^-1 R^tau L`` has the singular values of the whitened
    ``W_tau`` of Eq. 38, and ``I - W W^T = L^-1 Sigma_tau L^-T`` (Eq. 37), so the sum equals
    ``1/2 ln det Sigma - 1/2 ln det Sigma_tau`` without subtracting two nearly equal
    log-determinants: a tau-step PI of 4e-6 nats keeps a relative error near 1e-15 (the
    difference lost 3e-9 there). Where some ``s_i^2 > 1/2`` the PI is at least 0.35 nats and
    ``1 - s_i^2`` would cancel instead (a strongly non-normal or near-boundary loop can have
    ``1 - s_i^2`` below round-off): there the difference of the log-determinants, with
    ``Sigma_tau`` summed directly (Eq. 34), is the accurate form and is used.

    Parameters
    ----------
    R : ndarray, shape (..., n, n)
        Closed-loop operator(s), spectral radius below 1.
    Sigma : ndarray, shape (..., n, n)
        Their stationary covariance(s).
    D : ndarray, shape (..., n, n)
        The noise covariance(s) (all three in the same orthogonal coordinates).
    tau : int
        Lead time, >= 1 (checked by the caller).

    Returns
    -------
    float or ndarray of shape (...)
        In nats; NaN where ``Sigma`` or ``Sigma_tau`` is numerically not positive definite.
    """
    shape = np.broadcast_shapes(R.shape, Sigma.shape, D.shape)
    R, Sigma, D = (np.broadcast_to(X, shape) for X in (R, Sigma, D))
    eye = np.eye(shape[-1])
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = np.all(np.isfinite(Sigma), axis=(-2, -1)) & np.all(np.isfinite(R), axis=(-2, -1))
        Sg = np.where(ok[..., None, None], Sigma, eye)
        try:
            L = np.linalg.cholesky(Sg)
        except np.linalg.LinAlgError:  # some matrix is not positive definite: mark it, factor the rest
            pd = np.linalg.eigvalsh(0.5 * (Sg + np.swapaxes(Sg, -1, -2)))[..., 0] > 0
            ok &= pd
            L = np.linalg.cholesky(np.where(pd[..., None, None], Sg, eye))
        Om = D if tau == 1 else _conditional(R, D, tau)
        # max s_i^2 = 1 - min_x x^T Om x / x^T Sigma x, so a diagonal entry with Om_ii < WITNESS Sigma_ii
        # proves max s_i^2 > 1/2 (the log-determinant difference is the accurate form) without the SVD
        witness = np.any(np.diagonal(Om, axis1=-2, axis2=-1) < WITNESS * np.diagonal(Sg, axis1=-2, axis2=-1),
                         axis=-1)
        logdet_sigma = 2.0 * np.sum(np.log(np.diagonal(L, axis1=-2, axis2=-1)), axis=-1)
        if np.all(witness | ~ok):
            large = np.ones(shape[:-2], dtype=bool)
            out = np.zeros(shape[:-2])
        else:
            A = np.linalg.matrix_power(np.where(ok[..., None, None], R, 0.0), tau)
            M = np.linalg.solve(L, A @ L)  # L^-1 R^tau L (L is triangular; a stack-wide solve)
            s2 = np.linalg.svd(M, compute_uv=False) ** 2
            out = -0.5 * np.sum(np.log1p(-np.minimum(s2, 0.5)), axis=-1)
            large = np.max(s2, axis=-1) > 0.5
        if np.any(large & ok):
            diff = 0.5 * (logdet_sigma - np.asarray(logdet_spd(np.where(ok[..., None, None], Om, eye))))
            out = np.where(large, diff, out)
    out = np.where(ok, out + 0.0, np.nan)  # + 0.0: no -0.0 for a loop without information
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

    Raises
    ------
    ShapeError, NonFiniteError
        ``Sigma`` is not a finite square matrix or stack.
    InvalidParameterError
        ``Sigma`` is asymmetric beyond :data:`pictl.checks.SYMMETRY_RTOL`.
    """
    Sigma = as_square_stack("Sigma", Sigma)
    check_symmetric("Sigma", Sigma)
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
    tau = check_tau(tau)
    R, D, scale = _pair(R, D)
    Om = _conditional(R, D, tau)  # of the normalised D: ln det Om_tau = ln det Om_n + n ln(scale)
    n = Om.shape[-1]
    out = 0.5 * (np.asarray(logdet_spd(Om)) + n * np.log(scale)) + n * _GAUSS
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
    broadcast_batch("R", R, "Sigma", Sigma)
    sq, isq = _sym_sqrt(Sigma)
    return isq @ np.linalg.matrix_power(R, tau) @ sq


def pi_from_whitened(W: ArrayLike) -> Array | float:
    """``I = -1/2 ln det(I - W W^T) = -1/2 sum_i log1p(-s_i^2)`` (Eq. 21 for tau = 1, Eq. 37 for ``W_tau``).

    ``s_i`` are the singular values of ``W``; the ``log1p`` form keeps a small PI to full
    relative precision.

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
    sv = np.linalg.svd(W, compute_uv=False)  # I - W W^T has the eigenvalues 1 - s_i^2: log1p keeps small PI exact
    with np.errstate(invalid="ignore"):
        out = -0.5 * np.sum(np.log1p(-np.minimum(sv * sv, 2.0)), axis=-1)
    out = np.where(np.all(sv < 1.0, axis=-1), out, np.nan)
    return float(out) if np.ndim(out) == 0 else out
