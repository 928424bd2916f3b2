"""cvxpy backend: certified global optima of one-step PI with state-power terms, the
motor-power relaxation, statuses and bad input.

Reference problems with known optima (cvxpy's ``solver_test_helpers`` style): full
actuation in closed form, a degenerate loop in closed form, random under-actuated loops
checked against multistart local search on pictl's exact gradient.
"""

from __future__ import annotations

import json
import warnings

import clarabel as _clarabel  # noqa: F401 - the backends are required dependencies: a failed import fails the suite
import cvxpy as _cvxpy  # noqa: F401
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import minimize
from threadpoolctl import threadpool_info

import pictl
import solvers
import solvers.convex.exact
import solvers.convex.motor
import solvers.convex.outcome
from solvers import Status
from solvers._blas_threads import single_blas_thread
from solvers.convex import CONVEX, ConvexOptions  # noqa: E402
from solvers.convex.conic import STATUS_MAP  # noqa: E402
from solvers.convex.newton import NewtonOutcome, NewtonStop  # noqa: E402

KNOWN_OPTIONS = tuple(ConvexOptions.__dataclass_fields__)

UNDER_ACTUATED = [(2, 1), (3, 1), (4, 2), (5, 3), (6, 2)]


# -- helpers -----------------------------------------------------------------------------------------


def random_loop(n: int, m: int, seed: int) -> pictl.LinearLoop:
    """A random loop with anisotropic sensor noise (seeded)."""
    rng = np.random.default_rng(seed)
    T = rng.standard_normal((n, n)) * 0.9 / np.sqrt(n)
    V = rng.standard_normal((n, m))
    A = rng.standard_normal((n, n))
    D = A @ A.T / n + np.diag(rng.uniform(0.2, 1.5, n))
    return pictl.LinearLoop(T, V, D)


def lqr(loop: pictl.LinearLoop) -> np.ndarray:
    X = sla.solve_discrete_are(loop.T, loop.V, np.eye(loop.n), np.eye(loop.m))
    return -np.linalg.solve(np.eye(loop.m) + loop.V.T @ X @ loop.V, loop.V.T @ X @ loop.T)


def local_values(loop: pictl.LinearLoop, objective: pictl.Objective, starts: int, seed: int) -> list[float]:
    """Exact objective at local maxima found by L-BFGS-B on pictl's exact gradient from seeded starts."""
    rng = np.random.default_rng(seed)
    m, n = loop.m, loop.n
    C_ref = lqr(loop)

    def neg(x: np.ndarray) -> tuple[float, np.ndarray]:
        try:
            v, g = objective.value_and_gradient(loop, x.reshape(m, n))
        except pictl.PictlError:
            return 1e10, np.zeros_like(x)
        return -v, -g.ravel()

    out = []
    for _ in range(starts):
        C0 = C_ref + rng.standard_normal((m, n))
        while pictl.spectral_radius(loop.closed_loop(C0)) >= 0.95:
            C0 = C_ref + 0.5 * (C0 - C_ref)
        res = minimize(neg, C0.ravel(), jac=True, method="L-BFGS-B", options={"maxiter": 1000, "gtol": 1e-9})
        out.append(objective.value(loop, res.x.reshape(m, n)))
    return out


def check_contract(loop: pictl.LinearLoop, objective: pictl.Objective, r: solvers.Result) -> None:
    """value is the exact objective at C; R and Sigma belong to C."""
    assert r.backend == "cvxpy"
    assert r.C is not None and r.C.shape == (loop.m, loop.n)
    assert r.value == pytest.approx(objective.value(loop, r.C), abs=1e-12)
    np.testing.assert_allclose(r.R, loop.T + loop.V @ r.C, atol=1e-12)
    np.testing.assert_allclose(
        r.Sigma, r.R @ r.Sigma @ r.R.T + loop.noise_covariance, atol=1e-8 * np.abs(r.Sigma).max()
    )
    assert r.solve_time > 0 and isinstance(r.iterations, int)
    json.dumps(r.to_dict())


