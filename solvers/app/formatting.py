"""Text formatting shared by the command line and the report: numbers, tables, Markdown cells."""

from __future__ import annotations

import math
from collections.abc import Sequence

from pictl.display import text_table as _text_table

__all__ = ["fmt", "fmt_pm", "md_cell", "num", "text_table"]


def fmt(x: float | None, digits: int = 4) -> str:
    """Fixed-point text of a float with ``digits`` decimals (``"-"`` for None, ``"nan"``)."""
    if x is None:
        return "-"
    if isinstance(x, float) and math.isnan(x):
        return "nan"
    return f"{x:.{digits}f}"


def num(x: object, digits: int = 6) -> str:
    """``fmt`` for a value that may be any real number (or None)."""
    return "-" if x is None else f"{float(x):.{digits}f}"  # type: ignore[arg-type]


def fmt_pm(re: float, im: float, digits: int = 3) -> str:
    """``"re ± im i"`` for a conjugate eigenvalue pair."""
    return f"{re:.{digits}f} ± {abs(im):.{digits}f}i"


def text_table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A plain-text table with aligned columns (for the terminal); every cell as ``str(cell)``."""
    return _text_table(headers, [[str(c) for c in r] for r in rows])


def md_cell(text: object) -> str:
    """Text safe inside a markdown table cell (pipes escaped, newlines removed)."""
    return str(text).replace("|", "\\|").replace("*", "\\*").replace("\n", " ")
