"""Data types of the reproduction report: one :class:`CaseResult` per paper case."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Comparison", "CaseResult", "CaseContext", "fmt", "fmt_pm", "jsonable", "text_table"]

#: Verdicts a comparison row can carry.
AGREES, DIFFERS, CHECK = "agrees", "differs", "check"


@dataclass(frozen=True)
class Comparison:
    """One row of a case table: the paper's printed value beside the computed one.

    Attributes
    ----------
    quantity : str
        What is compared (with the equation or figure it comes from).
    paper : str
        The value or claim as printed in the paper.
    computed : str
        What pictl computes.
    agrees : bool
        Whether the two agree to the paper's printed precision.
    note : str
        The explanation of a difference (required when ``agrees`` is False), or how it was checked.
    """

    quantity: str
    paper: str
    computed: str
    agrees: bool
    note: str = ""

    @property
    def verdict(self) -> str:
        """``"agrees"`` or ``"differs"``."""
        return AGREES if self.agrees else DIFFERS

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "quantity": self.quantity,
            "paper": self.paper,
            "computed": self.computed,
            "verdict": self.verdict,
            "note": self.note,
        }


@dataclass
class CaseResult:
    """Outcome of one reproduction case.

    Attributes
    ----------
    name : str
        Case name as on the command line (``"magic-circle"``).
    title : str
        Section heading (``"Sec 4.3 The magic circle world"``).
    data : dict
        JSON payload; its keys are merged into the output of ``pictl reproduce --json``.
    comparisons : list of Comparison
        The table of the case.
    summary : str
        A short markdown paragraph: what was computed and how.
    figure : Path or None
        The PNG written for the case (when an output directory was given).
    seconds : float
        Wall time.
    skipped : str or None
        Why the case could not run (a module it needs is missing), else None.
    """

    name: str
    title: str
    data: dict[str, Any] = field(default_factory=dict)
    comparisons: list[Comparison] = field(default_factory=list)
    summary: str = ""
    figure: Path | None = None
    seconds: float = 0.0
    skipped: str | None = None

    @property
    def n_differences(self) -> int:
        """Number of rows flagged as differing."""
        return sum(not c.agrees for c in self.comparisons)


@dataclass(frozen=True)
class CaseContext:
    """What every case function receives.

    Attributes
    ----------
    out : Path or None
        Directory for figures (None: compute only).
    seed : int
        Seed for every random draw of the case.
    """

    out: Path | None = None
    seed: int = 0

    def figure_path(self, name: str) -> Path | None:
        """``out / name`` (creating ``out``), or None without an output directory."""
        if self.out is None:
            return None
        self.out.mkdir(parents=True, exist_ok=True)
        return self.out / name


def fmt(x: float | None, digits: int = 4) -> str:
    """Fixed-point text of a float with ``digits`` decimals (``"-"`` for None, ``"nan"``)."""
    if x is None:
        return "-"
    if isinstance(x, float) and math.isnan(x):
        return "nan"
    return f"{x:.{digits}f}"


def fmt_pm(re: float, im: float, digits: int = 3) -> str:
    """``"re ± im i"`` for a conjugate eigenvalue pair."""
    return f"{re:.{digits}f} ± {abs(im):.{digits}f}i"


def jsonable(x: Any) -> Any:
    """Convert numpy scalars / arrays / tuples / paths inside ``x`` to plain JSON types."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, Sequence) and not isinstance(x, str):
        return [jsonable(v) for v in x]
    return x


def text_table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A plain-text table with aligned columns (for the terminal)."""
    cells = [[str(h) for h in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[j]) for r in cells) for j in range(len(headers))]
    def line(r: list[str]) -> str:
        return "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip()
    sep = "  ".join("-" * w for w in widths)
    return "\n".join([line(cells[0]), sep] + [line(r) for r in cells[1:]])
