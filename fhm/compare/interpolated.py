"""Guide interpolation: K stored guide curves, the child hairs made at load time (the DCC baseline).

Blender's *Interpolate Hair Curves*, Houdini's guide interpolation and Unreal's groom guides store
only K guide curves and make the child hairs when the hair is loaded: each child is placed on the
scalp near a guide and shaped by blending its nearest guides. This module is that representation,
fitted to measured hair (:class:`fhm.model.Strands`), for the equal-bytes comparison with the
fractional model.

Encoding (:func:`fit_guides`)
    1. Every strand is resampled to P points by arc length (:func:`fhm.fit.resample`; P defaults
       to :func:`fhm.fit.default_points`, the most common point count).
    2. K guides: k-means (:func:`fhm.fit.kmeans`, seeded k-means++) on :func:`fhm.fit.features`
       (root and root-relative shape samples). Each cluster's guide is the member nearest (mean
       point-to-point distance) to the cluster's mean strand, as in :mod:`fhm.fit`; ties go to the
       lower strand index. Empty clusters (coincident strands) are dropped, so K may shrink.
       ``guides`` > N gives N (every strand its own guide, no children).
    3. Stored: the K guides (P points each, float32), one child count per guide (cluster size - 1,
       int32), one width per guide (float32: the median over the members of each strand's mean
       point width) and the seed.

Decoding (:func:`children`)
    For guide g with root ``r_g0`` and first segment direction ``t_g`` (``+Y`` when the segment
    has zero length), its ``counts[g]`` children are made as follows.

    - **Root**: ``r_g0`` plus an offset in the plane perpendicular to ``t_g``, drawn from an
      isotropic 2-D normal of sigma ``r_g / 2`` truncated (by rejection) at radius ``r_g``, where
      ``r_g`` is half the distance from g's root to its nearest other guide root (0 when K = 1 or
      roots coincide: the children then start at the guide's root). Because a child lies within
      ``r_g`` of its guide's root and every other guide root is at least ``2 r_g`` away, the child's
      own guide is (one of) its nearest guide(s).
    - **Shape**: the inverse-distance-weighted blend (weights ``1 / d^2``) of the root-relative
      shapes ``guide_i - root_i`` of the ``neighbours`` guides whose roots are nearest to the
      child's root (all K when fewer); a child exactly at a guide root takes that guide's shape.
      The child is its root plus the blended shape.

    The random numbers come from ``numpy.random.default_rng(seed)``: for all children at once, a
    (C, 2) block of standard normals, then redraws for the rows outside radius 2 until none are
    left; so the decoded hair is deterministic for the stored seed. The guides are part of the
    output hair (as the fractional model keeps its guide as hair 0): the output lists, per guide,
    the guide and then its children, ``bundle_id`` is the guide's index and ``is_guide`` marks the
    guides. Total output strands = K + sum(counts) = N, the input count.

Storage accounting
    ``bytes`` = the size of the guides written as a Strands ``.usdc`` file
    (``fhm.io.save(Strands(guides, widths=widths), "guides.usdc")``: points, counts, per-point widths
    as fhm writes them) + 4 bytes per guide for the int32 child counts + 4 bytes for the seed.
    ``values`` (PAPER.md §2.4 counting) = K P 3 (guide points) + K (counts) + K (widths) + 1 (seed).

>>> import numpy as np, fhm
>>> t = np.linspace(0.0, 1.0, 8)
>>> hair = fhm.model.Strands(np.array([np.stack([t * 0 + x, t, t * 0], 1) for x in np.arange(6.0)]))
>>> enc = interpolated(hair, guides=2, points=8)
>>> enc["parameters"], enc["values"], enc["hair"].n_strands
({'guides': 2, 'neighbours': 3, 'points': 8}, 53, 6)
"""

from __future__ import annotations

import math
import os
import tempfile

import numpy as np
from scipy.spatial import cKDTree

from ..errors import ValidationError
from ..model import Strands
from ..model._validate import check_int as _check_int

__all__ = ["fit_guides", "children", "interpolated", "for_budget", "storage_bytes", "storage_values"]

_CHUNK = 32768
"""Children blended per block (bounds the (chunk, neighbours, P, 3) temporary)."""

_PROBE = 64
"""Guides of the second encoding :func:`for_budget` estimates the per-guide bytes from."""

_SECANT_STEPS = 8
"""Secant steps of :func:`for_budget`'s search before it falls back to bisection."""


def _check_strands(hair) -> None:
    if not isinstance(hair, Strands):
        raise ValidationError(f"needs fhm.Strands (explicit hair), got {type(hair).__name__}", attribute="hair")


