"""Fitting bundles to explicit hair: Strands -> a fractional Groom (the inverse of expansion).

The steps (each a function below):

1. **Resample** every strand by arc length to P points (:func:`resample`); P defaults to the
   most common point count of the input (imported cyHair strands may differ in length).
   Strands that already have P points are kept unchanged.
2. **Features** (:func:`features`): per strand, its root (weight :data:`ROOT_WEIGHT`) and
   :data:`SHAPE_SAMPLES` points spread evenly along it *relative to the root* (each weighted
   ``1 / sqrt(SHAPE_SAMPLES)``, so the shape term is the RMS offset of those points). Squared
   feature distances are therefore ``ROOT_WEIGHT^2 |root_a - root_b|^2 + mean_j |s_a,j - s_b,j|^2``.
3. **k-means** (Lloyd) with seeded k-means++ initialisation and a fixed maximum number of
   iterations (:data:`ITERATIONS`; stops earlier when no label changes). Clusters left empty
   (coincident strands) are dropped, so a fit has *at most* K bundles.
4. Per cluster (bundle):

   - **guide**: the member nearest (mean point-to-point distance) to the cluster's mean
     resampled strand - a member hair, so the guide is one of the hairs, as in expansion;
   - **branch_count** = members - 1;
   - **scalp_direction**: the head's normal at the guide root (analytic ellipsoid, or on a mesh
     the vertex normals interpolated at the mesh's closest point to the root); without a head, the normal of the plane the member roots
     span (branch roots are offset in the scalp's tangent plane), oriented along the hair, where
     the roots clearly span one (>= 3 members, :data:`PLANE_RATIO`; its sign is chosen along the
     first segments and does not affect expansion); else the normalised mean of
     the members' first resampled segments (``+Y`` if that is zero);
   - **thickness**: member roots relative to their mean, projected into the scalp's tangent
     plane; an object-space branch offset has two components, each a 2-sigma truncated normal of
     sigma ``thickness`` (sample std ``TRUNCATED_STD * thickness``), so
     ``thickness = sqrt(sum |d|^2 / (2 (m - 1))) / TRUNCATED_STD``;
   - **randomness**: the angle between each member's root-to-tip direction and the members'
     mean direction; a rotation vector of three components of sigma ``randomness`` turns a
     direction by its two components perpendicular to it, so likewise
     ``randomness = sqrt(sum angle^2 / (2 (m - 1))) / TRUNCATED_STD`` (zero-length members are
     left out).

   A bundle of one hair has thickness = randomness = 0.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError
from ..generate import TRUNCATED_STD
from ..model import Groom, Head, Strands
from ..model._validate import check_int as _check_int
from ..model.mesh import vertex_normals
from . import _kernels

__all__ = ["fit", "fit_details", "Fit", "resample", "features", "kmeans", "ROOT_WEIGHT", "SHAPE_SAMPLES",
           "ITERATIONS"]

ROOT_WEIGHT = 2.0
"""Weight of the root position in the clustering features (shape points weigh 1 in total)."""

SHAPE_SAMPLES = 4
"""Points along each strand (after the root, up to the tip) used as its shape feature."""

ITERATIONS = 30
"""Maximum Lloyd iterations."""

KDTREE_CLUSTERS = 256
"""From this many clusters on, :func:`kmeans` assigns each strand through a k-d tree of the centres
(scipy's cKDTree, exact: O(N log K) instead of the kernel's O(N K) per iteration)."""

PLANE_RATIO = 0.25
"""A bundle's roots span a plane when their least variance is below this fraction of the middle one."""


@dataclass(frozen=True, eq=False)
class Fit:
    """A fit and what it was made from.

    Attributes
    ----------
    groom : Groom
        B <= K bundles.
    labels : (N,) int64
        Bundle of every input strand.
    points : (N, P, 3) float64
        The input strands resampled by arc length to the groom's P points.
    guide_index : (B,) int64
        Input strand chosen as each bundle's guide.
    iterations : int
        Lloyd iterations run.
    """

    groom: Groom
    labels: np.ndarray
    points: np.ndarray
    guide_index: np.ndarray
    iterations: int


def default_points(strands: Strands) -> int:
    """The most common point count of ``strands`` (ties: the larger)."""
    values, freq = np.unique(strands.counts, return_counts=True)
    return int(values[np.flatnonzero(freq == freq.max())[-1]])


