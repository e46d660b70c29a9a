"""The scalp of a mesh head: its region (a rule or a vertex mask) and blue-noise roots on its triangles.

**Region.** Either

- the **hairline rule** (default) of :mod:`fhm.generate.scalp`, applied to the direction of a point
  from the head's bounding ellipsoid (:func:`fhm.model.mesh.bounding_ellipsoid`: centre and
  half-sides of the axis-aligned bounding box): a point p is on the scalp when
  ``in_scalp(normalize((p - center) / radii))`` - its elevation is above the hairline at its
  azimuth. This assumes the paper head's frame (Y up, face towards +Z, metres); or
- a **vertex mask**: one value per vertex of the head (in ``head.vertices`` order, which
  :func:`fhm.model.load_head` keeps from the file when nothing had to be merged), 1 on the scalp and
  0 off it (floats in [0, 1] allowed). A point is on the scalp when the mask interpolated
  barycentrically over its triangle is >= 0.5. As a file (:func:`load_scalp_mask`): ``.npy`` holding a
  (V,) bool, integer or float array, or text (``.txt``, ``.csv``, ...) with one number per vertex,
  whitespace or comma separated.

**Roots** (:func:`sample_mesh_roots`): candidate points are drawn on the triangles that touch the
scalp (at least one vertex on it) with probability proportional to area - systematic sampling of
the triangles' cumulative area at ``(m + U) / M`` (one seeded uniform U), then a seeded uniform point
in each picked triangle - so every candidate stands for the same area ``A / M``. Candidates off the
scalp are dropped; the rest are thinned to exactly the requested count by farthest-point sampling
(:func:`fhm.generate.scalp.farthest_point_sampling`, starting at the highest candidate: the crown),
which makes them blue noise, and each root gets the area of its Voronoi cell (the candidates nearest
to it). Root normals interpolate the head's angle-weighted vertex normals
(:func:`fhm.model.mesh.vertex_normals`) barycentrically. The same generator state gives the same roots
bit for bit.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import FileFormatError, ValidationError
from ..model import Head
from ..model.mesh import bounding_ellipsoid, face_areas, vertex_normals
from .scalp import farthest_point_sampling, in_scalp

__all__ = ["scalp_vertex_mask", "load_scalp_mask", "sample_mesh_roots", "in_mesh_scalp"]


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def _directions(points: np.ndarray, center: np.ndarray, radii: np.ndarray) -> np.ndarray:
    u = _unit((np.asarray(points, np.float64) - center) / radii)
    return np.where(np.linalg.norm(u, axis=-1, keepdims=True) > 0, u, [0.0, 1.0, 0.0])


def in_mesh_scalp(head: Head, points, *, jitter: np.ndarray | None = None) -> np.ndarray:
    """The hairline rule at ``points`` (..., 3) of (or near) ``head``'s surface (module notes)."""
    center, radii = bounding_ellipsoid(head)
    return in_scalp(_directions(points, center, radii), jitter)


def scalp_vertex_mask(head: Head, *, jitter: np.ndarray | None = None) -> np.ndarray:
    """(V,) float64: 1 where a vertex is on the scalp by the hairline rule, 0 elsewhere."""
    return in_mesh_scalp(head, head.vertices, jitter=jitter).astype(np.float64)


