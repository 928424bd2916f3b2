"""scipy.linalg for the core, loaded on first use (lazy_loader, Scientific Python SPEC 1).

``import scipy.linalg`` costs about 0.25 s (it pulls in numpy.testing, f2py and importlib.metadata),
half of ``pictl --help``. The core's modules take ``sla`` from here; the real module loads at
the first attribute access (a Lyapunov solve, a Cholesky factor), and every later
``import scipy.linalg`` anywhere gets the same module.
"""

from __future__ import annotations

import lazy_loader as lazy

__all__ = ["sla"]

#: ``scipy.linalg`` (``sla.lapack`` its LAPACK wrappers). scipy itself is a light package whose
#: subpackages load on demand, so loading the parent eagerly (lazy_loader's warning) costs nothing.
sla = lazy.load("scipy.linalg", suppress_warning=True)
