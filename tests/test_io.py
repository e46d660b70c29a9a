"""Native USD I/O: exact round trips, the schema's declarations, and clear errors for bad files."""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from pxr import Sdf, Usd, UsdGeom, Vt

import fhm
from fhm.errors import FileFormatError, SchemaVersionError, ValidationError
from fhm.io import read_stage, write_stage
from fhm.io import schema as S

from grooms import random_groom, random_strands

FORMATS = ("usda", "usdc", "usd")


def assert_same_groom(a: fhm.Groom, b: fhm.Groom) -> None:
    for field in ("guides", "branch_count", "thickness", "randomness", "scalp_direction"):
        x, y = getattr(a, field), getattr(b, field)
        assert x.dtype == y.dtype and x.shape == y.shape, field
        assert x.tobytes() == y.tobytes(), field  # bit-identical, not merely close
    assert (a.seed, a.hair_width) == (b.seed, b.hair_width)
    assert (a.color is None) == (b.color is None)
    if a.color is not None:
        assert a.color.tobytes() == b.color.tobytes()
    assert (a.head is None) == (b.head is None)
    if a.head is not None:
        assert a.head.vertices.tobytes() == b.head.vertices.tobytes()
        assert a.head.faces.tobytes() == b.head.faces.tobytes()
        assert a.head.ellipsoid_radii.tobytes() == b.head.ellipsoid_radii.tobytes()
        assert a.head.ellipsoid_center.tobytes() == b.head.ellipsoid_center.tobytes()


def assert_same_strands(a: fhm.Strands, b: fhm.Strands) -> None:
    for field in ("flat_points", "counts", "bundle_id", "is_guide", "widths"):
        x, y = getattr(a, field), getattr(b, field)
        assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), field


# -- round trips -------------------------------------------------------------------------------
@pytest.mark.parametrize("fmt", FORMATS)
def test_groom_round_trip_on_disk(tmp_path, fmt):
    g = random_groom(np.random.default_rng(2), color=True)
    path = fhm.io.save(g, tmp_path / f"g.{fmt}")
    assert_same_groom(g, fhm.io.load(path))


@pytest.mark.parametrize("fmt", FORMATS)
def test_strands_round_trip_on_disk(tmp_path, fmt):
    for ragged in (True, False):
        s = random_strands(np.random.default_rng(3), ragged=ragged)
        path = fhm.io.save(s, tmp_path / f"s{ragged}.{fmt}")
        assert_same_strands(s, fhm.io.load(path))


def test_round_trip_on_in_memory_stage():
    rng = np.random.default_rng(4)
    g = random_groom(rng)
    assert_same_groom(g, read_stage(write_stage(g)))
    s = random_strands(rng)
    assert_same_strands(s, read_stage(write_stage(s)))


def test_file_format_follows_suffix(tmp_path):
    g = random_groom(np.random.default_rng(5), bundles=2, head=False)
    assert (fhm.io.save(g, tmp_path / "a.usda")).read_bytes().startswith(b"#usda 1.0")
    assert (fhm.io.save(g, tmp_path / "a.usdc")).read_bytes().startswith(b"PXR-USDC")
    assert (fhm.io.save(g, tmp_path / "a.usd")).read_bytes().startswith(b"PXR-USDC")


def test_rewritten_file_is_reread_not_cached(tmp_path):
    rng = np.random.default_rng(6)
    path = tmp_path / "g.usda"
    a, b = random_groom(rng, bundles=3), random_groom(rng, bundles=4)
    fhm.io.save(a, path)
    first = fhm.io.load(path)
    fhm.io.save(b, path)
    assert first.n_bundles == 3 and fhm.io.load(path).n_bundles == 4


finite32 = st.floats(-1e6, 1e6, width=32, allow_nan=False, allow_infinity=False)


