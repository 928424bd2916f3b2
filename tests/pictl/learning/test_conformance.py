"""Conformance suite run over every rule: shapes, determinism, and mean of stochastic steps."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

import pictl
from pictl import learning as L

RuleFactory = Callable[[], L.Rule]

MATRIX_RULES: list[tuple[str, RuleFactory]] = [
    ("gradient", lambda: L.gradient_ascent(pictl.PI() - 0.2 * pictl.StatePower(), 1e-3)),
    ("eq27", lambda: L.eq27(1e-3)),
    ("eq29", lambda: L.eq29(1e-3, 2e-4)),
    ("eq30", lambda: L.eq30(1e-3)),
    ("eq31", lambda: L.eq31(1e-3)),
    ("eq32", lambda: L.eq32(1e-3, 1e-3)),
    ("normalized-eq30", lambda: L.normalized(L.eq30(1e-4), 0.5)),
    ("normalized-eq29", lambda: L.normalized(L.eq29(1e-3, 2e-4), 0.5)),
    ("frozen", L.frozen),
]
ALL_RULES = MATRIX_RULES + [("gradient-rotation", lambda: L.gradient_ascent(pictl.PI(), 1e-3, pictl.Rotation()))]
STOCHASTIC = [r for r in MATRIX_RULES if r[1]().stochastic]


def _loop_and_C(name: str) -> tuple[pictl.LinearLoop, np.ndarray]:
    if name == "gradient-rotation":
        loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), pictl.cases.oscillator_noise(0.3))
        return loop, 0.4 * pictl.rotation(0.2)
    rng = np.random.default_rng(21)
    T = rng.standard_normal((3, 3))
    T *= 0.4 / np.linalg.norm(T, 2)
    loop = pictl.LinearLoop(T, rng.standard_normal((3, 2)), 0.5 * np.eye(3), 0.2 * np.eye(2))
    return loop, 0.05 * rng.standard_normal((2, 3))


@pytest.mark.parametrize("name, make", ALL_RULES, ids=[r[0] for r in ALL_RULES])
def test_shapes_single_and_ensemble(name: str, make: RuleFactory) -> None:
    rule = make()
    loop, C = _loop_and_C(name)
    n, m = loop.n, loop.m
    assert isinstance(rule, L.Rule) and isinstance(rule.name, str)
    state = rule.init(C)
    assert isinstance(state, L.RuleState) and state.C.shape == (m, n) and state.step == 0
    rng = np.random.default_rng(0)
    dC, new = rule.update(state, L.Observation.from_loop(loop, rng.standard_normal(n)))
    assert dC.shape == (m, n) and new.step == 1
    np.testing.assert_allclose(new.C, state.C + dC, atol=1e-15)
    # an ensemble with per-robot world models
    K = 4
    ens = state.broadcast(K)
    s = rng.standard_normal((K, n))
    obs = L.Observation(
        s,
        s,
        rng.standard_normal((K, m)),
        np.broadcast_to(loop.T, (K, n, n)).copy(),
        np.broadcast_to(loop.V, (K, n, m)).copy(),
        np.broadcast_to(loop.noise_covariance, (K, n, n)).copy(),
    )
    dK, newK = rule.update(ens, obs)
    assert dK.shape == (K, m, n) and newK.C.shape == (K, m, n)
    # robot k of the ensemble gets the same update as robot k alone
    d1, _ = rule.update(state, L.Observation.from_loop(loop, s[2]))
    np.testing.assert_allclose(dK[2], d1, rtol=1e-10, atol=1e-15)
    E = rule.expected_update(loop, state.C)
    assert E.shape == (m, n) and np.all(np.isfinite(E))
    K_obj = rule.paired_objective(loop)
    assert K_obj is None or isinstance(K_obj, pictl.Objective)


@pytest.mark.parametrize("name, make", ALL_RULES, ids=[r[0] for r in ALL_RULES])
@pytest.mark.filterwarnings("ignore::pictl.IdentifiabilityWarning")  # some loops have no motor noise
def test_deterministic_under_a_seed(name: str, make: RuleFactory) -> None:
    loop, C = _loop_and_C(name)
    C0 = np.array([0.4, 0.2]) if name == "gradient-rotation" else C
    kw = dict(ensemble=2, model="rls", warmup=30, record_every=1, progress=False)
    a = L.simulate(loop, make(), C0, 60, seed=3, **kw)
    b = L.simulate(loop, make(), C0, 60, seed=3, **kw)
    c = L.simulate(loop, make(), C0, 60, seed=4, **kw)
    np.testing.assert_array_equal(a.C, b.C)
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.pi, b.pi)
    assert not np.array_equal(a.states, c.states)
    assert a.rule == make().name


@pytest.mark.parametrize("name, make", STOCHASTIC, ids=[r[0] for r in STOCHASTIC])
def test_mean_of_stochastic_steps_is_the_expected_update(name: str, make: RuleFactory) -> None:
    """Average of many steps from the stationary distribution = expected_update (5 standard errors)."""
    rule = make()
    loop, C = _loop_and_C(name)
    C = rule.init(C).C  # normalized rules start on their sphere
    Sigma = pictl.stationary_covariance(loop.closed_loop(C), loop.noise_covariance)
    K = 200_000
    s = np.random.default_rng(7).standard_normal((K, loop.n)) @ np.linalg.cholesky(Sigma).T
    dC, _ = rule.update(rule.init(C).broadcast(K), L.Observation.from_loop(loop, s))
    mean = dC.mean(axis=0)
    sem = dC.std(axis=0) / np.sqrt(K)
    expected = rule.expected_update(loop, C)
    assert np.all(np.abs(mean - expected) <= 5 * sem + 1e-13), (mean, expected, sem)


@pytest.mark.parametrize("name", ["eq30", "eq31", "eq32"])
def test_stochastic_rules_match_their_deterministic_counterpart(
    name: str, normal_loop: pictl.LinearLoop, normal_C: np.ndarray
) -> None:
    """With D = sigma^2 I and a normal R, the mean of Eq. 30/31 is sigma^2 times Eq. 27 (Sec 6.2.1)."""
    eps, lam = 1e-3, 2e-3
    rule = {"eq30": L.eq30(eps), "eq31": L.eq31(eps), "eq32": L.eq32(eps, lam)}[name]
    s2 = L.noise_scale(normal_loop)
    Sigma = pictl.stationary_covariance(normal_loop.closed_loop(normal_C), normal_loop.noise_covariance)
    K = 200_000
    s = np.random.default_rng(8).standard_normal((K, 2)) @ np.linalg.cholesky(Sigma).T
    dC, _ = rule.update(rule.init(normal_C).broadcast(K), L.Observation.from_loop(normal_loop, s))
    deterministic = s2 * L.eq27(eps).expected_update(normal_loop, normal_C)
    if name == "eq32":
        deterministic = deterministic - lam * normal_C
    sem = dC.std(axis=0) / np.sqrt(K)
    assert np.all(np.abs(dC.mean(axis=0) - deterministic) <= 5 * sem + 1e-13)
