"""The CasADi backend's routes by size: the one place that decides lifted NLP or IPOPT over C.

The threshold is measured in bench/bench_scale.py; option docstrings and help quote it
(``tests/solvers/test_options.py`` keeps the quotes true).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from pictl import InvalidParameterError, LinearLoop

if TYPE_CHECKING:  # pragma: no cover - options.py quotes AUTO_CSPACE_N
    from solvers.casadi.options import CasadiOptions

__all__ = ["AUTO_CSPACE_N", "AUTO_CSPACE_TAU", "LIFTED_MAX_TAU", "use_cspace"]

#: ``method="auto"`` optimises in controller space above this many sensors (bench/bench_scale.py:
#: the lifted NLP is 1-2.6x a plain L-BFGS-B at n <= 20 and about 100x at n = 50).
AUTO_CSPACE_N = 24
#: ... or above this lead time: the lifted NLP unrolls ``tau`` steps of the loop symbolically
#: (measured at n = 2, one start of ``PI(tau) - 0.1 StatePower()``: 0.40 / 1.06 / 3.57 s at
#: tau = 16 / 32 / 64 against 0.16-0.21 s over C, the same value; tau = 500 took 111 s).
AUTO_CSPACE_TAU = 16
#: The lifted NLP is not built beyond this lead time (its graph grows like tau; PI(100000) used
#: over 4 GB): a parameterised, bounded or fixed problem with a longer one is not supported.
LIFTED_MAX_TAU = 128


def use_cspace(loop: LinearLoop, ctrl: Any, opts: CasadiOptions, tau_max: int = 1) -> bool:
    """Whether IPOPT runs over C only (route ``"ipopt-cspace"``) rather than on the lifted NLP (``"ipopt"``).

    ``method="cspace"`` (the full C without bounds or fixed entries, else
    :class:`pictl.InvalidParameterError`), or ``auto`` above :data:`AUTO_CSPACE_N` sensors or
    above the lead time :data:`AUTO_CSPACE_TAU` (``tau_max``, the objective's longest).
    """
    if opts.method == "lifted":
        return False
    full = ctrl.kind == "full" and opts.bounds is None and opts.fixed is None
    if opts.method == "cspace":
        if not full:
            raise InvalidParameterError(
                "method='cspace' optimises the full controller C without bounds; with a parameterization, "
                "bounds or fixed parameters use method='lifted' (or 'auto')"
            )
        return True
    return full and (loop.n > AUTO_CSPACE_N or tau_max > AUTO_CSPACE_TAU)
