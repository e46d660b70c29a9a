"""The renderer: shading and coverage against NumPy oracles, literal canvases, invariants, AA quality."""

import numpy as np
import pytest

import fhm
from fhm.render import Camera, Shading, render, write_image
from fhm.render import _kernels as K
from fhm.render.image import read_image
from fhm.render.pipeline import guide_segment_source, project_segments, raster, segment_starts, shade_values

import naive
from naive import composite, coverage, shade, supersampled


def _seg(x0, y0, x1, y1, w, z=1.0):
    return [x0, y0, x1, y1, z, z, w]


# -- shading -----------------------------------------------------------------------------------
def test_shading_matches_the_oracle_on_random_segments():
    rng = np.random.default_rng(0)
    n = 500
    pts = rng.normal(size=(2 * n, 3)).astype(np.float32)
    seg_a = np.arange(0, 2 * n, 2)
    eye = np.array([0.3, 0.5, 6.0])
    light = np.array([-0.3, 0.8, 0.5])
    light = light / np.linalg.norm(light)
    params = dict(ambient=0.7, specular=0.6, gloss=37.0, hair_rgb=np.array([0.1, 0.06, 0.04]),
                  highlight_rgb=np.array([1.0, 0.9, 0.8]))
    d = np.empty(n, np.float32)
    K.shade_segments(pts, seg_a, eye, light, params["gloss"], d)
    out = params["ambient"] * params["hair_rgb"] + params["specular"] * d[:, None] * params["highlight_rgb"]
    expected = shade(pts[seg_a], pts[seg_a + 1], eye, light, **params)
    np.testing.assert_allclose(out, expected, rtol=2e-4, atol=2e-5)
    assert out[:, 0].max() > params["ambient"] * 0.1 + 0.3  # some segments do catch the highlight


def test_highlight_peaks_where_the_tangent_is_perpendicular_to_the_half_vector():
    eye = np.array([0.0, 0.0, 10.0])
    light = np.array([0.0, 0.0, 1.0])  # h = +z
    pts = np.array([[-0.5, 0, 0], [0.5, 0, 0], [0, 0, -0.5], [0, 0, 0.5]], np.float32)  # t = x (perp.), z (parallel)
    out = np.empty(2, np.float32)
    K.shade_segments(pts, np.array([0, 2]), eye, light, 50.0, out)
    np.testing.assert_allclose(out[0], 1.0, atol=1e-3)  # D = cos^n(0) = 1
    np.testing.assert_allclose(out[1], 0.0, atol=1e-6)  # D = 0: tangent along h, no glint


# -- coverage ----------------------------------------------------------------------------------
def test_literal_5x5_horizontal_segment():
    img = raster([_seg(0.5, 2.5, 4.5, 2.5, 0.5)], [[1, 1, 1]], 5, 5)
    expected = np.zeros((5, 5))
    expected[2] = [0.25, 0.5, 0.5, 0.5, 0.25]
    np.testing.assert_allclose(img[..., 3], expected, atol=1e-6)
    np.testing.assert_allclose(img[..., 0], expected, atol=1e-6)  # white, premultiplied


def test_literal_5x5_diagonal_and_aliased():
    img = raster([_seg(0.5, 0.5, 4.5, 4.5, 0.5)], [[1, 0, 0]], 5, 5)
    d = 0.5 * np.sqrt(2)
    np.testing.assert_allclose(img[..., 3], np.diag([d / 2, d, d, d, d / 2]), atol=1e-6)
    alias = raster([_seg(0.5, 2.5, 4.5, 2.5, 0.5)], [[0, 1, 0]], 5, 5, aa=False)
    expected = np.zeros((5, 5))
    expected[2] = 1.0
    np.testing.assert_array_equal(alias[..., 3], expected)
    np.testing.assert_array_equal(alias[..., 1], expected)


def test_wide_segment_is_split_into_strips():
    img = raster([_seg(2.5, 0.2, 2.5, 4.8, 3.0)], [[1, 1, 1]], 5, 5)
    expected = np.zeros((5, 5))
    expected[:, 1:4] = [[0.8] * 3, [1] * 3, [1] * 3, [1] * 3, [0.8] * 3]
    np.testing.assert_allclose(img[..., 3], expected, atol=1e-6)


