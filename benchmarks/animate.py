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
  from other processes hits both; every case reports min / median / max and the runs. The frame
  cases also record numba's threading layer and OpenMP wait policy (``threading_layer``,
  ``omp_wait_policy``): fhm lets idle OpenMP threads sleep (:mod:`fhm._numba`), which is what users
  get and what is timed, unless the environment says otherwise.
- ``simulate(paper, frames=100)`` - the public call (validation, wind field, 99 stepped frames,
  randomness schedule, the :class:`fhm.model.Animation`), then ``fhm.io.save`` of it to a
  time-sampled .usdc, and the two together.

Peers of the other cases: the JIT warm-up (the first frame in a fresh process, which loads the
cached machine code or compiles it) against the NumPy step's first frame in a fresh process; the
signed distance field against VTK's ``vtkImplicitPolyDataDistance`` at the same grid points (not in
``--quick``); ``simulate`` against the same frames stepped by the NumPy reference (not in
``--quick``); ``fhm.io.save`` against plain usd-core writing the same file (``save_pxr``).

Run: ``python -m benchmarks.animate [--quick] [--json OUT]`` or ``fhm bench animate``.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from ._common import (
    alternated,
    alternated_values,
    bench_main,
    fresh_process_seconds,
    generic_table,
    result,
    spread,
    timed_case,
    timeit,
    with_peer,
)

GOAL_FRAME_S = 0.005
"""Goal: one frame of the paper head in under 5 ms."""

GOAL_MESH_FRAME_S = 0.010
"""Goal: one frame with a 50k-triangle mesh head in under 10 ms."""

MESH_RINGS, MESH_SEGMENTS = 158, 160
"""The mesh head's UV sphere: (158 - 2) x 160 x 2 + 2 x 160 = 50,240 triangles."""


def _case(name: str, times: list[float], **extra) -> dict:
    return {"name": name, **spread(times), **extra}


QUICK_PEER_SKIPPED = "skipped in --quick: the NumPy reference step with the mesh head takes about 5 s a call"

QUICK_SDF_PEER_SKIPPED = ("skipped in --quick: VTK's vtkImplicitPolyDataDistance takes a minute or more on the "
                          "50,240-triangle head's grid (run `fhm bench animate`)")

QUICK_SIMULATE_PEER_SKIPPED = ("skipped in --quick: the NumPy reference step takes about 0.6 s a frame "
                               "(run `fhm bench animate`)")

BOTH_NO_PEER = "no peer of its own: the two rows above in one call, each timed against its peer there"

WARM_SETUP = ("import numpy as np, fhm\nfrom fhm.animate import prepare\ng = fhm.generate.fig1('f')\n"
              "d = prepare(g)\no = np.empty(g.guides.shape, np.float32)")
"""A fresh process's set-up before its first frame (not timed): the Fig. 1 (f) bundle."""


def warmup_case(*, runs: int) -> dict:
    """The first frame in a fresh process (numba loads its cache) against the NumPy reference step's first
    frame in a fresh process (what a user without numba pays), the processes alternated (A B A B)."""
    v = alternated_values({"ours": lambda: fresh_process_seconds(WARM_SETUP, "d.step(o)"),
                           "peer": lambda: fresh_process_seconds(WARM_SETUP, "d.step(o, reference=True)")}, runs=runs)
    return with_peer(_case("JIT warm-up (first frame, fresh process)", v["ours"]),
                     "NumPy reference step's first frame, fresh process", v["peer"])


