"""Results that show themselves, and plot methods
=================================================

What a notebook sees: every result prints as a short summary (and as a table in Jupyter, through
``_repr_html_``), and the ``plot`` methods draw on a matplotlib Axes and return it
(python-control's convention: ``ax=None`` draws on a new figure).

Run:  python examples/notebook_objects.py
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

import pictl
import solvers

# %%
# A loop and a certified optimum
# ------------------------------
# Three sensors, one motor, motor noise (so a robot can learn its world model online).

loop = pictl.LinearLoop([[0.0, 0.3, 0.0], [0.0, 0.0, 0.3], [0.2, 0.0, 0.0]], [[1.0], [0.0], [0.0]],
                        np.eye(3), motor_noise=[[0.1]])
best = solvers.maximize(loop, pictl.PI() - 0.1 * pictl.StatePower(), backend="cvxpy")
print(repr(best))
print(repr(pictl.analyze(loop, best.C)))

# %%
# The PI a state-power budget buys
# --------------------------------
# One certified point per budget; the plot starts at the least feasible budget and marks ``C = 0``
# and the LQR gain.

curve = solvers.tradeoff(loop, pictl.StatePower(), levels=6)
print(repr(curve))
ax = curve.plot(controllers={"LQR": pictl.lqr_controller(loop)})

# %%
# A learning run
# --------------
# Eq. 29 on ten robots that learn the world model (recursive least squares) while they adapt.

rule = pictl.learning.eq29(eps=0.01, lam=0.002)
run = pictl.learning.simulate(loop, rule, np.zeros((1, 3)), 4000, ensemble=10, seed=1)
print(repr(run))
fig, (left, right) = plt.subplots(1, 2, figsize=(10, 3.6), layout="constrained")
run.plot("pi", left)
run.plot("model_error", right)

# %%
# The landscapes of Fig. 2
# ------------------------
# The exact PI over ``tau`` steps of the random world ``R = c U(phi)``, its maxima marked.

fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), layout="constrained")
for tau, ax in zip((1, 3), axes, strict=True):
    pictl.plot_landscape(0.8, 0.05, tau, ax)
    ax.legend(loc="lower center")
