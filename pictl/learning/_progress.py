"""A rich progress bar that appears only for runs longer than a few seconds."""

from __future__ import annotations

import os
import sys
import time
from typing import Any

__all__ = ["RunProgress"]


def _interactive() -> bool:
    if "PYTEST_CURRENT_TEST" in os.environ:
        return False
    try:
        return bool(sys.stderr.isatty())
    except (AttributeError, ValueError):
        return False


class RunProgress:
    """Progress reporting for a loop of ``total`` steps.

    Parameters
    ----------
    total : int
        Number of steps.
    mode : bool or None
        ``False``: silent. ``True``: always show a bar. ``None`` (auto): show one
        only when the projected run time exceeds ``threshold`` seconds, stderr is a
        terminal and the code is not running under pytest.
    label : str
        Text in front of the bar.
    threshold : float
        Seconds (auto mode).
    """

    def __init__(self, total: int, mode: bool | None, label: str, threshold: float = 3.0) -> None:
        self.total = max(int(total), 1)
        self.mode = mode
        self.label = label
        self.threshold = threshold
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
            TimeRemainingColumn(),
            console=Console(stderr=True),
            transient=True,
        )
        self._bar.start()
        self._task = self._bar.add_task(self.label, total=self.total)

    def update(self, done: int) -> None:
        """Report ``done`` completed steps (call every few dozen steps)."""
        if self._bar is None:
            if self.mode is not None or done <= 0:
                return
            elapsed = time.perf_counter() - self.t0
            if elapsed > 0.5 and elapsed * self.total / done > self.threshold and _interactive():
                self._start()
            else:
                return
        self._bar.update(self._task, completed=done)

    def close(self) -> None:
        """Remove the bar (if any)."""
        if self._bar is not None:
            self._bar.stop()
            self._bar = None
