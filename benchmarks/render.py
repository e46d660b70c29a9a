"""Render: fhm's numba renderer against VTK (PyVista, offscreen) drawing the same polylines.

Cases (after JIT warm-up):

- ``jit_warmup (first frame, fresh process)``: the first render of the Fig. 1 (f) bundle at 32 x 32 in
  a fresh process (numba loads its cached machine code) against VTK's first frame of the same
  polylines in a fresh process (plotter, OpenGL context and shaders: VTK's start-up);

- ``paper-512/strands``: the paper head's 76,619 explicit hairs (object-space expansion, done
  outside the timed region) drawn anti-aliased at 512 x 512, against VTK drawing the same
  polylines at the same size (render + read back the image, its cheapest complete frame), anti-aliased
  the way VTK does it: multisampling, PyVista's default of 8 samples per pixel asked for explicitly here
  (llvmpipe gives at most 4: the label names the samples the render window really had);
- ``paper-512/aliased``: the like-for-like frame without anti-aliasing, fhm's aliased mode (``aa=False``:
  1-pixel z-buffered lines) against VTK's 1-pixel lines with multisampling off;
- ``paper-512/groom``: the same frame from the Groom, branches expanded in screen space inside
  the timed region (what ``fhm render`` does), against the same VTK frame;
- ``paper-1024/strands``: 1024 x 1024, against VTK at 1024 x 1024;
- ``million/strands``: a 1,000,000-hair groom (``paper(hairs=1_000_000)``) at 512 x 512, time and
  peak memory (tracemalloc of the render call, the renderer's reusable buffers released first so
  that they count), against VTK drawing the same polylines (fewer times: tens of seconds a frame);
- ``physical-vs-mitsuba``: the physical shading (``--shading physical``, object-space branches) of
  the paper head at 256 x 256 against the path tracer it approximates, Mitsuba 3 (``scalar_rgb``,
  optional: skipped with a message when it is not installed), each scored by masked HDR FLIP
  against the stored converged reference (``reports/physical/reference.exr``, 1024 samples per
  pixel; skipped when it is not there). Mitsuba renders at 1, 2, 4, ... samples per pixel (seed 1,
  not the reference's) until its FLIP is at most the physical mode's; then that setting and the
  physical mode are timed alternately (A B A B), each call whole (Mitsuba: scene, acceleration
  structure and render). ratio = Mitsuba's time at equal FLIP / the physical mode's (issue 18's
  target: 20x); ``ratio_render_only`` leaves Mitsuba's scene building out (what a still frame
  rendered again would cost; hair that moves needs a new scene every frame).

- ``physical-vs-mitsuba-1spp``: the same physical frame against Mitsuba 3 at one sample per pixel,
  its cheapest (noisy) image: the path tracer a user would pick instead, at its fastest;

- ``binned/paper-512``: the streaming compositor (``--composite binned``, issue 21) against the
  exact one on the paper frame from the Groom, alternated (A B A B), with the RMSE between them;
- ``binned/N``: ``paper(hairs=N)`` at 512 x 512 through each compositor in a fresh process (after a
  small warm-up render, one render timed, peak resident memory VmHWM of the whole process), the
  binned compositor against the exact one, the processes alternated, two each: N = 10^6, 10^7 (the
  exact compositor where its peak, estimated from 10^6, fits in the free memory: about 10 GB at
  10^7) and 10^8 (binned only: the exact compositor's estimate exceeds the machine; 10^8 raises
  ``fhm.model.limits`` by assignment, as that module says to); ``drawn_hairs`` is what the binned
  compositor's simplification draws of them; not in ``--quick``.

Every case with a peer times ours and the peer alternately (A B A B), after warm-up, and records
min / median / max and runs of each, and whether the two ranges overlap (``overlap``: then the
ratio is within the machine's noise). VTK's offscreen renderer here is Mesa llvmpipe (software rasterisation on the CPU), the same
machine resources as ours. ratio = VTK time / fhm time (> 1: fhm is faster).

Run: ``python -m benchmarks.render [--json OUT] [--quick]`` or ``fhm bench render``.
"""

from __future__ import annotations

import time
import tracemalloc
from pathlib import Path

import numpy as np

