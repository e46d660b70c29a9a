"""A groom on a mesh head: the paper's long straight hair, grown from roots on the mesh, draped with its SDF.

:func:`mesh_groom` is :func:`fhm.generate.paper` with the ellipsoid replaced by a mesh (any head from
:func:`fhm.model.load_head`):

- **roots**: blue noise on the mesh's scalp (:func:`fhm.generate.mesh_scalp.sample_mesh_roots`: the
  hairline rule or a vertex mask), hair counts from the Voronoi areas by largest remainders, each root
  lifted ``lift`` (0.2 mm) along its interpolated normal and, where the lifted point is still closer
  than ``lift`` to the surface (a thin or concave spot), pushed out along the distance field's gradient;
- **styling**: the paper's rules, read in the head's bounding ellipsoid
  (:func:`fhm.model.mesh.bounding_ellipsoid`): the bangs where the root's normalised direction faces
  forward, the rest combed back, layers by elevation, and the cut heights of
  :mod:`fhm.generate.presets` scaled from the paper head (centre 0, half-height 9.5 cm) to the mesh's
  box;
- **draping** (:func:`drape_sdf`, the mesh twin of :func:`fhm.generate.style.drape`, which is
  hard-wired to an ellipsoid): every guide leaves the root along the normal, turns towards gravity
  plus the combing flow with a bending radius, and a step that comes closer to the head than the
  clearance ``lift + smoothstep(0, ramp, s) * (clearance + layer * layer_clearance)`` is pushed out
  along the gradient of the head's signed distance field (:mod:`fhm.generate.sdf`) until it is at the
  clearance, so the hair slides over the mesh.

Every guide point is outside the head (signed distance > 0 by the field; checked).
"""

from __future__ import annotations

import numpy as np

from ..errors import ValidationError
from ..model import DEFAULT_HAIR_WIDTH, Groom, Head
from ..model.mesh import bounding_ellipsoid
from . import presets, scalp, style
from .mesh_scalp import sample_mesh_roots
from .sdf import SignedDistanceField, signed_distance_field

__all__ = ["mesh_groom", "drape_sdf", "PAPER_HALF_HEIGHT"]

PAPER_HALF_HEIGHT = 0.095
"""Half-height (m) of the paper head, the unit in which the presets' cut heights are scaled to a mesh."""

