"""USD I/O: writing and reading the fractional groom against the per-strand baseline file.

For the paper head (1722 bundles, 76,619 hairs) and each format (.usdc, .usda): time
``fhm.io.save`` and ``fhm.io.load`` of the Groom, and of its per-strand baseline (the same hairs
expanded in object space, every hair explicit) as the peer, in the same run.
``ratio`` = baseline time / groom time (> 1: the fractional file is faster). Reading a groom
and then expanding it (``load+expand``) is reported against reading the baseline, since that
is what a consumer of explicit hair would otherwise do.

Run: ``python -m benchmarks.io [--json OUT] [--quick]`` or ``fhm bench io``.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from ._common import bench_main, result, timed_case


def run(*, quick: bool = False) -> dict:
    import fhm

    runs = 3 if quick else 5
    groom = fhm.generate.paper(seed=0)
    strands = fhm.generate.expand(groom, space="object")
    cases = []
    with tempfile.TemporaryDirectory(prefix="fhm-io-") as tmp:
        for fmt in ("usdc", "usda"):
            g_path, s_path = Path(tmp) / f"groom.{fmt}", Path(tmp) / f"strands.{fmt}"
            r = 1 if fmt == "usda" and quick else runs
            cases.append(timed_case(f"write/{fmt}", lambda p=g_path: fhm.io.save(groom, p), runs=r,
                                    peer=f"write per-strand baseline .{fmt}",
                                    peer_fn=lambda p=s_path: fhm.io.save(strands, p), hairs=groom.total_hairs))
            cases.append(timed_case(f"read/{fmt}", lambda p=g_path: fhm.io.load(p), runs=r,
                                    peer=f"read per-strand baseline .{fmt}", peer_fn=lambda p=s_path: fhm.io.load(p),
                                    hairs=groom.total_hairs))
            cases.append(timed_case(f"read+expand/{fmt}", lambda p=g_path: fhm.generate.expand(fhm.io.load(p)), runs=r,
                                    peer=f"read per-strand baseline .{fmt}", peer_fn=lambda p=s_path: fhm.io.load(p),
                                    hairs=groom.total_hairs))
    return result("io", cases)


def main(argv=None) -> None:
    bench_main("io", __doc__, lambda a: run(quick=a.quick), argv=argv)

if __name__ == "__main__":
    main()
