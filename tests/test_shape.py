"""The fractional-shape extension of the bundle (Groom.shape, fhm.generate.shape): the model, its
expansion, its USD storage and its fit, including recovery of known synthetic shape variation."""

import numpy as np
import pytest

import fhm
import fhm.fit
import fhm.generate
import fhm.io
from fhm.errors import FileFormatError, ValidationError
from fhm.generate import TRUNCATED_STD, expand, hair_offsets
from fhm.generate import shape as S
from fhm.model import Groom


def _groom(seed=0, bundles=6, points=12, rank=3, knots=4, branches=400, scale=0.01, head=None):
    """A synthetic groom: straight guides along -Y, thickness 5 mm, no randomness, random shape modes."""
    rng = np.random.default_rng(seed)
    roots = np.c_[np.arange(bundles) * 0.1 - 0.2, np.zeros(bundles), rng.uniform(-0.02, 0.02, bundles)]
    t = np.linspace(0.0, 0.2, points)
    guides = roots[:, None, :] + t[None, :, None] * np.array([0.0, -1.0, 0.0])
    modes = rng.normal(0.0, scale, (bundles, rank, knots, 3)) * np.linspace(0.5, 1.0, knots)[None, None, :, None]
    return Groom(guides=guides, branch_count=np.full(bundles, branches), thickness=np.full(bundles, 0.005),
                 randomness=np.zeros(bundles), scalp_direction=np.tile([0.0, 1.0, 0.0], (bundles, 1)), seed=seed,
                 shape=modes, head=head)


# -- the model ------------------------------------------------------------------------------
def test_shape_is_validated():
    g = _groom()
    with pytest.raises(ValidationError, match="R >= 2"):
        g.with_(shape=np.zeros((6, 1, 4, 3)))
    with pytest.raises(ValidationError, match="Q <= P - 1"):
        g.with_(shape=np.zeros((6, 2, 12, 3)))
    with pytest.raises(ValidationError, match="shape"):
        g.with_(shape=np.zeros((5, 2, 4, 3)))
    bad = np.zeros((6, 2, 4, 3))
    bad[2, 1, 0, 0] = np.nan
    with pytest.raises(ValidationError) as err:
        g.with_(shape=bad)
    assert err.value.attribute == "shape"
    assert g.storage_values == g.with_(shape=None).storage_values + 6 * 3 * 4 * 3
    assert g.shape_rank == 3 and g.with_(shape=None).shape_rank == 0


# -- frames and knots ------------------------------------------------------------------------
def test_frames_are_orthonormal_and_rotation_minimising():
    rng = np.random.default_rng(1)
    guides = np.cumsum(rng.normal(0, 0.004, (20, 15, 3)) + [0.0, -0.02, 0.0], axis=1)  # turns below ~0.5 rad
    normals = rng.normal(size=(20, 3))
    t, u, v = S.frames(guides, normals)
    for a in (t, u, v):
        np.testing.assert_allclose(np.linalg.norm(a, axis=2), 1.0, atol=1e-12)
    np.testing.assert_allclose((t * u).sum(2), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.cross(t, u), v, atol=1e-12)
    seg = np.diff(guides, axis=1)
    np.testing.assert_allclose(t[:, :-1], seg / np.linalg.norm(seg, axis=2, keepdims=True), atol=1e-12)
    # transported by projection: consecutive normals turn no more than the tangents do
    turn_u = np.arccos(np.clip((u[:, 1:] * u[:, :-1]).sum(2), -1, 1))
    turn_t = np.arccos(np.clip((t[:, 1:] * t[:, :-1]).sum(2), -1, 1))
    assert (turn_u <= turn_t + 1e-9).all()


