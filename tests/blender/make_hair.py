"""Build a small Blender 5 hair groom and export it with Blender's own USD exporter.

Runs under Blender's Python (the ``bpy`` module), never under fhm's interpreter::

    /work/bpyenv/bin/python tests/blender/make_hair.py OUT_DIR

It makes, the way an artist gets a groom in Blender: a UV sphere "Head" (radius 0.1 m) and a hair
``CURVES`` object attached to it (Add > Curves > Empty Hair, i.e. ``bpy.ops.object.curves_empty_hair_add``:
parented to the head, ``surface`` set, with the "Surface Deform" geometry-nodes modifier; falling back
to ``bpy.data.hair_curves.new`` plus parenting if that operator fails). About 200 curves of 6-8 points
are grown along the head's (interpolated vertex) normals from points sampled on the upper half of the
head mesh, each slightly bent, with

* ``radius`` (POINT, built in): tapering linearly from 0.0005 m at the root to 0.0001 m at the tip,
* ``clump`` (CURVE, FLOAT): a per-curve value in [0, 1),
* ``strand_t`` (POINT, FLOAT): the point's parameter along its curve, 0 at the root and 1 at the tip,
* ``surface_uv_coordinate`` (CURVE, FLOAT2, built in for hair): the root's UV on the head's "UVMap".

The curves keep Blender's default type (Catmull-Rom, no ``curve_type`` attribute). Everything is
deterministic: the one random generator has a fixed seed. The scene is exported with
``bpy.ops.wm.usd_export`` at the exporter's defaults to OUT_DIR/blender_hair.usda and .usdc, and a JSON
summary (counts, export options, Blender version) is printed as the last line of stdout.

Only bpy (with mathutils) and the standard library are used here: fhm is not installed in Blender's
environment. ``bpy`` is imported inside ``main`` so that pytest's doctest collection can import this file.
"""

import json
import math
import random
import sys
from pathlib import Path

SEED = 20250
N_CURVES = 200
HEAD_RADIUS = 0.1
ROOT_RADIUS = 0.0005
TIP_RADIUS = 0.0001
EXPORT_OPTIONS = {}  # the exporter's defaults: only filepath is passed (see the summary's "export_defaults")


def _operator_defaults(op) -> dict:
    """The operator's properties and their default values (file-browser settings left out)."""
    skip = {"rna_type", "filepath", "check_existing", "filemode", "display_type", "sort_method", "filter_glob"}
    out = {}
    for prop in op.get_rna_type().properties:
        if prop.identifier in skip or prop.identifier.startswith("filter_"):
            continue
        default = getattr(prop, "default", None)
        if getattr(prop, "is_array", False):
            default = list(prop.default_array)
        out[prop.identifier] = default
    return out


def _add_head(bpy):
    bpy.ops.mesh.primitive_uv_sphere_add(radius=HEAD_RADIUS, segments=32, ring_count=16, location=(0, 0, 0))
    head = bpy.context.active_object
    head.name = "Head"
    # Blender 5.0.1's primitive lists the same faces starting at a different face from run to run
    # (vertices are stable): rebuild the mesh with the faces in a sorted order so the files repeat.
    old = head.data
    uvs = old.uv_layers["UVMap"].data
    faces = sorted((tuple(p.vertices), [tuple(uvs[i].uv) for i in p.loop_indices], bool(p.use_smooth))
                   for p in old.polygons)
    mesh = bpy.data.meshes.new("Head")
    mesh.from_pydata([tuple(v.co) for v in old.vertices], [], [f[0] for f in faces])
    uv_layer = mesh.uv_layers.new(name="UVMap")
    uv_layer.data.foreach_set("uv", [c for f in faces for uv in f[1] for c in uv])
    mesh.polygons.foreach_set("use_smooth", [f[2] for f in faces])
    mesh.update()
    head.data = mesh
    bpy.data.meshes.remove(old)
    return head


