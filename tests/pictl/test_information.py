"""Exact PI, entropies and whitened forms (Eq. 15, 16, 21, 34-38), single and batched."""

from __future__ import annotations

from decimal import Decimal, localcontext

import numpy as np
import pytest
import scipy.linalg as sla
from helpers import random_spd
from hypothesis import given, settings
from hypothesis import strategies as st

import pictl
from pictl.information import _CHUNK
from pictl.lyapunov import stein_2x2

GAUSS = 0.5 * np.log(2 * np.pi * np.e)


def random_stable(rng: np.random.Generator, n: int, rho: float) -> np.ndarray:
    R = rng.standard_normal((n, n))
    return R * (rho / np.max(np.abs(np.linalg.eigvals(R))))


def reference_pi(R: np.ndarray, D: np.ndarray, tau: int = 1) -> float:
    """Per-matrix route: scipy's Lyapunov solver and the direct sum of Eq. 34."""
    S = sla.solve_discrete_lyapunov(R, D)
    Om = sum(np.linalg.matrix_power(R, k) @ D @ np.linalg.matrix_power(R, k).T for k in range(tau))
    return 0.5 * (np.linalg.slogdet(S)[1] - np.linalg.slogdet(Om)[1])


loops = st.tuples(
    st.integers(0, 2**31 - 1),  # seed
    st.integers(1, 5),  # n
    st.floats(0.0, 0.98),  # spectral radius
)


@settings(max_examples=100)
@given(loop=loops, tau=st.integers(1, 4))
def test_pi_is_nonnegative_and_matches_reference(loop: tuple[int, int, float], tau: int) -> None:
    seed, n, rho = loop
    rng = np.random.default_rng(seed)
    R, D = random_stable(rng, n, rho), random_spd(rng, n, spread=2.0)
    value = pictl.predictive_information(R, D, tau)
    assert value >= -1e-12
    assert value == pytest.approx(reference_pi(R, D, tau), rel=1e-8, abs=1e-11)


@settings(max_examples=100)
@given(loop=loops, qseed=st.integers(0, 2**31 - 1), tau=st.integers(1, 3))
def test_pi_invariant_under_regular_change_of_coordinates(loop: tuple[int, int, float], qseed: int, tau: int) -> None:
    # S -> Q S maps (R, D) to (Q R Q^-1, Q D Q^T) and leaves I(S_{t+tau}; S_t) unchanged
    seed, n, rho = loop
    rng = np.random.default_rng(seed)
    R, D = random_stable(rng, n, rho), random_spd(rng, n)
    qrng = np.random.default_rng(qseed)
    Q = qrng.standard_normal((n, n)) + 2.0 * np.eye(n) * qrng.choice([-1.0, 1.0])
    if np.linalg.cond(Q) > 1e3:
        Q = np.eye(n) + 0.3 * qrng.standard_normal((n, n))
    R2 = Q @ R @ np.linalg.inv(Q)
    D2 = Q @ D @ Q.T
    a = pictl.predictive_information(R, D, tau)
    b = pictl.predictive_information(R2, 0.5 * (D2 + D2.T), tau)
    assert b == pytest.approx(a, rel=1e-7, abs=1e-10)


@given(loop=loops)
def test_pi_non_increasing_in_tau(loop: tuple[int, int, float]) -> None:
    seed, n, rho = loop
    rng = np.random.default_rng(seed)
    R, D = random_stable(rng, n, rho), random_spd(rng, n, spread=1.5)
    values = np.array([pictl.predictive_information(R, D, tau) for tau in range(1, 7)])
    assert np.all(np.diff(values) <= 1e-12)
    if rho > 0.1:  # and strictly decreasing for a non-trivial loop
        assert values[-1] < values[0]


def test_pi_1x1_closed_form_and_stack() -> None:
    a = np.array([0.9, -0.5, 0.0])
    R = a[:, None, None]
    for tau in (1, 2, 3):
        np.testing.assert_allclose(
            pictl.predictive_information(R, [[3.0]], tau), -0.5 * np.log(1 - a ** (2 * tau)), rtol=1e-14, atol=0
        )


