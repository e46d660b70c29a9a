"""Animation: one simulation frame (ellipsoid head, 50k-triangle mesh head) against the NumPy step, and 100
frames to USD.

What is compared, in one process:

- ``Dynamics.step`` - one frame of the guide dynamics of :mod:`fhm.animate` (1722 guides x 20
  points, all substeps: volume term, predict, restoring pull, bending, follow-the-leader, head
  collision, velocities) with the numba kernel - against the **NumPy reference** of the same step
  (:mod:`fhm.animate._reference`, whole-array NumPy over the guides), on the same state: both
  start from the paper head a few frames into the default wind, so the collision code runs.
  Two heads: the paper's analytic ellipsoid (goal: under 5 ms), and a **mesh head of 50,240
  triangles** - ``Head.ellipsoid`` of the paper's radii at 158 rings x 160 segments, given *without*
  its ellipsoid attributes, so the collision goes through its signed distance field (goal: under
  10 ms). The field is built once, in ``prepare``; its build time is its own case, not part of the
  frame. Ours and the peer are timed **alternately** (ours, peer, ours, peer, ...) so that noise
  from other processes hits both; every case reports min / median / max and the runs.
- ``simulate(paper, frames=100)`` - the public call (validation, wind field, 99 stepped frames,
  randomness schedule, the :class:`fhm.model.Animation`), then ``fhm.io.save`` of it to a
  time-sampled .usdc, and the two together.

JIT warm-up (the first frame, which loads the cached machine code or compiles it) is timed once
and reported as its own case.

Run: ``python -m benchmarks.animate [--quick] [--json OUT]`` or ``fhm bench animate``.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from ._common import bench_main, fresh_process_seconds, generic_table, result, spread, timed_case, timeit

GOAL_FRAME_S = 0.005
"""Goal: one frame of the paper head in under 5 ms."""

GOAL_MESH_FRAME_S = 0.010
"""Goal: one frame with a 50k-triangle mesh head in under 10 ms."""

MESH_RINGS, MESH_SEGMENTS = 158, 160
"""The mesh head's UV sphere: (158 - 2) x 160 x 2 + 2 x 160 = 50,240 triangles."""


def _case(name: str, times: list[float], **extra) -> dict:
    return {"name": name, **spread(times), **extra}


QUICK_PEER_SKIPPED = "skipped in --quick: the NumPy reference step with the mesh head takes about 5 s a call"


def _frame_case(name: str, groom, *, runs: int, goal: float, peer: bool = True, **kw) -> tuple[dict, object]:
    """One frame of ``groom`` a few frames into the default wind: the kernel against the NumPy step
    (``peer=False``: the kernel alone, the peer listed as skipped)."""
    from fhm.animate import prepare

    dyn = prepare(groom, **kw)
    out = np.empty(groom.guides.shape, np.float32)
    for _ in range(6):
        dyn.step(out)
    if peer:
        ref = prepare(groom, **kw)  # the same field when kw gives it
        ref.x[:], ref.v[:], ref.frame = dyn.x, dyn.v, dyn.frame
        out_ref = np.empty_like(out)
        case = timed_case(name, lambda: dyn.step(out), runs=runs, peer="NumPy reference step",
                          peer_fn=lambda: ref.step(out_ref, reference=True))
    else:
        _, ours = timeit(lambda: dyn.step(out), runs=runs)
        case = _case(name, ours, peer_skipped=QUICK_PEER_SKIPPED)
    case.update(goal_s=goal, meets_goal=case["median_s"] < goal, points=int(groom.guides.shape[0] * groom.guides.shape[1]))
    return case, dyn


