"""Learning the world model ``[T V]`` from transitions ``(s, a, s')`` (Sec 4.2.1, 6.4).

The paper's rules need ``T`` and ``V``; "the latter can be learned on-line", a
supervised task. :class:`RecursiveLeastSquares` does that online for a whole
ensemble at once (exponential forgetting, ``O((n+m)^2)`` per robot and step);
:func:`fit_world_model` is the batch least-squares fit.

Identifiability. The regression ``s' = [T V] [s; a] + rho`` needs the regressor
``[s; a]`` to span ``R^(n+m)``. With ``a = C s`` exactly (no motor noise, fixed
``C``) it spans only ``n`` dimensions: only ``R = T + V C`` is identified, ``T`` and
``V`` separately are not. Both tools report this through a condition number of the
regressor second-moment matrix (``>= 1e12`` or so means rank deficient).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import ShapeError
from pictl.checks import as_matrix, as_real_array, as_square_stack, check_allocation, check_nonnegative
from pictl.learning._checks import check_forgetting, check_int, check_positive

__all__ = ["RecursiveLeastSquares", "WorldModelFit", "fit_world_model", "condition_numbers"]

Array = NDArray[np.float64]
_COND_CAP = 1.0 / np.finfo(float).eps  # condition numbers are reported up to ~4.5e15


def condition_numbers(M: Array) -> Array:
    """Condition numbers ``lambda_max / lambda_min`` of symmetric PSD matrices ``(..., p, p)``.

    Capped at ``1/eps_machine`` (about 4.5e15), which marks a rank-deficient matrix.
    """
    M = as_square_stack("M", M)
    w = np.linalg.eigvalsh(0.5 * (M + np.swapaxes(M, -1, -2)))
    top = w[..., -1]
    low = np.maximum(w[..., 0], top / _COND_CAP)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(top > 0, top / np.where(low > 0, low, 1.0), _COND_CAP)
    return np.minimum(out, _COND_CAP)


class RecursiveLeastSquares:
    """Online least squares for ``s' = T s + V a + rho``, one model per robot of an ensemble.

    Minimises ``sum_i f^(t-i) |s'_i - [T V] [s_i; a_i]|^2`` (forgetting factor ``f``)
    by the standard rank-one recursion: with ``phi = [s; a]``,
    ``k = P phi / (f + phi^T P phi)``, ``Theta += (s' - Theta phi) k^T``,
    ``P = (P - k phi^T P) / f``.

    Parameters
    ----------
    n, m : int
        Sensors and motors.
    forgetting : float, default 0.999
        ``f`` in (0, 1]; the memory is about ``1/(1-f)`` steps.
    delta : float, default 100.0
        Initial ``P = delta I`` (prior variance of the parameters). Also the cap on
        ``P``'s eigenvalues: every ``clip_every`` steps eigenvalues above ``delta``
        are clipped to it, which stops covariance wind-up in directions the data
        never excite.
    ensemble : int, default 1
        Number of robots ``K`` (independent models).
    T0, V0 : array_like, optional
        Initial model (zeros by default).
    clip_every : int, default 256
        Period of the wind-up guard (between two guards ``P`` can grow by at most
        ``f^-clip_every``).

    Attributes
    ----------
    theta : ndarray, shape (K, n, n + m)
        ``[T V]`` per robot.
    P : ndarray, shape (K, n + m, n + m)
        Scaled inverse information matrix.
    moment : ndarray, shape (K, n + m, n + m)
        Forgetting-weighted sum of ``phi phi^T`` (excitation; see :meth:`condition_number`).
    steps : int
        Updates so far.

    Notes
    -----
    The noise model :attr:`noise_covariance` is the forgetting-weighted mean of the
    a-priori residuals ``e e^T`` with the prior ``I`` counted as one sample, so it
    stays positive definite.
    """

    def __init__(
        self,
        n: int,
        m: int,
        forgetting: float = 0.999,
        delta: float = 100.0,
        *,
        ensemble: int = 1,
        T0: ArrayLike | None = None,
        V0: ArrayLike | None = None,
        clip_every: int = 256,
    ) -> None:
        self.n = check_int("n", n, 1)
        self.m = check_int("m", m, 1)
        self.forgetting = check_forgetting(forgetting)
        self.delta = check_positive("delta", delta)
        self.ensemble = check_int("ensemble size", ensemble, 1)
        self.clip_every = check_int("clip_every", clip_every, 1)
        K, p = self.ensemble, self.n + self.m
        check_allocation("RecursiveLeastSquares (ensemble x (n + m)^2)", K * p * p)
        # storage is "robot axis last" (n, p, K) and (p, p, K): every update is a few
        # operations on contiguous length-K vectors; theta and P are views (K, ., .)
        self._th: Array = np.zeros((self.n, p, K))
        if T0 is not None:
            self._th[:, : self.n, :] = as_matrix("T0", T0, self.n, self.n)[:, :, None]
        if V0 is not None:
            self._th[:, self.n :, :] = as_matrix("V0", V0, self.n, self.m)[:, :, None]
        self._P: Array = np.broadcast_to((self.delta * np.eye(p))[:, :, None], (p, p, K)).copy()
        self._outer: Array = np.empty((p, p, K))
        self._moment: Array = np.zeros((K, p, p))
        self._noise_sum: Array = np.broadcast_to(np.eye(self.n), (K, self.n, self.n)).copy()
        self._noise_weight = 1.0
        self._D: Array = self._noise_sum.copy()
        # regressors and residuals of the current block, absorbed into the moment and
        # noise sums every 64 steps (one batched product instead of an outer
        # product per step)
        B = 64
        self._phi_buf: Array = np.zeros((B, p, K))
        self._e_buf: Array = np.zeros((B, self.n, K))
        self._pending = 0
        self._phi: Array = np.zeros((p, K))
        # views (K, ., .) of the in-place storage, made once
        self._theta_view: Array = np.moveaxis(self._th, -1, 0)
        self._P_view: Array = np.moveaxis(self._P, -1, 0)
        self._T_view: Array = self._theta_view[:, :, : self.n]
        self._V_view: Array = self._theta_view[:, :, self.n :]
        self.steps = 0

    # -- data -------------------------------------------------------------------------------
    @property
    def theta(self) -> Array:
        """``[T V]`` per robot, shape (K, n, n + m) (a view)."""
        return self._theta_view

    @property
    def P(self) -> Array:
        """Scaled inverse information matrix per robot, shape (K, n + m, n + m) (a view)."""
        return self._P_view

    @property
    def T(self) -> Array:
        """Model of ``T``, shape (K, n, n) (a view)."""
        return self._T_view

    @property
    def V(self) -> Array:
        """Model of ``V``, shape (K, n, m) (a view)."""
        return self._V_view

    @property
    def noise_covariance(self) -> Array:
        """Model of ``D`` from the residuals, shape (K, n, n), positive definite.

        Refreshed every 64 steps (call :meth:`flush` for the latest).
        """
        return self._D

    @property
    def moment(self) -> Array:
        """Forgetting-weighted ``sum phi phi^T`` of the regressors, shape (K, n+m, n+m)."""
        self.flush()
        return self._moment

    def closed_loop(self, C: ArrayLike) -> Array:
        """Model closed loop ``T^ + V^ C``, shape (K, n, n)."""
        Cm = as_real_array("C", C)
        wrong_stack = Cm.ndim == 3 and Cm.shape[0] != self.ensemble
        if Cm.ndim not in (2, 3) or Cm.shape[-2:] != (self.m, self.n) or wrong_stack:
            raise ShapeError(
                f"C must have shape ({self.m}, {self.n}) or ({self.ensemble}, {self.m}, {self.n}), got {Cm.shape}"
            )
        return self.T + self.V @ Cm

    # -- learning ---------------------------------------------------------------------------
    def update(self, s: ArrayLike, a: ArrayLike, s_next: ArrayLike) -> Array:
        """Absorb one transition per robot.

        Parameters
        ----------
        s, s_next : array_like, shape (K, n)
        a : array_like, shape (K, m)

        Returns
        -------
        ndarray, shape (K, n)
            The a-priori prediction error ``s' - [T V] [s; a]``.
        """
        s, a, s_next = as_real_array("s", s), as_real_array("a", a), as_real_array("s_next", s_next)
        K = self.ensemble
        if s.shape != (K, self.n) or a.shape != (K, self.m) or s_next.shape != (K, self.n):
            raise ShapeError(
                f"update needs s, s_next of shape ({K}, {self.n}) and a of shape ({K}, {self.m}); "
                f"got {s.shape}, {a.shape}, {s_next.shape}"
            )
        phi = self._phi
        phi[: self.n] = np.transpose(s)
        phi[self.n :] = np.transpose(a)
        f = self.forgetting
        P = self._P
        Pphi = np.einsum("ijk,jk->ik", P, phi)
        g = Pphi / (f + np.einsum("ik,ik->k", phi, Pphi))
        e = np.transpose(s_next) - np.einsum("ijk,jk->ik", self._th, phi)
        outer = self._outer
        np.multiply(e[:, None, :], g[None, :, :], out=outer[: self.n])
        self._th += outer[: self.n]
        np.multiply(g[:, None, :], Pphi[None, :, :], out=outer)
        P -= outer
        if f != 1.0:
            P *= 1.0 / f
        j = self._pending
        self._phi_buf[j] = phi
        self._e_buf[j] = e
        self._pending = j + 1
        self.steps += 1
        if self._pending == self._phi_buf.shape[0]:
            self.flush()
        if self.steps % self.clip_every == 0:
            self._clip()
        return np.transpose(e)

    def flush(self) -> None:
        """Absorb the buffered regressors and residuals into :attr:`moment` and :attr:`noise_covariance`."""
        b = self._pending
        if b == 0:
            return
        f = self.forgetting
        w = np.sqrt(f ** np.arange(b - 1, -1, -1.0))
        Phi = np.ascontiguousarray(np.moveaxis(self._phi_buf[:b] * w[:, None, None], -1, 0))  # (K, b, p)
        E = np.ascontiguousarray(np.moveaxis(self._e_buf[:b] * w[:, None, None], -1, 0))
        decay = f**b
        self._moment *= decay
        self._moment += np.swapaxes(Phi, 1, 2) @ Phi
        self._noise_sum *= decay
        self._noise_sum += np.swapaxes(E, 1, 2) @ E
        self._noise_weight = decay * self._noise_weight + float(np.sum(w * w))
        self._D = self._noise_sum / self._noise_weight
        self._pending = 0

    def _clip(self) -> None:
        P = self._P
        P[...] = 0.5 * (P + np.swapaxes(P, 0, 1))
        big = np.flatnonzero(np.trace(P) > self.delta)  # else no eigenvalue can exceed delta
        if big.size:
            w, U = np.linalg.eigh(np.moveaxis(P[:, :, big], -1, 0))
            clipped = (U * np.minimum(w, self.delta)[:, None, :]) @ np.swapaxes(U, -1, -2)
            P[:, :, big] = np.moveaxis(clipped, 0, -1)

    def fit(self, s: ArrayLike, a: ArrayLike, s_next: ArrayLike) -> RecursiveLeastSquares:
        """Run :meth:`update` over a sequence, arrays of shape (N, K, n) / (N, K, m)."""
        S = as_real_array("s", s)
        A = as_real_array("a", a)
        S1 = as_real_array("s_next", s_next)
        shapes_ok = S.ndim == 3 and S.shape[1:] == (self.ensemble, self.n)
        if not shapes_ok or A.shape != S.shape[:2] + (self.m,) or S1.shape != S.shape:
            raise ShapeError(
                f"fit needs s, s_next of shape (N, {self.ensemble}, {self.n}) "
                f"and a of shape (N, {self.ensemble}, {self.m}); "
                f"got {S.shape}, {A.shape}, {S1.shape}"
            )
        for t in range(S.shape[0]):
            self.update(S[t], A[t], S1[t])
        return self

    # -- diagnostics ------------------------------------------------------------------------
    def condition_number(self) -> Array:
        """Condition number of the excitation matrix ``sum f^(t-i) phi phi^T`` per robot, shape (K,).

        About ``1e15`` (the cap) means the regressors span fewer than ``n + m``
        dimensions: ``T`` and ``V`` are not separately identifiable.
        """
        if self.steps == 0:
            return np.full(self.ensemble, _COND_CAP)
        return condition_numbers(self.moment)

    def error(self, T: ArrayLike, V: ArrayLike) -> Array:
        """Relative Frobenius error ``|[T^ V^] - [T V]| / |[T V]|`` per robot, shape (K,)."""
        truth = np.concatenate((as_matrix("T", T, self.n, self.n), as_matrix("V", V, self.n, self.m)), axis=1)
        diff = self.theta - truth
        return np.sqrt(np.sum(diff * diff, axis=(-2, -1))) / max(float(np.linalg.norm(truth)), 1e-300)

    def __repr__(self) -> str:
        return (
            f"RecursiveLeastSquares(n={self.n}, m={self.m}, forgetting={self.forgetting:g}, "
            f"delta={self.delta:g}, ensemble={self.ensemble})"
        )


@dataclass(frozen=True)
class WorldModelFit:
    """Batch least-squares world model (:func:`fit_world_model`).

    Attributes
    ----------
    T, V : ndarray
        Fitted ``T`` (n, n) and ``V`` (n, m) (minimum-norm solution if rank deficient).
    noise_covariance : ndarray, shape (n, n)
        Residual covariance (estimate of ``D``).
    singular_values : ndarray, shape (n + m,)
        Of the centred-free regressor matrix ``[s a]``.
    condition_number : float
        Ratio of the extreme singular values squared (the regressor moment matrix),
        capped at ``1/eps_machine``.
    rank : int
        Numerical rank of ``[s a]``.
    identifiable : bool
        ``rank == n + m``: ``T`` and ``V`` are separately determined.
    n_samples : int
    """

    T: Array
    V: Array
    noise_covariance: Array
    singular_values: Array
    condition_number: float
    rank: int
    identifiable: bool
    n_samples: int

    def error(self, T: ArrayLike, V: ArrayLike) -> float:
        """Relative Frobenius error against the true ``[T V]``."""
        n, m = self.T.shape[0], self.V.shape[1]
        truth = np.concatenate((as_matrix("T", T, n, n), as_matrix("V", V, n, m)), axis=1)
        est = np.concatenate((self.T, self.V), axis=1)
        return float(np.linalg.norm(est - truth) / max(float(np.linalg.norm(truth)), 1e-300))


def _as_samples(name: str, x: ArrayLike) -> Array:
    arr = as_real_array(name, x)
    if arr.ndim not in (2, 3) or arr.size == 0:
        raise ShapeError(f"{name} must have shape (N, dim) or (N, K, dim) with N, K, dim >= 1, got {arr.shape}")
    return arr.reshape(-1, arr.shape[-1])


def fit_world_model(s: ArrayLike, a: ArrayLike, s_next: ArrayLike, *, rcond: float | None = None) -> WorldModelFit:
    """Batch least squares ``s' ~ T s + V a`` over all samples.

    Parameters
    ----------
    s, s_next : array_like, shape (N, n) or (N, K, n)
    a : array_like, shape (N, m) or (N, K, m)
    rcond : float, optional
        Relative singular-value cut-off for the rank (default ``max(N, n+m) * eps_machine``).

    Returns
    -------
    WorldModelFit
        With ``identifiable=False`` and a huge condition number when the regressors
        are rank deficient (for example ``a = C s`` without motor noise).
    """
    S = _as_samples("s", s)
    A = _as_samples("a", a)
    S1 = _as_samples("s_next", s_next)
    if S.shape != S1.shape or A.shape[0] != S.shape[0]:
        raise ShapeError(f"s, a, s_next must have the same number of samples; got {S.shape}, {A.shape}, {S1.shape}")
    n, m = S.shape[1], A.shape[1]
    N = S.shape[0]
    if N < n + m:
        raise ShapeError(f"need at least n + m = {n + m} samples to fit [T V], got {N}")
    Phi = np.concatenate((S, A), axis=1)
    if rcond is not None:
        rcond = check_nonnegative("rcond", rcond)
    cut = rcond if rcond is not None else max(N, n + m) * np.finfo(float).eps
    sol, _, rank, sv = np.linalg.lstsq(Phi, S1, rcond=cut)
    theta = sol.T
    resid = S1 - Phi @ sol
    dof = max(N - int(rank), 1)
    Dhat = resid.T @ resid / dof
    top = float(sv[0])
    low = float(sv[-1])
    cond = _COND_CAP if low <= top / np.sqrt(_COND_CAP) else min((top / low) ** 2, _COND_CAP)
    return WorldModelFit(
        np.array(theta[:, :n], dtype=np.float64),
        np.array(theta[:, n:], dtype=np.float64),
        np.asarray(0.5 * (Dhat + Dhat.T), dtype=np.float64),
        np.asarray(sv, dtype=np.float64),
        float(cond),
        int(rank),
        bool(rank == n + m),
        int(N),
    )
