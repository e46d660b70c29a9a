"""``fhm reproduce``: regenerate the paper's results as reports/REPORT.md.

Each section runs a benchmark or makes a figure, writes its data (JSON) next to the report
and renders its table from that data - no number in the report is typed by hand. Sections
are added as the capabilities they need land (see the README's status list).
"""

from __future__ import annotations

import datetime as _dt
from pathlib import Path

from tqdm import tqdm

from .._files import atomic_path


def _storage(out: Path, quick: bool) -> str:
    from benchmarks import storage
    from benchmarks._common import write_json

    doc = storage.run(head=True)
    write_json(doc, out / "storage.json")
    f1 = doc["summary"]["fig1f"]
    return "\n".join([
        "## Storage (PAPER.md §2.4, Fig. 1(f))",
        "",
        "Values counted from the data structures (`Groom.storage_values`, `Strands.storage_values`) the way the "
        "paper counts them; bytes are real files written by `fhm.io.save`. The per-strand side is the bundle "
        "expanded in object space (`fhm.generate.expand`). Both paper-head files also hold the same ellipsoid "
        "head mesh, which the value counts leave out and which is a large part of the small groom file. "
        "Data: [storage.json](storage.json).",
        "",
        storage.table(doc),
        "",
        f"The Fig. 1(f) bundle (one guide of 20 points and {f1['hairs'] - 1} branches) needs "
        f"{f1['values_per_strand']:,} values as polylines and {f1['values_fractional']} as a bundle: "
        f"{f1['value_ratio']:.1f}x less. The paper calls this \"about 1/99\"; the arithmetic gives "
        f"{f1['values_per_strand']:,}/{f1['values_fractional']} = {f1['value_ratio']:.1f}, about 1/92.",
        "",
        "Command: `fhm bench storage --json storage.json`",
    ])


def _figures(out: Path, quick: bool) -> str:
    from . import figures

    fig_dir = out / "figures"
    fig_dir.mkdir(exist_ok=True)
    lines = ["## Figures", "",
             "Every figure of the paper, regenerated. Each shows the paper's caption (in English), what fhm "
             "adds, and the command that makes it (after `fhm groom --preset paper -o paper.usdc`). "
             f"{figures.SIZE} x {figures.SIZE} pixels, rendered by `fhm.render` (thin-cylinder specular shading, "
             "analytic area anti-aliasing; Fig. 1 as the paper draws it, a diagram: `--shading diagram`). Each "
             "printed command writes its PNG byte for byte (tests/test_figure_commands.py runs them).", ""]
    for fig in tqdm(figures.FIGURES, desc="figures", unit="fig", leave=False, disable=None):
        path = figures.make(fig, fig_dir)
        lines += [f"### {fig.caption}", "", f"![{fig.name}](figures/{path.name})", "", fig.note, "",
                  f"`{fig.command}`", ""]
    return "\n".join(lines)


