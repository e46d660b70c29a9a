"""Read a pipeline file's bundles back: the guides prim of :func:`usd_exporters.export` -> a Groom.

A pipeline file holds every hair (``/Groom/Hair``, which :func:`fhm.io.load` reads as Strands) and
one guide per bundle with the four bundle attributes and the seed (``/Groom/Guides``). A TD who
edits the guides in a DCC and writes the file back gives fhm a groom again through
:func:`load_groom`: the target's frame is undone (its units and up axis, from the stage's own
``metersPerUnit`` and ``upAxis``; thickness back to metres, scalp directions back to Y up) and
the seed is read whether it is a constant or one value per curve.

>>> import fhm, usd_exporters
>>> g = fhm.generate.paper(bundles=20)
>>> _ = usd_exporters.export(g, "g.usda", target="unreal")           # doctest: +SKIP
>>> back = usd_exporters.load_groom("g.usda")                         # doctest: +SKIP
"""

from __future__ import annotations

import os
import re

import numpy as np
from pxr import Tf, Usd, UsdGeom

from fhm.errors import FileFormatError, ValidationError
from fhm.io._diagnostics import collected
from fhm.io.formats import format_for
from fhm.io.usd import FLOATS, INTS, VEC3, meters_per_unit, open_stage, read_array, read_value, usd_message
from fhm.model import Groom, Head

from . import targets as T
from . import writer as W

_SHAPE = re.compile(r"^primvars:fhm:shape(\d+)k(\d+)$")


def load_groom(path: str | os.PathLike) -> Groom:
    """The Groom whose bundles a pipeline file's guides prim holds (see the module notes).

    Raises
    ------
    fhm.FileFormatError
        Not a USD file, no guides prim (a BasisCurves prim with ``rel fhm:guidesOf``), or a bundle
        attribute missing, of the wrong type or size; one line naming the file, prim and attribute.
    fhm.ValidationError
        The values read do not make a valid Groom (e.g. a negative branch count), located in the file.
    """
    format_for(path, "pipeline")
    source = str(path)
    with collected(source):
        stage = open_stage(path)
        try:
            return _read(stage, source)
        except (Tf.ErrorException, UnicodeDecodeError) as exc:
            raise FileFormatError(f"USD cannot read the file: {usd_message(exc, source)}", file=source) from None


def _target(stage: Usd.Stage, source: str) -> T.Target:
    data = stage.GetRootLayer().customLayerData
    name = data.get(T.TARGET_KEY, "generic") if isinstance(data, dict) else "generic"
    try:
        tgt = T.get_target(name)
    except Exception as exc:  # noqa: BLE001 - an FhmError naming the known targets
        raise FileFormatError(f"customLayerData {T.TARGET_KEY}: {exc}", file=source) from None
    up = UsdGeom.GetStageUpAxis(stage)
    return T.Target(tgt.name, meters_per_unit(stage, source), "Z" if up == UsdGeom.Tokens.z else "Y")


def _guides_prim(stage: Usd.Stage, source: str) -> Usd.Prim:
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.BasisCurves) and prim.GetRelationship(T.GUIDES_OF):
            return prim
    raise FileFormatError(f"no guides prim (a BasisCurves prim with rel {T.GUIDES_OF}): not a pipeline file "
                          "written by usd_exporters, or its guides were removed", file=source)


