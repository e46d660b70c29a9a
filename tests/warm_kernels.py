"""Compile fhm's numba kernels into their on-disk cache, in a process of its own (tests/conftest.py starts it).

A fresh clone has no compiled kernels: the first test to call each one compiles it (several minutes in
all, on one core of a machine that has two). This script compiles the kernels the suite needs later
first - rendering (paper, binned, physical, mesh heads), fitting, mesh distance fields - while the test
process works through the early files (animation compiles its own kernels there), so that the tests
load them from the cache instead. It only fills numba's cache: every kernel it compiles is the one the
tests would have compiled, the results are not used, and the suite's outcome does not depend on it
(FHM_NO_WARM=1 skips it). Run alone: ``python tests/warm_kernels.py``.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    import fhm
    from fhm.camera import Camera
    from fhm.render import render

    fig1 = fhm.generate.fig1("f")
    paper = fhm.generate.paper(seed=0, hairs=3000)
    strands = fhm.generate.expand(paper)
    steps = [
        lambda: render(fig1, Camera.fig1(64, 64)),
        lambda: render(fig1, Camera.fig1(64, 64), aa=False),
        lambda: render(paper, Camera.paper(64, 64)),
        lambda: render(paper, Camera.paper(64, 64), space="object"),
        lambda: render(strands, Camera.paper(64, 64)),
        lambda: render(fig1, Camera.fig1(64, 64), shading="diagram"),
        lambda: render(paper, Camera.paper(64, 64), composite="binned"),
        lambda: render(paper, Camera.paper(64, 64), composite="binned", aa=False),
        lambda: render(paper, Camera.paper(64, 64), shading="physical", space="object"),
        lambda: render(paper, Camera.paper(64, 64), shading="physical", composite="binned"),
        lambda: fhm.fit.fit(strands, 10),
    ]
    head_path = ROOT / "tests" / "data" / "heads" / "head.ply"
    if head_path.is_file():
        def mesh():
            head = fhm.model.load_head(head_path)
            sdf = fhm.generate.signed_distance_field(head)
            groom = fhm.generate.mesh_groom(head, seed=1, bundles=20, hairs=100, sdf=sdf)
            render(groom, Camera.paper(64, 64))
            render(groom, Camera.paper(64, 64), shading="physical", space="object")
        steps.append(mesh)
    for step in steps:
        try:
            step()
        except Exception:  # a kernel that fails here is the tests' to report
            continue
    return 0


if __name__ == "__main__":
    sys.exit(main())
