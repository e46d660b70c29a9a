"""Strand distances and image metrics of fhm.compare.metrics, against brute-force NumPy oracles."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from fhm import io
from fhm.compare.metrics import image_metrics, resample_to, strand_distances
from fhm.errors import ValidationError
from fhm.model import Strands

DATA = Path(__file__).resolve().parent / "data" / "tressfx"


# -- oracles ------------------------------------------------------------------------------------
def all_pairs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, m) mean point-to-point distances, the full (n, m, P, 3) difference at once."""
    return np.linalg.norm(a[:, None] - b[None, :], axis=3).mean(axis=2)


def oracle(hair: np.ndarray, truth: np.ndarray) -> dict:
    """Forward/backward nearest distances and the full-matrix optimal matching of equal-size sets."""
    d = all_pairs(truth, hair)  # rows: truth, columns: hair
    fwd, bwd = d.min(axis=1), d.min(axis=0)
    out = {"forward_mean": fwd.mean(), "forward_p95": np.percentile(fwd, 95),
           "backward_mean": bwd.mean(), "backward_p95": np.percentile(bwd, 95)}
    out["mean"] = 0.5 * (out["forward_mean"] + out["backward_mean"])
    out["p95"] = max(out["forward_p95"], out["backward_p95"])
    if len(hair) == len(truth):
        cost = all_pairs(hair, truth)
        r, c = linear_sum_assignment(cost)
        out["emd"] = cost[r, c].mean()
    return out


def permutation_emd(a: np.ndarray, b: np.ndarray) -> float:
    cost = all_pairs(a, b)
    n = len(a)
    return min(cost[np.arange(n), list(p)].mean() for p in itertools.permutations(range(n)))


def random_strands(rng, n: int, p: int, *, spread: float = 0.1) -> np.ndarray:
    """Wavy random strands: roots in a box, each a random walk of small steps."""
    roots = rng.uniform(-spread, spread, (n, 1, 3))
    steps = rng.normal(0.0, 0.01, (n, p - 1, 3)) + np.array([0.0, -0.02, 0.0])
    return np.concatenate([roots, roots + np.cumsum(steps, axis=1)], axis=1).astype(np.float32)


KEYS = ("forward_mean", "forward_p95", "backward_mean", "backward_p95", "mean", "p95")


# -- strand distances ---------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_nearest_distances_match_brute_force(seed):
    rng = np.random.default_rng(seed)
    h, t = random_strands(rng, 40, 8), random_strands(rng, 35, 8)
    got = strand_distances(Strands(h), Strands(t))
    want = oracle(h.astype(np.float64), t.astype(np.float64))
    for key in KEYS:
        assert got[key] == pytest.approx(want[key], rel=1e-12, abs=1e-15), key
    length = np.linalg.norm(np.diff(t.astype(np.float64), axis=1), axis=2).sum(axis=1).mean()
    assert got["mean_strand_length"] == pytest.approx(length, rel=1e-12)
    assert got["relative_mean"] == pytest.approx(want["mean"] / length, rel=1e-12)
    assert got["relative_p95"] == pytest.approx(want["p95"] / length, rel=1e-12)
    assert got["emd_strands"] == 35 and got["points"] == 8


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_emd_matches_full_assignment(seed):
    rng = np.random.default_rng(seed)
    h, t = random_strands(rng, 30, 8), random_strands(rng, 30, 8)
    got = strand_distances(Strands(h), Strands(t))
    want = oracle(h.astype(np.float64), t.astype(np.float64))
    assert got["emd_strands"] == 30
    assert got["emd"] == pytest.approx(want["emd"], rel=1e-12)
    assert got["relative_emd"] == pytest.approx(want["emd"] / got["mean_strand_length"], rel=1e-12)
    # each matched pair is at least as far apart as either strand's nearest neighbour
    assert got["emd"] >= max(got["forward_mean"], got["backward_mean"]) - 1e-15


@pytest.mark.parametrize("seed", [6, 7])
def test_emd_matches_permutations_on_tiny_sets(seed):
    rng = np.random.default_rng(seed)
    h, t = random_strands(rng, 6, 5), random_strands(rng, 6, 5)
    got = strand_distances(Strands(h), Strands(t))
    assert got["emd"] == pytest.approx(permutation_emd(h.astype(np.float64), t.astype(np.float64)), rel=1e-12)


