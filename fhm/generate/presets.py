"""Presets: the paper's head (Fig. 3-9) and the single bundle of Fig. 1."""

from __future__ import annotations

import numpy as np

from ..errors import ValidationError
from ..model import DEFAULT_HAIR_WIDTH, Groom, Head
from . import scalp, style

__all__ = ["paper", "fig1", "fig1_options", "PAPER_HEAD_RADII", "PAPER_HEAD_CENTER", "PAPER_BUNDLES",
           "PAPER_HAIRS", "PAPER_THICKNESS", "PAPER_RANDOMNESS", "FIG6_RANDOMNESS_SCALE", "FIG1_VARIANTS",
           "FIG1_THICKNESS", "FIG1_RANDOMNESS"]

PAPER_HEAD_RADII = (0.075, 0.095, 0.09)
"""Semi-axes (x = width / 2, y = height / 2, z = depth / 2) of the ellipsoid head, metres."""

PAPER_HEAD_CENTER = (0.0, 0.0, 0.0)
"""Centre of the ellipsoid head (eye level); the face looks down +Z."""

PAPER_BUNDLES = 1722
"""Bundles (= guides) of the paper's head (§3, Fig. 3)."""

PAPER_HAIRS = 76_619
"""Hairs, guides + branches, of the paper's head (§4, Fig. 5): about 44.5 per bundle."""

PAPER_THICKNESS = 0.002
"""Default bundle thickness (m): sigma of the root offset, about 0.4 x the 5 mm root spacing, so
neighbouring bundles just overlap and the scalp is covered (Fig. 5)."""

PAPER_RANDOMNESS = 0.02
"""Default bundle randomness (rad, about 1.1 degrees): nearly parallel hairs, the glossy straight
look of Fig. 5 (tips of 35 cm hair scatter by about 7 mm)."""

FIG6_RANDOMNESS_SCALE = 5.0
"""``randomness_scale`` for Fig. 6 ("large randomness", all other attributes as in Fig. 5)."""

HAIR_COLOR = (0.055, 0.032, 0.018)
"""Linear RGB of the paper head's hair (very dark brown)."""

FRINGE_START = 0.45
"""Roots with u_z (normalised coordinates) beyond FRINGE_START + 0.1 (half way up the 0.2 ramp), within +-50 degrees of
the face, grow the bangs."""

BROW_HEIGHT = 0.02
"""World y where the bangs are cut (just above the eyebrows)."""

TIP_HEIGHT_FRONT, TIP_HEIGHT_BACK = -0.29, -0.33
"""World y of the blunt cut of the long hair at the sides/front and at the back."""


def _tangent(v: np.ndarray, n: np.ndarray) -> np.ndarray:
    return v - (v * n).sum(axis=1, keepdims=True) * n


