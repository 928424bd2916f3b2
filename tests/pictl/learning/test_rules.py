"""The rules' formulas (Eq. 27, 29, 30, 31, 32), their pairing with exact objectives, and the registry."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import pictl
from pictl import learning as L


def _obs(loop: pictl.LinearLoop, s: np.ndarray) -> L.Observation:
    return L.Observation.from_loop(loop, s)


# -- formulas -------------------------------------------------------------------------------------


def test_eq27_eq29_match_the_paper_formulas(general_loop: pictl.LinearLoop, general_C: np.ndarray) -> None:
    T, V = general_loop.T, general_loop.V
    R = T + V @ general_C
    Q = np.eye(3) - R @ R.T
    Qi = np.linalg.inv(Q)
    eps, lam = 0.02, 0.005
    gamma = 1 - lam / eps
    np.testing.assert_allclose(L.eq27(eps).expected_update(general_loop, general_C), eps * V.T @ Qi @ R, rtol=1e-12)
    expected29 = eps * V.T @ Qi @ Qi @ (gamma * np.eye(3) - R @ R.T) @ R
    np.testing.assert_allclose(L.eq29(eps, lam).expected_update(general_loop, general_C), expected29, rtol=1e-11)
    assert L.eq29(eps, lam).gamma == pytest.approx(0.75)


def test_eq29_is_eq28_gradient_of_eq19_eq20(normal_loop: pictl.LinearLoop) -> None:
    """Appendix 8.2: Eq. 29 = eps grad[-1/2 ln det(I - RR^T)] - lam grad[1/2 Tr (I - RR^T)^-1] (any R)."""
    rng = np.random.default_rng(3)
    C = 0.05 * rng.standard_normal((2, 2))
    eps, lam, h = 0.01, 0.003, 1e-6

    def K(Cm: np.ndarray) -> float:
        R = normal_loop.closed_loop(Cm)
        return eps * float(pictl.isotropic_pi(R)) - lam * 0.5 * float(pictl.isotropic_state_power(R))

    fd = np.zeros((2, 2))
    for idx in np.ndindex(2, 2):
        E = np.zeros((2, 2))
        E[idx] = h
        fd[idx] = (K(C + E) - K(C - E)) / (2 * h)
    np.testing.assert_allclose(L.eq29(eps, lam).expected_update(normal_loop, C), fd, rtol=1e-6, atol=1e-10)


def test_eq30_mean_is_eps_V_sigma_R(general_loop: pictl.LinearLoop, general_C: np.ndarray) -> None:
    R = general_loop.closed_loop(general_C)
    Sigma = pictl.stationary_covariance(R, general_loop.noise_covariance)
    np.testing.assert_allclose(
        L.eq30(0.01).expected_update(general_loop, general_C), 0.01 * general_loop.V.T @ Sigma @ R, rtol=1e-12
    )
    np.testing.assert_allclose(
        L.eq32(0.01, 0.2).expected_update(general_loop, general_C),
        0.01 * general_loop.V.T @ Sigma @ R - 0.2 * general_C,
        rtol=1e-12,
    )


def test_eq30_single_step_formula(general_loop: pictl.LinearLoop, general_C: np.ndarray) -> None:
    s = np.array([0.3, -1.2, 0.7])
    R = general_loop.closed_loop(general_C)
    dC, state = L.eq30(0.05).update(L.eq30(0.05).init(general_C), _obs(general_loop, s))
    np.testing.assert_allclose(dC, 0.05 * general_loop.V.T @ np.outer(s, s) @ R, rtol=1e-12)
    np.testing.assert_allclose(state.C, general_C + dC)
    assert state.step == 1


@given(
    st.lists(st.floats(-3, 3), min_size=3, max_size=3),
    st.lists(st.floats(-0.5, 0.5), min_size=6, max_size=6),
)
def test_eq31_hebbian_equals_eq30(s: list[float], c: list[float]) -> None:
    """Sec 6.2.2: a~ = V^T s, s~ = R^T s, dC_ij = eps a~_i s~_j is Eq. 30."""
    rng = np.random.default_rng(0)
    loop = pictl.LinearLoop(0.3 * rng.standard_normal((3, 3)), rng.standard_normal((3, 2)), np.eye(3))
    C = np.array(c).reshape(2, 3)
    obs = _obs(loop, np.array(s))
    d30, _ = L.eq30(0.1).update(L.RuleState(C), obs)
    d31, _ = L.eq31(0.1).update(L.RuleState(C), obs)
    np.testing.assert_allclose(d31, d30, rtol=1e-12, atol=1e-14)
    a_t = loop.V.T @ np.array(s)
    s_t = loop.closed_loop(C).T @ np.array(s)
    np.testing.assert_allclose(d31, 0.1 * np.outer(a_t, s_t), rtol=1e-12, atol=1e-14)


def test_eq31_equals_eq30_step_for_step_in_a_run(general_loop: pictl.LinearLoop, general_C: np.ndarray) -> None:
    """Same seed, same trajectory, down to the step where both leave the stable region (Eq. 30 has no maximum)."""
    for model, warmup in (("true", 0), ("rls", 100)):
        a, b = (
            L.simulate(
                general_loop, rule, general_C, 600, ensemble=3, seed=5, model=model, warmup=warmup, record_every=1
            )
            for rule in (L.eq30(0.002), L.eq31(0.002))
        )
        assert a.times.shape == b.times.shape and a.steps_done > 50
        np.testing.assert_allclose(b.C, a.C, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(b.states, a.states, rtol=1e-9, atol=1e-12)
        assert (a.diverged is None) == (b.diverged is None)
        if a.diverged is not None and b.diverged is not None:
            assert a.diverged.step == b.diverged.step


# -- pairing with exact objectives ---------------------------------------------------------------

PAIRED = [
    ("eq27", lambda: L.eq27(0.01)),
    ("eq29", lambda: L.eq29(0.01, 0.002)),
    ("eq30", lambda: L.eq30(0.01)),
    ("eq31", lambda: L.eq31(0.01)),
    ("eq32", lambda: L.eq32(0.01, 0.004)),
    ("gradient", lambda: L.gradient_ascent(pictl.PI() - 0.3 * pictl.StatePower(), 0.01)),
]


@pytest.mark.parametrize("name, make", PAIRED, ids=[p[0] for p in PAIRED])
@pytest.mark.parametrize("sigma2", [0.7, 2.5])
def test_expected_update_is_eps_times_paired_gradient_on_normal_R(name: str, make, sigma2: float) -> None:
    """On a normal R with D = sigma^2 I: expected_update == eps * paired_objective.gradient (exactly)."""
    rule = make()
    V = 1.5 * pictl.rotation(0.3)
    loop = pictl.LinearLoop(0.3 * pictl.rotation(0.4), V, 0.5 * sigma2 * np.eye(2), 0.5 * sigma2 / 2.25 * np.eye(2))
    C = 0.2 * pictl.rotation(0.9)
    assert pictl.is_normal(loop.closed_loop(C))
    K = rule.paired_objective(loop)
    np.testing.assert_allclose(rule.expected_update(loop, C), rule.eps * K.gradient(loop, C), rtol=1e-9, atol=1e-14)


def test_paired_objectives_spelled_out(normal_loop: pictl.LinearLoop) -> None:
    s2 = 0.7
    assert L.eq29(0.01, 0.002).paired_objective(normal_loop).weights().state == pytest.approx(
        -0.002 / (2 * 0.01 * s2)
    )
    assert L.eq30(0.01).paired_objective(normal_loop).weights().w == pytest.approx(s2)
    K32 = L.eq32(0.01, 0.004).paired_objective(normal_loop)
    assert K32.weights().decay == pytest.approx(-0.004 / 0.02)
    assert L.noise_scale(normal_loop) == pytest.approx(s2)
    assert L.normalized(L.eq30(0.01), 1.0).paired_objective(normal_loop) is None
    assert L.frozen().paired_objective(normal_loop) is None


def test_pairing_fails_off_normal(general_loop: pictl.LinearLoop, general_C: np.ndarray) -> None:
    """Off the normal, isotropic case Eq. 29 is not the exact gradient (the notes' erratum to Eq. 19/20)."""
    rule = L.eq29(0.01, 0.002)
    K = rule.paired_objective(general_loop)
    diff = rule.expected_update(general_loop, general_C) - rule.eps * K.gradient(general_loop, general_C)
    assert np.linalg.norm(diff) > 1e-4


# -- gradient ascent, parameterised -----------------------------------------------------------------


def test_gradient_ascent_on_rotation_parameters() -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), pictl.cases.oscillator_noise(0.4))
    K = pictl.PI() - 0.2 * pictl.StatePower()
    rule = L.gradient_ascent(K, 0.05, pictl.Rotation())
    state = rule.init(np.array([0.4, 0.3]))
    np.testing.assert_allclose(state.C, 0.4 * pictl.rotation(0.3))
    _, g = K.parameter_gradient(loop, pictl.Rotation(), state.theta)
    dC, new = rule.expected_step(loop, state)
    np.testing.assert_allclose(new.theta, state.theta + 0.05 * g)
    np.testing.assert_allclose(new.C, pictl.Rotation().matrix(new.theta))
    np.testing.assert_allclose(dC, new.C - state.C)
    # a matrix C0 of the form c U(phi) is converted
    np.testing.assert_allclose(rule.init(0.4 * pictl.rotation(0.3)).theta, [0.4, 0.3])
    with pytest.raises(pictl.InvalidParameterError, match="c U\\(phi\\)"):
        rule.init(np.array([[0.4, 0.1], [0.0, 0.4]]))


