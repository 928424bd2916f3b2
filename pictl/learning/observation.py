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
    The constructor does not validate (it runs once per simulation step);
    use :meth:`from_loop` to build a checked observation by hand.
    """

    s: Array
    s_next: Array
    a: Array
    T: Array
    V: Array
    D: Array
    step: int = 0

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
        return cls(s_arr, sn, aa, loop.T, loop.V, loop.noise_covariance, int(step))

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
    """

    C: Array
    step: int = 0
    theta: Array | None = None
    skipped: int = 0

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
        return RuleState(C, self.step + 1, self.theta if theta is None else theta, self.skipped + int(skipped))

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
