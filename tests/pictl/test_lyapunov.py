"""Lyapunov solvers (Eq. 12, 13): residuals, scipy agreement, closed forms, the stability boundary."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
import scipy.linalg as sla
from helpers import random_spd
from hypothesis import given, settings
from hypothesis import strategies as st

import pictl
from pictl.lyapunov import stable_2x2, stein_2x2
from pictl.sylvester import LEAF


def random_stable(rng: np.random.Generator, n: int, rho: float) -> np.ndarray:
    R = rng.standard_normal((n, n))
    return R * (rho / np.max(np.abs(np.linalg.eigvals(R))))


def rel_residual(R: np.ndarray, D: np.ndarray, X: np.ndarray) -> float:
    return float(np.linalg.norm(X - R @ X @ R.T - D) / np.linalg.norm(X))


# -- exact rational reference (the Kronecker system on the upper triangle of Sigma) --


def _exact_solve(A: list[list[Fraction]], b: list[Fraction]) -> list[Fraction]:
    n = len(b)
    M = [row[:] + [b[i]] for i, row in enumerate(A)]
    for i in range(n):
        piv = next(k for k in range(i, n) if M[k][i] != 0)
        M[i], M[piv] = M[piv], M[i]
        for k in range(n):
            if k != i and M[k][i] != 0:
                f = M[k][i] / M[i][i]
                M[k] = [M[k][j] - f * M[i][j] for j in range(n + 1)]
    return [M[i][n] / M[i][i] for i in range(n)]


def _exact_det(A: list[list[Fraction]]) -> Fraction:
    n = len(A)
    M = [row[:] for row in A]
    det = Fraction(1)
    for i in range(n):
        piv = next(k for k in range(i, n) if M[k][i] != 0)
        if piv != i:
            M[i], M[piv] = M[piv], M[i]
            det = -det
        det *= M[i][i]
        for k in range(i + 1, n):
            f = M[k][i] / M[i][i]
            M[k] = [M[k][j] - f * M[i][j] for j in range(n)]
    return det


def exact_stationary(R: np.ndarray, D: np.ndarray) -> list[list[Fraction]]:
    """Sigma = R Sigma R^T + D solved in exact rational arithmetic (R, D taken as exact floats)."""
    n = R.shape[0]
    Rf = [[Fraction(float(x)) for x in row] for row in R]
    idx = [(i, j) for i in range(n) for j in range(i, n)]
    pos = {p: k for k, p in enumerate(idx)}

    def var(i: int, j: int) -> int:
        return pos[(min(i, j), max(i, j))]

    A = [[Fraction(0)] * len(idx) for _ in idx]
    b = [Fraction(float(D[i, j])) for i, j in idx]
    for r, (i, j) in enumerate(idx):
        A[r][r] += 1
        for k in range(n):
            for l_ in range(n):
                A[r][var(k, l_)] -= Rf[i][k] * Rf[j][l_]
    x = _exact_solve(A, b)
    return [[x[var(i, j)] for j in range(n)] for i in range(n)]


def exact_pi(R: np.ndarray, D: np.ndarray, tau: int = 1) -> float:
    """I_tau in nats from exact rational Sigma and Sigma_{t+tau|t} (Eq. 34, 36)."""
    n = R.shape[0]
    S = exact_stationary(R, D)
    Rf = [[Fraction(float(x)) for x in row] for row in R]
    Df = [[Fraction(float(x)) for x in row] for row in D]

    def mul(A: list[list[Fraction]], B: list[list[Fraction]]) -> list[list[Fraction]]:
        return [[sum(A[i][k] * B[k][j] for k in range(n)) for j in range(n)] for i in range(n)]

    def tr(A: list[list[Fraction]]) -> list[list[Fraction]]:
        return [[A[j][i] for j in range(n)] for i in range(n)]

    Om = Df
    for _ in range(tau - 1):
        Om = [[Df[i][j] + x for j, x in enumerate(row)] for i, row in enumerate(mul(mul(Rf, Om), tr(Rf)))]
    return 0.5 * math.log(_exact_det(S) / _exact_det(Om))


# -- residuals and agreement ----------------------------------------------------------


@settings(max_examples=100)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 9), rho=st.floats(0.0, 0.99))
def test_stationary_covariance_residual_below_1e10(seed: int, n: int, rho: float) -> None:
    rng = np.random.default_rng(seed)
    R = random_stable(rng, n, rho)
    D = random_spd(rng, n, spread=2.0)
    X = pictl.stationary_covariance(R, D)
    assert rel_residual(R, D, X) < 1e-10
    np.testing.assert_array_equal(X, X.T)


@pytest.mark.parametrize("n", [1, 3, 20, LEAF, LEAF + 1, 97, 130])
def test_schur_lyapunov_forward_and_adjoint_match_scipy(n: int) -> None:
    # sizes above LEAF exercise the recursive blocked solver (two levels at 130)
    rng = np.random.default_rng(n)
    R = random_stable(rng, n, 0.97)
    Q = random_spd(rng, n)
    lyap = pictl.SchurLyapunov(R)
    X = lyap.solve(Q)
    P = lyap.solve_adjoint(Q)
    assert rel_residual(R, Q, X) < 1e-12
    assert rel_residual(R.T, Q, P) < 1e-12
    np.testing.assert_allclose(X, sla.solve_discrete_lyapunov(R, Q), rtol=1e-9, atol=1e-12 * np.abs(X).max())
    np.testing.assert_allclose(P, sla.solve_discrete_lyapunov(R.T, Q), rtol=1e-9, atol=1e-12 * np.abs(P).max())


def test_schur_coordinates_round_trip() -> None:
    rng = np.random.default_rng(7)
    n = 60
    R = random_stable(rng, n, 0.9)
    D = random_spd(rng, n)
    lyap = pictl.SchurLyapunov(R)
    np.testing.assert_allclose(lyap.U @ lyap.S @ lyap.U.T, R, atol=1e-12)
    np.testing.assert_allclose(lyap.U.T @ lyap.U, np.eye(n), atol=1e-12)
    Y = lyap.solve_schur(lyap.to_schur(D))
    np.testing.assert_allclose(Y, lyap.solve_schur_from(D), atol=1e-12 * np.abs(Y).max())
    np.testing.assert_allclose(Y - lyap.S @ Y @ lyap.S.T, lyap.to_schur(D), atol=1e-11 * np.abs(Y).max())
    Z = lyap.solve_schur(lyap.to_schur(D), adjoint=True)
    np.testing.assert_allclose(Z - lyap.S.T @ Z @ lyap.S, lyap.to_schur(D), atol=1e-11 * np.abs(Z).max())
    np.testing.assert_allclose(lyap.from_schur(Y), pictl.stationary_covariance(R, D), atol=1e-11 * np.abs(Y).max())


def test_spectral_radius_attribute_and_unstable() -> None:
    lyap = pictl.SchurLyapunov(np.array([[0.5, 3.0], [0.0, -0.7]]))
    assert lyap.spectral_radius == pytest.approx(0.7)
    with pytest.raises(pictl.UnstableLoopError) as info:
        pictl.SchurLyapunov(np.array([[0.5, 0.0], [1.0, 1.25]]))
    assert info.value.spectral_radius == pytest.approx(1.25)


# -- closed forms ------------------------------------------------------------------------


def test_stationary_covariance_1x1_closed_form() -> None:
    X = pictl.stationary_covariance(np.array([[[0.9]], [[-0.5]]]), np.array([[2.0]]))
    np.testing.assert_allclose(X[:, 0, 0], [2.0 / (1 - 0.81), 2.0 / (1 - 0.25)], rtol=1e-14)


@given(seed=st.integers(0, 2**31 - 1))
def test_stein_2x2_matches_scipy_on_stacks(seed: int) -> None:
    rng = np.random.default_rng(seed)
    R = np.stack([random_stable(rng, 2, rho) for rho in rng.uniform(0, 0.99, 6)])
    D = np.stack([random_spd(rng, 2) for _ in range(6)])
    X = pictl.stationary_covariance(R, D)
    for k in range(6):
        np.testing.assert_allclose(X[k], sla.solve_discrete_lyapunov(R[k], D[k]), rtol=1e-9)
        assert rel_residual(R[k], D[k], X[k]) < 1e-10
    np.testing.assert_allclose(stein_2x2(R, D), X)


def test_stationary_covariance_broadcasts_and_general_n_stack() -> None:
    rng = np.random.default_rng(3)
    R = np.stack([random_stable(rng, 3, 0.8) for _ in range(4)]).reshape(2, 2, 3, 3)
    D = random_spd(rng, 3)
    X = pictl.stationary_covariance(R, D)
    assert X.shape == (2, 2, 3, 3)
    for i in range(2):
        for j in range(2):
            np.testing.assert_allclose(X[i, j], sla.solve_discrete_lyapunov(R[i, j], D), rtol=1e-9)


@given(seed=st.integers(0, 2**31 - 1), n=st.sampled_from([1, 2, 3, 4]))
def test_spectral_radius_closed_forms_match_eigvals(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    R = rng.standard_normal((8, n, n))
    expected = np.max(np.abs(np.linalg.eigvals(R)), axis=-1)
    np.testing.assert_allclose(pictl.spectral_radius(R), expected, rtol=1e-12)
    assert pictl.spectral_radius(R[0]) == pytest.approx(expected[0], rel=1e-12)
    if n == 2:
        t = R[:, 0, 0] + R[:, 1, 1]
        p = np.linalg.det(R)
        np.testing.assert_array_equal(stable_2x2(t, p), expected < 1.0)


def test_stationary_covariance_on_unstable_nan() -> None:
    R = np.stack([0.5 * np.eye(2), 1.5 * np.eye(2), pictl.rotation(0.3) * 0.9])
    X = pictl.stationary_covariance(R, np.eye(2), on_unstable="nan")
    assert np.all(np.isnan(X[1]))
    np.testing.assert_allclose(X[0], np.eye(2) / 0.75)
    np.testing.assert_allclose(X[2], np.eye(2) / (1 - 0.81))
    with pytest.raises(
        pictl.UnstableLoopError, match=r"1 of 3 matrices are unstable \(first at index \(1,\)\)"
    ) as info:
        pictl.stationary_covariance(R, np.eye(2))
    assert info.value.spectral_radius == pytest.approx(1.5)


# -- accuracy at the stability boundary (spectral radius 0.999) ------------------------------


@pytest.mark.parametrize("n, seed", [(1, 0), (2, 1), (2, 2), (3, 3), (4, 4)])
def test_near_boundary_accuracy_against_exact_rational_solution(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    R = random_stable(rng, n, 0.999)
    D = random_spd(rng, n, spread=1.0)
    S_exact = np.array([[float(x) for x in row] for row in exact_stationary(R, D)])
    S = pictl.stationary_covariance(R, D)
    assert np.linalg.norm(S - S_exact) / np.linalg.norm(S_exact) < 1e-10
    assert rel_residual(R, D, S) < 1e-10
    for tau in (1, 2):
        ref = exact_pi(R, D, tau)
        assert pictl.predictive_information(R, D, tau) == pytest.approx(ref, rel=1e-10)
    if n > 1:  # the Schur route serves objectives; it must be as accurate there
        X = pictl.SchurLyapunov(R).solve(D)
        assert np.linalg.norm(X - S_exact) / np.linalg.norm(S_exact) < 1e-10


def test_near_boundary_complex_pair_and_normal_closed_form() -> None:
    # R = 0.999 U(phi) is normal: Sigma = D/(1 - 0.999^2) for D = I, PI = -ln(1 - 0.999^2)
    R = 0.999 * pictl.rotation(0.7)
    expected = -math.log1p(-(0.999**2))
    assert pictl.predictive_information(R, np.eye(2)) == pytest.approx(expected, rel=1e-12)
    Rn = np.kron(np.eye(2), R)  # 4x4, general route
    assert pictl.predictive_information(Rn, np.eye(4)) == pytest.approx(2 * expected, rel=1e-10)
    S = pictl.stationary_covariance(Rn, np.eye(4))
    np.testing.assert_allclose(S, np.eye(4) / (1 - 0.999**2), rtol=1e-10, atol=1e-10 * S[0, 0])


# -- fuzz review -------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", ["abc", [[1.0, 2.0], [3.0]], {"a": 1}, np.full((3, 3), np.nan)])
def test_spectral_radius_bad_input_is_a_pictl_error(bad: object) -> None:
    with pytest.raises(pictl.PictlError, match="R "):
        pictl.spectral_radius(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", ["abc", None, np.ones(3), np.eye(4), np.full((3, 3), np.inf)])
@pytest.mark.parametrize("method", ["solve", "solve_adjoint", "to_schur", "from_schur"])
def test_schur_lyapunov_right_hand_side_checked(method: str, bad: object) -> None:
    lyap = pictl.SchurLyapunov(0.2 * np.eye(3))
    with pytest.raises(pictl.PictlError):
        getattr(lyap, method)(bad)


def test_schur_lyapunov_rejects_strings() -> None:
    with pytest.raises(pictl.ShapeError, match="R must be a real numeric array"):
        pictl.SchurLyapunov("abc")  # type: ignore[arg-type]


def _direct(monkeypatch: pytest.MonkeyPatch, R: np.ndarray) -> pictl.SchurLyapunov:
    """The same factorisation on the direct route (the Schur form of R itself)."""
    with monkeypatch.context() as mp:
        mp.setattr(pictl.lyapunov, "CAYLEY_SCHUR_MIN_N", 10**9)
        lyap = pictl.SchurLyapunov(R)
    assert lyap.route == "direct"
    return lyap


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cayley_route_agrees_with_the_direct_route(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(seed)
    n = 70
    R = random_stable(rng, n, 0.95)
    D = random_spd(rng, n)
    lyap = pictl.SchurLyapunov(R)
    assert lyap.route == "cayley"
    ref = _direct(monkeypatch, R)
    assert lyap.spectral_radius == pytest.approx(ref.spectral_radius, rel=1e-13)
    S, U = lyap.S, lyap.U
    assert np.all(np.tril(S, -2) == 0.0)
    np.testing.assert_allclose(U @ S @ U.T, R, atol=1e-13 * n)
    np.testing.assert_allclose(U.T @ U, np.eye(n), atol=1e-13)
    # the same quasi-triangular block pattern as the direct factor (same eigenvalues, pairs kept)
    assert np.count_nonzero(np.diagonal(S, -1)) == np.count_nonzero(np.diagonal(ref.S, -1))
    for X, Xr in ((lyap.solve(D), ref.solve(D)), (lyap.solve_adjoint(D), ref.solve_adjoint(D))):
        np.testing.assert_allclose(X, Xr, rtol=1e-11, atol=1e-12 * np.abs(Xr).max())
    assert rel_residual(R, D, lyap.solve(D)) < 1e-13
    assert rel_residual(R.T, D, lyap.solve_adjoint(D)) < 1e-13
    A = rng.standard_normal((5, n))
    np.testing.assert_allclose(lyap.times_S(A), A @ S, atol=1e-13 * np.abs(A @ S).max())


def test_cayley_route_not_taken_near_minus_one_or_the_boundary() -> None:
    rng = np.random.default_rng(4)
    n = 60
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    base = np.diag(rng.uniform(-0.8, 0.8, n))
    D = random_spd(rng, n)
    # R + I well conditioned; an eigenvalue near -1 (cond(R + I) ~ 1e5); within 1e-8 of the boundary
    for lam, route in ((-0.5, "cayley"), (-0.99999, "direct"), (1.0 - 1e-10, "direct")):
        d = base.copy()
        d[0, 0] = lam
        R = Q @ d @ Q.T
        lyap = pictl.SchurLyapunov(R)
        assert lyap.route == route, lam
        assert lyap.spectral_radius == pytest.approx(float(np.max(np.abs(np.diag(d)))), rel=1e-12)
        if lam > 0.99:
            continue  # the boundary case: the solve's accuracy is the near-boundary tests' business
        X = lyap.solve(D)
        assert rel_residual(R, D, X) < 1e-12


def test_cayley_route_unstable_loop_names_its_radius() -> None:
    rng = np.random.default_rng(5)
    R = random_stable(rng, 60, 1.2)
    with pytest.raises(pictl.UnstableLoopError) as info:
        pictl.SchurLyapunov(R)
    assert info.value.spectral_radius == pytest.approx(1.2, rel=1e-12)
    # the eigenvalue -1 exactly: R + I is singular, the direct route says unstable
    R = np.diag(np.r_[-1.0, np.linspace(-0.5, 0.5, 59)])
    with pytest.raises(pictl.UnstableLoopError) as info:
        pictl.SchurLyapunov(R)
    assert info.value.spectral_radius == pytest.approx(1.0, abs=1e-15)


def test_cayley_route_hands_the_boundary_and_huge_loops_to_the_direct_route() -> None:
    rng = np.random.default_rng(0)
    n = 60
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    # an eigenvalue near -1 (|K| ~ 400, rcond still above the limit) and a non-normal pair near +1:
    # K's eigenvalues misjudge the radius by ~1e-7 there, so R's own Schur form decides
    d = np.diag(np.r_[-0.995, 1.0 - 5e-8, 1.0 - 1e-6, rng.uniform(-0.5, 0.5, n - 3)])
    d[1, 2] = 10.0
    R = Q @ d @ Q.T
    lyap = pictl.SchurLyapunov(R)
    assert lyap.route == "direct"
    assert lyap.spectral_radius == pytest.approx(float(np.max(np.abs(np.linalg.eigvals(R)))), abs=1e-9)
    # a loop of norm 1e16: 1 - k rounds to 0 on the Cayley route (no warning, the radius is R's own)
    R = 1e16 * rng.standard_normal((n, n))
    with pytest.raises(pictl.UnstableLoopError) as info:
        pictl.SchurLyapunov(R)
    assert info.value.spectral_radius == pytest.approx(float(np.max(np.abs(np.linalg.eigvals(R)))), rel=1e-12)


def test_stationary_covariance_checks_the_noise() -> None:
    """D is a covariance: an indefinite or asymmetric one is refused (it gave -1.33 I, and a
    non-positive-semidefinite Sigma from D's upper triangle)."""
    with pytest.raises(pictl.NoiseCovarianceError, match="D must be positive semidefinite, but it is indefinite"):
        pictl.stationary_covariance(0.5 * np.eye(2), -np.eye(2))
    with pytest.raises(pictl.NoiseCovarianceError, match=r"D must be symmetric: largest \|D - D\^T\| entry is 3"):
        pictl.stationary_covariance(0.5 * np.eye(2), [[1.0, 3.0], [0.0, 1.0]])
    with pytest.raises(pictl.NoiseCovarianceError, match="D must be positive semidefinite"):
        pictl.stationary_covariance(0.5 * np.eye(3), np.stack([np.eye(3), -np.eye(3)]))
    # a singular (semidefinite) D is a valid noise: Sigma = D / (1 - 0.25) on its range
    Sigma = pictl.stationary_covariance(0.5 * np.eye(2), np.diag([1.0, 0.0]))
    np.testing.assert_allclose(Sigma, np.diag([4.0 / 3.0, 0.0]), rtol=1e-14, atol=0)


def test_schur_lyapunov_refuses_an_asymmetric_right_hand_side() -> None:
    """The solves are for symmetric Q: an asymmetric one was solved as sym(Q) (residual 1.0)."""
    R = np.array([[0.5, 0.2, 0.0], [0.0, 0.3, 0.1], [0.1, 0.0, 0.4]])
    Q = np.array([[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    lyap = pictl.SchurLyapunov(R)
    for solve in (lyap.solve, lyap.solve_adjoint, lyap.solve_schur_from):
        with pytest.raises(pictl.InvalidParameterError, match=r"Q must be symmetric: largest \|Q - Q\^T\| entry is 2"):
            solve(Q)
    with pytest.raises(pictl.InvalidParameterError, match=r"F must be symmetric"):
        lyap.solve_schur(Q)
    X = lyap.solve(Q + Q.T)
    np.testing.assert_allclose(X - R @ X @ R.T, Q + Q.T, rtol=0, atol=1e-14)


def test_times_s_checks_its_argument() -> None:
    lyap = pictl.SchurLyapunov(0.5 * np.eye(3))
    with pytest.raises(pictl.ShapeError, match="A must be a real numeric array"):
        lyap.times_S("abc")  # type: ignore[arg-type]
    with pytest.raises(pictl.ShapeError, match=r"A must have shape \(any, 3\), got \(4, 2\)"):
        lyap.times_S(np.zeros((4, 2)))
    np.testing.assert_allclose(lyap.times_S([[1.0, 0.0, 0.0]]), [[0.5, 0.0, 0.0]], rtol=1e-15, atol=1e-16)
