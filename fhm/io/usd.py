"""Native USD storage of Grooms and Strands, and generic import of third-party BasisCurves.

Writers author a stage following :mod:`fhm.io.schema`; readers validate everything they take
from a file (topology, primvar sizes and interpolation, types, values) and raise
:class:`fhm.errors.FhmError` subclasses naming the file, prim, attribute and index.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Sdf, Tf, Usd, UsdGeom, Vt

from .._files import atomic_path
from ..errors import FhmError, FhmWarning, FileFormatError, LimitError, SchemaVersionError, ValidationError
from ..model import DEFAULT_HAIR_WIDTH, Animation, Groom, Head, Strands, limits
from ..model._validate import first_index
from . import _crate, _diagnostics, formats
from . import curves as _curves
from . import schema as S
from ._binary import check_regular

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
    if groom.shape is not None:
        r, q = groom.shape.shape[1:3]
        pv = api.CreatePrimvar(S.SHAPE_MODES, Sdf.ValueTypeNames.HalfArray, UsdGeom.Tokens.uniform, r * q * 3)
        pv.Set(Vt.HalfArray.FromNumpy(np.ascontiguousarray(groom.shape.reshape(-1), np.float16)))
        api.CreatePrimvar(S.SHAPE_RANK, Sdf.ValueTypeNames.Int, UsdGeom.Tokens.constant).Set(int(r))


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
            raise FileFormatError(f"USD could not write the file: {usd_message(exc, tmp)}", file=str(path)) from None
        if not ok:
            raise FileFormatError("USD could not write the file", file=str(path))


# --------------------------------------------------------------------------------------------
# reading: USD's messages, files, stages
# --------------------------------------------------------------------------------------------
MESSAGE_CAP = 300
"""Most characters of USD's own error text quoted in an fhm error (whitespace collapsed)."""

_NAMESPACE = re.compile(r"pxrInternal_v[0-9_]*?__pxrReserved__::")
_NOT_UTF8 = "USD's message holds bytes that are not UTF-8"


def _short(text: str, cap: int = MESSAGE_CAP) -> str:
    """``text`` on one line (whitespace collapsed, USD's C++ namespace dropped), at most ``cap`` characters."""
    text = _NAMESPACE.sub("", " ".join(str(text).split()))
    return text if len(text) <= cap else text[:cap - 3].rstrip() + "..."


def usd_message(exc: BaseException, file: str | os.PathLike | None = None) -> str:
    """The human part of a Tf.ErrorException (each error's commentary), one short line.

    USD quotes the file's bytes in its messages; when they are not UTF-8, pxr cannot even turn the
    message into a str (UnicodeDecodeError): that case gets a fixed text instead. With ``file``
    (which the fhm error names anyway), USD's ``/abs/path/f.usda:12:34:`` becomes ``line 12,
    column 34:`` and other mentions of the path its name.
    """
    if isinstance(exc, UnicodeDecodeError):  # raised by pxr turning the file's text into a str
        return _NOT_UTF8
    parts: list[str] = []
    for err in getattr(exc, "args", None) or (exc,):
        try:
            text = getattr(err, "commentary", None)
            if not isinstance(text, str):
                text = str(err)
        except UnicodeDecodeError:
            text = _NOT_UTF8
        text = " ".join(text.split())
        if file is not None:
            text = _without_path(text, file)
        if text and text not in parts:
            parts.append(text)
    return _short("; ".join(parts) or type(exc).__name__)


def _without_path(text: str, file: str | os.PathLike) -> str:
    path = Path(file)
    try:
        names = {str(path.resolve()), str(path.absolute()), str(path)}
    except OSError:
        names = {str(path)}
    for name in sorted(names, key=len, reverse=True):
        text = re.sub(re.escape(name) + r":(\d+):(\d+):", r"line \1, column \2:", text)
        text = text.replace(name, path.name)
    return text


def _first_invalid_utf8(path: Path) -> str | None:
    """Where a text file first holds bytes that are not UTF-8 ("0xff at byte 197, line 12"), or None."""
    try:
        data = path.read_bytes()
    except OSError:
        return None
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        return f"0x{data[exc.start]:02x} at byte {exc.start}, line {line}"
    return None


def _unreadable(path: Path, exc: BaseException, what: str) -> FileFormatError:
    message = usd_message(exc, path)
    if message == _NOT_UTF8:
        where = _first_invalid_utf8(path)
        message = (f"it holds bytes that are not UTF-8 text ({where})" if where else
                   "it holds bytes that are not UTF-8 text")
        message += ": the file is corrupt (USD text files are UTF-8)"
    return FileFormatError(f"{what}: {message}", file=str(path))


def _check_readable(path: Path) -> None:
    check_regular(path)


def open_stage(path: str | os.PathLike) -> Usd.Stage:
    """Open a USD file as a stage, or raise FileFormatError saying why it cannot be read.

    The path must be a regular file (a FIFO, socket or device is refused before USD reads it) of a
    USD suffix (:func:`fhm.io.formats.format_for`, mode "stage").
    """
    path = Path(path)
    name = str(path)
    _check_readable(path)
    formats.format_for(path, "stage")
    _crate.check(path)  # sizes USD would allocate before failing
    resolved = str(path.resolve())
    try:
        layer = Sdf.Layer.Find(resolved)
        if layer is not None:
            layer.Reload(True)  # the file may have been rewritten since it was last opened
        else:
            layer = Sdf.Layer.FindOrOpen(resolved)
    except (Tf.ErrorException, UnicodeDecodeError) as exc:
        raise _unreadable(path, exc, "not a readable USD file") from None
    if layer is None:
        raise FileFormatError("not a USD file (neither usda text nor usdc crate)", file=name)
    _check_layer_paths(layer, name)
    try:
        return Usd.Stage.Open(layer)
    except (Tf.ErrorException, UnicodeDecodeError) as exc:
        raise _unreadable(path, exc, "USD could not open the stage") from None