def test_pi_zero_for_zero_loop() -> None:
    assert pictl.predictive_information(np.zeros((2, 2)), np.diag([0.3, 2.0])) == pytest.approx(0.0, abs=1e-15)
    assert pictl.predictive_information(np.zeros((3, 3)), np.eye(3), 2) == pytest.approx(0.0, abs=1e-15)


# -- the batched 2x2 closed-form path against the per-matrix route -------------------------


def test_batched_2x2_matches_per_matrix_route() -> None:
    rng = np.random.default_rng(2012)
    N = 2 * _CHUNK + 37  # crosses two block boundaries
    R = rng.standard_normal((N, 2, 2)) * 0.6  # some of these are unstable
    D = np.array([[0.7, 0.2], [0.2, 1.3]])
    for tau in (1, 3):
        out = pictl.predictive_information(R, D, tau, on_unstable="nan")
        assert out.shape == (N,)
        rho = np.max(np.abs(np.linalg.eigvals(R)), axis=-1)
        np.testing.assert_array_equal(np.isnan(out), rho >= 1)
        assert 0 < np.count_nonzero(rho >= 1) < N
        # independent vectorised route: Cramer's rule for Sigma, slogdet, explicit Eq. 34
        ok = rho < 1
        S = stein_2x2(R[ok], D)
        Om = np.broadcast_to(D, S.shape).copy()
        for _ in range(tau - 1):
            Om = D + R[ok] @ Om @ np.swapaxes(R[ok], -1, -2)
        ref = 0.5 * (np.linalg.slogdet(S)[1] - np.linalg.slogdet(Om)[1])
        np.testing.assert_allclose(out[ok], ref, rtol=1e-9, atol=1e-12)
        # and the per-matrix Schur route on a sample around the block boundaries
        for k in [0, 1, _CHUNK - 1, _CHUNK, _CHUNK + 1, 2 * _CHUNK, N - 1, *rng.integers(0, N, 20)]:
            if ok[k]:
                X = pictl.SchurLyapunov(R[k]).solve(D)
                Omk = sum(np.linalg.matrix_power(R[k], j) @ D @ np.linalg.matrix_power(R[k], j).T for j in range(tau))
                expected = 0.5 * (np.linalg.slogdet(X)[1] - np.linalg.slogdet(Omk)[1])
                assert out[k] == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_single_matrix_path_matches_batched_path() -> None:
    rng = np.random.default_rng(17)
    R = np.stack([random_stable(rng, 2, rho) for rho in rng.uniform(0, 0.99, 50)])
    D = random_spd(rng, 2, spread=2.0)
    batched = pictl.predictive_information(R, D)
    for k in range(50):
        single = pictl.predictive_information(R[k], D)
        assert isinstance(single, float)
        assert single == pytest.approx(batched[k], rel=1e-13, abs=1e-15)
        assert single == pytest.approx(reference_pi(R[k], D), rel=1e-9)
    one = pictl.predictive_information(R[:1], D[None])  # a stack of one keeps its shape
    assert one.shape == (1,) and one[0] == pytest.approx(batched[0], rel=1e-13)


@pytest.mark.parametrize(
    "r_shape, d_shape",
    [((5, 3), ()), ((5, 3), (3,)), ((5, 1), (1, 4)), ((), (6,)), ((4,), (4,))],
)
def test_batched_broadcasting(r_shape: tuple[int, ...], d_shape: tuple[int, ...]) -> None:
    rng = np.random.default_rng(len(r_shape) * 10 + len(d_shape))
    R = np.stack([random_stable(rng, 2, rho) for rho in rng.uniform(0, 0.95, int(np.prod(r_shape)))])
    R = R.reshape(r_shape + (2, 2))
    A = rng.standard_normal(d_shape + (2, 2))
    D = A @ np.swapaxes(A, -1, -2) + 0.1 * np.eye(2)
    batch = np.broadcast_shapes(r_shape, d_shape)
    for tau in (1, 2):
        out = np.asarray(pictl.predictive_information(R, D, tau))
        assert out.shape == batch
        Rb = np.broadcast_to(R, batch + (2, 2))
        Db = np.broadcast_to(D, batch + (2, 2))
        for idx in np.ndindex(*batch):
            assert out[idx] == pytest.approx(reference_pi(Rb[idx], Db[idx], tau), rel=1e-9)


