"""The physical shading mode (issue 18): fibre scattering under a light and an environment,
hair shadowing hair and the head, the head's anti-aliased silhouette, and hair that is not one colour."""

from pathlib import Path

import numpy as np
import pytest

import fhm
from fhm.cli import main
from fhm.render import pipeline
from fhm.render.image import read_image, to_srgb8
from fhm.render.shading import PhysicalShading, Segments, volume_color


@pytest.fixture(scope="module")
def small():
    return fhm.generate.paper(bundles=300, hairs=6000)


def _render(groom, **kw):
    size = kw.pop("size", 96)
    return fhm.render.render(groom, width=size, height=size, shading=PhysicalShading(**kw))


def test_the_mode_is_registered_and_renders_from_the_cli(small, tmp_path):
    src = fhm.io.save(small, tmp_path / "g.usdc")
    out = tmp_path / "p.exr"
    assert main(["-q", "render", str(src), "-o", str(out), "--size", "48", "--shading", "physical"]) == 0
    img = read_image(out)
    assert img.shape == (48, 48, 4) and np.isfinite(img).all() and (img[..., 3] == 1).all()
    assert fhm.render.MODELS["physical"] is PhysicalShading


def test_renders_are_deterministic_and_hair_is_not_one_colour(small):
    a, b = _render(small), _render(small)
    np.testing.assert_array_equal(a, b)
    sh = PhysicalShading()
    s8 = to_srgb8(a)[..., :3].reshape(-1, 3).astype(int)
    bg = to_srgb8(np.array([[[*sh.background, 1.0]]], np.float32))[0, 0, :3].astype(int)
    hair = np.abs(s8 - bg).max(axis=1) > 2
    _, counts = np.unique(s8[hair], axis=0, return_counts=True)
    assert counts.max() / hair.sum() < 0.05  # issue 18: no colour covers more than 5% of the hair pixels


def test_hair_shadows_the_head_and_the_head_shadows_the_hair(small):
    lit = _render(small, shadows=False, size=128)
    shaded = _render(small, size=128)
    head = pipeline._background(small.head, fhm.camera.auto(small, 128, 128), PhysicalShading(), 2)[2] == 1.0
    hair_only = ~head
    assert shaded[head, :3].mean() < lit[head, :3].mean()  # the fringe's shadow on the forehead
    assert shaded[hair_only, :3].mean() < lit[hair_only, :3].mean()
    # a segment below the head, opposite the light, gets no direct light; one above it does
    light = np.asarray(PhysicalShading().light) / np.linalg.norm(PhysicalShading().light)
    c = small.head.ellipsoid_center
    pts = np.array([[c - 0.3 * light, c - 0.3 * light + [0, -0.01, 0]], [c + 0.3 * light, c + 0.3 * light + [0, -0.01, 0]]],
                   np.float32)
    strands = fhm.Strands(pts)
    cam = fhm.camera.auto(small)
    seg = Segments(strands.flat_points, np.array([0, 2]), strands.offsets, strands.bundle_id, cam, head=small.head)
    dark = PhysicalShading(environment=(0.0, 0.0, 0.0), multiple_scattering=0.0).shade(seg)
    assert (dark[0] == 0).all() and (dark[1] > 0).any()


def test_hair_behind_the_head_shows_through_its_silhouette_in_proportion():
    seg = np.array([[0.5, 2.5, 4.5, 2.5, 2.0, 2.0, 1.0]], np.float32)  # a 1-pixel-wide line across row 2
    depth = np.full((5, 5), np.inf, np.float32)
    depth[:, :2] = 1.0  # a head in front of it over columns 0-1 ...
    cover = np.zeros((5, 5), np.float32)
    cover[:, 0], cover[:, 1] = 1.0, 0.25  # ... wholly in column 0, a quarter of column 1 (its silhouette)
    from fhm.render import _kernels as K

    out = pipeline._raster(*_one_segment(seg), 5, 5, None, depth, True, np.zeros(3), np.eye(3), cover)
    assert out[2, 0, 0] == 0.0  # hidden
    assert out[2, 1, 0] == pytest.approx(0.75, rel=1e-5)  # the line covers the pixel, 3/4 of it open
    assert out[2, 3, 0] == pytest.approx(1.0, rel=1e-5)  # in the open: fully covered
    assert K.TILE >= 5


