"""The sampling problem: plug-in PI estimates against exact values, bias correction, coverage."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

import pictl
from pictl import learning as L
from pictl.learning.estimation import default_block_length


def _ar1(a: float, N: int, K: int, seed: int) -> np.ndarray:
    """K stationary AR(1) series x_t = a x_{t-1} + e_t, shape (N, K)."""
    e = np.random.default_rng(seed).standard_normal((N, K))
    e[0] /= np.sqrt(1 - a * a)
    return lfilter([1.0], [1.0, -a], e, axis=0)


@pytest.mark.parametrize("tau, exact", [(1, 0.830366), (2, 0.533702), (3, 0.379047)])
def test_public_ar1_values(tau: int, exact: float) -> None:
    """AR(1) a = 0.9, D = 1 (docs/math.md): I_k = -1/2 ln(1 - a^(2k))."""
    x = _ar1(0.9, 200_000, 1, seed=tau)[:, 0]
    est = L.estimate_pi(x, tau)
    assert est.contains(exact)
    assert est.bias_corrected == pytest.approx(exact, abs=0.015)
    assert est.n_samples == 200_000 - tau and est.tau == tau and est.method == "asymptotic"
    assert est.ci_low < est.bias_corrected < est.ci_high


def _rotation_runs(K: int, N: int, seed: int) -> np.ndarray:
    loop = pictl.LinearLoop(0.9 * pictl.rotation(np.pi / 6), np.eye(2), 0.01 * np.eye(2))
    tr = L.simulate(loop, L.frozen(), np.zeros((2, 2)), N - 1, ensemble=K, model="true", seed=seed, record_every=1)
    return tr.states  # (N, K, 2), stationary from the start


@pytest.mark.parametrize("tau, exact", [(1, 1.660731), (3, 0.758093)])
def test_asymptotic_interval_covers_the_exact_pi(tau: int, exact: float) -> None:
    """R = 0.9 U(pi/6), D = 0.01 I: 95% intervals over 300 seeded runs of 2000 steps."""
    S = _rotation_runs(300, 2000, seed=11)
    ests = [L.estimate_pi(S[:, k], tau) for k in range(S.shape[1])]
    coverage = np.mean([e.contains(exact) for e in ests])
    assert 0.90 <= coverage <= 0.99
    se = np.array([e.std_error for e in ests])
    spread = np.std([e.bias_corrected for e in ests])
    assert se.mean() == pytest.approx(spread, rel=0.15)
    pooled = L.estimate_pi(S, tau)  # all runs at once (pairs never cross runs)
    assert pooled.n_samples == 300 * (2000 - tau) and pooled.contains(exact)


def test_bootstrap_interval_covers_the_exact_pi() -> None:
    x = _ar1(0.9, 8000, 150, seed=5)
    ests = [L.estimate_pi(x[:, k], method="bootstrap", seed=k) for k in range(150)]
    coverage = np.mean([e.contains(0.830366) for e in ests])
    assert 0.87 <= coverage <= 1.0
    assert all(e.method == "bootstrap" and e.ci_low < e.ci_high for e in ests)
    again = L.estimate_pi(x[:, 0], method="bootstrap", seed=0)
    assert (again.ci_low, again.ci_high) == (ests[0].ci_low, ests[0].ci_high)  # seeded


def test_bias_correction_removes_the_time_series_bias() -> None:
    """Short AR(1) series: the plug-in is biased low (Kendall); the correction removes most of it."""
    x = _ar1(0.9, 500, 400, seed=6)
    ests = [L.estimate_pi(x[:, k]) for k in range(400)]
    raw = np.mean([e.value for e in ests]) - 0.830366
    corrected = np.mean([e.bias_corrected for e in ests]) - 0.830366
    sem = np.std([e.value for e in ests]) / np.sqrt(400)
    assert raw < -4 * sem  # a real bias of about -12/N nats
    assert abs(corrected) < 2.5 * sem
    assert np.mean([e.contains(0.830366) for e in ests]) >= 0.9


def test_independent_samples() -> None:
    """White noise: PI = 0; the bias is the Wishart term n^2 / (2N)."""
    x = np.random.default_rng(2).standard_normal((20000, 3))
    est = L.estimate_pi(x)
    assert est.contains(0.0)
    assert est.bias == pytest.approx(9 / (2 * 20000), rel=0.05)


def test_wishart_logdet_bias_by_monte_carlo() -> None:
    rng = np.random.default_rng(3)
    d, N = 3, 25
    Sigma = np.array([[2.0, 0.3, 0.0], [0.3, 1.0, 0.2], [0.0, 0.2, 0.5]])
    Lc = np.linalg.cholesky(Sigma)
    X = rng.standard_normal((20000, N, d)) @ Lc.T
    X = X - X.mean(axis=1, keepdims=True)
    S = np.einsum("rni,rnj->rij", X, X) / (N - 1)
    mc = np.mean(np.linalg.slogdet(S)[1]) - np.linalg.slogdet(Sigma)[1]
    assert mc == pytest.approx(L.wishart_logdet_bias(d, N - 1), abs=0.01)


def test_bad_estimation_input() -> None:
    x = _ar1(0.5, 100, 1, seed=0)[:, 0]
    with pytest.raises(pictl.InvalidParameterError, match="tau"):
        L.estimate_pi(x, 0)
    with pytest.raises(pictl.InvalidParameterError, match="ci"):
        L.estimate_pi(x, ci=1.5)
    with pytest.raises(pictl.InvalidParameterError, match="method"):
        L.estimate_pi(x, method="jackknife")
    with pytest.raises(pictl.InvalidParameterError, match="samples"):
        L.estimate_pi(x[:3])
    with pytest.raises(pictl.NonFiniteError):
        L.estimate_pi(np.r_[x, np.nan])
    with pytest.raises(pictl.ShapeError):
        L.estimate_pi(np.zeros((5, 5, 5, 5)))
    with pytest.raises(pictl.PictlError, match="singular"):
        L.estimate_pi(np.ones((100, 2)))


def test_a_million_samples_of_independent_data() -> None:
    """10^6 samples of n = 10 (their speed, the 1 s target, lives in bench/bench_learning.py)."""
    S = np.random.default_rng(0).standard_normal((1_000_000, 10))
    est = L.estimate_pi(S)
    assert est.n_samples == 999_999 and est.contains(0.0)


def test_nonstationary_data_falls_back_to_the_iid_correction() -> None:
    """An explosive series has no stationary VAR(1) fit: Wishart bias and a kernel variance, all finite."""
    e = np.random.default_rng(9).standard_normal((400, 2))
    x = lfilter([1.0], [1.0, -1.01], e, axis=0)
    est = L.estimate_pi(x)
    assert est.effective_samples < 0.5 and est.correction == "independent" and est.var1_weight == 0.0
    assert est.bias == pytest.approx(0.5 * (2 * L.wishart_logdet_bias(2, 398) - L.wishart_logdet_bias(4, 398)))
    for v in (est.value, est.bias_corrected, est.ci_low, est.ci_high, est.std_error):
        assert np.isfinite(v)
    boot = L.estimate_pi(x, method="bootstrap")
    assert np.isfinite(boot.std_error) and boot.std_error > 0 and boot.correction == "independent"
    # a fast explosive component beside white noise: the fitted VAR(1) cannot describe the pairs
    rng = np.random.default_rng(3)
    y = np.c_[lfilter([1.0], [1.0, -1.1], rng.standard_normal(150)), rng.standard_normal(150)]
    est = L.estimate_pi(y)
    assert est.var1_weight == 0.0 and abs(est.bias) < 0.05 and np.isfinite(est.std_error)
    with pytest.raises(pictl.PictlError, match="correction='var1'.*spectral radius.*misfit"):
        L.estimate_pi(y, correction="var1")


def test_random_walk_gives_finite_wide_intervals() -> None:
    """A random walk's fit sits just inside the unit circle: the VAR(1) path, finite and honest about it."""
    x = np.cumsum(np.random.default_rng(9).standard_normal((5000, 2)), axis=0)
    for method in ("asymptotic", "bootstrap"):
        est = L.estimate_pi(x, method=method)
        assert 0.99 < est.var1_radius < 1.0 and est.effective_samples < 20
        for v in (est.value, est.bias_corrected, est.ci_low, est.ci_high, est.std_error, est.bias):
            assert np.isfinite(v)
        assert est.std_error > 5 * L.estimate_pi(x, correction="independent").std_error


