"""Closed forms for 2 x 2 loops that stay accurate up to the stability boundary (Eq. 12, 13).

:func:`boundary_factors_2x2` gives ``1 + det - tr``, ``1 + det + tr`` and ``1 - det`` of
``R`` (the factors of the Stein operator's determinant and of the Jury test) without
cancellation, with an error-free (Dekker/Knuth) fix-up where the products cancel anyway;
:func:`stein_2x2` is the stationary covariance of a stack of 2 x 2 loops in whitened
coordinates. Both are vectorised over stacks.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["boundary_factors_2x2", "stein_2x2"]

Array = NDArray[np.float64]

_SPLIT = 134217729.0  # 2^27 + 1, Dekker's splitting constant

#: Rows whose boundary factors lose more than about 10 bits to cancellation (relative error
#: above about 2e-13) are recomputed with error-free products (Dekker) and sums (Knuth).
_CANCEL = 1024.0


def _two_sum(x: Array, y: Array) -> tuple[Array, Array]:
    """``s + e = x + y`` exactly (Knuth's TwoSum)."""
    s = x + y
    bp = s - x
    return s, (x - (s - bp)) + (y - bp)


def _two_prod(x: Array, y: Array) -> tuple[Array, Array]:
    """``p + e = x * y`` exactly (Dekker's TwoProduct; entries are at most 1e100)."""
    p = x * y
    cx = _SPLIT * x
    xh = cx - (cx - x)
    xl = x - xh
    cy = _SPLIT * y
    yh = cy - (cy - y)
    yl = y - yh
    return p, ((xh * yh - p) + xh * yl + xl * yh) + xl * yl


def _shifted_product(one: float, a: Array, d: Array, bc: Array, bc_err: Array) -> Array:
    """``(one + a)(one + d) - bc`` (``one`` is +1 or -1 applied to ``a, d``) with compensation."""
    sa, ea = _two_sum(np.ones_like(a), one * a)
    sd, ed = _two_sum(np.ones_like(d), one * d)
    p, e = _two_prod(sa, sd)
    return (p - bc) + ((e - bc_err) + (sa * ed + ea * sd))


def boundary_factors_2x2(a: Array, b: Array, c: Array, d: Array) -> tuple[Array, Array, Array]:
    """``1 + det - tr``, ``1 + det + tr`` and ``1 - det`` of ``[[a, b], [c, d]]``, accurately.

    These are ``chi(1)``, ``chi(-1)`` and ``1 - lambda_1 lambda_2`` of the characteristic
    polynomial: the factors of the Stein operator's determinant
    ``(1 - det) (1 + det - tr) (1 + det + tr)`` (Jury test: all three positive iff the
    spectral radius is below 1). Computed as ``(1 - a)(1 - d) - bc``,
    ``(1 + a)(1 + d) - bc`` and ``1 - ad + bc``; the first two have no cancellation near the
    stability boundary for moderate entries (``1 - a`` is exact there), and every entry
    whose factors fall below ``1/1024`` of the size of their terms (cancellation: near the
    boundary, or large non-normal ``b c``) is recomputed with error-free transformations,
    so the factors keep their relative accuracy up to the boundary.
    """
    if np.ndim(a) == 0 and np.ndim(b) == 0 and np.ndim(c) == 0 and np.ndim(d) == 0:
        out = boundary_factors_2x2(*(np.array([v], dtype=float) for v in (a, b, c, d)))
        return out[0][0], out[1][0], out[2][0]
    a, b, c, d = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (a, b, c, d)))
    bc = b * c
    ad = a * d
    hm = 1.0 - a
    hm *= 1.0 - d
    hm -= bc  # (1 - a)(1 - d) - bc
    hp = 1.0 + a
    hp *= 1.0 + d
    hp -= bc  # (1 + a)(1 + d) - bc
    q = 1.0 - ad
    q += bc  # 1 - (ad - bc)
    # every product above is at most `size` in magnitude; a factor far below it lost digits
    size = np.abs(a)
    size += 1.0
    ad = np.abs(d)
    ad += 1.0
    size *= ad
    size += np.abs(bc)
    size *= 1.0 / _CANCEL
    low = np.minimum(hm, hp)
    np.minimum(low, q, out=low)
    bad = low < size
    if np.any(bad):
        idx = np.nonzero(bad)
        aa, bb, cc, dd = (v[idx] for v in (a, b, c, d))
        pbc, ebc = _two_prod(bb, cc)
        hm[idx] = _shifted_product(-1.0, aa, dd, pbc, ebc)
        hp[idx] = _shifted_product(1.0, aa, dd, pbc, ebc)
        pad, ead = _two_prod(aa, dd)
        u = 1.0 - pad  # exact where it matters (pad near 1, Sterbenz)
        q[idx] = (u + pbc) + (ebc - ead)
    return hm, hp, q