def _timings(out: Path, quick: bool, docs: dict | None = None) -> str:
    """The Timings section: runs the generate, render, animate and io benchmarks (or takes their
    documents, ``docs``: name -> JSON document) and writes their JSON next to the report."""
    import math
    import platform

    from benchmarks._common import machine, ratio_text, seconds, write_json

    rows = ["| benchmark | case | fhm min / median / max (s) | runs | peer | peer min / median / max (s) | peer runs | "
            "ratio (peer / fhm) |", "|---|---|---:|---:|---|---:|---:|---:|"]
    if docs is None:
        from benchmarks import animate, generate, io, render

        docs = {}
        for name, module in (("generate", generate), ("render", render), ("animate", animate), ("io", io)):
            kw = {"reference": out / PHYSICAL_REFERENCE} if name == "render" else {}  # the physical case's
            docs[name] = module.run(quick=True, **kw) if quick else module.run(**kw)
    for name, doc in docs.items():
        write_json(doc, out / f"bench-{name}.json")
        for c in doc["cases"]:
            if "ratio" in c:
                rows.append(f"| {name} | {c['name']} | {seconds(c)} | {c['runs']} | {c['peer']} | "
                            f"{seconds(c, 'peer_')} | {c.get('peer_runs', c['runs'])} | {ratio_text(c)} |")
    overlapping = [c["name"] for d in docs.values() for c in d["cases"] if c.get("overlap")]
    info = machine()
    how = ("A quick run (`fhm reproduce --quick`): smaller cases and fewer repetitions than the full report, and "
           "some heavy cases and peers skipped (listed below). " if quick else "")
    how += ("Each case times fhm and its peer alternately (fhm, peer, fhm, peer, ...) in the same run, after JIT "
            "warm-up, so that the machine's noise falls on both; the table gives min / median / max and the number "
            "of runs of each (a slow peer may run fewer times), and the ratio of the medians ")
    lines = ["## Timings", "",
             how + "(ratio = peer time / fhm time: above 1, fhm is faster). Data: "
             + ", ".join(f"[bench-{n}.json](bench-{n}.json)" for n in docs) + ".", "",
             *rows, "",
             (f"In {len(overlapping)} of {len(rows) - 2} rows the two ranges overlap (marked): there the ratio is "
              "within this machine's run-to-run noise: " + "; ".join(overlapping) + "." if overlapping else
              f"In none of the {len(rows) - 2} rows do the two ranges overlap."), "",
             "For the memory-floor rows the peer is a plain copy of an array the size of the output, the fastest "
             "anything can write it: a ratio of 0.25x means 4x the floor."]
    by = {(n, c["name"]): c for n, d in docs.items() for c in d["cases"]}
    repaid = []
    for bench, warm_name, use_name, what in (
            ("generate", "jit_warmup/object", "paper/object/expand_vs_numpy",
             ("object-space expansion", "object-space expansions", " of the paper groom")),
            ("generate", "jit_warmup/screen", "paper/screen/expand_vs_numpy",
             ("screen-space expansion", "screen-space expansions", " of the paper groom")),
            ("animate", "JIT warm-up (first frame, fresh process)",
             next((k[1] for k in by if k[0] == "animate" and "ellipsoid head" in k[1]), ""),
             ("frame", "frames", " of the paper head"))):
        warm, use = by.get((bench, warm_name)), by.get((bench, use_name))
        if not (warm and use and "ratio" in warm and "ratio" in use):
            continue
        extra, saved = warm["median_s"] - warm["peer_median_s"], use["peer_median_s"] - use["median_s"]
        if extra <= 0:
            repaid.append(f"{bench} {warm_name}: numba's first call costs no more than NumPy's")
        elif saved > 0:
            k = math.ceil(extra / saved)
            repaid.append(f"{bench} {warm_name}: {extra:.3f} s more than NumPy's first call, repaid after {k} "
                          f"{what[0] if k == 1 else what[1]}{what[2]} ({saved:.3f} s saved each)")
        else:
            repaid.append(f"{bench} {warm_name}: {extra:.3f} s more than NumPy's first call, never repaid "
                          f"(a {what[0]}{what[2]} is not faster with numba here)")
    if repaid:
        lines += ["", "The JIT warm-up rows are a fresh process's first call of a small piece of work (the Fig. 1 (f) "
                  "bundle, 101 hairs) against the peer's first call of the same work in a fresh process: the NumPy "
                  "reference for generate and animate (what a user without numba pays), VTK's first frame for render. "
                  "They compare one-off start-up costs, paid once per process (numba's: loading its cached machine "
                  "code); against the NumPy reference, " + "; ".join(repaid) + "."]
    agree = []
    for (n, name), c in by.items():
        if "peer_max_abs_diff_m" in c and "spacing_m" in c:
            agree.append(f"{n} {name.split(' (')[0]}: VTK's exact distances are within "
                         f"{c['peer_max_abs_diff_m'] * 1e3:.3f} mm of fhm's field (mean {c['peer_mean_abs_diff_m'] * 1e6:.1f} "
                         f"um; grid spacing {c['spacing_m'] * 1e3:.2f} mm), the signs agree at "
                         f"{100 * c['peer_sign_agreement']:.2f}% of the {c['grid_points']:,} points")
        elif "peer_first_frame_over_1mm" in c:
            first = c["peer_first_frame_over_1mm"]
            agree.append(f"{n} {name}: the NumPy-stepped frames are within {c['peer_max_abs_diff_m']:.2g} m of the "
                         f"kernel's (mean {c['peer_mean_abs_diff_m']:.2g} m over every point of every frame): "
                         + ("no point is more than 1 mm apart in any frame" if first is None else
                            f"the two agree to float rounding in one frame, and the rounding differences grow from "
                            f"frame to frame (the first frame with a point more than 1 mm apart is frame {first})"))
        elif "peer_max_abs_diff_m" in c:
            agree.append(f"{n} {name}: the peer's points are within {c['peer_max_abs_diff_m']:.2g} m of fhm's")
        if "peer_same_content" in c:
            agree.append(f"{n} {name}: fhm.io.load reads the peer's file back as "
                         + ("the same Animation" if c["peer_same_content"] else "a different Animation")
                         + f" ({c['peer_bytes']:,} bytes against fhm's {c['bytes']:,})")
    if agree:
        lines += ["", "The peers compute the same results: " + "; ".join(agree) + "."]
    lines += ["", f"Machine: {info.get('processor', platform.machine())}, {info.get('cpu_count')} cores, "
              f"{info.get('memory_gib', '?')} GiB, Python {info.get('python')}, numpy {info.get('numpy')}, "
              f"numba {info.get('numba')}, usd-core {info.get('pxr')}, vtk {info.get('vtk')}.", "",
              "Commands: `fhm bench generate`, `fhm bench render`, `fhm bench animate`, `fhm bench io` "
              "(each with `--json OUT`)."]
    others = [(n, c) for n, d in docs.items() for c in d["cases"]
              if "ratio" not in c and c.get("median_s") and "peer_of" not in c]
    if others:
        lines += ["", "Measured without a peer, and why:", ""]
        for n, c in others:
            why = c.get("no_peer") or (f"its peer was not measured in this run ({c['peer_skipped']})"
                                       if "peer_skipped" in c else "the benchmark gives no peer and no reason")
            lines.append(f"- {n}: {c['name']}: {seconds(c)} s" + (f" (min / median / max of {c['runs']} runs)"
                         if c.get("runs", 1) > 1 else " (one run)") + f": {why}")
    skipped = [f"- {n}: {c['name']}: {c['skipped']}" for n, d in docs.items() for c in d["cases"] if "skipped" in c]
    if skipped:
        lines += ["", "Not measured in this run:", "", *skipped]
    big = by.get(("render", "million/strands"))
    if big and big.get("median_s"):
        c = big
        lines += ["", f"1,000,000 explicit hairs (a Strands object, expanded before the timing) render at "
                  f"512 x 512 in {seconds(c, digits=2)} s ({c['runs']} run{'s' if c['runs'] > 1 else ''}), peak traced "
                  f"memory {c['peak_bytes'] / 2**20:.0f} MiB for {c['input_bytes'] / 2**20:.0f} MiB of input points. "
                  "The scale study below renders the 1,000,000-hair groom instead, its branches expanded inside each "
                  "timed render."]
    return "\n".join(lines)


