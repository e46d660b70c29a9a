"""USD I/O: writing and reading the fractional groom against the per-strand baseline file.

For the paper head (1722 bundles, 76,619 hairs) and each format (.usdc, .usda): time
``fhm.io.save`` and ``fhm.io.load`` of the Groom, and of its per-strand baseline (the same hairs
expanded in object space, every hair explicit) as the peer, in the same run.
``ratio`` = baseline time / groom time (> 1: the fractional file is faster). Reading a groom
and then expanding it (``load+expand``) is reported against reading the baseline, since that
is what a consumer of explicit hair would otherwise do.

``import/blender`` (not in ``--quick``; skipped with a message when there is no Blender): what a
Blender user pays to get the same hair, ``bpy.ops.wm.usd_import`` of the groom exported for Blender
(``fhm export --target blender``, every hair explicit) in real Blender 5 (the ``bpy`` module in its
own interpreter, ``$FHM_BLENDER_PYTHON`` or /work/bpyenv/bin/python), against fhm reading the
groom .usdc and expanding every hair. Each round is fhm once, then one fresh Blender process that
imports the file twice into an empty scene and reports the second import's time (process start-up
and the importer's first-call set-up are not counted), so the two alternate.

Run: ``python -m benchmarks.io [--json OUT] [--quick]`` or ``fhm bench io``.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from ._common import bench_main, result, spread, timed_case, with_peer

QUICK_SKIPPED = "skipped in --quick: the per-strand baseline .usda takes seconds a call (run `fhm bench io`)"
"""Why ``quick`` times .usdc only."""


BLENDER_ENV = "FHM_BLENDER_PYTHON"
BLENDER_DEFAULT = Path("/work/bpyenv/bin/python")

_BLENDER_IMPORT = """
import json, sys, time
import bpy
path = sys.argv[-1]
seconds = []
for _ in range(2):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    t = time.perf_counter()
    done = bpy.ops.wm.usd_import(filepath=path)
    seconds.append(time.perf_counter() - t)
    if "FINISHED" not in done:
        raise SystemExit(f"usd_import returned {sorted(done)}")
curves = [o for o in bpy.data.objects if o.type == "CURVES"]
print(json.dumps({"s": seconds[-1], "curves": sum(len(o.data.curves) for o in curves)}))
"""


def blender_python() -> str | None:
    """Blender's interpreter (``$FHM_BLENDER_PYTHON``, else /work/bpyenv/bin/python), or None."""
    import os
    import shutil

    chosen = os.environ.get(BLENDER_ENV, "").strip()
    if chosen:
        return shutil.which(chosen) or chosen
    return str(BLENDER_DEFAULT) if BLENDER_DEFAULT.exists() else None


def _clean_env() -> dict:
    import os

    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["PYTHONNOUSERSITE"] = "1"
    return env


def blender_import_case(groom, tmp: Path, *, runs: int = 3) -> dict:
    """The ``import/blender`` case (module notes), or ``{"name", "skipped": why}``."""
    import json
    import subprocess

    import fhm
    import usd_exporters

    name = "import/blender"
    python = blender_python()
    if python is None:
        return {"name": name, "skipped": f"no Blender: pip install bpy==5.0.1 in its own environment and set "
                                         f"{BLENDER_ENV} to its python"}
    g_path, b_path = tmp / "groom-import.usdc", tmp / "groom-blender.usdc"
    fhm.io.save(groom, g_path)
    usd_exporters.export(groom, b_path, target="blender")
    found = {}

    def peer():
        try:
            out = subprocess.run([python, "-c", _BLENDER_IMPORT, str(b_path)], capture_output=True, text=True,
                                 timeout=600, env=_clean_env())
        except (OSError, subprocess.SubprocessError) as exc:
            raise RuntimeError(f"Blender ({python}) did not run: {exc}") from None
        if out.returncode != 0:
            raise RuntimeError(f"Blender ({python}) failed with status {out.returncode}: {out.stderr[-400:]}")
        doc = json.loads(out.stdout.strip().splitlines()[-1])
        found["curves"] = doc["curves"]
        return doc["s"]

    ours = []
    theirs = []

    def fhm_side():
        import time

        t = time.perf_counter()
        fhm.generate.expand(fhm.io.load(g_path))
        ours.append(time.perf_counter() - t)

    fhm_side()  # warm-up
    try:
        for _ in range(runs):  # A B A B: fhm, then a fresh Blender
            fhm_side()
            theirs.append(peer())
    except RuntimeError as exc:
        return {"name": name, "skipped": str(exc)}
    case = with_peer({"name": name, **spread(ours[1:]), "hairs": groom.total_hairs,
                      "note": "fhm: read the groom .usdc and expand every hair"},
                     "Blender 5 bpy.ops.wm.usd_import of the Blender export (every hair explicit)", theirs)
    case["blender_curves"] = found.get("curves")
    return case


def run(*, quick: bool = False) -> dict:
    """Time the cases above; ``quick`` runs fewer repetitions and .usdc only (the .usda cases are
    listed as skipped, with :data:`QUICK_SKIPPED`)."""
    import fhm

    runs = 3 if quick else 5
    groom = fhm.generate.paper(seed=0)
    strands = fhm.generate.expand(groom, space="object")
    cases = []
    with tempfile.TemporaryDirectory(prefix="fhm-io-") as tmp:
        for fmt in ("usdc",) if quick else ("usdc", "usda"):
            g_path, s_path = Path(tmp) / f"groom.{fmt}", Path(tmp) / f"strands.{fmt}"
            cases.append(timed_case(f"write/{fmt}", lambda p=g_path: fhm.io.save(groom, p), runs=runs,
                                    peer=f"write per-strand baseline .{fmt}",
                                    peer_fn=lambda p=s_path: fhm.io.save(strands, p), hairs=groom.total_hairs))
            cases.append(timed_case(f"read/{fmt}", lambda p=g_path: fhm.io.load(p), runs=runs,
                                    peer=f"read per-strand baseline .{fmt}", peer_fn=lambda p=s_path: fhm.io.load(p),
                                    hairs=groom.total_hairs))
            cases.append(timed_case(f"read+expand/{fmt}", lambda p=g_path: fhm.generate.expand(fhm.io.load(p)), runs=runs,
                                    peer=f"read per-strand baseline .{fmt}", peer_fn=lambda p=s_path: fhm.io.load(p),
                                    hairs=groom.total_hairs))
        if not quick:
            cases.append(blender_import_case(groom, Path(tmp)))
    if quick:
        cases += [{"name": f"{op}/usda", "median_s": None, "runs": 0, "skipped": QUICK_SKIPPED}
                  for op in ("write", "read", "read+expand")]
        cases.append({"name": "import/blender", "median_s": None, "runs": 0,
                      "skipped": "skipped in --quick: each round starts Blender (run `fhm bench io`)"})
    return result("io", cases)


def main(argv=None) -> None:
    bench_main("io", __doc__, lambda a: run(quick=a.quick), argv=argv)

if __name__ == "__main__":
    main()