def test_the_branch_depends_on_stationarity_not_on_a_count() -> None:
    """Item 12 of issue 10: 'auto' uses the VAR(1) correction for every stationary fit, whatever its n_eff."""
    x = _ar1(0.97, 150, 40, seed=12)
    for k in range(40):
        auto = L.estimate_pi(x[:, k])
        assert auto.var1_radius < 1.0 and auto.correction == "var1"
        forced = L.estimate_pi(x[:, k], correction="var1")
        assert (forced.bias, forced.std_error) == (auto.bias, auto.std_error)
        iid = L.estimate_pi(x[:, k], correction="independent")
        assert iid.correction == "independent" and iid.value == auto.value
        assert iid.bias == pytest.approx(0.5 * (2 * L.wishart_logdet_bias(1, 148) - L.wishart_logdet_bias(2, 148)))
    assert min(L.estimate_pi(x[:, k]).effective_samples for k in range(40)) < 10
    with pytest.raises(pictl.InvalidParameterError, match="correction"):
        L.estimate_pi(x[:, 0], correction="wishart")


def _jidt_gaussian_mi(states: np.ndarray, tau: int) -> float:
    """Independent re-implementation of JIDT's MutualInfoCalculatorMultiVariateGaussian, no bias correction.

    JIDT (infodynamics.measures.continuous.gaussian) forms the sample covariance of the joint
    observations [source, destination] = [s_t, s_{t+tau}] and returns
    0.5 ln(det C_source det C_dest / det C_joint) (Cholesky determinants); the divisor of the
    covariance cancels. Runs of a (N, K, n) input are stacked (pairs never cross runs).
    """
    s = states.reshape(states.shape[0], -1, states.shape[-1]) if states.ndim == 3 else states[:, None, :]
    src = s[:-tau].reshape(-1, s.shape[-1])
    dst = s[tau:].reshape(-1, s.shape[-1])
    C = np.cov(np.hstack((src, dst)), rowvar=False)
    n = src.shape[1]
    ld = [np.linalg.slogdet(M)[1] for M in (C[:n, :n], C[n:, n:], C)]
    return 0.5 * (ld[0] + ld[1] - ld[2])


