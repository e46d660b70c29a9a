"""Pipeline USD writer: a Groom (expanded) or Strands -> BasisCurves the target DCC reads well.

Layout (every target)::

    #usda 1.0  (metersPerUnit, upAxis: the target's; defaultPrim = "Groom";
                customLayerData: fhm:exportTarget, fhm:exporter)
    def Xform "Groom"                 (unreal: prepend apiSchemas = ["GroomAPI"])
        def BasisCurves "Hair"        every hair, guides included (linear, nonperiodic)
            point3f[] points; float[] widths (diameters, vertex); float3[] extent (with widths)
            int[] primvars:fhm:bundleId, bool[] primvars:fhm:isGuide, color3f[] displayColor (uniform)
            customData: fhm:hairWidthMeters
        def BasisCurves "Guides"      one guide per bundle (copies of Hair's guide curves)
            rel fhm:guidesOf = </Groom/Hair>   (fhm.io.load skips the copies)
            uniform primvars fhm:branchCount, fhm:thickness, fhm:randomness, fhm:scalpDirection,
            fhm:seed (constant; blender, houdini: uniform int[]), fhm:bundleId, displayColor; in the
            target's frame: thickness in its units, scalpDirection turned to its up axis; a fractional-
            shape groom also float3[] fhm:shape<r>k<q> per mode r and knot q (target units)
            houdini: point3f[] primvars:rest (vertex); generic: purpose = "guide"
        def Mesh "Head"               the head (Houdini's skin), unless head=False; an analytic head also
                                      float3 fhm:ellipsoidRadii, fhm:ellipsoidCenter (target frame)
    unreal, on both curves prims: uniform int[] groom_guide, groom_group_id, groom_id,
    groom_clumpid and texCoord2f[] groom_root_uv.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom, Vt

import fhm
from fhm.errors import FileFormatError, ValidationError
from fhm.io.usd import USD_SUFFIXES, export_layer
from fhm.model import Groom, Head, Strands

from . import targets as T

DEFAULT_COLOR = (0.055, 0.032, 0.018)
"""displayColor of hair without a colour (fhm's default dark brown, linear RGB)."""

DEFAULT_FPS = 24.0


# --------------------------------------------------------------------------------------------
# input -> explicit hair per frame
# --------------------------------------------------------------------------------------------
class _Frame:
    """One frame of explicit hair in fhm's frame (object space, metres, Y up) plus its bundles.

    strands : every hair (guides included), per bundle its guide first
    guides : (G,) indices into strands of the guide hairs
    groom : the Groom it was expanded from, or None for Strands input
    """

    def __init__(self, obj: Groom | Strands, space: str, camera) -> None:
        if isinstance(obj, Groom):
            self.groom = obj
            self.strands = fhm.generate.expand(obj, space=space, camera=camera)
        elif isinstance(obj, Strands):
            self.groom = None
            self.strands = obj
        else:
            raise ValidationError(f"can export a Groom, Strands or a sequence of them (frames), "
                                  f"got {type(obj).__name__}", attribute="obj")
        self.guides = np.flatnonzero(self.strands.is_guide)

    def bundle_colors(self) -> np.ndarray:
        """(N,) hair colours: the groom's colour of each hair's bundle, else DEFAULT_COLOR."""
        n = self.strands.n_strands
        if self.groom is None or self.groom.color is None:
            return np.tile(np.asarray(DEFAULT_COLOR, np.float32), (n, 1))
        return self.groom.color[self.strands.bundle_id]


def _as_frames(obj) -> tuple[list, bool]:
    """(frames, animated). A Groom/Strands is one static frame; anything else is a sequence of
    frames - a list/tuple, or an object with a ``frames`` attribute (sequence, or a method
    returning one), which is how a future ``fhm.animate.Animation`` (per-frame guides) plugs in."""
    if isinstance(obj, (Groom, Strands)):
        return [obj], False
    frames = getattr(obj, "frames", obj)
    if callable(frames):
        frames = frames()
    if isinstance(frames, (str, bytes)) or not hasattr(frames, "__iter__"):
        raise ValidationError(f"can export a Groom, Strands or a sequence of them (frames), got {type(obj).__name__}",
                              attribute="obj")
    frames = list(frames)
    if not frames:
        raise ValidationError("no frames to export", attribute="obj")
    for i, f in enumerate(frames):
        if not isinstance(f, (Groom, Strands)):
            raise ValidationError(f"frame {i} is a {type(f).__name__}, not a Groom or Strands", attribute="obj",
                                  index=i)
    return frames, True


def _check_same_topology(frames: list[_Frame]) -> None:
    first = frames[0]
    for i, f in enumerate(frames[1:], 1):
        s, s0 = f.strands, first.strands
        if (s.n_strands != s0.n_strands or not np.array_equal(s.counts, s0.counts)
                or not np.array_equal(s.bundle_id, s0.bundle_id) or not np.array_equal(f.guides, first.guides)):
            raise ValidationError(f"frame {i} has other hairs than frame 0 ({s.n_strands} vs {s0.n_strands} hairs, "
                                  "or other point counts or bundles): every frame needs the same topology",
                                  attribute="obj", index=i)


# --------------------------------------------------------------------------------------------
# fhm frame -> target frame
# --------------------------------------------------------------------------------------------
def to_target_points(points: np.ndarray, target: T.Target) -> np.ndarray:
    """(M, 3) float32 metres, Y up -> the target's units and up axis, float32.

    Z up: (x, y, z) -> (x, -z, y) (+90 degrees about X; fhm.io turns it back). Units: divided by
    ``metersPerUnit`` in float64, rounded once to float32.
    """
    p = np.asarray(points, np.float32)
    if target.up_axis == "Z":
        p = np.stack([p[:, 0], -p[:, 2], p[:, 1]], axis=1)
    if target.meters_per_unit != 1.0:
        p = (p.astype(np.float64) / target.meters_per_unit).astype(np.float32)
    return np.ascontiguousarray(p, np.float32)


def to_target_directions(directions: np.ndarray, target: T.Target) -> np.ndarray:
    """(B, 3) unit vectors in fhm's frame (Y up) -> the target's up axis (the rotation of
    :func:`to_target_points`, without the units: a direction has none), float32."""
    d = np.asarray(directions, np.float32).reshape(-1, 3)
    if target.up_axis == "Z":
        d = np.stack([d[:, 0], -d[:, 2], d[:, 1]], axis=1)
    return np.ascontiguousarray(d, np.float32)


def from_target_points(points: np.ndarray, target: T.Target, meters_per_unit: float | None = None) -> np.ndarray:
    """The inverse of :func:`to_target_points`: the target's units and up axis -> metres, Y up."""
    mpu = target.meters_per_unit if meters_per_unit is None else meters_per_unit
    p = np.asarray(points, np.float64).reshape(-1, 3)
    if target.up_axis == "Z":
        p = np.stack([p[:, 0], p[:, 2], -p[:, 1]], axis=1)
    return (p * mpu).astype(np.float32)


def from_target_directions(directions: np.ndarray, target: T.Target) -> np.ndarray:
    """The inverse of :func:`to_target_directions`."""
    d = np.asarray(directions, np.float32).reshape(-1, 3)
    if target.up_axis == "Z":
        d = np.stack([d[:, 0], d[:, 2], -d[:, 1]], axis=1)
    return np.ascontiguousarray(d, np.float32)


BUNDLE_CONVERSIONS = {"thickness": "length", "scalp_direction": "direction"}
"""How a bundle attribute changes with the target's frame: a length takes its units (thickness is a
root spread in stage units), a direction its up axis; the others (counts, angles, the seed) neither."""


def to_target_attribute(field: str, values, target: T.Target):
    """A Groom bundle attribute ``field`` in the target's frame (:data:`BUNDLE_CONVERSIONS`)."""
    kind = BUNDLE_CONVERSIONS.get(field)
    if kind == "length":
        return to_target_lengths(values, target)
    if kind == "direction":
        return to_target_directions(values, target)
    return values


def to_target_lengths(values: np.ndarray, target: T.Target) -> np.ndarray:
    """Lengths (widths) in metres -> the target's units, float32 (same rounding as the points)."""
    v = np.asarray(values, np.float32)
    if target.meters_per_unit != 1.0:
        v = (v.astype(np.float64) / target.meters_per_unit).astype(np.float32)
    return v


def extent(points: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """(2, 3) float32 bounds of points grown by half their widths, rounded outwards."""
    p = np.asarray(points, np.float64)
    h = 0.5 * np.asarray(widths, np.float64)[:, None]
    lo64, hi64 = (p - h).min(axis=0), (p + h).max(axis=0)
    lo, hi = lo64.astype(np.float32), hi64.astype(np.float32)
    lo = np.where(lo > lo64, np.nextafter(lo, np.float32(-np.inf)), lo)
    hi = np.where(hi < hi64, np.nextafter(hi, np.float32(np.inf)), hi)
    return np.stack([lo, hi]).astype(np.float32)


def root_uv(roots: np.ndarray, head: Head | None) -> np.ndarray:
    """(N, 2) float32 UV of each hair root on the head, for ``groom_root_uv``.

    Spherical coordinates of the root about the head's centre (the ellipsoid's, scaled by its
    radii, when analytic; else the mean head vertex; else the mean root), matching the
    longitude/latitude layout of :meth:`fhm.model.Head.ellipsoid`: u = 0.5 + atan2(x, z) / 2pi,
    v = 0.5 + asin(y) / pi, both in [0, 1].
    """
    r = np.asarray(roots, np.float64)
    if head is not None and head.is_ellipsoid:
        d = (r - head.ellipsoid_center) / head.ellipsoid_radii
    else:
        center = head.vertices.mean(axis=0) if head is not None else r.mean(axis=0)
        d = r - center
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    d = np.divide(d, norm, out=np.zeros_like(d), where=norm > 0)
    u = 0.5 + np.arctan2(d[:, 0], d[:, 2]) / (2.0 * math.pi)
    v = 0.5 + np.arcsin(np.clip(d[:, 1], -1.0, 1.0)) / math.pi
    return np.clip(np.stack([u, v], axis=1), 0.0, 1.0).astype(np.float32)


# --------------------------------------------------------------------------------------------
# authoring
# --------------------------------------------------------------------------------------------
def _vt(type_name: Sdf.ValueTypeName, value):
    scalar = type_name.scalarType
    if not type_name.isArray:
        return int(value) if scalar == Sdf.ValueTypeNames.Int else float(value)
    v = np.ascontiguousarray(value)
    if scalar in (Sdf.ValueTypeNames.Int,):
        return Vt.IntArray.FromNumpy(v.astype(np.int32))
    if scalar == Sdf.ValueTypeNames.Bool:
        return Vt.BoolArray.FromNumpy(v.astype(np.bool_))
    if scalar == Sdf.ValueTypeNames.Float:
        return Vt.FloatArray.FromNumpy(v.astype(np.float32))
    if v.ndim == 2 and v.shape[1] == 2:
        return Vt.Vec2fArray.FromNumpy(v.astype(np.float32))
    return Vt.Vec3fArray.FromNumpy(v.astype(np.float32).reshape(-1, 3))


def _author(attr: Usd.Attribute, values: list, times: list[float] | None) -> None:
    """Set one value (default time) when every frame has the same, else one time sample per frame."""
    type_name = attr.GetTypeName()
    if times is None or all(np.array_equal(values[0], v) for v in values[1:]):
        attr.Set(_vt(type_name, values[0]))
        return
    for t, v in zip(times, values):
        attr.Set(_vt(type_name, v), Usd.TimeCode(t))


def _primvar(curves: UsdGeom.BasisCurves, spec: T.Primvar, values: list, times) -> None:
    pv = UsdGeom.PrimvarsAPI(curves).CreatePrimvar(spec.name, spec.types[0], spec.interpolations[0])
    _author(pv.GetAttr(), values, times)


def _define_curves(stage, path, counts, points: list, widths: list, times) -> UsdGeom.BasisCurves:
    curves = UsdGeom.BasisCurves.Define(stage, path)
    curves.CreateTypeAttr(UsdGeom.Tokens.linear)
    curves.CreateWrapAttr(UsdGeom.Tokens.nonperiodic)
    curves.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(np.ascontiguousarray(counts, np.int32)))
    _author(curves.CreatePointsAttr(), points, times)
    _author(curves.CreateWidthsAttr(), widths, times)
    curves.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    _author(curves.CreateExtentAttr(), [extent(p, w) for p, w in zip(points, widths)], times)
    return curves


def _record_hair_width(prim: Usd.Prim, widths_m: np.ndarray) -> None:
    w = np.asarray(widths_m, np.float32)
    if w.size and (w == w[0]).all():
        prim.SetCustomDataByKey(T.HAIR_WIDTH_KEY, float(w[0]))


def _write_head(stage: Usd.Stage, head: Head, target: T.Target) -> None:
    mesh = UsdGeom.Mesh.Define(stage, f"/{T.ROOT}/{T.HEAD}")
    verts = to_target_points(head.vertices, target)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(verts))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(head.faces), 3, np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.ascontiguousarray(head.faces.reshape(-1), np.int32)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(extent(verts, np.zeros(len(verts), np.float32))))
    if head.is_ellipsoid:  # the analytic head, in the target's frame: object-space expansion keeps roots on it
        prim = mesh.GetPrim()
        radii = to_target_lengths(head.ellipsoid_radii, target)
        if target.up_axis == "Z":
            radii = radii[[0, 2, 1]]  # Y-up (x, y, z) semi-axes lie along Z-up (x, z, y)
        center = to_target_points(np.asarray(head.ellipsoid_center, np.float32)[None], target)[0]
        prim.CreateAttribute(T.ELLIPSOID_RADII, Sdf.ValueTypeNames.Float3).Set(tuple(map(float, radii)))
        prim.CreateAttribute(T.ELLIPSOID_CENTER, Sdf.ValueTypeNames.Float3).Set(tuple(map(float, center)))