# -- reference problems ---------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [2, 4])
@pytest.mark.parametrize("lam", [0.1, 2.0])
def test_full_actuation_closed_form(n: int, lam: float) -> None:
    # V = I, D = s2 I: the only constraint is Sigma >= s2 I, and the objective separates over the
    # eigenvalues of Sigma: sum_i (1/2 ln x_i - lam x_i), maximal at x = max(1/(2 lam), s2).
    # So Sigma* = max(1/(2 lam), s2) I and K* = (n/2) ln(Sigma*/s2) - lam n Sigma*.
    # lam = 0.1: interior (Sigma* = 5 I); lam = 2: the PSD constraint is active (Sigma* = D, R = 0).
    s2 = 0.49
    rng = np.random.default_rng(n)
    loop = pictl.LinearLoop(0.4 * rng.standard_normal((n, n)), np.eye(n), s2 * np.eye(n))
    x = max(1.0 / (2.0 * lam), s2)
    expected = 0.5 * n * np.log(x / s2) - lam * n * x
    obj = pictl.PI() - lam * pictl.StatePower()
    r = solvers.maximize(loop, obj, "cvxpy")
    assert r.status is Status.OPTIMAL, r.message
    assert r.value == pytest.approx(expected, abs=1e-6)
    assert r.bound == pytest.approx(expected, abs=1e-6)
    np.testing.assert_allclose(r.Sigma, x * np.eye(n), atol=1e-5)
    check_contract(loop, obj, r)
    assert "verified" in r.message


def test_degenerate_loop_without_interior_falls_back_to_conic() -> None:
    # T = 0, V = e1, D = I: the second row of R is 0, so Sigma - D = R Sigma R^T is singular for
    # every C (no interior point for the barrier method). Sigma = diag(x, 1) with x - 1 = a^T Sigma a,
    # so K = 1/2 ln x - lam (x + 1), maximal at x = 1/(2 lam) = 5: K* = 1/2 ln 5 - 0.6.
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.array([[1.0], [0.0]]), np.eye(2))
    obj = pictl.PI() - 0.1 * pictl.StatePower()
    r = solvers.maximize(loop, obj, "cvxpy")
    assert r.status is Status.OPTIMAL, r.message
    assert r.value == pytest.approx(0.5 * np.log(5.0) - 0.6, abs=1e-6)
    assert r.stats["method"] == "conic" and "fell back" in r.message
    check_contract(loop, obj, r)


@pytest.mark.parametrize(("n", "m"), UNDER_ACTUATED)
def test_under_actuated_recovered_C_attains_the_global_optimum(n: int, m: int) -> None:
    loop = random_loop(n, m, seed=10 * n + m)
    obj = pictl.PI() - 0.1 * pictl.StatePower()
    r = solvers.maximize(loop, obj, "cvxpy")
    assert r.status is Status.OPTIMAL, r.message
    check_contract(loop, obj, r)
    assert abs(r.value - r.bound) <= 1e-5
    assert r.stats["completion_residual"] < 1e-8
    best_local = max(local_values(loop, obj, starts=4, seed=n * m))
    assert best_local <= r.bound + 1e-6
    assert best_local == pytest.approx(r.value, abs=1e-4)  # multistart finds the global optimum here


def test_recovered_controller_is_polished_to_a_stationary_point() -> None:
    """The Gram completion's C at a singular Sigma - D is accurate to about 1e-5 only: here its
    gradient was 1.2e-4 (judge's ratio 6e-5) at a certified value 1e-9 below the optimum. The
    polish (Newton-CG over C, 2 iterations) takes it to the local route's stationarity."""
    loop = pictl.random_loop(8, 2, seed=6, spectral_radius=0.8)
    obj = pictl.PI() - 0.3 * pictl.StatePower()
    raw = solvers.maximize(loop, obj, "cvxpy", polish=False)
    r = solvers.maximize(loop, obj, "cvxpy")
    assert raw.status is Status.OPTIMAL and r.status is Status.OPTIMAL, (raw.message, r.message)
    assert r.route == raw.route == "newton"
    assert float(np.max(np.abs(obj.gradient(loop, raw.C)))) > 1e-5
    assert float(np.max(np.abs(obj.gradient(loop, r.C)))) <= 1e-10
    assert "polished by the local route over C" in r.message and "polish" not in raw.stats
    assert raw.value < r.value <= r.bound
    assert r.value == pytest.approx(-5.708126626210294, rel=1e-12)
    assert r.bound == raw.bound
    assert pictl.learning.judge(loop, obj, r.C, hessian=False).stationary
    assert not pictl.learning.judge(loop, obj, raw.C, hessian=False).stationary


