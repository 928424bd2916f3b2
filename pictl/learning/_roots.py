"""Root finding and the spectrum of a rule's mean map (used by :mod:`pictl.learning.stationary`).

Levenberg-Marquardt (MINPACK, through ``scipy.optimize.least_squares``) on ``F(x) = 0`` with a
residual that is a large constant outside the rule's domain, so that the trust region stays
inside; matrix-free Newton-GMRES above :data:`DENSE_MAX` parameters. The spectrum of the mean
map ``I + dF/dx`` is dense up to :data:`DENSE_MAX` parameters, else the leading eigenvalues of the
matrix-free Jacobian from ``scipy.sparse.linalg.eigs``.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from pictl.learning._mean_map import UNDEFINED, MeanMap

__all__ = ["DENSE_MAX", "Deadline", "safe", "solve_root", "spectrum"]

Array = NDArray[np.float64]

#: Largest number of parameters for dense Jacobians and eigenvalues; matrix-free above.
DENSE_MAX = 1500


class Deadline:
    """A point in time (None: never) that the searches check."""

    def __init__(self, seconds: float | None) -> None:
        self.end = None if seconds is None else time.perf_counter() + seconds

    @property
    def passed(self) -> bool:
        return self.end is not None and time.perf_counter() >= self.end


def safe(F: MeanMap, x: Array) -> Array | None:
    """``F(x)``, or None where the update is not defined."""
    try:
        return F(x)
    except UNDEFINED:
        return None


class _TimeUp(Exception):
    """Raised inside the residual function when the time limit passes."""


def solve_root(
    F: MeanMap, x0: Array, tol: float, max_iter: int, deadline: Deadline
) -> tuple[Array, float, int, str]:
    """Levenberg-Marquardt (MINPACK, ``scipy.optimize.least_squares``) on ``F(x) = 0`` inside the domain.

    Outside the domain the residual is a large constant, so the trust region shrinks back
    inside. Returns ``(best x, |F| there, Jacobian evaluations, message)``.
    """
    f0 = safe(F, x0)
    if f0 is None:
        return x0, float("inf"), 0, "the start lies outside the rule's domain"
    r0 = float(np.linalg.norm(f0))
    if r0 <= tol:
        x, r = polish(F, x0, f0)
        return x, r, 0, "converged"
    if F.size > DENSE_MAX:
        return _newton_krylov(F, x0, f0, tol, max_iter, deadline, 0)
    x0, r0, done = _newton(F, x0, f0, tol, max_iter, deadline)
    if r0 <= tol:
        x, r = polish(F, x0, F(x0))
        return x, r, done, "converged"
    if deadline.passed:
        return x0, r0, done, "time limit"
    from scipy.optimize import least_squares

    best_r = [r0]
    best_x = [x0]
    njev = [done]
    outside = np.full(x0.size, 1e6 * max(1.0, r0))

    def fun(x: Array) -> Array:
        if deadline.passed:
            raise _TimeUp
        f = safe(F, x)
        if f is None:
            return outside
        r = float(np.linalg.norm(f))
        if r < best_r[0]:
            best_r[0], best_x[0] = r, x.copy()
        return f

    def jac(x: Array) -> Array:
        if deadline.passed:
            raise _TimeUp
        njev[0] += 1
        return F.jacobian(x, central=False)

    try:
        res = least_squares(
            fun, x0, jac=jac, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=3 * max_iter
        )
        msg = str(res.message)
    except _TimeUp:
        msg = "time limit"
    r, x = best_r[0], best_x[0]
    if r <= tol:
        x, r = polish(F, x, F(x))
        return x, r, njev[0], "converged"
    return x, r, njev[0], ("time limit" if msg == "time limit" else f"no root: least |F| {r:.3g} ({msg})")


def polish(F: MeanMap, x: Array, f: Array, steps: int = 3) -> tuple[Array, float]:
    """Up to ``steps`` Newton steps from a root to the residual's floor, kept only while they lower ``|F|``."""
    r = float(np.linalg.norm(f))
    if F.size > DENSE_MAX:
        return x, r
    for _ in range(steps):
        if r == 0.0:
            break
        try:
            with np.errstate(all="raise"):
                d = np.linalg.solve(F.jacobian(x, f, central=False), -f)
        except (np.linalg.LinAlgError, FloatingPointError):
            break
        if not float(np.linalg.norm(d)) <= 1e-3 * max(1.0, float(np.linalg.norm(x))):
            break  # a polish never moves far (neutral directions make J nearly singular)
        fn = safe(F, x + d)
        if fn is None or not float(np.linalg.norm(fn)) < 0.5 * r:
            break
        x, f, r = x + d, fn, float(np.linalg.norm(fn))
    return x, r


