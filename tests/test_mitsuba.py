"""The Mitsuba reference renderer (fhm.render.mitsuba): same camera as fhm's, the head where fhm puts it,
energy conserved, deterministic, and `fhm render --renderer mitsuba` on the command line."""

import numpy as np
import pytest

mi = pytest.importorskip("mitsuba")

import fhm  # noqa: E402
from fhm.camera import Camera  # noqa: E402
from fhm.cli import main  # noqa: E402
from fhm.errors import FhmError, ValidationError  # noqa: E402
from fhm.model import Head  # noqa: E402
from fhm.render.mitsuba import _curve_text, _mitsuba, curve_control_points, mitsuba_scene, render_mitsuba  # noqa: E402
from fhm.render.shading import PhysicalShading, Shading  # noqa: E402

TRANSPARENT = PhysicalShading(background=None)


def iou(a, b) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def head_only(head) -> fhm.Strands:
    """The head with one invisible (zero-width) hair: what fhm renders as the head alone."""
    return fhm.Strands(np.array([[[0.0, 0.0, -1.0], [0.0, 0.01, -1.0]]]), widths=0.0, head=head)


@pytest.mark.parametrize("camera", [
    Camera(eye=(0, 0, 1), target=(0, 0, 0), width=64, height=64),
    Camera(eye=(0.3, 0.2, 0.9), target=(0.02, -0.01, 0), up=(0.25, 1, 0), fov_y=35, width=64, height=48),
], ids=["front", "tilted-wide"])
def test_hair_covers_the_pixels_fhm_projects_it_to(camera):
    """A thick straight hair (about 5 pixels wide, not symmetric in the image: a mirrored or rolled view
    would miss) covers in Mitsuba's image the pixels fhm's own rasterizer covers."""
    strands = fhm.Strands(np.linspace([-0.15, -0.1, 0.0], [0.15, 0.12, 0.03], 5)[None], widths=0.04)
    ours = fhm.render.render(strands, camera, shading=Shading(background=None))[..., 3] > 0.5
    theirs = render_mitsuba(strands, camera, spp=16, shading=TRANSPARENT)
    assert theirs.shape == (camera.height, camera.width, 4) and theirs.dtype == np.float32
    mask = theirs[..., 3] > 0.5
    assert ours.sum() > 60
    assert iou(mask, ours) > 0.8
    assert iou(mask[:, ::-1], ours) < 0.5 and iou(mask[::-1], ours) < 0.5


def test_head_silhouette_is_where_fhm_projects_the_ellipsoid():
    head = fhm.generate.paper(bundles=1).head
    camera = Camera(eye=(0.15, 0.1, 0.45), target=(0.0, 0.0, 0.0), width=64, height=64)
    obj = head_only(head)
    ours = fhm.render.render(obj, camera, shading=Shading(background=None))[..., 3] > 0.5
    theirs = render_mitsuba(obj, camera, spp=16, shading=TRANSPARENT)[..., 3] > 0.5
    assert ours.sum() > 500
    assert iou(theirs, ours) > 0.95


def test_white_head_in_a_constant_environment_is_the_environment():
    """The furnace: a white diffuse convex head lit only by a constant environment of radiance 0.5
    reflects exactly 0.5; the background is the environment itself, exactly."""
    head = Head.ellipsoid((0.075, 0.095, 0.09), (0.01, 0.02, 0.0), rings=8, segments=16)
    camera = Camera(eye=(0.1, 0.05, 0.5), target=(0.0, 0.0, 0.0), width=48, height=48)
    shading = PhysicalShading(skin_color=(1.0, 1.0, 1.0), environment=(0.5, 0.5, 0.5), background=(0.5, 0.5, 0.5),
                              light_irradiance=0.0)
    img = render_mitsuba(head_only(head), camera, spp=16, shading=shading)
    coverage = render_mitsuba(head_only(head), camera, spp=16, shading=shading.with_(background=None))[..., 3]
    on, off = coverage == 1.0, coverage == 0.0
    assert on.sum() > 300 and off.sum() > 300
    assert (img[..., 3] == 1.0).all()
    assert abs(float(img[on, :3].mean()) - 0.5) < 0.01
    assert float(np.median(np.abs(img[on, :3] - 0.5))) < 0.025
    assert (img[off, :3] == np.float32(0.5)).all()
    assert (np.abs(img[..., :3] - 0.5) < 0.2).all()  # the head's edge pixels too: head and sky are both 0.5


def test_same_seed_same_image():
    groom = fhm.generate.paper(bundles=20, hairs=200)
    a = render_mitsuba(groom, width=24, height=24, spp=4, seed=3)
    assert np.array_equal(a, render_mitsuba(groom, width=24, height=24, spp=4, seed=3))
    assert not np.array_equal(a, render_mitsuba(groom, width=24, height=24, spp=4, seed=4))
    assert np.isfinite(a).all() and (a[..., 3] == 1).all()


