"""fhm.generate: presets (paper head, Fig. 1), branch expansion in both spaces, and the Camera."""

from __future__ import annotations

import numpy as np
import pytest

import fhm
from fhm import generate as G
from fhm.generate import _kernels, scalp
from fhm.generate.expansion import TRUNCATED_STD, tangent_frames
from fhm.render import Camera

import naive

EPS = 1e-5  # slack for float32 points when checking truncation bounds (relative to the bound)


# -- fixtures -------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def paper():
    return G.paper()


@pytest.fixture(scope="module")
def paper_strands(paper):
    return G.expand(paper)


def curved_guide(points=20, length=0.3, root=(0.0, 0.1, 0.05)):
    """A non-planar curve (so a rotation can be recovered from it), root first."""
    t = np.linspace(0.0, 1.0, points)
    return np.asarray(root) + length * np.stack([0.2 * np.sin(3 * t), -t, 0.15 * t * t], axis=1)


def random_groom(rng, bundles=7, points=20, *, head=True, seed=None):
    """Random bundles rooted on (or just off) the paper ellipsoid, with random attributes."""
    radii = np.array(G.PAPER_HEAD_RADII)
    u = rng.normal(size=(bundles, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    n = u / radii
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    root = radii * u + 1e-3 * n
    steps = rng.normal(scale=0.01, size=(bundles, points - 1, 3)) + 0.015 * n[:, None, :]
    guides = np.concatenate([root[:, None], root[:, None] + np.cumsum(steps, axis=1)], axis=1)
    return fhm.Groom(
        guides=guides, branch_count=rng.integers(0, 40, bundles), thickness=rng.uniform(0, 0.01, bundles),
        randomness=rng.uniform(0, 0.3, bundles), scalp_direction=n,
        seed=int(rng.integers(0, 2**31 - 1)) if seed is None else seed,
        head=fhm.Head.ellipsoid(radii, (0, 0, 0), rings=8, segments=12) if head else None)


def kabsch(a, b):
    """Rotations R (M, 3, 3) with b_centred ~ R a_centred for point sets a (P, 3), b (M, P, 3)."""
    ac = a - a.mean(axis=0)
    bc = b - b.mean(axis=1, keepdims=True)
    h = np.einsum("pi,mpj->mij", ac, bc)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.einsum("mji,mkj->mik", vt, u)))
    fix = np.ones((len(b), 3))
    fix[:, 2] = d
    return np.einsum("mji,mj,mkj->mik", vt, fix, u)


def rotation_vector(r):
    """Axis x angle of rotation matrices (M, 3, 3)."""
    angle = np.arccos(np.clip((np.trace(r, axis1=1, axis2=2) - 1) / 2, -1, 1))
    axis = np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], axis=1)
    s = np.where(angle > 1e-12, angle / (2 * np.sin(np.maximum(angle, 1e-12))), 0.5)
    return axis * s[:, None]


# -- the paper preset ------------------------------------------------------------------------------
def test_paper_counts_and_head(paper):
    assert paper.n_bundles == 1722
    assert paper.total_hairs == 76_619
    assert paper.n_branches == 74_897
    assert paper.points_per_guide == 20
    head = paper.head
    assert head.is_ellipsoid
    np.testing.assert_allclose(2 * head.ellipsoid_radii, [0.15, 0.19, 0.18], rtol=1e-6)
    assert paper.branch_count.min() >= 1 and paper.branch_count.std() > 3  # varies with local density


def test_paper_guides_outside_head_and_roots_on_scalp(paper):
    level = paper.head.ellipsoid_level(paper.guides)
    assert (level > 1.0).all()
    assert (level[:, 0] < 1.01).all()  # roots sit just off the skin (0.2 mm)
    u = paper.guides[:, 0].astype(np.float64) / paper.head.ellipsoid_radii
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    assert scalp.in_scalp(u).mean() > 0.97  # above the (smooth) hairline, up to its jitter
    normal = scalp.ellipsoid_normals(u, paper.head.ellipsoid_radii)
    np.testing.assert_allclose(paper.scalp_direction, normal, atol=2e-3)  # (the lift moves u a little)


def test_paper_roots_are_blue_noise(paper):
    root = paper.guides[:, 0].astype(np.float64)
    d = np.sqrt(((root[:, None] - root[None]) ** 2).sum(-1))
    np.fill_diagonal(d, np.inf)
    nn = d.min(axis=1)
    # farthest-point sampling: no two roots much closer than the typical spacing
    assert nn.min() > 0.75 * np.median(nn)
    assert 0.003 < np.median(nn) < 0.007