def _check_layer_paths(layer: Sdf.Layer, name: str) -> None:
    """Refuse a layer whose specs have invalid paths (a corrupt crate: composing it crashes USD)."""
    bad: list[str] = []

    def visit(p: Sdf.Path) -> None:
        if not bad and (p.isEmpty or not (p.IsAbsoluteRootOrPrimPath() or p.IsPropertyPath()
                                          or p.IsPrimVariantSelectionPath() or p.IsTargetPath())):
            bad.append(str(p))

    try:
        layer.Traverse(Sdf.Path.absoluteRootPath, visit)
    except (Tf.ErrorException, UnicodeDecodeError) as exc:
        raise FileFormatError(f"not a readable USD file: {usd_message(exc, name)}", file=name) from None
    if bad:
        raise FileFormatError(f"not a readable USD file: it holds an invalid scene path {bad[0]!r} (corrupt?)",
                              file=name)


def load(path: str | os.PathLike, *, convert_units: bool = True, samples_per_segment: int | None = None,
         strict: bool = False, allow_missing: bool = False, units: str | None = None) -> Groom | Strands:
    """Read a Groom or Strands from a USD file (or, by suffix, a .hair or .tfx hair file).

    The format comes from the suffix (:data:`fhm.io.formats.FORMATS`); an unknown one is a
    FileFormatError listing every suffix fhm reads. The path must be a regular file: a directory,
    FIFO, socket or device is refused up front (reading one would hang or never end).

    Native fhm files (``fhm:schemaVersion`` in the layer metadata) give a Groom (a
    ``Guides`` prim) or Strands (a ``Strands`` prim). Any other USD file with BasisCurves is
    imported as Strands: every linear BasisCurves prim on the stage, world transforms applied,
    and - when ``convert_units`` - converted to fhm's metres and Y-up. A prim whose
    ``fhm:guidesOf`` relationship targets another BasisCurves prim of the stage holds copies of
    that prim's guides (usd_exporters' pipeline files) and is skipped, so each hair is read once. Cubic curves
    (bezier, bspline, catmullRom) and periodic or pinned ones are evaluated to polylines by USD's rules
    (:mod:`fhm.io.curves`: ``samples_per_segment`` points per cubic segment, default
    :data:`fhm.io.curves.DEFAULT_SAMPLES`), their widths and primvars interpolated with them; a native
    groom's guides must be linear polylines. Curves inside instanceable prims are read through their
    instance proxies, once per instance. A foreign prim that cannot be read is skipped with one
    :class:`~fhm.errors.FhmWarning` naming it and why, and the rest is read (``strict``: the first such
    prim refuses the whole file). A sublayer, reference or payload that USD cannot open is an error
    naming it (``allow_missing``: a warning, and the rest of the stage is read).
    ``.hair`` (cyHair, :func:`fhm.io.cyhair.read_hair`: no units in the format, read as they are)
    and ``.tfx`` (TressFX 3/4, :func:`fhm.io.tfx.read_tfx`) give Strands. Neither format records its
    units: ``units`` ("m", "cm" or "mm", :data:`fhm.io.formats.UNITS`) says what they are (default:
    metres for .hair, centimetres for .tfx, TressFX's convention), converted to metres when
    ``convert_units``; widths are kept in real units. A result whose mean hair length is outside
    :data:`fhm.io.formats.PLAUSIBLE_LENGTH` draws a warning naming the ``--units`` that fits.

    Raises
    ------
    FileFormatError, SchemaVersionError, ValidationError, LimitError
        One line with the file, prim, attribute and index (or byte offset) of the first problem
        found; USD's own error text, when quoted, is cut to :data:`MESSAGE_CAP` characters.
    """
    _check_readable(Path(path))
    options = {} if samples_per_segment is None else {"samples_per_segment": samples_per_segment}
    if strict:
        options["strict"] = True
    if allow_missing:
        options["allow_missing"] = True
    if units is not None:
        options["units"] = units
    return formats.format_for(path, "read").read(path, convert_units=convert_units, **options)


def meters_per_unit(stage: Usd.Stage, source: str) -> float:
    """The stage's ``metersPerUnit``; FileFormatError (naming ``source``) unless positive and finite."""
    try:
        mpu = UsdGeom.GetStageMetersPerUnit(stage)
    except Tf.ErrorException as exc:
        raise FileFormatError(f"USD cannot read metersPerUnit: {usd_message(exc, source)}", file=source) from None
    if isinstance(mpu, bool) or not isinstance(mpu, (int, float)) or not math.isfinite(mpu) or mpu <= 0:
        raise FileFormatError(f"metersPerUnit is {mpu!r}: the stage's unit must be a positive, finite number of "
                              "metres (1 for metres, 0.01 for centimetres); fix the layer metadata", file=source)
    return float(mpu)


def read_stage(stage: Usd.Stage, *, source: str | None = None, convert_units: bool = True,
               samples_per_segment: int | None = None, strict: bool = False,
               allow_missing: bool = False) -> Groom | Strands:
    """Read a Groom or Strands from an open stage (see :func:`load`). ``source`` names it in errors.

    Every value is read with its type checked first; a value USD fails to read (a corrupt crate
    value, unpacked only when asked for) is a FileFormatError naming the prim and attribute.
    """
    source = source or stage.GetRootLayer().identifier
    try:
        check_composition(stage, source, allow_missing=allow_missing)
        return _read_stage(stage, source, convert_units, samples_per_segment, strict)
    except (Tf.ErrorException, UnicodeDecodeError) as exc:  # a USD read outside the checked ones below
        raise FileFormatError(f"USD cannot read the file: {usd_message(exc, source)}", file=source) from None


def check_composition(stage: Usd.Stage, source: str, *, allow_missing: bool = False) -> None:
    """Raise FileFormatError on the stage's first composition error (a sublayer, reference or payload
    USD could not open, a cycle); with ``allow_missing``, warn (one FhmWarning per error) instead."""
    try:
        errors = list(stage.GetCompositionErrors())
    except Tf.ErrorException as exc:
        raise FileFormatError(f"USD cannot compose the stage: {usd_message(exc, source)}", file=source) from None
    for err in errors:
        text = str(err).strip()
        _diagnostics.reported(text)
        message = _without_path(_short(text), source).removesuffix("; skipping.").rstrip(".") or type(err).__name__
        if not allow_missing:
            more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
            raise FileFormatError(f"{message}{more}: fix the path, or give --allow-missing (Python: "
                                  "allow_missing=True) to read the rest without it", file=source)
        warnings.warn(FhmWarning(f"{source}: {message}; read without it (--allow-missing)"), stacklevel=3)