def test_fibre_scatters_about_its_own_axis():
    """Why bsplinecurve: a horizontal fibre seen face-on with the light at the eye is mirror-symmetric about
    its centre line (Mitsuba 3.9's linearcurve hands the hair BSDF a frame whose axes are swapped)."""
    strands = fhm.Strands(np.array([[[-1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]]), widths=0.1)
    camera = Camera(eye=(0, 0, 1), target=(0, 0, 0), fov_y=20, width=32, height=32)
    shading = PhysicalShading(light=(0.0, 0.0, 1.0), environment=(0.0, 0.0, 0.0), background=None, eumelanin=0.3,
                              pheomelanin=0.0)
    img = render_mitsuba(strands, camera, spp=32, shading=shading, max_depth=2)
    rows, covered = img[..., 1].mean(axis=1), img[..., 3].mean(axis=1) > 0.5
    assert covered.sum() >= 8 and np.array_equal(covered, covered[::-1])
    assert np.abs(rows - rows[::-1]).max() < 0.06 * rows.max()  # linearcurve: 0.18


def test_per_bundle_colour_sets_the_absorption():
    groom = fhm.generate.paper(bundles=20, hairs=200)
    dark = groom.with_(color=np.full((groom.n_bundles, 3), 0.005, np.float32))
    light = groom.with_(color=np.full((groom.n_bundles, 3), 0.6, np.float32))
    kw = dict(width=32, height=32, spp=8, head=False, shading=TRANSPARENT)
    a, b = render_mitsuba(dark, **kw), render_mitsuba(light, **kw)
    assert a[..., 3].sum() > 10 and abs(a[..., 3].sum() / b[..., 3].sum() - 1) < 0.1  # the same hair
    assert a[..., :3].sum() < 0.5 * b[..., :3].sum()
    assert np.array_equal(render_mitsuba(dark, bundle_color=False, **kw), render_mitsuba(light, bundle_color=False, **kw))


def test_curves_interpolate_the_polylines_and_the_file_is_exact():
    rng = np.random.default_rng(0)
    counts = np.array([2, 3, 7, 7, 20])
    points = rng.normal(size=(counts.sum(), 4))
    control, control_counts = curve_control_points(points, counts)
    assert control_counts.tolist() == (counts + 2).tolist()
    starts = np.concatenate([[0], np.cumsum(control_counts)])
    knots = []
    for i in range(len(counts)):
        q = control[starts[i]:starts[i + 1]]
        knots.append((q[:-2] + 4 * q[1:-1] + q[2:]) / 6)
        assert np.allclose(q[0] - 2 * q[1] + q[2], 0) and np.allclose(q[-1] - 2 * q[-2] + q[-3], 0)
    assert np.allclose(np.concatenate(knots), points)
    text = _curve_text(control, control_counts).decode()
    blocks = [b for b in text.split("\n\n") if b.strip()]
    assert [len(b.strip().splitlines()) for b in blocks] == control_counts.tolist()
    back = np.array([line.split() for line in text.splitlines() if line.strip()], float)
    assert np.abs(back - control).max() <= 1e-8 * np.abs(control).max()


def test_the_curve_file_is_removed(tmp_path, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    mitsuba_scene(fhm.generate.paper(bundles=5, hairs=20), width=8, height=8, head=False)
    assert list(tmp_path.iterdir()) == []


def test_refusals():
    groom = fhm.generate.paper(bundles=5, hairs=20)
    with pytest.raises(FhmError, match="tile camera"):
        render_mitsuba(groom, Camera.paper(64, 64).tile(0, 0, 32, 32))
    with pytest.raises(ValidationError, match="PhysicalShading"):
        render_mitsuba(groom, width=8, shading=Shading())
    with pytest.raises(ValidationError, match="spp"):
        render_mitsuba(groom, width=8, spp=0)
    with pytest.raises(ValidationError, match="beta_m"):
        render_mitsuba(groom, width=8, shading=PhysicalShading(beta_m=1.5))


def test_missing_mitsuba_says_how_to_install(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "mitsuba", None)
    with pytest.raises(FhmError, match=r"pip install -e '\.\[reference\]'"):
        _mitsuba()


@pytest.fixture(scope="module")
def groom_file(tmp_path_factory):
    return fhm.io.save(fhm.generate.paper(bundles=20, hairs=200), tmp_path_factory.mktemp("g") / "groom.usda")


def test_cli_renders_with_mitsuba(groom_file, tmp_path, capsys):
    out = tmp_path / "out.exr"
    assert main(["render", str(groom_file), "-o", str(out), "--renderer", "mitsuba", "--spp", "2", "--size", "32"]) == 0
    from fhm.render.image import read_image

    img = read_image(out)
    assert img.shape == (32, 32, 4) and np.isfinite(img).all() and (img[..., 3] == 1).all()
    assert img[..., :3].std() > 0.001
    captured = capsys.readouterr()
    assert "Mitsuba" in captured.out and "error" not in captured.err


@pytest.mark.parametrize("extra,words", [
    (["--spp", "2"], "--spp applies to --renderer mitsuba"),
    (["--renderer", "mitsuba", "--tiles", "2"], "--renderer mitsuba renders one image"),
    (["--renderer", "mitsuba", "--frames", "1-2"], "--renderer mitsuba renders one image"),
    (["--renderer", "mitsuba", "--shading", "paper"], "give --shading physical or leave --shading out"),
    (["--renderer", "mitsuba", "--space", "screen"], "object space"),
    (["--renderer", "mitsuba", "--no-aa"], "--no-aa applies to --renderer fhm"),
    (["--renderer", "mitsuba", "--spp", "0"], "--spp must be in [1, 65536]"),
])
def test_cli_bad_combinations_exit_2_with_one_line(groom_file, tmp_path, capsys, extra, words):
    out = tmp_path / "x.png"
    assert main(["render", str(groom_file), "-o", str(out), "--size", "16", *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and words in err and err.count("\n") == 1
    assert not out.exists()


def test_every_light_is_a_directional_emitter():
    from fhm.render.shading import PhysicalShading

    groom = fhm.generate.paper(bundles=5, hairs=20)
    two = PhysicalShading(lights=(((0, 1, 0), 2.0), ((1, 0, 0), 1.0), ((0, 0, 1), 0.0)))  # a dark one is none
    kinds = sorted(str(e).split("[")[0] for e in mitsuba_scene(groom, width=8, height=8, shading=two).emitters())
    assert kinds == ["ConstantBackgroundEmitter", "DirectionalEmitter", "DirectionalEmitter"]
