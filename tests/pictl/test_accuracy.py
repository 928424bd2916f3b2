"""Accuracy near the stability boundary and for noise of any scale (issue 10, items 5 and 6).

References are exact: the Stein equation ``Sigma = R Sigma R^T + D`` is solved in rational
arithmetic (``fractions.Fraction``, the Kronecker linear system) for the float matrices given
to pictl, so every digit of the reference is right.
"""

from __future__ import annotations

import math
import warnings
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import pictl

Matrix = list[list[Fraction]]


# -- exact rational references ------------------------------------------------------


def _frac(A: np.ndarray) -> Matrix:
    return [[Fraction(float(x)) for x in row] for row in np.asarray(A, dtype=float)]


def _solve(A: Matrix, b: list[Fraction]) -> list[Fraction]:
    """Gauss-Jordan elimination in exact arithmetic."""
    n = len(A)
    M = [row[:] + [b[i]] for i, row in enumerate(A)]
    for col in range(n):
        piv = next(r for r in range(col, n) if M[r][col] != 0)
        M[col], M[piv] = M[piv], M[col]
        inv = 1 / M[col][col]
        M[col] = [x * inv for x in M[col]]
        for r in range(n):
            if r != col and M[r][col] != 0:
                f = M[r][col]
                M[r] = [x - f * y for x, y in zip(M[r], M[col], strict=True)]
    return [M[i][n] for i in range(n)]


def _matmul(A: Matrix, B: Matrix) -> Matrix:
    return [
        [sum((A[i][k] * B[k][j] for k in range(len(B))), Fraction(0)) for j in range(len(B[0]))] for i in range(len(A))
    ]


def _transpose(A: Matrix) -> Matrix:
    return [list(r) for r in zip(*A, strict=True)]


def exact_stein(R: Matrix, Q: Matrix) -> Matrix:
    """Exact ``X = R X R^T + Q`` from ``(I - R kron R) vec X = vec Q``."""
    n = len(R)
    A = [[Fraction(0)] * (n * n) for _ in range(n * n)]
    for i in range(n):
        for j in range(n):
            row = A[i * n + j]
            row[i * n + j] += 1
            for k in range(n):
                for m in range(n):
                    row[k * n + m] -= R[i][k] * R[j][m]
    x = _solve(A, [Q[i][j] for i in range(n) for j in range(n)])
    return [[x[i * n + j] for j in range(n)] for i in range(n)]


def exact_det(M: Matrix) -> Fraction:
    n = len(M)
    M = [row[:] for row in M]
    det = Fraction(1)
    for c in range(n):
        p = next((r for r in range(c, n) if M[r][c] != 0), None)
        if p is None:
            return Fraction(0)
        if p != c:
            M[c], M[p] = M[p], M[c]
            det = -det
        det *= M[c][c]
        for r in range(c + 1, n):
            f = M[r][c] / M[c][c]
            M[r] = [x - f * y for x, y in zip(M[r], M[c], strict=True)]
    return det


def log_fraction(x: Fraction) -> float:
    """``ln x`` of a positive rational to full double precision (exact big-int logarithms)."""
    return math.log(x.numerator) - math.log(x.denominator)


def exact_reference(R: np.ndarray, D: np.ndarray, tau: int = 1) -> tuple[float, float, Matrix]:
    """Exact ``(PI_tau, Tr Sigma, Sigma)`` of the float matrices ``R``, ``D`` (Eq. 13, 34, 36)."""
    Rf, Df = _frac(R), _frac(D)
    S = exact_stein(Rf, Df)
    Om = Df
    for _ in range(tau - 1):
        RO = _matmul(_matmul(Rf, Om), _transpose(Rf))
        Om = [[Df[i][j] + RO[i][j] for j in range(len(Df))] for i in range(len(Df))]
    pi = 0.5 * log_fraction(exact_det(S) / exact_det(Om))
    return pi, float(sum(S[i][i] for i in range(len(S)))), S


def rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


# -- the issue's inputs ---------------------------------------------------------------

R_ISSUE_3 = [[0.999999, 1.0, 0.0], [0.0, -0.999999, 1.0], [0.0, 0.0, 0.2]]
R_ISSUE_2 = [[0.999999, 1.0], [0.0, 0.999999]]


@pytest.mark.parametrize("R", [R_ISSUE_3, R_ISSUE_2], ids=["3x3 near -1 and +1", "2x2 Jordan near +1"])
@pytest.mark.parametrize("tau", [1, 2, 3])
def test_issue_inputs_reach_1e9(R: list[list[float]], tau: int) -> None:
    R = np.array(R)
    n = R.shape[0]
    for D in (np.eye(n), np.diag(np.linspace(0.5, 2.0, n)) + 0.1 * (np.ones((n, n)) - np.eye(n))):
        pi_ref, tr_ref, _ = exact_reference(R, D, tau)
        assert rel(pictl.predictive_information(R, D, tau), pi_ref) <= 1e-9
        assert rel(float(np.trace(pictl.stationary_covariance(R, D))), tr_ref) <= 1e-9
        # stacks take the same routes
        stack = pictl.predictive_information(np.stack([R, R]), D, tau)
        assert np.all(np.abs(stack - pi_ref) <= 1e-9 * abs(pi_ref))


