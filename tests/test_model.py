"""The model layer validates once, at construction, and names what is wrong."""

import numpy as np
import pytest

import fhm
from fhm.errors import LimitError, ValidationError
from fhm.model import limits

from grooms import random_groom


def _groom_kwargs(b=3, p=20):
    return dict(guides=np.zeros((b, p, 3)), branch_count=np.full(b, 5), thickness=np.full(b, 0.01),
                randomness=np.full(b, 0.1), scalp_direction=np.tile([0.0, 1.0, 0.0], (b, 1)))


def test_valid_groom_coerces_to_documented_dtypes_and_is_readonly():
    g = fhm.Groom(**_groom_kwargs())
    assert g.guides.dtype == np.float32 and g.guides.flags.c_contiguous
    assert g.branch_count.dtype == np.int32
    assert g.thickness.dtype == g.randomness.dtype == g.scalp_direction.dtype == np.float32
    assert g.total_hairs == 3 + 15 and g.n_bundles == 3 and g.points_per_guide == 20
    with pytest.raises(ValueError):
        g.guides[0, 0, 0] = 1.0


def test_storage_values_count_like_the_paper():
    g = fhm.Groom(**_groom_kwargs(b=1))
    assert g.storage_values == 20 * 3 + 1 + 1 + 1 + 3 == 66


@pytest.mark.parametrize("field,value,attribute,index,words", [
    ("guides", np.zeros((3, 20, 2)), "guides", None, "shape"),
    ("guides", np.zeros((3, 1, 3)), "guides", None, "at least 2 points"),
    ("guides", np.zeros((0, 20, 3)), "guides", None, "at least one bundle"),
    ("branch_count", [5, -1, 5], "branch_count", 1, ">= 0"),
    ("branch_count", [5, 1.5, 5], "branch_count", 1, "integers"),
    ("branch_count", [5, 5], "branch_count", None, "shape"),
    ("thickness", [0.1, -0.1, 0.1], "thickness", 1, ">= 0"),
    ("thickness", [0.1, np.nan, 0.1], "thickness", 1, "not finite"),
    ("randomness", [0.1, 0.1, np.inf], "randomness", 2, "not finite"),
    ("scalp_direction", [[0, 1, 0], [0, 2, 0], [0, 1, 0]], "scalp_direction", 1, "unit vector"),
    ("scalp_direction", [[0, 1, 0], [0, 1, 0], [0, 0, 0]], "scalp_direction", 2, "unit vector"),
    ("seed", -1, "seed", None, "[0,"),
    ("seed", 2**40, "seed", None, "[0,"),
    ("seed", 1.5, "seed", None, "integer"),
    ("hair_width", 0.0, "hair_width", None, "positive"),
    ("color", np.zeros((2, 3)), "color", None, "shape"),
])
def test_bad_groom_names_attribute_and_index(field, value, attribute, index, words):
    kw = _groom_kwargs()
    kw[field] = value
    with pytest.raises(ValidationError) as err:
        fhm.Groom(**kw)
    assert err.value.attribute == attribute
    assert err.value.index == index
    assert words in str(err.value)


def test_nan_guide_point_reports_bundle_point_and_axis():
    kw = _groom_kwargs()
    kw["guides"][2, 7, 1] = np.nan
    with pytest.raises(ValidationError, match=r"guides'\[2, 7, 1\]: value nan is not finite"):
        fhm.Groom(**kw)


def test_float64_overflow_to_float32_is_caught():
    kw = _groom_kwargs()
    kw["guides"][0, 3, 0] = 1e300
    with pytest.raises(ValidationError, match="not finite"):
        fhm.Groom(**kw)


def test_absurd_branch_count_fails_before_allocation():
    kw = _groom_kwargs()
    kw["branch_count"] = [5, 10**12, 5]
    with pytest.raises(LimitError, match="MAX_HAIRS"):
        fhm.Groom(**kw)
    kw["branch_count"] = [5, 2**31 + 5, 5]  # would overflow int32: caught as too large, not wrapped
    with pytest.raises(ValidationError):
        fhm.Groom(**kw)