def resample(strands: Strands, points: int, *, keep_exact: bool = True) -> np.ndarray:
    """Every strand resampled to ``points`` points equally spaced in arc length: (N, P, 3) float64.

    With ``keep_exact`` (default) strands that already have ``points`` points are kept as they are,
    so that hair made by expansion (whose guides need not be evenly spaced) is not reparameterised.
    """
    if not isinstance(strands, Strands):
        raise ValidationError(f"needs fhm.Strands, got {type(strands).__name__}", attribute="strands")
    points = _check_int("points", points, 2)
    out = np.empty((strands.n_strands, points, 3), np.float64)
    _kernels.resample(np.ascontiguousarray(strands.flat_points), np.ascontiguousarray(strands.offsets, np.int64),
                      points, bool(keep_exact), out)
    return out


def features(points: np.ndarray) -> np.ndarray:
    """Clustering features of resampled strands (module notes, step 2): (N, 3 + 3 SHAPE_SAMPLES) float64."""
    p = points.shape[1]
    idx = np.unique(np.round(np.linspace(0, p - 1, SHAPE_SAMPLES + 1)[1:]).astype(np.int64))
    root = points[:, 0]
    shape = (points[:, idx] - root[:, None]) / np.sqrt(len(idx))
    return np.ascontiguousarray(np.concatenate([ROOT_WEIGHT * root, shape.reshape(len(points), -1)], axis=1))


def _tree_assign(x: np.ndarray, centers: np.ndarray, labels: np.ndarray, dist2: np.ndarray) -> None:
    """:func:`fhm.fit._kernels.assign` through a k-d tree of the centres (the same nearest centre but
    where two are equally near to the last bit)."""
    from scipy.spatial import cKDTree

    d, i = cKDTree(centers).query(x, k=1)
    labels[:] = i
    dist2[:] = d * d


def kmeans(x: np.ndarray, k: int, *, seed: int = 0, iterations: int = ITERATIONS,
           progress: Callable[[int], object] | None = None) -> tuple[np.ndarray, int]:
    """Lloyd's k-means with k-means++ seeding: (labels (N,) int64 in [0, k), iterations run).

    Deterministic for a given ``seed``: the seeding uniforms come from ``numpy.random.default_rng(seed)``
    and the assignment kernel has no cross-thread reductions. Empty clusters keep their centre.
    ``progress``, if given, is called as ``progress(i)`` after Lloyd iteration i (of at most ``iterations``).
    """
    x = np.ascontiguousarray(x, np.float64)
    n, f = x.shape
    rng = np.random.default_rng(seed)
    centers = np.empty((k, f), np.float64)
    _kernels.kmeanspp(x, rng.random(k), centers)
    labels = np.empty(n, np.int64)
    dist2 = np.empty(n, np.float64)
    assign = _kernels.assign if k < KDTREE_CLUSTERS else _tree_assign
    assign(x, centers, labels, dist2)
    it = 0
    for it in range(1, iterations + 1):  # noqa: B007 - the count is returned
        counts = np.bincount(labels, minlength=k).astype(np.float64)
        sums = np.zeros((k, f))
        for d in range(f):
            sums[:, d] = np.bincount(labels, weights=x[:, d], minlength=k)
        full = counts > 0
        centers[full] = sums[full] / counts[full, None]
        new = np.empty_like(labels)
        assign(x, centers, new, dist2)
        changed = not np.array_equal(new, labels)
        labels = new
        if progress is not None:
            progress(it)
        if not changed:
            break
    return labels, it


def _segment_sums(labels: np.ndarray, values: np.ndarray, b: int) -> np.ndarray:
    """Per-label sums of (N, ...) ``values``: (b, ...)."""
    flat = values.reshape(len(values), -1)
    out = np.stack([np.bincount(labels, weights=flat[:, j], minlength=b) for j in range(flat.shape[1])], axis=1)
    return out.reshape((b,) + values.shape[1:])


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    norm = np.linalg.norm(v, axis=-1)
    return v / np.where(norm > 0, norm, 1.0)[..., None], norm


