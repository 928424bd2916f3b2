"""The mean-update iteration of a learning rule, ``C <- C + rule.expected_step(loop, C)``.

Shared by :func:`pictl.learning.find_fixed_point` and :func:`pictl.learning.expected_path`:
it stops on convergence (``|dC| < tol``), divergence (unstable loop, non-finite values, the
rule's domain left), a cycle, a caller's stop callback, or the step limit.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from pictl._errors import PictlError
from pictl.checks import check_allocation
from pictl.learning._rule_base import Rule
from pictl.learning.observation import RuleState
from pictl.learning.outcomes import StopReason
from pictl.loop import LinearLoop
from pictl.stability import spectral_radius

__all__ = ["iterate"]

Array = NDArray[np.float64]


#: Initial length of the step record of :func:`find_fixed_point` (it doubles as needed).
_RECORD_CHUNK = 4096


def iterate(
    rule: Rule,
    loop: LinearLoop,
    state: RuleState,
    max_steps: int,
    tol: float,
    window: int,
    on_step: Callable[[int, RuleState], str | None] | None = None,
) -> tuple[RuleState, Array, StopReason | str, str, int | None]:
    check_allocation("the cycle window (cycle_window x C)", window * int(state.C.size))
    norms = np.empty(min(max_steps, _RECORD_CHUNK))  # grown on demand: max_steps is only a limit
    ring = np.empty((window,) + state.C.shape)  # the last iterates, most recent at pos - 1
    ring[0] = state.C
    pos, filled = 1 % window, 1
    reason: StopReason | str = StopReason.STEPS
    message, period = "", None
    k = 0
    for k in range(max_steps):
        try:
            with np.errstate(over="raise", invalid="raise", divide="raise"):
                dC, new = rule.expected_step(loop, state)
        except (PictlError, FloatingPointError, np.linalg.LinAlgError) as exc:
            reason, message = StopReason.DIVERGED, f"step {k}: {exc}"
            break
        with np.errstate(over="ignore", invalid="ignore"):  # a finite but huge step: non-finite norm below
            nrm = float(np.linalg.norm(dC))
        if not (np.isfinite(nrm) and np.all(np.isfinite(new.C))):
            reason, message = StopReason.DIVERGED, f"step {k}: the update became non-finite"
            break
        rho = float(spectral_radius(loop.closed_loop(new.C)))
        if not rho < 1.0:
            reason = StopReason.DIVERGED
            message = f"step {k}: the closed loop became unstable (spectral radius {rho:.6g} >= 1)"
            break
        state = new
        if k == norms.size:
            norms = np.concatenate([norms, np.empty(min(norms.size, max_steps - norms.size))])
        norms[k] = nrm
        if nrm < tol:
            reason = StopReason.CONVERGED
            k += 1
            break
        C = new.C
        if filled >= 2:
            lags = np.arange(2, filled + 1)
            diff = ring[(pos - lags) % window] - C
            dist = np.sqrt(np.sum(diff * diff, axis=(1, 2)))
            hit = np.flatnonzero(dist <= 1e-6 * nrm)
            if hit.size:
                period = int(lags[hit[0]])
                reason = StopReason.CYCLING
                message = f"the iterates repeat with period {period} while |dC| = {nrm:.3g} stays above tol"
                k += 1
                break
        ring[pos] = C
        pos = (pos + 1) % window
        filled = min(filled + 1, window)
        if on_step is not None:
            stop = on_step(k + 1, state)
            if stop is not None:
                reason = stop
                k += 1
                break
    else:
        k = max_steps
    return state, norms[:k].copy(), reason, message, period
