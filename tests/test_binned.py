"""The binned (streaming) compositor, fhm.render.binned (issue 21)."""

import json
import math
import subprocess
import sys

import numba
import numpy as np
import pytest

import fhm
from fhm.camera import Camera, auto
from fhm.errors import ValidationError
from fhm.render import _kernels as K
from fhm.render import binned
from fhm.render.binned import _kernels as B

SIZE = 128


@pytest.fixture(scope="module")
def groom():
    return fhm.generate.paper(seed=0, hairs=20_000)


@pytest.fixture(scope="module")
def camera(groom):
    return auto(groom, SIZE, SIZE)


def _render(obj, camera, **kw):
    return fhm.render.render(obj, camera, composite="binned", **kw)


def test_aliased_drawing_is_the_exact_compositors_bit_for_bit(groom, camera):
    for shading in ("paper", "physical"):
        exact = fhm.render.render(groom, camera, aa=False, shading=shading)
        assert np.array_equal(_render(groom, camera, aa=False, shading=shading, chunk_points=30_000), exact)


def test_chunk_size_and_thread_count_do_not_change_the_image(groom, camera):
    ref = _render(groom, camera)
    for chunk in (5_000, 77_777, 1 << 30):
        assert np.array_equal(_render(groom, camera, chunk_points=chunk), ref), chunk
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = _render(groom, camera, chunk_points=50_000)
    finally:
        numba.set_num_threads(threads)
    assert np.array_equal(one, ref)


def test_object_space_physical_and_explicit_strands_are_near_the_exact_compositor(groom, camera):
    strands = fhm.generate.expand(groom, space="object")
    for obj, kw, bound in ((groom, {}, 0.012), (groom, {"space": "object"}, 0.012),
                           (groom, {"shading": "physical"}, 0.015), (strands, {}, 0.012)):
        a = fhm.render.render(obj, camera, **kw)
        b = _render(obj, camera, chunk_points=40_000, **kw)
        assert np.isfinite(b).all()
        rmse = float(np.sqrt(((a[..., :3] - b[..., :3]) ** 2).mean()))
        assert rmse < bound, (kw, rmse)
        # the hair covers the same pixels: alpha within the background's
        assert np.abs(a[..., 3] - b[..., 3]).max() < 1e-5


def test_the_paper_head_is_within_the_issue_bound_of_the_exact_image():
    g = fhm.generate.paper(seed=0)
    cam = Camera.paper().with_size(256, 256)
    a = fhm.render.render(g, cam)
    b = _render(g, cam)
    rmse = float(np.sqrt(((a[..., :3] - b[..., :3]) ** 2).mean()))
    assert 0 < rmse < 0.008  # 0.0059 here at 64 bins (0.0081 at 32); at the figures' 512 x 512, see below
    more = _render(g, cam, bins=128)
    assert float(np.sqrt(((a[..., :3] - more[..., :3]) ** 2).mean())) < rmse  # more bins, nearer the exact order


def test_one_bin_per_pixel_per_depth_is_the_exact_order():
    """Fragments that each have a bin to themselves composite exactly front to back, whatever
    order they arrive in (the counting sort of the exact compositor is by the same mean depth)."""
    rng = np.random.default_rng(3)
    n = 12
    # n full-pixel-row horizontal segments over one row of a 32-pixel image, at distinct depths
    z = rng.permutation(n).astype(np.float64) + 1.0
    pts = np.zeros((n, 2, 3))
    cam = Camera(eye=np.zeros(3), target=np.array([0.0, 0.0, 1.0]), fov_y=60.0, width=32, height=8)
    for i in range(n):  # world points projecting to pixel row 4, x 2..30, at depth z[i]
        for k, x in enumerate((2.0, 30.0)):
            ray = cam.unproject(np.array([[x, 4.5]]), np.array([z[i]]))
            pts[i, k] = ray[0]
    widths = rng.uniform(0.2, 0.9, n)
    strands = fhm.Strands(pts.astype(np.float32), widths=(np.repeat(widths, 2).reshape(n, 2) * z[:, None] /
                                                          cam.focal_px).ravel())
    exact = fhm.render.render(strands, cam, head=False)
    got = _render(strands, cam, head=False, bins=256)
    # up to the opacity threshold: behind a pixel's first opaque bin the binned compositor drops
    # fragments, where the exact one composites a drawn segment's fragments to the end (a wrong
    # order would differ by tenths)
    assert np.allclose(got, exact, atol=K.OPAQUE)
    assert (exact[..., 3] > 1 - K.OPAQUE).any()  # some pixels are opaque, so the threshold is met