def _one_segment(seg):
    from fhm.render import _kernels as K

    proj = np.empty((2, K.PROJ_FIELDS), np.float32)
    proj[0] = seg[0, [0, 1, 4, 6]]
    proj[1] = seg[0, [2, 3, 5, 6]]
    offsets = np.array([0, 2], np.int64)
    bins = K.bin_segments(proj, np.zeros(2, np.uint8), offsets, 5, 5, 1)
    return proj, bins, np.zeros(2, np.int32), np.ones((1, 3), np.float32)


def test_volume_colour_inverts_the_absorption_fit():
    from fhm.render.hair import sigma_a_from_color

    for c in ([0.05, 0.03, 0.02], [0.5, 0.4, 0.3], [0.9, 0.9, 0.9]):
        np.testing.assert_allclose(volume_color(sigma_a_from_color(c, 0.3), 0.3), c, rtol=1e-9)


def test_a_white_groom_under_a_white_sky_is_white(small):
    """A furnace-style check of the multiple-scattering term: fibres that absorb nothing, under a uniform
    environment of radiance 1 and no light, reflect the environment as it is."""
    white = small.with_(color=np.ones((small.n_bundles, 3), np.float32) * 0.999999)
    img = fhm.render.render(white, width=64, height=64, head=False,
                            shading=PhysicalShading(light_irradiance=0.0, environment=(1.0, 1.0, 1.0),
                                                    background=(1.0, 1.0, 1.0)))
    np.testing.assert_allclose(img[..., :3], 1.0, atol=2e-4)


def test_the_physical_mode_is_near_the_path_traced_reference(small):
    pytest.importorskip("mitsuba")
    from fhm.render.metrics import compare, foreground
    from fhm.render.mitsuba import render_mitsuba

    sh = PhysicalShading()
    ref = render_mitsuba(small, width=64, height=64, shading=sh, spp=64)
    img = fhm.render.render(small, width=64, height=64, shading=sh, space="object")
    paper = fhm.render.render(small, width=64, height=64)
    mask = foreground(img, ref, sh.background)
    np.testing.assert_allclose(img[mask, :3].mean(axis=0), ref[mask, :3].mean(axis=0), rtol=0.3)
    ours, theirs = compare(img, ref, background=sh.background), compare(paper, ref, background=sh.background)
    assert ours["flip"] < theirs["flip"] and ours["ssim"] > theirs["ssim"]


def test_the_report_section_measures_against_the_stored_reference(tmp_path):
    """reproduce's physical section, with stand-in references (the physical mode itself, for the paper
    head and the real imported groom): its numbers come from its JSON, its prose from those numbers,
    and without the references it says how to make them."""
    import json

    from fhm.render.options import RenderOptions
    from fhm.study import reproduce as R

    skipped = R._physical(tmp_path, True)
    assert skipped.count("--renderer mitsuba --spp 1024") == 2 and "--units mm" in skipped  # both, with commands
    n = R.PHYSICAL_SIZE
    physical = RenderOptions(size=n, shading="physical", space="object")
    (tmp_path / "physical").mkdir()
    fhm.render.write_image(physical.render(fhm.generate.paper(seed=0), fhm.camera.Camera.paper(n, n)),
                           tmp_path / R.PHYSICAL_REFERENCE)
    real = fhm.io.load(Path(__file__).parents[1] / R.PHYSICAL_REAL, units="mm")
    fhm.render.write_image(physical.render(real), tmp_path / R.PHYSICAL_REAL_REFERENCE)
    text = R._physical(tmp_path, True)
    doc = json.loads((tmp_path / "physical.json").read_text())
    assert {r["subject"] for r in doc["rows"]} == {"paper head", "TressFX TestHair1 (imported)"}
    for subject in ("paper head", "TressFX TestHair1 (imported)"):
        rows = {r["name"]: r for r in doc["rows"] if r["subject"] == subject}
        assert rows["physical"]["flip"] < 0.05 < rows["paper"]["flip"]  # the reference is the physical mode (EXR half)
        assert f"| {subject} | physical | {rows['physical']['flip']:.3f} |" in text
        ratio = rows["physical"]["median_s"] / rows["paper"]["median_s"]
        assert f"It takes {ratio:.1f}x the paper shading's time" in text
    assert text.count("within the target") == 2
    assert read_image(tmp_path / "figures" / "physical.png").shape == (2 * n, 3 * n, 4)
    assert doc["fig5_top_colour_share"]["physical"] < 0.05 < doc["fig5_top_colour_share"]["paper"]