def _read_stage(stage: Usd.Stage, source: str, convert_units: bool, samples: int | None = None,
                strict: bool = False) -> Groom | Strands:
    version = _schema_version(stage, source)
    mpu = meters_per_unit(stage, source)
    if version is None:
        return _read_foreign(stage, source, convert_units, mpu, samples, strict)
    root = stage.GetDefaultPrim() or stage.GetPrimAtPath(f"/{S.ROOT}")
    if not root or not root.IsValid():
        raise FileFormatError(f"native fhm file without a default prim or /{S.ROOT}", file=source)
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
        return _read_native_strands(strands, source, head, samples)
    raise FileFormatError(f"native fhm file has neither {root.GetPath()}/{S.GUIDES} nor "
                          f"{root.GetPath()}/{S.STRANDS}", file=source)


def _schema_version(stage: Usd.Stage, source: str) -> int | None:
    try:
        data = stage.GetRootLayer().customLayerData
    except (Tf.ErrorException, UnicodeDecodeError) as exc:
        raise FileFormatError(f"USD cannot read the layer's customLayerData: {usd_message(exc, source)}",
                              file=source) from None
    if not isinstance(data, dict) or S.SCHEMA_VERSION_KEY not in data:
        return None
    version = data[S.SCHEMA_VERSION_KEY]
    if isinstance(version, bool) or not isinstance(version, int) or version != S.SCHEMA_VERSION:
        raise SchemaVersionError(
            f"unknown {S.SCHEMA_VERSION_KEY} {_short(repr(version), 60)}: this fhm reads version {S.SCHEMA_VERSION} "
            "(upgrade fhm to read newer files)", file=source)
    return version


# --------------------------------------------------------------------------------------------
# reading: values, with their types checked before and after USD reads them
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Kind:
    types: frozenset  # C++ element types USD may store (pxr's ValueTypeName.scalarType.type.typeName)
    width: int  # 3 for vectors, 1 for scalars
    want: str  # for messages


_FLOAT_TYPES = frozenset({"float", "double", "pxr_half::half"})
VEC3 = _Kind(frozenset({"GfVec3f", "GfVec3d", "GfVec3h"}), 3, "point3f[] (or float3[], double3[], half3[])")
FLOATS = _Kind(_FLOAT_TYPES, 1, "float[] (or double[], half[])")
INTS = _Kind(frozenset({"int"}), 1, "int[]")
BOOLS = _Kind(frozenset({"bool"}), 1, "bool[]")
NUMBERS = _Kind(frozenset({"bool", "int", "unsigned int", "long", "unsigned long", "unsigned char"} | _FLOAT_TYPES),
                1, "a numeric array (int[], float[], bool[], ...)")
"""Array kinds of :func:`read_array`."""


def _type_name(attr: Usd.Attribute) -> Sdf.ValueTypeName:
    return attr.GetTypeName()


def _type_label(tn: Sdf.ValueTypeName) -> str:
    return str(tn) or "unknown (corrupt?)"


def read_value(attr: Usd.Attribute, time=None, *, file: str, prim: str | None = None, attribute: str | None = None):
    """``attr.Get(time)``; a USD error (a corrupt crate value) is a FileFormatError naming file, prim, attribute."""
    where = dict(file=file, prim=prim if prim is not None else str(attr.GetPrimPath()),
                 attribute=attribute or attr.GetName())
    try:
        return attr.Get(Usd.TimeCode.Default() if time is None else time)
    except (Tf.ErrorException, UnicodeDecodeError) as exc:
        raise FileFormatError(f"USD cannot read the value: {usd_message(exc, file)}", **where) from None


def read_array(attr: Usd.Attribute, time=None, kind: _Kind = FLOATS, *, file: str, prim: str | None = None,
               attribute: str | None = None, at: str = "") -> np.ndarray:
    """The value of an array attribute as a numpy array ((N,) or (N, 3) for :data:`VEC3`), its type
    checked before it is read (``kind``) and its content after. ``at`` (" at time code 3") goes
    into messages.

    Raises FileFormatError naming ``file``, the prim and the attribute: a wrong declared type
    (``string[] points``, ``float widths``), no value, a value USD cannot read, or a value that
    is not what its type says (a corrupt crate).
    """
    where = dict(file=file, prim=prim if prim is not None else str(attr.GetPrimPath()),
                 attribute=attribute or attr.GetName())
    tn = _type_name(attr)
    if not tn or not tn.isArray or tn.scalarType.type.typeName not in kind.types:
        raise FileFormatError(f"has type {_type_label(tn)}, expected {kind.want}", **where)
    value = read_value(attr, time, **where)
    if value is None:
        raise FileFormatError(f"has no value{at}", **where)
    try:
        arr = np.asarray(value)
    except Exception:  # noqa: BLE001 - whatever pxr handed back, it is not the declared array
        arr = None
    shape_ok = arr is not None and (arr.ndim == 2 and arr.shape[1] == 3 if kind.width == 3 else arr.ndim == 1)
    if not shape_ok or arr.dtype.kind not in "biuf":
        raise FileFormatError(f"holds {_describe(value, arr)}{at}, expected {tn}: fix the attribute's type", **where)
    return arr


def _describe(value, arr: np.ndarray | None) -> str:
    """What a value that is not the expected array is, for messages ("strings", "a single float")."""
    if arr is None or arr.dtype == object:
        return f"a value of type {type(value).__name__}"
    if arr.dtype.kind in "USO":
        return "text" if arr.ndim == 0 else "strings"
    if arr.ndim == 0:
        return f"a single {arr.dtype.name} value"
    if arr.ndim == 2:
        return f"{arr.shape[1]}-component vectors"
    return f"{arr.dtype.name} values of shape {arr.shape}"


def _read_flattened(pv: UsdGeom.Primvar, time, kind: _Kind, *, file: str, prim: str) -> np.ndarray:
    """A primvar's values, expanded through its indices when it is indexed (indices checked in range)."""
    name = pv.GetName()
    values = read_array(pv.GetAttr(), time, kind, file=file, prim=prim, attribute=name)
    if not pv.IsIndexed():
        return values
    iname = pv.GetIndicesAttr().GetName()
    idx = read_array(pv.GetIndicesAttr(), time, INTS, file=file, prim=prim, attribute=iname)
    bad = (idx < 0) | (idx >= len(values))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise FileFormatError(f"index {int(idx[i])} is outside the {len(values)} values of {name}: fix or remove "
                              "the indices", file=file, prim=prim, attribute=iname, index=i)
    return values[idx]


