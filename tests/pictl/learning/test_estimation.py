"""The sampling problem: plug-in PI estimates against exact values, bias correction, coverage."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

import pictl
from pictl import learning as L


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


def test_cost_is_linear_in_the_samples() -> None:
    """10^6 samples of n = 10 well within a second here (the bench holds the 1 s target); generous bound."""
    import time

    S = np.random.default_rng(0).standard_normal((1_000_000, 10))
    L.estimate_pi(S[:1000])
    t0 = time.perf_counter()
    est = L.estimate_pi(S)
    elapsed = time.perf_counter() - t0
    assert est.n_samples == 999_999 and est.contains(0.0)
    assert elapsed < 3.0


def test_nonstationary_data_falls_back_to_the_iid_correction() -> None:
    """A random walk has no stationary VAR(1) fit: Wishart bias and a kernel variance are used, all finite."""
    x = np.cumsum(np.random.default_rng(9).standard_normal((5000, 2)), axis=0)
    est = L.estimate_pi(x)
    assert est.bias == pytest.approx(0.5 * (2 * L.wishart_logdet_bias(2, 4998) - L.wishart_logdet_bias(4, 4998)))
    for v in (est.value, est.bias_corrected, est.ci_low, est.ci_high, est.std_error):
        assert np.isfinite(v)
    boot = L.estimate_pi(x, method="bootstrap")
    assert np.isfinite(boot.std_error) and boot.std_error > 0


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
