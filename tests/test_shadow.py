"""Deep opacity maps (fhm.render.shadow) against the optical depth a box of random hair must have,
and the head's shadow against a brute-force ray test."""

import numpy as np
import pytest

import fhm
from fhm.render.shadow import DeepOpacityMap, head_visibility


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
    assert biased.bias == pytest.approx(1.25 * biased.texel)  # BIAS_TEXELS texels by default
    towards = np.array([0.3, 1, 0.2]) / np.linalg.norm([0.3, 1, 0.2])
    q = np.random.default_rng(2).uniform([-0.04, -0.04, -0.04], [0.04, 0.0, 0.04], (500, 3))
    np.testing.assert_allclose(biased.optical_depth(q), exact.optical_depth(q + biased.bias * towards),
                               rtol=1e-4, atol=1e-5)
    assert (biased.optical_depth(q) <= exact.optical_depth(q) + 1e-5).all()  # never more shadow