def test_coverage_matches_the_oracle_on_random_segments():
    rng = np.random.default_rng(1)
    for _ in range(60):
        x0, y0, x1, y1 = rng.uniform(-3, 43, 4)
        w = rng.uniform(0.01, 1.0)
        img = raster([_seg(x0, y0, x1, y1, w)], [[1, 1, 1]], 40, 40)
        np.testing.assert_allclose(img[..., 3], coverage(x0, y0, x1, y1, w, 40, 40), atol=3e-5)  # float32


@pytest.mark.parametrize("angle", np.linspace(0, np.pi, 13))
def test_coverage_integrates_to_length_times_width(angle):
    rng = np.random.default_rng(int(angle * 1000))
    for _ in range(10):
        length, w = rng.uniform(0.3, 20), rng.uniform(0.02, 0.7)  # w < 1/sqrt(2): no pixel saturates
        cx, cy = 32 + rng.uniform(0, 1), 32 + rng.uniform(0, 1)  # any sub-pixel offset
        dx, dy = 0.5 * length * np.cos(angle), 0.5 * length * np.sin(angle)
        img = raster([_seg(cx - dx, cy - dy, cx + dx, cy + dy, w)], [[1, 1, 1]], 70, 70)
        assert img[..., 3].sum() == pytest.approx(length * w, rel=0.01)


def test_overlapping_segments_composite_like_the_depth_sorted_oracle():
    rng = np.random.default_rng(2)
    segs = []
    for _ in range(40):
        x0, y0, x1, y1 = rng.uniform(0, 20, 4)
        z = rng.uniform(1, 2)
        segs.append([x0, y0, x1, y1, z, z + rng.uniform(-0.01, 0.01), rng.uniform(0.2, 0.9)])
    colors = rng.uniform(0, 1, (40, 3))
    img = raster(segs, colors, 20, 20)
    np.testing.assert_allclose(img, composite(segs, colors, 20, 20), atol=2e-3)


def test_dense_layers_skipped_behind_opaque_pixels_still_match_the_oracle():
    """Enough coverage that pixels turn opaque and whole segments are skipped behind them."""
    rng = np.random.default_rng(7)
    segs = []
    depths = 1 + rng.permutation(600) / 600  # distinct beyond the sort's depth resolution
    for z in depths:
        x0, y0 = rng.uniform(0, 12, 2)
        angle = rng.uniform(0, np.pi)
        length = rng.uniform(2, 8)
        segs.append([x0, y0, x0 + length * np.cos(angle), y0 + length * np.sin(angle), z, z, rng.uniform(0.5, 0.95)])
    colors = rng.uniform(0, 1, (600, 3))
    background = np.zeros((12, 12, 4), np.float32)
    background[..., 1] = background[..., 3] = 1.0  # opaque green: any leak through an "opaque" pixel shows
    img = raster(segs, colors, 12, 12, background=background)
    expected = composite(segs, colors, 12, 12, background=background)
    np.testing.assert_allclose(img, expected, atol=1e-3)


