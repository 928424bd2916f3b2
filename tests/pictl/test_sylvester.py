"""The recursive blocked Sylvester solver (pictl.sylvester): blocks never cut, residuals at scale."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from helpers import random_spd

import pictl
from pictl.sylvester import LEAF, LYAPUNOV_LEAF, BlockedSylvester, split_point


def rel_residual(R: np.ndarray, D: np.ndarray, X: np.ndarray) -> float:
    return float(np.linalg.norm(X - R @ X @ R.T - D) / np.linalg.norm(X))


@pytest.mark.parametrize("n", [5, LYAPUNOV_LEAF + 1, LEAF, LEAF + 1, 3 * LEAF + 7])
def test_blocked_solver_matches_scipy_sylvester(n: int) -> None:
    rng = np.random.default_rng(n)
    K, _ = sla.schur(rng.standard_normal((n, n)) - 3.0 * np.eye(n), output="real")  # stable: K + K^T solvable
    C = random_spd(rng, n)
    X = BlockedSylvester(K).solve(C)
    np.testing.assert_allclose(K @ X + X @ K.T, C, atol=1e-11 * np.abs(C).max())
    np.testing.assert_allclose(X, sla.solve_sylvester(K, K.T, C), rtol=1e-9, atol=1e-12 * np.abs(X).max())


def test_blocked_solver_with_many_complex_pairs() -> None:
    # a block-diagonal of rotations, scrambled: every 2x2 Schur block is a complex pair,
    # so a split that cut a block would decouple its two rows and break the residual
    rng = np.random.default_rng(11)
    n = 2 * (LEAF + 13)
    radii = rng.uniform(0.3, 0.98, n // 2)
    angles = rng.uniform(0.1, 3.0, n // 2)
    blocks = [r * pictl.rotation(a) for r, a in zip(radii, angles, strict=True)]
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    R = Q @ sla.block_diag(*blocks) @ Q.T
    lyap = pictl.SchurLyapunov(R)
    assert np.count_nonzero(np.diag(lyap.S, -1)) == n // 2
    D = random_spd(rng, n)
    assert rel_residual(R, D, lyap.solve(D)) < 1e-12
    assert rel_residual(R.T, D, lyap.solve_adjoint(D)) < 1e-12


def test_split_never_cuts_a_block() -> None:
    sub = np.zeros(9, dtype=bool)
    sub[4] = True  # rows 4 and 5 form a 2x2 block
    assert split_point(sub, 0, 10) == 6  # the middle (5) would cut the block
    assert split_point(sub, 0, 8) == 4
    sub[:] = False
    assert split_point(sub, 0, 10) == 5
