"""Backend registry: the backend objects, which are installed, and the ``auto`` choice.

Listing and choosing backends imports neither casadi nor cvxpy (``find_spec`` tells
whether their packages are installed).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pictl import Budget, InvalidParameterError, LinearLoop, Objective
from solvers._backend import Backend, installed
from solvers._options import parse_options
from solvers.bnb.backend import BNB
from solvers.casadi.backend import CASADI
from solvers.convex.backend import CONVEX

__all__ = ["BACKENDS", "available", "choose", "get_backend"]

#: name -> backend object (``auto`` tries cvxpy first, see :func:`choose`; it never chooses bnb).
BACKENDS: dict[str, Backend] = {CASADI.name: CASADI, CONVEX.name: CONVEX, BNB.name: BNB}


def available() -> dict[str, bool]:
    """Installed state of every backend, checked with ``find_spec`` (nothing is imported)."""
    return {name: installed(be) for name, be in BACKENDS.items()}


def get_backend(name: str) -> Backend:
    """The backend object called ``name``.

    Raises
    ------
    InvalidParameterError
        Unknown backend, or its packages are not installed.
    """
    if not isinstance(name, str) or name not in BACKENDS:
        raise InvalidParameterError(f"backend must be one of {sorted(BACKENDS)} or 'auto', got {name!r:.40}")
    if not available()[name]:
        raise InvalidParameterError(f"backend {name!r} needs {BACKENDS[name].packages}, which are not installed")
    return BACKENDS[name]


def choose(
    backend: str, loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], options: Mapping[str, Any]
) -> tuple[Backend, Any]:
    """The backend that runs and its parsed options (the one place ``auto`` is decided).

    ``auto`` takes the certified convex route (cvxpy) when every option given is one of
    its options and it can pose the problem with them, else CasADi + IPOPT (so options
    only CasADi takes, such as ``starts`` or ``parameterization``, select CasADi).

    Raises
    ------
    InvalidParameterError
        Unknown backend, or an option the chosen backend does not take or rejects.
    """
    if isinstance(backend, str) and backend == "auto":
        convex = BACKENDS["cvxpy"]
        names = {f for f in convex.Options.__dataclass_fields__}
        both = names | set(BACKENDS["casadi"].Options.__dataclass_fields__)
        unknown = sorted(set(options) - both)
        if unknown:  # the user chose "auto", not casadi: say that neither backend takes it
            raise InvalidParameterError(
                f"unknown option(s) {', '.join(map(repr, unknown))} for backend 'auto': neither the cvxpy nor the "
                f"casadi backend takes them; cvxpy takes {', '.join(sorted(names))}; casadi takes "
                f"{', '.join(sorted(BACKENDS['casadi'].Options.__dataclass_fields__))}"
                + ("; the bnb backend takes them, but auto never chooses it: pass backend='bnb'"
                   if set(unknown) <= set(BACKENDS["bnb"].Options.__dataclass_fields__) else "")
            )
        if set(options) <= names and available()["cvxpy"]:
            try:
                opts = parse_options(convex.name, convex.Options, options)
            except InvalidParameterError:  # e.g. method="lifted": an option value only CasADi takes
                opts = None
            if opts is not None and convex.can_pose(loop, objective, constraints, opts) is None:
                return convex, opts
        backend = "casadi"
    be = get_backend(backend)
    return be, parse_options(be.name, be.Options, options)