def test_recovered_controller_under_a_budget_is_polished_onto_it() -> None:
    """Under an active state budget the completion's C had a KKT residual of 1.6e-5; the polish
    (Newton-CG on the penalised objective, Newton on the multiplier, projected onto the budget by a
    hair) takes it to 1e-10 and meets the budget exactly."""
    loop = pictl.random_loop(8, 2, seed=0, spectral_radius=0.8)
    free = solvers.maximize(loop, pictl.PI() - 0.3 * pictl.StatePower(), "cvxpy")
    budget = pictl.StatePower() <= float(np.trace(free.Sigma))
    r = solvers.maximize(loop, pictl.PI(), "cvxpy", constraints=[budget])
    raw = solvers.maximize(loop, pictl.PI(), "cvxpy", constraints=[budget], polish=False)

    def kkt(C: np.ndarray) -> float:
        gP, gS = pictl.PI().gradient(loop, C), pictl.StatePower().gradient(loop, C)
        eta = float(np.sum(gP * gS) / np.sum(gS * gS))
        return float(np.linalg.norm(gP - eta * gS) / np.linalg.norm(gP))

    assert r.status is raw.status is Status.OPTIMAL, (r.message, raw.message)
    assert kkt(raw.C) > 1e-5 and kkt(r.C) < 1e-10
    assert budget.value(loop, r.C) <= budget.limit
    assert raw.value < r.value <= r.bound
    assert "polished by the local route over C" in r.message


def test_no_polish_where_the_value_misses_the_accuracy_target(monkeypatch: pytest.MonkeyPatch) -> None:
    """Near the stability boundary the local routes judge steps by values they cannot evaluate
    (PI - 1e-6 StatePower at n = 30: the polish crept for 8 s and gained nothing): no polish there."""

    class Warns:
        def evaluate(self, ev: pictl.LoopEvaluation) -> float:
            warnings.warn(pictl.AccuracyWarning("beyond double precision", 1e-8), stacklevel=2)
            return 0.0

    loop = pictl.random_loop(8, 2, seed=6, spectral_radius=0.8)
    assert not solvers.convex.outcome.evaluates_accurately(loop, Warns(), np.zeros((2, 8)))  # type: ignore[arg-type]
    obj = pictl.PI() - 0.3 * pictl.StatePower()
    assert solvers.convex.outcome.evaluates_accurately(loop, obj, np.zeros((2, 8)))
    monkeypatch.setattr(solvers.convex.exact, "evaluates_accurately", lambda *args: False)
    r = solvers.maximize(loop, obj, "cvxpy")
    raw = solvers.maximize(loop, obj, "cvxpy", polish=False)
    assert r.status is Status.OPTIMAL and r.stats["polish"].startswith("not polished: the value")
    np.testing.assert_array_equal(r.C, raw.C)


def test_motor_candidate_at_the_bound_with_budgets_is_not_polished() -> None:
    """With two budgets binding, a polish's end point crossed a budget by 9e-14 and the certified
    answer turned failed (a review's reproducer); a candidate that attains the bound is kept."""
    loop = pictl.random_loop(3, 1, seed=7, spectral_radius=0.99)
    cons = [pictl.StatePower() <= 60.0, pictl.MotorPower() <= 2.0]
    r = solvers.maximize(loop, pictl.PI(), "cvxpy", constraints=cons)
    raw = solvers.maximize(loop, pictl.PI(), "cvxpy", constraints=cons, polish=False)
    assert r.status is Status.OPTIMAL and raw.status is Status.OPTIMAL, (r.message, raw.message)
    assert r.route == raw.route == "lifted+clarabel"
    assert r.value == raw.value and r.value == pytest.approx(2.9577111830, rel=1e-9)


@pytest.mark.parametrize(("n", "m"), [(3, 1), (5, 3)])
def test_newton_and_clarabel_agree(n: int, m: int) -> None:
    loop = random_loop(n, m, seed=n + 7 * m)
    obj = pictl.PI() - 0.3 * pictl.StatePower()
    rn = solvers.maximize(loop, obj, "cvxpy", method="newton")
    rc = solvers.maximize(loop, obj, "cvxpy", method="conic")
    assert rn.status is Status.OPTIMAL and rc.status is Status.OPTIMAL, (rn.message, rc.message)
    assert rn.stats["method"] == "newton" and rc.stats["solver"] == "clarabel"
    assert rc.stats["cvxpy_status"] == "optimal"
    assert rn.value == pytest.approx(rc.value, abs=1e-6)
    np.testing.assert_allclose(rn.Sigma, rc.Sigma, atol=1e-4)


def test_scs_solver() -> None:
    loop = random_loop(4, 2, seed=3)
    obj = pictl.PI() - 0.2 * pictl.StatePower()
    ref = solvers.maximize(loop, obj, "cvxpy")
    r = solvers.maximize(loop, obj, "cvxpy", method="conic", solver="scs", tol=1e-9, max_iter=100000)
    assert r.status in (Status.OPTIMAL, Status.OPTIMAL_INACCURATE), r.message
    assert r.stats["solver"] == "scs"
    assert r.value == pytest.approx(ref.value, abs=1e-4)
    check_contract(loop, obj, r)


