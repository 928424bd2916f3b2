"""Independent numerical cross-checks of pictl's key numbers.

Every reference value here is computed with plain numpy/scipy, never with pictl's
internals: the stationary covariance by the Kronecker solve
``vec(Sigma) = (I - R (x) R)^{-1} vec(D)`` (and, near the stability boundary, by a
doubling series ``sum_k R^k D R^kT`` in extended precision), the PI by Eq. 16/36,
gradients by our own 4-point central differences of our own objective, optima by our
own seeded multistart of scipy L-BFGS-B / SLSQP (finite-difference gradients) and
the estimator against our own simulated trajectories. Seeded and fast.
"""

from __future__ import annotations

import contextlib
import ctypes
import itertools
import re

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.optimize as sopt

import pictl
from pictl import PI, MotorPower, StatePower, WeightDecay

# ----------------------------------------------------------------------------------
# Reference implementation (numpy / scipy only)
# ----------------------------------------------------------------------------------

GAUSS = 0.5 * np.log(2.0 * np.pi * np.e)


def ref_sigma(R, D):
    """Stationary covariance by the Kronecker-product Lyapunov solve."""
    n = R.shape[0]
    vec = np.linalg.solve(np.eye(n * n) - np.kron(R, R), D.reshape(-1))
    S = vec.reshape(n, n)
    return 0.5 * (S + S.T)


def ref_sigma_doubling(R, D, squarings=40):
    """``sum_{k < 2^squarings} R^k D R^kT`` by doubling, in extended precision."""
    A = np.array(R, dtype=np.longdouble)
    S = np.array(D, dtype=np.longdouble)
    for _ in range(squarings):
        S = S + A @ S @ A.T
        A = A @ A
    return S


def ref_logdet(X):
    sign, ld = np.linalg.slogdet(np.asarray(X, dtype=float))
    assert sign > 0
    return float(ld)


def ref_cond_cov(R, D, tau):
    Om = np.zeros_like(D)
    Rk = np.eye(R.shape[0])
    for _ in range(tau):
        Om = Om + Rk @ D @ Rk.T
        Rk = R @ Rk
    return 0.5 * (Om + Om.T)


def ref_pi(R, D, tau=1):
    S = ref_sigma(R, D)
    return 0.5 * ref_logdet(S) - 0.5 * ref_logdet(ref_cond_cov(R, D, tau))


def spec_rad(R):
    return float(np.max(np.abs(np.linalg.eigvals(R))))


def rand_spd(rng, n, lo=-1.0, hi=1.0):
    """Random SPD matrix with log10-eigenvalues uniform in [lo, hi] (anisotropic)."""
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    w = 10.0 ** rng.uniform(lo, hi, n)
    S = (Q * w) @ Q.T
    return 0.5 * (S + S.T)


def rand_stable(rng, n, rho, nonnormal=0.0):
    """Random real matrix with spectral radius exactly ``rho``; ``nonnormal`` adds a
    strictly upper triangular part in a random orthogonal basis."""
    A = rng.standard_normal((n, n))
    A = rho * A / spec_rad(A)
    if nonnormal and n > 1:
        # real Schur form, then inflate the strictly upper part (eigenvalues unchanged)
        Tm, Z = sla.schur(A, output="real")
        mask = np.triu(np.ones((n, n)), 1)
        # keep the 2x2 blocks' sub-diagonal structure: only entries above the block diagonal
        for i in range(n - 1):
            if abs(Tm[i + 1, i]) > 0:
                mask[i, i + 1] = 0.0
        Tm = Tm + nonnormal * mask * rng.standard_normal((n, n))
        A = Z @ Tm @ Z.T
    return A