def test_emd_of_unequal_sets_matches_the_documented_subsets():
    rng = np.random.default_rng(8)
    h, t = random_strands(rng, 40, 8), random_strands(rng, 35, 8)
    got = strand_distances(Strands(h), Strands(t), seed=11)
    draw = np.random.default_rng(11)
    hs = h[np.sort(draw.choice(40, 35, replace=False))].astype(np.float64)
    cost = all_pairs(hs, t.astype(np.float64))
    r, c = linear_sum_assignment(cost)
    assert got["emd_strands"] == 35
    assert got["emd"] == pytest.approx(cost[r, c].mean(), rel=1e-12)


def test_identical_sets_are_at_distance_zero():
    s = Strands(random_strands(np.random.default_rng(9), 50, 12))
    got = strand_distances(s, s)
    for key in (*KEYS, "emd", "relative_mean", "relative_p95", "relative_emd"):
        assert got[key] == 0.0, key
    assert got["mean_strand_length"] > 0


def test_translation_moves_every_distance_by_its_length():
    """Strands in the plane z = 0 on a 1/1024 grid (exact in float32), moved by t along z: no strand of
    the moved set is nearer to a strand than its own copy, and every distance is |t| exactly."""
    rng = np.random.default_rng(10)
    pts = rng.integers(-100, 100, (30, 8, 3)).astype(np.float64) / 1024.0
    pts[..., 2] = 0.0
    t = np.array([0.0, 0.0, 0.625])
    a, b = Strands(pts.astype(np.float32)), Strands((pts + t).astype(np.float32))
    got = strand_distances(b, a)
    length = np.linalg.norm(np.diff(pts, axis=1), axis=2).sum(axis=1).mean()
    assert got["mean_strand_length"] == pytest.approx(length, rel=1e-12)
    for key in (*KEYS, "emd"):
        assert got[key] == pytest.approx(0.625, rel=1e-9), key
    for key in ("mean", "p95", "emd"):
        assert got[f"relative_{key}"] == pytest.approx(0.625 / length, rel=1e-9), key


def test_blocked_matching_above_the_cap_is_an_upper_bound_and_deterministic():
    """Above match_cap the matching runs within root blocks: every strand matched once, a distance at
    least the optimal one (it is one feasible matching) and equal to the brute-force oracle of its blocks."""
    from scipy.optimize import linear_sum_assignment

    from fhm.compare.metrics import _blocks

    rng = np.random.default_rng(12)
    h, t = Strands(random_strands(rng, 60, 8)), Strands(random_strands(rng, 60, 8))
    exact = strand_distances(h, t, match_cap=60)
    a = strand_distances(h, t, match_cap=20, seed=3)
    assert a == strand_distances(h, t, match_cap=20, seed=3)
    assert exact["emd_blocks"] == 1 and a["emd_blocks"] == 4 and a["emd_strands"] == 60
    assert a["emd"] >= exact["emd"] - 1e-12
    assert {k: a[k] for k in KEYS} == {k: exact[k] for k in KEYS}  # the nearest distances use every strand
    hp, tp = h.points.astype(np.float64), t.points.astype(np.float64)
    total, seen_a, seen_b = 0.0, [], []
    for ia, ib in _blocks(hp[:, 0], tp[:, 0], np.arange(60), np.arange(60), 20):
        assert len(ia) == len(ib) <= 20
        cost = np.abs(hp[ia][:, None] - tp[ib][None]).__pow__(2).sum(-1).__pow__(0.5).mean(-1)
        r, c = linear_sum_assignment(cost)
        total += cost[r, c].sum()
        seen_a += list(ia)
        seen_b += list(ib)
    assert sorted(seen_a) == sorted(seen_b) == list(range(60))
    assert a["emd"] == pytest.approx(total / 60, rel=1e-12)


def test_strands_of_different_point_counts_are_resampled():
    line = lambda p: np.stack([np.zeros(p), np.linspace(0.0, -0.3, p), np.zeros(p)], axis=1)  # noqa: E731
    three, nine = Strands(line(3)[None].astype(np.float32)), Strands(line(9)[None].astype(np.float32))
    for hair, truth in ((three, nine), (nine, three)):
        got = strand_distances(hair, truth)
        assert got["points"] == truth.counts[0]
        for key in (*KEYS, "emd"):
            assert got[key] == pytest.approx(0.0, abs=1e-7), key
        assert got["mean_strand_length"] == pytest.approx(0.3, rel=1e-6)
    got = strand_distances(three, nine, points=5)
    assert got["points"] == 5 and got["mean"] == pytest.approx(0.0, abs=1e-7)
    mixed = Strands(np.concatenate([line(3), line(9) + [0.0, 0.0, 0.01]]).astype(np.float32), counts=[3, 9])
    got = strand_distances(mixed, Strands(np.stack([line(6), line(6) + [0.0, 0.0, 0.01]]).astype(np.float32)))
    assert got["mean"] == pytest.approx(0.0, abs=1e-7) and got["emd"] == pytest.approx(0.0, abs=1e-7)


