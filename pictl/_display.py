"""How result objects show themselves: one-line ``__repr__`` text and Jupyter's ``_repr_html_``.

The one home of the helpers every result type uses (pictl's loop, evaluation, fixed points and
trajectories; solvers' results, trade-off curves and sweep results): a number formatted once,
``Name(key=value, ...)`` text, and small HTML tables. Standard library and numpy only, so that
showing an object never loads anything heavy.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from html import escape as _escape

import numpy as np

__all__ = ["cell", "html_fields", "html_table", "repr_fields", "text_table"]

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
