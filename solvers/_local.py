"""Local optima in controller space: the ``n m`` entries of C (or a parameterisation's parameters).

The lifted routes optimise over ``Sigma`` (``n(n+1)/2`` unknowns, cost ~ n^6); here the
decision variables are the entries of ``C`` and every objective is evaluated with pictl's
exact adjoint route (one real Schur factorisation of ``R = T + V C`` for the forward
Lyapunov equation, Eq. 13, and the adjoint one; O(n^3) per evaluation):

* no budget: scipy L-BFGS-B with tight tolerances;
* one budget ``term <= limit`` (:class:`pictl.Budget`) over C: Newton-CG on the penalised
  objective ``f - eta term`` with ``eta`` found by Newton's method on the budget
  (``method="penalty-newton"``, :mod:`solvers._budget_newton`);
* several budgets, or a parameterisation: an augmented Lagrangian whose inner problems are
  L-BFGS-B runs (``method="auglag"``) or SLSQP with the budgets' exact gradients
  (``method="slsqp"``, for small ``n m``).

Leaving the stable region (spectral radius of R >= 1, Eq. 13 has no solution) returns a
huge finite value to the line search, which then backtracks.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import scipy.optimize as so
from numpy.typing import ArrayLike, NDArray

from pictl import (
    AccuracyWarning,
    Budget,
    Combination,
    InvalidParameterError,
    LinearLoop,
    LoopEvaluation,
    Objective,
    Parameterization,
    PictlError,
    spectral_radius,
    stabilizing_controller,
)
from solvers._budget_newton import penalty_newton
from solvers._evaluator import Evaluator
from solvers._newton_cg import NewtonOutcome, newton_cg, preferred_method, stationarity_tol

__all__ = [
    "MAX_ITER",
    "CSpaceOutcome",
    "local_optimum",
    "random_stabilizing_starts",
]

Array = NDArray[np.float64]

#: Value handed to the line search outside the stable region (times ``1 + |f(start)|``).
BAD_VALUE = 1e10
#: Largest penalty parameter of the augmented Lagrangian (relative budgets ``term / limit - 1``).
RHO_MAX = 1e7
#: Largest number of decision variables for which ``auto`` uses SLSQP for several budgets (dense QP
#: subproblems); one budget over C is met through its multiplier (``penalty-newton``) at any size.
SLSQP_MAX_SIZE = 400
#: Default iteration limit of each L-BFGS-B run.
MAX_ITER = 20000
#: Restarts of L-BFGS-B with scaled variables after a line search that did not converge.
RESTARTS = 3
METHODS = ("auto", "lbfgs", "newton-cg", "lbfgs+newton-cg", "penalty-newton", "auglag", "slsqp")

#: ``lbfgs+newton-cg`` hands over from L-BFGS-B to Newton-CG at this gradient max-norm (measured:
#: ``PI(2) - 0.1 StatePower()`` at n = 100, m = 50 took 26 s with the switch anywhere in 1e-3..1e-2,
#: against 34 s for L-BFGS-B alone, which stopped at 7.9e-7).
SWITCH_GTOL = 1e-3


class _Run(NamedTuple):
    """What one method returns to :func:`local_optimum` before its end check."""

    x: Array
    iterations: int
    message: str
    ok: bool
    multipliers: tuple[float, ...]
    stalled: bool = False
    #: the loop at ``x`` as the method evaluated it, when that evaluation met pictl's accuracy
    #: target (the end check then reuses its factorisation instead of solving afresh)
    evaluation: LoopEvaluation | None = None


@dataclass(frozen=True)
class CSpaceOutcome:
    """Outcome of a local solve in controller space.

    Attributes
    ----------
    C : ndarray (m, n)
        The controller found (``parameterization.matrix(theta)`` when parameterised).
    theta : ndarray or None
        The parameters, when a parameterisation was given.
    value : float
        Exact pictl objective at ``C`` (recomputed, not the optimiser's number).
    iterations : int
        Optimiser iterations (summed over the augmented-Lagrangian rounds).
    evaluations : int
        Objective-and-gradient evaluations.
    converged : bool
        The optimiser reported convergence and every budget holds within ``feas_tol``.
    message : str
        Readable summary (the optimiser's own message included).
    seconds : float
        Wall time.
    grad_norm : float
        Max-norm of the gradient of the (Lagrangian of the) objective at the end.
    violation : float
        Largest relative budget violation ``max(0, term - limit) / limit`` (0 without budgets).
    multipliers : tuple of float
        Budget multipliers (augmented Lagrangian or SLSQP estimate), one per budget.
    stalled : bool
        Newton-CG stopped at the stability boundary (:data:`solvers._newton_cg.STALLED`): the
        optimum lies beyond what the route over C evaluates, polishing cannot help.
    evaluation : pictl.LoopEvaluation or None
        The loop at ``C`` (its Schur factorisation and stationary covariance), for a caller that
        goes on at this point (:func:`solvers.convex.certificate.certify` reuses it;
        :func:`solvers.convex.local_dual.certified_optimum` drops it once used). Not pickled or
        copied (None after unpickling, ``copy.copy`` and ``copy.deepcopy``).
    """

    C: Array
    theta: Array | None
    value: float
    iterations: int
    evaluations: int
    converged: bool
    message: str
    seconds: float
    grad_norm: float = float("nan")
    violation: float = 0.0
    multipliers: tuple[float, ...] = ()
    stalled: bool = False
    evaluation: LoopEvaluation | None = field(default=None, repr=False, compare=False)

    def __getstate__(self) -> dict[str, Any]:
        """Pickled without :attr:`evaluation`, a cache of the factorisation (large; LAPACK handles do not pickle)."""
        return {**self.__dict__, "evaluation": None}


def random_stabilizing_starts(
    loop: LinearLoop, count: int, *, seed: int, scale: float = 1.0, C0: ArrayLike | None = None
) -> list[Array]:
    """Random controllers with a stable closed loop, around a stabilising ``C0``.

    Each start is ``C0 + t E`` with ``E`` Gaussian (entries of size ``scale / sqrt(n)``) and
    ``t`` halved from 1 until ``T + V (C0 + t E)`` has spectral radius < 0.999.

    Parameters
    ----------
    loop : pictl.LinearLoop
    count : int
        Number of starts.
    seed : int
        Seed of ``numpy.random.default_rng``.
    scale : float
        Size of the perturbation.
    C0 : array_like, optional
        Centre (default :func:`pictl.stabilizing_controller`).

    Returns
    -------
    list of ndarray (m, n)

    Raises
    ------
    InvalidParameterError
        The loop is not stabilisable.
    """
    centre = stabilizing_controller(loop) if C0 is None else np.asarray(C0, dtype=float)
    if centre is None:
        raise InvalidParameterError("loop: no controller makes T + V C stable (not stabilisable)")
    rng = np.random.default_rng(seed)
    n = loop.n
    out = []
    for _ in range(count):
        E = rng.standard_normal(centre.shape) * scale / np.sqrt(n)
        t = 1.0
        C = centre + E
        while float(spectral_radius(loop.T + loop.V @ C)) >= 0.999 and t > 1e-6:
            t *= 0.5
            C = centre + t * E
        out.append(C)
    return out


def _start(loop: LinearLoop, ev: Evaluator, C0: ArrayLike | None, theta0: ArrayLike | None) -> Array:
    if ev.par is not None:
        if theta0 is None:
            raise InvalidParameterError("theta0: a parameterised solve needs its starting parameters")
        return ev.par.check_params(theta0).astype(float)
    if C0 is None:
        C = stabilizing_controller(loop)
        if C is None:
            raise InvalidParameterError("loop: no controller makes T + V C stable (not stabilisable)")
    else:
        C = loop.check_controller(C0)
    return np.array(C, dtype=float).ravel()


def _lbfgs(
    fun: Callable[[Array], tuple[float, Array]], x0: Array, gtol: float, ftol: float, max_iter: int, maxcor: int
) -> so.OptimizeResult:
    """L-BFGS-B, restarted with scaled variables after a line search that did not converge.

    L-BFGS-B's first trial step has unit length; where that leaves the stable region (the
    barrier value has no useful slope there) or lands on a steep penalty, the line search ends
    ABNORMAL at the start. Each restart minimises ``y -> fun(x + s y)`` from ``y = 0`` (a first
    step of length ``s``, the gradient test scaled alike), s = 1e-1, 1e-2, 1e-3, from where the
    previous run stopped; the result is in the original variables, iterations summed.
    """
    def run(f: Callable[[Array], tuple[float, Array]], z0: Array, g: float) -> so.OptimizeResult:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return so.minimize(
                f, z0, jac=True, method="L-BFGS-B",
                options={"maxiter": max_iter, "maxfun": 4 * max_iter, "gtol": g, "ftol": ftol, "maxcor": maxcor},
            )

    res = run(fun, x0, gtol)
    nit, msg = int(res.nit), str(res.message)
    for k in range(1, RESTARTS + 1):
        # only a failed line search restarts (status 2), not an iteration limit (status 1)
        if res.success or res.status != 2 or float(np.max(np.abs(res.jac), initial=0.0)) <= gtol:
            break
        s, xs, f_end = 10.0**-k, np.array(res.x, dtype=float), float(res.fun)
        new = run(_scaled(fun, xs, s), np.zeros_like(xs), s * gtol)
        nit += int(new.nit)
        msg += f"; restart {k} (variables scaled by {s:g}): {new.message}"
        if float(new.fun) <= f_end:
            res = so.OptimizeResult(x=xs + s * new.x, fun=new.fun, jac=new.jac / s, success=new.success,
                                    status=new.status)
        else:
            res = so.OptimizeResult(x=xs, fun=f_end, jac=res.jac, success=False, status=2)
    res.nit, res.message = nit, msg
    return res


def _scaled(fun: Callable[[Array], tuple[float, Array]], xs: Array, s: float) -> Callable[[Array], tuple[float, Array]]:
    """``y -> fun(xs + s y)`` with its gradient."""
    def scaled(y: Array) -> tuple[float, Array]:
        f, g = fun(xs + s * y)
        return f, s * g

    return scaled


def local_optimum(
    loop: LinearLoop,
    objective: Objective,
    constraints: Sequence[Budget] = (),
    *,
    C0: ArrayLike | None = None,
    parameterization: Parameterization | None = None,
    theta0: ArrayLike | None = None,
    method: str = "auto",
    gtol: float = 1e-9,
    ftol: float = 1e-15,
    max_iter: int = MAX_ITER,
    maxcor: int = 20,
    feas_tol: float = 1e-9,
    multipliers: Sequence[float] | None = None,
) -> CSpaceOutcome:
    """Maximise ``objective`` over controllers C locally, subject to budgets.

    Parameters
    ----------
    loop : pictl.LinearLoop
    objective : pictl.Objective
        Any pictl objective (PI of any tau, StatePower, MotorPower, WeightDecay, combinations).
    constraints : sequence of pictl.Budget
        ``term <= limit``.
    C0 : array_like (m, n), optional
        Start; default :func:`pictl.stabilizing_controller` (C = 0 when T is stable).
    parameterization : pictl.Parameterization, optional
        Optimise over ``theta`` with ``C = parameterization.matrix(theta)``; needs ``theta0``.
    theta0 : array_like, optional
        Start of a parameterised solve.
    method : {"auto", "lbfgs", "newton-cg", "lbfgs+newton-cg", "penalty-newton", "auglag", "slsqp"}
        ``lbfgs``: no budgets. ``newton-cg``: no budgets, over C: trust-region Newton-CG on exact
        Hessian-vector products (:mod:`solvers._newton_cg`). ``lbfgs+newton-cg``: no budgets, over
        C: L-BFGS-B until the gradient's max-norm is ``SWITCH_GTOL``, then Newton-CG (its
        quadratic convergence where the objective is concave, without its long steps through a
        non-concave region far from the optimum). ``penalty-newton``: one budget with a positive
        limit, over C: Newton-CG on ``f - eta term``, ``eta`` by Newton on the budget
        (:func:`solvers._budget_newton.penalty_newton`). ``auglag``: augmented Lagrangian
        with L-BFGS-B inner solves.
        ``slsqp``: SQP with the budgets' exact gradients. ``auto``: ``lbfgs`` without budgets;
        ``penalty-newton`` for one budget with a positive limit over C (n = 100, m = 10: 5.7 s
        where the augmented Lagrangian took 35 s; n = 40, m = 4 under a motor budget: 0.27 s where
        SLSQP's end points broke the budget by about 1e-9 and the certified route polished for
        10 s); several budgets: ``slsqp`` up to ``SLSQP_MAX_SIZE`` variables (measured: n = 50,
        m = 2 in 0.7 s where the augmented Lagrangian takes 10 s), ``auglag`` above.
    gtol, ftol : float
        L-BFGS-B tolerances (projected-gradient max-norm; relative decrease).
    max_iter : int
        Iteration limit per inner solve.
    maxcor : int
        L-BFGS memory.
    feas_tol : float
        Relative budget violation accepted as feasible.
    multipliers : sequence of float, optional
        Initial budget multipliers (a warm start from a related problem).

    Returns
    -------
    CSpaceOutcome

    Raises
    ------
    InvalidParameterError
        Unknown ``method``, missing ``theta0``, a budget with limit 0, or a loop that cannot be stabilised.
    """
    t0 = time.perf_counter()
    cons = tuple(constraints)
    if method not in METHODS:
        raise InvalidParameterError(f"method must be one of {list(METHODS)}, got {method!r:.40}")
    if method in ("lbfgs", "newton-cg", "lbfgs+newton-cg") and cons:
        raise InvalidParameterError(f"method {method!r} takes no budgets: use 'penalty-newton', 'auglag' or 'slsqp'")
    if any(c.limit <= 0.0 for c in cons):
        raise InvalidParameterError(
            "constraints: a budget with limit 0 holds its term at its floor (a degenerate KKT point the local "
            f"routes cannot meet); solvers.maximize solves such budgets directly, got {list(cons)!r:.80}")
    if method == "penalty-newton" and len(cons) != 1:  # a zero limit is refused above
        raise InvalidParameterError("method 'penalty-newton' takes exactly one budget with a positive limit, "
                                    f"got {list(cons)!r:.80}")
    if method in ("newton-cg", "lbfgs+newton-cg", "penalty-newton") and parameterization is not None:
        raise InvalidParameterError(f"method {method!r} optimises over the entries of C: drop parameterization")
    ev = Evaluator(loop, objective, cons, parameterization)
    x0 = _start(loop, ev, C0, theta0)
    if ev.at(x0) is None:
        raise InvalidParameterError(f"C0: the start does not give a stable loop ({ev._err})")
    if method == "auto" and cons:
        if len(cons) == 1 and parameterization is None:
            method = "penalty-newton"
        else:
            method = "slsqp" if ev.size <= SLSQP_MAX_SIZE else "auglag"
    if method == "slsqp":
        run = _solve_slsqp(ev, x0, gtol, max_iter)
    elif method == "newton-cg":
        run = _solve_newton(ev, x0, gtol, max_iter)
    elif method == "lbfgs+newton-cg":
        run = _solve_hybrid(ev, x0, gtol, ftol, max_iter, maxcor)
    elif method == "penalty-newton":
        run = _solve_penalty(ev, x0, gtol, ftol, max_iter, maxcor, multipliers)
    elif cons:
        run = _solve_auglag(ev, x0, gtol, ftol, max_iter, maxcor, feas_tol, multipliers)
    else:
        run = _solve_free(ev, x0, gtol, ftol, max_iter, maxcor)
    x, iters, msg, ok, mult = run.x, run.iterations, run.message, run.ok, run.multipliers
    # the end point's check: an accuracy warning here (an end point at the stability boundary) goes
    # into the message, which is what the caller reads (the route may still be superseded by another)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", AccuracyWarning)
        if run.evaluation is not None:  # checked when it was made: its factorisation serves
            ev.seed(x, run.evaluation)
        else:  # the forward solve at the end point too, not only the adjoint one
            ev.forget()
        vg = ev.value_grad(x)
        if vg is None:  # pragma: no cover - every method returns a stable point
            raise PictlError("the controller-space solve ended outside the stable region")
        lag = objective - Combination(tuple((mu, b.term) for mu, b in zip(mult, cons, strict=True))) if cons else None
        g = ev.value_grad(x, lag)[1] if lag is not None else vg[1]  # type: ignore[index]
    inexact = [w for w in caught if issubclass(w.category, AccuracyWarning)]
    for w in caught:
        if not issubclass(w.category, AccuracyWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if inexact:
        msg += f"; at the end point {inexact[0].message}"
    viol = ev.violation(x)
    gmax = float(np.max(np.abs(g))) if g.size else 0.0
    # first-order tolerance: L-BFGS-B's (x10); with budgets the augmented Lagrangian's KKT test
    kkt_tol = stationarity_tol(gtol, vg[0], bool(cons))
    stationary = gmax <= kkt_tol
    if cons:  # complementary slackness: a budget with a positive multiplier must be active
        vals = ev.budget_values(x)
        # a slack within feas_tol of the limit is as good as active (a violation that small passes too)
        slack = 0.0 if vals is None else float(sum(
            max(0.0, u) * max(0.0, b.limit * (1.0 - feas_tol) - v) for u, b, v in zip(mult, cons, vals, strict=True)))
        if slack > kkt_tol:
            stationary = False
            msg += (f"; complementary slackness not met: multipliers times slacks {slack:.3g} "
                    f"(tolerance {kkt_tol:.1e})")
    if not ok and stationary:
        ok = True  # e.g. L-BFGS-B's ABNORMAL line-search exit at a point that is stationary to tolerance
        msg += f" (accepted: gradient max-norm {gmax:.2e})"
    elif not stationary:  # a local optimum is claimed only where the first-order conditions hold
        ok = False
        if gmax > kkt_tol:
            msg += f"; first-order conditions not met: gradient max-norm {gmax:.3g}"
    ok = ok and viol <= feas_tol
    if viol > feas_tol:
        msg += f"; budget violated by {viol:.3g} (relative)"
    C = ev.matrix(x)
    return CSpaceOutcome(
        C=np.array(C), theta=None if parameterization is None else np.array(x), value=vg[0],
        iterations=iters, evaluations=ev.count, converged=bool(ok), message=msg,
        seconds=time.perf_counter() - t0, grad_norm=gmax,
        violation=viol, multipliers=tuple(float(u) for u in mult), stalled=run.stalled,
        evaluation=ev.at(x),
    )


def _negated(ev: Evaluator, objective: Objective, bad: float) -> Callable[[Array], tuple[float, Array]]:
    def fun(x: Array) -> tuple[float, Array]:
        r = ev.value_grad(x, objective)
        if r is None:
            return bad, np.zeros_like(x)
        return -r[0], -r[1]

    return fun


def _solve_free(
    ev: Evaluator, x0: Array, gtol: float, ftol: float, max_iter: int, maxcor: int
) -> _Run:
    f0 = ev.value(x0)
    bad = BAD_VALUE * (1.0 + abs(f0 if f0 is not None else 0.0))
    res = _lbfgs(_negated(ev, ev.objective, bad), x0, gtol, ftol, max_iter, maxcor)
    x = res.x if ev.at(res.x) is not None else x0
    return _Run(x, int(res.nit), f"L-BFGS-B: {res.message}", bool(res.success), ())


def _solve_newton(
    ev: Evaluator, x0: Array, gtol: float, max_iter: int
) -> _Run:
    out = newton_cg(ev.loop, ev.objective, ev.matrix(x0), gtol=gtol, max_iter=min(max_iter, 1000),
                    start=ev.cached(x0))  # made by the start check; never a new solve here
    ev.count += out.evaluations + 1
    return _Run(out.C.ravel(), out.iterations, out.message, out.converged, (), out.stalled, out.evaluation)


def _solve_hybrid(
    ev: Evaluator, x0: Array, gtol: float, ftol: float, max_iter: int, maxcor: int
) -> _Run:
    """L-BFGS-B to ``max(gtol, SWITCH_GTOL)``, then Newton-CG to ``gtol`` (the better end point is kept)."""
    first = _solve_free(ev, x0, max(gtol, SWITCH_GTOL), ftol, max_iter, maxcor)
    if gtol >= SWITCH_GTOL:
        return first
    second = _solve_newton(ev, first.x, gtol, max_iter)
    v1, v2 = ev.value(first.x), ev.value(second.x)
    if v2 is None or (v1 is not None and v2 < v1):  # pragma: no cover - Newton-CG accepts only increases
        return first._replace(message=f"{first.message}; then {second.message} (not kept)")
    return second._replace(iterations=first.iterations + second.iterations,
                           message=f"{first.message} (to {SWITCH_GTOL:g}); then {second.message}")


def _solve_penalty(
    ev: Evaluator, x0: Array, gtol: float, ftol: float, max_iter: int, maxcor: int,
    multipliers: Sequence[float] | None,
) -> _Run:
    """One budget by Newton on its multiplier; each penalised problem by Newton-CG (the first one of a
    multi-step PI after L-BFGS-B to ``SWITCH_GTOL``, as :func:`_solve_hybrid` does)."""
    presolve = preferred_method(ev.objective) == "lbfgs+newton-cg"
    lbfgs_iters = 0

    def inner(objective: Objective, C: Array, g: float) -> NewtonOutcome:
        nonlocal presolve, lbfgs_iters
        if presolve and g < SWITCH_GTOL:
            presolve = False
            sub = Evaluator(ev.loop, objective)
            pre = _solve_free(sub, C.ravel(), SWITCH_GTOL, ftol, max_iter, maxcor)
            lbfgs_iters += pre.iterations
            ev.count += sub.count
            C = sub.matrix(pre.x)
        return newton_cg(ev.loop, objective, C, gtol=g, max_iter=min(max_iter, 1000))

    eta0 = float(multipliers[0]) if multipliers is not None and len(multipliers) == 1 else None
    out = penalty_newton(ev.loop, ev.objective, ev.constraints[0], ev.matrix(x0), inner, gtol=gtol, eta0=eta0)
    ev.count += out.evaluations + out.solves
    return _Run(out.C.ravel(), out.iterations + lbfgs_iters, f"Newton on the budget's multiplier: {out.message}",
                out.converged, (out.eta,), out.stalled)


def _solve_auglag(
    ev: Evaluator, x0: Array, gtol: float, ftol: float, max_iter: int, maxcor: int,
    feas_tol: float, multipliers: Sequence[float] | None,
) -> _Run:
    """Augmented Lagrangian (Powell-Hestenes-Rockafellar) for ``term_i <= limit_i``, L-BFGS-B inside.

    Each inner problem maximises ``f - sum_i psi(g_i, y_i, rho)`` with ``g_i = term_i / limit_i - 1``
    and ``psi = (rho/2) max(0, g + y/rho)^2 - y^2/(2 rho)``; its gradient is that of the pictl
    combination ``f - sum_i max(0, y_i + rho g_i) / limit_i * term_i`` at the point.
    """
    cons = ev.constraints
    lim = np.array([b.limit for b in cons])
    y = np.zeros(len(cons)) if multipliers is None else np.asarray(multipliers, float) * lim
    rho = 10.0
    f0 = ev.value(x0)
    bad = BAD_VALUE * (1.0 + abs(f0 if f0 is not None else 0.0))
    x = x0
    iters = 0
    msg = ""
    prev_viol = np.inf
    inner_ok = False
    kkt_tol = 1e-6 * (1.0 + abs(f0 if f0 is not None else 0.0))
    for _ in range(40):
        def fun(z: Array, y: Array = y, rho: float = rho) -> tuple[float, Array]:
            e = ev.at(z)
            vals = ev.budget_values(z) if e is not None else None
            if vals is None:
                return bad, np.zeros_like(z)
            gv = vals / lim - 1.0
            c = np.maximum(0.0, y + rho * gv)
            obj = ev.objective - Combination(tuple((ci / li, b.term) for ci, li, b in zip(c, lim, cons, strict=True)))
            r = ev.value_grad(z, obj) if np.any(c > 0) else ev.value_grad(z)
            if r is None:
                return bad, np.zeros_like(z)
            fval = ev.value(z)
            assert fval is not None
            psi = float(np.sum(c**2 - y**2) / (2.0 * rho))
            return -(fval - psi), -r[1]

        res = _lbfgs(fun, x, gtol, ftol, max_iter, maxcor)
        iters += int(res.nit)
        inner_ok = bool(res.success)
        if ev.at(res.x) is not None:
            x = res.x
        vals = ev.budget_values(x)
        if vals is None:  # pragma: no cover - x is stable
            break
        gv = vals / lim - 1.0
        y = np.maximum(0.0, y + rho * gv)
        viol = float(np.max(np.maximum(gv, 0.0)))
        # complementarity: an inactive budget must have a zero multiplier
        comp = float(np.max(np.abs(np.minimum(-gv, y))))
        msg = f"augmented Lagrangian: {iters} L-BFGS-B iterations, violation {viol:.2e}, rho {rho:g}"
        if viol <= feas_tol and comp <= max(feas_tol, 1e-9) and (inner_ok or _kkt(ev, x, y / lim) <= kkt_tol):
            return _Run(x, iters, msg, True, tuple(y / lim))
        if viol > 0.25 * prev_viol and rho < RHO_MAX:
            rho *= 10.0
        prev_viol = viol
    return _Run(x, iters, msg + " (did not converge)", False, tuple(y / lim))


def _kkt(ev: Evaluator, x: Array, mu: Array) -> float:
    """Max-norm of the gradient of the Lagrangian ``f - sum mu_i term_i`` at ``x``."""
    lag = ev.objective - Combination(tuple((float(u), b.term) for u, b in zip(mu, ev.constraints, strict=True)))
    r = ev.value_grad(x, lag)
    return float("inf") if r is None else float(np.max(np.abs(r[1])))


def _solve_slsqp(
    ev: Evaluator, x0: Array, gtol: float, max_iter: int
) -> _Run:
    cons = ev.constraints
    f0 = ev.value(x0)
    bad = BAD_VALUE * (1.0 + abs(f0 if f0 is not None else 0.0))
    fun = _negated(ev, ev.objective, bad)

    def cfun(x: Array) -> Array:
        vals = ev.budget_values(x)
        if vals is None:
            return -np.ones(len(cons))
        return np.array([1.0 - v / b.limit for v, b in zip(vals, cons, strict=True)])

    def cjac(x: Array) -> Array:
        rows = []
        for b in cons:
            r = ev.value_grad(x, b.term)
            rows.append(np.zeros(x.size) if r is None else -r[1] / b.limit)
        return np.array(rows)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = so.minimize(fun, x0, jac=True, method="SLSQP",
                          constraints=[{"type": "ineq", "fun": cfun, "jac": cjac}],
                          options={"maxiter": max_iter, "ftol": max(gtol, 1e-15) ** 1.5})
    x = res.x if ev.at(res.x) is not None else x0
    mult = getattr(res, "multipliers", None)
    mu: tuple[float, ...] = tuple(0.0 for _ in cons)
    if mult is not None:
        mult = mult.get("ineq", []) if isinstance(mult, dict) else mult
        mu = tuple(float(u) / b.limit for u, b in zip(np.atleast_1d(mult), cons, strict=False))
    return _Run(x, int(res.nit), f"SLSQP: {res.message}", bool(res.success), mu)
