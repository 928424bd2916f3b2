"""The convex backend (registered as ``"cvxpy"``): certified global optima via the exact log-det program.

Modules: :mod:`~solvers.convex.problem` (what can be posed, V-coordinates),
:mod:`~solvers.convex.options`, :mod:`~solvers.convex.newton` (the default barrier Newton
route), :mod:`~solvers.convex.conic` (cvxpy + Clarabel/SCS), :mod:`~solvers.convex.gram`
(controller recovery), :mod:`~solvers.convex.exact` and :mod:`~solvers.convex.motor` (the
two problem classes), :mod:`~solvers.convex.solve` (the entry) and
:mod:`~solvers.convex.backend` (the registered object). Importing it does not import cvxpy.
"""

from solvers.convex.backend import CONVEX, ConvexBackend
from solvers.convex.options import ConvexOptions

__all__ = ["CONVEX", "ConvexBackend", "ConvexOptions"]