# reference objective pieces, all in terms of the loop matrices
def ref_objective(T, V, Sr, Sk, C, terms):
    """``sum w * term`` with term in {('pi', tau), 'state', 'motor', 'decay'}."""
    R = T + V @ C
    D = V @ Sk @ V.T + Sr
    D = 0.5 * (D + D.T)
    # Lyapunov theorem: a positive definite solution of S = R S R^T + D (D > 0) exists
    # iff rho(R) < 1, so a failed Cholesky factorisation flags an unstable loop.
    try:
        S = ref_sigma(R, D)
        L = np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        return -np.inf
    half_logdet_S = float(np.sum(np.log(np.diag(L))))
    val = 0.0
    for w, t in terms:
        if isinstance(t, tuple):
            val += w * (half_logdet_S - 0.5 * ref_logdet(ref_cond_cov(R, D, t[1])))
        elif t == "state":
            val += w * float(np.trace(S))
        elif t == "motor":
            val += w * float(np.trace(C @ S @ C.T) + np.trace(Sk))
        elif t == "decay":
            val += w * float(np.sum(C * C))
        else:
            raise ValueError(t)
    return val


def fd_grad(f, x, h=1e-5):
    """4-point central differences of a scalar function of an array."""
    g = np.zeros_like(x)
    for idx in np.ndindex(x.shape):
        e = np.zeros_like(x)
        e[idx] = h
        g[idx] = (-f(x + 2 * e) + 8 * f(x + e) - 8 * f(x - e) + f(x - 2 * e)) / (12 * h)
    return g


def random_loop(rng, n, m, rho_T=0.8, motor=False):
    T = rand_stable(rng, n, rho_T)
    V = rng.standard_normal((n, m))
    Sr = rand_spd(rng, n, -0.5, 0.5)
    Sk = rand_spd(rng, m, -0.5, 0.0) if motor else np.zeros((m, m))
    return T, V, Sr, Sk


def stabilising_C(rng, T, V, scale=0.3, margin=0.95):
    """Random controller, shrunk by 0.8 until ``rho(T + V C) < margin`` (needs rho(T) < margin)."""
    C = scale * rng.standard_normal((V.shape[1], T.shape[0]))
    while spec_rad(T + V @ C) >= margin:
        C = 0.8 * C
    return C


@contextlib.contextmanager
def one_blas_thread():
    """Limit every loaded OpenBLAS to one thread (scipy's L-BFGS-B on tiny problems is
    dominated by thread-pool wake-ups on a busy 2-core machine); restore afterwards."""
    pairs = []
    try:
        with open("/proc/self/maps", encoding="utf-8") as fh:
            libs = sorted(set(re.findall(r"/\S*openblas\S*\.so\S*", fh.read())))
    except OSError:
        libs = []
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for suffix in ("64_", ""):
            setter = getattr(lib, f"scipy_openblas_set_num_threads{suffix}", None)
            getter = getattr(lib, f"scipy_openblas_get_num_threads{suffix}", None)
            if setter is not None and getter is not None:
                pairs.append((setter, int(getter())))
                setter(1)
                break
    try:
        yield
    finally:
        for setter, old in pairs:
            setter(old)


# ----------------------------------------------------------------------------------
# 0. The reference itself: Kronecker vs doubling series (extended precision)
# ----------------------------------------------------------------------------------


@pytest.mark.parametrize("rho", [0.5, 0.99, 0.999])
def test_reference_kronecker_matches_doubling_series(rho):
    rng = np.random.default_rng(7)
    for n in (2, 3, 5):
        R = rand_stable(rng, n, rho, nonnormal=1.5)
        D = rand_spd(rng, n)
        S1 = ref_sigma(R, D)
        S2 = np.asarray(ref_sigma_doubling(R, D), dtype=float)
        assert np.allclose(S1, S2, rtol=1e-8, atol=1e-10 * np.abs(S2).max())
        # residual of Eq. 13
        assert np.abs(S1 - R @ S1 @ R.T - D).max() < 1e-9 * np.abs(S1).max()


# ----------------------------------------------------------------------------------
# 1. predictive_information, entropies
# ----------------------------------------------------------------------------------


