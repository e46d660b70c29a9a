"""Native USD storage of Grooms and Strands, and generic import of third-party BasisCurves.

Writers author a stage following :mod:`fhm.io.schema`; readers validate everything they take
from a file (topology, primvar sizes and interpolation, types, values) and raise
:class:`fhm.errors.FhmError` subclasses naming the file, prim, attribute and index.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from pxr import Sdf, Tf, Usd, UsdGeom, Vt

from .._files import atomic_path
from ..errors import FhmError, FileFormatError, SchemaVersionError, ValidationError
from ..model import DEFAULT_HAIR_WIDTH, Animation, Groom, Head, Strands
from ..model._validate import first_index
from . import formats
from . import schema as S

USD_SUFFIXES = formats.USD.suffixes

_VT = {np.int32: Vt.IntArray, np.float32: Vt.FloatArray, np.bool_: Vt.BoolArray}


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------
def new_stage() -> Usd.Stage:
    """An empty in-memory stage with fhm's stage metadata (metres, Y up, schema version)."""
    stage = Usd.Stage.CreateInMemory()
    _author_stage_metadata(stage)
    return stage


def _author_stage_metadata(stage: Usd.Stage) -> None:
    UsdGeom.SetStageMetersPerUnit(stage, S.METERS_PER_UNIT)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    layer = stage.GetRootLayer()
    data = dict(layer.customLayerData)
    data[S.SCHEMA_VERSION_KEY] = S.SCHEMA_VERSION
    layer.customLayerData = data


def write_stage(obj: Groom | Strands | Animation, stage: Usd.Stage | None = None) -> Usd.Stage:
    """Author ``obj`` (Groom, Strands or Animation) on ``stage`` (a new in-memory stage by default).

    Returns the stage. The layout is the native schema (:mod:`fhm.io.schema`). An Animation is
    its rest groom (default values) plus time samples: guide ``points`` and ``extent`` at every
    frame, ``primvars:fhm:randomness`` at every frame when it changes; the stage's
    ``timeCodesPerSecond``/``framesPerSecond`` are the animation's fps and its start/end time
    codes its first and last frame.
    """
    if stage is None:
        stage = new_stage()
    else:
        _author_stage_metadata(stage)
    root = UsdGeom.Xform.Define(stage, f"/{S.ROOT}")
    stage.SetDefaultPrim(root.GetPrim())
    if isinstance(obj, Animation):
        _write_groom(stage, obj.groom)
        _write_frames(stage, obj)
    elif isinstance(obj, Groom):
        _write_groom(stage, obj)
    elif isinstance(obj, Strands):
        _write_strands(stage, obj)
    else:
        raise ValidationError(f"can only save a Groom, Strands or Animation, got {type(obj).__name__}")
    if obj.head is not None:
        _write_head(stage, obj.head)
    return stage


def _write_head(stage: Usd.Stage, head: Head) -> None:
    mesh = UsdGeom.Mesh.Define(stage, f"/{S.ROOT}/{S.HEAD}")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(head.vertices))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(head.faces), 3, np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(head.faces.reshape(-1)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(_extent(head.vertices, 0.0)))
    if head.is_ellipsoid:
        prim = mesh.GetPrim()
        prim.CreateAttribute(S.ELLIPSOID_RADII, Sdf.ValueTypeNames.Float3).Set(tuple(map(float, head.ellipsoid_radii)))
        prim.CreateAttribute(S.ELLIPSOID_CENTER, Sdf.ValueTypeNames.Float3).Set(
            tuple(map(float, head.ellipsoid_center)))


def _extent(points: np.ndarray, half_width: float) -> np.ndarray:
    lo = points.min(axis=0) - half_width
    hi = points.max(axis=0) + half_width
    return np.stack([lo, hi]).astype(np.float32)


def _define_curves(stage, name, flat_points, counts, widths) -> UsdGeom.BasisCurves:
    curves = UsdGeom.BasisCurves.Define(stage, f"/{S.ROOT}/{name}")
    curves.CreateTypeAttr(UsdGeom.Tokens.linear)
    curves.CreateWrapAttr(UsdGeom.Tokens.nonperiodic)
    curves.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(np.ascontiguousarray(counts, np.int32)))
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(flat_points))
    widths = np.asarray(widths, np.float32)
    if widths.size == 1 or (widths == widths.flat[0]).all():
        curves.CreateWidthsAttr(Vt.FloatArray([float(widths.flat[0])]))
        curves.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    else:
        curves.CreateWidthsAttr(Vt.FloatArray.FromNumpy(widths))
        curves.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    curves.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(_extent(flat_points, 0.5 * float(widths.max()))))
    return curves


