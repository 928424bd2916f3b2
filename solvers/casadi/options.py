"""Options of the CasADi backend, and the table of IPOPT options a user may pass through.

IPOPT prints its help to stdout and fails when it meets an option it does not know or a
value of the wrong type; here such options are rejected with
:class:`pictl.InvalidParameterError` before any model is built, against
:data:`IPOPT_OPTIONS` (the commonly used options of IPOPT 3.14 with their types).
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from pictl import InvalidParameterError
from solvers._options import C_INT_MAX, Check, Choice, Custom, Flag, Integer, Real, option, parameterization_or_none
from solvers.casadi.routes import AUTO_CSPACE_N, AUTO_CSPACE_TAU

__all__ = ["IPOPT_OPTIONS", "MAX_STARTS", "CasadiOptions", "ipopt_settings"]

#: Largest ``starts`` (each start is one IPOPT solve).
MAX_STARTS = 10_000

_YES_NO = Choice(("yes", "no"))
_POS = Real(positive=True)
_NONNEG = Real(nonnegative=True)

#: IPOPT option name -> check of its value (the options most used with IPOPT 3.14).
IPOPT_OPTIONS: dict[str, Check] = {
    # termination
    "tol": _POS,
    "max_iter": Integer(0, C_INT_MAX),
    "max_cpu_time": _POS,
    "max_wall_time": _POS,
    "dual_inf_tol": _POS,
    "constr_viol_tol": _POS,
    "compl_inf_tol": _POS,
    "acceptable_tol": _POS,
    "acceptable_iter": Integer(0, C_INT_MAX),
    "acceptable_constr_viol_tol": _POS,
    "acceptable_dual_inf_tol": _POS,
    "acceptable_compl_inf_tol": _POS,
    "acceptable_obj_change_tol": _NONNEG,
    "diverging_iterates_tol": _POS,
    # output
    "print_level": Integer(0, 12),
    "print_frequency_iter": Integer(1, C_INT_MAX),
    "print_timing_statistics": _YES_NO,
    "print_user_options": _YES_NO,
    "sb": _YES_NO,
    # barrier parameter
    "mu_strategy": Choice(("monotone", "adaptive")),
    "mu_oracle": Choice(("probing", "loqo", "quality-function")),
    "mu_init": _POS,
    "mu_target": _NONNEG,
    "mu_min": _POS,
    "mu_max": _POS,
    "barrier_tol_factor": _POS,
    # Hessian and linear algebra
    "hessian_approximation": Choice(("exact", "limited-memory")),
    "limited_memory_max_history": Integer(0, C_INT_MAX),
    "hessian_constant": _YES_NO,
    "jac_c_constant": _YES_NO,
    "jac_d_constant": _YES_NO,
    "linear_solver": Choice(("mumps", "ma27", "ma57", "ma77", "ma86", "ma97", "pardiso", "pardisomkl", "spral",
                             "wsmp", "custom")),
    "max_refinement_steps": Integer(0, C_INT_MAX),
    "min_refinement_steps": Integer(0, C_INT_MAX),
    # scaling, initialisation, warm start
    "nlp_scaling_method": Choice(("none", "user-scaling", "gradient-based", "equilibration-based")),
    "nlp_scaling_max_gradient": _POS,
    "obj_scaling_factor": Real(),
    "bound_push": _POS,
    "bound_frac": _POS,
    "bound_relax_factor": _NONNEG,
    "honor_original_bounds": _YES_NO,
    "warm_start_init_point": _YES_NO,
    "warm_start_bound_push": _POS,
    "warm_start_mult_bound_push": _POS,
    "fixed_variable_treatment": Choice(("make_parameter", "make_parameter_nodual", "make_constraint",
                                        "relax_bounds")),
    # line search and restoration
    "theta_max_fact": _POS,
    "theta_min_fact": _POS,
    "alpha_for_y": Choice(("primal", "bound-mult", "min", "max", "full", "min-dual-infeas", "safer-min-dual-infeas",
                           "primal-and-full", "dual-and-full", "acceptor")),
    "accept_every_trial_step": _YES_NO,
    "max_soc": Integer(0, C_INT_MAX),
    "expect_infeasible_problem": _YES_NO,
    "start_with_resto": _YES_NO,
    "recalc_y": _YES_NO,
    "check_derivatives_for_naninf": _YES_NO,
    "derivative_test": Choice(("none", "first-order", "second-order", "only-second-order")),
    "tiny_step_tol": _NONNEG,
}


def _check_ipopt(name: str, value: Any) -> tuple[tuple[str, Any], ...]:
    """The user's IPOPT options, checked against :data:`IPOPT_OPTIONS`, as sorted pairs."""
    if value is None:
        return ()
    if isinstance(value, tuple) and all(isinstance(p, tuple) and len(p) == 2 for p in value):
        value = dict(value)
    if not isinstance(value, Mapping):
        raise InvalidParameterError(f"option {name!r} must be a dict of IPOPT options, got {type(value).__name__}")
    out: dict[str, Any] = {}
    for k, v in value.items():
        if not isinstance(k, str):
            raise InvalidParameterError(f"IPOPT option names must be strings, got {k!r:.40}")
        key = k.removeprefix("ipopt.")
        check = IPOPT_OPTIONS.get(key)
        if check is None:
            raise InvalidParameterError(
                f"option 'ipopt': {k!r} is not an IPOPT option this backend accepts; valid IPOPT options are "
                + ", ".join(sorted(IPOPT_OPTIONS))
            )
        out[key] = check(f"ipopt.{key}", v)
    return tuple(sorted(out.items()))


