"""Bundle fitting (fhm.fit): recovery of known bundles, kernels against tests/naive.py, metrics, CLI.

Recovery tolerances (bundles of 60 hairs generated in object space, no head, well separated):
purity and inverse purity of the partition > 0.95; each guide within 1 mm (mean point distance)
of the true guide; thickness and randomness within 25 % of the truth (a std estimate from 60
samples of a 2-D truncated normal has a relative sampling error of about 7 %).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

import fhm
from fhm.errors import FhmError
from fhm.fit import _kernels
from fhm.model import Groom, Strands

from naive import kmeans_assign, mesh_distance, nearest_strand_brute, resample_strand, ssim_loops

B, HAIRS, P = 6, 60, 20
THICK = np.array([0.002, 0.004, 0.003, 0.005, 0.002, 0.004], np.float32)
RAND = np.array([0.03, 0.06, 0.05, 0.04, 0.08, 0.05], np.float32)


def _synthetic_groom() -> Groom:
    """B curved guides rooted 8 cm apart on the y = 0 plane, growing up (+Y), each bent differently."""
    t = np.linspace(0.0, 1.0, P)
    guides = []
    for b in range(B):
        root = np.array([0.08 * (b % 3), 0.0, 0.08 * (b // 3)])
        bend = 0.05 * np.array([np.cos(b), 0.0, np.sin(b)])
        guides.append(root + np.stack([bend[0] * t ** 2, 0.25 * t, bend[2] * t ** 2], axis=1))
    return Groom(guides=np.array(guides, np.float32), branch_count=np.full(B, HAIRS - 1, np.int32),
                 thickness=THICK, randomness=RAND, scalp_direction=np.tile([0.0, 1.0, 0.0], (B, 1)).astype(np.float32),
                 seed=7)


@pytest.fixture(scope="module")
def truth():
    groom = _synthetic_groom()
    return groom, fhm.generate.expand(groom, space="object")


@pytest.fixture(scope="module")
def fitted(truth):
    return fhm.fit.fit_details(truth[1], bundles=B, seed=0)


def _purity(labels, true):
    cont = np.zeros((labels.max() + 1, true.max() + 1))
    np.add.at(cont, (labels, true), 1)
    return cont.max(1).sum() / len(labels), cont.max(0).sum() / len(labels), cont


def test_recovers_partition(truth, fitted):
    _, strands = truth
    purity, inverse, _ = _purity(fitted.labels, strands.bundle_id)
    assert fitted.groom.n_bundles == B
    assert purity > 0.95 and inverse > 0.95
    assert fitted.groom.total_hairs == strands.n_strands


def test_recovers_guides_and_attributes(truth, fitted):
    groom, strands = truth
    _, _, cont = _purity(fitted.labels, strands.bundle_id)
    match = cont.argmax(1)  # fitted bundle -> true bundle
    g = fitted.groom
    dist = np.linalg.norm(g.guides - groom.guides[match], axis=2).mean(1)
    assert dist.max() < 1e-3, dist
    assert np.allclose(g.thickness, groom.thickness[match], rtol=0.25), (g.thickness, groom.thickness[match])
    assert np.allclose(g.randomness, groom.randomness[match], rtol=0.25), (g.randomness, groom.randomness[match])
    # no head: the scalp direction is the normal of the roots' plane (+-Y here)
    assert np.allclose(np.abs(g.scalp_direction[:, 1]), 1.0, atol=1e-3)
    assert (g.branch_count == np.bincount(fitted.labels) - 1).all()


def test_single_bundle_with_head():
    """Fig. 1(f) bundle, fitted as one bundle; on the paper head the scalp direction is the ellipsoid normal."""
    groom = fhm.generate.fig1("f")
    f = fhm.fit.fit(fhm.generate.expand(groom), bundles=1)
    assert f.n_bundles == 1 and f.branch_count[0] == 100
    assert abs(f.thickness[0] / groom.thickness[0] - 1) < 0.25
    assert abs(f.randomness[0] / groom.randomness[0] - 1) < 0.25
    head = fhm.generate.paper().head
    g = fhm.fit.fit(fhm.generate.expand(groom), bundles=1, head=head)
    root = g.guides[0, 0].astype(np.float64)
    n = (root - head.ellipsoid_center) / head.ellipsoid_radii ** 2
    assert np.allclose(g.scalp_direction[0], n / np.linalg.norm(n), atol=1e-5)
    assert g.head is head


def _angles(a, b):
    return np.degrees(np.arccos(np.clip((a * b).sum(1), -1.0, 1.0)))


def test_mesh_head_normals_interpolate_at_the_closest_point():
    """On a coarse mesh of the paper's ellipsoid, given without its analytic ellipsoid, the fitted scalp
    direction (vertex normals interpolated at the closest point) is much nearer the ellipsoid's true normal
    than the nearest vertex's normal was; the closest point is the brute-force one."""
    from fhm.fit.fitting import _head_normals

    ell = fhm.Head.ellipsoid((0.075, 0.095, 0.09), rings=16, segments=32)
    mesh = fhm.Head(ell.vertices, ell.faces)
    c, r = ell.ellipsoid_center.astype(np.float64), ell.ellipsoid_radii.astype(np.float64)
    rng = np.random.default_rng(5)
    u = rng.normal(size=(400, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    on = c + u * r
    exact = (on - c) / r ** 2
    exact /= np.linalg.norm(exact, axis=1, keepdims=True)
    roots = on + rng.uniform(-2e-3, 2e-3, (400, 1)) * exact  # near the surface, either side
    got = _head_normals(mesh, roots)
    v, f = mesh.vertices.astype(np.float64), mesh.faces.astype(np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # before: the nearest vertex's normal
    vn = np.zeros_like(v)
    for k in range(3):
        np.add.at(vn, f[:, k], fn)
    vn /= np.linalg.norm(vn, axis=1, keepdims=True)
    before = vn[((roots[:, None] - v[None]) ** 2).sum(-1).argmin(1)]
    new, old = _angles(got, exact), _angles(before, exact)
    assert new.max() < 1.0 and np.median(new) < 0.5  # degrees, on 11-degree facets (measured: 0.43, 0.16)
    assert np.median(new) < 0.25 * np.median(old) and new.max() < 0.5 * old.max()
    face = np.empty(len(roots), np.int64)
    bary = np.empty((len(roots), 3))
    corners = v[f]
    centre = corners.mean(axis=1)
    _kernels.closest_on_mesh(v, f, centre, np.linalg.norm(corners - centre[:, None], axis=-1).max(1), roots, face,
                             bary)
    assert (bary >= 0).all() and np.allclose(bary.sum(1), 1.0)
    closest = np.einsum("nc,ncx->nx", bary, corners[face])
    np.testing.assert_allclose(np.linalg.norm(closest - roots, axis=1), mesh_distance(roots, v, f), rtol=0, atol=1e-9)
    # through fit(): a Fig. 1(f) bundle on the mesh-only head
    groom = fhm.generate.fig1("f")
    g = fhm.fit.fit(fhm.generate.expand(groom), bundles=1, head=mesh)
    root = g.guides[0, 0].astype(np.float64)
    n = (root - c) / r ** 2
    assert _angles(g.scalp_direction.astype(np.float64), (n / np.linalg.norm(n))[None])[0] < 3.0


def test_deterministic(truth):
    a = fhm.fit.fit(truth[1], bundles=4, seed=3)
    b = fhm.fit.fit(truth[1], bundles=4, seed=3)
    for name in ("guides", "branch_count", "thickness", "randomness", "scalp_direction"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.seed == 3


def test_degenerate_inputs():
    one = Strands(np.array([[[0, 0, 0], [0, 1, 0], [0, 2, 0]]], np.float32))
    g = fhm.fit.fit(one, bundles=5)  # K > N: one bundle per strand
    assert g.n_bundles == 1 and g.branch_count[0] == 0 and g.thickness[0] == 0 and g.randomness[0] == 0
    assert np.allclose(g.guides[0], one.points[0])
    # zero-length strands (all points equal) at distinct roots
    pts = np.repeat(np.random.default_rng(0).random((30, 1, 3)), 5, axis=1).astype(np.float32)
    g = fhm.fit.fit(Strands(pts), bundles=3)
    assert g.n_bundles == 3 and g.total_hairs == 30
    assert np.isfinite(g.thickness).all() and (g.randomness == 0).all()
    assert np.allclose(g.guides[:, :1], g.guides)
    # every strand identical: clusters collapse to one
    same = Strands(np.repeat(one.points, 10, axis=0))
    g = fhm.fit.fit(same, bundles=4)
    assert g.total_hairs == 10 and g.n_bundles == 1
    for bad in (0, -3, 2.5, True):
        with pytest.raises(FhmError):
            fhm.fit.fit(one, bundles=bad)
    with pytest.raises(FhmError):
        fhm.fit.fit(fhm.generate.fig1("a"), bundles=1)


def test_ragged_strands_resampled():
    rng = np.random.default_rng(1)
    counts = rng.integers(2, 12, size=40)
    flat = np.cumsum(rng.normal(size=(counts.sum(), 3)), axis=0).astype(np.float32)
    s = Strands(flat, counts)
    out = fhm.fit.resample(s, 9, keep_exact=False)
    for i in range(s.n_strands):
        assert np.allclose(out[i], resample_strand(s.strand(i), 9), atol=1e-9)
    kept = fhm.fit.resample(s, 9)
    assert np.array_equal(kept[counts == 9], np.stack([s.strand(i) for i in np.flatnonzero(counts == 9)]))
    g = fhm.fit.fit(s, bundles=5, points=9)
    assert g.points_per_guide == 9 and g.total_hairs == 40


def test_assign_kernel_matches_naive():
    rng = np.random.default_rng(2)
    x, c = rng.normal(size=(300, 7)), rng.normal(size=(17, 7))
    labels, d2 = np.empty(300, np.int64), np.empty(300)
    _kernels.assign(x, c, labels, d2)
    ref_l, ref_d = kmeans_assign(x, c)
    assert np.array_equal(labels, ref_l) and np.allclose(d2, ref_d)


def test_nearest_strands_matches_brute_force():
    rng = np.random.default_rng(3)
    targets = rng.normal(size=(400, 6, 3)).cumsum(1)
    queries = rng.normal(size=(150, 6, 3)).cumsum(1)
    labels = rng.integers(0, 12, size=400)
    centers = targets[[np.flatnonzero(labels == c)[0] for c in range(12)]]
    d, i = fhm.fit.nearest_strands(queries, targets, labels, centers)
    rd, ri = nearest_strand_brute(queries, targets)
    assert np.allclose(d, rd) and np.array_equal(i, ri)


def test_ssim_known_cases():
    rng = np.random.default_rng(4)
    a, b = rng.random((14, 17)), rng.random((14, 17))
    assert fhm.fit.ssim(a, a) == pytest.approx(1.0)
    assert fhm.fit.ssim(a, b) == pytest.approx(ssim_loops(a, b), abs=1e-10)
    assert fhm.fit.ssim(a, 1.0 - a) < 0  # anticorrelated structure
    c1, c2 = 1e-4, 9e-4
    flat = fhm.fit.ssim(np.full((8, 8), 0.2), np.full((8, 8), 0.6))  # constants: only the luminance term
    assert flat == pytest.approx((2 * 0.2 * 0.6 + c1) / (0.04 + 0.36 + c1))
    assert c2 > 0 and fhm.fit.rmse(np.zeros((4, 4, 4)), np.full((4, 4, 4), 0.5)) == pytest.approx(0.5)


def test_exact_fit_has_zero_error(truth):
    """K = N: every hair its own bundle, re-expansion reproduces the input exactly."""
    sub = Strands(truth[1].points[::15])
    f = fhm.fit.fit_details(sub, bundles=sub.n_strands)
    doc = fhm.fit.evaluate(sub, f, image_size=32)
    assert doc["geometry"]["symmetric_mean"] < 1e-6
    assert doc["image"]["rmse"] < 1e-6 and doc["image"]["ssim"] == pytest.approx(1.0)
    assert doc["storage"]["groom_values"] > doc["storage"]["strands_values"]


def test_evaluate_and_study(truth, fitted, tmp_path):
    doc = fhm.fit.evaluate(truth[1], fitted, image_size=48)
    g = doc["geometry"]
    assert 0 < g["relative_symmetric_mean"] < 0.1 and g["forward_p95"] >= g["forward_mean"] * 0.5
    assert doc["storage"]["values_ratio"] > 30 and doc["storage"]["bytes_ratio"] > 1
    assert 0.5 < doc["image"]["ssim"] <= 1.0
    from fhm.fit import study

    rd = study.rate_distortion(truth[1], [1, 6, 1000], name="synthetic", image_size=None)
    assert [c["k"] for c in rd["cases"]] == sorted({1, 6, 8, 360})  # paper_k = round(360 / 44.5) = 8
    assert sum(c["paper_ratio"] for c in rd["cases"]) == 1
    err = [c["geometry"]["symmetric_mean"] for c in rd["cases"]]
    assert err[0] > err[-1]
    assert "synthetic" in study.table(rd)
    study.plot(rd, tmp_path / "rd.png")
    assert (tmp_path / "rd.png").stat().st_size > 1000


def test_cli(truth, tmp_path):
    from fhm.fit import cli

    src, out, js = tmp_path / "in.usdc", tmp_path / "out.usdc", tmp_path / "fit.json"
    fhm.io.save(truth[1], src)
    ap = argparse.ArgumentParser()
    cli.add_arguments(ap)
    assert cli.run(ap.parse_args([str(src), "-o", str(out), "--bundles", "6", "--json", str(js),
                                  "--image-size", "32"])) == 0
    g = fhm.io.load(out)
    assert isinstance(g, Groom) and g.n_bundles == 6
    doc = json.loads(js.read_text())
    assert doc["bundles"] == 6 and "image" in doc and "geometry" in doc
    with pytest.raises(FhmError):
        cli.run(ap.parse_args([str(src), "-o", str(out), "--bundles", "0"]))
    with pytest.raises(FhmError):
        cli.run(ap.parse_args([str(out), "-o", str(out), "--bundles", "3"]))  # a groom, not strands


def test_kmeans_assigns_through_a_kd_tree_from_many_clusters_on():
    """From KDTREE_CLUSTERS clusters on, the assignment goes through scipy's k-d tree: the same nearest
    centre as the numba kernel (random data: no ties), so the same clustering."""
    from fhm.fit import _kernels
    from fhm.fit.fitting import KDTREE_CLUSTERS, _tree_assign

    rng = np.random.default_rng(7)
    x = rng.normal(size=(3000, 15))
    centers = x[rng.choice(3000, KDTREE_CLUSTERS + 44, replace=False)] + rng.normal(0, 0.01, (KDTREE_CLUSTERS + 44, 15))
    a_lab, a_d = np.empty(3000, np.int64), np.empty(3000)
    b_lab, b_d = np.empty(3000, np.int64), np.empty(3000)
    _kernels.assign(x, centers, a_lab, a_d)
    _tree_assign(x, centers, b_lab, b_d)
    np.testing.assert_array_equal(a_lab, b_lab)
    np.testing.assert_allclose(a_d, b_d, rtol=1e-9)
    labels, _ = fhm.fit.kmeans(x, KDTREE_CLUSTERS + 44, seed=1)
    assert labels.min() >= 0 and labels.max() < KDTREE_CLUSTERS + 44
    np.testing.assert_array_equal(labels, fhm.fit.kmeans(x, KDTREE_CLUSTERS + 44, seed=1)[0])
