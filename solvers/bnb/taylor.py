"""The second-order enclosure: ``f(theta) <= f(c) + <G, C(theta) - C(c)> + remainder`` on a box.

``f = sum_tau w_tau PI(tau) - lam tr Sigma`` with ``w_tau, lam >= 0`` and ``G = df/dC`` at the
centre (pictl's exact gradient). Write ``E = V (C(theta) - C(c))`` (``|E|_2 <= eps``),
``Delta = Sigma(theta) - Sigma_c`` and ``DQ_k = Q_k(theta) - Q_k(c)``:

- ``log det`` is concave: ``log det Sigma <= log det Sigma_c + tr(Sigma_c^{-1} Delta)``;
- ``-log det Q >= ...`` is bounded by ``-log det Q_c - tr(Q_c^{-1} DQ) + n d^2 / (2 (1 - d))``
  with ``d = |DQ|_2 / lambda_min(Q_c) < 1`` (``x - log(1 + x) <= x^2 / (2 (1 - |x|))``);
- the parts of ``Delta`` and ``DQ_tau`` linear in ``E`` give exactly ``<G, C(theta) - C(c)>``;
  the rest solves Stein equations driven by ``E Delta R_c^T + R_c Delta E^T + E Delta E^T +
  E Sigma_c E^T`` (norm <= ``(2 eps |R_c| + eps^2) |Delta| + eps^2 |Sigma_c|``), paired with the
  adjoint solutions through ``|tr(P X)| <= |P|_* |X|_2``;
- ``|Delta|_2 <= (2 eps |R_c| + eps^2) |Sigma_c|_2 s_I`` with ``s_I >= lambda_max(Stein(R(theta), I))``
  on the box (the first-order enclosure), and
  ``|DQ_{k+1}| <= (|R_c| + eps)^2 |DQ_k| + (2 eps |R_c| + eps^2) |Q_k(c)|``.

The remainder is of second order in the box's size, so near a maximum (``G -> 0``) the bound
closes quadratically where the first-order enclosure closes linearly.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pictl import FullMatrix, Rotation

__all__ = ["linear_max", "taylor_remainder"]

Array = NDArray[np.float64]


def _h_range(p: float, q: float, lo: float, hi: float) -> tuple[float, float]:
    """Min and max of ``p cos(phi) + q sin(phi)`` over ``[lo, hi]``."""
    pts = [lo, hi]
    psi = math.atan2(q, p)
    if hi - lo >= 2.0 * math.pi:
        r = math.hypot(p, q)
        return -r, r
    k0 = math.ceil((lo - psi) / math.pi)
    k = k0
    while psi + k * math.pi <= hi:
        pts.append(psi + k * math.pi)
        k += 1
    vals = [p * math.cos(x) + q * math.sin(x) for x in pts]
    return min(vals), max(vals)


def linear_max(par: Any, G: Array, lo: Array, hi: Array, centre: Array, dev: float) -> float:
    """An upper bound of ``max_{theta in box} <G, C(theta) - C(centre)>``.

    Exact for :class:`pictl.FullMatrix` (linear) and :class:`pictl.Rotation` (``c (p cos phi +
    q sin phi)``, maximised over the interval analytically); ``|G|_* dev`` otherwise.
    """
    if isinstance(par, FullMatrix):
        g = G.ravel()
        return float(np.sum(np.maximum(g * (lo - centre), g * (hi - centre))))
    if isinstance(par, Rotation):
        p, q = float(G[0, 0] + G[1, 1]), float(G[1, 0] - G[0, 1])
        hmin, hmax = _h_range(p, q, float(lo[1]), float(hi[1]))
        top = max(c * h for c in (float(lo[0]), float(hi[0])) for h in (hmin, hmax))
        c0, phi0 = float(centre[0]), float(centre[1])
        here = c0 * (p * math.cos(phi0) + q * math.sin(phi0))
        return top - here + 1e-15 * (abs(top) + abs(here))
    return float(np.sum(np.linalg.svd(G, compute_uv=False))) * dev


def _stein(R: Array, rhs: Array) -> Array:
    n = R.shape[0]
    K = np.eye(n * n) - np.kron(R, R)
    X = np.linalg.solve(K, rhs.reshape(-1)).reshape(n, n)
    return 0.5 * (X + X.T)


def taylor_remainder(
    Rc: Array, Sigma_c: Array, D: Array, eps: float, s_one: float, weights: dict[int, float], lam: float
) -> float:
    """The second-order remainder (module docstring); ``inf`` where ``DQ`` may reach ``Q_c``'s scale."""
    n = Rc.shape[0]
    nR = float(np.linalg.norm(Rc, 2))
    lin = 2.0 * eps * nR + eps * eps
    nS = float(np.linalg.eigvalsh(Sigma_c)[-1])
    dS = lin * nS * s_one
    total = 0.0
    wsum = 0.5 * sum(weights.values())
    W = wsum * np.linalg.inv(Sigma_c) - lam * np.eye(n)
    P = _stein(Rc.T, W)
    total += float(np.sum(np.abs(np.linalg.eigvalsh(P)))) * (lin * dS + eps * eps * nS)
    if weights:
        taumax = max(weights)
        Qc = [D]
        for _ in range(taumax - 1):
            Qc.append(Rc @ Qc[-1] @ Rc.T + D)
        dQ = [0.0]
        X = []
        for k in range(taumax - 1):
            nQ = float(np.linalg.eigvalsh(Qc[k])[-1])
            X.append(lin * dQ[k] + eps * eps * nQ)
            dQ.append((nR + eps) ** 2 * dQ[k] + lin * nQ)
        powers = [np.eye(n)]
        for _ in range(taumax):
            powers.append(Rc @ powers[-1])
        for tau, w in weights.items():
            if tau == 1:
                continue
            Qt = Qc[tau - 1]
            ev = np.linalg.eigvalsh(Qt)
            d = dQ[tau - 1] / ev[0]
            if not d < 0.5:
                return math.inf
            Qi = np.linalg.inv(Qt)
            rem = 0.0
            for k in range(1, tau):  # X_k enters DQ_tau through R_c^{tau-1-k}
                Pk = powers[tau - 1 - k]
                rem += float(np.trace(Pk.T @ Qi @ Pk)) * X[k - 1]
            total += 0.5 * w * (rem + n * d * d / (2.0 * (1.0 - d)))
    return total * (1.0 + 1e-12) + 1e-14 * (1.0 + total)