@st.composite
def grooms(draw):
    b = draw(st.integers(1, 8))
    p = draw(st.integers(2, 24))
    guides = draw(hnp.arrays(np.float32, (b, p, 3), elements=finite32))
    dirs = draw(hnp.arrays(np.float64, (b, 3), elements=st.floats(-1, 1)))
    dirs[np.linalg.norm(dirs, axis=1) < 1e-3] = (0.0, 1.0, 0.0)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    nonneg = st.floats(0, 1e3, width=32)
    return fhm.Groom(
        guides, draw(hnp.arrays(np.int32, b, elements=st.integers(0, 10_000))),
        draw(hnp.arrays(np.float32, b, elements=nonneg)), draw(hnp.arrays(np.float32, b, elements=nonneg)),
        dirs.astype(np.float32), seed=draw(st.integers(0, 2**31 - 1)),
        hair_width=draw(st.floats(2.0**-24, 1.0, width=32)),
        color=draw(st.none() | hnp.arrays(np.float32, (b, 3), elements=st.floats(0, 1, width=32))))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(g=grooms(), fmt=st.sampled_from(FORMATS))
def test_random_grooms_round_trip_exactly(tmp_path, g, fmt):
    assert_same_groom(g, fhm.io.load(fhm.io.save(g, tmp_path / f"p.{fmt}")))


# -- the schema as authored --------------------------------------------------------------------
def test_declarations_match_the_schema_table():
    stage = write_stage(random_groom(np.random.default_rng(7), color=True))
    layer = stage.GetRootLayer()
    assert layer.customLayerData[S.SCHEMA_VERSION_KEY] == 1
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0 and UsdGeom.GetStageUpAxis(stage) == "Y"
    assert stage.GetDefaultPrim().GetPath() == Sdf.Path("/Groom")
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/Groom/Guides"))
    assert curves.GetTypeAttr().Get() == "linear" and curves.GetWrapAttr().Get() == "nonperiodic"
    assert curves.GetPointsAttr().GetTypeName() == Sdf.ValueTypeNames.Point3fArray
    assert curves.GetWidthsAttr().Get() is not None and curves.GetExtentAttr().Get() is not None
    t = Usd.TimeCode.Default()
    assert curves.ComputeVertexDataSize(t) == len(curves.GetPointsAttr().Get())
    api = UsdGeom.PrimvarsAPI(curves)
    for spec in S.GROOM_PRIMVARS:
        pv = api.GetPrimvar(spec.name)
        name, type_name, interpolation, element_size = pv.GetDeclarationInfo()
        assert (name, type_name, interpolation, element_size) == (spec.name, spec.type_name, spec.interpolation, 1)
        assert pv.GetAttr().GetName() == spec.attribute
        if spec.is_array:
            assert curves.ComputeInterpolationForSize(len(pv.Get()), t) == spec.interpolation == "uniform"
    head = stage.GetPrimAtPath("/Groom/Head")
    assert head.IsA(UsdGeom.Mesh) and head.GetAttribute(S.ELLIPSOID_RADII).GetTypeName() == Sdf.ValueTypeNames.Float3


def test_strands_declarations():
    stage = write_stage(random_strands(np.random.default_rng(8)))
    api = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/Groom/Strands"))
    assert api.GetPrimvar("fhm:bundleId").GetDeclarationInfo() == ("fhm:bundleId", Sdf.ValueTypeNames.IntArray,
                                                                   "uniform", 1)
    assert api.GetPrimvar("fhm:isGuide").GetDeclarationInfo()[1:3] == (Sdf.ValueTypeNames.BoolArray, "uniform")
    assert UsdGeom.BasisCurves(stage.GetPrimAtPath("/Groom/Strands")).GetWidthsInterpolation() == "vertex"


def test_save_is_atomic_and_leaves_no_temp_files(tmp_path):
    g = random_groom(np.random.default_rng(9), bundles=2)
    fhm.io.save(g, tmp_path / "g.usdc")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.usdc"]
    with pytest.raises(FileFormatError, match="does not exist"):
        fhm.io.save(g, tmp_path / "missing" / "g.usda")
    with pytest.raises(FileFormatError, match="cannot save"):
        fhm.io.save(g, tmp_path / "g.obj")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.usdc"]


