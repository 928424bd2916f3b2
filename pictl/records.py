"""JSON-ready plain values: the one ``to_dict`` convention of pictl's and solvers' result records.

Every ``to_dict`` in pictl and solvers returns only ``dict``, ``list``, ``str``, ``int``,
``float``, ``bool`` and ``None``, converted here once: arrays become nested lists, numpy
scalars Python numbers, enums their value, paths strings, records with a ``to_dict`` their
dictionary, other dataclasses their fields, and non-finite floats ``None`` (JSON has no NaN or
infinity), so that ``json.dumps(record.to_dict(), allow_nan=False)`` works for every record.
Formatting for people (tables, text, CSV) is the application's (:mod:`solvers.app`).
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Collection, Mapping, Sequence
from pathlib import PurePath
from typing import Any

import numpy as np

__all__ = ["plain", "record_dict"]


def record_dict(record: Any, skip: Collection[str] = ()) -> dict[str, Any]:
    """The fields of the dataclass ``record`` as a JSON-ready dictionary (a ``to_dict`` body).

    Parameters
    ----------
    record : dataclass instance
    skip : collection of str, optional
        Field names to leave out (internal state).
    """
    return {f.name: plain(getattr(record, f.name)) for f in dataclasses.fields(record) if f.name not in skip}


def plain(x: Any) -> Any:
    """``x`` as JSON-ready plain Python values (see the module docstring).

    Parameters
    ----------
    x : object
        A record, mapping, sequence, array or scalar.

    Returns
    -------
    object
        ``dict``/``list``/``str``/``int``/``float``/``bool``/``None``; a value of any other
        type is returned as it is.
    """
    if x is None or isinstance(x, (str, bool)):
        return x
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, enum.Enum):
        return plain(x.value)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, np.ndarray):
        return plain(x.tolist())
    if isinstance(x, Mapping):
        return {str(k): plain(v) for k, v in x.items()}
    if isinstance(x, PurePath):
        return str(x)
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    to_dict = getattr(x, "to_dict", None)
    if callable(to_dict) and not isinstance(x, type):
        return plain(to_dict())
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return record_dict(x)
    if isinstance(x, Sequence):
        return [plain(v) for v in x]
    return x
