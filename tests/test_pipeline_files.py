"""Real pipeline files in, right files out (issue 16, items 2-5).

- a foreign prim that cannot be read is skipped with one warning line naming it and why; ``--strict``
  refuses the file; instance proxies are read once per instance; a missing sublayer or reference is
  an error (``--allow-missing``: a warning), never a USD log block;
- valid USD that used to be refused: zero-width tips, one width with no interpolation, time-sampled
  curveVertexCounts with static points;
- ``--units`` for the unit-less formats, widths in real units, and a warning naming the flag when
  the result is implausible for hair;
- render, expand and fit frame a real imported groom;
- the exporters' frame: scalp directions turned with the points, thickness in the target's units, a
  per-curve seed where the DCC drops constants, ``--check`` reading the file's own target, and
  ``usd_exporters.load_groom`` taking every target's file back to the same groom.
"""

from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdGeom

import fhm
import usd_exporters
from fhm.cli import main
from fhm.errors import FhmError, FhmWarning, FileFormatError, ValidationError
from fhm.io import formats as F
from fhm.io.usd import SKIP_WARNINGS
from fhm.model import DEFAULT_HAIR_WIDTH

DATA = Path(__file__).parent / "data"
TFX = DATA / "tressfx" / "ponytail_back.tfx"
BEAR = DATA / "tressfx" / "bear.tfx"

CURVE = """def BasisCurves "{name}"
{{
    uniform token type = "linear"
    int[] curveVertexCounts = [3]
    point3f[] points = [({x}, 0, 0), ({x}, 0.1, 0), ({x}, 0.2, 0)]
    {extra}
}}
"""


def _usda(path: Path, body: str, metadata: str = 'upAxis = "Y"\n    metersPerUnit = 1') -> Path:
    path.write_text(f"#usda 1.0\n(\n    {metadata}\n)\n{body}")
    return path


def _curve(name: str, x: float = 0.0, extra: str = "") -> str:
    return CURVE.format(name=name, x=x, extra=extra)


BROKEN = _curve("Broken", 9.0).replace("[3]", "[4]")  # 4 vertices counted, 3 given


def _run(capfd, *argv) -> tuple[int, list[str], list[str]]:
    code = main(list(argv))
    out, err = capfd.readouterr()
    return code, out.splitlines(), err.splitlines()


# --------------------------------------------------------------------------------------------
# item 2: per-prim handling, instancing, missing layers
# --------------------------------------------------------------------------------------------
def test_a_bad_prim_is_skipped_with_one_warning_and_strict_refuses_the_file(tmp_path, capfd):
    src = _usda(tmp_path / "mixed.usda", _curve("A") + BROKEN + _curve("B", 1.0))
    out = tmp_path / "o.usda"
    code, _, err = _run(capfd, "-q", "import", str(src), "-o", str(out))
    assert code == 0  # -q hides warnings: exit 0, nothing on stderr
    assert err == []
    code, lines, err = _run(capfd, "import", str(src), "-o", str(out))
    assert code == 0 and lines == [f"wrote {out}: 2 hairs, 6 points"]
    assert err == [f"warning: {src}: </Broken>: attribute 'points': curveVertexCounts sum to 4 vertices but points "
                   "has 3: skipped this prim, read the rest (--strict refuses the file)"]
    hair = fhm.io.load(out)
    np.testing.assert_array_equal(np.unique(hair.flat_points[:, 0]), [0.0, 1.0])  # A and B, not Broken (x = 9)
    bad = tmp_path / "strict.usda"
    code, lines, err = _run(capfd, "import", str(src), "-o", str(bad), "--strict")
    assert code == 2 and lines == [] and not bad.exists()
    assert err == [f"error: {src}: </Broken>: attribute 'points': curveVertexCounts sum to 4 vertices but points has 3"]
    with pytest.raises(FileFormatError) as exc:
        fhm.io.load(src, strict=True)
    assert exc.value.prim == "/Broken" and exc.value.attribute == "points"


def test_a_file_of_only_bad_prims_is_an_error_naming_the_first(tmp_path):
    src = _usda(tmp_path / "bad.usda", BROKEN + BROKEN.replace('"Broken"', '"Worse"'))
    with pytest.raises(FileFormatError) as exc:
        fhm.io.load(src)
    assert exc.value.prim == "/Broken" and "2 of 2 skipped" in str(exc.value)


