"""The paper's learning experiments as functions returning records (Sec 4.1, 4.2, 6.1, 6.3).

Every function runs the deterministic (mean) learning dynamics of a rule with
the true world model unless stated otherwise, so the records are exact and
reproducible; :func:`sec6_learning` can also run the full online loop
(stochastic rule, world model learned by RLS).

- :func:`sec41_frequency_sweep` (Sec 4.1, 4.2.2): ``T = 0``, anisotropic noise
  ``D = diag(1 - m, 1 + m)``, gradient ascent on ``(c, phi)`` of ``C = c U(phi)``:
  ``phi`` sweeps towards ``pi/2`` (the period-4 oscillation) while ``c`` grows;
  with ``m = 0`` ``phi`` does not move.
- :func:`sec63_resonance` (Sec 4.2.1, 6.3): ``T = w U(omega)``: with ``c`` fixed,
  ``phi -> omega``; with the state-power penalty (Eq. 28/29) the approach stops
  short; with weight decay (Eq. 32) and a large enough ``lambda``, or with
  normalisation, ``phi`` reaches ``omega``; with a small ``lambda`` the learning
  diverges.
- :func:`sec6_learning` (Sec 6.1): Eq. 29 with ``V = I``, ``D = sigma^2 I`` drives
  ``R`` to ``sqrt(gamma)`` times an orthogonal matrix with PI ``(n/2) ln(eps/lam)``.
- :func:`sec6_under_actuated` (docs/math.md): in an under-actuated loop Eq. 29
  converges to a point that is not stationary for its paired exact objective.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pictl._errors import InvalidParameterError, PictlError, ShapeError
from pictl.checks import _to_float_array, check_allocation, check_real
from pictl.controllers import Rotation, rotation
from pictl.information import predictive_information
from pictl.learning._checks import check_int, check_nonnegative, check_positive
from pictl.learning.fixed_points import FixedPoint, LearningPath, Verdict, expected_path, find_fixed_point, judge
from pictl.learning.observation import RuleState
from pictl.learning.parameterizations import FixedGainRotation
from pictl.learning.rules import Rule, eq29, eq30, eq32, gradient_ascent, normalized
from pictl.learning.simulation import simulate
from pictl.learning.stationary import RuleStationaryPoint, stationary_points
from pictl.loop import LinearLoop
from pictl.objectives import PI, Objective, StatePower
from pictl.paper.cases import isotropic_fixed_point_pi, oscillator_noise
from pictl.records import record_dict

__all__ = [
    "FrequencySweep",
    "ResonancePath",
    "ResonanceRecord",
    "Sec6Record",
    "UnderActuatedRecord",
    "sec41_frequency_sweep",
    "sec63_resonance",
    "sec6_learning",
    "sec6_under_actuated",
    "under_actuated_loop",
    "rotation_part",
]

Array = NDArray[np.float64]


class _Record:
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (:func:`pictl.records.record_dict`; the rule's internal state left out)."""
        return record_dict(self, skip=("state",))


def _paired(rule: Rule, loop: LinearLoop) -> Objective:
    """The rule's paired exact objective (every rule these experiments judge has one)."""
    K = rule.paired_objective(loop)
    if K is None:  # pragma: no cover - only projected rules lack one, and they are not judged here
        raise PictlError(f"rule {rule.name} has no paired exact objective to judge its fixed point by")
    return K


def rotation_part(C: Array) -> tuple[Array, Array]:
    """``(c, phi)`` of the rotation-scaling part of 2 x 2 controllers (..., 2, 2).

    For ``C = c U(phi)`` this inverts exactly: ``c = |(C00 + C11, C10 - C01)| / 2``,
    ``phi = atan2(C10 - C01, C00 + C11)``.
    """
    C = _to_float_array("C", C)  # NaN entries (a diverged run's record) give NaN
    if C.ndim < 2 or C.shape[-2:] != (2, 2):
        raise ShapeError(f"C must be a 2 x 2 controller or a stack (..., 2, 2), got shape {C.shape}")
    x = C[..., 0, 0] + C[..., 1, 1]
    y = C[..., 1, 0] - C[..., 0, 1]
    return 0.5 * np.hypot(x, y), np.arctan2(y, x)


