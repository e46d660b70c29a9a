"""The comparison protocol: which representation reproduces real hair best, byte for byte.

For each input groom and each of ``splits`` random splits (seeded):

1. Split the strands at random into halves A and B.
2. **Floor**: A (|B| of its strands) against B. Two independent halves of the same groom are this far apart, so no
   reconstruction of A can be expected to come closer to B.
3. For every representation and every budget ratio R: store A in at most ``bytes(A) / R`` bytes
   (``bytes(A)`` = A as fhm's float32 .usdc file; :mod:`fhm.compare.representations`), give the
   hair back, draw |B| of its strands (without replacement; with replacement when it has fewer),
   and compare them with the held-out B.

Metrics (:mod:`fhm.compare.metrics`), relative to B's mean strand length: the symmetric
nearest-strand distance (mean, p95) and the optimal one-to-one matching distance (EMD; above :data:`MATCH_CAP` strands a
side, matched within blocks of a median split of the roots: an upper bound of the optimum); plus SSIM and masked FLIP of the paper-shading render from the
front and side views (``image_size`` 0 skips them). Each row is the mean over the splits, with the
min and max in ``spread``; ``*_ratio`` fields divide by the floor of the same split first.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..errors import ValidationError
from ..model import Strands

__all__ = ["DEFAULT_BUDGETS", "MATCH_CAP", "METRICS", "split", "subsample", "compare", "table", "plot"]

DEFAULT_BUDGETS = (5.0, 20.0, 50.0, 200.0)
"""Budget ratios (float32 .usdc bytes / stored bytes) of ``fhm compare`` by default."""

DEFAULT_IMAGE_SIZE = 128
"""Render size of the image metrics (``fhm compare --image-size``)."""

MATCH_CAP = 400
"""Strands a side of one optimal assignment in the matching distance: larger sets are matched within
root blocks of at most this many (:func:`fhm.compare.metrics.strand_distances`; exact below it)."""

METRICS = ("relative_mean", "relative_p95", "relative_emd", "ssim", "flip")


def _subset(hair: Strands, idx: np.ndarray) -> Strands:
    """The hairs ``idx`` as bare measured hair: provenance (bundle ids, guide flags) is not the hair's to store."""
    return hair.subset(idx).with_(bundle_id=None, is_guide=None)


def split(hair: Strands, seed: int) -> tuple[Strands, Strands]:
    """Halves A and B of ``hair`` (a seeded random permutation; A gets the extra strand of an odd count)."""
    if hair.n_strands < 2:
        raise ValidationError(f"needs at least 2 strands to split, got {hair.n_strands}", attribute="hair")
    perm = np.random.default_rng(seed).permutation(hair.n_strands)
    half = (hair.n_strands + 1) // 2
    return _subset(hair, np.sort(perm[:half])), _subset(hair, np.sort(perm[half:]))


def subsample(hair: Strands, n: int, seed: int) -> Strands:
    """``n`` strands of ``hair``: a random subset, or with replacement when it has fewer than ``n``."""
    rng = np.random.default_rng(seed)
    if hair.n_strands == n:
        return hair
    if hair.n_strands > n:
        return _subset(hair, np.sort(rng.choice(hair.n_strands, n, replace=False)))
    return _subset(hair, np.sort(rng.choice(hair.n_strands, n, replace=True)))


def _measure(hair: Strands, truth: Strands, image_size: int, seed: int) -> dict:
    from .metrics import image_metrics, strand_distances

    d = strand_distances(hair, truth, match_cap=MATCH_CAP, seed=seed)
    out = {k: d[k] for k in ("relative_mean", "relative_p95", "relative_emd")}
    if image_size:
        im = image_metrics(hair, truth, size=image_size)
        out.update(ssim=im["ssim"], flip=im["flip"])
    else:
        out.update(ssim=None, flip=None)
    return out


