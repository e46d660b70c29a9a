"""Fidelity of a fit: storage, geometric error and image error of a Groom against the input hair.

Geometric error
    Both hair sets are resampled by arc length to the groom's P points; the distance of two
    strands is the mean point-to-point distance, ``d(a, b) = mean_j |a_j - b_j|`` (a metric).
    Forward: each input strand to its nearest re-expanded strand
    (``fhm.generate.expand(groom, space="object")``); backward: each re-expanded strand to its
    nearest input strand. Reported as mean and 95th percentile of each direction, their
    symmetric mean ``(forward_mean + backward_mean) / 2``, and all relative to the mean input
    strand length. The nearest-strand search is exact: strands are grouped into the fitted
    bundles, and a bundle is skipped when ``d(q, guide) - radius`` already exceeds the best
    distance (triangle inequality), so it costs about N x B guide distances rather than N^2.
Image error
    Input and reconstruction rendered (anti-aliased, object-space branches) from the same
    camera, by default the automatic one of :func:`fhm.camera.auto` (the paper's view for the
    paper head, else a front view fitted to the input hair).
    RMSE over the RGB channels clipped to [0, 1], and :func:`ssim` on luminance.
"""

from __future__ import annotations

import os
import tempfile

import numpy as np

from ..model import Groom, Strands
from . import _kernels
from .fitting import Fit

__all__ = ["storage", "geometric_error", "image_error", "ssim", "rmse", "luminance", "nearest_strands",
           "evaluate", "SSIM_WINDOW"]

SSIM_WINDOW = 8
"""Side of the square uniform window of :func:`ssim`."""


def storage(groom: Groom, strands: Strands) -> dict:
    """Values (PAPER.md §2.4 counting) and .usdc bytes of the fitted groom and of the input hair."""
    from .. import io

    with tempfile.TemporaryDirectory(prefix="fhm-fit-") as tmp:
        gp, sp = os.path.join(tmp, "groom.usdc"), os.path.join(tmp, "strands.usdc")
        io.save(groom, gp)
        io.save(strands, sp)
        gb, sb = os.path.getsize(gp), os.path.getsize(sp)
    gv, sv = groom.storage_values, strands.storage_values
    return {"groom_values": gv, "strands_values": sv, "values_ratio": sv / gv,
            "groom_bytes": gb, "strands_bytes": sb, "bytes_ratio": sb / gb}


