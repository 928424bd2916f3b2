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


@pytest.mark.parametrize(("scale", "large"), [(1.0, True), (1e-3, False)])
def test_one_step_pi_read_from_the_factors_agrees_with_the_whitened_form(scale: float, large: bool) -> None:
    """At n >= 50 a one-step PI proven >= 0.399 nats comes from the log-determinants (no SVD)."""
    loop = pictl.random_loop(60, 6, seed=11, spectral_radius=0.9)
    C = np.zeros((6, 60))
    if not large:  # a nearly silent world: PI far below 0.4 nats, the whitened form must run
        loop = pictl.LinearLoop(scale * loop.T, loop.V, loop.noise_covariance)
    ev = pictl.evaluate(loop, C)
    assert ev._pi_is_large() is large
    R = loop.closed_loop(C)
    Sigma = sla.solve_discrete_lyapunov(R, loop.noise_covariance)
    whitened = pictl.information.whitened_pi(R, Sigma, loop.noise_covariance, 1)
    assert ev.pi == pytest.approx(whitened, rel=1e-11)
    assert ev.pi == pytest.approx(pictl.predictive_information(R, loop.noise_covariance), rel=1e-11)
    # independent references, written out: the SVD form of Eq. 37 and the log-determinant difference
    L = np.linalg.cholesky(Sigma)
    s2 = np.linalg.svd(np.linalg.solve(L, R @ L), compute_uv=False) ** 2
    assert ev.pi == pytest.approx(-0.5 * np.sum(np.log1p(-s2)), rel=1e-9)
    logdet = np.linalg.slogdet(Sigma)[1] - np.linalg.slogdet(loop.noise_covariance)[1]
    assert ev.pi == pytest.approx(0.5 * logdet, rel=1e-9, abs=1e-12)


def test_gradient_from_adjoint_thin_direct_term() -> None:
    # R_bar given as V_s^T R_bar (m x n) gives the same gradient as the full R_bar; it needs m < n
    loop = pictl.random_loop(7, 3, seed=2, spectral_radius=0.7)
    ev = pictl.LoopEvaluation(loop, np.zeros((3, 7)))
    rng = np.random.default_rng(0)
    Z = rng.standard_normal((7, 7))
    Z = Z + Z.T
    Rb = rng.standard_normal((7, 7))
    full = ev.gradient_from_adjoint(Z, Rb)
    thin = ev.gradient_from_adjoint(Z, R_bar_left=ev.V_schur.T @ Rb)
    np.testing.assert_allclose(thin, full, rtol=1e-13, atol=1e-14 * np.abs(full).max())
    square = pictl.LoopEvaluation(pictl.random_loop(3, 3, seed=2, spectral_radius=0.7), np.zeros((3, 3)))
    with pytest.raises(pictl.InvalidParameterError, match="R_bar_left"):
        square.gradient_from_adjoint(np.eye(3), R_bar_left=np.zeros((3, 3)))


def test_an_evaluation_says_where_it_is_and_serves_value_and_gradient() -> None:
    loop = pictl.random_loop(6, 2, seed=3, spectral_radius=0.7)
    C = np.full((2, 6), 0.01)
    ev = pictl.evaluate(loop, C)
    assert ev.is_at(loop, C) and ev.is_at(loop, C.tolist())
    assert not ev.is_at(loop, C + 1e-15) and not ev.is_at(loop, C[:, :5])
    same = pictl.LinearLoop(loop.T, loop.V, loop.noise_covariance)  # equal, but another loop object
    assert not ev.is_at(same, C)
    K = pictl.PI() - 0.1 * pictl.StatePower()
    v, g = K.value_and_gradient_on(ev)
    v2, g2 = K.value_and_gradient(loop, C)
    assert v == v2 and K.evaluate(ev) == v
    np.testing.assert_array_equal(g, g2)


def test_an_evaluation_keeps_its_own_controller() -> None:
    # a caller's array changed in place must not leave R and the cached solves on another controller
    loop = pictl.random_loop(6, 2, seed=3, spectral_radius=0.7)
    C = np.full((2, 6), 0.01)
    ev = pictl.evaluate(loop, C)
    pi_before = ev.pi
    C += 0.01
    assert not ev.is_at(loop, C) and ev.is_at(loop, np.full((2, 6), 0.01))
    assert ev.pi == pi_before == pytest.approx(pictl.PI().value(loop, np.full((2, 6), 0.01)), rel=1e-14)
    with pytest.raises(ValueError, match="read-only"):
        ev.C[0, 0] = 1.0


def test_a_gradient_on_a_reused_evaluation_agrees_to_rounding() -> None:
    # from n = 48 (the Cayley-first factorisation) a gradient on an evaluation whose Schur factor S has been
    # formed (as Hessian-vector products do) multiplies by S, a fresh one by U^T R U in factored form
    loop = pictl.random_loop(50, 10, seed=2012, spectral_radius=0.8)
    C = 0.01 * np.ones((10, 50))
    K = pictl.PI() - 0.1 * pictl.StatePower()
    v, g = K.value_and_gradient(loop, C)
    ev = pictl.evaluate(loop, C)
    _ = ev.lyap.S
    v2, g2 = K.value_and_gradient_on(ev)
    assert v2 == v
    np.testing.assert_allclose(g2, g, rtol=0, atol=1e-12 * float(np.max(np.abs(g))))
    assert float(np.max(np.abs(g))) == pytest.approx(float(np.max(np.abs(g2))), rel=1e-12)


def test_evaluate_reuses_an_evaluation_only_where_it_is() -> None:
    loop = pictl.random_loop(6, 2, seed=3, spectral_radius=0.7)
    C = np.full((2, 6), 0.01)
    ev = pictl.evaluate(loop, C)
    assert pictl.evaluate(loop, C.copy(), reuse=ev) is ev
    for other in (pictl.evaluate(loop, C + 1e-3, reuse=ev), pictl.evaluate(loop, C, 2, reuse=ev),
                  pictl.evaluate(pictl.LinearLoop(loop.T, loop.V, loop.noise_covariance), C, reuse=ev)):
        assert other is not ev
    assert pictl.evaluate(loop, C, 2, reuse=ev).pi == pytest.approx(pictl.PI(2).value(loop, C), rel=1e-14)
    assert pictl.evaluate(loop, C + 1e-3, reuse=ev).pi == pytest.approx(pictl.PI().value(loop, C + 1e-3), rel=1e-14)


def test_evaluation_objects_are_checked() -> None:
    """A review's fuzz: these gave AttributeError (or numpy's ValueError for a ragged controller)."""
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    ev = pictl.evaluate(loop, np.zeros((2, 2)))
    for call in (lambda: pictl.PI().evaluate("x"), lambda: pictl.StatePower().value_and_gradient_on(None),
                 lambda: pictl.HessianAtPoint(pictl.PI(), "x")):
        with pytest.raises(pictl.InvalidParameterError, match="ev must be a pictl.LoopEvaluation"):
            call()  # type: ignore[arg-type]
    with pytest.raises(pictl.InvalidParameterError, match="reuse must be a pictl.LoopEvaluation or None"):
        pictl.evaluate(loop, np.zeros((2, 2)), reuse="x")  # type: ignore[arg-type]
    with pytest.raises(pictl.InvalidParameterError, match="objective must be a pictl objective"):
        pictl.HessianAtPoint("x", ev)  # type: ignore[arg-type]
    assert not ev.is_at(loop, [[1], [2, 3]]) and not ev.is_at(loop, [[1j, 0], [0, 0]])
    assert ev.is_at(loop, [[0, 0], [0, 0]])
