"""Plots that return matplotlib objects, python-control's way: ``ax=None`` draws on a new figure.

Every function draws on the given Axes (or a new figure's, through ``pyplot``, when ``ax`` is
None) and returns that Axes; the artists drawn are its ``lines`` (and ``collections``).
matplotlib is imported inside the functions only, so ``import pictl`` never loads it.

- :func:`plot_landscape`: the exact tau-step PI of the random world ``R = c U(phi)`` over the
  controller angle (the landscapes of Fig. 2), maxima marked;
- ``Trajectory.plot`` (:mod:`pictl.learning`), ``solvers.Tradeoff.plot``: a learning run and a
  trade-off curve.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from pictl._errors import InvalidParameterError
from pictl.checks import check_int, check_tau
from pictl.display import new_axes
from pictl.paper.cases import landscape_maxima, random_world_landscape

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

__all__ = ["GLOBAL_RTOL", "plot_landscape"]

#: A maximum within this relative distance of the highest one counts as global.
GLOBAL_RTOL = 1e-9


def plot_landscape(
    c: float,
    m: float,
    tau: int = 1,
    ax: Axes | None = None,
    *,
    grid: int = 2001,
    maxima: Sequence[tuple[float, float, bool]] | None = None,
    color: str = "C0",
) -> Axes:
    """The exact PI over ``tau`` steps (Eq. 36) of ``R = c U(phi)``, ``D = diag(1 - m, 1 + m)`` (Fig. 2).

    Parameters
    ----------
    c : float
        Gain of the rotation, ``0 <= c < 1``.
    m : float
        Noise asymmetry, ``|m| < 1``.
    tau : int, default 1
        Lead time.
    ax : matplotlib Axes, optional
        Axes to draw on (default: a new figure's).
    grid : int, default 2001
        Points of ``phi`` in ``[0, pi]``.
    maxima : sequence of (phi, pi, is_global), optional
        Maxima to mark; by default those of the grid, refined by Brent search, global when within
        :data:`GLOBAL_RTOL` of the highest.
    color : str, default "C0"
        Colour of the landscape.

    Returns
    -------
    matplotlib Axes
        Its lines: the landscape, then one marker line per maximum (a star for a global one, an
        open circle for a local one).
    """
    tau = check_tau(tau)
    grid = check_int("grid", grid, 3)
    if grid > 10**6:
        raise InvalidParameterError(f"grid must be at most 10**6 points, got {grid}")
    phi = np.linspace(0.0, np.pi, grid)
    y = random_world_landscape(phi, c, m, tau)
    if maxima is None:
        found = landscape_maxima(phi, y, lambda p: float(random_world_landscape(p, c, m, tau)))
        top = max((v for _, v in found), default=float(np.max(y)))
        maxima = [(p, v, bool(v >= top - GLOBAL_RTOL * abs(top))) for p, v in found]
    ax = new_axes(ax)
    ax.plot(phi, y, color=color, label=f"$\\tau = {tau}$")
    glob = loc = False
    for p, v, is_global in maxima:
        if is_global:
            ax.plot([p], [v], "*", color="C3", ms=13, mec="black", mew=0.6, ls="none",
                    label=None if glob else "global maximum")
            glob = True
        else:
            ax.plot([p], [v], "o", color="C2", ms=8, mfc="none", mew=1.8, ls="none",
                    label=None if loc else "local maximum")
            loc = True
    ax.set_xlabel(r"controller angle $\varphi$ (rad)")
    ax.set_ylabel(f"$I(S_{{t+{tau}}}; S_t)$ (nats)")
    ax.set_xlim(0.0, np.pi)
    ax.ticklabel_format(axis="y", useOffset=False)
    return ax