def paper(seed: int = 0, randomness_scale: float = 1.0, *, thickness: float = PAPER_THICKNESS,
          randomness: float = PAPER_RANDOMNESS, bundles: int = PAPER_BUNDLES, hairs: int = PAPER_HAIRS,
          points: int = 20, hair_width: float = DEFAULT_HAIR_WIDTH) -> Groom:
    """The paper's head: long straight hair on an ellipsoid, 1722 bundles, 76,619 hairs (Fig. 3-6).

    The head is ``Head.ellipsoid(PAPER_HEAD_RADII, PAPER_HEAD_CENTER)`` (15 x 19 x 18 cm, Y up,
    face towards +Z). Roots are blue noise over the scalp, which ends at a natural hairline
    (forehead, temples, sideburns, over the ears, nape; :mod:`fhm.generate.scalp`), lifted
    0.2 mm off the skin so that every guide point lies strictly outside the ellipsoid. Each
    root's hair count is proportional to the scalp area nearest to it (its Voronoi cell), rounded
    by largest remainders so the total is exactly ``hairs``. Guides (:mod:`fhm.generate.style`)
    leave the scalp along its normal, are combed back (the bangs forward), fall under gravity and
    drape the head; they are cut bluntly: bangs just above the eyebrows, the rest at shoulder
    height, so lengths vary smoothly over the scalp from 3-10 cm (bangs) to about 50 cm (crown,
    running over the back of the head), median 37 cm; only the edge of the bangs is a step.

    Parameters
    ----------
    seed : int
        Seeds the root lattice, the hairline's irregularity and (as ``Groom.seed``) the branches.
        The same seed gives the same groom.
    randomness_scale : float
        Multiplies every bundle's randomness: 1 for Fig. 5, ``FIG6_RANDOMNESS_SCALE`` for Fig. 6.
    thickness : float
        Bundle thickness (m), sigma of the branch root offset (see :mod:`fhm.generate.expansion`).
    randomness : float
        Bundle randomness (rad), sigma of the branch rotation, before ``randomness_scale``.
    bundles, hairs : int
        Number of bundles and total hairs (guides + branches); hairs >= bundles.
    points : int
        Points per guide (the paper: 20, i.e. 19 segments).
    hair_width : float
        Hair diameter (m).

    Returns
    -------
    Groom
        With ``head`` set, per-bundle ``color``, ``scalp_direction`` = the ellipsoid normal at
        each root.

    Examples
    --------
    >>> g = paper()
    >>> g.n_bundles, g.total_hairs, g.points_per_guide
    (1722, 76619, 20)
    """
    if not np.isfinite(randomness_scale) or randomness_scale < 0:
        raise ValidationError(f"must be a finite number >= 0, got {randomness_scale!r}", attribute="randomness_scale")
    if bundles < 1 or hairs < bundles:
        raise ValidationError(f"need 1 <= bundles <= hairs, got {bundles} bundles, {hairs} hairs", attribute="hairs")
    if points < 2:
        raise ValidationError(f"guides need at least 2 points, got {points}", attribute="points")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValidationError(f"must be an integer >= 0, got {seed!r}", attribute="seed")
    rng = np.random.default_rng([int(seed), 0x46484D])  # "FHM"
    radii = np.asarray(PAPER_HEAD_RADII, np.float64)
    center = np.asarray(PAPER_HEAD_CENTER, np.float64)
    head = Head.ellipsoid(radii, center)

    # 1. roots: blue noise on the scalp, hair counts from the Voronoi areas
    freq = np.array([2.0, 3.0, 5.0, 7.0, 11.0])
    jitter = np.stack([np.radians([1.2, 0.9, 0.6, 0.5, 0.4]), freq, rng.uniform(0, 2 * np.pi, 5)], axis=1)
    roots = scalp.sample_roots(radii, center, bundles, rng, jitter=jitter)
    u, normal = roots["u"], roots["normal"]
    hair_count = scalp.largest_remainder(roots["area"], hairs, minimum=1)
    lift = 2e-4
    root = roots["position"] + lift * normal

    # 2. styling: combing flow (bangs forward, the rest back), layers, cut heights
    az, el = scalp.azimuth_elevation(u)
    fringe = style._smoothstep(FRINGE_START, FRINGE_START + 0.2, u[:, 2]) * (1.0 - style._smoothstep(np.radians(38), np.radians(60),
                                                                                  np.abs(az)))
    bangs = fringe >= 0.5  # combed forward and cut above the eyebrows; the rest combed back
    comb = np.stack([np.where(bangs, 0.0, 1.5 * u[:, 0]), np.zeros_like(az), np.where(bangs, 1.0, -1.0)], axis=1)
    flow = _tangent(comb, normal)
    el_min = el.min()
    layer = (el - el_min) / max(np.pi / 2 - el_min, 1e-9)
    back = 0.5 * (1.0 - np.cos(az))
    cut = np.where(bangs, BROW_HEIGHT, TIP_HEIGHT_FRONT + (TIP_HEIGHT_BACK - TIP_HEIGHT_FRONT) * back)
    fine = style.drape(root, normal, flow, layer, radii, center, lift=lift)
    lengths = style.cut_lengths(fine, cut)
    guides = style.resample(fine, lengths, points)

    # 3. attributes
    return paper_attributes(guides, hair_count, normal, head, rng, thickness=thickness,
                            randomness=randomness * randomness_scale, seed=seed, hair_width=hair_width)


def paper_attributes(guides, hair_count, normal, head, rng, *, thickness: float, randomness: float, seed: int,
                     hair_width: float) -> Groom:
    """The Groom of ``guides`` with the paper preset's bundle attributes: ``hair_count`` hairs per
    bundle, one ``thickness`` and ``randomness``, scalp directions ``normal``, and a colour that
    varies a little from bundle to bundle (drawn from ``rng`` last)."""
    bundles = len(guides)
    shade = 1.0 + 0.06 * rng.standard_normal((bundles, 1))
    color = np.clip(np.asarray(HAIR_COLOR)[None, :] * shade, 0.0, 1.0)
    return Groom(
        guides=guides,
        branch_count=hair_count - 1,
        thickness=np.full(bundles, thickness),
        randomness=np.full(bundles, randomness),
        scalp_direction=normal,
        seed=int(seed),
        hair_width=hair_width,
        color=color,
        head=head,
    )