@pytest.mark.parametrize("n, tau, K", [(1, 1, 1), (2, 1, 1), (3, 2, 1), (2, 3, 4), (5, 1, 2)])
def test_plain_estimate_equals_the_jidt_gaussian_formula(n: int, tau: int, K: int) -> None:
    rng = np.random.default_rng(30 + n + tau + K)
    A = rng.standard_normal((n, n))
    R = 0.8 * A / pictl.spectral_radius(A)
    s = np.zeros((3000, K, n))
    xi = rng.standard_normal((3000, K, n))
    for t in range(1, 3000):
        s[t] = s[t - 1] @ R.T + xi[t]
    s = s[500:] + 3.0  # an offset: the estimator centres, like JIDT
    x = s if K > 1 else s[:, 0]
    est = L.estimate_pi(x, tau)
    assert est.value == pytest.approx(_jidt_gaussian_mi(s, tau), abs=1e-12)
    # JIDT's analytic bias (mean of its chi-square null, n_x n_y / (2N)) is the first order of the Wishart one
    iid = L.estimate_pi(x, tau, correction="independent")
    assert iid.bias == pytest.approx(n * n / (2.0 * est.n_samples), rel=0.02)


def test_long_series_bootstrap_with_default_arguments() -> None:
    """Item 14: the memory check counts what is allocated; long series are bootstrapped in bounded memory."""
    x = _ar1(0.5, 1_200_000, 1, seed=14)[:, 0]
    boot = L.estimate_pi(x, method="bootstrap")
    asym = L.estimate_pi(x)
    assert boot.value == asym.value and boot.n_samples == 1_199_999
    assert boot.std_error == pytest.approx(asym.std_error, rel=0.15)
    assert boot.contains(-0.5 * np.log(1 - 0.25))
    # many dimensions: the block starts go on a grid; still about the asymptotic standard error
    S = _ar1(0.5, 200_000, 6, seed=15)
    b6, a6 = L.estimate_pi(S, method="bootstrap"), L.estimate_pi(S)
    assert b6.std_error == pytest.approx(a6.std_error, rel=0.2)
    with pytest.raises(pictl.InvalidParameterError, match="bootstrap"):
        L.estimate_pi(S[:1000], method="bootstrap", n_boot=10**7)