def test_knot_weights_are_hats_over_arc_length():
    rng = np.random.default_rng(2)
    guides = np.cumsum(rng.uniform(0.001, 0.02, (5, 30, 3)), axis=1)
    w = S.knot_weights(guides, 5)
    assert (w >= 0).all() and (w <= 1).all()
    np.testing.assert_array_equal(w[:, 0], 0.0)  # zero at the root
    np.testing.assert_allclose(w[:, -1], np.tile([0, 0, 0, 0, 1.0], (5, 1)), atol=1e-12)  # the tip is the last knot
    # between the first knot and the tip the weights sum to one (linear interpolation)
    seg = np.linalg.norm(np.diff(guides, axis=1), axis=2)
    s = np.concatenate([np.zeros((5, 1)), np.cumsum(seg, 1)], 1) / seg.sum(1, keepdims=True)
    inside = s >= 0.2
    np.testing.assert_allclose(w.sum(2)[inside], 1.0, atol=1e-12)
    np.testing.assert_allclose(w.sum(2)[~inside], s[~inside] * 5, atol=1e-12)


def test_coefficients_are_counter_based_truncated_normals():
    b = np.repeat(np.arange(50), 400)
    k = np.tile(np.arange(400), 50)
    z = S.coefficients(3, b, k, 2)
    assert (np.abs(z) <= 2.0).all()
    assert abs(z.mean()) < 0.01
    np.testing.assert_allclose(z.std(axis=0), TRUNCATED_STD, rtol=0.02)
    assert abs(np.corrcoef(z.T)[0, 1]) < 0.02
    np.testing.assert_array_equal(S.coefficients(3, b[123:125], k[123:125], 2), z[123:125])
    assert not np.array_equal(S.coefficients(4, b[:10], k[:10], 2), z[:10])


# -- expansion ------------------------------------------------------------------------------
def test_expansion_keeps_the_guides_and_the_roots_and_subsets_agree():
    g = _groom(branches=30)
    full = expand(g)
    plain = expand(g.with_(shape=None))
    off = hair_offsets(g)
    np.testing.assert_array_equal(full.points[off[:-1]], g.guides)  # guides bit-identical
    np.testing.assert_array_equal(full.points[:, 0], plain.points[:, 0])  # deviation is zero at the root
    assert np.abs(full.points - plain.points).max() > 1e-3  # the modes move the branches
    sub = expand(g, bundles=[4, 1])
    np.testing.assert_array_equal(sub.points[: off[5] - off[4]], full.points[off[4]:off[5]])
    np.testing.assert_array_equal(sub.points[off[5] - off[4]:], full.points[off[1]:off[2]])
    np.testing.assert_array_equal(expand(g).points, full.points)  # deterministic


def test_expansion_adds_the_modes_as_documented():
    """Oracle: branch k of bundle b moves by z0 m0 + z1 m1 + z2 m2, z0, z1 its root offset over the
    thickness in the scalp's tangent basis, z2 the counter-based normal; m_r the knot values
    interpolated in the guide's frame."""
    g = _groom(branches=7, bundles=3)
    got = expand(g).points.astype(np.float64)
    base = expand(g.with_(shape=None)).points.astype(np.float64)
    t, u, v = S.frames(g.guides.astype(np.float64), g.scalp_direction.astype(np.float64))
    w = S.knot_weights(g.guides.astype(np.float64), 4)
    from fhm.generate.expansion import tangent_frames

    t1, t2 = tangent_frames(g.scalp_direction.astype(np.float64))
    off = hair_offsets(g)
    for b in range(3):
        for k in range(7):
            h = off[b] + 1 + k
            o = base[h, 0] - g.guides[b, 0]
            z = [o @ t1[b] / 0.005, o @ t2[b] / 0.005, S.coefficients(g.seed, np.array([b]), np.array([k]), 1)[0, 0]]
            dev = np.zeros((12, 3))
            for r in range(3):
                for q in range(4):
                    m = g.shape[b, r, q]
                    dev += z[r] * w[b, :, q, None] * (m[0] * t[b] + m[1] * u[b] + m[2] * v[b])
            np.testing.assert_allclose(got[h], base[h] + dev, atol=2e-6)


