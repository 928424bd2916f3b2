"""Seeded Monte Carlo calibration of :func:`pictl.learning.estimate_pi` (issue 10, items 12 and 13).

Each test draws a few hundred independent stationary VAR(1) series at once and checks
the bias of the corrected estimate and the coverage of the 95 % interval against the
exact PI (``pictl.predictive_information``). With ``M`` series the coverage has a
standard error of about ``sqrt(0.05 * 0.95 / M)`` (0.011 for ``M = 400``); the bounds
sit about two of those below 0.95 and well above what the earlier rules gave on the
same series (counted-threshold branch: 0.895-0.914; non-overlapping bootstrap: 0.88 at
N = 500, 0.92 at N = 2000).
"""

from __future__ import annotations

import numpy as np
import pytest

import pictl
from pictl import learning as L


def _var1_runs(R: np.ndarray, D: np.ndarray, N: int, M: int, seed: int) -> np.ndarray:
    """``M`` independent stationary runs of ``s' = R s + xi``, ``xi ~ N(0, D)``; shape (N, M, n)."""
    rng = np.random.default_rng(seed)
    n = R.shape[0]
    s = np.empty((N, M, n))
    s[0] = rng.standard_normal((M, n)) @ np.linalg.cholesky(pictl.stationary_covariance(R, D)).T
    xi = rng.standard_normal((N, M, n)) @ np.linalg.cholesky(D).T
    for t in range(1, N):
        s[t] = s[t - 1] @ R.T + xi[t]
    return s


def _loop6(seed: int) -> np.ndarray:
    """A non-normal 6 x 6 closed loop with spectral radius 0.9: about 21 effective samples at N = 200."""
    A = np.random.default_rng(seed).standard_normal((6, 6))
    return 0.9 * A / pictl.spectral_radius(A)


@pytest.mark.parametrize("seed", [1, 3])
def test_few_effective_samples_keep_the_var1_correction(seed: int) -> None:
    """Item 12: near 20 effective samples the branch must not depend on the noisy count.

    The earlier rule (independent-pairs correction below 20 effective samples) sent about 40 % of
    these series down that branch: coverage 0.895, bias -0.01. The stationarity rule keeps all on
    the VAR(1) correction: bias within the Monte Carlo error, coverage near 0.95.
    """
    R, D = _loop6(seed), np.eye(6)
    exact = pictl.predictive_information(R, D, 1)
    S = _var1_runs(R, D, 200, 400, seed=100 + seed)
    ests = [L.estimate_pi(S[:, k]) for k in range(S.shape[1])]
    n_eff = np.array([e.effective_samples for e in ests])
    assert 0.2 < np.mean(n_eff < 20.0) < 0.7  # the case of the issue: the count straddles 20
    assert all(e.correction == "var1" for e in ests)  # every fit is stationary
    bc = np.array([e.bias_corrected for e in ests])
    sem = bc.std() / np.sqrt(bc.size)
    assert abs(bc.mean() - exact) < 3.0 * sem
    coverage = np.mean([e.contains(exact) for e in ests])
    assert 0.925 <= coverage <= 0.975
    se = np.array([e.std_error for e in ests])
    assert np.sqrt(np.mean(se**2)) == pytest.approx(bc.std(), rel=0.1)
    # the independent-pairs branch on the same series (what the old rule used for 40 % of them) under-covers
    iid = [L.estimate_pi(S[:, k], correction="independent") for k in range(S.shape[1])]
    assert all(e.correction == "independent" for e in iid)
    assert np.mean([e.contains(exact) for e in iid]) < 0.88
    assert np.sqrt(np.mean([e.std_error**2 for e in iid])) < 0.8 * np.std([e.bias_corrected for e in iid])


@pytest.mark.parametrize("N, seed", [(500, 21), (2000, 22)])
def test_bootstrap_interval_coverage(N: int, seed: int) -> None:
    """Item 13: the circular block bootstrap covers at 95 % (400 series of a 2-D loop, R = 0.9 U(pi/6)).

    The non-overlapping block bootstrap gave 0.88 (N = 500) and 0.92 (N = 2000) on such series, its
    standard error 8-14 % too small.
    """
    R, D = 0.9 * pictl.rotation(np.pi / 6), 0.01 * np.eye(2)
    exact = pictl.predictive_information(R, D, 1)
    S = _var1_runs(R, D, N, 400, seed=seed)
    ests = [L.estimate_pi(S[:, k], method="bootstrap", seed=k) for k in range(S.shape[1])]
    coverage = np.mean([e.contains(exact) for e in ests])
    assert 0.93 <= coverage <= 0.98
    se = np.array([e.std_error for e in ests])
    spread = np.std([e.bias_corrected for e in ests])
    assert 0.88 < np.sqrt(np.mean(se**2)) / spread < 1.12
    assert all(e.method == "bootstrap" and e.correction == "var1" for e in ests)