def write_stage(obj, target: str = "generic", *, space: str = "object", camera=None, head: bool = True,
                fps: float | None = None, start_frame: float | None = None) -> Usd.Stage:
    """Author ``obj`` as a pipeline stage for ``target`` on a new in-memory stage (see :func:`export`)."""
    tgt = T.get_target(target)
    if space not in ("object", "screen"):
        raise ValidationError(f"must be 'object' or 'screen', got {space!r}", attribute="space")
    raw, animated = _as_frames(obj)
    frames = [_Frame(f, space, camera) for f in raw]
    _check_same_topology(frames)
    if start_frame is None:
        start_frame = float(getattr(obj, "start_frame", 1.0))
    times = [float(start_frame) + i for i in range(len(frames))] if animated else None
    f0 = frames[0]
    s0 = f0.strands

    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageMetersPerUnit(stage, tgt.meters_per_unit)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if tgt.up_axis == "Z" else UsdGeom.Tokens.y)
    layer = stage.GetRootLayer()
    layer.customLayerData = {T.TARGET_KEY: tgt.name, T.EXPORTER_KEY: f"usd_exporters (fhm {fhm.__version__})"}
    if animated:
        rate = float(fps if fps is not None else getattr(obj, "fps", DEFAULT_FPS))
        stage.SetTimeCodesPerSecond(rate)
        stage.SetFramesPerSecond(rate)
        stage.SetStartTimeCode(times[0])
        stage.SetEndTimeCode(times[-1])
    root = UsdGeom.Xform.Define(stage, f"/{T.ROOT}")
    stage.SetDefaultPrim(root.GetPrim())
    if tgt.unreal_primvars:
        root.GetPrim().AddAppliedSchema(T.GROOM_API)  # not registered in pxr: authored as apiSchemas metadata

    colors = f0.bundle_colors()
    n, g = s0.n_strands, len(f0.guides)
    group_head = f0.groom.head if f0.groom is not None else s0.head

    # -- every hair ------------------------------------------------------------------------
    pts = [to_target_points(f.strands.flat_points, tgt) for f in frames]
    wid = [to_target_lengths(f.strands.widths, tgt) for f in frames]
    hair = _define_curves(stage, f"/{T.ROOT}/{T.HAIR}", s0.counts, pts, wid, times)
    _record_hair_width(hair.GetPrim(), s0.widths)
    _primvar(hair, T.BUNDLE_ID, [s0.bundle_id], None)
    _primvar(hair, T.IS_GUIDE, [s0.is_guide], None)
    _primvar(hair, T.DISPLAY_COLOR, [colors], None)
    roots = s0.flat_points[s0.offsets[:-1]]
    if tgt.unreal_primvars:
        _unreal(hair, guide=np.zeros(n, np.int32), ids=np.arange(n), clump=s0.bundle_id,
                uv=root_uv(roots, group_head))

    # -- the guides, again, for the DCC ----------------------------------------------------
    if g:
        starts, stops = s0.offsets[f0.guides], s0.offsets[f0.guides + 1]
        sel = np.concatenate([np.arange(a, b) for a, b in zip(starts, stops)])
        gp = [p[sel] for p in pts]
        gw = [w[sel] for w in wid]
        guides = _define_curves(stage, f"/{T.ROOT}/{T.GUIDES}", s0.counts[f0.guides], gp, gw, times)
        gprim = guides.GetPrim()
        gprim.CreateRelationship(T.GUIDES_OF, custom=True).SetTargets([hair.GetPath()])
        if tgt.guides_purpose != UsdGeom.Tokens.default_:
            guides.CreatePurposeAttr(tgt.guides_purpose)
        _record_hair_width(gprim, s0.widths[sel])
        _primvar(guides, T.BUNDLE_ID, [s0.bundle_id[f0.guides]], None)
        _primvar(guides, T.DISPLAY_COLOR, [colors[f0.guides]], None)
        if f0.groom is not None:
            for field, spec in T.BUNDLE_ATTRIBUTES:
                values = [to_target_attribute(field, getattr(f.groom, field), tgt) for f in frames]
                if field == "seed":
                    if tgt.constants_as_arrays:
                        spec = T.Primvar(spec.name, (Sdf.ValueTypeNames.IntArray,), (UsdGeom.Tokens.uniform,))
                        values = [np.full(g, v, np.int32) for v in values]
                _primvar(guides, spec, values, times)
            _shape_primvars(guides, frames, tgt, times)
        if tgt.rest:
            _primvar(guides, T.REST, [gp[0]], None)
        if tgt.unreal_primvars:
            _unreal(guides, guide=np.ones(g, np.int32), ids=f0.guides, clump=s0.bundle_id[f0.guides],
                    uv=root_uv(roots[f0.guides], group_head))

    if head and group_head is not None:
        _write_head(stage, group_head, tgt)
    return stage


