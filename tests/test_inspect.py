"""The inspector: real offscreen VTK rendering of real files; numbers first, then pixels."""

import argparse
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import fhm
import fhm.generate
import fhm.inspect
import fhm.io
from fhm.errors import FhmError
from fhm.inspect import cli as inspect_cli
from fhm.inspect.scene import BACKGROUND, Inspector
from fhm.render import Camera

from grooms import random_groom

DATA = Path(__file__).parent / "data"
TFX = DATA / "tressfx" / "ponytail_tail.tfx"
SIZE = (320, 240)
BG = np.round(np.asarray(BACKGROUND) * 255)


# -- helpers ------------------------------------------------------------------------------------
def read_png(path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGB")).astype(np.int16)


def foreground(img: np.ndarray) -> np.ndarray:
    """Pixels that differ from the background colour."""
    return (np.abs(img - BG) > 3).any(axis=-1)


def changed(a: np.ndarray, b: np.ndarray) -> float:
    return float((np.abs(a - b) > 3).any(axis=-1).mean())


def run_cli(*argv) -> int:
    parser = argparse.ArgumentParser(prog="fhm inspect")
    inspect_cli.add_arguments(parser)
    return inspect_cli.run(parser.parse_args([str(a) for a in argv]))


@pytest.fixture(scope="module")
def groom():
    """Eight bundles with varied attributes, on a head (so every colour mode differs)."""
    g = random_groom(np.random.default_rng(7), bundles=8)
    roots = g.head.ellipsoid_radii * g.scalp_direction * 1.02
    guides = roots[:, None, :] + np.linspace(0, 0.15, 20)[None, :, None] * (g.scalp_direction * 0.3 + [0, -1, 0])[:, None]
    return g.with_(guides=guides.astype(np.float32))


@pytest.fixture(scope="module")
def paper():
    return fhm.generate.paper()


@pytest.fixture(scope="module")
def baseline_file(tmp_path_factory, groom):
    path = tmp_path_factory.mktemp("baseline") / "strands.usdc"
    fhm.io.save(fhm.generate.expand(groom), path)
    return path


# -- to_polydata: numbers -----------------------------------------------------------------------
def test_polydata_of_fig1_bundle_has_one_cell_per_hair_and_its_attributes():
    g = fhm.generate.fig1("f")
    pd = fhm.inspect.to_polydata(g)
    assert (pd.n_cells, pd.n_points) == (101, 101 * 20)
    assert pd.points.dtype == np.float32
    assert set(fhm.inspect.HAIR_ARRAYS) <= set(pd.cell_data.keys())
    c = pd.cell_data
    np.testing.assert_array_equal(c["bundle_id"], 0)
    assert c["is_guide"].dtype == bool and c["is_guide"][0] and c["is_guide"].sum() == 1
    np.testing.assert_array_equal(c["branch_count"], 100)
    np.testing.assert_array_equal(c["thickness"], np.float32(fhm.generate.FIG1_THICKNESS))
    np.testing.assert_array_equal(c["randomness"], np.float32(fhm.generate.FIG1_RANDOMNESS))
    np.testing.assert_array_equal(pd.get_cell(0).points, g.guides[0])  # the guide, exactly


def test_polydata_lines_are_the_expanded_hairs_with_their_bundles_attributes(groom):
    s = fhm.generate.expand(groom)
    pd = fhm.inspect.to_polydata(groom)
    assert (pd.n_cells, pd.n_points) == (groom.total_hairs, groom.total_hairs * 20)
    lines = pd.lines.reshape(-1, 21)  # [count, i0, ..., i19] per hair
    np.testing.assert_array_equal(lines[:, 0], 20)
    np.testing.assert_array_equal(lines[:, 1:].ravel(), np.arange(pd.n_points))
    np.testing.assert_array_equal(pd.points, s.flat_points)
    c = pd.cell_data
    np.testing.assert_array_equal(c["bundle_id"], s.bundle_id)
    np.testing.assert_array_equal(c["is_guide"], s.is_guide)
    for b in (0, 3, 7):
        mine = c["bundle_id"] == b
        assert mine.sum() == groom.branch_count[b] + 1
        np.testing.assert_array_equal(c["branch_count"][mine], groom.branch_count[b])
        np.testing.assert_array_equal(c["thickness"][mine], groom.thickness[b])
        np.testing.assert_array_equal(c["randomness"][mine], groom.randomness[b])


def test_polydata_of_a_bundle_subset(groom):
    pd = fhm.inspect.to_polydata(groom, bundles=[5, 2])
    assert pd.n_cells == groom.branch_count[5] + groom.branch_count[2] + 2
    assert set(np.unique(pd.cell_data["bundle_id"])) == {2, 5}
    with pytest.raises(FhmError, match="outside"):
        fhm.inspect.to_polydata(groom, bundles=[8])


def test_polydata_of_a_baseline_file_counts_branches_and_lacks_thickness(baseline_file, groom):
    s = fhm.io.load(baseline_file)
    assert isinstance(s, fhm.Strands)
    pd = fhm.inspect.to_polydata(s)
    assert (pd.n_cells, pd.n_points) == (s.n_strands, s.n_points)
    c = pd.cell_data
    np.testing.assert_array_equal(c["branch_count"], groom.branch_count[s.bundle_id])
    assert np.isnan(c["thickness"]).all() and np.isnan(c["randomness"]).all()
    # with the groom it came from, every attribute is looked up by bundle_id
    full = fhm.inspect.to_polydata(s, groom=groom)
    np.testing.assert_array_equal(full.cell_data["thickness"], groom.thickness[s.bundle_id])
    np.testing.assert_array_equal(full.cell_data["randomness"], groom.randomness[s.bundle_id])
    # a subset of the strands by bundle
    sub = fhm.inspect.to_polydata(s, bundles=[1])
    assert sub.n_cells == groom.branch_count[1] + 1
    np.testing.assert_array_equal(sub.points, s.points[s.bundle_id == 1].reshape(-1, 3))


def test_polydata_of_tressfx_guides():
    s = fhm.io.load(TFX)
    pd = fhm.inspect.to_polydata(s)
    assert (pd.n_cells, pd.n_points) == (s.n_strands, s.n_points) == (255, 255 * 16)
    assert pd.cell_data["is_guide"].all()
    np.testing.assert_array_equal(pd.cell_data["branch_count"], 0)  # each TressFX strand is its own bundle


def _write_third_party_usd(path: Path) -> None:
    from pxr import Usd, UsdGeom, Vt

    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)  # centimetres
    UsdGeom.Xform.Define(stage, "/World")
    curves = UsdGeom.BasisCurves.Define(stage, "/World/Hair")
    curves.CreateTypeAttr("linear")
    rng = np.random.default_rng(3)
    counts = rng.integers(3, 9, 40)
    pts, x = [], 0.0
    for n in counts:  # ragged curves hanging from a line of roots (cm)
        t = np.linspace(0.0, 10.0, n)
        pts.append(np.stack([np.full(n, x), 20.0 - t, 0.3 * np.sin(t + x)], axis=1))
        x += 0.5
    curves.CreateCurveVertexCountsAttr(Vt.IntArray([int(n) for n in counts]))
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.concatenate(pts).astype(np.float32)))
    stage.GetRootLayer().Export(str(path))