# -- normalisation ---------------------------------------------------------------------------------


def test_normalized_rescales_every_step(general_loop: pictl.LinearLoop, general_C: np.ndarray) -> None:
    rule = L.normalized(L.eq30(0.05), 0.8)
    state = rule.init(general_C)
    assert np.linalg.norm(state.C) == pytest.approx(0.8)
    rng = np.random.default_rng(0)
    for _ in range(5):
        dC, new = rule.update(state, _obs(general_loop, rng.standard_normal(3)))
        assert np.linalg.norm(new.C) == pytest.approx(0.8)
        np.testing.assert_allclose(new.C, state.C + dC)
        state = new
    ens = rule.init(np.stack([general_C, 2 * general_C]))
    np.testing.assert_allclose(np.linalg.norm(ens.C, axis=(1, 2)), [0.8, 0.8])
    assert rule.name == "normalized(eq30)"


# -- registry -------------------------------------------------------------------------------------


def test_registry_names_and_make_rule() -> None:
    assert {"gradient", "eq27", "eq29", "eq30", "eq31", "eq32"} <= set(L.RULES)
    rule = L.make_rule({"name": "eq29", "eps": 0.01, "lam": 0.002})
    assert isinstance(rule, L.Rule) and rule.name == "eq29" and rule.gamma == pytest.approx(0.8)  # type: ignore[attr-defined]
    nested = L.make_rule({"name": "normalized", "rule": {"name": "eq30", "eps": 0.01}, "norm": 1.0})
    assert nested.name == "normalized(eq30)"
    g = L.make_rule({"name": "gradient", "objective": pictl.PI(), "eps": 0.1})
    assert g.name == "gradient"
    for name in ("eq27", "eq29", "eq30", "eq31", "eq32"):
        assert L.RULES[name] is getattr(L, name)
    with pytest.raises(pictl.InvalidParameterError, match="unknown rule"):
        L.make_rule({"name": "eq99", "eps": 0.1})
    with pytest.raises(pictl.InvalidParameterError, match="eq29"):
        L.make_rule({"name": "eq29", "eps": 0.1, "gamma": 0.3})