def test_failed_write_keeps_the_old_file(tmp_path):
    path = tmp_path / "g.usda"
    fhm.io.save(random_groom(np.random.default_rng(10), bundles=2), path)
    before = path.read_bytes()
    with pytest.raises(ValidationError):
        fhm.io.save("not a groom", path)
    assert path.read_bytes() == before


# -- bad files ---------------------------------------------------------------------------------
def _stage_file(tmp_path, mutate, obj=None, name="bad.usda"):
    """Write a valid groom stage, apply ``mutate(stage)``, export to ``name``."""
    stage = write_stage(obj if obj is not None else random_groom(np.random.default_rng(11), bundles=4))
    mutate(stage)
    path = tmp_path / name
    stage.GetRootLayer().Export(str(path))
    return path


def _guides(stage):
    return UsdGeom.BasisCurves(stage.GetPrimAtPath("/Groom/Guides"))


def _primvar(stage, name):
    return UsdGeom.PrimvarsAPI(_guides(stage)).GetPrimvar(name)


def _load_error(path, cls=FileFormatError):
    with pytest.raises(cls) as err:
        fhm.io.load(path)
    return err.value


def test_missing_directory_and_unsupported_files(tmp_path):
    assert "no such file" in str(_load_error(tmp_path / "nope.usda"))
    assert "directory" in str(_load_error(tmp_path))
    (tmp_path / "x.obj").write_text("v 0 0 0\n")
    assert "unsupported file type" in str(_load_error(tmp_path / "x.obj"))


@pytest.mark.parametrize("name,content,words", [
    ("garbage.usda", b"#usda 1.0\n( this is not usd", "not a readable USD file"),
    ("notext.usda", b"hello world\n", "not a readable USD file"),
    ("truncated.usdc", b"PXR-USDC" + b"\0" * 40, "not a readable USD file"),
    ("image.usd", b"\x89PNG\r\n\x1a\n" + b"\0" * 64, "not a USD file"),
])
def test_corrupt_or_foreign_bytes(tmp_path, name, content, words):
    (tmp_path / name).write_bytes(content)
    err = _load_error(tmp_path / name)
    assert err.file == str(tmp_path / name) and words in str(err)


def test_truncated_real_crate_file(tmp_path):
    path = fhm.io.save(random_groom(np.random.default_rng(12)), tmp_path / "g.usdc")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    assert "not a readable USD file" in str(_load_error(path))


def test_no_curves(tmp_path):
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.Xform.Define(stage, "/World")
    UsdGeom.Sphere.Define(stage, "/World/Ball")
    path = tmp_path / "nocurves.usda"
    stage.GetRootLayer().Export(str(path))
    assert "no BasisCurves" in str(_load_error(path))


def test_native_file_without_guides(tmp_path):
    path = _stage_file(tmp_path, lambda s: s.RemovePrim("/Groom/Guides"))
    assert "neither" in str(_load_error(path))


def test_counts_not_matching_points(tmp_path):
    path = _stage_file(tmp_path, lambda s: _guides(s).GetCurveVertexCountsAttr().Set(Vt.IntArray([20, 20, 20, 19])))
    err = _load_error(path)
    assert (err.prim, err.attribute) == ("/Groom/Guides", "points") and "79 vertices but points has 80" in str(err)


def test_negative_count(tmp_path):
    path = _stage_file(tmp_path, lambda s: _guides(s).GetCurveVertexCountsAttr().Set(Vt.IntArray([20, -20, 40, 40])))
    err = _load_error(path)
    assert (err.attribute, err.index) == ("curveVertexCounts", 1) and "negative" in str(err)
    assert str(err).startswith(str(path) + ": </Groom/Guides>: attribute 'curveVertexCounts'[1]")