def _set_primvar(prim_api: UsdGeom.PrimvarsAPI, spec: S.PrimvarSpec, value) -> None:
    pv = prim_api.CreatePrimvar(spec.name, spec.type_name, spec.interpolation)
    if not spec.is_array:
        pv.Set(int(value))
    elif spec.width == 3:
        pv.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(value, np.float32)))
    else:
        pv.Set(_VT[spec.dtype].FromNumpy(np.ascontiguousarray(value, spec.dtype)))


def _write_groom(stage: Usd.Stage, groom: Groom) -> None:
    b, p = groom.n_bundles, groom.points_per_guide
    curves = _define_curves(stage, S.GUIDES, groom.guides.reshape(-1, 3), np.full(b, p, np.int32),
                            np.float32(groom.hair_width))
    api = UsdGeom.PrimvarsAPI(curves)
    for spec in S.GROOM_PRIMVARS:
        value = getattr(groom, spec.field)
        if value is not None:
            _set_primvar(api, spec, value)


def _write_frames(stage: Usd.Stage, anim: Animation) -> None:
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath(f"/{S.ROOT}/{S.GUIDES}"))
    points, extent = curves.GetPointsAttr(), curves.GetExtentAttr()
    half = 0.5 * anim.groom.hair_width
    times = anim.time_codes
    for t, pts in zip(times, anim.points):
        flat = pts.reshape(-1, 3)
        points.Set(Vt.Vec3fArray.FromNumpy(flat), Usd.TimeCode(float(t)))
        extent.Set(Vt.Vec3fArray.FromNumpy(_extent(flat, half)), Usd.TimeCode(float(t)))
    if (anim.randomness != anim.groom.randomness).any():
        pv = UsdGeom.PrimvarsAPI(curves).GetPrimvar(_RANDOMNESS.name)
        for t, r in zip(times, anim.randomness):
            pv.Set(Vt.FloatArray.FromNumpy(r), Usd.TimeCode(float(t)))
    stage.SetTimeCodesPerSecond(anim.fps)
    stage.SetFramesPerSecond(anim.fps)
    stage.SetStartTimeCode(float(times[0]))
    stage.SetEndTimeCode(float(times[-1]))


_RANDOMNESS = next(spec for spec in S.GROOM_PRIMVARS if spec.field == "randomness")


def _write_strands(stage: Usd.Stage, strands: Strands) -> None:
    curves = _define_curves(stage, S.STRANDS, strands.flat_points, strands.counts, strands.widths)
    api = UsdGeom.PrimvarsAPI(curves)
    for spec in S.STRANDS_PRIMVARS:
        _set_primvar(api, spec, getattr(strands, spec.field))


def save(obj: Groom | Strands | Animation, path: str | os.PathLike) -> Path:
    """Write ``obj`` to ``path`` (.usda text, .usdc or .usd binary crate; .hair for Strands), atomically.

    The format comes from the suffix (:func:`fhm.io.formats.format_for`, mode "write"); one that
    cannot hold ``obj`` (a Groom as .hair) or that fhm only reads (.tfx) is a FileFormatError.
    The file is written to a temporary file beside ``path`` and renamed over it, so a
    failed or interrupted write never leaves a half-written file. Returns the path.
    """
    path = Path(path)
    return formats.format_for(path, "write", obj).write(obj, path)


def export_layer(layer: Sdf.Layer, path: str | os.PathLike) -> None:
    """Export ``layer`` to ``path`` atomically (temp file with the same suffix + rename)."""
    with atomic_path(path) as tmp:
        try:
            ok = layer.Export(str(tmp))
        except Tf.ErrorException as exc:
            raise FileFormatError(f"USD could not write the file: {_tf_message(exc)}", file=str(path)) from None
        if not ok:
            raise FileFormatError("USD could not write the file", file=str(path))


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------
def _tf_message(exc: Exception) -> str:
    """The human part of a Tf.ErrorException ("... : 'the message'")."""
    text = str(exc).strip()
    if " : '" in text:
        text = text.split(" : '", 1)[1].rstrip("'").strip()
    return " ".join(text.split())