from ._common import (
    alternated,
    alternated_values,
    bench_main,
    fresh_process_seconds,
    memory_available,
    ratio_text,
    result,
    seconds,
    spread,
    with_peer,
)

VTK_SAMPLES = 8
"""Samples per pixel asked of VTK's anti-aliased frame (multisampling): PyVista's default, set explicitly so
that the peer does not change with PyVista's theme. The driver may give fewer (llvmpipe: 4);
:func:`_vtk_samples` reads what it gave."""


def _vtk_samples(plotter) -> int:
    """Samples per pixel of the plotter's render window, once it has drawn a frame (what the driver gave)."""
    return int(plotter.render_window.GetMultiSamples())


def _vtk_frame(strands, camera, size: int, samples: int = VTK_SAMPLES):
    """A callable drawing ``strands`` with VTK (PyVista offscreen, ``samples`` per pixel: 0 for aliased
    lines) and reading back the image."""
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
    plotter.render_window.SetMultiSamples(samples)  # before the first frame, which allocates the buffers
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


REFERENCE = Path(__file__).resolve().parents[1] / "reports" / "physical" / "reference.exr"
"""The converged path-traced reference of the physical case (``fhm reproduce`` reads the same file)."""

LADDER = (1, 2, 4, 8, 16, 32, 64, 128)
"""Mitsuba's samples per pixel tried in the physical case, fewest first."""


def physical_vs_mitsuba(*, runs: int = 3, reference=None) -> dict:
    """The ``physical-vs-mitsuba`` case (module notes), or ``{"name", "skipped": why}``."""
    import statistics

    import fhm
    from fhm.render import Camera, PhysicalShading, render
    from fhm.render.image import read_image
    from fhm.render.metrics import compare

    name = "physical-vs-mitsuba"
    reference = Path(reference) if reference is not None else REFERENCE
    try:
        from fhm.render.mitsuba import _mitsuba, render_mitsuba

        _mitsuba()
    except Exception as exc:  # optional peer: say why it is missing
        return {"name": name, "skipped": f"Mitsuba 3 is not available ({exc}): pip install -e '.[reference]'"}
    if not reference.is_file():
        return {"name": name, "skipped": f"the reference {reference} is not there: make it with fhm render paper.usdc "
                                         "-o reference.exr --renderer mitsuba --spp 1024 --size 256"}
    ref = read_image(reference)
    size = ref.shape[0]
    groom = fhm.generate.paper(seed=0)
    cam = Camera.paper(size, size)
    shading = PhysicalShading()

    def ours():
        return render(groom, camera=cam, shading=shading, space="object")

    def score(img):
        return compare(img, ref, background=shading.background)["flip"]

    img = ours()  # warm-up (JIT, tables) and the score
    flip = score(img)
    ladder = []
    for spp in LADDER:
        t = time.perf_counter()
        peer_img = render_mitsuba(groom, camera=cam, shading=shading, spp=spp, seed=1)
        ladder.append({"spp": spp, "flip": score(peer_img), "seconds": time.perf_counter() - t})
        if ladder[-1]["flip"] <= flip:
            break
    equal = ladder[-1]
    case = {"name": name, "hairs": groom.total_hairs, "size": size, "flip": flip, "ladder": ladder,
            "reference": str(reference), "target_ratio": 20.0}
    if equal["flip"] > flip:
        return {**case, "skipped": f"Mitsuba did not reach the physical mode's FLIP {flip:.3f} within "
                                   f"{LADDER[-1]} samples per pixel"}
    renders: list[float] = []

    def peer():
        parts = {}
        render_mitsuba(groom, camera=cam, shading=shading, spp=equal["spp"], seed=1, timings=parts)
        renders.append(parts["render"])

    times = alternated({"ours": ours, "peer": peer}, runs=runs, warmup=0)  # both warm: the ladder ran them
    out = with_peer({**case, **spread(times["ours"])}, f"Mitsuba 3 path tracer, {equal['spp']} spp (the fewest "
                    "with masked FLIP <= fhm's)", times["peer"])
    render_med = statistics.median(renders)
    return {**out, "peer_flip": equal["flip"], "peer_spp": equal["spp"], "peer_render_median_s": render_med,
            "ratio_render_only": render_med / out["median_s"]}


