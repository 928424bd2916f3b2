"""Fixtures for the learning tests: small loops where the paper's formulas are exact or clearly not."""

from __future__ import annotations

import numpy as np
import pytest

import pictl


@pytest.fixture
def normal_loop() -> pictl.LinearLoop:
    """T = 0.3 U(0.4), V = 1.5 U(0.3) (a scaled rotation), D = 0.7 I: R = T + V c U(phi) stays normal."""
    V = 1.5 * pictl.rotation(0.3)
    return pictl.LinearLoop(0.3 * pictl.rotation(0.4), V, 0.35 * np.eye(2), 0.35 / 2.25 * np.eye(2))


@pytest.fixture
def normal_C() -> np.ndarray:
    """A controller with a normal, stable closed loop in ``normal_loop``."""
    return 0.2 * pictl.rotation(0.9)


@pytest.fixture
def general_loop() -> pictl.LinearLoop:
    """A 3 x 2 loop with anisotropic sensor and motor noise (nothing normal about it)."""
    rng = np.random.default_rng(11)
    T = rng.standard_normal((3, 3))
    T *= 0.4 / np.linalg.norm(T, 2)
    V = rng.standard_normal((3, 2))
    A = rng.standard_normal((3, 3))
    return pictl.LinearLoop(T, V, 0.2 * np.eye(3) + 0.1 * A @ A.T, np.diag([0.3, 0.1]))


@pytest.fixture
def general_C(general_loop: pictl.LinearLoop) -> np.ndarray:
    """A small stabilising controller for ``general_loop``."""
    return 0.05 * np.random.default_rng(12).standard_normal((2, 3))
