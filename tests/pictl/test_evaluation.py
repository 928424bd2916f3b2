"""LoopEvaluation: one Schur factorisation, quantities in Schur coordinates."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

import pictl


def test_evaluation_quantities() -> None:
    rng = np.random.default_rng(0)
    n, m = 5, 2
    T = rng.standard_normal((n, n))
    T *= 0.6 / np.max(np.abs(np.linalg.eigvals(T)))
    A = rng.standard_normal((n, n))
    loop = pictl.LinearLoop(T, rng.standard_normal((n, m)), A @ A.T + 0.1 * np.eye(n), 0.2 * np.eye(m))
    C = 0.05 * rng.standard_normal((m, n))
    ev = pictl.evaluate(loop, C)
    R = T + loop.V @ C
    np.testing.assert_allclose(ev.R, R)
    Sigma = sla.solve_discrete_lyapunov(R, loop.noise_covariance)
    np.testing.assert_allclose(ev.Sigma, Sigma, rtol=1e-10)
    U = ev.lyap.U
    np.testing.assert_allclose(U @ ev.Y @ U.T, Sigma, rtol=1e-10)
    np.testing.assert_allclose(ev.D_schur, U.T @ loop.noise_covariance @ U, atol=1e-13)
    np.testing.assert_allclose(ev.V_schur, U.T @ loop.V, atol=1e-13)
    np.testing.assert_allclose(U @ ev.Y_inv @ U.T, np.linalg.inv(Sigma), rtol=1e-9)
    np.testing.assert_array_equal(ev.Y_inv, ev.Y_inv.T)
    assert ev.logdet_Sigma == pytest.approx(np.linalg.slogdet(Sigma)[1], rel=1e-12)
    assert ev.logdet_D == pytest.approx(np.linalg.slogdet(loop.noise_covariance)[1], rel=1e-12)
    assert ev.spectral_radius == pytest.approx(np.max(np.abs(np.linalg.eigvals(R))))
    L, lower = ev.Y_cho
    assert lower
    np.testing.assert_allclose(L @ L.T, ev.Y, atol=1e-12 * np.abs(ev.Y).max())
    # objectives evaluated on a shared evaluation give the same values
    assert pictl.PI().evaluate(ev) == pytest.approx(pictl.PI().value(loop, C), rel=1e-14)
