"""The solver front door, registry and result type (backend-independent parts)."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pictl
import solvers
from solvers import Result, Status
from solvers._budgets import meet_budgets, project_onto_budgets
from solvers._registry import get_backend


@pytest.fixture()
def loop() -> pictl.LinearLoop:
    return pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))


def test_registry_reports_without_importing() -> None:
    code = (
        "import sys, json, solvers; a = solvers.available(); "
        "print(json.dumps([a, 'casadi' in sys.modules, 'cvxpy' in sys.modules]))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    avail, casadi_loaded, cvxpy_loaded = json.loads(out.stdout)
    assert avail == {"casadi": True, "cvxpy": True, "bnb": True}
    assert not casadi_loaded and not cvxpy_loaded


def test_pictl_never_imports_solvers_or_backends() -> None:
    code = "import sys, pictl; print(sorted(m for m in ('solvers', 'casadi', 'cvxpy') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"backend": "gurobi"}, "backend must be one of"),
        ({"starts": float("nan")}, "option 'starts' must be an integer"),
        ({"tol": float("inf")}, "option 'tol' must be a finite real number"),
    ],
)
def test_bad_options_raise_before_solving(loop: pictl.LinearLoop, kwargs: dict, fragment: str) -> None:
    with pytest.raises(pictl.PictlError, match=fragment):
        solvers.maximize(loop, pictl.PI() - 0.1 * pictl.StatePower(), **kwargs)


def test_bad_arguments(loop: pictl.LinearLoop) -> None:
    with pytest.raises(pictl.PictlError, match="loop must be a pictl.LinearLoop"):
        solvers.maximize("loop.toml", pictl.PI())  # type: ignore[arg-type]
    with pytest.raises(pictl.PictlError, match="objective must be a pictl.Objective"):
        solvers.maximize(loop, "PI")  # type: ignore[arg-type]
    with pytest.raises(pictl.PictlError, match="constraints must be pictl.Budget"):
        solvers.maximize(loop, pictl.PI(), constraints=[3.0])  # type: ignore[list-item]
    with pytest.raises(pictl.PictlError, match="must be >= 0"):
        pictl.StatePower() <= -1e-300  # noqa: B015 - the comparison builds a Budget, which raises


def test_status_ok_flags() -> None:
    assert {s for s in Status if s.ok} == {Status.OPTIMAL, Status.OPTIMAL_INACCURATE, Status.LOCAL_OPTIMUM}


def test_result_to_dict_is_json_ready() -> None:
    r = Result(Status.OPTIMAL, "verified", "cvxpy", value=1.5, C=np.eye(2), bound=1.5000001)
    d = json.loads(json.dumps(r.to_dict()))
    assert d["status"] == "optimal" and d["C"] == [[1.0, 0.0], [0.0, 1.0]] and d["bound"] == 1.5000001
    assert "optimal: value=1.5" in str(r)
    assert r.ok and not Result(Status.FAILED, "x", "casadi").ok


def test_auto_picks_the_convex_route_when_it_can_pose_the_problem(loop: pictl.LinearLoop) -> None:
    K = pictl.PI() - 0.1 * pictl.StatePower()
    assert solvers.maximize(loop, K).backend == "cvxpy"
    # options only CasADi takes, or objectives the convex route cannot pose, select CasADi
    assert solvers.maximize(loop, K, starts=2).backend == "casadi"
    assert solvers.maximize(loop, pictl.PI(2) - 0.1 * pictl.StatePower(), starts=2).backend == "casadi"
    r = solvers.maximize(loop, pictl.PI(), parameterization=pictl.Rotation(), fixed={"c": 0.3}, starts=2)
    assert r.backend == "casadi" and r.ok


def test_cvxpy_reports_a_parameterisation_as_not_supported(loop: pictl.LinearLoop) -> None:
    r = solvers.maximize(loop, pictl.PI() - 0.1 * pictl.StatePower(), "cvxpy", parameterization=pictl.Rotation())
    assert r.status is Status.NOT_SUPPORTED and "full controller C" in r.message and r.value is None


@pytest.mark.parametrize("backend", ["casadi", "cvxpy"])
def test_backends_called_directly_check_their_arguments(backend: str, loop: pictl.LinearLoop) -> None:
    be = get_backend(backend)
    opts = be.Options()
    with pytest.raises(pictl.PictlError, match="loop must be a pictl.LinearLoop, got str"):
        be.solve("loop.toml", pictl.PI(), (), opts)  # type: ignore[arg-type]
    with pytest.raises(pictl.PictlError, match="objective must be a pictl.Objective"):
        be.solve(loop, None, (), opts)  # type: ignore[arg-type]
    with pytest.raises(pictl.PictlError, match="constraints must be pictl.Budget"):
        be.solve(loop, pictl.PI(), (2.0,), opts)  # type: ignore[arg-type]


@pytest.mark.parametrize("backend", [[1], {}, None, 3])
def test_maximize_rejects_an_unhashable_or_non_string_backend(backend: object, loop: pictl.LinearLoop) -> None:
    with pytest.raises(pictl.PictlError, match="backend must be one of"):
        solvers.maximize(loop, pictl.PI() - 0.1 * pictl.StatePower(), backend)


@pytest.mark.parametrize("key", ["method", "tol", "starts", "seed", "verbose"])
def test_maximize_names_an_option_given_an_int_beyond_the_float_range(key: str, loop: pictl.LinearLoop) -> None:
    with pytest.raises(pictl.InvalidParameterError, match=f"option '{key}' must be .*, got 1000000"):
        solvers.maximize(loop, pictl.PI() - 0.1 * pictl.StatePower(), **{key: 10**400})


# -- issue 16, item 2: multi-step PI gets the certified one-step bound ------------------------------


def test_one_step_relaxation_of_an_objective() -> None:
    from solvers._front import one_step_relaxation

    assert repr(one_step_relaxation(pictl.PI(3) - 0.1 * pictl.StatePower())) == "PI() - 0.1 * StatePower()"
    two = one_step_relaxation(2 * pictl.PI(2) + pictl.PI() - 0.1 * pictl.MotorPower() - 0.01 * pictl.WeightDecay())
    assert repr(two) == "3 * PI() - 0.1 * MotorPower()"
    assert one_step_relaxation(pictl.PI() - 0.1 * pictl.StatePower()) is None  # one step already
    assert one_step_relaxation(-1.0 * pictl.PI(2) - 0.1 * pictl.StatePower()) is None  # PI(2) >= PI(1) fails
    assert one_step_relaxation(pictl.PI(2) + 0.1 * pictl.WeightDecay()) is None  # a bonus cannot be dropped


@pytest.mark.parametrize(("n", "m", "tau"), [(6, 2, 2), (6, 1, 3), (12, 3, 2), (20, 4, 2)])
def test_multistep_bound_is_the_one_step_optimum_and_above_local_optima(n: int, m: int, tau: int) -> None:
    from solvers._local import local_optimum, random_stabilizing_starts

    loop = pictl.random_loop(n, m, seed=n + tau, spectral_radius=0.7)
    K = pictl.PI(tau) - 0.1 * pictl.StatePower()
    extra = {"starts": 2} if n <= 12 else {"method": "cspace", "starts": 1}
    r = solvers.maximize(loop, K, "casadi", **extra)
    one = solvers.maximize(loop, pictl.PI() - 0.1 * pictl.StatePower(), "cvxpy")
    assert one.certified and r.status is Status.LOCAL_OPTIMUM
    assert r.bound == one.bound  # no looser than the certified one-step optimum (it is that optimum)
    assert r.stats["one_step"]["gap"] == pytest.approx(r.bound - r.value, rel=1e-12) and r.bound > r.value
    for C0 in random_stabilizing_starts(loop, 3, seed=n):  # multistart local values stay below it
        assert local_optimum(loop, K, C0=C0, gtol=1e-5, max_iter=300).value <= r.bound


def test_multistep_bound_with_budgets_and_motor_power() -> None:
    loop = pictl.random_loop(5, 2, seed=7, spectral_radius=0.7)
    K = pictl.PI(2) - 0.1 * pictl.MotorPower()
    cons = [pictl.StatePower() <= 12.0]
    r = solvers.maximize(loop, K, "casadi", constraints=cons, starts=2)
    one = solvers.maximize(loop, pictl.PI() - 0.1 * pictl.MotorPower(), "cvxpy", constraints=cons)
    assert r.bound == one.bound and r.value <= r.bound and r.status is Status.LOCAL_OPTIMUM
    unb = solvers.maximize(loop, pictl.PI(2), "casadi", starts=1)  # no penalty: unbounded, no bound
    assert unb.status is Status.UNBOUNDED and unb.bound is None


# -- issue 17, item 7: a budget equal to the least power (0 for motor power on a stable world) ----------


@pytest.mark.parametrize("backend", ["cvxpy", "casadi", "auto"])
def test_zero_motor_budget_on_a_stable_world_is_met_by_C_zero(backend: str) -> None:
    loop = pictl.random_loop(3, 1, seed=0, spectral_radius=0.8)
    assert pictl.least_power(loop, pictl.MotorPower())[0] == 0.0
    K = pictl.PI() - 0.1 * pictl.StatePower()
    r = solvers.maximize(loop, K, backend, constraints=[pictl.MotorPower() <= 0])
    assert r.status is solvers.Status.OPTIMAL, r.message
    assert r.C is not None and np.array_equal(r.C, np.zeros((1, 3)))
    assert r.value == r.bound == pytest.approx(K.value(loop, np.zeros((1, 3))), rel=1e-15)
    assert r.value == pytest.approx(-0.00622117605847472, rel=1e-9)


def test_zero_budget_on_an_unstable_world_is_infeasible() -> None:
    loop = pictl.random_loop(3, 1, seed=4, spectral_radius=1.3)
    r = solvers.maximize(loop, pictl.PI(), constraints=[pictl.WeightDecay() <= 0])
    assert r.status is solvers.Status.INFEASIBLE
    assert "allows only C = 0" in r.message


# -- issue 17, item 4: every option acts on the route that runs, or is refused ------------------------


def test_cvxpy_refuses_an_initial_controller_of_the_wrong_shape() -> None:
    loop = pictl.random_loop(3, 1, seed=0, spectral_radius=0.8)
    K = pictl.PI() - 0.1 * pictl.StatePower()
    for backend in ("cvxpy", "casadi"):
        with pytest.raises(pictl.ShapeError, match=r"must have shape \(1, 3\), got \(3, 1\)"):
            solvers.maximize(loop, K, backend, initial=np.zeros((3, 1)))


def test_cvxpy_says_when_the_route_that_ran_does_not_use_initial() -> None:
    loop = pictl.random_loop(3, 1, seed=0, spectral_radius=0.8)
    r = solvers.maximize(loop, pictl.PI() - 0.1 * pictl.StatePower(), "cvxpy", initial=np.zeros((1, 3)))
    assert r.status is solvers.Status.OPTIMAL and r.route == "newton"
    assert "initial= is used only by the controller-space route (method='cspace'): the newton route ran" in r.message


def test_max_iter_acts_on_the_controller_space_route() -> None:
    loop = pictl.random_loop(30, 3, seed=0, spectral_radius=0.8)
    K = pictl.PI() - 0.1 * pictl.StatePower()
    r = solvers.maximize(loop, K, "cvxpy", method="cspace", max_iter=1)
    assert r.route == "cspace+dual" and r.iterations == 1
    assert r.status is solvers.Status.FAILED
    assert "trust-region Newton-CG: iteration limit; 1 iterations" in r.message  # one-step PI: Newton-CG


def test_a_negative_penalty_gets_the_same_answer_from_every_backend() -> None:
    loop = pictl.random_loop(3, 1, seed=0, spectral_radius=0.8)
    K = pictl.PI() - (-0.1) * pictl.StatePower()
    for backend in ("cvxpy", "casadi", "auto"):
        with pytest.raises(pictl.InvalidParameterError, match=r"^penalty weights must be >= 0: the objective "
                           r"contains \+0\.1 \* StatePower\(\)"):
            solvers.maximize(loop, K, backend)


def test_auto_names_itself_and_both_backends_for_an_unknown_option() -> None:
    loop = pictl.random_loop(3, 1, seed=0, spectral_radius=0.8)
    with pytest.raises(pictl.InvalidParameterError, match=r"^unknown option\(s\) 'bogus' for backend 'auto': neither "
                       r"the cvxpy nor the casadi backend takes them; cvxpy takes .*; casadi takes .*starts"):
        solvers.maximize(loop, pictl.PI() - 0.1 * pictl.StatePower(), "auto", bogus=1)


# -- issue 17: a status is a claim -------------------------------------------------------------------


def _kkt_residual(loop: pictl.LinearLoop, K: pictl.Objective, budgets: list[pictl.Budget], C: np.ndarray) -> float:
    """Relative first-order residual at C: |grad K - mu grad B| with mu >= 0 fitted on the active budget."""
    g = K.gradient(loop, C).ravel()
    scale = 1.0 + abs(K.value(loop, C))
    active = [b for b in budgets if b.slack(loop, C) <= 1e-7 * max(1.0, b.limit)]
    if not active:
        return float(np.max(np.abs(g))) / scale
    G = np.array([b.term.gradient(loop, C).ravel() for b in active]).T
    mu, *_ = np.linalg.lstsq(G, g, rcond=None)
    if np.any(mu < -1e-8):
        return float("inf")  # a budget pushing the wrong way: not a KKT point
    return float(np.max(np.abs(g - G @ mu))) / scale


@settings(max_examples=12, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), n=st.sampled_from([2, 3]), m=st.sampled_from([1, 2]),
       lam=st.sampled_from([0.05, 0.3]), budget=st.sampled_from([None, "state", "motor"]),
       backend=st.sampled_from(["cvxpy", "casadi"]))
def test_every_claimed_optimum_is_a_kkt_point_meeting_its_budgets(
    seed: int, n: int, m: int, lam: float, budget: str | None, backend: str
) -> None:
    loop = pictl.random_loop(n, m, seed=seed, spectral_radius=0.9)
    K = pictl.PI() - lam * pictl.StatePower()
    budgets: list[pictl.Budget] = []
    if budget is not None:
        term = pictl.StatePower() if budget == "state" else pictl.MotorPower()
        budgets = [term <= 1.2 * pictl.least_power(loop, term)[0] + 0.1 * n]
    r = solvers.maximize(loop, K, backend, constraints=budgets)
    if r.status not in (solvers.Status.OPTIMAL, solvers.Status.LOCAL_OPTIMUM):
        return
    assert r.C is not None
    for b in budgets:
        assert b.value(loop, r.C) <= b.limit, (b, b.value(loop, r.C))  # met by the exact value
    assert r.value == pytest.approx(K.value(loop, r.C), rel=1e-12, abs=1e-14)
    assert _kkt_residual(loop, K, budgets, r.C) <= 1e-4, r.message


def test_projection_takes_the_crossing_nearest_to_the_answer() -> None:
    """Feasibility need not be monotone along the segment to the least-power controller: a
    bisection over [0, 1] landed at t = 0.67 (value -956.8 for 14.41, still called a local optimum).
    The motor route's polish broke StatePower() <= 370396.47 by 2.6e-12 here; projected by a hair it
    beats the unpolished candidate."""
    loop = pictl.random_loop(6, 3, seed=2, spectral_radius=0.99)
    K = pictl.PI() - 0.3 * pictl.MotorPower()
    budget = pictl.StatePower() <= 370396.47
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pictl.AccuracyWarning)  # the loop sits at spectral radius 0.99998
        r = solvers.maximize(loop, K, "cvxpy", constraints=[budget])
        raw = solvers.maximize(loop, K, "cvxpy", constraints=[budget], polish=False)
    assert r.status is solvers.Status.LOCAL_OPTIMUM, r.message
    # unpolished, the candidate is no stationary point (KKT residual 883): not a local optimum
    assert raw.status is solvers.Status.FAILED and "(not polished: polish=False)" in raw.message, raw.message
    assert r.route == "lifted+clarabel+cspace" and raw.route == "lifted+clarabel"
    assert budget.value(loop, r.C) <= budget.limit
    assert r.value > raw.value and r.value == pytest.approx(14.40938684987, rel=1e-9)
    C = np.asarray(r.C)
    C0 = pictl.least_power(loop, pictl.StatePower())[1]
    over = C + 1e-7 * (C - C0)  # just past the budget along the segment
    projected = project_onto_budgets(loop, (budget,), over)
    assert projected is not None and projected[1] > 1.0 - 1e-6
    assert budget.value(loop, projected[0]) <= budget.limit


def test_two_binding_budgets_keep_a_feasible_candidate() -> None:
    """With both budgets binding, the least-power controller of one breaks the other, so the motor
    route's polished end point past a budget by 5.7e-16 cannot be projected (the answer was failed).
    The feasible candidate it kept, -3.37593 and called a local optimum, is no stationary point (KKT
    residual 0.371): the front door's check polishes it by SLSQP to -3.22149649, where the bound's
    gap closes."""
    loop = pictl.random_loop(8, 8, seed=0, spectral_radius=0.5)
    K = pictl.PI() - 0.3 * pictl.StatePower()
    free = solvers.maximize(loop, K, "cvxpy")
    Ps, Pm = pictl.StatePower().value(loop, free.C), pictl.MotorPower().value(loop, free.C)
    cons = [pictl.StatePower() <= 0.8 * Ps, pictl.MotorPower() <= 0.8 * Pm]
    r = solvers.maximize(loop, K, "cvxpy", constraints=cons)
    raw = solvers.maximize(loop, K, "cvxpy", constraints=cons, polish=False)
    assert r.status is solvers.Status.OPTIMAL and r.route == "lifted+clarabel+cspace", r.message
    assert r.value == pytest.approx(-3.221496494937, rel=1e-9) and r.bound - r.value <= 1e-6 * abs(r.bound)
    assert raw.status is solvers.Status.FAILED and raw.value == pytest.approx(-3.375932329572, rel=1e-9)
    assert "KKT residual 0.371" in raw.message, raw.message
    for b in cons:
        assert b.value(loop, r.C) <= b.limit


def test_an_answer_that_does_not_stabilise_fails_the_budget_guard() -> None:
    """The guard judges the exact value: an answer whose controller gives no stationary loop fails
    with that said (it raised UnstableLoopError from inside the guard)."""
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    K = pictl.PI() - 0.1 * pictl.StatePower()
    claimed = Result(Status.OPTIMAL, "a backend's answer", "cvxpy", value=1.0, route="test", C=2.0 * np.eye(2),
                     bound=1.0)
    r = meet_budgets(loop, K, (pictl.StatePower() <= 10.0,), claimed)
    assert r.status is Status.FAILED
    assert r.message == (
        "a backend's answer; but its controller does not stabilise the loop: not a feasible controller")
    ok = Result(Status.OPTIMAL, "a backend's answer", "cvxpy", value=1.0, route="test", C=np.zeros((2, 2)), bound=1.0)
    assert meet_budgets(loop, K, (pictl.StatePower() <= 10.0,), ok) is ok  # Tr Sigma = 2 meets it


def test_a_hair_over_the_budget_is_projected_onto_it() -> None:
    # found by the property above: cvxpy's motor-power relaxation returned "optimal" at a controller whose
    # exact motor power was 4.9e-8 (relative) above MotorPower() <= 1e-3
    loop = pictl.random_loop(2, 1, seed=0, spectral_radius=0.9)
    K = pictl.PI() - 0.05 * pictl.StatePower()
    budget = pictl.MotorPower() <= 1e-3
    r = solvers.maximize(loop, K, "cvxpy", constraints=[budget])
    assert r.status is solvers.Status.OPTIMAL, r.message
    assert budget.value(loop, r.C) <= 1e-3
    assert "projected onto the budget MotorPower() <= 0.001 (the solver's answer broke it by 4.9e-08" in r.message
    assert r.value == pytest.approx(K.value(loop, r.C), rel=1e-15)
    assert r.bound - r.value <= 1e-6 * (1 + abs(r.value))


def test_an_inaccurate_optimum_meets_the_budget_exactly() -> None:
    """``optimal_inaccurate`` is judged by the budget guard too: it broke MotorPower() <= 0.00621 by
    4.3e-6 (relative) without a word, and the trade-off curve's powers rose above their levels."""
    loop = pictl.random_loop(2, 1, seed=473538988, spectral_radius=0.6658947578947357)
    budget = pictl.MotorPower() <= 0.0062149676017065995
    r = solvers.maximize(loop, pictl.PI(), "cvxpy", constraints=[budget])
    assert r.status is solvers.Status.OPTIMAL_INACCURATE and budget.value(loop, r.C) <= budget.limit
    assert "projected onto the budget MotorPower() <= 0.00621497 (the solver's answer broke it by 4.3e-06" in r.message
    curve = solvers.tradeoff(loop, pictl.MotorPower(), levels=6)
    assert np.all(curve.powers <= curve.levels)
