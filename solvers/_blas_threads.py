"""Run small dense linear algebra on one BLAS thread.

The Newton solver makes thousands of BLAS calls on matrices of size n <= ~100. With
OpenBLAS's default of one thread per core, each call wakes and synchronises the thread
pool; on a busy 2-core machine that made a 20 x 20 solve 70x slower (3.1 s against
0.04 s). :func:`single_blas_thread` limits the pool for the duration of a block, with
``threadpoolctl`` when it is installed, else through OpenBLAS's own
``*_set_num_threads`` entry points found among the loaded libraries, else not at all.
"""

from __future__ import annotations

import contextlib
import ctypes
from collections.abc import Iterator
from typing import Any

__all__ = ["single_blas_thread"]

_SETTERS: list[tuple[Any, Any]] | None = None
_NAMES = (
    ("scipy_openblas_set_num_threads64_", "scipy_openblas_get_num_threads64_"),
    ("scipy_openblas_set_num_threads", "scipy_openblas_get_num_threads"),
    ("openblas_set_num_threads64_", "openblas_get_num_threads64_"),
    ("openblas_set_num_threads", "openblas_get_num_threads"),
)


def _openblas_setters() -> list[tuple[Any, Any]]:
    """(set, get) function pairs of every OpenBLAS loaded in this process (Linux only)."""
    global _SETTERS
    if _SETTERS is not None:
        return _SETTERS
    found: list[tuple[Any, Any]] = []
    paths: set[str] = set()
    try:
        with open("/proc/self/maps", encoding="utf-8") as fh:
            for line in fh:
                parts = line.split()
                name = parts[-1].rsplit("/", 1)[-1].lower() if len(parts) >= 6 else ""
                if "openblas" in name and ".so" in name:
                    paths.add(parts[-1])
    except OSError:
        paths = set()
    for path in sorted(paths):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for set_name, get_name in _NAMES:
            setter = getattr(lib, set_name, None)
            getter = getattr(lib, get_name, None)
            if setter is not None and getter is not None:
                setter.argtypes = [ctypes.c_int]
                setter.restype = None
                getter.argtypes = []
                getter.restype = ctypes.c_int
                found.append((setter, getter))
                break
    _SETTERS = found
    return found


@contextlib.contextmanager
def single_blas_thread() -> Iterator[None]:
    """Context manager: one BLAS thread inside, the previous setting restored after."""
    try:
        import threadpoolctl  # type: ignore[import-not-found]
    except ImportError:
        threadpoolctl = None
    if threadpoolctl is not None:
        with threadpoolctl.threadpool_limits(limits=1, user_api="blas"):
            yield
        return
    pairs = _openblas_setters()
    saved = []
    for setter, getter in pairs:
        try:
            saved.append((setter, int(getter())))
            setter(1)
        except (OSError, ValueError):  # pragma: no cover - foreign ABI
            continue
    try:
        yield
    finally:
        for setter, n in saved:
            setter(n)
