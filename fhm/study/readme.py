"""README.md's measured blocks, written from the committed report's data (reports/*.json), never by hand.

Three blocks, each between its own markers in README.md:

- ``measured``: the numbers behind the Status table (render against VTK, the binned compositor,
  one animation frame against its targets, the physical mode's masked FLIP), each with its spread;
- ``storage``: the storage table of reports/storage.json and the Fig. 1(f) arithmetic;
- ``compare``: what the comparison study found, the same sentences the report derives from
  reports/compare.json.

``fhm reproduce`` rewrites them when it writes the repository's reports/; by hand, from the
repository root::

    python -m fhm.study.readme --readme README.md

``--check`` exits 1 when README.md's blocks differ from what reports/ gives (tests/test_readme.py
runs it), so a README number never drifts from the report beside it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
REPORTS = ROOT / "reports"
BLOCKS = ("measured", "storage", "compare")
"""The generated blocks, in the order README.md has them."""


def begin(name: str) -> str:
    return f"<!-- {name}:begin (generated from reports/ by python -m fhm.study.readme --readme README.md) -->"


def end(name: str) -> str:
    return f"<!-- {name}:end -->"


def _load(reports: Path, name: str) -> dict | None:
    path = reports / name
    return json.loads(path.read_text()) if path.is_file() else None


def _case(doc: dict | None, name: str) -> dict | None:
    if doc is None:
        return None
    return next((c for c in doc["cases"] if c["name"] == name and c.get("median_s") is not None), None)


def _range(c: dict, prefix: str = "", scale: float = 1.0, digits: int = 3, unit: str = " s") -> str:
    """A case's time as "median (min a, max b, n runs)" in ``unit``: the numbers as
    :func:`benchmarks._common.seconds` formats them, scaled by ``scale`` (1e3 for ms)."""
    from benchmarks._common import seconds

    med = c[f"{prefix}median_s"]
    runs = c.get(f"{prefix}runs", c.get("runs", 1))
    scaled = {"median_s": med * scale, "min_s": c.get(f"{prefix}min_s", med) * scale,
              "max_s": c.get(f"{prefix}max_s", med) * scale, "runs": max(runs, 1)}
    parts = seconds(scaled, digits=digits).split(" / ")
    if len(parts) == 1:
        return f"{parts[0]}{unit} (one run)"
    lo, mid, hi = parts
    return f"{mid}{unit} (min {lo}, max {hi}, {runs} runs)"


def _ratio(c: dict, goal: float | None = None) -> str:
    """The ratio to one decimal, or to two where one would round it onto ``goal`` (29.97x, not "30.0x", not met)."""
    r = c["ratio"]
    digits = 2 if goal is not None and f"{r:.1f}" == f"{goal:.1f}" and r != goal else 1
    return f"{r:.{digits}f}x" + (", within the noise: the ranges overlap" if c.get("overlap") else "")


def _samples(case: dict) -> str:
    """How the VTK peer of ``case`` anti-aliases, from its label (bench render names its samples per pixel)."""
    import re

    m = re.search(r"(\d+) samples per pixel", case.get("peer", ""))
    return f"{m.group(1)} samples per pixel, its anti-aliasing" if m else "samples per pixel not recorded"


def measured(reports: Path = REPORTS) -> list[str]:
    """The ``measured`` block's lines (markers excluded)."""
    render, animate = _load(reports, "bench-render.json"), _load(reports, "bench-animate.json")
    physical = _load(reports, "physical.json")
    lines = ["Measured in the committed report ([reports/REPORT.md](reports/REPORT.md), Timings; medians of runs "
             "alternated with the peer):", ""]
    for size in (512, 1024):
        c = _case(render, f"paper-{size}/strands")
        if c is not None and "ratio" in c:
            lines.append(f"- render, the paper head's {c['hairs']:,} hairs at {size}^2, anti-aliased: fhm {_range(c)}, VTK "
                         f"({_samples(c)}) {_range(c, 'peer_')}: {_ratio(c, 30.0)} faster than VTK (the goal is 30x: "
                         f"{'met' if c['ratio'] >= 30 else 'not met'});")
    c = _case(render, "paper-512/aliased")
    if c is not None and "ratio" in c:
        lines.append(f"- the same frame at 512^2 with neither anti-aliased (fhm's aliased mode, VTK without "
                     f"multisampling): fhm {_range(c)}, VTK {_range(c, 'peer_')}: {_ratio(c)} faster than VTK;")
    c = _case(render, "binned/paper-512")
    if c is not None and "ratio" in c:
        lines.append(f"- the binned compositor on the same frame: {_range(c)} against the exact one's "
                     f"{_range(c, 'peer_')} ({c['ratio']:.2f}x), RMSE {c['rmse']:.4f} between them;")
    for name in (n for n in ("binned/10,000,000", "binned/100,000,000") if _case(render, n)):
        c = _case(render, name)
        lines.append(f"- {c['hairs']:,} hairs through the binned compositor: {_range(c)}, peak resident memory "
                     f"{c['peak_bytes'] / 2**30:.2f} GiB;")
    for c in (c for c in (animate or {}).get("cases", []) if "goal_s" in c and c.get("median_s") is not None):
        lines.append(f"- animation, {c['name']}: {_range(c, scale=1e3, digits=1, unit=' ms')} against a goal of "
                     f"{c['goal_s'] * 1e3:g} ms ({'met' if c['meets_goal'] else 'not met'});")
    if physical is not None:
        for r in (r for r in physical["rows"] if r["name"] == "physical"):
            lines.append(f"- physical shading, {r['subject']}: masked FLIP {r['flip']:.3f} against the path-traced "
                         f"reference (target {physical.get('target_flip', 0.15)}: "
                         f"{'met' if r['flip'] <= physical.get('target_flip', 0.15) else 'not met'});")
    if lines[-1].endswith(";"):
        lines[-1] = lines[-1][:-1] + "."
    return lines


