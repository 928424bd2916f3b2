"""The second-order route over C (solvers._newton_cg): same optima as L-BFGS-B, stable iterates, typed errors."""

from __future__ import annotations

import pickle
from collections.abc import Callable

import numpy as np
import pytest
import scipy.linalg as sla

import pictl
import solvers
from solvers._local import local_optimum
from solvers._newton_cg import (
    RHO_KRON,
    KroneckerSumPreconditioner,
    Preconditioner,
    newton_cg,
    preconditioner,
    preferred_method,
)
from solvers.convex.certificate import certify
from solvers.convex.local_dual import certified_optimum

CASES = [
    ((12, 2, 5), pictl.PI() - 0.1 * pictl.StatePower(), 1.1865186396465),
    ((12, 2, 5), pictl.PI(2) - 0.2 * pictl.StatePower() - 0.1 * pictl.MotorPower(), -5.0287639750007),
    ((10, 4, 1), pictl.PI(3) - 0.3 * pictl.StatePower() - 0.05 * pictl.WeightDecay(), -7.1304438891026),
    ((10, 4, 1), pictl.PI() - 0.1 * pictl.StatePower(), 1.7499207769017),
    ((12, 2, 5), pictl.PI() - 0.1 * pictl.StatePower() - 0.1 * pictl.MotorPower(), 1.1193066943226),
    ((10, 1, 7), pictl.PI() - 0.1 * pictl.StatePower(), 1.2148546612256),  # one actuator
    ((6, 6, 7), pictl.PI() - 0.1 * pictl.StatePower(), 1.7652789409697),  # as many actuators as states
]


@pytest.mark.parametrize("method", ["newton-cg", "lbfgs+newton-cg"])
@pytest.mark.parametrize(("shape", "K", "expected"), CASES,
                         ids=lambda x: repr(x) if isinstance(x, pictl.Objective) else None)
def test_reaches_the_lbfgs_optimum(shape: tuple[int, int, int], K: pictl.Objective, expected: float,
                                   method: str) -> None:
    n, m, seed = shape
    loop = pictl.random_loop(n, m, seed=seed, spectral_radius=0.8)
    out = local_optimum(loop, K, method=method, gtol=1e-9)
    ref = local_optimum(loop, K, method="lbfgs", gtol=1e-10)
    assert out.converged, out.message
    assert out.value == pytest.approx(expected, rel=1e-6)
    assert out.value >= ref.value - 1e-9 * (1.0 + abs(ref.value))
    assert out.grad_norm <= 1e-7
    assert pictl.spectral_radius(loop.closed_loop(out.C)) < 1.0


def test_certified_values_agree_with_the_lifted_route() -> None:
    loop = pictl.random_loop(12, 2, seed=5, spectral_radius=0.8)
    K = pictl.PI() - 0.1 * pictl.StatePower()
    out = certified_optimum(loop, K)
    lifted = solvers.maximize(loop, K, "cvxpy", method="newton")
    assert out.status is solvers.Status.OPTIMAL and out.local is not None
    assert out.local.message.startswith("trust-region Newton-CG")
    assert out.value == pytest.approx(lifted.value, rel=1e-8)
    assert out.value == pytest.approx(1.1865186396465, rel=1e-6)


def test_iterates_stay_stable_from_near_the_boundary() -> None:
    # a weak penalty puts the optimum at spectral radius 0.98 (from a start at 0.85): trial steps out of
    # the stable region are rejected, never taken
    loop = pictl.random_loop(8, 2, seed=9, spectral_radius=0.8)
    C0 = local_optimum(loop, pictl.PI() - 0.1 * pictl.StatePower()).C
    K = pictl.PI() - 0.001 * pictl.StatePower()
    out = newton_cg(loop, K, C0, gtol=1e-8)
    assert out.converged, out.message
    assert 0.97 < pictl.spectral_radius(loop.closed_loop(out.C)) < 1.0
    ref = local_optimum(loop, K, method="lbfgs", gtol=1e-10)
    assert out.value >= ref.value - 1e-7 * (1.0 + abs(ref.value))


