"""What the convex (cvxpy) backend can pose, and the coordinates it works in.

The backend handles objectives of the form

    w * PI() - lam * StatePower() - mu * MotorPower()      (w, lam, mu >= 0)

with optional budgets ``StatePower() <= P_s`` and ``MotorPower() <= P_m``. With
``mu = 0`` and no motor budget the problem is the EXACT convex log-det program of
``docs/math.md``; with a motor-power term it is a convex relaxation (an upper bound).
:func:`analyse` turns an objective and its constraints into a :class:`ConvexSpec`, or
explains why the convex route cannot pose them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pictl import Budget, LinearLoop, MotorPower, Objective, StatePower

__all__ = ["ConvexSpec", "VCoordinates", "analyse", "v_coordinates"]

Array = NDArray[np.float64]

@dataclass(frozen=True)
class ConvexSpec:
    """An objective and its budgets in the form the convex route understands.

    Attributes
    ----------
    w : float
        Weight of the one-step PI (>= 0).
    lam : float
        State-power penalty weight (>= 0): the objective has ``- lam * StatePower()``.
    mu : float
        Motor-power penalty weight (>= 0).
    state_budget, motor_budget : float or None
        ``Tr Sigma <= state_budget``, ``E|a|^2 <= motor_budget``.
    reason : str or None
        Why the convex route cannot pose the problem (None if it can).
    """

    w: float = 0.0
    lam: float = 0.0
    mu: float = 0.0
    state_budget: float | None = None
    motor_budget: float | None = None
    reason: str | None = None

    @property
    def motor(self) -> bool:
        """Whether a motor-power term or budget is present (the relaxation is needed)."""
        return self.mu > 0 or self.motor_budget is not None

    @property
    def unbounded(self) -> bool:
        """PI with no penalty and no budget: grows without limit as rho(R) -> 1."""
        return self.w > 0 and self.lam == 0 and self.mu == 0 and self.state_budget is None and self.motor_budget is None


def analyse(loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...]) -> ConvexSpec:
    """Read ``objective`` and ``constraints`` into a :class:`ConvexSpec`.

    Never raises on a well-formed objective; a problem outside the convex route comes
    back with :attr:`ConvexSpec.reason` set.
    """
    weights = objective.weights()  # the term and sign reasons: pictl.Weights.convex_reasons
    reasons = list(weights.convex_reasons)
    state_budget: float | None = None
    motor_budget: float | None = None
    for c in constraints:
        if isinstance(c.term, StatePower):
            state_budget = c.limit if state_budget is None else min(state_budget, c.limit)
        elif isinstance(c.term, MotorPower):
            motor_budget = c.limit if motor_budget is None else min(motor_budget, c.limit)
        else:
            reasons.append(f"budget {c!r}: only StatePower and MotorPower budgets can be posed")
    return ConvexSpec(
        w=weights.w,
        lam=weights.lam,
        mu=weights.mu,
        state_budget=state_budget,
        motor_budget=motor_budget,
        reason="; ".join(reasons) if reasons else None,
    )


@dataclass(frozen=True)
class VCoordinates:
    """Orthogonal coordinates ``s~ = Q^T s`` in which range(V) is spanned by the first r axes.

    Attributes
    ----------
    Q : ndarray (n, n)
        Orthogonal; ``Q^T V = [V1; 0]``.
    r : int
        Rank of V.
    V1 : ndarray (r, m)
        Top block of ``Q^T V`` (``S_r Wt_r`` of the SVD).
    C_from : ndarray (m, r)
        ``C = C_from @ Ct @ Q^T`` maps the free rows ``Ct = R~_a - T~_a`` back to a
        controller (the minimum-norm one when V is rank deficient).
    motor_metric : ndarray (r, r)
        ``Tr(C Sigma C^T) = Tr(motor_metric @ Ct @ Sigma~ @ Ct^T)``.
    T, D : ndarray (n, n)
        ``Q^T T Q`` and ``Q^T D Q`` (exactly symmetric).
    """

    Q: Array
    r: int
    V1: Array
    C_from: Array
    motor_metric: Array
    T: Array
    D: Array

    @property
    def n(self) -> int:
        """State dimension."""
        return int(self.Q.shape[0])

    @property
    def B(self) -> Array:
        """The fixed rows of the closed loop in these coordinates (``T~[r:, :]``)."""
        return self.T[self.r :, :]

    @property
    def Vt(self) -> Array:
        """``Q^T V = [V1; 0]``, shape (n, m)."""
        out = np.zeros((self.n, self.V1.shape[1]))
        out[: self.r, :] = self.V1
        return out

    def controller(self, Ct: Array) -> Array:
        """Original-coordinate controller ``C`` from ``Ct = R~_a - T~_a``."""
        return self.C_from @ Ct @ self.Q.T


def v_coordinates(loop: LinearLoop) -> VCoordinates:
    """Coordinates where range(V) is the first ``rank(V)`` axes (an SVD of V)."""
    V = loop.V
    n, m = V.shape
    U, s, Wt = np.linalg.svd(V, full_matrices=True)
    tol = max(n, m) * np.finfo(float).eps * (s[0] if s.size else 0.0)
    r = int(np.sum(s > tol))
    Q = U
    V1 = s[:r, None] * Wt[:r, :]
    C_from = Wt[:r, :].T / s[:r][None, :]
    metric = np.diag(1.0 / s[:r] ** 2)
    Tt = Q.T @ loop.T @ Q
    Dt = Q.T @ loop.noise_covariance @ Q
    Dt = 0.5 * (Dt + Dt.T)
    return VCoordinates(Q=Q, r=r, V1=V1, C_from=C_from, motor_metric=metric, T=Tt, D=Dt)