def test_third_party_usd_curves(tmp_path):
    path = tmp_path / "curves.usda"
    _write_third_party_usd(path)
    s = fhm.io.load(path)
    pd = fhm.inspect.to_polydata(s)
    assert (pd.n_cells, pd.n_points) == (40, s.n_points)
    np.testing.assert_array_equal([pd.get_cell(i).n_points for i in range(pd.n_cells)], s.counts)
    np.testing.assert_array_equal(pd.cell_data["bundle_id"], -1)
    np.testing.assert_array_equal(pd.cell_data["branch_count"], -1)
    out = tmp_path / "curves.png"
    assert run_cli(path, "--screenshot", out, "--size", "320,240") == 0
    img = read_png(out)
    assert img.shape == (240, 320, 3) and foreground(img).mean() > 0.05  # fitted front view: hair fills the frame


def test_head_polydata(groom):
    mesh = fhm.inspect.head_polydata(groom)
    assert (mesh.n_points, mesh.n_cells) == (len(groom.head.vertices), len(groom.head.faces))
    assert mesh.is_all_triangles
    assert fhm.inspect.head_polydata(fhm.generate.fig1("a")) is None


def test_envelopes_are_cones_along_the_guides(groom):
    env = fhm.inspect.envelopes_polydata(groom, sides=8)
    b, p = groom.n_bundles, groom.points_per_guide
    assert (env.n_points, env.n_cells) == (b * p * 8, b * (p - 1) * 8)
    rings = np.asarray(env.points, np.float64).reshape(b, p, 8, 3)
    radius = np.linalg.norm(rings - groom.guides[:, :, None, :], axis=-1)  # (B, P, 8)
    arc = np.concatenate([np.zeros((b, 1)), np.cumsum(np.linalg.norm(np.diff(groom.guides, axis=1), axis=2), 1)], 1)
    want = groom.thickness[:, None] + arc * np.tan(groom.randomness)[:, None]
    np.testing.assert_allclose(radius, np.broadcast_to(want[:, :, None], radius.shape), rtol=1e-4, atol=1e-6)
    np.testing.assert_array_equal(np.unique(env.cell_data["bundle_id"]), np.arange(b))


