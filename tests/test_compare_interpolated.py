"""Guide interpolation (fhm.compare.interpolated): encoding, decoding against a NumPy oracle, storage, budgets."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import fhm
from fhm.compare.interpolated import children, fit_guides, for_budget, interpolated
from fhm.errors import ValidationError
from fhm.model import Strands

DATA = Path(__file__).parent / "data" / "tressfx"
P = 8


def _random_hair(n: int = 40, p: int = P, seed: int = 0) -> Strands:
    """n distinct bent strands of p points, roots spread over the y = 0 plane, growing up (+Y)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, p)[:, None]
    roots = np.concatenate([rng.uniform(-0.1, 0.1, (n, 1)), np.zeros((n, 1)), rng.uniform(-0.1, 0.1, (n, 1))], 1)
    bend = rng.normal(0.0, 0.03, (n, 1, 3)) * np.array([1.0, 0.0, 1.0])
    length = rng.uniform(0.15, 0.25, (n, 1, 1))
    pts = roots[:, None] + length * np.array([0.0, 1.0, 0.0]) * t + bend * t ** 2
    return Strands(pts.astype(np.float32), widths=rng.uniform(5e-5, 1e-4, n).astype(np.float32))


def _uneven_hair(n: int = 30, seed: int = 1) -> Strands:
    """n strands with differing point counts (5..12), so decoding has to resample."""
    rng = np.random.default_rng(seed)
    counts = rng.integers(5, 13, n)
    flat = []
    for c in counts:
        t = np.linspace(0.0, 1.0, c)[:, None]
        root = np.array([rng.uniform(-0.1, 0.1), 0.0, rng.uniform(-0.1, 0.1)])
        flat.append(root + np.array([rng.normal(0, 0.02), 0.2, rng.normal(0, 0.02)]) * t + 0.01 * t ** 2)
    return Strands(np.concatenate(flat).astype(np.float32), counts)


def _rows(hair: Strands) -> np.ndarray:
    return hair.flat_points.reshape(hair.n_strands, -1).astype(np.float64)


def _matches(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a), len(b)) True where row a_i equals row b_j exactly."""
    return (a[:, None, :] == b[None, :, :]).all(axis=2)


def _guide_roots_radius(guides: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(guides[:, None, 0] - guides[None, :, 0], axis=2)
    np.fill_diagonal(d, np.inf)
    return 0.5 * d.min(axis=1) if len(guides) > 1 else np.zeros(1)


# ------------------------------------------------------------------------------------------------
# encoding
# ------------------------------------------------------------------------------------------------
def test_every_strand_a_guide_gives_the_resampled_input():
    hair = _random_hair(40)
    res = fhm.fit.resample(hair, P).reshape(40, -1)
    out = interpolated(hair, 40)
    assert out["parameters"]["guides"] == 40
    dec = _rows(out["hair"])
    m = _matches(dec, res)
    assert (m.sum(axis=1) == 1).all() and (m.sum(axis=0) == 1).all()  # the same strands, as sets
    assert out["hair"].is_guide.all()


def test_more_guides_than_strands_uses_every_strand():
    hair = _random_hair(12)
    stored = fit_guides(hair, 50)
    assert len(stored["guides"]) == 12 and (stored["counts"] == 0).all()
    assert children(stored).n_strands == 12


@pytest.mark.parametrize("make,points", [(_random_hair, None), (_uneven_hair, 10)])
def test_count_preserved_and_guides_are_input_members(make, points):
    hair = make()
    stored = fit_guides(hair, 7, points=points, seed=3)
    p = fhm.fit.default_points(hair) if points is None else points
    res = fhm.fit.resample(hair, p).astype(np.float32)
    k = len(stored["guides"])
    assert stored["guides"].shape == (k, p, 3) and stored["guides"].dtype == np.float32
    assert stored["counts"].dtype == np.int32 and stored["widths"].dtype == np.float32
    assert stored["labels"].shape == (hair.n_strands,) and stored["seed"] == 3
    assert int(stored["counts"].sum()) + k == hair.n_strands
    np.testing.assert_array_equal(np.bincount(stored["labels"], minlength=k) - 1, stored["counts"])
    m = _matches(stored["guides"].reshape(k, -1), res.reshape(len(res), -1))
    assert (m.sum(axis=1) >= 1).all()  # each guide equals a resampled input strand exactly
    for g in range(k):  # ... and is a member of its own cluster
        assert (stored["labels"][m[g]] == g).any()
    dec = children(stored)
    assert dec.n_strands == hair.n_strands
    np.testing.assert_array_equal(dec.flat_points.reshape(-1, p, 3)[dec.is_guide], stored["guides"])
    np.testing.assert_array_equal(np.bincount(dec.bundle_id, minlength=k) - 1, stored["counts"])


def test_guide_widths_are_member_medians():
    hair = _random_hair(40)
    stored = fit_guides(hair, 5)
    per_strand = hair.widths.reshape(40, P).mean(axis=1)
    for g in range(len(stored["guides"])):
        np.testing.assert_allclose(stored["widths"][g], np.median(per_strand[stored["labels"] == g]), rtol=1e-6)
    dec = children(stored)
    np.testing.assert_array_equal(dec.widths.reshape(40, P)[:, 0], stored["widths"][dec.bundle_id])


# ------------------------------------------------------------------------------------------------
# decoding
# ------------------------------------------------------------------------------------------------
def test_deterministic_and_seed_moves_only_the_children():
    hair = _random_hair(60)
    a, b = interpolated(hair, 6, seed=4), interpolated(hair, 6, seed=4)
    np.testing.assert_array_equal(a["hair"].flat_points, b["hair"].flat_points)
    stored = fit_guides(hair, 6)
    one, again = children(stored), children(dict(stored))
    np.testing.assert_array_equal(one.flat_points, again.flat_points)
    other = children({**stored, "seed": 1})
    pts1, pts2 = one.flat_points.reshape(60, P, 3), other.flat_points.reshape(60, P, 3)
    np.testing.assert_array_equal(pts1[one.is_guide], pts2[other.is_guide])
    assert not np.allclose(pts1[~one.is_guide], pts2[~other.is_guide])


def _idw_oracle(guides: np.ndarray, root: np.ndarray, neighbours: int) -> np.ndarray:
    """Slow single-child inverse-distance (power 2) blend of the nearest guides' root-relative shapes."""
    d = np.array([np.sqrt(((g[0] - root) ** 2).sum()) for g in guides])
    near = np.argsort(d, kind="stable")[:neighbours]
    if d[near[0]] == 0.0:
        return root + (guides[near[0]] - guides[near[0], 0])
    shape = np.zeros(guides.shape[1:])
    total = 0.0
    for i in near:
        w = 1.0 / d[i] ** 2
        shape += w * (guides[i] - guides[i, 0])
        total += w
    return root + shape / total


