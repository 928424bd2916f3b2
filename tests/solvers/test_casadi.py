"""CasADi + IPOPT backend: reference problems with known optima, statuses, cache, bad input.

Reference problems: full actuation in closed form, the paper's resonance and magic-circle
cases over ``(c, phi)`` of ``C = c U(phi)`` (Sec 4.2, 4.3), a tau = 2 objective checked by
its exact pictl gradient, active budgets. The hand-derived NLP derivatives are checked
against CasADi's own AD.
"""

from __future__ import annotations

import dataclasses
import itertools

import casadi as ca
import numpy as np
import pytest

import pictl
import solvers
import solvers._options
import solvers.casadi
import solvers.casadi.run
from solvers import Status
from solvers.casadi import CASADI, CasadiOptions
from solvers.casadi.model import ModelSpec, TriIndex, build_model

# -- helpers -----------------------------------------------------------------------------------------


def random_loop(n: int, m: int, seed: int, scale: float = 0.5) -> pictl.LinearLoop:
    """A seeded random loop with a stable world and anisotropic sensor noise."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    return pictl.LinearLoop(
        scale * rng.standard_normal((n, n)) / np.sqrt(n), rng.standard_normal((n, m)), np.eye(n) + 0.2 * A @ A.T / n
    )


def full_actuation(n: int, sigma: float, seed: int) -> pictl.LinearLoop:
    rng = np.random.default_rng(seed)
    return pictl.LinearLoop(0.2 * rng.standard_normal((n, n)), np.eye(n), sigma**2 * np.eye(n))


def wrap(phi: float) -> float:
    return float((phi + np.pi) % (2 * np.pi) - np.pi)


def random_stable_controllers(loop: pictl.LinearLoop, k: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out: list[np.ndarray] = []
    while len(out) < k:
        C = rng.standard_normal((loop.m, loop.n)) * rng.uniform(0.05, 0.6)
        if pictl.spectral_radius(loop.T + loop.V @ C) < 0.95:
            out.append(C)
    return out


# -- derivatives of the NLP against CasADi's AD ---------------------------------------------------------


def _reference_functions(spec: ModelSpec, cexpr: object) -> ca.Function:
    """The same NLP written naively in SX (ln det by ca.det), differentiated by CasADi."""
    n, m, tm = spec.n, spec.m, spec.tau_max
    tri = TriIndex(n)
    x = ca.SX.sym("x", spec.n_theta + tri.size)
    p = ca.SX.sym("p", 2 * n * n + n * m + spec.n_weights)
    T = ca.reshape(p[: n * n], n, n)
    V = ca.reshape(p[n * n : n * n + n * m], n, m)
    D = ca.reshape(p[n * n + n * m : 2 * n * n + n * m], n, n)
    w = p[2 * n * n + n * m :]
    th = x[: spec.n_theta]
    C = ca.reshape(th, m, n) if cexpr is None else cexpr(th)  # type: ignore[operator]
    S = ca.reshape(ca.mtimes(ca.SX(tri.P), x[spec.n_theta :]), n, n)
    R = T + V @ C
    K = 0.5 * ca.sum1(w[:tm]) * ca.log(ca.det(S)) + w[tm] * ca.trace(S)
    K += w[tm + 1] * ca.trace(C @ S @ C.T) + w[tm + 2] * ca.sumsqr(C)
    Om = D
    for k in range(2, tm + 1):
        Om = D + R @ Om @ R.T
        K -= 0.5 * w[k - 1] * ca.log(ca.det(Om))
    f = -K
    budget = {"state": ca.trace(S), "motor": ca.trace(C @ S @ C.T), "decay": ca.sumsqr(C)}
    g = ca.vertcat(ca.vec(S - R @ S @ R.T - D)[tri.up], *[budget[k] for k in spec.budgets])
    lf = ca.SX.sym("lf")
    lg = ca.SX.sym("lg", g.shape[0])
    H = ca.hessian(lf * f + ca.dot(lg, g), x)[0]
    return ca.Function("ref", [x, p, lf, lg], [f, ca.gradient(f, x), g, ca.jacobian(g, x), H])


def _rotation(theta: ca.SX) -> ca.SX:
    c, ph = theta[0], theta[1]
    return c * ca.vertcat(ca.horzcat(ca.cos(ph), -ca.sin(ph)), ca.horzcat(ca.sin(ph), ca.cos(ph)))


@pytest.mark.parametrize(
    "n, m, tau_max, budgets, rotation",
    [
        (3, 2, 1, (), False),
        (3, 2, 3, ("state", "motor", "decay"), False),
        (4, 4, 2, ("motor",), False),
        (3, 1, 4, ("state",), False),
        (2, 2, 3, ("state", "motor", "decay"), True),
    ],
)
def test_hand_derived_derivatives_match_casadi_ad(
    n: int, m: int, tau_max: int, budgets: tuple[str, ...], rotation: bool
) -> None:
    n_theta = 2 if rotation else m * n
    spec = ModelSpec(n, m, ("rotation",) if rotation else ("full",), n_theta, tau_max, budgets, (("print_level", 0),))
    cexpr = _rotation if rotation else None
    model = build_model(spec, cexpr)
    ref = _reference_functions(spec, cexpr)
    rng = np.random.default_rng(n + 10 * tau_max)
    A, B = rng.standard_normal((n, n)), rng.standard_normal((n, n))
    p = model.pack_params(
        0.3 * rng.standard_normal((n, n)),
        rng.standard_normal((n, m)),
        A @ A.T + n * np.eye(n),
        rng.standard_normal(spec.n_weights),
    )
    x = np.concatenate([rng.standard_normal(n_theta), model.tri.pack(B @ B.T + n * np.eye(n))])
    lam_f, lam_g = 0.7, rng.standard_normal(model.n_g)
    f_ref, gf_ref, g_ref, jg_ref, h_ref = (np.array(v) for v in ref(x, p, lam_f, lam_g))
    f, gf = (np.array(v) for v in model.solver.get_function("nlp_grad_f")(x, p))
    g, jg = (np.array(v) for v in model.solver.get_function("nlp_jac_g")(x, p))
    h = np.array(model.solver.get_function("nlp_hess_l")(x, p, lam_f, lam_g))
    h = h + np.triu(h, 1).T

    def close(a: np.ndarray, b: np.ndarray) -> None:
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-11 * max(1.0, float(np.max(np.abs(b)))))

    close(f, f_ref)
    close(gf.ravel(), gf_ref.ravel())
    close(g, g_ref)
    close(jg, jg_ref)
    close(h, h_ref)


# -- reference problems ------------------------------------------------------------------------------------


@pytest.mark.parametrize("n, sigma, lam", [(3, 0.5, 0.4), (4, 1.0, 0.1), (2, 0.3, 0.05)])
def test_full_actuation_closed_form(n: int, sigma: float, lam: float) -> None:
    """V = I, D = sigma^2 I: every Sigma >= D is reachable (R = (Sigma - D)^(1/2) Sigma^(-1/2)), so the
    optimum of 1/2 ln det Sigma - 1/2 ln det D - lam Tr Sigma is Sigma* = max(1/(2 lam), sigma^2) I with
    value n/2 ln(Sigma*/sigma^2) - lam n Sigma*."""
    loop = full_actuation(n, sigma, seed=n)
    K = pictl.PI() - lam * pictl.StatePower()
    r = solvers.maximize(loop, K, "casadi", starts=4)
    s_star = max(1.0 / (2.0 * lam), sigma**2)
    assert r.status is Status.LOCAL_OPTIMUM
    assert "local" in r.message
    assert r.value == pytest.approx(n / 2 * np.log(s_star / sigma**2) - lam * n * s_star, abs=1e-6)
    np.testing.assert_allclose(r.Sigma, s_star * np.eye(n), atol=1e-5)
    assert r.value == K.value(loop, r.C)  # the exact pictl objective, not IPOPT's number
    np.testing.assert_allclose(r.R, loop.T + loop.V @ r.C)
    assert r.backend == "casadi" and r.bound is None and r.iterations is not None and r.solve_time > 0


def test_full_actuation_optimum_at_zero_gain() -> None:
    """1/(2 lam) < sigma^2: the optimum is R = 0 (Sigma = D), value -lam n sigma^2."""
    n, sigma, lam = 3, 1.0, 2.0
    loop = full_actuation(n, sigma, seed=5)
    r = solvers.maximize(loop, pictl.PI() - lam * pictl.StatePower(), "casadi", starts=3)
    assert r.status is Status.LOCAL_OPTIMUM
    assert r.value == pytest.approx(-lam * n * sigma**2, rel=1e-12)
    np.testing.assert_allclose(r.R, 0.0, atol=1e-9)  # measured 2.4e-13


@pytest.mark.parametrize("w, omega", [(0.5, 0.7), (0.4, -2.0)])
def test_resonance_phi_star_is_omega(w: float, omega: float) -> None:
    """Sec 4.2: R = c U(phi) + w U(omega), D = I: PI = -ln(1 - mu), mu = c^2 + w^2 + 2 c w cos(phi - omega),
    maximal at phi = omega for fixed c."""
    c = 0.3
    loop = pictl.LinearLoop(w * pictl.rotation(omega), np.eye(2), np.eye(2))
    r = solvers.maximize(loop, pictl.PI(), "casadi", parameterization=pictl.Rotation(), fixed={"c": c}, starts=4)
    assert r.status is Status.LOCAL_OPTIMUM
    c_opt, phi_opt = r.stats["theta"]
    assert c_opt == c
    assert wrap(phi_opt - omega) == pytest.approx(0.0, abs=1e-6)
    assert r.value == pytest.approx(pictl.cases.resonance_pi(c, omega, w, omega), abs=1e-9)
    np.testing.assert_allclose(r.C, pictl.Rotation().matrix(r.stats["theta"]))


def test_resonance_bounded_gain_goes_to_its_bound() -> None:
    w, omega = 0.5, 0.7
    loop = pictl.LinearLoop(w * pictl.rotation(omega), np.eye(2), np.eye(2))
    r = solvers.maximize(loop, pictl.PI(), "casadi", parameterization=pictl.Rotation(), bounds={"c": (0.0, 0.3)})
    assert r.status is Status.LOCAL_OPTIMUM
    c_opt, phi_opt = r.stats["theta"]
    assert c_opt == pytest.approx(0.3, abs=1e-6)
    assert wrap(phi_opt - omega) == pytest.approx(0.0, abs=1e-4)
    assert r.value == pytest.approx(pictl.cases.resonance_pi(0.3, omega, w, omega), abs=1e-6)


def test_magic_circle_phi_star() -> None:
    """Sec 4.3 with omega = 0.5, c = 0.2, w = 0.1: phi* ~ -0.52 with these rotation conventions."""
    ref = pictl.cases.magic_circle_optimum(0.5, c=0.2, w=0.1)
    loop = pictl.LinearLoop(0.1 * pictl.cases.magic_circle(0.5), np.eye(2), np.eye(2))
    r = solvers.maximize(
        loop, pictl.PI(), "casadi", parameterization=pictl.Rotation(), fixed={"c": 0.2}, return_all=True
    )
    assert r.status is Status.LOCAL_OPTIMUM
    assert wrap(r.stats["theta"][1]) == pytest.approx(ref.phi_star, abs=1e-5)
    assert wrap(r.stats["theta"][1]) == pytest.approx(-0.52, abs=5e-3)
    assert r.value == pytest.approx(ref.pi_star, abs=1e-10)
    assert len(r.local_optima) == 1  # one maximum per period: all starts agree
    # and the exact gradient in phi vanishes there
    _, g = pictl.PI().parameter_gradient(loop, pictl.Rotation(), r.stats["theta"])
    assert abs(g[1]) < 1e-6


def test_tau2_optimum_is_stationary_and_beats_random_points() -> None:
    loop = random_loop(3, 2, seed=11)
    K = pictl.PI(tau=2) - 0.1 * pictl.StatePower()
    r = solvers.maximize(loop, K, "casadi", starts=6)
    assert r.status is Status.LOCAL_OPTIMUM
    assert np.linalg.norm(K.gradient(loop, r.C)) < 1e-5  # KKT of the unconstrained problem in C
    values = [K.value(loop, C) for C in random_stable_controllers(loop, 30, seed=3)]
    assert r.value >= max(values)
    assert r.value == K.value(loop, r.C)


def test_mixed_objective_motor_power_weight_decay_tau3() -> None:
    loop = random_loop(4, 2, seed=12)
    K = (
        0.5 * pictl.PI()
        + pictl.PI(tau=3)
        - 0.05 * pictl.StatePower()
        - 0.1 * pictl.MotorPower()
        - 0.01 * pictl.WeightDecay()
    )
    r = solvers.maximize(loop, K, "casadi", starts=6)
    assert r.status is Status.LOCAL_OPTIMUM
    assert np.linalg.norm(K.gradient(loop, r.C)) < 1e-5
    assert r.value == K.value(loop, r.C)


def test_under_actuated_optimum_is_stationary() -> None:
    """The n = 3, m = 1, D = I loop kind of docs/math.md (Sec 5): IPOPT reaches a KKT point of the exact objective."""
    loop = random_loop(3, 1, seed=13)
    K = pictl.PI() - 0.2 * pictl.StatePower()
    r = solvers.maximize(loop, K, "casadi", starts=6)
    assert r.status is Status.LOCAL_OPTIMUM
    assert np.linalg.norm(K.gradient(loop, r.C)) < 1e-6


# -- budgets -----------------------------------------------------------------------------------------------


def test_state_budget_is_active_at_the_optimum() -> None:
    loop = random_loop(3, 2, seed=14)
    P = 2.0 * float(np.trace(loop.noise_covariance))
    r = solvers.maximize(loop, pictl.PI(), "casadi", constraints=[pictl.StatePower() <= P], starts=4)
    assert r.status is Status.LOCAL_OPTIMUM
    assert np.trace(r.Sigma) == pytest.approx(P, abs=1e-6)
    assert np.trace(pictl.stationary_covariance(r.R, loop.noise_covariance)) == pytest.approx(P, abs=1e-6)


def test_motor_budget_is_active_at_the_optimum() -> None:
    loop = pictl.LinearLoop(random_loop(3, 2, seed=15).T, random_loop(3, 2, seed=15).V, np.eye(3), 0.1 * np.eye(2))
    P = 1.5
    r = solvers.maximize(loop, pictl.PI() - 0.05 * pictl.StatePower(), "casadi", constraints=[pictl.MotorPower() <= P])
    assert r.status is Status.LOCAL_OPTIMUM
    assert pictl.MotorPower().value(loop, r.C) == pytest.approx(P, abs=1e-6)  # includes Tr Sk


def test_budget_below_its_floor_is_infeasible() -> None:
    loop = random_loop(3, 2, seed=16)
    P = 0.5 * float(np.trace(loop.noise_covariance))
    r = solvers.maximize(loop, pictl.PI(), "casadi", constraints=[pictl.StatePower() <= P])
    assert r.status is Status.INFEASIBLE
    assert "least value" in r.message and r.C is None and r.value is None
    floor = pictl.least_power(loop, pictl.StatePower())[0]
    assert floor >= float(np.trace(loop.noise_covariance))  # the exact floor is above Tr D (Sigma - D >= 0)


# -- multistart, starts, cache ------------------------------------------------------------------------------


def test_user_start_comes_first_and_return_all_lists_distinct_optima() -> None:
    loop = full_actuation(3, 0.5, seed=1)
    K = pictl.PI(tau=2) - 0.3 * pictl.StatePower()
    C0 = random_stable_controllers(loop, 1, seed=4)[0]
    r = solvers.maximize(loop, K, "casadi", starts=10, initial=[C0], return_all=True)
    assert r.status is Status.LOCAL_OPTIMUM
    assert r.stats["starts"][0]["origin"] == "initial" and len(r.stats["starts"]) == 10
    opt = r.local_optima
    assert opt[0].value == r.value
    assert all(a.value >= b.value for a, b in itertools.pairwise(opt))
    assert len({round(o.value, 6) for o in opt}) == len(opt)  # one entry per optimum
    for o in opt:
        assert o.value == pytest.approx(K.value(loop, o.C), abs=1e-12)


def test_seeded_multistart_is_reproducible() -> None:
    loop = random_loop(3, 2, seed=17)
    K = pictl.PI() - 0.1 * pictl.StatePower()
    a = solvers.maximize(loop, K, "casadi", starts=3, seed=5)
    b = solvers.maximize(loop, K, "casadi", starts=3, seed=5)
    np.testing.assert_array_equal(a.C, b.C)


def test_resolve_with_new_model_reuses_the_cached_solver() -> None:
    solvers.casadi.clear_cache()
    K = pictl.PI() - 0.1 * pictl.StatePower()
    r1 = solvers.maximize(random_loop(4, 2, seed=18), K, "casadi", starts=2)
    info = solvers.casadi.cache_info()
    assert (info["misses"], info["hits"], info["size"]) == (1, 0, 1)
    assert not r1.stats["cache_hit"] and r1.stats["build_time"] > 0
    loop2 = random_loop(4, 2, seed=19)  # new T, V, D, same shape
    r2 = solvers.maximize(loop2, pictl.PI() - 0.3 * pictl.StatePower(), "casadi", starts=2)  # new weight too
    info = solvers.casadi.cache_info()
    assert (info["misses"], info["hits"], info["size"]) == (1, 1, 1)
    assert r2.stats["cache_hit"] and r2.stats["build_time"] == 0.0
    assert r2.status is Status.LOCAL_OPTIMUM
    # a budget changes the structure: a new model
    solvers.maximize(loop2, pictl.PI(), "casadi", constraints=[pictl.StatePower() <= 20.0], starts=1)
    assert solvers.casadi.cache_info()["misses"] == 2


def test_warm_resolve_after_a_small_model_change() -> None:
    loop = random_loop(5, 2, seed=20)
    K = pictl.PI() - 0.1 * pictl.StatePower()
    r = solvers.maximize(loop, K, "casadi", starts=2)
    loop2 = loop.with_model(loop.T * 1.01, loop.V * 0.99)
    cold = solvers.maximize(loop2, K, "casadi", starts=1, initial=[r.C])
    warm = solvers.maximize(loop2, K, "casadi", starts=1, initial=[r.C], warm=True)
    assert warm.status is Status.LOCAL_OPTIMUM
    assert warm.value == pytest.approx(cold.value, abs=1e-8)


# -- statuses ------------------------------------------------------------------------------------------------


def test_iteration_limit_is_failed_with_a_message() -> None:
    loop = random_loop(3, 2, seed=21)
    r = solvers.maximize(loop, pictl.PI() - 0.1 * pictl.StatePower(), "casadi", max_iter=1, starts=2)
    assert r.status is Status.FAILED and not r.ok
    assert "iteration limit" in r.message and "max_iter=1" in r.message
    assert r.stats["return_status"] == "Maximum_Iterations_Exceeded"
    assert r.value is None and r.C is None


@pytest.mark.parametrize(
    "objective",
    [pictl.PI(), pictl.PI() - 0.5 * pictl.WeightDecay(), pictl.PI(tau=2) + pictl.PI()],
    ids=["pi", "pi-weight-decay", "pi1+pi2"],
)
def test_no_penalty_no_budget_is_unbounded(objective: pictl.Objective) -> None:
    loop = full_actuation(2, 1.0, seed=2)
    r = solvers.maximize(loop, objective, "casadi")
    assert r.status is Status.UNBOUNDED
    assert "spectral radius" in r.message and r.stats == {}  # decided without solving


def test_unbounded_detected_by_divergence_with_a_free_gain() -> None:
    loop = pictl.LinearLoop(0.5 * pictl.rotation(0.7), np.eye(2), np.eye(2))
    r = solvers.maximize(loop, pictl.PI(), "casadi", parameterization=pictl.Rotation(), starts=3)
    assert r.status is Status.UNBOUNDED
    assert "rho(R)" in r.message


def test_weight_decay_budget_can_bound_pi() -> None:
    """||C||_F^2 <= P < (1 - ||T||_2)^2 keeps rho(R) <= ||T||_2 + ||C||_2 < 1: bounded, solved."""
    loop = pictl.LinearLoop(0.3 * pictl.rotation(0.4), np.eye(2), np.eye(2))
    r = solvers.maximize(loop, pictl.PI(), "casadi", constraints=[pictl.WeightDecay() <= 0.25], starts=3)
    assert r.status is Status.LOCAL_OPTIMUM
    assert np.sum(r.C**2) == pytest.approx(0.25, abs=1e-6)


def test_exceptions_inside_casadi_become_failed(monkeypatch: pytest.MonkeyPatch) -> None:
    def boom(*args: object, **kwargs: object) -> None:
        raise RuntimeError("simulated IPOPT crash")

    monkeypatch.setattr(solvers.casadi.run, "_ipopt_once", boom)
    r = solvers.maximize(pictl.random_loop(2, 1, seed=22), pictl.PI() - pictl.StatePower(), "casadi", starts=2)
    assert r.status is Status.FAILED
    assert "simulated IPOPT crash" in r.message


def test_not_supported() -> None:
    loop = random_loop(2, 2, seed=23)
    assert CASADI.can_pose(loop, pictl.PI() - pictl.StatePower(), (), CasadiOptions()) is None
    reason = CASADI.can_pose(loop, pictl.PI(), (pictl.PI() <= 1.0,), CasadiOptions())
    assert reason is not None and "budget" in reason
    r = solvers.maximize(loop, pictl.PI(), "casadi", constraints=[pictl.PI() <= 1.0])
    assert r.status is Status.NOT_SUPPORTED

    class Opaque:
        names = ("a",)

        def matrix(self, theta: np.ndarray) -> np.ndarray:
            return theta[0] * np.eye(2)

    r = solvers.maximize(loop, pictl.PI() - pictl.StatePower(), "casadi", parameterization=Opaque())
    assert r.status is Status.NOT_SUPPORTED and "casadi_matrix" in r.message


def test_custom_parameterization_with_a_casadi_map() -> None:
    """C = g I (one gain) on a 2 x 2 loop: the optimum matches a fine 1-D scan of the exact objective."""

    class Gain:
        names = ("g",)

        def matrix(self, theta: np.ndarray) -> np.ndarray:
            return float(np.asarray(theta).reshape(-1)[0]) * np.eye(2)

        def casadi_matrix(self, theta: ca.SX) -> ca.SX:
            return theta[0] * ca.SX.eye(2)

    loop = random_loop(2, 2, seed=24)
    K = pictl.PI() - 0.2 * pictl.StatePower()
    r = solvers.maximize(loop, K, "casadi", parameterization=Gain(), starts=3)
    assert r.status is Status.LOCAL_OPTIMUM
    gs = np.linspace(-1.5, 1.5, 6001)
    vals = [K.value(loop, g * np.eye(2)) if pictl.spectral_radius(loop.T + g * loop.V) < 1 else -np.inf for g in gs]
    assert r.value >= max(vals) - 1e-7
    assert r.stats["theta"][0] == pytest.approx(gs[int(np.argmax(vals))], abs=1e-3)


def test_ipopt_is_silent(capfd: pytest.CaptureFixture[str]) -> None:
    loop = random_loop(3, 2, seed=25)
    solvers.maximize(loop, pictl.PI(tau=2) - 0.1 * pictl.StatePower(), "casadi", starts=4)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


# -- bad input -----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "options, match",
    [
        ({"starts": 0}, "starts"),
        ({"starts": 2.5}, "starts"),
        ({"starts": True}, "starts"),
        ({"seed": -1}, "seed"),
        ({"max_iter": -3}, "max_iter"),
        ({"tol": 0.0}, "tol"),
        ({"tol": float("nan")}, "tol"),
        ({"return_all": "yes"}, "return_all"),
        ({"solver": "ipopt"}, "valid options are starts"),
        ({"ipopt": {"mu_init": float("inf")}}, "finite"),
        ({"ipopt": ["tol"]}, "dict"),
        ({"ipopt": {"no_such_option": 1}}, "no_such_option"),
        ({"initial": "C"}, "initial"),
        ({"bounds": {"C[0,0]": (1.0, -1.0)}}, "lo > hi"),
        ({"bounds": {"c": (0.0, 1.0)}}, "unknown parameter"),
        ({"bounds": {"C[0,0]": (0.0,)}}, "pair"),
        ({"bounds": {"C[0,0]": (float("nan"), 1.0)}}, "bounds"),
        ({"fixed": {"C[0,0]": float("inf")}}, "finite"),
        ({"fixed": {"C[0,0]": 0.1}, "bounds": {"C[0,0]": (0.0, 1.0)}}, "both"),
    ],
)
def test_bad_options_raise_before_solving(options: dict, match: str) -> None:
    loop = pictl.random_loop(2, 1, seed=26)
    with pytest.raises(pictl.InvalidParameterError, match=match):
        solvers.maximize(loop, pictl.PI() - pictl.StatePower(), "casadi", **options)


def test_non_finite_top_level_option_raises() -> None:
    with pytest.raises(pictl.PictlError, match="finite"):
        solvers.maximize(pictl.random_loop(2, 1, seed=27), pictl.PI() - pictl.StatePower(), "casadi", tol=float("inf"))


@pytest.mark.parametrize("penalty", [pictl.StatePower(), pictl.MotorPower(), pictl.WeightDecay()])
def test_negative_penalty_coefficient_raises(penalty: pictl.Term) -> None:
    loop = pictl.random_loop(2, 1, seed=28)
    with pytest.raises(pictl.InvalidParameterError, match="lam"):
        solvers.maximize(loop, pictl.PI() + 0.1 * penalty, "casadi")


def test_negative_budget_is_rejected_by_pictl() -> None:
    with pytest.raises(pictl.InvalidParameterError, match="must be >= 0"):
        pictl.StatePower() <= -1.0  # noqa: B015


def test_bad_starts_raise() -> None:
    loop = pictl.random_loop(2, 1, seed=29)
    K = pictl.PI() - pictl.StatePower()
    with pytest.raises(pictl.ShapeError):
        solvers.maximize(loop, K, "casadi", initial=[np.zeros((2, 2))])
    with pytest.raises(pictl.NonFiniteError):
        solvers.maximize(loop, K, "casadi", initial=[np.full((1, 2), np.nan)])
    with pytest.raises(pictl.UnstableLoopError):
        solvers.maximize(loop, K, "casadi", initial=[np.full((1, 2), 50.0)])
    with pytest.raises(pictl.ShapeError):
        solvers.maximize(loop, K, "casadi", parameterization=pictl.Rotation())
    sq = pictl.random_loop(2, 2, seed=29)
    with pytest.raises(pictl.ShapeError):
        solvers.maximize(sq, K, "casadi", parameterization=pictl.Rotation(), initial=[[0.1, 0.2, 0.3]])


def test_casadi_options_huge_counts_and_bad_starts_are_pictl_errors() -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    K = pictl.PI() - 0.1 * pictl.StatePower()
    for kw, msg in (
        ({"starts": 10**12}, "option 'starts' must be an integer in"),
        ({"starts": 1e300}, "option 'starts' must be an integer in"),
        ({"max_iter": 2**40}, "option 'max_iter' must be an integer in"),
        ({"ipopt": {"max_iter": "x"}}, "option 'ipopt.max_iter' must be an integer"),
        ({"ipopt": {"max_iter": 10**400}}, "option 'ipopt.max_iter' must be an integer"),
        ({"initial": [["a", "b"], ["c", "d"]]}, "initial"),
        ({"initial": [np.array([[1 + 2j, 0], [0, 0]])]}, "initial"),
    ):
        with pytest.raises(pictl.PictlError, match=msg):
            solvers.maximize(loop, K, "casadi", **kw)
    with pytest.raises(pictl.PictlError, match=r"option 'seed' must be an integer in \[0, "):
        solvers.maximize(loop, K, "casadi", seed=-(10**400))


# -- starts near a slow uncontrollable mode (issue 10, item 3) ------------------------------------------------


def test_stable_loop_with_a_slow_uncontrollable_mode_gets_starts() -> None:
    """T = diag(0.99, 0.2), V = e2: the mode 0.99 is fixed, so no C has rho(T + V C) < 0.98 and
    pictl.stabilizing_controller returns C = 0. The starts must still be found, and the local
    optimum must be the certified one."""
    loop = pictl.LinearLoop(np.diag([0.99, 0.2]), np.array([[0.0], [1.0]]), np.eye(2))
    K = pictl.PI() - 0.1 * pictl.StatePower()
    assert np.array_equal(pictl.stabilizing_controller(loop), np.zeros((1, 2)))
    r = solvers.maximize(loop, K, "casadi", starts=4)
    assert r.status is Status.LOCAL_OPTIMUM, r.message
    assert r.route == "ipopt"
    ref = solvers.maximize(loop, K, "cvxpy")
    assert ref.status is Status.OPTIMAL
    assert r.value == pytest.approx(ref.value, abs=1e-7)


# -- IPOPT options: checked before any model is built, IPOPT's output captured --------------------------------


@pytest.mark.parametrize(
    "ipopt, match",
    [
        ({"mu_strategy": "bogus"}, r"option 'ipopt.mu_strategy' must be one of 'monotone', 'adaptive'"),
        ({"hessian_approximation": 3}, "option 'ipopt.hessian_approximation' must be one of"),
        ({"print_level": 20}, r"option 'ipopt.print_level' must be an integer in \[0, 12\]"),
        ({"acceptable_tol": "small"}, "option 'ipopt.acceptable_tol' must be a finite real number > 0"),
        ({"linear_solver": "ma999"}, "option 'ipopt.linear_solver' must be one of 'mumps'"),
        ({"no_such_option": 1}, "valid IPOPT options are .*mu_strategy"),
    ],
)
def test_bad_ipopt_options_raise_and_print_nothing(
    ipopt: dict, match: str, capfd: pytest.CaptureFixture[str]
) -> None:
    loop = pictl.random_loop(2, 1, seed=3)
    with pytest.raises(pictl.InvalidParameterError, match=match):
        solvers.maximize(loop, pictl.PI() - pictl.StatePower(), "casadi", ipopt=ipopt, starts=1)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_good_ipopt_options_are_passed_through(capfd: pytest.CaptureFixture[str]) -> None:
    loop = pictl.random_loop(3, 2, seed=4)
    K = pictl.PI() - 0.2 * pictl.StatePower()
    base = solvers.maximize(loop, K, "casadi", starts=2)
    r = solvers.maximize(loop, K, "casadi", starts=2,
                         ipopt={"mu_strategy": "adaptive", "ipopt.acceptable_tol": 1e-6, "max_iter": 300})
    assert r.status is Status.LOCAL_OPTIMUM and r.value == pytest.approx(base.value, abs=1e-7)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_what_ipopt_prints_is_captured_into_stats(capfd: pytest.CaptureFixture[str]) -> None:
    """print_level given through ipopt= (verbose off): the iterations go to stats, not to stdout."""
    loop = pictl.random_loop(2, 1, seed=5)
    r = solvers.maximize(loop, pictl.PI() - pictl.StatePower(), "casadi", starts=1, ipopt={"print_level": 5})
    out, _ = capfd.readouterr()
    assert out == ""
    assert r.ok and "iter" in r.stats.get("ipopt_output", "")


def test_casadi_options_are_a_typed_dataclass() -> None:
    opts = CasadiOptions()
    assert (opts.starts, opts.seed, opts.max_iter, opts.tol) == (8, 0, 500, 1e-8)
    parsed = solvers._options.parse_options("casadi", CasadiOptions, {"starts": 3.0, "ipopt": {"ipopt.tol": 1}})
    assert parsed.starts == 3 and isinstance(parsed.starts, int)
    assert parsed.ipopt == (("tol", 1.0),)
    with pytest.raises(dataclasses.FrozenInstanceError):
        opts.starts = 2  # type: ignore[misc]


def test_long_lead_times_run_over_c() -> None:
    """The lifted NLP unrolls tau steps (PI(500) took 111 s at n = 2, PI(100000) over 4 GB): auto
    goes over C above tau = 16, and the lifted NLP is not built beyond tau = 128."""
    from solvers.casadi.routes import AUTO_CSPACE_TAU, LIFTED_MAX_TAU

    loop = pictl.random_loop(2, 2, seed=0, spectral_radius=0.8)
    K = pictl.PI(AUTO_CSPACE_TAU + 1) - 0.1 * pictl.StatePower()
    r = solvers.maximize(loop, K, "casadi", starts=1)
    assert r.status is solvers.Status.LOCAL_OPTIMUM and r.route == "ipopt-cspace", r.message
    assert r.value == pytest.approx(-0.224335683686, rel=1e-9)
    short = solvers.maximize(loop, pictl.PI(AUTO_CSPACE_TAU) - 0.1 * pictl.StatePower(), "casadi", starts=1)
    assert short.route == "ipopt"
    long = pictl.PI(LIFTED_MAX_TAU + 1) - 0.1 * pictl.StatePower()
    refused = solvers.maximize(loop, long, "casadi", starts=1, method="lifted")
    assert refused.status is solvers.Status.NOT_SUPPORTED
    assert refused.message.startswith("the lifted NLP unrolls tau steps of the loop, and tau = 129 is beyond 128")