def test_importing_the_cli_does_not_load_vtk():
    code = "import sys, fhm.inspect.cli; assert 'pyvista' not in sys.modules and 'vtk' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


# -- camera: numbers ----------------------------------------------------------------------------
def test_paper_camera_matches_fhm_render_camera(groom):
    ins = Inspector(groom, camera="paper", size=SIZE, off_screen=True)
    try:
        ref = Camera.paper(*SIZE)
        cam = ins.plotter.camera
        np.testing.assert_allclose(cam.position, ref.eye, atol=1e-9)
        np.testing.assert_allclose(cam.focal_point, ref.target, atol=1e-9)
        np.testing.assert_allclose(cam.up, ref.true_up, atol=1e-9)
        assert cam.view_angle == ref.fov_y
        # world -> display through VTK agrees with fhm's projection (VTK's y is up from the bottom)
        ins.image()
        ren = ins.plotter.renderer
        pts = groom.guides[:, 0].astype(np.float64)
        want, _ = ref.project(pts)
        for p, w in zip(pts, want):
            ren.SetWorldPoint(*p, 1.0)
            ren.WorldToDisplay()
            x, y, _ = ren.GetDisplayPoint()
            np.testing.assert_allclose([x, SIZE[1] - y], w, atol=0.01)
    finally:
        ins.close()


def test_auto_camera_is_fhm_camera_auto_paper_fig1_or_fitted(paper):
    assert Inspector(paper, bundles=range(0, 1722, 50), size=SIZE, off_screen=True).set_camera("auto") == "paper"
    assert Inspector(fhm.generate.fig1("f"), size=SIZE, off_screen=True).set_camera("auto") == "fig1"
    far = fhm.Strands(fhm.generate.fig1("f").guides * 30.0 + np.float32([2.0, 0.0, 0.0]))  # 30x larger, off-axis
    ins = Inspector(far, size=SIZE, off_screen=True)
    try:
        assert ins.set_camera("auto") == "front"
        want = fhm.camera.auto(far, *SIZE)
        np.testing.assert_allclose(ins.plotter.camera.position, want.eye, atol=1e-9)
        np.testing.assert_allclose(ins.plotter.camera.focal_point, want.target, atol=1e-9)
    finally:
        ins.close()
    with pytest.raises(FhmError, match="camera"):
        Inspector(fhm.generate.fig1("a"), size=SIZE, camera="fisheye", off_screen=True)