def test_paper_hairline_is_natural(paper):
    u = paper.guides[:, 0].astype(np.float64) / paper.head.ellipsoid_radii
    az, el = scalp.azimuth_elevation(u)
    deg = np.degrees
    front = np.abs(deg(az)) < 15
    back = np.abs(deg(az)) > 165
    side = np.abs(np.abs(deg(az)) - 95) < 8
    assert deg(el[front]).min() > 25           # forehead is bare
    assert deg(el[back]).min() < -30           # hair grows down to the nape
    assert 5 < deg(el[side]).min() < 25        # above the ears
    assert not scalp.in_scalp(np.array([[0.0, 0.0, 1.0]]))[0]    # the face
    assert scalp.in_scalp(np.array([[0.0, 1.0, 0.0]]))[0]        # the crown


def test_paper_guide_shape(paper):
    g = paper.guides.astype(np.float64)
    seg = np.diff(g, axis=1)
    first = seg[:, 0] / np.linalg.norm(seg[:, 0], axis=1, keepdims=True)
    cos_normal = (first * paper.scalp_direction).sum(axis=1)
    assert np.median(cos_normal) > 0.8  # leaves the scalp along its normal
    tip_dir = seg[:, -1] / np.linalg.norm(seg[:, -1], axis=1, keepdims=True)
    long = np.linalg.norm(seg, axis=2).sum(axis=1) > 0.25
    assert np.median(tip_dir[long, 1]) < -0.98  # long hair hangs straight down under gravity
    length = np.linalg.norm(seg, axis=2).sum(axis=1)
    u = g[:, 0] / paper.head.ellipsoid_radii
    az = np.degrees(scalp.azimuth_elevation(u)[0])
    fringe = (np.abs(az) < 25) & (u[:, 2] > 0.75)
    back = np.abs(az) > 150
    assert np.median(length[fringe]) < 0.15 < 0.3 < np.median(length[back])


def test_paper_lengths_vary_smoothly_outside_the_bangs(paper):
    g = paper.guides.astype(np.float64)
    length = np.linalg.norm(np.diff(g, axis=1), axis=2).sum(axis=1)
    long = length > 0.2
    root = g[long, 0]
    d = np.sqrt(((root[:, None] - root[None]) ** 2).sum(-1))
    i, j = np.nonzero(np.triu(d < 0.007, 1))
    jump = np.abs(length[long][i] - length[long][j])
    assert np.percentile(jump, 95) < 0.03  # neighbours within 7 mm differ by < 3 cm


def test_paper_deterministic_and_randomness_scale():
    a, b = G.paper(seed=3), G.paper(seed=3)
    for name in ("guides", "branch_count", "thickness", "randomness", "scalp_direction"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    c = G.paper(seed=4)
    assert not np.array_equal(a.guides, c.guides)
    big = G.paper(seed=3, randomness_scale=G.FIG6_RANDOMNESS_SCALE)
    np.testing.assert_array_equal(big.guides, a.guides)
    np.testing.assert_array_equal(big.thickness, a.thickness)
    np.testing.assert_allclose(big.randomness, a.randomness * G.FIG6_RANDOMNESS_SCALE, rtol=1e-6)
    np.testing.assert_allclose(a.randomness, G.PAPER_RANDOMNESS, rtol=1e-6)
    np.testing.assert_allclose(a.thickness, G.PAPER_THICKNESS, rtol=1e-6)


def test_paper_bad_arguments():
    with pytest.raises(fhm.ValidationError, match="randomness_scale"):
        G.paper(randomness_scale=-1)
    with pytest.raises(fhm.ValidationError, match="hairs"):
        G.paper(bundles=10, hairs=5)


@pytest.mark.parametrize("space", ["object", "screen"])
def test_paper_camera_frames_the_hair(paper, space):
    cam = Camera.paper()
    s = G.expand(paper, space=space, camera=cam)
    px, depth = cam.project(s.flat_points)
    assert (depth > 0).all()
    margin = 16
    assert (px >= margin).all() and (px[:, 0] <= cam.width - margin).all() and (px[:, 1] <= cam.height - margin).all()
    hp, _ = cam.project(paper.head.vertices)
    # frontal and from slightly above: the face is centred, the crown's top is visible above it
    assert abs(hp[:, 0].mean() - cam.width / 2) < 2
    assert cam.eye[1] > paper.head.ellipsoid_radii[1] and cam.eye[2] > 0.5
    assert px[:, 1].max() - px[:, 1].min() > 0.5 * cam.height  # the hair fills the frame


def test_largest_remainder():
    w = np.array([0.1, 0.2, 0.3, 0.15, 0.25])
    n = scalp.largest_remainder(w, 1000, minimum=1)
    assert n.sum() == 1000 and (n >= 1).all()
    assert np.abs(n - 1 - 995 * w / w.sum()).max() < 1
    assert scalp.largest_remainder([1, 1, 1], 4).tolist() == [2, 1, 1]  # ties go to the lowest index
    with pytest.raises(ValueError):
        scalp.largest_remainder([1.0, 1.0], 1, minimum=1)


def test_farthest_point_sampling_matches_oracle():
    rng = np.random.default_rng(5)
    pts = rng.normal(size=(300, 3))
    chosen, nearest = scalp.farthest_point_sampling(pts, 40, start=7)
    want_c, want_n = naive.farthest_point_sampling(pts, 40, start=7)
    np.testing.assert_array_equal(chosen, want_c)
    np.testing.assert_array_equal(nearest, want_n)


# -- Fig. 1 ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("variant, count, rotates, translates", [
    ("a", 0, True, True), ("b", 10, True, False), ("c", 10, False, True), ("d", 10, False, True),
    ("e", 10, True, True), ("f", 100, True, True)])
