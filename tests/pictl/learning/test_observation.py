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


def _fields() -> dict[str, object]:
    return dict(s=np.ones((3, 2)), s_next=np.ones((3, 2)), a=np.ones((3, 1)), T=0.5 * np.eye(2),
                V=np.ones((2, 1)), D=np.eye(2), step=4)


def test_observation_checks_its_fields() -> None:
    obs = L.Observation(**{**_fields(), "s": [[1, 2]] * 3, "T": np.stack([0.5 * np.eye(2)] * 3)})  # type: ignore[arg-type]
    assert obs.s.dtype == np.float64 and obs.T.shape == (3, 2, 2)  # converted; per-robot models allowed
    bad: list[tuple[dict[str, object], type[Exception], str]] = [
        ({"s": "abc"}, pictl.ShapeError, "s must be a real numeric array"),
        ({"s": 3.0}, pictl.ShapeError, r"s must have shape \(\.\.\., n\)"),
        ({"s_next": np.ones((3, 3))}, pictl.ShapeError, r"s_next must have the shape of s \(3, 2\)"),
        ({"a": np.ones((3, 2))}, pictl.ShapeError, r"a must have shape \(3, 1\)"),
        ({"T": np.eye(3)}, pictl.ShapeError, r"T must have shape \(2, 2\) \(shared\) or \(3, 2, 2\)"),
        ({"T": np.zeros((4, 2, 2))}, pictl.ShapeError, r"T must have shape \(2, 2\)"),
        ({"V": np.ones((3, 1))}, pictl.ShapeError, r"V must have shape \(2, m\)"),
        ({"V": "x"}, pictl.ShapeError, "V must be a real numeric array"),
        ({"D": np.full((2, 2), np.nan)}, pictl.NonFiniteError, "D contains NaN"),
        ({"s": np.full((3, 2), np.inf)}, pictl.NonFiniteError, "s contains NaN"),
        ({"step": -1}, pictl.InvalidParameterError, "step must be an integer >= 0"),
        ({"step": "x"}, pictl.InvalidParameterError, "step must be an integer"),
    ]
    for change, error, message in bad:
        with pytest.raises(error, match=message):
            L.Observation(**{**_fields(), **change})  # type: ignore[arg-type]  # all accepted before
    with pytest.raises(pictl.ShapeError, match="T must"):
        dataclasses.replace(L.Observation(**_fields()), T=np.eye(3))  # type: ignore[arg-type]


def test_rule_state_checks_its_fields() -> None:
    st = L.RuleState([[1, 2], [3, 4]], 2, None, 1)  # type: ignore[arg-type]
    assert st.C.dtype == np.float64 and (st.step, st.skipped) == (2, 1)
    assert L.RuleState(np.zeros((4, 2, 2)), theta=np.zeros((4, 3))).theta.shape == (4, 3)  # type: ignore[union-attr]
    bad: list[tuple[dict[str, object], type[Exception], str]] = [
        ({"C": "x"}, pictl.ShapeError, "C must be a real numeric array"),
        ({"C": np.zeros(3)}, pictl.ShapeError, r"C must be a matrix \(m, n\) or a stack"),
        ({"C": np.zeros((2, 2, 2, 2))}, pictl.ShapeError, "C must be a matrix"),
        ({"C": np.full((2, 2), np.nan)}, pictl.NonFiniteError, "C contains NaN"),
        ({"C": np.eye(2), "step": -1}, pictl.InvalidParameterError, "step must be an integer >= 0"),
        ({"C": np.eye(2), "skipped": 0.5}, pictl.InvalidParameterError, "skipped must be an integer"),
        ({"C": np.eye(2), "theta": "x"}, pictl.ShapeError, "theta must be a real numeric array"),
        ({"C": np.zeros((4, 2, 2)), "theta": np.zeros((3, 2))}, pictl.ShapeError, r"theta must have shape \(4, p\)"),
        ({"C": np.eye(2), "theta": np.zeros((1, 2))}, pictl.ShapeError, r"theta must have shape \(p,\)"),
    ]
    for kwargs, error, message in bad:
        with pytest.raises(error, match=message):
            L.RuleState(**kwargs)  # type: ignore[arg-type]  # all accepted before
    # the states the rules return are not re-checked: a diverging update reaches simulate's divergence test
    nan = st.advance(np.full((2, 2), np.nan))
    assert nan.step == 3 and np.isnan(nan.C).all()