def test_notes_under_actuated_loop() -> None:
    loop = pictl.paper.under_actuated_loop()  # n = 3, m = 1, D = I (docs/math.md, Sec 5)
    obj = pictl.PI() - 0.1 * pictl.StatePower()
    r = solvers.maximize(loop, obj, "cvxpy")
    assert r.status is Status.OPTIMAL, r.message
    check_contract(loop, obj, r)
    values = local_values(loop, obj, starts=6, seed=2012)
    assert max(values) <= r.bound + 1e-6
    assert r.value > obj.value(loop, np.zeros((1, 3)))
    rc = solvers.maximize(loop, obj, "cvxpy", method="conic")
    assert rc.value == pytest.approx(r.value, abs=1e-6)


@pytest.mark.parametrize(("n", "m"), [(3, 1), (4, 2)])
def test_state_budget_is_active_at_the_optimum(n: int, m: int) -> None:
    loop = random_loop(n, m, seed=5 * n + m)
    P = 1.5 * pictl.StatePower().value(loop, lqr(loop))  # feasible; PI alone would want Tr Sigma -> infinity
    budget = pictl.StatePower() <= P
    r = solvers.maximize(loop, pictl.PI(), "cvxpy", constraints=[budget])
    assert r.status is Status.OPTIMAL, r.message
    assert np.trace(r.Sigma) == pytest.approx(P, rel=1e-6)
    check_contract(loop, pictl.PI(), r)
    rc = solvers.maximize(loop, pictl.PI(), "cvxpy", constraints=[budget], method="conic")
    assert rc.value == pytest.approx(r.value, abs=1e-6)
    # no sampled controller within the budget does better
    rng = np.random.default_rng(0)
    C_ref = lqr(loop)
    for _ in range(50):
        C = C_ref + rng.standard_normal((m, n))
        if pictl.spectral_radius(loop.closed_loop(C)) < 1 and budget.slack(loop, C) >= 0:
            assert pictl.PI().value(loop, C) <= r.value + 1e-9


def test_budget_and_penalty_together() -> None:
    loop = random_loop(4, 2, seed=8)
    obj = pictl.PI() - 0.1 * pictl.StatePower()
    free = solvers.maximize(loop, obj, "cvxpy")
    loose = solvers.maximize(loop, obj, "cvxpy", constraints=[pictl.StatePower() <= 10 * np.trace(free.Sigma)])
    assert loose.value == pytest.approx(free.value, abs=1e-6)  # inactive budget
    least = solvers.maximize(loop, -pictl.StatePower(), "cvxpy")  # no PI term: the conic route
    assert least.status is Status.OPTIMAL and least.stats["method"] == "conic", least.message
    assert np.trace(least.Sigma) < np.trace(free.Sigma)
    P = 0.5 * float(np.trace(free.Sigma) + np.trace(least.Sigma))
    tight = solvers.maximize(loop, obj, "cvxpy", constraints=[pictl.StatePower() <= P])
    assert tight.status is Status.OPTIMAL, tight.message
    assert np.trace(tight.Sigma) == pytest.approx(P, rel=1e-6)
    assert tight.value < free.value


# -- motor power: relaxation, recovery and polish ---------------------------------------------------------


def test_motor_relaxation_bounds_every_exact_value() -> None:
    loop = random_loop(4, 2, seed=21)
    obj = pictl.PI() - 0.1 * pictl.StatePower() - 0.3 * pictl.MotorPower()
    lifted = solvers.maximize(loop, obj, "cvxpy", polish=False)
    lmi = solvers.maximize(loop, obj, "cvxpy", relaxation="lmi", polish=False)
    for r in (lifted, lmi):
        check_contract(loop, obj, r)
        assert r.bound >= r.value - 1e-6
        assert r.stats["gap"] == pytest.approx(r.bound - r.value)
    assert lifted.bound <= lmi.bound + 1e-6  # the lifted relaxation is the tighter one
    # on this loop it is tight: the minimum-motor-power Gram completion of its Sigma attains it
    assert lifted.status is Status.OPTIMAL, lifted.message
    # the LMI's is not, and its unpolished candidate is not stationary (it was called a local optimum)
    assert lmi.status is Status.FAILED and lmi.bound - lmi.value > 1e-3 and "not tight" in lmi.message
    assert lmi.message.endswith("do not hold at the returned controller: KKT residual 1.19 (tolerance 1.3e-06) "
                                "(not polished: polish=False)")
    # polished (the default), the candidate climbs to where a Stein dual point closes the gap
    polished = solvers.maximize(loop, obj, "cvxpy", relaxation="lmi")
    assert polished.status is Status.OPTIMAL and polished.route == "lmi+clarabel+cspace", polished.message
    assert polished.value == pytest.approx(0.5266160595545, rel=1e-9) and polished.value >= lifted.value > lmi.value
    found = local_values(loop, obj, starts=4, seed=5)
    assert max(found) <= lifted.bound + 1e-6
    assert max(found) <= lmi.bound + 1e-6