def test_single_vertex_curve(tmp_path):
    path = _stage_file(tmp_path, lambda s: _guides(s).GetCurveVertexCountsAttr().Set(Vt.IntArray([20, 20, 39, 1])))
    assert (_load_error(path).attribute, _load_error(path).index) == ("curveVertexCounts", 3)


def test_unequal_guide_lengths(tmp_path):
    path = _stage_file(tmp_path, lambda s: _guides(s).GetCurveVertexCountsAttr().Set(Vt.IntArray([20, 20, 19, 21])))
    err = _load_error(path)
    assert (err.attribute, err.index) == ("curveVertexCounts", 2) and "share one point count" in str(err)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nan_points(tmp_path, bad):
    def mutate(s):
        pts = np.asarray(_guides(s).GetPointsAttr().Get()).copy()
        pts[45, 2] = bad
        _guides(s).GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts))
    err = _load_error(_stage_file(tmp_path, mutate))
    assert (err.attribute, err.index) == ("points", 45) and "curve 2" in str(err)


def test_primvar_wrong_length(tmp_path):
    path = _stage_file(tmp_path, lambda s: _primvar(s, "fhm:thickness").Set(Vt.FloatArray([0.1, 0.1, 0.1])))
    err = _load_error(path)
    assert err.attribute == "primvars:fhm:thickness" and "3 values for 'uniform' interpolation, expected 4" in str(err)


def test_primvar_wrong_interpolation(tmp_path):
    path = _stage_file(tmp_path, lambda s: _primvar(s, "fhm:randomness").SetInterpolation("constant"))
    err = _load_error(path)
    assert err.attribute == "primvars:fhm:randomness" and "'constant'" in str(err)


def test_primvar_vertex_sized_but_declared_uniform(tmp_path):
    path = _stage_file(tmp_path, lambda s: _primvar(s, "fhm:thickness").Set(Vt.FloatArray([0.1] * 80)))
    assert "fits 'varying'" in str(_load_error(path))


def test_primvar_wrong_type(tmp_path):
    def mutate(s):
        api = UsdGeom.PrimvarsAPI(_guides(s))
        api.RemovePrimvar("fhm:branchCount")
        api.CreatePrimvar("fhm:branchCount", Sdf.ValueTypeNames.FloatArray, "uniform").Set(Vt.FloatArray([1, 2, 3, 4]))
    err = _load_error(_stage_file(tmp_path, mutate))
    assert err.attribute == "primvars:fhm:branchCount" and "float[]" in str(err)


def test_missing_required_primvar(tmp_path):
    path = _stage_file(tmp_path, lambda s: UsdGeom.PrimvarsAPI(_guides(s)).RemovePrimvar("fhm:scalpDirection"))
    assert _load_error(path).attribute == "primvars:fhm:scalpDirection"


def test_negative_branch_count_in_file(tmp_path):
    path = _stage_file(tmp_path, lambda s: _primvar(s, "fhm:branchCount").Set(Vt.IntArray([3, 4, -5, 6])))
    err = _load_error(path, ValidationError)
    assert (err.file, err.prim, err.attribute, err.index) == (str(path), "/Groom/Guides", "primvars:fhm:branchCount", 2)


def test_non_unit_scalp_direction_in_file(tmp_path):
    def mutate(s):
        d = np.asarray(_primvar(s, "fhm:scalpDirection").Get()).copy()
        d[3] *= 2
        _primvar(s, "fhm:scalpDirection").Set(Vt.Vec3fArray.FromNumpy(d))
    err = _load_error(_stage_file(tmp_path, mutate), ValidationError)
    assert (err.attribute, err.index) == ("primvars:fhm:scalpDirection", 3) and "unit vector" in str(err)


def test_widths_wrong_size(tmp_path):
    path = _stage_file(tmp_path, lambda s: _guides(s).GetWidthsAttr().Set(Vt.FloatArray([1e-4] * 7)))
    assert _load_error(path).attribute == "widths"