def test_rules_satisfy_the_protocol_and_print() -> None:
    for rule in (L.eq27(0.1), L.eq29(0.1, 0.01), L.eq30(0.1), L.eq31(0.1), L.eq32(0.1, 0.1), L.frozen()):
        assert isinstance(rule, L.Rule)
        assert rule.name in repr(rule)
    assert "eps=0.1" in repr(L.eq29(0.1, 0.01)) and "lam=0.01" in repr(L.eq29(0.1, 0.01))
    assert L.eq30(0.1).stochastic and not L.eq29(0.1, 0.01).stochastic


def test_eq27_outside_domain(normal_loop: pictl.LinearLoop) -> None:
    """Eq. 27/29 need all eigenvalues of R R^T below 1: the mean update raises, online updates are skipped."""
    R_target = np.array([[0.5, 3.0], [0.0, 0.4]])  # stable but |R|_2 > 1
    C = np.linalg.solve(normal_loop.V, R_target - normal_loop.T)
    R = normal_loop.closed_loop(C)
    assert pictl.spectral_radius(R) < 1 < np.linalg.norm(R, 2)
    with pytest.raises(pictl.DivergenceError, match="R R\\^T"):
        L.eq27(0.01).expected_update(normal_loop, C)
    dC, st = L.eq29(0.01, 0.002).update(L.RuleState(C), _obs(normal_loop, np.ones(2)))
    assert np.all(dC == 0) and st.skipped == 1


