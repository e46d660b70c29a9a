"""Guide dynamics (fhm.animate): constraints hold, the rest pose is an equilibrium, wind blows the hair,
randomness follows the deformation, and the numba step matches its NumPy twin."""

from __future__ import annotations

import numpy as np
import pytest

import fhm
from fhm.animate import (
    DEFAULT_WIND,
    FIG9_RANDOMNESS_GAIN,
    WindField,
    deformation,
    prepare,
    randomness_schedule,
    simulate,
)
from fhm.errors import LimitError, ValidationError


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


def test_bundles_are_independent(small, blown):
    idx = np.arange(3, small.n_bundles, 7)
    part = simulate(subset(small, idx), frames=21)
    np.testing.assert_array_equal(part.points, blown.points[:, idx])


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
