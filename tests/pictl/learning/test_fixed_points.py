"""Fixed points of learning rules and the verdict on them (the toolbox's "verifying learning-rule fixed points")."""

from __future__ import annotations

import json

import numpy as np
import pytest

import pictl
from pictl import learning as L
from pictl.learning._other_rules import _Frozen  # a custom rule in the one private form
from pictl.learning.parameterizations import FixedGainRotation


@pytest.mark.parametrize("n", [2, 5])
@pytest.mark.parametrize("sigma2", [1.0, 0.3])
def test_eq29_full_actuation_converges_to_sqrt_gamma_orthogonal(n: int, sigma2: float) -> None:
    """Sec 6.1 (must pass): V = I, D = sigma^2 I: R R^T = gamma I and PI = (n/2) ln(eps/lam)."""
    eps, lam = 0.01, 0.002
    rng = np.random.default_rng(n)
    T = rng.standard_normal((n, n))
    T *= 0.5 / np.linalg.norm(T, 2)
    loop = pictl.LinearLoop(T, np.eye(n), sigma2 * np.eye(n))
    rule = L.eq29(eps, lam)
    fp = L.find_fixed_point(rule, loop, 0.05 * rng.standard_normal((n, n)))
    assert fp.converged and fp.reason == "converged" and fp.step_norm < 1e-10
    assert fp.history.shape == (fp.steps,) and fp.history[-1] == fp.step_norm
    R = loop.closed_loop(fp.C)
    np.testing.assert_allclose(R @ R.T, rule.gamma * np.eye(n), atol=1e-8)
    np.testing.assert_allclose(R.T @ R, rule.gamma * np.eye(n), atol=1e-8)  # R / sqrt(gamma) is orthogonal
    pi = pictl.predictive_information(R, loop.noise_covariance)
    assert pi == pytest.approx(0.5 * n * np.log(eps / lam), abs=1e-8)
    assert pi == pytest.approx(pictl.cases.isotropic_fixed_point_pi(n, eps, lam), abs=1e-8)
    v = L.judge(loop, rule.paired_objective(loop), fp.C)
    assert v.stationary and v.kind == "maximum" and v.normal
    assert v.flat_directions >= n * (n - 1) // 2  # the orthogonal orbit: PI is invariant (Sec 6.3)
    np.testing.assert_allclose(v.rrt_spectrum, rule.gamma, atol=1e-8)


def test_under_actuated_eq29_fixed_point_is_not_stationary() -> None:
    """docs/math.md (must pass): n = 3, m = 1, D = I: Eq. 29 converges, judge says NOT stationary."""
    loop = pictl.paper.under_actuated_loop()
    assert (loop.n, loop.m) == (3, 1)
    np.testing.assert_array_equal(loop.noise_covariance, np.eye(3))
    rule = L.eq29(0.01, 0.002)
    fp = L.find_fixed_point(rule, loop, np.zeros((1, 3)), tol=1e-13)
    assert fp.converged and fp.step_norm < 1e-13
    v = L.judge(loop, rule.paired_objective(loop), fp.C)
    assert not v.stationary and v.kind == "not stationary"
    assert v.gradient_norm > 0.5 and v.relative_gradient > 0.05
    assert not v.normal
    assert "NOT stationary" in str(v)


@pytest.mark.parametrize(("w", "omega", "c"), [(0.5, 0.7, 0.4), (0.3, -1.2, 0.6)])
def test_single_term_maximum_is_stationary(w: float, omega: float, c: float) -> None:
    """Sec 4.2.1: PI alone over the phase of ``C = c U(phi)`` peaks at resonance, phi = omega.

    ``R R^T = (c + w)^2 I`` there, so PI = -ln(1 - (c + w)^2) (Eq. 26 per dimension); a single
    term has no competing gradient, and the verdict judges it by the relative gain of a Newton step.
    """
    loop = pictl.LinearLoop(w * pictl.controllers.rotation(omega), np.eye(2), np.eye(2))
    v = L.judge(loop, pictl.PI(), np.array([omega]), parameterization=FixedGainRotation(c))
    assert v.value == pytest.approx(-np.log(1.0 - (c + w) ** 2), rel=1e-12)
    assert v.stationary and v.kind == "maximum" and v.relative_gradient < 1e-12
    assert v.measure == "Newton gain" and "Newton gain" in str(v) and v.to_dict()["measure"] == "Newton gain"
    off = L.judge(loop, pictl.PI(), np.array([omega + 0.3]), parameterization=FixedGainRotation(c))
    assert not off.stationary and off.kind == "not stationary" and off.relative_gradient > 0.01
    # the measure does not see the units: the same loop with all noise 1e-8 x, K = 1e-8 PI
    quiet = pictl.LinearLoop(loop.T, loop.V, 1e-8 * np.eye(2))
    off8 = L.judge(quiet, 1e-8 * pictl.PI(), np.array([omega + 0.3]), parameterization=FixedGainRotation(c))
    assert off8.relative_gradient == pytest.approx(off.relative_gradient, rel=1e-6) and not off8.stationary