@pytest.mark.parametrize("neighbours", [1, 3, 10])
def test_children_match_idw_oracle(neighbours):
    hair = _random_hair(50, seed=5)
    stored = fit_guides(hair, 8, seed=2)
    guides = stored["guides"].astype(np.float64)
    dec = children(stored, neighbours=neighbours)
    pts = dec.flat_points.reshape(50, P, 3).astype(np.float64)
    radius = _guide_roots_radius(guides)
    checked = 0
    for i in np.flatnonzero(~dec.is_guide):
        g = dec.bundle_id[i]
        root = pts[i, 0]
        np.testing.assert_allclose(pts[i], _idw_oracle(guides, root, neighbours), atol=1e-6)
        offset = root - guides[g, 0]
        seg = guides[g, 1] - guides[g, 0]
        assert abs(offset @ seg) <= 1e-6 * np.linalg.norm(seg)  # in the plane perpendicular to the first segment
        assert np.linalg.norm(offset) <= radius[g] * (1 + 1e-5) + 1e-7
        checked += 1
    assert checked == 50 - len(guides)


def test_translated_copies_keep_the_curve():
    rng = np.random.default_rng(8)
    t = np.linspace(0.0, 1.0, P)[:, None]
    curve = np.concatenate([0.03 * np.sin(3 * t), 0.2 * t, 0.02 * t ** 2], axis=1)
    roots = np.concatenate([rng.uniform(-0.1, 0.1, (80, 1)), np.zeros((80, 1)), rng.uniform(-0.1, 0.1, (80, 1))], 1)
    hair = Strands((roots[:, None] + curve).astype(np.float32))
    stored = fit_guides(hair, 9)
    dec = children(stored, neighbours=4)
    pts = dec.flat_points.reshape(80, P, 3).astype(np.float64)
    np.testing.assert_allclose(pts - pts[:, :1], np.broadcast_to(curve, pts.shape), atol=1e-6)
    guides = stored["guides"].astype(np.float64)
    radius = _guide_roots_radius(guides)
    dist = np.linalg.norm(pts[:, 0] - guides[dec.bundle_id, 0], axis=1)
    assert (dist <= radius[dec.bundle_id] * (1 + 1e-5) + 1e-7).all()