def _oracle(frags, bins, front, scale, background, base, value_rgb):
    """NumPy: per pixel, fragments (depth, coverage, value) in arrival order -> binned image."""
    tr = np.ones(bins)
    wsum = np.zeros(bins)
    vsum = np.zeros(bins)
    for z, c, v in frags:
        b = min(max(math.floor((z - front) * scale) + 1, 0), bins - 1)
        c = min(c, 1.0)
        tr[b] *= 1.0 - c
        wsum[b] += c
        vsum[b] += c * v
    t, acc = 1.0, 0.0
    for b in range(bins):
        if wsum[b] > 0:
            acc += t * (1.0 - tr[b]) * vsum[b] / wsum[b]
        t *= tr[b]
        if t < K.OPAQUE:
            break
    return base * (1 - t) + value_rgb * acc + t * background


def test_kernels_against_a_numpy_oracle_on_random_dense_layers():
    """Random horizontal segments along pixel rows of one tile (coverage w per pixel, exact), in
    random depth order: the accumulate / resolve kernels equal the oracle pixel by pixel."""
    rng = np.random.default_rng(7)
    w = h = 32
    bins = 8
    n = 400
    rows = rng.integers(0, h, n)
    x0 = rng.integers(0, w - 4, n)
    x1 = np.minimum(x0 + rng.integers(2, 12, n), w)
    z = rng.uniform(1.0, 2.0, n)
    cov = rng.uniform(0.05, 0.6, n)
    val = rng.uniform(0.0, 1.0, n).astype(np.float32)
    proj = np.zeros((2 * n, 4), np.float32)
    proj[0::2] = np.stack([x0, rows + 0.5, z, cov], 1)
    proj[1::2] = np.stack([x1, rows + 0.5, z, cov], 1)
    hidden = np.zeros(2 * n, np.uint8)
    offsets = np.arange(0, 2 * n + 1, 2, dtype=np.int64)
    color_index = np.repeat(np.arange(n, dtype=np.int32), 2)
    start, records, seg_rows = K.bin_segment_records(proj, hidden, offsets, w, h, 1, color_index, shift=B.TILE_SHIFT)
    state = binned._State(w, h, bins, True, 3, None, None)
    front = np.full((1, (B.TILE + 2) ** 2), 1.0, np.float32)
    scale = np.full(1, (bins - 1) / 1.0, np.float32)
    B.accumulate(records, seg_rows, val, start, K.balanced_tile_order(start, K.threads()), w, h, front, scale,
                 True, bins, 3, *state.arrays())
    bg = np.zeros((h, w, 4), np.float32)
    bg[..., :3] = (0.2, 0.3, 0.4)
    bg[..., 3] = 1.0
    base, value_rgb = np.array([0.1, 0.05, 0.0]), np.array([0.9, 0.8, 0.7])
    out = np.empty((h, w, 4), np.float32)
    B.resolve(state.acc, state.cut, bins, True, w, h, bg, base, value_rgb, np.zeros((K.threads(), 2), np.float32),
              out)
    zf = proj[0::2, 2].astype(np.float64)
    for y in range(h):
        for x in range(w):
            frags = [(float(np.float32(zf[i])), float(cov[i]), float(val[i])) for i in range(n)
                     if rows[i] == y and x0[i] <= x < x1[i]]
            want = _oracle(frags, bins, 1.0, float(scale[0]), bg[y, x, :3], base, value_rgb)
            assert np.allclose(out[y, x, :3], want, atol=2e-5), (y, x, out[y, x], want)


def test_tiles_are_the_untiled_binned_render_where_tiles_align_to_32_pixels(groom):
    cam = auto(groom, 256, 256)
    full = _render(groom, cam)
    tile = cam.tile(128, 64, 128, 96)
    part = _render(groom, tile)
    assert np.array_equal(part, full[64:160, 128:256])


def test_bad_options_are_one_line_errors(groom, camera):
    with pytest.raises(ValidationError, match="depth bins"):
        _render(groom, camera, bins=0)
    with pytest.raises(ValidationError, match="point per chunk"):
        _render(groom, camera, chunk_points=0)
    with pytest.raises(ValidationError, match="composite"):
        fhm.render.render(groom, camera, composite="sorted")
    with pytest.raises(ValidationError, match="GiB of depth bins"):
        _render(groom, camera.with_size(16384, 16384))


def test_the_cli_takes_composite(tmp_path):
    from fhm.cli import main

    g = tmp_path / "g.usdc"
    fhm.io.save(fhm.generate.paper(seed=0, hairs=5_000), g)
    assert main(["-q", "render", str(g), "-o", str(tmp_path / "b.png"), "--size", "64", "--composite", "binned"]) == 0
    assert main(["-q", "render", str(g), "-o", str(tmp_path / "m.png"), "--renderer", "mitsuba",
                 "--composite", "binned"]) == 2


