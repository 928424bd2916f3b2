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

Limits: only regular files of at most :data:`MAX_FILE_BYTES` are read (a device such as
``/dev/zero`` or a FIFO is refused before reading); every number has magnitude at most
``1e100`` (:data:`pictl.checks.MAX_ABS`); ``pi_tau`` is at most
:data:`pictl.checks.MAX_TAU`; ``n`` and ``m`` are at most :data:`MAX_DIMENSION`; rules
nest at most :data:`MAX_RULE_DEPTH` deep.
"""

from __future__ import annotations

import inspect
import math
import numbers
import os
import tomllib
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pictl._errors import LoopFileError, PictlError
from pictl._loopfile_text import MAX_FILE_BYTES, describe, is_number, quoted_key, read_regular_file, shape_text, short
from pictl.checks import MAX_ABS, MAX_TAU
from pictl.controllers import Rotation, rotation
from pictl.learning.parameterizations import FixedGainRotation
from pictl.learning.rules import RULES, make_rule
from pictl.loop import LinearLoop
from pictl.loopspec import LoopSpec, RuleSpec
from pictl.lqr import check_lqr_weights
from pictl.lyapunov import check_stable, spectral_radius
from pictl.objectives import PI, Budget, MotorPower, Objective, StatePower, WeightDecay

__all__ = [
    "MAX_DIMENSION",
    "MAX_FILE_BYTES",
    "MAX_RULE_DEPTH",
    "PARAMETERIZATIONS",
    "RULE_NAMES",
    "LoopSpec",
    "RuleSpec",
    "build_rule",
    "load_loop",
    "loads_loop",
]

Array = NDArray[np.float64]

#: Largest number of sensors ``n`` or motors ``m`` (an ``m x m`` motor noise is built from a number).
MAX_DIMENSION = 2000
#: Deepest nesting of ``[rule]`` tables (``normalized`` holds an inner ``rule``).
MAX_RULE_DEPTH = 8

#: Rule names a ``[rule]`` table may give (the keys of :data:`pictl.learning.rules.RULES`).
RULE_NAMES: tuple[str, ...] = tuple(RULES)
#: Controller parameterisations a ``"gradient"`` rule may ascend on.
PARAMETERIZATIONS: tuple[str, ...] = ("full", "rotation", "fixed_gain")
#: Keys of a ``[rule]`` table the file adds to a rule's own arguments (they choose the parameterisation).
_PARAMETERIZATION_KEYS: tuple[str, ...] = ("parameterization", "gain")


def _rule_keys(name: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``(allowed, required)`` keys of a ``[rule]`` table, read off the constructor ``RULES[name]``.

    ``objective`` comes from the file's ``[objective]`` and ``parameterization`` is
    given by name (with ``gain`` for ``"fixed_gain"``), so neither is a plain key.
    """
    params = inspect.signature(RULES[name]).parameters
    own = tuple(p for p in params if p not in ("objective", "parameterization"))
    required = tuple(p for p in own if params[p].default is inspect.Parameter.empty)
    extra = _PARAMETERIZATION_KEYS if "parameterization" in params else ()
    return own + extra, required


