"""Randomness that grows with deformation (PAPER.md §4, Fig. 9).

"Bundle randomness can change together with the deformation, and the branches follow." Each
bundle's randomness at frame f is its rest value scaled by its guide's deformation:

.. math::

    r_{fb} = r_b \\, (1 + K \\, d_{fb}), \\qquad
    d_{fb} = \\frac{1}{P \\, \\ell_b} \\sum_{i=0}^{P-1} \\lVert x_{fbi} - X_{bi} \\rVert

where ``X`` is the rest guide, ``x`` the guide at frame f and ``l_b`` the rest guide's length:
``d`` is the mean point displacement from rest in guide lengths (dimensionless, 0 at rest; a
guide whose points moved on average by a tenth of its length has d = 0.1). ``K = 0`` keeps the
randomness constant (Fig. 8); :data:`FIG9_RANDOMNESS_GAIN` is the gain of Fig. 9.
"""

from __future__ import annotations

import numpy as np

from ..errors import ValidationError

__all__ = ["FIG9_RANDOMNESS_GAIN", "deformation", "randomness_schedule"]

FIG9_RANDOMNESS_GAIN = 20.0
"""K of Fig. 9. Under the default wind the paper head's guides reach a median d of about 0.19 at
frame 10 and 0.13 at frame 20 (up to about 0.4 for the long hair), so their randomness grows
about 3.5-5 fold (2-5.4 fold over the bundles) - the range of Fig. 6's "large randomness": branches visibly fan
out where the hair is blown."""


def deformation(points, rest) -> np.ndarray:
    """Mean point displacement from rest over guide length, per frame and bundle.

    Parameters
    ----------
    points : (F, B, P, 3) or (B, P, 3) float
        Guides of F frames (or of one frame).
    rest : (B, P, 3) float
        Rest guides.

    Returns
    -------
    (F, B) or (B,) float64
        d >= 0; 0 for a guide at rest.
    """
    x = np.asarray(points, np.float64)
    r = np.asarray(rest, np.float64)
    length = np.linalg.norm(np.diff(r, axis=1), axis=-1).sum(axis=1)
    shift = np.linalg.norm(x - r, axis=-1).mean(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(length > 0, shift / length, 0.0)


def randomness_schedule(rest_randomness, deform, gain: float) -> np.ndarray:
    """``r_rest (1 + gain d)``: (B,) rest randomness and (F, B) (or (B,)) deformation -> float32 randomness.

    Examples
    --------
    >>> randomness_schedule([0.02, 0.04], [[0.0, 0.0], [0.1, 0.5]], 10.0).tolist()  # doctest: +ELLIPSIS
    [[0.0199..., 0.0399...], [0.0399..., 0.2399...]]
    """
    k = float(gain)
    if not np.isfinite(k) or k < 0:
        raise ValidationError(f"must be a finite number >= 0, got {gain!r}", attribute="randomness_gain")
    r = np.asarray(rest_randomness, np.float64)
    d = np.asarray(deform, np.float64)
    return (r * (1.0 + k * d)).astype(np.float32)
