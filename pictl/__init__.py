"""pictl: predictive information (PI) of linear sensorimotor loops.

Exact PI over one and ``tau`` steps (Ay, Bernigau, Der, Prokopenko 2012, Eq. 16, 36),
its exact gradients, penalised objectives, learning rules (:mod:`pictl.learning`) and
the paper's case studies and experiments (:mod:`pictl.paper`; ``pictl.cases`` is
:mod:`pictl.paper.cases`). The numerical optimisation backends live in the separate
package ``solvers``; ``import pictl`` never imports casadi or cvxpy.
"""

from pictl import learning, paper
from pictl._errors import (
    AccuracyWarning,
    AllocationError,
    DivergenceError,
    IdentifiabilityWarning,
    InvalidParameterError,
    LoopFileError,
    NoiseCovarianceError,
    NonFiniteError,
    PictlError,
    RuleDomainError,
    ShapeError,
    SingularNoiseError,
    UnstableLoopError,
)
from pictl.approximations import (
    is_normal,
    isotropic_pi,
    isotropic_state_covariance,
    isotropic_state_power,
    trace_pi,
)
from pictl.controllability import controllable, stabilizable, stabilizing_controller, uncontrollable_modes
from pictl.controllers import FullMatrix, Parameterization, Rotation, rotation
from pictl.diagnostics import GradientCheck, check_gradient, finite_difference_gradient
from pictl.evaluation import LoopEvaluation, analyze, evaluate
from pictl.hessian import HessianAtPoint
from pictl.information import (
    conditional_covariance,
    conditional_entropy,
    logdet_spd,
    pi_from_whitened,
    predictive_information,
    state_entropy,
    whitened_operator,
)
from pictl.least_power import least_power
from pictl.loop import LinearLoop
from pictl.loopfile import LoopSpec, load_loop
from pictl.lqr import lqr_controller
from pictl.lyapunov import SchurLyapunov, spectral_radius, stationary_covariance
from pictl.objectives import PI, Budget, Combination, MotorPower, Objective, StatePower, Term, WeightDecay
from pictl.paper import cases
from pictl.plotting import plot_landscape
from pictl.random_loops import random_loop
from pictl.weights import Weights

__version__ = "0.1.0"

__all__ = [
    "PictlError",
    "ShapeError",
    "NonFiniteError",
    "NoiseCovarianceError",
    "SingularNoiseError",
    "UnstableLoopError",
    "InvalidParameterError",
    "AllocationError",
    "LoopFileError",
    "DivergenceError",
    "RuleDomainError",
    "AccuracyWarning",
    "IdentifiabilityWarning",
    "LinearLoop",
    "random_loop",
    "controllable",
    "stabilizable",
    "stabilizing_controller",
    "least_power",
    "lqr_controller",
    "uncontrollable_modes",
    "SchurLyapunov",
    "spectral_radius",
    "stationary_covariance",
    "predictive_information",
    "conditional_covariance",
    "conditional_entropy",
    "state_entropy",
    "whitened_operator",
    "pi_from_whitened",
    "logdet_spd",
    "analyze",
    "is_normal",
    "isotropic_pi",
    "isotropic_state_covariance",
    "isotropic_state_power",
    "trace_pi",
    "Objective",
    "Term",
    "PI",
    "StatePower",
    "MotorPower",
    "WeightDecay",
    "Weights",
    "Combination",
    "Budget",
    "Parameterization",
    "Rotation",
    "FullMatrix",
    "rotation",
    "LoopEvaluation",
    "HessianAtPoint",
    "evaluate",
    "GradientCheck",
    "check_gradient",
    "finite_difference_gradient",
    "cases",
    "plot_landscape",
    "learning",
    "paper",
    "load_loop",
    "LoopSpec",
    "__version__",
]
