"""Exit codes and argparse helpers shared by the ``pictl`` subcommands."""

from __future__ import annotations

import argparse
import textwrap

from pictl.checks import MAX_TAU

__all__ = [
    "EXIT_GOAL",
    "EXIT_INPUT",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "formatter",
    "lead_time",
    "nonneg_int",
    "positive_int",
    "wrap",
]

#: 0 success; 1 a solve or check that did not reach its goal; 2 bad input; 130 Ctrl-C.
EXIT_OK, EXIT_GOAL, EXIT_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def formatter(prog: str) -> argparse.HelpFormatter:
    """The help formatter of every subcommand (descriptions kept as written, 100 columns)."""
    return argparse.RawDescriptionHelpFormatter(prog, max_help_position=30, width=100)


def wrap(text: str) -> str:
    """A help paragraph folded to 96 columns."""
    return textwrap.fill(" ".join(text.split()), width=96, break_on_hyphens=False)


def _integer_at_least(text: str, minimum: int) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < minimum:
        raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {v}")
    return v


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    return _integer_at_least(text, 1)


def nonneg_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    return _integer_at_least(text, 0)


def seconds(text: str) -> float:
    """argparse type: a time limit in seconds, a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds > 0, got {text!r}")
    return v


def lead_time(text: str) -> int:
    """argparse type: a PI lead time tau, an integer from 1 to ``MAX_TAU``."""
    v = positive_int(text)
    if v > MAX_TAU:
        raise argparse.ArgumentTypeError(f"expected an integer from 1 to {MAX_TAU}, got {v}")
    return v