# -- screenshots: pixels ------------------------------------------------------------------------
def test_screenshot_size_content_and_atomic_write(tmp_path, groom):
    out = tmp_path / "view.png"
    out.write_bytes(b"old")
    assert fhm.inspect.screenshot(groom, out, size=(300, 200), camera="front") == out
    img = read_png(out)
    assert img.shape == (200, 300, 3)
    assert 0.05 < foreground(img).mean() < 0.95
    assert sorted(p.name for p in tmp_path.iterdir()) == ["view.png"]  # no temp file left behind


@pytest.mark.parametrize("mode", ["branchCount", "thickness", "randomness"])
def test_color_by_changes_the_image(tmp_path, groom, mode):
    a, b = tmp_path / "bundle.png", tmp_path / f"{mode}.png"
    fhm.inspect.screenshot(groom, a, size=SIZE, camera="front", head=False)
    fhm.inspect.screenshot(groom, b, size=SIZE, camera="front", head=False, color_by=mode)
    ia, ib = read_png(a), read_png(b)
    hair = foreground(ia)
    assert (foreground(ib) == hair).mean() > 0.9  # same hair, same place (the scalar bar is added)
    assert changed(ia, ib) > 0.3 * hair.mean()


def test_layers_toggle(groom):
    ins = Inspector(groom, size=SIZE, camera="front", off_screen=True)
    try:
        full = ins.image().astype(np.int16)
        ins.toggle("branches", False)
        guides_only = ins.image().astype(np.int16)
        ins.toggle("envelopes", True)
        with_envelopes = ins.image().astype(np.int16)
        ins.toggle("head", False)
        ins.toggle("guides", False)
        only_envelopes = ins.image().astype(np.int16)
    finally:
        ins.close()
    assert foreground(guides_only).mean() < foreground(full).mean()
    assert foreground(with_envelopes).mean() > foreground(guides_only).mean()
    assert foreground(only_envelopes).mean() > 0.01


def test_pick_returns_the_bundle_under_the_cursor(groom):
    ins = Inspector(groom, size=(400, 400), camera="paper", off_screen=True, branches=False)
    try:
        ins.image()
        b = 4
        (x, y), _ = Camera.paper(400, 400).project(groom.guides[b, 10])
        info = ins.pick(x, 400 - y)
        assert info is not None and info["bundle_id"] == b and info["is_guide"]
        assert info["branch_count"] == groom.branch_count[b] and info["hairs"] == groom.branch_count[b] + 1
        assert info["thickness"] == pytest.approx(groom.thickness[b])
        assert ins.pick(2, 2) is None  # a corner: background
    finally:
        ins.close()


def test_paper_head(tmp_path, paper):
    pd = fhm.inspect.to_polydata(paper)
    assert (pd.n_cells, pd.n_points) == (76_619, 76_619 * 20)
    assert pd.cell_data["is_guide"].sum() == 1722
    out = tmp_path / "paper.png"
    assert fhm.inspect.screenshot(paper, out, size=SIZE) == out  # auto camera: the paper view
    img = read_png(out)
    assert img.shape == (240, 320, 3)
    fg = foreground(img)
    assert 0.15 < fg.mean() < 0.8
    head_px = img[70, 160]  # the face, below the bangs: skin, not hair
    assert abs(int(head_px[0]) - int(head_px[2])) > 20


# -- animations (duck-typed; fhm.io cannot read time-sampled files yet) -------------------------
class _Animation:
    def __init__(self, frames):
        self.frames = frames