def test_known_reference_values():
    # notes: AR(1) a = 0.9 and R = 0.9 U(pi/6), D = 0.01 I
    for k, v in zip((1, 2, 3), (0.830366, 0.533702, 0.379047), strict=True):
        assert abs(ref_pi(np.array([[0.9]]), np.eye(1), k) - v) < 1e-6
        assert abs(pictl.predictive_information([[0.9]], [[1.0]], k) - v) < 1e-6
    U = np.array([[np.cos(np.pi / 6), -np.sin(np.pi / 6)], [np.sin(np.pi / 6), np.cos(np.pi / 6)]])
    for k, v in zip((1, 2, 3), (1.660731, 1.067404, 0.758093), strict=True):
        assert abs(ref_pi(0.9 * U, 0.01 * np.eye(2), k) - v) < 1e-6
        assert abs(pictl.predictive_information(0.9 * U, 0.01 * np.eye(2), k) - v) < 1e-6
    # erratum counterexample (non-normal R)
    R = np.array([[0.5, 0.8], [0.0, 0.3]])
    assert abs(ref_pi(R, np.eye(2)) - 0.508176) < 1e-6
    assert abs(pictl.predictive_information(R, np.eye(2)) - 0.508176) < 1e-6


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
@pytest.mark.parametrize("rho", [0.3, 0.9, 0.99, 0.999])
def test_pi_random_loops(n, rho):
    rng = np.random.default_rng(1000 * n + int(rho * 1000))
    worst = 0.0
    for nonnormal in (0.0, 2.0):
        for _ in range(3):
            R = rand_stable(rng, n, rho, nonnormal=nonnormal)
            D = rand_spd(rng, n, -1.5, 1.5)
            for tau in range(1, 6):
                ref = ref_pi(R, D, tau)
                got = pictl.predictive_information(R, D, tau)
                err = abs(got - ref) / max(1.0, abs(ref))
                worst = max(worst, err)
                assert err < 1e-8, (n, rho, nonnormal, tau, got, ref)
            # Eq. 36 strictly decreases with tau
            vals = [ref_pi(R, D, t) for t in range(1, 6)]
            assert all(a > b for a, b in itertools.pairwise(vals))


def test_pi_invariant_under_regular_transform():
    rng = np.random.default_rng(3)
    for n in (2, 3, 4):
        R = rand_stable(rng, n, 0.9, nonnormal=1.0)
        D = rand_spd(rng, n)
        Q = rng.standard_normal((n, n)) + 2 * np.eye(n)
        Qi = np.linalg.inv(Q)
        for tau in (1, 3):
            a = pictl.predictive_information(R, D, tau)
            b = pictl.predictive_information(Q @ R @ Qi, Q @ D @ Q.T, tau)
            assert abs(a - b) < 1e-8 * max(1, abs(a))
            assert abs(a - ref_pi(R, D, tau)) < 1e-8 * max(1, abs(a))


@pytest.mark.parametrize("tau", [1, 2, 3, 4, 5])
def test_pi_2x2_stacks(tau):
    rng = np.random.default_rng(50 + tau)
    N = 120
    Rs = np.empty((N, 2, 2))
    Ds = np.empty((N, 2, 2))
    rhos = rng.choice([0.1, 0.5, 0.9, 0.99, 0.999], size=N)
    for i in range(N):
        Rs[i] = rand_stable(rng, 2, rhos[i], nonnormal=2.0 * (i % 2))
        Ds[i] = rand_spd(rng, 2, -1.5, 1.5)
    ref = np.array([ref_pi(Rs[i], Ds[i], tau) for i in range(N)])
    got = pictl.predictive_information(Rs, Ds, tau)  # per-entry D
    assert got.shape == (N,)
    assert np.max(np.abs(got - ref) / np.maximum(1, np.abs(ref))) < 1e-8
    # one shared D broadcast against the stack, and a (3, 40) batch shape
    D0 = Ds[0]
    ref0 = np.array([ref_pi(Rs[i], D0, tau) for i in range(N)])
    got0 = pictl.predictive_information(Rs.reshape(3, 40, 2, 2), D0, tau)
    assert got0.shape == (3, 40)
    assert np.max(np.abs(got0.reshape(-1) - ref0) / np.maximum(1, np.abs(ref0))) < 1e-8
    # single-matrix fast path
    for i in range(5):
        assert abs(pictl.predictive_information(Rs[i], Ds[i], tau) - ref[i]) < 1e-8 * max(1, abs(ref[i]))