def mitsuba_1spp(*, runs: int = 3, size: int = 256) -> dict:
    """The ``physical-vs-mitsuba-1spp`` case: the physical mode against Mitsuba 3 at one sample per
    pixel (its cheapest image, noisy), the same hair, camera and lights, alternated A B A B; each
    Mitsuba call whole (scene, acceleration structure, render), or ``{"name", "skipped": why}``."""
    import fhm
    from fhm.render import Camera, PhysicalShading, render

    name = "physical-vs-mitsuba-1spp"
    try:
        from fhm.render.mitsuba import _mitsuba, render_mitsuba

        _mitsuba()
    except Exception as exc:  # optional peer: say why it is missing
        return {"name": name, "skipped": f"Mitsuba 3 is not available ({exc}): pip install -e '.[reference]'"}
    groom = fhm.generate.paper(seed=0)
    cam = Camera.paper(size, size)
    shading = PhysicalShading()
    times = alternated({"ours": lambda: render(groom, camera=cam, shading=shading, space="object"),
                        "peer": lambda: render_mitsuba(groom, camera=cam, shading=shading, spp=1, seed=1)},
                       runs=runs, warmup=1)
    return with_peer({"name": name, "hairs": groom.total_hairs, "size": size, **spread(times["ours"])},
                     f"Mitsuba 3 path tracer, 1 spp, {size}x{size}", times["peer"])


ROOT = Path(__file__).resolve().parents[1]

_WARM_SETUP = ("import fhm\nfrom fhm.render import Camera, render\ng = fhm.generate.fig1('f')")
_VTK_WARM_SETUP = (f"import sys\nsys.path.insert(0, {str(ROOT)!r})\nimport fhm\nfrom fhm.render import Camera\n"
                   "from benchmarks.render import _vtk_frame\ns = fhm.generate.expand(fhm.generate.fig1('f'))")


def warmup_case(*, runs: int) -> dict:
    """``jit_warmup``: fhm's first frame in a fresh process (numba loads its cache; the Fig. 1 (f) bundle,
    32 x 32) against VTK's first frame of the same polylines in a fresh process (plotter, OpenGL context,
    shaders: VTK's own start-up), the processes alternated (A B A B)."""
    v = alternated_values({
        "ours": lambda: fresh_process_seconds(_WARM_SETUP, "render(g, camera=Camera.fig1(), width=32, height=32)"),
        "peer": lambda: fresh_process_seconds(_VTK_WARM_SETUP, "frame, plotter = _vtk_frame(s, Camera.fig1(), 32)\n"
                                                               "frame()\nplotter.close()")}, runs=runs)
    return with_peer({"name": "jit_warmup (first frame, fresh process)", **spread(v["ours"]), "hairs": 101},
                     "VTK's first frame of the same polylines, fresh process (PyVista offscreen, llvmpipe)", v["peer"])


def aliased_case(strands, cam, *, runs: int, vtk_runs: int, quick: bool, size: int = 512) -> dict:
    """The ``paper-512/aliased`` case (module notes; ``paper-<size>/aliased``): fhm's aliased frame against
    VTK's without multisampling, alternated back to back."""
    from fhm.render import render

    vtk_frame, plotter = _vtk_frame(strands, cam, size, samples=0)
    try:
        times = alternated({"ours": lambda: render(strands, camera=cam, width=size, height=size, aa=False),
                            "peer": vtk_frame}, runs={"ours": runs, "peer": vtk_runs},
                           warmup={"ours": 1, "peer": 0 if quick else 1})
        samples = _vtk_samples(plotter)
    finally:
        plotter.close()
    return {**with_peer({"name": f"paper-{size}/aliased", **spread(times["ours"]), "hairs": strands.n_strands},
                        f"VTK {size}x{size} polylines, no multisampling ({samples} samples per pixel; PyVista "
                        "offscreen, llvmpipe)", times["peer"]),
            "note": "both aliased: fhm aa=False, VTK 1 sample per pixel"}


