"""The model cache of the CasADi backend: one NLP per (shape, parameterisation, tau, budgets, IPOPT options).

Light: it does not import casadi (models are built by the function passed to :func:`get_model`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from solvers.casadi.problem import Controller

if TYPE_CHECKING:  # pragma: no cover
    from solvers.casadi.model import Model, ModelSpec

__all__ = ["CACHE_STATS", "cache_info", "clear_cache", "get_model"]

_MODELS: dict[ModelSpec, Model] = {}
_MAX_MODELS = 64  # oldest dropped first (custom parameterisations are keyed by object identity)
CACHE_STATS: dict[str, float] = {"hits": 0, "misses": 0, "build_time": 0.0}


def cache_info() -> dict[str, float]:
    """Counters of the model cache: ``hits``, ``misses``, ``size``, total ``build_time`` (s)."""
    return {**CACHE_STATS, "size": len(_MODELS)}


def clear_cache() -> None:
    """Drop every cached NLP and reset the counters."""
    _MODELS.clear()
    CACHE_STATS.update(hits=0, misses=0, build_time=0.0)


def get_model(spec: ModelSpec, ctrl: Controller, build: Callable[[ModelSpec, Any], Model]) -> tuple[Model, bool]:
    """The cached model for ``spec`` (built with ``build(spec, ctrl.cexpr)`` on a miss) and whether it was a hit."""
    model = _MODELS.get(spec)
    if model is not None:
        CACHE_STATS["hits"] += 1
        return model, True
    model = build(spec, ctrl.cexpr)
    while len(_MODELS) >= _MAX_MODELS:
        del _MODELS[next(iter(_MODELS))]
    if ctrl.user is not None and ctrl.kind == "custom":
        model.keep.append(ctrl.user)  # its id is part of the key: keep it alive while cached
    _MODELS[spec] = model
    CACHE_STATS["misses"] += 1
    CACHE_STATS["build_time"] += model.build_time
    return model, False
