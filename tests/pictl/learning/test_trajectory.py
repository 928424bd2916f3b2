"""Trajectory.plot: each quantity drawn on a given Axes (Agg canvas), checked by its lines and their data."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

import pictl

L = pictl.learning
LOOP = pictl.LinearLoop([[0.5, 0.1], [0.0, 0.2]], [[1.0], [0.0]], np.eye(2), motor_noise=[[0.1]])


@pytest.fixture(scope="module")
def run() -> pictl.learning.Trajectory:
    return L.simulate(LOOP, L.eq29(eps=0.01, lam=0.002), np.zeros((1, 2)), 2000, ensemble=3, seed=1,
                      record_every=100)


def _axes() -> object:
    fig = Figure()
    FigureCanvasAgg(fig)
    return fig.add_subplot()


def test_pi_one_thin_line_per_robot_and_the_mean(run: pictl.learning.Trajectory) -> None:
    ax = _axes()
    assert run.plot("pi", ax) is ax
    ax.figure.canvas.draw()
    assert len(ax.lines) == 4
    for k, line in enumerate(ax.lines[:3]):
        np.testing.assert_array_equal(line.get_xdata(), run.times)
        np.testing.assert_allclose(line.get_ydata(), run.pi[:, k])
    np.testing.assert_allclose(ax.lines[3].get_ydata(), run.pi.mean(axis=1))
    assert ax.lines[3].get_label() == "PI, mean of 3 robots"
    assert ax.get_xscale() == "symlog" and list(ax.get_xticks()) == [0.0, 1000.0] and ax.get_xlim()[0] == 0.0


def test_controller_entries_of_one_robot(run: pictl.learning.Trajectory) -> None:
    ax = _axes()
    run.plot("C", ax, robot=2, log_time=False)
    assert [line.get_label() for line in ax.lines] == ["$C_{0,0}$", "$C_{0,1}$"]
    np.testing.assert_allclose(ax.lines[1].get_ydata(), run.C[:, 2, 0, 1])
    assert ax.get_xscale() == "linear"


def test_model_error_on_a_log_axis_or_a_note_for_the_true_model(run: pictl.learning.Trajectory) -> None:
    ax = _axes()
    run.plot("model_error", ax)
    assert len(ax.lines) == 4 and ax.get_yscale() == "log"
    np.testing.assert_allclose(ax.lines[3].get_ydata()[1:], run.model_error[1:].mean(axis=1))
    true = L.simulate(LOOP, L.eq29(eps=0.01, lam=0.002), np.zeros((1, 2)), 50, model="true")
    ax = _axes()
    true.plot("model_error", ax)
    assert len(ax.lines) == 0 and "true model given" in ax.texts[0].get_text()


def test_bad_arguments_name_themselves(run: pictl.learning.Trajectory) -> None:
    with pytest.raises(pictl.InvalidParameterError, match="quantity must be one of"):
        run.plot("entropy", _axes())
    with pytest.raises(pictl.InvalidParameterError, match="robot must be an integer from 0 to 2, got 3"):
        run.plot("C", _axes(), robot=3)


def test_load_refuses_empty_and_malformed_files(run: pictl.learning.Trajectory, tmp_path) -> None:
    path = run.save(tmp_path / "ok.npz")
    back = L.Trajectory.load(path)
    assert back.ensemble == 3 and "Trajectory(" in repr(back)
    good = dict(np.load(path))
    (tmp_path / "empty.npz").write_bytes(b"")
    (tmp_path / "zip.npz").write_bytes(b"PK\x03\x04 not a zip archive")
    np.save(tmp_path / "one.npy", np.ones(3))
    cases = {
        "empty.npz": "EOFError",  # EOFError escaped before
        "zip.npz": "BadZipFile",
        "one.npy": "single array",
    }
    changes = {
        "final_C": (np.array("garbage"), "final_C must be a real numeric array"),  # loaded, then repr IndexError
        "pi": (np.ones((21, 7)), r"pi must have shape \(21, 3\)"),
        "C": (np.ones((21, 3, 2, 1)), r"C must have shape \(21, 3, 1, 2\)"),
        "times": (np.linspace(0.0, 1.0, 21), "times must be a real numeric array of shape"),
        "states": (np.ones((21, 3)), r"states must have shape \(21, 3, 2\)"),
        "model_T": (np.ones((3, 3, 3)), r"model_T must have shape \(3, 2, 2\)"),
        "meta": (np.array("[1, 2]"), "meta must be a JSON object"),
    }
    for key, (value, message) in changes.items():
        name = f"bad_{key}.npz"
        np.savez(tmp_path / name, **{**good, key: value})
        cases[name] = message
    for name, message in cases.items():
        refused = f"not a trajectory file written by Trajectory.save .*{message}"
        with pytest.raises(pictl.InvalidParameterError, match=refused):
            L.Trajectory.load(tmp_path / name)
