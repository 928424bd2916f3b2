"""A rule's stationary points found directly, and their stability under the rule (pictl.learning.stationary)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import pictl
from pictl import learning
from pictl.learning._mean_map import MeanMap
from pictl.learning.stationary import Stability, classify_stability, eq29_stationary_controller


def _fd_jacobian(rule: learning.Rule, loop: pictl.LinearLoop, C: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences of rule.expected_update, independent of pictl's Jacobian code."""
    p = C.size
    J = np.empty((p, p))
    for j in range(p):
        E = np.zeros(p)
        E[j] = h
        E = E.reshape(C.shape)
        J[:, j] = ((rule.expected_update(loop, C + E) - rule.expected_update(loop, C - E)) / (2 * h)).ravel()
    return J


def test_the_papers_sec6_fixed_point_is_attracting_at_the_predicted_rate() -> None:
    # Sec 6.1: V = I, D = sigma^2 I; the fixed points are R R^T = gamma I, gamma = 1 - lam/eps.
    # Along R = r O: f(r) = eps (gamma - r^2) r / (1 - r^2)^2, f'(sqrt(gamma)) = -2 eps gamma / (1 - gamma)^2,
    # and the same on every symmetric perturbation; the n(n-1)/2 rotations of O are neutral.
    eps, lam = 0.01, 0.002
    gamma = 1 - lam / eps
    rate = 1 - 2 * eps * gamma / (1 - gamma) ** 2
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    sp = learning.stationary_points(learning.eq29(eps, lam), loop)
    assert len(sp) == 2 and sp.complete
    top = sp[0]
    assert top.stability is Stability.ATTRACTING
    assert top.rate == pytest.approx(rate, rel=1e-9) and rate == pytest.approx(0.6)
    assert top.neutral_directions == 1 and top.unstable_directions == 0
    R = loop.closed_loop(top.C)
    np.testing.assert_allclose(R @ R.T, gamma * np.eye(2), atol=1e-9)
    assert top.value == pytest.approx(np.log(eps / lam) - lam / (2 * eps) * 2 * (eps / lam), rel=1e-9)
    assert top.verdict is not None and top.verdict.pi == pytest.approx(np.log(5.0), rel=1e-9)
    assert top.exact_jacobian and top.flow_stable
    # the other root, C = 0 (R = 0), repels with the rate 1 + eps gamma in all four directions
    zero = sp[1]
    assert zero.stability is Stability.REPELLING and zero.unstable_directions == 4
    assert zero.rate == pytest.approx(1 + eps * gamma, rel=1e-9)
    np.testing.assert_allclose(zero.C, 0.0, atol=1e-12)


def test_the_reproduction_loop_of_sec6_is_attracting() -> None:
    rec = pictl.paper.sec6_learning()
    assert rec.stability == "attracting"
    eps = rec.eps
    assert rec.rate == pytest.approx(1 - 2 * eps * rec.gamma / (1 - rec.gamma) ** 2, rel=1e-8)
    assert rec.neutral_directions == 1


def test_neutral_directions_of_the_orthogonal_invariance_are_not_unstable() -> None:
    # n = 3, full actuation: the family R = sqrt(gamma) O has dimension n(n-1)/2 = 3.
    loop = pictl.LinearLoop(0.2 * pictl.random_loop(3, 3, seed=4).T, np.eye(3), 0.7 * np.eye(3))
    sp = learning.stationary_points(learning.eq29(0.01, 0.002), loop, random_starts=0)
    att = sp.attracting
    assert len(att) >= 1
    p = att[0]
    assert p.neutral_directions == 3 and p.unstable_directions == 0
    mod = np.sort(np.abs(p.eigenvalues))[::-1]
    np.testing.assert_allclose(mod[:3], 1.0, atol=1e-9)
    assert p.rate == pytest.approx(0.6, rel=1e-8)


