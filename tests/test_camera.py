"""fhm.camera: the one home of views, importable without the renderer; the one automatic rule."""

import subprocess
import sys

import numpy as np
import pytest

import fhm
import fhm.animate
import fhm.camera as C
from fhm.camera import Camera
from fhm.errors import ValidationError


def test_importing_the_camera_loads_no_renderer_usd_or_vtk():
    code = ("import sys, fhm.camera; bad = [m for m in ('numba', 'pxr', 'pyvista', 'vtk', 'fhm.render') "
            "if m in sys.modules]; assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_render_camera_is_the_same_class():
    import fhm.render
    import fhm.render.camera

    assert fhm.render.Camera is C.Camera is fhm.render.camera.Camera


def test_cameras_compare_by_view():
    assert Camera.paper() == Camera.paper() and hash(Camera.paper()) == hash(Camera.paper())
    assert Camera.paper() != Camera.paper(256, 256) and Camera.paper() != Camera.fig1()
    assert Camera.paper().tile(0, 0, 8, 8) != Camera.paper().with_size(8, 8)


def test_tile_cameras_cannot_be_resized_silently():
    tile = Camera.paper(64, 64).tile(16, 16, 32, 32)
    assert tile.with_size(32, 32) is tile
    with pytest.raises(ValidationError, match="tile"):
        tile.with_size(64, 64)


def _corners(box):
    return np.array([[x, y, z] for x in box[:, 0] for y in box[:, 1] for z in box[:, 2]])


def test_auto_is_paper_for_the_paper_head_and_its_animation_fig1_for_a_bundle():
    groom = fhm.generate.paper(bundles=200)
    assert C.auto(groom) == Camera.paper()
    assert C.auto(groom, 96, 64) == Camera.paper(96, 64)
    assert C.choose(groom)[0] == "paper"
    anim = fhm.animate.simulate(groom, frames=6, wind=(40.0, 0.0, 0.0))  # a gale: hair leaves the view
    assert C.auto(anim) == Camera.paper()  # framed on the rest pose: every frame the same camera
    for v in "abcdef":
        assert C.auto(fhm.generate.fig1(v), 128, 128) == Camera.fig1(128, 128)


@pytest.mark.parametrize("scale, shift", [(30.0, (2.0, 0.0, 0.0)), (0.01, (0.0, -5.0, 1.0)), (100.0, (0, 0, -300))])
def test_auto_frames_hair_the_named_views_miss(scale, shift):
    pts = fhm.generate.fig1("f").guides[0] * scale + np.float32(shift)  # far too big, small or far away
    strands = fhm.Strands(np.stack([pts, pts[::-1]]))
    name, cam = C.choose(strands, 200, 100)
    assert name == "front" and cam == C.auto(strands, 200, 100)
    px, depth = cam.project(_corners(C.bounds(strands)))
    assert (depth > 0).all()
    assert (px[:, 0] >= 0).all() and (px[:, 0] <= 200).all() and (px[:, 1] >= 0).all() and (px[:, 1] <= 100).all()
    # fitted tightly: the box fills the image along one axis (up to the margin)
    fill = max(np.ptp(px[:, 0]) / 200, np.ptp(px[:, 1]) / 100)
    assert fill > 0.8


def test_fitted_views_look_along_their_axis():
    box = np.array([[-1.0, -2.0, -0.5], [1.0, 2.0, 0.5]])
    for view, axis in (("front", 2), ("side", 0), ("top", 1)):
        cam = C.fitted(box, view, 64, 64)
        assert cam.forward[axis] == pytest.approx(-1.0)
        np.testing.assert_allclose(cam.target, box.mean(axis=0))
    with pytest.raises(ValidationError, match="fitted view"):
        C.fitted(box, "fisheye")


def test_named_views_and_auto_hint():
    assert set(C.VIEWS) >= set(C.AUTO_VIEWS)
    with pytest.raises(ValidationError, match="fhm.camera.auto"):
        Camera.named("auto")


def test_render_draws_at_the_cameras_size():
    groom = fhm.generate.fig1("f")
    img = fhm.render.render(groom, camera=Camera.fig1(48, 32))
    assert img.shape == (32, 48, 4)
    assert fhm.render.render(groom, camera=Camera.fig1(48, 32), width=24, height=16).shape == (16, 24, 4)
    assert fhm.render.render(groom, width=40, height=40).shape == (40, 40, 4)  # auto camera at that size


def test_cli_camera_choices_are_the_named_views():
    from fhm.cli import CAMERA_CHOICES
    from fhm.inspect.cli import CAMERA_CHOICES as INSPECT_CHOICES
    from fhm.inspect.scene import CAMERAS

    assert CAMERA_CHOICES == ("auto", *C.VIEWS)
    assert INSPECT_CHOICES == CAMERAS


def test_cli_render_takes_the_automatic_view_and_a_shading_model(tmp_path, capsys):
    from fhm.cli import main
    from fhm.render.image import read_image

    far = fhm.Strands(fhm.generate.expand(fhm.generate.fig1("f")).points * 30.0 + np.float32([2.0, 0, 0]), widths=0.02)
    src = fhm.io.save(far, tmp_path / "far.usda")
    auto_png, paper_png = tmp_path / "auto.png", tmp_path / "paper.png"
    assert main(["-q", "render", str(src), "-o", str(auto_png), "--size", "64"]) == 0
    assert main(["-q", "render", str(src), "-o", str(paper_png), "--size", "64", "--camera", "paper"]) == 0
    assert read_image(auto_png)[..., :3].std(axis=(0, 1)).max() > 0.02  # framed
    assert read_image(paper_png)[..., :3].std(axis=(0, 1)).max() < 1e-3  # the paper view sees nothing of it
    groom = fhm.io.save(fhm.generate.paper(bundles=100, hairs=2000), tmp_path / "g.usdc")
    out = tmp_path / "c.png"
    assert main(["-q", "render", str(groom), "-o", str(out), "--size", "64", "--shading", "bundle-color"]) == 0
    with pytest.raises(SystemExit) as exit_:  # argparse: a usage error, status 2
        main(["render", str(groom), "-o", str(out), "--shading", "phong"])
    assert exit_.value.code == 2 and "phong" in capsys.readouterr().err
