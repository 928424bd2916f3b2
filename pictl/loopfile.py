"""Loop files: a TOML description of a loop, a controller, an objective and a rule.

A loop file has one required table and three optional ones::

    [loop]                                   # the world, Eq. 6-10
    T = [[0.0, 0.1], [-0.1, 0.0]]            # n x n world matrix
    V = [[1.0, 0.0], [0.0, 1.0]]             # n x m motor response
    sensor_noise = [[1.0, 0.0], [0.0, 1.0]]  # n x n covariance of rho (or a number s: s * I)
    motor_noise = [[0.0, 0.0], [0.0, 0.0]]   # m x m covariance of kappa, optional
    dt = 0.01                                # optional: seconds per step (PI rates in nats/s)

    [controller]                             # optional: C (m x n), or c and phi for C = c U(phi)
    C = [[0.5, 0.0], [0.0, 0.5]]

    [objective]                              # optional: K = PI(tau) - sp Tr Sigma - ... (Eq. 16, 28, 32, 36)
    pi_tau = 1
    state_power = 0.1
    motor_power = 0.0
    weight_decay = 0.0
    state_power_budget = 5.0                 # optional budgets: Tr Sigma <= 5
    motor_power_budget = 2.0                 #                   E|a|^2 <= 2

    [rule]                                   # optional: a learning rule (Sec 6)
    name = "eq29"
    eps = 0.01
    lam = 0.002

    [lqr]                                    # optional: LQR weights for comparisons (default I, I)
    Q = [[1.0, 0.0], [0.0, 1.0]]             # n x n state weight (or a number q: q * I)
    R = [[1.0, 0.0], [0.0, 1.0]]             # m x m motor weight (or a number r: r * I)

:func:`load_loop` reads a file with :mod:`tomllib` and returns a :class:`LoopSpec`
holding the objects the API uses. Every problem is a :class:`pictl.LoopFileError`
whose message names the file, the key and what was expected.
"""

from __future__ import annotations

import numbers
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pictl._errors import LoopFileError, PictlError
from pictl.controllers import rotation
from pictl.loop import LinearLoop
from pictl.objectives import PI, Budget, MotorPower, Objective, StatePower, WeightDecay

__all__ = ["LoopSpec", "RuleSpec", "load_loop", "loads_loop", "build_rule", "RULE_NAMES", "PARAMETERIZATIONS"]

Array = NDArray[np.float64]

#: Rule names a ``[rule]`` table may give (the paper's equations, plus exact gradient ascent).
RULE_NAMES: tuple[str, ...] = ("eq27", "eq29", "eq30", "eq31", "eq32", "gradient", "normalized", "frozen")
#: Controller parameterisations a ``"gradient"`` rule may ascend on.
PARAMETERIZATIONS: tuple[str, ...] = ("full", "rotation", "fixed_gain")
_RULE_KEYS: dict[str, tuple[str, ...]] = {
    "eq27": ("eps",),
    "eq29": ("eps", "lam"),
    "eq30": ("eps",),
    "eq31": ("eps",),
    "eq32": ("eps", "lam"),
    "gradient": ("eps", "parameterization", "gain"),
    "normalized": ("rule", "norm"),
    "frozen": (),
}
_RULE_REQUIRED: dict[str, tuple[str, ...]] = {
    "eq27": ("eps",),
    "eq29": ("eps", "lam"),
    "eq30": ("eps",),
    "eq31": ("eps",),
    "eq32": ("eps", "lam"),
    "gradient": ("eps",),
    "normalized": ("rule", "norm"),
    "frozen": (),
}

_TOP = {"loop", "controller", "objective", "rule", "lqr", "title", "description"}
_LOOP_KEYS = ("T", "V", "sensor_noise", "motor_noise", "dt")
_LQR_KEYS = ("Q", "R")
_CONTROLLER_KEYS = ("C", "c", "phi")
_OBJECTIVE_KEYS = (
    "pi_tau",
    "state_power",
    "motor_power",
    "weight_decay",
    "state_power_budget",
    "motor_power_budget",
)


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


