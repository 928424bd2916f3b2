"""What a learning rule sees at one step (:class:`Observation`) and what it carries (:class:`RuleState`).

Both are frozen dataclasses. Arrays may carry leading ensemble axes: with ``K``
robots the states are ``(K, n)`` and the controllers ``(K, m, n)``; world-model
arrays are either shared ``(n, n)`` (the true model) or per robot ``(K, n, n)``
(a model learned online by each robot).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import NonFiniteError, ShapeError
from pictl.checks import as_matrix, as_real_array, check_allocation, check_int
from pictl.loop import LinearLoop, check_loop

__all__ = ["Observation", "RuleState"]

Array = NDArray[np.float64]


def _model_array(name: str, value: object, batch: tuple[int, ...], rows: int, cols: int) -> Array:
    """A world-model array: shared ``(rows, cols)`` or one per robot ``batch + (rows, cols)``."""
    arr = as_real_array(name, value)  # type: ignore[arg-type]  # checked: real, finite, named
    if arr.shape != (rows, cols) and arr.shape != batch + (rows, cols):
        per_robot = f" or {batch + (rows, cols)} (one per robot)" if batch else ""
        raise ShapeError(f"{name} must have shape {(rows, cols)} (shared){per_robot}, got {arr.shape}")
    return arr


@dataclass(frozen=True)
class Observation:
    """One transition of the loop and the world model the robot currently holds.

    Attributes
    ----------
    s : ndarray, shape (..., n)
        Sensor state ``s[t]`` (Eq. 6).
    s_next : ndarray, shape (..., n)
        Next state ``s[t+1] = T s[t] + V a[t] + rho``.
    a : ndarray, shape (..., m)
        Motor values ``a[t] = C s[t] + kappa`` (Eq. 8).
    T : ndarray, shape (n, n) or (..., n, n)
        Current world model of ``T`` (the truth, or a learned estimate).
    V : ndarray, shape (n, m) or (..., n, m)
        Current world model of ``V``.
    D : ndarray, shape (n, n) or (..., n, n)
        Current model of the effective noise covariance ``D = V Sk V^T + Sr`` (Eq. 9)
        (the paper's rules do not read it; exact gradient ascent does).
    step : int
        Time index ``t``.

    Notes
    -----
    The constructor checks the fields (real finite arrays of matching shapes, raising
    :class:`pictl.ShapeError` or :class:`pictl.NonFiniteError` that name the field) and
    converts them to float arrays; :meth:`from_loop` builds one from a loop's own model.
    :func:`pictl.learning.simulate` builds its observations unchecked, from arrays it made.
    """

    s: Array
    s_next: Array
    a: Array
    T: Array
    V: Array
    D: Array
    step: int = 0

    def __post_init__(self) -> None:
        s = as_real_array("s", self.s)
        if s.ndim < 1 or s.shape[-1] < 1:
            raise ShapeError(f"s must have shape (..., n) with n >= 1, got {s.shape}")
        batch, n = s.shape[:-1], s.shape[-1]
        T = _model_array("T", self.T, batch, n, n)
        V = as_real_array("V", self.V)
        if V.ndim < 2 or V.shape[-2] != n or V.shape[-1] < 1:
            raise ShapeError(f"V must have shape ({n}, m) or (..., {n}, m) with m >= 1 (n = {n} from s), got {V.shape}")
        m = V.shape[-1]
        V = _model_array("V", V, batch, n, m)
        D = _model_array("D", self.D, batch, n, n)
        s_next = as_real_array("s_next", self.s_next)
        if s_next.shape != s.shape:
            raise ShapeError(f"s_next must have the shape of s {s.shape}, got {s_next.shape}")
        a = as_real_array("a", self.a)
        if a.shape != batch + (m,):
            raise ShapeError(f"a must have shape {batch + (m,)} (m = {m} from V), got {a.shape}")
        step = check_int("step", self.step, 0)
        for name, value in (("s", s), ("s_next", s_next), ("a", a), ("T", T), ("V", V), ("D", D), ("step", step)):
            object.__setattr__(self, name, value)

    @classmethod
    def _unchecked(cls, s: Array, s_next: Array, a: Array, T: Array, V: Array, D: Array, step: int) -> Observation:
        """An observation from arrays known to be consistent (the step loop of ``simulate``), not checked.

        Writes the instance dictionary directly (the dataclass is frozen, not slotted): cheaper
        than the generated ``__init__``, which would also run the checks.
        """
        obs = object.__new__(cls)
        d = obs.__dict__
        d["s"], d["s_next"], d["a"], d["T"], d["V"], d["D"], d["step"] = s, s_next, a, T, V, D, step
        return obs

    @classmethod
    def from_loop(
        cls,
        loop: LinearLoop,
        s: ArrayLike,
        s_next: ArrayLike | None = None,
        a: ArrayLike | None = None,
        step: int = 0,
    ) -> Observation:
        """An observation whose world model is the loop's own ``T``, ``V`` and ``D``.

        Parameters
        ----------
        loop : pictl.LinearLoop
        s : array_like, shape (..., n)
        s_next : array_like, shape (..., n), optional
            Defaults to zeros (rules of the paper do not read it).
        a : array_like, shape (..., m), optional
            Defaults to zeros.
        step : int
        """
        check_loop(loop)
        step = check_int("step", step, 0)
        s_arr = as_real_array("s", s)
        if s_arr.ndim < 1 or s_arr.shape[-1] != loop.n:
            raise ShapeError(f"s must have shape (..., {loop.n}), got {s_arr.shape}")
        sn = np.zeros_like(s_arr) if s_next is None else as_real_array("s_next", s_next)
        if sn.shape != s_arr.shape:
            raise ShapeError(f"s_next must have the shape of s {s_arr.shape}, got {sn.shape}")
        aa = np.zeros(s_arr.shape[:-1] + (loop.m,)) if a is None else as_real_array("a", a)
        if aa.shape != s_arr.shape[:-1] + (loop.m,):
            raise ShapeError(f"a must have shape {s_arr.shape[:-1] + (loop.m,)}, got {aa.shape}")
        return cls._unchecked(s_arr, sn, aa, loop.T, loop.V, loop.noise_covariance, int(step))

    def model_loop(self, index: tuple[int, ...] = ()) -> LinearLoop:
        """The world model as a :class:`pictl.LinearLoop` (of robot ``index`` for per-robot models).

        The noise model ``D`` becomes the loop's sensor noise (motor noise zero), so
        ``model_loop().noise_covariance == D``.
        """
        T = self.T if self.T.ndim == 2 else self.T[index]
        V = self.V if self.V.ndim == 2 else self.V[index]
        D = self.D if self.D.ndim == 2 else self.D[index]
        return LinearLoop(T, V, D)


@dataclass(frozen=True)
class RuleState:
    """State of a learning rule (optax style: rules are stateless, the state is passed around).

    Attributes
    ----------
    C : ndarray, shape (m, n) or (K, m, n)
        Current controller (per robot in an ensemble).
    step : int
        Number of updates applied.
    theta : ndarray, shape (p,) or (K, p), optional
        Parameters of a parameterised controller ``C = C(theta)`` (for example the
        paper's ``c U(phi)``); ``None`` for an unconstrained ``C``.
    skipped : int
        Robot-updates skipped because the world model was outside the rule's
        domain (for example ``R R^T`` with an eigenvalue >= 1 for Eq. 27/29, or an
        unstable model loop for exact gradient ascent).

    Notes
    -----
    The constructor checks the fields (``C`` a finite real matrix or stack, ``theta`` one
    vector per controller, ``step`` and ``skipped`` integers >= 0); the states the rules
    return (:meth:`advance`) are not re-checked, so that a diverging update reaches the
    caller's divergence test.
    """

    C: Array
    step: int = 0
    theta: Array | None = None
    skipped: int = 0

    def __post_init__(self) -> None:
        C = as_real_array("C", self.C)
        if C.ndim not in (2, 3) or 0 in C.shape:
            raise ShapeError(f"C must be a matrix (m, n) or a stack (K, m, n) with no empty axis, got shape {C.shape}")
        step = check_int("step", self.step, 0)
        skipped = check_int("skipped", self.skipped, 0)
        theta = None
        if self.theta is not None:
            theta = as_real_array("theta", self.theta)
            if theta.ndim != C.ndim - 1 or theta.shape[:-1] != C.shape[:-2] or theta.shape[-1] < 1:
                want = "(p,)" if C.ndim == 2 else f"({C.shape[0]}, p)"
                raise ShapeError(f"theta must have shape {want} for C of shape {C.shape}, got {theta.shape}")
        for name, value in (("C", C), ("step", step), ("theta", theta), ("skipped", skipped)):
            object.__setattr__(self, name, value)

    @classmethod
    def _unchecked(cls, C: Array, step: int = 0, theta: Array | None = None, skipped: int = 0) -> RuleState:
        """A state from arrays known to be consistent (the rules' updates), not checked.

        Unchecked so that an update's non-finite ``C`` reaches the caller's divergence test.
        """
        st = object.__new__(cls)
        d = st.__dict__  # frozen, not slotted: the fields live in the instance dictionary
        d["C"], d["step"], d["theta"], d["skipped"] = C, step, theta, skipped
        return st

    def _replace(self, C: Array) -> RuleState:
        """This state with another ``C`` of the same shape (unchecked, as :meth:`advance`)."""
        return RuleState._unchecked(C, self.step, self.theta, self.skipped)

    def broadcast(self, ensemble: int) -> RuleState:
        """Copy a single-robot state to ``ensemble`` robots (arrays get a leading axis)."""
        ensemble = check_int("ensemble", ensemble, 1)
        check_allocation("broadcast (ensemble x C)", ensemble * int(np.prod(self.C.shape[-2:])))
        C = np.array(np.broadcast_to(self.C, (ensemble,) + self.C.shape[-2:]))
        theta = None
        if self.theta is not None:
            theta = np.array(np.broadcast_to(self.theta, (ensemble,) + self.theta.shape[-1:]))
        return dataclasses.replace(self, C=C, theta=theta)

    def advance(self, C: Array, theta: Array | None = None, skipped: int = 0) -> RuleState:
        """The state after one update to ``C`` (step counter + 1)."""
        theta = self.theta if theta is None else theta
        return RuleState._unchecked(C, self.step + 1, theta, self.skipped + int(skipped))

    @classmethod
    def of(cls, C0: ArrayLike, m: int | None = None, n: int | None = None) -> RuleState:
        """Initial state for a matrix ``C0`` of shape (m, n) or a stack (K, m, n)."""
        m = None if m is None else check_int("m", m, 1)
        n = None if n is None else check_int("n", n, 1)
        arr = as_real_array("C0", C0)
        if arr.ndim == 2:
            arr = as_matrix("C0", arr, m, n).copy()
        elif arr.ndim == 3:
            if (m is not None and arr.shape[1] != m) or (n is not None and arr.shape[2] != n):
                raise ShapeError(f"C0 must have shape (K, {m}, {n}), got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                        raise NonFiniteError("C0 contains NaN or infinite entries")
            arr = arr.copy()
        else:
            raise ShapeError(f"C0 must be a matrix (m, n) or a stack (K, m, n), got shape {arr.shape}")
        return cls(arr)