def test_issue_3x3_value() -> None:
    pi_ref, _, _ = exact_reference(np.array(R_ISSUE_3), np.eye(3))
    assert pi_ref == pytest.approx(13.653991, abs=5e-7)  # the issue's exact value
    assert pictl.predictive_information(R_ISSUE_3, np.eye(3)) == pytest.approx(pi_ref, rel=1e-9)


def test_objective_values_and_adjoint_gradient_near_the_boundary() -> None:
    """PI, StatePower and the gradient dPI/dR = P R Sigma (P = R^T P R + Sigma^-1) to 1e-9."""
    R = np.array(R_ISSUE_3)
    n = 3
    D = np.eye(n)
    loop = pictl.LinearLoop(R, np.eye(n), D)  # V = I, C = 0: dK/dC = dK/dR at R = T
    C = np.zeros((n, n))
    Rf, Df = _frac(R), _frac(D)
    S = exact_stein(Rf, Df)
    Sinv = [_solve(S, [Fraction(int(i == j)) for i in range(n)]) for j in range(n)]  # columns of S^-1
    Sinv = _transpose(Sinv)
    P = exact_stein(_transpose(Rf), Sinv)
    G = _matmul(_matmul(P, Rf), S)
    G_ref = np.array([[float(x) for x in row] for row in G])
    pi_ref = 0.5 * log_fraction(exact_det(S))
    tr_ref = float(sum(S[i][i] for i in range(n)))
    val, grad = pictl.PI().value_and_gradient(loop, C)
    assert rel(val, pi_ref) <= 1e-9
    assert np.linalg.norm(grad - G_ref) <= 1e-9 * np.linalg.norm(G_ref)
    assert rel(pictl.StatePower().value(loop, C), tr_ref) <= 1e-9
    # d Tr Sigma / dR = 2 Q R Sigma with Q = R^T Q R + I
    Qm = exact_stein(_transpose(Rf), [[Fraction(int(i == j)) for j in range(n)] for i in range(n)])
    G2 = np.array([[float(2 * x) for x in row] for row in _matmul(_matmul(Qm, Rf), S)])
    g2 = pictl.StatePower().gradient(loop, C)
    assert np.linalg.norm(g2 - G2) <= 1e-9 * np.linalg.norm(G2)


def test_accuracy_warning_beyond_double_precision() -> None:
    r = 1.0 - 1e-9
    R = np.array([[r, 3.0, 0.0], [0.0, -r, 2.0], [0.0, 0.0, 0.2]])
    # the solve's answer is 68 % off (50-digit reference; a Kronecker solve is within 1.8e-7) while the
    # refinement's smallest correction suggests 4e-3: with the estimate's safety factor of 10 it is refused
    with pytest.raises(pictl.PictlError, match=r"estimated relative error of 1\.\de-02 .*stability boundary"):
        pictl.stationary_covariance(R, np.eye(3))


def test_non_normal_loop_is_blamed_on_non_normality_with_its_numbers() -> None:
    # issue 17, item 6: T = 0.5 I + 2 * superdiagonal (n = 30) is far from the stability boundary
    # (rho = 0.5); the adjoint solve of its PI gradient is beyond double precision because T is
    # (defective and) far from normal, and the message says so with the transient growth of its powers
    n = 30
    T = 0.5 * np.eye(n) + 2.0 * np.eye(n, k=1)
    V = np.zeros((n, 3))
    V[-1, 0] = V[-2, 1] = V[-3, 2] = 1.0
    loop = pictl.LinearLoop(T, V, sensor_noise=np.eye(n))
    # the refinement's error estimate of this solve is rounding noise (6.2e-3 with one BLAS thread,
    # 1.8e-2 with two), so it lands on either side of UNUSABLE_ERROR: an error or a warning (an error
    # here, since warnings are errors in the tests), both with the message asked for
    with pytest.raises((pictl.PictlError, pictl.AccuracyWarning),
                       match=r"spectral radius 0\.5\).*R is far from normal \(its powers grow to "
                       r"\|R\^\d+\|_2 = \d\.\d+e\+\d\d before they decay; condition number of its eigenvector "
                       r"matrix inf, entries up to 2\)") as exc:
        pictl.PI().gradient(loop, np.zeros((3, n)))
    assert "stability boundary" not in str(exc.value)


