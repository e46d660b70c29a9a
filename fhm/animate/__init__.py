"""Guide dynamics under wind, and randomness that follows the deformation (PAPER.md §4, Fig. 7-9).

- :func:`simulate` - a groom and a wind -> :class:`fhm.model.Animation` (frame 0 = rest pose);
  the physical model (pinned roots, inextensible segments, bending / shape stiffness, head
  collision, damping, gravity balanced by the draped rest pose) is documented in
  :mod:`fhm.animate.dynamics`;
- :class:`WindField` - the wind: constant direction, strength varying along each guide, across
  the head and in time (travelling gusts), keyed on a seed (:mod:`fhm.animate.wind`);
- :func:`deformation`, :func:`randomness_schedule`, :data:`FIG9_RANDOMNESS_GAIN` - randomness
  ``r_rest (1 + K d)`` growing with each guide's deformation d (:mod:`fhm.animate.randomness`).

The numba step is :mod:`fhm.animate._kernels`; its NumPy twin, :mod:`fhm.animate._reference`,
is the slow path the benchmark compares it with.
"""

from .dynamics import (
    DEFAULT_BEND_STIFFNESS,
    DEFAULT_COLLISION_MARGIN,
    DEFAULT_DAMPING,
    DEFAULT_FTL_DAMPING,
    DEFAULT_SUBSTEPS,
    GRAVITY,
    MAX_FRAMES,
    Dynamics,
    prepare,
    simulate,
)
from .randomness import FIG9_RANDOMNESS_GAIN, deformation, randomness_schedule
from .wind import DEFAULT_GUST, DEFAULT_WIND, WindField

__all__ = [
    "simulate", "prepare", "Dynamics", "WindField", "deformation", "randomness_schedule",
    "FIG9_RANDOMNESS_GAIN", "DEFAULT_WIND", "DEFAULT_GUST", "DEFAULT_SUBSTEPS", "DEFAULT_BEND_STIFFNESS",
    "DEFAULT_DAMPING", "DEFAULT_FTL_DAMPING", "DEFAULT_COLLISION_MARGIN", "MAX_FRAMES", "GRAVITY",
]