def _primvar_size(pv: UsdGeom.Primvar, time, *, file: str, prim: str) -> int:
    """The element count an array primvar (of any type) authors: of its indices when indexed, else of its values."""
    if pv.IsIndexed():
        return len(read_array(pv.GetIndicesAttr(), time, INTS, file=file, prim=prim))
    value = read_value(pv.GetAttr(), time, file=file, prim=prim)
    if value is None:
        raise FileFormatError("has no value at the time the points are read", file=file, prim=prim,
                              attribute=pv.GetName())
    try:
        return len(value)
    except TypeError:
        raise FileFormatError(f"holds {_describe(value, None)}, expected {_type_label(pv.GetTypeName())}",
                              file=file, prim=prim, attribute=pv.GetName()) from None


def _time(attr: Usd.Attribute) -> Usd.TimeCode:
    """Default time when the attribute has a default value, else its first time sample."""
    if not attr.GetNumTimeSamples():
        return Usd.TimeCode.Default()
    source = attr.GetResolveInfo(Usd.TimeCode.Default()).GetSource()
    return Usd.TimeCode.Default() if source == Usd.ResolveInfoSourceDefault else Usd.TimeCode.EarliestTime()


def _has_value(attr: Usd.Attribute) -> bool:
    return bool(attr) and attr.HasValue()


def _required(prim: Usd.Prim, name: str, source: str) -> Usd.Attribute:
    attr = prim.GetAttribute(name)
    if not _has_value(attr):
        raise FileFormatError("required attribute is missing or has no value", file=source,
                              prim=str(prim.GetPath()), attribute=name)
    return attr


def _read_head(prim: Usd.Prim, source: str) -> Head | None:
    if not prim:
        return None
    where = dict(file=source, prim=str(prim.GetPath()))
    if not prim.IsA(UsdGeom.Mesh):
        raise FileFormatError(f"expected a Mesh, found {prim.GetTypeName() or 'an untyped prim'}", **where)

    def array(name, kind):
        attr = _required(prim, name, source)
        return read_array(attr, _time(attr), kind, **where)

    verts = array("points", VEC3)
    fcounts = array("faceVertexCounts", INTS)
    findex = array("faceVertexIndices", INTS)
    if fcounts.size and (fcounts != 3).any():
        i = int(np.flatnonzero(fcounts != 3)[0])
        raise FileFormatError(f"head faces must be triangles, face {i} has {fcounts[i]} vertices",
                              attribute="faceVertexCounts", index=i, **where)
    if findex.size != 3 * fcounts.size:
        raise FileFormatError(f"{findex.size} indices for {fcounts.size} triangles", attribute="faceVertexIndices",
                              **where)
    radii, center = (_read_vec3(prim, name, where) for name in (S.ELLIPSOID_RADII, S.ELLIPSOID_CENTER))
    try:
        return Head(verts, findex.reshape(-1, 3), ellipsoid_radii=radii, ellipsoid_center=center)
    except ValidationError as exc:
        attr = _HEAD_ATTRIBUTE.get(exc.attribute, exc.attribute)
        raise type(exc)(exc.message, attribute=attr, index=exc.index, **where) from None


def _read_vec3(prim: Usd.Prim, name: str, where: dict) -> np.ndarray | None:
    """An optional float3 (non-array) attribute as a (3,) array, or None when it is not authored."""
    attr = prim.GetAttribute(name)
    if not _has_value(attr):
        return None
    tn = _type_name(attr)
    if not tn or tn.isArray or tn.type.typeName not in VEC3.types:
        raise FileFormatError(f"has type {_type_label(tn)}, expected float3", attribute=name, **where)
    value = read_value(attr, _time(attr), attribute=name, **where)
    try:
        arr = np.asarray(value, np.float64)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (3,):
        raise FileFormatError(f"holds {_describe(value, None)}, expected {tn}", attribute=name, **where)
    return arr


_HEAD_ATTRIBUTE = {"vertices": "points", "faces": "faceVertexIndices", "ellipsoid_radii": S.ELLIPSOID_RADII,
                   "ellipsoid_center": S.ELLIPSOID_CENTER}