@pytest.mark.parametrize("opaque_rows", [(0, 23, 41, 64), (22, 42)], ids=["ends", "middle"])
def test_long_segments_partly_behind_opaque_bands_show_in_the_open_rows(opaque_rows):
    """Long vertical segments behind bands of opaque rows: a walk is trimmed to the rows of its box
    that are not all opaque ("ends": their two ends are opaque, the middle open), never past an open
    row ("middle": the opaque band lies between two open ends, which must both still be drawn)."""
    rng = np.random.default_rng(11)
    size = 64  # one tile
    segs, colors = [], []
    bands = list(zip(opaque_rows[::2], opaque_rows[1::2]))
    rows = [y for lo, hi in bands for y in range(lo, hi) for _ in range(12)]
    depths = 1 + rng.permutation(len(rows)) / len(rows)  # distinct beyond the sort's depth resolution
    for y, z in zip(rows, depths):  # front layers: 12 strips of width 0.9 per row, T 0.1^12 (opaque) in the band
        segs.append(_seg(-1.0, y + rng.uniform(0.3, 0.7), size + 1.0, y + rng.uniform(0.3, 0.7), 0.9, z=z))
        colors.append(rng.uniform(0, 0.3, 3))
    for k in range(40):  # behind them, long almost vertical segments over the whole tile
        x = 2.0 + 1.5 * k + rng.uniform(0, 0.4)
        segs.append([x, 0.2, x + rng.uniform(-0.6, 0.6), size - 0.2, 2.5, 2.5 + rng.uniform(0, 0.1), 0.6])
        colors.append([1.0, 0.0, 1.0])
    colors = np.array(colors)
    background = np.zeros((size, size, 4), np.float32)
    background[..., 1] = background[..., 3] = 1.0  # opaque green: any leak through an "opaque" pixel shows
    img = raster(segs, colors, size, size, background=background)
    expected = composite(segs, colors, size, size, background=background)
    np.testing.assert_allclose(img, expected, atol=1e-3)
    shut = np.zeros(size, bool)
    for lo, hi in bands:
        shut[lo:hi] = True
    front = raster(segs[:len(rows)], colors[:len(rows)], size, size, background=background)
    change = np.abs(img - front).max(axis=-1)  # what the back segments add
    assert (change[~shut] > 0.1).sum(axis=1).min() >= 30  # they show in every open row (40, some sharing a pixel)
    assert change[shut].max() < 1e-3  # and not through the bands


@pytest.mark.parametrize("sloped", [False, True])
def test_dense_aliased_layers_skipped_behind_drawn_pixels_still_match_the_zbuffer_oracle(sloped):
    """Aliased lines near to far (by mean depth): once a box is drawn at depths nearer than a segment's
    nearest end, the segment is skipped (most are here: 900 lines over 16 x 16 pixels); the image must
    stay the z-buffer's. ``sloped``: a layer of constant-depth lines first covers the tile, then long
    lines whose mean depth is behind that layer pass in front of it at their near ends: they must still
    show there (a test of the boxes' drawn pixels alone, without their depths, would drop them)."""
    rng = np.random.default_rng(5)
    segs = []
    for k, z in enumerate(1.5 + 0.4 * rng.permutation(900) / 900):
        x0, y0 = rng.uniform(-1, 17, 2)
        angle, length = rng.uniform(0, 2 * np.pi), rng.uniform(1, 12)
        z0, z1 = z, z
        if sloped and k % 20 == 0:  # near end in front of the layer, mean depth (1.95) behind all of it
            z0, z1, length = 1.0, 2.9, rng.uniform(10, 16)
        segs.append([x0, y0, x0 + length * np.cos(angle), y0 + length * np.sin(angle), z0, z1,
                     rng.uniform(0.1, 1.5)])
    colors = rng.uniform(0, 1, (900, 3))
    background = np.zeros((16, 16, 4), np.float32)
    background[..., 1] = background[..., 3] = 1.0
    img = raster(segs, colors, 16, 16, background=background, aa=False)
    expected, decided = naive.zbuffered(segs, colors, 16, 16, background=background)
    assert (expected[..., 1] < 1).mean() > 0.9 and decided.mean() > (0.5 if sloped else 0.9)  # drawn and decided
    np.testing.assert_allclose(img[decided], expected[decided], atol=1e-6)
    if sloped:  # sloped lines win pixels that the constant layer, sorted before them, had drawn
        near = np.abs(img[decided][:, None, :3] - colors[None, ::20]).max(axis=-1).min(axis=-1) < 1e-5
        assert near.sum() > 20


