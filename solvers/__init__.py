"""Optimisation backends for pictl: exact local optima (CasADi + IPOPT) and
certified global optima (cvxpy log-det programs, Clarabel by default).

This package imports :mod:`pictl`; :mod:`pictl` never imports it. The backends
themselves are imported only when a solve asks for them.
"""

from solvers._front import maximize
from solvers._registry import available
from solvers._result import LocalOptimum, Result, Status
from solvers.crosscheck import CONCLUSIONS, CrossCheck, crosscheck
from solvers.tradeoff import Tradeoff, tradeoff

__all__ = [
    "maximize",
    "tradeoff",
    "Tradeoff",
    "available",
    "crosscheck",
    "CrossCheck",
    "CONCLUSIONS",
    "Result",
    "Status",
    "LocalOptimum",
]