def test_point_cap_counts_expanded_points(monkeypatch):
    monkeypatch.setattr(limits, "MAX_POINTS", 1000)
    kw = _groom_kwargs(b=3, p=20)
    kw["branch_count"] = [10, 10, 10]  # 33 hairs x 20 points = 660
    fhm.Groom(**kw)
    kw["branch_count"] = [20, 20, 20]  # 63 x 20 = 1260 > 1000
    with pytest.raises(LimitError, match="MAX_POINTS"):
        fhm.Groom(**kw)


def test_strands_uniform_and_ragged():
    s = fhm.Strands(np.zeros((4, 5, 3)))
    assert s.points.shape == (4, 5, 3) and s.is_uniform and (s.bundle_id == -1).all()
    r = fhm.Strands(np.arange(27.0).reshape(9, 3), [2, 3, 4], widths=[1e-4, 2e-4, 3e-4])
    assert not r.is_uniform
    np.testing.assert_array_equal(r.strand(1), np.arange(6.0, 15.0).reshape(3, 3))
    np.testing.assert_array_equal(r.widths, np.float32([1e-4] * 2 + [2e-4] * 3 + [3e-4] * 4))
    with pytest.raises(ValidationError, match="differing point counts"):
        _ = r.points


@pytest.mark.parametrize("kwargs,attribute,index", [
    (dict(points=np.zeros((9, 3)), counts=[2, 3, 3]), "counts", None),      # sum 8 != 9
    (dict(points=np.zeros((9, 3)), counts=[2, 1, 6]), "counts", 1),         # fewer than 2 points
    (dict(points=np.zeros((9, 3)), counts=[2, -3, 10]), "counts", 1),
    (dict(points=np.zeros((9, 3))), "counts", None),                        # flat without counts
    (dict(points=np.zeros((3, 4, 3)), bundle_id=[0, -2, 1]), "bundle_id", 1),
    (dict(points=np.zeros((3, 4, 3)), is_guide=[0, 2, 1]), "is_guide", 1),
    (dict(points=np.zeros((3, 4, 3)), widths=-1.0), "widths", 0),
    (dict(points=np.full((3, 4, 3), np.nan)), "points", (0, 0)),
])
def test_bad_strands(kwargs, attribute, index):
    with pytest.raises(ValidationError) as err:
        fhm.Strands(**kwargs)
    assert err.value.attribute == attribute
    assert err.value.index == index


def test_strands_cap(monkeypatch):
    monkeypatch.setattr(limits, "MAX_HAIRS", 10)
    with pytest.raises(LimitError):
        fhm.Strands(np.zeros((11, 2, 3)))


def test_head_ellipsoid_mesh_is_closed_outward_and_on_the_ellipsoid():
    radii = np.array([0.075, 0.095, 0.09])
    head = fhm.Head.ellipsoid(radii, center=(0, 1.6, 0), rings=12, segments=16)
    v = head.vertices.astype(np.float64)
    np.testing.assert_allclose(head.ellipsoid_level(v), 1.0, atol=1e-5)
    tri = v[head.faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert (np.einsum("ij,ij->i", normal, tri.mean(1) - head.ellipsoid_center) > 0).all()
    # closed: every edge is shared by exactly two faces, in opposite directions
    edges = np.concatenate([head.faces[:, [0, 1]], head.faces[:, [1, 2]], head.faces[:, [2, 0]]])
    fwd = {tuple(e) for e in edges}
    assert len(fwd) == len(edges) and all((b, a) in fwd for a, b in fwd)


def test_bad_head():
    with pytest.raises(ValidationError, match="vertex index"):
        fhm.Head(np.zeros((3, 3)), [[0, 1, 3]])
    with pytest.raises(ValidationError, match="both"):
        fhm.Head(np.zeros((3, 3)), [[0, 1, 2]], ellipsoid_radii=(1, 1, 1))
    with pytest.raises(ValidationError) as err:
        fhm.Head(np.zeros((3, 3)), [[0, 1, 2]], ellipsoid_radii=(1, 0, 1), ellipsoid_center=(0, 0, 0))
    assert err.value.attribute == "ellipsoid_radii" and err.value.index == 1


def test_with_revalidates():
    g = random_groom(np.random.default_rng(1))
    h = g.with_(randomness=g.randomness * 2)
    np.testing.assert_array_equal(h.randomness, g.randomness * 2)
    with pytest.raises(ValidationError):
        g.with_(randomness=-g.randomness - 1)
