"""Discrete Lyapunov equations of the closed loop (Eq. 12, 13) and their adjoints.

The stationary covariance of ``s[t+1] = R s[t] + xi`` with ``xi ~ N(0, D)`` solves
``Sigma = R Sigma R^T + D`` (Eq. 13). Exact gradients need the adjoint equation
``G = R^T G R + F``. :class:`SchurLyapunov` factorises ``R`` once (real Schur form)
and serves both equations with LAPACK's ``trsyl`` after a Cayley transform, which
is the bilinear route of ``scipy.linalg.solve_discrete_lyapunov`` without repeating
the factorisation. Everything can stay in Schur coordinates, where
``Sigma = U Y U^T``: log-determinants and traces are invariant, so objectives and
their gradients never leave them until the final gradient.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, UnstableLoopError
from pictl._validation import as_square_stack

__all__ = [
    "SchurLyapunov",
    "spectral_radius",
    "stationary_covariance",
    "stein_2x2",
    "check_stable",
]

Array = NDArray[np.float64]


def spectral_radius(R: ArrayLike) -> Array | float:
    """Largest eigenvalue modulus of ``R`` (or of each matrix of a stack ``(..., n, n)``)."""
    R = np.asarray(R, dtype=float)
    if R.shape[-2:] == (2, 2):
        tr = R[..., 0, 0] + R[..., 1, 1]
        det = R[..., 0, 0] * R[..., 1, 1] - R[..., 0, 1] * R[..., 1, 0]
        disc = tr * tr / 4.0 - det
        sq = np.sqrt(np.abs(disc))
        real_rad = np.maximum(np.abs(tr / 2.0 + sq), np.abs(tr / 2.0 - sq))
        cplx_rad = np.sqrt(np.abs(det))
        out = np.where(disc >= 0, real_rad, cplx_rad)
    else:
        out = np.max(np.abs(np.linalg.eigvals(R)), axis=-1)
    return float(out) if np.ndim(out) == 0 else out


def check_stable(rho: Array | float, what: str = "closed loop R") -> None:
    """Raise :class:`UnstableLoopError` if any spectral radius in ``rho`` is >= 1."""
    rho_arr = np.asarray(rho, dtype=float)
    if rho_arr.size and not np.all(rho_arr < 1.0):
        worst = float(np.max(rho_arr))
        if rho_arr.ndim == 0:
            raise UnstableLoopError(
                f"{what} is unstable: spectral radius {worst:.6g} >= 1, so no stationary covariance exists (Eq. 13)",
                worst,
            )
        bad = int(np.count_nonzero(~(rho_arr < 1.0)))
        first = tuple(int(i) for i in np.argwhere(~(rho_arr < 1.0))[0])
        raise UnstableLoopError(
            f"{what}: {bad} of {rho_arr.size} matrices are unstable (first at index {first}); "
            f"largest spectral radius {worst:.6g} >= 1. Pass on_unstable='nan' to mark them NaN instead.",
            worst,
        )


class SchurLyapunov:
    """One real Schur factorisation of ``R`` serving forward and adjoint Lyapunov solves.

    Parameters
    ----------
    R : array_like, shape (n, n)
        Closed-loop operator ``R = T + V C`` (Eq. 10). Must have spectral radius < 1.

    Attributes
    ----------
    U : ndarray, shape (n, n)
        Orthogonal Schur vectors, ``R = U S U^T``.
    S : ndarray, shape (n, n)
        Upper quasi-triangular Schur factor.
    spectral_radius : float
        Largest eigenvalue modulus of ``R``.

    Raises
    ------
    UnstableLoopError
        If the spectral radius of ``R`` is >= 1.

    Notes
    -----
    With ``K = (S + I)^{-1} (S - I)``, the Stein equation ``X = S X S^T + F`` is
    equivalent to the Sylvester equation ``K X + X K^T = -2 (S+I)^{-1} F (S+I)^{-T}``,
    solved by ``trsyl``; the adjoint ``X = S^T X S + F`` uses ``K^T``.
    """

    def __init__(self, R: ArrayLike) -> None:
        R = np.asarray(R, dtype=float)
        n = R.shape[0]
        self.n = n
        self.R = R
        S, U = sla.schur(R, output="real")
        self.S: Array = S
        self.U: Array = U
        self.spectral_radius = self._radius_from_schur(S)
        check_stable(self.spectral_radius)
        eye = np.eye(n)
        self._lu = sla.lu_factor(S + eye, check_finite=False)
        K = sla.lu_solve(self._lu, S - eye, check_finite=False)
        # Keep K exactly upper quasi-triangular with S's 2x2 block pattern for trsyl.
        mask = np.triu(np.ones((n, n), dtype=bool))
        if n > 1:
            blocks = np.nonzero(np.diag(S, -1) != 0.0)[0]
            mask[blocks + 1, blocks] = True
        K = np.where(mask, K, 0.0)
        self._K: Array = np.asfortranarray(K)
        self._trsyl = sla.get_lapack_funcs("trsyl", (K,))

    @staticmethod
    def _radius_from_schur(S: Array) -> float:
        n = S.shape[0]
        if n == 0:
            return 0.0
        diag = np.diag(S).astype(complex)
        sub = np.diag(S, -1) if n > 1 else np.zeros(0)
        lam = diag.copy()
        i = 0
        while i < n - 1:
            if sub[i] != 0.0:
                blk = S[i : i + 2, i : i + 2]
                lam[i : i + 2] = np.linalg.eigvals(blk)
                i += 2
            else:
                i += 1
        return float(np.max(np.abs(lam)))

    def _cayley_rhs(self, F: Array, adjoint: bool) -> Array:
        # forward: 2 (S+I)^{-1} F (S+I)^{-T}; adjoint: 2 (S+I)^{-T} F (S+I)^{-1}
        trans = 1 if adjoint else 0
        left = sla.lu_solve(self._lu, F, trans=trans, check_finite=False)
        right = sla.lu_solve(self._lu, left.T, trans=trans, check_finite=False).T
        return -2.0 * right

    def solve_schur(self, F: ArrayLike, adjoint: bool = False) -> Array:
        """Solve in Schur coordinates: ``X = S X S^T + F`` (or ``X = S^T X S + F`` if ``adjoint``).

        ``F`` must be symmetric and already expressed in Schur coordinates
        (``U^T Q U`` for a forward right-hand side ``Q``).
        """
        F = np.asarray(F, dtype=float)
        C = self._cayley_rhs(F, adjoint)
        if adjoint:
            X, scale, info = self._trsyl(self._K, self._K, C, trana="T", tranb="N")
        else:
            X, scale, info = self._trsyl(self._K, self._K, C, trana="N", tranb="T")
        if info < 0:  # pragma: no cover - argument error inside LAPACK
            raise InvalidParameterError(f"trsyl rejected argument {-info}")
        X = X / scale
        return 0.5 * (X + X.T)

    def to_schur(self, Q: ArrayLike) -> Array:
        """Express a symmetric matrix in Schur coordinates, ``U^T Q U``."""
        return self.U.T @ np.asarray(Q, dtype=float) @ self.U

    def from_schur(self, X: ArrayLike) -> Array:
        """Return ``U X U^T`` (back to the original coordinates)."""
        return self.U @ np.asarray(X, dtype=float) @ self.U.T

    def solve(self, Q: ArrayLike) -> Array:
        """Solve ``X = R X R^T + Q`` (Eq. 13 with ``Q = D``)."""
        X = self.from_schur(self.solve_schur(self.to_schur(Q), adjoint=False))
        return 0.5 * (X + X.T)

    def solve_adjoint(self, Q: ArrayLike) -> Array:
        """Solve the adjoint equation ``X = R^T X R + Q``."""
        X = self.from_schur(self.solve_schur(self.to_schur(Q), adjoint=True))
        return 0.5 * (X + X.T)


def stein_2x2(R: Array, D: Array) -> Array:
    """Closed-form stationary covariance for a stack of 2 x 2 loops.

    Solves ``Sigma = R Sigma R^T + D`` for each ``R[..., :, :]`` by Cramer's rule on
    the 3 x 3 system of the independent entries ``(s11, s12, s22)``.

    Parameters
    ----------
    R, D : ndarray, shape (..., 2, 2)
        Broadcastable stacks; ``D`` symmetric.

    Returns
    -------
    ndarray, shape (..., 2, 2)
    """
    a, b = R[..., 0, 0], R[..., 0, 1]
    c, d = R[..., 1, 0], R[..., 1, 1]
    # M = I - A with A acting on (s11, s12, s22)
    m11, m12, m13 = 1.0 - a * a, -2.0 * a * b, -b * b
    m21, m22, m23 = -a * c, 1.0 - (a * d + b * c), -b * d
    m31, m32, m33 = -c * c, -2.0 * c * d, 1.0 - d * d
    y1, y2, y3 = D[..., 0, 0], D[..., 0, 1], D[..., 1, 1]
    c11 = m22 * m33 - m23 * m32
    c12 = m23 * m31 - m21 * m33
    c13 = m21 * m32 - m22 * m31
    det = m11 * c11 + m12 * c12 + m13 * c13
    x1 = (y1 * c11 + m12 * (y3 * m23 - y2 * m33) + m13 * (y2 * m32 - y3 * m22)) / det
    x2 = (m11 * (y2 * m33 - m23 * y3) + y1 * (m23 * m31 - m21 * m33) + m13 * (m21 * y3 - y2 * m31)) / det
    x3 = (m11 * (m22 * y3 - y2 * m32) + m12 * (y2 * m31 - m21 * y3) + y1 * (m21 * m32 - m22 * m31)) / det
    out = np.empty(np.broadcast_shapes(R.shape, D.shape), dtype=float)
    out[..., 0, 0] = x1
    out[..., 0, 1] = x2
    out[..., 1, 0] = x2
    out[..., 1, 1] = x3
    return out


def _stationary_stack(R: Array, D: Array) -> Array:
    shape = np.broadcast_shapes(R.shape, D.shape)
    Rb = np.broadcast_to(R, shape)
    Db = np.broadcast_to(D, shape)
    n = shape[-1]
    if n == 2:
        return stein_2x2(Rb, Db)
    out = np.empty(shape)
    for idx in np.ndindex(*shape[:-2]):
        out[idx] = SchurLyapunov(Rb[idx]).solve(Db[idx])
    return out


def stationary_covariance(R: ArrayLike, D: ArrayLike, *, on_unstable: str = "raise") -> Array:
    """Stationary covariance ``Sigma_s = sum_k R^k D R^kT`` (Eq. 12), solving Eq. 13.

    Parameters
    ----------
    R : array_like, shape (..., n, n)
        Closed-loop operator(s).
    D : array_like, shape (..., n, n)
        Effective noise covariance(s), broadcastable against ``R``.
    on_unstable : {"raise", "nan"}
        What to do with a loop of spectral radius >= 1: raise
        :class:`UnstableLoopError` (default) or return NaN for that entry.

    Returns
    -------
    ndarray, shape (..., n, n)
        Symmetric stationary covariance.

    Raises
    ------
    UnstableLoopError
        If a loop is unstable and ``on_unstable="raise"``.

    Examples
    --------
    >>> import numpy as np, pictl
    >>> pictl.stationary_covariance(np.array([[0.9]]), np.array([[1.0]]))
    array([[5.26315789]])
    """
    R = as_square_stack("R", R)
    D = as_square_stack("D", D)
    if R.shape[-1] != D.shape[-1]:
        from pictl._errors import ShapeError

        raise ShapeError(f"R is {R.shape[-2:]} but D is {D.shape[-2:]}: both must be n x n with the same n")
    if on_unstable not in ("raise", "nan"):
        raise InvalidParameterError(f"on_unstable must be 'raise' or 'nan', got {on_unstable!r}")
    rho = spectral_radius(R)
    if on_unstable == "raise":
        check_stable(rho)
        return _stationary_stack(R, D)
    stable = np.asarray(rho) < 1.0
    Rs = np.where(stable[..., None, None], R, 0.0)
    out = _stationary_stack(Rs, D)
    return np.where(np.broadcast_to(stable[..., None, None], out.shape), out, np.nan)
