"""Deep opacity maps (fhm.render.shadow) against the optical depth a box of random hair must have,
and the head's shadow against a brute-force ray test."""

import numpy as np
import pytest

import fhm
from fhm.render.shadow import BIAS_TEXELS, DeepOpacityMap, head_visibility


def _slab(n=4000, seed=0, width=2e-4, length=0.02, side=0.1, depth=0.04):
    """n straight hairs lying flat (normal to the light, which shines down -y), uniformly in a slab."""
    rng = np.random.default_rng(seed)
    centre = np.stack([rng.uniform(-side / 2, side / 2, n), rng.uniform(-depth, 0.0, n),
                       rng.uniform(-side / 2, side / 2, n)], axis=1)
    angle = rng.uniform(0, np.pi, n)
    d = np.stack([np.cos(angle), np.zeros(n), np.sin(angle)], axis=1) * (length / 2)
    pts = np.stack([centre - d, centre, centre + d], axis=1).astype(np.float32)
    return fhm.Strands(pts, widths=width), n * width * length / side**2  # total optical depth of the slab


def test_optical_depth_grows_through_the_slab_as_it_must():
    hair, total = _slab()
    dom = DeepOpacityMap(hair.flat_points, hair.widths, hair.offsets, light=(0, 1, 0), size=64, layers=32,
                         layer_depth=0.04 / 24, bias=0.0)  # the map itself, no shadow-acne bias
    rng = np.random.default_rng(1)
    xz = rng.uniform(-0.035, 0.035, (400, 2))  # away from the slab's sides
    for frac in (0.25, 0.5, 0.75, 1.0):
        q = np.stack([xz[:, 0], np.full(400, -0.04 * frac), xz[:, 1]], axis=1)
        tau = dom.optical_depth(q)
        assert tau.mean() == pytest.approx(total * frac, rel=0.12), frac
    above = np.stack([xz[:, 0], np.full(400, 0.05), xz[:, 1]], axis=1)
    np.testing.assert_array_equal(dom.transmittance(above), 1.0)  # nothing between them and the light
    below = above * [1, -2, 1]
    assert dom.transmittance(below).mean() == pytest.approx(np.exp(-total), rel=0.15)


def test_the_map_turns_with_the_light_and_is_deterministic():
    hair, total = _slab(seed=3)
    a = DeepOpacityMap(hair.flat_points, hair.widths, hair.offsets, light=(0, 1, 0), size=48)
    b = DeepOpacityMap(hair.flat_points, hair.widths, hair.offsets, light=(0, 1, 0), size=48)
    np.testing.assert_array_equal(a.cumulative, b.cumulative)
    side = DeepOpacityMap(hair.flat_points, hair.widths, hair.offsets, light=(1, 0, 0), size=48)
    q = np.array([[-0.09, -0.02, 0.0]])  # beside the slab: lit from +x, through 0.1 m of it edge-on
    assert side.optical_depth(q)[0] > a.optical_depth(q)[0] == 0.0


def test_head_visibility_is_a_ray_test_with_a_soft_edge():
    head = fhm.generate.paper(bundles=10).head
    rng = np.random.default_rng(5)
    light = np.array([-0.2, 0.55, 0.85])
    light /= np.linalg.norm(light)
    pts = head.ellipsoid_center + rng.uniform(-0.3, 0.3, (3000, 3))
    outside = np.linalg.norm((pts - head.ellipsoid_center) / head.ellipsoid_radii, axis=1) > 1.0
    pts = pts[outside]
    vis = head_visibility(pts, light, head)  # hard: a brute-force march along each ray
    t = np.linspace(0, 1.0, 4000)
    march = pts[:, None, :] + t[None, :, None] * light
    hit = (np.linalg.norm((march - head.ellipsoid_center) / head.ellipsoid_radii, axis=2) < 1.0).any(axis=1)
    np.testing.assert_array_equal(vis < 0.5, hit)
    soft = head_visibility(pts, light, head, soft=0.01)
    assert ((soft > 0) & (soft < 1)).any() and np.abs(soft - vis).max() <= 1.0


def test_the_bias_looks_points_up_nearer_the_light_by_exactly_its_length():
    hair, _ = _slab(seed=4)
    biased = DeepOpacityMap(hair.flat_points, hair.widths, hair.offsets, light=(0.3, 1, 0.2), size=48)
    exact = DeepOpacityMap(hair.flat_points, hair.widths, hair.offsets, light=(0.3, 1, 0.2), size=48, bias=0.0)
    assert biased.bias == pytest.approx(BIAS_TEXELS * biased.texel) and BIAS_TEXELS > 0  # the default
    towards = np.array([0.3, 1, 0.2]) / np.linalg.norm([0.3, 1, 0.2])
    q = np.random.default_rng(2).uniform([-0.04, -0.04, -0.04], [0.04, 0.0, 0.04], (500, 3))
    np.testing.assert_allclose(biased.optical_depth(q), exact.optical_depth(q + biased.bias * towards),
                               rtol=1e-4, atol=1e-5)
    assert (biased.optical_depth(q) <= exact.optical_depth(q) + 1e-5).all()  # never more shadow


