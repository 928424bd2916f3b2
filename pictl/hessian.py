"""Exact Hessian-vector products of objectives over C: forward-over-adjoint on one Schur factorisation.

The gradient of an objective ``F(C)`` (``docs/math.md``, Sec 3) is

    dF/dC = C_bar + V^T (R_bar + 2 G R Sigma),   G = R^T G R + Sigma_bar,   Sigma = R Sigma R^T + D

(Eq. 10, 13), with the terms' cotangents ``Sigma_bar``, ``R_bar``, ``C_bar``. Differentiating it
once more along a direction ``dC`` (so ``dR = V dC``) gives the Hessian-vector product

    dSigma = R dSigma R^T + dR Sigma R^T + R Sigma dR^T                     (forward Stein solve)
    dG     = R^T dG R + dSigma_bar + dR^T G R + R^T G dR                    (adjoint Stein solve)
    H dC   = dC_bar + V^T (dR_bar + 2 (dG R Sigma + G dR Sigma + G R dSigma)),

where ``dSigma_bar``, ``dR_bar`` and ``dC_bar`` are the directional derivatives of the terms'
cotangents (each term's ``_linearize``). Everything stays in the Schur coordinates of ``R``
(``R = U S U^T``), so a product costs two triangular Stein solves on the factors the value and
gradient already paid for, plus ``O(n^3)`` products: no new factorisation.

:class:`HessianAtPoint` holds one point (value, gradient, adjoint state, the terms'
linearisations) and serves any number of products; :meth:`pictl.Objective.hessian_vector_product`
is the one-call form.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, ShapeError
from pictl.checks import as_matrix, as_real_array
from pictl.controllers import Parameterization
from pictl.evaluation import LoopEvaluation

__all__ = ["HessianAtPoint", "Tangent", "Linearization", "sym"]

Array = NDArray[np.float64]


def sym(X: Array) -> Array:
    """``(X + X^T) / 2``."""
    return 0.5 * (X + X.T)


@dataclass(frozen=True)
class Tangent:
    """A direction ``dC`` and what it moves, in Schur coordinates of ``R`` (``R = U S U^T``).

    Attributes
    ----------
    dC : ndarray, shape (m, n)
        The direction, original coordinates.
    dCs : ndarray, shape (m, n)
        ``dC U``: the direction acting on Schur coordinates.
    dS : ndarray, shape (n, n)
        ``U^T V dC U``: the change of ``S`` (``dR = V dC``, Eq. 10).
    dY : ndarray, shape (n, n)
        ``U^T dSigma U``: the change of the stationary covariance (tangent of Eq. 13).
    """

    dC: Array
    dCs: Array
    dS: Array
    dY: Array


#: The directional derivatives ``(dSigma_bar, dR_bar)`` in Schur coordinates and ``dC_bar`` in
#: original ones of a term's cotangents along a :class:`Tangent`; None stands for zero.
TangentCotangents = tuple["Array | None", "Array | None", "Array | None"]
Linearization = Callable[[Tangent], TangentCotangents]


class _Differentiable(Protocol):
    def _contribute(
        self, ev: LoopEvaluation, need_grad: bool
    ) -> tuple[float, Array | None, Array | None, Array | None]: ...

    def _linearize(self, ev: LoopEvaluation) -> Linearization: ...


class HessianAtPoint:
    """Value, gradient and exact Hessian-vector products of an objective at one controller.

    Parameters
    ----------
    objective : pictl.Objective
        Any combination of :class:`pictl.PI` (any tau), :class:`pictl.StatePower`,
        :class:`pictl.MotorPower` and :class:`pictl.WeightDecay`.
    ev : LoopEvaluation
        The loop under the controller (its Schur factorisation of ``R`` is reused).

    Attributes
    ----------
    value : float
        The objective at ``ev.C``.
    gradient : ndarray, shape (m, n)
        ``dK/dC`` (adjoint Lyapunov equation, ``docs/math.md`` Sec 3).
    products : int
        Hessian-vector products computed so far (each two Stein solves).

    Notes
    -----
    The product is the exact second directional derivative of the objective (see the module
    docstring), symmetric up to rounding: ``<E, H D> = <D, H E>``.
    """

    def __init__(self, objective: _Differentiable, ev: LoopEvaluation) -> None:
        if not callable(getattr(objective, "_contribute", None)):
            raise InvalidParameterError(f"objective must be a pictl objective, got {type(objective).__name__}")
        if not isinstance(ev, LoopEvaluation):
            raise InvalidParameterError(f"ev must be a pictl.LoopEvaluation (pictl.evaluate(loop, C)), got "
                                        f"{type(ev).__name__}")
        self.ev = ev
        val, sb, rb, cb = objective._contribute(ev, True)
        self.value = float(val)
        self._Z = ev.adjoint_state(sb)
        self.gradient: Array = ev.gradient_from_adjoint(self._Z, rb, cb) if (sb is not None or rb is not None) else (
            np.zeros((ev.loop.m, ev.loop.n)) if cb is None else np.array(cb, dtype=float))
        self._lin = objective._linearize(ev)
        self._YS_T: Array = ev.Y @ ev.lyap.S.T  # Y S^T, reused by every forward tangent
        self._ZS: Array = self._Z @ ev.lyap.S
        # m < n: dS = V_s dCs has rank m (V_s = U^T V), so the products with dS run through the
        # m x n factors V_s^T Z S and V_s^T Z V_s (each once per point)
        self._thin = ev.loop.m < ev.loop.n
        if self._thin:
            Vs_T = ev.V_schur.T
            self._VsZS: Array = Vs_T @ self._ZS
            self._VsZVs: Array = (Vs_T @ self._Z) @ ev.V_schur
        self.products = 0

    @property
    def adjoint_schur(self) -> Array:
        """The adjoint state ``G`` of the gradient (``G = R^T G R + Sigma_bar``) in Schur coordinates of ``R``."""
        return self._Z

    def tangent(self, dC: ArrayLike) -> Tangent:
        """The :class:`Tangent` of a direction ``dC`` (one forward Stein solve)."""
        ev = self.ev
        dC = as_matrix("dC", dC, ev.loop.m, ev.loop.n)
        U = ev.lyap.U
        dCs = dC @ U
        dS = ev.V_schur @ dCs
        W = ev.V_schur @ (dCs @ self._YS_T) if self._thin else dS @ self._YS_T  # dS Y S^T
        dY = ev.lyap.solve_schur(W + W.T)
        return Tangent(dC, dCs, dS, sym(dY))

    def product(self, dC: ArrayLike) -> Array:
        """``H dC``: the exact Hessian of the objective over C applied to ``dC``, shape (m, n)."""
        ev = self.ev
        t = self.tangent(dC)
        dsb, drb, dcb = self._lin(t)
        S, Y = ev.lyap.S, ev.Y
        W = t.dCs.T @ self._VsZS if self._thin else t.dS.T @ self._ZS  # dS^T Z S
        rhs = W + W.T if dsb is None else dsb + W + W.T
        dZ = ev.lyap.solve_schur(sym(rhs), adjoint=True)
        self.products += 1
        if self._thin:
            # V_s^T times the direct term 2 Z (dS Y + S dY) (+ dR_bar), from the m x n factors
            left = 2.0 * ((self._VsZVs @ t.dCs) @ Y + self._VsZS @ t.dY)
            if drb is not None:
                left += ev.V_schur.T @ drb
            return ev.gradient_from_adjoint(dZ, C_bar=dcb, R_bar_left=left)
        direct = 2.0 * (self._Z @ (t.dS @ Y + S @ t.dY))
        if drb is not None:
            direct += drb
        return ev.gradient_from_adjoint(dZ, direct, dcb)


def accumulate_linearizations(parts: list[tuple[float, Linearization]]) -> Linearization:
    """The weighted sum of terms' linearisations (for a :class:`pictl.Combination`)."""

    def lin(t: Tangent) -> TangentCotangents:
        acc: list[Array | None] = [None, None, None]
        for w, f in parts:
            for k, x in enumerate(f(t)):
                if x is None:
                    continue
                acc[k] = w * x if acc[k] is None else acc[k] + w * x  # type: ignore[operator]
        return acc[0], acc[1], acc[2]

    return lin