class _Curves:
    """The validated topology and points of one BasisCurves prim."""

    def __init__(self, prim: Usd.Prim, source: str, *, samples_per_segment: int | None = None,
                 polylines_only: bool = False, repair: bool = False) -> None:
        self.prim = prim
        self.source = source
        self.where = dict(file=source, prim=str(prim.GetPath()))
        curves = UsdGeom.BasisCurves(prim)
        self.curves = curves
        kind = self._token(curves.GetTypeAttr(), UsdGeom.Tokens.cubic)
        basis = self._token(curves.GetBasisAttr(), UsdGeom.Tokens.bezier)
        wrap = self._token(curves.GetWrapAttr(), UsdGeom.Tokens.nonperiodic)
        polyline = kind == UsdGeom.Tokens.linear and wrap in (UsdGeom.Tokens.nonperiodic, UsdGeom.Tokens.pinned)
        if not polyline and polylines_only:
            what = f"{_short(kind, 40)} curves ({_short(basis, 40)})" if kind != UsdGeom.Tokens.linear else \
                f"wrap = \"{_short(wrap, 40)}\" curves"
            raise FileFormatError(f"{what}: a groom's guides are open linear polylines (fhm's schema)",
                                  attribute="type" if kind != UsdGeom.Tokens.linear else "wrap", **self.where)
        # `basis` is ignored for linear curves, as USD specifies; linear pinned is linear nonperiodic.
        self.topology = None if polyline else dict(type=kind, basis=basis, wrap=wrap)
        self.samples = _curves.DEFAULT_SAMPLES if samples_per_segment is None else samples_per_segment
        counts_attr = curves.GetCurveVertexCountsAttr()
        if not _has_value(counts_attr):
            raise FileFormatError("required attribute is missing or has no value", attribute="curveVertexCounts",
                                  **self.where)
        points_attr = curves.GetPointsAttr()
        # one time for the whole topology: the default values, or the first time sample when points or
        # curveVertexCounts hold only time samples (a static value reads the same at any time)
        timed = [_time(a) for a in (points_attr, counts_attr) if _has_value(a)]
        self.time = next((t for t in timed if not t.IsDefault()), Usd.TimeCode.Default())
        counts = self.array(counts_attr, INTS)
        if counts.size == 0:
            raise FileFormatError("no curves (curveVertexCounts is empty)", attribute="curveVertexCounts",
                                  **self.where)
        if counts.size > limits.MAX_HAIRS:
            raise LimitError(f"{counts.size:,} curves exceed the cap of {limits.MAX_HAIRS:,} "
                             "(fhm.model.limits.MAX_HAIRS)", attribute="curveVertexCounts", **self.where)
        counts = counts.astype(np.int64)
        if (counts < 0).any():
            i = int(np.flatnonzero(counts < 0)[0])
            raise FileFormatError(f"negative vertex count {counts[i]}", attribute="curveVertexCounts", index=i,
                                  **self.where)
        self.repair = None
        self.authored_counts = counts
        if repair:  # foreign curves: counts that do not fit the basis are read as USD reads them
            try:
                fix = _curves.repair(counts, type=kind, basis=basis, wrap=wrap)
            except ValidationError as exc:
                raise FileFormatError(exc.message, attribute=exc.attribute or "curveVertexCounts", index=exc.index,
                                      **self.where) from None
            if fix.needed:
                self.repair = fix
                self._warn_repair(fix, kind, basis, wrap)
                counts = fix.usable[fix.keep]
        if self.topology is None and (counts < 2).any():
            i = int(np.flatnonzero(counts < 2)[0])
            raise FileFormatError(f"linear curves need at least 2 vertices, curve {i} has {counts[i]}",
                                  attribute="curveVertexCounts", index=i, **self.where)
        self.evaluation = None
        if self.topology is not None:  # cubic, periodic: USD's rules (fhm.io.curves), sizes checked before reading
            try:
                self.evaluation = _curves.Evaluation(counts, samples_per_segment=self.samples, **self.topology)
            except ValidationError as exc:
                raise FileFormatError(exc.message, attribute=exc.attribute or "curveVertexCounts", index=exc.index,
                                      **self.where) from None
        self.n_vertices = int(self.authored_counts.sum())
        if self.n_vertices > limits.MAX_POINTS:
            raise LimitError(f"curveVertexCounts sum to {self.n_vertices:,} points, over the cap of "
                             f"{limits.MAX_POINTS:,} (fhm.model.limits.MAX_POINTS)", attribute="curveVertexCounts",
                             **self.where)
        if not _has_value(points_attr):
            raise FileFormatError("required attribute is missing or has no value", attribute="points", **self.where)
        points = self.array(points_attr, VEC3).astype(np.float32)
        if len(points) != self.n_vertices:
            raise FileFormatError(
                f"curveVertexCounts sum to {self.n_vertices} vertices but points has {len(points)}",
                attribute="points", **self.where)
        bad = ~np.isfinite(points)
        if bad.any():
            i = first_index(bad)[0]
            c = int(np.searchsorted(np.cumsum(self.authored_counts), i, side="right"))
            raise FileFormatError(f"point {i} (curve {c}) is {points[i].tolist()}: NaN or inf",
                                  attribute="points", index=i, **self.where)
        if self.repair is not None:
            points = points[self.repair.vertex_index]
        self.control_counts = counts
        if self.evaluation is not None:
            try:
                poly, counts, _ = _curves.evaluate(points.astype(np.float64), self.control_counts,
                                                   samples_per_segment=self.samples, **self.topology)
            except ValidationError as exc:
                raise FileFormatError(exc.message, attribute=exc.attribute or "points", index=exc.index,
                                      **self.where) from None
            with np.errstate(over="ignore", invalid="ignore"):
                points = poly.astype(np.float32)
        self.counts = counts.astype(np.int32)
        self.points = points
        self.api = UsdGeom.PrimvarsAPI(prim)
        self._check_primvar_sizes()

    def _warn_repair(self, fix, kind: str, basis: str, wrap: str) -> None:
        what = f"{wrap} {kind}" if kind == UsdGeom.Tokens.linear else f"{wrap} cubic {basis}"

        def vertices(k: int) -> str:
            return f"{k} vertex" if k == 1 else f"{k} vertices"

        parts = []
        if len(fix.trimmed):
            i = int(fix.trimmed[0])
            head = "1 curve ends" if len(fix.trimmed) == 1 else f"{len(fix.trimmed)} curves end"
            parts.append(f"{head} in vertices no whole {what} segment uses (curve {i}: {vertices(fix.counts[i])}, "
                         f"{fix.usable[i]} used{', and others' if len(fix.trimmed) > 1 else ''}): left out, as USD does")
        if len(fix.dropped):
            i = int(fix.dropped[0])
            head = "1 curve is" if len(fix.dropped) == 1 else f"{len(fix.dropped)} curves are"
            parts.append(f"{head} too short for a {what} segment (curve {i}: {vertices(fix.counts[i])}"
                         f"{', and others' if len(fix.dropped) > 1 else ''}): skipped")
        if not fix.keep.any():
            raise FileFormatError(f"no curve of the prim has a whole {what} segment ({'; '.join(parts)})",
                                  attribute="curveVertexCounts", **self.where)
        warnings.warn(FhmWarning(f"{FhmError('; '.join(parts), attribute='curveVertexCounts', **self.where)}"),
                      stacklevel=4)

    def _repaired(self, values: np.ndarray, interpolation: str) -> np.ndarray:
        """The values of the curves that are read (all of them, unless counts were repaired)."""
        if self.repair is None:
            return values
        return self.repair.select(values, interpolation, self._authored_varying())

    def _authored_varying(self) -> np.ndarray | None:
        """Varying values per authored curve of a repaired prim (None when undefined for a dropped curve)."""
        fix = self.repair
        if self.topology is None:
            return fix.counts
        if len(fix.dropped):
            return None
        return self.evaluation.varying_counts  # the same for the curves kept: integer division, as USD

    def _token(self, attr: Usd.Attribute, fallback: str) -> str:
        if not _has_value(attr):
            return fallback
        value = read_value(attr, None, **self.where)
        if not isinstance(value, str):
            raise FileFormatError(f"holds {_describe(value, None)}, expected a token",
                                  attribute=attr.GetName(), **self.where)
        return value or fallback

    def array(self, attr: Usd.Attribute, kind: _Kind, attribute: str | None = None) -> np.ndarray:
        return read_array(attr, self.time, kind, attribute=attribute, **self.where)

    def _expected_size(self, interpolation: str) -> int | None:
        if self.repair is not None:  # the authored curves' sizes: the values of the curves left out are dropped
            return self._repaired_size(interpolation)
        if self.evaluation is not None:  # sizes of the control topology (USD's table for the curve type)
            if interpolation not in _curves.INTERPOLATIONS:
                return None
            return self.evaluation.expected_size(interpolation)
        # linear nonperiodic curves: varying and faceVarying data are per vertex
        return {
            UsdGeom.Tokens.constant: 1,
            UsdGeom.Tokens.uniform: len(self.counts),
            UsdGeom.Tokens.vertex: self.n_vertices,
            UsdGeom.Tokens.varying: self.n_vertices,
            UsdGeom.Tokens.faceVarying: self.n_vertices,
        }.get(interpolation)

    def _repaired_size(self, interpolation: str) -> int | None:
        fix = self.repair
        if interpolation == UsdGeom.Tokens.constant:
            return 1
        if interpolation == UsdGeom.Tokens.uniform:
            return len(fix.counts)
        if interpolation == UsdGeom.Tokens.vertex:
            return self.n_vertices
        if interpolation in (UsdGeom.Tokens.varying, UsdGeom.Tokens.faceVarying):
            per_curve = self._authored_varying()
            if per_curve is None:
                raise FileFormatError(f"'{interpolation}' values on curves too short for a segment (skipped): USD "
                                      "defines no size for them", attribute="curveVertexCounts", **self.where)
            return int(per_curve.sum())
        return None

    def _check_size(self, name: str, interpolation: str, size: int, element_size: int = 1) -> None:
        expected = self._expected_size(interpolation)
        if expected is None:
            raise FileFormatError(f"unknown interpolation '{_short(interpolation, 40)}'", attribute=name,
                                  **self.where)
        if element_size < 1:
            raise FileFormatError(f"elementSize is {element_size}, must be at least 1", attribute=name, **self.where)
        if size != expected * element_size:
            n = size // element_size
            fits = next((k for k in (UsdGeom.Tokens.constant, UsdGeom.Tokens.uniform, UsdGeom.Tokens.varying)
                         if size % element_size == 0 and self._expected_size(k) == n), None)
            hint = f" (that size fits '{fits}' interpolation)" if fits else ""
            raise FileFormatError(
                f"{size} values for '{interpolation}' interpolation, expected {expected * element_size}{hint}",
                attribute=name, **self.where)

    def _check_primvar_sizes(self) -> None:
        """Every authored array primvar (and widths) must match its interpolation's size."""
        widths = self.curves.GetWidthsAttr()
        self.widths_interpolation = self.curves.GetWidthsInterpolation()
        if _has_value(widths):
            w = self.array(widths, FLOATS)
            if len(w) == 1:  # one width for the whole prim, whatever the interpolation says (as Storm and Blender read it)
                self.widths_interpolation = UsdGeom.Tokens.constant
            self._check_size("widths", self.widths_interpolation, len(w))
        for pv in self.api.GetPrimvarsWithValues():
            if not pv.GetTypeName().isArray:
                continue
            size = _primvar_size(pv, self.time, **self.where)
            self._check_size(pv.GetName(), pv.GetInterpolation(), size, pv.GetElementSize())

    def widths(self) -> np.ndarray | None:
        """(M,) per-vertex diameters, or None when widths are not authored."""
        attr = self.curves.GetWidthsAttr()
        if not _has_value(attr):
            return None
        interp = self.widths_interpolation
        w = self._repaired(self.array(attr, FLOATS).astype(np.float32), interp)
        if self.evaluation is not None:  # onto the polyline points, by the curve's basis (vertex) or linearly
            w = self.evaluation.interpolate(w, interp, attribute="widths").astype(np.float32)
        elif interp == UsdGeom.Tokens.constant:
            w = np.full(len(self.points), w[0], np.float32)
        elif interp == UsdGeom.Tokens.uniform:
            w = np.repeat(w, self.counts)
        bad = ~np.isfinite(w) | (w < 0)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValidationError(f"width {w[i]} must be a finite diameter, zero (a tip) or more", attribute="widths",
                                  index=i, **self.where)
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
            raise FileFormatError(f"has type {_type_label(pv.GetTypeName())}, expected {spec.type_name}", **where)
        if pv.GetInterpolation() != spec.interpolation:
            raise FileFormatError(f"has interpolation '{_short(pv.GetInterpolation(), 40)}', expected "
                                  f"'{spec.interpolation}'", **where)
        if not spec.is_array:
            value = read_value(pv.GetAttr(), self.time, **where)
            if isinstance(value, bool) or not isinstance(value, int):
                raise FileFormatError(f"holds {_describe(value, None)}, expected {spec.type_name}", **where)
            return int(value)
        kind = {np.int32: INTS, np.float32: FLOATS, np.bool_: BOOLS}[spec.dtype] if spec.width == 1 else VEC3
        arr = _read_flattened(pv, self.time, kind, **self.where).astype(spec.dtype)
        arr = self._repaired(arr, spec.interpolation)
        return arr.reshape(-1, 3) if spec.width == 3 else arr

    def located(self, exc: ValidationError) -> FhmError:
        """``exc`` (raised by a model constructor) located in this prim's USD attributes."""
        attr = S.MODEL_ATTRIBUTE.get(exc.attribute, exc.attribute)
        return type(exc)(exc.message, attribute=attr, index=exc.index, **self.where)