def check_mask(mask, n_vertices: int, *, file: str | None = None) -> np.ndarray:
    """A vertex mask as (V,) float64 in [0, 1], or ValidationError (naming ``file``) for a wrong length or value."""
    where = {"file": file, "attribute": "scalp_mask"}
    try:
        m = np.asarray(mask)
    except Exception as exc:  # ragged lists
        raise ValidationError(f"cannot be read as an array: {exc}", **where) from None
    if m.dtype == object or m.dtype.kind not in "biuf":
        raise ValidationError(f"must be numeric, got dtype {m.dtype}", **where)
    m = m.astype(np.float64).reshape(-1) if m.ndim == 2 and 1 in m.shape else m.astype(np.float64)
    if m.ndim != 1 or len(m) != n_vertices:
        raise ValidationError(f"must hold one value per head vertex ({n_vertices:,}), got shape {m.shape}", **where)
    bad = ~np.isfinite(m) | (m < 0) | (m > 1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValidationError(f"value {m[i]!r} must be in [0, 1]", index=i, **where)
    if not (m >= 0.5).any():
        raise ValidationError("marks no vertex as scalp (no value >= 0.5)", **where)
    return m


def load_scalp_mask(path, n_vertices: int) -> np.ndarray:
    """A vertex mask from ``path`` (``.npy``, or text with one number per vertex; module notes) as (V,) float64."""
    path = Path(os.fspath(path))
    if not path.is_file():
        raise FileFormatError("no such file" if not path.exists() else "is not a regular file", file=str(path))
    try:
        if path.suffix.lower() == ".npy":
            m = np.load(path, allow_pickle=False)
        else:
            text = path.read_text().replace(",", " ")
            m = np.array(text.split(), dtype=np.float64)
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        msg = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
        raise FileFormatError(f"cannot be read as a vertex mask: {msg}", file=str(path)) from None
    return check_mask(m, n_vertices, file=str(path))


def sample_mesh_roots(head: Head, n_roots: int, rng: np.random.Generator, *, mask=None,
                      jitter: np.ndarray | None = None, candidates_per_root: int = 16) -> dict:
    """Blue-noise roots on the scalp of a mesh head, with each root's Voronoi area (module notes).

    Parameters
    ----------
    head : Head
        Any closed, outward-oriented triangle mesh.
    n_roots : int
        Exactly this many roots are returned.
    rng : numpy.random.Generator
        Seeds the candidates.
    mask : (V,) array, optional
        Vertex mask of the scalp (values in [0, 1]); default: the hairline rule.
    jitter : (J, 3) float, optional
        Hairline irregularity of the rule (see :func:`fhm.generate.scalp.hairline_elevation`).
    candidates_per_root : int
        Oversampling factor of the candidates kept on the scalp (about).

    Returns
    -------
    dict with
        ``position`` (n, 3) float64 points on the mesh; ``normal`` (n, 3) unit interpolated vertex
        normals; ``u`` (n, 3) directions from the bounding ellipsoid's centre, normalised by its radii
        (azimuth and elevation as in :mod:`fhm.generate.scalp`); ``face`` (n,) int64 triangle of each
        root; ``bary`` (n, 3) its barycentric coordinates; ``area`` (n,) Voronoi-cell areas, summing to
        ``scalp_area`` (the sampled estimate of the scalp's area, exact for a mask covering every
        triangle).
    """
    if isinstance(n_roots, bool) or not isinstance(n_roots, (int, np.integer)) or n_roots < 1:
        raise ValidationError(f"must be an integer >= 1, got {n_roots!r}", attribute="bundles")
    v = head.vertices.astype(np.float64)
    f = head.faces.astype(np.int64)
    center, radii = bounding_ellipsoid(head)
    vmask = scalp_vertex_mask(head, jitter=jitter) if mask is None else check_mask(mask, len(v))
    corner = vmask[f]  # (F, 3)
    touch = (corner >= 0.5).any(axis=1)
    if not touch.any():
        raise ValidationError("no triangle of the head is on the scalp", attribute="scalp_mask")
    area = face_areas(v, f)
    tri = np.flatnonzero(touch & (area > 0))
    domain = float(area[tri].sum())
    # expected kept fraction: the mean of each triangle's corner memberships, area-weighted
    kept = float((area[tri] * (corner[tri] >= 0.5).mean(axis=1)).sum()) / domain
    m = int(np.ceil(candidates_per_root * n_roots / max(kept, 1e-3)))
    cdf = np.cumsum(area[tri])
    cdf /= cdf[-1]
    pick = np.minimum(np.searchsorted(cdf, (np.arange(m) + rng.uniform()) / m, side="right"), len(tri) - 1)
    face = tri[pick]
    r1, r2 = rng.random(m), rng.random(m)
    s = np.sqrt(r1)
    bary = np.stack([1.0 - s, s * (1.0 - r2), s * r2], axis=1)
    pos = np.einsum("mc,mcx->mx", bary, v[f[face]])
    if mask is None:
        on = in_scalp(_directions(pos, center, radii), jitter)
    else:
        on = (bary * corner[face]).sum(axis=1) >= 0.5
    face, bary, pos = face[on], bary[on], pos[on]
    if len(pos) < n_roots:
        raise ValidationError(f"the scalp is too small for {n_roots:,} roots ({len(pos):,} candidate points on it)",
                              attribute="bundles")
    weight = np.full(len(pos), domain / m)
    u = _directions(pos, center, radii)
    start = int(np.argmax(pos[:, 1]))  # the crown
    chosen, nearest = farthest_point_sampling(pos, int(n_roots), start)
    cell = np.bincount(nearest, weights=weight, minlength=int(n_roots))
    vn = vertex_normals(v, f)
    normal = _unit(np.einsum("nc,ncx->nx", bary[chosen], vn[f[face[chosen]]]))
    return {"position": pos[chosen], "normal": normal, "u": u[chosen], "face": face[chosen], "bary": bary[chosen],
            "area": cell, "scalp_area": float(weight.sum())}
