"""Bad input: each a clear PictlError subclass, raised before any run starts."""

from __future__ import annotations

import numpy as np
import pytest

import pictl
from pictl import learning as L

LOOP = pictl.LinearLoop(0.5 * np.eye(2), np.eye(2), np.eye(2))
BAD_RATES = [0.0, -0.01, float("nan"), float("inf"), "0.1", True]


@pytest.mark.parametrize("eps", BAD_RATES)
@pytest.mark.parametrize(
    "make",
    [
        lambda e: L.eq27(e),
        lambda e: L.eq29(e, 0.001),
        lambda e: L.eq30(e),
        lambda e: L.eq31(e),
        lambda e: L.eq32(e, 0.001),
        lambda e: L.gradient_ascent(pictl.PI(), e),
    ],
    ids=["eq27", "eq29", "eq30", "eq31", "eq32", "gradient"],
)
def test_learning_rate_must_be_positive_and_finite(make, eps) -> None:
    with pytest.raises(pictl.InvalidParameterError, match="learning rate eps"):
        make(eps)


@pytest.mark.parametrize("lam", [0.01, 0.02])
def test_eq29_needs_lambda_below_eps(lam: float) -> None:
    with pytest.raises(pictl.InvalidParameterError, match="gamma"):
        L.eq29(0.01, lam)
    with pytest.raises(pictl.InvalidParameterError, match="gamma"):
        L.make_rule({"name": "eq29", "eps": 0.01, "lam": lam})


@pytest.mark.parametrize("lam", [0.0, -1.0, float("nan")])
def test_eq29_lambda_positive(lam: float) -> None:
    with pytest.raises(pictl.InvalidParameterError, match="lam"):
        L.eq29(0.01, lam)


def test_eq32_lambda_nonnegative() -> None:
    with pytest.raises(pictl.InvalidParameterError, match="lam"):
        L.eq32(0.01, -0.1)
    assert L.eq32(0.01, 0.0).lam == 0.0


@pytest.mark.parametrize("f", [0.0, -0.1, 1.0001, float("nan")])
def test_forgetting_factor_in_unit_interval(f: float) -> None:
    with pytest.raises(pictl.InvalidParameterError, match="forgetting"):
        L.simulate(LOOP, L.eq30(0.01), np.zeros((2, 2)), 10, forgetting=f)


@pytest.mark.parametrize("K", [0, -3, 1.5])
def test_ensemble_at_least_one(K) -> None:
    with pytest.raises(pictl.InvalidParameterError, match="ensemble"):
        L.simulate(LOOP, L.eq30(0.01), np.zeros((2, 2)), 10, ensemble=K)


@pytest.mark.parametrize("steps", [-1, 2.5, "10"])
def test_steps_nonnegative_integer(steps) -> None:
    with pytest.raises(pictl.InvalidParameterError, match="steps"):
        L.simulate(LOOP, L.eq30(0.01), np.zeros((2, 2)), steps)


def test_unstable_C0_rejected() -> None:
    with pytest.raises(pictl.UnstableLoopError, match="C0") as info:
        L.simulate(LOOP, L.eq30(0.01), 0.6 * np.eye(2), 10)
    assert info.value.spectral_radius == pytest.approx(1.1)
    per_robot = np.stack([np.zeros((2, 2)), 0.6 * np.eye(2)])
    with pytest.raises(pictl.UnstableLoopError, match="robots \\[1\\]"):
        L.simulate(LOOP, L.eq30(0.01), per_robot, 10, ensemble=2)
    with pytest.raises(pictl.UnstableLoopError, match="C0"):
        L.find_fixed_point(L.eq29(0.01, 0.001), LOOP, 0.6 * np.eye(2))
    with pytest.raises(pictl.UnstableLoopError, match="C0"):
        L.expected_path(L.eq29(0.01, 0.001), LOOP, 0.6 * np.eye(2), 10)


@pytest.mark.filterwarnings("ignore::pictl.IdentifiabilityWarning")  # LOOP has no motor noise
def test_other_simulation_arguments() -> None:
    C0 = np.zeros((2, 2))
    with pytest.raises(pictl.ShapeError, match="C0"):
        L.simulate(LOOP, L.eq30(0.01), np.zeros((3, 2)), 10)
    with pytest.raises(pictl.ShapeError, match="C0"):
        L.simulate(LOOP, L.eq30(0.01), np.zeros((3, 2, 2)), 10, ensemble=2)
    with pytest.raises(pictl.InvalidParameterError, match="model"):
        L.simulate(LOOP, L.eq30(0.01), C0, 10, model="oracle")
    with pytest.raises(pictl.ShapeError, match="model is for"):
        L.simulate(LOOP, L.eq30(0.01), C0, 10, model=L.RecursiveLeastSquares(2, 1))
    with pytest.raises(pictl.InvalidParameterError, match="record_every"):
        L.simulate(LOOP, L.eq30(0.01), C0, 10, record_every=0)
    with pytest.raises(pictl.InvalidParameterError, match="initial_state"):
        L.simulate(LOOP, L.eq30(0.01), C0, 10, initial_state="random")
    with pytest.raises(pictl.ShapeError, match="initial_state"):
        L.simulate(LOOP, L.eq30(0.01), C0, 10, initial_state=np.zeros(3))
    with pytest.raises(pictl.InvalidParameterError, match="saturate"):
        L.simulate(LOOP, L.eq30(0.01), C0, 10, saturate=1)  # type: ignore[arg-type]
    with pytest.raises(pictl.InvalidParameterError, match="warmup"):
        L.simulate(LOOP, L.eq30(0.01), C0, 10, warmup=-1)
    with pytest.raises(pictl.PictlError, match="loop"):
        L.simulate("loop", L.eq30(0.01), C0, 10)  # type: ignore[arg-type]
    with pytest.raises(pictl.PictlError, match="rule"):
        L.simulate(LOOP, "eq30", C0, 10)  # type: ignore[arg-type]
    with pytest.raises(pictl.NonFiniteError):
        L.simulate(LOOP, L.eq30(0.01), np.full((2, 2), np.nan), 10)


def test_other_rule_arguments() -> None:
    with pytest.raises(pictl.InvalidParameterError, match="norm"):
        L.normalized(L.eq30(0.01), 0.0)
    with pytest.raises(pictl.InvalidParameterError, match="non-zero"):
        L.normalized(L.eq30(0.01), 1.0).init(np.zeros((2, 2)))
    with pytest.raises(pictl.InvalidParameterError, match="matrix rule"):
        L.normalized(L.gradient_ascent(pictl.PI(), 0.1, pictl.Rotation()), 1.0)
    with pytest.raises(pictl.PictlError, match="objective"):
        L.gradient_ascent("PI", 0.1)  # type: ignore[arg-type]
    with pytest.raises(pictl.PictlError, match="parameterization"):
        L.gradient_ascent(pictl.PI(), 0.1, parameterization="rotation")  # type: ignore[arg-type]
    with pytest.raises(pictl.ShapeError):
        L.eq30(0.1).expected_update(LOOP, np.zeros((3, 3)))
    with pytest.raises(pictl.UnstableLoopError):
        L.eq30(0.1).expected_update(LOOP, 0.6 * np.eye(2))
    with pytest.raises(pictl.ShapeError):
        L.Observation.from_loop(LOOP, np.zeros(3))
    with pytest.raises(pictl.InvalidParameterError):
        L.FixedGainRotation(-1.0)