# -- Sec 4.1 / 4.2.2 ----------------------------------------------------------------------------


@dataclass(frozen=True)
class FrequencySweep(_Record):
    """Record of :func:`sec41_frequency_sweep`.

    Attributes
    ----------
    m, lam, eps : float
        Noise asymmetry, state-power weight, learning rate.
    times : ndarray, shape (R,)
    c, phi : ndarray, shape (R,)
        Strength and frequency of ``C = c U(phi)`` over the learning time.
    pi : ndarray, shape (R,)
        Exact PI along the path.
    reason : str
        ``"converged"``, ``"steps"``, ``"c_max"`` (stopped when ``c`` reached
        ``c_max``) or ``"diverged"`` (the next step would leave the stable region;
        the record ends at the last stable point).
    """

    m: float
    lam: float
    eps: float
    times: Array
    c: Array
    phi: Array
    pi: Array
    reason: str

    @property
    def phi_final(self) -> float:
        """Last ``phi``."""
        return float(self.phi[-1])

    @property
    def c_final(self) -> float:
        """Last ``c``."""
        return float(self.c[-1])


def sec41_frequency_sweep(
    m: float = 0.5,
    *,
    c0: float = 0.3,
    phi0: float = 0.1,
    eps: float = 0.1,
    lam: float = 0.3,
    steps: int = 20000,
    c_max: float = 0.99,
    tol: float = 1e-10,
    record_every: int = 10,
) -> FrequencySweep:
    """Sec 4.1 / 4.2.2: the noise anisotropy sweeps the controller frequency to ``pi/2``.

    World ``T = 0``, ``V = I``, ``D = diag(1 - m, 1 + m)`` (Sec 4), controller
    ``C = c U(phi)``; exact gradient ascent on ``(c, phi)`` (:class:`pictl.Rotation`)
    of ``K = PI - lam StatePower``. ``Tr Sigma = Tr D / (1 - c^2)`` does not depend
    on ``phi``, so the penalty only bounds ``c`` (at ``c^2 = 1 - 2 lam``, the paper's
    advice that "a damping term should be added"); with ``lam = 0`` ``c`` grows until
    ``c_max`` ends the run. The ``phi``-gradient is of order ``m^2`` and vanishes
    for isotropic noise (Eq. 23/24): with ``m = 0`` ``phi`` stays at ``phi0``.

    Parameters
    ----------
    m : float
        Noise asymmetry, ``|m| < 1``.
    c0, phi0 : float
        Start.
    eps : float
        Learning rate on ``(c, phi)``.
    lam : float
        State-power weight (>= 0).
    steps : int
    c_max : float
        Stop when ``c`` exceeds this (the loop approaches instability).
    tol, record_every
        Convergence threshold on the step and record period.
    """
    m, c0, phi0 = check_real("m", m), check_real("c0", c0), check_real("phi0", phi0)
    lam = check_nonnegative("lam", lam)
    c_max = check_positive("c_max", c_max)
    loop = LinearLoop(np.zeros((2, 2)), np.eye(2), oscillator_noise(m))
    objective = PI() - lam * StatePower() if lam > 0 else PI()
    rule = gradient_ascent(objective, eps, Rotation())

    def stop(st: RuleState) -> str | None:
        c = float(st.theta[0]) if st.theta is not None else 0.0
        return "c_max" if abs(c) >= c_max else None

    path = expected_path(rule, loop, np.array([c0, phi0]), steps, record_every=record_every, tol=tol, stop=stop)
    theta = path.theta if path.theta is not None else np.zeros((path.times.size, 2))
    return FrequencySweep(
        float(m), lam, float(eps), path.times, theta[:, 0].copy(), theta[:, 1].copy(), path.pi, path.reason
    )


