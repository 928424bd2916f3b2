"""All argument checks in one import: arrays and numbers (:mod:`pictl._arguments`) and the loop check.

The checks are defined in :mod:`pictl._arguments` and (:func:`check_loop`, next to
:class:`~pictl.loop.LinearLoop`) in :mod:`pictl.loop`; this module gathers them so the
other modules import from one place. :mod:`pictl.loop` itself imports
:mod:`pictl._arguments`, so there is no import cycle.
"""

from pictl._arguments import *  # noqa: F403
from pictl._arguments import __all__ as _argument_names
from pictl._arguments import _check_entries, _check_real, _to_float_array  # noqa: F401
from pictl.loop import check_loop

__all__ = [*_argument_names, "check_loop"]
