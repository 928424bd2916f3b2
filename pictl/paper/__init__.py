"""The paper's case studies and learning experiments (Ay, Bernigau, Der, Prokopenko 2012, Sec 4-6).

- :mod:`~pictl.paper.cases`: the case studies of Sec 4.1-4.3, 5, 6 as functions, with closed forms
  (also reachable as ``pictl.cases``).
- :mod:`~pictl.paper.experiments`: the learning experiments of Sec 4.1, 4.2, 6.1, 6.3 as
  functions returning records.
"""

from pictl.paper import cases, experiments
from pictl.paper.experiments import (
    FrequencySweep,
    ResonancePath,
    ResonanceRecord,
    Sec6Record,
    UnderActuatedRecord,
    rotation_part,
    sec6_learning,
    sec6_under_actuated,
    sec41_frequency_sweep,
    sec63_resonance,
    under_actuated_loop,
)

__all__ = [
    "cases",
    "experiments",
    "sec41_frequency_sweep",
    "FrequencySweep",
    "sec63_resonance",
    "ResonanceRecord",
    "ResonancePath",
    "sec6_learning",
    "Sec6Record",
    "sec6_under_actuated",
    "UnderActuatedRecord",
    "under_actuated_loop",
    "rotation_part",
]
