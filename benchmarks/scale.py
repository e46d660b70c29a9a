"""Scale study: hairs from 10^3 to 10^6 against generation time, render time and bytes.

Each point is the paper head with N hairs: ``paper(hairs=N, bundles=min(1722, N))`` - the
paper's 1722 bundles get more branches as N grows (below 1722 hairs, every hair is a guide).
Measured per N, in the same run:

- ``generate_s``: expanding the groom into explicit hairs (object space), median;
- ``render_s``: ``fhm.render.render(groom)`` at 512 x 512, anti-aliased, branches expanded in
  screen space inside the timed region (what ``fhm render`` does), median;
- ``bytes_groom`` / ``bytes_strands``: the .usdc file of the groom and of its per-strand baseline
  (the baseline only up to ``max_baseline`` hairs, where it still fits comfortably);
- ``values_groom`` / ``values_strands``: the paper's value counts (§2.4).

``slopes`` fits log10(y) = a + slope * log10(N) over N >= 10^4 (below that, fixed costs
dominate): slope 1 is linear in the number of hairs, 0 constant.

Run: ``python -m benchmarks.scale [--json OUT] [--quick]`` or ``fhm bench scale``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from ._common import QUICK as QUICK_FLAG
from ._common import bench_main, result, timeit

FULL = (1_000, 3_000, 10_000, 30_000, 100_000, 300_000, 1_000_000)
QUICK = (1_000, 10_000, 100_000)


def run(*, quick: bool = False, sizes=None, max_baseline: int | None = None, workers=None,
        scheduler: str | None = None) -> dict:
    """The scale study (see the module notes); ``workers`` adds the Dask frame-rate cases.

    ``scheduler`` (a running dask scheduler's address) runs each size as one task on the cluster:
    each time is then measured on the worker that ran it.
    """
    from fhm import farm

    sizes = tuple(sizes or (QUICK if quick else FULL))
    max_baseline = max_baseline or (100_000 if quick else 300_000)
    runs = 2 if quick else 3
    cases = farm.map_tasks(scale_case, [(n, runs, max_baseline) for n in sizes], scheduler=scheduler)
    if workers:
        cases += farm_cases(list(workers), quick=quick)
    return result("scale", cases, slopes=slopes(cases))


def scale_case(n: int, runs: int, max_baseline: int) -> dict:
    """One point of the study: the paper head with ``n`` hairs (a task of its own on a cluster)."""
    import fhm
    from fhm.render import Camera, render

    cam = Camera.paper()
    with tempfile.TemporaryDirectory(prefix="fhm-scale-") as tmp:
        groom = fhm.generate.paper(seed=0, hairs=n, bundles=min(1722, n))
        gen, gen_t = timeit(lambda: fhm.generate.expand(groom, space="object"), runs=runs)
        ren, ren_t = timeit(lambda: render(groom, camera=cam, width=512, height=512), runs=runs)
        g_path = Path(tmp) / f"g{n}.usdc"
        fhm.io.save(groom, g_path)
        case = {"name": f"hairs-{n}", "hairs": groom.total_hairs, "bundles": groom.n_bundles,
                "generate_s": gen, "generate_min_s": min(gen_t), "generate_max_s": max(gen_t),
                "render_s": ren, "render_min_s": min(ren_t), "render_max_s": max(ren_t), "median_s": ren,
                "min_s": min(ren_t), "max_s": max(ren_t), "runs": runs,
                "bytes_groom": os.path.getsize(g_path), "values_groom": groom.storage_values,
                "values_strands": groom.total_hairs * groom.points_per_guide * 3}
        if n <= max_baseline:
            strands = fhm.generate.expand(groom, space="object")
            s_path = Path(tmp) / f"s{n}.usdc"
            fhm.io.save(strands, s_path)
            case["bytes_strands"] = os.path.getsize(s_path)
            case["render_strands_s"], t = timeit(lambda: render(strands, camera=cam, width=512, height=512),
                                                 runs=runs)
            case.update(render_strands_min_s=min(t), render_strands_max_s=max(t))
    return case


def farm_cases(workers: list[int], *, frames: int = 24, size: int = 256, quick: bool = False) -> list[dict]:
    """Frames per second rendering an animation of the paper head: Dask workers vs one process.

    The peer is the single-process loop over the same frames (each frame rendered and written
    with :func:`fhm.farm.render_frame`, what a worker does), measured in the same run; the
    cluster time includes starting the LocalCluster, as a user pays it.
    """
    import time

    import fhm
    from fhm import farm

    frames = 8 if quick else frames
    with tempfile.TemporaryDirectory(prefix="fhm-farm-") as tmp:
        anim = fhm.animate.simulate(fhm.generate.paper(seed=0), frames=frames, start_frame=0.0)
        path = fhm.io.save(anim, Path(tmp) / "anim.usdc")
        options = {"size": size}
        farm.render_frame(str(path), 0.0, str(Path(tmp) / "warm.png"), options)  # JIT warm-up
        t = time.perf_counter()
        for f in anim.time_codes:
            farm.render_frame(str(path), float(f), str(Path(tmp) / f"loop{int(f)}.png"), options)
        loop = time.perf_counter() - t
        cases = []
        for w in workers:
            t = time.perf_counter()
            farm.render_frames(path, anim.time_codes.tolist(), Path(tmp) / f"w{w}" / "f.####.png", workers=w,
                               size=size)
            took = time.perf_counter() - t
            cases.append({"name": f"farm/{w}-workers", "median_s": took, "runs": 1, "frames": frames,
                          "frames_per_s": frames / took, "peer": "single-process loop",
                          "peer_median_s": loop, "peer_frames_per_s": frames / loop, "ratio": loop / took,
                          "note": f"{frames} frames of the paper head at {size}x{size}, cluster start-up included"})
    return cases


def slopes(cases: list[dict], *, min_hairs: int = 10_000) -> dict:
    """Fitted log-log slopes of every measured quantity against the number of hairs."""
    out = {}
    for key in ("generate_s", "render_s", "bytes_groom", "bytes_strands", "render_strands_s"):
        pts = [(c["hairs"], c[key]) for c in cases if key in c and c["hairs"] >= min_hairs and c[key] > 0]
        if len(pts) >= 2:
            x, y = np.log10(np.array(pts, float)).T
            out[key] = float(np.polyfit(x, y, 1)[0])
    return out


def _spread(c: dict, key: str, digits: int) -> str:
    """``key``'s median with its min-max range, or "-" when the case did not measure it."""
    if key not in c:
        return "-"
    med = c[key]
    stem = key[:-2]
    lo, hi = c.get(f"{stem}_min_s", med), c.get(f"{stem}_max_s", med)
    return f"{med:.{digits}f} ({lo:.{digits}f}-{hi:.{digits}f})"


def table(doc: dict) -> str:
    """The study's table: times as median (min-max) over each case's runs."""
    rows = ["| hairs | bundles | runs | generate (s) | render (s) | render baseline (s) | groom .usdc (bytes) | "
            "baseline .usdc (bytes) | values groom / baseline |", "|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for c in [c for c in doc["cases"] if "hairs" in c]:
        base_b = f"{c['bytes_strands']:,}" if "bytes_strands" in c else "-"
        rows.append(f"| {c['hairs']:,} | {c['bundles']:,} | {c['runs']} | {_spread(c, 'generate_s', 4)} | "
                    f"{_spread(c, 'render_s', 3)} | {_spread(c, 'render_strands_s', 3)} | "
                    f"{c['bytes_groom']:,} | {base_b} | {c['values_groom']:,} / {c['values_strands']:,} |")
    farm_rows = [c for c in doc["cases"] if c["name"].startswith("farm/")]
    if farm_rows:
        rows += ["", "| frames on Dask | frames/s | single-process loop frames/s | ratio |", "|---|---:|---:|---:|"]
        rows += [f"| {c['name']} ({c['frames']} frames) | {c['frames_per_s']:.2f} | {c['peer_frames_per_s']:.2f} | "
                 f"{c['ratio']:.2f}x |" for c in farm_rows]
    s = doc.get("slopes", {})
    if s:
        rows.append("\nlog-log slopes (N >= 10^4): " + ", ".join(f"{k} {v:.2f}" for k, v in s.items()))
    return "\n".join(rows)


def plot(doc: dict, path: str | os.PathLike) -> Path:
    """Log-log plots of time (medians, bars from the fastest to the slowest run) and bytes against hairs,
    with the fitted slopes, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = [c for c in doc["cases"] if "hairs" in c]
    fig, (ax_t, ax_b) = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110)
    s = doc.get("slopes", {})
    for ax, keys, ylabel in ((ax_t, (("generate_s", "expand (generate)"), ("render_s", "render groom 512^2"),
                                     ("render_strands_s", "render baseline 512^2")), "seconds"),
                             (ax_b, (("bytes_groom", "groom .usdc"), ("bytes_strands", "per-strand .usdc")), "bytes")):
        for key, label in keys:
            pts = [(c["hairs"], c[key]) for c in cases if key in c]
            if not pts:
                continue
            x, y = np.array(pts, float).T
            slope = f" (slope {s[key]:.2f})" if key in s else ""
            lo_key, hi_key = key[:-2] + "_min_s", key[:-2] + "_max_s"
            if key.endswith("_s") and all(lo_key in c and hi_key in c for c in cases if key in c):
                lo = np.array([c[lo_key] for c in cases if key in c])
                hi = np.array([c[hi_key] for c in cases if key in c])
                ax.errorbar(x, y, yerr=[y - lo, hi - y], fmt="o-", capsize=3, label=label + slope)
            else:
                ax.plot(x, y, "o-", label=label + slope)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("hairs")
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    runs = sorted({c["runs"] for c in cases if "runs" in c})
    ax_t.set_title("time against hairs" + (f" (median of {'/'.join(map(str, runs))} runs, bars: min to max)"
                                           if runs else ""), fontsize=10)
    ax_b.set_title("file size against hairs")
    fig.tight_layout()
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)
    return path


def parse_workers(text: str | None) -> list[int] | None:
    """``--workers`` text (``"1,2"``) -> worker counts; None or "" -> None."""
    if not text:
        return None
    try:
        workers = [int(w) for w in text.split(",")]
    except ValueError:
        workers = []
    if not workers or min(workers) < 1:
        from fhm.errors import FhmError

        raise FhmError(f"--workers takes worker counts like 1,2, got {text!r}")
    return workers


def main(argv=None) -> None:
    bench_main("scale", __doc__, lambda a: run(quick=a.quick, workers=parse_workers(a.workers)), table, argv,
               options=(QUICK_FLAG, (("--plot",), {"metavar": "PNG", "help": "also draw the log-log plots"}),
                        (("--workers",), {"metavar": "N,M", "help": "also time frames on Dask with these workers"})),
               after=lambda doc, a: a.plot and plot(doc, a.plot))

if __name__ == "__main__":
    main()
