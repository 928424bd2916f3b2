"""The CasADi backend: exact local optima of any pictl objective (multistart CasADi + IPOPT).

Modules: :mod:`~solvers.casadi.options` (its options and the checked IPOPT options),
:mod:`~solvers.casadi.problem` (objective weights, budgets, controller maps, starts),
:mod:`~solvers.casadi.model` (the NLP; imports casadi), :mod:`~solvers.casadi.cache`,
:mod:`~solvers.casadi.run` (one IPOPT start), :mod:`~solvers.casadi.outcome` (aggregation),
:mod:`~solvers.casadi.solve` (the entry) and :mod:`~solvers.casadi.backend` (the registered
object). Importing this package does not import casadi.
"""

from solvers.casadi.backend import CASADI, CasadiBackend
from solvers.casadi.cache import cache_info, clear_cache
from solvers.casadi.options import IPOPT_OPTIONS, CasadiOptions

__all__ = ["CASADI", "IPOPT_OPTIONS", "CasadiBackend", "CasadiOptions", "cache_info", "clear_cache"]
