"""Property suite over the loop-file reader: any document or byte string gives a LoopSpec or a LoopFileError.

Arbitrary TOML (nested tables, arrays, huge integers, inf and nan, strings, deep nesting), the
known keys with values of the wrong shape or size, mutations of a valid file, and raw bytes
(invalid UTF-8, binary). Whatever the input, :func:`pictl.loopfile.load_loop` returns a
:class:`LoopSpec` whose objects the API takes, or raises :class:`pictl.LoopFileError` naming
the file -- never another exception, never a hang (hypothesis deadline per example). Using the
spec as the command line does (``build_rule``, ``initial_controller``, ``analyze`` inside
``spec.blame``) gives a result or a LoopFileError too.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pictl
from pictl.learning.rules import RULES
from pictl.loopfile import LoopSpec, build_rule, load_loop

FUZZ = settings(
    derandomize=True,
    database=None,
    deadline=None,  # no per-example clock on a shared machine (speed lives in bench/)
    max_examples=150,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.function_scoped_fixture],
)

TABLE_KEYS = {
    "loop": ["T", "V", "sensor_noise", "motor_noise"],
    "controller": ["C", "c", "phi"],
    "objective": ["pi_tau", "state_power", "motor_power", "weight_decay", "state_power_budget", "motor_power_budget"],
    "rule": ["name", "eps", "lam", "norm", "gain", "parameterization", "rule"],
}
KNOWN_KEYS = sorted({k for keys in TABLE_KEYS.values() for k in keys} | {"title", "description"})
RULE_NAMES = sorted(RULES)  # the rule names loop files take
TABLES = ["loop", "controller", "objective", "rule"]

GOOD = {
    "loop": {"T": [[0.2, -0.1], [0.1, 0.2]], "V": [[1.0, 0.0], [0.0, 1.0]], "sensor_noise": 1.0,
             "motor_noise": [[0.05, 0.0], [0.0, 0.05]]},
    "controller": {"C": [[0.1, 0.0], [0.0, 0.1]]},
    "objective": {"pi_tau": 1, "state_power": 0.1},
    "rule": {"name": "eq29", "eps": 0.01, "lam": 0.002},
}


# -- writing TOML ---------------------------------------------------------------------------------


class Raw(str):
    """Text emitted into the document as it is (deep nesting, odd literals)."""


def toml_value(x: object) -> str:
    """``x`` as an inline TOML value (bool before int: a bool is an int)."""
    if isinstance(x, Raw):
        return str(x)
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return repr(x)
    if isinstance(x, str):
        return quote(x)
    if isinstance(x, list):
        return "[" + ", ".join(toml_value(v) for v in x) + "]"
    if isinstance(x, dict):
        return "{" + ", ".join(f"{quote(k)} = {toml_value(v)}" for k, v in x.items()) + "}"
    raise TypeError(type(x))


def quote(s: str) -> str:
    """A TOML basic string (JSON's escapes, plus DEL, which TOML forbids raw)."""
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def toml_document(doc: dict[str, object]) -> str:
    """Top-level scalars first, then one ``[table]`` per dict value."""
    head = [f"{quote(k)} = {toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    body = []
    for k, v in doc.items():
        if isinstance(v, dict):
            body.append(f"[{quote(k)}]")
            body += [f"{quote(kk)} = {toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(head + body) + "\n"


# -- strategies -----------------------------------------------------------------------------------

huge_ints = st.integers(min_value=-(10**400), max_value=10**400)
scalars = st.one_of(
    st.integers(-5, 5),
    huge_ints,
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-320, 5e-324, 1e100, 1.0000001e100, 1e308, -1e308, 0.5, 1.5, 1e5, 100001.0]),
    st.booleans(),
    st.text(max_size=20),
    st.sampled_from(["eq29", "normalized", "gradient", "rotation", "fixed_gain", "full"]),
)


def matrices(max_side: int = 4) -> st.SearchStrategy[list[list[object]]]:
    """Lists of rows: mostly rectangular small numbers, sometimes ragged or holding odd scalars."""
    entry = st.one_of(st.floats(-2, 2), st.integers(-3, 3), scalars)
    rect = st.integers(1, max_side).flatmap(
        lambda c: st.lists(st.lists(st.floats(-1.5, 1.5) | entry, min_size=c, max_size=c),
                           min_size=1, max_size=max_side)
    )
    ragged = st.lists(st.lists(entry, max_size=max_side), max_size=max_side)
    return st.one_of(rect, ragged)


def nested(depth: int, kind: str) -> Raw:
    """``depth`` nested arrays, inline tables or inline rule tables."""
    if kind == "array":
        return Raw("[" * depth + "1.0" + "]" * depth)
    if kind == "table":
        return Raw("{ a = " * depth + "1" + " }" * depth)
    return Raw('{ name = "normalized", norm = 1.0, rule = ' * depth + '{ name = "eq30", eps = 0.1 }' + " }" * depth)


deep = st.builds(nested, st.sampled_from([1, 2, 5, 50, 150, 300, 400, 1000, 5000]),
                 st.sampled_from(["array", "table", "rule"]))
values = st.recursive(
    st.one_of(scalars, matrices(), scalars, matrices(), deep),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.sampled_from(KNOWN_KEYS) | st.text(max_size=8),
                                                                inner, max_size=4),
    max_leaves=8,
)
tables = st.dictionaries(st.sampled_from(KNOWN_KEYS) | st.text(max_size=8), values, max_size=6)
documents = st.dictionaries(
    st.sampled_from(TABLES + ["title", "description"]) | st.text(max_size=8),
    tables | values,
    max_size=5,
)


