"""The paper's learning rules, Eq. 27, 29, 30, 31, 32 (private classes behind the factories of :mod:`.rules`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pictl._errors import DivergenceError, InvalidParameterError
from pictl._lazy import sla
from pictl.checks import check_nonnegative, check_positive
from pictl.learning._checks import check_rate
from pictl.learning._rule_base import _row_times, _Rule, _swap, noise_scale
from pictl.learning.domain import EDGE_RTOL, contractive_margin, edge_tolerance
from pictl.learning.observation import Observation
from pictl.loop import LinearLoop
from pictl.lyapunov import stationary_covariance
from pictl.objectives import PI, Objective, StatePower, WeightDecay

Array = NDArray[np.float64]


# -- Eq. 27 / 29: the isotropic-noise rules -------------------------------------------------


def _isotropic_direction(R: Array, V: Array, gamma: float | None) -> tuple[Array, NDArray[np.bool_], Array | None]:
    """``V^T f(R R^T) R`` with ``f(x) = 1/(1-x)`` (Eq. 27) or ``(gamma-x)/(1-x)^2`` (Eq. 29).

    Returns the direction, the mask of robots inside the domain (margin ``1 - |R|_2^2`` above
    :func:`~pictl.learning.domain.edge_tolerance`, so ``Q = I - R R^T`` is positive definite
    by more than rounding) and, when some robot is outside, the largest eigenvalue of each
    ``R R^T`` (else ``None``).

    Inside the domain (the usual case) a Cholesky factorisation of ``Q`` checks that ``Q`` is
    positive definite and solves give ``Z = Q^{-1} R`` and, for Eq. 29,
    ``Z - (1 - gamma) Q^{-1} Z = Q^{-2} (Q - (1 - gamma) I) R = Q^{-2} (gamma I - R R^T) R``.
    ``Z`` certifies the margin at no extra cost: with ``u`` the top eigenvector of ``R R^T``,
    ``|u^T Z| = sqrt(1 - q)/q`` for the least eigenvalue ``q`` of ``Q``, so
    ``|Z|_F < 1/(2 tol)`` proves ``q > tol``. Otherwise (Cholesky failed, or the margin may be
    at the rounding level) the margins are computed as :func:`~pictl.learning.domain.domain_margin`
    does and an eigen-decomposition of ``R R^T`` serves the robots inside and zeroes the others.
    """
    n = R.shape[-1]
    M = R @ _swap(R)
    Q = np.eye(n) - M
    tol = EDGE_RTOL * n  # edge_tolerance(n), inlined: this runs once per simulation step
    try:
        if Q.ndim == 2:
            cf = sla.cho_factor(Q, lower=True, check_finite=False)
            Z = sla.cho_solve(cf, R, check_finite=False)  # Fortran order: vdot of Z^T does not copy
            if float(np.vdot(Z.T, Z.T)) * (tol * tol) < 0.25:
                X = Z if gamma is None else Z - (1.0 - gamma) * sla.cho_solve(cf, Z, check_finite=False)
                return _swap(V) @ X, np.ones(R.shape[:-2], dtype=bool), None
        else:
            np.linalg.cholesky(Q)  # raises unless every Q is positive definite
            Z = np.linalg.solve(Q, R)
            if float(np.vdot(Z, Z)) * (tol * tol) < 0.25:  # the sum over robots bounds each |Z_k|_F^2
                X = Z if gamma is None else Z - (1.0 - gamma) * np.linalg.solve(Q, Z)
                return _swap(V) @ X, np.ones(R.shape[:-2], dtype=bool), None
    except np.linalg.LinAlgError:
        pass
    margin = contractive_margin(R)
    top = 1.0 - margin
    inside = margin > tol
    w, U = np.linalg.eigh(M)
    safe = np.where(inside[..., None], 1.0 - w, 1.0)
    f = 1.0 / safe if gamma is None else (gamma - w) / (safe * safe)
    f = np.where(inside[..., None], f, 0.0)
    G = (U * f[..., None, :]) @ _swap(U)
    return _swap(V) @ (G @ R), inside, top


class _Eq27(_Rule):
    """Eq. 27: ``dC = eps V^T (I - R R^T)^{-1} R``, gradient ascent on Eq. 20.

    Uses the world model ``T``, ``V`` of the observation. Defined while all
    eigenvalues of ``R R^T`` are below 1 (Sec 6.1) by more than rounding
    (:func:`~pictl.learning.domain.edge_tolerance`); online updates outside that
    domain are skipped (counted in ``state.skipped``), the mean update raises.
    The PI has no maximum without a penalty, so this rule has no fixed point.
    """

    name = "eq27"
    _gamma: float | None = None

    def __init__(self, eps: float) -> None:
        self.eps = check_rate(eps)

    def _direction(self, C: Array, obs: Observation) -> tuple[Array, int]:
        R = obs.T + obs.V @ C
        d, inside, _ = _isotropic_direction(R, obs.V, self._gamma)
        return self.eps * d, int(np.size(inside) - np.count_nonzero(inside))

    def _expected(self, loop: LinearLoop, C: Array) -> Array:
        d, inside, top = _isotropic_direction(loop.closed_loop(C), loop.V, self._gamma)
        if not bool(inside):
            largest = float("nan") if top is None else float(top)
            edge = ""
            if largest < 1.0:
                edge = (
                    f" (1 - {1.0 - largest:.3g}: within the rounding level {edge_tolerance(loop.n):.3g} of 1, "
                    "where (I - R R^T)^{-1} is rounding noise)"
                )
            raise DivergenceError(
                f"{self.name} is defined only while all eigenvalues of R R^T are below 1 (Sec 6.1); "
                f"the largest at C is {largest:.6g}{edge}"
            )
        return self.eps * d

    def _domain_kind(self) -> str:
        """Eq. 27/29 need every eigenvalue of ``R R^T`` below 1 (Sec 6.1); see :mod:`pictl.learning.domain`."""
        return "contractive loop"

    def _paired(self, loop: LinearLoop) -> Objective:
        """``PI()``: Eq. 27 is ``eps`` times the gradient of Eq. 20, equal to the exact PI gradient
        where ``R`` is normal and ``D = sigma^2 I`` (any ``sigma``)."""
        return PI()


class _Eq29(_Eq27):
    """Eq. 29: ``dC = eps V^T (I - R R^T)^{-2} (gamma I - R R^T) R``, ``gamma = 1 - lam/eps``.

    Gradient ascent on Eq. 28, ``K = I - lam' Tr Sigma``, with Eq. 19/20 for ``Sigma`` and
    the PI. Fixed points with full actuation (``V`` invertible): ``R R^T = gamma I``,
    where ``I = (n/2) ln(eps/lam)`` (Sec 6.1; the paper prints the per-dimension value).

    Parameters
    ----------
    eps : float
        Learning rate, > 0.
    lam : float
        Penalty weight of the rule, ``0 < lam < eps`` so that ``gamma > 0``.
    """

    name = "eq29"

    def __init__(self, eps: float, lam: float) -> None:
        self.eps = check_rate(eps)
        self.lam = check_positive("lam", lam)
        if self.lam >= self.eps:
            raise InvalidParameterError(
                f"Eq. 29 needs 0 < lam < eps so that gamma = 1 - lam/eps > 0; got lam={lam!r} >= eps={eps!r}"
            )
        self.gamma = 1.0 - self.lam / self.eps
        self._gamma = self.gamma

    def _paired(self, loop: LinearLoop) -> Objective:
        """``PI() - lam/(2 eps sigma^2) StatePower()`` with ``sigma^2 = Tr D / n`` (docs/math.md)."""
        return PI() - (self.lam / (2.0 * self.eps * noise_scale(loop))) * StatePower()

    def _params(self) -> dict[str, float]:
        return {"eps": self.eps, "lam": self.lam}


# -- Eq. 30 / 31 / 32: the stochastic rules ---------------------------------------------------


class _Eq30(_Rule):
    """Eq. 30: ``dC = eps V^T s s^T R``, the stochastic rule without matrix inverse.

    Computed as ``(V^T s)(s^T T + (s^T V) C)``, so a step costs ``O(n^2 + n m)``:
    ``R`` is never formed. Its mean is ``eps V^T Sigma R`` with the exact stationary
    ``Sigma`` (Eq. 13); with ``D = sigma^2 I`` and a normal ``R`` that is
    ``sigma^2`` times Eq. 27.
    """

    name = "eq30"
    stochastic = True

    def __init__(self, eps: float) -> None:
        self.eps = check_rate(eps)

    def _direction(self, C: Array, obs: Observation) -> tuple[Array, int]:
        s = obs.s
        sV = _row_times(s, obs.V)  # s^T V = (V^T s)^T
        sR = _row_times(s, obs.T) + _row_times(sV, C)  # s^T R = s^T T + (s^T V) C
        return self.eps * np.einsum("...i,...j->...ij", sV, sR), 0

    def _expected(self, loop: LinearLoop, C: Array) -> Array:
        R = loop.closed_loop(C)
        Sigma = stationary_covariance(R, loop.noise_covariance)
        return self.eps * (loop.V.T @ Sigma @ R)

    def _paired(self, loop: LinearLoop) -> Objective:
        """``sigma^2 PI()``: the mean of Eq. 30 is ``eps sigma^2 dI/dC`` where ``R`` is normal, ``D = sigma^2 I``."""
        return noise_scale(loop) * PI()


class _Eq31(_Eq30):
    """Eq. 31, the Hebbian form of Eq. 30: ``dC_ij = eps a~_i s~_j``.

    ``a~ = V^T s`` is the state propagated back through the world's motor layer
    (the synapse's output signal) and ``s~ = R^T s = T^T s + C^T a~`` propagated
    further back to the controller's input (Sec 6.2.2, backpropagation). Equal to
    Eq. 30 step for step.
    """

    name = "eq31"

    def _direction(self, C: Array, obs: Observation) -> tuple[Array, int]:
        a_t = _row_times(obs.s, obs.V)  # a~ = V^T s: s propagated back through the motor layer
        s_t = _row_times(obs.s, obs.T) + _row_times(a_t, C)  # s~ = R^T s = T^T s + C^T a~
        return np.einsum("...i,...j->...ij", self.eps * a_t, s_t), 0  # dC_ij = eps a~_i s~_j


class _Eq32(_Eq30):
    """Eq. 30 plus the weight decay of Eq. 32: ``dC = eps V^T s s^T R - lam C``.

    ``lam`` enters like the paper's penalty weight in Eq. 29 (it multiplies half the
    penalty gradient, ``1/2 d Tr(C^T C)/dC = C``), so the rule ascends
    ``sigma^2 [PI - lam/(2 eps sigma^2) Tr C^T C]``.

    Parameters
    ----------
    eps : float
        Learning rate, > 0.
    lam : float
        Weight decay, >= 0 (0 gives Eq. 30).
    """

    name = "eq32"

    def __init__(self, eps: float, lam: float) -> None:
        self.eps = check_rate(eps)
        self.lam = check_nonnegative("lam", lam)

    def _direction(self, C: Array, obs: Observation) -> tuple[Array, int]:
        d, _ = super()._direction(C, obs)
        return d - self.lam * C, 0

    def _expected(self, loop: LinearLoop, C: Array) -> Array:
        return super()._expected(loop, C) - self.lam * C

    def _paired(self, loop: LinearLoop) -> Objective:
        """``sigma^2 PI() - lam/(2 eps) WeightDecay()``."""
        return noise_scale(loop) * PI() - (self.lam / (2.0 * self.eps)) * WeightDecay()

    def _params(self) -> dict[str, float]:
        return {"eps": self.eps, "lam": self.lam}
