"""Discrete Lyapunov equations of the closed loop (Eq. 12, 13) and their adjoints.

The stationary covariance of ``s[t+1] = R s[t] + xi`` with ``xi ~ N(0, D)`` solves
``Sigma = R Sigma R^T + D`` (Eq. 13). Exact gradients need the adjoint equation
``G = R^T G R + F``. :class:`SchurLyapunov` factorises ``R`` once (real Schur form
``R = U S U^T``) and serves both equations: a Cayley transform
``K = (S + I)^{-1} (S - I)`` turns the Stein equation into the Sylvester equation
``K X + X K^T = C``, solved by a recursive blocked (BLAS-3) Bartels-Stewart scheme
with LAPACK's ``trsyl`` on the small diagonal blocks. This is the bilinear route of
``scipy.linalg.solve_discrete_lyapunov`` without repeating the factorisation, and
several times faster than one unblocked ``trsyl`` call for n >= 100 (the solver lives in
:mod:`pictl.sylvester`). From n = 48 on the Schur form is computed for the Cayley transform
``K = (R + I)^{-1} (R - I)`` itself, which shares ``R``'s Schur vectors: the QR iteration
converges faster on it (0.6-0.8x the time on nonsymmetric loops at n = 200; 1.0-1.1x on nearly
symmetric ones), its Schur factor is the ``K`` the solves need, and ``S = U^T R U`` is formed
only where something reads it.
Everything can stay in Schur coordinates, where ``Sigma = U Y U^T``:
log-determinants and traces are invariant, so objectives and their gradients never
leave them until the final gradient.

Accuracy near the stability boundary: the Cayley transform is ill-conditioned when
an eigenvalue of ``R`` is close to -1 while the Stein operator is ill-conditioned
(an eigenvalue close to the unit circle); its error then grows like
``eps / ((1 - |lambda_-|) (1 - rho^2))``. When an estimate of that error (a-priori, or
with the amplification ``|X| / |F|`` a solve observes) exceeds ``1e-10``, the solve is
refined on the same Schur factors: the residual of the original equation (formed with
``R``, which also removes the backward error of the Schur factorisation) is solved again
for a correction. The corrections estimate the remaining error; above ``1e-9`` an
:class:`~pictl.AccuracyWarning` says so, with the estimate.

Stacks of 1 x 1 and 2 x 2 loops take closed forms, vectorised over the stack; larger
stacks are summed by doubling, all loops at once.

The stability tests (:func:`spectral_radius`, :func:`stable_mask`, :func:`check_stable`) live
in :mod:`pictl.stability` and are re-exported here.
"""

from __future__ import annotations

import math
import warnings
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import (
    AccuracyWarning,
    InvalidParameterError,
    NonFiniteError,
    PictlError,
    ShapeError,
)
from pictl._lazy import sla
from pictl.checks import (
    _check_entries,
    _to_float_array,
    as_matrix,
    as_square_stack,
    broadcast_batch,
    check_covariance,
    check_symmetric,
    noise_scale,
)
from pictl.closed_forms_2x2 import stein_2x2
from pictl.stability import check_stable, spectral_radius, stable_2x2, stable_mask
from pictl.sylvester import BlockedSylvester

__all__ = [
    "SchurLyapunov",
    "spectral_radius",
    "stationary_covariance",
    "stein_2x2",
    "stable_2x2",
    "stable_mask",
    "check_stable",
]

Array = NDArray[np.float64]

_EPS = float(np.finfo(float).eps)

#: Solves are refined on the Schur factors when the a-priori error estimate of the
#: Cayley route exceeds this.
REFINE_ABOVE = 1e-10

#: Relative accuracy pictl aims at; an :class:`AccuracyWarning` is issued above it.
ACCURACY_TARGET = 1e-9

#: Safety factor from the smallest relative refinement correction to the error estimate.
_ESTIMATE_FACTOR = 10.0
#: An estimated relative error at or above this is an error, not a warning: no digit is left.
UNUSABLE_ERROR = 1e-2