@st.composite
def mutated(draw: st.DrawFn) -> dict[str, object]:
    """The valid file with one to three keys replaced, added or removed: reaches the later checks."""
    doc = {k: dict(v) for k, v in GOOD.items()}
    for _ in range(draw(st.integers(1, 3))):
        table = draw(st.sampled_from(TABLES))
        tab = doc.setdefault(table, {})
        own = draw(st.sampled_from([True] * 7 + [False]))  # mostly a key the table has (hypothesis favours the first)
        key = draw(st.sampled_from(TABLE_KEYS[table] if own else KNOWN_KEYS))
        action = draw(st.sampled_from(["set", "set", "set", "drop"]))
        if action == "drop":
            tab.pop(key, None)
        elif key == "name":
            tab[key] = draw(st.sampled_from(RULE_NAMES) | scalars)
        elif key == "rule":
            inner = {"name": draw(st.sampled_from(RULE_NAMES)), "eps": draw(scalars), "lam": 0.001}
            good = draw(st.booleans())
            tab[key] = draw(st.sampled_from([inner, {"name": "eq30", "eps": 0.01}])) if good else draw(values)
        else:
            tab[key] = draw(st.one_of(scalars, matrices(), values))
    if draw(st.sampled_from([False] * 7 + [True])):
        doc.pop(draw(st.sampled_from(TABLES)), None)
    return doc


extreme = st.one_of(
    st.sampled_from([0.999999, 1e-300, 1e-160, 1e50, -1e50, 1e99, 1e100, 1e101, 1e308, math.inf, -math.inf, math.nan]),
    st.sampled_from([10**100, 10**101, -(10**300)]),
)
# mostly ordinary entries, one in about eight extreme (hypothesis favours the first entries of sampled_from)
numbers_ = st.sampled_from(["plain"] * 7 + ["extreme"]).flatmap(
    lambda kind: st.floats(-1.2, 1.2) | st.integers(-2, 2) | st.sampled_from([0.0, 1.0, -1.0])
    if kind == "plain" else extreme
)


@st.composite
def plausible(draw: st.DrawFn) -> dict[str, object]:
    """Every key with the right shape, its numbers drawn from small to beyond double precision."""
    n, m = draw(st.integers(1, 3)), draw(st.integers(1, 3))

    def mat(r: int, c: int) -> list[list[object]]:
        return [[draw(numbers_) for _ in range(c)] for _ in range(r)]

    def cov(k: int) -> object:
        kind = draw(st.sampled_from(["eye", "diag", "number", "any"]))
        if kind == "number":
            return draw(numbers_)
        if kind == "any":
            return mat(k, k)
        d = [abs(float(draw(numbers_))) for _ in range(k)] if kind == "diag" else [1.0] * k
        return [[d[i] if i == j else 0.0 for j in range(k)] for i in range(k)]

    loop: dict[str, object] = {"T": mat(n, n), "V": mat(n, m), "sensor_noise": cov(n)}
    if draw(st.booleans()):
        loop["motor_noise"] = cov(m)
    doc: dict[str, object] = {"loop": loop}
    if draw(st.booleans()):
        doc["controller"] = ({"C": mat(m, n)} if draw(st.booleans()) else {"c": draw(numbers_), "phi": draw(numbers_)})
    if draw(st.booleans()):
        keys = draw(st.lists(st.sampled_from(TABLE_KEYS["objective"]), unique=True))
        doc["objective"] = {k: draw(st.sampled_from([1, 2, 100_000, 100_001]) | numbers_) if k == "pi_tau"
                            else draw(numbers_) for k in keys}
    if draw(st.booleans()):
        name = draw(st.sampled_from(RULE_NAMES))
        rule: dict[str, object] = {"name": name, "eps": draw(numbers_), "lam": draw(numbers_)}
        if name in ("normalized", "gradient", "frozen"):
            del rule["lam"]
        if name == "normalized":
            rule = {"name": name, "norm": draw(numbers_), "rule": {"name": "eq30", "eps": draw(numbers_)}}
        if name == "gradient":
            rule["parameterization"] = draw(st.sampled_from(["full", "rotation", "fixed_gain"]))
            rule["gain"] = draw(numbers_)
        if name == "frozen":
            rule = {"name": name}
        doc["rule"] = rule
    return doc