def _shape_primvars(guides: UsdGeom.BasisCurves, frames: list, tgt: T.Target, times) -> None:
    """The fractional-shape modes (``Groom.shape``), one uniform float3[] per mode and knot
    (``fhm:shape<r>k<q>``: every DCC reads a per-curve vector; the native file's single elementSize
    primvar is not one Blender or Houdini imports), lengths in the target's units; components along
    the guide's tangent and across it, in fhm's frame (:mod:`fhm.generate.shape`)."""
    shape = frames[0].groom.shape
    if shape is None:
        return
    for r in range(shape.shape[1]):
        for q in range(shape.shape[2]):
            spec = T.Primvar(T.shape_primvar(r, q), (Sdf.ValueTypeNames.Float3Array,), (UsdGeom.Tokens.uniform,),
                             prims=(T.GUIDES,))
            _primvar(guides, spec, [to_target_lengths(f.groom.shape[:, r, q], tgt) for f in frames], times)


def _unreal(curves, *, guide, ids, clump, uv) -> None:
    _primvar(curves, T.GROOM_GUIDE, [guide], None)
    _primvar(curves, T.GROOM_GROUP_ID, [np.zeros(len(guide), np.int32)], None)
    _primvar(curves, T.GROOM_ID, [np.asarray(ids, np.int32)], None)
    _primvar(curves, T.GROOM_CLUMPID, [np.asarray(clump, np.int32)], None)
    _primvar(curves, T.GROOM_ROOT_UV, [uv], None)


