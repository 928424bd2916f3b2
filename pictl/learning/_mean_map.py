"""A rule's mean update as a map on a flat parameter vector, with its Jacobian.

``x`` is the controller ``C`` flattened row-major, or the parameters ``theta`` of a
parameterised rule; ``F(x)`` is the rule's deterministic update (``expected_step``), so the
mean iteration is ``x <- x + F(x)`` and its Jacobian is ``I + dF/dx``.

For Eq. 27 and Eq. 29 the Jacobian of ``F(C) = eps V^T g(R R^T) R`` is exact: with
``M = R R^T = U diag(l) U^T`` the derivative of the matrix function ``g(M)`` is
``U [Gamma o (U^T dM U)] U^T`` (Daleckii-Krein), ``Gamma_kl`` the divided differences of
``g``, which for ``g(x) = 1/(1-x)`` (Eq. 27) and ``g(x) = (gamma-x)/(1-x)^2 = 1/(1-x) -
(1-gamma)/(1-x)^2`` (Eq. 29) have closed forms free of cancellation. Every other rule gets
finite differences of ``F``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pictl._errors import PictlError
from pictl.diagnostics import finite_difference_jacobian
from pictl.learning._paper_rules import _Eq27, _Eq29
from pictl.learning._rule_base import Rule
from pictl.learning.observation import RuleState
from pictl.loop import LinearLoop

__all__ = ["MeanMap"]

Array = NDArray[np.float64]

#: Errors that mean "F is not defined at x" (outside the domain, unstable, non-finite).
UNDEFINED = (PictlError, FloatingPointError, np.linalg.LinAlgError)


class MeanMap:
    """``F(x)``: the mean update of ``rule`` on ``loop`` over a flat parameter vector.

    Parameters
    ----------
    rule : Rule
    loop : pictl.LinearLoop
    """

    def __init__(self, rule: Rule, loop: LinearLoop) -> None:
        self.rule = rule
        self.loop = loop
        self.par = getattr(rule, "parameterization", None)
        self.evaluations = 0
        self.exact = type(rule) in (_Eq27, _Eq29)

    @property
    def size(self) -> int:
        """Number of parameters ``p``."""
        return len(self.par.names) if self.par is not None else self.loop.m * self.loop.n

    def x_of(self, C0: Array, name: str = "C0") -> Array:
        """Flat parameters of a start (a controller, or ``theta`` of a parameterised rule).

        Raises
        ------
        ShapeError, NonFiniteError
            A matrix rule's start is not a finite (m, n) controller (``name`` in the message).
        """
        st = self.rule.init(C0 if self.par is not None else self.loop.check_controller(C0, name))
        if self.par is not None and st.theta is not None:
            return np.asarray(st.theta, dtype=float).copy()
        return np.asarray(st.C, dtype=float).reshape(-1).copy()

    def state(self, x: Array) -> RuleState:
        """The rule state at ``x`` (a flat vector of :attr:`size` entries, as :meth:`x_of` makes)."""
        if self.par is not None:
            return RuleState._unchecked(np.asarray(self.par.matrix(x), dtype=float), 0, np.asarray(x, dtype=float))
        return RuleState._unchecked(np.asarray(x, dtype=float).reshape(self.loop.m, self.loop.n))

    def C_of(self, x: Array) -> Array:
        """The controller at ``x``."""
        return self.state(x).C

    def __call__(self, x: Array) -> Array:
        """``F(x)``; raises (``UNDEFINED``) where the update is not defined."""
        self.evaluations += 1
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            dC, new = self.rule.expected_step(self.loop, self.state(x))
        if self.par is not None and new.theta is not None:
            f = np.asarray(new.theta, dtype=float) - x
        else:
            f = np.asarray(dC, dtype=float).reshape(-1)
        if not np.all(np.isfinite(f)):
            raise FloatingPointError("the mean update is not finite")
        return f

    def jacobian(self, x: Array, f: Array | None = None, *, central: bool = True) -> Array:
        """``dF/dx`` (p x p): exact for Eq. 27/29, else finite differences (central or forward)."""
        if self.exact:
            return self._isotropic_jacobian(x)
        scale = max(1.0, float(np.max(np.abs(x))))
        if central:
            return finite_difference_jacobian(self, x, 1e-6 * scale, undefined=UNDEFINED)
        return finite_difference_jacobian(self, x, 1e-7 * scale, undefined=UNDEFINED, f0=self(x) if f is None else f)

    def _isotropic_jacobian(self, x: Array) -> Array:
        """Exact ``dF/dC`` of Eq. 27/29 (see the module docstring); rows and columns row-major over (m, n)."""
        rule = self.rule
        if not isinstance(rule, _Eq27):  # pragma: no cover - guarded by self.exact
            raise PictlError(f"no exact Jacobian for {rule!r}")
        loop = self.loop
        V = loop.V
        m, n = loop.m, loop.n
        R = loop.closed_loop(x.reshape(m, n))
        lam, U = np.linalg.eigh(R @ R.T)
        q = 1.0 - lam
        a = q[:, None]
        b = q[None, :]
        if isinstance(rule, _Eq29):
            c = 1.0 - rule.gamma
            g = 1.0 / q - c / (q * q)
            Gam = 1.0 / (a * b) - c * (a + b) / (a * a * b * b)
        else:
            g = 1.0 / q
            Gam = 1.0 / (a * b)
        Vt = U.T @ V  # (n, m)
        Rt = U.T @ R  # (n, n)
        # term 1: sum_kl Vt_ka Gam_kl Vt_ki Rt_lj Rt_lb
        A = np.einsum("ka,ki,kl->ail", Vt, Vt, Gam, optimize=True).reshape(m * m, n)
        Y = np.einsum("lb,lj->lbj", Rt, Rt).reshape(n, n * n)
        J1 = (A @ Y).reshape(m, m, n, n).transpose(0, 2, 1, 3)  # (a, b, i, j)
        # term 2: sum_kl Vt_ka Gam_kl Rt_kj Vt_li Rt_lb
        P = np.einsum("ka,kj->ajk", Vt, Rt).reshape(m * n, n)
        B = P @ Gam  # (a j, l)
        Z = np.einsum("li,lb->lib", Vt, Rt).reshape(n, m * n)
        J2 = (B @ Z).reshape(m, n, m, n).transpose(0, 3, 2, 1)  # (a, j, i, b) -> (a, b, i, j)
        # term 3: (V^T g(M) V)_ai delta_bj
        VgV = (Vt * g[:, None]).T @ Vt
        J = J1 + J2
        J += np.einsum("ai,bj->abij", VgV, np.eye(n))
        return rule.eps * J.reshape(m * n, m * n)