def test_pi_1x1_stack_and_nan():
    r = np.array([0.0, 0.3, -0.7, 0.99, 0.999, 1.2])
    D = np.array([[2.5]])
    got = pictl.predictive_information(r.reshape(-1, 1, 1), D, 2, on_unstable="nan")
    for i, ri in enumerate(r[:-1]):
        assert abs(got[i] - ref_pi(np.array([[ri]]), D, 2)) < 1e-10
    assert np.isnan(got[-1])
    # 2x2 stack with an unstable entry
    Rs = np.stack([0.5 * np.eye(2), 1.01 * np.eye(2)])
    g2 = pictl.predictive_information(Rs, np.eye(2), on_unstable="nan")
    assert abs(g2[0] - ref_pi(0.5 * np.eye(2), np.eye(2))) < 1e-12 and np.isnan(g2[1])
    with pytest.raises(pictl.UnstableLoopError):
        pictl.predictive_information(1.01 * np.eye(3), np.eye(3))


def test_entropy_constants():
    rng = np.random.default_rng(11)
    for n in (1, 2, 3, 5):
        R = rand_stable(rng, n, 0.9, nonnormal=1.0)
        D = rand_spd(rng, n)
        S = ref_sigma(R, D)
        c = 0.5 * n * np.log(2 * np.pi * np.e)
        assert abs(pictl.state_entropy(S) - (0.5 * ref_logdet(S) + c)) < 1e-10
        for tau in (1, 2, 4):
            Om = ref_cond_cov(R, D, tau)
            assert abs(pictl.conditional_entropy(R, D, tau) - (0.5 * ref_logdet(Om) + c)) < 1e-9
            # I = H(S) - H(S'|S)
            assert abs(pictl.state_entropy(S) - pictl.conditional_entropy(R, D, tau) - ref_pi(R, D, tau)) < 1e-8
    assert abs(pictl.state_entropy(np.eye(1)) - 1.4189385332046727) < 1e-14


# ----------------------------------------------------------------------------------
# 2. Exact gradients vs own central differences of own objective
# ----------------------------------------------------------------------------------

OBJECTIVES = [
    ("PI1", PI(), [(1.0, ("pi", 1))]),
    ("PI2", PI(2), [(1.0, ("pi", 2))]),
    ("PI3", PI(3), [(1.0, ("pi", 3))]),
    ("State", StatePower(), [(1.0, "state")]),
    ("Motor", MotorPower(), [(1.0, "motor")]),
    ("Decay", WeightDecay(), [(1.0, "decay")]),
    (
        "combo",
        PI() - 0.3 * StatePower() - 0.7 * MotorPower() + 0.2 * WeightDecay(),
        [(1.0, ("pi", 1)), (-0.3, "state"), (-0.7, "motor"), (0.2, "decay")],
    ),
    (
        "combo_tau",
        2.0 * PI(3) - 0.5 * PI() - 0.1 * StatePower() - 0.05 * MotorPower(),
        [(2.0, ("pi", 3)), (-0.5, ("pi", 1)), (-0.1, "state"), (-0.05, "motor")],
    ),
]


@pytest.mark.parametrize("name,obj,terms", OBJECTIVES, ids=[o[0] for o in OBJECTIVES])
def test_gradients_vs_finite_differences(name, obj, terms):
    rng = np.random.default_rng(sum(map(ord, name)))
    worst = 0.0
    for n, m in ((2, 1), (3, 1), (4, 2), (5, 3)):
        T, V, Sr, Sk = random_loop(rng, n, m, rho_T=0.85, motor=True)
        loop = pictl.LinearLoop(T, V, Sr, Sk)
        C = stabilising_C(rng, T, V, scale=0.4, margin=0.97)
        val = obj.value(loop, C)
        assert abs(val - ref_objective(T, V, Sr, Sk, C, terms)) < 1e-9 * max(1, abs(val))
        g = obj.gradient(loop, C)
        v2, g2 = obj.value_and_gradient(loop, C)
        assert v2 == pytest.approx(val, abs=1e-12) and np.allclose(g, g2, atol=1e-12)
        gref = fd_grad(lambda X, T=T, V=V, Sr=Sr, Sk=Sk: ref_objective(T, V, Sr, Sk, X, terms), C, h=1e-4)
        err = np.max(np.abs(g - gref)) / max(1.0, np.max(np.abs(gref)))
        worst = max(worst, err)
        assert err < 1e-7, (name, n, m, g, gref)