def _add_hair_object(bpy, head):
    """The artist's route (Empty Hair on the selected head); the data-API route if that fails."""
    bpy.ops.object.select_all(action="DESELECT")
    head.select_set(True)
    bpy.context.view_layer.objects.active = head
    try:
        result = bpy.ops.object.curves_empty_hair_add()
        hair = bpy.context.active_object
        if "FINISHED" not in result or hair is None or hair.type != "CURVES":
            raise RuntimeError(f"curves_empty_hair_add gave {result}")
        route = "bpy.ops.object.curves_empty_hair_add (Empty Hair)"
    except Exception as error:  # any failure: fall back to the data API
        curves = bpy.data.hair_curves.new("Hair")
        hair = bpy.data.objects.new("Hair", curves)
        bpy.context.scene.collection.objects.link(hair)
        hair.parent = head
        curves.surface = head
        curves.surface_uv_map = "UVMap"
        route = f"bpy.data.hair_curves.new + parent (Empty Hair failed: {error})"
    hair.name = "Hair"
    hair.data.name = "Hair"
    return hair, route


def _sample_roots(head, rng, count):
    """Area-weighted points on the head's upper-half triangles: (position, normal, uv), head-local."""
    mesh = head.data
    mesh.calc_loop_triangles()
    uvs = mesh.uv_layers["UVMap"].data
    tris = sorted((t for t in mesh.loop_triangles if t.center.z > 0.0), key=lambda t: tuple(t.vertices))
    cumulative, total = [], 0.0
    for tri in tris:
        total += tri.area
        cumulative.append(total)
    roots = []
    for _ in range(count):
        pick = rng.random() * total
        lo, hi = 0, len(cumulative) - 1
        while lo < hi:  # first triangle whose cumulative area reaches pick
            mid = (lo + hi) // 2
            if cumulative[mid] < pick:
                lo = mid + 1
            else:
                hi = mid
        tri = tris[lo]
        r1, r2 = math.sqrt(rng.random()), rng.random()
        weights = (1.0 - r1, r1 * (1.0 - r2), r1 * r2)
        position = sum((mesh.vertices[v].co * w for v, w in zip(tri.vertices, weights)), start=tri.center * 0.0)
        normal = sum((mesh.vertices[v].normal * w for v, w in zip(tri.vertices, weights)), start=tri.center * 0.0)
        uv = sum((uvs[loop].uv * w for loop, w in zip(tri.loops, weights)), start=uvs[tri.loops[0]].uv * 0.0)
        roots.append((position, normal.normalized(), uv))
    return roots


def _grow(root, normal, rng, n_points):
    """A slightly bent strand: starts along the normal and turns a little towards a tangent direction."""
    from mathutils import Vector

    length = 0.04 + 0.03 * rng.random()
    angle = 2.0 * math.pi * rng.random()
    helper = Vector((0.0, 0.0, 1.0)) if abs(normal.z) < 0.9 else Vector((1.0, 0.0, 0.0))
    t1 = normal.cross(helper).normalized()
    t2 = normal.cross(t1).normalized()
    tangent = t1 * math.cos(angle) + t2 * math.sin(angle)
    bend = 0.3 + 0.4 * rng.random()
    segment = length / (n_points - 1)
    points = [root.copy()]
    for k in range(1, n_points):
        s = (k - 0.5) / (n_points - 1)
        direction = (normal + tangent * (bend * s)).normalized()
        points.append(points[-1] + direction * segment)
    return points