def test_motor_budget_relaxation() -> None:
    loop = random_loop(3, 1, seed=4)
    P = float(pictl.MotorPower().value(loop, lqr(loop))) + 1.0
    obj = pictl.PI() - 0.1 * pictl.StatePower()
    r = solvers.maximize(loop, obj, "cvxpy", constraints=[pictl.MotorPower() <= P])
    assert r.status in (Status.OPTIMAL, Status.LOCAL_OPTIMUM), r.message
    assert pictl.MotorPower().value(loop, r.C) <= P * (1 + 1e-6)
    assert r.bound >= r.value - 1e-6
    unconstrained = solvers.maximize(loop, obj, "cvxpy")
    assert r.bound <= unconstrained.bound + 1e-6


def test_motor_polish_is_the_local_route_over_c() -> None:
    loop = random_loop(4, 2, seed=21)  # the "lmi" relaxation is not tight here, so the polish runs
    obj = pictl.PI() - 0.1 * pictl.StatePower() - 0.3 * pictl.MotorPower()
    r = solvers.maximize(loop, obj, "cvxpy", relaxation="lmi")
    assert r.status in (Status.OPTIMAL, Status.LOCAL_OPTIMUM), r.message
    assert "polished by the local route over C" in r.message
    unpolished = solvers.maximize(loop, obj, "cvxpy", relaxation="lmi", polish=False)
    assert r.value >= unpolished.value - 1e-9
    assert r.bound >= r.value - 1e-12 * (1 + abs(r.bound))
    if r.value > unpolished.value + 1e-9:
        assert r.route == "lmi+clarabel+cspace"


def test_full_actuation_motor_penalty_is_tight() -> None:
    # T = 0, V = I: MotorPower = Tr(Sigma - D) + Tr Sk, so the lifted relaxation is exact.
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    obj = pictl.PI() - 0.2 * pictl.MotorPower()
    r = solvers.maximize(loop, obj, "cvxpy", polish=False)
    assert r.status is Status.OPTIMAL, r.message
    # maximise sum_i 1/2 ln x_i - 0.2 (x_i - 1): x = 2.5
    assert r.value == pytest.approx(np.log(2.5) - 0.4 * 1.5, abs=1e-6)


# -- statuses ---------------------------------------------------------------------------------------------


def test_without_actuation_the_pi_is_fixed_not_unbounded() -> None:
    # V = 0: R = T whatever C is, so PI() alone is bounded: I = -1/2 ln det(I - T T^T) for T = 0.5 I, D = I
    loop = pictl.LinearLoop(0.5 * np.eye(2), np.zeros((2, 1)), np.eye(2))
    r = solvers.maximize(loop, pictl.PI(), "cvxpy")
    assert r.status is Status.OPTIMAL, r.message
    assert r.value == pytest.approx(-np.log(0.75), abs=1e-8)


def test_more_motors_than_sensors() -> None:
    rng = np.random.default_rng(3)
    loop = pictl.LinearLoop(0.5 * rng.standard_normal((2, 2)), rng.standard_normal((2, 3)), np.eye(2))
    obj = pictl.PI() - 0.2 * pictl.StatePower()
    r = solvers.maximize(loop, obj, "cvxpy")
    assert r.status is Status.OPTIMAL, r.message
    # full row rank V: Sigma* = max(1/(2 lam), 1) I = 2.5 I
    assert r.value == pytest.approx(np.log(2.5) - 0.2 * 2 * 2.5, abs=1e-7)
    check_contract(loop, obj, r)


def test_no_penalty_is_unbounded() -> None:
    loop = random_loop(3, 1, seed=1)
    r = solvers.maximize(loop, pictl.PI(), "cvxpy")
    assert r.status is Status.UNBOUNDED
    assert "spectral radius" in r.message and "approaches 1" in r.message
    assert r.value is None and r.C is None