# -- Sec 4.2.1 / 6.3 -----------------------------------------------------------------------------


@dataclass(frozen=True)
class ResonancePath(_Record):
    """One learning variant of :func:`sec63_resonance`.

    Attributes
    ----------
    name : str
    rule : str
    times : ndarray
    c, phi : ndarray
        Rotation-scaling part of ``C`` along the path (:func:`rotation_part`).
    pi : ndarray
    reason : str
        How the iteration ended (``"converged"``, ``"steps"``, ``"diverged"``).
    message : str
    """

    name: str
    rule: str
    times: Array
    c: Array
    phi: Array
    pi: Array
    reason: str
    message: str

    @property
    def phi_final(self) -> float:
        """Last ``phi``."""
        return float(self.phi[-1])

    @property
    def converged(self) -> bool:
        """The iteration reached a fixed point."""
        return self.reason == "converged"


@dataclass(frozen=True)
class ResonanceRecord(_Record):
    """Record of :func:`sec63_resonance`: ``T = w U(omega)``, ``V = I``, ``D = I``.

    Attributes
    ----------
    w, omega, phi0 : float
    paths : dict of str to ResonancePath
        ``"fixed_gain"`` (Sec 4.2.1, ``c`` fixed, exact gradient on ``phi``),
        ``"state_power"`` (Eq. 29 on the full ``C``), ``"weight_decay"`` (Eq. 32,
        large ``lambda``), ``"weight_decay_small"`` (Eq. 32, small ``lambda``:
        diverges), ``"normalized"`` (Eq. 30 + normalisation, Sec 6.3).
    """

    w: float
    omega: float
    phi0: float
    paths: dict[str, ResonancePath] = field(default_factory=dict)

    def gap(self, name: str) -> float:
        """``|phi_final - omega|`` of a variant."""
        if name not in self.paths:
            raise InvalidParameterError(f"name must be one of the variants {sorted(self.paths)}, got {name!r:.40}")
        return abs(self.paths[name].phi_final - self.omega)


