"""Bad input: every case raises a PictlError subclass whose message names the problem."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import control
import numpy as np
import pytest

import pictl

I2 = np.eye(2)
NAN_INF = [np.nan, np.inf, -np.inf]


def loop2(**kw: Any) -> pictl.LinearLoop:
    args: dict[str, Any] = {"T": 0.5 * I2, "V": I2, "sensor_noise": I2, "motor_noise": None}
    args.update(kw)
    return pictl.LinearLoop(args["T"], args["V"], args["sensor_noise"], args["motor_noise"])


def with_entry(M: np.ndarray, value: float, idx: tuple[int, ...] = (0, 1)) -> np.ndarray:
    M = np.array(M, dtype=float)
    M[idx] = value
    return M


def test_hierarchy() -> None:
    for cls in (
        pictl.ShapeError,
        pictl.NonFiniteError,
        pictl.NoiseCovarianceError,
        pictl.SingularNoiseError,
        pictl.UnstableLoopError,
        pictl.InvalidParameterError,
        pictl.LoopFileError,
        pictl.DivergenceError,
    ):
        assert issubclass(cls, pictl.PictlError)
    assert issubclass(pictl.PictlError, ValueError)
    assert issubclass(pictl.SingularNoiseError, pictl.NoiseCovarianceError)


# -- shapes -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kw, fragment",
    [
        ({"T": np.zeros((2, 3))}, r"T must be square \(n, n\), got shape \(2, 3\)"),
        ({"T": np.zeros(4)}, r"T must be a 2-D matrix"),
        ({"V": np.zeros((3, 1))}, r"V must have n = 2 rows"),
        ({"V": np.zeros((2, 0))}, r"V must have at least one column"),
        ({"sensor_noise": np.eye(3)}, r"sensor_noise must have shape \(2, 2\), got \(3, 3\)"),
        ({"motor_noise": np.eye(3)}, r"motor_noise must have shape \(2, 2\), got \(3, 3\)"),
        ({"T": [["a", "b"], ["c", "d"]]}, r"T must be a real numeric array"),
    ],
)
def test_loop_shapes(kw: dict[str, Any], fragment: str) -> None:
    with pytest.raises(pictl.ShapeError, match=fragment):
        loop2(**kw)


def test_controller_of_wrong_shape() -> None:
    loop = pictl.LinearLoop(0.5 * I2, np.ones((2, 1)), I2)
    bad = np.zeros((2, 2))
    with pytest.raises(pictl.ShapeError, match=r"C must have shape \(1, 2\), got \(2, 2\)"):
        loop.closed_loop(bad)
    with pytest.raises(pictl.ShapeError, match=r"C must have shape \(1, 2\)"):
        pictl.PI().value(loop, bad)
    with pytest.raises(pictl.ShapeError, match=r"C must be a 2-D matrix, got an array of shape \(2,\)"):
        pictl.PI().gradient(loop, np.zeros(2))
    with pytest.raises(pictl.ShapeError, match=r"C must have shape"):
        pictl.analyze(loop, np.zeros((1, 3)))


@pytest.mark.parametrize(
    "call, fragment",
    [
        (lambda: pictl.predictive_information(np.zeros((2, 3)), I2), "R must be a square matrix or a stack"),
        (lambda: pictl.predictive_information(np.zeros(3), I2), "R must be a square matrix or a stack"),
        (lambda: pictl.predictive_information(np.zeros((3, 3)), I2), r"R is \(3, 3\) but D is \(2, 2\)"),
        (lambda: pictl.stationary_covariance(np.zeros((3, 3)), I2), r"R is \(3, 3\) but D is \(2, 2\)"),
        (lambda: pictl.predictive_information(I2 * 0.5, np.ones((2, 3))), "D must be a square matrix or a stack"),
        (lambda: pictl.SchurLyapunov(np.zeros((2, 3))), r"R must be a square \(n, n\) matrix"),
        (lambda: pictl.whitened_operator(np.zeros((3, 3)), I2), r"R is \(3, 3\) but Sigma is \(2, 2\)"),
        (lambda: pictl.Rotation().matrix([1.0, 2.0, 3.0]), r"theta \(c, phi\) must have 2 entries, got 3"),
        (lambda: pictl.FullMatrix(0, 2), r"FullMatrix needs m, n >= 1"),
        (lambda: pictl.FullMatrix(2, 2).matrix(np.zeros(3)), "theta must have 4 entries, got 3"),
    ],
)
def test_array_function_shapes(call: Callable[[], object], fragment: str) -> None:
    with pytest.raises(pictl.ShapeError, match=fragment):
        call()


# -- NaN and infinity anywhere --------------------------------------------------------------


@pytest.mark.parametrize("bad", NAN_INF)
@pytest.mark.parametrize("arg", ["T", "V", "sensor_noise", "motor_noise"])
def test_loop_non_finite(arg: str, bad: float) -> None:
    with pytest.raises(pictl.NonFiniteError, match=f"{arg} contains NaN or infinite entries"):
        loop2(**{arg: with_entry(I2, bad, (1, 1))})


@pytest.mark.parametrize("bad", NAN_INF)
def test_controller_non_finite(bad: float) -> None:
    loop = loop2()
    C = with_entry(np.zeros((2, 2)), bad)
    with pytest.raises(pictl.NonFiniteError, match="C contains NaN or infinite entries"):
        loop.closed_loop(C)
    with pytest.raises(pictl.NonFiniteError, match="C contains NaN"):
        (pictl.PI() - pictl.StatePower()).value_and_gradient(loop, C)
    with pytest.raises(pictl.NonFiniteError, match="contains NaN"):
        pictl.Rotation().matrix([0.5, bad])


@pytest.mark.parametrize("bad", NAN_INF)
@pytest.mark.parametrize("n", [1, 2, 3])
def test_pi_inputs_non_finite(bad: float, n: int) -> None:
    R = 0.5 * np.eye(n)
    D = np.eye(n)
    R_bad = np.stack([R, with_entry(R, bad, (0, 0))])  # one bad entry in a stack
    D_bad = with_entry(D, bad, (n - 1, n - 1))
    for f in (pictl.predictive_information, pictl.stationary_covariance, pictl.conditional_covariance):
        with pytest.raises(pictl.NonFiniteError, match="R contains NaN or infinite entries"):
            f(R_bad, D)
        with pytest.raises(pictl.NonFiniteError, match="D contains NaN or infinite entries"):
            f(R, D_bad)
    with pytest.raises(pictl.NonFiniteError, match="R contains NaN"):
        pictl.SchurLyapunov(with_entry(R, bad, (0, 0)))
    with pytest.raises(pictl.NonFiniteError, match="R contains NaN"):
        pictl.isotropic_pi(R_bad)


# -- noise covariances ------------------------------------------------------------------


def test_asymmetric_noise_beyond_tolerance() -> None:
    A = np.array([[1.0, 0.2], [0.3, 1.0]])
    with pytest.raises(pictl.NoiseCovarianceError, match=r"sensor_noise must be symmetric.*relative 0\.1"):
        loop2(sensor_noise=A)
    with pytest.raises(pictl.NoiseCovarianceError, match="motor_noise must be symmetric"):
        loop2(motor_noise=A)
    for n in (2, 3):
        D = np.eye(n)
        D[0, 1] = 1e-6
        with pytest.raises(pictl.NoiseCovarianceError, match="D must be symmetric"):
            pictl.predictive_information(0.5 * np.eye(n), D)


def test_tiny_asymmetry_is_symmetrised_not_rejected() -> None:
    for n in (2, 3):
        D = np.eye(n) + 0.1
        D_asym = D.copy()
        D_asym[0, 1] += 1e-12
        R = 0.5 * np.eye(n)
        expected = pictl.predictive_information(R, 0.5 * (D_asym + D_asym.T))
        assert pictl.predictive_information(R, D_asym) == expected
    loop = loop2(sensor_noise=np.array([[1.0, 0.0], [1e-13, 1.0]]))
    assert loop.sensor_noise[0, 1] == loop.sensor_noise[1, 0] == 0.5e-13


@pytest.mark.parametrize("n", [1, 2, 3])
def test_indefinite_noise(n: int) -> None:
    bad = np.eye(n)
    bad[-1, -1] = -0.5
    with pytest.raises(
        pictl.NoiseCovarianceError, match="sensor_noise must be positive semidefinite, but it is indefinite"
    ):
        pictl.LinearLoop(np.zeros((n, n)), np.eye(n), bad)
    with pytest.raises(pictl.NoiseCovarianceError, match="D must be positive definite, but it is indefinite") as info:
        pictl.predictive_information(0.5 * np.eye(n), bad)
    assert not isinstance(info.value, pictl.SingularNoiseError)
    with pytest.raises(pictl.NoiseCovarianceError, match="motor_noise must be positive semidefinite"):
        pictl.LinearLoop(np.zeros((n, n)), np.eye(n), np.eye(n), bad)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_bad_noise_inside_a_stack(n: int) -> None:
    D = np.stack([np.eye(n)] * 4)
    R = 0.5 * np.eye(n)
    indefinite = D.copy()
    indefinite[2, -1, -1] = -1.0
    with pytest.raises(pictl.NoiseCovarianceError, match="D must be positive definite, but it is indefinite"):
        pictl.predictive_information(R, indefinite)
    singular = D.copy()
    singular[1, -1, -1] = 0.0
    with pytest.raises(pictl.SingularNoiseError, match="D is singular"):
        pictl.predictive_information(R, singular)
    if n > 1:
        asym = D.copy()
        asym[3, 0, 1] = 0.1
        with pytest.raises(pictl.NoiseCovarianceError, match="D must be symmetric"):
            pictl.predictive_information(R, asym)
    # the tolerance is per matrix: a tiny but well-conditioned D next to a huge one is fine
    scaled = D.copy()
    scaled[0] *= 1e8
    scaled[1] *= 1e-8
    out = pictl.predictive_information(R, scaled)
    np.testing.assert_allclose(out, out[2], rtol=1e-12)


def test_singular_d() -> None:
    with pytest.raises(pictl.SingularNoiseError, match=r"D = V Sk V\^T \+ Sr is singular.*infinite"):
        loop2(sensor_noise=np.zeros((2, 2)))
    # motor noise through a single actuator cannot cover two sensors
    with pytest.raises(pictl.SingularNoiseError, match="singular"):
        pictl.LinearLoop(np.zeros((2, 2)), np.ones((2, 1)), np.diag([1.0, 0.0]) * 0, [[1.0]])
    for D in ([[0.0]], np.diag([1.0, 0.0]), np.ones((2, 2)), np.diag([1.0, 1.0, 0.0])):
        D = np.asarray(D, dtype=float)
        with pytest.raises(pictl.SingularNoiseError, match="D is singular.*infinite"):
            pictl.predictive_information(0.5 * np.eye(len(D)), D)


# -- stability -------------------------------------------------------------------------------


def test_unstable_closed_loop_carries_spectral_radius() -> None:
    R = np.array([[1.2, 0.3], [0.0, 0.5]])
    for call in (
        lambda: pictl.predictive_information(R, I2),
        lambda: pictl.predictive_information(R, I2, 2),
        lambda: pictl.stationary_covariance(R, I2),
        lambda: pictl.SchurLyapunov(R),
        lambda: pictl.PI().value(pictl.LinearLoop(R, I2, I2), np.zeros((2, 2))),
        lambda: pictl.StatePower().gradient(pictl.LinearLoop(np.zeros((2, 2)), I2, I2), R),
    ):
        with pytest.raises(pictl.UnstableLoopError, match=r"spectral radius 1\.2 >= 1") as info:
            call()
        assert info.value.spectral_radius == pytest.approx(1.2)
    with pytest.raises(pictl.UnstableLoopError, match="spectral radius") as info:
        pictl.predictive_information(np.diag([0.5, 0.1, -1.1]), np.eye(3))
    assert info.value.spectral_radius == pytest.approx(1.1)


def test_batched_on_unstable_nan_and_bad_mode() -> None:
    R = np.stack([0.5 * I2, 1.5 * I2])
    out = pictl.predictive_information(R, I2, on_unstable="nan")
    assert out[0] == pytest.approx(-np.log(0.75)) and np.isnan(out[1])
    with pytest.raises(pictl.InvalidParameterError, match="on_unstable must be 'raise' or 'nan'"):
        pictl.predictive_information(R, I2, on_unstable="ignore")
    with pytest.raises(pictl.InvalidParameterError, match="on_unstable must be 'raise' or 'nan'"):
        pictl.stationary_covariance(R, I2, on_unstable="clip")


def test_isotropic_approximation_out_of_range() -> None:
    # stable (eigenvalues 0.5, 0.3) but with a singular value above 1: Eq. 20 is undefined
    R = np.array([[0.5, 1.5], [0.0, 0.3]])
    with pytest.raises(pictl.UnstableLoopError, match="largest singular value of R") as info:
        pictl.isotropic_pi(R)
    assert info.value.spectral_radius == pytest.approx(0.5)


# -- tau and other scalar parameters ---------------------------------------------------


@pytest.mark.parametrize("tau", [0, -1, 2.5, True, False, "2", None, float("nan"), float("inf")])
def test_bad_tau(tau: object) -> None:
    R = 0.5 * I2
    for call in (
        lambda: pictl.predictive_information(R, I2, tau),  # type: ignore[arg-type]
        lambda: pictl.conditional_covariance(R, I2, tau),  # type: ignore[arg-type]
        lambda: pictl.whitened_operator(R, I2, tau),  # type: ignore[arg-type]
        lambda: pictl.PI(tau),  # type: ignore[arg-type]
    ):
        with pytest.raises(pictl.InvalidParameterError, match="tau must be an integer >= 1"):
            call()


def test_integral_floats_and_numpy_ints_are_accepted_as_tau() -> None:
    R = 0.9 * pictl.rotation(0.4)
    expected = pictl.predictive_information(R, I2, 2)
    assert pictl.predictive_information(R, I2, 2.0) == expected  # type: ignore[arg-type]
    assert pictl.predictive_information(R, I2, np.int64(2)) == expected  # type: ignore[arg-type]
    assert pictl.PI(2.0).tau == 2  # type: ignore[arg-type]


def test_objective_parameters() -> None:
    with pytest.raises(pictl.InvalidParameterError, match="weights must be finite real numbers"):
        pictl.PI() * float("nan")
    with pytest.raises(pictl.InvalidParameterError, match="weights must be finite real numbers"):
        True * pictl.PI()
    with pytest.raises(pictl.InvalidParameterError, match="cannot divide an objective by zero"):
        pictl.PI() / 0
    with pytest.raises(pictl.InvalidParameterError, match=r"budget on StatePower\(\) must be >= 0, got -1.0"):
        _ = pictl.StatePower() <= -1.0
    with pytest.raises(pictl.InvalidParameterError, match="budgets are upper limits"):
        _ = pictl.StatePower() >= 1.0


def test_case_parameters() -> None:
    with pytest.raises(pictl.InvalidParameterError, match=r"\|m\| < 1"):
        pictl.cases.oscillator_noise(1.0)
    with pytest.raises(pictl.InvalidParameterError, match=r"\|m\| < 1"):
        pictl.cases.random_world_pi(0.5, 0.1, -1.2)
    with pytest.raises(pictl.InvalidParameterError, match="sigma must be > 0"):
        pictl.cases.oscillator_noise(0.1, sigma=0.0)
    with pytest.raises(pictl.UnstableLoopError, match=r"\|c\| = 1 >= 1") as info:
        pictl.cases.random_world_det_sigma(np.array([0.5, 1.0]), 0.3, 0.2)
    assert info.value.spectral_radius == 1.0
    with pytest.raises(pictl.UnstableLoopError, match="mu < 1"):
        pictl.cases.resonance_pi(0.6, 0.0, 0.5, 0.0)
    with pytest.raises(pictl.InvalidParameterError, match="need 0 < lam < eps"):
        pictl.cases.isotropic_fixed_point_pi(2, 0.01, 0.02)
    with pytest.raises(pictl.InvalidParameterError, match="n must be >= 1"):
        pictl.cases.isotropic_fixed_point_pi(0, 0.01, 0.002)
    with pytest.raises(pictl.InvalidParameterError, match="det R > 0"):
        pictl.cases.normalized_operator(np.diag([1.0, -1.0]))
    with pytest.raises(pictl.InvalidParameterError, match="sigma2 must be > 0"):
        pictl.isotropic_state_covariance(0.5 * I2, sigma2=-1.0)


def test_continuous_time_statespace() -> None:
    sys = control.ss([[-1.0, 0.0], [0.0, -2.0]], [[1.0], [1.0]], np.eye(2), np.zeros((2, 1)))
    with pytest.raises(pictl.PictlError, match=r"discrete-time StateSpace \(dt > 0 or True\), got dt=0"):
        pictl.LinearLoop.from_statespace(sys, I2)


# -- fuzz review: the shared validators reject non-numeric, boolean, complex, huge input --------


@pytest.mark.parametrize(
    "bad, fragment",
    [
        ([["1", "0"], ["0", "1"]], "real numeric array"),
        ("abc", "real numeric array"),
        (np.eye(2, dtype=bool), "booleans"),
        (np.eye(2) * (1 + 1j), "complex"),
        ([[None, None], [None, None]], "real numeric array"),
        ([[1.0, 2.0], [3.0]], "real numeric array"),
        ({"a": 1}, "real numeric array"),
    ],
    ids=["strings", "str", "bool", "complex", "None", "ragged", "dict"],
)
@pytest.mark.parametrize("arg", ["T", "V", "sensor_noise", "motor_noise"])
def test_loop_rejects_non_real_matrices(arg: str, bad: object, fragment: str) -> None:
    kw: dict[str, Any] = {"T": 0.5 * I2, "V": I2, "sensor_noise": I2, "motor_noise": I2}
    kw[arg] = bad
    with pytest.raises(pictl.ShapeError, match=f"{arg}.*{fragment}"):
        pictl.LinearLoop(**kw)


@pytest.mark.parametrize("value", [1e300, 1e200])
def test_huge_entries_rejected_before_overflow(value: float) -> None:
    with pytest.raises(pictl.NonFiniteError, match=r"V has an entry of magnitude .* > 1e\+100"):
        pictl.LinearLoop(0.5 * I2, value * I2, I2, I2)
    with pytest.raises(pictl.NonFiniteError, match="R has an entry of magnitude"):
        pictl.predictive_information(value * I2, I2)


@pytest.mark.parametrize(
    "call",
    [
        lambda: pictl.spectral_radius(np.zeros((0, 0))),
        lambda: pictl.stationary_covariance(np.zeros((0, 0)), np.zeros((0, 0))),
        lambda: pictl.isotropic_pi(np.zeros((0, 0))),
        lambda: pictl.logdet_spd(np.zeros((0, 0))),
    ],
)
def test_zero_sized_matrices_rejected(call: Callable[[], object]) -> None:
    with pytest.raises(pictl.ShapeError, match="at least 1 x 1|n >= 1"):
        call()


@pytest.mark.parametrize("tau", [10**6, 10**400, 1e300])
def test_huge_tau_rejected_not_looped(tau: object) -> None:
    with pytest.raises(pictl.InvalidParameterError, match="tau must be at most 100000"):
        pictl.conditional_covariance(0.5 * I2, I2, tau)
    with pytest.raises(pictl.InvalidParameterError, match="tau must be at most"):
        pictl.PI(tau)


def test_huge_int_parameters_are_invalid_not_overflow() -> None:
    with pytest.raises(pictl.InvalidParameterError, match="sigma2 must be finite"):
        pictl.isotropic_state_power(0.5 * I2, 10**400)
    with pytest.raises(pictl.InvalidParameterError, match="objective weights"):
        10**400 * pictl.PI()
    with pytest.raises(pictl.InvalidParameterError, match="budget"):
        _ = pictl.StatePower() <= 10**400


@pytest.mark.parametrize("loop", ["abc", None, 3.0, np.eye(2)])
def test_loop_argument_must_be_a_loop(loop: object) -> None:
    with pytest.raises(pictl.InvalidParameterError, match="loop must be a pictl.LinearLoop"):
        pictl.analyze(loop, np.zeros((2, 2)))  # type: ignore[arg-type]
    with pytest.raises(pictl.InvalidParameterError, match="loop must be a pictl.LinearLoop"):
        pictl.PI().value(loop, np.zeros((2, 2)))  # type: ignore[arg-type]
    with pytest.raises(pictl.InvalidParameterError, match="loop must be a pictl.LinearLoop"):
        pictl.evaluate(loop, np.zeros((2, 2)))  # type: ignore[arg-type]


@pytest.mark.parametrize("mode", [np.array(["raise", "nan"]), None, 1])
def test_on_unstable_must_be_a_string(mode: object) -> None:
    with pytest.raises(pictl.InvalidParameterError, match="on_unstable"):
        pictl.stationary_covariance(0.5 * I2, I2, on_unstable=mode)  # type: ignore[arg-type]
    with pytest.raises(pictl.InvalidParameterError, match="on_unstable"):
        pictl.predictive_information(0.5 * I2, I2, on_unstable=mode)  # type: ignore[arg-type]
