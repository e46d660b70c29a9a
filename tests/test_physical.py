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
    index = np.zeros(2, np.int32)
    start, records, rows = K.bin_segment_records(proj, np.zeros(2, np.uint8), offsets, 5, 5, 1, index)
    return proj, (start, np.zeros(0, np.int32), records, rows), index, np.ones((1, 3), np.float32)


def test_volume_colour_inverts_the_absorption_fit():
    from fhm.render.hair import sigma_a_from_color

    for c in ([0.05, 0.03, 0.02], [0.5, 0.4, 0.3], [0.9, 0.9, 0.9]):
        np.testing.assert_allclose(volume_color(sigma_a_from_color(c, 0.3), 0.3), c, rtol=1e-9)


def test_a_white_groom_under_a_white_sky_is_white(small):
    """A furnace-style check of the volume-colour environment term (``environment_directions=0``):
    fibres that absorb nothing, under a uniform environment of radiance 1 and no light, reflect the
    environment as it is."""
    white = small.with_(color=np.ones((small.n_bundles, 3), np.float32) * 0.999999)
    img = fhm.render.render(white, width=64, height=64, head=False,
                            shading=PhysicalShading(light_irradiance=0.0, environment=(1.0, 1.0, 1.0),
                                                    background=(1.0, 1.0, 1.0), environment_directions=0))
    np.testing.assert_allclose(img[..., :3], 1.0, atol=2e-4)


def test_the_sky_through_the_hair_conserves_energy(small):
    """The environment seen through the hair (dual scattering per sky direction): a lone white fibre
    under a white sky returns it whole (the sky directions' responses add up to the fibre's albedo,
    1), and a dense white groom never returns more than the sky (dual scattering loses what its
    density factor and the left-out back-scattering take, it creates nothing), but most of it."""
    sky = PhysicalShading(light_irradiance=0.0, environment=(1.0, 1.0, 1.0), background=(1.0, 1.0, 1.0))
    rng = np.random.default_rng(0)
    lone = fhm.Strands(np.cumsum(rng.normal(size=(1, 40, 3)) * 0.004, axis=1).astype(np.float32))  # every way
    cam = fhm.camera.auto(lone, 16, 16)
    white = sky.with_(shadows=False).shade(Segments(lone.flat_points, np.arange(39), lone.offsets,
                                                    np.zeros(1, np.int32), cam, np.full((1, 3), 0.999999)))
    np.testing.assert_allclose(white, 1.0, atol=0.04)
    groom = small.with_(color=np.ones((small.n_bundles, 3), np.float32) * 0.999999)
    img = fhm.render.render(groom, width=64, height=64, head=False, shading=sky)
    # the lone fibre's bound: the hair's tips (drawn in tip_pieces short segments) stand nearly alone in
    # the sky, and the sky's 12 directions sum a fibre's response to within 4% (1.0395 at the tips here)
    assert img[..., :3].max() <= 1.0 + 0.04
    assert img[..., :3].mean() > 0.8