def load_loop(path: str | os.PathLike[str]) -> LoopSpec:
    """Read a loop file (TOML) into a :class:`LoopSpec`.

    Parameters
    ----------
    path : str or path-like
        The ``.toml`` file.

    Returns
    -------
    LoopSpec

    Raises
    ------
    LoopFileError
        The file cannot be read, is not valid TOML, lacks ``[loop]``, has an unknown key,
        a non-number, a matrix of the wrong shape, or a noise covariance that is not a
        covariance. The message names the file and the key.

    Examples
    --------
    >>> spec = load_loop("examples/loops/oscillator.toml")  # doctest: +SKIP
    >>> spec.loop, spec.objective                             # doctest: +SKIP
    (LinearLoop(n=2, m=2), PI() - 0.1 * StatePower())
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise LoopFileError(f"{p}: cannot read the loop file ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise LoopFileError(f"{p}: not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    return loads_loop(text, p)


def loads_loop(text: str, source: str | os.PathLike[str] = "<string>") -> LoopSpec:
    """Parse the TOML text of a loop file; ``source`` names it in error messages.

    See :func:`load_loop`.
    """
    src = Path(source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise LoopFileError(f"{src}: not valid TOML: {exc}") from None
    return _Parser(src).parse(data)


# -- parsing ----------------------------------------------------------------------------


def _is_number(x: object) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _describe(x: object) -> str:
    if isinstance(x, str):
        return f"the string {x!r}"
    if isinstance(x, bool):
        return f"the boolean {str(x).lower()}"
    if isinstance(x, Mapping):
        return "a table"
    if isinstance(x, list):
        return f"a list of {len(x)} entries"
    if _is_number(x):
        return repr(x)
    return f"{type(x).__name__} {x!r}"


def _shape_text(rows: int | None, cols: int | None) -> str:
    return f"{'n' if rows is None else rows} x {'m' if cols is None else cols}"


class _Parser:
    """Turns the dictionary from :mod:`tomllib` into a :class:`LoopSpec`, naming keys on error."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, where: str, what: str) -> LoopFileError:
        return LoopFileError(f"{self.path}: {where}: {what}")

    # -- generic values -----------------------------------------------------------------
    def table(self, data: Mapping[str, Any], name: str, keys: tuple[str, ...] | set[str]) -> Mapping[str, Any]:
        tab = data[name] if name in data else None
        if not isinstance(tab, Mapping):
            raise self.fail(f"[{name}]", f"expected a table, got {_describe(tab)}")
        for key in tab:
            if key not in keys:
                raise self.fail(
                    f"[{name}] {key}", f"unknown key; expected one of {', '.join(sorted(keys, key=str.lower))}"
                )
        return tab

    def number(self, where: str, value: object) -> float:
        if not _is_number(value):
            raise self.fail(where, f"expected a number, got {_describe(value)}")
        v = float(value)  # type: ignore[arg-type]
        if not np.isfinite(v):
            raise self.fail(where, f"expected a finite number, got {value!r}")
        return v

    def weight(self, where: str, value: object) -> float:
        v = self.number(where, value)
        if v < 0:
            raise self.fail(where, f"expected a penalty weight >= 0, got {value!r}")
        return v

    def matrix(self, where: str, value: object, rows: int | None, cols: int | None, why: str = "") -> Array:
        want = f"a {_shape_text(rows, cols)} matrix{why}"
        if not isinstance(value, list) or not value or not all(isinstance(r, list) for r in value):
            raise self.fail(where, f"expected {want} written as a list of rows, got {_describe(value)}")
        width = len(value[0])
        for i, row in enumerate(value):
            if len(row) != width:
                raise self.fail(where, f"expected {want}; row {i} has {len(row)} entries but row 0 has {width}")
            for j, x in enumerate(row):
                if not _is_number(x):
                    raise self.fail(f"{where}[{i}][{j}]", f"expected a number, got {_describe(x)}")
        arr = np.array(value, dtype=float)
        if not np.all(np.isfinite(arr)):
            raise self.fail(where, "expected finite numbers, got nan or inf")
        r, c = arr.shape
        if (rows is not None and r != rows) or (cols is not None and c != cols) or c == 0:
            raise self.fail(where, f"expected {want}, got {r} x {c}")
        return arr

    def covariance(self, where: str, value: object, size: int, why: str) -> Array:
        if _is_number(value):
            return self.weight(where, value) * np.eye(size)
        return self.matrix(where, value, size, size, why)

    # -- tables ---------------------------------------------------------------------------
    def parse(self, data: Mapping[str, Any]) -> LoopSpec:
        for key in data:
            if key not in _TOP:
                raise self.fail(
                    key if not isinstance(data[key], Mapping) else f"[{key}]",
                    "unknown key; expected the tables [loop], [controller], [objective], [rule], [lqr] "
                    "(and optional title, description strings)",
                )
        if "loop" not in data:
            raise self.fail("[loop]", "missing table; a loop file needs [loop] with T, V and sensor_noise")
        title = data.get("title", "")
        for key in ("title", "description"):
            if key in data and not isinstance(data[key], str):
                raise self.fail(key, f"expected a string, got {_describe(data[key])}")
        loop = self.loop(self.table(data, "loop", set(_LOOP_KEYS)))
        C = self.controller(self.table(data, "controller", set(_CONTROLLER_KEYS)), loop) if "controller" in data else None
        objective, budgets, tau = (None, (), 1)
        if "objective" in data:
            objective, budgets, tau = self.objective(self.table(data, "objective", set(_OBJECTIVE_KEYS)))
        rule = self.rule(data["rule"]) if "rule" in data else None
        lqr = self.lqr(self.table(data, "lqr", set(_LQR_KEYS)), loop) if "lqr" in data else None
        return LoopSpec(self.path, loop, C, objective, budgets, rule, tau, title or self.path.name, lqr)

    def loop(self, tab: Mapping[str, Any]) -> LinearLoop:
        for key in ("T", "V", "sensor_noise"):
            if key not in tab:
                raise self.fail(f"[loop] {key}", "missing key; [loop] needs T (n x n), V (n x m) and sensor_noise (n x n)")
        T0 = self.matrix("[loop] T", tab["T"], None, None)
        n = T0.shape[0]
        T = self.matrix("[loop] T", tab["T"], n, n, " (T must be square)")
        V = self.matrix("[loop] V", tab["V"], n, None, f" (n = {n} rows, one per sensor as in T)")
        m = V.shape[1]
        Sr = self.covariance("[loop] sensor_noise", tab["sensor_noise"], n, f" (n x n with n = {n} from T)")
        Sk = None
        if "motor_noise" in tab:
            Sk = self.covariance("[loop] motor_noise", tab["motor_noise"], m, f" (m x m with m = {m} columns of V)")
        dt = None
        if "dt" in tab:
            dt = self.number("[loop] dt", tab["dt"])
            if dt <= 0:
                raise self.fail("[loop] dt", f"expected a sampling interval > 0 (seconds per step), got {tab['dt']!r}")
        try:
            return LinearLoop(T, V, Sr, Sk, dt=dt)
        except PictlError as exc:  # covariance not symmetric / not PSD / D singular
            raise self.fail("[loop]", str(exc)) from None

    def lqr(self, tab: Mapping[str, Any], loop: LinearLoop) -> tuple[Array, Array]:
        from pictl.lqr import check_lqr_weights

        n, m = loop.n, loop.m
        Q = self.covariance("[lqr] Q", tab["Q"], n, f" (n x n with n = {n} from T)") if "Q" in tab else None
        R = self.covariance("[lqr] R", tab["R"], m, f" (m x m with m = {m} columns of V)") if "R" in tab else None
        for key in ("Q", "R"):
            try:
                check_lqr_weights(loop, Q if key == "Q" else None, R if key == "R" else None)
            except PictlError as exc:
                raise self.fail(f"[lqr] {key}", str(exc)) from None
        return check_lqr_weights(loop, Q, R)

    def controller(self, tab: Mapping[str, Any], loop: LinearLoop) -> Array:
        n, m = loop.n, loop.m
        if "C" in tab:
            if "c" in tab or "phi" in tab:
                raise self.fail("[controller]", "give either C or the pair c, phi (C = c U(phi)), not both")
            return self.matrix("[controller] C", tab["C"], m, n, f" (m x n with m = {m} from V and n = {n} from T)")
        if "c" in tab and "phi" in tab:
            if (m, n) != (2, 2):
                raise self.fail("[controller] c, phi", f"C = c U(phi) is 2 x 2, but this loop needs m x n = {m} x {n}")
            c = self.number("[controller] c", tab["c"])
            phi = self.number("[controller] phi", tab["phi"])
            return c * rotation(phi)
        missing = "phi" if "c" in tab else ("c" if "phi" in tab else "C")
        raise self.fail(f"[controller] {missing}", "missing key; give C (m x n), or c and phi for C = c U(phi)")

    def objective(self, tab: Mapping[str, Any]) -> tuple[Objective, tuple[Budget, ...], int]:
        tau = 1
        if "pi_tau" in tab:
            t = tab["pi_tau"]
            if not _is_number(t) or float(t) != int(t) or int(t) < 1:
                raise self.fail("[objective] pi_tau", f"expected an integer >= 1 (the PI lead time), got {_describe(t)}")
            tau = int(t)
        obj: Objective = PI(tau)
        for key, term in (("state_power", StatePower()), ("motor_power", MotorPower()), ("weight_decay", WeightDecay())):
            if key in tab:
                w = self.weight(f"[objective] {key}", tab[key])
                if w:
                    obj = obj - w * term
        budgets: list[Budget] = []
        for key, term in (("state_power_budget", StatePower()), ("motor_power_budget", MotorPower())):
            if key in tab:
                lim = self.number(f"[objective] {key}", tab[key])
                if lim <= 0:
                    raise self.fail(f"[objective] {key}", f"expected a budget > 0, got {tab[key]!r}")
                budgets.append(term <= lim)
        return obj, tuple(budgets), tau

    def rule(self, tab: object, where: str = "[rule]") -> RuleSpec:
        if not isinstance(tab, Mapping):
            raise self.fail(where, f"expected a table, got {_describe(tab)}")
        if "name" not in tab:
            raise self.fail(f"{where} name", f"missing key; expected one of {', '.join(RULE_NAMES)}")
        name = tab["name"]
        if not isinstance(name, str) or name not in RULE_NAMES:
            raise self.fail(f"{where} name", f"expected one of {', '.join(RULE_NAMES)}, got {_describe(name)}")
        allowed = _RULE_KEYS[name]
        params: dict[str, Any] = {}
        for key, value in tab.items():
            if key == "name":
                continue
            at = f"{where} {key}"
            if key not in allowed:
                keys = ", ".join(("name",) + allowed)
                raise self.fail(at, f"unknown key for rule {name!r}; expected one of {keys}")
            if key in ("eps", "norm", "gain"):
                v = self.number(at, value)
                if v <= 0 and key != "gain":
                    raise self.fail(at, f"expected a number > 0, got {value!r}")
                if v < 0:
                    raise self.fail(at, f"expected a number >= 0, got {value!r}")
                params[key] = v
            elif key == "lam":
                params[key] = self.weight(at, value)
            elif key == "parameterization":
                if value not in PARAMETERIZATIONS:
                    raise self.fail(at, f"expected one of {', '.join(PARAMETERIZATIONS)}, got {_describe(value)}")
                params[key] = value
            elif key == "rule":
                params[key] = self.rule(value, f"{where}.rule")
        for key in _RULE_REQUIRED[name]:
            if key not in params:
                what = {"eps": "a learning rate eps > 0", "lam": "a penalty weight lam", "norm": "a norm > 0",
                        "rule": "an inner rule table, e.g. rule = { name = \"eq30\", eps = 0.01 }"}[key]
                raise self.fail(f"{where} {key}", f"missing key; rule {name!r} needs {what}")
        if params.get("parameterization") == "fixed_gain" and "gain" not in params:
            raise self.fail(f"{where} gain", "missing key; parameterization = 'fixed_gain' needs the fixed strength gain")
        return RuleSpec(name, params)


