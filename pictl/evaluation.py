"""Shared evaluation of a loop under a controller: one Schur factorisation of ``R``.

:class:`LoopEvaluation` is what every objective term reads: the closed loop
``R = T + V C``, its Schur factorisation and the stationary covariance in Schur
coordinates. Objective terms return their value and cotangents; a single adjoint
Lyapunov solve then turns the accumulated ``dF/dSigma`` into ``dF/dR``.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from pictl.loop import LinearLoop
from pictl.lyapunov import SchurLyapunov

__all__ = ["LoopEvaluation", "evaluate"]

Array = NDArray[np.float64]


class LoopEvaluation:
    """A loop, a controller, and the quantities derived from them, computed once.

    Parameters
    ----------
    loop : LinearLoop
    C : array_like, shape (m, n)

    Attributes
    ----------
    loop : LinearLoop
    C : ndarray, shape (m, n)
    R : ndarray, shape (n, n)
        ``T + V C`` (Eq. 10).
    lyap : SchurLyapunov
        Factorisation of ``R`` (raises :class:`UnstableLoopError` if unstable).
    """

    def __init__(self, loop: LinearLoop, C: ArrayLike) -> None:
        self.loop = loop
        self.C: Array = loop.check_controller(C)
        self.R: Array = loop.T + loop.V @ self.C
        self.lyap = SchurLyapunov(self.R)

    @property
    def spectral_radius(self) -> float:
        """Largest eigenvalue modulus of ``R``."""
        return self.lyap.spectral_radius

    @cached_property
    def D_schur(self) -> Array:
        """``U^T D U``: the noise covariance in Schur coordinates."""
        return self.lyap.to_schur(self.loop.noise_covariance)

    @cached_property
    def Y(self) -> Array:
        """Stationary covariance in Schur coordinates (``Sigma = U Y U^T``, Eq. 13)."""
        return self.lyap.solve_schur(self.D_schur)

    @cached_property
    def Sigma(self) -> Array:
        """Stationary covariance ``Sigma_s`` (Eq. 12, 13)."""
        X = self.lyap.from_schur(self.Y)
        return 0.5 * (X + X.T)

    @cached_property
    def Y_cho(self) -> tuple[Array, bool]:
        """Cholesky factor of ``Y`` (for log-determinants and inverses)."""
        return sla.cho_factor(self.Y, lower=True, check_finite=False)

    @cached_property
    def logdet_Sigma(self) -> float:
        """``ln det Sigma``."""
        return float(2.0 * np.sum(np.log(np.diag(self.Y_cho[0]))))

    @cached_property
    def Y_inv(self) -> Array:
        """``Sigma^{-1}`` in Schur coordinates."""
        X = sla.cho_solve(self.Y_cho, np.eye(self.loop.n), check_finite=False)
        return 0.5 * (X + X.T)

    @cached_property
    def logdet_D(self) -> float:
        """``ln det D``."""
        return float(np.linalg.slogdet(self.loop.noise_covariance)[1])

    def gradient_C(self, sigma_bar_schur: Array, R_bar_schur: Array, C_bar: Array) -> Array:
        """Chain rule through ``Sigma = R Sigma R^T + D`` and ``R = T + V C``.

        Parameters
        ----------
        sigma_bar_schur : ndarray
            ``dF/dSigma`` (symmetric) in Schur coordinates.
        R_bar_schur : ndarray
            Direct ``dF/dR`` (holding ``Sigma`` fixed) in Schur coordinates.
        C_bar : ndarray
            Direct ``dF/dC`` (holding ``R`` and ``Sigma`` fixed), original coordinates.

        Returns
        -------
        ndarray, shape (m, n)
            Total ``dF/dC``. With ``G = R^T G R + dF/dSigma`` (adjoint Lyapunov),
            ``dF/dR = R_bar + 2 G R Sigma`` and ``dF/dC = C_bar + V^T dF/dR``.
        """
        Z = self.lyap.solve_schur(0.5 * (sigma_bar_schur + sigma_bar_schur.T), adjoint=True)
        total_s = R_bar_schur + 2.0 * Z @ self.lyap.S @ self.Y
        U = self.lyap.U
        dR = U @ total_s @ U.T
        return C_bar + self.loop.V.T @ dR


def evaluate(loop: LinearLoop, C: ArrayLike) -> LoopEvaluation:
    """Evaluate ``loop`` under ``C`` once, for several objectives or diagnostics."""
    return LoopEvaluation(loop, C)
