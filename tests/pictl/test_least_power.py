"""pictl.least_power against independent routes: python-control's Riccati solver and a minimiser over C.

Issue 17: a floor 0.09 % too high passed the suite (test_lqr.py compared it with itself and with
random perturbations of size 0.05).
"""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy.optimize import minimize

import pictl


def _loop(seed: int, rho: float) -> pictl.LinearLoop:
    return pictl.random_loop(3, 1, seed=seed, spectral_radius=rho)


@pytest.mark.parametrize(("seed", "rho"), [(4, 1.3), (1, 1.1), (2, 0.8)])
def test_motor_floor_is_the_lqr_value_of_control_dare(seed: int, rho: float) -> None:
    # min E|a|^2 = Tr(D P) + Tr Sk with P = dare(T, V, Q = 0, R = I): the minimal-energy stabilising controller
    loop = _loop(seed, rho)
    floor, C = pictl.least_power(loop, pictl.MotorPower())
    n, m = loop.n, loop.m
    P, _, _ = control.dare(loop.T, loop.V, 1e-300 * np.eye(n), np.eye(m))
    ref = float(np.trace(loop.noise_covariance @ P) + np.trace(loop.motor_noise))
    if rho < 1.0:  # a stable world: C = 0, E|a|^2 = Tr Sk
        ref = float(np.trace(loop.motor_noise))
    assert floor == pytest.approx(ref, rel=1e-9)
    assert pictl.MotorPower().value(loop, C) == pytest.approx(floor, rel=1e-12)


@pytest.mark.parametrize(("seed", "rho"), [(4, 1.3), (1, 1.1), (2, 0.8)])
def test_state_floor_matches_control_dare_and_a_minimiser_over_C(seed: int, rho: float) -> None:
    loop = _loop(seed, rho)
    floor, C = pictl.least_power(loop, pictl.StatePower())
    assert pictl.StatePower().value(loop, C) == pytest.approx(floor, rel=1e-12)
    # LQR with state weight I and a vanishing motor weight: its cost tends to the floor from above
    n, m = loop.n, loop.m
    P, _, _ = control.dare(loop.T, loop.V, np.eye(n), 1e-10 * np.eye(m))
    lqr = float(np.trace(loop.noise_covariance @ P))
    assert floor <= lqr * (1 + 1e-12) and lqr == pytest.approx(floor, rel=1e-6)

    def f(x: np.ndarray) -> tuple[float, np.ndarray]:
        try:
            v, g = pictl.StatePower().value_and_gradient(loop, x.reshape(m, n))
        except pictl.UnstableLoopError:  # outside the stable region: the line search backs off
            return 1e300, np.zeros_like(x)
        return float(v), g.ravel()

    rng = np.random.default_rng(seed)
    best = min(minimize(f, (C + 0.01 * rng.standard_normal(C.shape)).ravel(), jac=True, method="BFGS",
                        options={"gtol": 1e-10}).fun for _ in range(3))
    assert best == pytest.approx(floor, rel=1e-9)
    assert best >= floor * (1 - 1e-12)