def pi_tau_linearization(ev: LoopEvaluation, tau: int) -> Linearization:
    """Tangents of the cotangents of ``PI(tau)``, tau >= 1 (Eq. 16, 33-36), in Schur coordinates.

    With ``A = S^tau``, ``Om = sum_{k < tau} S^k D S^kT`` (Eq. 34) the cotangents are
    ``Sigma_bar = (Y^-1 - Om^-1 + A^T Om^-1 A) / 2`` and
    ``R_bar = sum_k (S^k)^T Om^-1 A Y (S^(tau-1-k))^T``; their derivatives follow from
    ``d(S^k) = sum_j S^j dS S^(k-1-j)`` and ``d(Om^-1) = -Om^-1 dOm Om^-1``.
    """
    Yi = ev.Y_inv
    if tau == 1:
        return lambda t: (-0.5 * (Yi @ t.dY @ Yi), None, None)
    S, Y, Dw = ev.lyap.S, ev.Y, ev.D_schur
    n = ev.loop.n
    powers = [np.eye(n)]
    for _ in range(tau):
        powers.append(powers[-1] @ S)
    A = powers[tau]
    oms = [Dw]  # Om_1 = D, Om_{j+1} = D + S Om_j S^T
    for _ in range(tau - 1):
        oms.append(Dw + S @ oms[-1] @ S.T)
    Om = sym(oms[-1])
    Omi = sym(np.asarray(np.linalg.inv(Om), dtype=np.float64))
    M = Omi @ A @ Y

    def lin(t: Tangent) -> TangentCotangents:
        dS = t.dS
        dP = [np.zeros((n, n))]
        for k in range(tau):
            dP.append(dP[-1] @ S + powers[k] @ dS)
        dA = dP[tau]
        dOm = np.zeros((n, n))
        for j in range(tau - 1):
            W = dS @ oms[j] @ S.T
            dOm = W + W.T + S @ dOm @ S.T
        dOmi = -(Omi @ dOm @ Omi)
        W = dA.T @ Omi @ A
        dsb = 0.5 * (-(Yi @ t.dY @ Yi) - dOmi + W + W.T + A.T @ dOmi @ A)
        dM = dOmi @ A @ Y + Omi @ dA @ Y + Omi @ A @ t.dY
        drb = np.zeros((n, n))
        for k in range(tau):
            j = tau - 1 - k
            drb += dP[k].T @ M @ powers[j].T + powers[k].T @ dM @ powers[j].T + powers[k].T @ M @ dP[j].T
        return sym(dsb), drb, None

    return lin