def test_fig1_variants(variant, count, rotates, translates):
    g = G.fig1(variant)
    assert g.n_bundles == 1 and g.points_per_guide == 20
    assert int(g.branch_count[0]) == count
    assert (g.randomness[0] > 0) == rotates and (g.thickness[0] > 0) == translates
    s = G.expand(g, **G.fig1_options(variant))
    assert s.n_strands == count + 1


def test_fig1_f_storage():
    g = G.fig1("f")
    assert g.storage_values == 66
    assert G.expand(g).storage_values == 6060


def test_fig1_bad_variant():
    with pytest.raises(fhm.ValidationError, match="variant"):
        G.fig1("g")


@pytest.mark.parametrize("space", ["object", "screen"])
def test_fig1_b_rotation_keeps_the_root(space):
    s = G.expand(G.fig1("b"), space=space, camera=Camera.fig1())
    p = s.points.astype(np.float64)
    np.testing.assert_allclose(p[:, 0], np.broadcast_to(p[0, 0], p[:, 0].shape), atol=1e-6)
    spread = np.linalg.norm(p[1:, -1] - p[0, -1], axis=1)
    assert spread.max() > 0.002  # but the tips fan out


@pytest.mark.parametrize("variant, moving, still", [("c", 0, 1), ("d", 1, 0)])
def test_fig1_c_d_translate_along_one_screen_axis(variant, moving, still):
    cam = Camera.fig1()
    g = G.fig1(variant)
    for space in ("screen", "object"):
        s = G.expand(g, space=space, camera=cam, **G.fig1_options(variant))
        px, _ = cam.project(s.points)
        shift = px[1:] - px[0]  # (10, P, 2) pixels
        # rigid translation in screen space: about the same shift for every point of a branch
        wobble = np.abs(shift - shift[:, :1]).max(axis=(1, 2)) / np.abs(shift[:, 0, moving])
        # (object space: the tangent-plane axis has some depth, which perspective scales)
        assert wobble.max() < (1e-3 if space == "screen" else 0.3)
        assert np.abs(shift[:, 0, moving]).max() > 3.0
        assert np.abs(shift[:, 0, still]).max() < 0.05 * np.abs(shift[:, 0, moving]).max() + 1e-3


def test_fig1_options():
    assert G.fig1_options("c") == {"translate_axis": (1.0, 0.0, 0.0)}
    assert G.fig1_options("d") == {"translate_axis": (0.0, 1.0, 0.0)}
    assert G.fig1_options("e") == {}


# -- expansion: structure, guides, errors ----------------------------------------------------------
@pytest.mark.parametrize("space", ["object", "screen"])
def test_expand_structure(paper, paper_strands, space):
    s = paper_strands if space == "object" else G.expand(paper, space="screen")
    assert s.n_strands == 76_619 and s.is_uniform and s.points.shape == (76_619, 20, 3)
    off = G.hair_offsets(paper)
    assert off[-1] == 76_619
    np.testing.assert_array_equal(np.flatnonzero(s.is_guide), off[:-1])
    np.testing.assert_array_equal(s.bundle_id, np.repeat(np.arange(paper.n_bundles), paper.branch_count + 1))
    assert s.points[off[:-1]].tobytes() == paper.guides.tobytes()  # bit-identical guides
    np.testing.assert_allclose(s.widths, paper.hair_width)
    assert s.head is paper.head


def test_expand_object_roots_on_scalp_and_outside(paper, paper_strands):
    lv = paper.head.ellipsoid_level(paper_strands.points)
    root_level = np.repeat(paper.head.ellipsoid_level(paper.guides[:, 0]), paper.branch_count + 1)
    np.testing.assert_allclose(lv[:, 0], root_level, rtol=2e-6)  # branch roots on the guide root's level
    assert (lv[:, 1:] >= root_level[:, None] * (1 - 2e-6)).all()  # collide: nothing enters the scalp
    assert (lv > 1.0).all()


def test_expand_without_collide_may_enter_head():
    g = G.paper(randomness_scale=G.FIG6_RANDOMNESS_SCALE)
    sel = np.arange(0, g.n_bundles, 7)
    free = G.expand(g, bundles=sel, collide=False)
    kept = G.expand(g, bundles=sel)
    lv_free = g.head.ellipsoid_level(free.points[:, 1:])
    assert (lv_free < 1.0).any()  # rotation about the root pushes some points into the head
    assert (g.head.ellipsoid_level(kept.points[:, 1:]) > 1.0).all()
    np.testing.assert_array_equal(free.points[:, 0], kept.points[:, 0])


