"""Shared test helpers: seeded random covariances (random loops come from ``pictl.random_loop``).

Importable from every test module as ``helpers`` (``pythonpath = ["tests"]`` in pyproject.toml).
"""

from __future__ import annotations

import numpy as np


def random_spd(rng: np.random.Generator, n: int, spread: float = 1.0) -> np.ndarray:
    """A random symmetric positive definite ``n x n`` matrix with eigenvalues in ``[e^-spread, e^spread]``."""
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return (Q * np.exp(rng.uniform(-spread, spread, n))) @ Q.T