def _growth(slope: float | None) -> str:
    """How a quantity grows with the hair count, read from its fitted log-log ``slope``."""
    if slope is None or slope != slope:
        return "was not measured over enough sizes to say how it grows"
    if abs(slope) < 0.1:
        return f"does not grow (slope {slope:.2f})"
    if 0.9 <= slope <= 1.1:
        return f"grows linearly (slope {slope:.2f})"
    if slope < 0.9:
        return f"grows less than linearly (slope {slope:.2f})"
    return f"grows faster than linearly (slope {slope:.2f})"


def _scale(out: Path, quick: bool) -> str:
    from benchmarks import scale
    from benchmarks._common import write_json

    doc = scale.run(quick=quick, scheduler=SCHEDULER[0])
    write_json(doc, out / "scale.json")
    scale.plot(doc, out / "scale.png")
    sl = doc["slopes"]
    top = doc["cases"][-1]
    return "\n".join([
        "## Scale study", "",
        "The paper head with N hairs, `paper(hairs=N, bundles=min(1722, N))`: the same 1722 bundles get more "
        "branches as N grows. Times are the median (min-max) of each size's runs; the per-strand baseline is "
        "written and rendered up to the size where it still fits comfortably. Every file also holds the head mesh, which dominates the smallest "
        "grooms. Data: [scale.json](scale.json).", "",
        "![scale study](scale.png)", "",
        scale.table(doc), "",
        f"Fitted log-log slopes over N >= 10^4: expansion {sl.get('generate_s', float('nan')):.2f}, render "
        f"{sl.get('render_s', float('nan')):.2f}, groom file {sl.get('bytes_groom', float('nan')):.2f}, "
        f"per-strand file {sl.get('bytes_strands', float('nan')):.2f}. The fractional groom's size "
        f"{_growth(sl.get('bytes_groom'))} with the number of hairs ({top['values_groom']:,} values at "
        f"{top['hairs']:,} hairs, against {top['values_strands']:,} as polylines), the per-strand file's "
        f"{_growth(sl.get('bytes_strands'))}; expansion time {_growth(sl.get('generate_s'))} and render time "
        f"{_growth(sl.get('render_s'))}.", "",
        "Command: `fhm bench scale --json scale.json`",
        *_streaming_rows(out),
        *_binned_accuracy(out, quick),
    ])


def _streaming_rows(out: Path) -> list[str]:
    """The scale study's rows of the streaming (binned) compositor, from the Timings' bench-render.json."""
    import json

    path = out / "bench-render.json"
    cases = json.loads(path.read_text())["cases"] if path.is_file() else []
    rows = [c for c in cases if c["name"].split("/")[0] in ("binned", "exact") and "peak_bytes" in c]
    if not rows:
        return ["", "The streaming compositor's rows (10^6 to 10^8 hairs) are measured by the full `fhm bench render`, "
                "not in this run."]
    lines = ["", "### The streaming compositor at 10^6 to 10^8 hairs", "",
             "`paper(hairs=N)` (1722 bundles) at 512 x 512 through each compositor, each in a fresh process (after a "
             "small warm-up render, one render timed; peak resident memory of the whole process, VmHWM). The binned "
             "compositor draws a bundle denser than optical depth "
             f"{_binned_depth():g} with fewer, wider hairs (`fhm.render.binned.simplification`): the drawn column. "
             "10^8 hairs exceed `fhm.model.limits.MAX_HAIRS`, which the benchmark raises by assignment. Data: "
             "[bench-render.json](bench-render.json).", "",
             "| hairs | compositor | hairs drawn | time (s) | peak memory (GiB) |", "|---:|---|---:|---:|---:|"]
    for c in rows:
        mode = c["name"].split("/")[0]
        lines.append(f"| {c['hairs']:,} | {mode} | {c.get('drawn_hairs', c['hairs']):,} | {c['median_s']:.2f} | "
                     f"{c['peak_bytes'] / 2**30:.2f} |")
    binned = [c for c in rows if c["name"].startswith("binned/")]
    if len(binned) >= 2:
        lo, hi = binned[0], binned[-1]
        lines += ["", f"From {lo['hairs']:,} to {hi['hairs']:,} hairs the binned compositor's time goes from "
                  f"{lo['median_s']:.2f} s to {hi['median_s']:.2f} s and its peak memory from "
                  f"{lo['peak_bytes'] / 2**30:.2f} to {hi['peak_bytes'] / 2**30:.2f} GiB ("
                  + ("one run each" if lo.get("runs", 1) == hi.get("runs", 1) == 1 else
                     f"medians of {lo.get('runs', 1)} and {hi.get('runs', 1)} runs, peaks the highest") + "). Issue 21's "
                  "targets at 10^7 hairs are 3 s and 1.5 GB."]
    return lines


def _binned_accuracy(out: Path, quick: bool) -> list[str]:
    """The binned compositor's figures against the exact compositor's (:mod:`fhm.study.accuracy`)."""
    from benchmarks._common import write_json

    from . import accuracy

    rows = accuracy.measure(("fig5", "fig8-10") if quick else accuracy.FIGURES)
    write_json({"rows": rows}, out / "binned-accuracy.json")
    return ["", "### The streaming compositor's images against the exact compositor's", "",
            "The report's anti-aliased paper-head figures drawn through both compositors with the same options "
            "(`composite=\"binned\"` against the exact, depth-sorted one the figures above use); RMSE over the "
            "linear RGB as rendered. Within a depth bin the binned compositor averages fragments instead of ordering "
            "them, which is where the two differ. Data: [binned-accuracy.json](binned-accuracy.json); code: "
            "`fhm.study.accuracy.measure()`.", "", accuracy.table(rows)]