def sec63_resonance(
    *,
    w: float = 0.5,
    omega: float = 1.0,
    phi0: float = 0.0,
    c0: float = 0.1,
    c_fixed: float = 0.3,
    eps: float = 0.01,
    lam_state: float = 0.002,
    lam_decay: float = 0.1,
    lam_decay_small: float = 0.02,
    eps_phi: float = 0.5,
    steps: int = 20000,
    tol: float = 1e-12,
    record_every: int = 10,
    online: bool = False,
    online_steps: int = 4000,
    ensemble: int = 20,
    seed: int = 0,
) -> ResonanceRecord:
    """Sec 4.2.1 / 6.3: resonance of the controller with the world's own oscillation.

    World ``T = w U(omega)``, ``V = I``, ``D = I``; ``R = c U(phi) + w U(omega)`` is a
    scaled rotation with ``R R^T = mu I``, ``mu = c^2 + w^2 + 2 c w cos(phi - omega)``
    (Eq. 25), PI ``= -ln(1 - mu)`` in two dimensions (Eq. 26 per dimension).

    Variants (``C0 = c0 U(phi0)`` unless stated):

    - ``fixed_gain``: exact gradient ascent of the PI on ``phi`` alone with
      ``c = c_fixed`` (:class:`FixedGainRotation`, rate ``eps_phi``): ``phi -> omega``.
    - ``state_power``: Eq. 29 (``eps``, ``lam_state``) on the full ``C``. The update is
      proportional to ``R = C + T``, so ``C`` stays a combination of ``C0`` and ``T``
      and stops when ``mu = gamma`` (Sec 6.3), before ``phi`` reaches ``omega``.
    - ``weight_decay``: Eq. 32 (``eps``, ``lam_decay``). The fixed point needs
      ``lam C`` parallel to ``R``, hence ``phi = omega``; it exists only for
      ``lam/eps`` large enough (about 7 here).
    - ``weight_decay_small``: Eq. 32 with ``lam_decay_small``: no fixed point, the
      logarithmic singularity wins and the learning diverges (Sec 6.3).
    - ``normalized``: Eq. 30 followed by rescaling to ``|C|_F = sqrt(2) c_fixed``.
    - ``normalized_online`` (with ``online=True``): the same rule in the
      self-referential loop, :func:`simulate` with the world model learned by RLS,
      ``ensemble`` robots for ``online_steps`` steps (half of ``D`` as motor noise
      for excitation); ``c``, ``phi`` and ``pi`` are ensemble means.
    """
    check_int("steps", steps, 1)
    w, omega = check_real("w", w), check_real("omega", omega)
    phi0, c0 = check_real("phi0", phi0), check_real("c0", c0)
    loop = LinearLoop(w * rotation(omega), np.eye(2), np.eye(2))
    C0 = c0 * rotation(phi0)
    rec = ResonanceRecord(float(w), float(omega), float(phi0))

    def add(name: str, path: LearningPath, rule_name: str) -> None:
        c, phi = rotation_part(path.C)
        rec.paths[name] = ResonancePath(name, rule_name, path.times, c, phi, path.pi, path.reason, path.message)

    fg = gradient_ascent(PI(), eps_phi, FixedGainRotation(c_fixed))
    add("fixed_gain", expected_path(fg, loop, np.array([phi0]), steps, record_every=record_every, tol=tol), repr(fg))
    for name, rule, start in (
        ("state_power", eq29(eps, lam_state), C0),
        ("weight_decay", eq32(eps, lam_decay), C0),
        ("weight_decay_small", eq32(eps, lam_decay_small), C0),
        ("normalized", normalized(eq30(eps), np.sqrt(2.0) * c_fixed), c_fixed * rotation(phi0)),
    ):
        add(name, expected_path(rule, loop, start, steps, record_every=record_every, tol=tol), repr(rule))
    if online:
        rule = normalized(eq30(eps), np.sqrt(2.0) * c_fixed)
        world = LinearLoop(w * rotation(omega), np.eye(2), 0.5 * np.eye(2), 0.5 * np.eye(2))
        C0 = c_fixed * rotation(phi0)
        traj = simulate(world, rule, C0, online_steps, ensemble=ensemble, seed=seed, progress=False)
        c, phi = rotation_part(traj.C)
        rec.paths["normalized_online"] = ResonancePath(
            "normalized_online",
            repr(rule),
            traj.times,
            c.mean(axis=1),
            phi.mean(axis=1),
            traj.pi.mean(axis=1),
            "steps" if traj.ok else "diverged",
            "" if traj.diverged is None else str(traj.diverged),
        )
    return rec


# -- Sec 6.1 ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Sec6Record(_Record):
    """Record of :func:`sec6_learning`.

    Attributes
    ----------
    n : int
    eps, lam, gamma, sigma2 : float
        Rule parameters, ``gamma = 1 - lam/eps``, noise level ``D = sigma2 I``.
    pi_final : float
        Exact PI at the end of learning.
    pi_predicted : float
        ``(n/2) ln(eps/lam)`` (Sec 6.1; the paper prints the per-dimension value).
    rrt_eigenvalues : ndarray, shape (n,)
        Of ``R R^T`` at the end (all ``gamma`` at the fixed point).
    orthogonality_defect : float
        ``|R^T R / gamma - I|_F``: ``R / sqrt(gamma)`` is orthogonal when 0.
    converged : bool
    steps : int
    mode : str
        ``"expected"`` (mean dynamics) or ``"online"`` (simulated robot, RLS model).
    R, C : ndarray
    verdict : Verdict
        :func:`judge` for the paired objective ``PI - lam/(2 eps sigma^2) StatePower``.
    T : ndarray
        The world matrix used (``R = T + C``).
    stability : str
        Of the fixed point under the rule (:func:`pictl.learning.stationary_points`):
        ``"attracting"`` with the rate ``1 - 2 eps gamma / (1 - gamma)^2`` off the
        ``n (n - 1)/2`` neutral directions of ``R = sqrt(gamma) O``.
    rate : float
        The iteration's linear rate near the fixed point.
    neutral_directions : int
    """

    n: int
    eps: float
    lam: float
    gamma: float
    sigma2: float
    pi_final: float
    pi_predicted: float
    rrt_eigenvalues: Array
    orthogonality_defect: float
    converged: bool
    steps: int
    mode: str
    R: Array
    C: Array
    verdict: Verdict
    T: Array | None = None
    stability: str = ""
    rate: float = float("nan")
    neutral_directions: int = 0