def test_the_sky_is_seen_through_the_hair():
    """A fibre buried in a dense box of hair sees less of the sky than the same fibre outside it (the
    volume-colour term gives both the same); bad direction counts are named."""
    from fhm.errors import ValidationError

    rng = np.random.default_rng(4)
    centre = rng.uniform(-0.05, 0.05, (6000, 3))
    d = rng.normal(size=(6000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    probe = np.array([[[0.0, -0.01, 0.0], [0.0, 0.01, 0.0]], [[0.3, -0.01, 0.0], [0.3, 0.01, 0.0]]])
    pts = np.concatenate([probe, np.stack([centre - 0.01 * d, centre + 0.01 * d], axis=1)]).astype(np.float32)
    hair = fhm.Strands(pts, widths=1e-3)
    cam = fhm.camera.Camera(eye=(0.15, 0.0, 2.0), target=(0.15, 0.0, 0.0), width=32, height=32)
    sky = PhysicalShading(light_irradiance=0.0, environment=(1.0, 1.0, 1.0))
    shades = {}
    for k in (12, 0):
        model = sky.with_(environment_directions=k)
        ctx = model.context(hair.flat_points, hair.widths, hair.offsets, None)
        shades[k] = model.shade(Segments(hair.flat_points, np.array([0, 2]), hair.offsets, hair.bundle_id, cam,
                                         context=ctx))
    assert (shades[12][0] < 0.5 * shades[12][1]).all()  # buried: most of the sky is behind hair
    np.testing.assert_allclose(shades[0][0], shades[0][1], rtol=1e-3)
    for bad in (-1, 2.5, True, 300):
        with pytest.raises(ValidationError) as info:
            PhysicalShading(environment_directions=bad)
        assert info.value.attribute == "environment_directions"


def _at(table, theta, sin_t):
    """``table[0, :, c]`` (nodes ``theta``) at asin(sin_t), linear, channel by channel: (..., 3)."""
    return np.stack([np.interp(np.arcsin(np.clip(sin_t, -1, 1)), theta, table[0, :, c]) for c in range(3)], -1)


def _lobe(t, w, v):
    """1 + cos phi, phi the azimuth between the unit directions w (..., 3) and v (S, 3) about the unit
    tangents t (S, 3), w broadcasting as (S, K, 3) or (K, 3)."""
    wp = w - (w * t[:, None]).sum(-1, keepdims=True) * t[:, None]
    vp = v - (v * t).sum(-1, keepdims=True) * t
    return 1 + (wp * vp[:, None]).sum(-1) / np.linalg.norm(wp, axis=-1) / np.linalg.norm(vp, axis=-1)[:, None]


def test_the_sky_term_is_its_formula():
    """The environment kernel against a NumPy oracle of its formula: inside a grid of constant optical
    depth tau, sum_k w (D r_k + d_f (T_k - D) r_k + d_b (D + d_f (T_k - D)) (1 - D) A_b(theta_k) (1 + cos phi_k) / 4 pi),
    D = exp(-tau), T_k = exp(-tau (1 - a_f(theta_k))) (Zinke et al. 2008's dual scattering per direction;
    the back-scattering weighed by the hair behind, here the same tau)."""
    from fhm.render.hair import _kernels as HK
    from fhm.render.shadow import sphere_directions

    rng = np.random.default_rng(3)
    k, tau = 10, 1.7
    dirs = sphere_directions(k)
    opposite = np.argmin(dirs @ dirs.T, axis=1)
    pts = rng.uniform(0.3, 0.7, (8, 3)).astype(np.float32)  # four segments inside the unit box
    seg_a = np.array([0, 2, 4, 6])
    grid = np.full((k, 12, 12, 12), tau)
    lo, inv_cell = np.full(3, -0.1), 10.0
    resp = rng.uniform(0, 0.2, (4, k, 3)).astype(np.float32)
    theta = np.linspace(-np.pi / 2, np.pi / 2, 9)
    forward = np.stack([0.5 + 0.2 * np.cos(theta)[:, None] * np.array([1.0, 0.8, 0.6])])
    back = forward * 0.1
    eye = np.array([0.5, 0.5, 5.0])
    out = np.empty((4, 3))
    HK.environment_guides(pts, seg_a, eye, resp, dirs, opposite, 4 * np.pi / k, grid, lo, inv_cell, False,
                          np.zeros(3), np.ones(3), 1e-3, np.zeros(4, np.int32), forward, back, 1.0, 0.7, 0.6,
                          np.zeros(3), 0.0, np.zeros((0, 3)), np.zeros(0), out)
    t = pts[seg_a + 1] - pts[seg_a]
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    v = eye - 0.5 * (pts[seg_a] + pts[seg_a + 1])
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    a_f, a_b = _at(forward, theta, t @ dirs.T), _at(back, theta, t @ dirs.T)  # (4, k, 3)
    direct = np.exp(-tau)
    tf = np.exp(-tau * (1 - a_f))
    local = 0.6 * (direct + 0.7 * (tf - direct)) * (1 - direct) * a_b * _lobe(t, dirs, v)[..., None] / (4 * np.pi)
    oracle = (4 * np.pi / k) * (direct * resp + 0.7 * (tf - direct) * resp + local)
    np.testing.assert_allclose(out, oracle.sum(1), rtol=1e-6)


def test_the_hair_sees_the_lit_skin_where_the_head_hides_the_sky():
    """Where the ellipsoid head hides a sky direction, the hair sees the skin there instead, a Lambert
    reflector under the lights and the environment (as the head image shades it): with no hair
    around, the sky kernel gains, per direction, its solid angle times the part the head hides, the
    skin's radiance at the ray's hit (per unit sky radiance: reflectance over the sky's radiance) and
    the fibre's response."""
    from fhm.render.hair import _kernels as HK
    from fhm.render.shadow import sphere_directions

    rng = np.random.default_rng(5)
    k = 24
    dirs = sphere_directions(k)
    opposite = np.argmin(dirs @ dirs.T, axis=1)
    center, radii = np.array([0.0, 0.0, 0.0]), np.array([0.1, 0.12, 0.09])
    pts = np.array([[0.0, 0.01, 0.1], [0.0, -0.01, 0.1], [0.11, 0.0, 0.01], [0.11, 0.02, 0.0]], np.float32)
    seg_a = np.array([0, 2])
    grid = np.zeros((k, 4, 4, 4))  # no hair
    resp = rng.uniform(0.05, 0.2, (2, k, 3)).astype(np.float32)
    forward = np.full((1, 9, 3), 0.5)
    back = forward * 0.1
    eye = np.array([0.0, 0.0, 2.0])
    lights, power = np.array([[0.0, 0.6, 0.8]]), np.array([3.0])
    skin, ambient = np.array([4.0, 3.0, 2.0]), 0.2
    band = 1e-6
    out = {}
    for name, reflect in (("sky", np.zeros(3)), ("skin", skin)):
        out[name] = np.empty((2, 3))
        HK.environment_guides(pts, seg_a, eye, resp, dirs, opposite, 4 * np.pi / k, grid, np.full(3, -0.2), 10.0,
                              True, center, radii, band, np.zeros(2, np.int32), forward, back, 1.0, 0.7, 0.6,
                              reflect, ambient, lights, power, out[name])
    mid = 0.5 * (pts[seg_a] + pts[seg_a + 1]).astype(np.float64)
    oracle = np.zeros((2, 3))
    for s in range(2):
        for j, d in enumerate(dirs):
            o, u = (mid[s] - center) / radii, d / radii  # the unit sphere's frame
            b, c = o @ u / (u @ u), (o @ o - 1) / (u @ u)
            if b * b - c <= 0 or -b - np.sqrt(b * b - c) <= 0:
                continue  # the ray misses the head
            h = o - (b + np.sqrt(b * b - c)) * u
            n = h / radii
            n /= np.linalg.norm(n)
            radiance = ambient + power[0] * max(n @ lights[0], 0.0) / np.pi
            oracle[s] += 4 * np.pi / k * skin * radiance * resp[s, j]
    assert (oracle > 0).all()  # both fibres see the head
    np.testing.assert_allclose(out["skin"] - out["sky"], oracle, rtol=1e-6)


def test_the_lights_dual_scattering_is_its_formula(small):
    """The light's kernels (light_rows, light_dual) against a NumPy oracle of Zinke et al. 2008's dual
    scattering: E v (D r + m (d_f (T - D) r_G + d_b T (1 - exp(-tau_b)) A_b (1 + cos phi) / 4 pi)), tau
    the deep opacity map's optical depth at the segment (its own look-up, ``optical_depth``), tau_b
    that of the hair behind it, v the head's ray test; and a lone fibre (no hair around it) is lit by
    its response alone: no hair scatters light forward to it or back."""
    from fhm.render.hair import _kernels as HK
    from fhm.render.shadow import DeepOpacityMap, head_visibility, stack_packed

    hair = fhm.generate.expand(small)
    light = np.array([-0.2, 0.55, 0.85]) / np.linalg.norm([-0.2, 0.55, 0.85])
    dom = DeepOpacityMap(hair.flat_points, hair.widths, hair.offsets, light, size=64, head=small.head)
    rng = np.random.default_rng(5)
    hairs = rng.choice(hair.n_strands, 40, replace=False)
    seg_a = hair.offsets[hairs] + rng.integers(0, np.diff(hair.offsets)[hairs] - 1)  # a segment of each
    pts = hair.flat_points
    n = len(seg_a)
    eye = np.array([0.0, 0.1, 1.0])
    theta = np.linspace(-np.pi / 2, np.pi / 2, 9)
    forward = np.stack([0.5 + 0.2 * np.cos(theta)[:, None] * np.array([1.0, 0.8, 0.6])])
    back = forward * 0.1
    resp = rng.uniform(0, 0.2, (n, 1, 3)).astype(np.float32)
    spread = rng.uniform(0, 0.1, (n, 1, 3)).astype(np.float32)
    coef = np.empty((n, 1, 3, 3), np.float32)
    af = np.empty((n, 1, 3), np.float32)
    HK.light_rows(pts, seg_a, eye, light[None], np.zeros(n, np.int32), forward, back, resp, spread, 1.0, 0.7, 0.6,
                  coef, af)
    out = np.empty((n, 3), np.float32)
    c, r = small.head.ellipsoid_center.astype(np.float64), small.head.ellipsoid_radii.astype(np.float64)
    band = 2 * dom.texel / r.min()
    no_cull = (False, eye, np.zeros(3), np.ones(3), 1.0, np.zeros((0, 3)), np.zeros(3), 0.7)  # nor sky rows to add
    HK.light_dual(pts, seg_a, coef, af, np.arange(n, dtype=np.int32), light[None], np.array([3.0]),
                  *stack_packed([dom]), True, c, r, np.array([band]), *no_cull, out)
    mid = 0.5 * (pts[seg_a] + pts[seg_a + 1])
    t = pts[seg_a + 1] - pts[seg_a]
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    v = eye - mid
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    tau = dom.optical_depth(mid).astype(np.float64)
    behind = np.maximum(dom.optical_depth(mid - 10.0 * light) - tau, 0.0)  # far behind: the texels' totals
    vis = head_visibility(mid, light, small.head, soft=2 * dom.texel).astype(np.float64)
    a_f, a_b = _at(forward, theta, t @ light), _at(back, theta, t @ light)
    d, tf = np.exp(-tau)[:, None], np.exp(-tau[:, None] * (1 - a_f))
    lobe = _lobe(t, light[None], v)[:, 0, None]
    oracle = 3.0 * vis[:, None] * (d * resp[:, 0] + 0.7 * (tf - d) * spread[:, 0]
                                   + 0.6 * (d + 0.7 * (tf - d)) * (1 - np.exp(-behind))[:, None] * a_b * lobe
                                   / (4 * np.pi))
    assert (tau > 0.1).sum() > 5 and (vis < 1).any()  # some segments in shadow, of hair and of the head
    np.testing.assert_allclose(out, oracle, rtol=2e-5, atol=1e-7)
    # culled: the segments whose two ends the head hides from the eye get 0, the others are as they were
    # (the sky's rows added); the hidden ones are those the compositors' projection hides
    from fhm.render import _kernels as K

    cam = fhm.camera.Camera(eye=(0.0, 0.2, -1.0), target=c, width=32, height=32)  # from behind the head
    _, o, inv_r, cc = K.occluder_frame(cam.basis, c, r * (1 - 1e-5))
    sky_rows = rng.uniform(0, 1, (n, 3))
    culled = np.empty_like(out)
    HK.light_dual(pts, seg_a, coef, af, np.arange(n, dtype=np.int32), light[None], np.array([3.0]),
                  *stack_packed([dom]), True, c, r, np.array([band]), True, cam.basis[0].astype(np.float64), o, inv_r,
                  float(cc), sky_rows, np.array([0.1, 0.2, 0.3]), 0.7, culled)
    proj, hidden = np.empty((len(pts), K.PROJ_FIELDS), np.float32), np.empty(len(pts), np.uint8)
    K.project_points(pts, hair.widths, cam.basis, cam.focal_px, cam.cx, cam.cy, True,
                     *K.occluder_frame(cam.basis, c, r), proj, hidden)
    gone = (hidden[seg_a] == 1) & (hidden[seg_a + 1] == 1)
    assert 0 < gone.sum() < n
    assert (culled[gone] == 0).all()
    np.testing.assert_allclose(culled[~gone], (out + [0.1, 0.2, 0.3] * sky_rows)[~gone], rtol=1e-6)
    lone = fhm.Strands(np.array([[[0, 0, 0], [0, -0.01, 0]]], np.float32))
    other = fhm.Strands(np.array([[[0.5, 0, 0], [0.5, -0.01, 0]]], np.float32))  # a hair half a metre away
    alone = DeepOpacityMap(other.flat_points, other.widths, other.offsets, light, size=16)
    HK.light_rows(lone.flat_points, np.array([0]), eye, light[None], np.zeros(1, np.int32), forward, back,
                  resp[:1], spread[:1], 1.0, 0.7, 0.6, coef[:1], af[:1])
    HK.light_dual(lone.flat_points, np.array([0]), coef[:1], af[:1], np.zeros(1, np.int32), light[None],
                  np.array([1.0]), *stack_packed([alone]), False, c, r, np.array([band]), *no_cull, out[:1])
    np.testing.assert_allclose(out[0], resp[0, 0], rtol=1e-6)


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
        assert f"It takes {ratio:.2f}x the paper shading's time" in text
        verdict = "within" if ratio <= doc["target_time_ratio"] else "above"  # the time target's verdict, per subject
        own = text.split(f"{subject[0].upper()}{subject[1:]}: against")[1].split("\n\n")[0]  # its own paragraph
        assert own.endswith(f"), {verdict} the target of at most 3x.")
    assert text.count("within the target of 0.15") == 2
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


def test_the_forward_scattered_response_keeps_the_fibres_energy_and_spreads_it():
    """The fibre's response to forward-scattered light (Zinke et al.'s f_s^G, shading._forward_tables):
    integrated over the incident directions it is the fibre's albedo at every view (the spread moves
    light, it does not add or remove it), it is smoother in azimuth than the response itself, and at
    each azimuth it is the mean of the response over the half circle about it (brute force, before
    the longitudinal spread: with that spread set to nothing)."""
    from fhm.render import shading as S

    c, params = ((0.5, 0.8, 1.5),), (0.3, 0.3, 2.0, 1.55, 8)
    t = S._fiber_table(c[0], *params)
    g = S._forward_tables(c, *params)[0].astype(np.float64)
    w_theta, w_phi, phi = S._table_weights()
    own = np.einsum("i,iopc,p->oc", w_theta, t, w_phi)
    np.testing.assert_allclose(np.einsum("i,iopc,p->oc", w_theta, g, w_phi), own, rtol=1e-5)
    assert np.ptp(g, axis=2).mean() < 0.5 * np.ptp(t, axis=2).mean()
    old = S.FORWARD_SPREAD
    try:
        S.FORWARD_SPREAD = 1e-9
        S._forward_tables.cache_clear()
        flat = S._forward_tables(c, *params)[0].astype(np.float64)
    finally:
        S.FORWARD_SPREAD = old
        S._forward_tables.cache_clear()
    fine = np.linspace(-np.pi, np.pi, 4001)
    i, o, ch = 30, 20, 0
    for p in (0, 24, 48, 72, 96):
        window = np.abs(np.angle(np.exp(1j * (fine - phi[p])))) <= np.pi / 2
        brute = np.interp(np.abs(fine[window]), phi, t[i, o, :, ch]).mean()
        assert flat[i, o, p, ch] == pytest.approx(brute, rel=0.02), p


def _split_tips_oracle(values, counts, pieces):
    """Each hair's rows with ``pieces - 1`` rows a + (b - a) j / pieces inserted between its last two, a and b."""
    out, start = [], 0
    f = (np.arange(1, pieces, dtype=np.float32) / np.float32(pieces)).reshape(-1, *([1] * (values.ndim - 1)))
    for c in counts:
        h = values[start:start + c]
        start += c
        out.append(np.concatenate([h[:-1], h[-2] + (h[-1] - h[-2]) * f, h[-1:]]))
    return np.concatenate(out)


def test_tip_pieces_cut_every_hairs_last_segment_into_equal_segments():
    rng = np.random.default_rng(3)
    counts = np.array([2, 5, 3, 7])
    pts = rng.normal(size=(counts.sum(), 3)).astype(np.float32)
    widths = rng.uniform(1e-5, 1e-4, counts.sum()).astype(np.float32)
    hairs = fhm.Strands(pts, counts, widths=widths, bundle_id=np.array([0, 0, 1, -1]),
                        is_guide=np.array([True, False, True, False]))
    for k in (1, 2, 4):
        cut = pipeline.split_tips(hairs, k)
        np.testing.assert_array_equal(cut.flat_points, _split_tips_oracle(pts, counts, k))
        np.testing.assert_array_equal(cut.widths, _split_tips_oracle(widths, counts, k))
        np.testing.assert_array_equal(cut.counts, counts + k - 1)
        np.testing.assert_array_equal(cut.offsets, np.concatenate([[0], np.cumsum(counts + k - 1)]))
        np.testing.assert_array_equal(cut.bundle_id, hairs.bundle_id)
        np.testing.assert_array_equal(cut.is_guide, hairs.is_guide)


def test_tip_pieces_draw_the_hair_with_its_last_segment_cut(small):
    hairs = fhm.generate.expand(small, "object")
    cut = pipeline.split_tips(hairs, 4)
    cut = fhm.Strands(cut.flat_points.copy(), cut.counts.copy(), widths=cut.widths.copy(), bundle_id=hairs.bundle_id,
                      is_guide=hairs.is_guide, head=hairs.head)
    cam = fhm.camera.auto(small, 48, 48)
    a = fhm.render.render(hairs, camera=cam, shading=PhysicalShading(tip_pieces=4))
    b = fhm.render.render(cut, camera=cam, shading=PhysicalShading(tip_pieces=1))
    np.testing.assert_array_equal(a, b)
    c = fhm.render.render(hairs, camera=cam, shading=PhysicalShading(tip_pieces=1))
    assert not np.array_equal(a, c)
    from fhm.errors import ValidationError

    for bad in (0, 65, 2.0, True):
        with pytest.raises(ValidationError) as info:
            PhysicalShading(tip_pieces=bad)
        assert info.value.attribute == "tip_pieces"
