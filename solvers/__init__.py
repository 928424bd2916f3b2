"""Optimisation backends for pictl, behind one contract (:class:`solvers.Backend`).

- ``"cvxpy"`` (:mod:`solvers.convex`): certified global optima of one-step PI with
  state/motor-power terms. By default, by size: a barrier Newton method on the exact
  log-det program with a duality-gap certificate (``Result.route == "newton"``), or for
  larger loops a local solve over C certified by the Lagrange dual (``"cspace+dual"``);
  cvxpy + Clarabel (or SCS) is the conic route (``method="conic"``), the fallback when
  Newton cannot certify (``"newton->clarabel"``) and the reference the tests cross-check.
  Motor-power terms go through a convex relaxation (``"lifted+clarabel"``, polished locally).
- ``"casadi"`` (:mod:`solvers.casadi`): exact local optima of any pictl objective
  (``PI(tau)``, penalties, budgets, parameterised controllers) by multistart CasADi + IPOPT
  (``"ipopt"`` on the lifted NLP; above n = 24 ``"ipopt-cspace"``, IPOPT over C only).

:func:`maximize` picks a backend (``auto``: cvxpy where it can pose the problem, else
CasADi), validates the options against the backend's ``Options`` dataclass and returns a
:class:`Result`. :func:`crosscheck` judges a learning rule's fixed point against both.

This package imports :mod:`pictl`; :mod:`pictl` never imports it. casadi and cvxpy are
imported only when a solve needs them. The command line and report live in
:mod:`solvers.app`, which nothing else here imports.
"""

from solvers._backend import Backend
from solvers._front import maximize
from solvers._registry import BACKENDS, available
from solvers._result import LocalOptimum, Result, Status
from solvers.crosscheck import Conclusion, CrossCheck, crosscheck
from solvers.study import sweep  # dask and pyarrow are imported only inside sweep
from solvers.tradeoff import Tradeoff, tradeoff

__all__ = [
    "BACKENDS",
    "Backend",
    "Conclusion",
    "CrossCheck",
    "LocalOptimum",
    "Result",
    "Status",
    "available",
    "crosscheck",
    "maximize",
    "sweep",
    "Tradeoff",
    "tradeoff",
]