def test_batched_general_n_stack() -> None:
    rng = np.random.default_rng(5)
    R = np.stack([random_stable(rng, 3, rho) for rho in (0.2, 0.9, 1.3, 0.5)])
    D = random_spd(rng, 3)
    out = pictl.predictive_information(R, D, on_unstable="nan")
    assert np.isnan(out[2])
    for k in (0, 1, 3):
        assert out[k] == pytest.approx(reference_pi(R[k], D), rel=1e-9)
    with pytest.raises(pictl.UnstableLoopError) as info:
        pictl.predictive_information(R, D)
    assert info.value.spectral_radius == pytest.approx(1.3)


def test_batched_2x2_unstable_raise_reports_worst_radius() -> None:
    R = np.stack([0.5 * np.eye(2), np.diag([0.2, -1.7]), 1.2 * pictl.rotation(0.4)])
    with pytest.raises(
        pictl.UnstableLoopError, match=r"2 of 3 matrices are unstable \(first at index \(1,\)\)"
    ) as info:
        pictl.predictive_information(R, np.eye(2))
    assert info.value.spectral_radius == pytest.approx(1.7)
    out = pictl.predictive_information(R, np.eye(2), on_unstable="nan")
    assert out[0] == pytest.approx(-np.log(0.75)) and np.isnan(out[1]) and np.isnan(out[2])


def test_marginally_stable_is_unstable() -> None:
    with pytest.raises(pictl.UnstableLoopError):
        pictl.predictive_information(pictl.rotation(0.3), np.eye(2))
    with pytest.raises(pictl.UnstableLoopError):
        pictl.predictive_information([[1.0]], [[1.0]])
    with pytest.raises(pictl.UnstableLoopError):
        pictl.predictive_information(np.diag([1.0, 0.5, 0.2]), np.eye(3))


# -- entropies, conditional covariance, whitened operator -------------------------------------


@given(loop=loops, tau=st.integers(1, 4))
def test_conditional_covariance_equals_lyapunov_difference(loop: tuple[int, int, float], tau: int) -> None:
    seed, n, rho = loop
    rng = np.random.default_rng(seed)
    R, D = random_stable(rng, n, rho), random_spd(rng, n)
    S = pictl.stationary_covariance(R, D)
    A = np.linalg.matrix_power(R, tau)
    np.testing.assert_allclose(pictl.conditional_covariance(R, D, tau), S - A @ S @ A.T, atol=1e-10 * np.abs(S).max())