def test_screen_space_expansion_carries_the_modes_too():
    g = fhm.generate.fig1("f")
    shaped = g.with_(shape=np.full((1, 2, 4, 3), 0.004))
    a = expand(shaped, space="screen").points
    b = expand(g, space="screen").points
    np.testing.assert_array_equal(a[0], b[0])
    assert np.abs(a - b).max() > 1e-3


# -- USD ------------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_shape_modes_round_trip_through_usd(tmp_path, suffix):
    g = _groom(branches=5)
    path = fhm.io.save(g, tmp_path / f"g{suffix}")
    back = fhm.io.load(path)
    np.testing.assert_array_equal(back.shape, g.shape)
    np.testing.assert_array_equal(expand(back).points, expand(g).points)
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(path))
    prim = stage.GetPrimAtPath("/Groom/Guides")
    pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar("fhm:shapeModes")
    assert pv.GetInterpolation() == "uniform" and pv.GetElementSize() == 3 * 4 * 3
    assert UsdGeom.PrimvarsAPI(prim).GetPrimvar("fhm:shapeRank").Get() == 3
    # a groom without modes writes neither primvar
    plain = fhm.io.save(g.with_(shape=None), tmp_path / f"p{suffix}")
    stage = Usd.Stage.Open(str(plain))
    prim = stage.GetPrimAtPath("/Groom/Guides")
    assert not UsdGeom.PrimvarsAPI(prim).GetPrimvar("fhm:shapeModes")