#: At most this many refinement steps per solve.
_MAX_REFINE = 4


_LWORK: dict[tuple[str, int], int] = {}


def _no_select(re: float, im: float) -> int:  # pragma: no cover - never called (sort_t=0)
    return 0


def _real_schur(R: Array, overwrite: bool = False) -> tuple[Array, Array, Array, Array]:
    """Real Schur form ``R = U S U^T`` and the eigenvalues ``wr + i wi`` (LAPACK ``dgees``).

    ``overwrite`` lets LAPACK work in ``R`` itself (no copy when it is Fortran-ordered).
    """
    n = R.shape[0]
    key = ("gees", n)
    lwork = _LWORK.get(key)
    if lwork is None:
        work = sla.lapack.dgees(_no_select, R, lwork=-1)[-2]
        lwork = _LWORK[key] = max(int(work[0]), 3 * n, 1)
    S, _sdim, wr, wi, U, _work, info = sla.lapack.dgees(_no_select, R, lwork=lwork, overwrite_a=overwrite)
    if info != 0:
        raise PictlError(f"the Schur factorisation of R did not converge (LAPACK dgees info {info})")
    return S, U, wr, wi


#: From this size on ``R`` is factorised through its Cayley transform (:func:`_cayley_schur`).
CAYLEY_SCHUR_MIN_N = 48

#: The Cayley-first route needs ``R + I`` at least this well conditioned (reciprocal 1-norm
#: condition number); below, the Schur form of ``R`` itself is computed.
CAYLEY_RCOND_MIN = 1e-4

#: A spectral radius from the Cayley-first route within this (times ``max(1, |T_K|_1)``) of 1, or
#: above, is decided on ``R``'s own Schur form.
_BOUNDARY_RECHECK = 1e-8


def _cayley_schur(R: Array, eye: Array) -> tuple[Array, Array, float] | None:
    """Real Schur form ``K = U T_K U^T`` of the Cayley transform ``K = (R + I)^{-1} (R - I)``.

    Returns ``(T_K, U, rho)`` with ``rho`` the spectral radius of ``R`` read off the eigenvalues
    ``k`` of ``K`` (``lambda = (1 + k) / (1 - k)``), or None when ``R + I`` is ill-conditioned
    (reciprocal condition number below :data:`CAYLEY_RCOND_MIN`), or ``rho`` is not below
    ``1 - _BOUNDARY_RECHECK max(1, |T_K|_1)`` (close to the stability boundary, or beyond it);
    the caller then factorises ``R``.

    ``U`` is also a Schur basis of ``R``, and ``T_K`` is exactly the ``K = (S + I)^{-1} (S - I)``
    the Stein solves need. The QR iteration converges faster on ``K`` than on ``R`` (its
    eigenvalues, the unit disc mapped onto the left half-plane, are better separated):
    measured 0.70-0.71x the time of ``R``'s Schur form at n = 100-400, for an LU factorisation
    and solve of about 0.06x. This is the matrix ``scipy.linalg.solve_discrete_lyapunov`` factorises too.
    """
    # Fortran-ordered work arrays, so that LAPACK factorises and solves in place (no copies)
    A = np.add(R, eye, order="F")
    anorm = float(np.max(np.sum(np.abs(A), axis=0)))
    lu, piv, info = sla.lapack.dgetrf(A, overwrite_a=True)
    if info != 0:  # R has the eigenvalue -1 (to working precision)
        return None
    rcond, info = sla.lapack.dgecon(lu, anorm, norm="1")
    if info != 0 or not rcond >= CAYLEY_RCOND_MIN:
        return None
    K, info = sla.lapack.dgetrs(lu, piv, np.subtract(R, eye, order="F"), overwrite_b=True)
    if info != 0:  # pragma: no cover - after a successful getrf
        return None
    TK, U, kr, ki = _real_schur(K, overwrite=True)
    with np.errstate(divide="ignore", invalid="ignore"):  # 1 - k rounds to 0 for an R of norm ~1e16
        rho = float(np.max(np.hypot(1.0 + kr, ki) / np.hypot(1.0 - kr, ki)))
    # The eigenvalues of K carry an error of about eps |K| (times their condition number), and
    # |K| reaches 1 / rcond: the window around 1 grows with it (measured: |K| ~ 400 misjudged a
    # radius near 1 by 1.3e-7 where the direct route was within 2e-9). Unstable loops are
    # decided on R itself too, so that the radius an UnstableLoopError carries is R's own.
    if not rho < 1.0 - _BOUNDARY_RECHECK * max(1.0, float(np.max(np.sum(np.abs(TK), axis=0)))):
        return None
    return TK, U, rho


