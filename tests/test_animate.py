"""Guide dynamics (fhm.animate): constraints hold, the rest pose is an equilibrium, wind blows the hair,
randomness follows the deformation, and the numba step matches its NumPy twin."""

from __future__ import annotations

import numpy as np
import pytest

import fhm
from fhm.animate import (
    DEFAULT_COLLISION_MARGIN,
    DEFAULT_VOLUME,
    DEFAULT_WIND,
    FIG9_RANDOMNESS_GAIN,
    WindField,
    _kernels,
    _reference,
    deformation,
    prepare,
    randomness_schedule,
    simulate,
    spread,
)
from fhm.animate.dynamics import COLLIDE_ITERATIONS, SEGMENT_SAMPLE_SPACING
from fhm.errors import LimitError, ValidationError

import naive


def subset(groom: fhm.Groom, idx, *, head: bool = True) -> fhm.Groom:
    """A Groom of some of ``groom``'s bundles (with_() cannot change the bundle count)."""
    return fhm.Groom(groom.guides[idx], groom.branch_count[idx], groom.thickness[idx], groom.randomness[idx],
                     groom.scalp_direction[idx], seed=groom.seed, hair_width=groom.hair_width,
                     head=groom.head if head else None)


@pytest.fixture(scope="module")
def paper():
    return fhm.generate.paper()


@pytest.fixture(scope="module")
def small(paper):
    return subset(paper, np.arange(0, paper.n_bundles, 6))


@pytest.fixture(scope="module")
def blown(small):
    return simulate(small, frames=21)


@pytest.fixture(scope="module")
def gale(small):
    return simulate(small, frames=25, wind=10 * np.asarray(DEFAULT_WIND))


def _segments(points):
    return np.linalg.norm(np.diff(np.asarray(points, np.float64), axis=-2), axis=-1)


# -- the result ------------------------------------------------------------------------------
def test_animation_shape_and_rest_frame(small, blown):
    assert isinstance(blown, fhm.Animation)
    assert blown.points.shape == (21, small.n_bundles, 20, 3) and blown.points.dtype == np.float32
    assert blown.randomness.shape == (21, small.n_bundles) and blown.randomness.dtype == np.float32
    assert blown.fps == 24.0 and blown.start_frame == 1.0
    np.testing.assert_array_equal(blown.points[0], small.guides)  # frame 0 is the rest pose
    np.testing.assert_array_equal(blown.points[:, :, 0], np.broadcast_to(small.guides[:, 0], blown.points[:, :, 0].shape))
    assert simulate(small, frames=1).n_frames == 1


@pytest.mark.parametrize("anim", ["blown", "gale"])
def test_segment_lengths_preserved(anim, request, small):
    seg = _segments(request.getfixturevalue(anim).points)
    assert np.abs(seg / _segments(small.guides) - 1.0).max() < 0.01


@pytest.mark.parametrize("anim", ["blown", "gale"])
def test_no_head_penetration(anim, request, small):
    level = small.head.ellipsoid_level(request.getfixturevalue(anim).points)
    assert level.min() >= 1.0 - 1e-6


def test_zero_wind_is_an_equilibrium(paper):
    anim = simulate(paper, frames=100, wind=(0.0, 0.0, 0.0))
    shift = np.linalg.norm(anim.points.astype(np.float64) - paper.guides, axis=-1)
    assert shift.max() < 1e-4  # 0.1 mm over 100 frames (in fact exactly at rest)
    np.testing.assert_array_equal(anim.randomness, np.broadcast_to(paper.randomness, anim.randomness.shape))


def test_wind_from_the_left_blows_to_the_right(small, blown):
    tips = blown.points[:, :, -1].astype(np.float64)
    dx = tips[:, :, 0] - tips[0, :, 0]
    assert dx[10].mean() > 0.03 and dx[20].mean() > 0.03  # centimetres to the right (+X)
    assert (dx[20] > 0).mean() > 0.9
    left = simulate(small, frames=11, wind=(-4.0, 0.0, 0.0))
    assert (left.points[10, :, -1, 0] - small.guides[:, -1, 0]).mean() < -0.03


def test_strong_wind_keeps_velocities_bounded(gale):
    p = gale.points.astype(np.float64)
    assert np.isfinite(p).all()
    speed = np.linalg.norm(np.diff(p, axis=0), axis=-1) * gale.fps
    assert speed.max() < 20.0  # m/s: hair in a gale, not an explosion
    assert np.abs(p).max() < 1.0  # still attached: within a metre of the head


def test_bit_identical_reruns(small, blown):
    again = simulate(small, frames=21)
    np.testing.assert_array_equal(again.points, blown.points)
    np.testing.assert_array_equal(again.randomness, blown.randomness)
    other = simulate(small, frames=21, seed=small.seed + 1)  # another wind field
    assert not np.array_equal(other.points, blown.points)


