"""Exception hierarchy of pictl.

Every error pictl raises on bad input derives from :class:`PictlError`, which
itself derives from :class:`ValueError`, so design scripts can catch one class.
Messages name the offending argument and say what was expected.
"""

from __future__ import annotations

__all__ = [
    "PictlError",
    "ShapeError",
    "NonFiniteError",
    "NoiseCovarianceError",
    "SingularNoiseError",
    "UnstableLoopError",
    "InvalidParameterError",
    "LoopFileError",
    "DivergenceError",
    "RuleDomainError",
    "AccuracyWarning",
    "IdentifiabilityWarning",
]


class PictlError(ValueError):
    """Base class of every error raised by pictl on bad input or an impossible request."""


class ShapeError(PictlError):
    """An array argument has the wrong number of dimensions or the wrong size."""


class NonFiniteError(PictlError):
    """An array argument contains NaN or infinity."""


class NoiseCovarianceError(PictlError):
    """A noise covariance is not symmetric or not positive semidefinite."""


class SingularNoiseError(NoiseCovarianceError):
    """The effective noise covariance ``D`` is singular, so the PI is infinite (Eq. 16).

    A subclass of :class:`NoiseCovarianceError`: a singular ``D`` is a positive
    semidefinite noise covariance that is not positive definite.
    """


class UnstableLoopError(PictlError):
    """The closed loop ``R`` has spectral radius >= 1: no stationary distribution (Eq. 13).

    Parameters
    ----------
    message : str
        Human readable description.
    spectral_radius : float
        The largest modulus of the eigenvalues of ``R`` (the largest one in a batch).
    """

    def __init__(self, message: str, spectral_radius: float) -> None:
        super().__init__(message)
        self.spectral_radius = float(spectral_radius)


class InvalidParameterError(PictlError):
    """A scalar parameter (tau, learning rate, weight, budget, ...) is out of its range."""


class AllocationError(InvalidParameterError):
    """Sizes or counts so large that an array built from them would not fit in memory."""


class LoopFileError(PictlError):
    """A loop file (TOML) cannot be read or has a missing or malformed key."""


class DivergenceError(PictlError):
    """A simulation or learning run left the stable region or produced non-finite values."""


class RuleDomainError(DivergenceError):
    """A controller lies outside a learning rule's domain (Eq. 27/29: ``R R^T`` has an eigenvalue >= 1, Sec 6.1).

    Parameters
    ----------
    message : str
        Human readable description.
    largest : float
        The largest eigenvalue of ``R R^T`` at the controller.
    floor : float
        The least largest eigenvalue any controller reaches on the loop (``>= 1``: the domain is empty).
    """

    def __init__(self, message: str, largest: float, floor: float) -> None:
        super().__init__(message)
        self.largest = float(largest)
        self.floor = float(floor)


class AccuracyWarning(UserWarning):
    """A result is less accurate than pictl's target (relative error 1e-9).

    Issued with the estimated relative error when the conditioning of a problem
    (for example a closed loop with spectral radius within about 1e-7 of 1) makes the
    target unreachable in double precision even after iterative refinement.

    Parameters
    ----------
    message : str
        Human readable description.
    estimated_error : float
        Estimated relative error of the result.
    """

    def __init__(self, message: str, estimated_error: float) -> None:
        super().__init__(message)
        self.estimated_error = float(estimated_error)


class IdentifiabilityWarning(UserWarning):
    """The online world model cannot identify ``T`` and ``V`` from the data the run produces.

    Without motor noise ``a = C s`` exactly, so ``(s, a, s')`` never separates ``T`` from
    ``V C``: a least-squares model sees a wrong world and the rule follows it.
    """
