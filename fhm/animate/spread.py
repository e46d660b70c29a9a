"""How the hair keeps its volume: crowding of guide points and spread of the tips, against the rest pose.

The volume term of :mod:`fhm.animate.dynamics` (item 6 of its model) should keep bundles apart
where the wind packs them together. :func:`spread` measures that without the simulation's own
grid: for every guide point (roots excluded) it counts the points of *other* guides within
``radius`` (a k-d tree over all points, exact), at the frame and at rest, and reports the
*crowding ratio* ``(count + 1) / (rest count + 1)`` - above 1 where hair is packed tighter than at
rest. Hair that moves as one sheet, passing through its neighbours, piles up where the wind drives
it (a long upper tail of the ratio); a volume term cuts that tail. It also reports the spread of
tip displacements across guides (a sheet moves every tip alike).
"""

from __future__ import annotations

import numpy as np

from ..errors import ValidationError
from ..model._validate import as_array, check_finite

__all__ = ["spread", "crowding", "CROWDED"]

CROWDED = 2.0
"""Crowding ratio above which a point counts as crowded (twice the neighbours it has at rest)."""


def crowding(points, radius: float = 0.01) -> np.ndarray:
    """(B, P) int64: per guide point, the number of points of other guides within ``radius`` (m)."""
    from scipy.spatial import cKDTree

    pts = np.asarray(points, np.float64)
    b, p = pts.shape[:2]
    flat = pts.reshape(-1, 3)
    guide = np.repeat(np.arange(b), p)
    pairs = cKDTree(flat).query_pairs(radius, output_type="ndarray")
    pairs = pairs[guide[pairs[:, 0]] != guide[pairs[:, 1]]]
    return np.bincount(pairs.ravel(), minlength=len(flat)).reshape(b, p)


def spread(points, rest, *, radius: float = 0.01) -> dict:
    """Crowding and tip spread of one frame of guides ``points`` (B, P, 3) against ``rest`` (B, P, 3).

    Returns a dict of floats: ``crowding_p90`` and ``crowding_p99`` (percentiles of the crowding
    ratio over the non-root points), ``crowded_fraction`` (share of them with a ratio above
    :data:`CROWDED`), ``crowding_mean``, and ``tip_spread`` (m: RMS distance of the tip displacements
    from their mean over the guides).
    """
    try:
        radius = float(radius)
    except (TypeError, ValueError):
        raise ValidationError(f"must be a number, got {radius!r}", attribute="radius") from None
    if not (np.isfinite(radius) and radius > 0):
        raise ValidationError(f"must be a finite number > 0, got {radius!r}", attribute="radius")
    rest = as_array("rest", rest, np.float64, (None, None, 3))
    points = as_array("points", points, np.float64, rest.shape)
    check_finite("rest", rest)
    check_finite("points", points)
    ratio = (crowding(points, radius)[:, 1:] + 1.0) / (crowding(rest, radius)[:, 1:] + 1.0)
    disp = points[:, -1] - rest[:, -1]
    return {"crowding_p90": float(np.percentile(ratio, 90)), "crowding_p99": float(np.percentile(ratio, 99)),
            "crowded_fraction": float((ratio > CROWDED).mean()), "crowding_mean": float(ratio.mean()),
            "tip_spread": float(np.sqrt(((disp - disp.mean(axis=0)) ** 2).sum(axis=1).mean()))}