def _binned_depth() -> float:
    from ..render.binned import LOD_DEPTH

    return LOD_DEPTH


SCHEDULER: list[str | None] = [None]
"""Address of the dask scheduler the scale and fitting sweeps run on (``fhm reproduce --scheduler``)."""

EXTRA_HAIR: list[Path] = []
"""More hair files (.hair, .tfx, USD curves) for the fitting study: ``fhm reproduce --hair FILE``."""


def _fit_study(path: str, name: str) -> dict:
    """The rate-distortion study of one hair file (a task of its own on a cluster)."""
    from .. import io
    from ..fit import study

    return study.rate_distortion(io.load(path), name=name)


def _fitting(out: Path, quick: bool) -> str:
    from benchmarks._common import write_json

    from .. import farm
    from ..fit import study

    data = Path(__file__).resolve().parents[2] / "tests" / "data" / "tressfx"  # the repository's real hair
    names = ("tail", "back") if quick else ("tail", "back", "front_top", "side")
    jobs = [(str(data / f"ponytail_{n}.tfx"), f"ponytail_{n}") for n in names
            if (data / f"ponytail_{n}.tfx").exists()]  # an installed package may lack the repository's data
    jobs += [(str(p), Path(p).name) for p in EXTRA_HAIR]
    docs = farm.map_tasks(_fit_study, jobs, scheduler=SCHEDULER[0])
    if not docs:
        return "## Fitting real hair\n\nSkipped: the TressFX ponytails of tests/data are not present."
    write_json({"benchmark": "fit-rate-distortion", "grooms": docs}, out / "fit.json")
    study.plot(docs, out / "fit_rate_distortion.png")
    paper_rows, real_errors = [], []
    for d in docs:
        c = next(c for c in d["cases"] if c.get("paper_ratio"))
        g = c["geometry"]
        real_errors.append(g["relative_symmetric_mean"])
        paper_rows.append(f"| {d['name']} | {d['strands']:,} | {c['bundles']} | {c['storage']['values_ratio']:.1f}x | "
                          f"{g['relative_symmetric_mean']:.3f} | {g['relative_symmetric_p95']:.3f} | "
                          f"{c.get('image', {}).get('ssim', float('nan')):.3f} |")
    return "\n".join([
        "## Fitting real hair: what the storage savings cost", "",
        "Real third-party grooms (AMD TressFX ponytail guides, MIT licence) fitted into K bundles by "
        "`fhm.fit.fit` (k-means on resampled strands, the guide a real member hair, thickness, randomness and "
        "scalp direction estimated from the members), re-expanded with `fhm.generate.expand`, and compared with "
        "the input: geometric error is the mean point-to-point distance from each input strand to its nearest "
        "generated strand and back, relative to the mean strand length; image error is SSIM between renders "
        "of input and reconstruction. Data: [fit.json](fit.json).", "",
        "![error against storage](fit_rate_distortion.png)", "",
        "At the paper's ratio (K = N / 44.5, 44.5 hairs per bundle as in Fig. 5):", "",
        "| groom | strands | K | values saved | relative error mean | p95 | SSIM |",
        "|---|---:|---:|---:|---:|---:|---:|",
        *paper_rows, "",
        "Every K of the sweep:", "",
        *[study.table(d) + "\n" for d in docs],
        _fit_conclusion(real_errors), "",
        "Command: `fhm fit ponytail_back.tfx -o fitted.usda --bundles 12 --json fit.json`",
    ])


FIT_OWN = (300, 6000)
"""fhm's own hair fitted back at its true bundle count: ``paper(hairs=6000, bundles=300)``, object space."""


def _fit_conclusion(real_errors: list[float]) -> str:
    """The fitting section's closing sentence: the real grooms' error at the paper's ratio beside
    that of fhm's own hair fitted back at its true K (measured here, not quoted)."""
    from .. import generate
    from ..fit import study

    bundles, hairs = FIT_OWN
    own = generate.expand(generate.paper(seed=0, hairs=hairs, bundles=bundles), space="object")
    doc = study.rate_distortion(own, [bundles], name="own", image_size=None, runs=1)
    err = next(c for c in doc["cases"] if c["k"] == bundles)["geometry"]["relative_symmetric_mean"]
    lo, hi = min(real_errors), max(real_errors)
    span = f"{lo:.1%}" if lo == hi else f"{lo:.1%} to {hi:.1%}"
    text = (f"At the paper's ratio the real grooms come back with a mean relative error of {span} of their strand "
            f"length; fhm's own hair (`paper(hairs={hairs}, bundles={bundles})`, object space) fitted back at its "
            f"true K = {bundles} comes back to {err:.1%}.")
    if lo > 2 * err:
        text += (" The difference is what the model cannot hold: its branches are rigid copies of their guide, and "
                 "the strands of real hair differ in shape within a bundle.")
    return text


COMPARE_GROOMS = ("ponytail_tail", "ponytail_back", "ponytail_front_top", "ponytail_side", "TestHair1", "bear")
"""The real grooms of the comparison study (tests/data/tressfx/NAME.tfx)."""

SYNTHETIC = ("paper6000", 300, 6000)
"""fhm's own hair in the study (the truth known: it is a fractional groom): name, bundles, hairs of
``fhm groom --preset paper``, expanded in object space."""

QUICK_COMPARE = {"grooms": COMPARE_GROOMS[:2], "synthetic": ("paper1200", 60, 1200), "budgets": [5.0, 50.0],
                 "splits": 1, "image_size": 48}
"""``fhm reproduce --quick``: two small grooms, a small synthetic one, two budgets, one split."""


