"""Where a rule is defined (pictl.learning.domain): the contractive domain of Eq. 27/29 and the stable one."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import pictl
from pictl import learning
from pictl.learning.domain import DomainKind, check_start, domain_margin, edge_tolerance, in_domain, rule_domain


def test_the_domain_of_eq29_is_empty_where_the_unactuated_rows_of_T_are_too_large() -> None:
    # The loop of the issue report: |W T|_2 = 1.398 (W a basis of range(V)^perp), so R R^T >= 1.955.
    loop = pictl.random_loop(50, 5, seed=3)
    d = rule_domain(learning.eq29(0.01, 0.002), loop)
    assert d.kind is DomainKind.CONTRACTIVE and d.empty and d.center is None
    U, _, _ = np.linalg.svd(loop.V, full_matrices=True)
    W = U[:, 5:]
    expected = float(np.linalg.norm(W.T @ loop.T, 2)) ** 2
    assert d.floor == pytest.approx(expected, rel=1e-12)
    assert d.floor == pytest.approx(1.9555875297814775, rel=1e-9)
    assert "1.39842" in d.message and "1.95559" in d.message
    # every controller, random ones included, stays above the floor
    rng = np.random.default_rng(0)
    for _ in range(20):
        R = loop.closed_loop(rng.standard_normal((5, 50)))
        assert float(np.linalg.norm(R, 2)) ** 2 >= d.floor * (1 - 1e-12)


@given(st.integers(0, 10_000), st.integers(2, 6))
def test_the_centre_attains_the_floor(seed: int, n: int) -> None:
    m = max(1, n // 2)
    loop = pictl.random_loop(n, m, seed=seed, spectral_radius=0.5)
    d = rule_domain(learning.eq27(0.01), loop)
    if d.empty:
        return
    assert d.center is not None
    R = loop.closed_loop(d.center)
    assert float(np.linalg.norm(R, 2)) ** 2 == pytest.approx(d.floor, rel=1e-10, abs=1e-14)
    assert domain_margin(learning.eq27(0.01), loop, d.center) == pytest.approx(1.0 - d.floor, abs=1e-12)


def test_full_actuation_always_has_a_domain_with_floor_zero() -> None:
    loop = pictl.LinearLoop(1.5 * np.eye(3), np.eye(3), np.eye(3))
    d = rule_domain(learning.eq29(0.01, 0.002), loop)
    assert not d.empty and d.floor == 0.0
    assert d.center is not None and np.allclose(d.center, -1.5 * np.eye(3))


def test_other_rules_need_a_stable_loop() -> None:
    loop = pictl.LinearLoop(np.diag([0.5, 1.2]), np.array([[1.0], [0.0]]), np.eye(2))
    d = rule_domain(learning.eq30(0.01), loop)
    assert d.kind is DomainKind.STABLE and d.empty and d.floor == pytest.approx(1.2)
    ok = pictl.LinearLoop(np.diag([0.5, 1.2]), np.array([[0.0], [1.0]]), np.eye(2))
    d2 = rule_domain(learning.eq30(0.01), ok)
    assert not d2.empty and d2.floor == pytest.approx(0.5) and d2.center is not None  # 0.5: the unreachable mode
    assert float(pictl.spectral_radius(ok.closed_loop(d2.center))) < 1.0
    # the normalised wrapper inherits the inner rule's domain
    assert rule_domain(learning.normalized(learning.eq29(0.01, 0.002), 1.0), ok).kind is DomainKind.CONTRACTIVE


def test_a_start_outside_the_domain_is_refused_at_once() -> None:
    loop = pictl.LinearLoop(np.diag([0.5, 0.9]), np.array([[1.0], [0.0]]), np.eye(2))
    rule = learning.eq29(0.01, 0.002)
    C = np.array([[0.0, 0.8]])  # stable (R is triangular, eigenvalues 0.5, 0.9) but |R|_2 > 1
    assert float(pictl.spectral_radius(loop.closed_loop(C))) < 1.0
    with pytest.raises(pictl.RuleDomainError, match="C0 lies outside the domain of eq29") as info:
        check_start(rule, loop, C)
    assert info.value.largest == pytest.approx(float(np.linalg.norm(loop.closed_loop(C), 2)) ** 2, rel=1e-12)
    assert info.value.floor == pytest.approx(0.81, rel=1e-12)
    with pytest.raises(pictl.RuleDomainError):
        learning.find_fixed_point(rule, loop, C)
    with pytest.raises(pictl.UnstableLoopError, match="start from a stable C0"):
        check_start(rule, loop, np.array([[0.6, 0.0]]))
    assert isinstance(pictl.RuleDomainError("x", 1.0, 1.0), pictl.DivergenceError)


LOOP22 = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))


@pytest.mark.parametrize(
    "make", [lambda: learning.eq27(0.01), lambda: learning.eq29(0.01, 0.002)], ids=["eq27", "eq29"]
)
def test_a_margin_at_the_rounding_level_is_outside_the_domain(make) -> None:
    """R = U(0.3): R R^T = I to rounding, (I - R R^T)^{-1} is noise (eq27 gave 8e13, eq29 1.5e29, not an error)."""
    rule = make()
    C = pictl.rotation(0.3)
    assert abs(domain_margin(rule, LOOP22, C)) <= edge_tolerance(2)
    with pytest.raises(pictl.DivergenceError, match=r"all eigenvalues of R R\^T are below 1"):
        rule.expected_update(LOOP22, C)
    with pytest.raises(pictl.DivergenceError, match=r"R R\^T"):
        rule.expected_update(LOOP22, pictl.rotation(0.5))  # the same error as outside
    assert not in_domain(rule, LOOP22, C)
    dC, st = rule.update(rule.init(C), learning.Observation.from_loop(LOOP22, np.ones(2)))
    assert np.all(dC == 0.0) and st.skipped == 1  # an online update at the edge is skipped, as outside
    # a positive margin below the tolerance: R = c I with c^2 = 1 - 5e-15 (Cholesky of I - R R^T succeeds)
    c = np.sqrt(1.0 - 5e-15)
    edge = (c * np.eye(2)).copy()
    margin = domain_margin(rule, LOOP22, edge)
    assert 0.0 < margin <= edge_tolerance(2)
    with pytest.raises(pictl.DivergenceError, match="within the rounding level"):
        rule.expected_update(LOOP22, edge)
    with pytest.raises(pictl.RuleDomainError, match="C0 lies outside the domain .* within rounding") as info:
        check_start(rule, LOOP22, edge)
    assert info.value.largest == pytest.approx(1.0 - margin, abs=1e-15)
    ens = rule.init(np.stack([edge, 0.5 * np.eye(2)]))
    obs = learning.Observation.from_loop(LOOP22, np.ones((2, 2)))
    dC, st = rule.update(ens, obs)
    assert np.all(dC[0] == 0.0) and st.skipped == 1  # robot 0 at the edge skipped, robot 1 updated
    np.testing.assert_allclose(dC[1], rule.update(rule.init(0.5 * np.eye(2)), learning.Observation.from_loop(
        LOOP22, np.ones(2)))[0], rtol=1e-12)


def test_just_inside_the_edge_the_formulas_still_hold() -> None:
    """A margin of 1e-9 (well above rounding) gives Eq. 27/29's values, from the certified or the exact path."""
    for q in (1e-9, 1e-13, 1e-3):
        C = np.sqrt(1.0 - q) * np.eye(2)
        R = LOOP22.closed_loop(C)
        Qi = np.linalg.inv(np.eye(2) - R @ R.T)
        assert in_domain(learning.eq29(0.01, 0.002), LOOP22, C)
        np.testing.assert_allclose(learning.eq27(0.01).expected_update(LOOP22, C), 0.01 * Qi @ R, rtol=1e-6)
        expected = 0.01 * Qi @ Qi @ (0.8 * np.eye(2) - R @ R.T) @ R
        np.testing.assert_allclose(learning.eq29(0.01, 0.002).expected_update(LOOP22, C), expected, rtol=1e-6)


def test_domain_functions_refuse_what_is_not_a_rule_or_a_loop() -> None:
    C = np.zeros((2, 2))
    calls = [
        lambda r, lp: rule_domain(r, lp),
        lambda r, lp: domain_margin(r, lp, C),
        lambda r, lp: in_domain(r, lp, C),
        lambda r, lp: check_start(r, lp, C),
    ]
    for call in calls:
        named = r"rule must be a pictl.learning rule.*'eq29'.*eq29\(\.\.\.\)"
        with pytest.raises(pictl.InvalidParameterError, match=named):
            call("eq29", LOOP22)
        with pytest.raises(pictl.InvalidParameterError, match="rule must be a pictl.learning rule .*got int 3"):
            call(3, LOOP22)
        with pytest.raises(pictl.InvalidParameterError, match="loop must be a pictl.LinearLoop, got NoneType"):
            call(learning.eq29(0.01, 0.002), None)
    with pytest.raises(pictl.ShapeError, match=r"C must have shape \(2, 2\)"):
        domain_margin(learning.eq29(0.01, 0.002), LOOP22, np.zeros((3, 2)))