def test_expand_errors(paper):
    with pytest.raises(fhm.ValidationError, match="space"):
        G.expand(paper, space="world")
    with pytest.raises(fhm.ValidationError, match="bundles"):
        G.expand(paper, bundles=[0, paper.n_bundles])
    with pytest.raises(fhm.ValidationError, match="translate_axis"):
        G.expand(G.fig1("c"), translate_axis=G.fig1("c").scalp_direction[0])
    ray = Camera.fig1().view_direction(G.fig1("c").guides[0, 0])
    with pytest.raises(fhm.ValidationError, match="translate_axis"):
        G.expand(G.fig1("c"), space="screen", camera=Camera.fig1(), translate_axis=ray)
    behind = Camera(eye=(0, 0, -0.05), target=(0, 0, -1))
    with pytest.raises(fhm.ValidationError, match="behind"):
        G.expand(G.fig1("e"), space="screen", camera=behind)
    with pytest.raises(fhm.ValidationError, match="out"):
        G.expand_points(G.fig1("e"), out=np.empty((3, 20, 3), np.float32))
    with pytest.raises(fhm.ValidationError):
        G.expand("not a groom")


def test_expand_points_into_buffer_and_empty_selection():
    g = G.fig1("f")
    buf = np.full((101, 20, 3), np.nan, np.float32)
    got = G.expand_points(g, out=buf)
    assert got is buf and np.isfinite(buf).all()
    np.testing.assert_array_equal(buf, G.expand(g).points)
    assert G.expand_points(g, bundles=np.array([], int)).shape == (0, 20, 3)


# -- determinism keyed on (seed, bundle, branch) ---------------------------------------------------
@pytest.mark.parametrize("space", ["object", "screen"])
def test_subsets_in_any_order_are_bit_identical(paper, space):
    full = G.expand_points(paper, space=space)
    off = G.hair_offsets(paper)
    rng = np.random.default_rng(1)
    sel = rng.choice(paper.n_bundles, 60, replace=False)
    sel = np.concatenate([sel, sel[:3]])  # repeats allowed
    part = G.expand_points(paper, space=space, bundles=sel)
    want = np.concatenate([full[off[b]:off[b + 1]] for b in sel])
    assert part.tobytes() == want.tobytes()


@pytest.mark.parametrize("space", ["object", "screen"])
def test_parallel_and_serial_kernels_are_bit_identical(space):
    g = random_groom(np.random.default_rng(11), bundles=40)
    par = G.expand_points(g, space=space, camera=Camera.paper())
    import fhm.generate.expansion as E

    class Serial:
        expand_object = staticmethod(_kernels.expand_object_serial)
        expand_screen = staticmethod(_kernels.expand_screen_serial)

    ser = E._run(g, space, Camera.paper(), None, None, True, None, Serial)
    assert par.tobytes() == ser.tobytes()


@pytest.mark.parametrize("space", ["object", "screen"])
def test_branch_depends_only_on_seed_bundle_branch(space):
    g = random_groom(np.random.default_rng(2), bundles=5)
    cam = Camera.paper()
    base = G.expand_points(g, space=space, camera=cam)
    off = G.hair_offsets(g)
    # more branches in bundle 2: its first branches are unchanged (a prefix), others untouched
    more = g.with_(branch_count=g.branch_count + np.array([0, 0, 7, 0, 0]))
    grown = G.expand_points(more, space=space, camera=cam)
    off2 = G.hair_offsets(more)
    for b in range(5):
        n = off[b + 1] - off[b]
        assert grown[off2[b]:off2[b] + n].tobytes() == base[off[b]:off[b + 1]].tobytes()
    # other bundles' attributes do not matter
    other = g.with_(thickness=np.where(np.arange(5) == 2, g.thickness, 2 * g.thickness + 0.001))
    again = G.expand_points(other, space=space, camera=cam)
    assert again[off[2]:off[3]].tobytes() == base[off[2]:off[3]].tobytes()
    # the seed does
    reseeded = G.expand_points(g.with_(seed=g.seed + 1), space=space, camera=cam)
    has_branches = g.branch_count > 0
    assert not np.array_equal(reseeded, base) or not has_branches.any()