def _compare_task(path: str, options: dict) -> dict:
    """The comparison protocol on one hair file (a task of its own on a cluster)."""
    from ..compare.cli import compare_one

    return compare_one(path, options)


def _winner_table(docs: list[dict], reps: tuple) -> list[str]:
    ratios = sorted({r["budget_ratio"] for d in docs for r in d["rows"] if r["representation"] != "strands"})
    lines = ["| groom | " + " | ".join(f"{b:g}x" for b in ratios) + " |", "|---|" + "---|" * len(ratios)]
    for d in docs:
        cells = []
        for b in ratios:
            rows = [r for r in d["rows"] if r["budget_ratio"] == b and r["representation"] in reps
                    and not r["over_budget"]]
            best = _winner(rows, "emd_ratio") if rows else None
            cells.append("-" if best is None else f"{best['representation']} ({best['emd_ratio']:.2f})")
        lines.append(f"| {Path(d['input']).stem} | " + " | ".join(cells) + " |")
    return lines


def _times(n: int) -> str:
    return {0: "never", 1: "once", 2: "twice"}.get(n, f"{n} times")


def _winner(rows: list[dict], key: str) -> dict:
    return min(rows, key=lambda r: r[key])


def _comparison(out: Path, quick: bool) -> str:
    import os
    import time

    from .. import farm, io
    from ..compare import protocol
    from ..compare.cli import document, write_study
    from ..generate import expand, paper

    data = Path(__file__).resolve().parents[2] / "tests" / "data" / "tressfx"
    names = QUICK_COMPARE["grooms"] if quick else COMPARE_GROOMS
    found = [n for n in names if (data / f"{n}.tfx").exists()]
    if not found:
        return "## The comparison study\n\nSkipped: the TressFX grooms of tests/data are not present."
    here = Path.cwd()

    def shown(p: Path) -> str:  # the path as the printed command names it (relative to where fhm runs)
        return os.path.relpath(p, here) if p.is_absolute() else str(p)

    syn_name, syn_bundles, syn_hairs = QUICK_COMPARE["synthetic"] if quick else SYNTHETIC
    groom_path, syn = out / f"{syn_name}-groom.usdc", out / f"{syn_name}.usdc"
    io.save(paper(bundles=syn_bundles, hairs=syn_hairs), groom_path)
    io.save(expand(io.load(groom_path), space="object"), syn)
    paths = [shown(data / f"{n}.tfx") for n in found] + [shown(syn)]
    splits, image_size = (QUICK_COMPARE["splits"], QUICK_COMPARE["image_size"]) if quick else \
        (2, protocol.DEFAULT_IMAGE_SIZE)
    budgets = QUICK_COMPARE["budgets"] if quick else list(protocol.DEFAULT_BUDGETS)
    options = dict(budgets=budgets, splits=splits, representations=None, image_size=image_size, seed=0)
    # --quick without a scheduler runs the few small tasks here, one after the other: on a small machine a
    # local cluster's start-up and its workers' imports cost more than the tasks gain from running in parallel
    here_only = quick and not SCHEDULER[0]
    t0 = time.perf_counter()
    docs = farm.map_tasks(_compare_task, [(p, options) for p in paths], scheduler=SCHEDULER[0],
                          workers=None if SCHEDULER[0] or here_only else min(len(paths), os.cpu_count() or 1))
    wall = time.perf_counter() - t0
    json_path = out / "compare.json"
    write_study(document(docs, options), json_path)
    protocol.plot(docs, out / "compare.png")
    command = (f"fhm groom --preset paper --bundles {syn_bundles} --hairs {syn_hairs} -o {shown(groom_path)} && "
               f"fhm expand {shown(groom_path)} -o {shown(syn)} && fhm compare {' '.join(paths)} "
               f"{''.join(f'--budget {b:g} ' for b in budgets) if quick else ''}--splits {splits} "
               f"--image-size {image_size} --json {shown(json_path)}")
    return "\n".join(_comparison_text(docs, splits, image_size, wall, command, syn_bundles, syn_hairs,
                                      how="one groom after another in this process" if here_only else None))


