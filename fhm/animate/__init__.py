"""Guide dynamics under wind, and randomness that follows the deformation (PAPER.md §4, Fig. 7-9).

- :func:`simulate` - a groom and a wind -> :class:`fhm.model.Animation` (frame 0 = rest pose);
  the physical model (pinned roots, inextensible segments, bending / shape stiffness, head
  collision of points and segments, a volume term over a grid, damping, gravity balanced by the
  draped rest pose) is documented in :mod:`fhm.animate.dynamics`;
- :class:`WindField` - the wind: constant direction, strength varying along each guide, across
  the head and in time (travelling gusts), keyed on a seed; named models ``"constant"`` (the
  paper's Fig. 7) and ``"gusty"`` (fhm's default) (:mod:`fhm.animate.wind`);
- :func:`spread` - crowding of guide points and spread of the tips against rest (the volume
  term's measure, :mod:`fhm.animate.spread`);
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
    DEFAULT_VOLUME,
    DEFAULT_VOLUME_CELL,
    DEFAULT_VOLUME_FRICTION,
    GRAVITY,
    MAX_FRAMES,
    Dynamics,
    prepare,
    simulate,
)
from .randomness import FIG9_RANDOMNESS_GAIN, deformation, randomness_schedule
from .spread import crowding, spread
from .wind import DEFAULT_GUST, DEFAULT_WIND, DEFAULT_WIND_MODEL, WIND_MODELS, WindField

__all__ = [
    "simulate", "prepare", "Dynamics", "WindField", "deformation", "randomness_schedule",
    "FIG9_RANDOMNESS_GAIN", "DEFAULT_WIND", "DEFAULT_GUST", "DEFAULT_SUBSTEPS", "DEFAULT_BEND_STIFFNESS",
    "DEFAULT_DAMPING", "DEFAULT_FTL_DAMPING", "DEFAULT_COLLISION_MARGIN", "MAX_FRAMES", "GRAVITY", "DEFAULT_VOLUME",
    "DEFAULT_VOLUME_FRICTION", "DEFAULT_VOLUME_CELL", "WIND_MODELS", "DEFAULT_WIND_MODEL", "spread", "crowding",
]