def _check_initial(name: str, value: Any) -> tuple[Any, ...]:
    """User starts as a tuple (one array, a stack of arrays, a list, or one flat parameter vector)."""
    if value is None:
        return ()
    if isinstance(value, np.ndarray) and value.ndim <= 2:
        return (value,)
    if isinstance(value, np.ndarray) and value.ndim == 3:
        return tuple(value)  # a stack of controllers
    if not isinstance(value, (list, tuple)):
        raise InvalidParameterError(
            f"option {name!r} must be a list of starting controllers (or parameter vectors), "
            f"got {type(value).__name__}"
        )
    if value and all(isinstance(v, numbers.Real) for v in value):
        return (np.asarray(value, dtype=float),)  # one parameter vector given flat
    return tuple(value)


def _check_mapping(name: str, value: Any) -> Any:
    """None or a dict (its entries are checked against the parameterisation when the problem is built)."""
    if value is not None and not isinstance(value, Mapping):
        raise InvalidParameterError(f"option {name!r} must be a dict name -> value, got {type(value).__name__}")
    return value


@dataclass(frozen=True)
class CasadiOptions:
    """Options of the CasADi backend (``solvers.maximize(..., backend="casadi", **options)``).

    Attributes
    ----------
    starts : int
        Total number of starts: the ``initial`` ones first, then seeded random stable ones (8).
    seed : int
        Seed of the random starts (0).
    initial : tuple
        User starts: controllers ``C`` (m x n), or parameter vectors with a
        ``parameterization``; for example a learning rule's fixed point. Must be stable.
    return_all : bool
        Fill ``Result.local_optima`` with every distinct local optimum, best first.
    parameterization : pictl.Rotation, pictl.FullMatrix or compatible, optional
        Optimise over ``theta`` of ``C = C(theta)`` (``Result.stats["theta"]``).
    bounds : dict, optional
        ``{name: (lo, hi)}`` on parameters (``"c"``, ``"phi"`` or ``"C[i,j]"``).
    fixed : dict, optional
        ``{name: value}``: shorthand for equal bounds.
    max_iter : int
        IPOPT iteration limit per start (500).
    tol : float
        IPOPT's convergence tolerance (1e-8).
    ipopt : tuple of (name, value)
        Further IPOPT options, given as a dict and checked against :data:`IPOPT_OPTIONS`.
    verbose : bool
        Let IPOPT print its iterations (otherwise its output is captured, never printed).
    warm : bool
        The starts are close to an optimum: run IPOPT in warm-start mode first.
    method : {"auto", "lifted", "cspace"}
        ``lifted``: C and Sigma as variables, the Lyapunov equation as constraints, exact
        Hessians (route ``"ipopt"``). ``cspace``: only C, pictl's exact values and gradients
        through CasADi callbacks, a limited-memory Hessian, a presolve by the local routes over C
        (with budgets too; route ``"ipopt-cspace"``); it needs the full C without bounds. ``auto``
        (default): lifted up to n = 24 sensors and lead time tau = 16, controller space above
        (measured in bench/bench_scale.py and at n = 2; the lifted NLP is not built beyond tau = 128).
    """

    starts: int = option(8, "total number of starts (int >= 1, default 8)", Integer(1, MAX_STARTS))
    seed: int = option(0, "seed of the random starts (int >= 0, default 0)", Integer(0, 2**63 - 1))
    initial: tuple[Any, ...] = option((), "starting controllers C (or parameter vectors), default none",
                                      Custom(_check_initial, "a list of starting controllers"))
    return_all: bool = option(False, "bool: list every distinct local optimum in Result.local_optima", Flag())
    parameterization: Any = option(None, "pictl.Rotation, pictl.FullMatrix or an object with casadi_matrix",
                                   Custom(parameterization_or_none, "a parameterisation"))
    bounds: Any = option(None, "dict name -> (lo, hi) on controller parameters",
                         Custom(_check_mapping, "a dict name -> (lo, hi)"))
    fixed: Any = option(None, "dict name -> value: parameters held fixed", Custom(_check_mapping, "a dict"))
    max_iter: int = option(500, "IPOPT iteration limit per start (int >= 0, default 500)", Integer(0, C_INT_MAX))
    tol: float = option(1e-8, "IPOPT convergence tolerance (> 0, default 1e-8)", Real(positive=True))
    ipopt: tuple[tuple[str, Any], ...] = option(
        (), "dict of further IPOPT options (checked: " + ", ".join(sorted(IPOPT_OPTIONS)[:6]) + ", ...)",
        Custom(_check_ipopt, "a dict of IPOPT options"),
    )
    verbose: bool = option(False, "bool: let IPOPT print its iterations", Flag())
    warm: bool = option(False, "bool: warm-start mode (starts close to an optimum)", Flag())
    method: str = option(
        "auto", f"'auto' (default: 'lifted' for n <= {AUTO_CSPACE_N} and tau <= {AUTO_CSPACE_TAU}, else 'cspace'), "
        "'lifted' or 'cspace'",
        Choice(("auto", "lifted", "cspace")),
    )

    @property
    def ipopt_max_iter(self) -> int:
        """The iteration limit IPOPT runs with (an ``ipopt={"max_iter": ...}`` entry wins)."""
        return int(dict(self.ipopt).get("max_iter", self.max_iter))


def ipopt_settings(opts: CasadiOptions, warm: bool = False) -> tuple[tuple[str, Any], ...]:
    """IPOPT's options for a solve: the backend's defaults, then the user's, as sorted pairs.

    ``warm``: the warm-start variant (keep the given zero multipliers, start with a tiny barrier).
    """
    out: dict[str, Any] = {
        "max_iter": opts.max_iter,
        "tol": float(opts.tol),
        "print_level": 5 if opts.verbose else 0,
        "sb": "yes",
        # Filter bound on the constraint violation (theta_max = 10 for our feasible starts, in
        # the scaled problem): rejects long steps that leave the Lyapunov manifold far behind,
        # which otherwise sent some starts into 500-iteration excursions.
        "theta_max_fact": 10.0,
        # Degenerate optima (flat orbits of equivalent controllers) can stall just above tol
        # through round-off; stop after 5 iterations at the acceptable level instead of 15.
        "acceptable_iter": 5,
    }
    out.update(dict(opts.ipopt))
    if warm:
        out.update(warm_start_init_point="yes", mu_init=1e-9)
    return tuple(sorted(out.items()))

