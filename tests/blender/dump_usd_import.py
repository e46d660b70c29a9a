"""Import a USD file with Blender's own importer and dump, as JSON, what Blender made of it.

Runs under Blender's Python (the ``bpy`` module), never under fhm's interpreter::

    /work/bpyenv/bin/python tests/blender/dump_usd_import.py IN.usd[a|c] OUT.json

The scene is reset to empty (``read_factory_settings(use_empty=True)``), IN is imported with
``bpy.ops.wm.usd_import(filepath=IN)`` at the importer's defaults, and OUT.json gets, for every object:
name, type, parent, world matrix (4x4, row-major lists); for CURVES objects: curve and point counts, the
curve types, the world-space positions of the first 3 curves' points and every attribute (name, domain,
data_type, length, the first 8 elements' values flattened, per-component min/max for numeric types); for
MESH objects: vertex/face counts and the world-space bounding box. Also the scene's unit settings and
Blender's version. Floats are rounded to 7 significant digits. If the import fails, OUT.json holds the
error text and the exit code is 1.

Only bpy (with mathutils) and the standard library are used here: fhm is not installed in Blender's
environment. ``bpy`` is imported inside ``main`` so that pytest's doctest collection can import this file.
"""

import json
import math
import sys
import traceback
from pathlib import Path

FIRST_VALUES = 8
FIRST_CURVES = 3

# data_type -> (components, foreach property name)
ATTRIBUTE_LAYOUT = {
    "FLOAT": (1, "value"),
    "INT": (1, "value"),
    "INT8": (1, "value"),
    "BOOLEAN": (1, "value"),
    "FLOAT2": (2, "vector"),
    "INT32_2D": (2, "value"),
    "INT16_2D": (2, "value"),
    "FLOAT_VECTOR": (3, "vector"),
    "FLOAT_COLOR": (4, "color"),
    "BYTE_COLOR": (4, "color"),
    "QUATERNION": (4, "value"),
    "FLOAT4X4": (16, "value"),
}
# Blender's curve types (the CURVE-domain "curve_type" attribute; absent means all CATMULL_ROM)
CURVE_TYPES = {0: "CATMULL_ROM", 1: "POLY", 2: "BEZIER", 3: "NURBS"}


def r7(x):
    """A number rounded to 7 significant digits (non-finite floats as strings, for valid JSON)."""
    if isinstance(x, bool) or isinstance(x, int):
        return x
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    return float(f"{x:.7g}")


def matrix(m):
    return [[r7(v) for v in row] for row in m]


def attribute_info(attr) -> dict:
    info = {"name": attr.name, "domain": attr.domain, "data_type": attr.data_type, "length": len(attr.data)}
    try:
        if attr.data_type == "STRING":
            info["first_values"] = [attr.data[i].value for i in range(min(FIRST_VALUES, len(attr.data)))]
            return info
        components, key = ATTRIBUTE_LAYOUT[attr.data_type]
        flat = [0] * (components * len(attr.data))
        if flat:
            attr.data.foreach_get(key, flat)
        info["components"] = components
        info["first_values"] = [r7(v) for v in flat[: components * FIRST_VALUES]]
        if flat:
            columns = [flat[c::components] for c in range(components)]
            info["min"] = [r7(min(col)) for col in columns]
            info["max"] = [r7(max(col)) for col in columns]
    except Exception as error:  # one odd attribute must not lose the whole dump
        info["error"] = f"{type(error).__name__}: {error}"
    return info