def test_gradient_near_boundary_nonnormal():
    # under-actuated, closed loop close to the stability boundary
    rng = np.random.default_rng(5)
    n, m = 4, 2
    T, V, Sr, Sk = random_loop(rng, n, m, rho_T=0.97, motor=True)
    loop = pictl.LinearLoop(T, V, Sr, Sk)
    C = stabilising_C(rng, T, V, scale=0.05, margin=0.99)
    for obj, terms in ((PI(2) - 0.01 * StatePower(), [(1.0, ("pi", 2)), (-0.01, "state")]),):
        g = obj.gradient(loop, C)
        gref = fd_grad(lambda X, terms=terms: ref_objective(T, V, Sr, Sk, X, terms), C, h=1e-6)
        assert np.max(np.abs(g - gref)) / max(1.0, np.max(np.abs(gref))) < 1e-6


def test_parameter_gradient_rotation():
    rng = np.random.default_rng(21)
    T = rand_stable(rng, 2, 0.5)
    V = rng.standard_normal((2, 2))
    V = 0.6 * V / np.linalg.norm(V, 2)
    Sr = rand_spd(rng, 2)
    Sk = rand_spd(rng, 2, -1, 0)
    loop = pictl.LinearLoop(T, V, Sr, Sk)
    rot = pictl.Rotation()
    terms = [(1.0, ("pi", 2)), (-0.2, "state"), (-0.1, "motor")]
    obj = PI(2) - 0.2 * StatePower() - 0.1 * MotorPower()

    def f(theta):
        c, phi = theta
        C = c * np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
        return ref_objective(T, V, Sr, Sk, C, terms)

    for theta in ([0.4, 0.3], [0.7, -2.0], [0.2, 2.9]):
        theta = np.array(theta)
        val, g = obj.parameter_gradient(loop, rot, theta)
        assert abs(val - f(theta)) < 1e-10 * max(1, abs(val))
        gref = fd_grad(f, theta, h=1e-4)
        assert np.max(np.abs(g - gref)) < 1e-8 * max(1, np.max(np.abs(gref)))


# ----------------------------------------------------------------------------------
# 3./4. Solvers vs own multistart
# ----------------------------------------------------------------------------------


def multistart(T, V, Sr, Sk, terms, starts, seed, budget=None):
    """Own multistart: L-BFGS-B (or SLSQP for a state-power budget) with FD gradients."""
    rng = np.random.default_rng(seed)
    m, n = V.shape[1], T.shape[0]

    def negf(x):
        v = ref_objective(T, V, Sr, Sk, x.reshape(m, n), terms)
        return 1e6 if not np.isfinite(v) else -v

    def slack(x):
        R = T + V @ x.reshape(m, n)
        if spec_rad(R) >= 1:
            return -1e6
        return budget - np.trace(ref_sigma(R, V @ Sk @ V.T + Sr))

    best, vals = -np.inf, []
    with one_blas_thread():
        for k in range(starts):
            v = _one_start(rng, k, T, V, Sr, Sk, negf, slack, budget, m, n)
            if v is not None:
                vals.append(v)
                best = max(best, v)
    return best, vals


def _one_start(rng, k, T, V, Sr, Sk, negf, slack, budget, m, n):
    """One local run of :func:`multistart`; None for an infeasible end point."""
    x0 = stabilising_C(rng, T, V, scale=0.2 + 0.5 * (k % 3), margin=0.9).reshape(-1)
    if budget is None:
        res = sopt.minimize(negf, x0, method="L-BFGS-B", options={"maxiter": 500, "ftol": 1e-13, "gtol": 1e-9})
        return -negf(res.x)
    cons = {"type": "ineq", "fun": slack}
    res = sopt.minimize(negf, x0, method="SLSQP", constraints=[cons], options={"maxiter": 300, "ftol": 1e-12})
    R = T + V @ res.x.reshape(m, n)
    if spec_rad(R) >= 1 or np.trace(ref_sigma(R, V @ Sk @ V.T + Sr)) > budget * (1 + 1e-9):
        return None
    return -negf(res.x)