def comparison_findings(docs: list[dict], source: str = "read from the rows below") -> list[str]:
    """Who wins where, whether the shape extension helps, and the study's target, every number and every
comparison read from ``docs`` (the report's section and README.md's ``compare`` block)."""
    reps = ("quantized", "interpolated", "fractional", "fractional-shape")
    # who wins where (by EMD and by the nearest-strand mean), and how the two fractional models compare
    wins = {r: 0 for r in reps}
    shape_vs = [0, 0]
    paper_fits = 0
    target_rows, met = [], []
    loses = []
    cells = 0
    for d in docs:
        for ratio in sorted({r["budget_ratio"] for r in d["rows"] if r["representation"] != "strands"}):
            rows = [r for r in d["rows"] if r["budget_ratio"] == ratio and r["representation"] in reps
                    and not r["over_budget"]]
            if not rows:
                continue
            cells += 1
            best = _winner(rows, "emd_ratio")
            wins[best["representation"]] += 1
            by = {r["representation"]: r for r in rows}
            if "fractional" in by and "fractional-shape" in by:
                shape_vs[0 if by["fractional-shape"]["emd_ratio"] < by["fractional"]["emd_ratio"] else 1] += 1
            paper_fits += "fractional" in by
            if "fractional" in by and best["representation"] != "fractional":
                loses.append(f"{Path(d['input']).stem} at {ratio:g}x ({best['representation']} "
                             f"{best['emd_ratio']:.3f} against {by['fractional']['emd_ratio']:.3f})")
            fs = by.get("fractional-shape")
            if fs is not None and fs["bytes_ratio"] >= 35 and Path(d["input"]).suffix == ".tfx":
                target_rows.append(fs)
                if fs["mean_ratio"] <= 1.15 and fs["emd_ratio"] <= 1.15:
                    met.append(f"{Path(d['input']).stem} at {ratio:g}x")
    order = sorted(reps, key=lambda r: -wins[r])
    return [
        f"**What the study found** ({source}). Over the "
        f"{cells} (groom, budget) pairs where at least one representation fits the budget, the lowest "
        "matching distance belongs to " + ", ".join(f"`{r}` {_times(wins[r])}" for r in order) + ". "
        f"`fractional-shape` is below `fractional` in {shape_vs[0]} of the {sum(shape_vs)} pairs where both fit"
        + (", so the extension helps more often than not" if shape_vs[0] > shape_vs[1] else
           ", so the extension does not help more often than not") + ". "
        f"The paper's model is not the best in {len(loses)} of the {paper_fits} pairs where it fits"
        + (": " + "; ".join(loses) if loses else "") + ".", "",
        "The target of the study (at 35x or more fewer bytes than float32 .usdc, `fractional-shape` within "
        "1.15x of the floor on both the nearest-strand mean and the matching distance, on every real groom) "
        + (("is met in " + (f"{len(met)} of {len(target_rows)} such rows ({'; '.join(met)})" if met else
                             f"none of the {len(target_rows)} such rows")
            + (": not reached." if len(met) < len(target_rows) else "."))
           if target_rows else "cannot be judged here: no real groom's `fractional-shape` row reaches 35x within its "
                               "budget."), "",
    ]


def _comparison_text(docs: list[dict], splits: int, image_size: int, wall: float, command: str, syn_bundles: int,
                     syn_hairs: int, how: str | None = None) -> list[str]:
    """The section's prose, every number and every comparison read from ``docs``; ``how`` the tasks ran
    (default: one task per groom, in parallel)."""
    import os

    from ..compare.protocol import table
    from ..compare.representations import SHAPE_RANK

    reps = ("quantized", "interpolated", "fractional", "fractional-shape")
    lines = [
        "## The comparison study: which representation stores real hair best, byte for byte", "",
        "Each groom is split at random into halves A and B; every representation stores A in at most "
        "1/R of A's float32 .usdc bytes, gives its hair back, and |B| of those strands are compared with the "
        "held-out B. The **floor** is A itself against B: two independent halves of the same groom are that "
        "far apart, so no reconstruction of A can be expected closer. Distances are relative to the mean "
        "strand length: the symmetric nearest-strand distance (mean, p95) and the optimal one-to-one matching "
        "distance (EMD; above 400 strands a side it is matched within blocks of a median split of the roots, "
        "an upper bound of the optimum); SSIM and FLIP (masked to hair pixels) compare paper-shading renders "
        f"at {image_size} x {image_size} from the front and the side. Every number is the mean over {splits} "
        "split(s); compare.json holds the min and max of each. Data: [compare.json](compare.json).", "",
        "Representations: `strands` (fhm's float32 .usdc: the floor by construction), `quantized` (10 bits per "
        "axis, per-curve offset and scale, delta- and zstd-coded; high ratios keep a random subset of the "
        "strands), `interpolated` (K guides, children blended from the 3 nearest guides, as DCCs do), "
        "`fractional` (the paper's bundles, `fhm.fit.fit`) and `fractional-shape` (fhm's extension: the same "
        f"bundles with {SHAPE_RANK} shape modes each, two of them following the root offset, "
        "`Groom.shape`).", "",
        "![rate-distortion against the floor](compare.png)", "",
    ]
    lines += [*comparison_findings(docs),
        "Caveats the numbers carry: nearest-strand distances reward a reconstruction that collapses onto "
        "the dense middle of the hair, so a ratio below 1 is possible and is not better than the floor; "
        "small grooms cannot reach high ratios at all (a groom .usdc with one bundle is about 1.6 KB), which "
        "the tables mark as over budget; `quantized` at high ratios gives back fewer strands than |B| and is "
        "then drawn with replacement.", "",
        f"The study took {wall:.0f} s of wall time for {len(docs)} inputs on this machine ({how or 'one task per groom'}, "
        f"{os.cpu_count()} cores): " + ("within" if wall <= 180 else "over") + " the study's target of 3 minutes.",
        "", "The lowest matching distance (EMD / floor) at each budget; `-` where nothing fits:", "",
        *_winner_table(docs, reps), "",
    ]
    for d in docs:
        lines += [f"### {Path(d['input']).stem}", "", table(d), ""]
    lines += [
        f"The last input, `{Path(docs[-1]['input']).name}`, is fhm's own hair: the paper preset at "
        f"{syn_bundles} bundles and {syn_hairs:,} hairs, expanded in object space (a fractional groom itself).",
        "", "Command (from the repository's root; it writes the synthetic input, then the study):", "",
        f"`{command}`",
    ]
    return lines


PHYSICAL_SIZE = 256
PHYSICAL_SPP = 1024
PHYSICAL_REFERENCE = "physical/reference.exr"
"""The path-traced reference of the physical section: stored under reports/, made once by the command
the section prints (Mitsuba is an optional extra, and the render takes minutes)."""


def _alternated(fns: dict, runs: int, warmup_results: dict | None = None) -> dict:
    """Wall times of each of ``fns`` (name -> callable), called in turn A B A B so that the machine's
    noise falls on all; the first round is warm-up and not kept (its return values go to
    ``warmup_results`` when given)."""
    import time

    times = {name: [] for name in fns}
    for r in range(runs + 1):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            if r or warmup_results is None:
                fn()
            else:
                warmup_results[name] = fn()
            if r:
                times[name].append(time.perf_counter() - t0)
    return times


