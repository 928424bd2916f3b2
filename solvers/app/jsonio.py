"""The one JSON converter of the application: numpy values, tuples, paths and enums to plain JSON."""

from __future__ import annotations

import enum
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

__all__ = ["emit_json", "jsonable"]


def jsonable(x: Any) -> Any:
    """Convert numpy scalars / arrays / tuples / paths / enums inside ``x`` to plain JSON types.

    Non-finite floats become None (JSON has no NaN or infinity).
    """
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, enum.Enum):
        return jsonable(x.value)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, Sequence) and not isinstance(x, str):
        return [jsonable(v) for v in x]
    return x


def emit_json(obj: Any, stream: TextIO) -> None:
    """Write ``jsonable(obj)`` to ``stream`` as indented JSON and a newline."""
    json.dump(jsonable(obj), stream, indent=2, allow_nan=False)
    stream.write("\n")