def grid_points(sdf) -> np.ndarray:
    """(N, 3) float64 positions of every point of ``sdf``'s grid, in its (i, j, k) order."""
    axes = [sdf.origin[a] + sdf.spacing * np.arange(n) for a, n in enumerate(sdf.shape)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def vtk_distance(head, points: np.ndarray) -> np.ndarray:
    """Signed distance (N,) from ``points`` to ``head``'s mesh by VTK's vtkImplicitPolyDataDistance (negative
    inside), every point exact: the mesh to polydata, the locator built, every point evaluated in C++."""
    import pyvista as pv
    import vtk
    from vtk.util.numpy_support import numpy_to_vtk, vtk_to_numpy

    poly = pv.PolyData.from_regular_faces(np.asarray(head.vertices, np.float64), np.asarray(head.faces, np.int64))
    dist = vtk.vtkImplicitPolyDataDistance()
    dist.SetInput(poly)
    out = vtk.vtkDoubleArray()
    dist.FunctionValue(numpy_to_vtk(np.ascontiguousarray(points, np.float64), deep=True), out)
    return vtk_to_numpy(out).copy()


def sdf_case(mesh, *, runs: int, peer_runs: int, spacing: float | None = None) -> tuple[dict, object]:
    """fhm's signed distance field of ``mesh`` against VTK's exact distance at the same grid points, alternated
    (``peer_runs=0``: fhm alone, the peer listed as skipped), with how far the two fields are apart; after an
    untimed warm-up build (JIT). ``spacing``: the field's (default: fhm's). Returns the case and the field."""
    from fhm.generate import signed_distance_field

    got = {"ours": signed_distance_field(mesh, spacing)}  # warm-up (JIT), and the grid the peer evaluates
    sdf = got["ours"]
    name = (f"signed distance field of the {len(mesh.faces):,}-triangle mesh head ({' x '.join(map(str, sdf.shape))}, "
            "built once per simulation, not in the frame)")
    extra = {"triangles": len(mesh.faces), "grid_points": int(sdf.grid.size), "spacing_m": float(sdf.spacing)}

    def ours():
        got["ours"] = signed_distance_field(mesh, spacing)

    if peer_runs == 0:
        _, t = timeit(ours, runs=runs, warmup=0)
        return {**_case(name, t, **extra), "peer_skipped": QUICK_SDF_PEER_SKIPPED}, sdf
    points = grid_points(sdf)

    def peer():
        got["peer"] = vtk_distance(mesh, points)

    t = alternated({"ours": ours, "peer": peer}, runs={"ours": runs, "peer": peer_runs}, warmup=0)
    diff = np.abs(got["peer"].reshape(sdf.shape) - got["ours"].grid)
    case = with_peer(_case(name, t["ours"], **extra), "VTK vtkImplicitPolyDataDistance at the same grid points "
                     "(exact at every point)", t["peer"])
    case.update(peer_max_abs_diff_m=float(diff.max()), peer_mean_abs_diff_m=float(diff.mean()),
                peer_sign_agreement=float((np.sign(got["peer"].reshape(sdf.shape)) == np.sign(got["ours"].grid)).mean()))
    return case, sdf


def simulate_numpy(groom, frames: int):
    """:func:`fhm.animate.simulate` at its defaults with every frame stepped by the NumPy reference
    (``Dynamics.step(reference=True)``, :mod:`fhm.animate._reference`): the same frames, deformation,
    randomness schedule and Animation."""
    from fhm.animate import prepare, randomness_schedule
    from fhm.model import Animation

    dyn = prepare(groom)
    points = np.empty((frames, *groom.guides.shape), np.float32)
    deform = np.zeros((frames, groom.n_bundles))
    points[0] = groom.guides
    for f in range(1, frames):
        dyn.step(points[f], reference=True)
        deform[f] = dyn.deformation
    return Animation(groom, points, randomness_schedule(groom.randomness, deform, 0.0), fps=dyn.fps, start_frame=1.0)


def frame_difference(ours, peer) -> dict:
    """How far two simulations of the same frames are apart: the largest and mean point distance over every
    frame, and the first frame where some point is more than 1 mm apart (None if none is): the kernel and
    the NumPy step agree to float rounding in a frame, and rounding differences grow over the frames."""
    d = np.abs(ours.points - peer.points).max(axis=-1)  # (F, B, P)
    over = np.flatnonzero(d.reshape(len(d), -1).max(axis=1) > 1e-3)
    return {"peer_max_abs_diff_m": float(d.max()), "peer_mean_abs_diff_m": float(d.mean()),
            "peer_first_frame_over_1mm": int(over[0]) if len(over) else None}


def save_pxr(anim, path) -> None:
    """Write ``anim`` as a user of plain usd-core would: a new stage on ``path``, the rest groom's prims and
    attributes, one ``Set`` per frame of the guide points, their extent and (when it changes) the randomness,
    ``Save()``. The same layout as ``fhm.io.save`` (fhm.io.schema), so ``fhm.io.load`` reads it back."""
    from pxr import Usd, UsdGeom, Vt

    from fhm.io import schema as S

    g = anim.groom
    if g.shape is not None:
        raise ValueError("save_pxr writes grooms without shape modes")
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, S.METERS_PER_UNIT)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    stage.GetRootLayer().customLayerData = {S.SCHEMA_VERSION_KEY: S.SCHEMA_VERSION}
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, f"/{S.ROOT}").GetPrim())
    half = 0.5 * float(g.hair_width)

    def extent(p):
        return Vt.Vec3fArray.FromNumpy(np.stack([p.min(axis=0) - half, p.max(axis=0) + half]).astype(np.float32))

    curves = UsdGeom.BasisCurves.Define(stage, f"/{S.ROOT}/{S.GUIDES}")
    curves.CreateTypeAttr(UsdGeom.Tokens.linear)
    curves.CreateWrapAttr(UsdGeom.Tokens.nonperiodic)
    curves.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(g.n_bundles, g.points_per_guide, np.int32)))
    rest = np.ascontiguousarray(g.guides.reshape(-1, 3), np.float32)
    points, ext = curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(rest)), curves.CreateExtentAttr(extent(rest))
    curves.CreateWidthsAttr(Vt.FloatArray([float(g.hair_width)]))
    curves.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    api = UsdGeom.PrimvarsAPI(curves)
    arrays = {np.int32: Vt.IntArray, np.float32: Vt.FloatArray}
    for spec in S.GROOM_PRIMVARS:
        value = getattr(g, spec.field)
        if value is None:
            continue
        pv = api.CreatePrimvar(spec.name, spec.type_name, spec.interpolation)
        if not spec.is_array:
            pv.Set(int(value))
        elif spec.width == 3:
            pv.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(value, np.float32)))
        else:
            pv.Set(arrays[spec.dtype].FromNumpy(np.ascontiguousarray(value, spec.dtype)))
    for t, pts in zip(anim.time_codes, anim.points):
        flat = pts.reshape(-1, 3)
        points.Set(Vt.Vec3fArray.FromNumpy(flat), Usd.TimeCode(float(t)))
        ext.Set(extent(flat), Usd.TimeCode(float(t)))
    if (anim.randomness != g.randomness).any():
        pv = api.GetPrimvar(next(s.name for s in S.GROOM_PRIMVARS if s.field == "randomness"))
        for t, r in zip(anim.time_codes, anim.randomness):
            pv.Set(Vt.FloatArray.FromNumpy(np.ascontiguousarray(r, np.float32)), Usd.TimeCode(float(t)))
    stage.SetTimeCodesPerSecond(anim.fps)
    stage.SetFramesPerSecond(anim.fps)
    stage.SetStartTimeCode(float(anim.time_codes[0]))
    stage.SetEndTimeCode(float(anim.time_codes[-1]))
    if g.head is not None:
        head = g.head
        mesh = UsdGeom.Mesh.Define(stage, f"/{S.ROOT}/{S.HEAD}")
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(head.vertices, np.float32)))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(head.faces), 3, np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.ascontiguousarray(head.faces.reshape(-1), np.int32)))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        v = np.asarray(head.vertices, np.float32)
        mesh.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(np.stack([v.min(axis=0), v.max(axis=0)])))
        if head.is_ellipsoid:
            from pxr import Sdf

            prim = mesh.GetPrim()
            prim.CreateAttribute(S.ELLIPSOID_RADII, Sdf.ValueTypeNames.Float3).Set(tuple(map(float, head.ellipsoid_radii)))
            prim.CreateAttribute(S.ELLIPSOID_CENTER, Sdf.ValueTypeNames.Float3).Set(
                tuple(map(float, head.ellipsoid_center)))
    stage.Save()