def _top_colour_share(img, background) -> float:
    """Share of the non-background pixels (8-bit sRGB) that the commonest colour covers."""
    import numpy as np

    from ..render.image import to_srgb8

    s8 = to_srgb8(img)[..., :3].reshape(-1, 3).astype(np.int16)
    bg = to_srgb8(np.array([[[*background, 1.0]]], np.float32))[0, 0, :3].astype(np.int16)
    hair = np.abs(s8 - bg).max(axis=1) > 2
    _, counts = np.unique(s8[hair], axis=0, return_counts=True)
    return float(counts.max() / hair.sum()) if hair.any() else 0.0


PHYSICAL_REAL = "tests/data/tressfx/TestHair1.tfx"
"""The real imported groom of the physical-rendering section (TressFX viewer test hair, read as mm)."""

PHYSICAL_REAL_REFERENCE = "physical/testhair1.exr"


def _physical(out: Path, quick: bool) -> str:
    import json
    import statistics

    import numpy as np

    from benchmarks._common import write_json

    from .. import generate, io
    from ..render import Camera, PhysicalShading, Shading, write_image
    from ..render.image import read_image
    from ..render.metrics import compare
    from ..render.options import RenderOptions

    size = PHYSICAL_SIZE
    root = Path(__file__).resolve().parents[2]
    title = "## Physical rendering (beyond the paper): fibre scattering, shadows, a path-traced reference"
    subjects = [
        {"name": "paper head", "path": PHYSICAL_REFERENCE, "make": "fhm groom --preset paper -o paper.usdc",
         "command": f"fhm render paper.usdc -o {PHYSICAL_REFERENCE} --renderer mitsuba --spp {PHYSICAL_SPP} "
                    f"--size {size}",
         "load": lambda: generate.paper(seed=0), "camera": lambda obj: Camera.paper(size, size)},
        {"name": "TressFX TestHair1 (imported)", "path": PHYSICAL_REAL_REFERENCE,
         "make": f"fhm import {PHYSICAL_REAL} -o testhair1.usdc --units mm",
         "command": f"fhm render testhair1.usdc -o {PHYSICAL_REAL_REFERENCE} --renderer mitsuba --spp {PHYSICAL_SPP} "
                    f"--size {size}",
         "load": lambda: io.load(root / PHYSICAL_REAL, units="mm"),
         "camera": lambda obj: RenderOptions(size=size).camera_for(obj)}]
    missing = [sub for sub in subjects if not (out / sub["path"]).is_file()]
    if missing:
        return "\n".join([title, "", "Skipped: the path-traced references are not there. Make them once (Mitsuba 3, "
                           "`pip install -e '.[reference]'`; minutes): "
                           + "; ".join(f"`{sub['make']} && {sub['command']}`" for sub in missing) + "."])
    physical = PhysicalShading()
    own = {"paper": Shading().background, "physical": physical.background}
    rows, panels, real = [], [], None
    for sub in subjects:
        obj = sub["load"]()
        if sub["path"] == PHYSICAL_REAL_REFERENCE:
            real = obj
        cam = sub["camera"](obj)
        ref = read_image(out / sub["path"])
        renders = {"paper": lambda o=obj, c=cam: RenderOptions(size=size).render(o, c),
                   "physical": lambda o=obj, c=cam: RenderOptions(size=size, shading="physical",
                                                                  space="object").render(o, c)}
        images = {}  # --quick keeps the (deterministic) images of the warm-up round instead of rendering again
        times = _alternated(renders, 3 if quick else 7, images if quick else None)
        if not quick:
            images = {name: fn() for name, fn in renders.items()}
        for name, img in images.items():
            m = compare(img, ref, background=physical.background, img_background=own[name])
            t = times[name]
            rows.append({"subject": sub["name"], "name": name, **m, "median_s": statistics.median(t), "min_s": min(t),
                         "max_s": max(t), "runs": len(t)})
        panels.append(np.concatenate([images["paper"], images["physical"], ref], axis=1))
    fig5 = {name: _top_colour_share(RenderOptions(size=512, camera="paper", **kw).render(generate.paper(seed=0)), bg)
            for name, kw, bg in (("paper", {}, (0.62, 0.66, 0.72)),
                                 ("physical", {"shading": "physical"}, physical.background))}
    doc = {"size": size, "spp": PHYSICAL_SPP,
           "references": [{"subject": sub["name"], "path": sub["path"], "command": f"{sub['make']} && {sub['command']}"}
                          for sub in subjects],
           "rows": rows, "fig5_top_colour_share": fig5, "target_flip": 0.15, "target_time_ratio": 3.0}
    write_json(doc, out / "physical.json")
    (out / "figures").mkdir(exist_ok=True)
    write_image(np.concatenate(panels, axis=0), out / "figures" / "physical.png")
    lines = [title, "",
             "![paper, physical, path-traced](figures/physical.png)", "",
             f"Left to right: the paper's shading, fhm's physical mode (`--shading physical`, object-space branches) "
             f"and the path-traced reference (Mitsuba 3, {PHYSICAL_SPP} samples per pixel, the same fibres, camera, "
             f"lights and environment), {size} x {size}; top the paper head, below a real imported groom (AMD's "
             f"TressFX TestHair1, {real.n_strands:,} strands of {int(np.median(real.counts))} points, read in "
             "millimetres so that it is head-sized; fhm's own "
             "framing). The physical mode is the fibre scattering model of Chiang et al. 2016 lit by a directional "
             "light and a constant environment, with a deep opacity map for hair-on-hair and hair-on-head shadows; "
             "multiple scattering is Zinke et al. 2008's dual scattering, of the light (its forward-scattered light "
             "from the deep opacity map, the hair's local back-scattering) and of the environment seen through the "
             "hair (a density grid, 12 sky directions, each scattered as a light) (README, Render). Data: "
             "[physical.json](physical.json).", "",
             "| subject | shading | masked FLIP (HDR) | SSIM | median s | min-max s | runs |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['subject']} | {r['name']} | {r['flip']:.3f} | {r['ssim']:.3f} | {r['median_s']:.3f} | "
                     f"{r['min_s']:.3f}-{r['max_s']:.3f} | {r['runs']} |")
    lines.append("")
    for sub in subjects:
        by = {r["name"]: r for r in rows if r["subject"] == sub["name"]}
        ph, pa = by["physical"], by["paper"]
        ratio = ph["median_s"] / pa["median_s"]
        overlap = max(ph["min_s"], pa["min_s"]) <= min(ph["max_s"], pa["max_s"])
        met = ph["flip"] <= doc["target_flip"]
        lines.append(f"{sub['name'][0].upper() + sub['name'][1:]}: against the reference the physical mode's masked "
                     f"FLIP is {ph['flip']:.3f} ({'within' if met else 'above'} the target of {doc['target_flip']}) "
                     f"and the paper shading's {pa['flip']:.3f}; SSIM {ph['ssim']:.3f} against {pa['ssim']:.3f}. It "
                     f"takes {ratio:.2f}x the paper shading's time (medians of runs alternated with it; the ranges "
                     f"{'overlap' if overlap else 'do not overlap'}; fastest runs {ph['min_s'] / pa['min_s']:.2f}x), "
                     f"{'within' if ratio <= doc['target_time_ratio'] else 'above'} the target of at most "
                     f"{doc['target_time_ratio']:g}x.")
        lines.append("")
    bench = out / "bench-render.json"
    case = None
    if bench.is_file():
        case = next((c for c in json.loads(bench.read_text())["cases"] if c["name"] == "physical-vs-mitsuba"), None)
    if case is not None and "ratio" in case:
        lines += [f"Against the path tracer at equal quality (`fhm bench render`, case physical-vs-mitsuba, Timings): "
                  f"Mitsuba first reaches the physical mode's masked FLIP ({case['flip']:.3f}) at {case['peer_spp']} "
                  f"samples per pixel ({case['peer_flip']:.3f}), and takes {case['ratio']:.1f}x the physical mode's "
                  f"time for it ({case['peer_median_s']:.2f} s against {case['median_s']:.2f} s; its render alone, "
                  f"without building the scene, {case['ratio_render_only']:.1f}x); the target is 20x.", ""]
    elif case is not None:
        lines += [f"The benchmark case physical-vs-mitsuba was skipped: {case['skipped']}.", ""]
    lines += [f"In Fig. 5 ({Camera.paper().width} x {Camera.paper().height}), the commonest colour covers "
              f"{100 * fig5['physical']:.1f}% of the hair and head pixels in the physical mode and "
              f"{100 * fig5['paper']:.1f}% with the paper's shading (target: at most 5%).", "",
              "References (the report reads them, it does not re-render them): "
              + "; ".join(f"`{d['command']}`" for d in doc["references"]) + "."]
    return "\n".join(lines)