@pytest.mark.parametrize("a", [1.0, 1e-3, 1e-6])
def test_verdicts_do_not_depend_on_units(a: float) -> None:
    """Rescaling the actuation (V -> a V, C -> C / a: the same R) or the noise leaves the verdict alone.

    Eq. 30's paired objective is sigma^2 PI (one term); Eq. 29's under-actuated fixed point (Sec 6.2)
    is judged on two competing terms.
    """
    T = np.array([[0.5, 0.2], [-0.1, 0.3]])
    C = 0.1 * np.eye(2)
    for noise in (1.0, 1e-8):
        loop = pictl.LinearLoop(T, a * np.eye(2), noise * np.eye(2))
        v = L.judge(loop, L.eq30(0.01).paired_objective(loop), C / a)
        assert not v.stationary and v.relative_gradient > 0.01
    ua = pictl.paper.under_actuated_loop()
    rule = L.eq29(0.01, 0.002)
    fp = L.find_fixed_point(rule, ua, np.zeros((1, 3)), tol=1e-13)
    scaled = pictl.LinearLoop(ua.T, a * ua.V, ua.noise_covariance)
    v1 = L.judge(ua, rule.paired_objective(ua), fp.C)
    va = L.judge(scaled, rule.paired_objective(scaled), fp.C / a)
    assert va.relative_gradient == pytest.approx(v1.relative_gradient, rel=1e-6)
    assert not va.stationary and va.measure == "relative gradient"


@pytest.mark.parametrize("a", [1e-6, 1e-3, 1e3, 1e6])
def test_hessian_verdicts_do_not_depend_on_units(normal_loop: pictl.LinearLoop, a: float) -> None:
    """V -> a V, C -> C / a: the exact Hessian scales by a^2, so kind and flat count stay.

    With finite differences they did not: the default step called this maximum a saddle at
    a = 1e6, and the absolute floor called every direction flat at a = 1e-6.
    """
    K = pictl.PI() - 0.5 * pictl.StatePower()
    fp = L.find_fixed_point(L.gradient_ascent(K, 0.2), normal_loop, np.zeros((2, 2)), tol=1e-12)
    v1 = L.judge(normal_loop, K, fp.C)
    scaled = pictl.LinearLoop(normal_loop.T, a * normal_loop.V, normal_loop.noise_covariance)
    va = L.judge(scaled, K, fp.C / a)
    assert v1.kind == va.kind == "maximum"
    assert va.flat_directions == v1.flat_directions
    assert v1.hessian_eigenvalues is not None and va.hessian_eigenvalues is not None
    top = float(np.max(np.abs(v1.hessian_eigenvalues)))  # the flat one (orthogonal invariance) is rounding
    np.testing.assert_allclose(va.hessian_eigenvalues / a**2, v1.hessian_eigenvalues, rtol=1e-9, atol=1e-10 * top)


