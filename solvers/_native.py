"""Native solver code (Clarabel's Rust, IPOPT's C++) kept off the user's terminal.

Native solvers write to the process's file descriptors 1 and 2 directly, and a Rust panic
in Clarabel surfaces as ``pyo3_runtime.PanicException``, a ``BaseException`` that
``except Exception`` misses. :func:`run_native` runs a callable with both descriptors
captured and turns every failure other than an interrupt into a :class:`NativeFailure`
carrying the captured text, so a backend can report it as a failed status.
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator
from typing import TypeVar

__all__ = ["Captured", "Interrupts", "NativeFailure", "captured_output", "interrupts_noted", "run_native"]

R = TypeVar("R")

#: Captured native output kept in a failure message, in characters.
_KEEP = 2000


class NativeFailure(RuntimeError):
    """A native solver raised (or panicked); ``output`` is what it printed meanwhile."""

    def __init__(self, message: str, output: str) -> None:
        super().__init__(message)
        self.output = output


class Captured:
    """What native code wrote to fds 1 and 2 inside :func:`captured_output` (``text``, filled on exit)."""

    def __init__(self) -> None:
        self.text = ""


@contextlib.contextmanager
def captured_output(enabled: bool = True) -> Iterator[Captured]:
    """Point standard output and error (at the descriptor level) at a temporary file.

    Native libraries write past ``sys.stdout``/``sys.stderr``; this catches them too. With
    ``enabled=False`` (a ``verbose`` solve) nothing is redirected.
    """
    box = Captured()
    if not enabled:
        yield box
        return
    fds = [1, 2]  # native code writes to these descriptors, whatever sys.stdout is now
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    saved = [os.dup(fd) for fd in fds]
    py_text = io.StringIO()  # CasADi's bindings print through sys.stdout, not the descriptors
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        try:
            for fd in fds:
                os.dup2(tmp.fileno(), fd)
            with contextlib.redirect_stdout(py_text), contextlib.redirect_stderr(py_text):
                yield box
        finally:
            for stream in (sys.stdout, sys.stderr):
                with contextlib.suppress(Exception):
                    stream.flush()
            for fd, copy in zip(fds, saved, strict=True):
                os.dup2(copy, fd)
                os.close(copy)
            tmp.seek(0)
            box.text = py_text.getvalue() + tmp.read().decode("utf-8", errors="replace")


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
    with captured_output(not verbose) as printed:
        try:
            return fn()
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException as exc:  # noqa: BLE001 - a Rust panic is a BaseException
            err = exc
    out = printed.text[-_KEEP:]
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
