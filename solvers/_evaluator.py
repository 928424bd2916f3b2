"""Exact values and gradients of an objective and its budgets over a flat decision vector.

The local routes over C (:mod:`solvers._local`), the CasADi callbacks over C
(:mod:`solvers.casadi.over_c`) and the branch-and-bound scan (:mod:`solvers.bnb.maxima`) all see the
problem through one :class:`Evaluator`: the entries of C (or a parameterisation's ``theta``), one
real Schur factorisation of ``R = T + V C`` per point (cached for the last point), and ``None``
outside the stable region.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from pictl import Budget, LinearLoop, LoopEvaluation, Objective, Parameterization, PictlError

__all__ = ["Evaluator"]

Array = NDArray[np.float64]


class Evaluator:
    """Exact values and gradients over a flat decision vector, with one Schur factorisation per point.

    Parameters
    ----------
    loop : pictl.LinearLoop
    objective : pictl.Objective
        To maximise.
    constraints : sequence of pictl.Budget
    parameterization : pictl.Parameterization, optional
        ``C = parameterization.matrix(x)``; else ``x`` is ``C.ravel()``.

    Notes
    -----
    :meth:`at` caches the last point: asking for the objective and the budget terms at the
    same ``x`` (as SLSQP and IPOPT do) costs one forward Lyapunov solve; each gradient one
    adjoint solve on the same factorisation.
    """

    def __init__(
        self,
        loop: LinearLoop,
        objective: Objective,
        constraints: Sequence[Budget] = (),
        parameterization: Parameterization | None = None,
    ) -> None:
        self.loop = loop
        self.objective = objective
        self.constraints = tuple(constraints)
        self.par = parameterization
        self.count = 0
        self._x: Array | None = None
        self._ev: LoopEvaluation | None = None
        self._err: Exception | None = None

    @property
    def size(self) -> int:
        """Number of decision variables (``m n``, or the parameter count)."""
        if self.par is None:
            return self.loop.m * self.loop.n
        return len(self.par.names)

    def matrix(self, x: Array) -> Array:
        """The controller at ``x``."""
        if self.par is None:
            return np.asarray(x, dtype=float).reshape(self.loop.m, self.loop.n)
        return self.par.matrix(x)

    def forget(self) -> None:
        """Drop the cached point, so that the next call solves (and warns) afresh."""
        self._x, self._ev, self._err = None, None, None

    def seed(self, x: Array, ev: LoopEvaluation) -> None:
        """Cache ``ev`` as the loop at ``x`` (an evaluation a route over C already made there).

        Parameters
        ----------
        x : ndarray
            The decision vector.
        ev : pictl.LoopEvaluation
            The loop at ``matrix(x)``; ignored (the cache is dropped instead) when it is not.
        """
        if ev.is_at(self.loop, self.matrix(x)):
            self._x, self._ev, self._err = np.array(x, dtype=float), ev, None
        else:
            self.forget()

    def _holds(self, x: Array) -> bool:
        return self._x is not None and self._x.shape == x.shape and bool(np.array_equal(self._x, x))

    def cached(self, x: Array) -> LoopEvaluation | None:
        """The cached evaluation when it is at ``x``, else None (nothing is solved)."""
        x = np.asarray(x, dtype=float)
        return self._ev if self._holds(x) else None

    def at(self, x: Array) -> LoopEvaluation | None:
        """The loop evaluated at ``x`` (None outside the stable region or on a numerical failure)."""
        x = np.asarray(x, dtype=float)
        if self._holds(x):
            return self._ev
        self._x = x.copy()
        try:
            ev = LoopEvaluation(self.loop, self.matrix(x))
            _ = ev.logdet_Sigma  # forces the forward solve and the Cholesky factor
            self._ev, self._err = ev, None
        except (PictlError, np.linalg.LinAlgError, ValueError, FloatingPointError) as exc:
            self._ev, self._err = None, exc
        return self._ev

    def _chain(self, g: Array) -> Array:
        if self.par is None:
            return g.ravel()
        assert self._x is not None  # set by at(), which every caller runs first
        J = self.par.jacobian(self._x)
        return np.einsum("pij,ij->p", J, g)

    def value_grad(self, x: Array, objective: Objective | None = None) -> tuple[float, Array] | None:
        """Value and gradient of ``objective`` (default: the problem's) at ``x``; None if unstable."""
        ev = self.at(x)
        if ev is None:
            return None
        obj = self.objective if objective is None else objective
        self.count += 1
        try:
            val, g = obj.value_and_gradient_on(ev)
        except (PictlError, np.linalg.LinAlgError, ValueError, FloatingPointError):
            return None
        if not (np.isfinite(val) and np.all(np.isfinite(g))):
            return None
        return float(val), self._chain(g)

    def value(self, x: Array, objective: Objective | None = None) -> float | None:
        """Value of ``objective`` (default: the problem's) at ``x``; None if unstable."""
        ev = self.at(x)
        if ev is None:
            return None
        obj = self.objective if objective is None else objective
        try:
            v = float(obj.evaluate(ev))
        except (PictlError, np.linalg.LinAlgError, ValueError, FloatingPointError):
            return None
        return v if np.isfinite(v) else None

    def budget_values(self, x: Array) -> Array | None:
        """``term_i(x)`` for every budget; None if unstable."""
        out = []
        for b in self.constraints:
            v = self.value(x, b.term)
            if v is None:
                return None
            out.append(v)
        return np.asarray(out)

    def violation(self, x: Array) -> float:
        """Largest relative budget violation at ``x`` (inf when unstable)."""
        if not self.constraints:
            return 0.0 if self.at(x) is not None else float("inf")
        vals = self.budget_values(x)
        if vals is None:
            return float("inf")
        lim = np.array([b.limit for b in self.constraints])
        excess = np.maximum(vals - lim, 0.0)
        # a zero limit (refused by the local routes, allowed by pictl.Budget): any excess is infinite, none is 0
        rel = np.divide(excess, lim, out=np.where(excess > 0.0, np.inf, 0.0), where=lim > 0.0)
        return float(np.max(rel))
