"""CasADi + IPOPT in controller space (solvers/casadi/over_c.py): agreement with the L-BFGS route for tau >= 2,
budgets as IPOPT constraints, parameterisations, captured output, honest statuses."""

from __future__ import annotations

import numpy as np
import pytest

import pictl
import solvers
from solvers._local import local_optimum, random_stabilizing_starts
from solvers.casadi.over_c import solve_cspace


def loop_of(n: int, m: int, seed: int) -> pictl.LinearLoop:
    return pictl.random_loop(n, m, seed=seed, spectral_radius=0.6)


@pytest.mark.parametrize(("n", "m", "tau", "seed", "k"), [(4, 2, 2, 0, 8), (6, 2, 3, 1, 3), (6, 3, 1, 2, 3)])
def test_agrees_with_lbfgs(n: int, m: int, tau: int, seed: int, k: int) -> None:
    # (4, 2, tau = 2) has two local optima (-0.7428 and -0.6897): both routes must find the better one
    loop = loop_of(n, m, seed)
    obj = pictl.PI(tau) - 0.2 * pictl.StatePower()
    out = solve_cspace(loop, obj, starts=k, seed=seed)
    # the L-BFGS route from the same starts (C = 0 and seeded perturbations of it)
    C0 = np.zeros((m, n))
    starts = [C0, *random_stabilizing_starts(loop, k - 1, seed=seed, C0=C0)]
    ref = max(local_optimum(loop, obj, C0=C).value for C in starts)
    assert out.success and out.failed_starts == 0, out.message
    assert out.value == pytest.approx(ref, abs=1e-7)
    assert out.value == pytest.approx(obj.value(loop, out.C), abs=1e-14)


def test_budget_constraint_with_exact_gradient() -> None:
    loop = loop_of(4, 2, 1)
    P = 0.95 * pictl.StatePower().value(loop, local_optimum(loop, pictl.PI() - 0.3 * pictl.StatePower()).C)
    cons = (pictl.StatePower() <= P,)
    ref = local_optimum(loop, pictl.PI(), cons, method="slsqp")
    out = solve_cspace(loop, pictl.PI(), cons)
    assert out.success, out.message
    assert out.C is not None and pictl.StatePower().value(loop, out.C) <= P  # exactly (issue 17, item 3)
    assert out.value == pytest.approx(ref.value, abs=1e-6)


def test_budget_presolve_starts_ipopt_on_the_optimum() -> None:
    # strong duality gives the exact optimum: the budget at the optimum of PI - lam SP holds
    # the value v(lam) + lam P with multiplier lam
    loop = pictl.random_loop(12, 3, seed=4, spectral_radius=0.8)
    lam = 0.2
    pen = local_optimum(loop, pictl.PI() - lam * pictl.StatePower(), method="newton-cg")
    P = pictl.StatePower().value(loop, pen.C)
    exact = pen.value + lam * P
    cons = (pictl.StatePower() <= P,)
    out = solve_cspace(loop, pictl.PI(), cons, presolve=True)
    assert out.success, out.message
    assert out.starts[0].iterations <= 5  # IPOPT confirms the presolved KKT point
    assert out.value == pytest.approx(exact, rel=1e-9)
    assert out.C is not None and pictl.StatePower().value(loop, out.C) <= P
    alone = solve_cspace(loop, pictl.PI(), cons)
    assert alone.success and alone.value == pytest.approx(exact, rel=1e-7)
    assert alone.starts[0].iterations > out.starts[0].iterations


def test_budget_presolve_that_fails_leaves_ipopt_its_cold_start() -> None:
    # Tr Sigma >= Tr D for every controller: a budget below it cannot be met
    loop = loop_of(5, 2, 0)
    cons = (pictl.StatePower() <= 0.9 * float(np.trace(loop.noise_covariance)),)
    out = solve_cspace(loop, pictl.PI(), cons, presolve=True, max_iter=200)
    assert not out.success and out.C is None
    assert "every IPOPT start failed" in out.message


def test_budget_presolve_on_the_boundary_meets_the_budget_exactly() -> None:
    # the presolve meets the budget to its own tolerance (1e-9 relative): IPOPT would accept that
    # point as it is, so the presolve works under IPOPT's limit and the warm end point meets the
    # budget exactly (before: "every IPOPT start failed (Solve_Succeeded)")
    loop = pictl.random_loop(6, 2, seed=1, spectral_radius=0.85)
    obj, term = pictl.PI(3), pictl.MotorPower()
    lim = 0.95 * term.value(loop, local_optimum(loop, obj - 0.3 * term).C)
    out = solve_cspace(loop, obj, (term <= lim,), presolve=True)
    assert out.success, out.message
    assert out.C is not None and term.value(loop, out.C) <= lim
    cold = solve_cspace(loop, obj, (term <= lim,))
    assert cold.success and out.value == pytest.approx(cold.value, abs=1e-7)