def curves_info(obj) -> dict:
    data = obj.data
    mw = obj.matrix_world
    info = {"curves": len(data.curves), "points": len(data.points)}
    if "curve_type" in data.attributes:
        kinds = [0] * len(data.curves)
        data.attributes["curve_type"].data.foreach_get("value", kinds)
        info["curve_types"] = {CURVE_TYPES.get(k, str(k)): kinds.count(k) for k in sorted(set(kinds))}
    else:
        info["curve_types"] = {"CATMULL_ROM": len(data.curves)}
        info["curve_type_note"] = "no curve_type attribute: Blender's default, all CATMULL_ROM"
    sizes = [0] * len(data.curves)
    if sizes:
        data.curves.foreach_get("points_length", sizes)
    info["points_per_curve"] = {str(n): sizes.count(n) for n in sorted(set(sizes))}
    first = []
    for curve in list(data.curves)[:FIRST_CURVES]:
        first.append([[r7(v) for v in mw @ data.points[i].position]
                      for i in range(curve.first_point_index, curve.first_point_index + curve.points_length)])
    info["first_curves_world_positions"] = first
    info["surface"] = data.surface.name if data.surface else None
    info["surface_uv_map"] = data.surface_uv_map
    info["attributes"] = [attribute_info(a) for a in data.attributes]
    return info


def mesh_info(obj) -> dict:
    mesh = obj.data
    mw = obj.matrix_world
    info = {"vertices": len(mesh.vertices), "faces": len(mesh.polygons), "edges": len(mesh.edges)}
    if len(mesh.vertices):
        world = [mw @ v.co for v in mesh.vertices]
        info["bbox_world"] = [[r7(min(p[i] for p in world)) for i in range(3)],
                              [r7(max(p[i] for p in world)) for i in range(3)]]
    info["attributes"] = [[a.name, a.domain, a.data_type] for a in mesh.attributes if not a.name.startswith(".")]
    info["uv_layers"] = [uv.name for uv in mesh.uv_layers]
    return info


def object_info(obj) -> dict:
    info = {"name": obj.name, "type": obj.type, "parent": obj.parent.name if obj.parent else None,
            "data_name": obj.data.name if obj.data else None,
            "matrix_world": matrix(obj.matrix_world),
            "modifiers": [[m.name, m.type] for m in obj.modifiers],
            "custom_properties": sorted(k for k in obj.keys() if not k.startswith("_"))}
    try:
        if obj.type == "CURVES":
            info["curves"] = curves_info(obj)
        elif obj.type == "MESH":
            info["mesh"] = mesh_info(obj)
    except Exception as error:
        info["error"] = f"{type(error).__name__}: {error}"
    return info


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: dump_usd_import.py IN.usd[a|c] OUT.json", file=sys.stderr)
        return 2
    import bpy

    source, target = Path(argv[0]).resolve(), Path(argv[1]).resolve()
    target.parent.mkdir(parents=True, exist_ok=True)
    report = {"blender_version": bpy.app.version_string, "blender_version_tuple": list(bpy.app.version),
              "input": source.name, "import_call": "bpy.ops.wm.usd_import(filepath=IN)"}
    bpy.ops.wm.read_factory_settings(use_empty=True)
    try:
        if not source.is_file():
            raise FileNotFoundError(f"no such file: {source}")
        result = bpy.ops.wm.usd_import(filepath=str(source))
        report["import_result"] = sorted(result)
        if "FINISHED" not in result:
            raise RuntimeError(f"usd_import returned {sorted(result)}")
    except Exception as error:  # reported in the JSON
        report["error"] = f"{type(error).__name__}: {error}"
        report["traceback"] = traceback.format_exc()
        target.write_text(json.dumps(report, indent=1) + "\n")
        print(report["error"], file=sys.stderr)
        return 1

    scene = bpy.context.scene
    units = scene.unit_settings
    report["unit_settings"] = {"system": units.system, "scale_length": r7(units.scale_length),
                               "length_unit": units.length_unit, "system_rotation": units.system_rotation}
    report["frame_range"] = [scene.frame_start, scene.frame_end]
    report["objects"] = [object_info(o) for o in sorted(scene.objects, key=lambda o: o.name)]
    report["object_types"] = {t: sum(o.type == t for o in scene.objects) for t in sorted({o.type for o in
                                                                                         scene.objects})}
    target.write_text(json.dumps(report, indent=1) + "\n")
    print(json.dumps({"objects": len(report["objects"]), "object_types": report["object_types"]}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
