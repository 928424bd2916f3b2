"""Lagrange dual certificate (solvers._certificate): bounds checked independently by weak duality against
random multistarts, agreement with the lifted convex route, the singular-R trap, warm starts."""

from __future__ import annotations

import numpy as np
import pytest

import pictl
import solvers
import solvers.convex.certificate as certmod
from solvers import Status
from solvers._local import local_optimum, random_stabilizing_starts
from solvers.convex.certificate import certify, dual_bound
from solvers.convex.local_dual import certified_optimum

LAM = 0.2


def loop_of(n: int, m: int, seed: int) -> pictl.LinearLoop:
    return pictl.random_loop(n, m, seed=seed, spectral_radius=0.6)


def independent_values(loop: pictl.LinearLoop, obj: pictl.Objective, count: int, seed: int) -> list[float]:
    """Values at random stabilising controllers and at local optima from random starts (no certificate)."""
    vals = []
    for i, C in enumerate(random_stabilizing_starts(loop, count, seed=seed, scale=2.0)):
        vals.append(obj.value(loop, C))
        if i < 3:
            vals.append(local_optimum(loop, obj, C0=C, gtol=1e-7).value)
    return vals


@pytest.mark.parametrize(("n", "m", "seed"), [(3, 1, 0), (4, 2, 1), (5, 3, 2), (8, 2, 3)])
def test_certified_optimum_equals_the_lifted_route_and_bounds_every_multistart_value(n: int, m: int, seed: int) -> None:
    loop = loop_of(n, m, seed)
    obj = pictl.PI() - LAM * pictl.StatePower()
    out = certified_optimum(loop, obj)
    ref = solvers.maximize(loop, obj, "cvxpy")
    assert out.status is Status.OPTIMAL, out.message
    assert out.value == pytest.approx(ref.value, abs=1e-7)
    assert out.bound is not None and out.gap is not None and 0.0 <= out.gap + 1e-10 <= 1e-6 * (1 + abs(out.value))
    for v in independent_values(loop, obj, 12, seed):
        assert v <= out.bound + 1e-9  # weak duality


def test_budget_certificate_and_multiplier() -> None:
    loop = loop_of(5, 2, 4)
    C_pen = local_optimum(loop, pictl.PI() - 0.3 * pictl.StatePower()).C
    P = 0.97 * pictl.StatePower().value(loop, C_pen)
    cons = (pictl.StatePower() <= P,)
    out = certified_optimum(loop, pictl.PI(), cons)
    ref = solvers.maximize(loop, pictl.PI(), "cvxpy", constraints=cons)
    assert out.status is Status.OPTIMAL, out.message
    assert out.value == pytest.approx(ref.value, abs=1e-6)
    assert out.certificate is not None and out.certificate.eta > 0
    # weak duality against feasible random points (inside the budget)
    for C in random_stabilizing_starts(loop, 30, seed=1, scale=1.0, C0=out.C):
        if pictl.StatePower().value(loop, C) <= P:
            assert pictl.PI().value(loop, C) <= out.bound + 1e-9


def test_singular_optimum_needs_z_on_the_null_space(monkeypatch: pytest.MonkeyPatch) -> None:
    loop = pictl.random_loop(10, 2, seed=1)  # its optimum has a singular R
    C = local_optimum(loop, pictl.PI() - 0.1 * pictl.StatePower()).C
    full = certify(loop, C, lam=0.1)
    assert full.valid and full.null_dim >= 1 and full.gap < 1e-8
    no_z = certify(loop, C, lam=0.1, refine_steps=0, null_rtol=-1.0)  # Z = 0: the trap of docs/math.md, Sec 7
    assert not no_z.valid or no_z.gap > 100 * max(full.gap, 1e-12)
    # the fitted family (a Stein solve per entry of Y) and the adjoint-state point agree
    assert "adjoint state" in full.reason
    again, why = certmod.dual_bound(loop, full.K, full.Z, w=1.0, lam=0.1)  # the public check accepts it
    assert why == "" and again == pytest.approx(full.bound, abs=1e-12)
    monkeypatch.setattr(certmod, "_adjoint_candidate", lambda *args: None)
    fitted = certify(loop, C, lam=0.1)
    assert fitted.valid and fitted.null_dim == full.null_dim and "adjoint state" not in fitted.reason
    assert fitted.bound == pytest.approx(full.bound, abs=1e-10)
    again, why = certmod.dual_bound(loop, fitted.K, fitted.Z, w=1.0, lam=0.1)
    assert why == "" and again == pytest.approx(fitted.bound, abs=1e-12)


def test_any_dual_feasible_point_bounds_the_optimum() -> None:
    loop = loop_of(5, 2, 6)
    lam = 0.3
    opt = certified_optimum(loop, pictl.PI() - lam * pictl.StatePower())
    assert opt.value is not None
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(40):
        X = rng.standard_normal((5, 5))
        K = 0.05 * (X + X.T)
        Y = rng.standard_normal((5, 5))
        Z = 0.02 * Y @ Y.T
        g, why = dual_bound(loop, K, Z, w=1.0, lam=lam)
        if np.isfinite(g):
            checked += 1
            assert g >= opt.value - 1e-10
        else:
            assert why
    assert checked > 10


def test_dual_bound_rejects_infeasible_points() -> None:
    loop = loop_of(3, 1, 0)
    assert dual_bound(loop, np.zeros((3, 3)), -np.eye(3), w=1.0, lam=0.2)[0] == float("inf")
    assert dual_bound(loop, np.zeros((3, 3)), np.zeros((3, 3)), w=1.0, lam=-1.0)[0] == float("inf")