def test_resample_to_is_arc_length_and_float64():
    s = Strands(np.array([[0, 0, 0], [0, 0, 1], [0, 0, 3], [0, 0, 0], [0, 2, 0]], np.float32), counts=[3, 2])
    out = resample_to(s, 4)
    assert out.dtype == np.float64 and out.shape == (2, 4, 3)
    np.testing.assert_allclose(out[0, :, 2], [0, 1, 2, 3], atol=1e-12)
    np.testing.assert_allclose(out[1, :, 1], [0, 2 / 3, 4 / 3, 2], atol=1e-7)


def test_invalid_inputs():
    s = Strands(random_strands(np.random.default_rng(13), 4, 4))
    with pytest.raises(ValidationError, match="'hair'") as info:
        strand_distances(s.flat_points, s)
    assert "\n" not in str(info.value)
    with pytest.raises(ValidationError, match="'truth'"):
        strand_distances(s, "truth.usda")
    with pytest.raises(ValidationError, match="'points'"):
        strand_distances(s, s, points=1)
    with pytest.raises(ValidationError, match="'match_cap'"):
        strand_distances(s, s, match_cap=0)
    with pytest.raises(ValidationError, match="'hair'"):
        resample_to([1, 2], 4)
    with pytest.raises(ValidationError, match="'points'"):
        resample_to(s, 1)
    with pytest.raises(ValidationError, match="'truth'"):
        image_metrics(s, None)
    with pytest.raises(ValidationError, match="'views'"):
        image_metrics(s, s, views=("back",))


def test_real_hair_halves():
    hair = io.load(DATA / "ponytail_tail.tfx")
    order = np.random.default_rng(14).permutation(hair.n_strands)
    half = hair.n_strands // 2

    def subset(idx):
        idx = np.sort(idx)
        pts = np.concatenate([hair.flat_points[hair.offsets[i]:hair.offsets[i + 1]] for i in idx])
        return Strands(pts, counts=hair.counts[idx])

    h1, h2 = subset(order[:half]), subset(order[half:])
    a, b = strand_distances(h1, h2), strand_distances(h2, h1)
    assert np.isfinite(a["relative_mean"]) and a["relative_mean"] > 0
    assert a["mean"] == pytest.approx(b["mean"], rel=1e-12)
    assert a["forward_mean"] == b["backward_mean"] and a["backward_mean"] == b["forward_mean"]
    assert a["forward_p95"] == b["backward_p95"] and a["p95"] == b["p95"]
    want = oracle(resample_to(h1, 16), resample_to(h2, 16))
    for key in KEYS:
        assert a[key] == pytest.approx(want[key], rel=1e-12), key


# -- image metrics ------------------------------------------------------------------------------
def test_image_metrics_identical_and_shifted():
    truth = io.load(DATA / "ponytail_tail.tfx")
    same = image_metrics(truth, truth, size=64)
    assert sorted(same) == ["flip", "size", "ssim", "views"] and same["size"] == 64
    assert [v["view"] for v in same["views"]] == ["front", "side"]
    for v in same["views"]:
        assert sorted(v) == ["flip", "masked_pixels", "ssim", "view"]
        assert v["ssim"] == pytest.approx(1.0, abs=1e-6) and v["flip"] == 0.0 and v["masked_pixels"] > 0
    assert same["ssim"] == pytest.approx(1.0, abs=1e-6) and same["flip"] == 0.0
    lo, hi = truth.flat_points.min(axis=0), truth.flat_points.max(axis=0)
    shift = np.array([0.25 * (hi - lo)[0], 0.0, 0.25 * (hi - lo)[2]], np.float32)
    moved = image_metrics(truth.with_(points=truth.flat_points + shift), truth, size=64)
    assert moved["ssim"] < 0.99 and moved["flip"] > 0.05
    for v, w in zip(moved["views"], same["views"], strict=True):
        assert v["ssim"] < 0.99 and v["flip"] > 0.05, v
        assert v["masked_pixels"] > w["masked_pixels"]  # the union of two partly disjoint silhouettes
