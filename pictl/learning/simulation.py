"""Simulating the self-referential loop: the robot runs, learns its world model and its controller.

``s[t+1] = T s[t] + V a[t] + rho``, ``a[t] = C[t] s[t] + kappa`` (Eq. 6-8; or
``a = tanh(C s) + kappa`` with ``saturate=True``), and after each step the rule
updates ``C`` from the observation, using either the true ``T, V, D`` or a world
model learned online by recursive least squares. ``K`` robots run at once
(states ``(K, n)``, controllers ``(K, m, n)``), each with its own noise, model and
controller.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import IdentifiabilityWarning, InvalidParameterError, PictlError, ShapeError, UnstableLoopError
from pictl.checks import as_real_array, check_allocation, describe
from pictl.display import RunProgress
from pictl.information import predictive_information
from pictl.learning._checks import check_forgetting, check_int, check_loop, check_positive
from pictl.learning.observation import Observation, RuleState
from pictl.learning.rules import Rule
from pictl.learning.trajectory import DivergenceInfo, SimulationInterrupted, Trajectory
from pictl.learning.world_model import RecursiveLeastSquares
from pictl.loop import LinearLoop
from pictl.lyapunov import spectral_radius, stable_mask, stationary_covariance

__all__ = ["DivergenceInfo", "Trajectory", "SimulationOptions", "simulate", "noise_factor"]

Array = NDArray[np.float64]
_CHUNK = 256  # noise is drawn in blocks of this many steps (fixed, so runs are reproducible)


# -- helpers ------------------------------------------------------------------------------------


def noise_factor(S: Array) -> Array:
    """A factor ``L`` with ``L L^T = S`` for a symmetric PSD ``S`` (eigen-decomposition, so singular is fine)."""
    w, U = np.linalg.eigh(0.5 * (S + S.T))
    return U * np.sqrt(np.maximum(w, 0.0))[None, :]


#: Largest ``steps * ensemble`` of one :func:`simulate` call (at ~10^7 robot-steps/s, about 20 minutes).
MAX_ROBOT_STEPS = 10**10


def closed_loops(T: Array, V: Array, C: Array, kron: Array | None = None) -> Array:
    """``T + V C_k`` for a stack of controllers ``C`` (K, m, n).

    With ``kron = (V kron I_n)^T`` (see :func:`closed_loop_kron`) one matrix product
    serves the whole ensemble, ``vec(V C) = (V kron I) vec(C)`` (row-major), which
    is fastest for small loops.
    """
    if kron is not None:
        K, m, n = C.shape
        return T + (C.reshape(K, m * n) @ kron).reshape(K, n, n)
    return T + V @ C


def closed_loop_kron(V: Array) -> Array | None:
    """``(V kron I_n)^T`` for :func:`closed_loops` when ``m n <= 16``, else ``None``."""
    n, m = V.shape
    return np.ascontiguousarray(np.kron(V, np.eye(n)).T, dtype=np.float64) if m * n <= 16 else None


def _initial_state(
    loop: LinearLoop, C: Array, initial_state: object, rng: np.random.Generator, K: int
) -> Array:
    n = loop.n
    if isinstance(initial_state, str):
        if initial_state == "zero":
            return np.zeros((K, n))
        if initial_state == "stationary":
            R = loop.T + loop.V @ C
            if np.all(C == C[0]):
                Sig = stationary_covariance(R[0], loop.noise_covariance)
                L = noise_factor(Sig)
                return rng.standard_normal((K, n)) @ L.T
            Sig = stationary_covariance(R, loop.noise_covariance)
            z = rng.standard_normal((K, n))
            return np.stack([noise_factor(Sig[k]) @ z[k] for k in range(K)])
        raise InvalidParameterError(
            f"initial_state must be 'stationary', 'zero' or an array of shape ({K}, {n}), got {initial_state!r}"
        )
    arr = as_real_array("initial_state", initial_state)  # type: ignore[arg-type]  # checked: finite, named
    if arr.shape == (n,):
        arr = np.broadcast_to(arr, (K, n)).copy()
    if arr.shape != (K, n):
        raise ShapeError(f"initial_state must have shape ({n},) or ({K}, {n}), got {arr.shape}")
    return arr


def _unstable_robots(R: Array) -> tuple[NDArray[np.intp], float]:
    """Indices of the unstable loops of a stack and their largest spectral radius (empty, 0.0 if all stable)."""
    ok = stable_mask(R)
    if bool(np.all(ok)):
        return np.zeros(0, dtype=np.intp), 0.0
    bad = np.flatnonzero(~ok)
    return bad, float(np.max(spectral_radius(R[bad])))


# -- run options and setup ---------------------------------------------------------------------


@dataclass(frozen=True)
class SimulationOptions:
    """The checked settings of one :func:`simulate` run (see its parameters).

    Attributes
    ----------
    steps, ensemble, seed : int
    forgetting, model_delta : float
        RLS forgetting factor and initial parameter variance.
    saturate : bool
    record_every : int
        Record period (resolved from ``None``).
    check_every : int
    warmup : int
        Steps with the rule switched off (resolved from ``None``).
    progress : bool or None
    """

    steps: int
    ensemble: int
    seed: int
    forgetting: float
    model_delta: float
    saturate: bool
    record_every: int
    check_every: int
    warmup: int
    progress: bool | None

    @classmethod
    def check(
        cls,
        loop: LinearLoop,
        steps: object,
        ensemble: object,
        seed: object,
        model: object,
        forgetting: object,
        saturate: object,
        record_every: object,
        progress: object,
        check_every: object,
        model_delta: object,
        warmup: object,
    ) -> SimulationOptions:
        """Validate the arguments of :func:`simulate` (raises :class:`InvalidParameterError`)."""
        steps_ = check_int("steps", steps, 0)
        K = check_int("ensemble size", ensemble, 1)
        check_allocation("simulate (ensemble x (n + m)^2)", K * (loop.n + loop.m) ** 2)
        total = steps_ * K  # a Python int: exact however large
        if total > MAX_ROBOT_STEPS:
            size = f"{float(total):.3g}" if total < 10**300 else f"about 10^{len(str(total)) - 1}"
            raise InvalidParameterError(
                f"steps x ensemble = {size} robot-steps exceeds {MAX_ROBOT_STEPS:.0e} "
                "(days of computing); reduce steps or ensemble"
            )
        seed_ = check_int("seed", seed, 0)
        f = check_forgetting(forgetting)
        every = check_int("check_every", check_every, 1)
        delta = check_positive("model_delta", model_delta)
        rec = max(1, math.ceil(steps_ / 100)) if record_every is None else check_int("record_every", record_every, 1)
        if not isinstance(saturate, bool):
            raise InvalidParameterError(f"saturate must be True or False, got {saturate!r}")
        if progress is not None and not isinstance(progress, (bool, np.bool_)):
            raise InvalidParameterError(f"progress must be True, False or None, got {describe(progress)}")
        if warmup is None:
            warm = 100 * (loop.n + loop.m) if (isinstance(model, str) and model == "rls") else 0
        else:
            warm = check_int("warmup", warmup, 0)
        show = None if progress is None else bool(progress)
        return cls(steps_, K, seed_, f, delta, saturate, rec, every, warm, show)


def _initial_rule_state(rule: Rule, loop: LinearLoop, C0: ArrayLike, K: int) -> RuleState:
    """``rule.init(C0)`` broadcast to the ensemble; raises if ``T + V C0`` is unstable for some robot."""
    n, m = loop.n, loop.m
    state = rule.init(C0)
    if state.C.ndim == 2:
        state = state.broadcast(K)
    if state.C.shape != (K, m, n):
        raise ShapeError(
            f"C0 must have shape ({m}, {n}) or ({K}, {m}, {n}) for this loop and ensemble, got {state.C.shape}"
        )
    bad, rad = _unstable_robots(closed_loops(loop.T, loop.V, state.C, closed_loop_kron(loop.V)))
    if bad.size:
        raise UnstableLoopError(
            f"C0 makes the closed loop T + V C0 unstable (spectral radius {rad:.6g} >= 1"
            + (f" for robots {bad[:8].tolist()}" if K > 1 else "")
            + "): choose a C0 with a stable loop before learning",
            rad,
        )
    return state


def _world_model(
    model: str | RecursiveLeastSquares, loop: LinearLoop, opts: SimulationOptions
) -> tuple[RecursiveLeastSquares | None, str]:
    """The online world model (``None`` for the true one) and its kind, ``"rls"`` or ``"true"``."""
    n, m, K = loop.n, loop.m, opts.ensemble
    if isinstance(model, RecursiveLeastSquares):
        if (model.n, model.m, model.ensemble) != (n, m, K):
            raise ShapeError(
                f"model is for (n, m, K) = ({model.n}, {model.m}, {model.ensemble}), but the run has ({n}, {m}, {K})"
            )
        return model, "rls"
    if isinstance(model, str) and model == "rls":
        if float(np.trace(loop.motor_noise)) == 0.0:
            warnings.warn(
                "model='rls' on a loop without motor noise: a = C s exactly, so T and V are not identifiable "
                "online and the rule follows a wrong world model (C often stays near C0). Give the loop "
                "motor_noise, or pass model='true'.",
                IdentifiabilityWarning,
                stacklevel=3,
            )
        return RecursiveLeastSquares(n, m, opts.forgetting, opts.model_delta, ensemble=K), "rls"
    if isinstance(model, str) and model == "true":
        return None, "true"
    raise InvalidParameterError(f"model must be 'rls', 'true' or a RecursiveLeastSquares, got {model!r}")


class _Recorder:
    """The records of a run, taken at step 0, every ``record_every`` steps and at the end."""

    def __init__(self, loop: LinearLoop, rls: RecursiveLeastSquares | None) -> None:
        self.T, self.V, self.D = loop.T, loop.V, loop.noise_covariance
        self.kron = closed_loop_kron(loop.V)
        self.rls = rls
        self.times: list[int] = []
        self.C: list[Array] = []
        self.pi: list[Array] = []
        self.err: list[Array] = []
        self.cond: list[Array] = []
        self.states: list[Array] = []

    def trim(self) -> None:
        """Drop a record that was left half-written (all lists to the same length)."""
        lists: list[list[Any]] = [self.times, self.C, self.states, self.pi, self.err]
        if self.rls is not None:
            lists.append(self.cond)
        keep = min(len(x) for x in lists)
        for x in lists:
            del x[keep:]

    def __call__(self, t: int, s: Array, C: Array) -> None:
        self.times.append(t)
        self.C.append(C.copy())
        self.states.append(s.copy())
        R = closed_loops(self.T, self.V, C, self.kron)
        self.pi.append(np.atleast_1d(np.asarray(predictive_information(R, self.D, on_unstable="nan"))))
        if self.rls is None:
            self.err.append(np.zeros(C.shape[0]))
        else:
            self.err.append(self.rls.error(self.T, self.V))
            self.cond.append(self.rls.condition_number())


# -- the simulation --------------------------------------------------------------------------------


def simulate(
    loop: LinearLoop,
    rule: Rule,
    C0: ArrayLike,
    steps: int,
    *,
    ensemble: int = 1,
    seed: int = 0,
    model: str | RecursiveLeastSquares = "rls",
    forgetting: float = 0.999,
    saturate: bool = False,
    record_every: int | None = None,
    progress: bool | None = None,
    initial_state: str | ArrayLike = "stationary",
    check_every: int = 1,
    model_delta: float = 100.0,
    warmup: int | None = None,
) -> Trajectory:
    """Run ``K`` robots that act, learn their world model and adapt their controller (Sec 6).

    Per step ``t`` and robot: ``a = C s + kappa`` (or ``tanh(C s) + kappa``),
    ``s' = T s + V a + rho`` with the loop's true ``T, V`` and noises, then the world
    model absorbs ``(s, a, s')`` and ``rule.update`` changes ``C`` from the
    :class:`Observation` (``s, s', a`` and the model ``T^, V^, D^``).

    Parameters
    ----------
    loop : pictl.LinearLoop
        The true world and noise.
    rule : Rule
        A learning rule (:mod:`pictl.learning.rules`).
    C0 : array_like
        Initial controller (m, n), one per robot (K, m, n), or for a parameterised
        gradient rule the parameter vector ``theta0``.
    steps : int
        Number of steps, >= 0 (``steps x ensemble`` at most :data:`MAX_ROBOT_STEPS`).
    ensemble : int, default 1
        Number of independent robots ``K``, >= 1.
    seed : int, default 0
        Seed of all random draws: the initial states, then per block of 256 steps
        the sensor noise (steps, K, n) and, if there is motor noise, the motor noise
        (steps, K, m) as standard normals mapped through ``L L^T = S``.
    model : {"rls", "true"} or RecursiveLeastSquares, default "rls"
        Learn ``T, V, D`` online with :class:`RecursiveLeastSquares` (started at
        zero; its noise model ``D^`` is refreshed every 64 steps), use the true
        ones, or use the given (pre-trained) RLS model, which keeps learning.
    forgetting : float, default 0.999
        RLS forgetting factor in (0, 1].
    saturate : bool, default False
        Saturating actuator ``a = tanh(C s) + kappa``. The rules stay the linear
        ones; the run still stops when ``T + V C`` becomes unstable (the rules and
        the recorded PI need it).
    record_every : int, optional
        Record period; default about 100 records per run.
    progress : bool or None
        ``False`` silent, ``True`` always a bar, ``None`` a bar only for runs
        longer than a few seconds on a terminal (never under pytest).
    initial_state : {"stationary", "zero"} or array_like
        ``s[0]``: drawn from the stationary distribution of ``T + V C0``, zero, or
        given (n,) / (K, n).
    check_every : int, default 1
        Period of the stability check of ``T + V C`` (finiteness is checked every
        step). With ``check_every > 1`` the reported divergence step is the first
        failed check.
    model_delta : float, default 100.0
        Initial parameter variance of the RLS model.
    warmup : int, optional
        Number of first steps during which the world model learns but ``C`` stays
        at ``C0`` (the rule is not called). Default: ``100 (n + m)`` for
        ``model="rls"`` (a model fitted to a handful of samples can send Eq. 27/29
        far outside their domain), 0 for the true or a given model.

    Returns
    -------
    Trajectory
        If the closed loop becomes unstable or a value non-finite, the run stops
        at that step; ``trajectory.diverged`` says where and why, and all records
        are finite.

    Raises
    ------
    InvalidParameterError
        Bad ``steps`` (``steps x ensemble`` above :data:`MAX_ROBOT_STEPS`), ``ensemble``, ``forgetting``,
        ``record_every``, ``progress`` (not a bool or None) ...
    UnstableLoopError
        ``T + V C0`` is unstable.
    ShapeError
        ``C0`` or ``initial_state`` of the wrong shape.
    """
    check_loop(loop)
    if not isinstance(rule, Rule):
        raise PictlError(f"rule must be a pictl.learning rule (init/update/...), got {type(rule).__name__}")
    opts = SimulationOptions.check(
        loop, steps, ensemble, seed, model, forgetting, saturate, record_every, progress, check_every, model_delta,
        warmup,
    )
    state = _initial_rule_state(rule, loop, C0, opts.ensemble)
    rls, model_kind = _world_model(model, loop, opts)
    rng = np.random.default_rng(opts.seed)
    s = _initial_state(loop, state.C, initial_state, rng, opts.ensemble)
    recorder = _Recorder(loop, rls)
    recorder(0, s, state.C)
    bar = RunProgress(opts.steps, opts.progress, f"simulate {getattr(rule, 'name', 'rule')}")
    t0 = time.perf_counter()
    interrupted = False
    try:
        state, s, done, diverged = _run(loop, rule, state, s, rls, rng, opts, recorder, bar.update)
    except KeyboardInterrupt:  # keep what was recorded: the record ends at the last recorded step
        recorder.trim()  # Ctrl-C may have landed inside a record
        interrupted, diverged, done = True, None, recorder.times[-1]
        s = recorder.states[-1]
    finally:
        bar.close()
    elapsed = time.perf_counter() - t0
    C = recorder.C[-1] if interrupted else state.C
    if not recorder.times or recorder.times[-1] != done:
        recorder(done, s, C)
    traj = Trajectory(
        times=np.asarray(recorder.times, dtype=np.int64),
        C=np.stack(recorder.C),
        pi=np.stack(recorder.pi),
        model_error=np.stack(recorder.err),
        model_condition=None if rls is None else np.stack(recorder.cond),
        states=np.stack(recorder.states),
        diverged=diverged,
        final_C=C.copy(),
        final_state=s.copy(),
        steps=opts.steps,
        steps_done=done,
        rule=str(getattr(rule, "name", type(rule).__name__)),
        model=model_kind,
        seed=opts.seed,
        record_every=opts.record_every,
        saturate=opts.saturate,
        elapsed=elapsed,
        skipped=int(state.skipped),
        warmup=min(opts.warmup, done),
        model_T=None if rls is None else rls.T.copy(),
        model_V=None if rls is None else rls.V.copy(),
        model_D=None if rls is None else rls.noise_covariance.copy(),
        rule_state=None if interrupted else state,
        interrupted=interrupted,
    )
    if interrupted:
        raise SimulationInterrupted(traj)
    return traj


def _run(
    loop: LinearLoop,
    rule: Rule,
    state: RuleState,
    s: Array,
    rls: RecursiveLeastSquares | None,
    rng: np.random.Generator,
    opts: SimulationOptions,
    record: Callable[[int, Array, Array], None],
    tick: Callable[[int], None],
) -> tuple[RuleState, Array, int, DivergenceInfo | None]:
    """The step loop of :func:`simulate`: returns the last good rule state and state, the steps done and
    why the run stopped early (``None`` if it did not)."""
    T, V, D = loop.T, loop.V, loop.noise_covariance
    K, n, m = opts.ensemble, loop.n, loop.m
    steps, rec, warm = opts.steps, opts.record_every, opts.warmup
    kron = closed_loop_kron(V)
    LrT = noise_factor(np.asarray(loop.sensor_noise)).T
    LkT = noise_factor(np.asarray(loop.motor_noise)).T
    motor = bool(np.any(LkT != 0.0))
    TT, VT = T.T, V.T
    C = state.C
    Tm, Vm, Dm = T, V, D
    rho, kap = np.zeros((0, K, n)), np.zeros((0, K, m))
    done = 0
    with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
        for t in range(steps):
            j = t % _CHUNK
            if j == 0:
                B = min(_CHUNK, steps - t)
                rho = rng.standard_normal((B, K, n)) @ LrT
                kap = rng.standard_normal((B, K, m)) @ LkT if motor else np.zeros((B, K, m))
            Cs = np.einsum("kmn,kn->km", C, s)
            a = (np.tanh(Cs) if opts.saturate else Cs) + kap[j]
            s_next = s @ TT + a @ VT + rho[j]
            if not math.isfinite(float(np.sum(s_next))):
                bad = np.flatnonzero(~np.all(np.isfinite(s_next), axis=-1))
                why = "the state became non-finite"
                return state, s, done, DivergenceInfo(t, why, tuple(int(i) for i in bad), s.copy(), C.copy())
            if rls is not None:
                rls.update(s, a, s_next)
                Tm, Vm, Dm = rls.T, rls.V, rls.noise_covariance
            if t >= warm:
                _, new_state = rule.update(state, Observation._unchecked(s, s_next, a, Tm, Vm, Dm, t))
                Cn = new_state.C
                if not math.isfinite(float(np.sum(Cn))):
                    bad = np.flatnonzero(~np.all(np.isfinite(Cn), axis=(-2, -1)))
                    why = "the controller became non-finite"
                    return state, s, done, DivergenceInfo(t, why, tuple(int(i) for i in bad), s.copy(), C.copy())
                if (t + 1) % opts.check_every == 0:
                    bad, rad = _unstable_robots(closed_loops(T, V, Cn, kron))
                    if bad.size:
                        why = f"the closed loop T + V C became unstable (spectral radius {rad:.6g} >= 1)"
                        info = DivergenceInfo(t, why, tuple(int(i) for i in bad), s.copy(), C.copy(), rad)
                        return state, s, done, info
                state, C = new_state, Cn
            s = s_next
            done = t + 1
            if done % rec == 0 and done != steps:
                record(done, s, C)
            if done % 64 == 0:
                tick(done)
    return state, s, done, None