def _newton(F: MeanMap, x: Array, f: Array, tol: float, max_iter: int, deadline: Deadline) -> tuple[Array, float, int]:
    """Plain Newton steps (LAPACK LU) with backtracking inside the domain; stops at the first failed step.

    Fast where the root is regular; Levenberg-Marquardt takes over where it is not.
    """
    r = float(np.linalg.norm(f))
    it = 0
    for it in range(max_iter):
        if r <= tol or deadline.passed:
            return x, r, it
        J = F.jacobian(x, f, central=False)
        try:
            with np.errstate(all="raise"):
                d = np.linalg.solve(J, -f)
        except (np.linalg.LinAlgError, FloatingPointError):
            return x, r, it
        t = 1.0
        for _ in range(10):
            fn = safe(F, x + t * d)
            if fn is not None:
                rn = float(np.linalg.norm(fn))
                if rn < (1.0 - 1e-4 * t) * r:
                    break
            t *= 0.5
        else:
            return x, r, it + 1
        if t < 0.25 and rn > 0.5 * r:  # heavily damped and slow: not the quadratic regime
            return x + t * d, rn, it + 1
        x, f, r = x + t * d, fn, rn
    return x, r, it + 1


def _newton_krylov(
    F: MeanMap, x: Array, f: Array, tol: float, max_iter: int, deadline: Deadline, done: int
) -> tuple[Array, float, int, str]:
    """Matrix-free Newton-GMRES (above :data:`DENSE_MAX` parameters), backtracking inside the domain."""
    from scipy.sparse.linalg import LinearOperator, gmres

    r = float(np.linalg.norm(f))
    p = x.size
    for it in range(max_iter):
        if r <= tol:
            return x, r, done + it, "converged"
        if deadline.passed:
            return x, r, done + it, "time limit"
        h = 1e-7 * max(1.0, float(np.linalg.norm(x)))

        def jv(v: Array, x: Array = x, f: Array = f, h: float = h) -> Array:
            nv = float(np.linalg.norm(v))
            if nv == 0.0:
                return np.zeros(p)
            fx = safe(F, x + (h / nv) * v)
            return np.zeros(p) if fx is None else (fx - f) * (nv / h)

        op = LinearOperator((p, p), matvec=jv, dtype=float)
        d, _ = gmres(op, -f, rtol=1e-3, restart=40, maxiter=2)
        t = 1.0
        for _ in range(12):
            fn = safe(F, x + t * d)
            if fn is not None and float(np.linalg.norm(fn)) < (1.0 - 1e-4 * t) * r:
                break
            t *= 0.5
        else:
            return x, r, done + it, f"no step lowers |F| below {r:.3g}"
        x, f = x + t * d, fn
        r = float(np.linalg.norm(f))
    return x, r, done + max_iter, "converged" if r <= tol else f"iteration limit (|F| = {r:.3g})"


# -- stability --------------------------------------------------------------------------------


def spectrum(F: MeanMap, x: Array, f: Array) -> tuple[NDArray[np.complex128], Array, float]:
    """Eigenvalues of ``I + dF/dx`` (largest modulus first), eigenvectors and the neutral tolerance."""
    p = x.size
    if p <= DENSE_MAX:
        J = F.jacobian(x, f, central=True)
        mu, vecs = np.linalg.eig(np.eye(p) + J)
        jn = float(np.linalg.norm(J, 2)) if p <= 400 else float(np.linalg.norm(J))
        rel = 1e-9 if F.exact else 1e-6
    else:
        from scipy.sparse.linalg import LinearOperator, eigs

        h = 1e-6 * max(1.0, float(np.linalg.norm(x)))

        def jv(v: Array) -> Array:
            v = np.real(v)
            nv = float(np.linalg.norm(v))
            if nv == 0.0:
                return np.zeros(p)
            return (F(x + (h / nv) * v) - F(x - (h / nv) * v)) * (nv / (2.0 * h))

        op = LinearOperator((p, p), matvec=jv, dtype=float)
        k = min(12, p - 2)
        lam, vecs = eigs(op, k=k, which="LR", tol=1e-8)
        mu = 1.0 + lam
        jn = float(np.max(np.abs(lam))) if lam.size else 0.0
        rel = 1e-5
    order = np.argsort(-np.abs(mu), kind="stable")
    return np.asarray(mu[order]), np.asarray(vecs[:, order]), rel * max(jn, 1e-300) + 1e-13
