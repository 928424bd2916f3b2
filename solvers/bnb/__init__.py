"""The branch-and-bound backend: certified global maxima over a box of at most 3 parameters.

Modules: :mod:`~solvers.bnb.options` (its options), :mod:`~solvers.bnb.enclosure` (the
first-order upper bound on a box), :mod:`~solvers.bnb.taylor` (the second-order one),
:mod:`~solvers.bnb.search` (best-first branch and bound), :mod:`~solvers.bnb.maxima` (local
maxima and basins from a grid scan) and :mod:`~solvers.bnb.backend` (the registered object).
"""

from solvers.bnb.backend import BNB, BnbBackend
from solvers.bnb.options import BnbOptions

__all__ = ["BNB", "BnbBackend", "BnbOptions"]
