"""The seeded random loop generator (pictl/random_loops.py)."""

import numpy as np
import pytest

import pictl


def test_same_seed_same_loop_and_requested_radius() -> None:
    a = pictl.random_loop(6, 2, seed=3, spectral_radius=0.7, motor_noise=0.1)
    b = pictl.random_loop(6, 2, seed=3, spectral_radius=0.7, motor_noise=0.1)
    np.testing.assert_array_equal(a.T, b.T)
    np.testing.assert_array_equal(a.noise_covariance, b.noise_covariance)
    assert pictl.spectral_radius(a.T) == pytest.approx(0.7, rel=1e-12)
    np.testing.assert_allclose(a.motor_noise, 0.1 * np.eye(2))
    assert np.linalg.eigvalsh(a.sensor_noise)[0] >= 0.5 - 1e-12


def test_isotropic_and_zero_radius() -> None:
    loop = pictl.random_loop(3, 1, seed=0, spectral_radius=0.0, noise="isotropic")
    np.testing.assert_array_equal(loop.T, np.zeros((3, 3)))
    np.testing.assert_array_equal(loop.sensor_noise, np.eye(3))


@pytest.mark.parametrize("kw", [{"noise": "pink"}, {"spectral_radius": -1.0}, {"motor_noise": float("nan")}])
def test_bad_arguments_name_themselves(kw: dict) -> None:
    with pytest.raises(pictl.InvalidParameterError, match=next(iter(kw))):
        pictl.random_loop(3, 1, seed=0, **kw)


def test_huge_sizes_are_refused_before_any_allocation() -> None:
    for n in (10**12, 10**400):
        with pytest.raises(pictl.AllocationError, match=r"random_loop's T \(n x n\) and V \(n x m\) would need"):
            pictl.random_loop(n, 1, seed=0)
