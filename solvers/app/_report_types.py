"""Data types of the reproduction report: one :class:`CaseResult` per paper case."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["CASE_TITLES", "CaseContext", "CaseResult", "Comparison"]

#: Case name (command line) -> report title, in report order.
CASE_TITLES: dict[str, str] = {
    "oscillator": "Sec 4.1 Controlling a random world",
    "resonance": "Sec 4.2 Resonance",
    "magic-circle": "Sec 4.3 The magic circle world",
    "multistep": "Sec 5 PI over several time steps (Fig. 2)",
    "learning": "Sec 4.2.2 and 6 Learning rules",
    "crosscheck": "Cross-check of learning-rule fixed points",
    "lqr": "LQR beside the PI optimum",
}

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
