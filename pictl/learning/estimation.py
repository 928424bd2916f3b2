"""Estimating the PI from samples: the paper's "sampling problem" (Sec 4.2.2, 6).

:func:`estimate_pi` is the Gaussian plug-in estimator of ``I(S_{t+tau}; S_t)``
from a trajectory: the joint sample covariance of the lagged pairs
``(s_t, s_{t+tau})`` and Cholesky log-determinants,
``I^ = 1/2 [ln det S_xx + ln det S_yy - ln det S]``, an analytic bias correction
and a confidence interval. The cost is linear in the number of samples (a few
``N x n x n`` matrix products).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray
from scipy.special import digamma
from scipy.stats import norm

from pictl._errors import InvalidParameterError, NonFiniteError, PictlError, ShapeError
from pictl._validation import check_tau
from pictl.learning._checks import check_int, check_probability

__all__ = ["PIEstimate", "estimate_pi", "wishart_logdet_bias"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PIEstimate:
    """Result of :func:`estimate_pi` (nats).

    Attributes
    ----------
    value : float
        Plug-in estimate.
    bias_corrected : float
        ``value - bias`` (may be slightly negative when the true PI is near 0).
    ci_low, ci_high : float
        Confidence interval at level :attr:`ci` (lower end clipped at 0).
    n_samples : int
        Number of lagged pairs used.
    std_error : float
        Standard error of the estimate.
    bias : float
        The analytic bias that was subtracted.
    tau : int
    ci : float
    method : str
    """

    value: float
    bias_corrected: float
    ci_low: float
    ci_high: float
    n_samples: int
    std_error: float
    bias: float
    tau: int
    ci: float
    method: str

    def contains(self, x: float) -> bool:
        """Whether ``x`` lies in the confidence interval."""
        return bool(self.ci_low <= x <= self.ci_high)


def wishart_logdet_bias(d: int, nu: float) -> float:
    """``E[ln det S] - ln det Sigma`` for a sample covariance with ``nu`` degrees of freedom.

    ``nu S ~ Wishart_d(Sigma, nu)``, so ``E ln det S = ln det Sigma + d ln(2/nu) +
    sum_{i=1}^{d} psi((nu - i + 1)/2)`` (about ``-d(d+1)/(2 nu)``).
    """
    i = np.arange(1, d + 1)
    return float(d * np.log(2.0 / nu) + np.sum(digamma((nu - i + 1) / 2.0)))


def _states(states: ArrayLike) -> Array:
    arr = np.asarray(states, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None, None]
    elif arr.ndim == 2:
        arr = arr[:, None, :]
    elif arr.ndim != 3:
        raise ShapeError(f"states must have shape (N,), (N, n) or (N, K, n) (K independent runs), got {arr.shape}")
    with np.errstate(over="ignore", invalid="ignore"):
        total = float(np.sum(arr))
    if not np.isfinite(total) and not np.all(np.isfinite(arr)):
        raise NonFiniteError("states contain NaN or infinite entries")
    return arr


def _logdet_chol(S: Array, what: str) -> float:
    try:
        L = sla.cholesky(S, lower=True, check_finite=False)
    except np.linalg.LinAlgError:
        raise PictlError(
            f"the sample covariance of {what} is singular: constant or collinear state components "
            "carry no estimable information"
        ) from None
    return float(2.0 * np.sum(np.log(np.diag(L))))


def _long_run_variance(psi: Array) -> float:
    """Long-run variance of a (N, K) series (K independent runs): AR(1) prewhitening + Bartlett kernel."""
    N = psi.shape[0]
    psi = psi - psi.mean()
    g0 = float(np.mean(psi * psi))
    if N < 3 or g0 <= 0.0:
        return max(g0, 0.0)
    rho = float(np.sum(psi[1:] * psi[:-1]) / max(np.sum(psi[:-1] * psi[:-1]), 1e-300))
    rho = min(max(rho, -0.98), 0.98)
    u = psi[1:] - rho * psi[:-1]
    Nu = u.shape[0]
    L = min(int(4.0 * (Nu / 100.0) ** (2.0 / 9.0)), Nu - 1)
    lrv = float(np.mean(u * u))
    for j in range(1, L + 1):
        lrv += 2.0 * (1.0 - j / (L + 1.0)) * float(np.sum(u[j:] * u[:-j])) / u[j:].size
    return max(lrv, 0.0) / (1.0 - rho) ** 2


def _mi_from_cov(S: Array, n: int) -> Array:
    """Gaussian MI of the two n-blocks of a stack of covariances (..., 2n, 2n)."""
    def ld(M: Array) -> Array:
        try:
            L = np.linalg.cholesky(M)
            return 2.0 * np.sum(np.log(np.diagonal(L, axis1=-2, axis2=-1)), axis=-1)
        except np.linalg.LinAlgError:
            sign, val = np.linalg.slogdet(M)
            return np.where(sign > 0, val, np.inf)

    return 0.5 * (ld(S[..., :n, :n]) + ld(S[..., n:, n:]) - ld(S))


def estimate_pi(
    states: ArrayLike,
    tau: int = 1,
    *,
    ci: float = 0.95,
    method: str = "asymptotic",
    seed: int = 0,
    n_boot: int = 200,
    block_length: int | None = None,
) -> PIEstimate:
    """Gaussian plug-in estimate of ``I(S_{t+tau}; S_t)`` from a trajectory, with bias correction and CI.

    Parameters
    ----------
    states : array_like, shape (N,), (N, n) or (N, K, n)
        Consecutive states ``s_0 ... s_{N-1}``; with a middle axis, ``K``
        independent runs of the same process (pairs never cross runs).
    tau : int, default 1
        Lead time (Eq. 36); the pairs are ``(s_t, s_{t+tau})``.
    ci : float, default 0.95
        Confidence level in (0, 1).
    method : {"asymptotic", "bootstrap"}
        ``asymptotic``: delta method with the influence function
        ``psi_t = z_t^T G z_t``, ``G = dI/dS = 1/2 [blkdiag(S_xx^-1, S_yy^-1) - S^-1]``,
        and a long-run (autocorrelation-robust) variance of ``psi``: AR(1)
        prewhitening and a Bartlett kernel. ``bootstrap``: non-overlapping block
        bootstrap of the pairs (blocks of about ``max(N^(1/3), 4 tau_psi)``
        pairs), ``n_boot`` resamples, basic interval.
    seed : int, default 0
        Seed of the bootstrap resampling.
    n_boot : int, default 200
        Bootstrap resamples.
    block_length : int, optional
        Bootstrap block length (pairs).

    Returns
    -------
    PIEstimate

    Notes
    -----
    The bias correction is exact for independent Gaussian pairs: a sample
    covariance with ``nu = N - 1`` degrees of freedom has
    ``E ln det S - ln det Sigma = d ln(2/nu) + sum_i psi((nu - i + 1)/2)``
    (:func:`wishart_logdet_bias`), so the plug-in is biased by
    ``1/2 [2 b(n) - b(2n)]``, about ``n^2 / (2N)``. For a time series the
    dependence between pairs changes the bias only at higher order, well below
    the standard error (tested by coverage).

    The estimator targets the stationary PI: start from the stationary
    distribution (or drop a burn-in) and do not thin the trajectory unless ``tau``
    is meant in units of the thinning.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0); x = np.zeros(20000)
    >>> for t in range(1, x.size): x[t] = 0.9 * x[t - 1] + rng.standard_normal()
    >>> est = estimate_pi(x[1000:])
    >>> est.contains(0.830366)
    True
    """
    tau = check_tau(tau)
    level = check_probability("ci", ci)
    if method not in ("asymptotic", "bootstrap"):
        raise InvalidParameterError(f"method must be 'asymptotic' or 'bootstrap', got {method!r}")
    seed = check_int("seed", seed, 0)
    n_boot = check_int("n_boot", n_boot, 20)
    arr = _states(states)
    N, K, n = arr.shape
    Np = N - tau
    if Np < 2 or Np * K < 2 * n + 2:
        raise InvalidParameterError(
            f"need more samples than 2 n + 2 = {2 * n + 2} lagged pairs (and at least 2 per run) for tau = {tau}; "
            f"got {max(Np, 0)} x {K}"
        )
    npairs = Np * K
    mu = arr.reshape(-1, n).mean(axis=0)
    Z = arr - mu
    X = Z[:-tau].reshape(npairs, n)
    Y = Z[tau:].reshape(npairs, n)
    mx = X.mean(axis=0)
    my = Y.mean(axis=0)
    dof = npairs - 1.0
    Sxx = (X.T @ X - npairs * np.outer(mx, mx)) / dof
    Syy = (Y.T @ Y - npairs * np.outer(my, my)) / dof
    Sxy = (X.T @ Y - npairs * np.outer(mx, my)) / dof
    Sxx = 0.5 * (Sxx + Sxx.T)
    Syy = 0.5 * (Syy + Syy.T)
    S = np.block([[Sxx, Sxy], [Sxy.T, Syy]])
    ld_x = _logdet_chol(Sxx, "s_t")
    ld_y = _logdet_chol(Syy, f"s_(t+{tau})")
    ld_j = _logdet_chol(S, "the lagged pairs")
    value = 0.5 * (ld_x + ld_y - ld_j)
    bias = 0.5 * (2.0 * wishart_logdet_bias(n, dof) - wishart_logdet_bias(2 * n, dof))
    corrected = value - bias

    # influence function psi_t = z^T G z with G = dI/dS
    Sinv = np.linalg.inv(S)
    G = -0.5 * Sinv
    G[:n, :n] += 0.5 * np.linalg.inv(Sxx)
    G[n:, n:] += 0.5 * np.linalg.inv(Syy)
    G = 0.5 * (G + G.T)
    Xc = X - mx
    Yc = Y - my
    Wx = Xc @ G[:n, :n] + Yc @ G[n:, :n]
    Wy = Xc @ G[:n, n:] + Yc @ G[n:, n:]
    psi = (np.einsum("ij,ij->i", Wx, Xc) + np.einsum("ij,ij->i", Wy, Yc)).reshape(Np, K)

    if method == "asymptotic":
        se = float(np.sqrt(_long_run_variance(psi) / npairs))
        zq = float(norm.ppf(0.5 + level / 2.0))
        lo, hi = corrected - zq * se, corrected + zq * se
    else:
        lo, hi, se = _bootstrap(Xc, Yc, psi, Np, K, n, value, level, seed, n_boot, block_length)
    return PIEstimate(
        float(value),
        float(corrected),
        float(max(lo, 0.0)),
        float(max(hi, 0.0)),
        int(npairs),
        float(se),
        float(bias),
        tau,
        level,
        method,
    )


def _bootstrap(
    Xc: Array,
    Yc: Array,
    psi: Array,
    Np: int,
    K: int,
    n: int,
    value: float,
    level: float,
    seed: int,
    n_boot: int,
    block_length: int | None,
) -> tuple[float, float, float]:
    if block_length is None:
        p = psi - psi.mean()
        r = float(np.sum(p[1:] * p[:-1]) / max(np.sum(p[:-1] * p[:-1]), 1e-300)) if Np > 2 else 0.0
        r = min(max(abs(r), 0.0), 0.98)
        Lb = int(np.ceil(max(Np ** (1.0 / 3.0), 4.0 / (1.0 - r))))
    else:
        Lb = check_int("block_length", block_length, 1)
    Lb = max(1, min(Lb, Np // 4 if Np >= 8 else 1))
    nb = Np // Lb
    d = 2 * n
    Zp = np.concatenate((Xc.reshape(Np, K, n), Yc.reshape(Np, K, n)), axis=-1)[: nb * Lb]
    Zb = Zp.reshape(nb, Lb, K, d)
    M1 = Zb.sum(axis=1).reshape(nb * K, d)
    M2 = np.einsum("blki,blkj->bkij", Zb, Zb).reshape(nb * K, d * d)
    B = nb * K
    rng = np.random.default_rng(seed)
    counts = rng.multinomial(B, np.full(B, 1.0 / B), size=n_boot).astype(float)
    Nr = float(B * Lb)
    S1 = counts @ M1 / Nr
    S2 = (counts @ M2).reshape(n_boot, d, d)
    cov = (S2 - Nr * S1[:, :, None] * S1[:, None, :]) / (Nr - 1.0)
    cov = 0.5 * (cov + np.swapaxes(cov, -1, -2))
    reps = _mi_from_cov(cov, n)
    reps = reps[np.isfinite(reps)]
    if reps.size < 10:
        raise PictlError("the bootstrap failed: too many degenerate resamples (use more samples or method='asymptotic')")
    alpha = 1.0 - level
    q_lo, q_hi = np.quantile(reps, [alpha / 2.0, 1.0 - alpha / 2.0])
    return 2.0 * value - float(q_hi), 2.0 * value - float(q_lo), float(np.std(reps, ddof=1))
