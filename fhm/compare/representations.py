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
    """Bytes of ``obj`` written as an fhm .usdc file."""
    from .. import io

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


def _groom_doc(name: str, hair: Strands, k: int, shape_rank: int, seed: int) -> dict:
    from ..fit import fit
    from ..generate import expand

    groom = fit(hair, k, seed=seed, shape_rank=shape_rank)
    return {"representation": name, "parameters": {"bundles": groom.n_bundles, "shape_rank": shape_rank},
            "values": groom.storage_values, "bytes": file_bytes(groom),
            "hair": expand(groom, space="object")}


def _fractional(hair: Strands, target: float, seed: int) -> dict:
    return largest_fitting(lambda k: _groom_doc("fractional", hair, k, 0, seed), target, hair.n_strands)


def _fractional_shape(hair: Strands, target: float, seed: int) -> dict:
    return largest_fitting(lambda k: _groom_doc("fractional-shape", hair, k, SHAPE_RANK, seed), target,
                           hair.n_strands)


def _quantized(hair: Strands, target: float, seed: int) -> dict:
    from .quantized import for_budget as q

    return q(hair, int(target), seed=seed)


def _interpolated(hair: Strands, target: float, seed: int) -> dict:
    from .interpolated import for_budget as i

    return i(hair, int(target), seed=seed)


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
