"""Axes helpers of the plot methods (python-control's convention: ``ax=None`` draws on a new figure).

matplotlib is imported inside the functions only, so importing this module loads nothing heavy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

__all__ = ["log_time_axis", "new_axes"]


def new_axes(ax: Axes | None, figsize: tuple[float, float] = (6.4, 4.2)) -> Axes:
    """``ax``, or the Axes of a new ``pyplot`` figure of ``figsize`` inches when ``ax`` is None."""
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    _, new = plt.subplots(figsize=figsize)
    return new


def log_time_axis(ax: Axes, t: ArrayLike) -> None:
    """A symmetric-log x axis: linear up to the first positive time ``t``, logarithmic after it.

    Learning curves settle early; on a linear axis they converge within the first percent of the
    width. The linear stretch keeps step 0 (the start) on the axis.
    """
    pos = np.asarray(t, dtype=float)
    pos = pos[np.isfinite(pos) & (pos > 0)]
    if pos.size:
        lin = float(pos.min())
        ax.set_xscale("symlog", linthresh=lin, linscale=0.4)
        decades = range(int(np.ceil(np.log10(3.0 * lin))), int(np.floor(np.log10(pos.max()))) + 1)
        ax.set_xticks([0.0, *(10.0**k for k in decades)])  # no decade inside or next to the linear stretch
        ax.set_xlim(0.0, None)
