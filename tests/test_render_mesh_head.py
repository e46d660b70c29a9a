"""The mesh-head rasterizer (fhm.render.mesh_head): against a NumPy ray caster, the analytic
ellipsoid head, tiles, and the real test head."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from fhm.camera import Camera, auto
from fhm.errors import ValidationError
from fhm.model import Head, load_head
from fhm.render import pipeline
from fhm.render._kernels import NEAR
from fhm.render.mesh_head import mesh_head_image, mesh_head_lit
from fhm.render.shading import PhysicalShading, Shading

HEAD = Path(__file__).parent / "data" / "heads" / "head.ply"
PAPER_RADII = (0.075, 0.095, 0.09)  # fhm.generate.paper().head's ellipsoid
EDGE = 1e-6  # a sample this close (in barycentric units) to a triangle's boundary may fall either side


def icosphere(subdivisions: int):
    """(V, 3) unit vertices and (F, 3) outward counter-clockwise faces of a subdivided icosahedron."""
    t = (1.0 + 5.0 ** 0.5) / 2.0
    v = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
         [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]
    f = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6],
         [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
         [8, 6, 7], [9, 8, 1]]
    verts = [np.array(p, np.float64) / np.linalg.norm(p) for p in v]

    def middle(mid, a, b):
        key = (min(a, b), max(a, b))
        if key not in mid:
            p = verts[a] + verts[b]
            verts.append(p / np.linalg.norm(p))
            mid[key] = len(verts) - 1
        return mid[key]

    faces = f
    for _ in range(subdivisions):
        mid, new = {}, []
        for a, b, c in faces:
            ab, bc, ca = middle(mid, a, b), middle(mid, b, c), middle(mid, c, a)
            new += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        faces = new
    return np.array(verts), np.array(faces, np.int64)


# -- the oracle: one Möller-Trumbore ray per sample against every triangle ---------------------------
def oracle(head, camera: Camera, samples, lights, weights, skin_rgb, ambient, background):
    """(rgba, depth, cover, ambiguous (H, W) bool, colour_ambiguous (H, W) bool) of ``head``: the
    nearest hit of the ray through each sample, shaded ``(ambient + sum weights max(0, n.l)) skin``
    with the area-weighted vertex normals interpolated by the hit's barycentrics. ``ambiguous``
    marks pixels with a sample within EDGE of a triangle's boundary; ``colour_ambiguous`` also
    those whose nearest two hits are within 1e-9 (relative) in depth (either may win)."""
    v = np.asarray(head.vertices, np.float64)
    f = np.asarray(head.faces, np.int64)
    h, w = camera.height, camera.width
    x0, y0 = camera.window[:2] if camera.window is not None else (0, 0)
    cx, cy = camera.cx + x0, camera.cy + y0
    off = (np.arange(samples) + 0.5) / samples
    ii, si, jj, sj = np.meshgrid(np.arange(h), off, np.arange(w), off, indexing="ij")  # (h, s, w, s)
    u = ((jj + x0 + sj) - cx) / camera.focal_px
    vv = -((ii + y0 + si) - cy) / camera.focal_px
    d = (camera.forward + u[..., None] * camera.right + vv[..., None] * camera.true_up).reshape(-1, 3)
    o = camera.eye
    n_rays = len(d)
    best_t = np.full(n_rays, np.inf)
    second_t = np.full(n_rays, np.inf)
    best_f = np.full(n_rays, -1)
    best_uv = np.zeros((n_rays, 2))
    edge = np.zeros(n_rays, bool)
    depth_v = (v - o) @ camera.forward
    for k, (a, b, c) in enumerate(f):
        if min(depth_v[a], depth_v[b], depth_v[c]) <= NEAR:
            continue  # the rasterizer's rule: triangles reaching behind the near plane are not drawn
        e1, e2 = v[b] - v[a], v[c] - v[a]
        p = np.cross(d, e2)
        det = p @ e1
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            tv = o - v[a]
            bu = (p @ tv) * inv
            q = np.cross(tv, e1)
            bv = (d @ q) * inv
            t = (q @ e2) * inv
        ok = np.isfinite(t) & (np.abs(det) > 1e-300) & (t > 0)
        bw = 1.0 - bu - bv
        edge |= ok & (np.minimum(np.minimum(np.abs(bu), np.abs(bv)), np.abs(bw)) < EDGE)
        hit = ok & (bu >= 0) & (bv >= 0) & (bw >= 0)
        nearer = hit & (t < best_t)
        second_t = np.where(nearer, best_t, np.where(hit, np.minimum(second_t, t), second_t))
        best_t = np.where(nearer, t, best_t)
        best_f = np.where(nearer, k, best_f)
        best_uv[nearer] = np.stack([bu[nearer], bv[nearer]], axis=1)
    # area-weighted vertex normals
    area = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    vn = np.zeros_like(v)
    for c in range(3):
        np.add.at(vn, f[:, c], area)
    norm = np.linalg.norm(vn, axis=1, keepdims=True)
    vn = np.where(norm > 0, vn / np.where(norm > 0, norm, 1.0), 0.0)
    hit = best_f >= 0
    fa = f[best_f[hit]]
    bu, bv = best_uv[hit, 0], best_uv[hit, 1]
    n = (1 - bu - bv)[:, None] * vn[fa[:, 0]] + bu[:, None] * vn[fa[:, 1]] + bv[:, None] * vn[fa[:, 2]]
    zero = np.linalg.norm(n, axis=1) == 0
    n[zero] = area[best_f[hit]][zero]
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    shade = np.full(hit.sum(), float(ambient))
    for li, wt in zip(np.asarray(lights, np.float64).reshape(-1, 3), np.asarray(weights, np.float64).reshape(-1)):
        shade += wt * np.maximum(n @ (li / np.linalg.norm(li)), 0.0)
    rgb = np.zeros((n_rays, 3))
    rgb[hit] = shade[:, None] * np.asarray(skin_rgb, np.float64)
    shape = (h, samples, w, samples)
    cover = hit.reshape(shape).mean(axis=(1, 3))
    rgb = rgb.reshape(*shape, 3).mean(axis=(1, 3))
    opaque = background is not None
    if opaque:
        rgb = rgb + (1.0 - cover)[..., None] * np.asarray(background, np.float64)
    rgba = np.concatenate([rgb, (np.ones_like(cover) if opaque else cover)[..., None]], axis=-1)
    depth = best_t.reshape(shape).min(axis=(1, 3))
    ambiguous = edge.reshape(shape).any(axis=(1, 3))
    with np.errstate(invalid="ignore"):  # inf - inf where nothing is hit
        tie = (hit & (second_t - best_t <= 1e-9 * best_t)).reshape(shape).any(axis=(1, 3))
    return rgba, depth, cover, ambiguous, ambiguous | tie


def _random_head(seed: int) -> Head:
    """Random triangles in front of the camera of :func:`_camera`, sharing vertices, both windings,
    with a degenerate face, a collinear one and one reaching behind the camera."""
    rng = np.random.default_rng(seed)
    v = rng.uniform(-0.3, 0.3, (30, 3))
    v = np.concatenate([v, [[0.0, 0.0, 0.5], [0.05, 0.05, 0.5], [0.1, 0.1, 0.5], [0.2, -0.1, 1.5]]])
    f = rng.integers(0, 30, (40, 3))
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    f = np.concatenate([f, [[3, 3, 7], [30, 31, 32], [4, 9, 33]]])  # degenerate, collinear, behind the eye
    return Head(v, f)


def _camera(width=48, height=40) -> Camera:
    return Camera(eye=(0.1, 0.2, 1.2), target=(0.0, 0.0, 0.0), fov_y=40.0, width=width, height=height)


LAMBERT = dict(light=(-0.3, 0.6, 0.8), skin_rgb=(0.8, 0.58, 0.46), ambient=0.25, diffuse=0.75)


def _oracle_lambert(head, camera, samples, background):
    lam = LAMBERT
    return oracle(head, camera, samples, [lam["light"]], [lam["diffuse"]], lam["skin_rgb"], lam["ambient"],
                  background)


def _compare(mine, ref, *, colour_atol=1e-6):
    rgba, depth, cover = mine
    r_rgba, r_depth, r_cover, ambiguous, colour_ambiguous = ref
    clear = ~ambiguous
    assert clear.mean() > 0.8  # the comparison covers most of the image
    assert np.array_equal(cover[clear], r_cover[clear].astype(np.float32))
    assert np.array_equal(np.isfinite(depth[clear]), np.isfinite(r_depth[clear]))
    hit = clear & np.isfinite(r_depth)
    assert hit.sum() > 50
    np.testing.assert_allclose(depth[hit], r_depth[hit], rtol=1e-6)  # float32 rounding
    assert np.all(np.isinf(depth[~np.isfinite(r_depth) & clear]))
    ok = ~colour_ambiguous
    np.testing.assert_allclose(rgba[ok], r_rgba[ok], atol=colour_atol)
    return hit


# -- (1) against the ray caster -----------------------------------------------------------------------------
@pytest.mark.parametrize("seed, samples, background", [(0, 2, (0.62, 0.66, 0.72)), (1, 3, None), (2, 1, (0.1, 0.2, 0.3))])
def test_random_triangles_match_a_ray_caster(seed, samples, background):
    head = _random_head(seed)
    cam = _camera()
    mine = mesh_head_image(head, cam, samples=samples, background=background, **LAMBERT)
    hit = _compare(mine, _oracle_lambert(head, cam, samples, background))
    assert (mine[2] > 0).sum() > 200 and hit.sum() > 200


@pytest.mark.parametrize("samples", [2, 3])
def test_an_icosphere_matches_a_ray_caster(samples):
    v, f = icosphere(2)  # 320 faces, a closed outward mesh: the rasterizer skips its back faces
    head = Head(v * [0.25, 0.3, 0.28] + [0.02, -0.03, 0.0], f)
    cam = _camera()
    mine = mesh_head_image(head, cam, samples=samples, background=(0.62, 0.66, 0.72), **LAMBERT)
    _compare(mine, _oracle_lambert(head, cam, samples, (0.62, 0.66, 0.72)))
    assert mine[2].max() == 1.0 and mine[2].min() == 0.0


def test_the_lit_head_matches_a_ray_caster():
    head = _random_head(3)
    cam = _camera()
    dirs = np.array([[-0.3, 0.6, 0.8], [0.7, 0.1, 0.3]])
    power = np.array([3.0, 1.5])
    env = 0.19
    mine = mesh_head_lit(head, cam, samples=2, dirs=dirs, power=power, skin_rgb=(0.8, 0.58, 0.46), environment=env,
                         background=(0.18, 0.19, 0.21))
    ref = oracle(head, cam, 2, dirs, power / np.pi, (0.8, 0.58, 0.46), env, (0.18, 0.19, 0.21))
    _compare(mine, ref)


def test_a_tessellated_plane_has_no_cracks():
    """A tilted plane cut into triangles whose vertices and edges lie on the samples themselves
    (up to rounding): every sample is covered (shared edges leave no gap), at the plane's depth."""
    cam = Camera(eye=(0.0, 0.0, 1.0), target=(0.0, 0.0, 0.0), fov_y=50.0, width=40, height=32)
    normal, c = np.array([0.3, -0.2, 1.0]), -0.1  # the plane n . p = c, seen at a slant
    # a grid of vertices every half pixel on the sample positions (and 2 px beyond the image)
    gx, gy = np.meshgrid(np.arange(-2.0, 42.01, 0.5) + 0.25, np.arange(-2.0, 34.01, 0.5) + 0.25)
    pix = np.stack([gx.ravel(), gy.ravel()], axis=1)
    d = cam.unproject(pix, np.ones(len(pix))) - cam.eye  # rays with forward component 1
    t = (c - normal @ cam.eye) / (d @ normal)
    vertices = cam.eye + t[:, None] * d
    ny, nx = gx.shape
    k = np.arange(ny * nx).reshape(ny, nx)
    a, b, cc, dd = k[:-1, :-1].ravel(), k[:-1, 1:].ravel(), k[1:, :-1].ravel(), k[1:, 1:].ravel()
    flip = ((np.arange(ny - 1)[:, None] + np.arange(nx - 1)[None]) % 2).ravel() == 1  # both diagonals
    faces = np.concatenate([np.where(flip[:, None], np.stack([a, cc, b], 1), np.stack([a, cc, dd], 1)),
                            np.where(flip[:, None], np.stack([b, cc, dd], 1), np.stack([a, dd, b], 1))])
    rgba, depth, cover = mesh_head_image(Head(vertices, faces), cam, samples=2, background=None, **LAMBERT)
    assert np.all(cover == 1)
    off = np.array([0.25, 0.75])
    jj, ii = np.meshgrid(np.arange(40), np.arange(32))
    sx = np.broadcast_to(jj[..., None, None] + off[None, None, None, :], (32, 40, 2, 2)).reshape(32, 40, 4)
    sy = np.broadcast_to(ii[..., None, None] + off[None, None, :, None], (32, 40, 2, 2)).reshape(32, 40, 4)
    rays = cam.unproject(np.stack([sx, sy], -1), np.ones((32, 40, 4))) - cam.eye
    want = ((c - normal @ cam.eye) / (rays @ normal)).min(axis=-1)
    np.testing.assert_allclose(depth, want, rtol=1e-6)  # (the vertices are float32: 6e-8)
    assert want.max() > 1.2 * want.min()  # seen at a slant
    np.testing.assert_allclose(rgba[..., 0], rgba[0, 0, 0], atol=1e-4)  # a plane: one normal, one colour


