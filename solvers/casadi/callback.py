"""One base for the CasADi callbacks of this backend: dense inputs and outputs of fixed shapes.

The lifted model's ``(ln det S, S^{-1})`` (:mod:`solvers.casadi.model`) and the route over C's
values and Jacobian (:mod:`solvers.casadi.over_c`) each declare their shapes once; the base
answers CasADi's ``get_n_in`` / ``get_sparsity_in`` questions from them and constructs the
function without finite differences (every derivative is written out).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import casadi as ca

__all__ = ["DenseCallback"]


class DenseCallback(ca.Callback):
    """A :class:`casadi.Callback` whose inputs and outputs are dense matrices of the given shapes.

    Parameters
    ----------
    name : str
        The CasADi function's name.
    shapes_in, shapes_out : sequence of (int, int)
        ``(rows, columns)`` of each input and output.
    opts : mapping, optional
        CasADi function options (``enable_fd`` is always False).

    Notes
    -----
    A subclass sets its own attributes first and calls this ``__init__`` last: it constructs the
    CasADi function, which asks for the shapes (and a subclass's names) at once.
    """

    def __init__(self, name: str, shapes_in: Sequence[tuple[int, int]], shapes_out: Sequence[tuple[int, int]],
                 opts: Mapping[str, Any] | None = None) -> None:
        ca.Callback.__init__(self)
        self._shapes_in = tuple(shapes_in)
        self._shapes_out = tuple(shapes_out)
        self.construct(name, {**(opts or {}), "enable_fd": False})

    def get_n_in(self) -> int:
        return len(self._shapes_in)

    def get_n_out(self) -> int:
        return len(self._shapes_out)

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(*self._shapes_in[i])

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(*self._shapes_out[i])