def _head_normals(head: Head, roots: np.ndarray) -> np.ndarray:
    """Unit outward normal of the head at each root (N, 3): the analytic ellipsoid's gradient, or on a mesh
    the angle-weighted vertex normals (:func:`fhm.model.mesh.vertex_normals`) interpolated barycentrically
    at the mesh's closest point to the root (the normal :func:`fhm.generate.mesh_groom` gives its roots)."""
    if head.is_ellipsoid:
        g = (roots - head.ellipsoid_center.astype(np.float64)) / head.ellipsoid_radii.astype(np.float64) ** 2
        n, norm = _unit(g)
        return np.where(norm[:, None] > 0, n, [0.0, 1.0, 0.0])
    v = np.ascontiguousarray(head.vertices, np.float64)
    f = np.ascontiguousarray(head.faces, np.int64)
    corners = v[f]
    centre = corners.mean(axis=1)
    radius = np.linalg.norm(corners - centre[:, None], axis=-1).max(axis=1)
    face = np.empty(len(roots), np.int64)
    bary = np.empty((len(roots), 3))
    if len(roots):
        _kernels.closest_on_mesh(v, f, np.ascontiguousarray(centre), radius,
                                 np.ascontiguousarray(roots, np.float64), face, bary)
    n, norm = _unit(np.einsum("nc,ncx->nx", bary, vertex_normals(v, f)[f[face]]))
    return np.where(norm[:, None] > 1e-12, n, [0.0, 1.0, 0.0])


