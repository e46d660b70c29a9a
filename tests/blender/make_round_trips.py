"""Write the two round trips through real Blender that tests/test_blender.py checks (project Python).

1. fhm -> Blender: a small paper groom (:data:`PAPER`) exported with ``--target blender``
   (``fhm_paper.blender.usdc``), imported by real Blender (``fhm_paper.blender.import.json``).
2. Blender -> fhm -> Blender: Blender's own hair export (``blender_hair.usda``, cubic catmullRom
   pinned) imported by fhm (:data:`SAMPLES` points per segment), exported again with ``--target
   blender`` (``blender_hair.fhm.blender.usdc``) and imported by real Blender
   (``blender_hair.fhm.blender.import.json``).

Usage, from the repository root: ``.venv/bin/python tests/blender/make_round_trips.py tests/data/blender``.
Blender runs in subprocesses (:mod:`run`); the .usdc files are what fhm wrote, the JSON what Blender
made of them.
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import run  # noqa: E402

import fhm  # noqa: E402
import usd_exporters  # noqa: E402

PAPER = dict(bundles=12, hairs=120, seed=0)
"""The paper groom of the fhm -> Blender round trip (fhm.generate.paper's arguments)."""

SAMPLES = 4
"""Polyline points per cubic segment when fhm imports Blender's file (keeps the file small)."""


def paper_groom():
    return fhm.generate.paper(**PAPER)


def blender_hair(data: Path):
    return fhm.io.load(data / "blender_hair.usda", samples_per_segment=SAMPLES)


def main(argv: list[str]) -> int:
    data = Path(argv[0]) if argv else HERE.parent / "data" / "blender"
    if run.blender_python() is None:
        print("no Blender (bpy) interpreter: set FHM_BLENDER_PYTHON", file=sys.stderr)
        return 1
    out = usd_exporters.export(paper_groom(), data / "fhm_paper.blender.usdc", target="blender")
    run.dump_import(out, data / "fhm_paper.blender.import.json")
    out = usd_exporters.export(blender_hair(data), data / "blender_hair.fhm.blender.usdc", target="blender")
    run.dump_import(out, data / "blender_hair.fhm.blender.import.json")
    for name in ("fhm_paper.blender", "blender_hair.fhm.blender"):
        print(f"{name}.usdc: {(data / f'{name}.usdc').stat().st_size:,} bytes; "
              f"{name}.import.json: {(data / f'{name}.import.json').stat().st_size:,} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