def sec6_learning(
    n: int = 2,
    eps: float = 0.01,
    lam: float = 0.002,
    *,
    sigma2: float = 1.0,
    seed: int = 0,
    mode: str = "expected",
    steps: int = 200000,
    tol: float = 1e-12,
) -> Sec6Record:
    """Sec 6.1: Eq. 29 with full actuation drives ``R`` to ``sqrt(gamma)`` times an orthogonal matrix.

    World: a seeded random ``T`` with ``|T|_2 = 0.5``, ``V = I``, ``D = sigma2 I``
    (half sensor, half motor noise), ``C0 = 0``. The rule's fixed points satisfy ``R R^T = gamma I``,
    ``gamma = 1 - lam/eps``, where the PI is ``(n/2) ln(eps/lam)``.

    Parameters
    ----------
    n : int
        Dimension.
    eps, lam : float
        Eq. 29 parameters, ``0 < lam < eps``.
    sigma2 : float
        Noise level.
    seed : int
        Seed of ``T`` (and of the online run).
    mode : {"expected", "online"}
        ``expected``: iterate the mean update with the true model until ``tol``.
        ``online``: :func:`simulate` one robot for ``steps`` steps with the model
        learned by RLS (the rule uses the learned ``T, V``).
    steps : int
        Maximum steps.
    tol : float
        Convergence threshold (expected mode).
    """
    n = check_int("n", n, 1)
    check_allocation("sec6_learning (n x n matrices)", n * n)
    seed = check_int("seed", seed, 0)
    r = eq29(eps, lam)
    s2 = check_positive("sigma2", sigma2)
    if not isinstance(mode, str) or mode not in ("expected", "online"):
        raise InvalidParameterError(f"mode must be 'expected' or 'online', got {mode!r:.40}")
    rng = np.random.default_rng(seed)
    T = rng.standard_normal((n, n))
    T *= 0.5 / np.linalg.norm(T, 2)
    # D = sigma2 I, half sensor noise and half motor noise: the motor noise excites the
    # regression so that the online run can learn V (a = C s alone would not, Sec 6.4)
    loop = LinearLoop(T, np.eye(n), 0.5 * s2 * np.eye(n), 0.5 * s2 * np.eye(n))
    C0 = np.zeros((n, n))
    if mode == "expected":
        fp: FixedPoint = find_fixed_point(r, loop, C0, tol=tol, max_steps=steps)
        C, converged, done = fp.C, fp.converged, fp.steps
    else:
        traj = simulate(loop, r, C0, steps, seed=seed, model="rls", progress=False)
        C, converged, done = traj.final_C[0], traj.ok, traj.steps_done
    R = loop.closed_loop(C)
    g = r.gamma
    pi_final = float(predictive_information(R, loop.noise_covariance))
    verdict = judge(loop, _paired(r, loop), C)
    root = _stationary_point_near(r, loop, C)
    return Sec6Record(
        n,
        r.eps,
        r.lam,
        g,
        s2,
        pi_final,
        isotropic_fixed_point_pi(n, r.eps, r.lam),
        np.asarray(np.linalg.eigvalsh(R @ R.T), dtype=np.float64),
        float(np.linalg.norm(R.T @ R / g - np.eye(n))),
        bool(converged),
        int(done),
        mode,
        R,
        C,
        verdict,
        T,
        "" if root is None else str(root.stability),
        float("nan") if root is None else root.rate,
        0 if root is None else root.neutral_directions,
    )


