"""Native solver code (Clarabel's Rust, IPOPT's C++) kept off the user's terminal.

Native solvers write to the process's file descriptors 1 and 2 directly, and a Rust panic
in Clarabel surfaces as ``pyo3_runtime.PanicException``, a ``BaseException`` that
``except Exception`` misses. :func:`run_native` runs a callable with both descriptors
captured and turns every failure other than an interrupt into a :class:`NativeFailure`
carrying the captured text, so a backend can report it as a failed status.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator
from typing import TypeVar

__all__ = ["Interrupts", "NativeFailure", "captured_output", "interrupts_noted", "run_native"]

R = TypeVar("R")

#: Captured native output kept in a failure message, in characters.
_KEEP = 2000


class NativeFailure(RuntimeError):
    """A native solver raised (or panicked); ``output`` is what it printed meanwhile."""

    def __init__(self, message: str, output: str) -> None:
        super().__init__(message)
        self.output = output


@contextlib.contextmanager
def captured_output(enabled: bool = True) -> Iterator[list[str]]:
    """Redirect file descriptors 1 and 2 to a temporary file; yields a list that receives the text.

    With ``enabled=False`` (a ``verbose`` solve) nothing is redirected.
    """
    box: list[str] = []
    if not enabled:
        yield box
        return
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    saved = [os.dup(1), os.dup(2)]
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        try:
            os.dup2(tmp.fileno(), 1)
            os.dup2(tmp.fileno(), 2)
            yield box
        finally:
            for stream in (sys.stdout, sys.stderr):
                with contextlib.suppress(Exception):
                    stream.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            tmp.seek(0)
            box.append(tmp.read().decode("utf-8", errors="replace"))


def run_native(fn: Callable[[], R], *, verbose: bool = False, what: str = "solver") -> R:
    """Call ``fn()`` with native output captured (unless ``verbose``).

    Raises
    ------
    KeyboardInterrupt, SystemExit
        Passed through unchanged: Ctrl-C stops the whole solve.
    NativeFailure
        Any other exception, including a Rust panic; its message names ``what`` and the
        original error, ``output`` holds the last of the captured text.
    """
    with captured_output(not verbose) as box:
        try:
            return fn()
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException as exc:  # noqa: BLE001 - a Rust panic is a BaseException
            err = exc
    out = box[0][-_KEEP:] if box else ""
    kind = type(err).__name__
    raise NativeFailure(f"{what} failed ({kind}: {str(err)[:300]})", out) from err


class Interrupts:
    """Whether Ctrl-C (SIGINT) arrived while native code ran (see :func:`interrupts_noted`)."""

    def __init__(self) -> None:
        self.count = 0

    def check(self) -> None:
        """Raise :class:`KeyboardInterrupt` if an interrupt arrived."""
        if self.count:
            raise KeyboardInterrupt


@contextlib.contextmanager
def interrupts_noted() -> Iterator[Interrupts]:
    """Note every SIGINT while the block runs, then behave as Python would.

    Native solvers (IPOPT inside CasADi) catch the ``KeyboardInterrupt`` that Python's
    handler raises and report a failed iteration instead, so a multistart would go on.
    Inside this block the handler records the interrupt before raising; callers call
    ``check()`` after each native call so that Ctrl-C stops the whole solve at once.
    Outside the main thread (where signal handlers cannot be set) it only yields.
    """
    note = Interrupts()
    if threading.current_thread() is not threading.main_thread():
        yield note
        return
    previous = signal.getsignal(signal.SIGINT)

    def handler(signum: int, frame: object) -> None:
        note.count += 1
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)
    try:
        yield note
    finally:
        signal.signal(signal.SIGINT, previous)
    note.check()