def run(quick: bool = False) -> dict:
    """Time the guide dynamics; returns DESIGN.md's JSON document (``benchmark`` = "animate").

    ``quick`` runs 3 alternated frames instead of 21, the mesh head's frame without its NumPy peer
    (:data:`QUICK_PEER_SKIPPED`), and 25-frame simulate/save cases, once, instead of 100 frames.
    """
    import numba

    import fhm
    from fhm.animate import DEFAULT_SUBSTEPS, simulate
    from fhm.generate import signed_distance_field

    groom = fhm.generate.paper()
    b, p = groom.n_bundles, groom.points_per_guide
    cases = []

    # JIT warm-up: the first frame of a fresh process (numba's cache on disk)
    warm = [fresh_process_seconds(
        "import numpy as np, fhm\nfrom fhm.animate import prepare\ng = fhm.generate.fig1('f')\n"
        "d = prepare(g)\no = np.empty(g.guides.shape, np.float32)", "d.step(o)") for _ in range(1 if quick else 3)]
    cases.append(_case("JIT warm-up (first frame, fresh process)", warm))

    # one frame, kernel vs NumPy, from the same state (a few frames into the wind), ellipsoid then mesh head
    runs = 3 if quick else 21
    threads = numba.get_num_threads()
    case, _ = _frame_case(f"one frame: {b} guides x {p} points, {DEFAULT_SUBSTEPS} substeps, ellipsoid head (numba, "
                          f"{threads} threads)", groom, runs=runs, goal=GOAL_FRAME_S)
    cases.append(case)
    ell = fhm.model.Head.ellipsoid(groom.head.ellipsoid_radii, groom.head.ellipsoid_center, rings=MESH_RINGS,
                                   segments=MESH_SEGMENTS)
    mesh = fhm.model.Head(ell.vertices, ell.faces)  # no ellipsoid attributes: the distance-field path
    tri = len(mesh.faces)
    build = []
    for _ in range(1 if quick else 3):
        t0 = time.perf_counter()
        sdf = signed_distance_field(mesh)
        build.append(time.perf_counter() - t0)
    cases.append(_case(f"signed distance field of the {tri:,}-triangle mesh head ({' x '.join(map(str, sdf.shape))}, "
                       "built once per simulation, not in the frame)", build, triangles=tri))
    case, dyn = _frame_case(f"one frame: {b} guides x {p} points, {DEFAULT_SUBSTEPS} substeps, {tri:,}-triangle mesh "
                            f"head (numba, {threads} threads)", groom.with_(head=mesh), runs=runs,
                            goal=GOAL_MESH_FRAME_S, peer=not quick, sdf=sdf)
    case["triangles"] = tri
    cases.append(case)

    # 100 frames: simulate, save to .usdc, both
    frames = 25 if quick else 100
    heavy = 1 if quick else 3
    anim = simulate(groom, frames=frames)
    _, t = timeit(lambda: simulate(groom, frames=frames), runs=heavy, warmup=0)
    cases.append(_case(f"simulate({frames} frames)", t, frames=frames))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "anim.usdc"
        try:
            fhm.io.save(anim, path)
        except (NotImplementedError, fhm.FhmError, TypeError) as exc:  # the Animation writer is not there yet
            cases.append({"name": f"fhm.io.save({frames}-frame Animation, .usdc)", "median_s": None, "runs": 0,
                          "skipped": f"fhm.io.save cannot write an Animation yet: {exc}"})
        else:
            _, t = timeit(lambda: fhm.io.save(anim, path), runs=heavy, warmup=0)
            cases.append(_case(f"fhm.io.save({frames}-frame Animation, .usdc)", t, bytes=path.stat().st_size))

            def both():
                fhm.io.save(simulate(groom, frames=frames), path)

            _, t = timeit(both, runs=heavy, warmup=0)
            cases.append(_case(f"simulate({frames} frames) + save .usdc", t, frames=frames))
    return result("animate", cases, goal=f"one frame of the paper head in under {GOAL_FRAME_S * 1e3:g} ms, with a "
                  f"50k-triangle mesh head in under {GOAL_MESH_FRAME_S * 1e3:g} ms")


def table(doc: dict) -> str:
    """A Markdown table of an animation result (min / median / max of every case, alternating with the peer)."""
    rows = [generic_table(doc)]
    for c in doc["cases"]:
        if "goal_s" in c:
            rows.append("")
            rows.append(f"Goal ({c['name']}): under {c['goal_s'] * 1e3:g} ms; measured {c['median_s'] * 1e3:.2f} ms "
                        f"median, {c['min_s'] * 1e3:.2f} min, {c['max_s'] * 1e3:.2f} max "
                        f"({'met' if c['meets_goal'] else 'not met'}).")
    return "\n".join(rows)


def main(argv=None) -> None:
    bench_main("animate", __doc__, lambda a: run(quick=a.quick), table, argv)

if __name__ == "__main__":
    main()