def stein_2x2(R: Array, D: Array) -> Array:
    """Closed-form stationary covariance for a stack of 2 x 2 loops (Eq. 13).

    Solves ``Sigma = R Sigma R^T + D`` for each ``R[..., :, :]`` in whitened
    coordinates: with ``D = L L^T`` and ``Rw = L^{-1} R L = (t/2) I + S + w J``
    (``t = tr R``, ``S`` symmetric traceless, ``J = [[0, 1], [-1, 0]]``), Cayley-Hamilton
    applied to ``Sigma_w = sum_k Rw^k Rw^kT`` (Eq. 12) gives

        Sigma_w = c0 I + (t / h) S - 2 (1 + p) w / ((1 - p) h) S J,
        c0 = 1 / (1 - p) + (1 + p) g2 / (2 (1 - p) h),

    with ``p = det R``, ``h = (1 + p)^2 - t^2`` and ``g2 = |Rw|_F^2 - 2 p = 2 |S|_F^2``;
    then ``Sigma = L Sigma_w L^T``. The factors
    ``1 - p``, ``1 + p - t`` and ``1 + p + t`` come from :func:`boundary_factors_2x2`,
    so the result keeps its relative accuracy up to the stability boundary.

    Parameters
    ----------
    R, D : ndarray, shape (..., 2, 2)
        Broadcastable stacks; ``D`` symmetric. Where ``D`` is not positive definite (no
        whitening exists), Cramer's rule on the 3 x 3 system of ``(s11, s12, s22)`` is used.

    Returns
    -------
    ndarray, shape (..., 2, 2)
    """
    shape = np.broadcast_shapes(R.shape, D.shape)
    a, b = R[..., 0, 0], R[..., 0, 1]
    c, d = R[..., 1, 0], R[..., 1, 1]
    d11, d12, d22 = D[..., 0, 0], 0.5 * (D[..., 0, 1] + D[..., 1, 0]), D[..., 1, 1]
    definite = (d11 > 0.0) & (d11 * d22 - d12 * d12 > 1e-12 * d11 * d22)
    if not np.all(definite):  # the whitening needs D > 0; Cramer's rule takes any D
        cr = _stein_2x2_cramer(R, D)
        if not np.any(definite):
            return cr
        wh = stein_2x2(R, np.where(definite[..., None, None], D, np.eye(2)))
        return np.where(np.broadcast_to(definite[..., None, None], shape), wh, cr)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        l1 = np.sqrt(d11)
        l2 = d12 / l1
        l3 = np.sqrt((d11 * d22 - d12 * d12) / d11)
        # Rw = L^{-1} R L with L = [[l1, 0], [l2, l3]]
        r11 = a + b * l2 / l1
        r12 = b * l3 / l1
        r21 = (c * l1 + d * l2 - l2 * r11) / l3
        r22 = d - b * l2 / l1
        x = r11 - r22
        y = r12 + r21
        w = 0.5 * (r12 - r21)
        hm, hp, q = boundary_factors_2x2(a, b, c, d)
        h = hm * hp
        p1 = 2.0 - q  # 1 + det
        g2 = x * x + y * y
        c0 = 1.0 / q + p1 * g2 / (2.0 * q * h)
        c1 = (a + d) / h
        c2 = -2.0 * p1 * w / (q * h)
        s11 = c0 + 0.5 * (c1 * x - c2 * y)
        s12 = 0.5 * (c1 * y + c2 * x)
        s22 = c0 - 0.5 * (c1 * x - c2 * y)
        # Sigma = L Sigma_w L^T
        x1 = l1 * l1 * s11
        x2 = l1 * (l2 * s11 + l3 * s12)
        x3 = l2 * l2 * s11 + 2.0 * l2 * l3 * s12 + l3 * l3 * s22
    out = np.empty(shape, dtype=float)
    out[..., 0, 0] = x1
    out[..., 0, 1] = x2
    out[..., 1, 0] = x2
    out[..., 1, 1] = x3
    return out


def _stein_2x2_cramer(R: Array, D: Array) -> Array:
    """Cramer's rule on the 3 x 3 system of ``(s11, s12, s22)``: any symmetric ``D`` (also singular)."""
    a, b = R[..., 0, 0], R[..., 0, 1]
    c, d = R[..., 1, 0], R[..., 1, 1]
    # M = I - A with A acting on (s11, s12, s22)
    m11, m12, m13 = (1.0 - a) * (1.0 + a), -2.0 * a * b, -b * b
    m21, m22, m23 = -a * c, 1.0 - (a * d + b * c), -b * d
    m31, m32, m33 = -c * c, -2.0 * c * d, (1.0 - d) * (1.0 + d)
    y1, y2, y3 = D[..., 0, 0], D[..., 0, 1], D[..., 1, 1]
    c11 = m22 * m33 - m23 * m32
    c12 = m23 * m31 - m21 * m33
    c13 = m21 * m32 - m22 * m31
    det = m11 * c11 + m12 * c12 + m13 * c13
    x1 = (y1 * c11 + m12 * (y3 * m23 - y2 * m33) + m13 * (y2 * m32 - y3 * m22)) / det
    x2 = (m11 * (y2 * m33 - m23 * y3) + y1 * (m23 * m31 - m21 * m33) + m13 * (m21 * y3 - y2 * m31)) / det
    x3 = (m11 * (m22 * y3 - y2 * m32) + m12 * (y2 * m31 - m21 * y3) + y1 * (m21 * m32 - m22 * m31)) / det
    out = np.empty(np.broadcast_shapes(R.shape, D.shape), dtype=float)
    out[..., 0, 0] = x1
    out[..., 0, 1] = x2
    out[..., 1, 0] = x2
    out[..., 1, 1] = x3
    return out