def test_animation_frames(tmp_path, groom):
    moved = groom.with_(guides=groom.guides + np.float32([0.05, 0.0, 0.0]))
    anim = _Animation([groom, moved])
    ins = Inspector(anim, size=SIZE, camera="front", off_screen=True)
    try:
        assert ins.n_frames == 2
        first = np.array(ins.hair["guides"].points)
        a = ins.image().astype(np.int16)
        ins.set_frame(1)
        np.testing.assert_allclose(np.array(ins.hair["guides"].points), first + [0.05, 0, 0], atol=1e-6)
        b = ins.image().astype(np.int16)
        assert changed(a, b) > 0.01
        ins._install_controls()  # adds the frame slider (offscreen: no window is opened)
        assert len(ins.plotter.widgets.slider_widgets) == 1
    finally:
        ins.close()
    with pytest.raises(FhmError, match="frame"):
        fhm.inspect.screenshot(anim, tmp_path / "x.png", size=SIZE, frame=2)
    with pytest.raises(FhmError, match="not an animation"):
        fhm.inspect.screenshot(groom, tmp_path / "x.png", size=SIZE, frame=1)


# -- the CLI and bad input ----------------------------------------------------------------------
def test_cli_screenshot_of_native_groom_and_baseline(tmp_path, groom, baseline_file, capsys):
    src = tmp_path / "groom.usda"
    fhm.io.save(groom, src)
    out = tmp_path / "g.png"
    assert run_cli(src, "--screenshot", out, "--size", "320,240", "--camera", "side", "--envelopes",
                   "--color-by", "randomness") == 0
    assert read_png(out).shape == (240, 320, 3) and "wrote" in capsys.readouterr().out
    out2 = tmp_path / "s.png"
    assert run_cli(baseline_file, "--screenshot", out2, "--size", "320x240", "--no-branches", "--groom", src) == 0
    assert foreground(read_png(out2)).mean() > 0.01
    said = capsys.readouterr().out  # the hairs drawn, of the hairs in the file
    assert f"{groom.n_bundles:,} of {groom.total_hairs:,} hairs" in said, said
    with pytest.raises(FhmError, match="thickness"):  # explicit hair has no thickness without --groom
        run_cli(baseline_file, "--screenshot", out2, "--color-by", "thickness")


def test_cli_tressfx(tmp_path):
    out = tmp_path / "tfx.png"
    assert run_cli(TFX, "--screenshot", out, "--size", "320,240", "--color-by", "branchCount") == 0
    assert foreground(read_png(out)).mean() > 0.02


@pytest.mark.parametrize("content,suffix,match", [
    ("#usda 1.0\n( nope", ".usda", "not a readable USD file"),
    ("just some text\n", ".txt", "unsupported file type"),
    ("", ".usdc", "USD"),
])
def test_bad_input_is_a_clear_error(tmp_path, content, suffix, match):
    bad = tmp_path / f"bad{suffix}"
    bad.write_text(content)
    out = tmp_path / "out.png"
    with pytest.raises(FhmError, match=match):
        run_cli(bad, "--screenshot", out)
    assert not out.exists()


def test_bad_arguments_are_clear_errors(tmp_path, groom):
    src = tmp_path / "g.usda"
    fhm.io.save(groom, src)
    for argv, match in ((["--screenshot", tmp_path / "x.jpg"], "PNG"),
                        (["--screenshot", tmp_path / "missing" / "x.png"], "does not exist"),
                        (["--screenshot", tmp_path / "x.png", "--size", "5,5"], "size"),
                        (["--screenshot", tmp_path / "x.png", "--frame", "3"], "not an animation"),
                        (["--screenshot", tmp_path / "x.png", "--groom", TFX], "groom")):
        with pytest.raises(FhmError, match=match):
            run_cli(src, *argv)


