"""A loop under a controller, evaluated once: one Schur factorisation of ``R``.

:class:`LoopEvaluation` is the one "loop under a controller" type: what every
objective term reads (the closed loop ``R = T + V C`` (Eq. 10), its Schur
factorisation and the stationary covariance in Schur coordinates, Eq. 13) and the
information summary :func:`analyze` returns (PI over ``tau`` steps, entropies,
stability margin). Objective terms return their value and cotangents; a single
adjoint Lyapunov solve then turns the accumulated ``dF/dSigma`` into ``dF/dR`` and
``dF/dC``.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, PictlError
from pictl._lazy import sla
from pictl.checks import check_tau
from pictl.display import html_fields, repr_fields
from pictl.information import _GAUSS, WITNESS, conditional_entropy, whitened_pi
from pictl.loop import LinearLoop, check_loop
from pictl.lyapunov import SchurLyapunov

__all__ = ["LoopEvaluation", "evaluate", "analyze"]


Array = NDArray[np.float64]

#: From this size on a one-step PI that is provably at least 0.399 nats is read from the
#: log-determinants of the factors the gradient needs, skipping the SVD of the whitened form.
_WITNESS_MIN_N = 50


class LoopEvaluation:
    """A loop, a controller, and the quantities derived from them, computed once.

    Parameters
    ----------
    loop : LinearLoop
        The world and its noise.
    C : array_like, shape (m, n)
        Controller matrix.
    tau : int, default 1
        Lead time of :attr:`pi` and :attr:`conditional_entropy` (Eq. 36).

    Attributes
    ----------
    loop : LinearLoop
    C : ndarray, shape (m, n)
    tau : int
    R : ndarray, shape (n, n)
        ``T + V C`` (Eq. 10).
    lyap : SchurLyapunov
        Factorisation of ``R`` (raises :class:`UnstableLoopError` if unstable).
    Sigma : ndarray, shape (n, n)
        Stationary covariance (Eq. 13).
    pi, state_entropy, conditional_entropy : float
        ``I(S_{t+tau}; S_t)``, ``H(S)`` and ``H(S_{t+tau} | S_t)`` in nats (Eq. 15/16, 35/36).
    spectral_radius, stability_margin : float
        Largest eigenvalue modulus of ``R`` and ``1 -`` it.
    pi_rate : float or None
        ``pi / (tau dt)`` in nats per second when ``loop.dt`` is known.

    Raises
    ------
    ShapeError, NonFiniteError
        ``C`` has the wrong shape or non-finite entries.
    UnstableLoopError
        ``R`` has spectral radius >= 1.
    InvalidParameterError
        ``loop`` is not a :class:`LinearLoop` or ``tau`` is not an integer >= 1.
    """

    def __init__(self, loop: LinearLoop, C: ArrayLike, tau: int = 1) -> None:
        self.tau = check_tau(tau)
        check_loop(loop)
        self.loop = loop
        # its own read-only copy: a caller's array changed in place must not leave R and the
        # cached solves describing another controller than ``C`` (and :meth:`is_at` saying yes)
        self.C: Array = np.array(loop.check_controller(C), dtype=np.float64)
        self.C.flags.writeable = False
        self.R: Array = loop.T + loop.V @ self.C
        self.lyap = SchurLyapunov(self.R)

    def is_at(self, loop: LinearLoop, C: ArrayLike) -> bool:
        """Whether this is ``loop`` (the same object) under exactly the controller ``C``.

        A caller handed an evaluation to reuse (its Schur factorisation and cached solves) checks
        it with this before trusting it.

        Parameters
        ----------
        loop : LinearLoop
        C : array_like
            A controller; any shape (a wrong one is simply not this evaluation's).

        Returns
        -------
        bool
            ``loop`` is this evaluation's loop object and ``C`` equals its controller entry by entry.
        """
        if self.loop is not loop:
            return False
        try:
            C = np.asarray(C, dtype=float)
        except (TypeError, ValueError):  # ragged, strings: not this controller
            return False
        return C.shape == self.C.shape and bool(np.array_equal(self.C, C))

    @property
    def pi_rate(self) -> float | None:
        """``pi / (tau dt)`` in nats per second where the loop's sampling interval ``dt`` is known."""
        dt = self.loop.dt
        return None if dt is None else self.pi / (self.tau * dt)

    @property
    def spectral_radius(self) -> float:
        """Largest eigenvalue modulus of ``R``."""
        return self.lyap.spectral_radius

    @property
    def stability_margin(self) -> float:
        """``1 - spectral_radius``: how far ``R`` is from the stability boundary."""
        return 1.0 - self.lyap.spectral_radius

    @cached_property
    def state_entropy(self) -> float:
        """``H(S) = 1/2 ln det Sigma + n/2 ln(2 pi e)`` in nats."""
        return float(0.5 * self.logdet_Sigma + self.loop.n * _GAUSS)

    @cached_property
    def conditional_entropy(self) -> float:
        """``H(S_{t+tau} | S_t)`` in nats (Eq. 15, 35); ``tau = 1`` gives the entropy of ``N(0, D)``."""
        if self.tau == 1:
            return float(0.5 * self.logdet_D + self.loop.n * _GAUSS)
        return float(conditional_entropy(self.R, self.loop.noise_covariance, self.tau))

    @cached_property
    def pi(self) -> float:
        """Exact predictive information ``I(S_{t+tau}; S_t) = H(S) - H(S_{t+tau} | S_t)`` in nats (Eq. 16, 36).

        Computed in the whitened form of Eq. 37 (:meth:`pi_over`), which keeps a small PI to
        full relative precision.
        """
        return self.pi_over(self.tau)

    def pi_over(self, tau: int) -> float:
        """``I(S_{t+tau}; S_t)`` for any lead time, ``-1/2 sum_i log1p(-s_i^2)`` (Eq. 37).

        ``s_i`` are the singular values of ``L^-1 R^tau L`` with ``Sigma = L L^T``; the
        difference of log-determinants where some ``s_i^2 > 1/2``
        (:func:`pictl.information.whitened_pi`).

        Raises
        ------
        PictlError
            The tau-step conditional covariance (Eq. 34) is numerically not positive definite.
        """
        if check_tau(tau) == 1 and self.loop.n >= _WITNESS_MIN_N and self._pi_is_large():
            return float(0.5 * (self.logdet_Sigma - self.logdet_D))
        # in the original coordinates: R^tau of the Schur form carries its backward error (2.9e-15
        # relative on a PI of 3.5e-6 nats where the original R gives 6e-16)
        val = float(whitened_pi(self.R, self.Sigma, self.loop.noise_covariance, check_tau(tau)))
        if not np.isfinite(val):
            raise PictlError(
                f"the {tau}-step conditional covariance (Eq. 34) is numerically not positive definite"
            )
        return val

    def _pi_is_large(self) -> bool:
        """True when some ``s_i^2 > 1/2`` in :func:`~pictl.information.whitened_pi` is proven cheaply.

        ``max s_i^2 = 1 - min_x x^T D x / x^T Sigma x``; the Schur vectors of the four largest
        diagonal entries of ``Y`` are tried as ``x`` (O(n^2)). A witness with ``x^T D x < 0.45
        x^T Sigma x`` means a one-step PI of at least 0.399 nats (-ln(0.45) / 2), where the difference of the
        log-determinants (from the Cholesky factor of ``Y`` the gradient needs anyway) is the
        accurate form, and no SVD or change of coordinates is needed. Used from
        ``n = _WITNESS_MIN_N`` on, where the SVD is a measurable part of a value and gradient (at
        n = 200 it and its change of coordinates were 15 % of one); below, the whitened form runs
        as before.
        """
        y = np.diagonal(self.Y)
        idx = np.argsort(y)[-4:]
        Ui = self.lyap.U[:, idx]
        dq = np.einsum("ij,ij->j", Ui, self.loop.noise_covariance @ Ui)
        return bool(np.any(dq < WITNESS * y[idx]))  # the test of :func:`~pictl.information.whitened_pi`

    @cached_property
    def D_schur(self) -> Array:
        """``U^T D U``: the noise covariance in Schur coordinates."""
        return self.lyap.to_schur(self.loop.noise_covariance)

    @cached_property
    def Y(self) -> Array:
        """Stationary covariance in Schur coordinates (``Sigma = U Y U^T``, Eq. 13)."""
        return self.lyap.solve_schur_from(self.loop.noise_covariance)

    @cached_property
    def Sigma(self) -> Array:
        """Stationary covariance ``Sigma_s`` (Eq. 12, 13)."""
        X = self.lyap.from_schur(self.Y)
        return 0.5 * (X + X.T)

    @cached_property
    def Y_cho(self) -> tuple[Array, bool]:
        """Lower Cholesky factor of ``Y`` as ``(L, True)`` (usable with ``scipy.linalg.cho_solve``)."""
        L, info = sla.lapack.dpotrf(self.Y, lower=1, clean=1)
        if info != 0:
            eig = np.linalg.eigvalsh(self.loop.noise_covariance)
            raise PictlError(
                "the stationary covariance is numerically not positive definite "
                f"(Cholesky failed at column {info}): R = T + V C has entries of magnitude up to "
                f"{float(np.max(np.abs(self.R))):.3g} and D the condition number {eig[-1] / eig[0]:.3g}, "
                "beyond what double precision resolves"
            )
        return L, True

    @cached_property
    def logdet_Sigma(self) -> float:
        """``ln det Sigma``."""
        return float(2.0 * np.sum(np.log(np.diag(self.Y_cho[0]))))

    @cached_property
    def Y_inv(self) -> Array:
        """``Sigma^{-1}`` in Schur coordinates."""
        X, info = sla.lapack.dpotri(self.Y_cho[0], lower=1)
        if info != 0:  # pragma: no cover - only after a successful Cholesky
            raise PictlError(f"inverting the stationary covariance failed (LAPACK info {info})")
        # potrf(clean=1) zeroed the strict upper triangle and potri fills only the lower one
        X = X + X.T
        X.flat[:: self.loop.n + 1] *= 0.5
        return X

    @property
    def logdet_D(self) -> float:
        """``ln det D``."""
        return self.loop.noise_logdet

    @cached_property
    def V_schur(self) -> Array:
        """``U^T V``: the motor response in Schur coordinates."""
        return self.lyap.U.T @ self.loop.V

    def gradient_C(
        self, sigma_bar_schur: Array | None, R_bar_schur: Array | None = None, C_bar: Array | None = None
    ) -> Array:
        """Chain rule through ``Sigma = R Sigma R^T + D`` and ``R = T + V C``.

        Parameters
        ----------
        sigma_bar_schur : ndarray or None
            ``dF/dSigma`` (symmetric) in Schur coordinates; None for zero.
        R_bar_schur : ndarray or None
            Direct ``dF/dR`` (holding ``Sigma`` fixed) in Schur coordinates; None for zero.
        C_bar : ndarray or None
            Direct ``dF/dC`` (holding ``R`` and ``Sigma`` fixed), original coordinates; None for zero.

        Returns
        -------
        ndarray, shape (m, n)
            Total ``dF/dC``. With ``G = R^T G R + dF/dSigma`` (adjoint Lyapunov),
            ``dF/dR = R_bar + 2 G R Sigma`` and ``dF/dC = C_bar + V^T dF/dR``.
        """
        n, m = self.loop.n, self.loop.m
        if sigma_bar_schur is None and R_bar_schur is None:
            return np.zeros((m, n)) if C_bar is None else np.array(C_bar, dtype=float)
        return self.gradient_from_adjoint(self.adjoint_state(sigma_bar_schur), R_bar_schur, C_bar)

    def adjoint_state(self, sigma_bar_schur: Array | None) -> Array:
        """``G = R^T G R + dF/dSigma`` in Schur coordinates (zero for ``None``): the adjoint of Eq. 13."""
        n = self.loop.n
        if sigma_bar_schur is None:
            return np.zeros((n, n))
        return self.lyap.solve_schur(0.5 * (sigma_bar_schur + sigma_bar_schur.T), adjoint=True)

    def gradient_from_adjoint(
        self, Z: Array, R_bar_schur: Array | None = None, C_bar: Array | None = None, *,
        R_bar_left: Array | None = None,
    ) -> Array:
        """``dF/dC = C_bar + V^T U (R_bar + 2 Z S Y) U^T`` from the adjoint state ``Z`` (Schur coordinates).

        ``R_bar_left`` is ``U^T V`` transposed times ``R_bar`` (shape ``(m, n)``), for a caller that
        has the direct term only in that thin form; it needs ``m < n`` and adds to ``R_bar_schur``.
        """
        n, m = self.loop.n, self.loop.m
        lyap, U, Y = self.lyap, self.lyap.U, self.Y
        if R_bar_left is not None and m >= n:
            raise InvalidParameterError(f"R_bar_left: the thin form needs m < n, got m = {m}, n = {n}")
        if m < n:
            # V^T U (R_bar + 2 Z S Y) U^T from the left: every product is m x n x n.
            Vs_T = self.V_schur.T
            total = 2.0 * (lyap.times_S(Vs_T @ Z) @ Y)
            if R_bar_schur is not None:
                total += Vs_T @ R_bar_schur
            if R_bar_left is not None:
                total += R_bar_left
            grad = total @ U.T
        else:
            total_s = 2.0 * ((Z @ lyap.S) @ Y)
            if R_bar_schur is not None:
                total_s += R_bar_schur
            grad = self.loop.V.T @ (U @ total_s @ U.T)
        if C_bar is not None:
            grad += C_bar
        return grad

    def _fields(self) -> list[tuple[str, object]]:
        n, m = self.loop.n, self.loop.m
        head: list[tuple[str, object]] = [("n", n), ("m", m), ("tau", self.tau)]
        try:
            info: list[tuple[str, object]] = [("pi", self.pi), ("H(S)", self.state_entropy),
                                              ("H(S'|S)", self.conditional_entropy)]
        except PictlError as e:  # a covariance beyond double precision: say so instead of failing to show
            info = [("pi", f"not computable ({type(e).__name__})")]
        rate = [("pi_rate (nats/s)", self.pi_rate)] if self.loop.dt is not None and len(info) > 1 else []
        return head + info + rate + [("spectral_radius", self.spectral_radius),
                                     ("stability_margin", self.stability_margin)]

    def __repr__(self) -> str:
        keep = ("n", "m", "tau", "pi", "spectral_radius")
        return repr_fields("LoopEvaluation", [f for f in self._fields() if f[0] in keep])

    def _repr_html_(self) -> str:
        """Jupyter's view: sizes, PI and entropies (nats), PI rate, spectral radius and margin."""
        return html_fields("LoopEvaluation", self._fields())


def evaluate(loop: LinearLoop, C: ArrayLike, tau: int = 1, *, reuse: LoopEvaluation | None = None) -> LoopEvaluation:
    """Evaluate ``loop`` under ``C`` once, for several objectives or diagnostics.

    Parameters
    ----------
    loop : LinearLoop
    C : array_like, shape (m, n)
    tau : int, default 1
        Lead time of :attr:`LoopEvaluation.pi`.
    reuse : LoopEvaluation, optional
        An evaluation made before (a solver's end point, say): returned as it is when it is of
        ``loop``, exactly ``C`` (:meth:`LoopEvaluation.is_at`) and ``tau``, so its Schur
        factorisation and cached solves serve; else a new evaluation is made.

    Returns
    -------
    LoopEvaluation
    """
    if reuse is not None and not isinstance(reuse, LoopEvaluation):
        raise InvalidParameterError(f"reuse must be a pictl.LoopEvaluation or None, got {type(reuse).__name__}")
    if reuse is not None and reuse.tau == tau and reuse.is_at(loop, C):
        return reuse
    return LoopEvaluation(loop, C, tau)


def analyze(loop: LinearLoop, C: ArrayLike, tau: int = 1) -> LoopEvaluation:
    """PI, entropies and stability margin of ``loop`` under controller ``C``.

    Parameters
    ----------
    loop : LinearLoop
        World and noise.
    C : array_like, shape (m, n)
        Controller.
    tau : int, default 1
        Lead time of the PI (Eq. 36).

    Returns
    -------
    LoopEvaluation
        Read ``pi``, ``state_entropy``, ``conditional_entropy``, ``spectral_radius``,
        ``stability_margin``, ``R`` and ``Sigma``.

    Raises
    ------
    UnstableLoopError
        If ``R = T + V C`` has spectral radius >= 1.
    PictlError
        If the PI cannot be computed (for example a covariance beyond double precision):
        the summary is computed here, not on first access.
    """
    ev = LoopEvaluation(loop, C, tau)
    ev.pi  # noqa: B018 - computed eagerly so that errors surface at the call
    return ev