def test_exact_hessian_agrees_with_finite_differences(normal_loop: pictl.LinearLoop) -> None:
    """The exact Hessian of judge, and the finite-difference one an explicit h or a parameterisation
    without ``jacobian_derivative`` still gets, agree to the differences' accuracy."""

    class NoSecondDerivative:  # FullMatrix without jacobian_derivative
        names = pictl.FullMatrix(2, 2).names

        def check_params(self, theta: np.ndarray) -> np.ndarray:
            return pictl.FullMatrix(2, 2).check_params(theta)

        def matrix(self, theta: np.ndarray) -> np.ndarray:
            return pictl.FullMatrix(2, 2).matrix(theta)

        def jacobian(self, theta: np.ndarray) -> np.ndarray:
            return pictl.FullMatrix(2, 2).jacobian(theta)

    K = pictl.PI() - 0.5 * pictl.StatePower()
    C = 0.2 * pictl.rotation(0.9)
    exact = L.judge(normal_loop, K, C)
    fd = L.judge(normal_loop, K, C, h=1e-5)
    plain = L.judge(normal_loop, K, C.reshape(-1), parameterization=NoSecondDerivative())
    full = L.judge(normal_loop, K, C.reshape(-1), parameterization=pictl.FullMatrix(2, 2))
    assert exact.hessian_eigenvalues is not None
    for other in (fd, plain, full):
        assert other.hessian_eigenvalues is not None
        np.testing.assert_allclose(other.hessian_eigenvalues, exact.hessian_eigenvalues, rtol=1e-6, atol=1e-9)
    # the exact one against a Hessian-vector product of the objective itself
    H = np.column_stack([K.hessian_vector_product(normal_loop, C, np.eye(4)[i].reshape(2, 2)).ravel()
                         for i in range(4)])
    np.testing.assert_allclose(np.linalg.eigvalsh(0.5 * (H + H.T)), exact.hessian_eigenvalues, rtol=1e-12)


