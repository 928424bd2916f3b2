"""The linear sensorimotor loop ``s' = T s + V a + rho``, ``a = C s + kappa`` (Eq. 6-10)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, NonFiniteError, ShapeError, SingularNoiseError
from pictl._statespace import loop_dt, read_statespace, to_statespace
from pictl.checks import MAX_ABS, as_matrix, check_covariance, noise_scale
from pictl.discretization import check_dt, zoh_discretize
from pictl.display import html_fields
from pictl.stability import spectral_radius

if TYPE_CHECKING:  # pragma: no cover
    import control

__all__ = ["LinearLoop", "check_loop"]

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
    dt : float, optional (keyword only)
        Sampling interval in seconds of one step, where the loop samples a continuous-time
        world (:meth:`from_continuous`) or a StateSpace with a known ``dt``; None (default)
        when unknown. It only labels the time axis: with it, PI rates in nats per second.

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

    __slots__ = ("_T", "_V", "_Sr", "_Sk", "_D", "_logdet_D", "_dt")

    def __init__(
        self,
        T: ArrayLike,
        V: ArrayLike,
        sensor_noise: ArrayLike,
        motor_noise: ArrayLike | None = None,
        *,
        dt: float | None = None,
    ) -> None:
        if dt is not None:

            dt = check_dt(dt)
        self._dt = dt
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
        if not float(np.max(np.abs(D))) <= MAX_ABS:  # each of V Sk V^T and Sr within range, their sum not
            raise NonFiniteError(
                f"noise covariance D = V Sk V^T + Sr has an entry of magnitude {float(np.max(np.abs(D))):.3g} > "
                f"{MAX_ABS:g}: products of such entries overflow. The predictive information does not depend on "
                "the noise scale: multiply sensor_noise and motor_noise by a common factor"
            )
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
    def dt(self) -> float | None:
        """Sampling interval of one step in seconds, or None when unknown."""
        return self._dt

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

    def with_model(self, T: ArrayLike, V: ArrayLike) -> LinearLoop:
        """Same noise and ``dt``, another world model (for example one learned online)."""
        return LinearLoop(T, V, self._Sr, self._Sk, dt=self._dt)

    @classmethod
    def from_statespace(
        cls,
        sys: control.StateSpace,
        sensor_noise: ArrayLike,
        motor_noise: ArrayLike | None = None,
    ) -> LinearLoop:
        """Build a loop from a discrete-time :class:`control.StateSpace` (A -> T, B -> V).

        The paper's sensors are the state (Eq. 6), so the system's output must be its state:
        ``sys.C`` the identity and ``sys.D`` zero; anything else is refused rather than
        silently ignored.

        Parameters
        ----------
        sys : control.StateSpace
            Discrete-time system (``sys.dt`` > 0 or True) with real matrices, ``C = I``, ``D = 0``.
        sensor_noise, motor_noise : array_like
            Per-step covariances, as in :class:`LinearLoop`.

        Returns
        -------
        LinearLoop
            With ``dt = sys.dt`` (None when ``sys.dt`` is True, i.e. unspecified).

        Raises
        ------
        PictlError
            Not a StateSpace; complex matrices; ``C`` not the identity (the message points to
            ``control.similarity_transform``); ``D`` not zero; continuous-time (use
            :meth:`from_continuous_statespace`).
        """

        A, B, dt = read_statespace(sys, continuous=False)
        return cls(A, B, sensor_noise, motor_noise, dt=loop_dt(dt))

    @classmethod
    def from_continuous(
        cls,
        A: ArrayLike,
        B: ArrayLike,
        process_noise: ArrayLike,
        dt: float,
        motor_noise: ArrayLike | None = None,
    ) -> LinearLoop:
        """Sample ``ds = (A s + B a) dt + dW`` exactly under a zero-order hold of the motor values.

        ``T = expm(A dt)``, ``V = integral_0^dt expm(A s) ds B`` and the sensor noise
        ``Sr = integral_0^dt expm(A s) Q expm(A^T s) ds`` by Van Loan's method (see
        :mod:`pictl.discretization`). For a continuous-time ``control.StateSpace`` use
        :meth:`from_continuous_statespace`.

        Parameters
        ----------
        A : array_like, shape (n, n)
            Continuous-time state matrix.
        B : array_like, shape (n, m)
            Continuous-time input matrix.
        process_noise : array_like, shape (n, n)
            Intensity ``Q`` of the Wiener process (``E dW dW^T = Q dt``), positive semidefinite.
        dt : float
            Sampling interval in seconds (> 0), kept as :attr:`dt`.
        motor_noise : array_like, shape (m, m), optional
            Per-step covariance ``Sk`` of the motor noise, held with the motor value over the step.

        Returns
        -------
        LinearLoop
        """

        z = zoh_discretize(A, B, process_noise, dt)
        return cls(z.T, z.V, z.sensor_noise, motor_noise, dt=z.dt)

    @classmethod
    def from_continuous_statespace(
        cls,
        sys: control.StateSpace,
        process_noise: ArrayLike,
        dt: float,
        motor_noise: ArrayLike | None = None,
    ) -> LinearLoop:
        """:meth:`from_continuous` for a continuous-time :class:`control.StateSpace` (``sys.dt == 0``).

        The same strict checks as :meth:`from_statespace` apply (``C = I``, ``D = 0``, real).
        """

        A, B, _ = read_statespace(sys, continuous=True)
        return cls.from_continuous(A, B, process_noise, dt, motor_noise)

    def closed_loop_statespace(self, C: ArrayLike) -> control.StateSpace:
        """The closed loop as ``control.StateSpace(R, chol(D), I, 0, dt)``, driven by unit white noise.

        ``R = T + V C`` (Eq. 10) and ``D = L L^T`` (Eq. 9), so the state is ``s`` with the
        stationary covariance Sigma of Eq. 13 as its controllability Gramian and ``Tr Sigma``
        as its squared H2 norm; ``dt`` is :attr:`dt`, or True when unknown. Imports python-control.

        Parameters
        ----------
        C : array_like, shape (m, n)
            Controller.
        """

        return to_statespace(self.closed_loop(C), self._D, self._dt)

    def to_dict(self) -> dict[str, Any]:
        """Plain-list representation (for JSON and loop files)."""
        return {
            "T": self._T.tolist(),
            "V": self._V.tolist(),
            "sensor_noise": self._Sr.tolist(),
            "motor_noise": self._Sk.tolist(),
            "dt": self._dt,
        }

    def __repr__(self) -> str:
        return f"LinearLoop(n={self.n}, m={self.m})" if self._dt is None else (
            f"LinearLoop(n={self.n}, m={self.m}, dt={self._dt:g})")

    def _repr_html_(self) -> str:
        """Jupyter's view: sizes, sampling interval, the open loop's spectral radius, noise traces."""
        rho = float(spectral_radius(self._T))
        return html_fields(repr(self), [
            ("sensors n, motors m", f"{self.n}, {self.m}"),
            ("dt (s)", self._dt),
            ("spectral radius of T", rho),
            ("open loop stable", rho < 1.0),
            ("tr sensor noise", float(np.trace(self._Sr))),
            ("tr motor noise", float(np.trace(self._Sk))),
            ("log det D", self.noise_logdet),
        ])


def check_loop(loop: object, name: str = "loop") -> LinearLoop:
    """Return ``loop`` if it is a :class:`LinearLoop`, else raise :class:`InvalidParameterError`."""
    if not isinstance(loop, LinearLoop):
        raise InvalidParameterError(f"{name} must be a pictl.LinearLoop, got {type(loop).__name__}")
    return loop
