"""Starts of the CasADi backend (solvers/casadi/problem.py): slow modes that no controller moves."""

from __future__ import annotations

import numpy as np
import pytest

import pictl
import solvers
from solvers import Status
from solvers.casadi.problem import start_radius


def _slow_fixed_mode_loop() -> pictl.LinearLoop:
    # issue 17, item 5: an uncontrollable mode at 0.999999; C = 0 stabilises (T is stable)
    T = np.diag([0.999999, 0.5, 0.3])
    T[1, 2] = 0.2
    return pictl.LinearLoop(T, np.array([[0.0], [1.0], [0.5]]), sensor_noise=np.eye(3))


def test_start_radius_sits_halfway_between_the_slowest_fixed_mode_and_one() -> None:
    assert start_radius(_slow_fixed_mode_loop()) == pytest.approx(0.9999995, rel=1e-15)
    assert start_radius(pictl.random_loop(3, 3, seed=0)) == 0.98


def test_casadi_solves_a_loop_with_a_fixed_mode_at_0_999999() -> None:
    loop = _slow_fixed_mode_loop()
    K = pictl.PI() - 0.1 * pictl.StatePower()
    r = solvers.maximize(loop, K, "casadi")  # was: "no stable starting point (rho >= 0.999)"
    assert r.status is Status.LOCAL_OPTIMUM, r.message
    ref = solvers.maximize(loop, K, "cvxpy")
    assert ref.status is Status.OPTIMAL
    assert r.value == pytest.approx(ref.value, rel=1e-9)
    assert r.value == pytest.approx(-49993.20210951622, rel=1e-9)
