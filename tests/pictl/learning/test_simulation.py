"""Simulation of the self-referential loop: equations, ensembles, records, divergence, saving."""

from __future__ import annotations

import dataclasses
import pathlib

import numpy as np
import pytest

import pictl
from pictl import learning as L
from pictl.learning._other_rules import _Frozen  # a custom rule in the one private form
from pictl.learning.simulation import noise_factor
from pictl.lyapunov import stable_mask


@pytest.fixture
def loop() -> pictl.LinearLoop:
    return pictl.LinearLoop(0.5 * pictl.rotation(0.7), np.eye(2), 0.3 * np.eye(2), 0.2 * np.eye(2))


class NaNRule(_Frozen):
    """A broken rule that returns NaN after a few steps (to test the divergence guard)."""

    name = "nan"

    def update(self, state: L.RuleState, obs: L.Observation) -> tuple[np.ndarray, L.RuleState]:
        dC = np.full_like(state.C, np.nan) if state.step >= 5 else np.zeros_like(state.C)
        return dC, state.advance(state.C + dC)


def test_trajectory_shapes_and_records(loop: pictl.LinearLoop) -> None:
    C0 = 0.1 * np.eye(2)
    tr = L.simulate(loop, L.eq32(1e-3, 1e-3), C0, 250, ensemble=5, record_every=50, model="rls", warmup=20)
    assert tr.ok and tr.steps_done == 250 and tr.ensemble == 5
    np.testing.assert_array_equal(tr.times, [0, 50, 100, 150, 200, 250])
    assert tr.C.shape == (6, 5, 2, 2) and tr.pi.shape == (6, 5) and tr.states.shape == (6, 5, 2)
    assert tr.model_error.shape == (6, 5) and tr.model_condition is not None and tr.model_condition.shape == (6, 5)
    assert tr.model_T is not None and tr.model_T.shape == (5, 2, 2)
    for arr in (tr.C, tr.pi, tr.model_error, tr.states, tr.model_condition):
        assert np.all(np.isfinite(arr))
    pi0 = pictl.predictive_information(loop.closed_loop(C0), loop.noise_covariance)
    assert tr.pi[0] == pytest.approx(np.full(5, pi0))
    np.testing.assert_array_equal(tr.C[-1], tr.final_C)
    assert tr.warmup == 20 and tr.robot_steps_per_second > 0
    np.testing.assert_array_equal(tr.C[0], tr.C[0][0][None].repeat(5, 0))  # all robots start at C0
    assert not np.allclose(tr.final_C[0], tr.final_C[1])  # but learn from their own noise


def test_simulation_follows_the_loop_equations(loop: pictl.LinearLoop) -> None:
    """s' = T s + V a + rho, a = C s + kappa (or tanh(C s) + kappa), with the documented noise stream."""
    K, steps, seed = 3, 40, 9
    C0 = np.array([[0.3, -0.2], [0.1, 0.4]])
    for saturate in (False, True):
        tr = L.simulate(
            loop, L.frozen(), C0, steps, ensemble=K, seed=seed, model="true", saturate=saturate,
            initial_state="zero", record_every=1,
        )
        rng = np.random.default_rng(seed)
        rho = rng.standard_normal((steps, K, 2)) @ noise_factor(np.asarray(loop.sensor_noise)).T
        kap = rng.standard_normal((steps, K, 2)) @ noise_factor(np.asarray(loop.motor_noise)).T
        s = np.zeros((K, 2))
        ref = [s]
        for t in range(steps):
            Cs = s @ C0.T
            a = (np.tanh(Cs) if saturate else Cs) + kap[t]
            s = s @ loop.T.T + a @ loop.V.T + rho[t]
            ref.append(s)
        np.testing.assert_allclose(tr.states, np.stack(ref), rtol=1e-12, atol=1e-14)


def test_stationary_initial_state(loop: pictl.LinearLoop) -> None:
    C0 = 0.2 * pictl.rotation(1.0)
    tr = L.simulate(loop, L.frozen(), C0, 0, ensemble=40000, model="true")
    Sigma = pictl.stationary_covariance(loop.closed_loop(C0), loop.noise_covariance)
    np.testing.assert_allclose(np.cov(tr.states[0].T), Sigma, atol=0.03)
    tr2 = L.simulate(loop, L.frozen(), C0, 3, initial_state=[1.0, 2.0], model="true", record_every=1)
    np.testing.assert_array_equal(tr2.states[0, 0], [1.0, 2.0])
    per_robot = np.stack([0.1 * np.eye(2), 0.2 * np.eye(2)])
    tr3 = L.simulate(loop, L.frozen(), per_robot, 3, ensemble=2, model="true")
    np.testing.assert_array_equal(tr3.final_C, per_robot)


