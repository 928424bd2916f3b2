"""Estimating the PI from samples: the paper's "sampling problem" (Sec 4.2.2, 6).

:func:`estimate_pi` is the Gaussian plug-in estimator of ``I(S_{t+tau}; S_t)``
from a trajectory: the joint sample covariance of the lagged pairs
``(s_t, s_{t+tau})`` and Cholesky log-determinants,
``I^ = 1/2 [ln det S_xx + ln det S_yy - ln det S]``, an analytic bias correction
and a confidence interval (asymptotic under the fitted VAR(1), or a circular
block bootstrap). The cost is linear in the number of samples (a few
``N x n x n`` matrix products).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, NonFiniteError, PictlError, ShapeError
from pictl._lazy import sla
from pictl.checks import as_real_array, check_allocation, check_real, check_tau, describe
from pictl.learning._checks import check_int, check_positive, check_probability

__all__ = ["PIEstimate", "default_block_length", "estimate_pi", "var1_weight", "wishart_logdet_bias"]

Array = NDArray[np.float64]

_MAX_RADIUS = 0.9999  # fitted VAR(1) spectral radius from which the fit counts as non-stationary
_BLEND_LO, _BLEND_HI = 0.5, 2.0  # effective samples: independent-pairs below, VAR(1) above
_MISFIT_LO, _MISFIT_HI = 5.0, 50.0  # VAR(1) misfit: VAR(1) below, independent-pairs above
_BLOCK_SCALE = 3.0  # default block length: _BLOCK_SCALE (N t^2)^(1/3)
_BOOT_CELLS = 1 << 21  # floats held at once by the bootstrap's block sums and resample chunks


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
    var1_radius : float
        Spectral radius ``rho`` of the fitted VAR(1) ``R^ = C^(1)^T C^(0)^{-1}``.
    effective_samples : float
        ``N (1 - rho^2) / (1 + rho^2)``, the number of pairs discounted by the
        correlation time, or ``N / t`` with the fit's integrated correlation time ``t``
        if smaller (transient growth of a non-normal fit, :func:`_var1_corrections`;
        a diagnostic: below about 20 the estimate is rough; a process
        that close to non-stationarity needs more samples).
    correction : str
        ``"var1"`` (bias and variance of the fitted VAR(1), used whenever that fit is
        stationary with at least 2 effective samples), ``"independent"`` (Wishart bias
        and a kernel variance: no stationary fit) or ``"blend"`` (in between, weight
        :attr:`var1_weight`).
    var1_weight : float
        Weight of the VAR(1) correction in ``bias`` and the variance (:func:`var1_weight`).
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
    var1_radius: float = float("nan")
    effective_samples: float = float("nan")
    correction: str = "var1"
    var1_weight: float = 1.0

    def contains(self, x: float) -> bool:
        """Whether ``x`` lies in the confidence interval."""
        return bool(self.ci_low <= check_real("x", x) <= self.ci_high)


def wishart_logdet_bias(d: int, nu: float) -> float:
    """``E[ln det S] - ln det Sigma`` for a sample covariance with ``nu`` degrees of freedom.

    ``nu S ~ Wishart_d(Sigma, nu)``, so ``E ln det S = ln det Sigma + d ln(2/nu) +
    sum_{i=1}^{d} psi((nu - i + 1)/2)`` (about ``-d(d+1)/(2 nu)``).
    """
    d = check_int("d", d, 1)
    check_allocation("d", d)
    nu = check_positive("nu", nu)
    if nu <= d - 1:
        raise InvalidParameterError(f"nu must be > d - 1 = {d - 1} (the Wishart degrees of freedom), got {nu!r}")
    i = np.arange(1, d + 1)
    from scipy.special import digamma  # loaded when used: it slows `import pictl`

    return float(d * np.log(2.0 / nu) + np.sum(digamma((nu - i + 1) / 2.0)))


def _states(states: ArrayLike) -> Array:
    arr = as_real_array("states", states)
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


def _var1_corrections(
    C0: Array,
    C1: Array,
    tau: int,
    Sxx: Array,
    Syy: Array,
    S: Array,
    G: Array,
    N: int,
) -> tuple[float, float, float, float] | None:
    """First-order bias and asymptotic variance of the plug-in under a fitted Gaussian VAR(1).

    With ``R = C1^T C0^{-1}`` the autocovariances are ``C(k) = E s_t s_{t+k}^T = C0 (R^T)^k``
    and those of the pairs ``z_t = (s_t, s_{t+tau})`` are
    ``Gamma_h = [[C(h), C(h+tau)], [C(h-tau), C(h)]]`` (``C(-k) = C(k)^T``). For a
    sample covariance ``Q^`` (divisor ``N - 1``) of a block of ``z`` with covariance
    ``Q`` and ``M = Q^{-1}``, the second-order delta method gives
    ``E ln det Q^ - ln det Q = d ln(N/(N-1)) - tr(M LRV)/N
    - (1/2N) sum_h [(tr M Gamma_h)^2 + tr(M Gamma_h^T M Gamma_h^T)]``
    (Isserlis; ``LRV = sum_h Gamma_h`` from the mean estimate), and the influence
    ``psi = z^T G z`` has long-run variance ``2 sum_h tr(G Gamma_h G Gamma_h^T)``.

    The fit's correlation time ``t = sum_h tr(C(h) C0^-1 C(h)^T C0^-1) / n`` (over all
    lags; ``(1 + r^2)/(1 - r^2)`` for a scalar AR(1)) also counts transient growth of a
    non-normal ``R``.

    Returns ``(bias, long-run variance of psi, spectral radius of R, t)`` or ``None`` if
    the fitted VAR(1) is not stationary (radius at least ``_MAX_RADIUS``) or the
    corrections are not finite.
    """
    n = C0.shape[0]
    # whiten by C0 = L L^T first: the bias and variance are invariant under s -> L^{-1} s, and
    # badly scaled components (explosive or near-collinear data) would overflow the lag recursion
    try:
        Lc = np.linalg.cholesky(C0)
    except np.linalg.LinAlgError:
        return None
    W = np.linalg.inv(Lc)  # (scipy's solve_triangular costs ~10 ms a call here on tiny matrices)
    B = np.zeros((2 * n, 2 * n))
    B[:n, :n] = B[n:, n:] = W
    C0, C1, Sxx, Syy = np.eye(n), W @ C1 @ W.T, W @ Sxx @ W.T, W @ Syy @ W.T
    S = B @ S @ B.T
    Lb = np.zeros((2 * n, 2 * n))
    Lb[:n, :n] = Lb[n:, n:] = Lc
    G = Lb.T @ G @ Lb
    R = C1.T
    if not np.all(np.isfinite(R)):
        return None
    rho = float(np.max(np.abs(np.linalg.eigvals(R))))
    if not rho < _MAX_RADIUS:
        return None
    H = tau + 2 if rho < 1e-12 else int(np.ceil(np.log(1e-13) / np.log(rho))) + tau + 2
    H = max(tau + 2, min(H, int(4e6 // (n * n)), 200000))
    Cs = np.empty((H + tau + 1, n, n))
    Cs[0] = C0
    RT = R.T
    for k in range(1, H + tau + 1):
        Cs[k] = Cs[k - 1] @ RT
    h = np.arange(H + 1)
    Cm = np.where((h - tau >= 0)[:, None, None], Cs[np.abs(h - tau)], np.swapaxes(Cs[np.abs(h - tau)], 1, 2))
    Gj = np.empty((H + 1, 2 * n, 2 * n))
    Gj[:, :n, :n] = Cs[: H + 1]
    Gj[:, n:, n:] = Cs[: H + 1]
    Gj[:, :n, n:] = Cs[tau : H + tau + 1]
    Gj[:, n:, :n] = Cm
    w = np.full(H + 1, 2.0)
    w[0] = 1.0

    def beta(Q: Array, Gam: Array) -> float:
        M = np.linalg.inv(Q)
        d = Q.shape[0]
        lrv = Gam[0] + np.sum(Gam[1:] + np.swapaxes(Gam[1:], 1, 2), axis=0)
        tr1 = np.einsum("ij,hji->h", M, Gam)
        A = M @ np.swapaxes(Gam, 1, 2)
        tr2 = np.einsum("hij,hji->h", A, A)
        curv = float(np.sum(w * (tr1 * tr1 + tr2)))
        return d * np.log(N / (N - 1.0)) - float(np.trace(M @ lrv)) / N - curv / (2.0 * N)

    Gx = Cs[: H + 1]
    bias = 0.5 * (beta(Sxx, Gx) + beta(Syy, Gx) - beta(S, Gj))
    B1 = G @ Gj
    B2 = G @ np.swapaxes(Gj, 1, 2)
    lrv_psi = 2.0 * float(np.sum(w * np.einsum("hij,hji->h", B1, B2)))
    t_corr = 1.0 + 2.0 * float(np.sum(Cs[1 : H + 1] ** 2)) / n  # whitened: C(h) = (R^T)^h
    if not (np.isfinite(bias) and np.isfinite(lrv_psi) and np.isfinite(t_corr)):
        return None
    return float(bias), max(lrv_psi, 0.0), rho, t_corr


def _var1_radius(C0: Array, C1: Array) -> float:
    """Spectral radius of the fitted VAR(1) ``R^ = C1^T C0^{-1}`` (NaN if ``C0`` is singular)."""
    try:
        R = np.linalg.solve(C0, C1)
    except np.linalg.LinAlgError:
        return float("nan")
    if not np.all(np.isfinite(R)):
        return float("nan")
    return float(np.max(np.abs(np.linalg.eigvals(R))))


def estimate_pi(
    states: ArrayLike,
    tau: int = 1,
    *,
    ci: float = 0.95,
    method: str = "asymptotic",
    seed: int = 0,
    n_boot: int = 200,
    block_length: int | None = None,
    correction: str = "auto",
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
        ``asymptotic``: normal interval with the delta-method variance of the
        influence ``psi_t = z_t^T G z_t``, ``G = dI/dS = 1/2 [blkdiag(S_xx^-1,
        S_yy^-1) - S^-1]``, summed over the autocovariances of the fitted VAR(1)
        (the paper's process, Eq. 9). ``bootstrap``: the standard error from a
        circular block bootstrap of the pairs (``n_boot`` resamples of overlapping
        blocks, :func:`_bootstrap`), which does not rely on the VAR(1) form (use it
        for saturated or thinned data); its interval is ``bias_corrected +- t se``
        with a Student quantile whose degrees of freedom count the blocks.
    seed : int, default 0
        Seed of the bootstrap resampling.
    n_boot : int, default 200
        Bootstrap resamples.
    block_length : int, optional
        Bootstrap block length in pairs; default ``2 (N t^2)^(1/3)`` (at most
        ``N/4``) with ``t = (1 + r^2)/(1 - r^2)`` the correlation time of the
        influence values and ``r`` the spectral radius of the fitted VAR(1). A given
        one must fit in a run and leave at least 2 blocks: at most
        ``min(N, K N / 2)`` for ``K`` runs of ``N`` pairs.
    correction : {"auto", "var1", "independent"}, default "auto"
        Which bias correction and variance to use. ``auto``: the VAR(1) ones
        whenever the fitted VAR(1) is stationary, else the independent-pairs ones
        (blended smoothly for fits with 0.5-2 effective samples, see Notes).
        ``var1`` insists on the VAR(1) form (an error if the fit is not
        stationary); ``independent`` treats the pairs as independent draws
        (Wishart bias, kernel variance: for data known to be uncorrelated in time,
        or to compare).

    Returns
    -------
    PIEstimate

    Notes
    -----
    Bias correction. The plug-in is biased at order ``1/N``: for independent
    pairs only by the curvature of ``ln det`` (the Wishart result
    ``E ln det S - ln det Sigma = d ln(2/nu) + sum_i psi((nu - i + 1)/2)``,
    :func:`wishart_logdet_bias`, about ``+n^2/(2N)`` for the PI, the mean
    ``n_x n_y / (2N)`` of JIDT's chi-square null), but a time series adds a
    larger, negative term (Kendall's bias of autocorrelations, for AR(1)
    ``a = 0.9`` about ``-12/N`` nats). The correction subtracts the full first-order
    bias of the second-order delta method evaluated at the fitted VAR(1)
    ``R^ = C^(1)^T C^(0)^{-1}`` (:func:`_var1_corrections`). The choice between
    the two depends on whether that fit is stationary (spectral radius of ``R^``
    below ``1 - 1e-4``), not on a sample count: a threshold at 20 effective samples
    sent about 40 % of well-behaved series with about 21 of them down the wrong
    branch (coverage 0.90 instead of 0.95). Only fits at the unit circle, with
    fewer than 2 effective samples ``N (1 - r^2)/(1 + r^2)`` (explosive or
    unit-root data), move smoothly to the independent-pairs correction
    (:func:`var1_weight`), where the first-order VAR(1) bias ``~ -1/n_eff`` diverges.
    With few effective samples (below about 20) the estimate is rough either way;
    the interval then widens with the fitted correlation time.

    The estimator targets the stationary PI: start from the stationary
    distribution (or drop a burn-in) and do not thin the trajectory unless ``tau``
    is meant in units of the thinning. The cost is a few ``N x n x n`` matrix
    products plus ``O(H n^3)`` for ``H`` autocovariance lags; the bootstrap's
    memory stays bounded for any ``N`` (:func:`_bootstrap`).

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
    if not isinstance(correction, str) or correction not in ("auto", "var1", "independent"):
        raise InvalidParameterError(f"correction must be 'auto', 'var1' or 'independent', got {correction!r}")
    seed = check_int("seed", seed, 0)
    n_boot = check_int("n_boot", n_boot, 20)
    if block_length is not None:
        block_length = check_int("block_length", block_length, 1)
    arr = _states(states)
    N, K, n = arr.shape
    if method == "bootstrap":
        check_allocation("the bootstrap (n_boot x (2n)^2 resampled moments)", n_boot * (2 * n) ** 2)
    Np = N - tau
    if Np < 2 or Np * K < 2 * n + 2:
        raise InvalidParameterError(
            f"need more samples than 2 n + 2 = {2 * n + 2} lagged pairs (and at least 2 per run) for tau = {tau}; "
            f"got {max(Np, 0)} x {K}"
        )
    npairs = Np * K
    if method == "bootstrap" and block_length is not None:
        longest = min(Np, npairs // 2)  # a block lies within one run; the resamples need >= 2 blocks
        if block_length > longest:
            raise InvalidParameterError(
                f"block_length must be at most {longest} for {Np} lagged pairs per run x {K} run(s): a block of "
                "consecutive pairs lies within one run and the bootstrap needs at least 2 blocks to resample "
                f"(its interval has one degree of freedom per block); got {describe(block_length)}"
            )
    flat = arr.reshape(-1, n)
    mu = flat.mean(axis=0)
    spread = float(np.mean(flat[: min(len(flat), 4096)].var(axis=0))) if len(flat) > 1 else 0.0
    if float(mu @ mu) > 1e4 * max(spread, 1e-300):
        arr = arr - mu  # large offsets: centre before the uncentred products below
    X = arr[:-tau].reshape(npairs, n)
    Y = arr[tau:].reshape(npairs, n)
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

    G = -0.5 * np.linalg.inv(S)
    G[:n, :n] += 0.5 * np.linalg.inv(Sxx)
    G[n:, n:] += 0.5 * np.linalg.inv(Syy)
    G = 0.5 * (G + G.T)

    # the VAR(1) fit: C(0), C(1) from the lag-1 pairs
    if tau == 1:
        C1 = Sxy
    else:
        X1 = arr[:-1].reshape(-1, n)
        Y1 = arr[1:].reshape(-1, n)
        m1x, m1y = X1.mean(axis=0), Y1.mean(axis=0)
        C1 = (X1.T @ Y1 - X1.shape[0] * np.outer(m1x, m1y)) / (X1.shape[0] - 1.0)
    C0 = 0.5 * (Sxx + Syy)
    radius = _var1_radius(C0, C1)
    r2 = min(radius, 1.0) ** 2 if np.isfinite(radius) else 1.0
    n_eff = npairs * (1.0 - r2) / (1.0 + r2)
    var1 = None if correction == "independent" else _var1_corrections(C0, C1, tau, Sxx, Syy, S, G, npairs)
    misfit = _var1_misfit(S, C0, C1)
    if correction == "var1" and (var1 is None or not misfit < _MISFIT_HI):
        raise PictlError(
            "correction='var1' needs a stationary VAR(1) fit that describes the data, but the fitted R has "
            f"spectral radius {radius:.6g} (limit {_MAX_RADIUS}) and misfit {misfit:.3g} (limit {_MISFIT_HI:g}); "
            "use correction='auto' or 'independent'"
        )
    w = 0.0 if var1 is None else (1.0 if correction == "var1" else var1_weight(n_eff, misfit))
    bias = lrv = 0.0
    if w < 1.0:
        bias = 0.5 * (2.0 * wishart_logdet_bias(n, dof) - wishart_logdet_bias(2 * n, dof))
        lrv = _long_run_variance(_psi(X - mx, Y - my, G, n).reshape(Np, K))
    if var1 is not None and w > 0.0:
        bias = w * var1[0] + (1.0 - w) * bias
        lrv = w * var1[1] + (1.0 - w) * lrv
    used = "var1" if w == 1.0 else ("independent" if w == 0.0 else "blend")
    corrected = value - bias

    from scipy.special import ndtri, stdtrit  # quantiles without scipy.stats; loaded when used

    if method == "asymptotic":
        se = float(np.sqrt(lrv / npairs))
        zq = float(ndtri(0.5 + level / 2.0))
    else:
        Zc = np.concatenate(((X - mx).reshape(Np, K, n), (Y - my).reshape(Np, K, n)), axis=-1)
        se, df = _bootstrap(Zc, n, seed, n_boot, block_length, radius if np.isfinite(radius) else 1.0)
        zq = float(stdtrit(df, 0.5 + level / 2.0))
    lo, hi = corrected - zq * se, corrected + zq * se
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
        radius,
        float(n_eff),
        used,
        float(w),
    )


def _psi(Xc: Array, Yc: Array, G: Array, n: int) -> Array:
    Wx = Xc @ G[:n, :n] + Yc @ G[n:, :n]
    Wy = Xc @ G[:n, n:] + Yc @ G[n:, n:]
    return np.einsum("ij,ij->i", Wx, Xc) + np.einsum("ij,ij->i", Wy, Yc)


def var1_weight(effective_samples: float, misfit: float = 1.0) -> float:
    """Weight of the VAR(1) correction against the independent-pairs one in ``correction="auto"``.

    The product of two smoothsteps: in the effective samples, 1 from ``_BLEND_HI`` (2) on and 0
    below ``_BLEND_LO`` (0.5); in the model misfit (:func:`_var1_misfit`), 1 up to
    ``_MISFIT_LO`` (5) and 0 from ``_MISFIT_HI`` (50), on a log scale. A stationary fit thus
    keeps the VAR(1) correction whatever its noisy sample count; only fits at the unit circle,
    where the first-order bias ``~ -1/n_eff`` diverges, or data the fitted VAR(1) does not
    describe (explosive series: ``S_xx`` far from ``S_yy``) move continuously to the Wishart one.
    Measured on stationary series (6-D, 200 samples, spectral radius 0.98) the misfit stays below 3.
    """
    t = min(max((float(effective_samples) - _BLEND_LO) / (_BLEND_HI - _BLEND_LO), 0.0), 1.0)
    u = np.log(max(float(misfit), 1e-300) / _MISFIT_LO) / np.log(_MISFIT_HI / _MISFIT_LO)
    u = 1.0 - min(max(float(u), 0.0), 1.0) if np.isfinite(u) else 0.0
    return t * t * (3.0 - 2.0 * t) * u * u * (3.0 - 2.0 * u)


def _var1_misfit(S: Array, C0: Array, C1: Array) -> float:
    """Largest eigenvalue of ``S^{-1/2} Gamma_0 S^{-1/2}``: the fitted VAR(1)'s pair covariance
    ``Gamma_0 = [[C0, C1], [C1^T, C0]]`` against the sample one ``S`` (about 1 for stationary data)."""
    try:
        Lc = np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        return float("inf")
    G0 = np.block([[C0, C1], [C1.T, C0]])
    Li = np.linalg.inv(Lc)
    A = Li @ G0 @ Li.T
    ev = np.linalg.eigvalsh(0.5 * (A + A.T))
    return float(ev[-1]) if np.all(np.isfinite(ev)) else float("inf")


def default_block_length(n_pairs: int, radius: float) -> int:
    """Default bootstrap block length ``ceil(2 (N t^2)^(1/3))``, at most ``N / 4``.

    ``t = (1 + r^2)/(1 - r^2)`` (``r = min(radius, 0.99)``) is the correlation time of
    the influence values, whose autocorrelation decays like ``r^(2h)`` for a VAR(1)
    with spectral radius ``r``. Twice the MSE-order length keeps the block
    variance's bias ``-sum_h |h| gamma_h / L`` small against its spread.
    """
    r2 = min(abs(radius), 0.99) ** 2 if np.isfinite(radius) else 0.99**2
    tau_c = (1.0 + r2) / (1.0 - r2)
    Lb = int(np.ceil(_BLOCK_SCALE * (n_pairs * tau_c * tau_c) ** (1.0 / 3.0)))
    return max(1, min(Lb, n_pairs // 4 if n_pairs >= 8 else 1))


def _bootstrap(
    Zc: Array,
    n: int,
    seed: int,
    n_boot: int,
    block_length: int | None,
    radius: float,
) -> tuple[float, float]:
    """Circular block-bootstrap standard error of the plug-in and the degrees of freedom of its interval.

    ``Zc`` (Np, K, 2n) are the centred pairs of ``K`` runs. A resample joins
    blocks of ``L`` consecutive pairs that start anywhere in a run (overlapping,
    wrapping around the run's end, so every pair is equally likely), drawn from all
    runs; the plug-in is recomputed from the resample's first and second moments,
    which are sums of block sums. The block sums of ``z`` and ``z z^T`` come from
    cumulative sums over the run, so the cost is linear in ``N`` and independent of
    ``L``. Memory is bounded: for long series the block starts are restricted to
    a grid of stride ``g`` (``L`` rounded up to a multiple of ``g``) so that at
    most ``_BOOT_CELLS`` block sums are held, and the resamples are drawn in
    chunks of that size too (``g = 1``, every start allowed, unless
    ``K N 2n (2n + 1)`` exceeds it).

    The replicates' variance is rescaled to the full number of pairs and divided by
    ``1 - L/N``: the block variance of a centred series is biased low by the variance
    of its mean, ``L/N`` relative. The block variance itself scatters (about
    ``(4/3) L / N`` relative, Kunsch 1989), so the interval uses a Student quantile
    with ``N / L`` degrees of freedom (one per block; 1.5 N/L under-covered on short
    series in the Monte Carlo of tests/pictl/learning/test_estimation_coverage.py).
    """
    Np, K, d = Zc.shape
    npairs = Np * K
    Lb = default_block_length(Np, radius) if block_length is None else block_length
    Lb = max(1, min(Lb, Np))
    p = d + d * d
    g = max(1, -(-K * Np * p // _BOOT_CELLS))  # grid stride of the block starts
    g = min(g, max(1, Np // 8))
    m = max(1, -(-Lb // g))  # segments per block
    nseg = Np // g
    m = min(m, nseg)
    Lb = m * g
    check_allocation("the bootstrap block sums (runs x segments x (2n + (2n)^2))", K * (nseg + m) * p)
    # segment sums of z and z z^T, shape (K, nseg, p)
    Zs = Zc[: nseg * g].reshape(nseg, g, K, d)
    M1 = Zs.sum(axis=1)
    Zt = Zs.transpose(0, 2, 1, 3)  # (nseg, K, g, d): one batched matrix product per segment
    M2 = (np.swapaxes(Zt, -1, -2) @ Zt).reshape(nseg, K, d * d)
    seg = np.concatenate((M1, M2), axis=-1).transpose(1, 0, 2)
    # circular block sums over m consecutive segments: cumulative sums on the wrapped run
    ext = np.concatenate((np.zeros((K, 1, p)), seg, seg[:, : m - 1]), axis=1)
    np.cumsum(ext, axis=1, out=ext)
    blocks = (ext[:, m : m + nseg] - ext[:, :nseg]).reshape(K * nseg, p)
    nblk = max(1, round(npairs / Lb))
    Nr = float(nblk * Lb)
    rng = np.random.default_rng(seed)
    reps = np.empty(n_boot)
    chunk = max(1, _BOOT_CELLS // (nblk * p))
    for lo in range(0, n_boot, chunk):
        c = min(chunk, n_boot - lo)
        idx = rng.integers(0, K * nseg, size=(c, nblk))
        tot = blocks[idx].sum(axis=1)
        S1 = tot[:, :d] / Nr
        S2 = tot[:, d:].reshape(c, d, d)
        cov = (S2 - Nr * S1[:, :, None] * S1[:, None, :]) / (Nr - 1.0)
        cov = 0.5 * (cov + np.swapaxes(cov, -1, -2))
        reps[lo : lo + c] = _mi_from_cov(cov, n)
    reps = reps[np.isfinite(reps)]
    if reps.size < 10:
        raise PictlError(
            "the bootstrap failed: too many degenerate resamples (use more samples or method='asymptotic')"
        )
    # rescale to the full sample; undo the centring bias (1 - L/N) of the block variance
    se = float(np.std(reps, ddof=1)) * np.sqrt(Nr / npairs / max(1.0 - Lb / npairs, 0.5))
    return se, max(npairs / Lb, 2.0)