SOLVER_CASES = [((2, 1), 0.1), ((3, 2), 0.2), ((4, 1), 0.1), ((5, 2), 0.05)]


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("nm,lam", SOLVER_CASES, ids=[f"{a}x{b}" for (a, b), _ in SOLVER_CASES])
def test_cvxpy_global_optimum_vs_multistart(nm, lam, seed):
    solvers = pytest.importorskip("solvers")
    pytest.importorskip("cvxpy")
    n, m = nm
    rng = np.random.default_rng(100 * n + m + 7919 * seed)
    T, V, Sr, Sk = random_loop(rng, n, m, rho_T=0.8)
    loop = pictl.LinearLoop(T, V, Sr)
    K = PI() - lam * StatePower()
    terms = [(1.0, ("pi", 1)), (-lam, "state")]
    res = solvers.maximize(loop, K, "cvxpy")
    assert res.status.value == "optimal", res.message
    assert spec_rad(T + V @ res.C) < 1
    ref_at_C = ref_objective(T, V, Sr, Sk, res.C, terms)
    assert abs(res.value - K.value(loop, res.C)) < 1e-9
    assert abs(res.value - ref_at_C) < 1e-8 * max(1, abs(ref_at_C))
    best, _ = multistart(T, V, Sr, Sk, terms, starts=20, seed=n * m + seed)
    assert best <= res.value + 1e-6, (best, res.value)
    # and the multistart does reach it (the optimum is not a loose point)
    assert best >= res.value - 1e-4
    # casadi (exact local optima) agrees
    pytest.importorskip("casadi")
    rc = solvers.maximize(loop, K, "casadi", starts=8)
    assert rc.ok, rc.message
    assert abs(rc.value - res.value) < 1e-5, (rc.value, res.value)
    assert abs(rc.value - ref_objective(T, V, Sr, Sk, rc.C, terms)) < 1e-8 * max(1, abs(rc.value))


@pytest.mark.parametrize("nm,factor", [((3, 1), 1.5), ((4, 2), 2.0)])
def test_cvxpy_state_budget(nm, factor):
    solvers = pytest.importorskip("solvers")
    pytest.importorskip("cvxpy")
    n, m = nm
    rng = np.random.default_rng(7 + n)
    T, V, Sr, Sk = random_loop(rng, n, m, rho_T=0.7)
    loop = pictl.LinearLoop(T, V, Sr)
    P = factor * np.trace(ref_sigma(T, Sr))  # C = 0 strictly feasible
    res = solvers.maximize(loop, PI(), "cvxpy", constraints=[StatePower() <= P])
    assert res.status.value == "optimal", res.message
    R = T + V @ res.C
    trS = np.trace(ref_sigma(R, Sr))
    assert trS <= P * (1 + 1e-7), trS
    assert abs(res.value - ref_pi(R, Sr)) < 1e-8
    best, vals = multistart(T, V, Sr, Sk, [(1.0, ("pi", 1))], starts=10, seed=3, budget=P)
    assert vals, "no feasible multistart end point"
    assert best <= res.value + 1e-6, (best, res.value)
    assert best >= res.value - 1e-3


@pytest.mark.parametrize("nm,mu", [((2, 1), 0.2), ((3, 2), 0.1), ((4, 1), 0.3)])
def test_motor_power_bound_vs_multistart(nm, mu):
    solvers = pytest.importorskip("solvers")
    pytest.importorskip("cvxpy")
    n, m = nm
    rng = np.random.default_rng(300 + 10 * n + m)
    T, V, Sr, Sk = random_loop(rng, n, m, rho_T=0.8, motor=True)
    loop = pictl.LinearLoop(T, V, Sr, Sk)
    K = PI() - mu * MotorPower()
    terms = [(1.0, ("pi", 1)), (-mu, "motor")]
    res = solvers.maximize(loop, K, "cvxpy")
    assert res.ok, res.message
    assert res.bound is not None
    ref_at_C = ref_objective(T, V, Sr, Sk, res.C, terms)
    assert abs(res.value - ref_at_C) < 1e-8 * max(1, abs(ref_at_C))
    # the relaxation bound sits below the attained value by solver tolerance only (seen: 3e-8)
    assert res.bound >= res.value - 1e-6
    best, vals = multistart(T, V, Sr, Sk, terms, starts=20, seed=n + m)
    assert max(vals) <= res.bound + 1e-6, (max(vals), res.bound)
    if res.status.value == "optimal":
        assert best <= res.value + 1e-6