@pytest.mark.parametrize("version", [2, 0, "one"])
def test_unknown_schema_version(tmp_path, version):
    def mutate(s):
        s.GetRootLayer().customLayerData = {S.SCHEMA_VERSION_KEY: version}
    err = _load_error(_stage_file(tmp_path, mutate), SchemaVersionError)
    assert "fhm:schemaVersion" in str(err) and repr(version) in str(err)


def test_cubic_and_periodic_curves_are_refused(tmp_path):
    def cubic(s):
        _guides(s).GetTypeAttr().Set("cubic")
        _guides(s).CreateBasisAttr("bspline")
    assert "cubic curves (bspline)" in str(_load_error(_stage_file(tmp_path, cubic)))
    assert "periodic" in str(_load_error(_stage_file(tmp_path, lambda s: _guides(s).GetWrapAttr().Set("periodic"),
                                                     name="p.usda")))


def test_basis_is_ignored_for_linear_curves(tmp_path):
    path = _stage_file(tmp_path, lambda s: _guides(s).CreateBasisAttr("catmullRom"))
    assert isinstance(fhm.io.load(path), fhm.Groom)


def test_native_file_in_other_units_is_refused(tmp_path):
    path = _stage_file(tmp_path, lambda s: UsdGeom.SetStageMetersPerUnit(s, 0.01))
    assert "metres" in str(_load_error(path))


# -- third-party curves -------------------------------------------------------------------------
def _foreign_stage(up="Y", mpu=1.0):
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, up)
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    xf = UsdGeom.Xform.Define(stage, "/World")
    return stage, xf


def test_third_party_curves_import_as_strands(tmp_path):
    stage, _ = _foreign_stage()
    a = UsdGeom.BasisCurves.Define(stage, "/World/HairA")
    a.CreateTypeAttr("linear")
    a.CreateBasisAttr("bezier")  # ignored for linear curves
    a.CreateCurveVertexCountsAttr(Vt.IntArray([3, 2]))
    a.CreatePointsAttr(Vt.Vec3fArray([(0, 0, 0), (0, 1, 0), (0, 2, 0), (1, 0, 0), (1, 1, 0)]))
    a.CreateWidthsAttr(Vt.FloatArray([0.01, 0.02]))
    a.SetWidthsInterpolation("uniform")
    b = UsdGeom.BasisCurves.Define(stage, "/World/HairB")
    b.CreateTypeAttr("linear")
    b.CreateCurveVertexCountsAttr(Vt.IntArray([2]))
    b.CreatePointsAttr(Vt.Vec3fArray([(5, 5, 5), (6, 6, 6)]))
    path = tmp_path / "foreign.usda"
    stage.GetRootLayer().Export(str(path))
    s = fhm.io.load(path)
    assert isinstance(s, fhm.Strands)
    np.testing.assert_array_equal(s.counts, [3, 2, 2])
    np.testing.assert_array_equal(s.flat_points[-1], [6, 6, 6])
    np.testing.assert_allclose(s.widths, [0.01] * 3 + [0.02] * 2 + [fhm.model.DEFAULT_HAIR_WIDTH] * 2, rtol=1e-6)
    assert (s.bundle_id == -1).all() and not s.is_guide.any()


def test_guide_copies_are_read_once(tmp_path):
    """A curves prim with ``fhm:guidesOf`` copying curves of another prim read with it is skipped."""
    stage, _ = _foreign_stage()
    hair = UsdGeom.BasisCurves.Define(stage, "/World/Hair")
    hair.CreateTypeAttr("linear")
    hair.CreateCurveVertexCountsAttr(Vt.IntArray([2, 2]))
    hair.CreatePointsAttr(Vt.Vec3fArray([(0, 0, 0), (0, 1, 0), (1, 0, 0), (1, 1, 0)]))
    guides = UsdGeom.BasisCurves.Define(stage, "/World/Guides")
    guides.CreateTypeAttr("linear")
    guides.CreateCurveVertexCountsAttr(Vt.IntArray([2]))
    guides.CreatePointsAttr(Vt.Vec3fArray([(0, 0, 0), (0, 1, 0)]))
    rel = guides.GetPrim().CreateRelationship(S.GUIDES_OF)
    rel.SetTargets([hair.GetPath()])
    path = tmp_path / "copies.usda"
    stage.GetRootLayer().Export(str(path))
    assert fhm.io.load(path).n_strands == 2
    stage.RemovePrim(hair.GetPath())  # the copied prim is gone: the copies are all there is, so they are read
    stage.GetRootLayer().Export(str(path))
    assert fhm.io.load(path).n_strands == 1