def test_a_saddle_is_left_along_its_unstable_direction_and_returned_to_along_a_stable_one() -> None:
    loop = pictl.paper.under_actuated_loop()
    rule = learning.eq29(0.01, 0.002)
    sp = learning.stationary_points(rule, loop)
    saddles = [p for p in sp if p.stability is Stability.SADDLE]
    assert saddles, sp.message
    s = saddles[0]
    assert s.unstable_directions == 2 and s.unstable_modes.shape == (2, 1, 3)
    J = _fd_jacobian(rule, loop, s.C)
    mu, vecs = np.linalg.eig(np.eye(3) + J)
    np.testing.assert_allclose(np.sort(np.abs(mu)), np.sort(np.abs(s.eigenvalues)), rtol=1e-6)
    stable = np.real(vecs[:, int(np.argmin(np.abs(mu)))])

    def distance_after(push: np.ndarray, steps: int) -> float:
        C = s.C + 1e-7 * push.reshape(s.C.shape) / np.linalg.norm(push)
        for _ in range(steps):
            C = C + rule.expected_update(loop, C)
        return float(np.linalg.norm(C - s.C))

    assert distance_after(s.unstable_modes[0], 200) > 10 * 1e-7  # leaves: rate 1.0198^200 ~ 50
    assert distance_after(stable, 200) < 0.1 * 1e-7  # returns


def test_the_root_of_a_converging_case_is_the_long_iterations_limit() -> None:
    loop = pictl.paper.under_actuated_loop()
    rule = learning.eq29(0.01, 0.002)
    fp = learning.find_fixed_point(rule, loop, np.zeros((1, 3)), tol=1e-14)
    assert fp.converged
    sp = learning.stationary_points(rule, loop, random_starts=0)  # from 300 steps of the iteration, not 10^3+
    S_fp = pictl.stationary_covariance(loop.closed_loop(fp.C), loop.noise_covariance)
    best = min(sp, key=lambda p: float(np.linalg.norm(p.Sigma - S_fp)))
    assert float(np.linalg.norm(best.Sigma - S_fp) / np.linalg.norm(S_fp)) < 1e-8
    assert best.stability is Stability.ATTRACTING
    # the iteration shrinks |dC| at the predicted rate
    h = fp.history
    observed = (h[-1] / h[-201]) ** (1 / 200)
    assert observed == pytest.approx(best.rate, rel=1e-4)


@given(st.integers(0, 10_000), st.sampled_from(["eq27", "eq29"]))
def test_the_exact_jacobian_of_eq27_and_eq29_matches_finite_differences(seed: int, name: str) -> None:
    loop = pictl.random_loop(4, 2, seed=seed, spectral_radius=0.3)
    rule = learning.eq27(0.01) if name == "eq27" else learning.eq29(0.01, 0.002)
    d = learning.rule_domain(rule, loop)
    if d.empty or d.center is None:
        return
    C = d.center + 0.1 * np.random.default_rng(seed).standard_normal((2, 4))
    if learning.domain_margin(rule, loop, C) <= 0.05:
        return
    F = MeanMap(rule, loop)
    J = F.jacobian(C.ravel())
    Jfd = _fd_jacobian(rule, loop, C)
    np.testing.assert_allclose(J, Jfd, atol=1e-7 * max(1.0, float(np.max(np.abs(J)))))