def test_no_refinement_cost_far_from_the_boundary() -> None:
    rng = np.random.default_rng(4)
    R = rng.standard_normal((30, 30))
    R *= 0.9 / pictl.spectral_radius(R)
    lyap = pictl.SchurLyapunov(R)
    assert not lyap.refine  # the a-priori estimate keeps ordinary loops on the single Cayley solve
    X = lyap.solve(np.eye(30))
    assert np.allclose(X, R @ X @ R.T + np.eye(30), rtol=0, atol=1e-10 * np.max(np.abs(X)))


def _near_boundary(draw: st.DrawFn, n: int) -> tuple[np.ndarray, bool]:
    """A matrix ``P L P^-1`` with spectral radius near 1, and whether it is nearly defective.

    ``L`` is upper triangular (a coupled pair near +1 and -1, a coupled nearly double
    eigenvalue near +1) or holds a complex pair near the unit circle; ``P`` is a random
    orthogonal matrix times a mild non-orthogonal factor.
    """
    gap = 10.0 ** draw(st.floats(-6.0, -2.0))
    r = 1.0 - gap
    kind = draw(st.sampled_from(["plus-minus", "double", "complex"] if n == 3 else ["plus-minus", "double"]))
    if kind == "plus-minus":  # eigenvalues near +1 and near -1 (the Cayley transform's worst case)
        lam = [r, -r * (1.0 - draw(st.floats(0.0, 1e-3)))]
    else:
        lam = [r, r * (1.0 - draw(st.floats(0.0, 1e-3)))]
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    if n == 3 and kind == "complex":
        phi = draw(st.floats(0.1, 3.0))
        L = np.zeros((3, 3))
        L[:2, :2] = r * np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
        L[2, 2] = draw(st.floats(-0.9, 0.9))
    else:
        lam = lam + ([draw(st.floats(-0.9, 0.9))] if n == 3 else [])
        L = np.diag(lam)
        L[0, 1] = draw(st.floats(-2.0, 2.0))  # non-normal
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    P = Q @ (np.eye(n) + 0.4 * rng.uniform(-1.0, 1.0, (n, n)))
    return P @ L @ np.linalg.inv(P), kind == "double"


@st.composite
def near_boundary_problem(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, bool]:
    n = draw(st.sampled_from([2, 3]))
    R, nearly_defective = _near_boundary(draw, n)
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    A = rng.standard_normal((n, n))
    D = A @ A.T / n + 0.2 * np.eye(n)
    return R, D, nearly_defective


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(near_boundary_problem())
def test_near_boundary_spectra_reach_1e9_or_warn(problem: tuple[np.ndarray, np.ndarray, bool]) -> None:
    """Relative error <= 1e-9 without a warning; nearly defective spectra: an AccuracyWarning of the right order.

    A nearly double eigenvalue with a large coupling, mixed by a non-orthogonal similarity,
    makes the Stein equation itself too ill-conditioned for double precision (Sigma with
    condition numbers 1e8-1e12): there the contract is the warning with an estimate within
    30x of the error (checked when the error exceeds 1e-7; between 1e-9 and 1e-7 the
    estimate may fall below the warning threshold).
    """
    R, D, nearly_defective = problem
    rho = float(pictl.spectral_radius(R))
    assume(rho < 1.0 - 5e-7)  # rounding of P L P^-1 may push the radius up; the target is rho <= 1 - 1e-6
    pi_ref, tr_ref, _ = exact_reference(R, D)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always", pictl.AccuracyWarning)
        try:
            err_pi = rel(pictl.predictive_information(R, D), pi_ref)
            err_tr = rel(float(np.trace(pictl.stationary_covariance(R, D))), tr_ref)
        except pictl.PictlError as exc:  # refused: only where the equation is beyond double precision
            assert nearly_defective and "estimated relative error" in str(exc), str(exc)
            return
    est = max((w.message.estimated_error for w in rec if isinstance(w.message, pictl.AccuracyWarning)), default=0.0)
    err = max(err_pi, err_tr)
    if not nearly_defective:  # well-separated spectra: the target itself, no warning
        assert err <= 1e-9 and est == 0.0, (err_pi, err_tr, est)
    elif err > 1e-7:  # nearly defective (the Stein equation itself is ill-conditioned): a warning of the right order
        assert est > 1e-9 and 30.0 * est >= err, (err_pi, err_tr, est)
    else:  # within 1e-7 (the estimate may stay below the threshold there): a warning, if any, claims > 1e-9
        assert err <= 1e-7 and (est == 0.0 or est > 1e-9), (err_pi, err_tr, est)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 6), st.floats(0.05, 0.97))