def test_parameterisation_second_derivatives_that_fail(normal_loop: pictl.LinearLoop) -> None:
    """A jacobian_derivative that raises NotImplementedError falls back to finite differences; one of
    the wrong shape is a ShapeError naming it, not an einsum error."""

    class Unfinished(FixedGainRotation):
        def jacobian_derivative(self, theta: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
            raise NotImplementedError

    class WrongShape(FixedGainRotation):
        def jacobian_derivative(self, theta: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
            return np.zeros((2, 2))

    K = pictl.PI() - 0.5 * pictl.StatePower()
    theta = np.array([0.9])
    exact = L.judge(normal_loop, K, theta, parameterization=FixedGainRotation(0.2))
    fd = L.judge(normal_loop, K, theta, parameterization=Unfinished(0.2))
    assert exact.hessian_eigenvalues is not None and fd.hessian_eigenvalues is not None
    np.testing.assert_allclose(fd.hessian_eigenvalues, exact.hessian_eigenvalues, rtol=1e-6)
    with pytest.raises(pictl.ShapeError, match=r"jacobian_derivative\(theta, dtheta\) must have the shape"):
        L.judge(normal_loop, K, theta, parameterization=WrongShape(0.2))


def test_fixed_gain_rotation_jacobian_derivative_matches_differences() -> None:
    par = FixedGainRotation(0.7)
    theta, d = np.array([0.4]), np.array([0.3])
    h = 1e-6
    fd = (par.jacobian(theta + h * d) - par.jacobian(theta - h * d)) / (2 * h)
    np.testing.assert_allclose(par.jacobian_derivative(theta, d), fd, atol=1e-9)


def test_under_actuated_record_shows_the_gap() -> None:
    rec = pictl.paper.sec6_under_actuated()
    assert rec.fixed_point.converged and not rec.verdict.stationary
    assert rec.local_optimum_verdict.stationary and rec.local_optimum_verdict.kind == "maximum"
    assert rec.verdict.gap is not None and rec.verdict.gap > 0.05
    assert rec.local_optimum_value > rec.verdict.value
    json.dumps(rec.to_dict())


def test_eq27_diverges() -> None:
    """Eq. 27 ascends the unbounded PI: the iteration leaves the domain / stable region and says so."""
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    fp = L.find_fixed_point(L.eq27(0.05), loop, 0.1 * np.eye(2), max_steps=10000)
    assert fp.reason == "diverged" and not fp.converged and fp.message
    assert np.all(np.isfinite(fp.C)) and pictl.spectral_radius(loop.closed_loop(fp.C)) < 1


class Flip(_Frozen):
    """A rule whose mean update jumps C between B - C and C (period 2)."""

    name = "flip"

    def _expected(self, loop: pictl.LinearLoop, C: np.ndarray) -> np.ndarray:
        return 0.1 * np.eye(2) - 2.0 * C


def test_cycling_and_max_steps() -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    fp = L.find_fixed_point(Flip(), loop, 0.3 * np.eye(2))
    assert fp.reason == "cycling" and fp.period == 2 and not fp.converged
    slow = L.find_fixed_point(L.eq29(0.01, 0.002), loop, 0.1 * np.eye(2), max_steps=20)
    # one name for "ran all its steps" (it was "max_steps" here and "steps" in expected_path)
    assert slow.reason == L.StopReason.STEPS == "steps" and slow.steps == 20 and not slow.converged
    assert isinstance(fp.reason, L.StopReason) and f"{fp.reason}" == "cycling"


def test_judge_kinds_and_output(normal_loop: pictl.LinearLoop) -> None:
    K = pictl.PI() - 0.5 * pictl.StatePower()
    fp = L.find_fixed_point(L.gradient_ascent(K, 0.2), normal_loop, np.zeros((2, 2)), tol=1e-12)
    assert fp.converged
    v = L.judge(normal_loop, K, fp.C)
    assert v.kind == "maximum" and v.stationary
    assert L.judge(normal_loop, -1.0 * K, fp.C).kind == "minimum"
    not_st = L.judge(normal_loop, K, fp.C + 0.05)
    assert not_st.kind == "not stationary"
    opt_sigma = pictl.stationary_covariance(normal_loop.closed_loop(fp.C), normal_loop.noise_covariance)
    w = L.judge(normal_loop, K, fp.C + 0.05, optimum_value=v.value, optimum_sigma=opt_sigma)
    assert w.gap is not None and w.gap > 0 and w.sigma_gap is not None and w.sigma_gap > 0
    d = w.to_dict()
    json.dumps(d)
    assert d["kind"] == "not stationary" and isinstance(d["C"], list)
    text = str(w)
    for word in ("kind", "PI", "Hessian", "R R^T", "optimum"):
        assert word in text
    assert L.judge(normal_loop, K, fp.C, hessian=False).kind == "stationary"


def test_judge_finds_a_saddle() -> None:
    """n = 1, two motors: R = c1 + c2. At C = 0, K = PI - 0.75 |C|^2 is stationary with
    Hessian [[1, 1], [1, 1]] - 1.5 I, eigenvalues -1.5 and 0.5: a saddle."""
    loop = pictl.LinearLoop(np.zeros((1, 1)), np.array([[1.0, 1.0]]), np.eye(1))
    v = L.judge(loop, pictl.PI() - 0.75 * pictl.WeightDecay(), np.zeros((2, 1)))
    assert v.stationary and v.kind == "saddle"
    assert v.hessian_eigenvalues is not None
    np.testing.assert_allclose(v.hessian_eigenvalues, [-1.5, 0.5], atol=1e-6)


def test_judge_in_parameters() -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), pictl.cases.oscillator_noise(0.4))
    K = pictl.PI() - 0.3 * pictl.StatePower()
    rule = L.gradient_ascent(K, 0.1, pictl.Rotation())
    fp = L.find_fixed_point(rule, loop, np.array([0.3, 1.2]), tol=1e-10, max_steps=20000)
    assert fp.converged and fp.theta is not None
    assert fp.theta[1] == pytest.approx(np.pi / 2, abs=1e-6)
    v = L.judge(loop, K, fp.theta, parameterization=pictl.Rotation())
    assert v.stationary and v.kind == "maximum" and v.theta is not None


def test_expected_path_records() -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    path = L.expected_path(L.eq29(0.01, 0.002), loop, 0.1 * np.eye(2), 1000, record_every=100, tol=1e-10)
    assert path.reason == "converged" and path.times[0] == 0 and path.times[-1] == path.steps
    assert path.C.shape == (len(path.times), 2, 2) and np.all(np.diff(path.pi) >= -1e-12)
    assert path.pi[-1] == pytest.approx(np.log(5.0), abs=1e-8)
    full = L.expected_path(L.eq29(0.01, 0.002), loop, 0.1 * np.eye(2), 50)
    assert full.reason == "steps" and full.steps == 50 and len(full.times) == 51