def _check_readable(path: Path, what: str = "a file") -> None:
    name = str(path)
    if not path.exists():
        raise FileFormatError("no such file", file=name)
    if path.is_dir():
        raise FileFormatError(f"is a directory, not {what}", file=name)
    if not os.access(path, os.R_OK):
        raise FileFormatError("permission denied", file=name)


def open_stage(path: str | os.PathLike) -> Usd.Stage:
    """Open a USD file as a stage, or raise FileFormatError saying why it cannot be read."""
    path = Path(path)
    name = str(path)
    _check_readable(path, "a USD file")
    formats.format_for(path, "stage")
    resolved = str(path.resolve())
    try:
        layer = Sdf.Layer.Find(resolved)
        if layer is not None:
            layer.Reload(True)  # the file may have been rewritten since it was last opened
        else:
            layer = Sdf.Layer.FindOrOpen(resolved)
    except Tf.ErrorException as exc:
        raise FileFormatError(f"not a readable USD file: {_tf_message(exc)}", file=name) from None
    if layer is None:
        raise FileFormatError("not a USD file (neither usda text nor usdc crate)", file=name)
    try:
        return Usd.Stage.Open(layer)
    except Tf.ErrorException as exc:
        raise FileFormatError(f"USD could not open the stage: {_tf_message(exc)}", file=name) from None


def load(path: str | os.PathLike, *, convert_units: bool = True) -> Groom | Strands:
    """Read a Groom or Strands from a USD file (or, by suffix, a .hair or .tfx hair file).

    The format comes from the suffix (:data:`fhm.io.formats.FORMATS`); an unknown one is a
    FileFormatError listing every suffix fhm reads.

    Native fhm files (``fhm:schemaVersion`` in the layer metadata) give a Groom (a
    ``Guides`` prim) or Strands (a ``Strands`` prim). Any other USD file with BasisCurves is
    imported as Strands: every linear BasisCurves prim on the stage, world transforms applied,
    and - when ``convert_units`` - converted to fhm's metres and Y-up. A prim whose
    ``fhm:guidesOf`` relationship targets another BasisCurves prim of the stage holds copies of
    that prim's guides (usd_exporters' pipeline files) and is skipped, so each hair is read once. Cubic or periodic
    curves are refused with a FileFormatError (resample them to linear first).
    ``.hair`` (cyHair, :func:`fhm.io.cyhair.read_hair`: no units in the format, read as they are)
    and ``.tfx`` (TressFX 3/4, :func:`fhm.io.tfx.read_tfx`: centimetres, converted to metres when
    ``convert_units``) give Strands.

    Raises
    ------
    FileFormatError, SchemaVersionError, ValidationError
        With the file, prim, attribute and index (or byte offset) of the first problem found.
    """
    _check_readable(Path(path))
    return formats.format_for(path, "read").read(path, convert_units=convert_units)


def read_stage(stage: Usd.Stage, *, source: str | None = None, convert_units: bool = True) -> Groom | Strands:
    """Read a Groom or Strands from an open stage (see :func:`load`). ``source`` names it in errors."""
    source = source or stage.GetRootLayer().identifier
    version = _schema_version(stage, source)
    if version is None:
        return _read_foreign(stage, source, convert_units)
    root = stage.GetDefaultPrim() or stage.GetPrimAtPath(f"/{S.ROOT}")
    if not root or not root.IsValid():
        raise FileFormatError(f"native fhm file without a default prim or /{S.ROOT}", file=source)
    mpu = UsdGeom.GetStageMetersPerUnit(stage)
    up = UsdGeom.GetStageUpAxis(stage)
    if abs(mpu - S.METERS_PER_UNIT) > 1e-9 or up != S.UP_AXIS:
        raise FileFormatError(
            f"native fhm files are in metres with Y up; this one has metersPerUnit={mpu}, upAxis={up}",
            file=source)
    head = _read_head(root.GetChild(S.HEAD), source)
    guides = root.GetChild(S.GUIDES)
    strands = root.GetChild(S.STRANDS)
    if guides:
        groom = _read_groom(guides, source, head)
        if guides.GetAttribute("points").GetNumTimeSamples():
            return _read_animation(stage, guides, source, groom)
        return groom
    if strands:
        return _read_native_strands(strands, source, head)
    raise FileFormatError(f"native fhm file has neither {root.GetPath()}/{S.GUIDES} nor "
                          f"{root.GetPath()}/{S.STRANDS}", file=source)