def _set_float(attributes, name, domain, values):
    attr = attributes.new(name, "FLOAT", domain)
    attr.data.foreach_set("value", values)


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: make_hair.py OUT_DIR", file=sys.stderr)
        return 2
    import bpy

    out_dir = Path(argv[0]).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = random.Random(SEED)

    bpy.ops.wm.read_factory_settings(use_empty=True)
    head = _add_head(bpy)
    hair, route = _add_hair_object(bpy, head)
    curves = hair.data

    sizes = [rng.choice((6, 7, 8)) for _ in range(N_CURVES)]
    roots = _sample_roots(head, rng, N_CURVES)
    curves.add_curves(sizes)
    positions, radii, strand_t, clump, surface_uv = [], [], [], [], []
    for (root, normal, uv), n in zip(roots, sizes):
        for k, p in enumerate(_grow(root, normal, rng, n)):
            t = k / (n - 1)
            positions.extend(p)
            radii.append(ROOT_RADIUS + (TIP_RADIUS - ROOT_RADIUS) * t)
            strand_t.append(t)
        clump.append(rng.random())
        surface_uv.extend(uv)
    # The hair object is the head's child at identity, so head-local points are hair-local points.
    local = hair.matrix_world.inverted() @ head.matrix_world
    if any(abs(local[i][j] - (i == j)) > 1e-9 for i in range(4) for j in range(4)):
        raise RuntimeError(f"hair object is not at the head's frame: {local}")
    curves.attributes["position"].data.foreach_set("vector", positions)
    curves.points.foreach_set("radius", radii)  # creates the built-in POINT "radius" attribute
    _set_float(curves.attributes, "clump", "CURVE", clump)
    _set_float(curves.attributes, "strand_t", "POINT", strand_t)
    uv_attr = curves.attributes.get("surface_uv_coordinate") or curves.attributes.new(
        "surface_uv_coordinate", "FLOAT2", "CURVE")
    uv_attr.data.foreach_set("vector", surface_uv)
    curves.update_tag()

    # What the exporter will see (evaluation_mode RENDER evaluates the Surface Deform modifier).
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = hair.evaluated_get(depsgraph).data
    ev_pos = [0.0] * (3 * len(evaluated.points))
    evaluated.attributes["position"].data.foreach_get("vector", ev_pos)
    drift = max(abs(a - b) for a, b in zip(ev_pos, positions)) if len(ev_pos) == len(positions) else None

    files = {}
    for suffix in ("usda", "usdc"):
        path = out_dir / f"blender_hair.{suffix}"
        result = bpy.ops.wm.usd_export(filepath=str(path), **EXPORT_OPTIONS)
        if "FINISHED" not in result or not path.exists():
            raise RuntimeError(f"usd_export to {path} gave {result}")
        files[path.name] = path.stat().st_size

    summary = {
        "blender_version": bpy.app.version_string,
        "blender_version_tuple": list(bpy.app.version),
        "build_hash": bpy.app.build_hash.decode() if isinstance(bpy.app.build_hash, bytes) else bpy.app.build_hash,
        "seed": SEED,
        "hair_route": route,
        "objects": [{"name": o.name, "type": o.type, "parent": o.parent.name if o.parent else None,
                     "modifiers": [[m.name, m.type] for m in o.modifiers]} for o in bpy.data.objects],
        "head": {"radius": HEAD_RADIUS, "segments": 32, "ring_count": 16, "vertices": len(head.data.vertices),
                 "faces": len(head.data.polygons)},
        "curves": len(curves.curves),
        "points": len(curves.points),
        "points_per_curve": {str(n): sizes.count(n) for n in sorted(set(sizes))},
        "curve_type": "CATMULL_ROM (Blender's default; no curve_type attribute)"
        if "curve_type" not in curves.attributes else "see curve_type attribute",
        "radius_root_tip": [ROOT_RADIUS, TIP_RADIUS],
        "surface": curves.surface.name if curves.surface else None,
        "surface_uv_map": curves.surface_uv_map,
        "attributes": [[a.name, a.domain, a.data_type] for a in curves.attributes if not a.name.startswith(".")],
        "evaluated_position_max_drift": drift,
        "unit_settings": {"system": bpy.context.scene.unit_settings.system,
                          "scale_length": bpy.context.scene.unit_settings.scale_length,
                          "length_unit": bpy.context.scene.unit_settings.length_unit},
        "export_call": "bpy.ops.wm.usd_export(filepath=...)" + "".join(f", {k}={v!r}"
                                                                      for k, v in EXPORT_OPTIONS.items()),
        "export_options_passed": EXPORT_OPTIONS,
        "export_defaults": _operator_defaults(bpy.ops.wm.usd_export),
        "files": files,
    }
    sys.stdout.flush()
    print(json.dumps(summary, sort_keys=True), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
