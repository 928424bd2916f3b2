"""Reading a loop file's bytes safely, and describing TOML values in error messages.

Helpers of :mod:`pictl.loopfile`: :func:`read_regular_file` refuses anything but a regular
file and reads at most :data:`MAX_FILE_BYTES` + 1 bytes (so ``/dev/zero`` or a FIFO neither
blocks nor fills memory); :func:`describe` and :func:`quoted_key` keep messages short
whatever the file holds (a 4000-digit integer, a megabyte string, a key with a newline).
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

from pictl._errors import LoopFileError
from pictl.checks import describe, is_number, short

__all__ = ["MAX_FILE_BYTES", "describe", "is_number", "quoted_key", "read_regular_file", "shape_text", "short"]

#: Largest loop file read, in bytes (16 MiB; a loop file is a few hundred bytes).
MAX_FILE_BYTES = 16 * 2**20


def read_regular_file(p: Path) -> bytes:
    """The bytes of ``p``: a regular file of at most :data:`MAX_FILE_BYTES` (never blocks on a FIFO)."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(p, flags)
    except (OSError, ValueError) as exc:  # ValueError: an embedded NUL byte in the name
        raise LoopFileError(f"{p}: cannot read the loop file ({getattr(exc, 'strerror', None) or exc})") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = "a directory" if stat.S_ISDIR(mode) else "a device, FIFO or socket"
            raise LoopFileError(f"{p}: cannot read the loop file: it is {kind}, not a regular file")
        chunks: list[bytes] = []
        size = 0
        while size <= MAX_FILE_BYTES:  # read at most MAX_FILE_BYTES + 1 bytes, whatever st_size says
            chunk = os.read(fd, min(2**20, MAX_FILE_BYTES + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise LoopFileError(f"{p}: cannot read the loop file ({exc.strerror or exc})") from None
    finally:
        os.close(fd)
    if size > MAX_FILE_BYTES:
        raise LoopFileError(f"{p}: cannot read the loop file: larger than {MAX_FILE_BYTES // 2**20} MiB")
    return b"".join(chunks)


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]{1,40}")


def quoted_key(k: str) -> str:
    """A key as it may be written in the file: bare if it can be, else quoted (and cut)."""
    return k if _BARE_KEY.fullmatch(k) else short(repr(k), 40)


def shape_text(rows: int | None, cols: int | None) -> str:
    return f"{'n' if rows is None else rows} x {'m' if cols is None else cols}"