def _read_groom(prim: Usd.Prim, source: str, head: Head | None) -> Groom:
    c = _Curves(prim, source, polylines_only=True)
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
    values["shape"] = _read_shape(c, len(c.counts))
    try:
        return Groom(c.points.reshape(len(c.counts), int(c.counts[0]), 3), hair_width=float(widths[0]),
                     head=head, **values)
    except ValidationError as exc:
        raise c.located(exc) from None


def _read_shape(c: _Curves, b: int) -> np.ndarray | None:
    """``Groom.shape`` from ``primvars:fhm:shapeModes`` and ``fhm:shapeRank`` (None when not authored)."""
    pv = c.api.GetPrimvar(S.SHAPE_MODES)
    if not pv or not pv.HasValue():
        return None
    where = dict(attribute=f"primvars:{S.SHAPE_MODES}", **c.where)
    if pv.GetTypeName() not in (Sdf.ValueTypeNames.HalfArray, Sdf.ValueTypeNames.FloatArray) \
            or pv.GetInterpolation() != UsdGeom.Tokens.uniform:
        raise FileFormatError(f"must be a uniform half[] (or float[]), got {_type_label(pv.GetTypeName())} "
                              f"'{_short(pv.GetInterpolation(), 40)}'", **where)
    rank_pv = c.api.GetPrimvar(S.SHAPE_RANK)
    rank = read_value(rank_pv.GetAttr(), c.time, **c.where) if rank_pv and rank_pv.HasValue() else None
    if isinstance(rank, bool) or not isinstance(rank, int) or rank < 1:
        raise FileFormatError(f"needs primvars:{S.SHAPE_RANK}, a positive int (the number of modes), got {rank!r}",
                              **where)
    element = pv.GetElementSize()
    if element < 1 or element % (3 * rank):
        raise FileFormatError(f"elementSize {element} is not a multiple of 3 x {S.SHAPE_RANK} = {3 * rank}", **where)
    arr = _read_flattened(pv, c.time, FLOATS, **c.where).astype(np.float32)
    if len(arr) != b * element:
        raise FileFormatError(f"holds {len(arr)} values, expected {b} bundles x elementSize {element}", **where)
    return arr.reshape(b, rank, element // (3 * rank), 3)


def _read_animation(stage: Usd.Stage, prim: Usd.Prim, source: str, groom: Groom) -> Animation:
    """The frames of a native file whose guide points are time-sampled (``groom`` is its rest pose)."""
    where = dict(file=source, prim=str(prim.GetPath()))
    points = prim.GetAttribute("points")
    b, p = groom.n_bundles, groom.points_per_guide
    n_frames = points.GetNumTimeSamples()  # the sizes are checked before any sample is read
    if n_frames > limits.MAX_TIME_SAMPLES:
        raise LimitError(f"{n_frames:,} time samples exceed the cap of {limits.MAX_TIME_SAMPLES:,} "
                         "(fhm.model.limits.MAX_TIME_SAMPLES)", attribute="points", **where)
    if n_frames * b * p > limits.MAX_POINTS:
        raise LimitError(f"{n_frames:,} time samples x {b * p:,} guide points exceed the cap of "
                         f"{limits.MAX_POINTS:,} points (fhm.model.limits.MAX_POINTS)", attribute="points", **where)
    times = np.asarray(points.GetTimeSamples(), np.float64)
    if not np.isfinite(times).all():
        raise FileFormatError("guide points are sampled at a time code that is not finite", attribute="points",
                              **where)
    if len(times) > 1 and not np.allclose(np.diff(times), 1.0):
        i = int(np.flatnonzero(~np.isclose(np.diff(times), 1.0))[0])
        raise FileFormatError(f"guide points are sampled at time codes {times[i]:g} and {times[i + 1]:g}: an "
                              "fhm animation has one sample per frame, at consecutive time codes",
                              attribute="points", **where)
    frames = np.empty((len(times), b, p, 3), np.float32)
    for i, t in enumerate(times):
        at = f" at time code {t:g}"
        value = read_array(points, Usd.TimeCode(float(t)), VEC3, at=at, **where)
        if value.shape != (b * p, 3):
            raise FileFormatError(f"{at[1:]}: {len(value)} points, the {b} guides of {p} points need "
                                  f"{b * p}", attribute="points", **where)
        bad = ~np.isfinite(value).all(axis=1)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise FileFormatError(f"{at[1:]}: point {k} is {value[k].tolist()}: NaN or inf",
                                  attribute="points", index=k, **where)
        frames[i] = value.reshape(b, p, 3)
    pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar(_RANDOMNESS.name)
    randomness = np.repeat(groom.randomness[None], len(times), axis=0)
    if pv.GetAttr().GetNumTimeSamples():
        for i, t in enumerate(times):
            at = f" at time code {t:g}"
            r = read_array(pv.GetAttr(), Usd.TimeCode(float(t)), FLOATS, at=at, **where)
            if r.shape != (b,):
                raise FileFormatError(f"{at[1:]}: {r.size} values, expected {b} (one per bundle)",
                                      attribute=_RANDOMNESS.attribute, **where)
            randomness[i] = r
    try:
        return Animation(groom, frames, randomness, fps=stage.GetTimeCodesPerSecond(), start_frame=float(times[0]))
    except ValidationError as exc:
        raise type(exc)(exc.message, attribute=S.MODEL_ATTRIBUTE.get(exc.attribute, exc.attribute),
                        index=exc.index, **where) from None


def _read_native_strands(prim: Usd.Prim, source: str, head: Head | None, samples: int | None = None) -> Strands:
    c = _Curves(prim, source, samples_per_segment=samples)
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


SKIP_WARNINGS = 20
"""Skipped prims named one warning line each, up to this many; one more line counts the rest."""


@dataclass
class _ForeignPrim:
    """One foreign curves prim, read and checked: world-space Y-up metre points and its attributes."""

    points: np.ndarray
    counts: np.ndarray
    widths: np.ndarray | None
    bundle_id: np.ndarray
    is_guide: np.ndarray
    where: dict


def _read_foreign_prim(prim: Usd.Prim, source: str, scale: float, rotate: bool, samples: int | None) -> _ForeignPrim:
    c = _Curves(prim, source, samples_per_segment=samples, repair=True)
    p = c.points.astype(np.float64)
    try:
        xform = np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(c.time), np.float64)
    except Tf.ErrorException as exc:
        raise FileFormatError(f"USD cannot compute the prim's transform: {usd_message(exc, source)}",
                              attribute="xformOpOrder", **c.where) from None
    if xform.shape != (4, 4) or not np.isfinite(xform).all():
        raise FileFormatError("the prim's world transform is not finite (NaN or inf): fix its xformOps or "
                              "those of its ancestors", attribute="xformOpOrder", **c.where)
    if not np.allclose(xform, np.eye(4)):
        p = p @ xform[:3, :3] + xform[3, :3]
    if rotate:
        p = p @ _Z_UP_TO_Y_UP
    with np.errstate(over="ignore", invalid="ignore"):  # overflow to inf is reported by the model
        points = (p * scale).astype(np.float32)
    w = c.widths()
    with np.errstate(over="ignore", invalid="ignore"):
        w = None if w is None else (w * np.float32(scale)).astype(np.float32)
    n = len(c.counts)
    bid = c.primvar(S.STRANDS_PRIMVARS[0], required=False)
    guide = c.primvar(S.STRANDS_PRIMVARS[1], required=False)
    out = _ForeignPrim(points, c.counts, w, np.full(n, -1, np.int32) if bid is None else bid,
                       np.zeros(n, bool) if guide is None else guide, c.where)
    try:  # the model's checks, on this prim alone: a bad prim is skipped whole, not found after concatenation
        Strands(out.points, out.counts, bundle_id=out.bundle_id, is_guide=out.is_guide,
                widths=DEFAULT_HAIR_WIDTH if w is None else w)
    except ValidationError as exc:
        raise c.located(exc) from None
    return out