def same_animation(a, b) -> bool:
    """Whether two Animations hold the same frames, randomness, fps, start frame and rest groom."""
    return bool(a.n_frames == b.n_frames and np.array_equal(a.points, b.points)
                and np.array_equal(a.randomness, b.randomness) and a.fps == b.fps and a.start_frame == b.start_frame
                and np.array_equal(a.groom.guides, b.groom.guides)
                and np.array_equal(a.groom.branch_count, b.groom.branch_count))


def save_case(anim, tmp: Path, *, runs: int) -> dict:
    """``fhm.io.save`` of ``anim`` to .usdc against :func:`save_pxr`, alternated, and whether ``fhm.io.load``
    reads the peer's file back as the same Animation (``peer_same_content``)."""
    import fhm

    ours, theirs = tmp / "anim.usdc", tmp / "anim-pxr.usdc"
    t = alternated({"ours": lambda: fhm.io.save(anim, ours), "peer": lambda: save_pxr(anim, theirs)}, runs=runs,
                   warmup=1)
    case = with_peer(_case(f"fhm.io.save({anim.n_frames}-frame Animation, .usdc)", t["ours"],
                           bytes=ours.stat().st_size), "plain usd-core (pxr): a new stage, one Set per frame per "
                     "attribute, Save()", t["peer"])
    case.update(peer_bytes=theirs.stat().st_size, peer_same_content=same_animation(fhm.io.load(theirs), anim))
    return case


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
    case.update(goal_s=goal, meets_goal=case["median_s"] < goal, points=int(groom.guides.shape[0] * groom.guides.shape[1]),
                **threading())
    return case, dyn


