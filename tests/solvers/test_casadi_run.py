"""One IPOPT start (solvers/casadi/run.py): a budget is met by the exact pictl value or the start fails.

Issue 17, item 3: IPOPT relaxes bounds by 1e-8 and meets the Lyapunov rows to its constraint
tolerance, so its converged points broke budgets by 1e-8 (state power) to 3.1e-7 (motor power)
relative on ``random_loop(3, 1, seed=4, spectral_radius=1.3)`` at 1.5 x the least power.
"""

from __future__ import annotations

import pytest

import pictl
import solvers
from solvers import Status


@pytest.mark.parametrize("term", [pictl.StatePower(), pictl.MotorPower()], ids=repr)
def test_budget_is_met_by_the_exact_value(term: pictl.Term) -> None:
    loop = pictl.random_loop(3, 1, seed=4, spectral_radius=1.3)
    floor, _ = pictl.least_power(loop, term)
    P = 1.5 * floor
    res = solvers.maximize(loop, pictl.PI(), constraints=[term <= P], backend="casadi")
    assert res.status is Status.LOCAL_OPTIMUM, res.message
    assert term.value(loop, res.C) <= P  # exactly, not to a tolerance
    ref = solvers.maximize(loop, pictl.PI(), constraints=[term <= P], backend="cvxpy")
    assert res.value == pytest.approx(ref.value, rel=1e-7)  # the budget is active: tightening costs ~1e-8


@pytest.mark.parametrize("term", [pictl.StatePower(), pictl.MotorPower()], ids=repr)
def test_budget_a_hair_below_the_least_power_is_not_a_local_optimum(term: pictl.Term) -> None:
    loop = pictl.random_loop(3, 1, seed=4, spectral_radius=1.3)
    floor, _ = pictl.least_power(loop, term)
    res = solvers.maximize(loop, pictl.PI(), constraints=[term <= 0.999999999 * floor], backend="casadi")
    assert res.status in (Status.FAILED, Status.INFEASIBLE), res.message
    assert res.C is None or term.value(loop, res.C) <= 0.999999999 * floor