@pytest.mark.parametrize(
    ("objective", "term"),
    [
        (pictl.PI() + 0.1 * pictl.StatePower(), "StatePower"),
        (pictl.PI() - 0.1 * pictl.StatePower() + 0.1 * pictl.MotorPower(), "MotorPower"),
        (0.1 * pictl.StatePower() - pictl.PI(), "StatePower"),
    ],
)
def test_a_bonus_on_a_penalty_term_is_refused_as_by_casadi(objective: pictl.Objective, term: str) -> None:
    # issue 17, item 4: the same answer from both backends (cvxpy said not_supported, casadi raised)
    loop = random_loop(3, 1, seed=1)
    with pytest.raises(pictl.InvalidParameterError, match=rf"^penalty weights must be >= 0: .* \* {term}\(\)"):
        solvers.maximize(loop, objective, "cvxpy")


@pytest.mark.parametrize(
    ("objective", "constraints", "needle"),
    [
        (pictl.PI(tau=2) - 0.1 * pictl.StatePower(), (), "tau=2"),
        (pictl.PI() - 0.1 * pictl.StatePower() - 0.1 * pictl.WeightDecay(), (), "WeightDecay"),
        (pictl.PI() - 0.1 * pictl.StatePower(), (pictl.PI() <= 2.0,), "only StatePower and MotorPower budgets"),
    ],
)
def test_not_supported(objective: pictl.Objective, constraints: tuple[pictl.Budget, ...], needle: str) -> None:
    loop = random_loop(3, 1, seed=2)
    reason = CONVEX.can_pose(loop, objective, constraints, ConvexOptions())
    assert reason is not None and needle in reason
    r = CONVEX.solve(loop, objective, constraints, ConvexOptions())
    assert r.status is Status.NOT_SUPPORTED and needle in r.message
    assert r.value is None


def test_auto_picks_cvxpy_when_it_can_pose() -> None:
    loop = random_loop(3, 1, seed=2)
    assert CONVEX.can_pose(loop, pictl.PI() - pictl.StatePower(), (), ConvexOptions()) is None
    r = solvers.maximize(loop, pictl.PI() - pictl.StatePower(), "auto")
    assert r.backend == "cvxpy" and r.status is Status.OPTIMAL


def test_unstabilizable_loop_is_infeasible() -> None:
    T = np.diag([0.5, 1.5])  # the unstable mode is out of V's reach
    loop = pictl.LinearLoop(T, np.array([[1.0], [0.0]]), np.eye(2))
    r = solvers.maximize(loop, pictl.PI() - 0.1 * pictl.StatePower(), "cvxpy")
    assert r.status is Status.INFEASIBLE and "1.5" in r.message


def test_budget_below_the_noise_floor_is_infeasible() -> None:
    loop = random_loop(3, 1, seed=6)
    P = 0.5 * float(np.trace(loop.noise_covariance))  # Sigma >= D, so Tr Sigma >= Tr D > P
    r = solvers.maximize(loop, pictl.PI(), "cvxpy", constraints=[pictl.StatePower() <= P])
    assert r.status is Status.INFEASIBLE, r.message
    assert r.value is None


@pytest.mark.parametrize("solver", ["clarabel", "scs"])
def test_iteration_limit_is_reported_not_hidden(solver: str) -> None:
    loop = random_loop(4, 2, seed=9)
    obj = pictl.PI() - 0.1 * pictl.StatePower()
    r = solvers.maximize(loop, obj, "cvxpy", method="conic", solver=solver, max_iter=1)
    assert r.status in (Status.FAILED, Status.OPTIMAL_INACCURATE), r.message
    assert r.message
    if r.value is not None:
        assert r.value == pytest.approx(obj.value(loop, r.C), abs=1e-12)
        assert r.status is not Status.OPTIMAL


def test_newton_iteration_limit_fails_with_message() -> None:
    loop = random_loop(4, 2, seed=9)
    r = solvers.maximize(loop, pictl.PI() - 0.1 * pictl.StatePower(), "cvxpy", method="newton", max_iter=3)
    assert r.status is Status.FAILED
    assert "max_iter" in r.message and r.value is None


def test_rank_deficient_V_is_reduced() -> None:
    loop1 = random_loop(3, 1, seed=14)
    V2 = np.hstack([loop1.V, -2.0 * loop1.V])  # two motors, one direction
    loop2 = pictl.LinearLoop(loop1.T, V2, loop1.noise_covariance)
    obj = pictl.PI() - 0.1 * pictl.StatePower()
    r1 = solvers.maximize(loop1, obj, "cvxpy")
    r2 = solvers.maximize(loop2, obj, "cvxpy")
    assert r2.status is Status.OPTIMAL, r2.message
    assert r2.stats["rank_V"] == 1
    assert r2.value == pytest.approx(r1.value, abs=1e-8)
    check_contract(loop2, obj, r2)