def test_a_warm_start_takes_newtons_own_first_step() -> None:
    """From the optimum of a nearby world the first step is the Newton step, not a gradient-sized one.

    The previous rule (a first radius proportional to the gradient's length) spent 6 iterations
    here; its cold solve stopped after 36 without converging (a Newton step at the rounding floor
    rejected, then the radius collapsed). The value is the cold solve's either way.
    """
    loop = pictl.random_loop(20, 2, seed=3, spectral_radius=0.8)
    K = pictl.PI() - 0.2 * pictl.StatePower()
    C0 = np.asarray(pictl.stabilizing_controller(loop))
    first = newton_cg(loop, K, C0, gtol=1e-9)
    moved = pictl.LinearLoop(loop.T * 1.01, loop.V, loop.noise_covariance)
    warm = newton_cg(moved, K, first.C, gtol=1e-9)
    cold = newton_cg(moved, K, C0, gtol=1e-9)
    assert first.converged and warm.converged and cold.converged
    assert warm.iterations <= 5 and first.iterations <= 20
    assert warm.value == pytest.approx(cold.value, rel=1e-12)


def test_bad_starts_and_arguments_get_typed_errors() -> None:
    loop = pictl.random_loop(5, 2, seed=3, spectral_radius=0.7)
    K = pictl.PI() - 0.1 * pictl.StatePower()
    with pytest.raises(pictl.InvalidParameterError, match="C0"):
        local_optimum(loop, K, method="newton-cg", C0=np.full((2, 5), 50.0))
    with pytest.raises(pictl.ShapeError):
        local_optimum(loop, K, method="newton-cg", C0=np.zeros((5, 2)))
    with pytest.raises(pictl.InvalidParameterError, match="budgets"):
        local_optimum(loop, K, (pictl.StatePower() <= 10.0,), method="newton-cg")
    with pytest.raises(pictl.InvalidParameterError, match="takes no budgets"):
        local_optimum(loop, K, (pictl.StatePower() <= 10.0,), method="lbfgs+newton-cg")
    with pytest.raises(pictl.InvalidParameterError, match="entries of C"):
        local_optimum(loop, K, method="lbfgs+newton-cg", parameterization=pictl.FullMatrix(2, 5), theta0=np.zeros(10))
    with pytest.raises(pictl.InvalidParameterError, match="parameterization"):
        local_optimum(loop, K, method="newton-cg", parameterization=pictl.FullMatrix(2, 5), theta0=np.zeros(10))
    with pytest.raises(pictl.UnstableLoopError):
        newton_cg(loop, K, np.full((2, 5), 50.0))


def test_the_faster_route_is_chosen_by_the_objective() -> None:
    assert preferred_method(pictl.PI() - 0.1 * pictl.StatePower() - 0.2 * pictl.MotorPower()) == "newton-cg"
    assert preferred_method(pictl.PI(2) - 0.1 * pictl.StatePower()) == "lbfgs+newton-cg"
    loop = pictl.random_loop(12, 2, seed=5, spectral_radius=0.8)
    out = certified_optimum(loop, pictl.PI(2) - 0.1 * pictl.StatePower())  # local only: not certifiable
    assert out.local is not None and out.local.message.startswith("L-BFGS-B")


def test_stalls_at_the_stability_boundary_and_hands_over() -> None:
    """A tiny state-power penalty puts the optimum where the Lyapunov solves lose their accuracy."""
    loop = pictl.random_loop(8, 1, seed=0, spectral_radius=0.8)
    K = pictl.PI() - 1e-8 * pictl.StatePower()
    out = newton_cg(loop, K, np.zeros((1, 8)), gtol=1e-6)
    assert not out.converged
    assert "stalled at the stability boundary" in out.message
    assert out.iterations < 100
    cert = certified_optimum(loop, K)
    assert cert.rounds == 1 and cert.status is solvers.Status.FAILED  # no polish rounds on a stalled run