def test_not_certifiable_and_unbounded_problems() -> None:
    loop = loop_of(4, 2, 1)
    out = certified_optimum(loop, pictl.PI(2) - LAM * pictl.StatePower())
    assert out.status is Status.LOCAL_OPTIMUM and out.bound is None and "not certified" in out.message
    assert certified_optimum(loop, pictl.PI()).status is Status.UNBOUNDED


def test_warm_start_budget_sweep_and_new_world() -> None:
    loop = loop_of(10, 3, 7)
    first = certified_optimum(loop, pictl.PI() - 0.2 * pictl.StatePower())
    assert first.status is Status.OPTIMAL and first.warm is not None
    # a nearby penalty and a perturbed world, from the previous optimum
    for lam, lp in ((0.21, loop), (0.2, pictl.LinearLoop(loop.T * 1.02, loop.V, loop.noise_covariance))):
        obj = pictl.PI() - lam * pictl.StatePower()
        warm = certified_optimum(lp, obj, warm=first.warm)
        cold = certified_optimum(lp, obj)
        assert warm.status is Status.OPTIMAL
        assert warm.value == pytest.approx(cold.value, abs=1e-7)
        assert warm.local is not None and cold.local is not None
        assert warm.local.iterations < cold.local.iterations


# -- the route inside the cvxpy backend ------------------------------------------------------------


@pytest.mark.parametrize(("n", "m", "budget"), [(24, 2, None), (20, 3, 90.0)])
def test_auto_takes_the_certified_cspace_route_by_size_and_agrees_with_newton(
    n: int, m: int, budget: float | None
) -> None:
    loop = pictl.random_loop(n, m, seed=n + m, spectral_radius=0.8)
    obj = pictl.PI() - (0.0 if budget else 0.1) * pictl.StatePower()
    cons = [pictl.StatePower() <= budget] if budget else []
    auto = solvers.maximize(loop, obj, backend="cvxpy", constraints=cons)
    newton = solvers.maximize(loop, obj, backend="cvxpy", constraints=cons, method="newton")
    assert auto.route == "cspace+dual" and newton.route == "newton"
    assert auto.status is Status.OPTIMAL and newton.status is Status.OPTIMAL
    assert auto.value == pytest.approx(newton.value, abs=1e-6 * (1 + abs(newton.value)))
    assert auto.bound >= newton.value - 1e-6 * (1 + abs(newton.value))  # weak duality against the other route
    assert auto.value == pytest.approx(obj.value(loop, auto.C), rel=1e-12)


def test_cspace_route_takes_a_warm_start_and_small_problems_keep_newton() -> None:
    loop = pictl.random_loop(6, 2, seed=3, spectral_radius=0.7)
    obj = pictl.PI() - 0.2 * pictl.StatePower()
    small = solvers.maximize(loop, obj, backend="cvxpy")
    assert small.route == "newton"
    warm = solvers.maximize(loop, obj, backend="cvxpy", method="cspace", initial=small.C)
    assert warm.route == "cspace+dual" and warm.status is Status.OPTIMAL
    assert warm.value == pytest.approx(small.value, abs=1e-7)
    with pytest.raises(pictl.PictlError, match="initial"):
        solvers.maximize(loop, obj, backend="cvxpy", initial="C")


def test_motor_power_at_scale_gets_the_local_route_with_the_lifted_dual_bound() -> None:
    # issue 16, item 4: the local route over C is certified by the lifted relaxation's dual
    loop = pictl.random_loop(32, 2, seed=5, spectral_radius=0.7)
    obj = pictl.PI() - 0.05 * pictl.MotorPower() - 0.05 * pictl.StatePower()
    res = solvers.maximize(loop, obj, backend="cvxpy")
    assert res.route == "cspace+dual" and res.status is Status.OPTIMAL and res.certified
    assert res.value == pytest.approx(6.733805198, rel=1e-6)
    assert res.value <= res.bound <= res.value + 1e-6 * abs(res.bound)
    assert res.value == pytest.approx(obj.value(loop, res.C), rel=1e-12)
    grad = obj.gradient(loop, res.C)
    assert float(np.max(np.abs(grad))) < 1e-4  # a stationary point of the exact objective
    rng = np.random.default_rng(0)
    for _ in range(5):  # no nearby controller does better
        C = res.C + 1e-3 * rng.standard_normal(res.C.shape)
        assert obj.value(loop, C) <= res.value + 1e-9


@pytest.mark.parametrize(("limit", "value"), [(0.3, 1.3364145708), (50.0, 1.6574381672)])
def test_motor_budget_on_the_cspace_route_is_certified(limit: float, value: float) -> None:
    # an active budget (the lifted dual with its multiplier) and an inactive one (the dual of Sec 7
    # of the problem without it, whose optimum can only be higher)
    loop = pictl.random_loop(24, 3, seed=6, spectral_radius=0.8)
    obj = pictl.PI() - 0.1 * pictl.StatePower()
    res = solvers.maximize(loop, obj, backend="cvxpy", method="cspace", constraints=[pictl.MotorPower() <= limit])
    assert res.route == "cspace+dual" and res.certified
    assert res.value == pytest.approx(value, rel=1e-6)
    assert res.value <= res.bound <= res.value + 1e-6 * abs(res.bound)


def test_verbose_reaches_the_cspace_route(capsys: pytest.CaptureFixture[str]) -> None:
    loop = pictl.random_loop(6, 2, seed=3, spectral_radius=0.7)
    res = solvers.maximize(loop, pictl.PI() - 0.2 * pictl.StatePower(), backend="cvxpy", method="cspace",
                           verbose=True)
    out = capsys.readouterr().out
    assert res.status is Status.OPTIMAL and "cspace+dual round 1: trust-region Newton-CG" in out and "gap" in out