@lru_cache(maxsize=16)
def _strict_lower(n: int, k: int) -> tuple[NDArray[np.intp], ...]:
    """Cached ``np.tril_indices(n, -k)`` (read-only)."""
    idx = np.tril_indices(n, -k)
    for a in idx:
        a.setflags(write=False)
    return idx


def _inverse(M: Array) -> Array:
    """``M^{-1}`` by LU (LAPACK ``getrf``/``getri``); ``M = S + I`` is never singular for a stable ``S``."""
    n = M.shape[0]
    lu, piv, info = sla.lapack.dgetrf(M)
    if info != 0:  # pragma: no cover - eigenvalues of S + I have real part > 0
        raise PictlError(f"S + I is singular (LAPACK getrf info {info})")
    key = ("getri", n)
    lwork = _LWORK.get(key)
    if lwork is None:
        lwork = _LWORK[key] = max(int(sla.lapack.dgetri_lwork(n)[0]), n, 1)
    inv, info = sla.lapack.dgetri(lu, piv, lwork=lwork)
    if info != 0:  # pragma: no cover
        raise PictlError(f"S + I is singular (LAPACK getri info {info})")
    return inv


def _as_rhs(name: str, F: ArrayLike, n: int) -> Array:
    """A finite ``(n, n)`` right-hand side; any magnitude (the solves normalise it by a power of two)."""
    if type(F) is not np.ndarray or F.dtype != np.float64:
        F = _to_float_array(name, F)
    if F.shape != (n, n):
        raise ShapeError(f"{name} must have shape ({n}, {n}), got {F.shape}")
    if not np.isfinite(F).all():
        raise NonFiniteError(f"{name} contains NaN or infinite entries")
    check_symmetric(name, F)
    return F