def test_depths_that_are_not_finite_neither_crash_the_depth_sort_nor_show():
    """Segments whose depth is inf or NaN (raster's own input) are composited without indexing past the
    depth sort's counts, and finite ones beside them still show; points whose depth overflows float32 (a
    corrupt file's 1e38 coordinates, framed by the automatic camera: the fuzz's crash) are not drawn."""
    segs = [_seg(1.0, 4.5, 15.0, 4.5, 0.8, z=z) for z in (np.inf, np.inf, np.nan, 2.0)]
    colors = np.eye(3)[[0, 0, 1, 2]]
    for aa in (True, False):
        only_inf = raster(segs[:2], colors[:2], 16, 16, aa=aa)
        assert np.isfinite(only_inf).all()
        img = raster(segs, colors, 16, 16, aa=aa)
        assert np.isfinite(img).all() and img[4, 8, 2] > 0.5  # the finite segment shows
    big = np.finfo(np.float32).max  # beyond the paper camera (looking down -z and a little -y): depth 4e38
    far = fhm.Strands(np.array([[0.0, -big, -big], [0.01, -big, -big]], np.float32), [2])
    proj = np.empty((2, K.PROJ_FIELDS), np.float32)
    hidden = np.empty(2, np.uint8)
    cam = Camera.paper(16, 16)
    K.project_points(far.flat_points, far.widths, cam.basis, cam.focal_px, cam.cx, cam.cy, False, np.inf,
                     np.zeros(3), np.ones(3), 0.0, proj, hidden)
    assert np.isnan(proj[:, :2]).all() and (proj[:, 3] == 0).all()


def test_hair_behind_an_occluder_is_hidden():
    head_depth = np.full((5, 5), np.inf, np.float32)
    head_depth[:, :3] = 1.5  # an opaque occluder over the left three columns at depth 1.5
    front = raster([_seg(0.5, 2.5, 4.5, 2.5, 0.5, z=1.0)], [[1, 1, 1]], 5, 5, head_depth=head_depth)
    behind = raster([_seg(0.5, 2.5, 4.5, 2.5, 0.5, z=2.0)], [[1, 1, 1]], 5, 5, head_depth=head_depth)
    np.testing.assert_allclose(front[2, :, 3], [0.25, 0.5, 0.5, 0.5, 0.25], atol=1e-6)
    np.testing.assert_allclose(behind[2, :, 3], [0, 0, 0, 0.5, 0.25], atol=1e-6)


# -- whole renders -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def paper():
    return fhm.generate.paper(seed=0)


def test_render_shapes_dtype_and_opaque_background(paper):
    img = render(paper, width=96, height=80, guides_only=True)
    assert img.shape == (80, 96, 4) and img.dtype == np.float32
    assert np.isfinite(img).all() and (img[..., 3] == 1.0).all()
    bg = np.asarray(Shading().background, np.float32)
    np.testing.assert_allclose(img[0, 0, :3], bg, atol=1e-6)  # a corner shows the background


def test_hair_behind_the_head_is_invisible(paper):
    """Hairs right behind the head (inside its silhouette) leave the head's pixels untouched; in front they show."""
    rng = np.random.default_rng(4)
    n = 300
    top = np.stack([rng.uniform(-0.04, 0.04, n), rng.uniform(0.0, 0.05, n), np.zeros(n)], axis=1)
    hairs = top[:, None, :] + np.linspace(0, 1, 10)[None, :, None] * np.array([0.0, -0.08, 0.0])
    cam, shading = Camera.paper(), Shading(background=None)
    kw = dict(camera=cam, width=128, height=128, shading=shading)
    head = paper.head
    behind = fhm.Strands(hairs + np.array([0, 0, -0.2]), widths=1e-3, head=head)
    in_front = fhm.Strands(hairs + np.array([0, 0, 0.2]), widths=1e-3, head=head)
    head_only = render(fhm.Strands(hairs + np.array([0, 10.0, 0]), widths=1e-3, head=head), **kw)
    hair_only = render(fhm.Strands(hairs + np.array([0, 0, -0.2]), widths=1e-3), **kw)
    img_behind, img_front = render(behind, **kw), render(in_front, **kw)
    assert (hair_only[..., 3] > 0.05).sum() > 300  # the hairs do cover pixels...
    covered = head_only[..., 3] == 1.0
    assert covered[hair_only[..., 3] > 0].mean() > 0.99  # ...that the head covers fully
    np.testing.assert_allclose(img_behind, head_only, atol=1e-6)  # ...and behind it they are hidden
    assert np.abs(img_front - head_only).max() > 0.1  # in front they show