# -- oracles ---------------------------------------------------------------------------------------
def test_hash_and_inverse_cdf_match_independent_python():
    keys = [(0, 0, 0), (1, 2, 3), (2**31 - 1, 1721, 99), (12345, 0, 10**6)]
    for seed, b, k in keys:
        state = _kernels.branch_state(seed, b, k)
        assert int(state) == naive.branch_state(seed, b, k)
        for stream in range(5):
            assert _kernels.stream_uniform(state, stream) == naive.uniform(seed, b, k, stream)
            z = _kernels.truncated_normal(state, stream)
            assert abs(z - naive.truncated_normal(seed, b, k, stream)) < 1e-9
    u = np.concatenate([np.linspace(0.0, 1.0, 4001)[1:-1], [2.0**-54, 1.0 - 2.0**-53, 0.5]])
    got = np.array([_kernels.truncated_uniform_to_normal(x) for x in u])
    want = np.array([naive._ND.inv_cdf(naive.PL + x * (naive.PU - naive.PL)) for x in u])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    assert np.abs(got).max() <= G.TRUNCATION
    assert (np.diff(got[:-3]) > 0).all()  # monotone


@pytest.mark.parametrize("head, collide", [(True, True), (True, False), (False, True)])
def test_object_kernel_matches_numpy_reference(head, collide):
    for trial in range(4):
        g = random_groom(np.random.default_rng(100 + trial), head=head)
        axis = None if trial % 2 == 0 else np.random.default_rng(trial).normal(size=(g.n_bundles, 3))
        got = G.expand(g, translate_axis=axis, collide=collide).points
        ref = G.expand_numpy(g, translate_axis=axis, collide=collide).points
        scale = np.abs(g.guides).max()
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-6 * scale)
        off = G.hair_offsets(g)
        for b in range(g.n_bundles):
            for k in range(min(int(g.branch_count[b]), 3)):
                want = naive.object_branch(g, b, k, translate_axis=axis, collide=collide)
                np.testing.assert_allclose(got[off[b] + 1 + k], want, rtol=0, atol=1e-6 * scale)


def test_screen_kernel_matches_numpy_reference():
    cam = Camera.paper()
    for trial in range(4):
        g = random_groom(np.random.default_rng(200 + trial))
        axis = None if trial % 2 == 0 else (0.3, 1.0, 0.1)
        got = G.expand(g, space="screen", camera=cam, translate_axis=axis, collide=False).points
        ref = G.expand_numpy(g, space="screen", camera=cam, translate_axis=axis, collide=False).points
        scale = np.abs(g.guides).max()
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-6 * scale)
        off = G.hair_offsets(g)
        for b in range(g.n_bundles):
            for k in range(min(int(g.branch_count[b]), 3)):
                want = naive.screen_branch(g, cam, b, k, translate_axis=axis)
                np.testing.assert_allclose(got[off[b] + 1 + k], want, rtol=0, atol=1e-6 * scale)


# -- screen-space collision --------------------------------------------------------------------------
def segment_min_levels(points, center, radii):
    """(N, P - 1) exact minimum of the ellipsoid level along every segment (vectorised
    naive.segment_min_level); ``radii`` (3,) or (N, 1, 3)."""
    p = points.astype(np.float64)
    a = (p[:, :-1] - center) / radii
    d = (p[:, 1:] - p[:, :-1]) / radii
    dd = (d * d).sum(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dd > 0.0, np.clip(-(a * d).sum(-1) / dd, 0.0, 1.0), 0.0)
    m = a + t[..., None] * d
    return (m * m).sum(-1)


def check_screen_collision(groom, cam):
    """Collided vs free screen-space expansion of ``groom``: no branch segment inside the guide root's
    level surface, moved points keep their pixels, unmoved ones are bit-identical; returns the numbers
    of segments inside the head (level < 1) before and after."""
    free = G.expand_points(groom, space="screen", camera=cam, collide=False)
    kept = G.expand_points(groom, space="screen", camera=cam)
    head = groom.head
    c, r = head.ellipsoid_center.astype(np.float64), head.ellipsoid_radii.astype(np.float64)
    guide = np.zeros(len(free), bool)
    guide[G.hair_offsets(groom)[:-1]] = True
    assert kept[guide].tobytes() == free[guide].tobytes()  # guides never change
    before = int((segment_min_levels(free, c, r) < 1.0).sum())
    after = int((segment_min_levels(kept, c, r) < 1.0).sum())
    # the collision surface: each bundle's guide-root level (a 0.2 mm lift on the paper head)
    lv0 = np.repeat(head.ellipsoid_level(groom.guides[:, 0]), groom.branch_count + 1)
    sr = r * np.sqrt(lv0)[:, None, None]
    low = segment_min_levels(kept[~guide], c, sr[~guide])
    assert low.min() >= 1.0 - 2e-6  # float32 rounding of points on the surface
    # only depths change: moved points keep their pixels; the others are untouched, bit for bit
    changed = (kept != free).any(axis=2)
    px_free, z_free = cam.project(free[changed].astype(np.float64))
    px_kept, z_kept = cam.project(kept[changed].astype(np.float64))
    assert np.abs(px_kept - px_free).max() < 1e-4
    # a point moves only if it was inside, or the segment to it dipped, or its root-side neighbour moved
    # (1e-6: the kernel tests float64 points, these are rounded to float32)
    inside = (((free.astype(np.float64) - c) / sr) ** 2).sum(-1) < 1.0 + 1e-6
    dipped = np.zeros_like(changed)
    dipped[:, 1:] = segment_min_levels(free, c, sr) < 1.0 + 1e-6
    prev = np.zeros_like(changed)
    prev[:, 1:] = changed[:, :-1]
    assert not (changed & ~(inside | dipped | prev)).any()
    assert changed.any() and (~changed & ~guide[:, None]).sum() > 0.8 * changed.size  # most points stay put
    return before, after


