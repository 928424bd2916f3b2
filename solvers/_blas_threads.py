"""Run small dense linear algebra on one BLAS thread (``threadpoolctl``).

The Newton solver makes thousands of BLAS calls on matrices of size n <= ~100. With
OpenBLAS's default of one thread per core, each call wakes and synchronises the thread
pool; on a busy 2-core machine that made a 20 x 20 solve 70x slower (3.1 s against
0.04 s). :func:`single_blas_thread` limits every loaded BLAS for the duration of a block
(about 0.7 ms to enter, once per solve).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from threadpoolctl import threadpool_limits

__all__ = ["single_blas_thread"]


@contextlib.contextmanager
def single_blas_thread() -> Iterator[None]:
    """Context manager: one BLAS thread inside, the previous setting restored after."""
    with threadpool_limits(limits=1, user_api="blas"):
        yield
