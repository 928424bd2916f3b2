"""The contract every optimisation backend implements.

A backend is an object (one per backend, listed in :mod:`solvers._registry`) with a
``name``, the third-party ``packages`` it needs, a frozen dataclass ``Options`` of its
keyword options (fields declared with :func:`solvers._options.option`), ``can_pose`` and
``solve``. Constructing the object and calling ``can_pose`` must not import the heavy
packages: the registry lists and chooses backends without importing casadi or cvxpy.

To add a backend: write a subpackage ``solvers/<name>/`` whose ``backend.py`` defines a
class satisfying :class:`Backend`, and add its instance to ``solvers._registry.BACKENDS``.
"""

from __future__ import annotations

import importlib.util
from typing import Any, Protocol, runtime_checkable

from pictl import Budget, LinearLoop, Objective
from solvers._result import Result

__all__ = ["Backend", "installed"]


@runtime_checkable
class Backend(Protocol):
    """An optimisation backend: maximise a pictl objective over the controller ``C``.

    Attributes
    ----------
    name : str
        Registry name (``backend=`` of :func:`solvers.maximize`).
    packages : tuple of str
        Third-party packages it imports when solving (checked with ``find_spec``).
    Options : type
        Frozen dataclass of its options, with defaults and documented fields.
    """

    name: str
    packages: tuple[str, ...]
    Options: type[Any]

    def can_pose(
        self, loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], options: Any
    ) -> str | None:
        """None if the backend can pose the problem with these options, else the reason (in words).

        Parameters
        ----------
        loop : pictl.LinearLoop
        objective : pictl.Objective
        constraints : tuple of pictl.Budget
        options : Options
            An instance of this backend's :attr:`Options`.
        """
        ...

    def solve(self, loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], options: Any) -> Result:
        """Maximise ``objective`` on ``loop`` subject to ``constraints``.

        Returns
        -------
        Result
            Always a result with a status and ``route``; failures carry a message.
        """
        ...


def installed(backend: Backend) -> bool:
    """Whether every package ``backend`` needs is installed (``find_spec``: nothing is imported)."""
    return all(importlib.util.find_spec(pkg) is not None for pkg in backend.packages)
