"""The linear sensorimotor loop ``s' = T s + V a + rho``, ``a = C s + kappa`` (Eq. 6-10)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import PictlError, ShapeError, SingularNoiseError
from pictl._validation import as_matrix, check_covariance, noise_scale

if TYPE_CHECKING:  # pragma: no cover
    import control

__all__ = ["LinearLoop"]

Array = NDArray[np.float64]

#: Smallest accepted scale (largest entry) of the noise covariance ``D``. Below it
#: ``Sigma^{-1}`` (up to ``1e12 / scale`` for the most anisotropic accepted ``D``) and the
#: adjoint solution built from it (larger again near the stability boundary) could overflow
#: in the gradient computations. Every scale above it is handled scale-free.
_MIN_NOISE_SCALE = 1e-250


class LinearLoop:
    """A linear world with additive Gaussian sensor and motor noise.

    The sensor process is ``s[t+1] = T s[t] + V a[t] + rho`` with the controller
    ``a[t] = C s[t] + kappa`` (Eq. 6-8); ``rho ~ N(0, Sr)`` and ``kappa ~ N(0, Sk)``.
    The closed loop is ``R = T + V C`` (Eq. 10) with effective noise
    ``D = V Sk V^T + Sr`` (the covariance of ``xi = V kappa + rho``, Eq. 9).

    Parameters
    ----------
    T : array_like, shape (n, n)
        World matrix (the world's own dynamics).
    V : array_like, shape (n, m)
        Sensorial response to the motor values.
    sensor_noise : array_like, shape (n, n)
        Covariance ``Sr`` of ``rho``; symmetric positive semidefinite.
    motor_noise : array_like, shape (m, m), optional
        Covariance ``Sk`` of ``kappa``; zero if omitted.

    Raises
    ------
    ShapeError, NonFiniteError
        Shapes disagree or entries are not finite.
    NoiseCovarianceError
        A noise covariance is asymmetric beyond tolerance or indefinite.
    SingularNoiseError
        ``D`` is singular, so the predictive information is infinite.

    Examples
    --------
    >>> import numpy as np, pictl
    >>> loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    >>> loop.closed_loop(0.5 * np.eye(2))
    array([[0.5, 0. ],
           [0. , 0.5]])
    """

    __slots__ = ("_T", "_V", "_Sr", "_Sk", "_D", "_logdet_D")

    def __init__(
        self,
        T: ArrayLike,
        V: ArrayLike,
        sensor_noise: ArrayLike,
        motor_noise: ArrayLike | None = None,
    ) -> None:
        T_arr = as_matrix("T", T)
        n = T_arr.shape[0]
        if T_arr.shape[1] != n:
            raise ShapeError(f"T must be square (n, n), got shape {T_arr.shape}")
        if n < 1:
            raise ShapeError("T must be at least 1 x 1")
        V_arr = as_matrix("V", V)
        if V_arr.shape[0] != n:
            raise ShapeError(f"V must have n = {n} rows (one per sensor, like T), got shape {V_arr.shape}")
        m = V_arr.shape[1]
        if m < 1:
            raise ShapeError(f"V must have at least one column (motor), got shape {V_arr.shape}")
        Sr = check_covariance("sensor_noise", as_matrix("sensor_noise", sensor_noise, n, n))
        if motor_noise is None:
            Sk = np.zeros((m, m))
        else:
            Sk = check_covariance("motor_noise", as_matrix("motor_noise", motor_noise, m, m))
        D = V_arr @ Sk @ V_arr.T + Sr
        D = 0.5 * (D + D.T)
        # Scale-free test: the PI does not depend on the noise scale, so D is judged after
        # normalising it by a power of two (exact); ln det D adds n ln(scale) back.
        scale = float(noise_scale(D))
        if not scale >= _MIN_NOISE_SCALE:
            raise SingularNoiseError(
                f"noise covariance D = V Sk V^T + Sr has scale {float(np.max(np.abs(D))):.3g} (largest entry), "
                f"below {_MIN_NOISE_SCALE:g}: the stationary covariance's inverse would overflow double precision. "
                "The predictive information does not depend on the noise scale: multiply sensor_noise and "
                "motor_noise by a common factor"
            )
        eig = np.linalg.eigvalsh(D / scale)
        if eig[0] <= 1e-12 * max(float(eig[-1]), 1e-300):
            raise SingularNoiseError(
                "noise covariance D = V Sk V^T + Sr is singular (smallest eigenvalue "
                f"{eig[0] * scale:.3g}, largest {eig[-1] * scale:.3g}): the predictive information is infinite. "
                "Give sensor_noise full rank, or motor noise that V spreads over every sensor."
            )
        # own copies: freezing them must not make the caller's arrays read-only
        T_arr, V_arr, Sr, Sk = T_arr.copy(), V_arr.copy(), Sr.copy(), Sk.copy()
        for arr in (T_arr, V_arr, Sr, Sk, D):
            arr.setflags(write=False)
        self._T, self._V, self._Sr, self._Sk, self._D = T_arr, V_arr, Sr, Sk, D
        self._logdet_D = float(np.sum(np.log(eig)) + n * np.log(scale))

    # -- data ---------------------------------------------------------------
    @property
    def T(self) -> Array:
        """World matrix, shape (n, n)."""
        return self._T

    @property
    def V(self) -> Array:
        """Motor response matrix, shape (n, m)."""
        return self._V

    @property
    def sensor_noise(self) -> Array:
        """Sensor (world) noise covariance ``Sr``, shape (n, n)."""
        return self._Sr

    @property
    def motor_noise(self) -> Array:
        """Motor noise covariance ``Sk``, shape (m, m)."""
        return self._Sk

    @property
    def noise_covariance(self) -> Array:
        """Effective noise covariance ``D = V Sk V^T + Sr`` (Eq. 9), positive definite."""
        return self._D

    @property
    def noise_logdet(self) -> float:
        """``ln det D`` (computed once; the ``-1/2 ln det D`` of Eq. 16)."""
        return self._logdet_D

    @property
    def n(self) -> int:
        """Number of sensors (state dimension)."""
        return int(self._T.shape[0])

    @property
    def m(self) -> int:
        """Number of motors."""
        return int(self._V.shape[1])

    # -- operations ---------------------------------------------------------
    def check_controller(self, C: ArrayLike, name: str = "C") -> Array:
        """Return ``C`` as a finite (m, n) float array or raise a :class:`PictlError`."""
        return as_matrix(name, C, self.m, self.n)

    def closed_loop(self, C: ArrayLike) -> Array:
        """Closed-loop operator ``R = T + V C`` (Eq. 10).

        Parameters
        ----------
        C : array_like, shape (m, n)
            Controller matrix.
        """
        return self._T + self._V @ self.check_controller(C)

    def with_model(self, T: ArrayLike, V: ArrayLike) -> "LinearLoop":
        """Same noise, another world model (for example one learned online)."""
        return LinearLoop(T, V, self._Sr, self._Sk)

    @classmethod
    def from_statespace(
        cls,
        sys: "control.StateSpace",
        sensor_noise: ArrayLike,
        motor_noise: ArrayLike | None = None,
    ) -> "LinearLoop":
        """Build a loop from a discrete-time :class:`control.StateSpace` (A -> T, B -> V).

        Parameters
        ----------
        sys : control.StateSpace
            Discrete-time system (``sys.dt`` not 0 and not None).
        sensor_noise, motor_noise : array_like
            As in :class:`LinearLoop`.

        Raises
        ------
        PictlError
            If ``sys`` is not a StateSpace or is continuous-time.
        """
        A = getattr(sys, "A", None)
        B = getattr(sys, "B", None)
        dt = getattr(sys, "dt", None)
        if A is None or B is None:
            raise PictlError(f"sys must be a control.StateSpace, got {type(sys).__name__}")
        if dt is None or dt is False or (not isinstance(dt, bool) and dt == 0):
            raise PictlError(
                f"sys must be a discrete-time StateSpace (dt > 0 or True), got dt={dt!r}; "
                "discretise it first, e.g. with control.c2d(sys, Ts)"
            )
        return cls(np.asarray(A, dtype=float), np.asarray(B, dtype=float), sensor_noise, motor_noise)

    def to_dict(self) -> dict[str, Any]:
        """Plain-list representation (for JSON and loop files)."""
        return {
            "T": self._T.tolist(),
            "V": self._V.tolist(),
            "sensor_noise": self._Sr.tolist(),
            "motor_noise": self._Sk.tolist(),
        }

    def __repr__(self) -> str:
        return f"LinearLoop(n={self.n}, m={self.m})"