def test_entropies_and_their_difference() -> None:
    assert pictl.state_entropy(np.eye(1)) == pytest.approx(GAUSS)
    assert pictl.state_entropy(4.0 * np.eye(3)) == pytest.approx(1.5 * np.log(4.0) + 3 * GAUSS)
    R = 0.9 * pictl.rotation(np.pi / 6)
    D = 0.01 * np.eye(2)
    h = pictl.state_entropy(pictl.stationary_covariance(R, D))
    for tau in (1, 2, 3):
        hc = pictl.conditional_entropy(R, D, tau)
        assert h - hc == pytest.approx(pictl.predictive_information(R, D, tau), rel=1e-12)
    assert pictl.conditional_entropy(R, D, 1) == pytest.approx(0.5 * np.log(1e-4) + 2 * GAUSS)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_entropies_on_stacks(n: int) -> None:
    rng = np.random.default_rng(n)
    R = np.stack([random_stable(rng, n, rho) for rho in (0.1, 0.5, 0.9)])
    D = random_spd(rng, n)
    S = pictl.stationary_covariance(R, D)
    h = pictl.state_entropy(S)
    hc = pictl.conditional_entropy(R, D, 2)
    assert h.shape == hc.shape == (3,)
    np.testing.assert_allclose(h - hc, pictl.predictive_information(R, D, 2), rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(h, 0.5 * np.linalg.slogdet(S)[1] + n * GAUSS, rtol=1e-12)


@given(loop=loops, tau=st.integers(1, 3))
def test_whitened_operator_eq37(loop: tuple[int, int, float], tau: int) -> None:
    seed, n, rho = loop
    rng = np.random.default_rng(seed)
    R, D = random_stable(rng, n, rho), random_spd(rng, n)
    S = pictl.stationary_covariance(R, D)
    W = pictl.whitened_operator(R, S, tau)
    assert pictl.pi_from_whitened(W) == pytest.approx(pictl.predictive_information(R, D, tau), rel=1e-8, abs=1e-12)
    # W is R^tau seen in coordinates where Sigma = I: W W^T = I - Sigma^-1/2 Om_tau Sigma^-1/2
    w, V = np.linalg.eigh(S)
    isq = (V / np.sqrt(w)) @ V.T
    Om = pictl.conditional_covariance(R, D, tau)
    np.testing.assert_allclose(W @ W.T, np.eye(n) - isq @ Om @ isq, atol=1e-9)


def test_whitened_operator_2x2_closed_form_square_root() -> None:
    rng = np.random.default_rng(4)
    S = np.stack([random_spd(rng, 2, spread=3.0) for _ in range(5)])
    R = rng.standard_normal((5, 2, 2))
    W = pictl.whitened_operator(R, S)
    for k in range(5):
        sq = sla.sqrtm(S[k])
        np.testing.assert_allclose(W[k], np.linalg.solve(sq, R[k] @ sq), rtol=1e-9, atol=1e-12)


def test_logdet_spd_matches_slogdet_and_flags_indefinite() -> None:
    rng = np.random.default_rng(8)
    for n in (1, 2, 4):
        X = np.stack([random_spd(rng, n, spread=2.0) for _ in range(3)])
        np.testing.assert_allclose(pictl.logdet_spd(X), np.linalg.slogdet(X)[1], rtol=1e-12, atol=1e-13)
        bad = X.copy()
        bad[1] = -bad[1]
        out = pictl.logdet_spd(bad)
        assert np.isnan(out[1]) and np.all(np.isfinite(out[[0, 2]]))


def test_analyze_summary() -> None:
    loop = pictl.LinearLoop(np.array([[0.2, 0.5], [0.0, 0.1]]), np.array([[1.0], [0.5]]), 0.3 * np.eye(2), [[0.2]])
    C = np.array([[0.3, -0.4]])
    res = pictl.analyze(loop, C, tau=2)
    R = loop.closed_loop(C)
    assert res.tau == 2
    assert res.pi == pytest.approx(pictl.predictive_information(R, loop.noise_covariance, 2), rel=1e-12)
    rho = np.max(np.abs(np.linalg.eigvals(R)))
    assert res.spectral_radius == pytest.approx(rho) and res.stability_margin == pytest.approx(1 - rho)
    assert res.state_entropy - res.conditional_entropy == pytest.approx(res.pi)
    np.testing.assert_allclose(res.Sigma, sla.solve_discrete_lyapunov(R, loop.noise_covariance), rtol=1e-10)


# -- issue 17, item 6: small tau-step PI to full relative precision ----------------------------------


def _decimal_pi(R: np.ndarray, D: np.ndarray, tau: int, doublings: int = 14) -> Decimal:
    """``I_tau`` of the float matrices ``R``, ``D`` to about 55 digits (Eq. 12 by doubling, Eq. 34, 36).

    ``Sigma = sum_k R^k D R^kT`` summed by doubling (``2^doublings`` terms; the rest is far below
    1e-60 for the loops used here), ``Sigma_tau`` by its finite sum, log-determinants by
    Cholesky with correctly rounded ``Decimal.ln``.
    """
    with localcontext() as ctx:
        ctx.prec = 60

        def dec(A: np.ndarray) -> list[list[Decimal]]:
            return [[Decimal(float(x)) for x in row] for row in A]

        def mul(A: list[list[Decimal]], B: list[list[Decimal]]) -> list[list[Decimal]]:
            return [[sum((a * b for a, b in zip(row, col, strict=True)), Decimal(0)) for col in zip(*B, strict=True)]
                    for row in A]

        def add(A: list[list[Decimal]], B: list[list[Decimal]]) -> list[list[Decimal]]:
            return [[a + b for a, b in zip(r, s, strict=True)] for r, s in zip(A, B, strict=True)]

        def tr(A: list[list[Decimal]]) -> list[list[Decimal]]:
            return [list(r) for r in zip(*A, strict=True)]

        def logdet(S: list[list[Decimal]]) -> Decimal:
            n = len(S)
            L = [[Decimal(0)] * n for _ in range(n)]
            out = Decimal(0)
            for j in range(n):
                d = S[j][j] - sum((L[j][k] ** 2 for k in range(j)), Decimal(0))
                L[j][j] = d.sqrt()
                out += d.ln()
                for i in range(j + 1, n):
                    L[i][j] = (S[i][j] - sum((L[i][k] * L[j][k] for k in range(j)), Decimal(0))) / L[j][j]
            return out

        Rd, Dd = dec(R), dec(D)
        S, A = Dd, Rd
        for _ in range(doublings):
            S, A = add(S, mul(mul(A, S), tr(A))), mul(A, A)
        Om = Dd
        for _ in range(tau - 1):
            Om = add(Dd, mul(mul(Rd, Om), tr(Rd)))
        return (logdet(S) - logdet(Om)) / 2


@pytest.mark.parametrize(("tau", "expected"), [(1, 2.0890628493451326), (10, 3.519647412811863e-06)])
def test_tau_step_pi_keeps_full_relative_precision(tau: int, expected: float) -> None:
    # n = 10, rho = 0.5: at tau = 10 the PI is 3.5e-6 nats; the difference of log-determinants was 4.5e-10
    # relative off, the whitened form -1/2 sum log1p(-s_i^2) is within 2e-15 of the 50-digit reference
    loop = pictl.random_loop(10, 1, seed=0, spectral_radius=0.5)
    R, D = loop.T, loop.noise_covariance
    ref = _decimal_pi(R, D, tau)
    assert float(ref) == pytest.approx(expected, rel=1e-15)
    C0 = np.zeros((1, 10))
    for value in (pictl.predictive_information(R, D, tau), pictl.PI(tau).value(loop, C0),
                  pictl.analyze(loop, C0, tau=tau).pi):
        assert abs(Decimal(value) - ref) <= Decimal("2e-15") * abs(ref)


def test_pi_from_whitened_keeps_a_small_pi() -> None:
    loop = pictl.random_loop(10, 1, seed=0, spectral_radius=0.5)
    R, D = loop.T, loop.noise_covariance
    W = pictl.whitened_operator(R, pictl.stationary_covariance(R, D), 10)
    assert pictl.pi_from_whitened(W) == pytest.approx(3.519647412811863e-06, rel=1e-14)


def test_logdet_of_zero_or_infinite_matrices_is_nan() -> None:
    """Not positive definite, or not finite: NaN (a zero or an infinite matrix recursed without end)."""
    from pictl.information import logdet_spd

    for X in (np.zeros((3, 3)), np.zeros((2, 2)), np.array([[np.inf, 0.0], [0.0, 1.0]]), np.diag([np.inf, 1.0, 1.0])):
        assert np.isnan(logdet_spd(X))
    out = logdet_spd(np.stack([2.0 * np.eye(3), np.full((3, 3), np.inf)]))
    assert out[0] == pytest.approx(3 * np.log(2.0), rel=1e-15) and np.isnan(out[1])


def test_entropy_and_logdet_refuse_an_asymmetric_matrix() -> None:
    from pictl.information import logdet_spd

    msg = r"Sigma must be symmetric: largest \|Sigma - Sigma\^T\| entry is 5"
    with pytest.raises(pictl.InvalidParameterError, match=msg):
        pictl.state_entropy([[1.0, 5.0], [0.0, 1.0]])
    with pytest.raises(pictl.InvalidParameterError, match=r"X must be symmetric"):
        logdet_spd([[1.0, 5.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    # within the tolerance (relative 1e-8) the matrix is taken as symmetric
    assert pictl.state_entropy([[1.0, 1e-10], [0.0, 1.0]]) == pytest.approx(2 * GAUSS, rel=1e-15)
