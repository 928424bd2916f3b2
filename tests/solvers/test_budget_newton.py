"""One budget through its multiplier (solvers._budget_newton): the KKT correspondence with the
penalised problem, inactive budgets, motor power and multi-step PI, warm multipliers, bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import pictl
import solvers
from solvers._budget_newton import _tangent, penalty_newton
from solvers._local import SLSQP_MAX_SIZE, local_optimum
from solvers._newton_cg import NewtonOutcome, newton_cg
from solvers.convex.local_dual import certified_optimum


def small_loop() -> pictl.LinearLoop:
    return pictl.random_loop(4, 2, seed=1, spectral_radius=0.6)


def penalised_optimum(loop: pictl.LinearLoop, lam: float) -> tuple[float, float, np.ndarray]:
    """``(value, Tr Sigma, C)`` of ``max PI - lam StatePower`` (certified by the lifted program)."""
    res = solvers.maximize(loop, pictl.PI() - lam * pictl.StatePower(), "cvxpy")
    assert res.status is solvers.Status.OPTIMAL
    C = np.asarray(res.C)
    return float(res.value), float(pictl.StatePower().value(loop, C)), C


def test_the_multiplier_of_a_budget_at_a_penalised_optimum_is_the_penalty() -> None:
    # strong duality of the convex program: with P = Tr Sigma at the optimum of PI - 0.3 StatePower,
    # max PI s.t. Tr Sigma <= P is attained there, with multiplier 0.3 and value v_pen + 0.3 P
    loop = small_loop()
    v_pen, P, _ = penalised_optimum(loop, 0.3)
    out = local_optimum(loop, pictl.PI(), (pictl.StatePower() <= P,), method="penalty-newton")
    assert out.converged, out.message
    assert out.violation <= 1e-9
    assert out.multipliers[0] == pytest.approx(0.3, rel=1e-6)
    assert out.value == pytest.approx(v_pen + 0.3 * P, rel=1e-9)
    assert "Newton on the budget's multiplier" in out.message


@pytest.mark.parametrize("method", ["slsqp", "penalty-newton"])
def test_an_inactive_budget_has_multiplier_zero(method: str) -> None:
    loop = small_loop()
    obj = pictl.PI() - 0.3 * pictl.StatePower()
    v_pen, P, _ = penalised_optimum(loop, 0.3)
    out = local_optimum(loop, obj, (pictl.StatePower() <= 2.0 * P,), method=method, gtol=1e-8)
    assert out.converged, out.message
    assert out.value == pytest.approx(v_pen, abs=1e-8)
    assert out.multipliers[0] == pytest.approx(0.0, abs=1e-8)
    if method == "penalty-newton":
        assert "the budget is inactive (multiplier 0)" in out.message


@pytest.mark.parametrize(
    ("objective", "term"),
    [
        (pictl.PI() - 0.1 * pictl.StatePower(), pictl.MotorPower()),
        (pictl.PI(2), pictl.StatePower()),
    ],
    ids=["motor-budget", "pi2-state-budget"],
)
def test_agrees_with_slsqp_on_other_budgets(objective: pictl.Objective, term: pictl.Term) -> None:
    # a KKT point: SLSQP started there stays, with the same multiplier (PI(2) is not concave, so
    # the two methods from one cold start may end at different KKT points: here 0.322 and 0.287)
    loop = pictl.random_loop(5, 2, seed=3, spectral_radius=0.7)
    P = 0.9 * float(term.value(loop, local_optimum(loop, objective - 0.2 * term).C))
    cons = (term <= P,)
    out = local_optimum(loop, objective, cons, method="penalty-newton", gtol=1e-8)
    ref = local_optimum(loop, objective, cons, method="slsqp", gtol=1e-10, C0=out.C)
    assert ref.converged and out.converged, (ref.message, out.message)
    assert out.violation <= 1e-9
    assert out.value == pytest.approx(ref.value, abs=1e-8)
    assert out.multipliers[0] == pytest.approx(ref.multipliers[0], rel=1e-5)
    assert out.multipliers[0] > 0.0


def _counting_inner(loop: pictl.LinearLoop, calls: list[float]):
    def inner(objective: pictl.Objective, C: np.ndarray, g: float) -> NewtonOutcome:
        calls.append(g)
        return newton_cg(loop, objective, C, gtol=g)

    return inner


def test_a_warm_multiplier_needs_no_multiplier_update() -> None:
    loop = small_loop()
    _, P, C = penalised_optimum(loop, 0.3)
    calls: list[float] = []
    out = penalty_newton(loop, pictl.PI(), pictl.StatePower() <= P, C, _counting_inner(loop, calls),
                         gtol=1e-7, eta0=0.3)
    assert out.converged, out.message
    assert out.eta == pytest.approx(0.3, rel=1e-6)
    assert out.solves <= 3  # a solve at the looser tolerance, one Newton step on eta, the last at gtol
    assert calls[-1] == 1e-7


def test_a_multiplier_far_too_small_still_reaches_the_budget() -> None:
    # at eta = 1e-6 the penalised optimum sits near the stability boundary; the iteration grows eta
    loop = small_loop()
    v_pen, P, _ = penalised_optimum(loop, 0.3)
    calls: list[float] = []
    out = penalty_newton(loop, pictl.PI(), pictl.StatePower() <= P, pictl.stabilizing_controller(loop),
                         _counting_inner(loop, calls), gtol=1e-8, eta0=1e-6)
    assert out.converged, out.message
    assert out.eta == pytest.approx(0.3, rel=1e-6)
    assert pictl.PI().value(loop, out.C) == pytest.approx(v_pen + 0.3 * P, rel=1e-9)


def test_auto_meets_one_budget_at_scale_through_its_multiplier() -> None:
    # above SLSQP_MAX_SIZE decision variables; the certificate closes the gap at the KKT point
    loop = pictl.random_loop(41, 10, seed=2, spectral_radius=0.8)
    assert loop.m * loop.n > SLSQP_MAX_SIZE
    pen = certified_optimum(loop, pictl.PI() - 0.15 * pictl.StatePower())
    assert pen.status is solvers.Status.OPTIMAL and pen.C is not None and pen.value is not None
    P = float(pictl.StatePower().value(loop, pen.C))
    out = certified_optimum(loop, pictl.PI(), [pictl.StatePower() <= P])
    assert out.status is solvers.Status.OPTIMAL, out.message
    assert out.local is not None and "Newton on the budget's multiplier" in out.local.message
    assert out.value == pytest.approx(pen.value + 0.15 * P, rel=1e-9)
    assert out.local.multipliers[0] == pytest.approx(0.15, rel=1e-5)


@pytest.mark.parametrize(
    ("constraints", "match"),
    [
        ((), "exactly one budget"),
        ((pictl.StatePower() <= 5.0, pictl.MotorPower() <= 1.0), "exactly one budget"),
        ((pictl.MotorPower() <= 0.0,), "limit 0"),
    ],
)
def test_bad_budgets_are_refused(constraints: tuple[pictl.Budget, ...], match: str) -> None:
    with pytest.raises(pictl.InvalidParameterError, match=match):
        local_optimum(small_loop(), pictl.PI(), constraints, method="penalty-newton")


def test_a_parameterisation_is_refused() -> None:
    loop = pictl.LinearLoop(0.4 * pictl.rotation(0.8), np.eye(2), np.eye(2))
    with pytest.raises(pictl.InvalidParameterError, match="drop parameterization"):
        local_optimum(loop, pictl.PI(), (pictl.StatePower() <= 5.0,), method="penalty-newton",
                      parameterization=pictl.Rotation(), theta0=[0.1, 0.3])


def test_a_tight_tolerance_on_a_stiff_budget_still_meets_it() -> None:
    # gtol 1e-9 (the default) with a multiplier near 278: the last penalised solves stop at the
    # rounding floor ("trust region collapsed"), which must not throw the point at the root away.
    # Reference: the augmented Lagrangian on the same problem (-21.43306860698838, eta 278.380740)
    loop = pictl.random_loop(41, 10, seed=2, spectral_radius=0.8)
    out = local_optimum(loop, pictl.PI() - 0.3 * pictl.StatePower(), (pictl.MotorPower() <= 1e-3,))
    assert out.converged, out.message
    assert "Newton on the budget's multiplier" in out.message
    assert out.violation <= 1e-9
    assert pictl.MotorPower().value(loop, out.C) == pytest.approx(1e-3, rel=1e-9)
    assert out.value == pytest.approx(-21.43306860698838, rel=1e-9)
    assert out.multipliers[0] == pytest.approx(278.380740, rel=1e-6)


def test_an_infeasible_budget_is_named() -> None:
    # the least state power of a stabilising controller here is about 9.1; a budget of 5 is below it
    loop = small_loop()
    out = local_optimum(loop, pictl.PI(), (pictl.StatePower() <= 5.0,), method="penalty-newton")
    assert not out.converged
    assert "the budget looks infeasible" in out.message
    assert out.violation > 0.5


def test_a_failed_solve_near_the_root_is_solved_again_at_the_same_multiplier() -> None:
    loop = small_loop()
    v_pen, P, _ = penalised_optimum(loop, 0.3)
    calls: list[float] = []
    real = _counting_inner(loop, calls)
    failed: list[float] = []

    def flaky(objective: pictl.Objective, C: np.ndarray, g: float) -> NewtonOutcome:
        out = real(objective, C, g)
        if g == 1e-8 and not failed:  # the first solve at the final tolerance gives up
            failed.append(g)
            return NewtonOutcome(out.C, out.value, 1.0, out.iterations, out.products, out.evaluations, False,
                                 "trust-region Newton-CG: iteration limit")
        return out

    out = penalty_newton(loop, pictl.PI(), pictl.StatePower() <= P, pictl.stabilizing_controller(loop), flaky,
                         gtol=1e-8)
    assert failed and out.converged, out.message
    assert out.eta == pytest.approx(0.3, rel=1e-6)
    assert pictl.PI().value(loop, out.C) == pytest.approx(v_pen + 0.3 * P, rel=1e-9)


def test_the_end_check_asks_for_complementary_slackness(monkeypatch: pytest.MonkeyPatch) -> None:
    # a route that claims a positive multiplier at a point where the budget is slack is no KKT point
    import solvers._local as local_mod

    loop = small_loop()
    C = local_optimum(loop, pictl.PI() - 0.3 * pictl.StatePower(), gtol=1e-10).C
    P = float(pictl.StatePower().value(loop, C))

    def slack_claim(ev, x0, gtol, ftol, max_iter, maxcor, multipliers):  # type: ignore[no-untyped-def]
        return local_mod._Run(C.ravel(), 1, "a route's claim", True, (0.3,))

    monkeypatch.setattr(local_mod, "_solve_penalty", slack_claim)
    # PI under Tr Sigma <= 2 P: at C the Lagrangian PI - 0.3 Tr Sigma is stationary, the budget is not active
    out = local_optimum(loop, pictl.PI(), (pictl.StatePower() <= 2.0 * P,), method="penalty-newton")
    assert not out.converged
    assert "complementary slackness not met" in out.message
    assert "first-order conditions not met" not in out.message  # the gradient test itself passed


def test_a_start_where_the_budget_is_slack_is_no_infeasibility() -> None:
    # from the unconstrained optimum the least-squares multiplier is rounding noise (4.7e-10); the
    # route starts from the objective's own scale instead. Reference: SLSQP, -2.54020731266 with 7.97301
    loop = pictl.random_loop(4, 2, seed=1, spectral_radius=0.6)
    obj = pictl.PI() - 0.3 * pictl.StatePower()
    free = local_optimum(loop, obj, gtol=1e-12)
    out = local_optimum(loop, obj, (pictl.MotorPower() <= 1e-3,), C0=free.C)
    assert out.converged, out.message
    assert out.value == pytest.approx(-2.54020731266, rel=1e-9)
    assert out.multipliers[0] == pytest.approx(7.97301, rel=1e-5)


def test_a_truncated_solve_does_not_bracket_the_multiplier() -> None:
    # one penalised solve cut to a single Newton step, at a multiplier 2.5x the root (7.97301)
    loop = pictl.random_loop(4, 2, seed=1, spectral_radius=0.6)
    obj = pictl.PI() - 0.3 * pictl.StatePower()
    C0 = newton_cg(loop, obj, np.zeros((2, 4)), gtol=1e-9).C
    calls: list[float] = []

    def truncated(objective: pictl.Objective, C: np.ndarray, g: float) -> NewtonOutcome:
        calls.append(g)
        return newton_cg(loop, objective, C, gtol=g, max_iter=1 if len(calls) == 1 else 1000)

    out = penalty_newton(loop, obj, pictl.MotorPower() <= 1e-3, C0, truncated, gtol=1e-9, eta0=20.0)
    assert out.converged, out.message
    assert out.eta == pytest.approx(7.97301, rel=1e-5)


def test_a_supremum_at_the_stability_boundary_is_reported_as_stalled() -> None:
    # PI - 1e-8 StatePower under a huge motor budget: the penalised optima run to the stability
    # boundary as eta falls; the route says so, and the certified route stops after one round
    loop = pictl.random_loop(8, 1, seed=0, spectral_radius=0.8)
    K = pictl.PI() - 1e-8 * pictl.StatePower()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pictl.AccuracyWarning)  # end points near the boundary carry one
        out = local_optimum(loop, K, (pictl.MotorPower() <= 1e6,), gtol=1e-6)
        cert = certified_optimum(loop, K, [pictl.MotorPower() <= 1e6])
    assert not out.converged and out.stalled
    # which words depends on the path at the rounding level: the bracket closing at the boundary
    # ("the supremum lies there") or the stalled solves running out ("stalled at the stability boundary")
    assert "stability boundary" in out.message
    assert cert.status is not solvers.Status.OPTIMAL and cert.rounds == 1


def test_the_tangent_reuses_the_end_points_factorisation() -> None:
    # the penalised solve's end point is already evaluated: the tangent and the term's gradient use that
    # factorisation (an evaluation at another C is ignored), with the same numbers as a fresh one
    loop = pictl.random_loop(12, 2, seed=5, spectral_radius=0.8)
    penalised = pictl.PI() - 0.1 * pictl.StatePower()
    out = newton_cg(loop, penalised, np.zeros((2, 12)), gtol=1e-9)
    assert out.evaluation is not None
    budget = pictl.StatePower() <= 10.0
    fresh = _tangent(loop, penalised, budget, out.C)
    for at in (out.evaluation, pictl.LoopEvaluation(loop, np.zeros((2, 12)))):
        dC, dg, k = _tangent(loop, penalised, budget, out.C, at)
        assert dC is not None and fresh[0] is not None
        np.testing.assert_array_equal(dC, fresh[0])
        assert dg == fresh[1] < 0.0 and k == fresh[2]