@given(st.integers(0, 10_000), st.integers(2, 6))
def test_the_closed_form_eq29_family_is_a_root(seed: int, n: int) -> None:
    m = max(1, n // 3)
    loop = pictl.random_loop(n, m, seed=seed, spectral_radius=0.3)
    rule = learning.eq29(0.01, 0.002)
    C = eq29_stationary_controller(loop, rule.gamma, near=np.zeros((m, n)))
    if learning.domain_margin(rule, loop, C) <= 0:
        return
    F = rule.expected_update(loop, C)
    assert float(np.linalg.norm(F)) <= 1e-12
    R = loop.closed_loop(C)
    U = np.linalg.svd(loop.V, full_matrices=True)[0][:, :m]
    np.testing.assert_allclose(U.T @ R @ R.T @ U, rule.gamma * np.eye(m), atol=1e-10)


def test_classify_stability() -> None:
    tol = 1e-9
    assert classify_stability(np.array([0.5, 1.0, 0.3j]), tol) == (Stability.ATTRACTING, 0, 1, 0.5)
    assert classify_stability(np.array([1.2, 0.5]), tol)[:3] == (Stability.SADDLE, 1, 0)
    assert classify_stability(np.array([1.2, -1.5, 1.0]), tol) == (Stability.REPELLING, 2, 1, 1.5)
    # a modulus within the tolerance of 1 is neutral, never unstable
    assert classify_stability(np.array([1.0 + 1e-12, 0.9]), tol) == (Stability.ATTRACTING, 0, 1, 0.9)


def test_other_rules_use_finite_differences_and_agree_with_the_exact_objective() -> None:
    # gradient ascent on K: its roots are K's stationary points, its stability that of eps * Hessian
    loop = pictl.LinearLoop(0.3 * pictl.rotation(0.4), np.eye(2), np.eye(2))
    K = pictl.PI() - 0.2 * pictl.StatePower()
    sp = learning.stationary_points(learning.gradient_ascent(K, eps=0.05), loop)
    att = sp.attracting
    assert att and not att[0].exact_jacobian
    assert att[0].verdict is not None and att[0].verdict.kind == "maximum"
    assert att[0].value == pytest.approx(np.log(1 / (2 * 0.2)) - 1.0, rel=1e-8)  # n/2 ln(1/(2 lam)) - n/2, n = 2


def test_a_time_limit_returns_what_it_has() -> None:
    loop = pictl.paper.under_actuated_loop()
    sp = learning.stationary_points(learning.eq29(0.01, 0.002), loop, time_limit=1e-6)
    assert not sp.complete and "time limit" in sp.message


def test_bad_input_is_named() -> None:
    loop = pictl.LinearLoop(np.diag([0.5, 0.9]), np.array([[1.0], [0.0]]), np.eye(2))
    rule = learning.eq29(0.01, 0.002)
    with pytest.raises(pictl.PictlError, match="rule must be a pictl.learning rule"):
        learning.stationary_points("eq29", loop)  # type: ignore[arg-type]
    with pytest.raises(pictl.NonFiniteError, match="starts\\[0\\]"):
        learning.stationary_points(rule, loop, starts=[np.array([[np.nan, 0.0]])])
    with pytest.raises(pictl.RuleDomainError, match="starts\\[0\\] lies outside the domain of eq29"):
        learning.stationary_points(rule, loop, starts=[np.array([[0.0, 0.8]])])
    with pytest.raises(pictl.InvalidParameterError, match="labels must name every start"):
        learning.stationary_points(rule, loop, starts=[np.zeros((1, 2))], labels=["a", "b"])
    with pytest.raises(pictl.InvalidParameterError, match="tol"):
        learning.stationary_points(rule, loop, tol=0.0)
    with pytest.raises(pictl.InvalidParameterError, match="time_limit"):
        learning.stationary_points(rule, loop, time_limit=-1.0)
    par_rule = learning.gradient_ascent(pictl.PI() - 0.3 * pictl.StatePower(), 0.05, pictl.Rotation())
    loop2 = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    with pytest.raises(pictl.PictlError, match="theta|parameters|shape"):
        learning.stationary_points(par_rule, loop2, starts=[np.array([0.3, 0.1, 0.2])])


def test_the_matrix_free_route_above_the_dense_size(monkeypatch: pytest.MonkeyPatch) -> None:
    # Newton-GMRES and ARPACK's leading eigenvalues stand in for the dense solves above DENSE_MAX.
    import pictl.learning._roots as roots

    monkeypatch.setattr(roots, "DENSE_MAX", 4)
    eps, lam = 0.01, 0.002
    loop = pictl.LinearLoop(0.2 * pictl.random_loop(3, 3, seed=4).T, np.eye(3), 0.7 * np.eye(3))
    sp = learning.stationary_points(learning.eq29(eps, lam), loop, random_starts=0)
    att = sp.attracting
    assert att, sp.message
    p = att[0]
    assert p.residual <= 1e-10 and p.neutral_directions == 3 and p.unstable_directions == 0
    assert p.rate == pytest.approx(0.6, rel=1e-6)
    assert len(p.eigenvalues) == 7  # the leading k = p - 2 only


LOOP32 = pictl.random_loop(3, 2, seed=0, spectral_radius=0.8)


def test_given_starts_labels_and_counts_are_checked() -> None:
    rule = learning.eq29(0.01, 0.002)
    for bad in (np.zeros((3, 2)), np.zeros((3, 3)), np.zeros((1, 2, 3))):  # (3, 2) was reshaped to (2, 3) silently
        with pytest.raises(pictl.ShapeError, match=r"starts\[0\] must .*shape"):
            learning.stationary_points(rule, LOOP32, starts=[bad])
    ok = [np.zeros((2, 3)), np.zeros((2, 3))]
    for labels in (3, "ab", b"ab"):
        with pytest.raises(pictl.InvalidParameterError, match="labels must be a sequence of strings"):
            learning.stationary_points(rule, LOOP32, starts=ok, labels=labels)  # type: ignore[arg-type]
    with pytest.raises(pictl.InvalidParameterError, match=r"labels\[1\] must be a string, got int"):
        learning.stationary_points(rule, LOOP32, starts=ok, labels=["a", 2])  # type: ignore[list-item]
    with pytest.raises(pictl.InvalidParameterError, match="max_iter must be at most 100000 .*an integer of 401 digits"):
        learning.stationary_points(rule, LOOP32, max_iter=10**400)
    with pytest.raises(pictl.AllocationError, match="random_starts"):
        learning.stationary_points(rule, LOOP32, random_starts=10**12)
    with pytest.raises(pictl.NoiseCovarianceError, match="optimum_sigma must be positive definite"):
        learning.stationary_points(rule, LOOP32, optimum_sigma=-np.eye(3))  # before the search, not after it
    with pytest.raises(pictl.InvalidParameterError, match="optimum_value must be finite"):
        learning.stationary_points(rule, LOOP32, optimum_value=float("nan"))


@pytest.mark.parametrize("gamma", [float("nan"), float("inf"), -1.0, 0.0, 1.0, 1.5, "x", None, True])
def test_the_closed_form_eq29_point_needs_gamma_in_the_unit_interval(gamma: object) -> None:
    with pytest.raises(pictl.InvalidParameterError, match="gamma must"):
        eq29_stationary_controller(LOOP32, gamma)  # type: ignore[arg-type]  # all-NaN matrices before


def test_the_closed_form_eq29_point_checks_the_loop_and_near() -> None:
    with pytest.raises(pictl.InvalidParameterError, match="loop must be a pictl.LinearLoop, got NoneType"):
        eq29_stationary_controller(None, 0.5)  # type: ignore[arg-type]
    with pytest.raises(pictl.ShapeError, match=r"near must have shape \(2, 3\)"):
        eq29_stationary_controller(LOOP32, 0.5, near=np.zeros((3, 2)))
    C = eq29_stationary_controller(LOOP32, 0.5, near=np.zeros((2, 3)))
    assert C.shape == (2, 3) and np.all(np.isfinite(C))


def test_random_starts_are_built_lazily_under_a_time_limit() -> None:
    """20000 random starts took 49 s to build before the 1 s limit was first checked."""
    import time

    t0 = time.perf_counter()
    sp = learning.stationary_points(learning.eq29(0.01, 0.002), LOOP32, random_starts=20000, time_limit=0.5)
    elapsed = time.perf_counter() - t0
    assert elapsed < 5.0, elapsed
    assert not sp.complete and "the time limit (0.5 s) stopped the search" in sp.message
    assert len(sp.starts) < 20000


@pytest.mark.parametrize(
    "make", [lambda: learning.eq29(0.01, 0.002), lambda: learning.eq30(0.01)], ids=["eq29", "eq30"]
)
def test_a_loop_without_actuation_has_no_random_start(make) -> None:
    """V = 0: no controller moves R = T; a random start was scaled by 1/max(|V G|, 1e-300) to entries ~1e299."""
    loop = pictl.LinearLoop(0.5 * np.eye(2), np.zeros((2, 1)), np.eye(2))
    sp = learning.stationary_points(make(), loop, random_starts=3)
    assert sp.complete and len(sp) == 1 and sp[0].residual == 0.0
    assert not any("random" in s.label for s in sp.starts)


def test_random_starts_move_r_when_v_is_rank_deficient() -> None:
    """Directions of C that V annihilates do not move R: the random starts are drawn in the others."""
    V = np.array([[1.0, 1.0], [0.0, 0.0], [1.0, 1.0]])  # rank 1: C -> V C ignores the (1, -1) direction
    loop = pictl.LinearLoop(0.3 * np.eye(3), V, np.eye(3))
    rule = learning.eq29(0.01, 0.002)
    from pictl.learning._starts import default_starts

    starts = [C for label, C in default_starts(rule, loop, 0, 5) if label.startswith("random")]
    assert len(starts) == 5
    P = np.linalg.pinv(V) @ V
    for C in starts:
        np.testing.assert_allclose(P @ C, C, atol=1e-12)  # no part in null(V)
        assert learning.domain_margin(rule, loop, C) > 0.0
