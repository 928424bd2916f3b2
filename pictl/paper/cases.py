"""The paper's case studies as functions (Sec 4.1-4.3, 5, 6), with closed forms.

Every closed form here is tested against the exact Lyapunov route
(:func:`pictl.predictive_information`). Where the paper prints a per-dimension
value, the functions return the full value and say so.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, PictlError, ShapeError, UnstableLoopError
from pictl.checks import (
    _check_real,
    as_real_array,
    as_square_stack,
    check_int,
    check_nonnegative,
    check_positive,
    check_tau,
)
from pictl.controllers import rotation
from pictl.information import predictive_information
from pictl.lyapunov import spectral_radius

__all__ = [
    "rotation",
    "magic_circle",
    "oscillator_noise",
    "random_world_det_sigma",
    "effective_asymmetry",
    "RandomWorldPI",
    "random_world_pi",
    "random_world_landscape",
    "resonance_mu",
    "resonance_pi",
    "magic_circle_pi",
    "MagicCircleOptimum",
    "magic_circle_optimum",
    "normalized_operator",
    "isotropic_fixed_point_pi",
    "landscape_maxima",
]

Array = NDArray[np.float64]


def magic_circle(omega: ArrayLike) -> Array:
    """Magic-circle oscillator ``M(omega) = [[1, omega], [-omega, 1 - omega^2]]`` (Sec 4.3).

    ``det M = 1`` and its eigenvalues are ``1 - omega^2/2 +- i omega sqrt(1 - omega^2/4)``.
    Note that ``M`` rotates the opposite way to ``U(omega)``: the eigenvector
    rotation of ``M(omega)`` matches ``U(-omega)``, which is why the PI maximum of
    ``c U(phi) + w M(omega)`` sits at ``phi ~ -omega`` with these conventions (the
    paper prints ``+omega``; the eigenvalues agree).
    """
    w = as_real_array("omega", omega)
    out = np.empty(w.shape + (2, 2))
    out[..., 0, 0] = 1.0
    out[..., 0, 1] = w
    out[..., 1, 0] = -w
    out[..., 1, 1] = 1.0 - w * w
    return out


def oscillator_noise(m: float, sigma: float = 1.0) -> Array:
    """Noise of the stochastic oscillator ``D = sigma^2 diag(1 - m, 1 + m)`` (Sec 4), ``|m| < 1``."""
    mm = _check_asymmetry(m)
    s = check_positive("sigma", sigma)
    if s > 1e50:
        raise InvalidParameterError(f"sigma must be at most 1e50 (sigma^4 overflows), got {sigma!r}")
    return s * s * np.diag([1.0 - mm, 1.0 + mm])


def _check_asymmetry(m: object) -> float:
    bad = InvalidParameterError(f"noise asymmetry m must be a real number with |m| < 1, got {m!r:.40}")
    if isinstance(m, bool) or not isinstance(m, numbers.Real):
        raise bad
    try:
        mf = float(m)
    except OverflowError:  # a huge integer
        raise bad from None
    if not abs(mf) < 1.0:
        raise bad
    return mf


def _check_gain(c: ArrayLike) -> Array:
    try:
        c = as_real_array("c", c)
    except PictlError as exc:
        raise InvalidParameterError(f"c must be finite real numbers: {exc}") from None
    if np.any(np.abs(c) >= 1.0):
        worst = float(np.max(np.abs(c)))
        raise UnstableLoopError(
            f"R = c U(phi) has spectral radius |c| = {worst:.6g} >= 1: no stationary covariance (Eq. 13)", worst
        )
    return c


def _c_phi_sq(c: ArrayLike, phi: ArrayLike) -> Array:
    c = _check_gain(c)  # |c| < 1: c_phi is undefined at |c| = 1
    return c * c * np.sin(as_real_array("phi", phi)) ** 2 / (c * c - 1.0) ** 2


def random_world_det_sigma(c: ArrayLike, phi: ArrayLike, m: float, sigma: float = 1.0) -> Array | float:
    """Sec 4.1 closed form of ``det Sigma`` for ``R = c U(phi)``, ``D = sigma^2 diag(1-m, 1+m)``.

    ``det Sigma = sigma^4 (1 - m^2 / (1 + 4 c_phi^2)) / (c^2 - 1)^2`` with
    ``c_phi^2 = c^2 sin^2 phi / (c^2 - 1)^2``; ``0 <= c < 1``.
    """
    s4 = oscillator_noise(0.0, sigma)[0, 0] ** 2  # sigma^4, with sigma checked
    c = _check_gain(c)
    m = _check_asymmetry(m)
    out = s4 * (1.0 - m * m / (1.0 + 4.0 * _c_phi_sq(c, phi))) / (c * c - 1.0) ** 2
    return float(out) if np.ndim(out) == 0 else out


def effective_asymmetry(c: ArrayLike, phi: ArrayLike, m: float) -> Array | float:
    """Re-scaled noise asymmetry ``m* = m / sqrt(1 + 4 c_phi^2)`` of Eq. 23/24."""
    out = _check_asymmetry(m) / np.sqrt(1.0 + 4.0 * _c_phi_sq(c, phi))
    return float(out) if np.ndim(out) == 0 else out


@dataclass(frozen=True)
class RandomWorldPI:
    """Decomposition of Eq. 23/24: ``I = I_iso + 1/2 ln(|D*| / |D|)``.

    Attributes
    ----------
    isotropic : float or ndarray
        ``I_iso = -1/2 ln det(I - R R^T) = -ln(1 - c^2)`` (depends on the dynamics only).
    anisotropy : float or ndarray
        ``1/2 ln((1 - m*^2) / (1 - m^2))`` (interplay of dynamics and noise asymmetry).
    total : float or ndarray
        Their sum, the exact PI.
    """

    isotropic: Array | float
    anisotropy: Array | float
    total: Array | float


def random_world_pi(c: ArrayLike, phi: ArrayLike, m: float) -> RandomWorldPI:
    """Sec 4.1 PI of ``R = c U(phi)`` under ``D = diag(1 - m, 1 + m)`` by Eq. 23/24.

    ``I = -ln(1 - c^2) + 1/2 ln((1 - m*^2) / (1 - m^2))`` with the effective asymmetry
    ``m*`` of :func:`effective_asymmetry`; independent of the noise scale ``sigma``.
    """
    c = _check_gain(c)
    m = _check_asymmetry(m)
    ms = np.asarray(effective_asymmetry(c, phi, m))
    iso = -np.log(1.0 - c * c)
    aniso = 0.5 * np.log((1.0 - ms * ms) / (1.0 - m * m))
    tot = iso + aniso
    f = (lambda x: float(x)) if np.ndim(tot) == 0 else (lambda x: np.asarray(x))
    return RandomWorldPI(f(iso + 0 * aniso), f(aniso), f(tot))


def random_world_landscape(phi: ArrayLike, c: float, m: float, tau: int = 1) -> Array:
    """Exact PI over ``tau`` steps of ``R = c U(phi)``, ``D = diag(1-m, 1+m)`` (Sec 4.1, Fig. 2)."""
    tau = check_tau(tau)
    c = _check_real("c", c)
    return np.asarray(predictive_information(c * rotation(phi), oscillator_noise(m), tau))


def resonance_mu(c: ArrayLike, phi: ArrayLike, w: float, omega: float) -> Array | float:
    """``mu = c^2 + w^2 + 2 c w cos(phi - omega)`` with ``R R^T = mu I`` (Eq. 25, 26)."""
    c = as_real_array("c", c)
    w = _check_real("w", w)
    omega = _check_real("omega", omega)
    out = c * c + w * w + 2.0 * c * w * np.cos(as_real_array("phi", phi) - omega)
    return float(out) if np.ndim(out) == 0 else out


def resonance_pi(c: ArrayLike, phi: ArrayLike, w: float, omega: float) -> Array | float:
    """PI of ``R = c U(phi) + w U(omega)`` with ``D = I`` in two dimensions: ``-ln(1 - mu)``.

    The paper's Eq. 26 prints ``-1/2 ln(1 - mu)``, the value per dimension: with
    ``I - R R^T = (1 - mu) I`` in 2-D, Eq. 20 gives ``-1/2 ln (1 - mu)^2``.
    """
    mu = np.asarray(resonance_mu(c, phi, w, omega))
    if np.any(mu >= 1.0):
        raise UnstableLoopError("resonance loop needs mu < 1 (Eq. 26)", float(np.sqrt(np.max(mu))))
    out = -np.log(1.0 - mu)
    return float(out) if np.ndim(out) == 0 else out


def magic_circle_pi(phi: ArrayLike, c: float, w: float, omega: float, tau: int = 1) -> Array:
    """Exact PI of ``R = c U(phi) + w M(omega)`` with ``D = I`` (Sec 4.3)."""
    c, w, omega = _check_real("c", c), _check_real("w", w), _check_real("omega", omega)
    tau = check_tau(tau)
    R = c * rotation(phi) + w * magic_circle(omega)
    return np.asarray(predictive_information(R, np.eye(2), tau, on_unstable="nan"))


def normalized_operator(R: ArrayLike) -> Array:
    """``P = R / sqrt(det R)`` (Sec 4.3), whose eigenvalues give the controlled frequency."""
    R = as_square_stack("R", R)
    det = np.linalg.det(R)
    if np.any(det <= 0):
        raise InvalidParameterError("normalized_operator needs det R > 0")
    return R / np.sqrt(det)[..., None, None]


def _eig_upper(A: Array) -> tuple[float, float]:
    lam = np.linalg.eigvals(A)
    k = int(np.argmax(lam.imag))
    return float(lam[k].real), float(abs(lam[k].imag))


@dataclass(frozen=True)
class MagicCircleOptimum:
    """Resonance of the magic-circle world (Sec 4.3) at one ``omega``.

    Attributes
    ----------
    omega, phi_star, pi_star : float
        World frequency, maximising controller angle, PI there (nats).
    eig_M, eig_P : tuple of float
        ``(re, |im|)`` of the eigenvalues of ``M(omega)`` and of ``P = R/sqrt(det R)``.
    frequency_deviation : float
        ``|arg eig_P - arg eig_M| / arg eig_M``.
    """

    omega: float
    phi_star: float
    pi_star: float
    eig_M: tuple[float, float]
    eig_P: tuple[float, float]
    frequency_deviation: float


def magic_circle_optimum(omega: float, c: float = 0.2, w: float = 0.1, grid: int = 2001) -> MagicCircleOptimum:
    """Maximise the PI of ``c U(phi) + w M(omega)`` over ``phi`` (grid, then Brent refinement)."""
    check_nonnegative("c", c)
    check_nonnegative("w", w)
    _check_real("omega", omega)
    grid = check_int("grid", grid, 3)
    if grid > 10**7:
        raise InvalidParameterError(f"grid must be at most 10**7 points, got {grid}")
    phis = np.linspace(-np.pi, np.pi, grid)
    vals = magic_circle_pi(phis, c, w, omega)
    if np.all(np.isnan(vals)):
        rho = float(np.max(spectral_radius(c * rotation(phis) + w * magic_circle(omega))))
        raise UnstableLoopError(f"c U(phi) + w M(omega) is unstable for every phi (c={c}, w={w}, omega={omega})", rho)
    k = int(np.nanargmax(vals))
    h = phis[1] - phis[0]
    import scipy.optimize as sopt  # loaded when used: it slows `import pictl`
    res = sopt.minimize_scalar(
        lambda p: -float(magic_circle_pi(p, c, w, omega)),
        bounds=(phis[k] - h, phis[k] + h),
        method="bounded",
        options={"xatol": 1e-10},
    )
    phi_star = float(res.x)
    R = c * rotation(phi_star) + w * magic_circle(omega)
    eM = _eig_upper(magic_circle(omega))
    eP = _eig_upper(normalized_operator(R))
    aM, aP = np.arctan2(eM[1], eM[0]), np.arctan2(eP[1], eP[0])
    return MagicCircleOptimum(
        float(omega), phi_star, float(-res.fun), eM, eP, float(abs(aP - aM) / abs(aM)) if aM else 0.0
    )


def isotropic_fixed_point_pi(n: int, eps: float, lam: float) -> float:
    """PI at the fixed point ``R R^T = gamma I`` of rule Eq. 29: ``(n/2) ln(eps/lam)`` (Sec 6.1).

    The paper prints ``1/2 ln(eps/lam)``, the value per dimension.
    """
    e = check_positive("eps", eps)
    l_ = check_positive("lam", lam)
    if l_ >= e:
        raise InvalidParameterError(f"need 0 < lam < eps so that gamma = 1 - lam/eps > 0, got lam={lam}, eps={eps}")
    n = check_int("n", n, None)
    if n < 1:
        raise InvalidParameterError(f"n must be >= 1, got {n}")
    if n > 10**12:
        raise InvalidParameterError(f"n must be at most 10**12, got an integer of {len(str(n))} digits")
    return 0.5 * n * float(np.log(e / l_))


def landscape_maxima(
    x: ArrayLike, y: ArrayLike, f: Callable[[float], float] | None = None, xtol: float = 1e-10
) -> list[tuple[float, float]]:
    """Local maxima ``(x*, y*)`` of a sampled 1-D landscape, refined with ``f`` if given.

    Parameters
    ----------
    x, y : array_like
        Increasing grid and values.
    f : callable, optional
        Scalar function to refine each interior grid maximum by bounded Brent search.
    """
    x = as_real_array("x", x)
    y = as_real_array("y", y)
    if x.ndim != 1 or y.shape != x.shape:
        raise ShapeError(f"x and y must be 1-D arrays of the same length, got shapes {x.shape} and {y.shape}")
    xtol = check_positive("xtol", xtol)
    if f is not None and not callable(f):
        raise InvalidParameterError(f"f must be callable or None, got {type(f).__name__}")
    out: list[tuple[float, float]] = []
    for i in range(1, len(x) - 1):
        if y[i] >= y[i - 1] and y[i] > y[i + 1]:
            if f is None:
                out.append((float(x[i]), float(y[i])))
            else:
                import scipy.optimize as sopt  # loaded when used: it slows `import pictl`
                res = sopt.minimize_scalar(
                    lambda p: -float(f(p)),
                    bounds=(x[i - 1], x[i + 1]),
                    method="bounded",
                    options={"xatol": xtol},
                )
                out.append((float(res.x), float(-res.fun)))
    return out