# -- bad input ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("options", "needle"),
    [
        ({"foo": 1}, "valid options are method"),
        ({"tol": float("nan")}, "finite"),
        ({"tol": float("inf")}, "finite"),
        ({"verify_tol": -1.0}, "> 0"),
        ({"tol": 0.0}, "> 0"),
        ({"max_iter": 0}, "max_iter"),
        ({"max_iter": 2.5}, "max_iter"),
        ({"max_iter": True}, "max_iter"),
        ({"method": "simplex"}, "method"),
        ({"solver": "mosek"}, "solver"),
        ({"relaxation": "sdp"}, "relaxation"),
        ({"polish": "yes"}, "polish"),
    ],
)
def test_bad_options_raise_before_solving(options: dict[str, object], needle: str) -> None:
    loop = pictl.random_loop(2, 1, seed=0)
    obj = pictl.PI() - 0.1 * pictl.StatePower()
    with pytest.raises(pictl.InvalidParameterError, match=needle):
        solvers.maximize(loop, obj, "cvxpy", **options)


def test_unknown_option_names_the_known_ones() -> None:
    loop = pictl.random_loop(2, 1, seed=0)
    with pytest.raises(pictl.InvalidParameterError) as info:
        solvers.maximize(loop, pictl.PI() - pictl.StatePower(), "cvxpy", seed=1)
    for name in KNOWN_OPTIONS:
        assert name in str(info.value)


def test_bad_arguments() -> None:
    loop = pictl.random_loop(2, 1, seed=0)
    with pytest.raises(pictl.PictlError):
        solvers.maximize("loop", pictl.PI(), "cvxpy")  # type: ignore[arg-type]
    with pytest.raises(pictl.PictlError):
        solvers.maximize(loop, pictl.PI(), "cvxpy", constraints=[1.0])  # type: ignore[list-item]
    with pytest.raises(pictl.InvalidParameterError):
        _ = pictl.StatePower() <= -1.0  # budgets must be > 0


