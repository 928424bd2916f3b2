"""Loop files: what they describe, and an error naming the file and the key for every bad input."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import pictl
from pictl._errors import AllocationError
from pictl.loopfile import MAX_DIMENSION, MAX_FILE_BYTES, RULE_NAMES, LoopSpec, build_rule, load_loop, loads_loop

GOOD = """\
title = "a test loop"
[loop]
T = [[0.0, 0.1], [-0.1, 0.0]]
V = [[1.0, 0.0], [0.0, 1.0]]
sensor_noise = [[1.0, 0.0], [0.0, 1.0]]
motor_noise = [[0.1, 0.0], [0.0, 0.1]]
[controller]
C = [[0.5, 0.0], [0.0, 0.5]]
[objective]
pi_tau = 2
state_power = 0.1
motor_power = 0.05
weight_decay = 0.01
state_power_budget = 5.0
motor_power_budget = 3
[rule]
name = "eq29"
eps = 0.01
lam = 0.002
"""


@pytest.fixture
def good_file(tmp_path: Path) -> Path:
    p = tmp_path / "loop.toml"
    p.write_text(GOOD)
    return p


def test_good_file_gives_the_api_objects(good_file: Path) -> None:
    spec = load_loop(good_file)
    assert isinstance(spec, LoopSpec)
    assert spec.path == good_file and spec.title == "a test loop"
    np.testing.assert_array_equal(spec.loop.T, [[0.0, 0.1], [-0.1, 0.0]])
    np.testing.assert_array_equal(spec.loop.noise_covariance, np.eye(2) + 0.1 * np.eye(2))
    np.testing.assert_array_equal(spec.C, 0.5 * np.eye(2))
    assert spec.tau == 2
    expected = pictl.PI(2) - 0.1 * pictl.StatePower() - 0.05 * pictl.MotorPower() - 0.01 * pictl.WeightDecay()
    C = np.array([[0.3, -0.2], [0.1, 0.4]])
    assert spec.objective is not None
    assert spec.objective.value(spec.loop, C) == pytest.approx(expected.value(spec.loop, C), rel=1e-14)
    assert [b.limit for b in spec.budgets] == [5.0, 3.0]
    assert isinstance(spec.budgets[0].term, pictl.StatePower) and isinstance(spec.budgets[1].term, pictl.MotorPower)
    assert spec.rule is not None and spec.rule.name == "eq29"
    assert spec.rule.eps == 0.01 and spec.rule.lam == 0.002


def test_optional_tables_absent() -> None:
    spec = loads_loop("[loop]\nT = [[0.5]]\nV = [[1.0]]\nsensor_noise = [[2.0]]\n")
    assert spec.C is None and spec.objective is None and spec.rule is None and spec.budgets == ()
    assert spec.tau == 1 and spec.loop.n == 1


def test_rotation_controller_and_scalar_noise() -> None:
    spec = loads_loop(
        "[loop]\nT = [[0.0, 0.0], [0.0, 0.0]]\nV = [[1.0, 0.0], [0.0, 1.0]]\nsensor_noise = 0.5\n"
        "[controller]\nc = 0.8\nphi = 0.7\n"
    )
    np.testing.assert_allclose(spec.C, 0.8 * pictl.rotation(0.7))
    np.testing.assert_array_equal(spec.loop.sensor_noise, 0.5 * np.eye(2))


def test_underactuated_shapes() -> None:
    spec = loads_loop(
        "[loop]\nT = [[0.0, 0.3, 0.0], [0.0, 0.0, 0.3], [0.2, 0.0, 0.0]]\nV = [[1.0], [0.0], [0.0]]\n"
        "sensor_noise = 1.0\n[controller]\nC = [[0.1, 0.0, 0.0]]\n[objective]\nstate_power = 0.1\n"
    )
    assert (spec.loop.n, spec.loop.m) == (3, 1) and spec.C is not None and spec.C.shape == (1, 3)
    assert spec.objective is not None and repr(spec.objective) == "PI() - 0.1 * StatePower()"


RULE_TABLES = {
    "eq27": "eps = 0.01",
    "eq29": "eps = 0.01\nlam = 0.002",
    "eq30": "eps = 0.01",
    "eq31": "eps = 0.01",
    "eq32": "eps = 0.01\nlam = 0.001",
    "gradient": 'eps = 0.05\nparameterization = "rotation"',
    "normalized": 'norm = 0.5\nrule = { name = "eq30", eps = 0.01 }',
    "frozen": "",
}


@pytest.mark.parametrize("name", RULE_NAMES)
def test_every_rule_name_is_accepted_and_built(name: str) -> None:
    head = GOOD.split("[rule]")[0]
    spec = loads_loop(f'{head}[rule]\nname = "{name}"\n{RULE_TABLES[name]}\n')
    assert spec.rule is not None and spec.rule.name == name
    rule = build_rule(spec)
    assert rule.name.startswith(name)
    state = rule.init(spec.C)
    dC = rule.expected_update(spec.loop, state.C)
    assert np.asarray(dC).shape == (2, 2)


def test_gradient_rule_needs_an_objective() -> None:
    head = GOOD.split("[objective]")[0]
    spec = loads_loop(f'{head}[rule]\nname = "gradient"\neps = 0.1\n', "g.toml")
    with pytest.raises(pictl.LoopFileError, match=r"g.toml: \[rule\] name: .*\[objective\]"):
        build_rule(spec)


def test_rule_parameters_the_rule_rejects_name_the_file() -> None:
    spec = loads_loop(GOOD.replace("lam = 0.002", "lam = 0.02"), "r.toml")  # lam >= eps: gamma <= 0
    with pytest.raises(pictl.LoopFileError, match=r"r.toml: \[rule\]: .*lam"):
        build_rule(spec)


def test_examples_load() -> None:
    import tomllib

    paths = sorted(Path(__file__).resolve().parents[2].joinpath("examples", "loops").glob("*.toml"))
    assert paths
    for path in paths:
        spec = load_loop(path)
        raw = tomllib.loads(path.read_text(encoding="utf-8"))["loop"]
        np.testing.assert_array_equal(spec.loop.T, np.array(raw["T"], dtype=float))  # the file's numbers, exactly
        np.testing.assert_array_equal(spec.loop.V, np.array(raw["V"], dtype=float).reshape(spec.loop.n, -1))


BAD = [
    # (replace this, with this, words the message must contain)
    ("V = [[1.0, 0.0], [0.0, 1.0]]", "V = [[1.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 1.0, 1.0]]",
     ["[loop] V", "2 x m", "3 x 3"]),
    ("C = [[0.5, 0.0], [0.0, 0.5]]", "C = [[0.5, 0.0, 1.0], [0.0, 0.5, 1.0]]",
     ["[controller] C", "2 x 2", "got 2 x 3"]),
    ("sensor_noise = [[1.0, 0.0], [0.0, 1.0]]", "sensor_noise = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]",
     ["[loop] sensor_noise", "2 x 2", "got 2 x 3"]),
    ("motor_noise = [[0.1, 0.0], [0.0, 0.1]]", "motor_noise = [[0.1]]", ["[loop] motor_noise", "2 x 2", "got 1 x 1"]),
    ("T = [[0.0, 0.1], [-0.1, 0.0]]", "T = [[0.0, 0.1, 0.2], [-0.1, 0.0, 0.0]]", ["[loop] T", "square", "2 x 3"]),
    ("T = [[0.0, 0.1], [-0.1, 0.0]]", 'T = [[0.0, "a"], [-0.1, 0.0]]', ["[loop] T[0][1]", "expected a number", "'a'"]),
    ("T = [[0.0, 0.1], [-0.1, 0.0]]", "T = [[0.0, true], [-0.1, 0.0]]", ["[loop] T[0][1]", "expected a number"]),
    ("T = [[0.0, 0.1], [-0.1, 0.0]]", "T = [[0.0, 0.1], [-0.1]]", ["[loop] T", "row 1 has 1 entries"]),
    ("T = [[0.0, 0.1], [-0.1, 0.0]]", "T = 3", ["[loop] T", "list of rows"]),
    ("T = [[0.0, 0.1], [-0.1, 0.0]]\n", "", ["[loop] T", "missing key"]),
    ("[loop]", "[world]", ["[world]", "unknown key"]),
    ("sensor_noise = [[1.0, 0.0], [0.0, 1.0]]", "sensor_noise = [[1.0, 2.0], [2.0, 1.0]]",
     ["[loop]", "sensor_noise", "positive semidefinite"]),
    ("sensor_noise = [[1.0, 0.0], [0.0, 1.0]]", "sensor_noise = [[1.0, 0.5], [0.0, 1.0]]",
     ["sensor_noise", "symmetric"]),
    ("sensor_noise = [[1.0, 0.0], [0.0, 1.0]]\nmotor_noise = [[0.1, 0.0], [0.0, 0.1]]",
     "sensor_noise = [[1.0, 0.0], [0.0, 0.0]]", ["[loop]", "singular"]),
    ("sensor_noise = [[1.0, 0.0], [0.0, 1.0]]", "sensor_noise = -1.0", ["[loop] sensor_noise", ">= 0"]),
    ("C = [[0.5, 0.0], [0.0, 0.5]]", "c = 0.5", ["[controller] phi", "missing key"]),
    ("C = [[0.5, 0.0], [0.0, 0.5]]", "C = [[0.5, 0.0], [0.0, 0.5]]\nc = 0.5\nphi = 1.0", ["[controller]", "not both"]),
    ("C = [[0.5, 0.0], [0.0, 0.5]]", "K = 1.0", ["[controller] K", "unknown key"]),
    ("pi_tau = 2", "pi_tau = 0", ["[objective] pi_tau", "integer from 1 to 100000"]),
    ("pi_tau = 2", "pi_tau = 1.5", ["[objective] pi_tau", "integer from 1 to 100000"]),
    ("state_power = 0.1", 'state_power = "a lot"', ["[objective] state_power", "expected a number", "'a lot'"]),
    ("state_power = 0.1", "state_power = -0.1", ["[objective] state_power", ">= 0"]),
    ("state_power = 0.1", "state_powr = 0.1", ["[objective] state_powr", "unknown key", "state_power"]),
    ("state_power_budget = 5.0", "state_power_budget = 0", ["[objective] state_power_budget", "> 0"]),
    ('name = "eq29"', 'name = "eq99"', ["[rule] name", "eq29", "'eq99'"]),
    ('name = "eq29"\n', "", ["[rule] name", "missing key"]),
    ("eps = 0.01", "eps = -0.01", ["[rule] eps", "> 0"]),
    ("eps = 0.01\n", "", ["[rule] eps", "missing key"]),
    ("lam = 0.002", 'lam = "x"', ["[rule] lam", "expected a number"]),
    ("lam = 0.002", "lam = 0.002\nnorm = 1.0", ["[rule] norm", "unknown key for rule 'eq29'"]),
    ("lam = 0.002\n", "", ["[rule] lam", "missing key"]),
    ('name = "eq29"', 'name = "gradient"\nparameterization = "polar"', ["[rule] parameterization", "rotation"]),
    ('name = "eq29"\neps = 0.01\nlam = 0.002', 'name = "normalized"\nnorm = 1.0\nrule = { name = "eq30" }',
     ["[rule].rule eps", "missing key"]),
    ('title = "a test loop"', "title = 3", ["title", "expected a string"]),
    ('title = "a test loop"', "extra = 3", ["extra", "unknown key"]),
    ("[controller]", "[controller", ["not valid TOML", "line"]),
]


@pytest.mark.parametrize("old, new, words", BAD, ids=[f"bad{i}" for i in range(len(BAD))])
def test_bad_input_names_file_and_key(tmp_path: Path, old: str, new: str, words: list[str]) -> None:
    assert old in GOOD
    p = tmp_path / "bad_loop.toml"
    p.write_text(GOOD.replace(old, new, 1))
    with pytest.raises(pictl.LoopFileError) as err:
        load_loop(p)
    msg = str(err.value)
    assert str(p) in msg
    for w in words:
        assert w in msg, (w, msg)


def test_missing_loop_table(tmp_path: Path) -> None:
    p = tmp_path / "noloop.toml"
    p.write_text("[controller]\nC = [[1.0]]\n")
    with pytest.raises(pictl.LoopFileError, match=r"noloop.toml: \[loop\]: missing table"):
        load_loop(p)


def test_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(pictl.LoopFileError, match="cannot read"):
        load_loop(tmp_path / "absent.toml")
    with pytest.raises(pictl.LoopFileError, match="cannot read"):
        load_loop(tmp_path)  # a directory
    p = tmp_path / "binary.toml"
    p.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(pictl.LoopFileError, match="UTF-8"):
        load_loop(p)


def test_loop_file_error_is_a_pictl_error() -> None:
    with pytest.raises(pictl.PictlError):
        loads_loop("[loop]\n")


# -- issue 10: hostile values, non-regular files, errors from the API named on the key ------------------------

HOSTILE = [
    # (replace this, with this, the key the message must name)
    ("pi_tau = 2", "pi_tau = inf", "[objective] pi_tau"),
    ("pi_tau = 2", "pi_tau = -inf", "[objective] pi_tau"),
    ("pi_tau = 2", "pi_tau = nan", "[objective] pi_tau"),
    ("pi_tau = 2", "pi_tau = 1000000", "[objective] pi_tau"),
    ("pi_tau = 2", "pi_tau = 1e300", "[objective] pi_tau"),
    ("pi_tau = 2", "pi_tau = " + "7" * 400, "[objective] pi_tau"),
    ("T = [[0.0, 0.1], [-0.1, 0.0]]", "T = [[0.0, " + "1" * 400 + "], [-0.1, 0.0]]", "[loop] T[0][1]"),
    ("T = [[0.0, 0.1], [-0.1, 0.0]]", "T = [[0.0, 0.1], [-1e101, 0.0]]", "[loop] T[1][0]"),
    ("T = [[0.0, 0.1], [-0.1, 0.0]]", "T = [[nan, 0.1], [-0.1, 0.0]]", "[loop] T[0][0]"),
    ("V = [[1.0, 0.0], [0.0, 1.0]]", "V = [[1.0, 0.0], [0.0, -inf]]", "[loop] V[1][1]"),
    ("sensor_noise = [[1.0, 0.0], [0.0, 1.0]]", "sensor_noise = 1e200", "[loop] sensor_noise"),
    ("sensor_noise = [[1.0, 0.0], [0.0, 1.0]]", "sensor_noise = " + "9" * 300, "[loop] sensor_noise"),
    ("C = [[0.5, 0.0], [0.0, 0.5]]", "C = [[1e300, 0.0], [0.0, 0.5]]", "[controller] C[0][0]"),
    ("C = [[0.5, 0.0], [0.0, 0.5]]", "c = 1e300\nphi = 0.5", "[controller] c"),
    ("C = [[0.5, 0.0], [0.0, 0.5]]", "c = 0.5\nphi = -1e300", "[controller] phi"),
    ("state_power = 0.1", "state_power = 1e308", "[objective] state_power"),
    ("state_power_budget = 5.0", "state_power_budget = inf", "[objective] state_power_budget"),
    ("eps = 0.01", "eps = " + "3" * 500, "[rule] eps"),
    ("lam = 0.002", "lam = nan", "[rule] lam"),
]


@pytest.mark.parametrize("old, new, key", HOSTILE, ids=[f"hostile{i}" for i in range(len(HOSTILE))])
def test_hostile_values_name_file_and_key(tmp_path: Path, old: str, new: str, key: str) -> None:
    assert old in GOOD
    p = tmp_path / "hostile.toml"
    p.write_text(GOOD.replace(old, new, 1))
    with pytest.raises(pictl.LoopFileError) as err:
        load_loop(p)
    msg = str(err.value)
    assert msg.startswith(f"{p}: {key}: "), msg
    assert len(msg) < len(str(p)) + 250, msg  # a 400-digit number is described, not echoed


@pytest.mark.parametrize(
    "body",
    [
        "[rule]\nname = 'normalized'\nnorm = 1.0\nrule = " + "{ name = 'normalized', norm = 1.0, rule = " * 400
        + "{ name = 'eq30', eps = 0.1 }" + " }" * 400,
        "[loop]\nsensor_noise = " + "[" * 5000 + "]" * 5000,
        "[loop]\nT = [[" + "1" * 5000 + "]]",  # beyond Python's int-from-string limit: tomllib's ValueError
    ],
    ids=["deep_rules", "deep_arrays", "5000_digits"],
)
def test_what_tomllib_cannot_parse_is_a_loop_file_error(tmp_path: Path, body: str) -> None:
    p = tmp_path / "deep.toml"
    p.write_text(body)
    with pytest.raises(pictl.LoopFileError, match=r"^.*deep\.toml: not valid TOML: "):
        load_loop(p)


def test_rules_nest_a_bounded_depth() -> None:
    head = GOOD.split("[rule]")[0]
    inner = "{ name = 'eq30', eps = 0.1 }"
    for _ in range(9):
        inner = "{ name = 'normalized', norm = 1.0, rule = " + inner + " }"
    with pytest.raises(pictl.LoopFileError, match=r"n.toml: \[rule\](\.rule){8}: rules nested more than 8 deep"):
        loads_loop(f"{head}[rule]\nname = 'normalized'\nnorm = 1.0\nrule = {inner}\n", "n.toml")
    spec = loads_loop(f"{head}[rule]\nname = 'normalized'\nnorm = 1.0\nrule = {{ name = 'normalized', norm = 2.0, "
                      "rule = { name = 'eq30', eps = 0.1 } }\n")
    assert spec.rule is not None and spec.rule.params["rule"].params["rule"].name == "eq30"


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="no /dev/zero")
def test_devices_are_refused_without_reading() -> None:
    for dev in ("/dev/zero", "/dev/null"):
        with pytest.raises(pictl.LoopFileError, match=f"^{dev}: cannot read the loop file: it is a device"):
            load_loop(dev)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs")
def test_a_fifo_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "loop.toml"
    os.mkfifo(fifo)  # opening it for reading would block until a writer comes
    with pytest.raises(pictl.LoopFileError, match="not a regular file"):
        load_loop(fifo)


def test_files_beyond_the_size_cap_are_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import pictl._loopfile_text as text

    monkeypatch.setattr(text, "MAX_FILE_BYTES", len(GOOD))
    p = tmp_path / "big.toml"
    p.write_text(GOOD)
    assert load_loop(p).loop.n == 2  # exactly at the cap
    p.write_text(GOOD + "\n")
    with pytest.raises(pictl.LoopFileError, match=r"big.toml: cannot read the loop file: larger than"):
        load_loop(p)
    with pytest.raises(pictl.LoopFileError, match="longer than"):
        loads_loop(" " * (MAX_FILE_BYTES + 1))


def test_odd_paths_and_text(tmp_path: Path) -> None:
    with pytest.raises(pictl.LoopFileError, match="cannot read"):
        load_loop(str(tmp_path / "a\x00b.toml"))
    with pytest.raises(pictl.LoopFileError, match="path must be a str or path-like"):
        load_loop(3)  # type: ignore[arg-type]
    with pytest.raises(pictl.LoopFileError, match="expected the TOML text as a str"):
        loads_loop(b"[loop]")  # type: ignore[arg-type]
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + GOOD.encode())  # a byte-order mark, as some editors write
    assert load_loop(p).title == "a test loop"


def test_messages_stay_short_whatever_the_file_holds() -> None:
    key = "k" * 5000
    with pytest.raises(pictl.LoopFileError) as err:
        loads_loop(GOOD.replace("state_power = 0.1", f'"{key}\\n" = 0.1'), "s.toml")
    assert str(err.value).startswith("s.toml: [objective] 'kkk") and len(str(err.value)) < 400
    with pytest.raises(pictl.LoopFileError) as err:
        loads_loop(GOOD.replace("state_power = 0.1", f'state_power = "{key}"'), "s.toml")
    assert str(err.value).startswith("s.toml: [objective] state_power: expected a number") and len(str(err.value)) < 300


START = [
    # (the controller table, the rule table, the key named, words of the reason)
    ("C = [[0.0, 0.0], [0.0, 0.0]]", 'name = "normalized"\nnorm = 1.0\nrule = { name = "eq30", eps = 0.01 }',
     "[controller] C", "non-zero"),
    (None, 'name = "normalized"\nnorm = 1.0\nrule = { name = "eq30", eps = 0.01 }', "[controller]", "non-zero"),
    ("C = [[0.5, 0.1], [0.0, 0.5]]", 'name = "gradient"\neps = 0.1\nparameterization = "rotation"',
     "[controller] C", "c U(phi)"),
    ("c = 0.5\nphi = 0.2", 'name = "gradient"\neps = 0.1\nparameterization = "fixed_gain"\ngain = 0.7',
     "[controller] C", "strength"),
    ("C = [[0.1, 0.0], [0.0, 0.0]]", 'name = "normalized"\nnorm = 1.5\nrule = { name = "eq30", eps = 0.01 }',
     "[controller] C", "with C as rule 'normalized' starts it, is unstable"),
    ("C = [[1.5, 0.0], [0.0, 1.5]]", 'name = "eq30"\neps = 0.01', "[controller] C", "R = T + V C is unstable"),
]


@pytest.mark.parametrize("controller, rule, key, words", START, ids=[f"start{i}" for i in range(len(START))])
def test_a_controller_the_rule_cannot_start_from(controller: str | None, rule: str, key: str, words: str) -> None:
    head, rest = GOOD.split("[controller]\n")
    objective = "[objective]" + rest.split("[objective]")[1].split("[rule]")[0]
    text = head + (f"[controller]\n{controller}\n" if controller else "") + objective + f"[rule]\n{rule}\n"
    spec = loads_loop(text, "start.toml")
    with pytest.raises(pictl.LoopFileError) as err:
        build_rule(spec)
    msg = str(err.value)
    assert msg.startswith(f"start.toml: {key}: ") and words in msg, msg


def test_blame_names_the_file_for_errors_of_the_api() -> None:
    text = ("[loop]\nT = [[0.0, 1e50, 0.0], [0.0, 0.0, 1e50], [0.0, 0.0, 0.0]]\nV = [[1.0], [0.0], [0.0]]\n"
            "sensor_noise = 1.0\n[controller]\nC = [[0.0, 0.0, 0.0]]\n")
    spec = loads_loop(text, "big.toml")
    assert spec.initial_controller().shape == (1, 3)  # nilpotent R: stable, but Sigma is beyond double precision
    with pytest.raises(pictl.LoopFileError, match=r"^big.toml: \[controller\] C: .*(magnitude|entries up to)"), \
            spec.blame("[controller] C"):
        pictl.analyze(spec.loop, spec.C)
    with pytest.raises(AllocationError, match="^too many$"), spec.blame("[controller] C"):  # a count: unchanged
        raise AllocationError("too many")


def test_initial_controller_needs_a_stable_loop() -> None:
    spec = loads_loop(GOOD.replace("C = [[0.5, 0.0], [0.0, 0.5]]", "C = [[1.5, 0.0], [0.0, 1.5]]"), "u.toml")
    with pytest.raises(pictl.LoopFileError, match=r"^u.toml: \[controller\] C: closed loop R = T \+ V C is unstable"):
        spec.initial_controller()
    spec = loads_loop("[loop]\nT = [[1.2]]\nV = [[1.0]]\nsensor_noise = 1.0\n", "o.toml")
    with pytest.raises(pictl.LoopFileError, match=r"^o.toml: \[controller\]: open loop T .* unstable"):
        spec.initial_controller()
    np.testing.assert_array_equal(loads_loop(GOOD).initial_controller(), 0.5 * np.eye(2))


def test_dimensions_are_capped_before_the_entries_are_read() -> None:
    wide = "[" + ", ".join(["0.0"] * (MAX_DIMENSION + 1)) + "]"
    with pytest.raises(pictl.LoopFileError, match=rf"w.toml: \[loop\] V: .*at most {MAX_DIMENSION} rows and columns"):
        loads_loop(f"[loop]\nT = [[0.5]]\nV = [{wide}]\nsensor_noise = 1.0\nmotor_noise = 1.0\n", "w.toml")


def test_loads_loop_needs_a_source_name() -> None:
    with pytest.raises(pictl.LoopFileError, match=r"source must name the text \(a str or os.PathLike\)"):
        loads_loop("x = 1", None)  # type: ignore[arg-type]
