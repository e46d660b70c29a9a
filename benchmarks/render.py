"""Render: fhm's numba renderer against VTK (PyVista, offscreen) drawing the same polylines.

Cases (after JIT warm-up, which is reported separately as ``warmup_s``):

- ``paper-512/strands``: the paper head's 76,619 explicit hairs (object-space expansion, done
  outside the timed region) drawn anti-aliased at 512 x 512, against VTK drawing the same
  polylines at the same size (render + read back the image, its cheapest complete frame);
- ``paper-512/groom``: the same frame from the Groom, branches expanded in screen space inside
  the timed region (what ``fhm render`` does), against the same VTK frame;
- ``paper-1024/strands``: 1024 x 1024, against VTK at 1024 x 1024;
- ``million/strands``: a 1,000,000-hair groom (``paper(hairs=1_000_000)``) at 512 x 512, time and
  peak memory (tracemalloc of the render call, the renderer's reusable buffers released first so
  that they count), no peer.

VTK's offscreen renderer here is Mesa llvmpipe (software rasterisation on the CPU), the same
machine resources as ours. ratio = VTK time / fhm time (> 1: fhm is faster).

Run: ``python -m benchmarks.render [--json OUT] [--quick]`` or ``fhm bench render``.
"""

from __future__ import annotations

import time
import tracemalloc

import numpy as np

from ._common import bench_main, fresh_process_seconds, result, timeit


def _vtk_frame(strands, camera, size: int):
    """A callable drawing ``strands`` with VTK (PyVista offscreen) and reading back the image."""
    import pyvista as pv
    import vtk

    vtk.vtkObject.GlobalWarningDisplayOff()  # no "bad X server connection" chatter: we render offscreen
    n = strands.n_strands
    offsets = strands.offsets
    cells = np.empty(n + strands.n_points, np.int64)
    starts = offsets[:-1] + np.arange(n)
    cells[starts] = strands.counts
    mask = np.ones(len(cells), bool)
    mask[starts] = False
    cells[mask] = np.arange(strands.n_points)
    poly = pv.PolyData(np.asarray(strands.flat_points, np.float32), lines=cells)
    plotter = pv.Plotter(off_screen=True, window_size=(size, size))
    plotter.add_mesh(poly, color=(0.05, 0.035, 0.025), line_width=1)
    plotter.set_background((0.62, 0.66, 0.72))
    plotter.camera.position = tuple(camera.eye)
    plotter.camera.focal_point = tuple(camera.target)
    plotter.camera.up = tuple(camera.true_up)
    plotter.camera.view_angle = camera.fov_y
    plotter.camera.clipping_range = (0.05, 10.0)
    state = {"k": 0}

    def frame():
        state["k"] += 1  # nudge the camera so every call really redraws
        plotter.camera.azimuth = 1e-4 * (state["k"] % 2)
        plotter.render()
        return plotter.screenshot(return_img=True)

    return frame, plotter


def run(*, quick: bool = False) -> dict:
    """Time the cases above; ``quick`` uses fewer repetitions and skips the million-hair case."""
    import fhm
    from fhm.render import Camera, render
    from fhm.render.pipeline import release_workspace

    runs = 5 if quick else 9
    groom = fhm.generate.paper(seed=0)
    strands = fhm.generate.expand(groom, space="object")
    cam = Camera.paper()
    cases = []

    warmup = fresh_process_seconds(
        "import fhm\nfrom fhm.render import Camera, render\ng = fhm.generate.fig1('f')",
        "render(g, camera=Camera.fig1(), width=32, height=32)")
    render(fhm.generate.fig1("f"), camera=Camera.fig1(), width=32, height=32, aa=False)

    for size in (512,) if quick else (512, 1024):
        # fhm first, then VTK in its own window, closed before the next fhm timing: llvmpipe's
        # worker threads keep spinning for a while after a frame and would slow whatever runs next
        ours, times = timeit(lambda s=size: render(strands, camera=cam, width=s, height=s), runs=runs, warmup=1)
        if size == 512:
            g_med, g_times = timeit(lambda: render(groom, camera=cam, width=512, height=512, space="screen"),
                                    runs=runs, warmup=1)
        vtk_frame, plotter = _vtk_frame(strands, cam, size)
        try:
            vtk_med, _ = timeit(vtk_frame, runs=max(3, runs // 2), warmup=1)
        finally:
            plotter.close()
        cases.append({"name": f"paper-{size}/strands", "median_s": ours, "runs": len(times),
                      "peer": f"VTK {size}x{size} polylines (PyVista offscreen, llvmpipe)",
                      "peer_median_s": vtk_med, "ratio": vtk_med / ours, "hairs": strands.n_strands})
        if size == 512:
            cases.append({"name": "paper-512/groom", "median_s": g_med, "runs": len(g_times),
                          "peer": "VTK 512x512 polylines of the expanded hairs", "peer_median_s": vtk_med,
                          "ratio": vtk_med / g_med, "hairs": groom.total_hairs,
                          "note": "includes screen-space branch expansion"})
        time.sleep(1.0)  # let llvmpipe's threads go idle

    if not quick:
        big = fhm.generate.paper(seed=0, hairs=1_000_000)
        big_strands = fhm.generate.expand(big, space="object")
        render(big_strands, camera=cam, width=512, height=512)
        release_workspace()  # count the renderer's reusable buffers in the peak, as a first render would
        tracemalloc.start()
        t = time.perf_counter()
        render(big_strands, camera=cam, width=512, height=512)
        elapsed = time.perf_counter() - t
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        cases.append({"name": "million/strands", "median_s": elapsed, "runs": 1, "hairs": big_strands.n_strands,
                      "peak_bytes": peak, "input_bytes": int(big_strands.flat_points.nbytes)})
    return result("render", cases, warmup_s=warmup)


def table(doc: dict) -> str:
    rows = ["| case | hairs | fhm (s) | peer | peer (s) | ratio (peer / fhm) |", "|---|---:|---:|---|---:|---:|"]
    for c in doc["cases"]:
        peer = (f"{c['peer']} | {c['peer_median_s']:.3f} | {c['ratio']:.1f}x" if "peer" in c else
                f"peak memory {c['peak_bytes'] / 2**20:.0f} MiB (input points {c['input_bytes'] / 2**20:.0f} MiB) | | ")
        rows.append(f"| {c['name']} | {c['hairs']:,} | {c['median_s']:.3f} | {peer} |")
    rows.append(f"\nJIT warm-up (first render in a fresh process, numba cache on disk): {doc['warmup_s']:.2f} s")
    return "\n".join(rows)


def main(argv=None) -> None:
    bench_main("render", __doc__, lambda a: run(quick=a.quick), table, argv)

if __name__ == "__main__":
    main()
