"""A rigorous upper bound of ``sum_tau w_tau PI(tau) - lam tr Sigma`` on a box of parameters.

On a box ``B`` of ``theta`` with centre ``theta_c``, ``R(theta) = T + V C(theta)`` and
``R_c = R(theta_c)``:

1. ``eps >= sup_B |R(theta) - R_c|_2`` (:func:`deviation_bound`);
2. for ``X >= 0`` and ``alpha > 0`` (``0 < alpha < 1`` in the second),
   ``(A+E) X (A+E)^T <= (1+alpha) A X A^T + (1+1/alpha) E X E^T`` and
   ``(A+E) X (A+E)^T >= (1-alpha) A X A^T - (1/alpha-1) E X E^T``, with
   ``E X E^T <= eps^2 lambda_max(X) I``;
3. with ``R_a = sqrt(1+alpha) R_c`` stable, ``A = Stein(R_a, D)``, ``B = Stein(R_a, I)``,
   ``k = (1+1/alpha) eps^2`` and ``k lambda_max(B) < 1``: ``Sigma(theta) <= A + k s B`` with
   ``s = lambda_max(A) / (1 - k lambda_max(B)) >= lambda_max(Sigma(theta))``, and every
   ``R(theta)`` on the box is stable;
4. ``Sigma >= Stein(sqrt(1-alpha) R_c, D - (1/alpha-1) eps^2 s I)`` and ``Sigma >= D`` (traces);
5. ``Q_tau`` (``Q_1 = D``, ``Q_{k+1} = R Q_k R^T + D``) between the recursions
   ``Q_up_{k+1} = (1+alpha) R_c Q_up_k R_c^T + (1+1/alpha) eps^2 lambda_max(Q_up_k) I + D`` and
   ``Q_lo_{k+1} = (1-alpha) R_c Q_lo_k R_c^T - (1/alpha-1) eps^2 lambda_max(Q_up_k) I + D``;
   ``log det Q_tau >= max(log det D, log det Q_lo_tau)``.

The bound is valid up to double-precision rounding, guarded by residual checks: every Stein
solve's residual ``Res = R X R^T + D - X`` is measured and the solution inflated (upper
bounds) or deflated (lower bounds) by ``|Res|_2 lambda_max(Stein(R, I))``; the recursions of
``Q`` are shifted by a few ulps of their norm per step. Several ``alpha`` (geometric around
``eps / |R_c|_2``) are tried at once and the best bound kept. ``docs/math.md`` (Sec 11) has
the proof.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pictl import FullMatrix, InvalidParameterError, LinearLoop, Objective, PictlError, Rotation
from solvers.bnb.taylor import linear_max, taylor_remainder

__all__ = ["BoxBound", "Enclosure", "deviation_bound"]

Array = NDArray[np.float64]

#: Multiples of ``eps / |R_c|_2`` tried as ``alpha``.
ALPHA_FACTORS = np.array([0.125, 0.35, 1.0, 2.8, 8.0])
#: Below this ``eps`` the first-order enclosure is computed only where the second-order one fails
#: (the second-order one is the smaller there: measured on the Fig. 2 landscape).
FIRST_ORDER_EPS = 0.05
#: Relative rounding allowance per matrix product (a few ulps of the norm).
_ULP = 8.0 * np.finfo(float).eps


def deviation_bound(par: Any, lo: Array, hi: Array, centre: Array) -> float:
    """An upper bound of ``sup_{lo <= theta <= hi} |C(theta) - C(centre)|_2``.

    :class:`pictl.Rotation`: ``|c - c0| + |c0| 2 |sin((phi - phi0)/2)|`` at the worst corner;
    :class:`pictl.FullMatrix`: ``|dC|_F`` at the worst corner (C is linear in theta); any
    other parameterisation's own ``deviation_bound(lo, hi, centre)``.

    Raises
    ------
    InvalidParameterError
        The parameterisation has no ``deviation_bound`` method.
    """
    if isinstance(par, Rotation):
        c0, phi0 = float(centre[0]), float(centre[1])
        dc = max(abs(hi[0] - c0), abs(lo[0] - c0))
        dphi = min(max(abs(hi[1] - phi0), abs(lo[1] - phi0)), math.pi)
        return float(dc + abs(c0) * 2.0 * math.sin(dphi / 2.0)) * (1.0 + _ULP)
    if isinstance(par, FullMatrix):
        d = np.maximum(np.abs(hi - centre), np.abs(lo - centre))
        return float(np.sqrt(np.sum(d * d))) * (1.0 + _ULP)
    fn = getattr(par, "deviation_bound", None)
    if not callable(fn):
        raise InvalidParameterError(
            "the bnb backend needs a bound of |C(theta) - C(centre)|_2 on a box: parameterization "
            f"{type(par).__name__} (not pictl.Rotation or pictl.FullMatrix) must provide a method "
            "deviation_bound(lo, hi, centre) -> float"
        )
    out = float(fn(np.array(lo, dtype=float), np.array(hi, dtype=float), np.array(centre, dtype=float)))
    if not (math.isfinite(out) and out >= 0.0):
        raise InvalidParameterError(f"{par!r:.60}.deviation_bound returned {out!r}, not a finite number >= 0")
    return out


def _stein(R: Array, rhs: Array) -> tuple[Array, Array]:
    """``X = R X R^T + rhs`` for a stack of ``R`` (k, n, n) and ``rhs`` (k, n, n), with ``|Res|_2`` (k,)."""
    k, n, _ = R.shape
    K = np.eye(n * n) - np.einsum("aij,akl->aikjl", R, R).reshape(k, n * n, n * n)
    X = np.linalg.solve(K, rhs.reshape(k, n * n, 1)).reshape(k, n, n)
    X = 0.5 * (X + np.swapaxes(X, 1, 2))
    res = R @ X @ np.swapaxes(R, 1, 2) + rhs - X
    return X, np.sqrt(np.sum(res * res, axis=(1, 2)))  # Frobenius >= spectral norm


def _lmax(X: Array) -> Array:
    return np.asarray(np.linalg.eigvalsh(X)[..., -1], dtype=float)


@dataclass(frozen=True)
class BoxBound:
    """The enclosure on one box: ``upper`` (None: no valid bound, split the box), the exact value
    at the centre (``lower``; None if it could not be evaluated) and which enclosure gave ``upper``."""

    upper: float | None
    lower: float | None
    eps: float
    order: int = 0


class Enclosure:
    """Upper bounds of ``sum_tau w_tau PI(tau) - lam tr Sigma`` on boxes of ``theta``.

    Parameters
    ----------
    loop : pictl.LinearLoop
    par : parameterisation
        ``C = par.matrix(theta)``.
    weights : dict tau -> w_tau (>= 0)
    lam : float
        State-power weight (>= 0).
    objective : pictl.Objective
        The same objective (its exact value and gradient at the centre).

    The bound on a box is the smaller of the first-order enclosure (module docstring) and the
    second-order one of :mod:`solvers.bnb.taylor`.
    """

    def __init__(self, loop: LinearLoop, par: Any, weights: dict[int, float], lam: float,
                 objective: Objective) -> None:
        self.loop, self.par, self.objective = loop, par, objective
        self.weights = {int(t): float(w) for t, w in weights.items() if w != 0.0}
        self.lam = float(lam)
        self.D = np.array(loop.noise_covariance, dtype=float)
        self.n = loop.n
        self.V_norm = float(np.linalg.norm(loop.V, 2)) * (1.0 + _ULP)
        self.logdet_D = float(loop.noise_logdet)
        self.tr_D = float(np.trace(self.D))
        self.taumax = max(self.weights, default=1)

    def closed_loop(self, theta: Array) -> Array:
        """``R(theta) = T + V C(theta)``."""
        return np.asarray(self.loop.T + self.loop.V @ self.par.matrix(theta), dtype=float)

    def bound(self, lo: Array, hi: Array, centre: Array) -> BoxBound:
        """The upper bound on the box ``[lo, hi]`` (see the module docstring)."""
        dev = deviation_bound(self.par, lo, hi, centre)
        eps = float(self.V_norm * dev)
        Cc = self.par.matrix(centre)
        Rc = self.closed_loop(centre)
        if eps == 0.0:
            eps = 1e-300  # a point: the same bound with alpha -> 0
        nR = float(np.linalg.norm(Rc, 2))
        alphas = ALPHA_FACTORS * (eps / max(nR, 1e-3))
        sig = self._sigma_up(Rc, eps, alphas)
        if sig is None:
            return BoxBound(None, self._value(Cc), eps)
        logdet_up, s, _, s_one = sig
        value: float | None = None
        second = math.inf
        try:
            v, G = self.objective.value_and_gradient(self.loop, Cc)
            Sigma_c, _ = _stein(Rc[None], self.D[None])
            value = float(v)
            second = value + linear_max(self.par, G, lo, hi, centre, dev) + taylor_remainder(
                Rc, Sigma_c[0], self.D, eps, s_one, self.weights, self.lam) + 1e-13 * (1.0 + abs(value))
        except (PictlError, np.linalg.LinAlgError, FloatingPointError):
            pass
        if eps <= FIRST_ORDER_EPS and math.isfinite(second):  # the second-order bound is the smaller one here
            return BoxBound(second, value, eps, 2)
        first = 0.0
        if self.weights:
            lo_q = self._logdet_q_lower(Rc, eps, alphas, s)
            first = sum(w * 0.5 * (logdet_up - lo_q[t]) for t, w in self.weights.items())
        if self.lam > 0.0:
            first -= self.lam * self._trace_lower(Rc, eps, alphas, s)
        if second < first:
            return BoxBound(second, value, eps, 2)
        return BoxBound(float(first), value, eps, 1)

    def _value(self, C: Array) -> float | None:
        try:
            return float(self.objective.value(self.loop, C))
        except (PictlError, np.linalg.LinAlgError, FloatingPointError):
            return None

    def _sigma_up(self, Rc: Array, eps: float, alphas: Array) -> tuple[float, float, float, float] | None:
        """(upper bound of log det Sigma, s >= lambda_max(Sigma), alpha, s_I >= lambda_max(Stein(R, I)))
        on the box, or None."""
        n = self.n
        Ra = np.sqrt(1.0 + alphas)[:, None, None] * Rc[None]
        rho = np.sqrt(1.0 + alphas) * float(np.max(np.abs(np.linalg.eigvals(Rc))))
        ok = rho < 1.0 - 1e-12
        if not np.any(ok):
            return None
        Ra, al = Ra[ok], alphas[ok]
        rhs = np.concatenate([np.broadcast_to(self.D, (len(al), n, n)), np.broadcast_to(np.eye(n), (len(al), n, n))])
        X, res = _stein(np.concatenate([Ra, Ra]), rhs)
        A, B = X[: len(al)], X[len(al):]
        b_raw = _lmax(B)
        resB = res[len(al):]
        with np.errstate(divide="ignore", invalid="ignore"):
            b = np.where(resB < 1.0, b_raw / (1.0 - resB), np.inf) * (1.0 + _ULP)  # lambda_max(Stein(R_a, I))
        a = (_lmax(A) + res[: len(al)] * b) * (1.0 + _ULP)  # A inflated by its residual
        kk = (1.0 + 1.0 / al) * eps * eps * (1.0 + _ULP)
        good = kk * b < 1.0
        if not np.any(good):
            return None
        i = np.flatnonzero(good)
        s = a[i] / (1.0 - kk[i] * b[i]) * (1.0 + _ULP)
        # Sigma <= A_true + k s B_true; A_true <= A + |ResA| b I and B_true <= B + |ResB| b I
        up = (A[i] + (kk[i] * s)[:, None, None] * B[i]
              + ((res[i] + kk[i] * s * resB[i]) * b[i])[:, None, None] * np.eye(n))
        ev = np.linalg.eigvalsh(up)
        pos = ev[:, 0] > 0.0
        if not np.any(pos):
            return None
        ld = np.where(pos, np.sum(np.log(np.where(pos[:, None], ev, 1.0)), axis=1)
                      + n * 4.0 * np.finfo(float).eps * ev[:, -1] / np.where(pos, ev[:, 0], 1.0), np.inf)
        j = int(np.argmin(ld))
        s_one = b[i[j]] / (1.0 - kk[i[j]] * b[i[j]]) * (1.0 + _ULP)  # >= lambda_max(Stein(R(theta), I))
        return float(ld[j]), float(s[j]), float(al[i[j]]), float(s_one)

    def _trace_lower(self, Rc: Array, eps: float, alphas: Array, s: float) -> float:
        """A lower bound of ``tr Sigma`` on the box."""
        n = self.n
        al = alphas[alphas < 1.0]
        best = self.tr_D
        if len(al) == 0:
            return best
        Rl = np.sqrt(1.0 - al)[:, None, None] * Rc[None]
        rhs = np.concatenate([np.broadcast_to(self.D, (len(al), n, n)), np.broadcast_to(np.eye(n), (len(al), n, n))])
        X, res = _stein(np.concatenate([Rl, Rl]), rhs)
        Bt = np.trace(X[len(al):], axis1=1, axis2=2)
        b = _lmax(X[len(al):]) / np.maximum(1.0 - res[len(al):], 1e-300)
        trA = np.trace(X[: len(al)], axis1=1, axis2=2) - n * res[: len(al)] * b
        kk = (1.0 / al - 1.0) * eps * eps * s
        trB = Bt + n * res[len(al):] * b
        low = (trA - kk * trB) * (1.0 - _ULP) - _ULP * np.abs(trA)
        return float(max(best, np.max(low)))

    def _logdet_q_lower(self, Rc: Array, eps: float, alphas: Array, s: float) -> dict[int, float]:
        """Lower bounds of ``log det Q_tau`` for every weighted tau."""
        n, e2 = self.n, eps * eps
        out = {t: self.logdet_D for t in self.weights}
        al = alphas[alphas < 1.0]
        if len(al) == 0:
            return out
        k = len(al)
        D = np.broadcast_to(self.D, (k, n, n))
        I = np.eye(n)
        up = D.copy()
        low = D.copy()
        RcT = Rc.T
        for tau in range(2, self.taumax + 1):
            lup = _lmax(up)
            nup = float(np.max(np.abs(up))) * n
            up = ((1.0 + al)[:, None, None] * (Rc @ up @ RcT) + ((1.0 + 1.0 / al) * e2 * lup)[:, None, None] * I
                  + D + (_ULP * (nup + 1.0)) * I)
            low = ((1.0 - al)[:, None, None] * (Rc @ low @ RcT) - ((1.0 / al - 1.0) * e2 * lup)[:, None, None] * I
                   + D - (_ULP * (nup + 1.0)) * I)
            if tau in out:
                ev = np.linalg.eigvalsh(low)
                pos = ev[:, 0] > 0.0
                if np.any(pos):
                    ld = np.sum(np.log(ev[pos]), axis=1) - n * 4.0 * np.finfo(float).eps * (
                        ev[pos, -1] / ev[pos, 0])
                    out[tau] = max(out[tau], float(np.max(ld)))
        return out
