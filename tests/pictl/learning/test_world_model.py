"""World-model learning: RLS and batch least squares, with and without excitation (Sec 4.2.1, 6.4)."""

from __future__ import annotations

import numpy as np
import pytest

import pictl
from pictl import learning as L

T_TRUE = 0.5 * pictl.rotation(0.7)
V_TRUE = np.array([[1.0, 0.3], [-0.2, 0.8]])
C_FIX = 0.2 * pictl.rotation(0.3)


def _data(motor: float, N: int, K: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(s, a, s') of the loop with a fixed controller, arrays (N, K, .)."""
    rng = np.random.default_rng(seed)
    s = np.zeros((N + 1, K, 2))
    a = np.zeros((N, K, 2))
    for t in range(N):
        a[t] = s[t] @ C_FIX.T + motor * rng.standard_normal((K, 2))
        s[t + 1] = s[t] @ T_TRUE.T + a[t] @ V_TRUE.T + 0.5 * rng.standard_normal((K, 2))
    return s[:-1], a, s[1:]


def test_rls_converges_to_the_truth_with_motor_noise() -> None:
    s, a, s1 = _data(motor=0.7, N=4000, K=8, seed=0)
    rls = L.RecursiveLeastSquares(2, 2, forgetting=1.0, ensemble=8)
    errs = []
    for t in range(s.shape[0]):
        rls.update(s[t], a[t], s1[t])
        if t in (50, 3999):
            errs.append(rls.error(T_TRUE, V_TRUE))
    assert np.all(errs[1] < 0.03)
    assert np.all(errs[1] < errs[0])
    assert np.all(rls.condition_number() < 100)
    rls.flush()
    np.testing.assert_allclose(rls.noise_covariance, np.broadcast_to(0.25 * np.eye(2), (8, 2, 2)), atol=0.03)
    assert rls.T.shape == (8, 2, 2) and rls.V.shape == (8, 2, 2)


def test_rls_matches_batch_least_squares() -> None:
    s, a, s1 = _data(motor=0.7, N=1500, K=1, seed=1)
    rls = L.RecursiveLeastSquares(2, 2, forgetting=1.0, delta=1e8).fit(s, a, s1)
    fit = L.fit_world_model(s, a, s1)
    assert fit.identifiable and fit.rank == 4 and fit.n_samples == 1500
    np.testing.assert_allclose(rls.T[0], fit.T, atol=1e-6)
    np.testing.assert_allclose(rls.V[0], fit.V, atol=1e-6)
    assert fit.error(T_TRUE, V_TRUE) < 0.05


def test_without_motor_noise_T_and_V_are_not_identifiable() -> None:
    """a = C s exactly: [s; a] spans n of n + m dimensions; only R = T + V C is learned."""
    s, a, s1 = _data(motor=0.0, N=4000, K=4, seed=2)
    rls = L.RecursiveLeastSquares(2, 2, forgetting=0.999, ensemble=4)
    for t in range(s.shape[0]):
        rls.update(s[t], a[t], s1[t])
    assert np.all(rls.condition_number() > 1e12)
    assert np.all(rls.error(T_TRUE, V_TRUE) > 0.2)
    R_true = T_TRUE + V_TRUE @ C_FIX
    R_model = rls.closed_loop(C_FIX)
    assert np.all(np.linalg.norm(R_model - R_true, axis=(1, 2)) < 0.05)
    cap = rls.delta * (1 / 0.999) ** rls.clip_every * 1.001
    assert np.all(np.isfinite(rls.P)) and np.max(np.linalg.eigvalsh(rls.P)) <= cap
    fit = L.fit_world_model(s, a, s1)
    assert not fit.identifiable and fit.rank == 2
    assert fit.condition_number > 1e12
    assert fit.error(T_TRUE, V_TRUE) > 0.2
    np.testing.assert_allclose(fit.T + fit.V @ C_FIX, R_true, atol=0.02)


def test_simulation_reports_the_identifiability() -> None:
    loop_on = pictl.LinearLoop(T_TRUE, V_TRUE, 0.25 * np.eye(2), 0.5 * np.eye(2))
    loop_off = pictl.LinearLoop(T_TRUE, V_TRUE, 0.25 * np.eye(2))
    on = L.simulate(loop_on, L.frozen(), C_FIX, 3000, ensemble=4, model="rls")
    with pytest.warns(pictl.IdentifiabilityWarning, match="not identifiable"):
        off = L.simulate(loop_off, L.frozen(), C_FIX, 3000, ensemble=4, model="rls")
    assert on.model_condition is not None and off.model_condition is not None
    assert np.all(on.model_error[-1] < 0.1) and np.all(on.model_condition[-1] < 1e3)
    assert np.all(off.model_error[-1] > 0.2) and np.all(off.model_condition[-1] > 1e12)
    assert on.model_error[-1].mean() < on.model_error[1].mean()


def test_condition_numbers_cap() -> None:
    M = np.array([[[1.0, 0.0], [0.0, 0.0]], [[2.0, 0.0], [0.0, 1.0]]])
    c = L.condition_numbers(M)
    assert c[0] == pytest.approx(1 / np.finfo(float).eps) and c[1] == pytest.approx(2.0)


def test_bad_world_model_input() -> None:
    for f in (0.0, -0.5, 1.5, float("nan")):
        with pytest.raises(pictl.InvalidParameterError, match="forgetting"):
            L.RecursiveLeastSquares(2, 2, forgetting=f)
    with pytest.raises(pictl.InvalidParameterError, match="ensemble"):
        L.RecursiveLeastSquares(2, 2, ensemble=0)
    with pytest.raises(pictl.InvalidParameterError, match="delta"):
        L.RecursiveLeastSquares(2, 2, delta=0.0)
    with pytest.raises(pictl.ShapeError):
        L.fit_world_model(np.zeros((10, 2)), np.zeros((9, 1)), np.zeros((10, 2)))
    with pytest.raises(pictl.ShapeError, match="at least"):
        L.fit_world_model(np.zeros((2, 2)), np.zeros((2, 1)), np.zeros((2, 2)))
    with pytest.raises(pictl.NonFiniteError):
        L.fit_world_model(np.full((10, 2), np.nan), np.zeros((10, 1)), np.zeros((10, 2)))
    with pytest.raises(pictl.ShapeError, match="update needs"):
        L.RecursiveLeastSquares(2, 2).update(np.zeros(2), np.zeros(2), np.zeros(2))
    with pytest.raises(pictl.ShapeError, match="fit needs"):
        L.RecursiveLeastSquares(2, 2).fit(np.zeros((5, 2)), np.zeros((5, 2)), np.zeros((5, 2)))


def test_world_model_arguments_are_checked_with_pictl_errors(tmp_path: object) -> None:
    rls = L.RecursiveLeastSquares(2, 2)
    for bad in ([["a", "b"]], 1 + 2j, {}, [[1, 2], [3]]):
        with pytest.raises(pictl.PictlError, match="s"):
            rls.update(bad, np.ones((1, 2)), np.ones((1, 2)))
        with pytest.raises(pictl.PictlError, match="C"):
            rls.closed_loop(bad)
        with pytest.raises(pictl.PictlError, match="s"):
            L.RecursiveLeastSquares(2, 2).fit(bad, np.ones((5, 1, 2)), np.ones((5, 1, 2)))
        with pytest.raises(pictl.PictlError, match="s_next"):
            L.fit_world_model(np.ones((9, 2)), np.ones((9, 2)), bad)
    with pytest.raises(pictl.PictlError, match=r"C must have shape \(2, 2\)"):
        rls.closed_loop(np.ones(3))
    with pytest.raises(pictl.PictlError, match="does not fit|would need"):
        L.RecursiveLeastSquares(2, 10**6)
    with pytest.raises(pictl.PictlError, match="would need an array of about 10"):
        L.RecursiveLeastSquares(2, 2, ensemble=10**400)
    with pytest.raises(pictl.PictlError, match="s must have shape"):
        L.fit_world_model(np.zeros((0, 0)), np.ones((9, 2)), np.ones((9, 2)))
    rng = np.random.default_rng(0)
    fit = L.fit_world_model(rng.standard_normal((20, 2)), rng.standard_normal((20, 2)), rng.standard_normal((20, 2)))
    with pytest.raises(pictl.PictlError, match="rcond"):
        L.fit_world_model(np.ones((9, 2)), np.ones((9, 2)), np.ones((9, 2)), rcond="3")
    with pytest.raises(pictl.PictlError, match="T must be a real numeric array"):
        fit.error("3", np.eye(2))
    with pytest.raises(pictl.PictlError, match=r"V must have shape"):
        fit.error(np.eye(2), np.eye(3))
    for bad in ("3", [[1, 2], [3]], np.ones((2, 3)), np.zeros(0)):
        with pytest.raises(pictl.PictlError, match="M"):
            L.condition_numbers(bad)


# -- issue 17: values checked against independent least squares --------------------------------------


def test_batch_fit_equals_the_normal_equations_including_the_noise_covariance() -> None:
    # T off by 1e-6 relative used to pass; here [T V] and the residual covariance to 1e-12
    s, a, s1 = _data(motor=0.7, N=1500, K=2, seed=3)
    fit = L.fit_world_model(s, a, s1)
    X = np.concatenate((s.reshape(-1, 2), a.reshape(-1, 2)), axis=1)
    Y = s1.reshape(-1, 2)
    theta = np.linalg.solve(X.T @ X, X.T @ Y).T  # normal equations: an independent route to lstsq
    np.testing.assert_allclose(fit.T, theta[:, :2], rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(fit.V, theta[:, 2:], rtol=1e-12, atol=1e-13)
    E = Y - X @ theta.T
    D = E.T @ E / (X.shape[0] - 4)  # unbiased: N - (n + m) degrees of freedom
    np.testing.assert_allclose(fit.noise_covariance, D, rtol=1e-11, atol=1e-14)
    assert fit.n_samples == 3000


def test_rls_without_forgetting_equals_the_ridge_closed_form() -> None:
    # RLS from P = delta I, theta = 0 with forgetting 1 is exactly ridge regression with penalty 1/delta
    s, a, s1 = _data(motor=0.7, N=600, K=1, seed=4)
    delta = 10.0
    rls = L.RecursiveLeastSquares(2, 2, forgetting=1.0, delta=delta).fit(s, a, s1)
    X = np.concatenate((s[:, 0], a[:, 0]), axis=1)
    Y = s1[:, 0]
    theta = np.linalg.solve(X.T @ X + np.eye(4) / delta, X.T @ Y).T
    np.testing.assert_allclose(rls.T[0], theta[:, :2], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(rls.V[0], theta[:, 2:], rtol=1e-10, atol=1e-12)