def test_third_party_units_axes_and_transforms(tmp_path):
    stage, xf = _foreign_stage(up="Z", mpu=0.01)  # centimetres, Z up, translated by 10 cm in x
    xf.AddTranslateOp().Set((10.0, 0.0, 0.0))
    c = UsdGeom.BasisCurves.Define(stage, "/World/Hair")
    c.CreateTypeAttr("linear")
    c.CreateCurveVertexCountsAttr(Vt.IntArray([2]))
    c.CreatePointsAttr(Vt.Vec3fArray([(0, 0, 0), (0, 0, 30)]))  # 30 cm straight up (Z)
    c.CreateWidthsAttr(Vt.FloatArray([0.01]))
    c.SetWidthsInterpolation("constant")
    path = tmp_path / "cm.usdc"
    stage.GetRootLayer().Export(str(path))
    s = fhm.io.load(path)
    np.testing.assert_allclose(s.flat_points, [[0.1, 0, 0], [0.1, 0.3, 0]], atol=1e-7)  # metres, Y up
    np.testing.assert_allclose(s.widths, 1e-4, rtol=1e-6)
    raw = fhm.io.load(path, convert_units=False)
    np.testing.assert_allclose(raw.flat_points, [[10, 0, 0], [10, 0, 30]])


def test_third_party_curves_with_bad_topology(tmp_path):
    stage, _ = _foreign_stage()
    c = UsdGeom.BasisCurves.Define(stage, "/World/Hair")
    c.CreateTypeAttr("linear")
    c.CreateCurveVertexCountsAttr(Vt.IntArray([4, 4]))
    c.CreatePointsAttr(Vt.Vec3fArray([(0, 0, 0)] * 7))
    path = tmp_path / "bad.usda"
    stage.GetRootLayer().Export(str(path))
    err = _load_error(path)
    assert (err.prim, err.attribute) == ("/World/Hair", "points") and "8 vertices but points has 7" in str(err)


def test_time_sampled_points_read_at_first_sample(tmp_path):
    stage, _ = _foreign_stage()
    c = UsdGeom.BasisCurves.Define(stage, "/World/Hair")
    c.CreateTypeAttr("linear")
    c.CreateCurveVertexCountsAttr(Vt.IntArray([2]))
    c.GetPointsAttr().Set(Vt.Vec3fArray([(0, 0, 0), (0, 1, 0)]), 5.0)
    c.GetPointsAttr().Set(Vt.Vec3fArray([(0, 0, 0), (1, 0, 0)]), 6.0)
    path = tmp_path / "anim.usda"
    stage.GetRootLayer().Export(str(path))
    np.testing.assert_array_equal(fhm.io.load(path).flat_points[1], [0, 1, 0])


def test_tressfx_like_real_curves_file(tmp_path):
    """A real third-party guide set (AMD TressFX ponytail, cm, Y up) authored as USD curves loads intact."""
    tfx = Path(__file__).resolve().parent / "data" / "tressfx" / "ponytail_tail.tfx"
    raw = tfx.read_bytes()
    n, v = np.frombuffer(raw[4:12], "<u4")
    pts = np.frombuffer(raw[296:296 + int(n) * int(v) * 12], "<f4").reshape(-1, 3)
    stage, _ = _foreign_stage(mpu=0.01)
    c = UsdGeom.BasisCurves.Define(stage, "/World/Ponytail")
    c.CreateTypeAttr("linear")
    c.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(int(n), int(v), np.int32)))
    c.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(pts)))
    path = tmp_path / "ponytail.usdc"
    stage.GetRootLayer().Export(str(path))
    s = fhm.io.load(path)
    assert s.n_strands == 255 and s.points.shape == (255, 16, 3)
    np.testing.assert_allclose(s.flat_points, pts * np.float32(0.01), rtol=1e-6)