def _curve_prims(stage: Usd.Stage, source: str) -> list[Usd.Prim]:
    """Every BasisCurves prim of the stage, instance proxies included (once per instance)."""
    try:
        return [p for p in stage.Traverse(Usd.TraverseInstanceProxies()) if p.IsA(UsdGeom.BasisCurves)]
    except Tf.ErrorException as exc:
        raise FileFormatError(f"USD cannot traverse the stage: {usd_message(exc, source)}", file=source) from None


def curve_kinds(path: str | os.PathLike) -> dict[str, int]:
    """What curves a USD file holds: ``{"cubic catmullRom pinned": prims, ...}`` over every BasisCurves
    prim (instance proxies included), with USD's fallbacks for unauthored tokens and the basis left out
    of linear curves (it does not apply to them). For tables of real files; raises like :func:`open_stage`."""
    with _diagnostics.collected(str(path)):
        stage = open_stage(path)
        kinds: dict[str, int] = {}
        for prim in _curve_prims(stage, str(path)):
            c = UsdGeom.BasisCurves(prim)
            kind = c.GetTypeAttr().Get() or UsdGeom.Tokens.cubic
            basis = c.GetBasisAttr().Get() or UsdGeom.Tokens.bezier
            wrap = c.GetWrapAttr().Get() or UsdGeom.Tokens.nonperiodic
            key = f"{kind} {wrap}" if kind == UsdGeom.Tokens.linear else f"{kind} {basis} {wrap}"
            kinds[key] = kinds.get(key, 0) + 1
    return dict(sorted(kinds.items()))


