"""A recursive blocked (BLAS-3) solver of ``K X + X K^T = C`` for upper quasi-triangular ``K``.

The Stein equations of the closed loop (Eq. 13 and its adjoint) become this Sylvester equation
through the Cayley transform of the Schur factor of ``R`` (:class:`pictl.SchurLyapunov`). The
recursion splits ``K`` into ``[[K11, K12], [0, K22]]`` (never inside a 2 x 2 block) and reduces the
work to matrix products and LAPACK ``trsyl`` calls on blocks of at most :data:`LEAF` rows
(:data:`LYAPUNOV_LEAF` for the symmetric diagonal ones; Jonsson & Kagstrom's RECSY scheme).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pictl._errors import InvalidParameterError
from pictl._lazy import sla

__all__ = ["LEAF", "LYAPUNOV_LEAF", "BlockedSylvester", "split_point"]

Array = NDArray[np.float64]

#: Blocks of the Sylvester recursion up to this size are handed to LAPACK ``trsyl`` directly.
LEAF = 64
#: Diagonal (symmetric) blocks up to this size are handed to ``trsyl``; splitting them further
#: lets the recursion compute each off-diagonal block once (``X21 = X12^T``). One forward solve,
#: measured against 64: 0.73x at n = 60, 0.86x at n = 100, 0.94-0.95x at n = 200 and 400.
LYAPUNOV_LEAF = 32


def split_point(sub: NDArray[np.bool_], lo: int, hi: int) -> int:
    """Split point of ``[lo, hi)`` near the middle that does not cut a 2 x 2 block."""
    mid = (lo + hi) // 2
    if sub[mid - 1]:  # (mid, mid-1) is the lower entry of a 2x2 block
        mid += 1
    return mid


class BlockedSylvester:
    """Recursive blocked solver of ``K X + X K^T = C`` for upper quasi-triangular ``K``.

    The recursion splits ``K`` into ``[[K11, K12], [0, K22]]`` (never inside a 2 x 2
    block) and reduces to matrix products (BLAS-3) and small ``trsyl`` calls on
    blocks of at most ``LEAF`` rows (``LYAPUNOV_LEAF`` on the diagonal; Jonsson & Kagstrom's
    RECSY scheme).
    """

    def __init__(self, K: Array) -> None:
        self.K = np.ascontiguousarray(K)
        n = K.shape[0]
        self.sub = (np.diagonal(K, -1) != 0.0) if n > 1 else np.zeros(0, dtype=bool)
        self._trsyl = sla.lapack.dtrsyl

    def _leaf(self, a0: int, a1: int, b0: int, b1: int, C: Array) -> Array:
        K = self.K
        X, scale, info = self._trsyl(K[a0:a1, a0:a1], K[b0:b1, b0:b1], C, trana="N", tranb="T")
        if info < 0:  # pragma: no cover - argument error inside LAPACK
            raise InvalidParameterError(f"trsyl rejected argument {-info}")
        return X if scale == 1.0 else X / scale

    def sylvester(self, a0: int, a1: int, b0: int, b1: int, C: Array) -> Array:
        """Solve ``K[a,a] X + X K[b,b]^T = C`` for index ranges ``a = [a0, a1)``, ``b = [b0, b1)``."""
        p, q = a1 - a0, b1 - b0
        if p <= LEAF and q <= LEAF:
            return self._leaf(a0, a1, b0, b1, C)
        K = self.K
        X = np.empty((p, q))
        if p >= q:
            m = split_point(self.sub, a0, a1)
            k = m - a0
            X[k:] = self.sylvester(m, a1, b0, b1, C[k:])
            X[:k] = self.sylvester(a0, m, b0, b1, C[:k] - K[a0:m, m:a1] @ X[k:])
        else:
            m = split_point(self.sub, b0, b1)
            k = m - b0
            X[:, k:] = self.sylvester(a0, a1, m, b1, C[:, k:])
            X[:, :k] = self.sylvester(a0, a1, b0, m, C[:, :k] - X[:, k:] @ K[b0:m, m:b1].T)
        return X

    def lyapunov(self, lo: int, hi: int, C: Array) -> Array:
        """Solve ``K[r,r] X + X K[r,r]^T = C`` for symmetric ``C``, ``r = [lo, hi)``."""
        if hi - lo <= LYAPUNOV_LEAF:
            return self._leaf(lo, hi, lo, hi, C)
        K = self.K
        m = split_point(self.sub, lo, hi)
        k = m - lo
        X = np.empty((hi - lo, hi - lo))
        X22 = self.lyapunov(m, hi, C[k:, k:])
        X[k:, k:] = X22
        K12 = K[lo:m, m:hi]
        X12 = self.sylvester(lo, m, m, hi, C[:k, k:] - K12 @ X22)
        X[:k, k:] = X12
        X[k:, :k] = X12.T
        W = K12 @ X12.T
        X[:k, :k] = self.lyapunov(lo, m, C[:k, :k] - W - W.T)
        return X

    def solve(self, C: Array) -> Array:
        """Solve ``K X + X K^T = C`` for symmetric ``C``; the result is symmetrised."""
        X = self.lyapunov(0, self.K.shape[0], C)
        return 0.5 * (X + X.T)