def test_bad_shape_primvars_are_one_line_errors(tmp_path):
    from pxr import Usd, UsdGeom

    g = _groom(branches=5)
    for what, edit in {
        "elementSize": lambda api: api.GetPrimvar("fhm:shapeModes").SetElementSize(7),
        "shapeRank": lambda api: api.GetPrimvar("fhm:shapeRank").Set(0),
        "values": lambda api: api.GetPrimvar("fhm:shapeModes").Set([0.0] * 36),
    }.items():
        path = fhm.io.save(g, tmp_path / f"{what}.usda")
        stage = Usd.Stage.Open(str(path))
        edit(UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/Groom/Guides")))
        stage.GetRootLayer().Save()
        del stage
        with pytest.raises(FileFormatError) as err:
            fhm.io.load(path)
        text = str(err.value)
        assert "\n" not in text and str(path) in text and "fhm:shape" in text, text


# -- fitting ---------------------------------------------------------------------------------
def _recovery_errors(truth: Groom, fitted_modes: np.ndarray) -> tuple[float, float]:
    """Worst relative error of the coupled modes, and of the free mode's covariance (its sign is free)."""
    err_coupled, err_free = [], []
    for b in range(truth.n_bundles):
        want, got = truth.shape[b], fitted_modes[b]
        err_coupled.append(np.abs(got[:2] - want[:2]).max() / np.abs(want[:2]).max())
        cov_w = np.outer(want[2].ravel(), want[2].ravel())
        cov_g = np.outer(got[2].ravel(), got[2].ravel())
        err_free.append(np.abs(cov_g - cov_w).max() / np.abs(cov_w).max())
    return max(err_coupled), max(err_free)


def test_fit_modes_recover_known_shape_variation():
    """Expand a groom with known modes; the estimator, given its bundles, recovers the coupled modes
    directly and the free mode up to sign (its covariance)."""
    truth = _groom(seed=5, bundles=4, branches=1500, rank=3, scale=0.01)
    hair = expand(truth)
    pts = hair.points.astype(np.float64)
    guide_index = np.flatnonzero(hair.is_guide)
    modes = S.fit_modes(pts, hair.bundle_id, guide_index, truth.scalp_direction, truth.thickness, 3, 4)
    coupled, free = _recovery_errors(truth, modes)
    assert coupled < 0.05, coupled
    assert free < 0.15, free


def _world_maps(g: Groom) -> tuple[np.ndarray, np.ndarray]:
    """Bundle 0's coupled map (world root offset -> world deviation curve, (3, P, 3): the images of the
    world axes, zero along the scalp normal) and its free modes' covariance (P*3, P*3), in world terms:
    comparable whatever basis and scalp-direction sign a fit chose."""
    from fhm.generate.expansion import tangent_frames

    curves = S.mode_curves(g)[0]  # (R, P, 3)
    n = g.scalp_direction[:1].astype(np.float64)
    t1, t2 = tangent_frames(n)
    th = float(g.thickness[0])
    coupled = np.stack([(e @ t1[0]) / th * curves[0] + (e @ t2[0]) / th * curves[1] for e in np.eye(3)])
    free = curves[2:].reshape(len(curves) - 2, -1)
    return coupled, free.T @ free


def test_fit_recovers_a_bundles_shape_variation_end_to_end():
    """fhm.fit.fit on the expanded hair of one synthetic bundle: thickness and the shape variation back,
    in world terms (the fit picks its own guide, a member near the middle, and its own scalp-direction
    sign, so the modes are compared as the maps they stand for). Randomness is 0: the modes hold the
    members' whole deviation."""
    truth = _groom(seed=6, bundles=1, branches=3000, rank=3, scale=0.01)
    g = fhm.fit.fit(expand(truth), 1, shape_rank=3, shape_knots=4)
    assert g.n_bundles == 1 and g.shape.shape == (1, 3, 4, 3)
    np.testing.assert_array_equal(g.randomness, 0.0)
    np.testing.assert_allclose(g.thickness, 0.005, rtol=0.1)
    assert np.linalg.norm(g.guides[0] - truth.guides[0], axis=1).max() < 0.01
    want_c, want_f = _world_maps(truth)
    got_c, got_f = _world_maps(g)
    assert np.abs(got_c - want_c).max() < 0.1 * np.abs(want_c).max()
    assert np.abs(got_f - want_f).max() < 0.3 * np.abs(want_f).max()


def test_fit_without_shape_is_unchanged_and_rank_is_checked():
    hair = expand(_groom(branches=20).with_(shape=None))
    a = fhm.fit.fit(hair, 6)
    assert a.shape is None
    with pytest.raises(ValidationError) as err:
        fhm.fit.fit(hair, 6, shape_rank=1)
    assert err.value.attribute == "shape_rank"


def test_shape_modes_bring_real_hair_closer_than_the_paper_bundles():
    """On the TressFX ponytail (real hair), fractional-shape fitted with the same bundles is closer to the
    hair than the paper's bundles under the matching distance."""
    from pathlib import Path

    from fhm.compare.metrics import strand_distances

    hair = fhm.io.load(Path(__file__).parent / "data" / "tressfx" / "ponytail_back.tfx")
    plain = expand(fhm.fit.fit(hair, 20))
    shaped = expand(fhm.fit.fit(hair, 20, shape_rank=3))
    d_plain = strand_distances(plain, hair, match_cap=600)
    d_shape = strand_distances(shaped, hair, match_cap=600)
    assert d_shape["relative_emd"] < d_plain["relative_emd"], (d_shape, d_plain)


# -- export ----------------------------------------------------------------------------------
@pytest.mark.parametrize("target", ["generic", "blender", "houdini", "unreal"])
def test_export_writes_the_modes_as_per_curve_vectors(tmp_path, target):
    from pxr import Usd, UsdGeom

    import usd_exporters
    from usd_exporters.targets import get_target, shape_primvar

    g = _groom(branches=5)
    path = tmp_path / f"{target}.usda"
    usd_exporters.export(g, path, target=target)
    assert not [f for f in usd_exporters.check(path) if f.severity == "error"]
    stage = Usd.Stage.Open(str(path))
    api = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/Groom/Guides"))
    scale = 1.0 / get_target(target).meters_per_unit
    for r in range(3):
        for q in range(4):
            pv = api.GetPrimvar(shape_primvar(r, q))
            assert pv.GetInterpolation() == "uniform" and str(pv.GetTypeName()) == "float3[]"
            np.testing.assert_allclose(np.array(pv.Get()), g.shape[:, r, q] * scale, rtol=1e-6)
