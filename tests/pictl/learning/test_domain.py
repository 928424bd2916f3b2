"""Where a rule is defined (pictl.learning.domain): the contractive domain of Eq. 27/29 and the stable one."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import pictl
from pictl import learning
from pictl.learning.domain import DomainKind, check_start, domain_margin, rule_domain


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