def _read(stage: Usd.Stage, source: str) -> Groom:
    tgt = _target(stage, source)
    prim = _guides_prim(stage, source)
    where = dict(file=source, prim=str(prim.GetPath()))
    curves = UsdGeom.BasisCurves(prim)
    counts = read_array(curves.GetCurveVertexCountsAttr(), None, INTS, **where)
    points = read_array(curves.GetPointsAttr(), None, VEC3, **where)
    if counts.size == 0 or (counts != counts[0]).any() or counts[0] < 2 or counts.sum() != len(points):
        raise FileFormatError("the guides must be curves of one shared point count >= 2 matching the points "
                              f"({counts.size} curves, {len(points)} points)", attribute="curveVertexCounts", **where)
    b, p = int(counts.size), int(counts[0])
    guides = W.from_target_points(points, tgt).reshape(b, p, 3)
    api = UsdGeom.PrimvarsAPI(prim)

    def primvar(spec) -> np.ndarray:
        pv = api.GetPrimvar(spec.name)
        if not pv or not pv.HasValue():
            raise FileFormatError("required bundle attribute is missing", attribute=f"primvars:{spec.name}", **where)
        attr = pv.GetAttr()
        if not pv.GetTypeName().isArray:
            return np.array(read_value(attr, None, **where))
        kind = VEC3 if spec.width == 3 else INTS if spec.dtype == np.int32 else FLOATS
        arr = read_array(attr, None, kind, **where).astype(spec.dtype)
        if len(arr) != b:
            raise FileFormatError(f"{len(arr)} values, expected {b} (one per guide)", attribute=attr.GetName(),
                                  **where)
        return arr

    from fhm.io import schema as S

    values = {}
    for spec in S.GROOM_PRIMVARS:
        if spec.field == "color":
            continue
        v = primvar(spec)
        if spec.field == "seed":
            flat = np.asarray(v).reshape(-1)
            if flat.size == 0 or (flat != flat[0]).any():
                raise FileFormatError("the seed differs between guides: a groom has one seed",
                                      attribute=f"primvars:{spec.name}", **where)
            v = int(flat[0])
        elif spec.field == "thickness":
            v = (v.astype(np.float64) * tgt.meters_per_unit).astype(np.float32)
        elif spec.field == "scalp_direction":
            v = W.from_target_directions(v, tgt)
        values[spec.field] = v
    widths = read_array(curves.GetWidthsAttr(), None, FLOATS, **where) if curves.GetWidthsAttr().HasValue() else None
    hair_width = float(np.median(widths)) * tgt.meters_per_unit if widths is not None and widths.size else None
    try:
        return Groom(guides, **values, **({} if hair_width is None else {"hair_width": hair_width}),
                     shape=_shape(api, b, tgt, where), head=_head(stage, tgt))
    except ValidationError as exc:
        raise FileFormatError(exc.message, attribute=S.MODEL_ATTRIBUTE.get(exc.attribute, exc.attribute),
                              index=exc.index, **where) from None


def _shape(api: UsdGeom.PrimvarsAPI, b: int, tgt: T.Target, where: dict) -> np.ndarray | None:
    """The fractional-shape modes from the ``fhm:shape<r>k<q>`` primvars, or None."""
    found = {}
    for pv in api.GetPrimvarsWithValues():
        m = _SHAPE.match(pv.GetAttr().GetName())
        if m:
            arr = read_array(pv.GetAttr(), None, VEC3, **where)
            if len(arr) != b:
                raise FileFormatError(f"{len(arr)} values, expected {b} (one per guide)",
                                      attribute=pv.GetAttr().GetName(), **where)
            found[int(m.group(1)), int(m.group(2))] = arr
    if not found:
        return None
    r = 1 + max(k[0] for k in found)
    q = 1 + max(k[1] for k in found)
    missing = [(i, j) for i in range(r) for j in range(q) if (i, j) not in found]
    if missing:
        i, j = missing[0]
        raise FileFormatError(f"shape mode {i} knot {j} is missing ({len(found)} of {r * q} shape primvars)",
                              attribute=f"primvars:{T.shape_primvar(i, j)}", **where)
    shape = np.stack([np.stack([found[i, j] for j in range(q)], axis=1) for i in range(r)], axis=1)
    return (shape.astype(np.float64) * tgt.meters_per_unit).astype(np.float32)  # local-frame lengths: units only


def _head(stage: Usd.Stage, tgt: T.Target) -> Head | None:
    prim = stage.GetPrimAtPath(f"/{T.ROOT}/{T.HEAD}")
    if not prim or not prim.IsA(UsdGeom.Mesh):
        return None
    mesh = UsdGeom.Mesh(prim)
    where = dict(file=stage.GetRootLayer().identifier, prim=str(prim.GetPath()))
    verts = W.from_target_points(read_array(mesh.GetPointsAttr(), None, VEC3, **where), tgt)
    faces = read_array(mesh.GetFaceVertexIndicesAttr(), None, INTS, **where)
    if faces.size % 3:
        return None  # not the triangle mesh the exporter writes: the groom is read without its head
    radii, center = (prim.GetAttribute(n) for n in (T.ELLIPSOID_RADII, T.ELLIPSOID_CENTER))
    ellipsoid = {}
    if radii and radii.HasValue() and center and center.HasValue():
        r = np.array(read_value(radii, None, **where), np.float64) * tgt.meters_per_unit
        c = W.from_target_points(np.array(read_value(center, None, **where), np.float32)[None], tgt)[0]
        if tgt.up_axis == "Z":
            r = r[[0, 2, 1]]
        ellipsoid = dict(ellipsoid_radii=r.astype(np.float32), ellipsoid_center=c)
    try:
        return Head(verts, faces.reshape(-1, 3), **ellipsoid)
    except ValidationError:
        return None
