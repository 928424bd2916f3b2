"""The certified route at scale: a local optimum over C, certified by the Lagrange dual.

For one-step PI with state- and motor-power terms and budgets, the lifted programs (Newton on the
covariance, or cvxpy) grow like ``q^3`` with ``q = (n - r)(n - r + 1) / 2`` equality rows
(``r = rank V``), while a local solve over the ``n m`` entries of C with pictl's exact adjoint
gradient costs ``O(n^3)`` per step. :func:`certified_optimum` runs the local solve and
:func:`solvers.convex.certificate.certify` in rounds; :func:`solve_cspace_route` returns a :class:`solvers.Result`
with ``route == "cspace+dual"``: status ``optimal`` only with a finite dual bound within
``verify_tol`` of the exact value (``docs/math.md``, Sec 7; motor power: the lifted
relaxation's dual, Sec 7a).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl import Budget, LinearLoop, Objective, PictlError, spectral_radius
from solvers._local import MAX_ITER, CSpaceOutcome, local_optimum
from solvers._newton_cg import preferred_method
from solvers._result import FEAS_TOL, Result, Status, gap_status, tolerance
from solvers.convex.certificate import Certificate, certify
from solvers.convex.duals import lifted_certificate
from solvers.convex.options import ConvexOptions
from solvers.convex.outcome import result
from solvers.convex.problem import ConvexSpec, analyse
from solvers.convex.routes import lifted_rows

__all__ = ["ROUTE", "CertifiedOutcome", "WarmStart", "certified_optimum", "solve_cspace_route"]

Array = NDArray[np.float64]

ROUTE = "cspace+dual"

def solve_cspace_route(
    loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], opts: ConvexOptions, t0: float
) -> tuple[Result, CertifiedOutcome]:
    """Run the certified controller-space route; the caller decides on a fallback from the status."""
    out = certified_optimum(loop, objective, constraints, C0=opts.initial, verify_tol=opts.verify_tol,
                            verbose=opts.verbose, max_iter=opts.max_iter)
    stats: dict[str, Any] = {
        "formulation": "controller space + Lagrange dual certificate",
        "gap": out.gap,
        "rounds": out.rounds,
        "timings": out.timings,
        "null_dim": None if out.certificate is None else out.certificate.null_dim,
        "lifted_rows": lifted_rows(loop),
    }
    iterations = None if out.local is None else out.local.iterations
    res = result(out.status, f"{ROUTE}: {out.message}", loop, out.C, out.value, out.bound, iterations, t0, stats, ROUTE)
    return res, out


# -- local solve + certificate -------------------------------------------------------------------------


@dataclass(frozen=True)
class WarmStart:
    """What a solve hands to the next, related one (budget sweep, new T, V, D).

    Attributes
    ----------
    C : ndarray (m, n)
        The previous optimum (used as the start when it stabilises the new loop).
    multipliers : tuple of float
        The previous budget multipliers (the start of the multiplier route or the augmented Lagrangian).
    """

    C: Array
    multipliers: tuple[float, ...] = ()


@dataclass(frozen=True)
class CertifiedOutcome:
    """Local optimum in controller space and its dual certificate.

    Attributes
    ----------
    status : solvers.Status
        :func:`solvers._result.gap_status` of the value, the bound and the budget violation:
        ``OPTIMAL`` only with a valid bound within ``verify_tol * max(1, |bound|)`` of the exact
        value at a feasible C; ``LOCAL_OPTIMUM`` when the local solve worked but the gap did not
        close (or the problem is outside the certificate's reach); ``UNBOUNDED``; ``FAILED``.
    message : str
    C : ndarray or None
    value : float or None
        Exact pictl objective at C.
    bound : float or None
        Best certified upper bound (weak duality), None when none was found.
    gap : float or None
        ``bound - value``.
    local : CSpaceOutcome or None
        The last local solve.
    certificate : Certificate or None
        The certificate giving ``bound``.
    rounds : int
        Local solve + certify rounds (1 = no polish was needed).
    seconds : float
    timings : dict
        ``{"local": s, "certify": s}`` summed over rounds.
    """

    status: Status
    message: str
    C: Array | None = None
    value: float | None = None
    bound: float | None = None
    gap: float | None = None
    local: CSpaceOutcome | None = None
    certificate: Certificate | None = None
    rounds: int = 0
    seconds: float = 0.0
    timings: dict[str, float] | None = None

    @property
    def warm(self) -> WarmStart | None:
        """The warm start for a related problem (None without a controller)."""
        if self.C is None:
            return None
        return WarmStart(self.C, self.local.multipliers if self.local is not None else ())


def certified_optimum(
    loop: LinearLoop,
    objective: Objective,
    constraints: tuple[Budget, ...] | list[Budget] = (),
    *,
    C0: ArrayLike | None = None,
    verify_tol: float = 1e-6,
    warm: WarmStart | None = None,
    gtol: float = 1e-6,
    max_rounds: int = 3,
    verbose: bool = False,
    max_iter: int | None = None,
    budget_method: str = "auto",
) -> CertifiedOutcome:
    """Global optimum by a local solve over C plus the Lagrange dual certificate.

    1. :func:`solvers._local.local_optimum` from ``C0`` (else ``warm.C`` when it stabilises
       this loop, else :func:`pictl.stabilizing_controller`) with ``gtol``: trust-region
       Newton-CG on exact Hessian-vector products without budgets (one-step PI:
       :func:`solvers._newton_cg.preferred_method`), with one budget Newton on its multiplier
       (:mod:`solvers._budget_newton`), else the augmented Lagrangian or SLSQP;
    2. :func:`certify` at the result;
    3. if the gap exceeds ``verify_tol * max(1, |bound|)``: polish (the local solve again from
       its end point with a 100x tighter ``gtol`` and the dual refined by more Newton steps)
       and certify again, up to ``max_rounds`` rounds.

    Parameters
    ----------
    loop : pictl.LinearLoop
    objective : pictl.Objective
        ``w PI() - lam StatePower()`` (tau = 1, ``w > 0``, ``lam >= 0``) can be certified; any
        other objective gets the local solve only (status ``LOCAL_OPTIMUM``, no bound).
    constraints : sequence of pictl.Budget
        A ``StatePower() <= P`` budget is certified with its multiplier.
    C0 : array_like, optional
    verify_tol : float
    warm : WarmStart, optional
        From :attr:`CertifiedOutcome.warm` of a related solve.
    gtol : float
        First-round L-BFGS-B tolerance.
    max_rounds : int
    verbose : bool
        Print one line per round (local solve, gap, null-space dimension of the certificate).
    max_iter : int, optional
        L-BFGS-B iteration limit of each local solve (default that of :func:`solvers._local.local_optimum`).
    budget_method : {"auto", "penalty-newton", "auglag", "slsqp"}
        The local method with budgets (:func:`solvers._local.local_optimum`; ``auto``: Newton on
        the multiplier of one budget; several: SLSQP on small problems, else the augmented Lagrangian).

    Returns
    -------
    CertifiedOutcome
    """
    t0 = time.perf_counter()
    cons = tuple(constraints)
    spec = analyse(loop, objective, cons)
    timings = {"local": 0.0, "certify": 0.0}
    why_not: str | None = None
    if spec.reason is not None:
        why_not = spec.reason
    elif spec.motor:
        pass  # the lifted relaxation's dual at the local optimum (solvers.convex.duals)
    elif not spec.w > 0:
        why_not = "the certificate needs a positive weight on PI()"
    elif spec.unbounded:
        return CertifiedOutcome(Status.UNBOUNDED, "PI without a state-power penalty or budget is unbounded "
                                "(rho(R) -> 1 drives log det Sigma to infinity)", seconds=time.perf_counter() - t0)
    start = C0
    if (start is None and warm is not None and warm.C.shape == (loop.m, loop.n)
            and float(spectral_radius(loop.T + loop.V @ warm.C)) < 1.0):
        start = warm.C
    mult = warm.multipliers if warm is not None and len(warm.multipliers) == len(cons) else None
    best_cert: Certificate | None = None
    local: CSpaceOutcome | None = None
    rounds = 0
    g = gtol
    x_start = start
    try:
        for rounds in range(1, max_rounds + 1):
            t1 = time.perf_counter()
            local = local_optimum(loop, objective, cons, C0=x_start, gtol=g, ftol=min(1e-12, g * 1e-6),
                                  multipliers=mult, max_iter=MAX_ITER if max_iter is None else max_iter,
                                  method=preferred_method(objective) if not cons else budget_method)
            timings["local"] += time.perf_counter() - t1
            if why_not is not None:
                break
            t1 = time.perf_counter()
            if spec.motor:
                cert = _lifted(loop, spec, cons, local)
                if spec.mu == 0 and spec.w > 0:  # dropping the motor budget only raises the optimum: Sec 7 bounds it
                    alt = certify(loop, local.C, w=spec.w, lam=spec.lam, budget=spec.state_budget,
                                  refine_steps=8 * rounds, evaluation=local.evaluation)
                    cert = alt if alt.valid and (not cert.valid or alt.bound < cert.bound) else cert
            else:
                cert = certify(loop, local.C, w=spec.w, lam=spec.lam, budget=spec.state_budget,
                               refine_steps=8 * rounds, evaluation=local.evaluation)
                if not (cert.valid and cert.gap <= tolerance(cert.bound, verify_tol)):
                    alt = _lifted(loop, spec, cons, local)
                    cert = alt if alt.valid and (not cert.valid or alt.bound < cert.bound) else cert
            timings["certify"] += time.perf_counter() - t1
            if cert.valid and (best_cert is None or cert.bound < best_cert.bound):
                best_cert = cert
            bound_now = None if best_cert is None else best_cert.bound
            tol_abs = tolerance(local.value if bound_now is None else bound_now, verify_tol)
            if verbose:
                gap_now = "no bound" if best_cert is None else f"gap {best_cert.bound - local.value:.3e}"
                print(f"cspace+dual round {rounds}: {local.message.split(':')[0]} {local.iterations} iterations, value "
                      f"{local.value:.12g}, {gap_now} (tolerance {tol_abs:.1e}), null-space dimension "
                      f"{cert.null_dim}", flush=True)
            if gap_status(local.value, bound_now, local.violation, verify_tol) is Status.OPTIMAL:
                break
            if local.stalled:
                break  # polishing cannot help: the optimum is beyond what the local route evaluates
            x_start, mult, g = local.C, local.multipliers or None, g * 1e-2
    except PictlError as exc:
        return CertifiedOutcome(Status.FAILED, f"local solve failed: {exc}", seconds=time.perf_counter() - t0,
                                timings=timings)
    if local is None:  # pragma: no cover - max_rounds >= 1 runs the loop at least once
        return CertifiedOutcome(Status.FAILED, "no local solve ran", seconds=time.perf_counter() - t0)
    local = replace(local, evaluation=None)  # the certificate has used it; an outcome kept in a sweep stays small
    secs = time.perf_counter() - t0
    if why_not is not None:
        ok = local.converged and local.violation <= verify_tol
        return CertifiedOutcome(Status.LOCAL_OPTIMUM if ok else Status.FAILED,
                                f"local optimum only, not certified: {why_not}; {local.message}", C=local.C,
                                value=local.value, local=local, rounds=rounds, seconds=secs, timings=timings)
    bound = None if best_cert is None else best_cert.bound
    gap = None if bound is None else bound - local.value
    status = gap_status(local.value, bound, local.violation, verify_tol)
    tol_abs = float("nan") if bound is None else tolerance(bound, verify_tol)
    if status is Status.OPTIMAL:
        msg = (f"certified: dual bound within {gap:.2e} of the exact value (tolerance {tol_abs:.2e}); "
               f"{rounds} round(s); {local.message}")
    else:  # a controller that breaks a budget is no optimum of the problem posed
        if status is Status.LOCAL_OPTIMUM and not local.converged:
            status = Status.FAILED  # no first-order condition checked: an unmoved start is no optimum
        why = ("no dual feasible point" if gap is None else f"gap {gap:.2e}, tolerance {tol_abs:.2e}") + (
            "" if local.violation <= FEAS_TOL else f", budget violated by {local.violation:.2e}")
        msg = f"not certified after {rounds} round(s) ({why}); {local.message}"
    return CertifiedOutcome(status, msg, C=local.C, value=local.value, bound=bound, gap=gap, local=local,
                            certificate=best_cert, rounds=rounds, seconds=secs, timings=timings)



def _lifted(loop: LinearLoop, spec: ConvexSpec, cons: tuple[Budget, ...], local: CSpaceOutcome) -> Certificate:
    """The lifted program's dual at the local optimum, as a :class:`Certificate`."""
    out = lifted_certificate(loop, spec, cons, local.C, local.multipliers, local.value)
    return Certificate(out.bound, local.value, out.bound - local.value, out.valid, out.reason, K=out.K,
                       eta=out.eta[0], seconds=out.seconds)