@pytest.mark.slow
def test_screen_collision_paper_groom_at_rest_and_in_the_wind():
    """Issue 19 item 1: no segment of any screen-space hair inside the head, at rest and under both wind
    models (Figs. 7-9), with the paper's camera."""
    from fhm.animate import simulate

    g = G.paper(seed=0)
    cam = Camera.paper()
    before, after = check_screen_collision(g, cam)
    assert before > 10_000 and after == 0
    for model in ("gusty", "constant"):
        anim = simulate(g, frames=21, start_frame=0.0, wind_model=model)
        for f in (10, 20):
            before, after = check_screen_collision(anim.frame(f), cam)
            assert before > 50_000 and after == 0, (model, f, before, after)


def test_screen_collision_kernel_matches_numpy_reference():
    cam = Camera.paper()
    moved = 0
    for trial in range(4):
        g = random_groom(np.random.default_rng(300 + trial), bundles=12)
        axis = None if trial % 2 == 0 else (0.3, 1.0, 0.1)
        got = G.expand(g, space="screen", camera=cam, translate_axis=axis).points
        ref = G.expand_numpy(g, space="screen", camera=cam, translate_axis=axis).points
        free = G.expand(g, space="screen", camera=cam, translate_axis=axis, collide=False).points
        scale = np.abs(g.guides).max()
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-6 * scale)
        moved += int((got != free).any(axis=2).sum())
        lv0 = np.repeat(g.head.ellipsoid_level(g.guides[:, 0]), g.branch_count + 1)
        sr = np.asarray(G.PAPER_HEAD_RADII) * np.sqrt(lv0)[:, None, None]
        branch = ~np.isin(np.arange(len(got)), G.hair_offsets(g)[:-1])
        assert segment_min_levels(got[branch], np.zeros(3), sr[branch]).min() >= 1.0 - 2e-6
    assert moved > 100  # the random grooms do collide


def test_ray_depth_clearing_segment_is_the_nearest_clearing_depth():
    """The kernel's and the NumPy twin's depth for a segment's end point on its ray: they agree, the
    segment clears there, and no depth on a fine grid nearer to the old one clears it."""
    from fhm.generate import _reference

    rng = np.random.default_rng(5)
    n = 300
    eye = rng.normal(size=(n, 3))
    eye *= (2.0 + 3.0 * rng.random(n) / np.linalg.norm(eye, axis=1))[:, None]
    a = rng.normal(size=(n, 3))
    a *= (1.0 + 0.3 * rng.random(n) ** 2)[:, None] / np.linalg.norm(a, axis=1, keepdims=True)
    target = rng.normal(scale=0.6, size=(n, 3))  # the end point's ray passes near the sphere
    depth = np.linalg.norm(target - eye, axis=1)
    ray = (target - eye) / depth[:, None]
    z = depth * rng.uniform(0.6, 1.4, n)
    want_z, want_found = _reference.ray_depth_clearing_segment(a, eye, ray, z)
    grid = np.linspace(0.0, 8.0, 16001)[1:]
    dipping = 0
    for m in range(n):
        lv = _reference.segment_min_level(a[m], eye[m] + z[m] * ray[m])
        got, found = _kernels._ray_depth_clearing_segment(*a[m], *eye[m], *ray[m], z[m])
        assert found == want_found[m]
        if lv >= 1.0 - _kernels.SCREEN_SLACK:
            continue  # (only called for dipping segments)
        dipping += 1
        clear = _reference.segment_min_level(a[m][None], eye[m] + grid[:, None] * ray[m]) >= 1.0
        if not found:
            assert not clear.any()
            continue
        assert got == pytest.approx(want_z[m], rel=1e-9, abs=1e-12)
        assert _reference.segment_min_level(a[m], eye[m] + got * ray[m]) >= 1.0 - _kernels.SCREEN_SLACK
        if clear.any():
            assert abs(got - z[m]) <= np.abs(grid[clear] - z[m]).min() + 1e-3
    assert dipping > 50


# -- statistics over many branches -----------------------------------------------------------------
N_STAT = 20_000


def stat_groom(thickness, randomness, *, normal=(0.0, 0.6, 0.8), head=None, points=20):
    n = np.asarray(normal, np.float64)
    n /= np.linalg.norm(n)
    return fhm.Groom(guides=curved_guide(points)[None], branch_count=[N_STAT], thickness=[thickness],
                     randomness=[randomness], scalp_direction=n[None], seed=9, head=head)