# -- (2) against the analytic ellipsoid ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ellipsoids():
    v, f = icosphere(5)  # 20480 faces
    mesh = Head(v * PAPER_RADII, f)
    analytic = Head.ellipsoid(PAPER_RADII, rings=8, segments=8)  # drawn analytically: its mesh is unused
    return mesh, analytic


def _interior(cover_a, cover_b):
    full = (cover_a == 1) & (cover_b == 1)
    inner = full.copy()
    inner[1:-1, 1:-1] = full[1:-1, 1:-1] & full[:-2, 1:-1] & full[2:, 1:-1] & full[1:-1, :-2] & full[1:-1, 2:]
    inner[[0, -1], :] = inner[:, [0, -1]] = False
    return inner


def test_a_tessellated_ellipsoid_draws_like_the_analytic_one(ellipsoids):
    mesh, analytic = ellipsoids
    cam = Camera.paper(128, 128)
    shading = Shading()
    a_rgba, a_depth, a_cover = pipeline._background(analytic, cam, shading, 2)
    light = np.asarray(shading.light) / np.linalg.norm(shading.light)
    rgba, depth, cover = mesh_head_image(mesh, cam, samples=2, light=light, skin_rgb=shading.skin_color,
                                         ambient=shading.skin_ambient, diffuse=shading.skin_diffuse,
                                         background=shading.background)
    assert a_cover.sum() > 500
    assert np.abs(rgba - a_rgba).mean() < 1e-3
    assert np.abs(rgba - a_rgba).max() < 0.3  # silhouette pixels: a sample in or out
    assert abs(cover.sum() - a_cover.sum()) < 0.005 * a_cover.sum()
    assert np.abs(cover - a_cover).mean() < 2e-3
    assert np.array_equal(np.isfinite(depth), cover > 0)
    inner = _interior(cover, a_cover)
    assert inner.sum() > 500
    np.testing.assert_allclose(depth[inner], a_depth[inner], rtol=1.5e-4)  # the chords: up to 6e-5
    assert np.all(depth[inner] >= a_depth[inner] - 1e-6)  # the inscribed mesh lies inside the ellipsoid
    np.testing.assert_allclose(rgba[inner], a_rgba[inner], atol=1e-2)


