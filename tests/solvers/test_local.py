"""Local optima in controller space (solvers._local): agreement with the lifted convex route, budgets,
parameterisations, robustness at the edge of the stable region."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import pictl
import solvers
from solvers._evaluator import Evaluator
from solvers._local import local_optimum, random_stabilizing_starts
from solvers._newton_cg import newton_cg


def under_actuated(n: int, m: int, seed: int) -> pictl.LinearLoop:
    return pictl.random_loop(n, m, seed=seed, spectral_radius=0.6)


@pytest.mark.parametrize(("n", "m", "seed"), [(3, 1, 0), (4, 2, 1), (5, 3, 2)])
def test_lbfgs_reaches_the_certified_convex_optimum(n: int, m: int, seed: int) -> None:
    loop = under_actuated(n, m, seed)
    obj = pictl.PI() - 0.2 * pictl.StatePower()
    ref = solvers.maximize(loop, obj, "cvxpy")
    assert ref.status is solvers.Status.OPTIMAL
    out = local_optimum(loop, obj)
    assert out.converged
    assert out.value == pytest.approx(ref.value, abs=1e-8)
    assert out.value == pytest.approx(obj.value(loop, out.C), abs=1e-14)
    assert out.grad_norm < 1e-5


def test_full_actuation_closed_form() -> None:
    # V = I: Sigma* = 1/(2 lam) I, value n/2 ln(1/(2 lam sigma^2)) - n/2
    n, lam = 4, 0.2
    loop = pictl.LinearLoop(0.3 * np.eye(n), np.eye(n), np.eye(n))
    out = local_optimum(loop, pictl.PI() - lam * pictl.StatePower())
    assert out.value == pytest.approx(0.5 * n * np.log(1 / (2 * lam)) - n / 2, abs=1e-9)


@pytest.mark.parametrize("method", ["slsqp", "auglag"])
def test_state_budget_matches_the_convex_route(method: str) -> None:
    loop = under_actuated(4, 2, 1)
    P = 0.95 * pictl.StatePower().value(loop, local_optimum(loop, pictl.PI() - 0.3 * pictl.StatePower()).C)
    cons = (pictl.StatePower() <= P,)
    ref = solvers.maximize(loop, pictl.PI(), "cvxpy", constraints=cons)
    out = local_optimum(loop, pictl.PI(), cons, method=method)
    assert out.converged, out.message
    assert out.violation <= 1e-9
    assert out.value == pytest.approx(ref.value, abs=1e-6)
    assert len(out.multipliers) == 1 and out.multipliers[0] > 0  # the budget is active


def test_motor_power_and_weight_decay_gradients_drive_a_stationary_point() -> None:
    loop = under_actuated(5, 2, 3)
    obj = pictl.PI(2) - 0.1 * pictl.StatePower() - 0.05 * pictl.MotorPower() - 0.01 * pictl.WeightDecay()
    out = local_optimum(loop, obj)
    assert out.converged
    g = obj.gradient(loop, out.C)
    assert float(np.max(np.abs(g))) < 1e-6
    # no random perturbation of a local maximum is better
    rng = np.random.default_rng(0)
    for _ in range(5):
        C = out.C + 1e-3 * rng.standard_normal(out.C.shape)
        assert obj.value(loop, C) <= out.value + 1e-12


def test_parameterization_rotation_controller() -> None:
    # C = c U(phi) on the resonance world T = w U(omega) (Sec 4.2.1), penalised: a stationary point in (c, phi)
    # that beats a grid over (c, phi) and is below the optimum over the full C.
    w, omega = 0.4, 0.8
    loop = pictl.LinearLoop(w * pictl.rotation(omega), np.eye(2), np.eye(2))
    obj = pictl.PI() - 0.3 * pictl.StatePower()
    par = pictl.Rotation()
    out = local_optimum(loop, obj, parameterization=par, theta0=[0.1, 0.3])
    assert out.theta is not None and out.converged
    assert np.allclose(out.C, par.matrix(out.theta))
    _, g = obj.parameter_gradient(loop, par, out.theta)
    assert float(np.max(np.abs(g))) < 1e-6
    grid = [obj.value(loop, par.matrix([c, p]))
            for c in np.linspace(0.0, 0.5, 11) for p in np.linspace(-np.pi, np.pi, 25)
            if pictl.spectral_radius(loop.T + par.matrix([c, p])) < 1]
    assert out.value >= max(grid) - 1e-12
    assert out.value <= local_optimum(loop, obj).value + 1e-10


def test_start_near_the_edge_of_the_stable_region_stays_stable() -> None:
    loop = under_actuated(6, 2, 4)
    C0 = random_stabilizing_starts(loop, 1, seed=5, scale=30.0)[0]  # pushed until rho just below 0.999
    out = local_optimum(loop, pictl.PI() - 0.1 * pictl.StatePower(), C0=C0)
    assert float(pictl.spectral_radius(loop.T + loop.V @ out.C)) < 1.0
    assert out.converged
    ref = local_optimum(loop, pictl.PI() - 0.1 * pictl.StatePower())
    assert out.value == pytest.approx(ref.value, abs=1e-7)


def test_unstable_world_starts_from_a_stabilising_controller() -> None:
    loop = pictl.random_loop(5, 3, seed=2, spectral_radius=1.3)
    out = local_optimum(loop, pictl.PI() - 0.2 * pictl.StatePower())
    assert out.converged and float(pictl.spectral_radius(loop.T + loop.V @ out.C)) < 1.0


def test_evaluator_returns_none_outside_the_stable_region() -> None:
    loop = under_actuated(3, 1, 0)
    ev = Evaluator(loop, pictl.PI())
    assert ev.value_grad(np.full(3, 50.0)) is None
    assert ev.violation(np.full(3, 50.0)) == float("inf")


def test_evaluator_violation_of_a_zero_limit_is_a_number() -> None:
    """A zero limit is refused by the local routes, but the one violation measure stays a number."""
    loop = under_actuated(3, 1, 0)
    C = np.full(3, 0.1)
    ev = Evaluator(loop, pictl.PI(), (pictl.MotorPower() <= 0.0,))
    assert ev.violation(C) == float("inf")  # not NaN
    big = pictl.LinearLoop(0.9 * np.eye(2), np.eye(2), 1e8 * np.eye(2))  # an excess of 5e8: no overflow warning
    assert Evaluator(big, pictl.PI(), (pictl.StatePower() <= 0.0,)).violation(np.zeros(4)) == float("inf")
    assert Evaluator(loop, pictl.PI(), (pictl.MotorPower() <= 0.0,)).violation(np.zeros(3)) == 0.0


def test_bad_arguments() -> None:
    loop = under_actuated(3, 1, 0)
    with pytest.raises(pictl.InvalidParameterError, match="method"):
        local_optimum(loop, pictl.PI(), method="newton")
    with pytest.raises(pictl.InvalidParameterError, match="budgets"):
        local_optimum(loop, pictl.PI(), (pictl.StatePower() <= 10.0,), method="lbfgs")
    with pytest.raises(pictl.InvalidParameterError, match="theta0"):
        local_optimum(loop, pictl.PI(), parameterization=pictl.Rotation())
    with pytest.raises(pictl.InvalidParameterError, match="C0"):
        local_optimum(loop, pictl.PI(), C0=np.full((1, 3), 50.0))


# -- issue 17, item 2: an unmoved start is no local optimum ------------------------------------------


def test_abnormal_line_search_at_the_start_is_not_a_local_optimum() -> None:
    # random_loop(30, 3, seed=0, rho=0.8), PI - 1e-6 Tr Sigma: L-BFGS-B's first unit step from C = 0
    # leaves the stable region; the start (value 10.99, |grad| = 18.3) used to come back "converged"
    loop = pictl.random_loop(30, 3, seed=0, spectral_radius=0.8)
    K = pictl.PI() - 1e-6 * pictl.StatePower()
    start_value = K.value(loop, np.zeros((3, 30)))
    assert start_value == pytest.approx(10.993332744199886, rel=1e-12)
    out = local_optimum(loop, K, C0=np.zeros((3, 30)))
    assert out.value > 12.24  # the scaled restarts move (one step along the gradient already gives 12.24)
    assert not out.converged  # the optimum sits at the stability boundary: no stationary point is reached
    assert "first-order conditions not met" in out.message
    assert out.grad_norm > 1.0


def test_restarted_line_search_converges_on_an_active_budget() -> None:
    # under_actuated(4, 2, 1): the augmented Lagrangian's inner L-BFGS-B ended ABNORMAL after 0
    # iterations in 30 of 40 rounds; the scaled restarts reach its KKT test
    loop = under_actuated(4, 2, 1)
    P = 0.95 * pictl.StatePower().value(loop, local_optimum(loop, pictl.PI() - 0.3 * pictl.StatePower()).C)
    out = local_optimum(loop, pictl.PI(), (pictl.StatePower() <= P,), method="auglag")
    assert out.converged, out.message
    assert out.grad_norm <= 1e-6 * (1 + abs(out.value))


def test_optimum_beyond_the_local_route_is_certified_by_the_lifted_one() -> None:
    """Under a tiny penalty the optimum sits where C-space solves lose accuracy (1 - rho ~ 1e-6)."""
    loop = pictl.random_loop(30, 3, seed=0, spectral_radius=0.8)
    with pytest.warns(pictl.AccuracyWarning, match="far from normal"):  # the exact value at the recovered C
        res = solvers.maximize(loop, pictl.PI() - 1e-6 * pictl.StatePower(), backend="cvxpy")
    # the local route stalls at the stability boundary (no claim from it, no polish rounds), and the
    # lifted Newton route, stopped at its iteration limit, is certified by its dual point
    assert res.status is solvers.Status.OPTIMAL, res.message
    assert res.route == "cspace+dual->newton"
    assert "stalled at the stability boundary" in res.message and "after 1 round(s)" in res.message
    assert "first-order conditions not met: gradient max-norm" in res.message
    assert res.value == pytest.approx(121.0942012, rel=1e-8)
    assert res.value <= res.bound <= res.value + 1e-6 * abs(res.value)


def test_an_end_point_at_the_accuracy_limit_is_named_in_the_message() -> None:
    loop = pictl.random_loop(8, 1, seed=0, spectral_radius=0.8)
    K = pictl.PI() - 1e-8 * pictl.StatePower()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pictl.AccuracyWarning)  # the iterates on the way warn as they go
        edge = newton_cg(loop, K, np.zeros((1, 8)), gtol=1e-6).C
        out = local_optimum(loop, K, method="lbfgs", C0=1.000000075 * edge, gtol=1e-6, max_iter=3)
    assert not out.converged
    assert "at the end point the Lyapunov solve for R" in out.message
    assert "first-order conditions not met" in out.message