def _points(hair: Strands, points: int | None) -> int:
    from .. import fit

    return fit.default_points(hair) if points is None else _check_int("points", points, 2)


def _strand_widths(hair: Strands) -> np.ndarray:
    """Mean point width of every strand: (N,) float64."""
    w = np.asarray(hair.widths, np.float64)
    return np.add.reduceat(w, np.asarray(hair.offsets[:-1], np.int64)) / hair.counts


def _encode(pts: np.ndarray, x: np.ndarray, widths: np.ndarray, k: int, seed: int) -> dict:
    """Steps 2-3 of the module notes on resampled ``pts`` (N, P, 3) float64 with features ``x``."""
    from .. import fit

    n = len(pts)
    k = min(k, n)
    labels, _ = fit.kmeans(x, k, seed=seed)
    used, labels = np.unique(labels, return_inverse=True)
    labels = labels.astype(np.int64).reshape(-1)
    b = len(used)
    m = np.bincount(labels, minlength=b)
    sums = np.zeros((b, pts.shape[1] * 3))
    flat = pts.reshape(n, -1)
    for j in range(flat.shape[1]):
        sums[:, j] = np.bincount(labels, weights=flat[:, j], minlength=b)
    mean = (sums / m[:, None]).reshape(b, pts.shape[1], 3)
    d = np.linalg.norm(pts - mean[labels], axis=2).mean(axis=1)
    order = np.lexsort((np.arange(n), d, labels))
    first = np.zeros(b + 1, np.int64)
    np.cumsum(m, out=first[1:])
    guide_index = order[first[:-1]]
    by_label = np.argsort(labels, kind="stable")
    gw = np.array([np.median(widths[by_label[first[g]:first[g + 1]]]) for g in range(b)], np.float32)
    return {"guides": pts[guide_index].astype(np.float32), "counts": (m - 1).astype(np.int32), "widths": gw,
            "seed": int(seed), "labels": labels}


def fit_guides(hair: Strands, guides: int, *, points: int | None = None, seed: int = 0) -> dict:
    """Encode ``hair`` as K guide curves and child counts (module notes, steps 1-3).

    Parameters
    ----------
    hair : Strands
        N explicit hairs (any point counts).
    guides : int
        K >= 1 wanted; K > N gives N. Empty k-means clusters are dropped, so at most K are kept.
    points : int, optional
        P >= 2, points per guide; default :func:`fhm.fit.default_points` of ``hair``.
    seed : int
        >= 0; seeds the k-means++ initialisation and the decoding (:func:`children`).

    Returns
    -------
    dict
        ``"guides"`` (K, P, 3) float32 (each one of the resampled input strands), ``"counts"`` (K,)
        int32 children per guide (cluster size - 1), ``"widths"`` (K,) float32, ``"seed"`` int,
        ``"labels"`` (N,) int64 guide (cluster) of every input strand.

    Raises
    ------
    fhm.ValidationError
        Not a Strands, ``guides`` < 1, ``points`` < 2, ``seed`` < 0 (or not integers).
    """
    from .. import fit

    _check_strands(hair)
    k = _check_int("guides", guides, 1)
    seed = _check_int("seed", seed, 0)
    p = _points(hair, points)
    pts = fit.resample(hair, p)
    return _encode(pts, fit.features(pts), _strand_widths(hair), k, seed)


def _check_stored(stored) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    if not isinstance(stored, dict):
        raise ValidationError(f"must be the dict fit_guides returns, got {type(stored).__name__}", attribute="stored")
    for key in ("guides", "counts", "widths", "seed"):
        if key not in stored:
            raise ValidationError(f"is missing the key {key!r} (use fit_guides)", attribute="stored")
    g = np.asarray(stored["guides"], np.float64)
    if g.ndim != 3 or g.shape[0] < 1 or g.shape[1] < 2 or g.shape[2] != 3:
        raise ValidationError(f"must be (K >= 1, P >= 2, 3), got shape {g.shape}", attribute="guides")
    c = np.asarray(stored["counts"])
    if c.shape != (len(g),) or c.dtype.kind not in "iu" or (len(c) and c.min() < 0):
        raise ValidationError(f"must be ({len(g)},) non-negative integers", attribute="counts")
    w = np.asarray(stored["widths"], np.float32)
    if w.shape != (len(g),):
        raise ValidationError(f"must be ({len(g)},), got shape {w.shape}", attribute="widths")
    return g, c.astype(np.int64), w, _check_int("seed", stored["seed"], 0)