# --------------------------------------------------------------------------------------------
# the hair as a medium for the sky: HairDensity
# --------------------------------------------------------------------------------------------
def _box_of_random_fibres(n=5000, seed=1, width=1e-3, length=0.02, side=0.1):
    """n straight fibres of random (isotropic) direction, centres uniform in a cube of ``side``."""
    rng = np.random.default_rng(seed)
    centre = rng.uniform(-side / 2, side / 2, (n, 3))
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pts = np.stack([centre - d * length / 2, centre + d * length / 2], axis=1)
    return pts, width


def _crossings(pts, width, origins, direction):
    """Brute force: how many fibres (segments pts[:, 0] -> pts[:, 1]) pass within width / 2 of each ray."""
    a, b = pts[:, 0], pts[:, 1]
    u = b - a
    out = np.zeros(len(origins))
    for k, o in enumerate(origins):  # the closest distance of a segment and a line
        w0 = a - o
        bb = u @ direction
        aa, cc = (u * u).sum(1), 1.0  # the direction is a unit vector
        dd, ee = (u * w0).sum(1), w0 @ direction
        den = aa * cc - bb * bb
        s = np.clip((bb * ee - cc * dd) / np.maximum(den, 1e-30), 0.0, 1.0)
        t = s * bb + ee  # the line's parameter nearest the segment's closest point
        gap = w0 + s[:, None] * u - t[:, None] * direction
        out[k] = (np.linalg.norm(gap, axis=1) < width / 2).sum()
    return out


def test_hair_density_counts_the_fibres_a_ray_crosses():
    """The grid's optical depth along a ray is the expected number of fibres it crosses: against a
    brute-force count over many rays through a box of isotropic random fibres."""
    from fhm.render.shadow import HairDensity

    pts, width = _box_of_random_fibres()
    strands = fhm.Strands(pts.astype(np.float32), widths=width)
    grid = HairDensity(strands.flat_points, strands.widths, strands.offsets, cells=24, max_hairs=None)
    rng = np.random.default_rng(2)
    for direction in (np.array([0.0, 0.0, 1.0]), np.array([0.6, 0.0, 0.8])):
        starts = np.concatenate([rng.uniform(-0.03, 0.03, (400, 2)), np.zeros((400, 1))], axis=1)
        origins = starts - 0.2 * direction  # from outside the box, through its middle
        brute = _crossings(pts, width, origins, direction)
        tau = grid.optical_depth(origins, direction[None])[:, 0]
        assert brute.mean() > 5  # enough fibres for the comparison to mean something
        assert tau.mean() == pytest.approx(brute.mean(), rel=0.1), (tau.mean(), brute.mean())


def test_the_sweep_is_the_march_and_the_sky_is_open_outside():
    from fhm.render.shadow import HairDensity, sphere_directions

    pts, width = _box_of_random_fibres(n=2000)
    strands = fhm.Strands(pts.astype(np.float32), widths=width)
    grid = HairDensity(strands.flat_points, strands.widths, strands.offsets, cells=20)
    dirs = sphere_directions(12)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0)
    assert np.abs(dirs.mean(axis=0)).max() < 0.05  # spread evenly
    swept = grid.sweep(dirs)
    cells = np.array([[10, 10, 10], [6, 12, 9], [14, 8, 11]])
    centres = grid.lo + (cells + 0.5) * grid.cell
    marched = HairDensity.optical_depth(grid, centres, dirs)  # sampled from half a cell out
    for c, m in zip(cells, marched):
        np.testing.assert_allclose(swept[:, c[0], c[1], c[2]], m, rtol=0.15, atol=0.3)
    assert (grid.optical_depth(np.array([[0.0, 0.0, 1.0]]), dirs) == 0).all()  # far outside: no hair
    assert np.array_equal(swept, grid.sweep(dirs))  # deterministic


def test_the_packed_map_is_looked_up_as_the_map_itself():
    """The physical light kernel's packed layout (each texel's front and layers together, stack_packed)
    gives the map's own optical depth (DeepOpacityMap.optical_depth) at any point, and the hair behind
    a point is the map's total there less it: the slab's total below its top, nothing below it."""
    import numba

    from fhm.render.hair._kernels import dom_packed
    from fhm.render.shadow import stack_packed

    hair, total = _slab(seed=6)
    dom = DeepOpacityMap(hair.flat_points, hair.widths, hair.offsets, light=(0.2, 1, 0.1), size=40, layers=8)
    frames, origins, inv_texels, packed, layer_depths, biases = stack_packed([dom])

    @numba.njit
    def look(q):
        out = np.empty((len(q), 2))
        for i in range(len(q)):
            out[i, 0], out[i, 1] = dom_packed(q[i, 0], q[i, 1], q[i, 2], frames[0], origins[0], inv_texels[0],
                                              packed[0], layer_depths[0], biases[0])
        return out

    q = np.random.default_rng(7).uniform([-0.06, -0.06, -0.06], [0.06, 0.02, 0.06], (600, 3))
    got = look(q)
    np.testing.assert_allclose(got[:, 0], dom.optical_depth(q), rtol=2e-5, atol=1e-6)
    light = np.array([0.2, 1, 0.1]) / np.linalg.norm([0.2, 1, 0.1])
    np.testing.assert_allclose(got[:, 0] + got[:, 1], dom.optical_depth(q - 1.0 * light), rtol=2e-5, atol=1e-6)
    top = look(np.array([[0.0, 0.05, 0.0], [0.0, -0.2, 0.0]]))
    assert top[0, 0] == 0.0 and top[0, 1] == pytest.approx(total, rel=0.3) and top[1, 1] == 0.0
