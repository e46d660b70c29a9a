"""The representations of the comparison study, each made to fit a byte budget.

Every representation takes measured hair (Strands) and a byte budget, and returns a dict
``{"representation", "parameters", "values", "bytes", "hair"}``: what it stored (values counted as
PAPER.md does, bytes of the stored form) and the hair it gives back.

``strands``
    The hair as fhm's float32 .usdc file (``fhm.io.save``): the baseline; it gives the input back.
``quantized``
    :mod:`fhm.compare.quantized`: 10 bits per axis with a per-curve offset and scale, delta- and
    zstd-coded; high ratios keep a random subset of the strands.
``interpolated``
    :mod:`fhm.compare.interpolated`: K guides, children blended from their nearest guides.
``fractional``
    The paper's bundles, fitted by :func:`fhm.fit.fit` and stored as an fhm groom .usdc; the hair
    is ``fhm.generate.expand(groom, space="object")``.
``fractional-shape``
    The same bundles with :data:`SHAPE_RANK` shape modes per bundle (``Groom.shape``,
    :mod:`fhm.generate.shape`): the fractional model extended, still no per-branch storage.

Bytes never include a head mesh (the hair's, not the scene's, is what is compared).
Budgets: each representation's one size parameter (strands kept, guides, bundles) is the largest
whose real stored size fits the budget (:func:`largest_fitting`).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable

import numpy as np

from ..errors import ValidationError
from ..model import Groom, Strands

__all__ = ["REPRESENTATIONS", "SHAPE_RANK", "file_bytes", "largest_fitting", "for_budget", "strands"]

SHAPE_RANK = 3
"""Shape modes per bundle of ``fractional-shape`` (2 follow the root offset, 1 free; 4 knots each)."""


def file_bytes(obj: Groom | Strands) -> int:
    """Bytes of ``obj`` written as an fhm .usdc file, without its head: the head mesh is the scene's, shared
    by every representation of the hair (fits still use it for the scalp direction), and it would
    outweigh a small groom."""
    from .. import io

    if obj.head is not None:
        obj = obj.with_(head=None)
    with tempfile.TemporaryDirectory(prefix="fhm-compare-") as tmp:
        path = os.path.join(tmp, "stored.usdc")
        io.save(obj, path)
        return os.path.getsize(path)


def largest_fitting(encode: Callable[[int], dict], target_bytes: float, n: int) -> dict:
    """``encode(k)`` for the largest k in [1, n] whose ``bytes`` <= ``target_bytes`` (bytes grow with k).

    A linear estimate from k = 1 and k = min(n, 32) gives the first guess; then a bisection over the
    real sizes. ``over_budget`` is True when even k = 1 does not fit.
    """
    cache: dict[int, dict] = {}

    def enc(k: int) -> dict:
        if k not in cache:
            cache[k] = encode(k)
        return cache[k]

    lo_doc = enc(1)
    if lo_doc["bytes"] > target_bytes:
        return {**lo_doc, "over_budget": True}
    k2 = min(n, 32)
    per = max((enc(k2)["bytes"] - lo_doc["bytes"]) / max(k2 - 1, 1), 1e-9)
    guess = int(np.clip(1 + (target_bytes - lo_doc["bytes"]) / per, 1, n))
    lo, hi = 1, n + 1  # enc(lo) fits; hi does not (or is past n)
    for k in (k2, guess):
        if enc(k)["bytes"] <= target_bytes:
            lo = max(lo, k)
        else:
            hi = min(hi, k)
    # the guess is close: look just above it before bisecting
    step = max(1, (hi - lo) // 64)
    while lo + step < hi and enc(lo + step)["bytes"] <= target_bytes:
        lo += step
        step *= 2
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if enc(mid)["bytes"] <= target_bytes:
            lo = mid
        else:
            hi = mid
    return {**enc(lo), "over_budget": False}


def strands(hair: Strands) -> dict:
    """The baseline: the hair itself as an fhm float32 .usdc file."""
    return {"representation": "strands", "parameters": {}, "values": int(hair.flat_points.size),
            "bytes": file_bytes(hair), "hair": hair}


def _stand_in(hair: Strands, k: int, points: int) -> np.ndarray:
    """(k, points, 3) float32: k of the strands, spread over the input, resampled (real-looking values for sizing)."""
    from ..fit import resample

    idx = np.unique(np.linspace(0, hair.n_strands - 1, k).round().astype(np.int64))
    idx = np.resize(idx, k)  # k > distinct strands only when k > N, which callers avoid
    return resample(hair.subset(idx), points).astype(np.float32)


def _fitted_within(make: Callable[[int], dict], size_of: Callable[[int], int], target: float, n: int) -> dict:
    """``make(k)`` for the largest k whose size fits ``target``: k is found on ``size_of`` (the bytes of a
    stand-in of k bundles or guides, cheap: no fitting), then the real encoding is made once, and again
    with fewer when the real bytes (other integer values) come out over the target."""
    sized = largest_fitting(lambda k: {"bytes": size_of(k), "k": k}, target, n)
    k = sized["k"]
    doc = make(k)
    per = max(size_of(max(k, 2)) - size_of(1), 1) / max(max(k, 2) - 1, 1)
    while doc["bytes"] > target and k > 1:
        k = max(1, k - max(1, int(np.ceil((doc["bytes"] - target) / per))))
        doc = make(k)
    return {**doc, "over_budget": doc["bytes"] > target}


def _groom_doc(name: str, hair: Strands, k: int, shape_rank: int, seed: int) -> dict:
    from ..fit import fit
    from ..generate import expand

    groom = fit(hair, k, seed=seed, shape_rank=shape_rank)
    return {"representation": name, "parameters": {"bundles": groom.n_bundles, "shape_rank": shape_rank},
            "values": groom.storage_values, "bytes": file_bytes(groom),
            "hair": expand(groom, space="object")}


def _groom_size(hair: Strands, k: int, shape_rank: int) -> int:
    """Bytes of a stand-in groom of k bundles like the one :func:`fhm.fit.fit` makes of ``hair``."""
    from ..fit import default_points
    from ..generate.shape import default_knots

    p = default_points(hair)
    guides = _stand_in(hair, k, p)
    count = np.full(k, max(hair.n_strands // k - 1, 0), np.int32)
    count[: hair.n_strands - k * (count[0] + 1)] += 1
    rng = np.random.default_rng(0)
    shape = (rng.normal(0, 0.01, (k, shape_rank, default_knots(p), 3)).astype(np.float32) if shape_rank
             else None)
    seg = guides[:, 1] - guides[:, 0]
    norm = np.linalg.norm(seg, axis=1, keepdims=True)
    scalp = np.where(norm > 0, seg / np.where(norm > 0, norm, 1.0), [[0.0, 1.0, 0.0]])
    groom = Groom(guides, count, rng.uniform(0, 0.01, k), np.zeros(k) if shape_rank else rng.uniform(0, 0.1, k),
                  scalp, hair_width=float(np.median(hair.widths)), shape=shape)
    return file_bytes(groom)


def _fractional(hair: Strands, target: float, seed: int) -> dict:
    return _fitted_within(lambda k: _groom_doc("fractional", hair, k, 0, seed),
                          lambda k: _groom_size(hair, k, 0), target, hair.n_strands)


def _fractional_shape(hair: Strands, target: float, seed: int) -> dict:
    return _fitted_within(lambda k: _groom_doc("fractional-shape", hair, k, SHAPE_RANK, seed),
                          lambda k: _groom_size(hair, k, SHAPE_RANK), target, hair.n_strands)


def _quantized(hair: Strands, target: float, seed: int) -> dict:
    from .quantized import for_budget as q

    return q(hair, int(target), seed=seed)


def _interpolated(hair: Strands, target: float, seed: int) -> dict:
    from ..fit import default_points
    from .interpolated import interpolated, storage_bytes

    p = default_points(hair)

    def size_of(k: int) -> int:
        return storage_bytes({"guides": _stand_in(hair, k, p), "widths": np.full(k, np.median(hair.widths))})

    return _fitted_within(lambda k: interpolated(hair, k, seed=seed), size_of, target, hair.n_strands)


REPRESENTATIONS: dict[str, Callable[[Strands, float, int], dict]] = {
    "quantized": _quantized,
    "interpolated": _interpolated,
    "fractional": _fractional,
    "fractional-shape": _fractional_shape,
}
"""The representations made to a budget (``strands``, the baseline, is :func:`strands`)."""


def for_budget(name: str, hair: Strands, target_bytes: float, *, seed: int = 0) -> dict:
    """Representation ``name`` of ``hair`` in at most ``target_bytes`` bytes (its one size parameter
    the largest that fits); "over_budget" True when its smallest form does not fit."""
    if name not in REPRESENTATIONS:
        raise ValidationError(f"unknown representation {name!r}: use one of {', '.join(REPRESENTATIONS)}",
                              attribute="representation")
    return REPRESENTATIONS[name](hair, float(target_bytes), seed)