def test_the_lit_tessellated_ellipsoid_draws_like_the_physical_one(ellipsoids):
    mesh, analytic = ellipsoids
    cam = Camera.paper(96, 96)
    model = PhysicalShading(shadows=False, lights=(((-0.2, 0.55, 0.85), 3.0), ((0.8, 0.2, -0.3), 1.0)))
    a_rgba, a_depth, a_cover = model.head_image(analytic, cam, 2, None)
    dirs, power = model.directional_lights()
    rgba, depth, cover = mesh_head_lit(mesh, cam, samples=2, dirs=dirs, power=power, skin_rgb=model.skin_color,
                                       environment=float(np.mean(model.environment)), background=model.background)
    assert np.abs(rgba - a_rgba).mean() < 2e-3 and np.abs(cover - a_cover).mean() < 2e-3
    inner = _interior(cover, a_cover)
    np.testing.assert_allclose(depth[inner], a_depth[inner], rtol=1.5e-4)
    np.testing.assert_allclose(rgba[inner], a_rgba[inner], atol=2e-2)


# -- (3) tiles -----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("samples", [2, 3])
def test_tiles_are_the_untiled_image_bit_for_bit(samples):
    v, f = icosphere(3)
    head = Head(v * [0.3, 0.35, 0.3], f)
    full = Camera(eye=(0.2, 0.3, 1.1), target=(0.0, 0.0, 0.0), fov_y=45.0, width=101, height=77)
    whole = mesh_head_image(head, full, samples=samples, background=None, **LAMBERT)
    assert (whole[2] > 0).mean() > 0.2 and (whole[2] == 0).any()
    for ya, yb in ((0, 29), (29, 50), (50, 77)):
        for xa, xb in ((0, 16), (16, 61), (61, 101)):
            part = mesh_head_image(head, full.tile(xa, ya, xb - xa, yb - ya), samples=samples, background=None,
                                   **LAMBERT)
            for got, want in zip(part, whole):
                assert np.array_equal(got, want[ya:yb, xa:xb])