def million_case(hairs: int = 1_000_000, *, runs: int = 3, vtk_runs: int = 2, size: int = 512) -> dict:
    """``million/strands``: ``paper(hairs=...)`` expanded before the timing, rendered at ``size``^2, against
    VTK drawing the same polylines, alternated (VTK fewer times, not warmed: a minute or more a frame at 10^6);
    peak traced memory of one render (the renderer's reusable buffers released first, so that they count)."""
    import fhm
    from fhm.render import Camera, render
    from fhm.render.pipeline import release_workspace

    big = fhm.generate.paper(seed=0, hairs=hairs)
    strands = fhm.generate.expand(big, space="object")
    del big
    cam = Camera.paper()
    render(strands, camera=cam, width=size, height=size)
    release_workspace()  # count the renderer's reusable buffers in the peak, as a first render would
    tracemalloc.start()
    render(strands, camera=cam, width=size, height=size)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    vtk_frame, plotter = _vtk_frame(strands, cam, size)
    try:
        times = alternated({"ours": lambda: render(strands, camera=cam, width=size, height=size), "peer": vtk_frame},
                           runs={"ours": runs, "peer": vtk_runs}, warmup=0)  # back to back (see run()); VTK's first
        # frame at 10^6 hairs is not slower than its next (122 s, then 190 s on a loaded machine): no warm-up
        samples = _vtk_samples(plotter)
    finally:
        plotter.close()
    return with_peer({"name": "million/strands", **spread(times["ours"]), "hairs": strands.n_strands,
                      "peak_bytes": peak, "input_bytes": int(strands.flat_points.nbytes)},
                     f"VTK {size}x{size} polylines, {samples} samples per pixel (PyVista offscreen, llvmpipe)",
                     times["peer"])


_SCALE = """
import json, sys, time, fhm
hairs, mode = int(sys.argv[1]), sys.argv[2]
fhm.model.limits.MAX_HAIRS = max(fhm.model.limits.MAX_HAIRS, hairs + 1722)  # as the limits module says: by
fhm.model.limits.MAX_POINTS = max(fhm.model.limits.MAX_POINTS, 20 * (hairs + 1722))  # assignment, for 10^8
g = fhm.generate.paper(seed=0, hairs=hairs)
cam = fhm.camera.Camera.paper()
fhm.render.render(fhm.generate.paper(seed=0, hairs=20_000), cam, composite=mode)  # JIT out of the timing
t = time.perf_counter()
fhm.render.render(g, cam, composite=mode)
s = time.perf_counter() - t
hwm = next(int(x.split()[1]) for x in open("/proc/self/status") if x.startswith("VmHWM:"))
kept = fhm.render.binned.simplification(g)[0] if mode == "binned" else g.branch_count
print(json.dumps({"s": s, "peak_bytes": hwm * 1024, "drawn": int(kept.sum()) + g.n_bundles}))
"""


SCALE_SIZES = (1_000_000, 10_000_000, 100_000_000)
"""Hair counts of the streaming compositor's rows (``binned/N``), each against the exact compositor where it fits."""

EXACT_HEADROOM = 1.3
"""The exact compositor runs at N hairs when MemAvailable is this many times its estimated peak (its peak at
the smallest size, scaled linearly in N)."""