# -- animation ---------------------------------------------------------------------------------
def _animation(rng, frames=6, vary_randomness=True):
    g = random_groom(rng, bundles=5)
    pts = g.guides[None] + rng.normal(scale=0.01, size=(frames, *g.guides.shape)).astype(np.float32)
    rnd = np.repeat(g.randomness[None], frames, 0) * (np.linspace(1, 2, frames)[:, None] if vary_randomness else 1)
    return fhm.Animation(g, pts, rnd, fps=30.0, start_frame=0.0)


@pytest.mark.parametrize("fmt", FORMATS)
def test_animation_round_trip(tmp_path, fmt):
    for vary in (True, False):
        a = _animation(np.random.default_rng(20), vary_randomness=vary)
        b = fhm.io.load(fhm.io.save(a, tmp_path / f"a{vary}.{fmt}"))
        assert isinstance(b, fhm.Animation) and (b.fps, b.start_frame, b.n_frames) == (30.0, 0.0, 6)
        assert b.points.tobytes() == a.points.tobytes() and b.randomness.tobytes() == a.randomness.tobytes()
        assert_same_groom(a.groom, b.groom)  # the rest pose is the default value
        assert_same_groom(a.frame(3), b.frame_at_time(3.0))


def test_animation_time_samples_as_authored(tmp_path):
    a = _animation(np.random.default_rng(21))
    stage = write_stage(a)
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode(), stage.GetTimeCodesPerSecond()) == (0.0, 5.0, 30.0)
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/Groom/Guides"))
    assert list(curves.GetPointsAttr().GetTimeSamples()) == [0, 1, 2, 3, 4, 5]
    assert list(curves.GetExtentAttr().GetTimeSamples()) == [0, 1, 2, 3, 4, 5]
    pv = UsdGeom.PrimvarsAPI(curves).GetPrimvar("fhm:randomness")
    assert pv.GetAttr().GetNumTimeSamples() == 6 and pv.GetInterpolation() == "uniform"
    assert UsdGeom.PrimvarsAPI(curves).GetPrimvar("fhm:thickness").GetAttr().GetNumTimeSamples() == 0
    static = write_stage(_animation(np.random.default_rng(21), vary_randomness=False))
    pv = UsdGeom.PrimvarsAPI(static.GetPrimAtPath("/Groom/Guides")).GetPrimvar("fhm:randomness")
    assert pv.GetAttr().GetNumTimeSamples() == 0  # constant randomness is not time-sampled


def test_broken_animation_files(tmp_path):
    a = _animation(np.random.default_rng(22))

    def skipped_frame(s):
        _guides(s).GetPointsAttr().Clear()
        for t in (0.0, 1.0, 3.0):
            _guides(s).GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(a.points[0].reshape(-1, 3)), t)
    assert "consecutive time codes" in str(_load_error(_stage_file(tmp_path, skipped_frame, obj=a)))

    def short_frame(s):
        _guides(s).GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(a.points[2].reshape(-1, 3)[:-1]), 2.0)
    err = _load_error(_stage_file(tmp_path, short_frame, obj=a, name="short.usda"))
    assert "at time code 2" in str(err) and err.attribute == "points"

    def nan_frame(s):
        p = a.points[4].reshape(-1, 3).copy()
        p[7, 1] = np.nan
        _guides(s).GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(p), 4.0)
    err = _load_error(_stage_file(tmp_path, nan_frame, obj=a, name="nan.usda"))
    assert "at time code 4: point 7" in str(err) and err.index == 7