def motor_power_linearization(ev: LoopEvaluation) -> Linearization:
    """Tangents of the cotangents of ``MotorPower`` (``Sigma_bar = Cs^T Cs``, ``C_bar = 2 C Sigma``)."""
    U = ev.lyap.U
    Cs = ev.C @ U
    Y = ev.Y

    def lin(t: Tangent) -> TangentCotangents:
        W = t.dCs.T @ Cs
        return W + W.T, None, 2.0 * ((t.dCs @ Y + Cs @ t.dY) @ U.T)

    return lin


def parameter_product(
    hess: HessianAtPoint, controller: Parameterization, theta: Array, dtheta: ArrayLike
) -> Array:
    """``H_theta dtheta = J^T H_C (J dtheta) + <dK/dC, dJ[dtheta]>`` for ``C = controller.matrix(theta)``.

    ``J = controller.jacobian(theta)`` (shape (p, m, n)); the second term needs the
    derivative of the Jacobian along ``dtheta``, ``controller.jacobian_derivative(theta, dtheta)``
    (shape (p, m, n)).
    """
    deriv = getattr(controller, "jacobian_derivative", None)
    if not callable(deriv):
        raise InvalidParameterError(
            f"controller: {controller!r:.60} has no jacobian_derivative(theta, dtheta), which the "
            "Hessian over its parameters needs (the derivative of dC/dtheta along dtheta)"
        )
    J: Array = np.asarray(controller.jacobian(theta), dtype=np.float64)
    v: Array = as_real_array("dtheta", dtheta).reshape(-1)
    if v.shape != (J.shape[0],):
        raise ShapeError(f"dtheta must have {J.shape[0]} entries, got {v.size}")
    dC = np.einsum("p,pij->ij", v, J)
    hv = np.einsum("pij,ij->p", J, hess.product(dC))
    dJ: Array = np.asarray(deriv(theta, v), dtype=np.float64)
    if dJ.shape != J.shape:
        raise ShapeError(f"controller: jacobian_derivative(theta, dtheta) must have the shape of jacobian(theta), "
                         f"{J.shape}, got {dJ.shape}")
    return np.asarray(hv + np.einsum("pij,ij->p", dJ, hess.gradient), dtype=np.float64)