# -- (4) the real head -----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def real_head():
    return load_head(HEAD)


def test_the_test_head_draws_lit_and_deterministic(real_head):
    cam = auto(real_head.vertices, 96, 96)
    bg = (0.62, 0.66, 0.72)
    rgba, depth, cover = mesh_head_image(real_head, cam, background=bg, **LAMBERT)
    again = mesh_head_image(real_head, cam, background=bg, **LAMBERT)
    for a, b in zip((rgba, depth, cover), again):
        assert np.array_equal(a, b)
    assert rgba.dtype == depth.dtype == cover.dtype == np.float32 and rgba.shape == (96, 96, 4)
    assert not np.isnan(rgba).any() and not np.isnan(depth).any()
    assert (cover == 1).sum() > 1000 and (cover == 0).sum() > 1000
    assert np.array_equal(np.isfinite(depth), cover > 0) and np.all(rgba[..., 3] == 1)
    # depth: camera depth of points of the head, which lies between its nearest and farthest vertex depth
    z = cam.world_to_camera(real_head.vertices)[:, 2]
    assert z.min() - 1e-6 <= depth[cover > 0].min() and depth[cover > 0].max() <= z.max() + 1e-6
    # lit: the skin's colour times a shade in [ambient, ambient + diffuse], somewhere near both ends
    shade = rgba[cover == 1][:, 0] / LAMBERT["skin_rgb"][0]
    assert shade.min() >= 0.25 - 1e-6 and shade.max() <= 1.0 + 1e-6 and np.ptp(shade) > 0.4
    # a transparent background: alpha is the cover, colour the opaque one less the background's part
    t_rgba, t_depth, t_cover = mesh_head_image(real_head, cam, background=None, **LAMBERT)
    assert np.array_equal(t_cover, cover) and np.array_equal(t_depth, depth)
    assert np.array_equal(t_rgba[..., 3], cover)
    np.testing.assert_allclose(t_rgba[..., :3] + (1 - cover)[..., None] * np.float32(bg), rgba[..., :3], atol=1e-6)


