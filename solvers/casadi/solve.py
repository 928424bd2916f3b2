"""CasADi + IPOPT backend: exact local optima of any pictl objective, with multistart.

The NLP (details in :mod:`solvers.casadi.model`) has the controller ``C`` (or the
parameters ``theta`` of ``C = C(theta)``) and the upper triangle of the stationary
covariance ``Sigma`` as decision variables, the Lyapunov equation
``Sigma = R Sigma R^T + D`` (Eq. 13, ``R = T + V C``, Eq. 10) as an equality on the
upper triangle, and maximises::

    sum_tau w_tau PI(tau)  -  lam_s Tr Sigma  -  lam_m E|a|^2  -  lam_w Tr C^T C

with ``PI(1) = 1/2 ln det Sigma - 1/2 ln det D`` (Eq. 16) and, for ``tau > 1``,
``PI(tau) = 1/2 ln det Sigma - 1/2 ln det Om_tau`` with ``Om_tau`` the sum of Eq. 34 as
an explicit function of ``C`` (Eq. 36), optionally subject to budgets ``Tr Sigma <= P``,
``E|a|^2 = Tr(C Sigma C^T) + Tr Sk <= P`` and ``Tr C^T C <= P``. IPOPT runs with exact
Hessians (hand-derived, checked against CasADi's AD in the tests). ``Result.value`` is
always the exact pictl objective recomputed at the returned ``C``; ``Result.Sigma`` is
pictl's stationary covariance there.

One NLP is built per (shape, controller parameterisation, largest tau, budget kinds,
IPOPT options) and cached at module level; ``T``, ``V``, ``D`` and the objective weights
are NLP parameters and the budget limits are constraint bounds, so re-solving another
loop of the same shape, or with other weights or limits, reuses it (:func:`cache_info`).
Building one takes milliseconds (25 ms at n = 20), so the cache saves little time now;
the solve is dominated by IPOPT's sparse factorisations of an almost dense KKT matrix.

Starts and robustness
---------------------
Every start is stable with the consistent ``Sigma`` from :func:`pictl.stationary_covariance`
(exactly symmetric), so IPOPT starts feasible. Random starts alternate between
``T + V C ~ r Q`` (Q Haar-orthogonal) and Gaussian perturbations of a stabilising gain
(:func:`solvers.casadi.problem.random_start`). Per start, ``(Sigma, D)`` is divided by
the start's mean variance (R and PI unchanged), IPOPT's filter bound ``theta_max_fact``
is 10 (long steps far off the Lyapunov manifold had sent starts into 500-iteration
excursions), and a start that ends in a numerical failure is re-run from its last stable
iterate (at most twice). IPOPT's ``return_status`` maps to ``Result.status``:
``Solve_Succeeded`` and ``Solved_To_Acceptable_Level`` -> ``LOCAL_OPTIMUM`` (the latter
with a note in the message), ``Infeasible_Problem_Detected`` at every start ->
``INFEASIBLE``, divergence without a bounding structure -> ``UNBOUNDED``, anything else
-> ``FAILED`` with IPOPT's reason in words. Exceptions raised inside CasADi become
``FAILED`` results.

Unboundedness
-------------
With ``sum_tau w_tau > 0`` and neither a StatePower/MotorPower penalty nor a budget on
them, the objective is unbounded above whenever the controller is free: take a
stabilising ``C0`` and ``C1 = V^T``; ``tr(T + V (C0 + s C1))`` grows linearly in ``s``,
so the spectral radius of ``R`` reaches 1 at a finite ``s*``, where ``ln det Sigma``
diverges (``u^* Sigma u >= d_min |u|^2 / (1 - |lam|^2)`` along the eigenvector) while
``Om_tau``, ``Tr C^T C`` stay finite. So weight decay does NOT bound PI, not even for a
fully actuated loop. Such problems are reported as ``UNBOUNDED`` without solving. With a
parameterised or bounded controller, or a weight-decay *budget*, the structure does not
decide it (``c`` fixed in the resonance case is bounded; ``Tr C^T C <= P`` with
``sqrt(P) < 1 - ||T||_2`` keeps ``rho(R) < 1``); there the solve runs and divergence
(IPOPT's ``Diverging_Iterates`` or a returned loop with ``rho(R) >= 1 - 1e-6``) is
reported as ``UNBOUNDED``.

Output
------
IPOPT's output (fd 1) is captured unless ``verbose=True``; anything it printed is kept in
``Result.stats["ipopt_output"]`` (the last 4000 characters).

Penalty signs
-------------
A StatePower, MotorPower or WeightDecay term must enter as ``- lam * term`` with
``lam >= 0``; a positive weight raises :class:`pictl.InvalidParameterError`.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

import pictl
from pictl import Budget, LinearLoop, Objective, UnstableLoopError
from solvers._blas_threads import single_blas_thread
from solvers._checks import check_penalty_signs
from solvers._native import captured_output, interrupts_noted
from solvers._result import Result, Status
from solvers.casadi.cache import CACHE_STATS, get_model
from solvers.casadi.model import ModelSpec, build_model
from solvers.casadi.options import CasadiOptions, ipopt_settings
from solvers.casadi.outcome import BACKEND, aggregate, first_line
from solvers.casadi.over_c import solve_in_cspace
from solvers.casadi.problem import (
    base_gain,
    budget_rows,
    make_controller,
    parse_bounds,
    random_start,
    start_radius,
    unsupported_budget,
    unsupported_term,
)
from solvers.casadi.routes import LIFTED_MAX_TAU, use_cspace
from solvers.casadi.run import run_start

__all__ = ["solve"]

Array = NDArray[np.float64]


def solve(loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], opts: CasadiOptions) -> Result:
    """Maximise ``objective`` over the controller with IPOPT from several starts.

    Parameters
    ----------
    loop : pictl.LinearLoop
    objective : pictl.Objective
        Any combination of ``PI(tau)`` (Eq. 16, 36), ``- lam StatePower``,
        ``- lam MotorPower`` and ``- lam WeightDecay`` with ``lam >= 0``.
    constraints : tuple of pictl.Budget
        ``StatePower() <= P``, ``MotorPower() <= P``, ``WeightDecay() <= P``.
    opts : CasadiOptions
        Starts, seed, user starts, parameterisation, bounds, IPOPT settings
        (:class:`solvers.casadi.options.CasadiOptions`).

    Returns
    -------
    Result
        ``LOCAL_OPTIMUM`` with the best start's ``C``, ``R``, exact ``Sigma`` and exact
        value; ``UNBOUNDED``, ``INFEASIBLE``, ``NOT_SUPPORTED`` or ``FAILED`` with a message.
        ``stats`` holds the best start's raw IPOPT statistics (``return_status``,
        ``iter_count``, timings) plus ``starts`` (one summary per start), ``cache_hit``,
        ``build_time`` and, with a parameterisation, ``theta``.

    Raises
    ------
    PictlError
        Bad input before solving: a positive penalty weight, a mis-shaped or unstable
        start, bad bounds.
    """
    t0 = time.perf_counter()

    def early(status: Status, message: str, **kw: Any) -> Result:
        return Result(status, message, BACKEND, solve_time=time.perf_counter() - t0, **kw)

    reason = unsupported_term(objective) or unsupported_budget(constraints)
    if reason is not None:
        return early(Status.NOT_SUPPORTED, reason)
    check_penalty_signs(objective)
    weights = objective.weights()
    ctrl = make_controller(loop, opts.parameterization)
    if isinstance(ctrl, str):
        return early(Status.NOT_SUPPORTED, ctrl)
    lb, ub = parse_bounds(ctrl, opts.bounds, opts.fixed)
    user_starts = []
    for i, s in enumerate(opts.initial):
        x = np.clip(ctrl.from_start(s, f"initial[{i}]"), lb, ub)
        rho = float(pictl.spectral_radius(loop.T + loop.V @ ctrl.matrix(x)))
        if rho >= 1.0:
            raise UnstableLoopError(
                f"initial[{i}] gives an unstable closed loop (spectral radius {rho:.6g} >= 1, after clipping to "
                "the bounds): starts must be stabilising controllers",
                rho,
            )
        user_starts.append(x)
    kinds, ub_budget = budget_rows(loop, constraints)

    # -- decisions that need no solve (budgets below their floor: solvers.maximize, pictl.least_power) --
    bounded = weights.lam > 0 or weights.mu > 0 or any(k in ("state", "motor") for k in kinds)
    # A weight-decay budget may or may not keep C inside the stable region: solve and see.
    free = ctrl.kind == "full" and not (np.any(np.isfinite(lb)) or np.any(np.isfinite(ub))) and "decay" not in kinds
    if weights.pi_total > 0 and not bounded and free:
        return early(Status.UNBOUNDED, _unbounded_message(weights))
    if ctrl.kind == "full" and not pictl.stabilizable(loop):
        return early(
            Status.INFEASIBLE,
            "no controller stabilises this loop: (T, V) is not stabilisable (an eigenvalue of T with modulus >= 1 "
            "is not reachable through V, PBH test), so no stationary covariance exists (Eq. 13)",
        )

    if use_cspace(loop, ctrl, opts, weights.tau_max):  # the one decision by size (solvers/casadi/routes.py)
        return solve_in_cspace(loop, objective, constraints, opts, user_starts, t0)
    if weights.tau_max > LIFTED_MAX_TAU:
        return early(Status.NOT_SUPPORTED, (
            f"the lifted NLP unrolls tau steps of the loop, and tau = {weights.tau_max} is beyond {LIFTED_MAX_TAU}; "
            "over the full C without bounds (method='cspace' or 'auto') any tau is solved with pictl's exact "
            "gradient"))

    # -- starts ------------------------------------------------------------------------------------
    rho_max = start_radius(loop)
    base = base_gain(loop, rho_max) if ctrl.kind == "full" else None
    rng = np.random.default_rng(opts.seed)
    starts: list[tuple[str, Array]] = [("initial", x) for x in user_starts]
    n_random = max(0, opts.starts - len(starts))
    missing = 0
    for k in range(n_random):
        xr = random_start(ctrl, loop, lb, ub, rng, base, aim=k % 2 == 0, rho_max=rho_max)
        if xr is None:
            missing += 1
        else:
            starts.append(("random", xr))
    if not starts:
        return early(
            Status.FAILED,
            "no stable starting point was found (random starts within the bounds all gave rho(T + V C) >= "
            f"{rho_max:.4g}); "
            "pass a stabilising controller with initial=[...]",
        )

    spec = ModelSpec(loop.n, loop.m, ctrl.key, ctrl.n_theta, weights.tau_max, kinds, ipopt_settings(opts))
    built_before = CACHE_STATS["build_time"]
    with captured_output(not opts.verbose) as printed:
        try:
            model, hit = get_model(spec, ctrl, build_model)
            warm_model = None
            if opts.warm:
                warm_model, hit_w = get_model(dataclasses.replace(spec, ipopt=ipopt_settings(opts, warm=True)), ctrl,
                                              build_model)
                hit = hit and hit_w
        except (RuntimeError, ValueError, TypeError, NotImplementedError) as exc:
            model = None
            error = exc
        if model is not None:
            # IPOPT swallows Ctrl-C as a failed start; interrupts_noted re-raises it after each start
            with single_blas_thread(), interrupts_noted() as interrupts:  # MUMPS: thread wake-ups cost more here
                outcomes = []
                for k, (origin, x) in enumerate(starts):
                    interrupts.check()
                    args = (loop, objective, constraints, ctrl, weights, lb, ub, ub_budget, k, origin, x, opts,
                            bounded)
                    out = None
                    if warm_model is not None:
                        out = run_start(warm_model, *args)
                        if out.status is not Status.LOCAL_OPTIMUM:  # warm mode is fragile far from an optimum
                            out = None
                    outcomes.append(out if out is not None else run_start(model, *args))
                    interrupts.check()
    output = {"ipopt_output": printed.text[-4000:]} if printed.text else {}
    if model is None:
        return early(Status.FAILED, f"building the CasADi model failed: {first_line(error)}", stats=output)
    cache = {"cache_hit": hit, "build_time": float(CACHE_STATS["build_time"] - built_before), **output}
    return aggregate(outcomes, loop, ctrl, opts, cache, bounded, missing, t0)


def _unbounded_message(weights: pictl.Weights) -> str:
    extra = (
        " Weight decay alone does not bound it: Tr C^T C stays finite on the stability boundary."
        if weights.decay < 0
        else ""
    )
    return (
        "the objective is unbounded above: with PI weight > 0 and neither a StatePower/MotorPower penalty nor a "
        "budget, PI grows without limit as the spectral radius of R = T + V C approaches 1, which a finite C "
        f"reaches (Eq. 13: Sigma diverges).{extra} Add a penalty (PI() - lam * StatePower()) or a budget "
        "(StatePower() <= P)."
    )