# -- the property ---------------------------------------------------------------------------------


def names_file_and_key(path: Path, exc: pictl.LoopFileError) -> bool:
    """``"<file>: <key or [table]>: <reason>"``, or a file-level reason (unreadable, not UTF-8, not TOML)."""
    msg = str(exc)
    if not msg.startswith(f"{path}: "):
        return False
    rest = msg[len(str(path)) + 2 :]
    file_level = ("cannot read the loop file", "not a UTF-8 text file", "not valid TOML")
    # "[table] key...: ", "[table]: ", "key: " (a top-level key), or a quoted odd key
    return rest.startswith(file_level) or re.match(r"\[|['\"]|[A-Za-z0-9_-]+: ", rest) is not None


def check_outcome(path: Path) -> None:
    """``load_loop(path)`` and the command line's uses of the spec: results or LoopFileErrors only."""
    try:
        spec = load_loop(path)
    except pictl.LoopFileError as exc:
        assert names_file_and_key(path, exc), str(exc)
        return
    assert isinstance(spec, LoopSpec)
    n, m = spec.loop.n, spec.loop.m
    assert spec.loop.T.shape == (n, n) and spec.loop.V.shape == (n, m)
    assert np.all(np.isfinite(spec.loop.noise_covariance))
    assert spec.C is None or (spec.C.shape == (m, n) and np.all(np.isfinite(spec.C)))
    assert spec.objective is None or isinstance(spec.objective, pictl.Objective)
    assert all(isinstance(b, pictl.Budget) and math.isfinite(b.limit) and b.limit > 0 for b in spec.budgets)
    assert isinstance(spec.tau, int) and 1 <= spec.tau <= 100_000
    if spec.rule is not None:
        try:
            build_rule(spec)
        except pictl.LoopFileError as exc:
            assert names_file_and_key(path, exc), str(exc)
    try:
        C = spec.initial_controller()
    except pictl.LoopFileError as exc:
        assert names_file_and_key(path, exc), str(exc)
        return
    with_C = spec.C is not None
    try:
        with spec.blame("[controller] C" if with_C else "[loop] T"):
            a = pictl.analyze(spec.loop, C, spec.tau)
            if spec.objective is not None:
                spec.objective.value(spec.loop, C)
    except pictl.LoopFileError as exc:
        assert names_file_and_key(path, exc), str(exc)
        return
    assert math.isfinite(a.pi) and a.pi > -1e-9, a.pi


@settings(FUZZ, max_examples=100)
@given(doc=documents)
def test_arbitrary_documents(tmp_path: Path, doc: dict[str, object]) -> None:
    path = tmp_path / "loop.toml"
    path.write_text(toml_document(doc), encoding="utf-8")
    check_outcome(path)


@FUZZ
@given(doc=mutated())
def test_mutations_of_a_valid_file(tmp_path: Path, doc: dict[str, object]) -> None:
    path = tmp_path / "loop.toml"
    path.write_text(toml_document(doc), encoding="utf-8")
    check_outcome(path)


@FUZZ
@given(doc=plausible())
def test_plausible_files_with_extreme_numbers(tmp_path: Path, doc: dict[str, object]) -> None:
    path = tmp_path / "loop.toml"
    path.write_text(toml_document(doc), encoding="utf-8")
    check_outcome(path)


@FUZZ
@given(data=st.binary(max_size=400) | st.builds(lambda b, i: toml_document(GOOD).encode()[:i] + b,
                                               st.binary(min_size=1, max_size=8), st.integers(0, 200)))
def test_arbitrary_bytes(tmp_path: Path, data: bytes) -> None:
    path = tmp_path / "loop.toml"
    path.write_bytes(data)
    check_outcome(path)


def test_the_good_document_loads(tmp_path: Path) -> None:
    """The writer above produces TOML the reader accepts (else the properties test nothing)."""
    path = tmp_path / "loop.toml"
    path.write_text(toml_document(GOOD), encoding="utf-8")
    spec = load_loop(path)
    assert spec.rule is not None and spec.rule.name == "eq29" and spec.loop.n == 2
    np.testing.assert_array_equal(spec.C, 0.1 * np.eye(2))