def _schema_version(stage: Usd.Stage, source: str) -> int | None:
    data = stage.GetRootLayer().customLayerData
    if S.SCHEMA_VERSION_KEY not in data:
        return None
    version = data[S.SCHEMA_VERSION_KEY]
    if isinstance(version, bool) or not isinstance(version, int) or version != S.SCHEMA_VERSION:
        raise SchemaVersionError(
            f"unknown {S.SCHEMA_VERSION_KEY} {version!r}: this fhm reads version {S.SCHEMA_VERSION} "
            "(upgrade fhm to read newer files)", file=source)
    return version


def _time(attr: Usd.Attribute) -> Usd.TimeCode:
    """Default time when the attribute has a default value, else its first time sample."""
    if not attr.GetNumTimeSamples():
        return Usd.TimeCode.Default()
    source = attr.GetResolveInfo(Usd.TimeCode.Default()).GetSource()
    return Usd.TimeCode.Default() if source == Usd.ResolveInfoSourceDefault else Usd.TimeCode.EarliestTime()


def _get(prim: Usd.Prim, name: str, source: str, *, required: bool = True):
    attr = prim.GetAttribute(name)
    if not attr or not attr.HasValue():
        if required:
            raise FileFormatError("required attribute is missing or has no value", file=source,
                                  prim=str(prim.GetPath()), attribute=name)
        return None
    return attr.Get(_time(attr))


def _read_head(prim: Usd.Prim, source: str) -> Head | None:
    if not prim:
        return None
    where = dict(file=source, prim=str(prim.GetPath()))
    if not prim.IsA(UsdGeom.Mesh):
        raise FileFormatError(f"expected a Mesh, found {prim.GetTypeName() or 'an untyped prim'}", **where)
    verts = np.asarray(_get(prim, "points", source), np.float32)
    fcounts = np.asarray(_get(prim, "faceVertexCounts", source), np.int64)
    findex = np.asarray(_get(prim, "faceVertexIndices", source), np.int64)
    if fcounts.size and (fcounts != 3).any():
        i = int(np.flatnonzero(fcounts != 3)[0])
        raise FileFormatError(f"head faces must be triangles, face {i} has {fcounts[i]} vertices",
                              attribute="faceVertexCounts", index=i, **where)
    if findex.size != 3 * fcounts.size:
        raise FileFormatError(f"{findex.size} indices for {fcounts.size} triangles", attribute="faceVertexIndices",
                              **where)
    radii = _get(prim, S.ELLIPSOID_RADII, source, required=False)
    center = _get(prim, S.ELLIPSOID_CENTER, source, required=False)
    try:
        return Head(verts.reshape(-1, 3), findex.reshape(-1, 3),
                    ellipsoid_radii=None if radii is None else np.asarray(radii),
                    ellipsoid_center=None if center is None else np.asarray(center))
    except ValidationError as exc:
        attr = _HEAD_ATTRIBUTE.get(exc.attribute, exc.attribute)
        raise type(exc)(exc.message, attribute=attr, index=exc.index, **where) from None


_HEAD_ATTRIBUTE = {"vertices": "points", "faces": "faceVertexIndices", "ellipsoid_radii": S.ELLIPSOID_RADII,
                   "ellipsoid_center": S.ELLIPSOID_CENTER}