def test_rule_methods_reject_wrong_state_and_observation_types() -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    K = pictl.PI() - 0.1 * pictl.StatePower()
    for rule in (L.eq29(0.01, 0.002), L.eq30(0.01), L.gradient_ascent(K, 0.01), L.normalized(L.eq30(0.01), 1.0)):
        st = rule.init(0.1 * np.eye(2))
        with pytest.raises(pictl.PictlError, match="state must be a pictl.learning.RuleState"):
            rule.update("x", None)
        with pytest.raises(pictl.PictlError, match="obs must be a pictl.learning.Observation"):
            rule.update(st, "x")
        with pytest.raises(pictl.PictlError, match="state must be a pictl.learning.RuleState"):
            rule.expected_step(loop, 3)
        with pytest.raises(pictl.PictlError, match="C0"):
            rule.init([["a"]])
    with pytest.raises(pictl.PictlError, match="loop must be a pictl.LinearLoop"):
        L.noise_scale("x")
    with pytest.raises(pictl.PictlError, match="C0"):
        L.gradient_ascent(K, 0.01, L.FixedGainRotation(0.3)).init(1 + 2j)


@pytest.mark.parametrize("name", [["eq29"], {"eq29": 1}, 3, None, b"eq29"])
def test_make_rule_refuses_a_name_that_is_not_a_string(name: object) -> None:
    with pytest.raises(pictl.InvalidParameterError, match="the rule name must be a string, got .*expected one of"):
        L.make_rule({"name": name, "eps": 0.01})  # a list or a dict gave TypeError: unhashable
    with pytest.raises(pictl.InvalidParameterError, match="the rule name must be a string"):
        L.make_rule({"name": "normalized", "rule": {"name": name}, "norm": 1.0})


RULE_MAKERS = [
    lambda: L.eq27(0.01),
    lambda: L.eq29(0.01, 0.002),
    lambda: L.eq30(0.01),
    lambda: L.eq31(0.01),
    lambda: L.eq32(0.01, 0.001),
    lambda: L.gradient_ascent(pictl.PI() - 0.1 * pictl.StatePower(), 0.01),
    lambda: L.normalized(L.eq30(0.01), 1.0),
    lambda: L.frozen(),
]


@pytest.mark.parametrize("make", RULE_MAKERS, ids=["eq27", "eq29", "eq30", "eq31", "eq32", "gradient", "normalized",
                                                   "frozen"])
def test_update_refuses_a_state_that_does_not_fit_the_observation(make) -> None:
    rule = make()
    loop22 = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    state23 = L.RuleState(0.1 * np.ones((2, 3)))
    with pytest.raises(pictl.ShapeError, match=r"state.C has shape \(2, 3\), .*must have shape \(2, 2\)"):
        rule.update(state23, L.Observation.from_loop(loop22, np.zeros(2)))  # a broadcast ValueError before
    ens = rule.init(0.1 * np.eye(2)).broadcast(4)
    with pytest.raises(pictl.ShapeError, match=r"state.C has shape \(4, 2, 2\), .*must have shape \(3, 2, 2\)"):
        rule.update(ens, L.Observation.from_loop(loop22, np.ones((3, 2))))  # 4 controllers, 3 robots' states
    dC, new = rule.update(ens, L.Observation.from_loop(loop22, np.ones((4, 2))))
    assert dC.shape == (4, 2, 2) and new.C.shape == (4, 2, 2)