def test_shuffling_strand_order_changes_little(paper):
    strands = fhm.generate.expand(paper, space="object", bundles=np.arange(0, 1722, 7))
    perm = np.random.default_rng(3).permutation(strands.n_strands)
    pts = strands.points[perm]
    shuffled = fhm.Strands(pts, bundle_id=strands.bundle_id[perm], is_guide=strands.is_guide[perm],
                           widths=strands.widths[0], head=strands.head)
    a = render(strands, width=128, height=128, space="object")
    b = render(shuffled, width=128, height=128, space="object")
    assert np.abs(a - b).max() < 0.02
    assert np.sqrt(np.mean((a - b) ** 2)) < 1e-3


def test_branches_take_their_guides_shading():
    g = fhm.generate.fig1("f")
    s = fhm.generate.expand(g, space="object")
    src = guide_segment_source(s)
    seg_per_hair = g.points_per_guide - 1
    np.testing.assert_array_equal(src, np.tile(np.arange(seg_per_hair), s.n_strands))
    imported = fhm.Strands(s.points)  # no bundles: every hair shades itself
    np.testing.assert_array_equal(guide_segment_source(imported), np.arange(len(segment_starts(s.counts))))


def test_guide_source_matches_the_oracle_on_random_strands():
    rng = np.random.default_rng(5)
    counts = rng.choice([3, 4, 5], 200)
    s = fhm.Strands(rng.normal(size=(int(counts.sum()), 3)), counts, bundle_id=rng.integers(-1, 30, 200),
                    is_guide=rng.random(200) < 0.2)
    np.testing.assert_array_equal(guide_segment_source(s), naive.guide_segment_source(s))
    shaded, index = K.guide_colors(s.counts, s.offsets, s.bundle_id, s.is_guide)
    seg_a = segment_starts(s.counts)
    seg_of_point = np.full(s.n_points, -1)
    seg_of_point[seg_a] = np.arange(len(seg_a))
    # each segment's row holds the first point of the segment whose shading it takes
    np.testing.assert_array_equal(seg_of_point[shaded[index[seg_a]]], naive.guide_segment_source(s))
    assert len(np.unique(shaded)) == len(shaded)


def test_own_colors_give_every_segment_its_own_row():
    rng = np.random.default_rng(6)
    counts = rng.integers(2, 9, 300)
    s = fhm.Strands(rng.normal(size=(int(counts.sum()), 3)), counts)
    shaded, index = K.own_colors(s.counts, s.offsets)
    seg_a = segment_starts(s.counts)  # the oracle: every point but each hair's last, in order
    np.testing.assert_array_equal(shaded, seg_a)
    np.testing.assert_array_equal(index[seg_a], np.arange(len(seg_a)))  # segment k takes row k
    assert index.dtype == np.int32 and index.min() >= 0 and index.max() == len(seg_a) - 1