def test_warmup_keeps_the_controller(loop: pictl.LinearLoop) -> None:
    tr = L.simulate(loop, L.eq32(1e-2, 1e-2), 0.1 * np.eye(2), 60, model="rls", warmup=30, record_every=1)
    np.testing.assert_array_equal(tr.C[30], tr.C[0])
    assert not np.array_equal(tr.C[31], tr.C[0])


def test_divergence_stops_the_run_without_nans(loop: pictl.LinearLoop) -> None:
    """Eq. 27 has no fixed point (the PI is unbounded): R reaches the stability boundary and the run stops there."""
    tr = L.simulate(loop, L.eq27(0.05), 0.1 * np.eye(2), 5000, ensemble=3, model="true", record_every=7)
    d = tr.diverged
    assert d is not None and not tr.ok
    assert 0 < d.step < 5000 and tr.steps_done == d.step
    assert "unstable" in d.reason and d.spectral_radius is not None and d.spectral_radius >= 1.0
    assert len(d.robots) >= 1 and d.last_C.shape == (3, 2, 2) and d.last_state.shape == (3, 2)
    np.testing.assert_array_equal(tr.final_C, d.last_C)
    assert tr.times[-1] == d.step
    for arr in (tr.C, tr.pi, tr.states, tr.final_C, tr.final_state):
        assert np.all(np.isfinite(arr))
    assert np.all(pictl.spectral_radius(loop.T + loop.V @ d.last_C) < 1.0)
    assert "diverged at step" in str(d)


def test_non_finite_values_stop_the_run(loop: pictl.LinearLoop) -> None:
    tr = L.simulate(loop, NaNRule(), 0.1 * np.eye(2), 100, ensemble=2, model="true")
    assert tr.diverged is not None and tr.diverged.step == 5 and "non-finite" in tr.diverged.reason
    assert tr.diverged.robots == (0, 1)
    assert np.all(np.isfinite(tr.C)) and np.all(np.isfinite(tr.final_C))


def test_save_and_load_round_trip(loop: pictl.LinearLoop, tmp_path) -> None:
    tr = L.simulate(loop, L.eq27(0.05), 0.1 * np.eye(2), 3000, ensemble=2, model="rls", warmup=50)
    assert tr.diverged is not None
    path = tr.save(tmp_path / "run")
    assert path.suffix == ".npz" and path.exists()
    back = L.Trajectory.load(path)
    for f in dataclasses.fields(L.Trajectory):
        if f.name in ("rule_state", "diverged"):
            continue
        a, b = getattr(tr, f.name), getattr(back, f.name)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b)
        else:
            assert a == b, f.name
    assert back.diverged is not None and back.diverged.step == tr.diverged.step
    np.testing.assert_array_equal(back.diverged.last_C, tr.diverged.last_C)
    tr2 = L.simulate(loop, L.frozen(), 0.1 * np.eye(2), 10, model="true")
    back2 = L.Trajectory.load(tr2.save(tmp_path / "ok.npz"))
    assert back2.diverged is None and back2.model_condition is None


def test_progress_is_silent_when_off(loop: pictl.LinearLoop, capsys: pytest.CaptureFixture[str]) -> None:
    L.simulate(loop, L.frozen(), 0.1 * np.eye(2), 200, progress=False, model="true")
    L.simulate(loop, L.frozen(), 0.1 * np.eye(2), 200, model="true")  # auto: silent under pytest
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""
    L.simulate(loop, L.frozen(), 0.1 * np.eye(2), 200, progress=True, model="true")  # forced bar must not fail