def _frames(guides: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane perpendicular to each guide's first segment."""
    t = guides[:, 1] - guides[:, 0]
    norm = np.linalg.norm(t, axis=1)
    t = np.where(norm[:, None] > 0, t / np.where(norm > 0, norm, 1.0)[:, None], [0.0, 1.0, 0.0])
    helper = np.where((np.abs(t[:, 0]) < 0.9)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    u = np.cross(t, helper)
    u /= np.linalg.norm(u, axis=1)[:, None]
    return u, np.cross(t, u)


def _root_radius(roots: np.ndarray) -> np.ndarray:
    """Half the distance from every guide root to its nearest other guide root (0 for a lone guide)."""
    if len(roots) < 2:
        return np.zeros(len(roots))
    d, _ = cKDTree(roots).query(roots, k=2)
    return 0.5 * d[:, 1]


def _offsets(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 2) standard isotropic 2-D normals truncated at radius 2 (by rejection)."""
    z = rng.standard_normal((n, 2))
    bad = np.flatnonzero((z * z).sum(1) > 4.0)
    while len(bad):
        z[bad] = rng.standard_normal((len(bad), 2))
        bad = bad[(z[bad] * z[bad]).sum(1) > 4.0]
    return z


def _blend(tree: cKDTree, shapes: np.ndarray, roots: np.ndarray, k: int) -> np.ndarray:
    """Inverse-distance (power 2) blend of the ``k`` nearest guides' shapes at ``roots``: (C, P, 3)."""
    out = np.empty((len(roots), shapes.shape[1], 3))
    for s in range(0, len(roots), _CHUNK):
        q = roots[s:s + _CHUNK]
        d, idx = tree.query(q, k=k)
        d, idx = d.reshape(len(q), k), idx.reshape(len(q), k)
        exact = d[:, 0] == 0.0
        w = 1.0 / np.where(exact[:, None], 1.0, d) ** 2
        w[exact] = 0.0
        w[exact, 0] = 1.0
        w /= w.sum(1, keepdims=True)
        out[s:s + _CHUNK] = np.einsum("ck,ckpd->cpd", w, shapes[idx])
    return out


def children(stored: dict, *, neighbours: int = 3) -> Strands:
    """Decode stored guides into the full hair: the guides and their children (module notes).

    Parameters
    ----------
    stored : dict
        What :func:`fit_guides` returns (``"guides"``, ``"counts"``, ``"widths"``, ``"seed"``).
    neighbours : int
        >= 1, guides blended per child (all K when K is smaller).

    Returns
    -------
    Strands
        K + sum(counts) hairs of P points: per guide, the guide then its children; ``bundle_id`` is
        the guide index, ``is_guide`` marks the guides, widths are the guide's. Deterministic for
        ``stored["seed"]``.

    Raises
    ------
    fhm.ValidationError
        ``neighbours`` < 1, or ``stored`` is not a fit_guides dict.
    """
    neighbours = _check_int("neighbours", neighbours, 1)
    guides, counts, widths, seed = _check_stored(stored)
    k, p = guides.shape[:2]
    roots = guides[:, 0]
    shapes = guides - roots[:, None]
    owner = np.repeat(np.arange(k), counts)
    rng = np.random.default_rng(seed)
    z = _offsets(rng, len(owner)) * (0.5 * _root_radius(roots))[owner, None]
    u, v = _frames(guides)
    child_roots = roots[owner] + z[:, :1] * u[owner] + z[:, 1:] * v[owner]
    kids = child_roots[:, None] + _blend(cKDTree(roots), shapes, child_roots, min(neighbours, k))

    # per guide: the guide, then its children
    start = np.zeros(k + 1, np.int64)
    np.cumsum(counts + 1, out=start[1:])
    n = int(start[-1])
    out = np.empty((n, p, 3), np.float32)
    is_guide = np.zeros(n, bool)
    is_guide[start[:-1]] = True
    out[start[:-1]] = guides
    out[~is_guide] = kids  # children are already grouped by guide (owner is sorted)
    bundle = np.repeat(np.arange(k), counts + 1).astype(np.int32)
    return Strands(out, bundle_id=bundle, is_guide=is_guide, widths=widths[bundle])


def storage_values(stored: dict) -> int:
    """Values stored (PAPER.md §2.4 counting): K P 3 guide points + K counts + K widths + 1 seed."""
    k, p = np.shape(stored["guides"])[:2]
    return int(k * p * 3 + 2 * k + 1)


def storage_bytes(stored: dict) -> int:
    """Bytes stored: the guides as a Strands ``.usdc`` file, + 4 per guide (int32 counts) + 4 (seed)."""
    from .. import io

    g = np.asarray(stored["guides"], np.float32)
    with tempfile.TemporaryDirectory(prefix="fhm-guides-") as tmp:
        path = os.path.join(tmp, "guides.usdc")
        io.save(Strands(g, widths=np.asarray(stored["widths"], np.float32)), path)
        size = os.path.getsize(path)
    return int(size + 4 * len(g) + 4)


def _result(stored: dict, neighbours: int, bytes_: int | None = None) -> dict:
    k, p = np.shape(stored["guides"])[:2]
    return {"representation": "interpolated", "parameters": {"guides": int(k), "neighbours": neighbours, "points": p},
            "values": storage_values(stored), "bytes": storage_bytes(stored) if bytes_ is None else bytes_,
            "hair": children(stored, neighbours=neighbours)}


def interpolated(hair: Strands, guides: int, *, points: int | None = None, neighbours: int = 3,
                 seed: int = 0) -> dict:
    """Encode ``hair`` with K guides and decode it again (:func:`fit_guides` then :func:`children`).

    Parameters
    ----------
    hair : Strands
    guides : int
        K >= 1 wanted (at most N; empty clusters dropped).
    points : int, optional
        P >= 2; default the most common point count.
    neighbours : int
        >= 1, guides blended per child.
    seed : int
        >= 0, k-means and decoding seed.

    Returns
    -------
    dict
        ``"representation"`` ``"interpolated"``, ``"parameters"`` ``{"guides": K kept, "neighbours",
        "points"}``, ``"values"``, ``"bytes"`` (module notes, storage accounting) and ``"hair"``
        (the decoded Strands, N hairs).

    Raises
    ------
    fhm.ValidationError
        Not a Strands, ``guides`` < 1, ``neighbours`` < 1, ``points`` < 2, ``seed`` < 0.
    """
    neighbours = _check_int("neighbours", neighbours, 1)
    return _result(fit_guides(hair, guides, points=points, seed=seed), neighbours)


def for_budget(hair: Strands, target_bytes: int, *, points: int | None = None, neighbours: int = 3,
               seed: int = 0) -> dict:
    """:func:`interpolated` with the largest K whose ``bytes`` fit in ``target_bytes``.

    Bytes grow with K (guides requested; the encoding may keep fewer): the per-guide bytes are
    estimated from two encodings (K = 1 and K = min(N, 64)), the budget is solved for K, and that
    K is encoded and verified. The search keeps a bracket (largest K known to fit, smallest K known
    not to) and re-solves with the slope through the last two encodings, stepping down when the
    guess is over the target and up when it fits with room, always by at least one guide, until
    the bracket closes (bisection after a few secant steps, so it always ends). K is in [1, N];
    if even K = 1 does not fit, the K = 1 encoding is returned.

    Returns
    -------
    dict
        As :func:`interpolated`, plus ``"target_bytes"`` and ``"over_budget"`` (True when even one
        guide exceeds the target).

    Raises
    ------
    fhm.ValidationError
        As :func:`interpolated`; ``target_bytes`` not an integer >= 0.
    """
    from .. import fit

    _check_strands(hair)
    target = _check_int("target_bytes", target_bytes, 0)
    neighbours = _check_int("neighbours", neighbours, 1)
    seed = _check_int("seed", seed, 0)
    p = _points(hair, points)
    pts = fit.resample(hair, p)
    x = fit.features(pts)
    widths = _strand_widths(hair)
    n = len(pts)

    def encode(k: int) -> tuple[dict, int]:
        stored = _encode(pts, x, widths, k, seed)
        return stored, storage_bytes(stored)

    one, b1 = encode(1)
    if b1 > target:
        return {**_result(one, neighbours, b1), "target_bytes": target, "over_budget": True}
    asked = min(n, _PROBE)
    probe, b2 = encode(asked)
    known = {1: (one, b1), asked: (probe, b2)}
    slope = max((b2 - b1) / (asked - 1), 1.0) if asked > 1 else 1.0
    lo, hi = 1, n + 1  # K = lo fits; K >= hi does not
    if b2 <= target:
        lo = asked
    else:
        hi = asked
    steps = 0
    while hi - lo > 1:
        b_lo = known[lo][1]
        k = lo + math.floor((target - b_lo) / slope) if steps < _SECANT_STEPS else (lo + hi) // 2
        k = min(max(k, lo + 1), hi - 1)
        stored, b = encode(k)
        known[k] = (stored, b)
        slope = max((b - b_lo) / (k - lo), 1.0)
        if b <= target:
            lo = k
        else:
            hi = k
        steps += 1
    stored, b = known[lo]
    return {**_result(stored, neighbours, b), "target_bytes": target, "over_budget": False}
