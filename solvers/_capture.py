"""Capture what C libraries print on the process's standard output (file descriptor 1).

IPOPT writes to fd 1 directly (its banner, and its help text when it rejects an option),
past ``sys.stdout``. :func:`captured_stdout` points fd 1 at a temporary file for the
duration of a block and hands back what was written, so nothing leaks into the caller's
output.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator

__all__ = ["Captured", "captured_stdout"]


class Captured:
    """What was written to fd 1 inside :func:`captured_stdout` (``text``, filled on exit)."""

    def __init__(self) -> None:
        self.text = ""


@contextlib.contextmanager
def captured_stdout(enabled: bool = True) -> Iterator[Captured]:
    """Context manager: fd-level capture of standard output (a no-op when ``enabled`` is False)."""
    box = Captured()
    if not enabled:
        yield box
        return
    try:
        fd = sys.stdout.fileno() if hasattr(sys.stdout, "fileno") else 1
    except (OSError, ValueError):  # a replaced sys.stdout without a descriptor
        fd = 1
    sys.stdout.flush()
    saved = os.dup(fd)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            yield box
        finally:
            with contextlib.suppress(OSError, ValueError):
                sys.stdout.flush()
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            box.text = tmp.read().decode("utf-8", errors="replace")
