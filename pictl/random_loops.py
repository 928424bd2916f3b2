"""Seeded random loops: the one generator that tests, benchmarks and studies draw from."""

from __future__ import annotations

from typing import Literal

import numpy as np

from pictl._errors import InvalidParameterError
from pictl.checks import check_allocation, check_int, check_nonnegative
from pictl.loop import LinearLoop
from pictl.lyapunov import spectral_radius as _spectral_radius

__all__ = ["random_loop"]

NoiseKind = Literal["anisotropic", "isotropic"]


def random_loop(
    n: int,
    m: int,
    *,
    seed: int,
    spectral_radius: float = 0.8,
    noise: NoiseKind = "anisotropic",
    motor_noise: float = 0.0,
) -> LinearLoop:
    """A random linear loop ``s' = T s + V a + rho`` (Eq. 6-8) drawn from a seeded generator.

    Parameters
    ----------
    n, m : int
        Number of sensors and motors (``m < n`` is the under-actuated case).
    seed : int
        Seed of ``numpy.random.default_rng``: the same seed gives the same loop.
    spectral_radius : float
        Spectral radius of the world matrix ``T`` (a Gaussian matrix rescaled to it;
        0 gives ``T = 0``, values >= 1 give an unstable world).
    noise : {"anisotropic", "isotropic"}
        Sensor noise ``Sr``: ``A A^T / n + 0.5 I`` with Gaussian ``A``, or ``I``.
    motor_noise : float
        Motor noise covariance ``Sk = motor_noise * I``.

    Returns
    -------
    LinearLoop

    Examples
    --------
    >>> import pictl
    >>> loop = pictl.random_loop(4, 2, seed=0, spectral_radius=0.5)
    >>> round(float(pictl.spectral_radius(loop.T)), 12)
    0.5
    """
    n = check_int("n", n, 1)
    m = check_int("m", m, 1)
    check_allocation("random_loop's T (n x n) and V (n x m)", n * max(n, m))
    seed = check_int("seed", seed, 0)
    r = check_nonnegative("spectral_radius", spectral_radius)
    sk = check_nonnegative("motor_noise", motor_noise)
    if noise not in ("anisotropic", "isotropic"):
        raise InvalidParameterError(f"noise must be 'anisotropic' or 'isotropic', got {noise!r:.40}")
    rng = np.random.default_rng(seed)
    T = rng.standard_normal((n, n))
    rad = float(_spectral_radius(T))
    T = T * (r / rad) if rad > 0 else np.zeros((n, n))
    V = rng.standard_normal((n, m))
    if noise == "anisotropic":
        A = rng.standard_normal((n, n))
        Sr = A @ A.T / n + 0.5 * np.eye(n)
    else:
        Sr = np.eye(n)
    Sk = sk * np.eye(m) if sk > 0 else None
    return LinearLoop(T, V, Sr, Sk)