# -- Fig. 1 -------------------------------------------------------------------------------------
FIG1_VARIANTS = ("a", "b", "c", "d", "e", "f")
"""(a) guide only; (b) 10 branches by rotation; (c) by horizontal and (d) by vertical
translation; (e) 10 and (f) 100 branches by rotation + translation."""

FIG1_THICKNESS = 0.004
"""Thickness (m) of the Fig. 1 bundle (where translation is used)."""

FIG1_RANDOMNESS = 0.06
"""Randomness (rad) of the Fig. 1 bundle (where rotation is used)."""

_FIG1 = {  # variant: (branch_count, uses rotation, uses translation, translate axis)
    "a": (0, True, True, None),
    "b": (10, True, False, None),
    "c": (10, False, True, (1.0, 0.0, 0.0)),
    "d": (10, False, True, (0.0, 1.0, 0.0)),
    "e": (10, True, True, None),
    "f": (100, True, True, None),
}


def fig1_guide(points: int = 20) -> np.ndarray:
    """The guide of Fig. 1(a): a gently curved 16 cm hair hanging from a scalp that faces the viewer.

    Returns
    -------
    (points, 3) float64
        Root first, near the origin (the frame of :meth:`fhm.render.Camera.fig1`).
    """
    t = np.linspace(0.0, 1.0, points)
    x = -0.03 + 0.05 * t + 0.015 * np.sin(2.0 * np.pi * t)
    y = 0.10 - 0.16 * t + 0.012 * np.sin(np.pi * t)
    z = 0.012 * np.sin(np.pi * t)
    return np.stack([x, y, z], axis=1)


def _variant(variant: str) -> tuple:
    key = str(variant).lower()
    if key not in _FIG1:
        raise ValidationError(f"must be one of {', '.join(FIG1_VARIANTS)}, got {variant!r}", attribute="variant")
    return _FIG1[key]


def fig1(variant: str = "f", *, seed: int = 0) -> Groom:
    """The single bundle of the paper's Fig. 1, variant "a".."f" (PAPER.md §2.3).

    One 20-point guide (:func:`fig1_guide`) with scalp direction ``normalize(0, 0.5, 0.866)`` (the
    scalp faces the viewer and up) and

    - "a": the guide alone (branch_count 0);
    - "b": 10 branches by rotation only (thickness 0);
    - "c": 10 by horizontal translation, "d": 10 by vertical translation (randomness 0; expand
      with ``**fig1_options(variant)``, which restricts the translation to that axis);
    - "e": 10 by rotation + translation;
    - "f": 100 by rotation + translation: 66 stored values for 101 hairs (6060 per-strand, §2.4).

    Thickness ``FIG1_THICKNESS`` and randomness ``FIG1_RANDOMNESS`` where used, 0 otherwise.
    No head.

    Examples
    --------
    >>> g = fig1("f")
    >>> g.n_bundles, g.points_per_guide, int(g.branch_count[0]), g.storage_values
    (1, 20, 100, 66)
    """
    count, rotate, translate, _ = _variant(variant)
    n = np.array([[0.0, 0.5, np.sqrt(0.75)]])
    return Groom(
        guides=fig1_guide()[None],
        branch_count=[count],
        thickness=[FIG1_THICKNESS if translate else 0.0],
        randomness=[FIG1_RANDOMNESS if rotate else 0.0],
        scalp_direction=n / np.linalg.norm(n),
        seed=seed,
        color=[HAIR_COLOR],
    )


def fig1_options(variant: str) -> dict:
    """Keyword arguments of :func:`fhm.generate.expand` that complete a Fig. 1 variant.

    ``{"translate_axis": (1, 0, 0)}`` for "c" (horizontal), ``(0, 1, 0)`` for "d" (vertical), ``{}``
    otherwise. Usage: ``expand(fig1(v), **fig1_options(v))``. The axes are world directions; seen
    frontally (:meth:`fhm.render.Camera.fig1`, :meth:`~fhm.render.Camera.paper`) they are the
    screen's horizontal and vertical.
    """
    axis = _variant(variant)[3]
    return {} if axis is None else {"translate_axis": axis}
