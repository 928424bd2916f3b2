"""Functions the sweep tests run on dask workers (importable there: the tests put this folder on PYTHONPATH)."""

from __future__ import annotations

import time


def slow_square(x: int, seconds: float) -> int:
    """``x * x`` after sleeping ``seconds`` (a task long enough to kill its worker mid-sweep)."""
    time.sleep(seconds)
    return x * x


def fail(text: str) -> None:
    """Raise ``RuntimeError(text)`` (a task that fails)."""
    raise RuntimeError(text)


def interrupt(pid: int, delay: float) -> None:
    """Send SIGINT (a Ctrl-C) to process ``pid`` after ``delay`` seconds."""
    import os
    import signal

    time.sleep(delay)
    os.kill(pid, signal.SIGINT)
