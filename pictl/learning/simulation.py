"""Simulating the self-referential loop: the robot runs, learns its world model and its controller.

``s[t+1] = T s[t] + V a[t] + rho``, ``a[t] = C[t] s[t] + kappa`` (Eq. 6-8; or
``a = tanh(C s) + kappa`` with ``saturate=True``), and after each step the rule
updates ``C`` from the observation, using either the true ``T, V, D`` or a world
model learned online by recursive least squares. ``K`` robots run at once
(states ``(K, n)``, controllers ``(K, m, n)``), each with its own noise, model and
controller.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, PictlError, ShapeError, UnstableLoopError
from pictl._validation import as_matrix, as_square_stack, check_allocation, check_covariance
from pictl.information import predictive_information
from pictl.learning._checks import check_forgetting, check_int, check_loop, check_positive
from pictl.learning._progress import RunProgress
from pictl.learning.observation import Observation, RuleState
from pictl.learning.rules import Rule
from pictl.learning.world_model import RecursiveLeastSquares
from pictl.loop import LinearLoop
from pictl.lyapunov import stationary_covariance

__all__ = ["DivergenceInfo", "Trajectory", "simulate", "stable_mask", "batched_pi", "noise_factor"]

Array = NDArray[np.float64]
_CHUNK = 256  # noise is drawn in blocks of this many steps (fixed, so runs are reproducible)


@dataclass(frozen=True)
class DivergenceInfo:
    """Why and where a run stopped early.

    Attributes
    ----------
    step : int
        The update of step ``step`` (from ``s[step]``, ``C[step]``) produced an
        unstable closed loop or a non-finite value; nothing of it was kept.
    reason : str
        Human readable cause.
    robots : tuple of int
        Indices of the robots that failed.
    last_state : ndarray, shape (K, n)
        The last finite states ``s[step]``.
    last_C : ndarray, shape (K, m, n)
        The last finite controllers ``C[step]``.
    spectral_radius : float or None
        Largest spectral radius of the true closed loop ``T + V C`` among the failed
        robots (``None`` if the failure was a non-finite value).
    """

    step: int
    reason: str
    robots: tuple[int, ...]
    last_state: Array
    last_C: Array
    spectral_radius: float | None = None

    def __str__(self) -> str:
        return f"diverged at step {self.step} (robots {list(self.robots)[:8]}): {self.reason}"


@dataclass(frozen=True)
class Trajectory:
    """Record of a simulation run (:func:`simulate`).

    Records are taken at ``times`` (step 0, every ``record_every`` steps, and the
    last step reached).

    Attributes
    ----------
    times : ndarray of int, shape (R,)
    C : ndarray, shape (R, K, m, n)
        Controllers.
    pi : ndarray, shape (R, K)
        Exact one-step PI (Eq. 16) of the true loop ``T + V C`` under the current
        ``C`` (nats).
    model_error : ndarray, shape (R, K)
        Relative error ``|[T^ V^] - [T V]|_F / |[T V]|_F`` of the world model
        (zeros when the true model is used).
    model_condition : ndarray, shape (R, K), or None
        Condition number of the RLS excitation matrix (``None`` for the true model);
        about 1e15 means ``T`` and ``V`` are not identifiable.
    states : ndarray, shape (R, K, n)
        Sampled states ``s[t]`` at the record times.
    diverged : DivergenceInfo or None
    final_C : ndarray, shape (K, m, n)
    final_state : ndarray, shape (K, n)
    steps : int
        Steps requested.
    steps_done : int
        Steps completed (``< steps`` if the run diverged).
    rule : str
        Name of the rule.
    model : str
        ``"rls"`` or ``"true"``.
    seed : int
    record_every : int
    saturate : bool
    elapsed : float
        Wall time in seconds.
    skipped : int
        Robot-updates the rule skipped (model outside its domain).
    warmup : int
        Initial steps in which only the world model learned.
    model_T, model_V, model_D : ndarray or None
        Final learned model, shapes (K, n, n), (K, n, m), (K, n, n).
    rule_state : RuleState or None
        Final state of the rule (not saved to disk).
    """

    times: Array
    C: Array
    pi: Array
    model_error: Array
    model_condition: Array | None
    states: Array
    diverged: DivergenceInfo | None
    final_C: Array
    final_state: Array
    steps: int
    steps_done: int
    rule: str
    model: str
    seed: int
    record_every: int
    saturate: bool
    elapsed: float
    skipped: int = 0
    warmup: int = 0
    model_T: Array | None = None
    model_V: Array | None = None
    model_D: Array | None = None
    rule_state: RuleState | None = field(default=None, compare=False, repr=False)

    @property
    def ok(self) -> bool:
        """``True`` if the run completed without divergence."""
        return self.diverged is None

    @property
    def ensemble(self) -> int:
        """Number of robots ``K``."""
        return int(self.final_C.shape[0])

    @property
    def pi_final(self) -> Array:
        """PI at the last record, shape (K,)."""
        return self.pi[-1]

    @property
    def robot_steps_per_second(self) -> float:
        """Throughput ``K * steps_done / elapsed``."""
        return self.ensemble * self.steps_done / max(self.elapsed, 1e-12)

    def save(self, path: str | Path) -> Path:
        """Write the record to a ``.npz`` file (arrays plus a JSON ``meta`` entry); returns the path."""
        path = _check_path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(path.suffix + ".npz") if path.suffix else path.with_suffix(".npz")
        arrays: dict[str, Any] = {
            "times": self.times,
            "C": self.C,
            "pi": self.pi,
            "model_error": self.model_error,
            "states": self.states,
            "final_C": self.final_C,
            "final_state": self.final_state,
        }
        for key in ("model_condition", "model_T", "model_V", "model_D"):
            val = getattr(self, key)
            if val is not None:
                arrays[key] = val
        meta: dict[str, Any] = {
            "steps": self.steps,
            "steps_done": self.steps_done,
            "rule": self.rule,
            "model": self.model,
            "seed": self.seed,
            "record_every": self.record_every,
            "saturate": self.saturate,
            "elapsed": self.elapsed,
            "skipped": self.skipped,
            "warmup": self.warmup,
            "diverged": None,
        }
        if self.diverged is not None:
            d = self.diverged
            meta["diverged"] = {
                "step": d.step,
                "reason": d.reason,
                "robots": list(d.robots),
                "spectral_radius": d.spectral_radius,
            }
            arrays["diverged_last_state"] = d.last_state
            arrays["diverged_last_C"] = d.last_C
        arrays["meta"] = np.array(json.dumps(meta))
        try:
            np.savez(path, **arrays)
        except OSError as exc:
            raise InvalidParameterError(f"path: cannot write the trajectory to {str(path)!r}: {exc}") from None
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Trajectory":
        """Read a record written by :meth:`save`."""
        path = _check_path(path)
        try:
            return cls._load(path)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise InvalidParameterError(
                f"path: {str(path)!r} is not a trajectory file written by Trajectory.save ({type(exc).__name__}: {exc})"
            ) from None

    @classmethod
    def _load(cls, path: Path) -> Trajectory:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            get = {k: z[k] for k in z.files if k != "meta"}
        div = None
        if meta["diverged"] is not None:
            d = meta["diverged"]
            div = DivergenceInfo(
                int(d["step"]),
                str(d["reason"]),
                tuple(int(i) for i in d["robots"]),
                get["diverged_last_state"],
                get["diverged_last_C"],
                d["spectral_radius"],
            )
        return cls(
            times=get["times"],
            C=get["C"],
            pi=get["pi"],
            model_error=get["model_error"],
            model_condition=get.get("model_condition"),
            states=get["states"],
            diverged=div,
            final_C=get["final_C"],
            final_state=get["final_state"],
            steps=int(meta["steps"]),
            steps_done=int(meta["steps_done"]),
            rule=str(meta["rule"]),
            model=str(meta["model"]),
            seed=int(meta["seed"]),
            record_every=int(meta["record_every"]),
            saturate=bool(meta["saturate"]),
            elapsed=float(meta["elapsed"]),
            skipped=int(meta["skipped"]),
            warmup=int(meta["warmup"]),
            model_T=get.get("model_T"),
            model_V=get.get("model_V"),
            model_D=get.get("model_D"),
        )


# -- helpers ------------------------------------------------------------------------------------


def noise_factor(S: Array) -> Array:
    """A factor ``L`` with ``L L^T = S`` for a symmetric PSD ``S`` (eigen-decomposition, so singular is fine)."""
    w, U = np.linalg.eigh(0.5 * (S + S.T))
    return U * np.sqrt(np.maximum(w, 0.0))[None, :]


#: Largest ``steps * ensemble`` of one :func:`simulate` call (at ~10^7 robot-steps/s, about 20 minutes).
MAX_ROBOT_STEPS = 10**10


def _check_path(path: object) -> Path:
    if not isinstance(path, (str, os.PathLike)) or str(path) in ("", "."):
        raise InvalidParameterError(f"path must be a file name (str or os.PathLike), got {path!r:.60}")
    p = Path(path)
    if p.is_dir():
        raise InvalidParameterError(f"path must be a file name, but {str(p)!r} is a directory")
    return p


def _as_stack(name: str, R: object) -> Array:
    arr = as_square_stack(name, R)
    if arr.ndim != 3 or arr.shape[0] == 0:
        raise ShapeError(f"{name} must be a stack of square matrices of shape (K, n, n) with K >= 1, got {arr.shape}")
    return arr


def stable_mask(R: Array) -> Array:
    """Which matrices of a stack ``(K, n, n)`` have spectral radius < 1.

    1 x 1: ``|r| < 1``; 2 x 2: the Jury conditions ``|det| < 1``, ``|tr| < 1 + det``;
    larger: ``|R|_F < 1`` suffices, the eigenvalues are computed only for the rest.
    """
    R = _as_stack("R", R)
    n = R.shape[-1]
    if n == 1:
        return np.abs(R[:, 0, 0]) < 1.0
    if n == 2:
        det = R[:, 0, 0] * R[:, 1, 1] - R[:, 0, 1] * R[:, 1, 0]
        tr = R[:, 0, 0] + R[:, 1, 1]
        return (np.abs(det) < 1.0) & (np.abs(tr) < 1.0 + det)
    ok = np.sum(R * R, axis=(-2, -1)) < 1.0
    if not np.all(ok):
        rest = np.flatnonzero(~ok)
        ok[rest] = np.max(np.abs(np.linalg.eigvals(R[rest])), axis=-1) < 1.0
    return ok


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
    return np.kron(V, np.eye(n)).T.copy() if m * n <= 16 else None


def _radius(R: Array) -> Array:
    return np.max(np.abs(np.linalg.eigvals(R)), axis=-1)


def batched_pi(R: Array, D: Array) -> Array:
    """Exact one-step PI (Eq. 16) for a stack of stable loops ``R`` (K, n, n) with noise ``D`` (n, n).

    ``n <= 2`` uses :func:`pictl.predictive_information` (closed forms); larger ``n``
    sums Eq. 12 by doubling, ``Sigma <- Sigma + A Sigma A^T``, ``A <- A^2``, until
    ``A`` has decayed below round-off, all robots at once.
    """
    R = _as_stack("R", R)
    n = R.shape[-1]
    D = check_covariance("D", as_matrix("D", D, n, n), definite=True, singular_error=True)
    if n <= 2:
        return np.atleast_1d(np.asarray(predictive_information(R, D)))
    Sigma = np.broadcast_to(D, R.shape).copy()
    A = R.copy()
    for _ in range(80):
        Sigma = Sigma + A @ Sigma @ np.swapaxes(A, -1, -2)
        A = A @ A
        if float(np.max(np.abs(A))) < 1e-17:
            break
    Sigma = 0.5 * (Sigma + np.swapaxes(Sigma, -1, -2))
    L = np.linalg.cholesky(Sigma)
    logdet = 2.0 * np.sum(np.log(np.diagonal(L, axis1=-2, axis2=-1)), axis=-1)
    return 0.5 * (logdet - float(np.linalg.slogdet(D)[1]))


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
    arr = np.asarray(initial_state, dtype=float)
    if arr.shape == (n,):
        arr = np.broadcast_to(arr, (K, n)).copy()
    if arr.shape != (K, n):
        raise ShapeError(f"initial_state must have shape ({n},) or ({K}, {n}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidParameterError("initial_state contains NaN or infinite entries")
    return arr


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
        Number of steps, >= 0.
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
        Bad ``steps``, ``ensemble``, ``forgetting``, ``record_every`` ...
    UnstableLoopError
        ``T + V C0`` is unstable.
    ShapeError
        ``C0`` or ``initial_state`` of the wrong shape.
    """
    check_loop(loop)
    if not isinstance(rule, Rule):
        raise PictlError(f"rule must be a pictl.learning rule (init/update/...), got {type(rule).__name__}")
    steps = check_int("steps", steps, 0)
    K = check_int("ensemble size", ensemble, 1)
    check_allocation("simulate (ensemble x (n + m)^2)", K * (loop.n + loop.m) ** 2)
    if steps * K > MAX_ROBOT_STEPS:
        raise InvalidParameterError(
            f"steps x ensemble = {float(steps) * K:.3g} robot-steps exceeds {MAX_ROBOT_STEPS:.0e} "
            "(days of computing); reduce steps or ensemble"
        )
    seed = check_int("seed", seed, 0)
    f = check_forgetting(forgetting)
    check_every = check_int("check_every", check_every, 1)
    delta = check_positive("model_delta", model_delta)
    rec = max(1, math.ceil(steps / 100)) if record_every is None else check_int("record_every", record_every, 1)
    if not isinstance(saturate, bool):
        raise InvalidParameterError(f"saturate must be True or False, got {saturate!r}")
    n, m = loop.n, loop.m
    if warmup is None:
        warm = 100 * (n + m) if (isinstance(model, str) and model == "rls") else 0
    else:
        warm = check_int("warmup", warmup, 0)

    state = rule.init(C0)
    if state.C.ndim == 2:
        state = state.broadcast(K)
    if state.C.shape != (K, m, n):
        raise ShapeError(f"C0 must have shape ({m}, {n}) or ({K}, {m}, {n}) for this loop and ensemble, got {state.C.shape}")
    C = state.C
    T, V = loop.T, loop.V
    kron = closed_loop_kron(V)
    R0 = closed_loops(T, V, C, kron)
    ok0 = stable_mask(R0)
    if not np.all(ok0):
        bad = np.flatnonzero(~ok0)
        rad = float(np.max(_radius(R0[bad])))
        raise UnstableLoopError(
            f"C0 makes the closed loop T + V C0 unstable (spectral radius {rad:.6g} >= 1"
            + (f" for robots {bad[:8].tolist()}" if K > 1 else "")
            + "): choose a C0 with a stable loop before learning",
            rad,
        )

    if isinstance(model, RecursiveLeastSquares):
        rls: RecursiveLeastSquares | None = model
        if (model.n, model.m, model.ensemble) != (n, m, K):
            raise ShapeError(
                f"model is for (n, m, K) = ({model.n}, {model.m}, {model.ensemble}), but the run has ({n}, {m}, {K})"
            )
        model_kind = "rls"
    elif model == "rls":
        rls = RecursiveLeastSquares(n, m, f, delta, ensemble=K)
        model_kind = "rls"
    elif model == "true":
        rls = None
        model_kind = "true"
    else:
        raise InvalidParameterError(f"model must be 'rls', 'true' or a RecursiveLeastSquares, got {model!r}")

    rng = np.random.default_rng(seed)
    s = _initial_state(loop, C, initial_state, rng, K)
    D = loop.noise_covariance
    LrT = noise_factor(np.asarray(loop.sensor_noise)).T
    LkT = noise_factor(np.asarray(loop.motor_noise)).T
    motor = bool(np.any(LkT != 0.0))
    TT, VT = T.T, V.T

    times: list[int] = []
    recC: list[Array] = []
    recPI: list[Array] = []
    recErr: list[Array] = []
    recCond: list[Array] = []
    recS: list[Array] = []

    def record(t: int, s_now: Array, C_now: Array, R_now: Array | None = None) -> None:
        times.append(t)
        recC.append(C_now.copy())
        recS.append(s_now.copy())
        Rn = closed_loops(T, V, C_now, kron) if R_now is None else R_now
        recPI.append(batched_pi(Rn, D))
        if rls is None:
            recErr.append(np.zeros(K))
        else:
            recErr.append(rls.error(T, V))
            recCond.append(rls.condition_number())

    record(0, s, C, R0)
    diverged: DivergenceInfo | None = None
    bar = RunProgress(steps, progress, f"simulate {getattr(rule, 'name', 'rule')}")
    t0 = time.perf_counter()
    done = 0
    if rls is None:
        Tm, Vm, Dm = T, V, D
    rho, kap = np.zeros((0, K, n)), np.zeros((0, K, m))
    try:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
            for t in range(steps):
                j = t % _CHUNK
                if j == 0:
                    B = min(_CHUNK, steps - t)
                    rho = rng.standard_normal((B, K, n)) @ LrT
                    kap = rng.standard_normal((B, K, m)) @ LkT if motor else np.zeros((B, K, m))
                Cs = np.einsum("kmn,kn->km", C, s)
                a = (np.tanh(Cs) if saturate else Cs) + kap[j]
                s_next = s @ TT + a @ VT + rho[j]
                if not math.isfinite(float(np.sum(s_next))):
                    bad = np.flatnonzero(~np.all(np.isfinite(s_next), axis=-1))
                    diverged = DivergenceInfo(
                        t, "the state became non-finite", tuple(int(i) for i in bad), s.copy(), C.copy()
                    )
                    break
                if rls is not None:
                    rls.update(s, a, s_next)
                    Tm, Vm, Dm = rls.T, rls.V, rls.noise_covariance
                if t < warm:
                    s = s_next
                    done = t + 1
                    if done % rec == 0 and done != steps:
                        record(done, s, C)
                    if done % 64 == 0:
                        bar.update(done)
                    continue
                obs = Observation(s, s_next, a, Tm, Vm, Dm, t)
                _, new_state = rule.update(state, obs)
                Cn = new_state.C
                if not math.isfinite(float(np.sum(Cn))):
                    bad = np.flatnonzero(~np.all(np.isfinite(Cn), axis=(-2, -1)))
                    diverged = DivergenceInfo(
                        t, "the controller became non-finite", tuple(int(i) for i in bad), s.copy(), C.copy()
                    )
                    break
                if (t + 1) % check_every == 0:
                    Rn = closed_loops(T, V, Cn, kron)
                    okm = stable_mask(Rn)
                    if not np.all(okm):
                        bad = np.flatnonzero(~okm)
                        rad = float(np.max(_radius(Rn[bad])))
                        diverged = DivergenceInfo(
                            t,
                            f"the closed loop T + V C became unstable (spectral radius {rad:.6g} >= 1)",
                            tuple(int(i) for i in bad),
                            s.copy(),
                            C.copy(),
                            rad,
                        )
                        break
                state, s, C = new_state, s_next, Cn
                done = t + 1
                if done % rec == 0 and done != steps:
                    record(done, s, C)
                if done % 64 == 0:
                    bar.update(done)
    finally:
        bar.close()
    elapsed = time.perf_counter() - t0
    if not times or times[-1] != done:
        record(done, s, C)
    return Trajectory(
        times=np.asarray(times, dtype=np.int64),
        C=np.stack(recC),
        pi=np.stack(recPI),
        model_error=np.stack(recErr),
        model_condition=None if rls is None else np.stack(recCond),
        states=np.stack(recS),
        diverged=diverged,
        final_C=C.copy(),
        final_state=s.copy(),
        steps=steps,
        steps_done=done,
        rule=str(getattr(rule, "name", type(rule).__name__)),
        model=model_kind,
        seed=seed,
        record_every=rec,
        saturate=saturate,
        elapsed=elapsed,
        skipped=int(state.skipped),
        warmup=min(warm, done),
        model_T=None if rls is None else rls.T.copy(),
        model_V=None if rls is None else rls.V.copy(),
        model_D=None if rls is None else rls.noise_covariance.copy(),
        rule_state=state,
    )