def _root_plane_normals(labels: np.ndarray, roots: np.ndarray, m: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Normal of the plane the member roots lie in (least principal axis), oriented like ``fallback``.

    Branch roots are offset in the scalp's tangent plane, so without a head that plane's normal
    is the scalp direction. Used where a bundle has >= 3 members whose roots clearly span a plane
    (least root variance < PLANE_RATIO x the middle one); elsewhere ``fallback`` is kept.
    """
    b = len(m)
    mean = _segment_sums(labels, roots, b) / m[:, None]
    dev = roots - mean[labels]
    cov = _segment_sums(labels, dev[:, :, None] * dev[:, None, :], b)
    w, v = np.linalg.eigh(cov)
    normal = v[:, :, 0]
    normal = normal * np.where((normal * fallback).sum(1) < 0, -1.0, 1.0)[:, None]
    ok = (m >= 3) & (w[:, 1] > 0) & (w[:, 0] < PLANE_RATIO * w[:, 1])
    return np.where(ok[:, None], normal, fallback)


FIT_STAGES = ("resampling", "k-means", "bundles", "shape modes")
"""The stages :func:`fit_details` reports to its ``progress`` callback, in order ("shape modes" only with a
``shape_rank``)."""


def fit_details(strands: Strands, bundles: int, *, seed: int = 0, points: int | None = None,
                head: Head | None = None, shape_rank: int = 0, shape_knots: int | None = None,
                progress: Callable[..., object] | None = None) -> Fit:
    """:func:`fit`, also returning the labels, the resampled input and the guide indices (:class:`Fit`).

    ``progress``, if given, is called as ``progress(stage)`` when each stage of :data:`FIT_STAGES` begins, and
    as ``progress("k-means", i)`` after Lloyd iteration i (of at most :data:`ITERATIONS`); it does not change
    the result.
    """
    def stage(name: str, *done) -> None:
        if progress is not None:
            progress(name, *done)

    if not isinstance(strands, Strands):
        raise ValidationError(f"fit needs fhm.Strands (explicit hair), got {type(strands).__name__}",
                              attribute="strands")
    k = _check_int("bundles", bundles, 1)
    seed = _check_int("seed", seed, 0)
    p = default_points(strands) if points is None else _check_int("points", points, 2)
    head = strands.head if head is None else head
    if head is not None and not isinstance(head, Head):
        raise ValidationError(f"must be a fhm.model.Head, got {type(head).__name__}", attribute="head")
    n = strands.n_strands
    k = min(k, n)
    stage("resampling")
    pts = resample(strands, p)
    stage("k-means")
    labels, iterations = kmeans(features(pts), k, seed=seed, progress=lambda i: stage("k-means", i))
    stage("bundles")
    # drop empty clusters, renumber in order of first appearance-free ascending label
    used, labels = np.unique(labels, return_inverse=True)
    labels = labels.astype(np.int64)
    b = len(used)
    m = np.bincount(labels, minlength=b)

    # guide: the member nearest to the cluster's mean strand
    mean = _segment_sums(labels, pts, b) / m[:, None, None]
    d = np.linalg.norm(pts - mean[labels], axis=2).mean(axis=1)
    order = np.lexsort((np.arange(n), d, labels))
    first = np.zeros(b + 1, np.int64)
    np.cumsum(m, out=first[1:])
    guide_index = order[first[:-1]]
    guides = pts[guide_index]
    roots = pts[:, 0]

    # scalp direction
    if head is not None:
        scalp = _head_normals(head, guides[:, 0])
    else:
        seg, _ = _unit(pts[:, 1] - pts[:, 0])
        scalp, norm = _unit(_segment_sums(labels, seg, b))
        scalp = np.where(norm[:, None] > 1e-12, scalp, [0.0, 1.0, 0.0])
        scalp = _root_plane_normals(labels, roots, m, scalp)

    # thickness: tangent-plane spread of the roots about their mean
    dev = roots - (_segment_sums(labels, roots, b) / m[:, None])[labels]
    nrm = scalp[labels]
    dev_t = dev - (dev * nrm).sum(1, keepdims=True) * nrm
    ss = np.bincount(labels, weights=(dev_t ** 2).sum(1), minlength=b)
    dof = np.maximum(m - 1, 1)
    thickness = np.where(m > 1, np.sqrt(ss / (2.0 * dof)) / TRUNCATED_STD, 0.0)

    # randomness: angular spread of the root-to-tip directions about their mean
    chord, clen = _unit(pts[:, -1] - pts[:, 0])
    valid = clen > 0
    mv = np.bincount(labels, weights=valid.astype(np.float64), minlength=b)
    mdir, mnorm = _unit(_segment_sums(labels, chord, b))
    cos = np.clip((chord * mdir[labels]).sum(1), -1.0, 1.0)
    ang2 = np.where(valid & (mnorm[labels] > 0), np.arccos(cos) ** 2, 0.0)
    sa = np.bincount(labels, weights=ang2, minlength=b)
    randomness = np.where(mv > 1, np.sqrt(sa / (2.0 * np.maximum(mv - 1, 1))) / TRUNCATED_STD, 0.0)

    shape = None
    rank = _check_int("shape_rank", shape_rank, 0)
    if rank:  # fractional-shape: the members' deviations along their length replace the rigid rotation
        from ..generate.shape import default_knots, fit_modes

        stage("shape modes")
        shape = fit_modes(pts, labels, guide_index, scalp, thickness, rank,
                          default_knots(p) if shape_knots is None else _check_int("shape_knots", shape_knots, 1))
        randomness = np.zeros(b)
    width = float(np.median(strands.widths))
    groom = Groom(guides=guides.astype(np.float32), branch_count=(m - 1).astype(np.int32),
                  thickness=thickness.astype(np.float32), randomness=randomness.astype(np.float32),
                  scalp_direction=scalp.astype(np.float32), seed=seed, hair_width=width, head=head, shape=shape)
    return Fit(groom=groom, labels=labels, points=pts, guide_index=guide_index, iterations=iterations)


def fit(strands: Strands, bundles: int, *, seed: int = 0, points: int | None = None,
        head: Head | None = None, shape_rank: int = 0, shape_knots: int | None = None) -> Groom:
    """Fit a fractional Groom of at most ``bundles`` bundles to explicit hair (module notes).

    Parameters
    ----------
    strands : Strands
        N explicit hairs (any point counts).
    bundles : int
        K >= 1, the number of bundles wanted. K > N gives N bundles (one hair each); strands
        that coincide can leave clusters empty, which are dropped, so the groom has B <= K bundles.
    seed : int
        Seeds the k-means++ initialisation and becomes the groom's branch seed.
    points : int, optional
        P, points per guide; default the most common point count of ``strands``.
    head : Head, optional
        Default ``strands.head``. Gives the scalp direction and is stored on the groom.
    shape_rank : int
        R >= 1 fits the ``fractional-shape`` extension: R shape modes per bundle
        (:func:`fhm.generate.shape.fit_modes`, ``Groom.shape``) of ``shape_knots`` knots (default
        :func:`fhm.generate.shape.default_knots`: 4 for 13 or more points, 1 for 4, at most P - 1); randomness is then 0 (the modes hold the
        members' whole deviation from the guide). 0 (default): the paper's four attributes only.

    Returns
    -------
    Groom
        Total hairs = N (guides + branches).

    Raises
    ------
    fhm.ValidationError
        ``bundles`` < 1 or not an integer, ``points`` < 2, ``seed`` < 0, not a Strands.

    Examples
    --------
    >>> import fhm
    >>> strands = fhm.generate.expand(fhm.generate.fig1("f"))
    >>> fhm.fit.fit(strands, bundles=1).total_hairs
    101
    """
    return fit_details(strands, bundles, seed=seed, points=points, head=head, shape_rank=shape_rank,
                       shape_knots=shape_knots).groom