_RULE_KEYS: dict[str, tuple[str, ...]] = {name: _rule_keys(name)[0] for name in RULES}
_RULE_REQUIRED: dict[str, tuple[str, ...]] = {name: _rule_keys(name)[1] for name in RULES}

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
        The file cannot be read, is not a regular file (a directory, device or FIFO), is
        larger than :data:`MAX_FILE_BYTES`, is not UTF-8 or not valid TOML (also: nested too
        deep for the parser), lacks ``[loop]``, has an unknown key, a non-number, a number
        beyond ``1e100`` or not finite, a ``pi_tau`` that is not an integer from 1 to
        ``MAX_TAU``, a matrix of the wrong shape, or a noise covariance that is not a
        covariance. The message starts with the file and names the key (``"loop.toml:
        [controller] C[0][1]: ..."``); an error the API raises on a value keeps its reason.

    Examples
    --------
    >>> spec = load_loop("examples/loops/oscillator.toml")  # doctest: +SKIP
    >>> spec.loop, spec.objective                             # doctest: +SKIP
    (LinearLoop(n=2, m=2), PI() - 0.1 * StatePower())
    """
    try:
        p = Path(path)
    except TypeError:
        raise LoopFileError(f"path must be a str or path-like naming a loop file, got {describe(path)}") from None
    raw = read_regular_file(p)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise LoopFileError(f"{p}: not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    return loads_loop(text, p)


def loads_loop(text: str, source: str | os.PathLike[str] = "<string>") -> LoopSpec:
    """Parse the TOML text of a loop file; ``source`` names it in error messages.

    See :func:`load_loop`.
    """
    if not isinstance(source, (str, os.PathLike)):
        raise LoopFileError(f"source must name the text (a str or os.PathLike), got {describe(source)}")
    src = Path(source)
    if not isinstance(text, str):
        raise LoopFileError(f"{src}: expected the TOML text as a str, got {describe(text)}")
    if len(text) > MAX_FILE_BYTES:
        raise LoopFileError(f"{src}: longer than {MAX_FILE_BYTES // 2**20} Mi characters; not a loop file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise LoopFileError(f"{src}: not valid TOML: {exc}") from None
    except RecursionError:
        raise LoopFileError(f"{src}: not valid TOML: arrays or inline tables nested too deep") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise LoopFileError(f"{src}: not valid TOML: a value the parser cannot convert ({short(exc)})") from None
    return _Parser(src).parse(data)


# -- parsing ----------------------------------------------------------------------------


class _Parser:
    """Turns the dictionary from :mod:`tomllib` into a :class:`LoopSpec`, naming keys on error."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, where: str, what: str) -> LoopFileError:
        return LoopFileError(f"{self.path}: {where}: {what}")

    @contextmanager
    def api(self, where: str) -> Iterator[None]:
        """A :class:`pictl.PictlError` from the API objects built for ``where`` becomes a LoopFileError on it."""
        try:
            yield
        except LoopFileError:
            raise
        except PictlError as exc:
            raise self.fail(where, str(exc)) from None

    # -- generic values -----------------------------------------------------------------
    def table(self, data: Mapping[str, Any], name: str, keys: tuple[str, ...] | set[str]) -> Mapping[str, Any]:
        tab = data[name] if name in data else None
        if not isinstance(tab, Mapping):
            raise self.fail(f"[{name}]", f"expected a table, got {describe(tab)}")
        for key in tab:
            if key not in keys:
                expected = ", ".join(sorted(keys, key=str.lower))
                raise self.fail(f"[{name}] {quoted_key(key)}", f"unknown key; expected one of {expected}")
        return tab

    def number(self, where: str, value: object) -> float:
        if not is_number(value):
            raise self.fail(where, f"expected a number, got {describe(value)}")
        try:
            v = float(value)  # type: ignore[arg-type]
        except OverflowError:  # an integer beyond the float range
            v = math.inf
        if not abs(v) <= MAX_ABS:
            raise self.fail(where, f"expected a finite number of magnitude at most {MAX_ABS:g}, got {describe(value)}")
        return v

    def integer(self, where: str, value: object, lo: int, hi: int, what: str) -> int:
        """An integer in ``[lo, hi]`` (an integral float such as ``2.0`` is accepted; nan and inf are not)."""
        ok = is_number(value) and (isinstance(value, numbers.Integral) or float(value).is_integer())  # type: ignore[arg-type]
        if not ok or not lo <= int(value) <= hi:  # type: ignore[call-overload]
            raise self.fail(where, f"expected an integer from {lo} to {hi} ({what}), got {describe(value)}")
        return int(value)  # type: ignore[call-overload]

    def weight(self, where: str, value: object) -> float:
        v = self.number(where, value)
        if v < 0:
            raise self.fail(where, f"expected a penalty weight >= 0, got {describe(value)}")
        return v

    def matrix(self, where: str, value: object, rows: int | None, cols: int | None, why: str = "") -> Array:
        want = f"a {shape_text(rows, cols)} matrix{why}"
        if not isinstance(value, list) or not value or not all(isinstance(r, list) for r in value):
            raise self.fail(where, f"expected {want} written as a list of rows, got {describe(value)}")
        r, width = len(value), len(value[0])
        if max(r, width) > MAX_DIMENSION:  # before looking at millions of entries
            raise self.fail(where, f"expected {want} with at most {MAX_DIMENSION} rows and columns, "
                                   f"got {r} rows of {width} entries")
        for i, row in enumerate(value):
            if len(row) != width:
                raise self.fail(where, f"expected {want}; row {i} has {len(row)} entries but row 0 has {width}")
            for j, x in enumerate(row):
                if not is_number(x):
                    raise self.fail(f"{where}[{i}][{j}]", f"expected a number, got {describe(x)}")
        c = width
        if (rows is not None and r != rows) or (cols is not None and c != cols) or c == 0:
            raise self.fail(where, f"expected {want}, got {r} x {c}")
        try:
            arr = np.array(value, dtype=float)
        except OverflowError:  # an integer beyond the float range: number() names the entry
            arr = np.array([[self.number(f"{where}[{i}][{j}]", x) for j, x in enumerate(row)]
                            for i, row in enumerate(value)])
        bad = np.argwhere(~(np.abs(arr) <= MAX_ABS))
        if bad.size:
            i, j = (int(k) for k in bad[0])
            self.number(f"{where}[{i}][{j}]", value[i][j])  # raises, naming the entry
        return arr

    def covariance(self, where: str, value: object, size: int, why: str) -> Array:
        if is_number(value):
            v = self.number(where, value)  # size <= MAX_DIMENSION: matrix() capped n and m
            if v < 0:
                raise self.fail(where, f"expected a variance >= 0 (a number s means s * I), got {describe(value)}")
            return v * np.eye(size)
        return self.matrix(where, value, size, size, why)

    # -- tables ---------------------------------------------------------------------------
    def parse(self, data: Mapping[str, Any]) -> LoopSpec:
        for key in data:
            if key not in _TOP:
                raise self.fail(
                    quoted_key(key) if not isinstance(data[key], Mapping) else f"[{quoted_key(key)}]",
                    "unknown key; expected the tables [loop], [controller], [objective], [rule], [lqr] "
                    "(and optional title, description strings)",
                )
        if "loop" not in data:
            raise self.fail("[loop]", "missing table; a loop file needs [loop] with T, V and sensor_noise")
        title = data.get("title", "")
        for key in ("title", "description"):
            if key in data and not isinstance(data[key], str):
                raise self.fail(key, f"expected a string, got {describe(data[key])}")
        with self.api("[loop]"):
            loop = self.loop(self.table(data, "loop", set(_LOOP_KEYS)))
        C = None
        if "controller" in data:
            with self.api("[controller]"):
                C = self.controller(self.table(data, "controller", set(_CONTROLLER_KEYS)), loop)
        objective: Objective | None = None
        budgets: tuple[Budget, ...] = ()
        tau = 1
        if "objective" in data:
            with self.api("[objective]"):
                objective, budgets, tau = self.objective(self.table(data, "objective", set(_OBJECTIVE_KEYS)))
        rule = None
        if "rule" in data:
            with self.api("[rule]"):
                rule = self.rule(data["rule"])
        lqr = None
        if "lqr" in data:
            with self.api("[lqr]"):
                lqr = self.lqr(self.table(data, "lqr", set(_LQR_KEYS)), loop)
        return LoopSpec(self.path, loop, C, objective, budgets, rule, tau, title or self.path.name, lqr)

    def loop(self, tab: Mapping[str, Any]) -> LinearLoop:
        for key in ("T", "V", "sensor_noise"):
            if key not in tab:
                raise self.fail(f"[loop] {key}",
                                "missing key; [loop] needs T (n x n), V (n x m) and sensor_noise (n x n)")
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
            msg = str(exc)
            culprit = next((k for k in ("sensor_noise", "motor_noise") if msg.startswith(k + " ")), None)
            raise self.fail("[loop]" if culprit is None else f"[loop] {culprit}", msg) from None

    def lqr(self, tab: Mapping[str, Any], loop: LinearLoop) -> tuple[Array, Array]:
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
            with self.api("[controller] phi"):
                U = rotation(phi)
            return c * U
        missing = "phi" if "c" in tab else ("c" if "phi" in tab else "C")
        raise self.fail(f"[controller] {missing}", "missing key; give C (m x n), or c and phi for C = c U(phi)")

    def objective(self, tab: Mapping[str, Any]) -> tuple[Objective, tuple[Budget, ...], int]:
        tau = 1
        if "pi_tau" in tab:
            tau = self.integer("[objective] pi_tau", tab["pi_tau"], 1, MAX_TAU, "the PI lead time")
        with self.api("[objective] pi_tau"):
            obj: Objective = PI(tau)
        penalties = (("state_power", StatePower()), ("motor_power", MotorPower()), ("weight_decay", WeightDecay()))
        for key, term in penalties:
            if key in tab:
                w = self.weight(f"[objective] {key}", tab[key])
                if w:
                    with self.api(f"[objective] {key}"):
                        obj = obj - w * term
        budgets: list[Budget] = []
        for key, term in (("state_power_budget", StatePower()), ("motor_power_budget", MotorPower())):
            if key in tab:
                lim = self.number(f"[objective] {key}", tab[key])
                if lim <= 0:
                    raise self.fail(f"[objective] {key}", f"expected a budget > 0, got {describe(tab[key])}")
                with self.api(f"[objective] {key}"):
                    budgets.append(term <= lim)
        return obj, tuple(budgets), tau

    def rule(self, tab: object, where: str = "[rule]", depth: int = 1) -> RuleSpec:
        if not isinstance(tab, Mapping):
            raise self.fail(where, f"expected a table, got {describe(tab)}")
        if depth > MAX_RULE_DEPTH:
            raise self.fail(where, f"rules nested more than {MAX_RULE_DEPTH} deep")
        if "name" not in tab:
            raise self.fail(f"{where} name", f"missing key; expected one of {', '.join(RULE_NAMES)}")
        name = tab["name"]
        if not isinstance(name, str) or name not in RULE_NAMES:
            raise self.fail(f"{where} name", f"expected one of {', '.join(RULE_NAMES)}, got {describe(name)}")
        allowed = _RULE_KEYS[name]
        params: dict[str, Any] = {}
        for key, value in tab.items():
            if key == "name":
                continue
            at = f"{where} {quoted_key(key)}"
            if key not in allowed:
                keys = ", ".join(("name",) + allowed)
                raise self.fail(at, f"unknown key for rule {name!r}; expected one of {keys}")
            if key in ("eps", "norm", "gain"):
                v = self.number(at, value)
                if v <= 0 and key != "gain":
                    raise self.fail(at, f"expected a number > 0, got {describe(value)}")
                if v < 0:
                    raise self.fail(at, f"expected a number >= 0, got {describe(value)}")
                params[key] = v
            elif key == "lam":
                params[key] = self.weight(at, value)
            elif key == "parameterization":
                if value not in PARAMETERIZATIONS:
                    raise self.fail(at, f"expected one of {', '.join(PARAMETERIZATIONS)}, got {describe(value)}")
                params[key] = value
            elif key == "rule":
                params[key] = self.rule(value, f"{where}.rule", depth + 1)
        for key in _RULE_REQUIRED[name]:
            if key not in params:
                what = {"eps": "a learning rate eps > 0", "lam": "a penalty weight lam", "norm": "a norm > 0",
                        "rule": "an inner rule table, e.g. rule = { name = \"eq30\", eps = 0.01 }"}[key]
                raise self.fail(f"{where} {key}", f"missing key; rule {name!r} needs {what}")
        if params.get("parameterization") == "fixed_gain" and "gain" not in params:
            raise self.fail(f"{where} gain",
                            "missing key; parameterization = 'fixed_gain' needs the fixed strength gain")
        return RuleSpec(name, params)


def build_rule(spec: LoopSpec) -> Any:
    """The :mod:`pictl.learning` rule the file's ``[rule]`` describes.

    ``"gradient"`` ascends the file's ``[objective]`` (on ``C = c U(phi)`` with
    ``parameterization = "rotation"``, on ``phi`` alone with ``"fixed_gain"`` and ``gain = c``).

    The rule is also started from the file's controller (``C = 0`` without ``[controller]``),
    as ``pictl learn`` and ``pictl check`` start it, so a controller the rule cannot start from
    is reported here: ``normalized`` with ``C = 0``, ``parameterization = "rotation"`` with a
    ``C`` that is not ``c U(phi)``, ``"fixed_gain"`` with a strength other than ``gain``, or a
    start (after ``normalized`` rescales ``C``) with an unstable closed loop (Eq. 13).

    Raises
    ------
    LoopFileError
        No ``[rule]``, a ``"gradient"`` rule without ``[objective]``, parameters the rule rejects
        (on ``[rule]``), or a controller it cannot start from (on ``[controller] C``, or
        ``[controller]`` when the table is missing).
    """
    if spec.rule is None:
        raise LoopFileError(f"{spec.path}: [rule]: missing table; "
                            'add e.g. [rule] name = "eq29", eps = 0.01, lam = 0.002')
    with spec.blame("[rule]"):
        rule = make_rule(_rule_mapping(spec, spec.rule, "[rule]"))
    if spec.C is not None:
        where, C0 = "[controller] C", spec.C
    else:
        where, C0 = "[controller]", np.zeros((spec.loop.m, spec.loop.n))
    try:
        C = np.asarray(rule.init(C0).C, dtype=float)
    except PictlError as exc:
        start = "this C" if spec.C is not None else "C = 0 (missing table)"
        raise LoopFileError(f"{spec.path}: {where}: rule {spec.rule.name!r} cannot start from {start}: {exc}") from None
    what = "closed loop R = T + V C" if spec.C is not None else "open loop T (no [controller], so C = 0)"
    if not np.array_equal(C, C0):
        what += f", with C as rule {spec.rule.name!r} starts it,"
    with spec.blame(where):
        check_stable(spectral_radius(spec.loop.closed_loop(C)), what)
    return rule


def _rule_mapping(spec: LoopSpec, rule: RuleSpec, where: str) -> dict[str, Any]:
    out: dict[str, Any] = {"name": rule.name}
    for key, val in rule.params.items():
        if key == "rule":
            out["rule"] = _rule_mapping(spec, val, f"{where}.rule")
        elif key not in ("parameterization", "gain"):
            out[key] = val
    if rule.name == "gradient":
        if spec.objective is None:
            raise LoopFileError(f"{spec.path}: {where} name: "
                                "rule 'gradient' ascends the file's [objective], which is missing")
        out["objective"] = spec.objective
        par = rule.params.get("parameterization", "full")
        if par == "rotation":
            out["parameterization"] = Rotation()
        elif par == "fixed_gain":
            out["parameterization"] = FixedGainRotation(rule.params["gain"])
        if par != "full" and (spec.loop.m, spec.loop.n) != (2, 2):
            raise LoopFileError(f"{spec.path}: {where} parameterization: {par!r} is C = c U(phi), 2 x 2, "
                                f"but this loop needs m x n = {spec.loop.m} x {spec.loop.n}")
    return out