def test_object_space_statistics():
    thickness, randomness = 0.003, 0.05
    g = stat_groom(thickness, randomness)
    p = G.expand(g).points.astype(np.float64)
    guide, br = p[0], p[1:]
    t1, t2 = tangent_frames(g.scalp_direction.astype(np.float64))
    off = br[:, 0] - guide[0]
    a, b = off @ t1[0], off @ t2[0]
    n = g.scalp_direction[0].astype(np.float64)
    assert np.abs(off @ n).max() < 1e-7  # offsets lie in the tangent plane (no head here)
    for comp in (a, b):
        assert abs(comp.std() / (TRUNCATED_STD * thickness) - 1) < 0.03
        assert abs(comp.mean()) < 0.03 * thickness
        assert np.abs(comp).max() <= G.TRUNCATION * thickness * (1 + EPS)
        assert np.abs(comp).max() > 0.95 * G.TRUNCATION * thickness  # the bound is reached, not lower
    # rotation: recover each branch's rotation from its shape (Kabsch) -> rotation vector
    w = rotation_vector(kabsch(guide, br))
    for i in range(3):
        assert abs(w[:, i].std() / (TRUNCATED_STD * randomness) - 1) < 0.03
        assert np.abs(w[:, i]).max() <= G.TRUNCATION * randomness * (1 + 1e-3)
    # spread of directions: root-to-tip chords deviate by ~ randomness per perpendicular component
    chord = br[:, -1] - br[:, 0]
    chord /= np.linalg.norm(chord, axis=1, keepdims=True)
    gc = (guide[-1] - guide[0]) / np.linalg.norm(guide[-1] - guide[0])
    dev = chord - np.outer(chord @ gc, gc)
    e1 = np.cross(gc, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(gc, e1)
    for e in (e1, e2):
        assert abs((dev @ e).std() / (TRUNCATED_STD * randomness) - 1) < 0.04
    # independence of angle and offset
    assert abs(np.corrcoef(a, w[:, 0])[0, 1]) < 0.03


def test_object_space_roots_stay_on_the_scalp():
    head = fhm.Head.ellipsoid(G.PAPER_HEAD_RADII, (0, 0, 0), rings=8, segments=12)
    u = np.array([0.3, 0.8, 0.5])
    u /= np.linalg.norm(u)
    r = np.asarray(G.PAPER_HEAD_RADII)
    n = u / r
    n /= np.linalg.norm(n)
    guide = curved_guide(root=r * u, length=0.2) + 0.003 * n * np.linspace(0, 1, 20)[:, None] ** 0.5
    g = fhm.Groom(guides=guide[None], branch_count=[5000], thickness=[0.004], randomness=[0.05],
                  scalp_direction=n[None], head=head)
    p = G.expand(g).points
    lv = head.ellipsoid_level(p[:, 0])
    np.testing.assert_allclose(lv, head.ellipsoid_level(guide[0]), rtol=2e-6)
    # this guide dips into the head; its branches are pushed out (collide), the guide is not changed
    assert (head.ellipsoid_level(p[0, 1:]) < lv[0]).any()
    assert (head.ellipsoid_level(p[1:, 1:]) >= lv[0] * (1 - 2e-6)).all()
    # ... and so are the segments between their points (the exact minimum of the level along each)
    c, r = np.zeros(3), np.asarray(G.PAPER_HEAD_RADII, np.float64)
    low = np.array([[naive.segment_min_level(h[i], h[i + 1], c, r)[1] for i in range(19)] for h in p[1:200]])
    assert (low >= lv[0] * (1 - 2e-6)).all()
    free = G.expand(g, bundles=[0], collide=False).points
    assert sum(naive.segment_min_level(h[i], h[i + 1], c, r)[1] < lv[0] for h in free[1:200] for i in range(19)) > 100
    for k in range(1, 6):  # the kernel, the NumPy twin and the per-hair oracle agree where segments are turned
        np.testing.assert_allclose(p[k], naive.object_branch(g, 0, k - 1), rtol=0, atol=1e-6)
    np.testing.assert_allclose(p, G.expand_numpy(g).points, rtol=0, atol=1e-6)
    # the offsets are still spread like the thickness (the projection back barely changes them)
    off = p[1:, 0].astype(np.float64) - p[0, 0]
    assert 0.9 < np.sqrt((off ** 2).sum(axis=1).mean() / 2) / (TRUNCATED_STD * 0.004) < 1.05


@pytest.mark.parametrize("axis", [None, (1.0, 0.0, 0.0)])
def test_screen_space_statistics(axis):
    thickness, randomness = 0.003, 0.05
    cam = Camera.fig1()
    g = stat_groom(thickness, randomness)
    p = G.expand(g, space="screen", camera=cam, translate_axis=axis).points.astype(np.float64)
    px, depth = cam.project(p)
    gpx, gdepth = cam.project(g.guides[0].astype(np.float64))
    np.testing.assert_allclose(depth, np.broadcast_to(gdepth, depth.shape), rtol=1e-5)  # guide's depth kept
    root = g.guides[0, 0].astype(np.float64)
    t_px = thickness * cam.focal_px / gdepth[0]
    n = g.scalp_direction[0].astype(np.float64)
    c = abs(n @ cam.view_direction(root))
    jn = cam.projection_jacobian(root) @ n
    w = jn / np.linalg.norm(jn)
    u = np.array([-w[1], w[0]])
    off = px[1:, 0] - gpx[0]
    if axis is None:
        for vec, sigma in ((u, t_px), (w, t_px * c)):
            comp = off @ vec
            assert abs(comp.std() / (TRUNCATED_STD * sigma) - 1) < 0.03
            assert np.abs(comp).max() <= G.TRUNCATION * sigma * (1 + 1e-4)
    else:
        assert np.abs(off[:, 1]).max() < 1e-3 * np.abs(off[:, 0]).max()  # horizontal only
        ja = cam.projection_jacobian(root) @ np.asarray(axis)
        a_s = ja / np.linalg.norm(ja)
        cos_p, sin_p = a_s @ u, a_s @ w
        sigma = t_px * c / np.hypot(c * cos_p, sin_p)
        assert abs(off[:, 0].std() / (TRUNCATED_STD * sigma) - 1) < 0.03
        assert np.abs(off[:, 0]).max() <= G.TRUNCATION * sigma * (1 + 1e-4)
    # rotation angle about the projected root, from the root-to-tip vector in pixels
    dg = gpx[-1] - gpx[0]
    db = px[1:, -1] - px[1:, 0]
    angle = np.arctan2(db[:, 1], db[:, 0]) - np.arctan2(dg[1], dg[0])
    angle = (angle + np.pi) % (2 * np.pi) - np.pi
    assert abs(angle.std() / (TRUNCATED_STD * randomness) - 1) < 0.03
    assert np.abs(angle).max() <= G.TRUNCATION * randomness * (1 + 1e-3)


def test_screen_translation_foreshortened_by_scalp_direction():
    cam = Camera.fig1()
    facing = stat_groom(0.003, 0.0, normal=(0.0, 0.0, 1.0))
    grazing = stat_groom(0.003, 0.0, normal=(0.0, 0.98, 0.2))
    spread = []
    for g in (facing, grazing):
        px, _ = cam.project(G.expand(g, space="screen", camera=cam).points[:, 0])
        spread.append((px[1:] - px[0]).std(axis=0))
    # scalp facing the viewer: round spot; nearly edge-on (normal ~ up): squashed vertically
    assert abs(spread[0][1] / spread[0][0] - 1) < 0.05
    assert spread[1][1] / spread[1][0] < 0.35


# -- camera ----------------------------------------------------------------------------------------
def test_camera_project_unproject_roundtrip_and_jacobian():
    cam = Camera(eye=(0.2, 0.3, 1.1), target=(0.0, -0.05, 0.0), fov_y=35.0, width=640, height=480)
    rng = np.random.default_rng(0)
    pts = rng.normal(scale=0.1, size=(50, 3))
    px, depth = cam.project(pts)
    np.testing.assert_allclose(cam.unproject(px, depth), pts, atol=1e-12)
    tpx, tdepth = cam.project(cam.target)
    np.testing.assert_allclose(tpx, [320.0, 240.0], atol=1e-9)
    assert tdepth == pytest.approx(np.linalg.norm(cam.target - cam.eye))
    h = 1e-7
    jac = cam.projection_jacobian(pts[0])
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        fd = (cam.project(pts[0] + e)[0] - cam.project(pts[0] - e)[0]) / (2 * h)
        np.testing.assert_allclose(jac[:, i], fd, rtol=1e-5, atol=1e-3)
    up_px = cam.project(cam.target + 0.01 * cam.true_up)[0]
    assert up_px[1] < tpx[1]  # y grows downwards
    right_px = cam.project(cam.target + 0.01 * cam.right)[0]
    assert right_px[0] > tpx[0]


def test_camera_validation():
    with pytest.raises(fhm.ValidationError, match="target"):
        Camera(eye=(0, 0, 0), target=(0, 0, 0))
    with pytest.raises(fhm.ValidationError, match="up"):
        Camera(eye=(0, 0, 0), target=(0, 1, 0))
    with pytest.raises(fhm.ValidationError, match="fov_y"):
        Camera(eye=(0, 0, 1), target=(0, 0, 0), fov_y=180)
    with pytest.raises(fhm.ValidationError, match="width"):
        Camera(eye=(0, 0, 1), target=(0, 0, 0), width=0)
    cam = Camera.paper().with_size(256, 128)
    assert (cam.width, cam.height) == (256, 128) and cam.focal_px == pytest.approx(64 / np.tan(np.radians(15)))
