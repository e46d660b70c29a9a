"""Storage: the fractional model against the per-strand baseline (PAPER.md §2.4, Fig. 1(f)).

Values are counted from the actual data structures (``Groom.storage_values``,
``Strands.storage_values``) as the paper counts them: guide points x 3 plus the four bundle
attributes (1 + 1 + 1 + 3) for the fractional model, points x 3 for every hair of the
per-strand baseline. Bytes are the sizes of the real files written by ``fhm.io.save`` as
.usda (text) and .usdc (binary crate); files also carry what the value count leaves out
(widths, seed, bundle ids, guide flags, the head mesh when there is one).

Run: ``python -m benchmarks.storage [--json OUT] [--no-head]`` or ``fhm bench storage``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from ._common import bench_main, result

FORMATS = ("usda", "usdc")


def _file_bytes(obj, directory: Path, stem: str) -> dict[str, int]:
    import fhm.io

    sizes = {}
    for fmt in FORMATS:
        path = directory / f"{stem}.{fmt}"
        fhm.io.save(obj, path)
        sizes[fmt] = os.path.getsize(path)
    return sizes


def _pair(label: str, groom, directory: Path) -> list[dict]:
    """Cases for one groom: fractional file vs its per-strand baseline (object-space expansion)."""
    import fhm.generate

    strands = fhm.generate.expand(groom, space="object")
    cases = []
    for kind, obj in (("fractional", groom), ("per-strand", strands)):
        sizes = _file_bytes(obj, directory, f"{label}-{kind}")
        for fmt, size in sizes.items():
            cases.append({"name": f"{label}/{kind}/{fmt}", "subject": label, "model": kind, "format": fmt,
                          "values": obj.storage_values, "bytes": size,
                          "hairs": groom.total_hairs, "bundles": groom.n_bundles})
    return cases


def run(*, head: bool = True) -> dict:
    """Count values and bytes for the Fig. 1(f) bundle and (``head``) the whole paper head.

    Returns the DESIGN.md JSON document; ``summary`` holds the ratios per subject:
    ``value_ratio`` = per-strand values / fractional values, ``bytes_ratio_<fmt>`` likewise.
    """
    import fhm.generate

    subjects = [("fig1f", fhm.generate.fig1("f"))]
    if head:
        subjects.append(("paper-head", fhm.generate.paper(seed=0)))
    cases: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="fhm-storage-") as tmp:
        for label, groom in subjects:
            cases += _pair(label, groom, Path(tmp))
    summary = {}
    for label, _ in subjects:
        by = {(c["model"], c["format"]): c for c in cases if c["subject"] == label}
        frac, per = by[("fractional", "usda")], by[("per-strand", "usda")]
        summary[label] = {
            "hairs": frac["hairs"], "bundles": frac["bundles"],
            "values_per_strand": per["values"], "values_fractional": frac["values"],
            "value_ratio": per["values"] / frac["values"],
            **{f"bytes_ratio_{fmt}": by[("per-strand", fmt)]["bytes"] / by[("fractional", fmt)]["bytes"]
               for fmt in FORMATS},
        }
    return result("storage", cases, summary=summary,
                  note="values counted as the paper does (§2.4): points x 3 per explicit hair; guide points x 3 "
                       "+ count + thickness + randomness + scalp direction (3) per bundle. The paper rounds the "
                       "Fig. 1(f) ratio 6060/66 = 91.8 to 'about 1/99'.")


def table(doc: dict) -> str:
    """A Markdown table of a storage result."""
    rows = ["| subject | hairs | bundles | values per-strand | values fractional | ratio | "
            "usda per-strand / fractional (bytes) | usdc per-strand / fractional (bytes) |",
            "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for label, s in doc["summary"].items():
        by = {(c["model"], c["format"]): c["bytes"] for c in doc["cases"] if c["subject"] == label}
        cells = [f"{by[('per-strand', f)]:,} / {by[('fractional', f)]:,} ({s[f'bytes_ratio_{f}']:.1f}x)"
                 for f in FORMATS]
        rows.append(f"| {label} | {s['hairs']:,} | {s['bundles']:,} | {s['values_per_strand']:,} | "
                    f"{s['values_fractional']:,} | {s['value_ratio']:.1f}x | {cells[0]} | {cells[1]} |")
    return "\n".join(rows)


def main(argv=None) -> None:
    bench_main("storage", __doc__, lambda a: run(head=not a.no_head), table, argv,
               options=((("--no-head",), {"action": "store_true", "help": "only the Fig. 1(f) bundle"}),))

if __name__ == "__main__":
    main()