def test_many_bad_prims_give_a_bounded_number_of_lines(tmp_path):
    body = _curve("Good") + "".join(BROKEN.replace('"Broken"', f'"Broken{i}"') for i in range(SKIP_WARNINGS + 7))
    src = _usda(tmp_path / "many.usda", body)
    with pytest.warns(FhmWarning) as caught:
        hair = fhm.io.load(src)
    assert hair.n_strands == 1
    messages = [str(w.message) for w in caught]
    assert len(messages) == SKIP_WARNINGS + 1
    assert messages[-1] == f"{src}: 7 more prims skipped ({SKIP_WARNINGS + 7} of {SKIP_WARNINGS + 8} in all)"


def test_curves_inside_instances_are_read_once_per_instance_with_their_transforms(tmp_path):
    body = """def Xform "Proto"
{
    def BasisCurves "Hair"
    {
        uniform token type = "linear"
        int[] curveVertexCounts = [2, 3]
        point3f[] points = [(0, 0, 0), (0, 1, 0), (0, 0, 1), (0, 1, 1), (0, 2, 1)]
        float[] widths = [0.002] (interpolation = "constant")
    }
}
over "Unused" {}
def Xform "Left" (instanceable = true
    references = </Proto>)
{
    double3 xformOp:translate = (-3, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
def Xform "Right" (instanceable = true
    references = </Proto>)
{
    double3 xformOp:translate = (3, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""
    src = _usda(tmp_path / "inst.usda", body)
    stage = Usd.Stage.Open(str(src))
    assert stage.GetPrimAtPath("/Left").IsInstance()
    assert [p.GetPath() for p in stage.Traverse() if p.IsA(UsdGeom.BasisCurves)] == ["/Proto/Hair"]  # what was read
    hair = fhm.io.load(src)
    assert hair.n_strands == 6  # the prototype's own prim and both instances
    xs = hair.flat_points[hair.offsets[:-1], 0]
    np.testing.assert_array_equal(np.sort(xs), [-3, -3, 0, 0, 3, 3])
    np.testing.assert_allclose(hair.widths, 0.002)


def _missing(tmp_path: Path) -> Path:
    body = _curve("C") + 'def Xform "R" (references = @missing_ref.usda@</X>) {}\n'
    return _usda(tmp_path / "sub.usda", body, 'subLayers = [@missing_layer.usda@]\n    upAxis = "Y"')


def test_a_missing_sublayer_or_reference_is_one_error_line_or_a_warning_when_allowed(tmp_path, capfd):
    src = _missing(tmp_path)
    out = tmp_path / "o.usda"
    code, lines, err = _run(capfd, "import", str(src), "-o", str(out))
    assert code == 2 and lines == [] and not out.exists()
    assert len(err) == 1 and err[0].startswith(f"error: {src}: Could not ")
    assert "missing_" in err[0] and "(and 1 more)" in err[0] and "--allow-missing" in err[0]
    code, lines, err = _run(capfd, "import", str(src), "-o", str(out), "--allow-missing")
    assert code == 0 and lines == [f"wrote {out}: 1 hairs, 3 points"]
    assert sorted(err) == [
        f"warning: {src}: Could not load sublayer @missing_layer.usda@ of layer @sub.usda@; read without it "
        "(--allow-missing)",
        f"warning: {src}: Could not open asset @missing_ref.usda@ for reference introduced by @sub.usda@</R>; "
        "read without it (--allow-missing)"]
    with pytest.raises(FileFormatError, match="missing_"):  # every command that reads the file refuses it
        fhm.io.load(src)
    code, _, err = _run(capfd, "render", str(src), "-o", str(tmp_path / "r.png"), "--size", "16")
    assert code == 2 and len(err) == 1 and err[0].startswith("error: ")


def test_allow_missing_is_a_usd_option(tmp_path, capfd):
    code, _, err = _run(capfd, "import", str(TFX), "-o", str(tmp_path / "o.usda"), "--allow-missing")
    assert code == 2 and len(err) == 1 and "--allow-missing applies to" in err[0] and ".usda" in err[0]


def test_valid_usd_that_real_tools_write_is_read(tmp_path):
    tips = _curve("Tips", extra="float[] widths = [0.002, 0.001, 0] (interpolation = \"vertex\")")
    one = _curve("One", 1.0, extra="float[] widths = [0.003]")  # one width, interpolation not authored
    timed = _curve("Timed", 2.0).replace("int[] curveVertexCounts = [3]",
                                         "int[] curveVertexCounts.timeSamples = { 1: [3], 2: [3] }")
    hair = fhm.io.load(_usda(tmp_path / "ok.usda", tips + one + timed))
    assert hair.n_strands == 3
    np.testing.assert_allclose(hair.widths[:6], [0.002, 0.001, 0.0, 0.003, 0.003, 0.003])
    np.testing.assert_allclose(hair.widths[6:], DEFAULT_HAIR_WIDTH)
    np.testing.assert_allclose(hair.flat_points[6:, 0], 2.0)
    neg = _curve("Neg", extra="float[] widths = [0.002, -0.001, 0.001]")
    with pytest.raises(ValidationError, match="zero .a tip. or more"):
        fhm.io.load(_usda(tmp_path / "neg.usda", neg), strict=True)
    with pytest.raises(ValidationError):
        fhm.Strands(np.zeros((1, 3, 3), np.float32), widths=-1.0)
    assert fhm.Strands(np.zeros((1, 3, 3), np.float32), widths=0.0).widths.max() == 0.0


# --------------------------------------------------------------------------------------------
# item 3: units of the unit-less formats
# --------------------------------------------------------------------------------------------
def test_units_scale_points_and_keep_widths_real(tmp_path, capfd):
    cm = fhm.io.load(TFX)
    with pytest.warns(FhmWarning, match="give --units cm"):
        m = fhm.io.load(TFX, units="m")
    mm = fhm.io.load(TFX, units="mm")  # 10x shorter than TressFX's centimetres: still plausible hair
    capfd.readouterr()
    np.testing.assert_allclose(m.flat_points, cm.flat_points * 100, rtol=1e-6)
    np.testing.assert_allclose(mm.flat_points, cm.flat_points / 10, rtol=1e-6)
    for s in (cm, m, mm):
        np.testing.assert_array_equal(s.widths, np.float32(DEFAULT_HAIR_WIDTH))  # .tfx holds none: the real default
    out = tmp_path / "m.usdc"
    code, lines, err = _run(capfd, "import", str(TFX), "--units", "m", "-o", str(out))
    np.testing.assert_allclose(fhm.io.load(out).flat_points, m.flat_points)
    assert code == 0 and len(err) == 1  # 100x too long for hair: a warning naming the flag that fits
    assert err[0].startswith(f"warning: {TFX}: read in m, the mean hair length is ")
    assert err[0].endswith("implausible for hair (expected 0.01-2 m): give --units cm if the file is in centimetres")
    code, _, err = _run(capfd, "import", str(TFX), "-o", str(out))
    assert code == 0 and err == []  # TressFX's centimetres: plausible, no warning


def test_cyhair_units_scale_points_and_widths(tmp_path):
    pts = np.zeros((4, 5, 3), np.float32)
    pts[:, :, 1] = np.linspace(0, 30, 5)  # 30 units long: centimetres of a real hair
    pts[:, :, 0] = np.arange(4)[:, None]
    src = fhm.io.save(fhm.Strands(pts, widths=0.008), tmp_path / "h.hair")
    with pytest.warns(FhmWarning, match=r"mean hair length is 30 m.*give --units cm"):
        as_m = fhm.io.load(src)
    cm = fhm.io.load(src, units="cm")
    np.testing.assert_allclose(cm.flat_points, as_m.flat_points / 100, rtol=1e-6)
    np.testing.assert_allclose(cm.widths, 0.008 / 100, rtol=1e-6)  # the file's widths are in its units too


def test_units_are_refused_for_files_that_record_them(tmp_path, capfd):
    src = fhm.io.save(fhm.generate.fig1("f"), tmp_path / "g.usda")
    code, _, err = _run(capfd, "import", str(src), "--units", "cm", "-o", str(tmp_path / "o.usda"))
    assert code == 2 and len(err) == 1 and "--units applies to" in err[0] and "record their units" in err[0]
    with pytest.raises(FhmError, match="unknown units 'inch'"):
        fhm.io.load(TFX, units="inch")
    assert F.UNITS == {"m": 1.0, "cm": 0.01, "mm": 0.001}


# --------------------------------------------------------------------------------------------
# item 4: render, expand and fit frame a real imported groom
# --------------------------------------------------------------------------------------------
def _hair_box(img: np.ndarray, bg: np.ndarray) -> tuple[float, tuple]:
    hair = np.abs(img[..., :3] - bg).max(axis=-1) > 0.02
    ys, xs = np.nonzero(hair)
    return hair.mean(), (ys.min(), ys.max(), xs.min(), xs.max())


def test_render_expand_and_fit_frame_a_real_groom(tmp_path):
    from fhm.render.image import read_image

    bear = tmp_path / "bear.usdc"
    assert main(["-q", "import", str(BEAR), "-o", str(bear)]) == 0
    png = tmp_path / "bear.png"
    assert main(["-q", "render", str(bear), "-o", str(png), "--size", "96"]) == 0
    img = read_image(png)
    bg = img[0, 0, :3]
    fraction, (y0, y1, x0, x1) = _hair_box(img, bg)
    assert fraction > 0.15  # not a speck
    assert max(y1 - y0, x1 - x0) > 0.7 * 96  # fills the frame along one axis
    paper = tmp_path / "paper.png"
    assert main(["-q", "render", str(bear), "-o", str(paper), "--size", "96", "--camera", "paper"]) == 0
    assert _hair_box(read_image(paper), bg)[0] < fraction  # the paper view frames the paper head, not this
    screen = tmp_path / "screen.usdc"
    assert main(["-q", "expand", str(bear), "-o", str(screen), "--space", "screen"]) == 2  # strands: no bundles
    fitted = tmp_path / "fit.usdc"
    assert main(["-q", "fit", str(BEAR), "-o", str(fitted), "--bundles", "40"]) == 0
    groom = fhm.io.load(fitted)
    assert main(["-q", "expand", str(fitted), "-o", str(screen), "--space", "screen"]) == 0
    strands = fhm.io.load(screen)
    cam = fhm.camera.auto(groom, 512, 512)
    px, depth = cam.project(strands.flat_points)
    inside = (px[:, 0] >= 0) & (px[:, 0] <= 512) & (px[:, 1] >= 0) & (px[:, 1] <= 512) & (depth > 0)
    assert inside.mean() > 0.99  # branches made for a view that sees the groom
    out = tmp_path / "fit.png"
    assert main(["-q", "render", str(fitted), "-o", str(out), "--size", "96"]) == 0
    assert _hair_box(read_image(out), bg)[0] > 0.1


# --------------------------------------------------------------------------------------------
# item 5: the exporters' frame, --check's target, and the groom back
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def shaped():
    groom = fhm.generate.paper(bundles=40, hairs=400)
    return groom


def _guides_primvar(path, name):
    stage = Usd.Stage.Open(str(path))
    return np.array(UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/Groom/Guides")).GetPrimvar(name).Get())


def test_blender_scalp_directions_turn_with_the_points(shaped, tmp_path):
    g = shaped
    center = g.head.ellipsoid_center

    def cosines(points_roots, dirs, c):
        d = points_roots - c
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return (d * dirs).sum(axis=1)

    here = cosines(g.guides[:, 0], g.scalp_direction, center)
    path = usd_exporters.export(g, tmp_path / "b.usda", target="blender")
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageUpAxis(stage) == "Z"
    guides = UsdGeom.BasisCurves(stage.GetPrimAtPath("/Groom/Guides"))
    roots = np.array(guides.GetPointsAttr().Get()).reshape(g.n_bundles, -1, 3)[:, 0]
    c_z = np.array([center[0], -center[2], center[1]])  # the head's centre in Blender's Z-up frame
    there = cosines(roots, _guides_primvar(path, "fhm:scalpDirection"), c_z)
    np.testing.assert_allclose(there, here, atol=1e-5)  # the same angle to the head in both frames
    assert here.mean() > 0.8


def test_unreal_thickness_is_in_centimetres_and_houdini_keeps_the_seed(shaped, tmp_path):
    g = shaped
    u = usd_exporters.export(g, tmp_path / "u.usda", target="unreal")
    np.testing.assert_allclose(_guides_primvar(u, "fhm:thickness"), g.thickness * 100, rtol=1e-6)
    h = usd_exporters.export(g, tmp_path / "h.usda", target="houdini")
    stage = Usd.Stage.Open(str(h))
    seed = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/Groom/Guides")).GetPrimvar("fhm:seed")
    assert seed.GetInterpolation() == "uniform" and list(seed.Get()) == [g.seed] * g.n_bundles


@pytest.mark.parametrize("target", ["generic", "blender", "houdini", "unreal"])
def test_every_target_gives_the_groom_back(tmp_path, target):
    base = fhm.generate.paper(bundles=30, hairs=300, seed=7)
    rng = np.random.default_rng(3)
    shape = rng.normal(0, 1e-3, (base.n_bundles, 3, 4, 3)).astype(np.float16).astype(np.float32)
    g = base.with_(shape=shape) if hasattr(base, "with_") else base
    path = usd_exporters.export(g, tmp_path / f"{target}.usdc", target=target)
    back = usd_exporters.load_groom(path)
    tol = dict(rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(back.guides, g.guides, **tol)
    np.testing.assert_allclose(back.thickness, g.thickness, **tol)
    np.testing.assert_allclose(back.scalp_direction, g.scalp_direction, **tol)
    np.testing.assert_array_equal(back.branch_count, g.branch_count)
    np.testing.assert_array_equal(back.randomness, g.randomness)
    assert back.seed == g.seed and back.hair_width == pytest.approx(g.hair_width, rel=1e-6)
    if g.shape is not None:
        np.testing.assert_allclose(back.shape, g.shape, **tol)
    np.testing.assert_allclose(back.head.vertices, g.head.vertices, **tol)
    np.testing.assert_allclose(back.head.ellipsoid_radii, g.head.ellipsoid_radii, **tol)
    np.testing.assert_allclose(back.head.ellipsoid_center, g.head.ellipsoid_center, **tol)
    # and the hairs: the same object-space expansion as the groom itself
    a, b = fhm.generate.expand(g), fhm.generate.expand(back)
    np.testing.assert_allclose(b.flat_points, a.flat_points, rtol=1e-5, atol=1e-6)


def test_load_groom_refuses_a_file_without_guides(tmp_path):
    path = usd_exporters.export(fhm.generate.expand(fhm.generate.fig1("f")), tmp_path / "s.usda")
    stage = Usd.Stage.Open(str(path))
    stage.RemovePrim("/Groom/Guides")
    stage.GetRootLayer().Save()
    with pytest.raises(FileFormatError, match="no guides prim"):
        usd_exporters.load_groom(path)


def test_check_without_target_reads_the_files_own_target(shaped, tmp_path, capfd):
    u = usd_exporters.export(shaped, tmp_path / "u.usda", target="unreal")
    assert usd_exporters.check(u) == []  # Python: the recorded target
    code, lines, _ = _run(capfd, "export", str(u), "--check")
    assert code == 0 and lines[-1] == "check (unreal): 0 errors, 0 warnings"  # the CLI agrees
    code, lines, _ = _run(capfd, "export", str(u), "--check", "--target", "generic")
    assert code == 1 and lines[-1].startswith("check (generic): 1 errors")


# --------------------------------------------------------------------------------------------
# item 1 and 2 on OpenUSD's own curve test files: none is refused as a whole
# --------------------------------------------------------------------------------------------
OPENUSD = DATA / "openusd"
OPENUSD_FILES = {  # file: (hairs, points, warning lines) that fhm reads from it by default
    "BasisCurves1.usda": (16, 576, 0),
    "BasisCurves2.usda": (451, 9219, 0),
    "basicCurves.usda": (6, 77, 1),  # </World/BezierClosedBad>: a periodic bezier of 4 vertices, skipped
    "basisCurves.usda": (10, 130, 0),
    "bunnyCurves.usda": (6, 118, 1),  # bezier curves of 8, 13, 10, 9 vertices: trailing vertices left out
    "curveWithVertexColor.usda": (1, 4, 0),
    "curvesWithPointSizeScale.usda": (3, 51, 0),
    "curvesWithScreenSpaceWidths.usda": (12, 204, 0),
    "moreCurves.usda": (57, 801, 0),  # 19 prims, 38 of them read again through instance proxies
    "pinnedCurves.usda": (3, 59, 1),  # a pinned bspline of 1 vertex: skipped
    "testUsdGeomBasisCurves.usda": (2, 18, 1),  # bezier curves of 5 vertices
}


def test_the_openusd_files_are_all_here():
    assert sorted(p.name for p in OPENUSD.glob("*.usda")) == sorted(OPENUSD_FILES)


@pytest.mark.parametrize("name", sorted(OPENUSD_FILES))
def test_openusd_curve_files_import(name, tmp_path, capfd):
    hairs, points, warned = OPENUSD_FILES[name]
    out = tmp_path / "o.usdc"
    code, lines, err = _run(capfd, "import", str(OPENUSD / name), "-o", str(out))
    assert code == 0 and lines == [f"wrote {out}: {hairs:,} hairs, {points:,} points"]
    assert len(err) == warned and all(e.startswith(f"warning: {OPENUSD / name}: <") for e in err)
    hair = fhm.io.load(out)
    assert np.isfinite(hair.flat_points).all() and (hair.widths >= 0).all()


def test_counts_that_do_not_fit_the_basis_are_read_as_usd_reads_them():
    from fhm.io import curves as C

    src = OPENUSD / "testUsdGeomBasisCurves.usda"
    with pytest.warns(FhmWarning, match="2 curves end in vertices"):
        hair = fhm.io.load(src)
    stage = Usd.Stage.Open(str(src))
    c = UsdGeom.BasisCurves(stage.GetPrimAtPath("/BezierCubic"))
    assert list(c.ComputeSegmentCounts(Usd.TimeCode.Default())) == [1, 1]  # USD's own count: 1 segment each
    pts = np.array(c.GetPointsAttr().Get(), np.float64)
    want, counts, _ = C.evaluate(np.concatenate([pts[0:4], pts[5:9]]), [4, 4], type="cubic", basis="bezier")
    np.testing.assert_array_equal(hair.counts, counts)
    assert UsdGeom.GetStageMetersPerUnit(stage) == 0.01  # not authored: USD's fallback, centimetres
    np.testing.assert_allclose(hair.flat_points, want * 0.01, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(hair.widths, 14.700007 * 0.01, rtol=1e-6)  # the one constant width
    pinned = OPENUSD / "pinnedCurves.usda"
    with pytest.warns(FhmWarning, match=r"1 curve is too short .* \(curve 3: 1 vertex\): skipped"):
        hair = fhm.io.load(pinned)
    assert hair.n_strands == 3
    roots, tips = hair.offsets[:-1], hair.offsets[1:] - 1  # pinned: the ends' widths are the authored ones
    cm = 0.01  # no metersPerUnit authored: centimetres
    np.testing.assert_allclose(hair.widths[roots], np.array([0.05, 0.05, 0.05]) * cm, rtol=1e-6)
    np.testing.assert_allclose(hair.widths[tips], np.array([0.05, 0.05, 0.07]) * cm, rtol=1e-6)
    np.testing.assert_allclose(hair.flat_points[tips[-1]], np.array([2, -6, 0]) * cm, atol=1e-8)


def test_a_prim_whose_curves_all_lack_a_segment_is_skipped_naming_why(tmp_path):
    short = _curve("Short").replace('uniform token type = "linear"',
                                    'uniform token type = "cubic"\n    uniform token basis = "bezier"')
    src = _usda(tmp_path / "short.usda", short + _curve("Fine", 1.0))
    with pytest.warns(FhmWarning, match=r"</Short>: attribute 'curveVertexCounts': no curve of the prim has a whole"):
        hair = fhm.io.load(src)
    assert hair.n_strands == 1