class SchurLyapunov:
    """One real Schur factorisation of ``R`` serving forward and adjoint Lyapunov solves.

    Parameters
    ----------
    R : array_like, shape (n, n)
        Closed-loop operator ``R = T + V C`` (Eq. 10). Must have spectral radius < 1.

    Attributes
    ----------
    R : ndarray, shape (n, n)
        The operator.
    n : int
        Its size.
    U : ndarray, shape (n, n)
        Orthogonal Schur vectors, ``R = U S U^T``.
    S : ndarray, shape (n, n)
        Upper quasi-triangular Schur factor.
    spectral_radius : float
        Largest eigenvalue modulus of ``R``.
    route : {"cayley", "direct"}
        Which matrix was factorised: the Cayley transform ``(R + I)^{-1} (R - I)`` (from
        ``n = CAYLEY_SCHUR_MIN_N`` on, when ``R + I`` is well conditioned and ``R`` clearly
        stable; see :func:`_cayley_schur`) or ``R`` itself.

    Raises
    ------
    ShapeError, NonFiniteError
        ``R`` is not a finite square matrix.
    UnstableLoopError
        If the spectral radius of ``R`` is >= 1.

    Notes
    -----
    With ``M = S + I`` and ``K = M^{-1} (S - I) = I - 2 M^{-1}``, the Stein equation
    ``X = S X S^T + F`` is equivalent to the Sylvester equation
    ``K X + X K^T = -2 M^{-1} F M^{-T}``; the adjoint ``X = S^T X S + F`` becomes
    ``K^T X + X K = -2 M^{-T} F M^{-1}``, which the index reversal ``J`` maps back to
    the forward form with ``J K^T J`` (again upper quasi-triangular). Both are solved
    by a recursive blocked Bartels-Stewart scheme.

    Examples
    --------
    >>> import numpy as np, pictl
    >>> lyap = pictl.SchurLyapunov(np.array([[0.5, 1.0], [0.0, 0.2]]))
    >>> X = lyap.solve(np.eye(2))
    >>> bool(np.allclose(X, lyap.R @ X @ lyap.R.T + np.eye(2)))
    True
    """

    def __init__(self, R: ArrayLike) -> None:
        R = _to_float_array("R", R)
        if R.ndim != 2 or R.shape[0] != R.shape[1] or R.shape[0] < 1:
            raise ShapeError(f"R must be a square (n, n) matrix with n >= 1, got shape {R.shape}")
        _check_entries("R", R)
        n = R.shape[0]
        self.n = n
        self.R = R
        eye = np.eye(n)
        cayley = _cayley_schur(R, eye) if n >= CAYLEY_SCHUR_MIN_N else None
        if cayley is None:
            S, U, wr, wi = _real_schur(R)
            self._S: Array | None = S
            self.U: Array = U
            self.spectral_radius = float(np.max(np.hypot(wr, wi)))
            check_stable(self.spectral_radius)
            # M^{-1} = (S + I)^{-1} is upper quasi-triangular like S; K = I - 2 M^{-1}.
            Minv = _inverse(S + eye)
            if n > 2:
                Minv[_strict_lower(n, 2)] = 0.0
            if n > 1:
                flat = np.nonzero(np.diagonal(S, -1) == 0.0)[0]
                Minv[flat + 1, flat] = 0.0  # exactly the 2x2 block pattern of S
            K = eye - 2.0 * Minv
            self.route = "direct"
        else:
            # K's Schur factor is the Cayley transform of S, so M^{-1} = (I - K) / 2 needs no inverse;
            # the loop is stable (_cayley_schur hands every other one to the direct route)
            K, self.U, self.spectral_radius = cayley
            self._S = None
            Minv = 0.5 * (eye - K)
            self.route = "cayley"
        self._Minv: Array = Minv
        self._fwd = BlockedSylvester(K)
        self._adj: BlockedSylvester | None = None
        self._W: Array | None = None
        # A-priori error of the Cayley route: eps |K| / sep, with |K| <= 1 + 2 |M^-1| and the
        # separation of the Stein operator at most 1 - rho^2 (both cheap: O(n^2)). Each solve
        # also measures its amplification |X| / |F| (a lower bound on 1 / sep that sees
        # non-normal, nearly defective spectra) and refines when that raises the estimate.
        # |M^-1| = |(R + I)^-1| also bounds the error of forming K from R on the Cayley-first route.
        minv_norm = float(np.max(np.sum(np.abs(Minv), axis=1)))
        rho = self.spectral_radius
        gap = (1.0 - rho) * (1.0 + rho)
        self._cayley_factor = 10.0 * _EPS * (1.0 + 2.0 * minv_norm)
        self.cayley_error_estimate = self._cayley_factor / gap
        self.refine = bool(self.cayley_error_estimate > REFINE_ABOVE)
        #: Estimated relative error of the last solve (0 when it was not refined).
        self.error_estimate = 0.0

    @property
    def S(self) -> Array:
        """Upper quasi-triangular Schur factor, ``R = U S U^T``.

        On the Cayley-first route (:func:`_cayley_schur`) it is formed on first use as
        ``U^T R U`` with the quasi-triangular pattern of ``K``'s Schur factor (the entries below
        it are the backward error of the factorisation, about ``1e-14 |R|``).
        """
        if self._S is None:
            S = self.U.T @ self.R @ self.U
            n = self.n
            if n > 2:
                S[_strict_lower(n, 2)] = 0.0
            if n > 1:
                flat = np.nonzero(np.diagonal(self._fwd.K, -1) == 0.0)[0]
                S[flat + 1, flat] = 0.0
            self._S = S
        return self._S

    def times_S(self, A: Array) -> Array:
        """``A S`` for a thin ``A`` of shape ``(k, n)``.

        Until :attr:`S` is formed and for ``k < n`` this is ``((A U^T) R) U``: three k x n x n
        products instead of the two n x n x n ones that form ``S``.
        """
        if type(A) is not np.ndarray or A.dtype != np.float64 or A.ndim != 2 or A.shape[1] != self.n:
            A = as_matrix("A", A, None, self.n)
        if self._S is not None or A.shape[0] >= self.n:
            return A @ self.S
        return ((A @ self.U.T) @ self.R) @ self.U

    @property
    def _adjoint_solver(self) -> BlockedSylvester:
        if self._adj is None:
            Kf = self._fwd.K
            self._adj = BlockedSylvester(np.ascontiguousarray(Kf[::-1, ::-1].T))
        return self._adj

    def solve_schur(self, F: ArrayLike, adjoint: bool = False) -> Array:
        """Solve in Schur coordinates: ``X = S X S^T + F`` (or ``X = S^T X S + F`` if ``adjoint``).

        ``F`` must be symmetric and already expressed in Schur coordinates
        (``U^T Q U`` for a right-hand side ``Q``).
        """
        F = _as_rhs("F", F, self.n)
        amax = float(np.max(np.abs(F)))
        if not 2.0**-100 <= amax <= 2.0**100 and amax > 0.0:
            # linear in F: solve for F / scale with scale a power of two (exact), scale back
            scale = math.ldexp(1.0, math.frexp(amax)[1])
            return self.solve_schur(F / scale, adjoint) * scale
        X = self._cayley(F, adjoint)
        if self._needs_refinement(F, X):
            Q = self.U @ F @ self.U.T
            X = self._refined(0.5 * (Q + Q.T), X, adjoint)
        return X

    def _needs_refinement(self, F: Array, X: Array) -> bool:
        """A-priori estimate above :data:`REFINE_ABOVE`, or the observed amplification pushes it there."""
        if self.refine:
            return True
        f = float(np.linalg.norm(F))
        return f > 0.0 and self._cayley_factor * float(np.linalg.norm(X)) > REFINE_ABOVE * f

    def _cayley(self, F: Array, adjoint: bool) -> Array:
        """One solve through the Cayley transform (no refinement)."""
        Mi = self._Minv
        if adjoint:
            C = -2.0 * (Mi.T @ F @ Mi)
            X = self._adjoint_solver.solve(np.ascontiguousarray(C[::-1, ::-1]))
            return np.ascontiguousarray(X[::-1, ::-1])
        C = -2.0 * (Mi @ F @ Mi.T)
        return self._fwd.solve(C)

    def _refined(self, Q: Array, X: Array, adjoint: bool) -> Array:
        """Iterative refinement of ``X = S X S^T + U^T Q U`` (or the adjoint) on the same factors.

        ``Q`` is the right-hand side in original coordinates, ``X`` the solution in
        Schur ones. Each step forms the residual ``Q - Xo + R Xo R^T`` of the original
        equation (``Xo = U X U^T``; forming it from ``R`` rather than ``S`` also removes
        the backward error of the Schur factorisation) and solves for the correction on
        the same factors. The Cayley route's relative error ``c`` shrinks the error by
        about ``c`` per step until the rounding of the residual is reached; the smallest
        correction (relative to ``X``) estimates the remaining error (:attr:`error_estimate`).
        """
        R, U = self.R, self.U
        xnorm = float(np.linalg.norm(X))
        if xnorm == 0.0:  # F = 0
            self.error_estimate = 0.0
            return X
        prev = float("inf")
        est = float("inf")
        for _ in range(_MAX_REFINE if np.isfinite(xnorm) else 0):
            Xo = U @ X @ U.T
            res = Q - Xo + (R.T @ Xo @ R if adjoint else R @ Xo @ R.T)
            res = U.T @ res @ U
            E = self._cayley(0.5 * (res + res.T), adjoint)
            e = float(np.linalg.norm(E))
            # Once the rounding floor of the residual is reached, successive corrections are that
            # noise, of about the size of the remaining error: the smallest one, times 10 (measured:
            # the error of the trace is up to 3-7x the smallest relative correction; a factor 3 ran
            # below the actual error on two of eight ill-conditioned loops, by up to 1.3x), is the estimate.
            est = min(est, _ESTIMATE_FACTOR * e / xnorm)
            if not e < prev:  # no longer contracting: the rounding floor (or divergence)
                break
            X = X + E
            prev = e
            if est <= 3e-3 * ACCURACY_TARGET:
                break
        X = 0.5 * (X + X.T)
        self.error_estimate = est
        if not est <= ACCURACY_TARGET:  # NaN included
            what = (f"the Lyapunov solve for R (spectral radius {self.spectral_radius:.12g}) has an estimated "
                    f"relative error of {est:.1e} after iterative refinement (target {ACCURACY_TARGET:g}): "
                    f"{self._cause()}")
            if not est < UNUSABLE_ERROR:  # the digits are gone: a number here would be silently wrong
                raise PictlError(what)
            warnings.warn(AccuracyWarning(what, est), stacklevel=3)
        return X

    def _cause(self) -> str:
        """Why the solve is ill-conditioned: the stability boundary or non-normality, with its number.

        The Stein operator's inverse ``sum_k R^k (.) R^kT`` grows like ``1 / (1 - rho^2)`` at
        the boundary and like the square of the transient growth ``max_k |R^k|_2`` for a
        non-normal ``R`` (also with ``rho`` far below 1); the larger of the two is named, with
        the condition number of the eigenvector matrix (``inf`` for a defective ``R``).
        """
        rho = self.spectral_radius
        boundary = 1.0 / max(1.0 - rho * rho, 1e-300)
        P, peak, at = np.eye(self.n), 1.0, 0
        for k in range(1, 1001):  # transient growth of the powers (at most 1000 of them)
            P = self.S @ P
            nrm = float(np.linalg.norm(P, 2))
            if nrm > peak:
                peak, at = nrm, k
            if not np.isfinite(nrm) or (nrm < 1e-3 * peak and k > at):
                break
        with np.errstate(all="ignore"):
            kappa = float(np.linalg.cond(np.linalg.eig(self.R)[1]))
        if peak * peak > boundary:
            return (f"R is far from normal (its powers grow to |R^{at}|_2 = {peak:.3g} before they decay; "
                    f"condition number of its eigenvector matrix {kappa:.3g}, entries up to "
                    f"{float(np.max(np.abs(self.R))):.3g}), beyond double precision")
        return (f"the loop is too close to the stability boundary for double precision "
                f"(1 / (1 - rho^2) = {boundary:.3g})")

    def solve_schur_from(self, Q: ArrayLike) -> Array:
        """Forward solve for a right-hand side ``Q`` in original coordinates, result in Schur ones.

        Returns ``Y = U^T X U`` where ``X = R X R^T + Q``; fuses the change of
        coordinates into the Cayley transform (``W = M^{-1} U^T`` is cached).
        """
        if self._W is None:
            self._W = self._Minv @ self.U.T
        W = self._W
        Q = as_matrix("Q", Q, self.n, self.n)
        check_symmetric("Q", Q)
        C = -2.0 * (W @ Q @ W.T)
        X = self._fwd.solve(C)
        if self._needs_refinement(Q, X):  # |U^T Q U| = |Q| in the Frobenius norm
            X = self._refined(0.5 * (Q + Q.T), X, False)
        return X

    def to_schur(self, Q: ArrayLike) -> Array:
        """Express a symmetric matrix in Schur coordinates, ``U^T Q U``."""
        return self.U.T @ as_matrix("Q", Q, self.n, self.n) @ self.U

    def from_schur(self, X: ArrayLike) -> Array:
        """Return ``U X U^T`` (back to the original coordinates)."""
        return self.U @ as_matrix("X", X, self.n, self.n) @ self.U.T

    def solve(self, Q: ArrayLike) -> Array:
        """Solve ``X = R X R^T + Q`` (Eq. 13 with ``Q = D``; ``Q`` symmetric)."""
        X = self.from_schur(self.solve_schur_from(Q))
        return 0.5 * (X + X.T)

    def solve_adjoint(self, Q: ArrayLike) -> Array:
        """Solve the adjoint equation ``X = R^T X R + Q`` (``Q`` symmetric)."""
        Q = as_matrix("Q", Q, self.n, self.n)
        check_symmetric("Q", Q)
        X = self.from_schur(self.solve_schur(self.U.T @ Q @ self.U, adjoint=True))
        return 0.5 * (X + X.T)


