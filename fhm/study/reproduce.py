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
             "analytic area anti-aliasing).", ""]
    for fig in tqdm(figures.FIGURES, desc="figures", unit="fig", leave=False, disable=None):
        path = figures.make(fig, fig_dir)
        lines += [f"### {fig.caption}", "", f"![{fig.name}](figures/{path.name})", "", fig.note, "",
                  f"`{fig.command}`", ""]
    return "\n".join(lines)


def _timings(out: Path, quick: bool) -> str:
    import platform

    from benchmarks import animate, generate, io, render
    from benchmarks._common import machine, write_json

    rows = ["| benchmark | case | fhm (s) | peer | peer (s) | ratio (peer / fhm) |", "|---|---|---:|---|---:|---:|"]
    docs = {}
    for name, module in (("generate", generate), ("render", render), ("animate", animate), ("io", io)):
        doc = module.run(quick=True) if quick else module.run()
        docs[name] = doc
        write_json(doc, out / f"bench-{name}.json")
        for c in doc["cases"]:
            if "ratio" in c:
                rows.append(f"| {name} | {c['name']} | {c['median_s']:.4f} | {c['peer']} | {c['peer_median_s']:.4f} | "
                            f"{c['ratio']:.2f}x |")
    info = machine()
    lines = ["## Timings", "",
             "Every time is a median over repeated runs after JIT warm-up, next to a peer measured in the same run "
             "(ratio = peer time / fhm time: above 1, fhm is faster). Data: "
             + ", ".join(f"[bench-{n}.json](bench-{n}.json)" for n in docs) + ".", "",
             *rows, "",
             "For the memory-floor rows the peer is a plain copy of an array the size of the output, the fastest "
             "anything can write it: a ratio of 0.25x means 4x the floor.", "",
             f"Machine: {info.get('processor', platform.machine())}, {info.get('cpu_count')} cores, "
             f"{info.get('memory_gib', '?')} GiB, Python {info.get('python')}, numpy {info.get('numpy')}, "
             f"numba {info.get('numba')}, usd-core {info.get('pxr')}, vtk {info.get('vtk')}.", "",
             "Commands: `fhm bench generate`, `fhm bench render`, `fhm bench animate`, `fhm bench io` "
             "(each with `--json OUT`)."]
    others = [(n, c) for n, d in docs.items() for c in d["cases"] if "ratio" not in c and c.get("median_s")]
    if others:
        lines += ["", "Measured without a peer:", ""]
        lines += [f"- {n}: {c['name']}: {c['median_s']:.4f} s" for n, c in others]
    extra = {n: d.get("warmup_s") for n, d in docs.items() if "warmup_s" in d}
    if extra:
        lines += ["", "JIT warm-up (a fresh process loading the numba cache): "
                  + ", ".join(f"{n} {v:.2f} s" for n, v in extra.items()) + "."]
    big = [c for c in docs["render"]["cases"] if c["name"] == "million/strands"]
    if big:
        c = big[0]
        lines += ["", f"A 1,000,000-hair groom renders at 512 x 512 in {c['median_s']:.2f} s, peak traced memory "
                  f"{c['peak_bytes'] / 2**20:.0f} MiB for {c['input_bytes'] / 2**20:.0f} MiB of input points."]
    return "\n".join(lines)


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
        "branches as N grows. Times are medians; the per-strand baseline is written and rendered up to the size "
        "where it still fits comfortably. Every file also holds the head mesh, which dominates the smallest "
        "grooms. Data: [scale.json](scale.json).", "",
        "![scale study](scale.png)", "",
        scale.table(doc), "",
        f"Fitted log-log slopes over N >= 10^4: expansion {sl.get('generate_s', float('nan')):.2f}, render "
        f"{sl.get('render_s', float('nan')):.2f}, groom file {sl.get('bytes_groom', float('nan')):.2f}, "
        f"per-strand file {sl.get('bytes_strands', float('nan')):.2f}. The fractional groom's size does not grow "
        f"with the number of hairs (slope ~0: {top['values_groom']:,} values at {top['hairs']:,} hairs, against "
        f"{top['values_strands']:,} as polylines); expanding and drawing hairs is linear in them.", "",
        "Command: `fhm bench scale --json scale.json`",
    ])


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
    paper_rows = []
    for d in docs:
        c = next(c for c in d["cases"] if c.get("paper_ratio"))
        g = c["geometry"]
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
        "The branches of the fractional model are rigid copies of their guide, so real hair whose strands "
        "differ in shape within a bundle is reproduced only to about a tenth of its length at the paper's "
        "ratio; hair that fhm generated itself comes back to about 0.5% (tests/test_fit.py).", "",
        "Command: `fhm fit ponytail_back.tfx -o fitted.usda --bundles 12 --json fit.json`",
    ])


SECTIONS = (("storage", _storage), ("figures", _figures), ("timings", _timings), ("scale", _scale),
            ("fitting", _fitting))


def run(out: Path, *, quick: bool = False, progress: bool = True, hair=(), scheduler: str | None = None) -> Path:
    """Regenerate the report in ``out``; returns the path of REPORT.md.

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
    return write_report(out / "REPORT.md", "\n".join(parts))


def write_report(path: Path, text: str) -> Path:
    """Write the report's text atomically: a full disk keeps the old report (FileFormatError naming ``path``)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return path