def nearest_strands(queries: np.ndarray, targets: np.ndarray, labels: np.ndarray,
                    centers: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact nearest target of each query under the mean point-to-point distance.

    Parameters
    ----------
    queries : (Nq, P, 3) float64
    targets : (Nt, P, 3) float64
    labels : (Nt,) int64
        Group of each target in [0, C); groups prune the search (tight groups prune best).
    centers : (C, P, 3) float64
        A representative strand per group (any strand works; the group's guide is ideal).

    Returns
    -------
    distance : (Nq,) float64
    index : (Nq,) int64, into ``targets``
    """
    queries = np.ascontiguousarray(queries, np.float64)
    targets = np.ascontiguousarray(targets, np.float64)
    centers = np.ascontiguousarray(centers, np.float64)
    labels = np.asarray(labels, np.int64)
    c = len(centers)
    order = np.argsort(labels, kind="stable")
    starts = np.zeros(c + 1, np.int64)
    np.cumsum(np.bincount(labels, minlength=c), out=starts[1:])
    rad = np.linalg.norm(targets - centers[labels], axis=2).mean(axis=1)
    radius = np.zeros(c)
    np.maximum.at(radius, labels, rad)
    radius *= 1.0 + 1e-12
    best_d = np.empty(len(queries))
    best_i = np.empty(len(queries), np.int64)
    _kernels.nearest_strand(queries, targets, order, starts, centers, radius, best_d, best_i)
    return best_d, best_i


def geometric_error(fitted: Fit, reconstruction: np.ndarray | None = None) -> dict:
    """Forward, backward and symmetric strand distances (module notes) of a :class:`Fit`."""
    from ..generate import expand_points, hair_offsets

    groom = fitted.groom
    inp = fitted.points
    rec = (expand_points(groom, space="object") if reconstruction is None else reconstruction).astype(np.float64)
    off = hair_offsets(groom)
    rec_labels = np.repeat(np.arange(groom.n_bundles, dtype=np.int64), np.diff(off))
    guides = groom.guides.astype(np.float64)
    fwd, _ = nearest_strands(inp, rec, rec_labels, guides)
    bwd, _ = nearest_strands(rec, inp, fitted.labels, inp[fitted.guide_index])
    length = float(np.linalg.norm(np.diff(inp, axis=1), axis=2).sum(axis=1).mean())
    scale = 1.0 / length if length > 0 else float("nan")
    out = {"mean_strand_length": length,
           "forward_mean": float(fwd.mean()), "forward_p95": float(np.percentile(fwd, 95)),
           "backward_mean": float(bwd.mean()), "backward_p95": float(np.percentile(bwd, 95))}
    out["symmetric_mean"] = 0.5 * (out["forward_mean"] + out["backward_mean"])
    out["symmetric_p95"] = max(out["forward_p95"], out["backward_p95"])
    for key in ("forward_mean", "forward_p95", "backward_mean", "backward_p95", "symmetric_mean", "symmetric_p95"):
        out[f"relative_{key}"] = out[key] * scale
    return out


def luminance(img: np.ndarray) -> np.ndarray:
    """Rec. 709 luminance of the RGB channels of an (H, W, 3|4) image, clipped to [0, 1]: (H, W) float64."""
    rgb = np.clip(np.asarray(img, np.float64)[..., :3], 0.0, 1.0)
    return rgb @ np.array([0.2126, 0.7152, 0.0722])


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    """Root-mean-square difference of the RGB channels clipped to [0, 1]."""
    x = np.clip(np.asarray(a, np.float64)[..., :3], 0.0, 1.0)
    y = np.clip(np.asarray(b, np.float64)[..., :3], 0.0, 1.0)
    return float(np.sqrt(np.mean((x - y) ** 2)))


def _window_sums(x: np.ndarray, w: int) -> np.ndarray:
    c = np.zeros((x.shape[0] + 1, x.shape[1] + 1))
    c[1:, 1:] = x.cumsum(0).cumsum(1)
    return c[w:, w:] - c[:-w, w:] - c[w:, :-w] + c[:-w, :-w]


def ssim(a: np.ndarray, b: np.ndarray, *, window: int = SSIM_WINDOW, data_range: float = 1.0) -> float:
    """Mean structural similarity (Wang et al. 2004) of two (H, W) images, uniform square window.

    Every ``window`` x ``window`` window (stride 1, fully inside the image) gives
    ``((2 mu_a mu_b + C1)(2 cov + C2)) / ((mu_a^2 + mu_b^2 + C1)(var_a + var_b + C2))`` with
    population statistics, ``C1 = (0.01 L)^2``, ``C2 = (0.03 L)^2``, ``L = data_range``; the
    result is their mean: 1 for identical images, lower (down to -1) for dissimilar ones.
    """
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    if a.shape != b.shape or a.ndim != 2 or min(a.shape) < window:
        raise ValueError(f"ssim needs two equal (H, W) images of at least {window} x {window}, got {a.shape}, {b.shape}")
    area = float(window * window)
    ma, mb = _window_sums(a, window) / area, _window_sums(b, window) / area
    va = _window_sums(a * a, window) / area - ma * ma
    vb = _window_sums(b * b, window) / area - mb * mb
    cov = _window_sums(a * b, window) / area - ma * mb
    c1, c2 = (0.01 * data_range) ** 2, (0.03 * data_range) ** 2
    s = ((2 * ma * mb + c1) * (2 * cov + c2)) / ((ma * ma + mb * mb + c1) * (va + vb + c2))
    return float(s.mean())


def image_error(strands: Strands, groom: Groom, *, size: int = 256, camera=None,
                reconstruction: np.ndarray | None = None) -> dict:
    """RMSE and SSIM between renders of the input hair and of the fitted groom (module notes)."""
    from ..camera import auto
    from ..generate import expand
    from ..render import render

    if camera is None:
        camera = auto(strands, size, size)
    rec = expand(groom, space="object") if reconstruction is None else Strands(
        reconstruction.astype(np.float32), widths=groom.hair_width, head=groom.head)
    a = render(strands, camera=camera, width=size, height=size)
    b = render(rec, camera=camera, width=size, height=size)
    return {"size": size, "rmse": rmse(a, b), "ssim": ssim(luminance(a), luminance(b))}


def evaluate(strands: Strands, fitted: Fit, *, image_size: int | None = 256) -> dict:
    """Storage, geometric error and (unless ``image_size`` is None) image error of a fit, as one dict."""
    from ..generate import expand_points

    rec = expand_points(fitted.groom, space="object")
    out = {"input_strands": strands.n_strands, "bundles": fitted.groom.n_bundles,
           "points": fitted.groom.points_per_guide, "hairs_per_bundle": strands.n_strands / fitted.groom.n_bundles,
           "storage": storage(fitted.groom, strands), "geometry": geometric_error(fitted, rec)}
    if image_size:
        out["image"] = image_error(strands, fitted.groom, size=image_size, reconstruction=rec)
    return out