def _scale_run(hairs: int, mode: str) -> dict:
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _SCALE, str(hairs), mode], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def scale_cases(sizes=SCALE_SIZES, *, runs: int = 2) -> list[dict]:
    """``binned/N`` for each of ``sizes``: each render in a fresh process (module notes), the binned compositor
    against the exact one, the processes alternated (A B A B), ``runs`` each; the exact one only where its
    estimated peak memory fits in what the machine has free (``EXACT_HEADROOM``), else the binned row says
    why it has no peer. The exact runs are also their own rows (``exact/N``, ``peer_of``), for the scale
    study's table of times and peak memories."""
    cases: list[dict] = []
    per_hair = None  # the exact compositor's peak bytes per hair, from the first size
    for hairs in sizes:
        docs: dict[str, list[dict]] = {"binned": [], "exact": []}

        def one(mode, hairs=hairs, docs=docs):
            docs[mode].append(_scale_run(hairs, mode))
            return docs[mode][-1]["s"]

        fns = {"binned": lambda: one("binned")}
        avail = memory_available()
        need = None if per_hair is None else per_hair * hairs
        if need is None or (avail is not None and avail >= EXACT_HEADROOM * need):
            fns["exact"] = lambda: one("exact")
        t = alternated_values(fns, runs=runs)
        b = docs["binned"]
        case = {"name": f"binned/{hairs:,}", "hairs": hairs, **spread(t["binned"]),
                "peak_bytes": max(d["peak_bytes"] for d in b), "input_bytes": hairs * 20 * 12,
                "drawn_hairs": b[-1]["drawn"]}
        if docs["exact"]:
            e = docs["exact"]
            peak = max(d["peak_bytes"] for d in e)
            per_hair = per_hair or peak / hairs
            cases.append(with_peer(case, "the exact compositor, same groom, fresh process", t["exact"]))
            cases.append({"name": f"exact/{hairs:,}", "hairs": hairs, **spread(t["exact"]), "peak_bytes": peak,
                          "input_bytes": hairs * 20 * 12, "drawn_hairs": hairs, "peer_of": case["name"]})
        else:
            total = _total_memory() or 0
            why = (f"the exact compositor would need about {need / 2**30:.0f} GiB here ({per_hair * 1e6 / 2**30:.2f} "
                   f"GiB per 10^6 hairs, measured at {sizes[0]:,} hairs)")
            why += (f", more than this machine's {total / 2**30:.0f} GiB" if need > total else
                    f", and the machine had {(avail or 0) / 2**30:.0f} GiB free")
            why += (f"; VTK would need {hairs * 20 * 12 / 2**30:.0f} GiB for the explicit points alone, before its "
                    "cell arrays and render copies")
            if need > total:
                case["no_peer"] = "no peer: " + why
            else:
                case["peer_skipped"] = why
            cases.append(case)
    return cases


def _total_memory() -> int | None:
    try:
        with open("/proc/meminfo") as fh:
            return int(fh.readline().split()[1]) * 1024
    except OSError:
        return None


def binned_cases(*, runs: int, scale: bool) -> list[dict]:
    """The binned compositor against the exact one (module notes)."""
    import fhm
    from fhm.render import Camera, render

    groom = fhm.generate.paper(seed=0)
    cam = Camera.paper()
    calls = {"binned": lambda: render(groom, camera=cam, composite="binned"),
             "exact": lambda: render(groom, camera=cam, composite="exact")}
    images = {k: f() for k, f in calls.items()}  # warm-up, and the images compared
    times = alternated(calls, runs=runs, warmup=0)
    rmse = float(np.sqrt(((images["binned"][..., :3] - images["exact"][..., :3]) ** 2).mean()))
    cases = [{**with_peer({"name": "binned/paper-512", "hairs": groom.total_hairs, **spread(times["binned"])},
                          "the exact compositor, same frame", times["exact"]), "rmse": rmse}]
    if scale:
        cases += scale_cases()
    else:
        cases.append({"name": "binned/10^6-10^8", "skipped": "skipped in --quick: fresh processes rendering 10^6 to "
                      "10^8 hairs take minutes (run `fhm bench render`)"})
    return cases


