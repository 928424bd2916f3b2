"""pictl.records: the one to_dict convention (JSON-ready, NaN as None)."""

from __future__ import annotations

import dataclasses
import enum
import json
import math
from pathlib import Path

import numpy as np

import pictl
from pictl.records import plain, record_dict


class _Colour(enum.Enum):
    RED = "red"


@dataclasses.dataclass
class _Inner:
    x: float
    state: object = None


@dataclasses.dataclass
class _Outer:
    inner: _Inner
    values: np.ndarray
    state: object


def test_plain_converts_every_kind_once() -> None:
    got = plain({
        "a": np.array([[1.0, np.nan], [np.inf, -2.5]]), "b": (np.int64(3), np.float32(0.5), np.bool_(True)),
        "c": _Colour.RED, "d": Path("x/y.json"), 4: None, "e": float("-inf"), "f": "text",
    })
    assert got == {"a": [[1.0, None], [None, -2.5]], "b": [3, 0.5, True], "c": "red", "d": "x/y.json",
                   "4": None, "e": None, "f": "text"}
    json.dumps(got, allow_nan=False)
    assert isinstance(got["b"][0], int) and isinstance(got["b"][2], bool)


def test_records_use_their_to_dict_and_skip_internal_state() -> None:
    rec = _Outer(_Inner(math.nan), np.arange(3.0), state=object())
    assert record_dict(rec, skip=("state",)) == {"inner": {"x": None, "state": None}, "values": [0.0, 1.0, 2.0]}
    loop = pictl.random_loop(3, 1, seed=0, spectral_radius=0.5)
    assert plain(loop) == plain(loop.to_dict())