def compare(hair: Strands, *, name: str = "hair", budgets=DEFAULT_BUDGETS, splits: int = 2,
            representations=None, image_size: int = DEFAULT_IMAGE_SIZE, seed: int = 0,
            progress: Callable[[str], object] | None = None) -> dict:
    """The protocol (module notes) on one groom: ``{"input", "strands", "splits", "floor", "rows"}``.

    ``floor`` and each row hold the metrics (mean over the splits) and their ``spread`` (min, max);
    rows also hold ``representation``, ``budget_ratio``, ``values``, ``bytes``, ``bytes_ratio``
    (float32 .usdc bytes of A / stored bytes), ``over_budget`` and the ``*_ratio`` of each distance
    to its floor. ``strands`` is the row of the baseline (ratio 1).
    """
    from .representations import REPRESENTATIONS, for_budget, strands

    names = list(REPRESENTATIONS) if representations is None else list(representations)
    for n in names:
        if n not in REPRESENTATIONS:
            raise ValidationError(f"unknown representation {n!r}: use one of {', '.join(REPRESENTATIONS)}",
                                  attribute="representations")
    budgets = [float(b) for b in budgets]
    if not budgets or any(not np.isfinite(b) or b < 1 for b in budgets):
        raise ValidationError(f"budget ratios must be finite numbers >= 1, got {budgets}", attribute="budgets")
    if not isinstance(splits, int) or splits < 1:
        raise ValidationError(f"must be an integer >= 1, got {splits!r}", attribute="splits")
    per_split: dict[tuple, list[dict]] = {}
    floors: list[dict] = []
    for s in range(splits):
        a, b = split(hair, seed + s)
        if progress:
            progress(f"{name}: split {s + 1}/{splits}: floor")
        floor = _measure(subsample(a, b.n_strands, seed + s), b, image_size, seed + s)  # |A| may be |B| + 1
        floors.append(floor)
        base = strands(a)
        jobs = [("strands", 1.0)] + [(n, r) for n in names for r in budgets]
        for rep, ratio in jobs:
            if progress:
                progress(f"{name}: split {s + 1}/{splits}: {rep} at {ratio:g}x")
            doc = base if rep == "strands" else for_budget(rep, a, base["bytes"] / ratio, seed=seed + s)
            m = _measure(subsample(doc["hair"], b.n_strands, seed + s), b, image_size, seed + s)
            for k in ("relative_mean", "relative_p95", "relative_emd"):
                m[k.replace("relative_", "") + "_ratio"] = m[k] / floor[k] if floor[k] > 0 else float("nan")
            m.update(values=doc["values"], bytes=doc["bytes"], bytes_ratio=base["bytes"] / doc["bytes"],
                     over_budget=bool(doc.get("over_budget", False)), parameters=doc["parameters"])
            per_split.setdefault((rep, ratio), []).append(m)
    rows = []
    for (rep, ratio), ms in per_split.items():
        row = {"representation": rep, "budget_ratio": ratio, **_mean(ms)}
        row["over_budget"] = any(m["over_budget"] for m in ms)
        row["parameters"] = [m["parameters"] for m in ms]
        rows.append(row)
    return {"input": name, "strands": hair.n_strands, "splits": splits, "floor": _mean(floors),
            "rows": rows}


def _mean(docs: list[dict]) -> dict:
    out, spread = {}, {}
    for k, v in docs[0].items():
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) and v is not None:
            continue
        vals = [d[k] for d in docs]
        if any(x is None for x in vals):
            out[k] = None
            continue
        arr = np.asarray(vals, np.float64)
        out[k] = float(arr.mean()) if k not in ("values", "bytes") else int(round(arr.mean()))
        spread[k] = [float(arr.min()), float(arr.max())]
    out["spread"] = spread
    return out


