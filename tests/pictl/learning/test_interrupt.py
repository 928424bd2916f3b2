"""Ctrl-C during a simulation keeps what was recorded (pictl.learning.SimulationInterrupted)."""

from __future__ import annotations

import numpy as np
import pytest

import pictl
from pictl import learning as L


class _InterruptAfter:
    """A rule wrapper whose update raises KeyboardInterrupt on its ``n``-th call (a Ctrl-C mid-run)."""

    def __init__(self, rule: L.Rule, n: int) -> None:
        self._rule, self._n, self.calls = rule, n, 0

    def __getattr__(self, name: str) -> object:
        return getattr(self._rule, name)

    def update(self, *args: object, **kwargs: object) -> object:
        self.calls += 1
        if self.calls == self._n:
            raise KeyboardInterrupt
        return self._rule.update(*args, **kwargs)


def test_interrupted_simulation_keeps_the_record(tmp_path) -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2), 0.1 * np.eye(2))
    rule = _InterruptAfter(L.eq29(eps=0.01, lam=0.002), 700)
    with pytest.raises(L.SimulationInterrupted) as info:
        L.simulate(loop, rule, 0.1 * np.eye(2), 5000, model="true", record_every=100, progress=False)
    assert isinstance(info.value, KeyboardInterrupt)
    traj = info.value.trajectory
    assert traj.interrupted and traj.steps == 5000
    assert traj.steps_done == 600 and list(traj.times) == list(range(0, 700, 100))
    np.testing.assert_array_equal(traj.final_C, traj.C[-1])
    again = L.Trajectory.load(traj.save(tmp_path / "t.npz"))
    assert again.interrupted and again.steps_done == 600
    complete = L.simulate(loop, L.eq29(eps=0.01, lam=0.002), 0.1 * np.eye(2), 600, model="true", record_every=100,
                          progress=False)
    np.testing.assert_allclose(traj.C, complete.C)  # the same seed: the record is the run's own
