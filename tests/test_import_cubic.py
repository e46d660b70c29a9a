"""Third-party USD curves of every type are read (issue 16, item 1): cubic bezier, bspline and catmullRom,
nonperiodic, periodic and pinned, evaluated to polylines by USD's rules (fhm.io.curves), widths with them;
a native groom's guides stay linear polylines."""

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, Vt

import fhm.io
from fhm.cli import main
from fhm.errors import FhmWarning, FileFormatError
from fhm.io import curves as C

CASES = [  # (type, basis, wrap, control points per curve)
    ("cubic", "bezier", "nonperiodic", (7, 4)),
    ("cubic", "bspline", "nonperiodic", (6, 4)),
    ("cubic", "catmullRom", "nonperiodic", (5, 8)),
    ("cubic", "bspline", "pinned", (3, 6)),
    ("cubic", "catmullRom", "pinned", (2, 5)),  # Blender's hair
    ("cubic", "bspline", "periodic", (5, 4)),
    ("cubic", "catmullRom", "periodic", (6, 3)),
    ("cubic", "bezier", "periodic", (6, 9)),
    ("linear", "bezier", "periodic", (4, 3)),
]


def _points(counts, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(0, 0.05, (sum(counts), 3)).astype(np.float32)


def _write(path, kind, basis, wrap, counts, points, widths=None, interpolation="vertex", up="Y"):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, up)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    c = UsdGeom.BasisCurves.Define(stage, "/Hair/Curves")
    c.CreateTypeAttr(kind)
    c.CreateBasisAttr(basis)
    c.CreateWrapAttr(wrap)
    c.CreateCurveVertexCountsAttr(Vt.IntArray(list(counts)))
    c.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points))
    if widths is not None:
        c.CreateWidthsAttr(Vt.FloatArray.FromNumpy(np.asarray(widths, np.float32)))
        c.SetWidthsInterpolation(interpolation)
    stage.GetRootLayer().Save()
    return path


@pytest.mark.parametrize("kind, basis, wrap, counts", CASES, ids=[f"{c[0]}-{c[1]}-{c[2]}" for c in CASES])
def test_every_curve_type_imports_as_its_polylines(tmp_path, kind, basis, wrap, counts):
    pts = _points(counts)
    path = _write(tmp_path / "c.usda", kind, basis, wrap, counts, pts)
    hair = fhm.io.load(path)
    want, want_counts, _ = C.evaluate(pts.astype(np.float64), np.array(counts), type=kind, basis=basis, wrap=wrap)
    np.testing.assert_array_equal(hair.counts, want_counts)
    np.testing.assert_allclose(hair.flat_points, want, rtol=0, atol=1e-7)
    if wrap == "pinned":  # pinned curves reach their end points
        off = np.concatenate([[0], np.cumsum(counts)])
        for i in range(len(counts)):
            np.testing.assert_allclose(hair.flat_points[hair.offsets[i]], pts[off[i]], atol=1e-7)
            np.testing.assert_allclose(hair.flat_points[hair.offsets[i + 1] - 1], pts[off[i + 1] - 1], atol=1e-7)


def test_samples_per_segment_sets_the_density(tmp_path):
    counts = (5, 8)
    path = _write(tmp_path / "c.usdc", "cubic", "catmullRom", "nonperiodic", counts, _points(counts))
    segments = C.segment_counts(np.array(counts), "cubic", "catmullRom", "nonperiodic")
    for s in (1, 3, 8, 20):
        hair = fhm.io.load(path, samples_per_segment=s)
        assert hair.counts.tolist() == (segments * s + 1).tolist()
    with pytest.raises(Exception) as err:
        fhm.io.load(path, samples_per_segment=0)
    assert "samples_per_segment" in str(err.value) or "samples" in str(err.value)


@pytest.mark.parametrize("interpolation, n", [("vertex", 11), ("varying", None), ("uniform", 2), ("constant", 1)])
def test_widths_follow_the_curve(tmp_path, interpolation, n):
    counts = (4, 7)
    topo = dict(type="cubic", basis="bezier", wrap="nonperiodic")
    ev = C.Evaluation(np.array(counts), samples_per_segment=C.DEFAULT_SAMPLES, **topo)
    n = ev.expected_size(interpolation) if n is None else n
    widths = np.linspace(1e-4, 3e-4, n)
    path = _write(tmp_path / "w.usda", *topo.values(), counts, _points(counts), widths, interpolation)
    hair = fhm.io.load(path)
    np.testing.assert_allclose(hair.widths, ev.interpolate(widths, interpolation), rtol=1e-6)