def test_two_lights_add_up_to_the_sum_of_each_light_alone(small):
    """Light is additive: every term of the model is linear in each light's irradiance (each light
    with its own shadow map), and the compositor is linear in the fragments' radiance."""
    a, b = ((-0.2, 0.55, 0.85), 2.0), ((0.8, 0.2, -0.5), 4.0)
    kw = {"size": 80, "environment": (0.05, 0.06, 0.07), "background": (0.05, 0.06, 0.07)}
    both = _render(small, lights=(a, b), **kw)
    one, two = _render(small, lights=(a,), **kw), _render(small, lights=(b,), **kw)
    none = _render(small, lights=((a[0], 0.0),), **kw)  # no light that shines: the environment alone
    np.testing.assert_allclose(both[..., :3], one[..., :3] + two[..., :3] - none[..., :3], atol=2e-5)
    assert (both[..., :3] > one[..., :3] + 1e-3).any() and (both[..., :3] > two[..., :3] + 1e-3).any()
    # the default light is lights=((light, light_irradiance),)
    sh = PhysicalShading()
    np.testing.assert_array_equal(_render(small, size=48), _render(small, size=48, lights=((sh.light, sh.light_irradiance),)))


def test_bad_lights_name_the_light(small, tmp_path, capsys):
    from fhm.errors import ValidationError

    cases = (((((0, 0, 0), 1.0),), "non-zero direction"), ((((1, 0, 0), -1.0),), "irradiance >= 0"),
             (((1, 0, 0),), "pairs"))
    for bad, why in cases:
        with pytest.raises(ValidationError, match=why) as info:
            PhysicalShading(lights=bad).directional_lights()
        assert info.value.attribute == "lights" and info.value.index == 0
    src = fhm.io.save(small, tmp_path / "g.usdc")
    out = tmp_path / "two.png"
    assert main(["-q", "render", str(src), "-o", str(out), "--size", "40", "--shading", "physical",
                 "--light=-0.2,0.55,0.85:2", "--light", "0.8,0.2,-0.5:4"]) == 0
    assert read_image(out).shape == (40, 40, 4)
    for args, why in ((["--light", "1,0,0"], "add --shading physical"),
                      (["--shading", "physical", "--light", "1,0,0:x"], "must be a number"),
                      (["--shading", "physical", "--light", "0,0,0"], "must not be zero"),
                      (["--shading", "physical", "--light", "1,0,0:-2"], r"in \[0, 1e6\]")):
        assert main(["-q", "render", str(src), "-o", str(tmp_path / "x.png"), "--size", "16", *args]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and __import__("re").search(why, err), err
    assert not (tmp_path / "x.png").exists()


def test_branches_take_their_guides_fibre_response_and_keep_their_own_shadows(small):
    by_guide, own = _render(small, size=64), _render(small, size=64, response_by_guide=False)
    assert not np.array_equal(by_guide, own)
    rel = np.abs(by_guide[..., :3] - own[..., :3]).mean() / own[..., :3].mean()
    assert rel < 0.02, rel  # randomness 0.02 rad against lobes ~0.3 rad wide: the response barely changes
    loose = fhm.Strands(fhm.generate.expand(small, "object").points[:3000])  # no bundles: each hair its own
    a = fhm.render.render(loose, width=48, height=48, shading=PhysicalShading())
    b = fhm.render.render(loose, width=48, height=48, shading=PhysicalShading(response_by_guide=False))
    np.testing.assert_array_equal(a, b)