@pytest.mark.parametrize("channels", [2, 3])
@pytest.mark.parametrize("aa", [True, False])
def test_channels_as_planes_or_as_a_table_give_the_same_image(channels, aa):
    """The exact compositor is given C channels as a tuple of C planes (compiled for C: every
    per-channel loop written out); the (V, C) table of the same values, with C known only at run
    time, must give the same image bit for bit, on dense random layers over a head."""
    from fhm.render import pipeline

    rng = np.random.default_rng(11 + channels)
    n, size = 900, 40
    proj = np.empty((2 * n, K.PROJ_FIELDS), np.float32)
    x0, y0 = rng.uniform(-2, size + 2, (2, n))
    angle, length = rng.uniform(0, np.pi, n), rng.uniform(1, 30, n)
    z = rng.uniform(1, 2, n)
    proj[0::2, 0], proj[0::2, 1], proj[0::2, 2], proj[0::2, 3] = x0, y0, z, rng.uniform(0.05, 1.6, n)
    proj[1::2, 0], proj[1::2, 1] = x0 + length * np.cos(angle), y0 + length * np.sin(angle)
    proj[1::2, 2], proj[1::2, 3] = z + rng.uniform(-0.05, 0.05, n), proj[0::2, 3]
    offsets = np.arange(0, 2 * n + 1, 2, dtype=np.int64)
    index = np.repeat(np.arange(n, dtype=np.int32), 2)
    start, records, rows = K.bin_segment_records(proj, np.zeros(2 * n, np.uint8), offsets, size, size, 3, index)
    values = rng.uniform(0, 1, (n, channels)).astype(np.float32)
    yy, xx = np.mgrid[:size, :size]
    head_depth = np.where((xx - 20) ** 2 + (yy - 20) ** 2 < 100, 1.5, np.inf).astype(np.float32)
    head_cover = np.isfinite(head_depth).astype(np.float32)
    background = rng.uniform(0, 1, (size, size, 4)).astype(np.float32)
    value_rgb = rng.uniform(0, 1, (channels, 3))
    threads = K.threads()
    most = int(np.diff(start).max())
    images = []
    for table in (values, tuple(values[:, k] for k in range(channels))):
        out = np.empty((size, size, 4), np.float32)
        K.raster_tiles(proj, index, table, start, np.zeros(0, np.int32), records, rows,
                       K.balanced_tile_order(start, threads), background, head_depth, head_cover, aa, np.zeros(3),
                       value_rgb, np.zeros((threads, most, 7 + channels), np.float32), out)
        images.append(out)
    assert (images[0][..., 3] > 0.99).mean() > 0.3  # dense: many pixels opaque, segments skipped behind them
    np.testing.assert_array_equal(images[0], images[1])
    if channels == 3:  # and pipeline._raster, which hands the kernel planes, gives that image too
        bins = start, np.zeros(0, np.int32), records, rows
        via = pipeline._raster(proj, bins, index, values, size, size, background, head_depth, aa, np.zeros(3),
                               value_rgb, head_cover)
        np.testing.assert_array_equal(via, images[0])


def test_render_is_deterministic(paper):
    a = render(paper, width=64, height=64, space="screen")
    b = render(paper, width=64, height=64, space="screen")
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("aa", [True, False])
def test_tile_lists_as_records_or_as_indices_give_the_same_image(paper, monkeypatch, aa):
    from fhm.render import pipeline

    cam = Camera.paper().with_size(96, 96)
    shadings = [None, "physical"] if aa else [None]
    records = [render(paper, camera=cam, space="object", shading=s, aa=aa) for s in shadings]
    monkeypatch.setattr(pipeline, "EXACT_RECORD_BYTES", 0)  # every list too big for records: indices
    indices = [render(paper, camera=cam, space="object", shading=s, aa=aa) for s in shadings]
    for a, b in zip(records, indices):
        assert (a[..., 3] > 0.5).mean() > 0.2  # the frame has hair and head in it
        np.testing.assert_array_equal(a, b)


def _rmse(a, b):
    return float(np.sqrt(np.mean((a[..., :3] - b[..., :3]) ** 2)))


@pytest.mark.slow
def test_area_antialiasing_beats_aliasing_against_a_supersampled_reference(paper):
    """Issue #4: AA RMSE against a 16x16 box-filtered reference <= 1/3 of the aliased image's."""
    cam = Camera.paper().with_size(128, 128)
    shading = Shading(background=None, shade_branches_by_guide=False)
    strands = fhm.render.pipeline.prepare_strands(paper, camera=cam, guides_only=True)
    strands = fhm.Strands(strands.points, bundle_id=strands.bundle_id, is_guide=strands.is_guide,
                          widths=strands.widths)  # hair only: the reference ray-casts no head
    seg = project_segments(strands, cam)
    d = shade_values(strands, cam, shading)
    base, highlight = shading.ambient * np.array(shading.hair_color), shading.specular * np.array(shading.highlight_color)
    reference = supersampled(seg, base + d[:, None] * highlight, 128, 128, samples=16)
    aa = render(strands, camera=cam, width=128, height=128, aa=True, shading=shading)
    aliased = render(strands, camera=cam, width=128, height=128, aa=False, shading=shading)
    e_aa, e_alias = _rmse(aa, reference), _rmse(aliased, reference)
    assert e_aa <= e_alias / 3, (e_aa, e_alias)