def test_a_wrong_varying_size_names_the_size_usd_expects(tmp_path):
    counts = (7,)
    path = _write(tmp_path / "w.usda", "cubic", "bezier", "nonperiodic", counts, _points(counts), [1e-4] * 7,
                  "varying")
    with pytest.raises(FileFormatError) as err:
        fhm.io.load(path)
    text = str(err.value)
    assert "widths" in text and "3" in text and str(path) in text and "\n" not in text


def test_bad_cubic_counts_are_one_line_errors(tmp_path):
    path = _write(tmp_path / "b.usda", "cubic", "bezier", "periodic", (4,), _points((4,)))
    with pytest.raises(FileFormatError) as err:  # periodic: not repaired (the one prim skipped, none left)
        fhm.io.load(path)
    assert "curveVertexCounts" in str(err.value) and "positive multiple of 3" in str(err.value)
    path = _write(tmp_path / "n.usda", "cubic", "bezier", "nonperiodic", (5,), _points((5,)))
    with pytest.warns(FhmWarning, match="1 curve ends in vertices no whole nonperiodic cubic bezier segment uses"):
        hair = fhm.io.load(path)  # nonperiodic: the fifth vertex unused, as USD's segment count has it
    assert hair.counts.tolist() == [C.DEFAULT_SAMPLES + 1]


def test_a_native_groom_with_cubic_guides_is_refused(tmp_path):
    path = fhm.io.save(fhm.generate.fig1("f"), tmp_path / "g.usda")
    stage = Usd.Stage.Open(str(path))
    c = UsdGeom.BasisCurves(stage.GetPrimAtPath("/Groom/Guides"))
    c.GetTypeAttr().Set("cubic")
    c.CreateBasisAttr("catmullRom")
    stage.GetRootLayer().Save()
    del stage
    with pytest.raises(FileFormatError) as err:
        fhm.io.load(path)
    assert "guides are open linear polylines" in str(err.value)


def test_fhm_import_takes_samples_per_segment(tmp_path, capfd):
    counts = (2, 5)
    src = _write(tmp_path / "blender.usda", "cubic", "catmullRom", "pinned", counts, _points(counts), up="Z")
    out = tmp_path / "out.usdc"
    assert main(["import", str(src), "-o", str(out), "--samples-per-segment", "4"]) == 0
    hair = fhm.io.load(out)
    assert hair.counts.tolist() == [1 * 4 + 1, 4 * 4 + 1]
    capfd.readouterr()
    tfx = tmp_path / "x.tfx"
    from pathlib import Path

    tfx.write_bytes((Path(__file__).parent / "data" / "tressfx" / "ponytail_tail.tfx").read_bytes())
    assert main(["import", str(tfx), "-o", str(out), "--samples-per-segment", "4"]) == 2
    err = capfd.readouterr().err
    assert err.startswith("error: ") and "--samples-per-segment applies to" in err and err.count("\n") == 1


def test_blender_style_hair_in_centimetres_z_up(tmp_path):
    """Blender's hair export: cubic catmullRom pinned, Z up; read in metres, Y up."""
    counts = (4,)
    pts = np.array([[0, 0, 0], [0, 0, 1], [0, 0, 2], [0, 0, 3]], np.float32)
    path = tmp_path / "b.usda"
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, "Z")
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    c = UsdGeom.BasisCurves.Define(stage, "/Hair")
    c.CreateTypeAttr("cubic")
    c.CreateBasisAttr("catmullRom")
    c.CreateWrapAttr("pinned")
    c.CreateCurveVertexCountsAttr(Vt.IntArray(list(counts)))
    c.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    stage.GetRootLayer().Save()
    hair = fhm.io.load(path)
    # a straight catmullRom line stays straight; 3 cm up the Z axis becomes 3 cm up fhm's Y axis
    np.testing.assert_allclose(hair.flat_points[:, [0, 2]], 0.0, atol=1e-7)
    np.testing.assert_allclose(hair.flat_points[[0, -1], 1], [0.0, 0.03], atol=1e-7)
    assert (np.diff(hair.flat_points[:, 1]) > 0).all()
    assert Sdf.Layer.FindOrOpen(str(path)) is not None