SECTIONS = (("storage", _storage), ("figures", _figures), ("timings", _timings), ("scale", _scale),
            ("fitting", _fitting), ("comparison", _comparison), ("physical", _physical))


def run(out: Path, *, quick: bool = False, progress: bool = True, hair=(), scheduler: str | None = None) -> Path:
    """Regenerate the report in ``out``; returns the path of REPORT.md. When ``out`` is the
    repository's reports/, README.md's measured blocks are rewritten from it (:mod:`fhm.study.readme`).

    ``hair``: more hair files (cyHair .hair, TressFX .tfx, USD curves) for the fitting study,
    besides the repository's TressFX ponytails. ``scheduler``: a running dask scheduler's address;
    the scale study and the fitting sweep then run there, one task per size and per hair file.
    """
    from ..errors import FhmError
    from ..io import load
    from ..model import Strands

    extra = []
    for path in hair:
        obj = load(path)  # fails early, with the file named
        if not isinstance(obj, Strands):
            raise FhmError("is not hair strands (a groom or animation): nothing to fit", file=str(path))
        extra.append(Path(path))
    EXTRA_HAIR[:] = extra
    SCHEDULER[0] = scheduler
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    parts = [
        "# fhm: reproduction of Nakajima & Saruta, \"Hair Image Generating Algorithm Using Fractional Hair Model\"",
        "",
        f"Generated by `fhm reproduce{' --quick' if quick else ''}{''.join(f' --hair {h}' for h in hair)}` on "
        f"{_dt.datetime.now(_dt.UTC):%Y-%m-%d %H:%M} UTC. Do not edit by hand.",
        "",
    ]
    for _name, section in tqdm(SECTIONS, desc="fhm reproduce", unit="section", disable=not progress):
        parts += [section(out, quick), ""]
    path = write_report(out / "REPORT.md", "\n".join(parts))
    from . import readme

    if out.resolve() == readme.REPORTS.resolve() and (readme.ROOT / "README.md").is_file():
        readme.update(readme.ROOT / "README.md", out)  # the README's numbers are this report's
    return path


def write_report(path: Path, text: str) -> Path:
    """Write the report's text atomically: a full disk keeps the old report (FileFormatError naming ``path``)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return path
