"""Rate-distortion of bundle fitting: how much is lost as hair is stored in fewer bundles.

:func:`rate_distortion` fits one Strands at several bundle counts K and records, per K, the
storage (values, .usdc bytes), the geometric error and the image error of
:func:`fhm.fit.evaluate`; :func:`plot` draws error against the compression ratio, with the
paper's operating point (76,619 hairs in 1722 bundles: :data:`PAPER_HAIRS_PER_BUNDLE` = 44.5
hairs per bundle, PAPER.md §4) marked.

>>> import fhm                                                        # doctest: +SKIP
>>> s = fhm.io.load("tests/data/tressfx/ponytail_tail.tfx")           # doctest: +SKIP
>>> doc = fhm.fit.study.rate_distortion(s, name="ponytail_tail")      # doctest: +SKIP
>>> fhm.fit.study.plot([doc], "reports/fit_rate_distortion.png")      # doctest: +SKIP
"""

from __future__ import annotations

import time

import numpy as np

from ..model import Strands
from .fitting import fit_details
from .metrics import evaluate

__all__ = ["rate_distortion", "plot", "default_ks", "PAPER_HAIRS_PER_BUNDLE", "DIVISORS"]

PAPER_HAIRS_PER_BUNDLE = 76619 / 1722
"""Hairs per bundle of the paper's Fig. 5 head (44.49)."""

DIVISORS = (200, 100, 44.5, 20, 10, 4)
"""Default sweep: K = N / d for each d, rounded and clipped to [1, N]."""


def default_ks(n: int) -> list[int]:
    """The default bundle counts for N strands (:data:`DIVISORS`), unique and ascending."""
    return sorted({int(min(max(round(n / d), 1), n)) for d in DIVISORS})


def rate_distortion(strands: Strands, ks=None, *, name: str = "strands", seed: int = 0,
                    image_size: int | None = 256, runs: int = 3) -> dict:
    """Fit ``strands`` at each bundle count in ``ks`` and measure storage and error.

    Parameters
    ----------
    strands : Strands
    ks : iterable of int, optional
        Bundle counts; default :func:`default_ks`. Each is clipped to [1, N].
    name : str
        Label of the input (the file's stem), kept in the result.
    seed : int
    image_size : int or None
        Render size of the image error; None skips rendering (faster).
    runs : int
        Fits timed per K (after one untimed warm-up fit, so that JIT compilation is in no timing).

    Returns
    -------
    dict
        ``{"name", "strands", "points_per_strand", "paper_k", "cases": [...]}``; each case is the
        :func:`fhm.fit.evaluate` dict plus ``k`` (asked), ``fit_s`` (median seconds; ``fit_min_s``,
        ``fit_max_s`` and ``fit_runs`` give the spread) and ``paper_ratio``
        (True for the K closest to N / 44.5, which is always included).
    """
    n = strands.n_strands
    paper_k = int(min(max(round(n / PAPER_HAIRS_PER_BUNDLE), 1), n))
    ks = default_ks(n) if ks is None else [int(min(max(int(k), 1), n)) for k in ks]
    ks = sorted(set(ks) | {paper_k})
    cases = []
    fit_details(strands, ks[0], seed=seed)  # warm-up: JIT compilation stays out of every timing
    for k in ks:
        times = []
        for _ in range(max(int(runs), 1)):  # deterministic: every run makes the same fit
            t0 = time.perf_counter()
            f = fit_details(strands, k, seed=seed)
            times.append(time.perf_counter() - t0)
        case = {"k": k, "fit_s": float(np.median(times)), "fit_min_s": min(times), "fit_max_s": max(times),
                "fit_runs": len(times), "paper_ratio": k == paper_k}
        case.update(evaluate(strands, f, image_size=image_size))
        cases.append(case)
    return {"name": name, "strands": n, "points_per_strand": int(np.median(strands.counts)), "paper_k": paper_k,
            "cases": cases}


def _fit_time(c: dict) -> str:
    """The fit's median time with its min-max range over the runs (one number for one run)."""
    if c.get("fit_runs", 1) <= 1:
        return f"{c['fit_s']:.3f}"
    return f"{c['fit_s']:.3f} ({c['fit_min_s']:.3f}-{c['fit_max_s']:.3f})"


def table(doc: dict) -> str:
    """A Markdown table of one :func:`rate_distortion` result."""
    rows = [f"**{doc['name']}** ({doc['strands']} strands; paper ratio N/44.5 -> K = {doc['paper_k']})", "",
            "| K | hairs/bundle | values | values ratio | .usdc bytes | bytes ratio | geo mean (rel) | geo p95 (rel) "
            "| RMSE | SSIM | fit (s), median (min-max) |",
            "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for c in doc["cases"]:
        s, g = c["storage"], c["geometry"]
        im = c.get("image", {})
        mark = " *" if c["paper_ratio"] else ""
        rows.append(f"| {c['bundles']}{mark} | {c['hairs_per_bundle']:.1f} | {s['groom_values']} | "
                    f"{s['values_ratio']:.1f}x | {s['groom_bytes']} | {s['bytes_ratio']:.1f}x | "
                    f"{g['relative_symmetric_mean']:.4f} | {g['relative_symmetric_p95']:.4f} | "
                    f"{im.get('rmse', float('nan')):.4f} | {im.get('ssim', float('nan')):.4f} | {_fit_time(c)} |")
    return "\n".join(rows)


def plot(docs, path) -> None:
    """Relative geometric error and 1 - SSIM against the values ratio, one line per input; saved to ``path``.

    ``docs`` is one :func:`rate_distortion` result or a list of them. The paper's ratio
    (N / 44.5 bundles) is marked with a star.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if isinstance(docs, dict):
        docs = [docs]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for doc in docs:
        cases = doc["cases"]
        x = [c["storage"]["values_ratio"] for c in cases]
        geo = [c["geometry"]["relative_symmetric_mean"] for c in cases]
        (line,) = axes[0].plot(x, geo, "o-", label=doc["name"])
        star = [i for i, c in enumerate(cases) if c["paper_ratio"]]
        axes[0].plot([x[i] for i in star], [geo[i] for i in star], "*", ms=14, color=line.get_color())
        if all("image" in c for c in cases):
            img = [max(1.0 - c["image"]["ssim"], 1e-6) for c in cases]
            axes[1].plot(x, img, "o-", color=line.get_color(), label=doc["name"])
            axes[1].plot([x[i] for i in star], [img[i] for i in star], "*", ms=14, color=line.get_color())
    axes[0].set_ylabel("geometric error / mean strand length")
    axes[1].set_ylabel("1 - SSIM (luminance, 8x8)")
    for ax in axes:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("compression (input values / groom values)")
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize="small")
    fig.suptitle("Bundle fitting: rate-distortion (star: the paper's 44.5 hairs per bundle)")
    fig.savefig(path, dpi=120)
    plt.close(fig)