# ----------------------------------------------------------------------------------
# 5. Learning: Eq. 29 fixed point and the PI estimator
# ----------------------------------------------------------------------------------


def test_eq29_fixed_point_isotropic():
    n, eps, lam, sigma2 = 3, 0.01, 0.002, 0.5
    rng = np.random.default_rng(29)
    T = rand_stable(rng, n, 0.3)
    loop = pictl.LinearLoop(T, np.eye(n), sigma2 * np.eye(n))
    rule = pictl.learning.eq29(eps=eps, lam=lam)
    fp = pictl.learning.find_fixed_point(rule, loop, 0.1 * rng.standard_normal((n, n)))
    assert fp.converged, fp.reason
    R = T + fp.C
    gamma = 1 - lam / eps
    assert np.abs(R @ R.T - gamma * np.eye(n)).max() < 1e-8
    expected = 0.5 * n * np.log(eps / lam)
    assert abs(ref_pi(R, sigma2 * np.eye(n)) - expected) < 1e-8
    assert abs(pictl.cases.isotropic_fixed_point_pi(n, eps, lam) - expected) < 1e-12
    assert abs(pictl.predictive_information(R, sigma2 * np.eye(n)) - expected) < 1e-8


def simulate_var1(rng, R, D, N, K, burn=500):
    """``K`` independent runs of ``s' = R s + xi``, ``xi ~ N(0, D)``; shape (N, K, n)."""
    n = R.shape[0]
    L = np.linalg.cholesky(D)
    s = np.zeros((N + burn, K, n))
    xi = rng.standard_normal((N + burn, K, n)) @ L.T
    Rt = R.T
    for t in range(1, N + burn):
        s[t] = s[t - 1] @ Rt + xi[t]
    return s[burn:]


@pytest.mark.parametrize("n,tau", [(1, 1), (2, 1), (2, 3), (3, 2)])
def test_estimate_pi_on_own_simulation(n, tau):
    rng = np.random.default_rng(400 + 10 * n + tau)
    R = rand_stable(rng, n, 0.8, nonnormal=0.8)
    D = rand_spd(rng, n, -0.5, 0.5)
    ref = ref_pi(R, D, tau)
    K = 20
    s = simulate_var1(rng, R, D, 20000, K)
    covered, z = 0, []
    for k in range(K):
        est = pictl.learning.estimate_pi(s[:, k, :] if n > 1 else s[:, k, 0], tau)
        covered += est.contains(ref)
        z.append((est.bias_corrected - ref) / est.std_error)
        assert est.ci_high - est.ci_low < 0.15  # informative interval
    z = np.array(z)
    # 95% intervals: at least 16 of 20 cover (P(fail) < 2% if calibrated); z roughly N(0, 1)
    assert covered >= 16, (covered, z)
    assert abs(z.mean()) < 3.0 / np.sqrt(K) + 0.2
    assert 0.5 < z.std() < 1.6
    # all K runs pooled (the (N, K, n) input): one estimate, K times the data
    pooled = pictl.learning.estimate_pi(s, tau)
    assert abs(pooled.bias_corrected - ref) < 3.5 * pooled.std_error, (pooled, ref)
    assert pooled.n_samples == K * (s.shape[0] - tau)
    # se shrinks like 1/sqrt(K) against the last single run's se
    assert 0.6 < pooled.std_error * np.sqrt(K) / est.std_error < 1.6


# ----------------------------------------------------------------------------------
# 6. Case studies: closed forms
# ----------------------------------------------------------------------------------


def U(phi):
    return np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])