def _read_foreign(stage: Usd.Stage, source: str, convert_units: bool, mpu: float, samples: int | None = None,
                  strict: bool = False) -> Strands:
    prims = _curve_prims(stage, source)
    if not prims:
        raise FileFormatError("no BasisCurves prims: nothing that fhm can read as hair", file=source)
    paths = {p.GetPath() for p in prims}
    prims = [p for p in prims if not _is_guide_copy(p, paths)]
    scale = mpu if convert_units else 1.0
    rotate = convert_units and UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    read: list[_ForeignPrim] = []
    skipped: list[FhmError] = []
    total_hairs = total_points = 0
    for prim in prims:
        try:
            r = _read_foreign_prim(prim, source, scale, rotate, samples)
        except LimitError:
            raise  # a prim over fhm's caps: the file is too big to read, not a prim to skip
        except FhmError as exc:
            if strict:
                raise
            skipped.append(exc)
            if len(skipped) <= SKIP_WARNINGS:
                warnings.warn(FhmWarning(f"{exc}: skipped this prim, read the rest (--strict refuses the file)"),
                              stacklevel=4)
            continue
        total_hairs += len(r.counts)
        total_points += len(r.points)
        if total_hairs > limits.MAX_HAIRS or total_points > limits.MAX_POINTS:
            raise LimitError(f"the curves up to this prim hold {total_hairs:,} hairs and {total_points:,} points, "
                             f"over fhm's caps ({limits.MAX_HAIRS:,} hairs, {limits.MAX_POINTS:,} points)",
                             **r.where)
        read.append(r)
    if len(skipped) > SKIP_WARNINGS:
        warnings.warn(FhmWarning(f"{source}: {len(skipped) - SKIP_WARNINGS:,} more prims skipped "
                                 f"({len(skipped):,} of {len(prims):,} in all)"), stacklevel=3)
    if not read:
        first = skipped[0]
        raise type(first)(f"{first.message} (and every other curves prim of the file could not be read either: "
                          f"{len(skipped)} of {len(skipped)} skipped)" if len(skipped) > 1 else first.message,
                          file=first.file, prim=first.prim, attribute=first.attribute, index=first.index)
    pts = [r.points for r in read]
    cnts = [r.counts for r in read]
    widths = [r.widths for r in read]
    bids = [r.bundle_id for r in read]
    guides = [r.is_guide for r in read]
    wheres = [r.where for r in read]
    if all(w is None for w in widths):
        width = None
    else:  # prims without widths get the default diameter
        width = np.concatenate([np.full(len(p), DEFAULT_HAIR_WIDTH, np.float32) if w is None else w
                                for w, p in zip(widths, pts)])
    try:
        return Strands(np.concatenate(pts), np.concatenate(cnts), bundle_id=np.concatenate(bids),
                       is_guide=np.concatenate(guides), widths=width)
    except ValidationError as exc:
        raise _locate_concatenated(exc, wheres, [len(c) for c in cnts], [len(p) for p in pts], source) from None


_PER_CURVE = {"counts", "bundle_id", "is_guide"}
_PER_POINT = {"points", "flat_points", "widths"}


def _locate_concatenated(exc: ValidationError, wheres: list, n_curves: list, n_points: list, source: str) -> FhmError:
    """A model error about the concatenated curves of several prims, located in the prim it is about."""
    attr = S.MODEL_ATTRIBUTE.get(exc.attribute, exc.attribute)
    index = exc.index
    i = index[0] if isinstance(index, tuple) else index
    sizes = n_curves if exc.attribute in _PER_CURVE else n_points if exc.attribute in _PER_POINT else None
    if i is None or sizes is None:
        return type(exc)(exc.message, file=source, attribute=attr, index=index)
    starts = np.concatenate([[0], np.cumsum(sizes)])
    k = int(np.searchsorted(starts, int(i), side="right")) - 1
    k = min(max(k, 0), len(wheres) - 1)
    local = int(i) - int(starts[k])
    index = (local, *index[1:]) if isinstance(index, tuple) else local
    return type(exc)(exc.message, attribute=attr, index=index, **wheres[k])
