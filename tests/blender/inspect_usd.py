"""What is in a USD file, as Markdown: every prim and, for BasisCurves, their layout and primvars.

Runs under fhm's Python (usd-core's ``pxr``), no bpy::

    .venv/bin/python tests/blender/inspect_usd.py tests/data/blender/blender_hair.usda

Prints the stage metadata (upAxis, metersPerUnit), a table of prims (path, type, xformOps) and, for each
BasisCurves prim, its type, basis, wrap, curveVertexCounts, points, widths and every primvar (type,
interpolation, length).
"""

import sys


def _length(value) -> int | None:
    return None if value is None else len(value)


def inspect(path: str) -> str:
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(path)
    lines = [f"Stage `{path}`: upAxis = `{UsdGeom.GetStageUpAxis(stage)}`, "
             f"metersPerUnit = `{UsdGeom.GetStageMetersPerUnit(stage):g}`, defaultPrim = "
             f"`{stage.GetDefaultPrim().GetPath() if stage.GetDefaultPrim() else None}`", "",
             "| prim | type | xformOps |", "|---|---|---|"]
    curves, meshes = [], []
    for prim in stage.Traverse():
        ops = "none"
        if prim.IsA(UsdGeom.Xformable):
            found = UsdGeom.Xformable(prim).GetOrderedXformOps()
            ops = ", ".join(f"`{op.GetOpName()}` = {op.Get()}" for op in found) or "none"
        lines.append(f"| `{prim.GetPath()}` | {prim.GetTypeName()} | {ops} |")
        if prim.IsA(UsdGeom.BasisCurves):
            curves.append(UsdGeom.BasisCurves(prim))
        elif prim.IsA(UsdGeom.Mesh):
            meshes.append(UsdGeom.Mesh(prim))
    for mesh in meshes:
        primvars = ", ".join(f"`{pv.GetPrimvarName()}` ({pv.GetTypeName()}, {pv.GetInterpolation()}, "
                             f"{_length(pv.Get())})" for pv in UsdGeom.PrimvarsAPI(mesh).GetAuthoredPrimvars())
        lines += ["", f"Mesh `{mesh.GetPath()}`: {_length(mesh.GetPointsAttr().Get())} points, "
                  f"{_length(mesh.GetFaceVertexCountsAttr().Get())} faces, normals "
                  f"{_length(mesh.GetNormalsAttr().Get())} ({mesh.GetNormalsInterpolation()}), "
                  f"subdivisionScheme `{mesh.GetSubdivisionSchemeAttr().Get()}`; primvars: {primvars or 'none'}"]
    for bc in curves:
        counts = bc.GetCurveVertexCountsAttr().Get() or []
        points = bc.GetPointsAttr().Get()
        widths = bc.GetWidthsAttr().Get()
        lines += ["", f"BasisCurves `{bc.GetPath()}`:", "", "| property | value |", "|---|---|",
                  f"| type | `{bc.GetTypeAttr().Get()}` |",
                  f"| basis | `{bc.GetBasisAttr().Get()}` |",
                  f"| wrap | `{bc.GetWrapAttr().Get()}` |",
                  f"| curveVertexCounts | length {len(counts)}, sum {sum(counts)}, "
                  f"min {min(counts, default=None)}, max {max(counts, default=None)} |",
                  f"| points | length {_length(points)} |",
                  f"| widths | length {_length(widths)}, interpolation `{bc.GetWidthsInterpolation()}`"
                  + (f", min {min(widths):.7g}, max {max(widths):.7g}" if widths else "") + " |",
                  f"| extent | {bc.GetExtentAttr().Get()} |", "",
                  "| primvar | type | interpolation | length | elementSize | indexed |", "|---|---|---|---|---|---|"]
        for pv in UsdGeom.PrimvarsAPI(bc).GetAuthoredPrimvars():
            value = pv.Get()
            lines.append(f"| `{pv.GetPrimvarName()}` | `{pv.GetTypeName()}` | `{pv.GetInterpolation()}` | "
                         f"{_length(value)} | {pv.GetElementSize()} | {pv.IsIndexed()} |")
        other = [a for a in bc.GetPrim().GetAuthoredAttributes() if not a.GetName().startswith("primvars:")]
        lines += ["", "Authored attributes: " + ", ".join(f"`{a.GetName()}` ({a.GetTypeName()})" for a in other)]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    for arg in sys.argv[1:]:
        print(inspect(arg))