# -- images ------------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".png", ".exr", ".tif"])
def test_write_image_formats(tmp_path, suffix):
    img = np.zeros((6, 7, 4), np.float32)
    img[2, 3] = [0.25, 0.125, 0.0, 0.5]  # premultiplied: straight colour (0.5, 0.25, 0)
    img[0, 0] = [1, 1, 1, 1]
    path = write_image(img, tmp_path / f"x{suffix}")
    back = read_image(path)
    assert back.shape == (6, 7, 4)
    if suffix == ".exr":
        np.testing.assert_array_equal(back, img)
    else:
        np.testing.assert_allclose(back[0, 0], 1.0, atol=1e-3)
        assert back[2, 3, 3] == pytest.approx(0.5, abs=3e-3)
    assert [p.name for p in tmp_path.iterdir()] == [f"x{suffix}"]


def test_write_image_errors(tmp_path):
    with pytest.raises(fhm.FhmError, match="unsupported image type"):
        write_image(np.zeros((2, 2, 4)), tmp_path / "x.jpg2")
    with pytest.raises(fhm.FhmError, match="NaN"):
        write_image(np.full((2, 2, 4), np.nan), tmp_path / "x.png")
    with pytest.raises(fhm.FhmError, match="does not exist"):
        write_image(np.zeros((2, 2, 4)), tmp_path / "nope" / "x.png")


@pytest.mark.parametrize("view", ["paper", "three-quarter", "close"])
def test_head_is_ray_cast_only_where_it_can_show(paper, view):
    """The ray-cast window (the image of the head's bounding box) loses no head pixel."""
    from fhm.render import pipeline

    if view == "close":  # the eye inside the head's bounding box: the window is the whole image
        center = paper.head.ellipsoid_center
        cam = Camera(eye=center + np.array([0.0, 0.0, 0.05]), target=center, width=96, height=80)
    else:
        cam = (Camera.paper() if view == "paper" else Camera.named(view)).with_size(96, 80)
    head, shading = paper.head, Shading()
    bg, depth, cover = pipeline._background(head, cam, shading, 2)
    full_bg, full_depth, full_cover = np.empty_like(bg), np.full_like(depth, np.inf), np.zeros_like(depth)
    K.head_ellipsoid(cam.basis, cam.focal_px, cam.cx, cam.cy, head.ellipsoid_center.astype(float),
                     head.ellipsoid_radii.astype(float), pipeline._unit(shading.light),
                     np.asarray(shading.skin_color, float), shading.skin_ambient, shading.skin_diffuse, 2,
                     np.asarray(shading.background, float), True, np.array([0, 0, 96, 80]), full_bg, full_depth,
                     full_cover)
    np.testing.assert_array_equal(bg, full_bg)
    np.testing.assert_array_equal(depth, full_depth)
    np.testing.assert_array_equal(cover, full_cover)
    window = K.head_window(cam.basis, cam.focal_px, cam.cx, cam.cy, head.ellipsoid_center, head.ellipsoid_radii,
                           96, 80)
    if view == "close":
        np.testing.assert_array_equal(window, [0, 0, 96, 80])
    else:
        assert (window[2] - window[0]) * (window[3] - window[1]) < 96 * 80  # it does save work
        assert np.isfinite(full_depth).any()


def test_culling_hair_behind_the_head_does_not_change_the_image(paper):
    from fhm.render import pipeline

    cam = Camera.paper().with_size(160, 160)
    strands = fhm.generate.expand(paper, space="object", bundles=np.arange(0, 1722, 3))
    shading = Shading()
    background, head_depth, cover = pipeline._background(paper.head, cam, shading, 3)
    culled = pipeline._draw(strands, cam, shading, True, background, head_depth, occluder=paper.head, head_cover=cover)
    full = pipeline._draw(strands, cam, shading, True, background, head_depth, occluder=None, head_cover=cover)
    diff = np.abs(culled - full).max(axis=-1)
    # only pixels on the head's silhouette differ by more than the compositor's opacity threshold (there
    # hair behind the head keeps the part of the pixel the head leaves uncovered, while culling drops
    # the segments the exact ellipsoid hides wholly), and by little; elsewhere the two differ only in
    # the fragments on opaque pixels that each skips (its masks are scanned after other segments)
    assert (diff > K.OPAQUE).mean() < 0.02 and diff.max() < 0.1
    assert np.sqrt(np.mean((culled - full) ** 2)) < 1e-3


