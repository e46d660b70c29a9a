"""Conformance checker for pipeline hair files: USD's own curve rules plus each target's.

usd-core has no ``usdchecker``/ComplianceChecker for curves (and ``pxr.UsdValidation`` does not
check curve topology), so the rules are written here, each with a stable id (``Finding.rule``):

stage
    ``stage.metersPerUnit`` / ``stage.upAxis``: authored explicitly, and the target's (unreal
    0.01, others 1; blender Z, others Y). ``stage.defaultPrim``: set and valid.
curves (every BasisCurves prim, at every time sample of its points)
    ``curves.type`` linear, ``curves.wrap`` nonperiodic; ``curves.counts`` present, each >= 2;
    ``curves.points`` present, finite, and as many as ``ComputeVertexDataSize``.
widths
    ``widths.missing`` (usdview draws no tubes without them); ``widths.interpolation`` vertex
    (error for blender, which reads non-constant widths per point; warning elsewhere);
    ``widths.size``; ``widths.nonpositive``; against the recorded hair diameter
    (customData ``fhm:hairWidthMeters``): ``widths.radius`` when they are half of it (a radius
    written where USD wants a diameter), ``widths.units`` when off by another factor (e.g. not
    converted to centimetres for unreal); without a record, ``widths.implausible`` (warning)
    when the diameter is under 5 micrometres or over 2 mm in metres (also what a radius of a
    5-10 micrometre fibre would give).
primvars
    ``primvar.size`` (every primvar's length vs its interpolation, with the interpolation that
    length would fit, via ``ComputeInterpolationForSize``), ``primvar.indices`` (indexed
    primvars: indices in range), ``primvar.name`` (valid identifier), ``primvar.type`` /
    ``primvar.interpolation`` for the names the exporter writes; ``color.missing`` (warning).
extent
    ``extent.missing``; ``extent.containment``: contains every point grown by half its width.
structure
    ``structure.hair`` (curves to draw), ``structure.guides`` (warning: none), ``structure.guidesOf``
    (the relationship names an existing curves prim, with as many guides as it marks).
unreal
    ``unreal.groomAPI`` (GroomAPI applied on an ancestor of every curves prim), ``unreal.primvar``
    (groom_guide, groom_group_id, groom_id, groom_clumpid, groom_root_uv present; groom_* lowercase
    and of a type Unreal converts), ``unreal.guideFlag`` (1 on the guides prim, 0 on the hair).
houdini
    ``houdini.rest`` (vertex point3f on the guides), ``houdini.skin`` (warning: no Mesh).
blender
    ``blender.primvar`` (warning: non-array primvars, which Blender skips).
mesh
    ``mesh.topology`` (index counts and ranges).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
from pxr import Sdf, Tf, Usd, UsdGeom

from fhm.errors import FhmError, FileFormatError, LimitError
from fhm.io._diagnostics import collected
from fhm.io.formats import format_for
from fhm.io.usd import FLOATS, INTS, NUMBERS, VEC3, meters_per_unit, open_stage, read_array, read_value, usd_message
from fhm.model import limits

from . import targets as T

ERROR = "error"
WARNING = "warning"

MIN_DIAMETER_M = 5e-6
MAX_DIAMETER_M = 2e-3
WIDTH_RTOL = 1e-3
"""Relative tolerance of widths against the recorded hair width (float32 unit conversions)."""


@dataclass(frozen=True)
class Finding:
    """One problem found in a file.

    severity : "error" (a consumer will misread the file) or "warning" (suspicious)
    prim : prim path, or "/" for the stage
    attribute : attribute name, or None
    message : what is wrong and how to fix it
    rule : stable id of the rule (module notes)
    """

    severity: str
    prim: str
    attribute: str | None
    message: str
    rule: str

    def __str__(self) -> str:
        where = self.prim + (f".{self.attribute}" if self.attribute else "")
        return f"{self.severity}: {where}: {self.message} [{self.rule}]"


def errors(findings: list[Finding]) -> list[Finding]:
    """The findings of severity error."""
    return [f for f in findings if f.severity == ERROR]


class _Report:
    def __init__(self, source: str) -> None:
        self.findings: list[Finding] = []
        self.source = source

    def add(self, severity, prim, attribute, rule, message) -> None:
        self.findings.append(Finding(severity, str(prim), attribute, message, rule))

    def error(self, prim, attribute, rule, message) -> None:
        self.add(ERROR, prim, attribute, rule, message)

    def warn(self, prim, attribute, rule, message) -> None:
        self.add(WARNING, prim, attribute, rule, message)


def check(path_or_stage: str | os.PathLike | Usd.Stage, target: str | None = None) -> list[Finding]:
    """Lint a pipeline hair file against USD's curve rules and ``target``'s.

    Parameters
    ----------
    path_or_stage : path or Usd.Stage
    target : {"generic", "blender", "houdini", "unreal"}, optional
        Default: the target recorded by :func:`usd_exporters.export` (``fhm:exportTarget``),
        else "generic".

    Returns
    -------
    list of Finding
        Empty when the file conforms; see :func:`errors` for the errors only.

    Raises
    ------
    fhm.FileFormatError
        The file is not USD (a pipeline file must be; the message lists the suffixes), cannot be
        opened as USD at all, or holds what no rule can judge: a metersPerUnit that is not a positive
        finite number, an attribute of the wrong type (``string[] points``, ``float widths``,
        ``float4[] points``), a value USD fails to read (a corrupt crate). One line naming the file,
        prim and attribute.
    fhm.LimitError
        A prim has more time samples than :data:`fhm.model.limits.MAX_TIME_SAMPLES`, or its time
        samples hold more points than :data:`fhm.model.limits.MAX_POINTS` (checked before they are read).
    """
    if isinstance(path_or_stage, Usd.Stage):
        stage = path_or_stage
        source = stage.GetRootLayer().identifier
    else:
        format_for(path_or_stage, "pipeline")
        source = str(path_or_stage)
        with collected(source):  # USD's warnings about a corrupt file: one FhmWarning, or none if it fails
            stage = open_stage(path_or_stage)
            return _checked(stage, target, source)
    return _checked(stage, target, source)


def _checked(stage: Usd.Stage, target: str | None, source: str) -> list[Finding]:
    try:
        return _check(stage, target, source)
    except (Tf.ErrorException, UnicodeDecodeError) as exc:  # a USD read outside the checked ones
        raise FileFormatError(f"USD cannot read the file: {usd_message(exc, source)}", file=source) from None


def _check(stage: Usd.Stage, target: str | None, source: str) -> list[Finding]:
    if target is None:
        data = stage.GetRootLayer().customLayerData
        target = data.get(T.TARGET_KEY, "generic") if isinstance(data, dict) else "generic"
        try:
            tgt = T.get_target(target)
        except FhmError as exc:
            raise FileFormatError(f"customLayerData {T.TARGET_KEY}: {exc.message}", file=source) from None
    else:
        tgt = T.get_target(target)
    mpu = meters_per_unit(stage, source)
    rep = _Report(source)
    _check_stage(stage, tgt, rep)
    curves = [p for p in stage.Traverse() if p.IsA(UsdGeom.BasisCurves)]
    guides = [p for p in curves if p.GetRelationship(T.GUIDES_OF)]
    hair = [p for p in curves if p not in guides]
    if not hair:
        rep.error("/", None, "structure.hair", "no BasisCurves prim with hair to draw")
    if not guides:
        rep.warn("/", None, "structure.guides",
                 f"no guides prim (a BasisCurves prim with rel {T.GUIDES_OF}); DCCs get no guides")
    for prim in curves:
        _check_curves(prim, tgt, mpu, rep, is_guides=prim in guides)
    for prim in guides:
        _check_guides_of(prim, rep)
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            _check_mesh(prim, rep)
    if tgt.unreal_primvars:
        _check_groom_api(stage, curves, rep)
    if tgt.skin and not any(p.IsA(UsdGeom.Mesh) for p in stage.Traverse()):
        rep.warn("/", None, "houdini.skin", "no Mesh: Houdini's groom tools need the head as skin")
    return rep.findings


# --------------------------------------------------------------------------------------------
def _check_stage(stage: Usd.Stage, tgt: T.Target, rep: _Report) -> None:
    layer = stage.GetRootLayer()
    if not layer.pseudoRoot.HasInfo(UsdGeom.Tokens.metersPerUnit):
        rep.error("/", "metersPerUnit", "stage.metersPerUnit", "not authored: consumers guess the units")
    else:
        mpu = UsdGeom.GetStageMetersPerUnit(stage)
        if not UsdGeom.LinearUnitsAre(mpu, tgt.meters_per_unit):
            rep.error("/", "metersPerUnit", "stage.metersPerUnit",
                      f"is {mpu}, {tgt.name} expects {tgt.meters_per_unit}")
    if not layer.pseudoRoot.HasInfo(UsdGeom.Tokens.upAxis):
        rep.error("/", "upAxis", "stage.upAxis", "not authored: consumers guess the up axis")
    elif UsdGeom.GetStageUpAxis(stage) != tgt.up_axis:
        rep.error("/", "upAxis", "stage.upAxis", f"is {UsdGeom.GetStageUpAxis(stage)}, {tgt.name} expects "
                  f"{tgt.up_axis}")
    prim = stage.GetDefaultPrim()
    if not prim or not prim.IsValid():
        rep.error("/", "defaultPrim", "stage.defaultPrim", "no valid defaultPrim: references to the file need one")


def _expected_size(curves: UsdGeom.BasisCurves, interpolation: str, t) -> int | None:
    return {
        UsdGeom.Tokens.constant: 1,
        UsdGeom.Tokens.uniform: curves.ComputeUniformDataSize(t),
        UsdGeom.Tokens.vertex: curves.ComputeVertexDataSize(t),
        UsdGeom.Tokens.varying: curves.ComputeVaryingDataSize(t),
        UsdGeom.Tokens.faceVarying: curves.ComputeVaryingDataSize(t),
    }.get(interpolation)


def _size_message(curves, size: int, interpolation: str, expected: int, t) -> str:
    fits = curves.ComputeInterpolationForSize(size, t)
    hint = f"; {size} values fit '{fits}' interpolation" if fits else ""
    return f"{size} values for '{interpolation}' interpolation, expected {expected}{hint}"


def _check_curves(prim: Usd.Prim, tgt: T.Target, mpu: float, rep: _Report, *, is_guides: bool) -> None:
    path = prim.GetPath()
    curves = UsdGeom.BasisCurves(prim)
    kind = curves.GetTypeAttr().Get()
    if kind != UsdGeom.Tokens.linear:
        rep.error(path, "type", "curves.type", f"is {kind or 'unauthored (cubic)'}: hair polylines are linear")
    wrap = curves.GetWrapAttr().Get()
    if wrap not in (None, UsdGeom.Tokens.nonperiodic):
        rep.error(path, "wrap", "curves.wrap", f"is {wrap}: hair curves are nonperiodic (open)")
    counts_attr, points_attr = curves.GetCurveVertexCountsAttr(), curves.GetPointsAttr()
    if not counts_attr.HasValue():
        rep.error(path, "curveVertexCounts", "curves.counts", "missing")
        return
    if not points_attr.HasValue():
        rep.error(path, "points", "curves.points", "missing")
        return
    widths_attr = curves.GetWidthsAttr()
    if not widths_attr.HasValue():
        rep.error(path, "widths", "widths.missing", "missing: usdview draws no tubes and DCCs guess a width")
    else:
        interp = curves.GetWidthsInterpolation()
        if interp != UsdGeom.Tokens.vertex:
            if tgt.name == "blender":
                rep.error(path, "widths", "widths.interpolation",
                          f"interpolation '{interp}': Blender reads non-constant widths per point, use 'vertex'")
            else:
                rep.warn(path, "widths", "widths.interpolation", f"interpolation '{interp}', pipeline files use 'vertex'")
    if not curves.GetExtentAttr().HasValue():
        rep.error(path, "extent", "extent.missing", "missing: bounds must be computed on load (and include widths)")
    bad_before = len(rep.findings)
    for attr in (points_attr, widths_attr, curves.GetExtentAttr()):
        if attr.GetNumTimeSamples() > limits.MAX_TIME_SAMPLES:
            raise LimitError(f"{attr.GetNumTimeSamples():,} time samples exceed the cap of {limits.MAX_TIME_SAMPLES:,} "
                             "(fhm.model.limits.MAX_TIME_SAMPLES)", file=rep.source, prim=str(path),
                             attribute=attr.GetName())
    samples = sorted(set(points_attr.GetTimeSamples()) | set(widths_attr.GetTimeSamples())
                     | set(curves.GetExtentAttr().GetTimeSamples()))
    times = [Usd.TimeCode(t) for t in samples] or [Usd.TimeCode.Default()]
    # the time samples are read one by one, but their count is bounded as fhm.io.load bounds it
    counts = read_array(counts_attr, times[0], INTS, file=rep.source)
    n_points = int(np.asarray(counts, np.int64).sum())
    if len(times) * n_points > limits.MAX_POINTS:
        raise LimitError(f"{len(times):,} time samples x {n_points:,} points exceed the cap of {limits.MAX_POINTS:,} "
                         "points (fhm.model.limits.MAX_POINTS)", file=rep.source, prim=str(path), attribute="points")
    for t in times:
        _check_curves_at(curves, t, tgt, mpu, rep)
        if len(rep.findings) > bad_before + 20:
            break  # one broken frame is enough to say so
    _check_primvars(curves, tgt, rep, is_guides=is_guides)


def _check_curves_at(curves: UsdGeom.BasisCurves, t, tgt: T.Target, mpu: float, rep: _Report) -> None:
    path = curves.GetPath()
    at = "" if t.IsDefault() else f" at time {t.GetValue():g}"
    src = dict(file=rep.source, at=at)
    counts = read_array(curves.GetCurveVertexCountsAttr(), t, INTS, **src).astype(np.int64)
    if counts.size == 0:
        rep.error(path, "curveVertexCounts", "curves.counts", f"empty{at}: no curves")
        return
    if (counts < 2).any():
        i = int(np.flatnonzero(counts < 2)[0])
        rep.error(path, "curveVertexCounts", "curves.counts", f"curve {i} has {counts[i]} vertices{at}; "
                  "linear curves need at least 2")
        return
    points = read_array(curves.GetPointsAttr(), t, VEC3, **src).astype(np.float64)
    expected = int(counts.sum())
    if len(points) != expected:
        rep.error(path, "points", "curves.points",
                  f"curveVertexCounts sum to {expected} vertices but points has {len(points)}{at}")
        return
    if not np.isfinite(points).all():
        i = int(np.flatnonzero(~np.isfinite(points).all(axis=1))[0])
        rep.error(path, "points", "curves.points", f"point {i} is not finite{at}")
        return
    widths_attr = curves.GetWidthsAttr()
    w = None
    if widths_attr.HasValue():
        raw = read_array(widths_attr, t, FLOATS, **src).astype(np.float64)
        interp = curves.GetWidthsInterpolation()
        size = _expected_size(curves, interp, t)
        if size is None or len(raw) != size:
            rep.error(path, "widths", "widths.size", _size_message(curves, len(raw), interp, size or 0, t) + at)
        elif not (np.isfinite(raw) & (raw > 0)).all():
            i = int(np.flatnonzero(~(np.isfinite(raw) & (raw > 0)))[0])
            rep.error(path, "widths", "widths.nonpositive", f"width {i} is {raw[i]}{at}: diameters are positive")
        else:
            w = (np.full(len(points), raw[0]) if interp == UsdGeom.Tokens.constant
                 else np.repeat(raw, counts) if interp == UsdGeom.Tokens.uniform
                 else raw if interp == UsdGeom.Tokens.vertex else None)
            _check_diameter(curves.GetPrim(), raw, mpu, rep, at)
    ext_attr = curves.GetExtentAttr()
    if ext_attr.HasValue():
        ext = read_array(ext_attr, t, VEC3, **src).astype(np.float64)
        half = 0.5 * (w if w is not None else np.zeros(len(points)))[:, None]
        lo, hi = (points - half).min(axis=0), (points + half).max(axis=0)
        tol = 4 * np.finfo(np.float32).eps * max(1.0, float(np.abs(points).max()))
        if ext.shape != (2, 3) or (ext[0] > lo + tol).any() or (ext[1] < hi - tol).any():
            rep.error(path, "extent", "extent.containment",
                      f"{ext.tolist()} does not contain the points grown by half their widths "
                      f"([{lo.tolist()}, {hi.tolist()}]){at}")


def _check_diameter(prim: Usd.Prim, widths: np.ndarray, mpu: float, rep: _Report, at: str) -> None:
    """Widths are diameters: compare with the recorded hair width, else with human hair."""
    path = prim.GetPath()
    median_m = float(np.median(widths)) * mpu
    recorded = prim.GetCustomDataByKey(T.HAIR_WIDTH_KEY)
    if recorded is not None and (isinstance(recorded, bool) or not isinstance(recorded, (int, float))
                                 or not math.isfinite(recorded) or recorded <= 0):
        raise FileFormatError(f"customData {T.HAIR_WIDTH_KEY} is {str(recorded)[:40]!r}, not a positive number of "
                              "metres", file=rep.source, prim=str(path))
    if recorded:
        ratio = median_m / float(recorded)
        if abs(ratio - 1.0) <= WIDTH_RTOL:
            return
        if abs(ratio - 0.5) <= 0.5 * WIDTH_RTOL:
            rep.error(path, "widths", "widths.radius",
                      f"are half the recorded hair diameter ({float(recorded):.3g} m){at}: radii written where USD "
                      "wants diameters; double them")
        else:
            rep.error(path, "widths", "widths.units",
                      f"are {ratio:.4g} x the recorded hair diameter ({float(recorded):.3g} m; metersPerUnit "
                      f"{mpu}){at}: not converted to the stage's units?")
    elif not MIN_DIAMETER_M <= median_m <= MAX_DIAMETER_M:
        rep.warn(path, "widths", "widths.implausible",
                 f"median diameter {median_m:.3g} m (metersPerUnit {mpu}){at} is not hair-like "
                 f"({MIN_DIAMETER_M:g}-{MAX_DIAMETER_M:g} m): radius or unit mix-up?")


def _check_primvars(curves: UsdGeom.BasisCurves, tgt: T.Target, rep: _Report, *, is_guides: bool) -> None:
    path = curves.GetPath()
    api = UsdGeom.PrimvarsAPI(curves)
    t = Usd.TimeCode.EarliestTime()
    present = {}
    for pv in api.GetPrimvars():
        name = str(pv.GetPrimvarName())
        attr = pv.GetName()
        present[name] = pv
        if not Sdf.Path.IsValidNamespacedIdentifier(name):
            rep.error(path, attr, "primvar.name", "is not a valid USD identifier")
        if not pv.HasValue():
            continue
        interp = pv.GetInterpolation()
        type_name = pv.GetTypeName()
        if not type_name.isArray:
            if interp != UsdGeom.Tokens.constant:
                rep.error(path, attr, "primvar.size", f"a single value with '{interp}' interpolation")
            if tgt.name == "blender":
                rep.warn(path, attr, "blender.primvar", "is not an array: Blender skips it")
        else:
            _check_primvar_size(curves, pv, t, rep)
        spec = T.KNOWN_PRIMVARS.get(name)
        if spec is not None:
            if type_name not in spec.types:
                rep.error(path, attr, "primvar.type",
                          f"has type {type_name}, expected {' or '.join(str(x) for x in spec.types)}")
            if interp not in spec.interpolations and not (tgt.constants_as_arrays and type_name.isArray
                                                          and interp == UsdGeom.Tokens.uniform):
                rep.error(path, attr, "primvar.interpolation",
                          f"has interpolation '{interp}', expected {' or '.join(spec.interpolations)}")
        if tgt.unreal_primvars and name.lower().startswith("groom_"):
            if name != name.lower():
                rep.error(path, attr, "unreal.primvar", "Unreal reads only lowercase groom_* names")
            if type_name.scalarType not in T.UNREAL_SCALAR_TYPES:
                rep.error(path, attr, "unreal.primvar", f"type {type_name} is not one Unreal converts")
    if "displayColor" not in present:
        rep.warn(path, None, "color.missing", "no primvars:displayColor: viewports draw it grey")
    if tgt.unreal_primvars:
        for spec in T.UNREAL_PRIMVARS:
            if spec.name not in present:
                rep.error(path, f"primvars:{spec.name}", "unreal.primvar", "missing")
        pv = present.get(T.GROOM_GUIDE.name)
        if pv is not None and pv.HasValue() and _numeric_array(pv):
            flags = _flattened(pv, t, rep)
            want = 1 if is_guides else 0
            if flags.size and (flags != want).any():
                rep.error(path, pv.GetName(), "unreal.guideFlag",
                          f"must be {want} on every curve of the {'guides' if is_guides else 'hair'} prim")
    if tgt.rest and is_guides:
        pv = present.get(T.REST.name)
        if pv is None or not pv.HasValue():
            rep.error(path, "primvars:rest", "houdini.rest", "missing: Houdini's guide tools need the rest pose")
        elif pv.GetTypeName() != T.REST.types[0] or pv.GetInterpolation() != UsdGeom.Tokens.vertex:
            rep.error(path, pv.GetName(), "houdini.rest",
                      f"is {pv.GetTypeName()} '{pv.GetInterpolation()}', expected point3f[] 'vertex'")


def _check_primvar_size(curves: UsdGeom.BasisCurves, pv: UsdGeom.Primvar, t, rep: _Report) -> None:
    """Rules primvar.size and primvar.indices for an array primvar (of any type)."""
    path, attr, interp = curves.GetPath(), pv.GetName(), pv.GetInterpolation()
    value = read_value(pv.GetAttr(), t, file=rep.source)
    if value is None:
        return  # no value at the earliest time (time samples that start later): nothing to size
    try:
        n_values = len(value)
    except TypeError:
        raise FileFormatError(f"holds a {type(value).__name__}, expected {pv.GetTypeName()}", file=rep.source,
                              prim=str(path), attribute=attr) from None
    idx = read_array(pv.GetIndicesAttr(), t, INTS, file=rep.source) if pv.IsIndexed() else None
    size = n_values if idx is None else len(idx)
    elem = max(pv.GetElementSize(), 1)
    expected = _expected_size(curves, interp, t)
    if expected is None:
        rep.error(path, attr, "primvar.size", f"unknown interpolation '{interp}'")
    elif size != expected * elem:
        rep.error(path, attr, "primvar.size", _size_message(curves, size, interp, expected * elem, t))
    if idx is not None and idx.size and (idx.min() < 0 or idx.max() >= n_values):
        rep.error(path, attr, "primvar.indices", f"indices outside [0, {n_values})")


def _check_guides_of(prim: Usd.Prim, rep: _Report) -> None:
    rel = prim.GetRelationship(T.GUIDES_OF)
    targets = rel.GetTargets()
    stage = prim.GetStage()
    hair = [stage.GetPrimAtPath(t) for t in targets]
    if len(targets) != 1 or not hair[0] or not hair[0].IsA(UsdGeom.BasisCurves):
        rep.error(prim.GetPath(), T.GUIDES_OF, "structure.guidesOf",
                  f"must target one BasisCurves prim, targets {[str(t) for t in targets]}")
        return
    flags = UsdGeom.PrimvarsAPI(hair[0]).GetPrimvar(T.IS_GUIDE.name)
    t = Usd.TimeCode.EarliestTime()
    counts = UsdGeom.BasisCurves(prim).GetCurveVertexCountsAttr()
    n_guides = len(read_array(counts, t, INTS, file=rep.source)) if counts.HasValue() else 0
    if flags and flags.HasValue() and _numeric_array(flags):
        marked = int(_flattened(flags, t, rep).astype(bool).sum())
        if marked != n_guides:
            rep.warn(prim.GetPath(), T.GUIDES_OF, "structure.guidesOf",
                     f"{n_guides} guides but {hair[0].GetPath()} marks {marked} hairs as guides")


def _check_mesh(prim: Usd.Prim, rep: _Report) -> None:
    mesh = UsdGeom.Mesh(prim)

    def array(attr, kind):
        return read_array(attr, _time(attr), kind, file=rep.source) if attr.HasValue() else np.zeros(0, np.int64)

    counts = array(mesh.GetFaceVertexCountsAttr(), INTS).astype(np.int64)
    index = array(mesh.GetFaceVertexIndicesAttr(), INTS).astype(np.int64)
    n_points = len(array(mesh.GetPointsAttr(), VEC3))
    if index.size != counts.sum() or (index.size and (index.min() < 0 or index.max() >= n_points)):
        rep.error(prim.GetPath(), "faceVertexIndices", "mesh.topology",
                  f"{index.size} indices for faces needing {int(counts.sum())}, over {n_points} points")
    if not mesh.GetExtentAttr().HasValue():
        rep.error(prim.GetPath(), "extent", "extent.missing", "missing")


def _time(attr: Usd.Attribute) -> Usd.TimeCode:
    """The default value when there is one, else the earliest time sample."""
    return Usd.TimeCode.EarliestTime() if attr.GetNumTimeSamples() else Usd.TimeCode.Default()


def _numeric_array(pv: UsdGeom.Primvar) -> bool:
    """Whether the primvar is declared a numeric array (other types are the type rules' business)."""
    tn = pv.GetTypeName()
    return bool(tn) and tn.isArray and tn.scalarType.type.typeName in NUMBERS.types


def _flattened(pv: UsdGeom.Primvar, t, rep: _Report, kind=NUMBERS) -> np.ndarray:
    """A primvar's values through its indices; indices out of range are dropped (rule primvar.indices
    reports them)."""
    values = read_array(pv.GetAttr(), t, kind, file=rep.source)
    if not pv.IsIndexed():
        return values
    idx = read_array(pv.GetIndicesAttr(), t, INTS, file=rep.source)
    return values[idx[(idx >= 0) & (idx < len(values))]]


def applied_schemas(prim: Usd.Prim) -> list[str]:
    """API schema names applied on ``prim``, registered or not (pxr lists only registered ones)."""
    op = prim.GetMetadata("apiSchemas")
    if op is None:
        return []
    return [str(x) for x in op.ApplyOperations([])]


def _check_groom_api(stage: Usd.Stage, curves: list, rep: _Report) -> None:
    groom_prims = [p for p in stage.Traverse() if T.GROOM_API in applied_schemas(p)]
    if not groom_prims:
        rep.error("/", None, "unreal.groomAPI", f"no prim has the {T.GROOM_API} applied schema: Unreal imports "
                  "the curves as plain geometry, not a groom")
        return
    roots = {p.GetPath() for p in groom_prims}
    for prim in curves:
        if not any(prim.GetPath().HasPrefix(r) for r in roots):
            rep.error(prim.GetPath(), None, "unreal.groomAPI", f"is not below a prim with {T.GROOM_API}: Unreal "
                      "leaves it out of the groom")
