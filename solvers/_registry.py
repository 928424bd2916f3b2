"""Backend registry: which optimisation backends are installed, found without importing them."""

from __future__ import annotations

import importlib
import importlib.util
from types import ModuleType

from pictl import InvalidParameterError

__all__ = ["BACKENDS", "available", "backend_module"]

#: backend name -> (python module implementing it, third-party packages it needs)
BACKENDS: dict[str, tuple[str, tuple[str, ...]]] = {
    "casadi": ("solvers.casadi_backend", ("casadi",)),
    "cvxpy": ("solvers.cvxpy_backend", ("cvxpy", "clarabel")),
}


def available() -> dict[str, bool]:
    """Installed state of every backend, checked with ``find_spec`` (nothing is imported)."""
    return {
        name: all(importlib.util.find_spec(pkg) is not None for pkg in pkgs) for name, (_, pkgs) in BACKENDS.items()
    }


def backend_module(name: str) -> ModuleType:
    """Import and return the module of backend ``name``.

    Raises
    ------
    InvalidParameterError
        Unknown backend, or its packages are not installed.
    """
    if not isinstance(name, str) or name not in BACKENDS:
        raise InvalidParameterError(f"backend must be one of {sorted(BACKENDS)} or 'auto', got {name!r:.40}")
    if not available()[name]:
        raise InvalidParameterError(f"backend {name!r} needs {BACKENDS[name][1]}, which are not installed")
    return importlib.import_module(BACKENDS[name][0])
