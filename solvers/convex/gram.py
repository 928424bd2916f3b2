"""Recover a controller C whose stationary covariance is a given Sigma (Gram completion).

In coordinates where range(V) is spanned by the first r axes (:class:`VCoordinates`),
the closed loop is ``R~ = [A; B]`` with the rows ``B = T~[r:, :]`` fixed and the rows
``A = T~_a + Ct`` free. With ``Sigma~ = L L^T`` the stationarity ``Sigma~ - D~ = R~ Sigma~ R~^T``
asks for ``P = A L`` with a given Gram matrix against ``Q = B L``:

    P P^T = X_aa,   P Q^T = X_ab,   where X = Sigma~ - D~ and Q Q^T = B Sigma~ B^T = X_bb.

The solution is ``P = X_ab X_bb^+ Q + F Z N^T``: the rowspace part, plus rows in the null
space N of Q with Gram ``F F^T = X_aa - X_ab X_bb^+ X_ba`` (an eigen-factor of the Schur
complement) and any Z with orthonormal rows. Among all those completions we choose Z by
orthogonal Procrustes so that the motor power ``Tr(C Sigma C^T)`` is the smallest: every
C attaining Sigma gives the same PI and state power, and this one the least motor power.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from solvers.convex.problem import VCoordinates

__all__ = ["Completion", "complete"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Completion:
    """A controller recovered from a covariance.

    Attributes
    ----------
    C : ndarray (m, n)
        Controller in the loop's own coordinates.
    residual : float
        ``||R Sigma R^T + D - Sigma||_F / ||Sigma||_F`` at the target Sigma.
    psd_clip : float
        Largest negative eigenvalue clipped from the Schur complement (0 when
        ``Sigma - D`` was exactly PSD), relative to ``||Sigma||``.
    """

    C: Array
    residual: float
    psd_clip: float


def _null_space(Qm: Array, rtol: float) -> Array:
    """Orthonormal basis (columns) of the null space of ``Qm`` (k x n)."""
    n = Qm.shape[1]
    if Qm.shape[0] == 0:
        return np.eye(n)
    _, s, Vt = np.linalg.svd(Qm, full_matrices=True)
    rank = int(np.sum(s > rtol * (s[0] if s.size else 0.0)))
    return Vt[rank:, :].T


def complete(coords: VCoordinates, Sigma_t: Array, rtol: float = 1e-10) -> Completion:
    """Gram completion: a C whose closed loop has stationary covariance ``Sigma_t``.

    Parameters
    ----------
    coords : VCoordinates
    Sigma_t : ndarray (n, n)
        Target covariance in V-coordinates; must satisfy ``Sigma~ - D~ >= 0`` and
        ``(Sigma~ - D~ - T~ Sigma~ T~^T)_bb = 0`` (up to rounding).
    rtol : float
        Relative rank tolerance for pseudo-inverses and null spaces.

    Returns
    -------
    Completion
        The minimum-motor-power completion.
    """
    r, n = coords.r, coords.n
    S = 0.5 * (Sigma_t + Sigma_t.T)
    L = np.linalg.cholesky(S)
    X = S - coords.D
    X = 0.5 * (X + X.T)
    B = coords.B
    Ta = coords.T[:r, :]
    Qm = B @ L
    Xbb = Qm @ Qm.T
    Xab = X[:r, r:]
    if n - r > 0:
        Kp = np.linalg.pinv(Xbb, rcond=rtol, hermitian=True)
        P0 = Xab @ Kp @ Qm
        Sc = X[:r, :r] - Xab @ Kp @ Xab.T
    else:
        P0 = np.zeros((r, n))
        Sc = X
    Sc = 0.5 * (Sc + Sc.T)
    ev, U = np.linalg.eigh(Sc)
    scale = max(float(np.linalg.norm(S, 2)), 1e-300)
    clip = float(max(0.0, -ev.min())) / scale if ev.size else 0.0
    F = U * np.sqrt(np.clip(ev, 0.0, None))[None, :]
    N = _null_space(Qm, rtol)
    # Procrustes: minimise Tr(M (P - Ta L)(P - Ta L)^T) over Z with orthonormal rows,
    # M the motor metric; maximise Tr(Z W) with W = N^T (Ta L - P0)^T M F.
    G = Ta @ L - P0
    W = N.T @ G.T @ coords.motor_metric @ F  # d x r
    Uw, _, Vwt = np.linalg.svd(W, full_matrices=False)
    Z = Vwt.T @ Uw.T  # r x d, orthonormal rows
    P = P0 + F @ Z @ N.T
    A = sla.solve_triangular(L, P.T, lower=True, trans="T").T  # A L = P
    Ct = A - Ta
    C = coords.controller(Ct)
    Rt = coords.T.copy()
    Rt[:r, :] = A
    res = Rt @ S @ Rt.T + coords.D - S
    residual = float(np.linalg.norm(res)) / max(float(np.linalg.norm(S)), 1e-300)
    return Completion(C=C, residual=residual, psd_clip=clip)