#: Stacks of n x n loops (n > 2) with at least this many entries are summed by doubling, all at once.
_DOUBLING_STACK = 8


def _stein_doubling(R: Array, D: Array) -> Array:
    """Eq. 12 for a stack of stable loops by doubling, ``Sigma <- Sigma + A Sigma A^T``, ``A <- A^2``.

    Vectorised over the stack (one batched product per doubling), until ``A = R^(2^k)``
    has decayed below round-off; much faster than one Schur factorisation per loop
    for stacks of small loops.
    """
    Sigma = np.array(D, dtype=float)
    A = np.array(R, dtype=float)
    for _ in range(80):
        Sigma = Sigma + A @ Sigma @ np.swapaxes(A, -1, -2)
        A = A @ A
        if float(np.max(np.abs(A))) < 1e-17:
            break
    return 0.5 * (Sigma + np.swapaxes(Sigma, -1, -2))


def _stationary_stack(R: Array, D: Array) -> Array:
    shape = np.broadcast_shapes(R.shape, D.shape)
    n = shape[-1]
    if n == 1:
        r = R[..., 0, 0]
        return np.broadcast_to((D[..., 0, 0] / ((1.0 - r) * (1.0 + r)))[..., None, None], shape).copy()
    if n == 2:
        return stein_2x2(R, D)
    Rb = np.broadcast_to(R, shape)
    Db = np.broadcast_to(D, shape)
    if len(shape) > 2 and math.prod(shape[:-2]) >= _DOUBLING_STACK:
        return _stein_doubling(Rb, Db)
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
    ShapeError, NonFiniteError
        ``R`` or ``D`` is not a finite square stack, or their sizes differ.
    NoiseCovarianceError
        ``D`` is not symmetric positive semidefinite.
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
        raise ShapeError(f"R is {R.shape[-2:]} but D is {D.shape[-2:]}: both must be n x n with the same n")
    broadcast_batch("R", R, "D", D)
    D = check_covariance("D", D)
    if not isinstance(on_unstable, str) or on_unstable not in ("raise", "nan"):
        raise InvalidParameterError(f"on_unstable must be 'raise' or 'nan', got {on_unstable!r}")
    rho = spectral_radius(R)
    stable = np.asarray(rho) < 1.0
    # Sigma is linear in D: solve for D normalised by a power of two (exact) and scale back,
    # so that noise of any scale neither underflows nor overflows in the closed forms
    scale = noise_scale(D)[..., None, None]
    unit = bool(np.all(scale == 1.0))
    Dn = D if unit else D / scale
    if on_unstable == "raise" or bool(np.all(stable)):
        check_stable(rho)
        out = _stationary_stack(R, Dn)
        return out if unit else out * scale
    Rs = np.where(stable[..., None, None], R, 0.0)
    out = _stationary_stack(Rs, Dn)
    if not unit:
        out = out * scale
    return np.where(np.broadcast_to(stable[..., None, None], out.shape), out, np.nan)