def Mmc(w):
    return np.array([[1.0, w], [-w, 1.0 - w * w]])


def test_random_world_det_sigma_and_pi():
    worst = 0.0
    for c in (0.0, 0.3, 0.8, 0.99):
        for phi in np.linspace(-np.pi, np.pi, 13):
            for m in (-0.7, 0.0, 0.5, 0.95):
                for sigma in (1.0, 0.3):
                    D = sigma**2 * np.diag([1 - m, 1 + m])
                    S = ref_sigma(c * U(phi), D)
                    ref = np.linalg.det(S)
                    got = pictl.cases.random_world_det_sigma(c, phi, m, sigma)
                    err = abs(got - ref) / abs(ref)
                    worst = max(worst, err)
                    assert err < 1e-9, (c, phi, m, sigma, got, ref)
                rp = pictl.cases.random_world_pi(c, phi, m)
                assert abs(rp.total - ref_pi(c * U(phi), np.diag([1 - m, 1 + m]))) < 1e-9


def test_resonance_pi():
    for c, phi, w, om in [(0.3, 0.2, 0.4, 0.5), (0.5, -1.0, 0.3, 2.0), (0.6, 0.7, 0.35, 0.7), (0.1, 3.0, 0.8, -0.5)]:
        R = c * U(phi) + w * U(om)
        ref = ref_pi(R, np.eye(2))
        assert abs(pictl.cases.resonance_pi(c, phi, w, om) - ref) < 1e-10
        mu = np.linalg.eigvalsh(R @ R.T)
        assert abs(pictl.cases.resonance_mu(c, phi, w, om) - mu[0]) < 1e-12


def test_magic_circle_optimum_own_grid():
    c, w, om = 0.2, 0.1, 0.5
    phis = np.linspace(-np.pi, np.pi, 4001)
    vals = np.array([ref_pi(c * U(p) + w * Mmc(om), np.eye(2)) for p in phis])
    k = int(np.argmax(vals))
    # own golden-section refinement
    a, b = phis[k - 1], phis[k + 1]
    g = (np.sqrt(5) - 1) / 2
    for _ in range(80):
        x1, x2 = b - g * (b - a), a + g * (b - a)
        if ref_pi(c * U(x1) + w * Mmc(om), np.eye(2)) > ref_pi(c * U(x2) + w * Mmc(om), np.eye(2)):
            b = x2
        else:
            a = x1
    phi_ref = 0.5 * (a + b)
    opt = pictl.cases.magic_circle_optimum(om, c, w)
    assert abs(opt.phi_star - phi_ref) < 1e-6, (opt.phi_star, phi_ref)
    assert round(phi_ref, 2) == -0.52
    assert abs(opt.pi_star - ref_pi(c * U(phi_ref) + w * Mmc(om), np.eye(2))) < 1e-10
    # eigenvalues of P = R / sqrt(det R): 0.87 +- 0.49 i
    R = c * U(phi_ref) + w * Mmc(om)
    ev = np.linalg.eigvals(R / np.sqrt(np.linalg.det(R)))
    ev = ev[np.argmax(ev.imag)]
    assert abs(opt.eig_P[0] - ev.real) < 1e-6 and abs(opt.eig_P[1] - abs(ev.imag)) < 1e-6
    assert round(ev.real, 2) == 0.87 and round(abs(ev.imag), 2) == 0.49
    # landscape
    got = pictl.cases.magic_circle_pi(phis[::50], c, w, om)
    assert np.max(np.abs(got - vals[::50])) < 1e-10


def test_readme_example_value_by_own_multistart():
    # README: T, V below, D = I, K = PI - 0.1 StatePower: "optimal 0.22154 0.22154"
    T = np.array([[0.0, 0.3, 0.0], [0.0, 0.0, 0.3], [0.2, 0.0, 0.0]])
    V = np.array([[1.0], [0.0], [0.0]])
    terms = [(1.0, ("pi", 1)), (-0.1, "state")]
    best, _ = multistart(T, V, np.eye(3), np.zeros((1, 1)), terms, starts=6, seed=0)
    assert round(best, 5) == 0.22154