def test_the_lit_variant_is_the_lambert_one_with_its_light_scaled(real_head):
    cam = auto(real_head.vertices, 64, 64)
    a = mesh_head_image(real_head, cam, background=(0.18, 0.19, 0.21), **LAMBERT)
    b = mesh_head_lit(real_head, cam, dirs=[LAMBERT["light"]], power=[np.pi * LAMBERT["diffuse"]],
                      skin_rgb=LAMBERT["skin_rgb"], environment=LAMBERT["ambient"], background=(0.18, 0.19, 0.21))
    assert np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])
    np.testing.assert_allclose(a[0], b[0], atol=1e-6)


def test_nothing_to_draw_gives_the_background():
    cam = _camera(24, 20)
    bg = (0.62, 0.66, 0.72)
    behind = Head([[0, 0, 2.0], [0.1, 0, 2.0], [0, 0.1, 1.3]], [[0, 1, 2]])  # the eye is at z = 1.2
    flat = Head([[0, 0, 0], [0.1, 0.1, 0.1], [0.2, 0.2, 0.2]], [[0, 1, 2]])  # collinear
    empty = SimpleNamespace(vertices=np.zeros((0, 3)), faces=np.zeros((0, 3), np.int32))  # a mesh without faces
    for head in (behind, flat, empty):
        for background in (bg, None):
            rgba, depth, cover = mesh_head_image(head, cam, background=background, **LAMBERT)
            assert np.all(np.isinf(depth)) and np.all(cover == 0)
            want = np.float32([*bg, 1.0]) if background is not None else np.zeros(4, np.float32)
            assert np.all(rgba == want)


def test_bad_arguments_are_refused():
    head = _random_head(0)
    with pytest.raises(ValidationError):
        mesh_head_image(head, _camera(), samples=0, background=None, **LAMBERT)
    with pytest.raises(ValidationError):
        mesh_head_lit(head, _camera(), dirs=[[0, 0, 1]], power=[1.0, 2.0], skin_rgb=(1, 1, 1), environment=0.1,
                      background=None)