def storage(reports: Path = REPORTS) -> list[str]:
    """The ``storage`` block's lines: the report's storage table and the Fig. 1(f) arithmetic."""
    from benchmarks import storage as bench

    doc = _load(reports, "storage.json")
    if doc is None:
        return ["(reports/storage.json is not there: run `fhm reproduce`.)"]
    f1 = doc["summary"]["fig1f"]
    return [bench.table(doc), "",
            f"The paper's \"about 1/99\" for Fig. 1(f) is a rounding: {f1['values_per_strand']:,} / "
            f"{f1['values_fractional']} = {f1['value_ratio']:.1f}. The paper-head files both carry the head mesh."]


def compare(reports: Path = REPORTS) -> list[str]:
    """The ``compare`` block's lines: the report's findings, derived from reports/compare.json."""
    from .reproduce import comparison_findings

    doc = _load(reports, "compare.json")
    if doc is None:
        return ["(reports/compare.json is not there: run `fhm reproduce`.)"]
    return comparison_findings(doc["inputs"], source="generated from the committed report's rows, "
                                                     "[reports/compare.json](reports/compare.json)")


def blocks(reports: Path = REPORTS) -> dict[str, str]:
    """Every block, markers included."""
    makers = {"measured": measured, "storage": storage, "compare": compare}
    return {name: "\n".join([begin(name), *makers[name](reports), end(name)]) for name in BLOCKS}


def replace(text: str, made: dict[str, str]) -> str:
    """``text`` with each marked block replaced (ValueError naming a block whose markers are missing)."""
    for name, block in made.items():
        start, stop = text.find(begin(name)), text.find(end(name))
        if start < 0 or stop < start:
            raise ValueError(f"README has no {name!r} block: add the lines {begin(name)!r} and {end(name)!r}")
        text = text[:start] + block + text[stop + len(end(name)):]
    return text


def update(readme: Path, reports: Path = REPORTS) -> bool:
    """Rewrite ``readme``'s blocks from ``reports`` (temp file + rename); True when it changed."""
    from .._files import atomic_path
    from ..errors import FhmError

    text = readme.read_text()
    new = replace(text, blocks(reports))
    if new == text:
        return False
    with atomic_path(readme, FhmError) as tmp:
        tmp.write_text(new)
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fhm.study.readme", description=__doc__.split("\n\n")[0])
    parser.add_argument("--readme", type=Path, default=ROOT / "README.md", help="the README to rewrite")
    parser.add_argument("--reports", type=Path, default=REPORTS, help="the report's directory (default: reports)")
    parser.add_argument("--check", action="store_true", help="exit 1 if the README's blocks are stale")
    args = parser.parse_args(argv)
    if args.check:
        text = args.readme.read_text()
        if replace(text, blocks(args.reports)) != text:
            sys.stderr.write(f"{args.readme}: its measured blocks are stale against {args.reports}; run python -m "
                             f"fhm.study.readme --readme {args.readme}\n")
            return 1
        return 0
    update(args.readme, args.reports)
    return 0


if __name__ == "__main__":
    sys.exit(main())