def build_rule(spec: LoopSpec) -> Any:
    """The :mod:`pictl.learning` rule the file's ``[rule]`` describes.

    ``"gradient"`` ascends the file's ``[objective]`` (on ``C = c U(phi)`` with
    ``parameterization = "rotation"``, on ``phi`` alone with ``"fixed_gain"`` and ``gain = c``).

    Raises
    ------
    LoopFileError
        No ``[rule]``, a ``"gradient"`` rule without ``[objective]``, or parameters the rule rejects.
    """
    if spec.rule is None:
        raise LoopFileError(f"{spec.path}: [rule]: missing table; add e.g. [rule] name = \"eq29\", eps = 0.01, lam = 0.002")
    try:
        from pictl.learning import make_rule  # type: ignore[attr-defined]
    except ImportError:
        from pictl.learning.rules import make_rule
    try:
        return make_rule(_rule_mapping(spec, spec.rule, "[rule]"))
    except LoopFileError:
        raise
    except PictlError as exc:
        raise LoopFileError(f"{spec.path}: [rule]: {exc}") from None


def _rule_mapping(spec: LoopSpec, rule: RuleSpec, where: str) -> dict[str, Any]:
    out: dict[str, Any] = {"name": rule.name}
    for key, val in rule.params.items():
        if key == "rule":
            out["rule"] = _rule_mapping(spec, val, f"{where}.rule")
        elif key not in ("parameterization", "gain"):
            out[key] = val
    if rule.name == "gradient":
        if spec.objective is None:
            raise LoopFileError(f"{spec.path}: {where} name: rule 'gradient' ascends the file's [objective], which is missing")
        out["objective"] = spec.objective
        par = rule.params.get("parameterization", "full")
        if par == "rotation":
            from pictl.controllers import Rotation

            out["parameterization"] = Rotation()
        elif par == "fixed_gain":
            from pictl.learning.parameterizations import FixedGainRotation

            out["parameterization"] = FixedGainRotation(rule.params["gain"])
        if par != "full" and (spec.loop.m, spec.loop.n) != (2, 2):
            raise LoopFileError(f"{spec.path}: {where} parameterization: {par!r} is C = c U(phi), 2 x 2, "
                                f"but this loop needs m x n = {spec.loop.m} x {spec.loop.n}")
    return out
