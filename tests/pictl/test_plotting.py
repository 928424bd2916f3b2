"""pictl.plot_landscape: the Fig. 2 landscape on a given Axes (Agg canvas), its maxima marked."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

import pictl


def _axes() -> object:
    fig = Figure()
    FigureCanvasAgg(fig)
    return fig.add_subplot()


def test_landscape_and_its_maxima_at_tau_3() -> None:
    ax = _axes()
    assert pictl.plot_landscape(0.8, 0.05, 3, ax, grid=401) is ax
    ax.figure.canvas.draw()
    curve, *marks = ax.lines
    phi = np.linspace(0.0, np.pi, 401)
    np.testing.assert_array_equal(curve.get_xdata(), phi)
    np.testing.assert_allclose(curve.get_ydata(), pictl.cases.random_world_landscape(phi, 0.8, 0.05, 3))
    # Fig. 2 caption: two global maxima (a mirror pair about pi/2) and one local maximum at pi/2
    assert [m.get_marker() for m in marks] == ["*", "o", "*"]
    x = [float(m.get_xdata()[0]) for m in marks]
    assert x[1] == pytest.approx(np.pi / 2, abs=1e-6) and x[0] + x[2] == pytest.approx(np.pi, abs=1e-6)
    assert x[0] == pytest.approx(0.32976, abs=1e-4)
    labels = [t.get_text() for t in ax.legend().get_texts()]
    assert labels == [r"$\tau = 3$", "global maximum", "local maximum"]


def test_given_maxima_are_drawn_as_given() -> None:
    ax = _axes()
    pictl.plot_landscape(0.8, 0.05, 1, ax, grid=11, maxima=[(1.5, 0.3, True)])
    assert len(ax.lines) == 2 and list(ax.lines[1].get_xdata()) == [1.5]
    with pytest.raises(pictl.InvalidParameterError, match="grid"):
        pictl.plot_landscape(0.8, 0.05, 1, _axes(), grid=10**7)
