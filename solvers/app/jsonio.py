"""JSON output of the command line: :func:`pictl.records.plain` (the one converter), written indented."""

from __future__ import annotations

import json
from typing import Any, TextIO

from pictl.records import plain

__all__ = ["emit_json"]


def emit_json(obj: Any, stream: TextIO) -> None:
    """Write ``plain(obj)`` to ``stream`` as indented JSON and a newline."""
    json.dump(plain(obj), stream, indent=2, allow_nan=False)
    stream.write("\n")
