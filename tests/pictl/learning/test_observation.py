"""Observation and RuleState: the data a rule sees and carries."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import pictl
from pictl import learning as L


def test_rule_state_is_frozen_and_broadcasts() -> None:
    st0 = L.eq30(0.1).init(np.eye(2))
    with pytest.raises(dataclasses.FrozenInstanceError):
        st0.step = 3  # type: ignore[misc]
    ens = st0.broadcast(4)
    assert ens.C.shape == (4, 2, 2)
    ens.C[0, 0, 0] = 7.0
    assert ens.C[1, 0, 0] == 1.0 and st0.C[0, 0] == 1.0


def test_observation_from_loop_and_model_loop() -> None:
    loop = pictl.LinearLoop(0.5 * np.eye(2), np.array([[1.0], [0.5]]), np.eye(2), np.eye(1))
    obs = L.Observation.from_loop(loop, np.ones((3, 2)))
    assert obs.s_next.shape == (3, 2) and obs.a.shape == (3, 1)
    np.testing.assert_array_equal(obs.D, loop.noise_covariance)
    model = obs.model_loop()
    np.testing.assert_array_equal(model.noise_covariance, loop.noise_covariance)
    per_robot = dataclasses.replace(obs, T=np.stack([loop.T, 2 * loop.T, loop.T]))
    np.testing.assert_array_equal(per_robot.model_loop((1,)).T, 2 * loop.T)
    with pytest.raises(pictl.ShapeError, match="a must"):
        L.Observation.from_loop(loop, np.ones((3, 2)), a=np.ones((3, 2)))


def test_rule_state_advance_and_of() -> None:
    st = L.RuleState.of(np.eye(2))
    nxt = st.advance(2 * np.eye(2), skipped=3)
    assert (nxt.step, nxt.skipped) == (1, 3) and st.step == 0
    with pytest.raises(pictl.ShapeError):
        L.RuleState.of(np.zeros(3))
    with pytest.raises(pictl.NonFiniteError):
        L.RuleState.of(np.full((2, 2, 2), np.nan))


@pytest.mark.parametrize("C0", [1 + 2j, [[1, 2], [3]], {}, {"a": 1}, 10**400, [["a"]], object()])
def test_rule_state_of_rejects_non_numeric_c0_with_a_pictl_error(C0: object) -> None:
    with pytest.raises(pictl.PictlError, match="C0"):
        L.RuleState.of(C0)


def test_observation_from_loop_and_broadcast_check_their_arguments() -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    for bad in (1 + 2j, 10**400, [["a", "b"]], {}):
        with pytest.raises(pictl.PictlError, match="s must"):
            L.Observation.from_loop(loop, bad)
        with pytest.raises(pictl.PictlError, match="a must"):
            L.Observation.from_loop(loop, np.ones(2), a=bad)
    with pytest.raises(pictl.PictlError, match="loop must be a pictl.LinearLoop"):
        L.Observation.from_loop("loop", np.ones(2))
    with pytest.raises(pictl.PictlError, match="step must be an integer"):
        L.Observation.from_loop(loop, np.ones(2), step="x")
    st = L.RuleState.of(np.zeros((2, 2)))
    for bad in ("3", None, 0, -1, 2.5, np.ones(3)):
        with pytest.raises(pictl.PictlError, match="ensemble must be an integer"):
            st.broadcast(bad)
    with pytest.raises(pictl.PictlError, match="would need"):
        st.broadcast(10**12)
    with pytest.raises(pictl.PictlError, match="m must be an integer"):
        L.RuleState.of(np.zeros((2, 2)), np.ones(3))
