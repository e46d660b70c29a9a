"""Distances and image metrics between a reconstructed hair set and a truth hair set (both Strands).

Strand distances
    Both sets are resampled by arc length to the same P points (:func:`resample_to`; default P the
    most common point count of the truth); two strands are ``d(a, b) = mean_j |a_j - b_j|``, the
    distance of :mod:`fhm.fit.metrics`. Forward: each truth strand to its nearest hair strand;
    backward: each hair strand to its nearest truth strand; their symmetric mean and the larger
    95th percentile. The nearest-strand search is exact (:func:`fhm.fit.nearest_strands`, the
    targets grouped by k-means with about sqrt(N) groups). ``emd`` is the optimal one-to-one
    matching distance (the earth mover's distance between equal-size sets with unit masses): the
    mean ``d`` over an optimal assignment (``scipy.optimize.linear_sum_assignment``) of the two
    sets (the larger cut to the smaller's size by a random subset); above ``match_cap`` strands the
    matching is made within equal-size blocks of a recursive median split of the roots, "blocked by
    region", which bounds the optimal distance from above (:func:`strand_distances`).
    Every distance is also given relative to the mean truth strand length.
Image metrics
    Both sets are rendered (paper shading, anti-aliased, the truth's head as the occluder of
    both) by the same camera per view, :func:`fhm.camera.fitted` on the truth's bounds. Per view:
    SSIM (``skimage.metrics.structural_similarity``, 7 x 7 uniform window) of the luminance of
    the images clipped to [0, 1], and FLIP (NVIDIA's ``flip_evaluator``, LDR) of the 8-bit sRGB
    images, averaged over the pixels that are not background in at least one of the two images.

>>> import numpy as np
>>> a = Strands(np.array([[[0, 0, 0], [0, 0, 1]], [[1, 0, 0], [1, 0, 1]]], np.float32))
>>> b = Strands(a.points + np.float32([0, 0.5, 0]))
>>> d = strand_distances(b, a)
>>> d["mean"], d["p95"], d["emd"], d["relative_emd"], d["emd_strands"]
(0.5, 0.5, 0.5, 0.5, 2)
"""

from __future__ import annotations

import numpy as np

from ..errors import ValidationError
from ..model import Strands
from ..model._validate import check_int as _check_int

__all__ = ["resample_to", "strand_distances", "image_metrics", "FLIP_VIEWS", "COST_BLOCK"]

FLIP_VIEWS = ("front", "side", "top")
"""The views :func:`image_metrics` accepts (those of :func:`fhm.camera.fitted`)."""

COST_BLOCK = 512
"""Rows of the matching cost matrix computed at a time (bounds the temporaries to COST_BLOCK x n)."""


def _check_strands(name: str, value) -> Strands:
    if not isinstance(value, Strands):
        raise ValidationError(f"needs fhm.Strands, got {type(value).__name__}", attribute=name)
    return value


def resample_to(hair: Strands, points: int) -> np.ndarray:
    """Every strand of ``hair`` resampled to ``points`` points equally spaced in arc length.

    Strands that already have ``points`` points are kept as they are (``fhm.fit.resample`` with
    ``keep_exact``).

    Parameters
    ----------
    hair : Strands
    points : int
        At least 2.

    Returns
    -------
    (N, points, 3) float64

    Examples
    --------
    >>> s = Strands(np.array([[0, 0, 0], [0, 0, 1], [0, 0, 3]], np.float32), counts=[3])
    >>> resample_to(s, 4)[0, :, 2].tolist()
    [0.0, 1.0, 2.0, 3.0]
    """
    from ..fit import resample

    _check_strands("hair", hair)
    points = _check_int("points", points, 2)
    return np.ascontiguousarray(resample(hair, points, keep_exact=True), np.float64)


def _mean_length(strands: Strands) -> float:
    """Mean polyline length of ``strands`` (their own points, before any resampling)."""
    pts = strands.flat_points.astype(np.float64)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    seg[strands.offsets[1:-1] - 1] = 0.0  # the steps from one strand's tip to the next one's root
    return float(seg.sum() / strands.n_strands)


GROUP_ITERATIONS = 5
"""Lloyd iterations of the search's grouping: tighter groups only prune better (the search is exact anyway)."""


