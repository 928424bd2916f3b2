"""Every reported bound is a weak-duality value evaluated exactly (solvers/convex/duals.py, issue 16 item 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pictl
import solvers
from pictl import PI, MotorPower, StatePower
from solvers._local import local_optimum
from solvers._result import ROUNDING, Status, known_route
from solvers.convex.duals import floor_bound, relaxation_bound
from solvers.convex.problem import analyse


def below(value: float, bound: float | None) -> bool:
    """``value <= bound + ROUNDING (1 + |bound|)``: the rule every result obeys."""
    return bound is not None and value <= bound + ROUNDING * (1.0 + abs(bound))


# -- the three fuzz cases of issue 16: status optimal with value above bound (the bound was
#    Clarabel's objective, not a dual value) -------------------------------------------------


def test_fuzz_case_small_motor_penalty() -> None:
    loop = pictl.random_loop(3, 1, seed=1, spectral_radius=0.6)
    raw = solvers.maximize(loop, PI() - 0.1 * MotorPower(), "cvxpy", polish=False)
    assert raw.route == "lifted+clarabel" and raw.status is Status.OPTIMAL and raw.certified
    assert raw.value == pytest.approx(0.9282377994, rel=1e-6)
    assert below(raw.value, raw.bound)
    # CasADi and L-BFGS-B reach 0.9282378137: the bound is above it, and within verify_tol of it
    assert raw.bound >= 0.9282378137 and raw.bound == pytest.approx(0.9282378137, rel=1e-6)
    assert raw.stats["relaxation_value"] == pytest.approx(0.9282377781, rel=1e-9)  # Clarabel's, below the value
    # the candidate attains the bound within verify_tol, and the polish over C still takes it to the
    # local optimum the other routes reach; the dual at the polished C closes the gap to 7e-13
    r = solvers.maximize(loop, PI() - 0.1 * MotorPower(), "cvxpy")
    assert r.route == "lifted+clarabel+cspace" and r.status is Status.OPTIMAL and r.certified
    assert r.value == pytest.approx(0.9282378137, rel=1e-9)
    assert below(r.value, r.bound) and r.bound - r.value < 1e-11


def test_fuzz_case_state_and_motor_penalty() -> None:
    loop = pictl.random_loop(5, 2, seed=2)
    r = solvers.maximize(loop, PI() - 0.1 * StatePower() - 0.2 * MotorPower(), "cvxpy")
    assert r.status is Status.OPTIMAL and below(r.value, r.bound)
    assert r.value == pytest.approx(0.1398074234, rel=1e-6)
    local = local_optimum(loop, PI() - 0.1 * StatePower() - 0.2 * MotorPower(), C0=r.C, gtol=1e-11, ftol=0.0)
    assert local.value == pytest.approx(0.13980742856, rel=1e-9) and below(local.value, r.bound)
    assert r.bound == pytest.approx(0.13980742856, rel=1e-6)


@pytest.mark.slow
def test_fuzz_case_n30() -> None:
    # the issue does not give its n = 30 loop; this one has that size and the same objective
    loop = pictl.random_loop(30, 3, seed=30)
    K = PI() - 0.1 * StatePower() - 0.2 * MotorPower()
    r = solvers.maximize(loop, K, "cvxpy")
    assert r.ok and below(r.value, r.bound)
    local = local_optimum(loop, K, C0=r.C, gtol=1e-10, ftol=0.0)
    assert below(local.value, r.bound)


# -- the dual function itself ----------------------------------------------------------------------


def test_relaxation_bound_refuses_infeasible_points() -> None:
    loop = pictl.random_loop(4, 2, seed=3)
    spec = analyse(loop, PI() - 0.1 * MotorPower(), ())
    g, why = relaxation_bound(loop, -10.0 * np.eye(4), spec)  # W11 = 0.1 I - 10 V^T V < 0
    assert g == math.inf and "W11" in why
    g, why = relaxation_bound(loop, np.full((4, 4), np.nan), spec)
    assert g == math.inf
    g, why = relaxation_bound(loop, np.zeros((4, 4)), spec, w=0.0)
    assert g == math.inf and "w > 0" in why


def test_zero_multiplier_gives_the_trivial_bound_exactly() -> None:
    # K = 0: W11 = mu I, W12 = 0, M = lam I: g = -n/2 log(2 lam) - n/2 - 1/2 log det D - mu Tr Sk
    loop = pictl.random_loop(3, 1, seed=4, motor_noise=0.3)
    spec = analyse(loop, PI() - 0.5 * StatePower() - 0.2 * MotorPower(), ())
    g, _ = relaxation_bound(loop, np.zeros((3, 3)), spec)
    expect = -1.5 * np.log(1.0) - 1.5 - 0.5 * loop.noise_logdet - 0.2 * np.trace(loop.motor_noise)
    assert g == pytest.approx(expect, rel=1e-10)  # 1e-13 lift of W22 is below this


@pytest.mark.parametrize(("n", "m", "seed"), [(4, 1, 0), (6, 2, 1), (10, 3, 2), (20, 4, 3)])
def test_motor_bound_equals_the_lifted_clarabel_optimum(n: int, m: int, seed: int) -> None:
    loop = pictl.random_loop(n, m, seed=seed)
    K = PI() - 0.1 * StatePower() - 0.1 * MotorPower()
    r = solvers.maximize(loop, K, "cvxpy")
    assert r.route.startswith("lifted+clarabel")
    assert r.bound == pytest.approx(r.stats["relaxation_value"], rel=1e-6)
    casadi = solvers.maximize(loop, K, "casadi", starts=2, seed=seed)
    assert below(casadi.value, r.bound)


def test_least_power_dual_matches_the_riccati_floor() -> None:
    loop = pictl.random_loop(5, 2, seed=2)
    floor, C = pictl.least_power(loop, StatePower())
    assert floor_bound(loop, C, 1.0) == pytest.approx(-floor, rel=1e-9)
    assert floor_bound(loop, C, 0.0) == math.inf


# -- the property: value <= bound on every route and status ----------------------------------------

KINDS = ["state", "state-budget", "motor", "motor-budget", "state+motor", "no-pi", "multistep"]


def problem(kind: str, loop: pictl.LinearLoop) -> tuple[pictl.Objective, list[pictl.Budget]]:
    sp = StatePower().value(loop, np.zeros((loop.m, loop.n)))
    if kind == "state":
        return PI() - 0.2 * StatePower(), []
    if kind == "state-budget":
        return PI(), [StatePower() <= 1.2 * sp]
    if kind == "motor":
        return PI() - 0.05 * StatePower() - 0.3 * MotorPower(), []
    if kind == "motor-budget":
        return PI() - 0.1 * StatePower(), [MotorPower() <= 0.5 + float(np.trace(loop.motor_noise))]
    if kind == "state+motor":
        return PI() - 0.2 * MotorPower(), [StatePower() <= 1.5 * sp]
    if kind == "multistep":
        return PI(2) - 0.2 * StatePower() - 0.1 * MotorPower(), []
    return -StatePower() - 0.1 * MotorPower(), []


@settings(max_examples=40)
@given(n=st.integers(2, 5), m=st.integers(1, 3), seed=st.integers(0, 10_000), kind=st.sampled_from(KINDS),
       method=st.sampled_from(["auto", "conic", "cspace"]))
def test_value_never_exceeds_a_bound(n: int, m: int, seed: int, kind: str, method: str) -> None:
    m = min(m, n)
    loop = pictl.random_loop(n, m, seed=seed, spectral_radius=0.7)
    K, cons = problem(kind, loop)
    if kind == "multistep":  # CasADi's local optimum with the one-step bound
        r = solvers.maximize(loop, K, "casadi", constraints=cons, starts=1)
    else:
        r = solvers.maximize(loop, K, "cvxpy", constraints=cons, method=method)
    assert known_route(r.route), r.route
    if r.bound is None:
        assert not r.certified
        return
    assert math.isfinite(r.bound)
    if r.value is not None:
        assert below(r.value, r.bound), (r.status, r.route, r.value, r.bound)
    if r.status is Status.OPTIMAL:
        assert r.bound - r.value <= 1e-6 * max(1.0, abs(r.bound))
    # our own multistart local values lie below every bound
    rng = np.random.default_rng(seed)
    for _ in range(2):
        C0 = r.C + 0.05 * rng.standard_normal(r.C.shape) if r.C is not None else None
        try:
            loc = local_optimum(loop, K, cons, C0=C0, gtol=1e-9)
        except pictl.PictlError:
            continue
        if loc.violation <= 1e-12:
            assert below(loc.value, r.bound), (loc.value, r.bound, r.route)


def test_certified_statuses_mean_what_they_say() -> None:
    for s in Status:
        assert s.meaning and isinstance(s.meaning, str)