def threading() -> dict:
    """How numba's threads ran: its threading layer and, for OpenMP, the wait policy of idle threads
    (``OMP_WAIT_POLICY``, PASSIVE unless the environment set it: :mod:`fhm._numba`)."""
    import os

    import numba

    return {"threading_layer": numba.threading_layer(), "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY")}


def run(quick: bool = False) -> dict:
    """Time the guide dynamics; returns DESIGN.md's JSON document (``benchmark`` = "animate").

    ``quick`` runs 3 alternated frames instead of 21, the mesh head's frame without its NumPy peer
    (:data:`QUICK_PEER_SKIPPED`), and 25-frame simulate/save cases, once, instead of 100 frames.
    """
    import numba

    import fhm
    from fhm.animate import DEFAULT_SUBSTEPS, simulate

    groom = fhm.generate.paper()
    b, p = groom.n_bundles, groom.points_per_guide
    cases = []

    # JIT warm-up: the first frame of a fresh process (numba's cache on disk), against the NumPy step's first
    cases.append(warmup_case(runs=1 if quick else 3))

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
    case, sdf = sdf_case(mesh, runs=1 if quick else 3, peer_runs=0 if quick else 2)
    cases.append(case)
    case, dyn = _frame_case(f"one frame: {b} guides x {p} points, {DEFAULT_SUBSTEPS} substeps, {tri:,}-triangle mesh "
                            f"head (numba, {threads} threads)", groom.with_(head=mesh), runs=runs,
                            goal=GOAL_MESH_FRAME_S, peer=not quick, sdf=sdf)
    case["triangles"] = tri
    cases.append(case)

    # 100 frames: simulate, save to .usdc, both
    frames = 25 if quick else 100
    heavy = 1 if quick else 3
    anim = simulate(groom, frames=frames)
    if quick:
        _, t = timeit(lambda: simulate(groom, frames=frames), runs=heavy, warmup=0)
        cases.append(_case(f"simulate({frames} frames)", t, frames=frames, peer_skipped=QUICK_SIMULATE_PEER_SKIPPED))
    else:
        got = {}

        def peer():
            got["peer"] = simulate_numpy(groom, frames)

        t = alternated({"ours": lambda: simulate(groom, frames=frames), "peer": peer}, runs={"ours": heavy, "peer": 2},
                       warmup=0)  # the kernel warm: anim above
        case = with_peer(_case(f"simulate({frames} frames)", t["ours"], frames=frames),
                         f"the same {frames - 1} frames stepped by the NumPy reference (prepare, "
                         "Dynamics.step(reference=True), the randomness schedule, the Animation)", t["peer"])
        case.update(frame_difference(anim, got.pop("peer")))
        cases.append(case)
    with tempfile.TemporaryDirectory() as tmp:
        cases.append(save_case(anim, Path(tmp), runs=heavy))
        path = Path(tmp) / "anim.usdc"

        def both():
            fhm.io.save(simulate(groom, frames=frames), path)

        _, t = timeit(both, runs=heavy, warmup=0)
        cases.append(_case(f"simulate({frames} frames) + save .usdc", t, frames=frames, no_peer=BOTH_NO_PEER))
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