def test_bootstrap_block_length_and_seed() -> None:
    x = _ar1(0.9, 3000, 1, seed=16)[:, 0]
    assert default_block_length(2999, 0.9) == int(np.ceil(3.0 * (2999 * (1.81 / 0.19) ** 2) ** (1 / 3)))
    assert default_block_length(40, 0.999) == 10 and default_block_length(5, 0.0) == 1
    a, b = L.estimate_pi(x, method="bootstrap", seed=1), L.estimate_pi(x, method="bootstrap", seed=1)
    assert a.std_error == b.std_error
    short = L.estimate_pi(x, method="bootstrap", block_length=1)  # ignores the correlation: too small
    assert short.std_error < 0.6 * a.std_error
    # a block as long as the run would make every resample the run itself (std_error ~1e-16, CI [x, x]):
    # the bootstrap needs at least 2 blocks, so block_length is at most N/2 for one run
    for too_long in (10**6, 2999, 1500):
        with pytest.raises(pictl.InvalidParameterError, match="block_length must be at most 1499 .*at least 2 blocks"):
            L.estimate_pi(x, method="bootstrap", block_length=too_long)
    half = L.estimate_pi(x, method="bootstrap", block_length=1499)  # the longest: 2 blocks
    assert np.isfinite(half.std_error) and half.std_error > 0.1 * a.std_error
    runs = np.stack([x[:1500], x[1500:]], axis=1)[:, :, None]  # 2 runs of 1499 pairs: one block each is enough
    assert np.isfinite(L.estimate_pi(runs, method="bootstrap", block_length=1499).std_error)
    with pytest.raises(pictl.InvalidParameterError, match="block_length must be at most 1499 "):
        L.estimate_pi(runs, method="bootstrap", block_length=1500)  # a block lies within one run
    assert np.isfinite(L.estimate_pi(x, block_length=10**6).std_error)  # the asymptotic method does not use it


def test_estimation_arguments_raise_pictl_errors() -> None:
    for d, nu in (("3", 10), (2, "3"), (float("nan"), 10), (10**12, 10**13), (2, 0), (2, -0.0), (5, 3), (2, 10**400)):
        with pytest.raises(pictl.PictlError, match="d|nu"):
            L.wishart_logdet_bias(d, nu)
    for bad in (1 + 2j, {}, [[1, 2], [3]], [["a"]], object()):
        with pytest.raises(pictl.PictlError, match="states"):
            L.estimate_pi(bad)
    x = np.random.default_rng(0).standard_normal((200, 2))
    with pytest.raises(pictl.PictlError, match="bootstrap"):
        L.estimate_pi(x, method="bootstrap", n_boot=10**9)
    with pytest.raises(pictl.PictlError, match="block_length"):
        L.estimate_pi(x, block_length="3")
    est = L.estimate_pi(x)
    for bad in ("3", None, [1], float("nan")):
        with pytest.raises(pictl.PictlError, match="x must"):
            est.contains(bad)


def _digamma_exact(x2: int) -> float:
    """``psi(x2 / 2)`` for an integer ``x2 >= 1`` from its closed forms (exact rational sums, Euler's gamma).

    ``psi(k) = -gamma + sum_{j<k} 1/j``; ``psi(k + 1/2) = -gamma - 2 ln 2 + sum_{j<=k} 2 / (2j - 1)``.
    """
    from fractions import Fraction

    gamma = 0.57721566490153286060651209008240243
    if x2 % 2 == 0:
        k = x2 // 2
        return -gamma + float(sum((Fraction(1, j) for j in range(1, k)), Fraction(0)))
    k = (x2 - 1) // 2
    return -gamma - 2.0 * np.log(2.0) + float(sum((Fraction(2, 2 * j - 1) for j in range(1, k + 1)), Fraction(0)))


@pytest.mark.parametrize(("d", "nu"), [(1, 5), (2, 10), (4, 7), (10, 399), (3, 3)])
def test_wishart_logdet_bias_equals_the_exact_digamma_sum(d: int, nu: int) -> None:
    # E ln det S - ln det Sigma = d ln(2 / nu) + sum_i psi((nu - i + 1) / 2); off by 1 % used to pass
    ref = d * np.log(2.0 / nu) + sum(_digamma_exact(nu - i + 1) for i in range(1, d + 1))
    assert L.wishart_logdet_bias(d, nu) == pytest.approx(ref, rel=1e-13, abs=1e-15)