def test_zero_limit_budget_is_no_crash() -> None:
    loop = loop_of(4, 2, 0)
    out = solve_cspace(loop, pictl.PI(), (pictl.MotorPower() <= 0.0,), presolve=True, max_iter=50)
    assert isinstance(out.success, bool)  # IPOPT ran cold: an outcome, not a ZeroDivisionError
    with pytest.raises(pictl.InvalidParameterError, match="limit 0"):
        local_optimum(loop, pictl.PI(), (pictl.MotorPower() <= 0.0,))


def test_parameterization() -> None:
    w, omega = 0.4, 0.8
    loop = pictl.LinearLoop(w * pictl.rotation(omega), np.eye(2), np.eye(2))
    obj = pictl.PI() - 0.3 * pictl.StatePower()
    out = solve_cspace(loop, obj, parameterization=pictl.Rotation(), theta0=[0.1, 0.3])
    ref = local_optimum(loop, obj, parameterization=pictl.Rotation(), theta0=[0.1, 0.3])
    assert out.success and out.theta is not None
    assert out.value == pytest.approx(ref.value, abs=1e-8)


def test_output_is_captured(capfd: pytest.CaptureFixture[str]) -> None:
    loop = loop_of(3, 1, 0)
    out = solve_cspace(loop, pictl.PI() - 0.2 * pictl.StatePower(), capture_log=True)
    printed = capfd.readouterr()
    assert "Ipopt" not in printed.out and "EXIT" not in printed.out
    assert "EXIT" in out.log


def test_iteration_limit_is_reported_as_failure() -> None:
    loop = loop_of(5, 2, 3)
    out = solve_cspace(loop, pictl.PI(2) - 0.2 * pictl.StatePower(), max_iter=2)
    assert not out.success and out.C is None
    assert out.starts[0].return_status == "Maximum_Iterations_Exceeded"
    assert "failed" in out.message


def test_bad_starts() -> None:
    with pytest.raises(pictl.InvalidParameterError, match="starts"):
        solve_cspace(loop_of(3, 1, 0), pictl.PI(), starts=0)


def test_presolve_reaches_the_same_optimum_with_few_ipopt_iterations() -> None:
    loop = loop_of(6, 2, 5)
    obj = pictl.PI(2) - 0.2 * pictl.StatePower()
    plain = solve_cspace(loop, obj)
    pre = solve_cspace(loop, obj, presolve=True)
    assert plain.success and pre.success
    assert pre.value == pytest.approx(plain.value, abs=1e-8)
    assert pre.starts[0].iterations < plain.starts[0].iterations


# -- the route inside the casadi backend -----------------------------------------------------------


def test_casadi_backend_picks_the_controller_space_by_size_and_agrees_with_the_certified_optimum() -> None:
    loop = pictl.random_loop(26, 3, seed=7, spectral_radius=0.8)
    obj = pictl.PI() - 0.1 * pictl.StatePower()
    res = solvers.maximize(loop, obj, backend="casadi", starts=1)
    assert res.route == "ipopt-cspace" and res.status is solvers.Status.LOCAL_OPTIMUM
    best = solvers.maximize(loop, obj, backend="cvxpy")
    assert best.status is solvers.Status.OPTIMAL
    assert res.value == pytest.approx(best.value, abs=1e-6 * (1 + abs(best.value)))
    assert res.value <= best.bound + 1e-9 * (1 + abs(best.bound))
    small = solvers.maximize(pictl.random_loop(4, 2, seed=1), obj, backend="casadi", starts=2)
    assert small.route == "ipopt"


def test_casadi_cspace_method_refuses_bounds_and_tau2_agrees_with_lifted() -> None:
    loop = pictl.random_loop(4, 2, seed=2, spectral_radius=0.6)
    obj = pictl.PI(2) - 0.2 * pictl.StatePower()
    lifted = solvers.maximize(loop, obj, backend="casadi", method="lifted", starts=8)
    cspace = solvers.maximize(loop, obj, backend="casadi", method="cspace", starts=8)
    assert cspace.route == "ipopt-cspace" and lifted.route == "ipopt"
    assert cspace.value == pytest.approx(lifted.value, abs=1e-6)
    with pytest.raises(pictl.InvalidParameterError, match="cspace"):
        solvers.maximize(pictl.random_loop(2, 2, seed=0), obj, backend="casadi", method="cspace",
                         fixed={"c": 0.1}, parameterization=pictl.Rotation())


def test_a_user_start_reaches_the_controller_space_route_unscrambled() -> None:
    # The route's variables are vec(C) column-major: a non-symmetric start read row-major was unstable.
    base = pictl.random_loop(50, 5, seed=3)
    loop = pictl.LinearLoop(base.T * (0.8 / np.linalg.norm(base.T, 2)), base.V, base.sensor_noise)
    K = pictl.PI() - 0.0656 * pictl.StatePower()
    ref = solvers.maximize(loop, K, "cvxpy")
    assert ref.status == "optimal" and ref.C is not None
    r = solvers.maximize(loop, K, "casadi", starts=1, initial=[ref.C])
    assert r.route == "ipopt-cspace" and r.status == "local_optimum"
    assert r.value == pytest.approx(ref.value, rel=1e-7)