def test_root_offsets_are_a_truncated_normal():
    """Offsets: isotropic 2-D normal of sigma r/2 truncated at r; E|z|^2 = 2 - 4 e^-2 / (1 - e^-2) sigma^2."""
    t = np.linspace(0.0, 1.0, P)[:, None]
    curve = np.concatenate([0.0 * t, 0.2 * t, 0.0 * t], axis=1)
    guides = np.stack([curve, curve + [1.0, 0.0, 0.0]]).astype(np.float32)
    stored = {"guides": guides, "counts": np.array([3000, 3000], np.int32),
              "widths": np.full(2, 1e-4, np.float32), "seed": 0}
    dec = children(stored)
    roots = dec.flat_points.reshape(-1, P, 3)[:, 0].astype(np.float64)
    off = roots[~dec.is_guide] - guides[dec.bundle_id[~dec.is_guide], 0]
    r, sigma = 0.5, 0.25
    assert np.abs(off[:, 1]).max() < 1e-6  # perpendicular to +Y
    assert np.linalg.norm(off, axis=1).max() <= r * (1 + 1e-6)
    expect = (2 - 4 * np.exp(-2) / (1 - np.exp(-2))) * sigma ** 2
    assert abs((off ** 2).sum(1).mean() / expect - 1) < 0.05
    assert abs(off[:, 0].mean()) < 0.01 and abs(off[:, 2].mean()) < 0.01


def test_single_guide_children_start_at_its_root():
    hair = _random_hair(10)
    dec = interpolated(hair, 1)["hair"]
    pts = dec.flat_points.reshape(10, P, 3)
    np.testing.assert_array_equal(pts, np.broadcast_to(pts[0], pts.shape))


# ------------------------------------------------------------------------------------------------
# storage
# ------------------------------------------------------------------------------------------------
def test_values_and_bytes_grow_with_guides():
    hair = _random_hair(120)
    sizes = []
    for k in (1, 5, 20, 80):
        out = interpolated(hair, k)
        assert out["representation"] == "interpolated"
        assert out["parameters"] == {"guides": k, "neighbours": 3, "points": P}
        assert out["values"] == k * P * 3 + k + k + 1
        assert out["hair"].n_strands == 120
        sizes.append(out["bytes"])
    assert all(a < b for a, b in zip(sizes, sizes[1:]))


def test_for_budget_respects_and_is_monotone_in_the_target():
    hair = _random_hair(150)
    b10, b40 = interpolated(hair, 10)["bytes"], interpolated(hair, 40)["bytes"]
    ks = []
    for target in sorted({b10 - 1, b10, (b10 + b40) // 2, b40, b40 + 1000, 10 ** 8}):
        out = for_budget(hair, target)
        k = out["parameters"]["guides"]
        assert not out["over_budget"] and out["bytes"] <= target and out["target_bytes"] == target
        if k < 150:  # the largest K that fits
            assert interpolated(hair, k + 1)["bytes"] > target
        ks.append(k)
    assert ks == sorted(ks) and ks[-1] == 150
    assert for_budget(hair, b10)["parameters"]["guides"] == 10
    tiny = for_budget(hair, 10)
    assert tiny["over_budget"] and tiny["parameters"]["guides"] == 1 and tiny["bytes"] > 10


# ------------------------------------------------------------------------------------------------
# validation
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("call,attribute", [
    (lambda h: fit_guides("hair", 3), "hair"),
    (lambda h: interpolated(np.zeros((3, 4, 3)), 3), "hair"),
    (lambda h: fit_guides(h, 0), "guides"),
    (lambda h: interpolated(h, True), "guides"),
    (lambda h: interpolated(h, 2.5), "guides"),
    (lambda h: interpolated(h, 3, neighbours=0), "neighbours"),
    (lambda h: children(fit_guides(h, 3), neighbours=0), "neighbours"),
    (lambda h: interpolated(h, 3, points=1), "points"),
    (lambda h: for_budget(h, 10 ** 6, points=1), "points"),
    (lambda h: for_budget(h, 10 ** 6, neighbours=0), "neighbours"),
    (lambda h: for_budget([], 10 ** 6), "hair"),
    (lambda h: interpolated(h, 3, seed=-1), "seed"),
])
def test_validation(call, attribute):
    with pytest.raises(ValidationError) as info:
        call(_random_hair(10))
    assert info.value.attribute == attribute
    assert "\n" not in str(info.value)


# ------------------------------------------------------------------------------------------------
# real hair
# ------------------------------------------------------------------------------------------------
def test_real_hair_ponytail_tail():
    hair = fhm.io.load(DATA / "ponytail_tail.tfx")
    out = interpolated(hair, 30)
    dec = out["hair"]
    assert dec.n_strands == hair.n_strands and out["parameters"]["guides"] <= 30
    assert np.isfinite(dec.flat_points).all()
    p = out["parameters"]["points"]
    res = fhm.fit.resample(hair, p)
    pts = dec.flat_points.reshape(-1, p, 3).astype(np.float64)
    nearest = np.array([np.linalg.norm(res - s, axis=2).mean(axis=1).min() for s in pts])
    length = np.linalg.norm(np.diff(res, axis=1), axis=2).sum(axis=1).mean()
    assert nearest.mean() < 0.2 * length