def test_gradient_rule_with_rotation_parameters_in_an_ensemble() -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), 0.3 * np.eye(2), 0.3 * np.eye(2))
    rule = L.gradient_ascent(pictl.PI() - 0.3 * pictl.StatePower(), 0.05, pictl.Rotation())
    tr = L.simulate(loop, rule, np.array([0.3, 0.2]), 30, ensemble=3, model="true", record_every=10)
    assert tr.ok and tr.rule_state is not None and tr.rule_state.theta is not None
    assert tr.rule_state.theta.shape == (3, 2)
    np.testing.assert_allclose(tr.final_C[1], pictl.Rotation().matrix(tr.rule_state.theta[1]))
    # with the true model every robot follows the same deterministic gradient
    np.testing.assert_allclose(tr.final_C[0], tr.final_C[2])
    assert tr.rule_state.theta[0, 0] > 0.3


def test_stacked_pi_and_stable_mask() -> None:
    # the simulation records use pictl.lyapunov.stable_mask and the stacked predictive_information
    rng = np.random.default_rng(4)
    for n in (1, 2, 3, 5):
        R = 0.5 * rng.standard_normal((60, n, n))
        rad = np.max(np.abs(np.linalg.eigvals(R)), axis=-1)
        np.testing.assert_array_equal(stable_mask(R), rad < 1.0)
        ok = R[rad < 0.97]
        D = np.eye(n) + 0.1 * np.ones((n, n))
        exact = np.array([pictl.predictive_information(r, D) for r in ok])
        np.testing.assert_allclose(pictl.predictive_information(ok, D), exact, rtol=1e-9)


@pytest.mark.filterwarnings("ignore::pictl.IdentifiabilityWarning")  # loops without motor noise
def test_simulation_helpers_and_trajectory_files_raise_pictl_errors(tmp_path: pathlib.Path) -> None:
    for bad in ("3", None, np.ones((2, 3)), np.zeros(0), [[["a"]]]):
        with pytest.raises(pictl.PictlError, match="R must"):
            stable_mask(bad)
        with pytest.raises(pictl.PictlError, match="R must"):
            pictl.predictive_information(bad, np.eye(2))
    with pytest.raises(pictl.PictlError, match="D"):
        pictl.predictive_information(np.zeros((1, 3, 3)), -np.eye(3))
    with pytest.raises(pictl.PictlError, match="D must be a real numeric array"):
        pictl.predictive_information(np.zeros((1, 2, 2)), "x")
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    with pytest.raises(pictl.PictlError, match="ensemble"):
        L.simulate(loop, L.eq29(0.01, 0.002), np.zeros((2, 2)), 1, ensemble=10**9)
    tr = L.simulate(loop, L.eq29(0.01, 0.002), np.zeros((2, 2)), 5)
    for bad in (None, 3, "", tmp_path):
        with pytest.raises(pictl.PictlError, match="path"):
            tr.save(bad)
        with pytest.raises(pictl.PictlError, match="path"):
            L.Trajectory.load(bad)
    with pytest.raises(pictl.PictlError, match="cannot write"):
        tr.save(tmp_path / "missing" / "x.npz")
    (tmp_path / "junk.npz").write_text("junk")
    np.savez(tmp_path / "other.npz", a=np.ones(3))
    for name in ("junk.npz", "other.npz", "absent.npz"):
        with pytest.raises(pictl.PictlError, match="not a trajectory file"):
            L.Trajectory.load(tmp_path / name)


def test_simulate_rejects_a_huge_number_of_robot_steps() -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    with pytest.raises(pictl.PictlError, match="robot-steps exceeds"):
        L.simulate(loop, L.eq29(0.01, 0.002), np.zeros((2, 2)), 10**12)
    with pytest.raises(pictl.PictlError, match="robot-steps exceeds"):
        L.simulate(loop, L.eq29(0.01, 0.002), np.zeros((2, 2)), 10**6, ensemble=10**5)


def test_simulate_refuses_an_astronomical_step_count_and_a_progress_that_is_no_bool(loop: pictl.LinearLoop) -> None:
    with pytest.raises(pictl.InvalidParameterError, match=r"about 10\^400 robot-steps exceeds"):
        L.simulate(loop, L.frozen(), 0.1 * np.eye(2), 10**400, model="true")  # OverflowError before
    for bad in ("no", 1, 0.0, [], "True"):
        with pytest.raises(pictl.InvalidParameterError, match="progress must be True, False or None, got"):
            L.simulate(loop, L.frozen(), 0.1 * np.eye(2), 5, model="true", progress=bad)  # type: ignore[arg-type]
    tr = L.simulate(loop, L.frozen(), 0.1 * np.eye(2), 5, model="true", progress=np.False_)  # type: ignore[arg-type]
    assert tr.ok
