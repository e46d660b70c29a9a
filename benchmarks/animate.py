"""Animation: one simulation frame of the paper head against the NumPy step, and 100 frames to USD.

What is compared, in one process:

- ``Dynamics.step`` - one frame of the guide dynamics of :mod:`fhm.animate` (1722 guides x 20
  points, all substeps: predict, restoring pull, bending, follow-the-leader, head collision,
  velocities) with the numba kernel - against the **NumPy reference** of the same step
  (:mod:`fhm.animate._reference`, whole-array NumPy over the guides), on the same state: both
  start from the paper head a few frames into the default wind, so the collision code runs.
  Goal: a frame in under 5 ms; ratio = NumPy time / kernel time.
- ``simulate(paper, frames=100)`` - the public call (validation, wind field, 99 stepped frames,
  randomness schedule, the :class:`fhm.model.Animation`), then ``fhm.io.save`` of it to a
  time-sampled .usdc, and the two together.

JIT warm-up (the first frame, which loads the cached machine code or compiles it) is timed once
and reported as its own case; all other cases are medians of repeated warm runs (other
processes may share the machine, so the medians are what to read).

Run: ``python -m benchmarks.animate [--quick] [--json OUT]`` or ``fhm bench animate``.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from ._common import bench_main, fresh_process_seconds, result, timed_case

GOAL_FRAME_S = 0.005
"""Goal: one frame of the paper head in under 5 ms."""


def run(quick: bool = False) -> dict:
    """Time the guide dynamics; returns DESIGN.md's JSON document (``benchmark`` = "animate").

    ``quick`` runs fewer repetitions (and the 100-frame cases once).
    """
    import numba

    import fhm
    from fhm.animate import DEFAULT_SUBSTEPS, prepare, simulate

    groom = fhm.generate.paper()
    b, p = groom.n_bundles, groom.points_per_guide
    cases = []

    # JIT warm-up: the first frame of a fresh process (numba's cache on disk)
    warm = fresh_process_seconds(
        "import numpy as np, fhm\nfrom fhm.animate import prepare\ng = fhm.generate.fig1('f')\n"
        "d = prepare(g)\no = np.empty(g.guides.shape, np.float32)", "d.step(o)")
    cases.append({"name": "JIT warm-up (first frame, fresh process)", "median_s": warm, "runs": 1})
    dyn = prepare(groom)
    out = np.empty((b, p, 3), np.float32)
    dyn.step(out)

    # one frame, kernel vs NumPy, from the same state (a few frames into the wind)
    for _ in range(5):
        dyn.step(out)
    ref = prepare(groom)
    ref.x[:], ref.v[:], ref.frame = dyn.x, dyn.v, dyn.frame
    out_ref = np.empty_like(out)
    runs = 7 if quick else 21
    case = timed_case(f"one frame: {b} guides x {p} points, {DEFAULT_SUBSTEPS} substeps (numba, "
                      f"{numba.get_num_threads()} threads)", lambda: dyn.step(out), runs=runs, warmup=2,
                      peer="NumPy reference step", peer_fn=lambda: ref.step(out_ref, reference=True))
    case["peer_runs"] = case["runs"]  # timed_case runs the peer as often as ours
    case["goal_s"] = GOAL_FRAME_S
    case["meets_goal"] = case["median_s"] < GOAL_FRAME_S
    case["points"] = b * p
    cases.append(case)

    # 100 frames: simulate, save to .usdc, both
    frames = 100
    heavy = 1 if quick else 3
    anim = simulate(groom, frames=frames)
    cases.append(timed_case(f"simulate({frames} frames)", lambda: simulate(groom, frames=frames), runs=heavy,
                            warmup=0, frames=frames))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "anim.usdc"
        try:
            fhm.io.save(anim, path)
        except (NotImplementedError, fhm.FhmError, TypeError) as exc:  # the Animation writer is not there yet
            cases.append({"name": f"fhm.io.save({frames}-frame Animation, .usdc)", "median_s": None, "runs": 0,
                          "skipped": f"fhm.io.save cannot write an Animation yet: {exc}"})
        else:
            case = timed_case(f"fhm.io.save({frames}-frame Animation, .usdc)", lambda: fhm.io.save(anim, path),
                              runs=heavy, warmup=0, bytes=path.stat().st_size)
            cases.append(case)

            def both():
                fhm.io.save(simulate(groom, frames=frames), path)

            cases.append(timed_case(f"simulate({frames} frames) + save .usdc", both, runs=heavy, warmup=0,
                                    frames=frames))
    return result("animate", cases, goal=f"one frame of the paper head in under {GOAL_FRAME_S * 1e3:g} ms")


def table(doc: dict) -> str:
    """A Markdown table of an animation result."""
    rows = ["| case | median (s) | runs | peer | peer median (s) | ratio (peer / ours) |",
            "|---|---:|---:|---|---:|---:|"]
    for c in doc["cases"]:
        if c.get("median_s") is None:
            rows.append(f"| {c['name']} | skipped | 0 | {c.get('skipped', '')} | | |")
            continue
        peer = c.get("peer", "")
        pm = f"{c['peer_median_s']:.4f}" if "peer_median_s" in c else ""
        ratio = f"{c['ratio']:.3g}" if "ratio" in c else ""
        rows.append(f"| {c['name']} | {c['median_s']:.4f} | {c['runs']} | {peer} | {pm} | {ratio} |")
    for c in doc["cases"]:
        if "goal_s" in c:
            rows.append("")
            rows.append(f"Goal: a frame in under {c['goal_s'] * 1e3:g} ms; measured {c['median_s'] * 1e3:.2f} ms "
                        f"({'met' if c['meets_goal'] else 'not met'}).")
    return "\n".join(rows)


def main(argv=None) -> None:
    bench_main("animate", __doc__, lambda a: run(quick=a.quick), table, argv)

if __name__ == "__main__":
    main()