_PEAK = """
import json, sys, numpy as np, fhm
hairs, mode = int(sys.argv[1]), sys.argv[2]
g = fhm.generate.paper(seed=0, hairs=hairs)
img = fhm.render.render(g, fhm.camera.auto(g, 128, 128), composite=mode, chunk_points=1 << 18)
# VmHWM, not ru_maxrss: the latter carries the parent's size over fork and exec (pytest's is large)
hwm = next(int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM:"))
print(json.dumps({"peak": hwm * 1024, "alpha": float(img[..., 3].mean())}))
"""


@pytest.mark.slow
def test_memory_stays_flat_as_the_hair_count_grows():
    """Peak resident memory of a whole process rendering 50k and 500k hairs: the binned
    compositor's grows by less than 60 MB; the exact one's by the hairs' arrays (~ 0.3 GB)."""
    def peak(hairs, mode):
        out = subprocess.run([sys.executable, "-c", _PEAK, str(hairs), mode], capture_output=True, text=True,
                             check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])["peak"]

    small = peak(50_000, "binned")
    grow = peak(500_000, "binned") - small
    assert grow < 60e6, grow / 1e6
    grow_exact = peak(500_000, "exact") - small
    assert grow_exact > 5 * max(grow, 20e6), (grow / 1e6, grow_exact / 1e6)


@pytest.fixture(scope="module")
def dense():
    """Bundles dense enough to be thinned: 120 bundles of about 2,500 hairs (optical depth ~12)."""
    return fhm.generate.paper(seed=0, hairs=300_000, bundles=120)


def test_simplification_keeps_the_papers_grooms_whole_and_the_coverage_of_dense_ones(groom, dense):
    for g in (groom, fhm.generate.paper(seed=0), fhm.generate.paper(seed=0, randomness_scale=5.0)):
        kept, scale = binned.simplification(g)
        assert np.array_equal(kept, g.branch_count) and np.all(scale == 1.0)
    kept, scale = binned.simplification(dense)
    n = dense.branch_count.astype(np.int64)
    assert (kept < n).mean() > 0.9 and kept.sum() < 0.6 * n.sum()
    # every bundle keeps its hairs' total width, up to the optical depth past which nothing shows
    cap = binned.LOD_OPAQUE / binned.LOD_DEPTH
    assert np.allclose(kept * scale, np.minimum(n, kept * cap), rtol=1e-6) and scale.max() <= cap
    # the optical depth of what is drawn stays at the cap: kept hairs x their width over the bundle's
    deeper, _ = binned.simplification(dense, 2 * binned.LOD_DEPTH)
    assert np.all(deeper >= kept) and np.all(deeper[kept < n] <= np.ceil(2 * kept[kept < n]) + 1)
    none, ones = binned.simplification(dense, None)
    assert np.array_equal(none, n) and np.all(ones == 1.0)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValidationError, match="optical depth"):
            binned.simplification(dense, bad)


def test_a_thinned_groom_renders_near_the_whole_one_and_bit_identically_across_chunks(dense):
    cam = auto(dense, SIZE, SIZE)
    from fhm.render.shading import Shading

    def render(**kw):
        return binned.render_binned(dense, cam, Shading(), True, "screen", False, True, 4, None, **kw)

    whole, thin = render(lod=None), render()
    assert np.array_equal(render(chunk_points=20_000), thin)
    assert np.abs(whole[..., 3] - thin[..., 3]).max() < 2e-3  # the same coverage, to the pixel
    rmse = float(np.sqrt(((whole[..., :3] - thin[..., :3]) ** 2).mean()))
    assert 0 < rmse < 0.01, rmse


@pytest.mark.slow
def test_figures_5_6_and_8_are_within_the_issue_rmse_of_the_exact_compositor():
    """Issue 21's bound, on the report's own figures at 512 x 512 (fhm.study.accuracy): Fig. 5 and
    Fig. 8 (frame 10, the worst of the set; the report's table has all six)."""
    from fhm.study import accuracy

    rows = accuracy.measure(("fig5", "fig8-10"))
    for r in rows:
        assert 0 < r["rmse"] <= accuracy.TARGET_RMSE, r
    # at 32 bins the same figures were not (0.0053 and 0.0080): the bound is the bins' doing
    coarse = accuracy.measure(("fig8-10",), bins=32)[0]
    assert coarse["rmse"] > accuracy.TARGET_RMSE > rows[1]["rmse"]