def test_pack_guides_layout(small):
    """The per-guide constants in the kernel's chunked layout: guide b at chunk b // CHUNK_GUIDES, lane
    b % CHUNK_GUIDES; the last chunk padded with copies of the last guide."""
    dyn = prepare(small)
    pack, w, b = dyn.pack, _kernels.CHUNK_GUIDES, small.n_bundles
    assert pack.shape == (-(-b // w), 20, _kernels.PACK_ROWS + dyn.phase.shape[2], w) and pack.flags.c_contiguous
    lanes = pack.transpose(0, 3, 1, 2).reshape(-1, 20, pack.shape[2])
    np.testing.assert_array_equal(lanes[:b, :, 0:3], dyn.rest)
    np.testing.assert_array_equal(lanes[:b, :, 3], dyn.amp)
    np.testing.assert_array_equal(lanes[:b, :, 4], dyn.restore)
    np.testing.assert_array_equal(lanes[:b, :-1, 5], dyn.seglen)
    np.testing.assert_array_equal(lanes[:b, :-2, 6], dyn.bendlen)
    np.testing.assert_array_equal(lanes[:b, :, _kernels.PACK_ROWS:], dyn.phase)
    np.testing.assert_array_equal(lanes[b:], np.broadcast_to(lanes[b - 1], lanes[b:].shape))


def test_step_does_not_depend_on_threads_or_splat_slabs(small):
    """The frame is the same on one thread and on all of them, and for any split of the volume grid's splat."""
    import numba

    base = simulate(small, frames=6)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        one = simulate(small, frames=6)
    finally:
        numba.set_num_threads(threads)
    np.testing.assert_array_equal(one.points, base.points)
    dyn = prepare(small)
    out = np.empty(small.guides.shape, np.float32)
    for _ in range(4):
        dyn.step(out)
    frames = []
    for slabs in (1, 2, 5):
        d = prepare(small)
        d.x[:], d.v[:], d.frame = dyn.x, dyn.v, dyn.frame
        o = np.empty_like(out)
        _kernels.step_frame_parallel(d.x, d.v, d.pack, d.wind, d.table(d.frame + 1), d.dt, d.bend_stiffness,
                                     d.ftl_damping, d.decay, d.center, d.radii, d.collide, COLLIDE_ITERATIONS, o,
                                     d.shift, d.volume,
                                     d.volume_friction, d.rest_density, d.origin, d.inv_h, d.box, d.grid, d.sdf_grid,
                                     d.sdf_origin, d.sdf_spacing, d.sdf_collide, d.margin, SEGMENT_SAMPLE_SPACING,
                                     d.sdf_bound, slabs)
        frames.append((o, d.x.copy(), d.v.copy()))
    for o, x, v in frames[1:]:
        np.testing.assert_array_equal(o, frames[0][0])
        np.testing.assert_array_equal(x, frames[0][1])
        np.testing.assert_array_equal(v, frames[0][2])
    assert np.abs(frames[0][1] - dyn.x).max() > 1e-4  # the frame did move them


def test_bundles_are_independent_without_the_volume_term(small):
    idx = np.arange(3, small.n_bundles, 7)
    whole = simulate(small, frames=21, volume=0.0)
    part = simulate(subset(small, idx), frames=21, volume=0.0)
    np.testing.assert_array_equal(part.points, whole.points[:, idx])
    coupled = simulate(subset(small, idx), frames=21)  # the volume term couples them
    assert not np.array_equal(coupled.points, simulate(small, frames=21).points[:, idx])


def test_without_ellipsoid_head_guides_move_freely(small):
    anim = simulate(subset(small, np.arange(small.n_bundles), head=False), frames=8, wind=(8.0, 0.0, 0.0))
    assert np.isfinite(anim.points).all()
    assert np.abs(_segments(anim.points) / _segments(small.guides) - 1).max() < 1e-4


def test_progress_is_called_with_frames_done(small):
    done = []
    simulate(small, frames=5, progress=done.append)
    assert done == [1, 2, 3, 4, 5]


# -- randomness schedule ---------------------------------------------------------------------
def test_randomness_constant_without_gain(small, blown):
    np.testing.assert_array_equal(blown.randomness, np.broadcast_to(small.randomness, blown.randomness.shape))


def test_randomness_grows_with_deformation(small, blown):
    anim = simulate(small, frames=21, randomness_gain=FIG9_RANDOMNESS_GAIN)
    np.testing.assert_array_equal(anim.points, blown.points)
    d = deformation(anim.points, small.guides)
    assert d[0].max() == 0.0 and d[10].mean() > 0.05
    want = small.randomness * (1.0 + FIG9_RANDOMNESS_GAIN * d)
    np.testing.assert_allclose(anim.randomness, want, rtol=1e-6)
    ratio = anim.randomness[1:] / small.randomness
    order = np.argsort(d[1:].ravel(), kind="stable")
    assert (np.diff(ratio.ravel()[order]) >= -1e-6).all()  # monotone in the deformation
    assert np.median(ratio[9]) > 2.0 and np.median(ratio[19]) > 2.0  # frames 10 and 20: clearly visible


def test_randomness_schedule_formula():
    r = randomness_schedule([0.02, 0.04], [[0.0, 0.0], [0.1, 0.5]], 10.0)
    np.testing.assert_allclose(r, [[0.02, 0.04], [0.04, 0.24]], rtol=1e-6)
    np.testing.assert_array_equal(randomness_schedule([0.02, 0.04], [[0.3, 0.7]], 0.0), np.float32([[0.02, 0.04]]))
    with pytest.raises(ValidationError, match="randomness_gain"):
        randomness_schedule([0.02], [[0.1]], -1.0)


def test_deformation_measure():
    rest = np.zeros((1, 3, 3))
    rest[0, :, 1] = [0.0, -1.0, -2.0]  # a 2 m guide
    moved = rest + np.array([0.0, 0.3, 0.6])[None, :, None] * np.array([1.0, 0.0, 0.0])
    np.testing.assert_allclose(deformation(moved, rest), [0.3 / 2.0])
    np.testing.assert_array_equal(deformation(rest, rest), [0.0])


# -- wind field ------------------------------------------------------------------------------
def test_wind_field_terms(small):
    plain = WindField((3.0, 0.0, 0.0), gust=0.0, variation=0.0, onset=0.0, ramp=0.0)
    a = plain.acceleration(small.guides, 0.5)
    np.testing.assert_array_equal(a[:, 0], 0.0)  # not at the root
    np.testing.assert_allclose(a[:, 1:], np.broadcast_to([3.0, 0.0, 0.0], a[:, 1:].shape))
    field = WindField((0.0, 0.0, -2.0), seed=3)
    b = field.acceleration(small.guides, 0.7)
    assert np.abs(b[..., :2]).max() == 0.0 and (b[..., 2] <= 0).all()  # constant direction
    mag = -b[:, 1:, 2]
    assert mag.std() > 0.05 * mag.mean()  # varies over the head and along the guides
    np.testing.assert_array_equal(b, WindField((0.0, 0.0, -2.0), seed=3).acceleration(small.guides, 0.7))
    assert not np.array_equal(b, field.acceleration(small.guides, 0.2))  # gusts vary in time
    np.testing.assert_array_equal(field.acceleration(small.guides, 0.0), 0.0)  # onset: calm at the rest frame


# -- numba kernel against the NumPy reference ------------------------------------------------
def _random_guides(rng, head, bundles=40, points=12):
    """Random-walk guides whose roots sit just outside the head ellipsoid, some crossing it."""
    u = rng.normal(size=(bundles, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    radii = np.asarray(head.ellipsoid_radii, np.float64)
    root = u * radii * 1.003
    steps = rng.normal(scale=0.01, size=(bundles, points - 1, 3)) + 0.004 * u[:, None]
    guides = np.concatenate([root[:, None], root[:, None] + np.cumsum(steps, axis=1)], axis=1)
    normal = u / radii**2
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    return fhm.Groom(guides, np.full(bundles, 3), np.full(bundles, 0.002), np.full(bundles, 0.05), normal, seed=7,
                     head=head)


@pytest.mark.parametrize("bend", [0.0, 0.5])
def test_kernel_matches_numpy_reference(bend):
    rng = np.random.default_rng(11)
    groom = _random_guides(rng, fhm.Head.ellipsoid((0.075, 0.095, 0.09), rings=6, segments=8))
    kw = dict(wind=(6.0, 2.0, -3.0), substeps=5, bend_stiffness=bend)
    fast, slow = prepare(groom, **kw), prepare(groom, **kw)
    fast.v[:, 1:] = slow.v[:, 1:] = rng.normal(scale=0.3, size=fast.v[:, 1:].shape)  # start moving
    a = np.empty(groom.guides.shape, np.float32)
    b = np.empty_like(a)
    for _ in range(4):
        fast.step(a)
        slow.step(b, reference=True)
        np.testing.assert_allclose(a, b, rtol=0, atol=2e-6)
    np.testing.assert_allclose(fast.x, slow.x, rtol=0, atol=1e-6)
    np.testing.assert_allclose(fast.v, slow.v, rtol=0, atol=1e-3)
    assert np.abs(a - groom.guides).max() > 1e-3  # they did move
    assert groom.head.ellipsoid_level(a).min() >= 1.0 - 1e-6


# -- validation ------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, attribute", [
    (dict(frames=0), "frames"),
    (dict(frames=2.5), "frames"),
    (dict(frames=10**6), "frames"),
    (dict(wind=(np.nan, 0.0, 0.0)), "wind"),
    (dict(wind=(1.0, 0.0)), "wind"),
    (dict(wind="east"), "wind"),
    (dict(fps=0.0), "fps"),
    (dict(substeps=0), "substeps"),
    (dict(randomness_gain=-1.0), "randomness_gain"),
    (dict(randomness_gain=np.inf), "randomness_gain"),
    (dict(gust=-0.1), "gust"),
    (dict(seed=-1), "seed"),
    (dict(bend_stiffness=2.0), "bend_stiffness"),
    (dict(damping=-1.0), "damping"),
    (dict(progress=3), "progress"),
    (dict(volume=-1.0), "volume"),
    (dict(volume=np.nan), "volume"),
    (dict(volume_friction=1.5), "volume_friction"),
    (dict(volume_cell=0.0), "volume_cell"),
    (dict(volume_cell=1e-4), "volume_cell"),  # too many cells for the groom's reach
    (dict(wind_model="breeze"), "wind_model"),
    (dict(wind=WindField(), wind_model="constant"), "wind_model"),
])
def test_invalid_arguments(small, kwargs, attribute):
    with pytest.raises(ValidationError) as info:
        simulate(small, **{"frames": 3, **kwargs})
    assert info.value.attribute == attribute


def test_frame_cap_is_a_limit_error(small, monkeypatch):
    monkeypatch.setattr(fhm.model.limits, "MAX_POINTS", 10 * small.n_bundles * 20)
    with pytest.raises(LimitError):
        simulate(small, frames=11)


def test_zero_length_segment_and_non_groom(small):
    g = small.guides.copy()
    g[2, 5] = g[2, 4]
    with pytest.raises(ValidationError, match="zero-length"):
        simulate(small.with_(guides=g), frames=2)
    with pytest.raises(ValidationError, match="Groom"):
        simulate(small.guides, frames=2)


# -- collision of whole segments -------------------------------------------------------------
def _pressed_guides(rng, head, bundles=30, points=12):
    """Guides rooted just off the head that lie along it (tangent walks), so the wind presses them onto it."""
    radii = np.asarray(head.ellipsoid_radii, np.float64)
    u = rng.normal(size=(bundles, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    tangent = np.cross(u, rng.normal(size=(bundles, 3)))
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    s = np.linspace(0.0, 0.25, points)
    ang = s / radii.mean()
    pts = (np.cos(ang)[None, :, None] * u[:, None] + np.sin(ang)[None, :, None] * tangent[:, None]) * radii * 1.02
    normal = u / radii**2
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    return fhm.Groom(pts, np.full(bundles, 3), np.full(bundles, 0.002), np.full(bundles, 0.05), normal, seed=5,
                     head=head)


def _segments_inside(points, head, margin=0.0):
    """Segments of (..., P, 3) polylines with a point inside the head ellipsoid (grown by ``margin``),
    by the exact minimum of each segment's level (tests/naive.py)."""
    c = np.asarray(head.ellipsoid_center, np.float64)
    r = np.asarray(head.ellipsoid_radii, np.float64) + margin
    pts = np.asarray(points, np.float64).reshape(-1, points.shape[-2], 3)
    count = 0
    for line in pts:
        for i in range(len(line) - 1):
            count += naive.segment_min_level(line[i], line[i + 1], c, r)[1] < 1.0
    return count


def test_segment_out_matches_oracle_and_touches_the_ellipsoid():
    rng = np.random.default_rng(3)
    c, r = np.array([0.01, -0.02, 0.0]), np.array([0.075, 0.095, 0.09])
    turned = 0
    for _ in range(2000):
        a = c + r * rng.normal(size=3) * rng.uniform(0.3, 0.7)
        a = c + (a - c) / np.sqrt((((a - c) / r) ** 2).sum()) * rng.uniform(1.0, 1.3)  # a on or outside
        b = a + rng.normal(size=3) * rng.uniform(0.005, 0.1)
        length = float(np.linalg.norm(b - a))
        got = np.array(_kernels._segment_out(*a, *b, length, c, r, 1.0 / r)[:3])
        want = naive.segment_out(a, b, c, r)
        ref = _reference._segment_out(a[None], b[None], length, c, r, 1.0 / r)[0]
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ref, want, rtol=0, atol=1e-12)
        t, low = naive.segment_min_level(a, got, c, r)
        assert low >= 1.0 - 1e-9 or t == 1.0  # nothing of it inside, but an end point inside (the point test's)
        assert abs(np.linalg.norm(got - a) - length) < 1e-12
        turned += not np.array_equal(got, b)
    assert turned > 200  # the random segments do cut through the ellipsoid


def test_tangent_cone_turn_is_shared_with_branch_expansion():
    """One tangent-cone turn (fhm.generate._kernels.tangent_cone_turn) for the guide dynamics and branch
    expansion: both turn a dipping segment onto the same ray, the dynamics to the given length, expansion
    keeping the segment's own; a segment clear of the ellipsoid is left alone by both."""
    from fhm.generate import _kernels as gk

    rng = np.random.default_rng(5)
    c, r = np.array([0.01, -0.02, 0.0]), np.array([0.075, 0.095, 0.09])
    turned = 0
    for _ in range(500):
        a = c + r * rng.normal(size=3) * rng.uniform(0.3, 0.7)
        a = c + (a - c) / np.sqrt((((a - c) / r) ** 2).sum()) * rng.uniform(1.0, 1.3)
        b = a + rng.normal(size=3) * rng.uniform(0.005, 0.1)
        length = 0.02
        w0, w1, w2, dips = gk.tangent_cone_turn(*a, *b, c, r, 1.0 / r)
        anim = _kernels._segment_out(*a, *b, length, c, r, 1.0 / r)
        expand = gk._segment_out(*a, *b, c, r, 1.0 / r)
        assert anim[3] == expand[3] == dips
        if not dips:
            assert (w0, w1, w2) == (0.0, 0.0, 0.0)
            np.testing.assert_array_equal(anim[:3], b)
            np.testing.assert_array_equal(expand[:3], b)
            continue
        turned += 1
        w = np.array([w0, w1, w2]) / np.linalg.norm([w0, w1, w2])
        ua, ue = np.array(anim[:3]) - a, np.array(expand[:3]) - a
        np.testing.assert_allclose(ua / np.linalg.norm(ua), w, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ue / np.linalg.norm(ue), w, rtol=0, atol=1e-12)
        assert abs(np.linalg.norm(ua) - length) < 1e-15
        assert abs(np.linalg.norm(ue) - np.linalg.norm(b - a)) < 1e-15
    assert turned > 50


def test_no_segment_inside_the_head_pressed_hair():
    head = fhm.Head.ellipsoid((0.075, 0.095, 0.09), rings=6, segments=8)
    groom = _pressed_guides(np.random.default_rng(4), head)
    assert _segments_inside(groom.guides, head) == 0
    anim = simulate(groom, frames=16, wind=(0.0, -30.0, 0.0), volume=0.0)
    assert _segments_inside(anim.points, head) == 0  # not one segment, not one frame
    assert _segments_inside(anim.points, head, margin=0.9e-4) == 0  # even the 0.1 mm margin holds (float32 aside)
    mid = 0.5 * (anim.points[:, :, 1:] + anim.points[:, :, :-1])
    assert head.ellipsoid_level(mid).min() < 1.01  # it does lie on the head
    assert np.abs(_segments(anim.points) / _segments(groom.guides) - 1.0).max() < 1e-3


@pytest.mark.parametrize("volume", [0.0, DEFAULT_VOLUME])
def test_kernel_matches_numpy_reference_on_pressed_hair(volume):
    head = fhm.Head.ellipsoid((0.075, 0.095, 0.09), rings=6, segments=8)
    groom = _pressed_guides(np.random.default_rng(8), head)
    kw = dict(wind=(3.0, -20.0, 5.0), substeps=4, volume=volume, volume_friction=0.2 if volume else 0.0,
              volume_cell=0.01)
    fast, slow = prepare(groom, **kw), prepare(groom, **kw)
    a = np.empty(groom.guides.shape, np.float32)
    b = np.empty_like(a)
    for _ in range(5):
        fast.step(a)
        slow.step(b, reference=True)
        np.testing.assert_allclose(a, b, rtol=0, atol=2e-6)
    np.testing.assert_allclose(fast.x, slow.x, rtol=0, atol=1e-6)
    assert _segments_inside(a, head) == 0


def test_volume_grid_kernel_matches_numpy():
    rng = np.random.default_rng(12)
    x = rng.normal(scale=0.05, size=(40, 9, 3))
    v = rng.normal(size=x.shape)
    origin, inv_h = np.array([-0.3, -0.3, -0.3]), 1.0 / 0.015
    box = np.zeros(6, np.int64)
    grid = np.zeros((4, _kernels.grid_box(x, origin, inv_h, box)))
    _kernels.splat(x, v, origin, inv_h, box, grid, True)
    rho, g, mass, mom = _reference.density_sample(x.reshape(-1, 3), v.reshape(-1, 3), origin, inv_h,
                                                  _reference.grid_box(x, origin, inv_h))
    got = np.array([_kernels._sample(*p, origin, inv_h, box, grid)[:4] for p in x.reshape(-1, 3)])
    np.testing.assert_allclose(got[:, 0], rho, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[:, 1:], g, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(grid[0].sum(), x.shape[0] * x.shape[1])  # unit mass per point
    # the gradient is that of the others' density: a finite difference of the field without the point
    p = x[3, 4]
    h = 1e-7
    others = np.delete(x.reshape(-1, 3), 3 * 9 + 4, axis=0)
    whole_box = _reference.grid_box(x, origin, inv_h)

    def field(q):
        return _reference.density_sample(np.vstack([others, q[None]]), np.zeros((len(others) + 1, 3)), origin,
                                         inv_h, whole_box)[0][-1]

    for axis in range(3):
        e = np.zeros(3)
        e[axis] = h
        fd = (field(p + e) - field(p - e)) / (2 * h)
        assert abs(fd - got[3 * 9 + 4, 1 + axis]) < 1e-4 * max(1.0, abs(fd))


def test_splat_in_slabs_is_the_serial_splat():
    """The frame's splat runs in slabs along x, one per thread: every split gives the serial grid bit for bit
    (each cell adds its points in their order)."""
    rng = np.random.default_rng(21)
    x = rng.normal(scale=0.05, size=(37, 11, 3))
    v = rng.normal(size=x.shape)
    origin, inv_h = np.array([-0.3, -0.3, -0.3]), 1.0 / 0.015
    box = np.zeros(6, np.int64)
    cells = _kernels.grid_box(x, origin, inv_h, box)
    for velocity in (False, True):
        serial = np.full((4, cells + 5), np.nan)  # cells past the box are not touched
        _kernels.splat(x, v, origin, inv_h, box, serial, velocity)
        rows = 4 if velocity else 1  # without velocity the momentum rows are not touched either
        assert np.isfinite(serial[:rows, :cells]).all() and np.isnan(serial[:, cells:]).all()
        assert np.isnan(serial[rows:]).all()
        assert serial[0, :cells].sum() == pytest.approx(x.shape[0] * x.shape[1])
        for parts in (1, 2, 3, 7, int(box[3])):
            grid = np.full_like(serial, np.nan)
            for t in range(parts):
                _kernels.splat_slab(x, v, origin, inv_h, box, grid, velocity, t * box[3] // parts,
                                    (t + 1) * box[3] // parts)
            np.testing.assert_array_equal(grid, serial)


def test_volume_zero_is_the_independent_model_and_rest_is_an_equilibrium(paper, small):
    off = prepare(small, volume=0.0)
    assert off.grid.size == 4  # no grid at all
    anim = simulate(paper, frames=12, wind=(0.0, 0.0, 0.0))  # the default volume term is on
    np.testing.assert_array_equal(anim.points, np.broadcast_to(paper.guides, anim.points.shape))


def test_volume_term_keeps_bundles_apart(paper):
    """The spread statistic: under a gale the independent guides pile up (crowded points: twice the
    neighbours of other guides they had at rest); the volume term cuts that share and the tail."""
    gale = (12.0, 0.0, -2.0)
    free = simulate(paper, frames=21, wind=gale, volume=0.0)
    kept = simulate(paper, frames=21, wind=gale)
    s_free = spread(free.points[20], paper.guides)
    s_kept = spread(kept.points[20], paper.guides)
    assert s_kept["crowded_fraction"] < 0.8 * s_free["crowded_fraction"]
    assert s_kept["crowding_p99"] < s_free["crowding_p99"]
    assert s_kept["tip_spread"] > s_free["tip_spread"]  # the tips move less alike
    rest = spread(paper.guides, paper.guides)
    assert rest["crowded_fraction"] == 0.0 and rest["crowding_p99"] == 1.0 and rest["tip_spread"] == 0.0
    with pytest.raises(ValidationError) as info:
        spread(paper.guides[:10], paper.guides)
    assert info.value.attribute == "points"


# -- wind models -------------------------------------------------------------------------------
def test_wind_models(small):
    const = WindField.named("constant", (5.0, 0.0, 1.0), seed=3)
    assert const.model == "constant" and WindField.named("gusty", seed=3).model == "gusty"
    assert WindField().model == "gusty"
    for t in (0.3, 0.9, 2.0):  # the same acceleration at every non-root point, at every time after the onset
        a = const.acceleration(small.guides, t)
        np.testing.assert_allclose(a[:, 1:], np.broadcast_to([5.0, 0.0, 1.0], a[:, 1:].shape), rtol=1e-12)
    gusty = WindField.named("gusty", (5.0, 0.0, 1.0), seed=3)
    assert gusty == WindField((5.0, 0.0, 1.0), seed=3)  # gusty is today's field
    g = gusty.acceleration(small.guides, 0.9)[:, 1:, 0]
    assert g.std() > 0.05 * g.mean()
    c = simulate(small, frames=6, wind=(5.0, 0.0, 1.0), wind_model="constant")
    d = simulate(small, frames=6, wind=const)
    np.testing.assert_array_equal(c.points, d.points)
    np.testing.assert_array_equal(simulate(small, frames=6, wind_model="gusty").points, simulate(small, frames=6).points)
    assert not np.array_equal(c.points, simulate(small, frames=6, wind=(5.0, 0.0, 1.0)).points)


def _min_segment_levels(points, center, radii):
    """Exact minimum of the ellipsoid level over every segment of (N, P, 3) polylines (vectorised
    tests/naive.segment_min_level)."""
    y = (np.asarray(points, np.float64) - center) / radii
    a, d = y[:, :-1], np.diff(y, axis=1)
    dd = (d * d).sum(-1)
    t = np.clip(-(a * d).sum(-1) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    m = a + t[..., None] * d
    return (m * m).sum(-1)


@pytest.mark.slow
def test_no_rendered_hair_inside_the_head(paper):
    """Issue 19: no segment of any guide (every frame), object-space branch hair (frames 10, 20, 60, 100) or
    screen-space branch hair (frames 40, 70, 100) of the paper groom has a point inside the head ellipsoid, in
    the default wind and in a gale, 100 frames."""
    c = paper.head.ellipsoid_center.astype(np.float64)
    r = paper.head.ellipsoid_radii.astype(np.float64)
    for wind in (None, (12.0, 0.0, -2.0)):
        anim = simulate(paper, frames=101, wind=wind)
        guides = _min_segment_levels(anim.points.reshape(-1, 20, 3), c, r)
        assert (guides < 1.0).sum() == 0
        for f in (10, 20, 60, 100):
            hairs = fhm.generate.expand_points(anim.frame(f))
            assert (_min_segment_levels(hairs, c, r) < 1.0).sum() == 0, f
        for f in (40, 70, 100):  # the paper's screen-space branches too, beyond Figs. 7-9's frames 10 and 20
            hairs = fhm.generate.expand_points(anim.frame(f), space="screen", camera=fhm.camera.Camera.paper())
            assert (_min_segment_levels(hairs, c, r) < 1.0).sum() == 0, ("screen", f)
    # the check itself sees what the point-only collision let through: chords between points
    free = fhm.generate.expand_points(anim.frame(100), collide=False)
    assert (_min_segment_levels(free, c, r) < 1.0).sum() > 1000


def test_cli_wind_model(small, tmp_path, capfd):
    from fhm.cli import main

    src = fhm.io.save(small, tmp_path / "small.usdc")
    for model in ("constant", "gusty"):
        assert main(["animate", str(src), "-o", str(tmp_path / f"{model}.usdc"), "--frames", "4", "--wind-model", model,
                     "-q"]) == 0
        got = fhm.io.load(tmp_path / f"{model}.usdc")
        want = simulate(small, frames=4, wind_model=model, start_frame=0.0)
        np.testing.assert_array_equal(got.points, want.points)
    assert not np.array_equal(fhm.io.load(tmp_path / "constant.usdc").points, fhm.io.load(tmp_path / "gusty.usdc").points)
    capfd.readouterr()
    with pytest.raises(SystemExit) as info:
        main(["animate", str(src), "-o", str(tmp_path / "x.usdc"), "--wind-model", "breeze"])
    assert info.value.code == 2 and "--wind-model" in capfd.readouterr().err
    with pytest.raises(SystemExit) as info:
        main(["animate", "--help"])
    assert "the paper's Fig. 7 wind" in capfd.readouterr().out
    assert main(["animate", str(src), "-o", str(tmp_path / "x.usdc"), "--volume", "-1"]) == 2
    assert "--volume must be in" in capfd.readouterr().err


# -- collision against a mesh head, through its signed distance field ------------------------------------
HEAD_MESH = __import__("pathlib").Path(__file__).parent / "data" / "heads" / "head.ply"


@pytest.fixture(scope="module")
def mesh_head():
    return fhm.model.load_head(HEAD_MESH)


@pytest.fixture(scope="module")
def mesh_sdf(mesh_head):
    return fhm.generate.signed_distance_field(mesh_head)


@pytest.fixture(scope="module")
def mesh_groom(mesh_head, mesh_sdf):
    return fhm.generate.mesh_groom(mesh_head, seed=3, bundles=300, hairs=3000, sdf=mesh_sdf)


def _kernel_samples(points, spacing=None):
    """The interior segment samples the mesh collision tests (t = k / (n + 1), n from the segment length), or
    ``spacing`` evenly spaced ones per segment, of (..., P, 3) polylines, as (M, 3)."""
    pts = np.asarray(points, np.float64)
    a, b = pts[..., :-1, :], pts[..., 1:, :]
    length = np.linalg.norm(b - a, axis=-1)
    if spacing is None:
        n = np.clip(np.ceil(length / SEGMENT_SAMPLE_SPACING).astype(np.int64) - 1, 1, _kernels.MAX_SEGMENT_SAMPLES)
    else:
        n = np.full(length.shape, spacing)
    out = [(a + (k / (n + 1.0))[..., None] * (b - a))[k <= n] for k in range(1, int(n.max()) + 1)]
    return np.concatenate(out)


def test_mesh_collision_field_is_conservative_on_the_surface(mesh_head, mesh_sdf, mesh_groom):
    dyn = prepare(mesh_groom, sdf=mesh_sdf)
    assert dyn.sdf_collide and not dyn.collide and dyn.sdf is mesh_sdf
    v = mesh_head.vertices.astype(np.float64)
    field = fhm.generate.SignedDistanceField(dyn.sdf_grid, mesh_sdf.origin, mesh_sdf.spacing)
    assert mesh_sdf.distance(v).max() > 3e-4  # the plain field over-estimates at the ears' sharp vertices
    assert field.distance(v).max() <= 1e-7  # the collision field does not
    assert (dyn.sdf_grid <= mesh_sdf.grid).all()
    far = np.abs(mesh_sdf.grid) > 2 * mesh_sdf.spacing  # only the cells at the surface change, and by little
    np.testing.assert_array_equal(dyn.sdf_grid[far], mesh_sdf.grid[far])
    assert (mesh_sdf.grid - dyn.sdf_grid).max() < 1e-3
    assert prepare(mesh_groom).sdf_seconds > 0  # built when not given


def test_kernel_sdf_lookups_are_generates(mesh_sdf):
    """The dynamics' look-ups (on the flattened grid, the distance alone or with the gradient) are
    fhm.generate's sdf_lookup_xyz bit for bit: inside the grid, on its nodes and faces, and outside it."""
    from fhm.generate._kernels import sdf_lookup_xyz

    rng = np.random.default_rng(9)
    grid = np.ascontiguousarray(mesh_sdf.grid, np.float32)
    origin, h = np.asarray(mesh_sdf.origin, np.float64), float(mesh_sdf.spacing)
    top = origin + h * (np.asarray(grid.shape) - 1)
    pts = np.concatenate([rng.uniform(origin - 0.02, top + 0.02, size=(3000, 3)),  # some outside the box
                          origin + h * rng.integers(0, grid.shape, size=(200, 3)),  # grid nodes
                          np.column_stack([np.full(100, top[0]), rng.uniform(origin[1:], top[1:], size=(100, 2))])])
    flat = grid.reshape(-1)
    outside = 0
    for q in pts:
        want = sdf_lookup_xyz(grid, origin, h, *q)
        assert _kernels.sdf_lookup(flat, *grid.shape, origin, h, *q) == want
        assert _kernels.sdf_distance(flat, *grid.shape, origin, h, *q) == want[0]
        outside += bool(((q < origin) | (q > top)).any())
    assert outside > 300


def test_mesh_head_rest_is_an_equilibrium(mesh_groom, mesh_sdf):
    anim = simulate(mesh_groom, frames=6, wind=(0.0, 0.0, 0.0), sdf=mesh_sdf)
    np.testing.assert_array_equal(anim.points, np.broadcast_to(mesh_groom.guides, anim.points.shape))


def test_mesh_kernel_matches_numpy_reference(mesh_head, mesh_sdf, mesh_groom):
    """Random walks from the mesh roots, many crossing the head at rest, thrown about by wind and random
    velocities: the numba step and its NumPy twin agree, and both push everything out."""
    rng = np.random.default_rng(17)
    idx = rng.choice(mesh_groom.n_bundles, 48, replace=False)
    root = mesh_groom.guides[idx, 0].astype(np.float64)
    normal = mesh_groom.scalp_direction[idx].astype(np.float64)
    steps = rng.normal(scale=0.012, size=(48, 11, 3)) + 0.002 * normal[:, None]
    guides = np.concatenate([root[:, None], root[:, None] + np.cumsum(steps, axis=1)], axis=1)
    groom = fhm.Groom(guides, np.full(48, 3), np.full(48, 0.002), np.full(48, 0.05), normal, seed=7, head=mesh_head)
    assert naive.inside_mesh(guides, mesh_head.vertices, mesh_head.faces).sum() > 20  # crossing at rest
    kw = dict(wind=(6.0, -12.0, -3.0), substeps=4, bend_stiffness=0.5, sdf=mesh_sdf)
    fast, slow = prepare(groom, **kw), prepare(groom, **kw)
    fast.v[:, 1:] = slow.v[:, 1:] = rng.normal(scale=0.3, size=fast.v[:, 1:].shape)
    a = np.empty(groom.guides.shape, np.float32)
    b = np.empty_like(a)
    for _ in range(5):
        fast.step(a)
        slow.step(b, reference=True)
        np.testing.assert_allclose(a, b, rtol=0, atol=2e-6)
    np.testing.assert_allclose(fast.x, slow.x, rtol=0, atol=1e-6)
    np.testing.assert_allclose(fast.v, slow.v, rtol=0, atol=1e-3)
    assert np.abs(a - guides).max() > 1e-2  # they did move
    assert np.isfinite(fast.sdf_bound[:, 1:, 0]).all()  # the look-up cache is in use (not for the pinned roots)
    assert np.isfinite(fast.sdf_bound[:, 1:, 1]).any()  # and so is the segments' (some were sampled clear)
    field = fhm.generate.SignedDistanceField(fast.sdf_grid, mesh_sdf.origin, mesh_sdf.spacing)
    assert field.distance(fast.x).min() >= DEFAULT_COLLISION_MARGIN - 1e-6
    assert field.distance(_kernel_samples(fast.x)).min() >= DEFAULT_COLLISION_MARGIN - 1e-6
    assert naive.inside_mesh(_kernel_samples(fast.x[None]), mesh_head.vertices, mesh_head.faces).sum() == 0


def test_mesh_segment_turns_aim_just_above_the_collision_surface(mesh_groom, mesh_sdf):
    """A turned segment's deepest sample is aimed SEGMENT_LIFT (1 um) above the collision surface, so that
    rounding does not leave it just below and turn it again: far below the margin, and the hair still rests on
    the head (hundreds of samples within 2 um of the surface in a gale), none below it."""
    assert _kernels.SEGMENT_LIFT <= DEFAULT_COLLISION_MARGIN / 100
    dyn = prepare(mesh_groom, wind=(12.0, 0.0, -2.0), sdf=mesh_sdf)
    out = np.empty(mesh_groom.guides.shape, np.float32)
    for _ in range(10):
        dyn.step(out)
    field = fhm.generate.SignedDistanceField(dyn.sdf_grid, mesh_sdf.origin, mesh_sdf.spacing)
    above = field.distance(_kernel_samples(dyn.x)) - DEFAULT_COLLISION_MARGIN
    assert above.min() >= 0.0
    assert (above <= 2 * _kernels.SEGMENT_LIFT).sum() >= 100


@pytest.mark.parametrize("wind", [None, (12.0, 0.0, -2.0)], ids=["default", "gale"])
def test_no_guide_point_or_segment_sample_inside_the_mesh_head(wind, mesh_head, mesh_sdf, mesh_groom):
    """Issue 19 on a real mesh (5120 triangles): 40 frames in the default wind and in a gale. Counted with the
    exact inside test of tests/naive.py (ray parity, checked against the winding number): no guide point at
    any frame and no segment sample the collision tests at every other frame is inside the head; without the
    head the same hair goes through it."""
    v, f = mesh_head.vertices, mesh_head.faces
    anim = simulate(mesh_groom, frames=40, wind=wind, sdf=mesh_sdf)
    pts = anim.points.astype(np.float64)
    assert naive.inside_mesh(pts, v, f).sum() == 0
    samples = _kernel_samples(pts[1::2])
    assert naive.inside_mesh(samples, v, f).sum() == 0
    near = mesh_sdf.distance(samples)
    assert near.min() < 3e-4  # the hair does lie on the head
    # the parity oracle agrees with the winding number where it matters, next to the surface
    close = samples[np.argsort(near)[:150]]
    np.testing.assert_array_equal(naive.inside_mesh(close, v, f), naive.winding_number(close, v, f) > 0.5)
    seg = _segments(anim.points)
    assert np.abs(seg / seg[0] - 1.0).max() < 2e-3  # lengths kept (the push wins over them rarely)
    free = simulate(fhm.Groom(mesh_groom.guides, mesh_groom.branch_count, mesh_groom.thickness, mesh_groom.randomness,
                              mesh_groom.scalp_direction, seed=mesh_groom.seed), frames=40, wind=wind)
    assert naive.inside_mesh(free.points, v, f).sum() > 1000


def test_mesh_head_sdf_argument(small, mesh_groom, mesh_sdf):
    with pytest.raises(ValidationError) as info:
        simulate(mesh_groom, frames=2, sdf=mesh_sdf.grid)
    assert info.value.attribute == "sdf"
    with pytest.raises(ValidationError) as info:
        simulate(small, frames=2, sdf=mesh_sdf)  # an ellipsoid head collides analytically
    assert info.value.attribute == "sdf"


def _branch_samples(points, spacing=0.005, most=15):
    """Every point and the interior segment samples the branch collision tests (t = k / (n + 1)) of
    (N, P, 3) polylines, as (M, 3)."""
    pts = np.asarray(points, np.float64)
    a, b = pts[:, :-1], pts[:, 1:]
    n = np.clip(np.ceil(np.linalg.norm(b - a, axis=-1) / spacing).astype(np.int64) - 1, 1, most)
    out = [pts.reshape(-1, 3)] + [(a + (k / (n + 1.0))[..., None] * (b - a))[k <= n] for k in range(1, most + 1)]
    return np.concatenate(out)


@pytest.mark.parametrize("space", ["object", "screen"])
def test_no_branch_hair_inside_the_mesh_head(space, mesh_head, mesh_sdf, mesh_groom):
    """Issue 19: the branch hairs that rendering generates around each guide stay out of a mesh head, at rest
    and in a gale (frames 10, 20 and 39). Counted on every point and segment sample: by the head's field at
    its guide's root level, and with the exact inside test of tests/naive.py; without collision they go in."""
    from fhm.generate.expansion import hair_offsets

    cam = fhm.camera.auto(mesh_groom, 256, 256)
    anim = simulate(mesh_groom, frames=40, wind=(12.0, 0.0, -2.0), sdf=mesh_sdf)
    v, f = mesh_head.vertices, mesh_head.faces
    for groom in (mesh_groom, anim.frame(10), anim.frame(20), anim.frame(39)):
        hairs = fhm.generate.expand_points(groom, space=space, camera=cam)
        off = hair_offsets(groom)
        level = mesh_sdf.distance(hairs[off[:-1], 0])  # each guide's root
        branch = np.ones(len(hairs), bool)
        branch[off[:-1]] = False
        per_hair = np.repeat(level, np.diff(off))[branch]
        samples = _branch_samples(hairs[branch])
        reps = len(samples) // int(branch.sum())
        pts_level = np.repeat(per_hair, hairs.shape[1])
        seg_level = np.concatenate([np.repeat(per_hair[:, None], hairs.shape[1] - 1, axis=1)[
            k <= np.clip(np.ceil(np.linalg.norm(np.diff(hairs[branch].astype(np.float64), axis=1), axis=-1)
                                 / 0.005).astype(np.int64) - 1, 1, 15)] for k in range(1, 16)])
        want = np.concatenate([pts_level, seg_level])
        assert len(want) == len(samples) and reps >= hairs.shape[1]
        d = mesh_sdf.distance(samples)
        assert (d < want - 2e-6).sum() == 0
        assert naive.inside_mesh(samples, v, f).sum() <= 0.0005 * len(samples)  # the field's trilinear error
    free = fhm.generate.expand_points(anim.frame(20), space=space, camera=cam, collide=False)
    assert naive.inside_mesh(_branch_samples(free), v, f).sum() > 500
