"""What a loop file describes: :class:`LoopSpec` (the loop, controller, objective, rule) and :class:`RuleSpec`.

Read by :func:`pictl.load_loop` (``pictl/loopfile.py``); used by the command line and studies.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pictl._errors import AllocationError, LoopFileError, PictlError
from pictl.loop import LinearLoop
from pictl.lyapunov import check_stable, spectral_radius
from pictl.objectives import Budget, Objective

__all__ = ["LoopSpec", "RuleSpec"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class RuleSpec:
    """The ``[rule]`` table of a loop file: which rule, with which parameters.

    Attributes
    ----------
    name : str
        One of :data:`RULE_NAMES` (``"eq29"`` is Eq. 29, ``"gradient"`` exact gradient ascent
        on the file's objective).
    params : dict
        Every other key of the table (for example ``eps`` and ``lam``), numbers or matrices as
        given in the file; passed to the rule's constructor by the command line.
    """

    name: str
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def eps(self) -> float | None:
        """Learning rate ``eps`` if given."""
        v = self.params.get("eps")
        return None if v is None else float(v)

    @property
    def lam(self) -> float | None:
        """Penalty weight ``lambda`` if given (Eq. 28, 29, 32)."""
        v = self.params.get("lam")
        return None if v is None else float(v)


@dataclass(frozen=True)
class LoopSpec:
    """Everything a loop file describes.

    Attributes
    ----------
    path : pathlib.Path
        The file (or a pseudo name such as ``"<string>"``).
    loop : pictl.LinearLoop
        ``s' = T s + V a + rho``, ``a = C s + kappa`` (Eq. 6-10).
    C : ndarray of shape (m, n) or None
        The ``[controller]``, if any.
    objective : pictl.Objective or None
        ``PI(pi_tau) - state_power * StatePower() - motor_power * MotorPower()
        - weight_decay * WeightDecay()`` if an ``[objective]`` table is present.
    budgets : tuple of pictl.Budget
        ``StatePower() <= state_power_budget`` and ``MotorPower() <= motor_power_budget``
        where given.
    rule : RuleSpec or None
        The ``[rule]``, if any.
    tau : int
        ``pi_tau`` of the objective (1 without one): the lead time ``pictl pi`` reports.
    title : str
        The optional top-level ``title`` (else the file name).
    lqr : tuple of ndarray or None
        ``(Q, R)`` of the optional ``[lqr]`` table (missing keys: identity).
    """

    path: Path
    loop: LinearLoop
    C: Array | None = None
    objective: Objective | None = None
    budgets: tuple[Budget, ...] = ()
    rule: RuleSpec | None = None
    tau: int = 1
    title: str = ""
    lqr: tuple[Array, Array] | None = None

    @contextmanager
    def blame(self, where: str) -> Iterator[None]:
        """Report a :class:`pictl.PictlError` raised inside as a :class:`pictl.LoopFileError` on ``where``.

        For the errors that only show when the file's objects are used (an unstable closed
        loop, a stationary covariance beyond double precision): the message becomes
        ``"<file>: <where>: <original reason>"``. A :class:`pictl.LoopFileError` and an
        :class:`pictl.AllocationError` (a count from the command line) pass unchanged.

        Parameters
        ----------
        where : str
            The key(s) to blame, e.g. ``"[controller] C"``.

        Examples
        --------
        >>> with spec.blame("[controller] C"):                 # doctest: +SKIP
        ...     pictl.analyze(spec.loop, spec.C, spec.tau)
        """
        try:
            yield
        except (LoopFileError, AllocationError):
            raise
        except PictlError as exc:
            raise LoopFileError(f"{self.path}: {where}: {exc}") from None

    def initial_controller(self) -> Array:
        """The file's ``C``, or ``C = 0`` without ``[controller]``, checked to give a stable loop (Eq. 13).

        Raises
        ------
        LoopFileError
            ``R = T + V C`` has spectral radius >= 1 (naming ``[controller] C``, or ``[controller]``
            when the table is missing and the open loop ``T`` is unstable).
        """
        C = self.C if self.C is not None else np.zeros((self.loop.m, self.loop.n))
        where = "[controller] C" if self.C is not None else "[controller]"
        with self.blame(where):
            what = "closed loop R = T + V C" if self.C is not None else "open loop T (no [controller], so C = 0)"
            check_stable(spectral_radius(self.loop.closed_loop(C)), what)
        return C