def run(*, quick: bool = False, reference=None) -> dict:
    """Time the cases above; ``quick`` uses fewer repetitions (one VTK frame, not warmed: its first frame is
    not slower), skips the million-hair case and the Mitsuba comparison;
    ``reference`` is the physical case's converged reference (default :data:`REFERENCE`)."""
    import fhm
    from fhm.render import Camera, render

    runs = 3 if quick else 9
    groom = fhm.generate.paper(seed=0)
    strands = fhm.generate.expand(groom, space="object")
    cam = Camera.paper()
    cases = []

    warm = warmup_case(runs=1 if quick else 3)
    cases.append(warm)
    render(fhm.generate.fig1("f"), camera=Camera.fig1(), width=32, height=32, aa=False)

    for size in (512,) if quick else (512, 1024):
        # alternated A B A B, back to back. No pause after VTK's frames: llvmpipe's threads use no CPU
        # after a frame (0.000 s of the process's CPU time in the 0.5 s after each of 3 frames), and
        # a pause slowed only the call after it - a short one the most: on this machine, calls in
        # random order 8 times each, fhm's frame had a median of 108 ms after a 0.5 s pause against
        # 80 ms right after a VTK frame and 81 ms right after its own; VTK's 1.63 s after a pause
        # against 1.64 s right after fhm's frame. A pause after VTK alone had put every fhm frame,
        # and no VTK frame, after one
        vtk_frame, plotter = _vtk_frame(strands, cam, size)
        fns = {"strands": lambda s=size: render(strands, camera=cam, width=s, height=s)}
        if size == 512:
            fns["groom"] = lambda: render(groom, camera=cam, width=512, height=512, space="screen")
        fns["vtk"] = vtk_frame
        vtk_runs = 1 if quick else max(3, runs // 2)
        try:
            times = alternated(fns, runs={"strands": runs, "groom": runs, "vtk": vtk_runs},
                               warmup={"strands": 1, "groom": 1, "vtk": 0 if quick else 1})
            samples = _vtk_samples(plotter)
        finally:
            plotter.close()
        cases.append(with_peer({"name": f"paper-{size}/strands", **spread(times["strands"]),
                                "hairs": strands.n_strands},
                               f"VTK {size}x{size} polylines, {samples} samples per pixel (PyVista offscreen, "
                               "llvmpipe)", times["vtk"]))
        if size == 512:
            cases.append({**with_peer({"name": "paper-512/groom", **spread(times["groom"]), "hairs": groom.total_hairs},
                                      "VTK 512x512 polylines of the expanded hairs", times["vtk"]),
                          "note": "includes screen-space branch expansion"})
            cases.append(aliased_case(strands, cam, runs=runs, vtk_runs=vtk_runs, quick=quick))

    if quick:
        cases.append({"name": "million/strands", "skipped": "skipped in --quick: 10^6 explicit hairs, and VTK takes "
                      "tens of seconds a frame of them (run `fhm bench render`)"})
    else:
        cases.append(million_case())
    cases += binned_cases(runs=3 if quick else 7, scale=not quick)
    if quick:
        cases.append({"name": "physical-vs-mitsuba", "skipped": "skipped in --quick: Mitsuba's samples-per-pixel "
                      "ladder and alternated runs take a minute or more (run `fhm bench render`)"})
        cases.append({"name": "physical-vs-mitsuba-1spp", "skipped": "skipped in --quick: Mitsuba's scene and "
                      "acceleration structure take seconds a call (run `fhm bench render`)"})
    else:
        cases.append(physical_vs_mitsuba(runs=3, reference=reference))
        cases.append(mitsuba_1spp(runs=3))
    return result("render", cases)


def table(doc: dict) -> str:
    rows = ["| case | hairs | fhm min / median / max (s) | runs | peer | peer min / median / max (s) | peer runs | "
            "ratio (peer / fhm) |", "|---|---:|---:|---:|---|---:|---:|---:|"]
    notes = []
    for c in doc["cases"]:
        if "skipped" in c:
            notes.append(f"{c['name']}: skipped ({c['skipped']})")
            continue
        peer = (f"{c['peer']} | {seconds(c, 'peer_', 3)} | {c['peer_runs']} | {ratio_text(c, 1)}" if "peer" in c else
                f"peak memory {c['peak_bytes'] / 2**20:.0f} MiB (points of all hairs {c['input_bytes'] / 2**20:.0f} MiB)"
                " | | | ")
        rows.append(f"| {c['name']} | {c['hairs']:,} | {seconds(c, '', 3)} | {c['runs']} | {peer} |")
        if "rmse" in c:
            notes.append(f"{c['name']}: RMSE binned vs exact {c['rmse']:.4f} (issue 21's target: 0.005)")
        if "flip" in c:
            notes.append(f"{c['name']}: masked FLIP fhm {c['flip']:.3f}, Mitsuba {c['peer_flip']:.3f} at "
                         f"{c['peer_spp']} spp (Mitsuba's render alone {c['peer_render_median_s']:.2f} s: "
                         f"{c['ratio_render_only']:.1f}x); ladder "
                         + ", ".join(f"{r['spp']} spp FLIP {r['flip']:.3f}" for r in c["ladder"]))
    rows += [f"\n{n}" for n in notes]
    return "\n".join(rows)


def main(argv=None) -> None:
    bench_main("render", __doc__, lambda a: run(quick=a.quick), table, argv)

if __name__ == "__main__":
    main()