def export(obj, path: str | os.PathLike, target: str = "generic", *, space: str = "object", camera=None,
           head: bool = True, fps: float | None = None, start_frame: float | None = None) -> Path:
    """Write ``obj`` as pipeline-ready USD for ``target``, atomically; returns the path.

    Parameters
    ----------
    obj : Groom, Strands, or a sequence of them
        A Groom is expanded (:func:`fhm.generate.expand`, ``space``) into every hair; Strands are
        written as they are (their guides are the hairs with ``is_guide``). A sequence of Grooms
        or Strands with the same topology - or an object with a ``frames`` attribute holding one,
        such as a future ``fhm.animate.Animation`` - gives time-sampled ``points`` and
        ``extent`` (and bundle attributes where they change, e.g. randomness), one frame per
        time code from ``start_frame``.
    path : str or PathLike
        ``.usda``, ``.usdc`` or ``.usd``.
    target : {"generic", "blender", "houdini", "unreal"}
        See :data:`usd_exporters.targets.TARGETS` and the module notes of
        :mod:`usd_exporters.writer` for what each gets.
    space : {"object", "screen"}
        Expansion space of a Groom (object: view-independent, the default for export).
    camera : fhm.render.Camera, optional
        The view of screen-space expansion.
    head : bool
        Write the head mesh (default True).
    fps : float, optional
        Time codes per second of an animation (default ``obj.fps`` or 24).
    start_frame : float
        Time code of the first frame of an animation (default: the animation's own ``start_frame``, else 1).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    fhm.FhmError
        Unknown target or suffix, frames of differing topology, unwritable path.
    """
    path = Path(path)
    if path.suffix.lower() not in USD_SUFFIXES:
        raise FileFormatError(f"cannot export as '{path.suffix}': use one of {', '.join(USD_SUFFIXES)}",
                              file=str(path))
    stage = write_stage(obj, target, space=space, camera=camera, head=head, fps=fps, start_frame=start_frame)
    export_layer(stage.GetRootLayer(), path)
    return path