class _Curves:
    """The validated topology and points of one BasisCurves prim."""

    def __init__(self, prim: Usd.Prim, source: str) -> None:
        self.prim = prim
        self.source = source
        self.where = dict(file=source, prim=str(prim.GetPath()))
        curves = UsdGeom.BasisCurves(prim)
        self.curves = curves
        kind = curves.GetTypeAttr().Get() or UsdGeom.Tokens.cubic
        if kind != UsdGeom.Tokens.linear:
            basis = curves.GetBasisAttr().Get() or UsdGeom.Tokens.bezier
            raise FileFormatError(
                f"cubic curves ({basis}) are not supported: fhm reads linear polylines; resample the "
                "curves to type = \"linear\" first (e.g. in Houdini: Resample SOP; Blender: curve to polyline)",
                attribute="type", **self.where)
        # `basis` is ignored for linear curves, as USD specifies.
        wrap = curves.GetWrapAttr().Get() or UsdGeom.Tokens.nonperiodic
        if wrap != UsdGeom.Tokens.nonperiodic:
            raise FileFormatError(f"wrap = \"{wrap}\" curves are not hair: fhm reads open (nonperiodic) polylines",
                                  attribute="wrap", **self.where)
        counts_attr = curves.GetCurveVertexCountsAttr()
        if not counts_attr.HasValue():
            raise FileFormatError("required attribute is missing or has no value", attribute="curveVertexCounts",
                                  **self.where)
        self.time = _time(curves.GetPointsAttr()) if curves.GetPointsAttr().HasValue() else Usd.TimeCode.Default()
        counts = np.asarray(counts_attr.Get(self.time), np.int64)
        if counts.size == 0:
            raise FileFormatError("no curves (curveVertexCounts is empty)", attribute="curveVertexCounts",
                                  **self.where)
        if (counts < 0).any():
            i = int(np.flatnonzero(counts < 0)[0])
            raise FileFormatError(f"negative vertex count {counts[i]}", attribute="curveVertexCounts", index=i,
                                  **self.where)
        if (counts < 2).any():
            i = int(np.flatnonzero(counts < 2)[0])
            raise FileFormatError(f"linear curves need at least 2 vertices, curve {i} has {counts[i]}",
                                  attribute="curveVertexCounts", index=i, **self.where)
        points_attr = curves.GetPointsAttr()
        if not points_attr.HasValue():
            raise FileFormatError("required attribute is missing or has no value", attribute="points", **self.where)
        points = np.asarray(points_attr.Get(self.time), np.float32)
        expected = curves.ComputeVertexDataSize(self.time)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) != expected:
            raise FileFormatError(
                f"curveVertexCounts sum to {expected} vertices but points has {len(points)}",
                attribute="points", **self.where)
        bad = ~np.isfinite(points)
        if bad.any():
            i = first_index(bad)[0]
            c = int(np.searchsorted(np.cumsum(counts), i, side="right"))
            raise FileFormatError(f"point {i} (curve {c}) is {points[i].tolist()}: NaN or inf",
                                  attribute="points", index=i, **self.where)
        self.counts = counts.astype(np.int32)
        self.points = points
        self.api = UsdGeom.PrimvarsAPI(prim)
        self._check_primvar_sizes()

    def _expected_size(self, interpolation: str) -> int | None:
        c, t = self.curves, self.time
        return {
            UsdGeom.Tokens.constant: 1,
            UsdGeom.Tokens.uniform: c.ComputeUniformDataSize(t),
            UsdGeom.Tokens.vertex: c.ComputeVertexDataSize(t),
            UsdGeom.Tokens.varying: c.ComputeVaryingDataSize(t),
            UsdGeom.Tokens.faceVarying: c.ComputeVaryingDataSize(t),
        }.get(interpolation)

    def _check_size(self, name: str, interpolation: str, size: int, element_size: int = 1) -> None:
        expected = self._expected_size(interpolation)
        if expected is None:
            raise FileFormatError(f"unknown interpolation '{interpolation}'", attribute=name, **self.where)
        if size != expected * element_size:
            fits = self.curves.ComputeInterpolationForSize(size // max(element_size, 1), self.time)
            hint = f" (that size fits '{fits}' interpolation)" if fits else ""
            raise FileFormatError(
                f"{size} values for '{interpolation}' interpolation, expected {expected * element_size}{hint}",
                attribute=name, **self.where)

    def _check_primvar_sizes(self) -> None:
        """Every authored array primvar (and widths) must match its interpolation's size."""
        widths = self.curves.GetWidthsAttr()
        if widths.HasValue():
            w = widths.Get(self.time)
            self._check_size("widths", self.curves.GetWidthsInterpolation(), len(w))
        for pv in self.api.GetPrimvarsWithValues():
            if not pv.GetTypeName().isArray:
                continue
            value = pv.Get(self.time)
            size = len(pv.GetIndices(self.time)) if pv.IsIndexed() else len(value)
            self._check_size(pv.GetName(), pv.GetInterpolation(), size, pv.GetElementSize())

    def widths(self) -> np.ndarray | None:
        """(M,) per-vertex diameters, or None when widths are not authored."""
        attr = self.curves.GetWidthsAttr()
        if not attr.HasValue():
            return None
        w = np.asarray(attr.Get(self.time), np.float32)
        interp = self.curves.GetWidthsInterpolation()
        if interp == UsdGeom.Tokens.constant:
            w = np.full(len(self.points), w[0], np.float32)
        elif interp == UsdGeom.Tokens.uniform:
            w = np.repeat(w, self.counts)
        bad = ~np.isfinite(w) | (w <= 0)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValidationError(f"width {w[i]} must be a positive finite diameter", attribute="widths", index=i,
                                  **self.where)
        return w

    def primvar(self, spec: S.PrimvarSpec, *, required: bool) -> np.ndarray | int | None:
        """The value of a schema primvar, checked for type and interpolation."""
        pv = self.api.GetPrimvar(spec.name)
        where = dict(attribute=spec.attribute, **self.where)
        if not pv or not pv.HasValue():
            if required:
                raise FileFormatError("required primvar is missing", **where)
            return None
        if pv.GetTypeName() != spec.type_name:
            raise FileFormatError(f"has type {pv.GetTypeName()}, expected {spec.type_name}", **where)
        if pv.GetInterpolation() != spec.interpolation:
            raise FileFormatError(f"has interpolation '{pv.GetInterpolation()}', expected '{spec.interpolation}'",
                                  **where)
        value = pv.ComputeFlattened(self.time)
        if not spec.is_array:
            return int(value)
        arr = np.asarray(value, spec.dtype)
        return arr.reshape(-1, 3) if spec.width == 3 else arr

    def located(self, exc: ValidationError) -> FhmError:
        """``exc`` (raised by a model constructor) located in this prim's USD attributes."""
        attr = S.MODEL_ATTRIBUTE.get(exc.attribute, exc.attribute)
        return type(exc)(exc.message, attribute=attr, index=exc.index, **self.where)


def _read_groom(prim: Usd.Prim, source: str, head: Head | None) -> Groom:
    c = _Curves(prim, source)
    if (c.counts != c.counts[0]).any():
        i = int(np.flatnonzero(c.counts != c.counts[0])[0])
        raise FileFormatError(f"all guides of a groom share one point count: curve 0 has {c.counts[0]}, "
                              f"curve {i} has {c.counts[i]}", attribute="curveVertexCounts", index=i, **c.where)
    widths = c.widths()
    if widths is None:
        raise FileFormatError("required attribute is missing or has no value", attribute="widths", **c.where)
    if (widths != widths[0]).any():
        i = int(np.flatnonzero(widths != widths[0])[0])
        raise FileFormatError(f"a groom has one hair width; width {i} is {widths[i]}, width 0 is {widths[0]}",
                              attribute="widths", index=i, **c.where)
    values = {spec.field: c.primvar(spec, required=spec.required) for spec in S.GROOM_PRIMVARS}
    try:
        return Groom(c.points.reshape(len(c.counts), int(c.counts[0]), 3), hair_width=float(widths[0]),
                     head=head, **values)
    except ValidationError as exc:
        raise c.located(exc) from None


def _read_animation(stage: Usd.Stage, prim: Usd.Prim, source: str, groom: Groom) -> Animation:
    """The frames of a native file whose guide points are time-sampled (``groom`` is its rest pose)."""
    where = dict(file=source, prim=str(prim.GetPath()))
    points = prim.GetAttribute("points")
    times = np.asarray(points.GetTimeSamples(), np.float64)
    if len(times) > 1 and not np.allclose(np.diff(times), 1.0):
        i = int(np.flatnonzero(~np.isclose(np.diff(times), 1.0))[0])
        raise FileFormatError(f"guide points are sampled at time codes {times[i]:g} and {times[i + 1]:g}: an "
                              "fhm animation has one sample per frame, at consecutive time codes",
                              attribute="points", **where)
    b, p = groom.n_bundles, groom.points_per_guide
    frames = np.empty((len(times), b, p, 3), np.float32)
    for i, t in enumerate(times):
        value = np.asarray(points.Get(Usd.TimeCode(float(t))), np.float32)
        if value.shape != (b * p, 3):
            raise FileFormatError(f"at time code {t:g}: {len(value)} points, the {b} guides of {p} points need "
                                  f"{b * p}", attribute="points", **where)
        bad = ~np.isfinite(value).all(axis=1)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise FileFormatError(f"at time code {t:g}: point {k} is {value[k].tolist()}: NaN or inf",
                                  attribute="points", index=k, **where)
        frames[i] = value.reshape(b, p, 3)
    pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar(_RANDOMNESS.name)
    randomness = np.repeat(groom.randomness[None], len(times), axis=0)
    if pv.GetAttr().GetNumTimeSamples():
        for i, t in enumerate(times):
            r = np.asarray(pv.Get(Usd.TimeCode(float(t))), np.float32)
            if r.shape != (b,):
                raise FileFormatError(f"at time code {t:g}: {r.size} values, expected {b} (one per bundle)",
                                      attribute=_RANDOMNESS.attribute, **where)
            randomness[i] = r
    try:
        return Animation(groom, frames, randomness, fps=stage.GetTimeCodesPerSecond(), start_frame=float(times[0]))
    except ValidationError as exc:
        raise type(exc)(exc.message, attribute=S.MODEL_ATTRIBUTE.get(exc.attribute, exc.attribute),
                        index=exc.index, **where) from None


def _read_native_strands(prim: Usd.Prim, source: str, head: Head | None) -> Strands:
    c = _Curves(prim, source)
    values = {spec.field: c.primvar(spec, required=True) for spec in S.STRANDS_PRIMVARS}
    try:
        return Strands(c.points, c.counts, widths=c.widths(), head=head, **values)
    except ValidationError as exc:
        raise c.located(exc) from None


_Z_UP_TO_Y_UP = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], np.float64)
"""Row-vector matrix taking (x, y, z) Z-up to (x, z, -y) Y-up (-90 degrees about X)."""


