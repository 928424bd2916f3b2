"""Learning rules and the self-referential loop (Ay, Bernigau, Der, Prokopenko 2012, Sec 4.2.2, 6).

A robot whose controller ``C`` follows a PI learning rule while it runs, with its
world model learned on the fly, and tools that say where a rule ends up and
whether that is really an optimum of the PI.

- :mod:`~pictl.learning.rules`: the paper's rules (Eq. 27, 29, 30, 31, 32), exact
  gradient ascent, normalisation (Sec 6.3), each with its paired exact objective.
  The rules are built by factories (``eq29(...)``) over private classes in one form
  (:mod:`~pictl.learning._rule_base`; the paper's in ``_paper_rules``, gradient
  ascent, normalisation and the frozen rule in ``_other_rules``).
- :mod:`~pictl.learning.simulation`: :func:`simulate` an ensemble of robots; its record
  is a :class:`~pictl.learning.trajectory.Trajectory`.
- :mod:`~pictl.learning.world_model`: recursive and batch least squares for ``[T V]``.
- :mod:`~pictl.learning.estimation`: :func:`estimate_pi` from samples (the sampling problem).
- :mod:`~pictl.learning.fixed_points`: :func:`find_fixed_point` and :func:`judge`, with
  their outcomes as enums in :mod:`~pictl.learning.outcomes`.
- :mod:`~pictl.learning.stationary`: :func:`stationary_points`, the roots of a rule's mean
  update found directly, with their stability under the rule (attracting, saddle, repelling);
  :mod:`~pictl.learning.domain`: where a rule is defined (:func:`rule_domain`, :func:`in_domain`).
- The paper's learning experiments live in :mod:`pictl.paper.experiments`.

Example
-------
>>> import numpy as np, pictl
>>> from pictl import learning
>>> loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
>>> rule = learning.eq29(eps=0.01, lam=0.002)
>>> fp = learning.find_fixed_point(rule, loop, 0.1 * np.eye(2))
>>> v = learning.judge(loop, rule.paired_objective(loop), fp.C)
>>> v.stationary, round(v.pi, 6)
(True, 1.609438)
"""

from pictl.learning.domain import DomainKind, RuleDomain, domain_margin, edge_tolerance, in_domain, rule_domain
from pictl.learning.estimation import PIEstimate, estimate_pi, wishart_logdet_bias
from pictl.learning.fixed_points import FixedPoint, LearningPath, Verdict, expected_path, find_fixed_point, judge
from pictl.learning.observation import Observation, RuleState
from pictl.learning.outcomes import StationaryKind, StopReason
from pictl.learning.parameterizations import FixedGainRotation, params_from_matrix, rotation_params
from pictl.learning.rules import (
    RULES,
    Rule,
    eq27,
    eq29,
    eq30,
    eq31,
    eq32,
    frozen,
    gradient_ascent,
    make_rule,
    noise_scale,
    normalized,
)
from pictl.learning.simulation import SimulationOptions, simulate
from pictl.learning.stationary import (
    RuleStationaryPoint,
    Stability,
    StartRecord,
    StationaryPoints,
    eq29_stationary_controller,
    stationary_points,
)
from pictl.learning.trajectory import DivergenceInfo, SimulationInterrupted, Trajectory
from pictl.learning.world_model import RecursiveLeastSquares, WorldModelFit, condition_numbers, fit_world_model

__all__ = [
    # rules
    "Rule",
    "Observation",
    "RuleState",
    "gradient_ascent",
    "eq27",
    "eq29",
    "eq30",
    "eq31",
    "eq32",
    "normalized",
    "frozen",
    "RULES",
    "make_rule",
    "noise_scale",
    "FixedGainRotation",
    "params_from_matrix",
    "rotation_params",
    # simulation
    "simulate",
    "Trajectory",
    "SimulationInterrupted",
    "DivergenceInfo",
    "SimulationOptions",
    # world model
    "RecursiveLeastSquares",
    "WorldModelFit",
    "fit_world_model",
    "condition_numbers",
    # estimation
    "estimate_pi",
    "PIEstimate",
    "wishart_logdet_bias",
    # fixed points
    "find_fixed_point",
    "FixedPoint",
    "expected_path",
    "LearningPath",
    "judge",
    "Verdict",
    "StopReason",
    "StationaryKind",
    # stationary points and domains
    "stationary_points",
    "StationaryPoints",
    "RuleStationaryPoint",
    "StartRecord",
    "Stability",
    "eq29_stationary_controller",
    "rule_domain",
    "RuleDomain",
    "DomainKind",
    "domain_margin",
    "in_domain",
    "edge_tolerance",
]