def _fmt(v, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def table(doc: dict) -> str:
    """A markdown table of one input's rows, best first within each budget."""
    f = doc["floor"]
    lines = [f"**{doc['input']}** ({doc['strands']:,} strands, {doc['splits']} splits). Floor (half A against "
             f"half B): mean {_fmt(f['relative_mean'])}, p95 {_fmt(f['relative_p95'])}, "
             f"EMD {_fmt(f['relative_emd'])}, SSIM {_fmt(f['ssim'])}, FLIP {_fmt(f['flip'])}.", "",
             "| budget | representation | bytes | bytes ratio | mean (x floor) | p95 (x floor) | EMD (x floor) "
             "| SSIM | FLIP |",
             "|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    rows = sorted(doc["rows"], key=lambda r: (r["budget_ratio"], r["relative_emd"]))
    for r in rows:
        flag = " (over budget)" if r["over_budget"] else ""
        lines.append(f"| {r['budget_ratio']:g}x | {r['representation']}{flag} | {r['bytes']:,} | "
                     f"{r['bytes_ratio']:.1f} | {_fmt(r['relative_mean'])} ({r['mean_ratio']:.2f}) | "
                     f"{_fmt(r['relative_p95'])} ({r['p95_ratio']:.2f}) | {_fmt(r['relative_emd'])} "
                     f"({r['emd_ratio']:.2f}) | {_fmt(r['ssim'])} | {_fmt(r['flip'])} |")
    return "\n".join(lines)


COLORS = {"strands": "black", "quantized": "tab:orange", "interpolated": "tab:green", "fractional": "tab:blue",
          "fractional-shape": "tab:red"}


def plot(docs: list[dict], path, *, target_ratio: float = 35.0) -> None:
    """The rate-distortion frontier of each input: distance over its floor (nearest-strand mean on top,
    matching distance below) against the bytes ratio, one line per representation; saved to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    n = len(docs)
    cols = min(n, 4)
    blocks = -(-n // cols)
    fig, axes = plt.subplots(2 * blocks, cols, figsize=(3.4 * cols + 0.6, 2.9 * 2 * blocks), squeeze=False,
                             constrained_layout=True)
    for k in range(n, blocks * cols):  # the empty places of the last block
        axes[2 * (k // cols), k % cols].set_visible(False)
        axes[2 * (k // cols) + 1, k % cols].set_visible(False)
    for k, doc in enumerate(docs):
        j, block = k % cols, k // cols
        for i, (key, label) in enumerate((("mean_ratio", "nearest-strand mean / floor"),
                                          ("emd_ratio", "matching distance / floor"))):
            ax = axes[2 * block + i, j]
            for rep, color in COLORS.items():
                rows, seen = [], set()
                for r in sorted((r for r in doc["rows"] if r["representation"] == rep), key=lambda r: r["bytes_ratio"]):
                    if r["bytes"] not in seen:  # an over-budget row repeats the smallest form at every budget
                        seen.add(r["bytes"])
                        rows.append(r)
                if not rows:
                    continue
                x = [r["bytes_ratio"] for r in rows]
                y = [r[key] for r in rows]
                ax.plot(x, y, "o-" if len(rows) > 1 else "s", color=color, label=rep, ms=4)
            ax.axhline(1.0, color="grey", lw=0.8, ls="--")
            ax.axhline(1.15, color="grey", lw=0.6, ls=":")
            ax.axvline(target_ratio, color="grey", lw=0.6, ls=":")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.yaxis.set_major_locator(matplotlib.ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
            ax.yaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
            ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
            ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
            ax.grid(True, which="both", alpha=0.25)
            if i == 0:
                ax.set_title(f"{Path(doc['input']).stem} ({doc['strands']:,})", fontsize="medium")
            if i == 1:
                ax.set_xlabel("bytes ratio (float32 .usdc / stored)", fontsize="small")
            if j == 0:
                ax.set_ylabel(label, fontsize="small")
    axes[0, 0].legend(fontsize="x-small", loc="upper left")
    fig.suptitle("Which representation reproduces held-out real hair best at equal bytes (1 = the floor: half "
                 f"against half; dotted: 1.15x and {target_ratio:g}x)", fontsize="medium")
    fig.savefig(path, dpi=110)
    plt.close(fig)
