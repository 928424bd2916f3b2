"""How result objects show themselves: ``__repr__`` text, Jupyter's ``_repr_html_``, plots, progress.

The one home of the helpers every result type uses (pictl's loop, evaluation, fixed points and
trajectories; solvers' results, trade-off curves and sweep results): a number formatted once,
``Name(key=value, ...)`` text, small HTML tables, the Axes helpers of the ``plot`` methods
(python-control's convention: ``ax=None`` draws on a new figure; log time axes) and the progress
bar of long runs. Standard library and numpy only at import (matplotlib and rich inside the
functions that need them), so that showing an object never loads anything heavy. Public, so that
the backends and the command line show results the same way.
"""

from __future__ import annotations

import enum
import math
import os
import sys
import time
from collections.abc import Sequence
from html import escape as _escape
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from pictl._errors import InvalidParameterError

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

__all__ = [
    "RunProgress", "cell", "html_fields", "html_table", "log_time_axis", "new_axes", "repr_fields", "text_table",
]

#: ``(label, value)`` pairs of a key-value display.
Fields = Sequence[tuple[str, object]]

_STYLE = "border-collapse:collapse;font-family:monospace;font-size:0.9em"
_CELL = "padding:1px 8px;text-align:left;border-bottom:1px solid #ddd"


def escape(text: str) -> str:
    """``text`` safe inside an HTML element (``&``, ``<``, ``>`` replaced; quotes kept)."""
    return _escape(text, quote=False)


def cell(x: object, digits: int = 6) -> str:
    """Short text of one value: ``"-"`` for None, ``digits`` significant digits for a real number.

    Parameters
    ----------
    x : object
        A number, bool, enum member, string, or anything with a ``str``.
    digits : int, default 6
        Significant digits of a real number.

    Returns
    -------
    str
    """
    if x is None:
        return "-"
    if isinstance(x, bool | np.bool_):
        return "yes" if x else "no"
    if isinstance(x, enum.Enum):
        return str(x.value)
    if isinstance(x, int | np.integer):
        return str(int(x))
    if isinstance(x, float | np.floating):
        v = float(x)
        return "nan" if math.isnan(v) else f"{v:.{digits}g}"
    return str(x)


def repr_fields(name: str, fields: Fields) -> str:
    """``name(label=value, ...)`` with each value through :func:`cell`."""
    return f"{name}(" + ", ".join(f"{k}={cell(v)}" for k, v in fields) + ")"


def text_table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A plain-text table with aligned columns, a dashed rule under the header (cells through :func:`cell`)."""
    cells = [[str(h) for h in headers]] + [[c if isinstance(c, str) else cell(c) for c in r] for r in rows]
    widths = [max(len(r[j]) for r in cells) for j in range(len(headers))]

    def line(r: list[str]) -> str:
        return "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=False)).rstrip()

    sep = "  ".join("-" * w for w in widths)
    return "\n".join([line(cells[0]), sep] + [line(r) for r in cells[1:]])


def _caption(title: str, note: str) -> str:
    extra = f"<br><span style='font-weight:normal'>{escape(note)}</span>" if note else ""
    return f"<caption style='text-align:left;font-weight:bold'>{escape(title)}{extra}</caption>"


def html_fields(title: str, fields: Fields, note: str = "") -> str:
    """A two-column HTML table (label, value) under the caption ``title`` (and an optional ``note``)."""
    body = "".join(
        f"<tr><th style='{_CELL}'>{escape(k)}</th><td style='{_CELL}'>{escape(cell(v))}</td></tr>" for k, v in fields
    )
    return f"<table style='{_STYLE}'>{_caption(title, note)}{body}</table>"


def html_table(title: str, headers: Sequence[str], rows: Sequence[Sequence[object]], note: str = "") -> str:
    """An HTML table with a header row, one row per entry of ``rows`` (cells through :func:`cell`)."""
    head = "".join(f"<th style='{_CELL}'>{escape(h)}</th>" for h in headers)
    text = [[c if isinstance(c, str) else cell(c) for c in r] for r in rows]
    body = "".join("<tr>" + "".join(f"<td style='{_CELL}'>{escape(c)}</td>" for c in r) + "</tr>" for r in text)
    return f"<table style='{_STYLE}'>{_caption(title, note)}<tr>{head}</tr>{body}</table>"


# -- Axes helpers of the plot methods (python-control's convention: ``ax=None`` draws on a new figure) --


def new_axes(ax: Axes | None, figsize: tuple[float, float] = (6.4, 4.2)) -> Axes:
    """``ax``, or the Axes of a new ``pyplot`` figure of ``figsize`` inches when ``ax`` is None.

    Raises :class:`pictl.InvalidParameterError` when ``ax`` is neither None nor a matplotlib Axes.
    """
    if ax is not None:
        from matplotlib.axes import Axes as _Axes  # lazy: pictl imports matplotlib only to plot

        if not isinstance(ax, _Axes):
            raise InvalidParameterError(f"ax must be a matplotlib Axes or None, got {type(ax).__name__}")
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


# -- the progress bar of long runs (rich, loaded when a bar is shown) ------------------------------------


def _interactive() -> bool:
    if "PYTEST_CURRENT_TEST" in os.environ:
        return False
    try:
        return bool(sys.stderr.isatty())
    except (AttributeError, ValueError):
        return False


class RunProgress:
    """The one progress bar of long runs (simulations, sweeps): rich, on stderr.

    Parameters
    ----------
    total : int
        Number of steps (or tasks).
    mode : bool or None
        ``False``: silent. ``True``: always show a bar. ``None`` (auto): show one
        only when the projected run time exceeds ``threshold`` seconds, stderr is a
        terminal and the code is not running under pytest.
    label : str
        Text in front of the bar.
    threshold : float
        Seconds (auto mode).
    done : int
        Steps already done when the run starts (a resumed sweep's restored tasks).
    """

    def __init__(self, total: int, mode: bool | None, label: str, threshold: float = 3.0, done: int = 0) -> None:
        self.total = max(int(total), 1)
        self.mode = mode
        self.label = label
        self.threshold = threshold
        self.done = int(done)
        self.t0 = time.perf_counter()
        self._bar: Any = None
        self._task: Any = None
        if mode is True:
            self._start()

    def _start(self) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

        self._bar = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            TextColumn("{task.completed}/{task.total}"),
            TextColumn("{task.fields[note]}"),
            TimeRemainingColumn(),
            console=Console(stderr=True),
            transient=True,
        )
        self._bar.start()
        self._task = self._bar.add_task(self.label, total=self.total, completed=self.done, note="")

    def update(self, done: int, note: str = "") -> None:
        """Report ``done`` completed steps (call every few dozen steps), with an optional ``note``."""
        self.done = int(done)
        if self._bar is None:
            if self.mode is not None or done <= 0:
                return
            elapsed = time.perf_counter() - self.t0
            if elapsed > 0.5 and elapsed * self.total / done > self.threshold and _interactive():
                self._start()
            else:
                return
        self._bar.update(self._task, completed=done, note=note)

    def advance(self, k: int, note: str = "") -> None:
        """Report ``k`` more completed steps."""
        self.update(self.done + int(k), note)

    def close(self) -> None:
        """Remove the bar (if any)."""
        if self._bar is not None:
            self._bar.stop()
            self._bar = None