def _is_guide_copy(prim: Usd.Prim, curve_paths: set) -> bool:
    """True when ``prim`` says (``fhm:guidesOf``) it copies curves of another curves prim being read."""
    rel = prim.GetRelationship(S.GUIDES_OF)
    return bool(rel) and any(t != prim.GetPath() and t in curve_paths for t in rel.GetTargets())


def _read_foreign(stage: Usd.Stage, source: str, convert_units: bool) -> Strands:
    prims = [p for p in stage.Traverse() if p.IsA(UsdGeom.BasisCurves)]
    if not prims:
        raise FileFormatError("no BasisCurves prims: nothing that fhm can read as hair", file=source)
    paths = {p.GetPath() for p in prims}
    prims = [p for p in prims if not _is_guide_copy(p, paths)]
    scale = UsdGeom.GetStageMetersPerUnit(stage) if convert_units else 1.0
    rotate = convert_units and UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    pts, cnts, bids, guides, widths = [], [], [], [], []
    for prim in prims:
        c = _Curves(prim, source)
        p = c.points.astype(np.float64)
        xform = np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(c.time), np.float64)
        if not np.allclose(xform, np.eye(4)):
            p = p @ xform[:3, :3] + xform[3, :3]
        if rotate:
            p = p @ _Z_UP_TO_Y_UP
        pts.append((p * scale).astype(np.float32))
        cnts.append(c.counts)
        w = c.widths()
        widths.append(None if w is None else (w * np.float32(scale)).astype(np.float32))
        n = len(c.counts)
        bid = c.primvar(S.STRANDS_PRIMVARS[0], required=False)
        guide = c.primvar(S.STRANDS_PRIMVARS[1], required=False)
        bids.append(np.full(n, -1, np.int32) if bid is None else bid)
        guides.append(np.zeros(n, bool) if guide is None else guide)
    if all(w is None for w in widths):
        width = None
    else:  # prims without widths get the default diameter
        width = np.concatenate([np.full(len(p), DEFAULT_HAIR_WIDTH, np.float32) if w is None else w
                                for w, p in zip(widths, pts)])
    try:
        return Strands(np.concatenate(pts), np.concatenate(cnts), bundle_id=np.concatenate(bids),
                       is_guide=np.concatenate(guides), widths=width)
    except ValidationError as exc:
        raise exc.located(file=source) from None

