"""PBH tests and the stabilising controller (pictl/controllability.py)."""

import numpy as np
import pytest

import pictl


def test_uncontrollable_stable_mode_is_stabilizable_not_controllable() -> None:
    loop = pictl.LinearLoop(np.diag([0.99, 0.2]), [[0.0], [1.0]], np.eye(2))
    assert not pictl.controllable(loop)
    assert pictl.stabilizable(loop)
    np.testing.assert_allclose(pictl.uncontrollable_modes(loop), [0.99])
    C = pictl.stabilizing_controller(loop)
    assert C is not None and C.shape == (1, 2)
    assert pictl.spectral_radius(loop.closed_loop(C)) < 1.0


def test_unstable_uncontrollable_mode_is_not_stabilizable() -> None:
    loop = pictl.LinearLoop(np.diag([1.5, 0.2]), [[0.0], [1.0]], np.eye(2))
    assert not pictl.stabilizable(loop)
    np.testing.assert_allclose(pictl.uncontrollable_modes(loop, unstable_only=True), [1.5])
    assert pictl.stabilizing_controller(loop) is None


@pytest.mark.parametrize("seed", range(5))
def test_unstable_controllable_loop_gets_a_stabilizing_gain(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, m = 5, 2
    T = 1.5 * rng.standard_normal((n, n))
    V = rng.standard_normal((n, m))
    loop = pictl.LinearLoop(T, V, np.eye(n))
    assert pictl.spectral_radius(T) > 1.0
    assert pictl.controllable(loop) and pictl.stabilizable(loop)
    C = pictl.stabilizing_controller(loop)
    assert C is not None
    assert pictl.spectral_radius(loop.closed_loop(C)) < 1.0


def test_unstable_only_must_be_a_bool() -> None:
    loop = pictl.random_loop(2, 2, seed=0, spectral_radius=0.5)
    with pytest.raises(pictl.InvalidParameterError, match="unstable_only must be True or False, got 'no'"):
        pictl.uncontrollable_modes(loop, unstable_only="no")  # type: ignore[arg-type]