PUSH_ITERATIONS = 3
"""Gradient steps that move a draped point out to its clearance."""


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def _push_out(sdf: SignedDistanceField, q: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``q`` moved along the field's gradient until its signed distance is at least ``h`` (per row)."""
    for _ in range(PUSH_ITERATIONS):
        d, g = sdf.lookup(q)
        short = d < h
        if not short.any():
            break
        q[short] += (h[short] - d[short])[:, None] * _unit(g[short])
    return q


def drape_sdf(root, normal, flow, layer, sdf: SignedDistanceField, *, step: float = 0.002, length: float = 0.6,
              bend_radius: float = 0.005, flow_strength: float = 0.9, flow_decay: float = 0.07,
              lift: float = 2e-4, clearance: float = 1.5e-3, layer_clearance: float = 4e-3,
              clearance_ramp: float = 0.03, stand: float = 0.004) -> np.ndarray:
    """Fine draped polylines of every guide over a mesh head (module notes).

    The parameters are those of :func:`fhm.generate.style.drape`, with the head given by its signed
    distance field ``sdf`` instead of an ellipsoid.

    Returns
    -------
    (B, S + 1, 3) float64
        S = ceil(length / step) steps.
    """
    n_steps = int(np.ceil(length / step))
    p = np.array(root, np.float64)
    d = _unit(np.array(normal, np.float64))
    flow = np.asarray(flow, np.float64)
    layer = np.asarray(layer, np.float64)
    out = np.empty((len(p), n_steps + 1, 3))
    out[:, 0] = p
    gain = step / bend_radius
    for s in range(1, n_steps + 1):
        arc = s * step
        target = _unit(style.GRAVITY + (flow_strength * np.exp(-arc / flow_decay)) * flow)
        d = _unit(d + (gain * style._smoothstep(0.0, stand, arc)) * target)
        q = p + step * d
        h = lift + style._smoothstep(0.0, clearance_ramp, arc) * (clearance + layer * layer_clearance)
        dist = sdf.distance(q)
        inside = dist < h
        if inside.any():
            q[inside] = _push_out(sdf, q[inside], h[inside])
            d[inside] = _unit(q[inside] - p[inside])
        p = q
        out[:, s] = p
    return out


def mesh_groom(head: Head, seed: int = 0, randomness_scale: float = 1.0, *, mask=None,
               thickness: float = presets.PAPER_THICKNESS, randomness: float = presets.PAPER_RANDOMNESS,
               bundles: int = presets.PAPER_BUNDLES, hairs: int = presets.PAPER_HAIRS, points: int = 20,
               hair_width: float = DEFAULT_HAIR_WIDTH, sdf: SignedDistanceField | None = None,
               lift: float = 2e-4) -> Groom:
    """The paper's groom (long straight hair, blunt cut) on a mesh head (module notes).

    Parameters
    ----------
    head : Head
        A closed, outward-oriented mesh in metres, Y up, face towards +Z.
    seed, randomness_scale, thickness, randomness, bundles, hairs, points, hair_width
        As in :func:`fhm.generate.paper`.
    mask : (V,) array, optional
        Vertex mask of the scalp (:mod:`fhm.generate.mesh_scalp`); default: the hairline rule.
    sdf : SignedDistanceField, optional
        The head's field (built with the default spacing when not given).
    lift : float
        Height (m) of the roots over the surface.

    Returns
    -------
    Groom
        With ``head`` = the mesh, ``scalp_direction`` = the interpolated mesh normal at each root.
    """
    if not isinstance(head, Head):
        raise ValidationError(f"needs a fhm.Head, got {type(head).__name__}", attribute="head")
    if not np.isfinite(randomness_scale) or randomness_scale < 0:
        raise ValidationError(f"must be a finite number >= 0, got {randomness_scale!r}", attribute="randomness_scale")
    if bundles < 1 or hairs < bundles:
        raise ValidationError(f"need 1 <= bundles <= hairs, got {bundles} bundles, {hairs} hairs", attribute="hairs")
    if points < 2:
        raise ValidationError(f"guides need at least 2 points, got {points}", attribute="points")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValidationError(f"must be an integer >= 0, got {seed!r}", attribute="seed")
    rng = np.random.default_rng([int(seed), 0x46484D, 0x4D455348])  # "FHM", "MESH"
    if sdf is None:
        sdf = signed_distance_field(head)
    center, radii = bounding_ellipsoid(head)

    # 1. roots on the mesh, lifted off the skin and never inside
    freq = np.array([2.0, 3.0, 5.0, 7.0, 11.0])
    jitter = np.stack([np.radians([1.2, 0.9, 0.6, 0.5, 0.4]), freq, rng.uniform(0, 2 * np.pi, 5)], axis=1)
    roots = sample_mesh_roots(head, bundles, rng, mask=mask, jitter=jitter)
    u, normal = roots["u"], roots["normal"]
    hair_count = scalp.largest_remainder(roots["area"], hairs, minimum=1)
    root = _push_out(sdf, roots["position"] + lift * normal, np.full(bundles, lift))

    # 2. styling, the paper's rules in the bounding ellipsoid's frame
    az, el = scalp.azimuth_elevation(u)
    fringe = style._smoothstep(presets.FRINGE_START, presets.FRINGE_START + 0.2, u[:, 2]) * (
        1.0 - style._smoothstep(np.radians(38), np.radians(60), np.abs(az)))
    bangs = fringe >= 0.5
    comb = np.stack([np.where(bangs, 0.0, 1.5 * u[:, 0]), np.zeros_like(az), np.where(bangs, 1.0, -1.0)], axis=1)
    flow = comb - (comb * normal).sum(axis=1, keepdims=True) * normal
    el_min = el.min()
    layer = (el - el_min) / max(np.pi / 2 - el_min, 1e-9)
    back = 0.5 * (1.0 - np.cos(az))
    unit_y = radii[1] / PAPER_HALF_HEIGHT
    cut = center[1] + unit_y * np.where(
        bangs, presets.BROW_HEIGHT,
        presets.TIP_HEIGHT_FRONT + (presets.TIP_HEIGHT_BACK - presets.TIP_HEIGHT_FRONT) * back)
    fine = drape_sdf(root, normal, flow, layer, sdf, length=0.6 * unit_y, lift=lift)
    lengths = style.cut_lengths(fine, cut)
    guides = style.resample(fine, lengths, points)
    inside = sdf.distance(guides) <= 0
    if inside.any():  # not expected: the drape keeps every fine point at its clearance
        b = int(np.flatnonzero(inside.any(axis=1))[0])
        raise ValidationError(f"guide {b} enters the head mesh; use a finer distance field", attribute="guides", index=b)

    return presets.paper_attributes(guides, hair_count, normal, head, rng, thickness=thickness,
                                    randomness=randomness * randomness_scale, seed=seed, hair_width=hair_width)