def _stationary_point_near(rule: Rule, loop: LinearLoop, C: Array) -> RuleStationaryPoint | None:
    """The rule's stationary point found from ``C`` (None if the root finder finds none there)."""
    try:
        sp = stationary_points(rule, loop, starts=[C], iterate_steps=0, random_starts=0)
    except PictlError:
        return None
    first = sp.starts[0].root if sp.starts else None
    return None if first is None else sp[first]


# -- under-actuated loop (docs/math.md) ---------------------------------------------------------


def under_actuated_loop() -> LinearLoop:
    """An under-actuated loop, ``n = 3``, ``m = 1``, ``D = I`` (sensor noise only).

    ``T = [[-0.3, -0.1, 0.7], [0.3, -0.6, 0], [-0.2, 0.1, -0.6]]`` (spectral radius
    0.64, ``|T|_2 = 0.94``), ``V = [0.2, 0.2, 1.6]^T``.
    """
    T = np.array([[-0.3, -0.1, 0.7], [0.3, -0.6, 0.0], [-0.2, 0.1, -0.6]])
    V = np.array([[0.2], [0.2], [1.6]])
    return LinearLoop(T, V, np.eye(3))


@dataclass(frozen=True)
class UnderActuatedRecord(_Record):
    """Record of :func:`sec6_under_actuated`.

    Attributes
    ----------
    fixed_point : FixedPoint
        Eq. 29 iterated from ``C = 0``.
    verdict : Verdict
        :func:`judge` of that point for the paired exact objective.
    local_optimum_C : ndarray, shape (1, 3)
        A local maximum of the exact objective found from the fixed point (BFGS
        on the exact gradient).
    local_optimum_value : float
    local_optimum_verdict : Verdict
    """

    fixed_point: FixedPoint
    verdict: Verdict
    local_optimum_C: Array
    local_optimum_value: float
    local_optimum_verdict: Verdict


def sec6_under_actuated(eps: float = 0.01, lam: float = 0.002) -> UnderActuatedRecord:
    """Eq. 29 in :func:`under_actuated_loop`: it converges, but not to a stationary point of the exact objective.

    Eq. 29 is the gradient of Eq. 20, exact only for normal ``R``; with one motor
    the fixed point has a non-normal ``R`` and the exact gradient of
    ``PI - lam/(2 eps) StatePower`` there is of order 1. A BFGS ascent from that
    point on the exact objective finds a higher local maximum.
    """
    loop = under_actuated_loop()
    r = eq29(eps, lam)
    K = _paired(r, loop)
    fp = find_fixed_point(r, loop, np.zeros((1, 3)), tol=1e-13)
    verdict = judge(loop, K, fp.C)

    def f(x: Array) -> tuple[float, Array]:
        try:
            v, g = K.value_and_gradient(loop, x.reshape(1, 3))
        except PictlError:
            return 1e6, np.zeros(3)
        return -v, -g.reshape(-1)

    import scipy.optimize as sopt  # loaded when used: it slows `import pictl`
    res = sopt.minimize(f, fp.C.reshape(-1), jac=True, method="BFGS", options={"gtol": 1e-10, "maxiter": 2000})
    Copt = res.x.reshape(1, 3)
    v_opt = judge(loop, K, Copt)
    verdict = judge(loop, K, fp.C, optimum_value=v_opt.value)
    return UnderActuatedRecord(fp, verdict, Copt, float(v_opt.value), v_opt)