def test_no_display_without_screenshot_is_a_clear_error(monkeypatch, groom, tmp_path):
    if sys.platform.startswith(("win", "darwin")):
        pytest.skip("a display is assumed on this platform")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    src = tmp_path / "g.usda"
    fhm.io.save(groom, src)
    with pytest.raises(FhmError, match=r"no display: use --screenshot OUT.png"):
        run_cli(src)
    with pytest.raises(FhmError, match="no display"):
        fhm.inspect.show(groom)
    assert "DISPLAY" not in os.environ


def test_window_controls_keys_and_right_click(groom):
    """The interactive wiring, driven offscreen through the interactor (no window is opened)."""
    ins = Inspector(groom, size=(400, 400), camera="paper", off_screen=True, branches=False)
    try:
        ins.image()
        ins._install_controls()
        iren = ins.plotter.iren

        def press(key):
            iren.interactor.SetKeySym(key)
            iren.interactor.InvokeEvent("KeyPressEvent")

        for key, layer in (("b", "branches"), ("g", "guides"), ("h", "head"), ("n", "envelopes")):
            before = ins.visible[layer]
            press(key)
            assert ins.visible[layer] is (not before), key
        press("g")  # guides back on, for the pick
        press("m")
        assert ins.mode == "branch_count"
        (x, y), _ = Camera.paper(400, 400).project(groom.guides[2, 10])
        iren._mouse_right_button_click(int(round(x)), int(round(400 - y)))
        assert ins.picked is not None and ins.picked["bundle_id"] == 2
    finally:
        ins.close()


def test_inspector_reads_a_real_animation_file(tmp_path):
    import fhm.animate

    anim = fhm.animate.simulate(fhm.generate.fig1("f"), frames=3, start_frame=0.0)
    path = fhm.io.save(anim, tmp_path / "anim.usdc")
    obj = fhm.io.load(path)
    assert isinstance(obj, fhm.Animation)
    rest, last = fhm.inspect.to_polydata(obj, frame=0), fhm.inspect.to_polydata(obj, frame=2)
    assert rest.n_cells == last.n_cells == 101
    assert not np.array_equal(np.asarray(rest.points), np.asarray(last.points))  # the wind moved the hair
    shot = fhm.inspect.screenshot(obj, tmp_path / "f2.png", size=(160, 120), frame=2)
    assert Path(shot).exists()


def test_frame_slider_on_a_real_animation_file(tmp_path):
    import fhm.animate

    anim = fhm.io.load(fhm.io.save(fhm.animate.simulate(fhm.generate.fig1("f"), frames=4, start_frame=0.0),
                                   tmp_path / "anim.usda"))
    ins = Inspector(anim, size=SIZE, camera="front", off_screen=True)
    try:
        ins._install_controls()
        (slider,) = ins.plotter.widgets.slider_widgets
        rep = slider.GetRepresentation()
        assert (rep.GetMinimumValue(), rep.GetMaximumValue()) == (0, 3)
        before = np.array(ins.hair["guides"].points)
        rep.SetValue(3.0)
        slider.InvokeEvent("EndInteractionEvent")  # what releasing the dragged slider does
        np.testing.assert_allclose(np.array(ins.hair["guides"].points), anim.points[3].reshape(-1, 3), atol=1e-6)
        assert not np.allclose(before, np.array(ins.hair["guides"].points))
    finally:
        ins.close()


def test_cli_says_when_the_attribute_coloured_by_is_one_value(tmp_path, capsys):
    groom = fhm.generate.paper(bundles=40, hairs=400)  # the paper's randomness: 0.02 in every bundle
    src = fhm.io.save(groom, tmp_path / "p.usdc")
    assert run_cli(src, "--screenshot", tmp_path / "r.png", "--size", "160,120", "--color-by", "randomness") == 0
    assert "note: --color-by randomness: every bundle drawn has 0.02, so the hair is one colour" in capsys.readouterr().err
    assert run_cli(src, "--screenshot", tmp_path / "t.png", "--size", "160,120", "--color-by", "branchCount") == 0
    assert "note:" not in capsys.readouterr().err  # branch counts differ from bundle to bundle