def test_2x2_tau_closed_form_matches_the_sum(seed: int, tau: int, radius: float) -> None:
    rng = np.random.default_rng(seed)
    R = rng.standard_normal((5, 2, 2))
    R *= (radius / np.asarray(pictl.spectral_radius(R)))[:, None, None]
    A = rng.standard_normal((2, 2))
    D = A @ A.T + 0.1 * np.eye(2)
    out = np.asarray(pictl.predictive_information(R, D, tau))
    Sig = pictl.stationary_covariance(R, D)
    Om = pictl.conditional_covariance(R, D, tau)
    ref = 0.5 * (np.linalg.slogdet(Sig)[1] - np.linalg.slogdet(Om)[1])
    assert np.allclose(out, ref, rtol=1e-9, atol=1e-12)
    single = [pictl.predictive_information(Rk, D, tau) for Rk in R]
    assert np.allclose(single, ref, rtol=1e-9, atol=1e-12)


# -- noise of any scale (item 6) -----------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(st.sampled_from([1, 2, 3]), st.integers(0, 2**31 - 1), st.floats(-250.0, 95.0), st.integers(1, 3))
def test_pi_and_covariances_are_scale_free(n: int, seed: int, log_scale: float, tau: int) -> None:
    rng = np.random.default_rng(seed)
    R = rng.standard_normal((n, n))
    R *= 0.8 / pictl.spectral_radius(R)
    A = rng.standard_normal((n, n))
    D = A @ A.T / n + 0.1 * np.eye(n)
    f = 10.0**log_scale
    ref = pictl.predictive_information(R, D, tau)
    assert pictl.predictive_information(R, f * D, tau) == pytest.approx(ref, rel=1e-11, abs=1e-12)
    S = pictl.stationary_covariance(R, D)
    assert np.allclose(pictl.stationary_covariance(R, f * D) / f, S, rtol=1e-10, atol=0)
    Om = pictl.conditional_covariance(R, D, tau)
    assert np.allclose(pictl.conditional_covariance(R, f * D, tau) / f, Om, rtol=1e-10, atol=0)
    h = pictl.conditional_entropy(R, D, tau)
    assert pictl.conditional_entropy(R, f * D, tau) == pytest.approx(h + 0.5 * n * math.log(f), rel=1e-11)
    assert float(pictl.logdet_spd(f * S)) == pytest.approx(float(pictl.logdet_spd(S)) + n * math.log(f), rel=1e-11)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(-249.0, -1.0), st.sampled_from([2, 3]))
def test_tiny_noise_loops_are_analysed_scale_free(seed: int, log_scale: float, n: int) -> None:
    rng = np.random.default_rng(seed)
    T = rng.standard_normal((n, n))
    T *= 0.7 / pictl.spectral_radius(T)
    V = rng.standard_normal((n, 1))
    A = rng.standard_normal((n, n))
    Sr = A @ A.T / n + 0.1 * np.eye(n)
    C = 0.1 * rng.standard_normal((1, n))
    f = 10.0**log_scale
    base = pictl.LinearLoop(T, V, Sr, [[0.3]])
    tiny = pictl.LinearLoop(T, V, f * Sr, [[0.3 * f]])
    assert tiny.noise_logdet == pytest.approx(base.noise_logdet + n * math.log(f), rel=1e-12)
    a0, a1 = pictl.analyze(base, C), pictl.analyze(tiny, C)
    assert a1.pi == pytest.approx(a0.pi, rel=1e-10, abs=1e-12)
    v0, g0 = pictl.PI(2).value_and_gradient(base, C)
    v1, g1 = pictl.PI(2).value_and_gradient(tiny, C)
    assert v1 == pytest.approx(v0, rel=1e-10, abs=1e-12)
    assert np.allclose(g1, g0, rtol=1e-8, atol=1e-12)


def test_issue_tiny_noise_examples() -> None:
    R = np.array([[0.5, 0.4], [-0.3, 0.6]])
    I2 = np.eye(2)
    ref = pictl.predictive_information(R, I2)
    loop = pictl.LinearLoop(R, I2, 1e-160 * I2)
    assert pictl.analyze(loop, np.zeros((2, 2))).pi == pytest.approx(ref, rel=1e-12)
    assert pictl.predictive_information(R, 1e-160 * I2) == pytest.approx(ref, rel=1e-13)
    assert pictl.predictive_information(R, 1e-300 * I2) == pytest.approx(ref, rel=1e-13)  # scale-free
    with pytest.raises(pictl.SingularNoiseError, match=r"scale 1e-300.*does not depend on the noise scale"):
        pictl.LinearLoop(R, I2, 1e-300 * I2)  # beyond what the gradients can represent: refused clearly
    with pytest.raises(pictl.NoiseCovarianceError, match="smallest normal double"):
        pictl.predictive_information(R, 1e-310 * I2)  # subnormal entries have lost precision