def test_blas_thread_limit_is_restored() -> None:
    blas = [p for p in threadpool_info() if p["user_api"] == "blas"]
    before = [p["num_threads"] for p in blas]
    with single_blas_thread():
        assert all(p["num_threads"] == 1 for p in threadpool_info() if p["user_api"] == "blas")
    assert [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"] == before


def test_cvxpy_options_beyond_the_solvers_integer_and_float_range_are_pictl_errors() -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    K = pictl.PI() - 0.1 * pictl.StatePower()
    with pytest.raises(pictl.PictlError, match=r"option 'max_iter' must be an integer in \[1, 2147483647\]"):
        solvers.maximize(loop, K, "cvxpy", max_iter=10**12, method="conic")
    with pytest.raises(pictl.PictlError, match="option 'tol' must be a finite real number"):
        solvers.maximize(loop, K, "cvxpy", tol=10**400)


# -- routes, verbose, outcome enums ------------------------------------------------------------------------


def test_result_names_the_route_that_ran() -> None:
    loop = pictl.random_loop(3, 1, seed=6)
    K = pictl.PI() - 0.1 * pictl.StatePower()
    newton = solvers.maximize(loop, K, "cvxpy")
    clarabel = solvers.maximize(loop, K, "cvxpy", method="conic")
    scs = solvers.maximize(loop, K, "cvxpy", method="conic", solver="scs", tol=1e-8, max_iter=100000)
    motor = solvers.maximize(loop, K - 0.1 * pictl.MotorPower(), "cvxpy")
    assert (newton.route, clarabel.route, scs.route) == ("newton", "clarabel", "scs")
    assert motor.route.startswith("lifted+clarabel")
    assert newton.status is Status.OPTIMAL and clarabel.value == pytest.approx(newton.value, abs=1e-6)
    assert newton.to_dict()["route"] == "newton" and "[cvxpy/newton]" in str(newton)
    unbounded = solvers.maximize(loop, pictl.PI(), "cvxpy")
    assert unbounded.status is Status.UNBOUNDED and unbounded.route == "none"


def test_fallback_route_is_named(monkeypatch: pytest.MonkeyPatch) -> None:
    def no_interior(*args: object, **kwargs: object) -> NewtonOutcome:
        return NewtonOutcome(False, NewtonStop.NO_INTERIOR, "simulated", None, np.nan, np.inf, 0)

    monkeypatch.setattr(solvers.convex.exact, "newton_solve", no_interior)
    r = solvers.maximize(pictl.random_loop(3, 1, seed=7), pictl.PI() - 0.1 * pictl.StatePower(), "cvxpy")
    assert r.status is Status.OPTIMAL and r.route == "newton->clarabel"
    assert r.stats["newton"]["reason"] == "no_interior" and "fell back" in r.message


def test_verbose_reaches_the_newton_route(capsys: pytest.CaptureFixture[str]) -> None:
    loop = pictl.random_loop(3, 1, seed=8)
    r = solvers.maximize(loop, pictl.PI() - 0.1 * pictl.StatePower(), "cvxpy", verbose=True)
    out = capsys.readouterr().out
    assert r.route == "newton" and out.count("newton:") >= 2 and "gap bound" in out
    solvers.maximize(loop, pictl.PI() - 0.1 * pictl.StatePower(), "cvxpy")
    assert capsys.readouterr().out == ""


def test_outcomes_are_string_enums() -> None:
    assert Status.OPTIMAL == "optimal" and json.dumps(Status.LOCAL_OPTIMUM) == '"local_optimum"'
    assert all(isinstance(v, Status) for v in STATUS_MAP.values())
    assert NewtonStop.MAX_ITER == "max_iter"
    r = solvers.maximize(pictl.random_loop(3, 1, seed=9), pictl.PI() - 0.1 * pictl.StatePower(), "cvxpy")
    assert r.stats["newton"]["reason"] is NewtonStop.CONVERGED


def test_an_unconstrained_problem_is_never_infeasible() -> None:
    # issue 17, item 2: T = 0.5 I + superdiagonal (n = 30, three motors on the last states),
    # PI - 1e-6 Tr Sigma: Clarabel's infeasibility claim was passed on for a problem without budgets
    n = 30
    T = 0.5 * np.eye(n) + np.eye(n, k=1)
    V = np.zeros((n, 3))
    V[-1, 0] = V[-2, 1] = V[-3, 2] = 1.0
    loop = pictl.LinearLoop(T, V, sensor_noise=np.eye(n))
    with pytest.warns(pictl.AccuracyWarning):
        r = solvers.maximize(loop, pictl.PI() - 1e-6 * pictl.StatePower(), backend="cvxpy")
    assert r.status is Status.FAILED, r.message
    assert "the problem has no constraints and the loop is stabilisable" in r.message


def test_newton_stopped_early_is_certified_by_its_dual_point_or_fails() -> None:
    """A barrier run cut off before its own 1e-9 target: the one rule decides on its dual bound."""
    loop = pictl.random_loop(8, 1, seed=0, spectral_radius=0.8)
    K = pictl.PI() - 0.1 * pictl.StatePower()
    full = solvers.maximize(loop, K, "cvxpy", method="newton")
    assert full.status is solvers.Status.OPTIMAL
    assert full.value == pytest.approx(0.9010971641432, rel=1e-9)
    cut = solvers.maximize(loop, K, "cvxpy", method="newton", max_iter=41)  # gap 1.7e-7: within verify_tol
    assert cut.status is solvers.Status.OPTIMAL, cut.message
    assert "stopped (max_iter)" in cut.message and "feasible at every step" in cut.message
    assert cut.value == pytest.approx(full.value, rel=1e-9)
    assert cut.value <= cut.bound <= cut.value + 1e-6
    assert cut.stats["method"] == full.stats["method"] == "newton"
    early = solvers.maximize(loop, K, "cvxpy", method="newton", max_iter=36)  # relative gap 2.1e-6: no claim
    assert early.status is solvers.Status.FAILED and early.bound is None


@pytest.mark.parametrize("backend", ["cvxpy", "casadi"])
def test_a_bad_warm_start_gets_a_typed_error_before_any_solve(backend: str) -> None:
    loop = pictl.random_loop(30, 3, seed=2, spectral_radius=0.8)
    K = pictl.PI() - 0.1 * pictl.StatePower()

    def start(C: np.ndarray) -> object:
        return C if backend == "cvxpy" else [C]

    with pytest.raises(pictl.ShapeError, match=r"initial.* must have shape \(3, 30\), got \(30, 3\)"):
        solvers.maximize(loop, K, backend, initial=start(np.zeros((30, 3))))
    with pytest.raises(pictl.UnstableLoopError, match="initial.* gives an unstable closed loop") as err:
        solvers.maximize(loop, K, backend, initial=start(np.full((3, 30), 5.0)))
    assert err.value.spectral_radius == pytest.approx(48.568, rel=1e-4)