def _groups(targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Labels (N,) in [0, C) and a central member (C, P, 3) of about sqrt(N) k-means groups of ``targets``."""
    from ..fit import features, kmeans

    n = len(targets)
    k = max(1, min(n, int(round(np.sqrt(n)))))
    raw, _ = kmeans(features(targets), k, seed=0, iterations=GROUP_ITERATIONS)
    _, labels = np.unique(raw, return_inverse=True)  # empty clusters dropped, labels contiguous
    labels = labels.astype(np.int64).ravel()
    c = int(labels.max()) + 1
    size = np.bincount(labels, minlength=c).astype(np.float64)
    flat = targets.reshape(n, -1)
    mean = np.stack([np.bincount(labels, weights=flat[:, f], minlength=c) for f in range(flat.shape[1])], axis=1)
    mean = (mean / size[:, None]).reshape(c, *targets.shape[1:])
    spread = np.linalg.norm(targets - mean[labels], axis=2).mean(axis=1)
    order = np.lexsort((spread, labels))  # by group, the member nearest the group's mean first
    first = np.searchsorted(labels[order], np.arange(c))
    return labels, np.ascontiguousarray(targets[order[first]])


def _nearest(queries: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Exact distance of every query strand to its nearest target strand: (Nq,) float64."""
    from ..fit import nearest_strands

    labels, centers = _groups(targets)
    dist, _ = nearest_strands(queries, targets, labels, centers)
    return dist


def _cost(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, m) float64 matrix of ``d(a_i, b_k)``, accumulated point by point in blocks of rows."""
    from scipy.spatial.distance import cdist

    n, p = a.shape[:2]
    out = np.zeros((n, len(b)), np.float64)
    for lo in range(0, n, COST_BLOCK):
        rows = out[lo:lo + COST_BLOCK]
        for j in range(p):
            rows += cdist(a[lo:lo + COST_BLOCK, j], b[:, j])
    out /= p
    return out


def _blocks(ra: np.ndarray, rb: np.ndarray, ia: np.ndarray, ib: np.ndarray, cap: int):
    """Equal-size index blocks of at most ``cap``: a recursive median split of both sets' roots along the
    axis where the union spreads most (each side keeps half of each set)."""
    if len(ia) <= cap:
        yield ia, ib
        return
    both = np.concatenate([ra[ia], rb[ib]])
    axis = int(np.argmax(both.max(axis=0) - both.min(axis=0)))
    sa = ia[np.argsort(ra[ia, axis], kind="stable")]
    sb = ib[np.argsort(rb[ib, axis], kind="stable")]
    half = len(ia) // 2
    yield from _blocks(ra, rb, sa[:half], sb[:half], cap)
    yield from _blocks(ra, rb, sa[half:], sb[half:], cap)


def _emd(a: np.ndarray, b: np.ndarray, match_cap: int, seed: int) -> tuple[float, int, int]:
    """Optimal one-to-one matching distance of ``a`` and ``b`` (the larger first cut to the smaller's size
    by a seeded random subset); above ``match_cap`` strands, matched within root blocks (module notes).
    Returns (distance, strands matched, blocks)."""
    from scipy.optimize import linear_sum_assignment

    m = min(len(a), len(b))
    rng = np.random.default_rng(seed)
    picked = []
    for x in (a, b):
        idx = np.sort(rng.choice(len(x), m, replace=False)) if len(x) > m else np.arange(len(x))
        picked.append(x[idx])
    a, b = picked
    total, blocks = 0.0, 0
    for ia, ib in _blocks(a[:, 0], b[:, 0], np.arange(m), np.arange(m), match_cap):
        cost = _cost(a[ia], b[ib])
        rows, cols = linear_sum_assignment(cost)
        total += float(cost[rows, cols].sum())
        blocks += 1
    return total / m, m, blocks


def strand_distances(hair: Strands, truth: Strands, *, points: int | None = None, match_cap: int = 2000,
                     seed: int = 0) -> dict:
    """Nearest-strand and optimal-matching distances between two hair sets (module notes).

    Parameters
    ----------
    hair : Strands
        The reconstruction.
    truth : Strands
        The reference hair.
    points : int, optional
        Points both sets are resampled to (>= 2); default the most common point count of ``truth``
        (``fhm.fit.default_points``).
    match_cap : int
        Most strands one assignment matches (>= 1; it costs O(n^3) time and n^2 memory). Larger sets
        are matched within blocks: a recursive median split of both sets' roots, along the axis
        where they spread most, into equal halves of each set until a block holds at most
        ``match_cap`` of each; the blocks' optimal matchings together are one matching of the
        whole sets, so ``emd`` is then an upper bound of the optimal one (exact below the cap).
    seed : int
        Seed of the subset matched by ``emd`` when the sets differ in size: m = min(len(hair),
        len(truth)) strands of the larger set are drawn without replacement by
        ``numpy.random.default_rng(seed).choice`` (hair first, then truth); a set of m is used whole.

    Returns
    -------
    dict
        ``mean_strand_length`` (mean polyline length of ``truth``, metres);
        ``forward_mean``, ``forward_p95`` (truth strand -> nearest hair strand);
        ``backward_mean``, ``backward_p95`` (hair strand -> nearest truth strand);
        ``mean`` = (forward_mean + backward_mean) / 2, ``p95`` = max(forward_p95, backward_p95);
        ``emd`` (mean distance of an optimal one-to-one matching), ``emd_strands`` (how many
        strands of each set were matched) and ``emd_blocks`` (1 below ``match_cap``); ``relative_mean``, ``relative_p95``, ``relative_emd``
        (divided by ``mean_strand_length``; NaN when it is 0); ``points``. Distances in metres.
    """
    from ..fit import default_points

    _check_strands("hair", hair)
    _check_strands("truth", truth)
    points = default_points(truth) if points is None else _check_int("points", points, 2)
    match_cap = _check_int("match_cap", match_cap, 1)
    seed = _check_int("seed", seed, 0)
    h = resample_to(hair, points)
    t = resample_to(truth, points)
    fwd = _nearest(t, h)
    bwd = _nearest(h, t)
    length = _mean_length(truth)
    out = {"mean_strand_length": length, "points": points,
           "forward_mean": float(fwd.mean()), "forward_p95": float(np.percentile(fwd, 95)),
           "backward_mean": float(bwd.mean()), "backward_p95": float(np.percentile(bwd, 95))}
    out["mean"] = 0.5 * (out["forward_mean"] + out["backward_mean"])
    out["p95"] = max(out["forward_p95"], out["backward_p95"])
    out["emd"], out["emd_strands"], out["emd_blocks"] = _emd(h, t, match_cap, seed)
    scale = 1.0 / length if length > 0 else float("nan")
    for key in ("mean", "p95", "emd"):
        out[f"relative_{key}"] = out[key] * scale
    return out


def _render(strands: Strands, camera) -> np.ndarray:
    from ..render import render

    return render(strands, camera=camera)


def image_metrics(hair: Strands, truth: Strands, *, size: int = 256, views: tuple[str, ...] = ("front", "side")) -> dict:
    """SSIM and masked FLIP between renders of ``hair`` and ``truth`` from one or more views (module notes).

    Parameters
    ----------
    hair, truth : Strands
        Both are drawn with ``truth``'s head (if any) as the occluder, so that they differ only
        in their hair.
    size : int
        Width and height of the renders in pixels (>= 8).
    views : tuple of str
        Views of :func:`fhm.camera.fitted` (:data:`FLIP_VIEWS`), each framing ``truth``'s bounds.

    Returns
    -------
    dict
        ``ssim`` and ``flip``: their means over the views; ``views``: per view a dict of
        ``view``, ``ssim`` (1 for identical images), ``flip`` (mean FLIP error over the
        ``masked_pixels`` pixels that are not background in at least one image; 0 for identical
        images, and when both images are all background) and ``masked_pixels``; ``size``.

    Examples
    --------
    >>> s = Strands(np.array([[[0, 0, 0], [0, -0.2, 0]], [[0.05, 0, 0], [0.05, -0.2, 0.02]]], np.float32))
    >>> m = image_metrics(s, s, size=16, views=("front",))
    >>> sorted(m), m["views"][0]["view"], round(m["ssim"], 6), m["flip"]
    (['flip', 'size', 'ssim', 'views'], 'front', 1.0, 0.0)
    """
    import flip_evaluator
    from skimage.metrics import structural_similarity

    from ..camera import bounds, fitted
    from ..fit import luminance
    from ..render import Shading
    from ..render.image import to_srgb8

    _check_strands("hair", hair)
    _check_strands("truth", truth)
    size = _check_int("size", size, 8)
    if isinstance(views, str):
        views = (views,)
    views = tuple(views)
    if not views:
        raise ValidationError("needs at least one view", attribute="views")
    for v in views:
        if v not in FLIP_VIEWS:
            raise ValidationError(f"unknown view {v!r}: use one of {', '.join(FLIP_VIEWS)}", attribute="views")
    if hair.head is not truth.head:
        hair = hair.with_(head=truth.head)
    background = np.asarray(Shading().background, np.float32)
    box = bounds(truth)
    per_view = []
    for view in views:
        camera = fitted(box, view, size, size)
        a, b = _render(hair, camera), _render(truth, camera)
        s = structural_similarity(luminance(b), luminance(a), data_range=1.0)
        mask = ~((a[..., :3] == background).all(axis=-1) & (b[..., :3] == background).all(axis=-1))
        ref = to_srgb8(b)[..., :3].astype(np.float32) / np.float32(255.0)
        test = to_srgb8(a)[..., :3].astype(np.float32) / np.float32(255.0)
        err, _, _ = flip_evaluator.evaluate(ref, test, "LDR", inputsRGB=True, applyMagma=False,
                                            computeMeanError=False)
        err = np.asarray(err, np.float64).reshape(size, size)
        n = int(mask.sum())
        f = float(err[mask].mean()) if n else 0.0
        per_view.append({"view": view, "ssim": float(s), "flip": f, "masked_pixels": n})
    return {"ssim": float(np.mean([v["ssim"] for v in per_view])),
            "flip": float(np.mean([v["flip"] for v in per_view])), "views": per_view, "size": size}