# -- fixed line width (the diagram style of Fig. 1) ----------------------------------------------
@pytest.mark.parametrize("width", [0.5, 1.2, 3.0])
@pytest.mark.parametrize("hair_width", [1e-5, 1e-3])
def test_a_line_width_draws_every_hair_that_many_pixels_wide_whatever_its_real_width(width, hair_width):
    """Two horizontal hairs at the same sub-pixel offset, one 4.5 times nearer, are drawn alike."""
    from fhm.render import DiagramShading

    cam = Camera.fig1(64, 64)
    xs = np.linspace(4.0, 60.0, 15)
    near = cam.unproject(np.stack([xs, np.full_like(xs, 20.3)], axis=1), np.full(15, 0.2))
    far = cam.unproject(np.stack([xs, np.full_like(xs, 44.3)], axis=1), np.full(15, 0.9))
    hairs = fhm.Strands(np.stack([near, far]).astype(np.float32), widths=hair_width)
    alpha = render(hairs, camera=cam, shading=DiagramShading(line_width=width, background=None), head=False)[..., 3]
    np.testing.assert_allclose(alpha[8:32, 10:54], alpha[32:56, 10:54], atol=1e-5)  # the same pixel width
    assert (alpha[:, 10:54].sum(axis=0) > 0).all() and alpha[:8].max() == 0 and alpha[56:].max() == 0
    if width in (0.5, 3.0):  # strips of width <= 1 in separate rows: coverage adds up to the width
        np.testing.assert_allclose(alpha[:32, 10:54].sum(axis=0), width, rtol=2e-3)
    real = render(hairs, camera=cam, shading=Shading(background=None), head=False)[..., 3]
    assert real[:32].sum() > 2 * real[32:].sum()  # without a line width, the nearer hair is the wider


def test_the_diagram_is_dark_lines_on_white_and_ignores_the_hair_width():
    from fhm.render import DiagramShading

    one = fhm.generate.fig1("e")
    cam = Camera.fig1(96, 96)
    img = render(one, camera=cam, shading="diagram")
    assert (img[0, :, :3] == 1.0).all() and img[..., :3].min() < 0.3
    np.testing.assert_array_equal(render(one.with_(hair_width=4e-4), camera=cam, shading="diagram"), img)
    assert not np.array_equal(render(one, camera=cam, shading=DiagramShading(line_width=2.5)), img)
    # aliased drawing is 1-pixel lines: the line width does not apply
    np.testing.assert_array_equal(render(one, camera=cam, shading="diagram", aa=False),
                                  render(one, camera=cam, shading=DiagramShading(line_width=None), aa=False))


def test_line_width_options_and_their_errors():
    from fhm.errors import ValidationError
    from fhm.render import DiagramShading, RenderOptions

    assert RenderOptions(shading="diagram").shading_model().line_width == 1.2
    assert RenderOptions(shading="diagram", line_width=3).shading_model() == DiagramShading(line_width=3.0)
    assert RenderOptions(line_width=2).shading_model() == Shading(line_width=2.0)
    assert RenderOptions().shading_model().line_width is None
    RenderOptions(shading="diagram", aa=False, composite="binned")  # aliased: no line width to draw
    for bad, words in (({"line_width": 0}, "line_width"), ({"line_width": float("nan")}, "line_width"),
                       ({"line_width": 65}, "line_width"), ({"line_width": 2, "aa": False}, "1-pixel")):
        with pytest.raises(ValidationError, match=words):
            RenderOptions(**bad)
    with pytest.raises(ValidationError, match="line_width"):
        DiagramShading(line_width=-1.0)
    # the binned compositor draws the same lines: one bundle's hairs, each its own depth, near the exact image
    g = fhm.generate.fig1("f")
    exact = render(g, camera=Camera.fig1(64, 64), shading="diagram")
    binned = render(g, camera=Camera.fig1(64, 64), shading="diagram", composite="binned")
    assert np.abs(exact[..., 3] - binned[..., 3]).max() < 1e-5 and np.abs(exact - binned).max() < 0.05
    assert (exact[..., :3].max(axis=-1) < 0.5).sum() > 200  # dark lines drawn