def _dense(op: Callable[[np.ndarray], np.ndarray], m: int, n: int) -> np.ndarray:
    """The matrix of a linear map on (m, n) arrays, row-major vec."""
    return np.array([np.ravel(op(e.reshape(m, n))) for e in np.eye(m * n)]).T


MOTOR = pictl.PI() - 0.1 * pictl.StatePower() - 0.1 * pictl.MotorPower()


def test_the_kronecker_preconditioner_is_its_two_term_operator() -> None:
    """``M = 2 (mu I - V^T G V) (x) Sigma + w V^T Sigma^-1 V (x) Sigma R^T Sigma^-1 R Sigma``, from scratch."""
    loop = pictl.random_loop(12, 2, seed=5, spectral_radius=0.8)
    C = local_optimum(loop, MOTOR, method="lbfgs", gtol=1e-10).C
    ev = pictl.LoopEvaluation(loop, C)
    prec = preconditioner(MOTOR, pictl.HessianAtPoint(MOTOR, ev))
    assert isinstance(prec, KroneckerSumPreconditioner)
    S, R, V = ev.Sigma, loop.closed_loop(C), loop.V
    Si = np.linalg.inv(S)
    G = sla.solve_discrete_lyapunov(R.T, 0.5 * Si - 0.1 * np.eye(12) - 0.1 * C.T @ C)  # G = R^T G R + Sigma_bar
    A1 = 2.0 * (0.1 * np.eye(2) - V.T @ G @ V)
    assert np.linalg.eigvalsh(np.linalg.solve(V.T @ Si @ V, A1)).min() > 0  # no eigenvalue floored here
    expected = np.kron(A1, S) + np.kron(V.T @ Si @ V, S @ R.T @ Si @ R @ S)
    M = _dense(prec.apply, 2, 12)
    assert np.allclose(M, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
    assert np.allclose(_dense(prec.solve, 2, 12) @ M, np.eye(24), atol=1e-9)


def test_the_kronecker_preconditioner_conditions_the_hessian() -> None:
    """At an optimum with motor power: cond(M^-1 H) 146.6 against 427.1 with the state-power preconditioner."""
    loop = pictl.random_loop(12, 2, seed=5, spectral_radius=0.8)
    C = local_optimum(loop, MOTOR, method="lbfgs", gtol=1e-10).C
    ev = pictl.LoopEvaluation(loop, C)
    hess = pictl.HessianAtPoint(MOTOR, ev)
    H = -_dense(hess.product, 2, 12)
    H = 0.5 * (H + H.T)
    conds = []
    for prec in (preconditioner(MOTOR, hess), Preconditioner(ev)):
        M = _dense(prec.apply, 2, 12)
        w = sla.eigh(H, 0.5 * (M + M.T), eigvals_only=True)
        conds.append(w[-1] / w[0])
    assert conds == pytest.approx([146.58144809578, 427.14860165062], rel=1e-5)
    # weight decay and multi-step PI keep the state-power preconditioner
    assert isinstance(preconditioner(MOTOR - 0.1 * pictl.WeightDecay(), hess), Preconditioner)
    assert isinstance(preconditioner(pictl.PI(2) - 0.1 * pictl.StatePower(), hess), Preconditioner)


@pytest.mark.parametrize(("eps", "K", "expected"), [
    (0.0, pictl.PI() - 0.1 * pictl.StatePower(), 0.60595614244809),
    (0.0, MOTOR, 0.53202407734033),
    (1e-4, pictl.PI() - 0.1 * pictl.StatePower(), 0.74818164651990),
    (1e-4, MOTOR, 0.53201906649563),
])
def test_a_rank_deficient_v_is_solved_and_certified(eps: float, K: pictl.Objective, expected: float) -> None:
    """Two actuators that move the state alike (``eps = 0``) or nearly so: ill-conditioned m x m factors.

    Before, the Cholesky factor of ``V^T Q V`` raised an untyped ``LinAlgError`` out of
    ``certified_optimum``; now its eigenvalues are floored and the Kronecker-sum form stands aside.
    With ``eps = 1e-4`` the optimum takes long steps along the actuators' difference (PI - 0.1 SP
    gains 0.14 nats over ``eps = 0``; cvxpy's lifted program gives 0.74818164651967).
    """
    base = pictl.random_loop(8, 3, seed=3, spectral_radius=0.8)
    V = base.V.copy()
    V[:, 2] = V[:, 0] + eps * np.random.default_rng(1).standard_normal(8)
    loop = pictl.LinearLoop(base.T, V, base.noise_covariance)
    C0 = np.asarray(pictl.stabilizing_controller(loop))
    hess = pictl.HessianAtPoint(K, pictl.LoopEvaluation(loop, C0))
    assert isinstance(preconditioner(K, hess), Preconditioner)
    out = local_optimum(loop, K, method="newton-cg", gtol=1e-9)
    assert out.converged, out.message
    assert out.value == pytest.approx(expected, rel=1e-9)
    cert = certified_optimum(loop, K)
    assert cert.status is solvers.Status.OPTIMAL, cert.message
    assert cert.value == pytest.approx(expected, rel=1e-9)


def test_the_floor_stands_in_for_a1_at_a_state_power_optimum() -> None:
    """At an optimum of ``PI - lam SP`` ``V^T G R = 0``: one zero singular value of R, m = 2, so ``A1`` has rank 1.

    Its other generalised eigenvalue is floored, and that row of ``M``'s spectrum is floor + b.
    """
    loop = pictl.random_loop(12, 2, seed=5, spectral_radius=0.8)
    K = pictl.PI() - 0.1 * pictl.StatePower()
    C = local_optimum(loop, K, method="lbfgs", gtol=1e-10).C
    ev = pictl.LoopEvaluation(loop, C)
    hess = pictl.HessianAtPoint(K, ev)
    prec = preconditioner(K, hess)
    assert isinstance(prec, KroneckerSumPreconditioner)
    S, R, V = ev.Sigma, loop.closed_loop(C), loop.V
    Si = np.linalg.inv(S)
    G = sla.solve_discrete_lyapunov(R.T, 0.5 * Si - 0.1 * np.eye(12))
    A1, A2 = -2.0 * V.T @ G @ V, V.T @ Si @ V
    assert int(np.sum(np.linalg.svd(R, compute_uv=False) < 1e-6)) == 1
    a = sla.eigh(A1, A2, eigvals_only=True)
    b = sla.eigh(S @ R.T @ Si @ R @ S, S, eigvals_only=True)
    assert abs(a[0]) < 1e-8 and a[1] == pytest.approx(2.09055479e-3, rel=1e-6)
    floor = KroneckerSumPreconditioner.FLOOR * max(a[1], b[-1])
    assert np.sort(prec.d[0]) == pytest.approx(floor + np.maximum(b, 0.0), rel=1e-8)  # the floored row
    M = _dense(prec.apply, 2, 12)
    assert np.allclose(_dense(prec.solve, 2, 12) @ M, np.eye(24), atol=1e-9)


def test_near_the_stability_boundary_the_state_power_preconditioner_takes_over() -> None:
    """m = n and a weak penalty: the optimum sits at spectral radius 0.9989, beyond ``RHO_KRON``.

    The run starts on the Kronecker-sum form (C = 0, spectral radius 0.8) and ends on the
    state-power one; the trust radius is carried over in the new norm (before, it was kept as a
    number, in effect 3-20x shorter, and with one BLAS thread the run collapsed its trust region).
    """
    loop = pictl.random_loop(20, 20, seed=0, spectral_radius=0.8)
    K = pictl.PI() - 1e-3 * pictl.StatePower()
    C0 = np.asarray(pictl.stabilizing_controller(loop))
    assert isinstance(preconditioner(K, pictl.HessianAtPoint(K, pictl.LoopEvaluation(loop, C0))),
                      KroneckerSumPreconditioner)
    out = newton_cg(loop, K, C0, gtol=1e-9)
    assert out.converged, out.message
    assert out.value == pytest.approx(51.010325073687, rel=1e-8)  # cvxpy's lifted program: 51.010325073687
    hess = pictl.HessianAtPoint(K, pictl.LoopEvaluation(loop, out.C))
    assert hess.ev.lyap.spectral_radius > RHO_KRON
    assert isinstance(preconditioner(K, hess), Preconditioner)


def test_one_factorisation_serves_the_start_and_the_end() -> None:
    # the start's evaluation is reused when it is of this loop and this C0 (else ignored), and the
    # end point's is handed back so that the end check and the certificate need no factorisation
    loop = pictl.random_loop(12, 2, seed=5, spectral_radius=0.8)
    K = pictl.PI() - 0.1 * pictl.StatePower()
    C0 = np.zeros((2, 12))
    plain = newton_cg(loop, K, C0, gtol=1e-9)
    started = newton_cg(loop, K, C0, gtol=1e-9, start=pictl.LoopEvaluation(loop, C0))
    other = newton_cg(loop, K, C0, gtol=1e-9, start=pictl.LoopEvaluation(loop, C0 + 1e-3))  # not C0: ignored
    for out in (started, other):
        assert out.iterations == plain.iterations and out.products == plain.products
        np.testing.assert_array_equal(out.C, plain.C)
    ev = plain.evaluation
    assert ev is not None and ev.loop is loop
    np.testing.assert_array_equal(ev.C, plain.C)
    assert float(K.evaluate(ev)) == plain.value == pytest.approx(1.1865186396465, rel=1e-6)
    assert newton_cg(loop, K, plain.C, gtol=1e-6).evaluation is None  # ended where it started: nothing checked


def test_the_certificate_reuses_the_local_end_point() -> None:
    loop = pictl.random_loop(12, 2, seed=5, spectral_radius=0.8)
    K = pictl.PI() - 0.1 * pictl.StatePower()
    out = local_optimum(loop, K, method="newton-cg", gtol=1e-9)
    assert out.evaluation is not None
    np.testing.assert_array_equal(out.evaluation.C, out.C)
    shared = certify(loop, out.C, lam=0.1, evaluation=out.evaluation)
    fresh = certify(loop, out.C, lam=0.1)
    stale = certify(loop, out.C, lam=0.1, evaluation=pictl.LoopEvaluation(loop, 0 * out.C))
    assert shared.valid and shared.bound == fresh.bound == stale.bound
    assert shared.value == fresh.value == stale.value == pytest.approx(1.1865186396465, rel=1e-6)


def test_outcomes_pickle_without_the_factorisation() -> None:
    # the end point's evaluation is a cache (LAPACK handles do not pickle): dask and the study store
    # pickle outcomes, which keep every other field
    loop = pictl.random_loop(12, 2, seed=5, spectral_radius=0.8)
    out = local_optimum(loop, pictl.PI() - 0.1 * pictl.StatePower(), method="newton-cg", gtol=1e-9)
    assert out.evaluation is not None
    back = pickle.loads(pickle.dumps(out))
    assert back.evaluation is None
    assert back.converged and back.value == out.value == pytest.approx(1.1865186396465, rel=1e-6)
    np.testing.assert_array_equal(back.C, out.C)
    cert = certified_optimum(loop, pictl.PI() - 0.1 * pictl.StatePower())
    assert cert.local is not None and cert.local.evaluation is None  # used by the certificate, then dropped
    assert pickle.loads(pickle.dumps(cert)).value == cert.value
    newton = newton_cg(loop, pictl.PI() - 0.1 * pictl.StatePower(), np.zeros((2, 12)), gtol=1e-9)
    assert pickle.loads(pickle.dumps(newton)).evaluation is None and newton.evaluation is not None


def test_the_hybrid_route_hands_its_end_point_on() -> None:
    loop = pictl.random_loop(12, 2, seed=5, spectral_radius=0.8)
    K = pictl.PI(2) - 0.2 * pictl.StatePower() - 0.1 * pictl.MotorPower()
    out = local_optimum(loop, K, method="lbfgs+newton-cg", gtol=1e-9)
    assert out.converged, out.message
    assert out.evaluation is not None and out.evaluation.is_at(loop, out.C)
    assert out.value == pytest.approx(-5.0287639750007, rel=1e-6)