def test_bad_fixed_point_input() -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    with pytest.raises(pictl.UnstableLoopError, match="C0"):
        L.find_fixed_point(L.eq29(0.01, 0.002), loop, 2 * np.eye(2))
    with pytest.raises(pictl.InvalidParameterError, match="tol"):
        L.find_fixed_point(L.eq29(0.01, 0.002), loop, 0.1 * np.eye(2), tol=0.0)
    with pytest.raises(pictl.InvalidParameterError, match="max_steps"):
        L.find_fixed_point(L.eq29(0.01, 0.002), loop, 0.1 * np.eye(2), max_steps=0)
    with pytest.raises(pictl.UnstableLoopError):
        L.judge(loop, pictl.PI(), 2 * np.eye(2))
    with pytest.raises(pictl.PictlError, match="objective"):
        L.judge(loop, "PI", 0.1 * np.eye(2))  # type: ignore[arg-type]


def test_fixed_point_arguments_raise_pictl_errors() -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    rule = L.eq29(0.01, 0.002)
    K = rule.paired_objective(loop)
    C = 0.1 * np.eye(2)
    for bad in (1 + 2j, {}, [[1, 2], [3]], [["a"]], 10**400):
        with pytest.raises(pictl.PictlError, match="C0"):
            L.find_fixed_point(rule, loop, bad)
        with pytest.raises(pictl.PictlError, match="optimum_sigma"):
            L.judge(loop, K, C, optimum_sigma=bad)
    with pytest.raises(pictl.PictlError, match="would need"):
        L.find_fixed_point(rule, loop, C, cycle_window=10**9)
    for huge in (10**9, 10**12, 10**400):  # a limit, not an allocation: the record grows as steps are taken
        fp = L.find_fixed_point(rule, loop, C, max_steps=huge)
        assert fp.reason == "converged" and fp.steps < 10**4
    with pytest.raises(pictl.PictlError, match="would need"):
        L.expected_path(rule, loop, C, 10**12)
    for bad in ("3", None, 1 + 2j, [1], -1.0):
        with pytest.raises(pictl.PictlError, match="tol"):
            L.expected_path(rule, loop, C, 5, tol=bad)
    with pytest.raises(pictl.PictlError, match="stop must be a callable"):
        L.expected_path(rule, loop, C, 5, stop="x")
    for bad in (1 + 2j, 10**400, [1], {}):
        with pytest.raises(pictl.PictlError, match="optimum_value"):
            L.judge(loop, K, C, optimum_value=bad)
    for bad in ("x", 3):
        with pytest.raises(pictl.PictlError, match="parameterization must be a pictl.Parameterization"):
            L.judge(loop, K, C, parameterization=bad)


def test_a_finite_but_overflowing_step_is_reported_as_divergence_without_a_warning() -> None:
    loop = pictl.LinearLoop(0.5 * pictl.rotation(0.3), np.eye(2), np.eye(2))
    fp = L.find_fixed_point(L.eq29(1e308, 0.002), loop, np.zeros((2, 2)))
    assert fp.reason == "diverged" and not fp.converged


def test_judge_checks_optimum_sigma_as_a_positive_definite_covariance() -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    K = L.eq29(0.01, 0.002).paired_objective(loop)
    C = 0.5 * np.eye(2)
    Sigma = pictl.stationary_covariance(loop.closed_loop(C), loop.noise_covariance)
    assert L.judge(loop, K, C, optimum_sigma=Sigma).sigma_gap == pytest.approx(0.0, abs=1e-14)
    bad = [
        (-np.eye(2), pictl.NoiseCovarianceError, "optimum_sigma must be positive definite"),  # sigma_gap 2.0 before
        (np.zeros((2, 2)), pictl.NoiseCovarianceError, "optimum_sigma must be positive definite"),
        (np.array([[1.0, 0.5], [0.0, 1.0]]), pictl.NoiseCovarianceError, "optimum_sigma must be symmetric"),
        (np.eye(3), pictl.ShapeError, r"optimum_sigma must have shape \(2, 2\)"),
        (np.full((2, 2), np.nan), pictl.NonFiniteError, "optimum_sigma contains NaN"),
    ]
    for S, error, message in bad:
        with pytest.raises(error, match=message):
            L.judge(loop, K, C, optimum_sigma=S)
