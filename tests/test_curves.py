"""fhm.io.curves: cubic and linear BasisCurves evaluated to polylines, the USD schema as the oracle.

Oracles: pxr's UsdGeom.BasisCurves.Compute* (segment and data counts), the schema documentation's
tables and definitions (usdGeom/basisCurves.h: segment indexing, periodic repetition of
'4 - vstep' vertices, pinned phantom points), a naive per-segment reference written here from those
definitions, and closed-form polynomial identities (blossoms) where a basis reproduces a polynomial.
"""

from __future__ import annotations

import itertools
import tracemalloc

import numpy as np
import pytest
from pxr import Usd, UsdGeom, Vt

from fhm.errors import LimitError, ValidationError
from fhm.io import curves
from fhm.io.curves import BASES, TYPES, WRAPS, Evaluation, evaluate, segment_counts, varying_size
from fhm.model import limits

COMBOS = list(itertools.product(TYPES, BASES, WRAPS))
CUBIC = [(b, w) for b in BASES for w in WRAPS]

# The schema's basis matrices, typed in again here (row vector [t^3, t^2, t, 1] on the left).
SPEC_MATRIX = {
    "bezier": np.array([[-1, 3, -3, 1], [3, -6, 3, 0], [-3, 3, 0, 0], [1, 0, 0, 0]]) / 1.0,
    "bspline": np.array([[-1, 3, -3, 1], [3, -6, 3, 0], [-3, 0, 3, 0], [1, 4, 1, 0]]) / 6.0,
    "catmullRom": np.array([[-1, 3, -3, 1], [2, -5, 4, -1], [-1, 0, 1, 0], [0, 2, 0, 0]]) / 2.0,
}
SPEC_VSTEP = {"bezier": 3, "bspline": 1, "catmullRom": 1}


# --------------------------------------------------------------------------------------------
# oracles
# --------------------------------------------------------------------------------------------
_STAGE = Usd.Stage.CreateInMemory()  # kept alive: a schema object does not hold its stage


def _pxr(type, basis, wrap, counts) -> UsdGeom.BasisCurves:
    c = UsdGeom.BasisCurves.Define(_STAGE, "/c")
    c.CreateTypeAttr(type)
    c.CreateBasisAttr(basis)
    c.CreateWrapAttr(wrap)
    c.CreateCurveVertexCountsAttr(Vt.IntArray([int(n) for n in counts]))
    return c


def _spec_valid(n, type, basis, wrap) -> bool:
    """Validity per the schema's table (its '>' read as '>=', as its own examples [2 3 2 5] and [3 7] need);
    periodic curves need 3 vertices, pinned is nonperiodic except for cubic bspline/catmullRom."""
    if type == "linear":
        return n >= (3 if wrap == "periodic" else 2)
    v = SPEC_VSTEP[basis]
    if wrap == "pinned" and basis != "bezier":
        return n >= 2
    if wrap == "periodic":
        return n >= 3 and n % v == 0
    return n >= 4 and (n - 4) % v == 0


def _reference(points, counts, type, basis, wrap, s):
    """Naive evaluation, curve by curve and segment by segment, straight from the schema text."""
    out, off = [], 0
    for n in counts:
        p = [np.asarray(x, float) for x in points[off:off + n]]
        off += n
        if type == "linear":
            out.extend(p + ([p[0]] if wrap == "periodic" else []))
            continue
        m, v = SPEC_MATRIX[basis], SPEC_VSTEP[basis]
        if wrap == "pinned" and basis != "bezier":
            p = [2 * p[0] - p[1], *p, 2 * p[-1] - p[-2]]  # phantom points P[-1], P[n]
            nseg = len(p) - 3
        elif wrap == "periodic":
            p = p + p[: 4 - v]  # "the number of vertices repeated is '4 - vstep'"
            nseg = n // v
        else:
            nseg = (n - 4) // v + 1
        for k in range(nseg):
            ctrl = np.array(p[k * v: k * v + 4])
            for j in range(s):
                t = j / s
                out.append(np.array([t**3, t**2, t, 1.0]) @ m @ ctrl)
        out.append(np.array([1.0, 1.0, 1.0, 1.0]) @ m @ ctrl)
    return np.array(out).reshape(-1, np.asarray(points).shape[1] if len(points) else 3)


def _valid_counts(type, basis, wrap, rng, k=6):
    pool = [n for n in range(2, 25) if _spec_valid(n, type, basis, wrap)]
    return rng.choice(pool, size=k).astype(np.int64)


def _blossom(coef, u, v, w):
    """Blossom (polar form) of the cubic a0 + a1 x + a2 x^2 + a3 x^3, per coordinate."""
    a0, a1, a2, a3 = coef
    return a3 * u * v * w + a2 * (u * v + v * w + u * w) / 3 + a1 * (u + v + w) / 3 + a0


def _poly(coef, x):
    a0, a1, a2, a3 = coef
    return a0 + a1 * x + a2 * x**2 + a3 * x**3


CUBIC_COEF = (np.array([0.5, -1.0, 2.0]), np.array([1.0, 0.25, -0.5]), np.array([-0.3, 0.7, 0.1]),
              np.array([0.2, -0.05, 0.4]))


def _derivatives(samples: np.ndarray, s: int):
    """d/dt at t = 0 and t = 1 of the cubic through s + 1 samples at t = j / s (exact for a cubic)."""
    t = np.arange(s + 1) / s
    fit = [np.polynomial.Polynomial.fit(t, samples[:, d], 3, domain=[0, 1], window=[0, 1]) for d in range(3)]
    return (np.array([f.deriv()(0.0) for f in fit]), np.array([f.deriv()(1.0) for f in fit]))


# --------------------------------------------------------------------------------------------
# counts, against pxr and the schema tables
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("type, basis, wrap", COMBOS)
def test_segment_counts_match_pxr(type, basis, wrap):
    valid = [n for n in range(0, 40) if _spec_valid(n, type, basis, wrap)]
    counts = np.array(valid * 2, dtype=np.int64)
    expected = list(_pxr(type, basis, wrap, counts).ComputeSegmentCounts(Usd.TimeCode.Default()))
    assert segment_counts(counts, type, basis, wrap).tolist() == expected
    for n in range(0, 40):
        if n not in valid:
            with pytest.raises(ValidationError, match=r"curveVertexCounts'\[1\]"):
                segment_counts([valid[0], n], type, basis, wrap)


@pytest.mark.parametrize("type, basis, wrap", COMBOS)
def test_data_sizes_match_pxr_where_pxr_follows_the_schema(type, basis, wrap):
    counts = _valid_counts(type, basis, wrap, np.random.default_rng(1), k=9)
    c = _pxr(type, basis, wrap, counts)
    tc = Usd.TimeCode.Default()
    ev = Evaluation(counts, type=type, basis=basis, wrap=wrap)
    assert ev.expected_size("vertex") == c.ComputeVertexDataSize(tc)
    assert ev.expected_size("uniform") == c.ComputeUniformDataSize(tc)
    assert ev.expected_size("constant") == 1
    pxr_differs = (type == "linear" and wrap == "periodic") or (
        type == "cubic" and wrap == "pinned" and basis != "bezier")
    if not pxr_differs:
        assert varying_size(counts, type, basis, wrap) == c.ComputeVaryingDataSize(tc)
    # The schema's varying table, always: segments + 1 per open curve, segments per periodic one.
    seg = segment_counts(counts, type, basis, wrap)
    expected = int(seg.sum()) + (0 if wrap == "periodic" else len(counts))
    assert varying_size(counts, type, basis, wrap) == expected == ev.expected_size("varying")
    assert ev.expected_size("faceVarying") == expected


def test_the_schema_example_table():
    """basisCurves.h: 'As an example of deriving per curve segment and varying primvar data counts'."""
    rows = [
        ("nonperiodic", "linear", "bezier", [2, 3, 2, 5], [1, 2, 1, 4], [2, 3, 2, 5]),
        ("nonperiodic", "cubic", "bezier", [4, 7, 10, 4, 7], [1, 2, 3, 1, 2], [2, 3, 4, 2, 3]),
        ("nonperiodic", "cubic", "bspline", [5, 4, 6, 7], [2, 1, 3, 4], [3, 2, 4, 5]),
        ("periodic", "cubic", "bezier", [6, 9, 6], [2, 3, 2], [2, 3, 2]),
        ("periodic", "linear", "bezier", [3, 7], [3, 7], [3, 7]),
    ]
    for wrap, type, basis, counts, seg, vary in rows:
        assert segment_counts(counts, type, basis, wrap).tolist() == seg
        for n, v in zip(counts, vary):
            assert varying_size([n], type, basis, wrap) == v


def test_pinned_varying_size_is_the_schema_table_not_pxr():
    """Pinned: n - 1 segments, so n varying values (table 'nonperiodic/pinned: segmentCounts[i] + 1');
    pxr 26.11's ComputeVaryingDataSize and Storm still count the nonperiodic n - 2 (OpenUSD issue #2775)."""
    for basis in ("bspline", "catmullRom"):
        assert segment_counts([7, 2], "cubic", basis, "pinned").tolist() == [6, 1]
        assert varying_size([7, 2], "cubic", basis, "pinned") == 9


def test_absurd_counts_are_limit_errors():
    with pytest.raises(LimitError, match=r"curveVertexCounts'\[1\].*MAX_POINTS"):
        segment_counts([4, 10**15], "cubic", "bspline", "nonperiodic")


# --------------------------------------------------------------------------------------------
# values
# --------------------------------------------------------------------------------------------
def test_bezier_segment_by_hand():
    pts = np.array([[0, 0, 0], [1, 2, 0], [3, 2, 0], [4, 0, 0]], float)
    poly, counts, _ = evaluate(pts, [4], type="cubic", basis="bezier", samples_per_segment=2)
    assert counts.tolist() == [3]
    np.testing.assert_array_equal(poly, [[0, 0, 0], [2, 1.5, 0], [4, 0, 0]])


def test_bezier_passes_through_every_third_point():
    pts = np.random.default_rng(2).normal(size=(7, 3))
    s = 5
    poly, counts, _ = evaluate(pts, [7], type="cubic", basis="bezier", samples_per_segment=s)
    assert counts.tolist() == [2 * s + 1]
    np.testing.assert_allclose(poly[[0, s, 2 * s]], pts[[0, 3, 6]], rtol=0, atol=1e-14)


def test_catmull_rom_interpolates_its_middle_points_with_central_tangents():
    p = np.array([[0, 0, 0], [1, 1, 0], [3, 1, 1], [4, -1, 2]], float)
    s = 8
    poly, _, _ = evaluate(p, [4], type="cubic", basis="catmullRom", samples_per_segment=s)
    np.testing.assert_array_equal(poly[0], p[1])
    np.testing.assert_allclose(poly[-1], p[2], rtol=0, atol=1e-14)
    d0, d1 = _derivatives(poly, s)
    np.testing.assert_allclose(d0, (p[2] - p[0]) / 2, atol=1e-10)
    np.testing.assert_allclose(d1, (p[3] - p[1]) / 2, atol=1e-10)


def test_bspline_first_point_is_the_weighted_average():
    p = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], float)
    poly, _, _ = evaluate(p, [4], type="cubic", basis="bspline", samples_per_segment=4)
    np.testing.assert_allclose(poly[0], (p[0] + 4 * p[1] + p[2]) / 6, rtol=0, atol=1e-15)
    np.testing.assert_allclose(poly[-1], (p[1] + 4 * p[2] + p[3]) / 6, rtol=0, atol=1e-15)


def test_bspline_has_linear_precision():
    a, b = np.array([0.3, -1.0, 2.0]), np.array([0.5, 0.25, -0.125])
    n, s = 9, 7
    p = a + b * np.arange(n)[:, None]
    poly, _, _ = evaluate(p, [n], type="cubic", basis="bspline", samples_per_segment=s)
    x = 1 + np.arange((n - 3) * s + 1) / s  # segment k at t is the parameter k + 1 + t
    np.testing.assert_allclose(poly, a + b * x[:, None], rtol=0, atol=1e-13)


def test_bezier_reproduces_a_cubic_from_its_bernstein_control_points():
    segs, s = 3, 6
    cps = []
    for k in range(segs):
        cps += [_blossom(CUBIC_COEF, k, k, k), _blossom(CUBIC_COEF, k, k, k + 1), _blossom(CUBIC_COEF, k, k + 1, k + 1)]
    cps.append(_blossom(CUBIC_COEF, segs, segs, segs))
    poly, _, _ = evaluate(np.array(cps), [len(cps)], type="cubic", basis="bezier", samples_per_segment=s)
    x = np.arange(segs * s + 1) / s
    np.testing.assert_allclose(poly, _poly(CUBIC_COEF, x[:, None]), rtol=0, atol=1e-12)


def test_bspline_reproduces_a_cubic_from_its_blossom_control_points():
    """Marsden's identity: control point i of a uniform cubic B-spline is the blossom at (i-1, i, i+1)."""
    n, s = 8, 5
    cps = np.array([_blossom(CUBIC_COEF, i - 1, i, i + 1) for i in range(n)])
    poly, _, _ = evaluate(cps, [n], type="cubic", basis="bspline", samples_per_segment=s)
    x = 1 + np.arange((n - 3) * s + 1) / s
    np.testing.assert_allclose(poly, _poly(CUBIC_COEF, x[:, None]), rtol=0, atol=1e-12)


def test_catmull_rom_reproduces_quadratics_but_not_cubics_from_samples():
    """Uniform Catmull-Rom on evenly spaced samples: exact for quadratics (central differences are
    exact tangents), not for cubics (the tangent of x^3 comes out 3x^2 + 1)."""
    n, s = 8, 5
    x = 1 + np.arange((n - 3) * s + 1) / s
    quad = (CUBIC_COEF[0], CUBIC_COEF[1], CUBIC_COEF[2], np.zeros(3))
    poly, _, _ = evaluate(_poly(quad, np.arange(n)[:, None]), [n], type="cubic", basis="catmullRom",
                          samples_per_segment=s)
    np.testing.assert_allclose(poly, _poly(quad, x[:, None]), rtol=0, atol=1e-12)
    poly, _, _ = evaluate(_poly(CUBIC_COEF, np.arange(n)[:, None]), [n], type="cubic", basis="catmullRom",
                          samples_per_segment=s)
    assert np.abs(poly - _poly(CUBIC_COEF, x[:, None])).max() > 1e-3
    np.testing.assert_allclose(poly[::s], _poly(CUBIC_COEF, np.arange(1, n - 1)[:, None]), atol=1e-12)


@pytest.mark.parametrize("basis, n", [("bezier", 9), ("bspline", 6), ("catmullRom", 6), ("bspline", 3)])
def test_periodic_curves_close_and_are_c1_at_the_seam(basis, n):
    p = np.random.default_rng(3).normal(size=(n, 3))
    s = 10
    poly, counts, _ = evaluate(p, [n], type="cubic", basis=basis, wrap="periodic", samples_per_segment=s)
    nseg = n // SPEC_VSTEP[basis]
    assert counts.tolist() == [nseg * s + 1]
    np.testing.assert_array_equal(poly[-1], poly[0])
    start, _ = _derivatives(poly[: s + 1], s)
    _, end = _derivatives(poly[-(s + 1):], s)
    if basis != "bezier":  # bezier is C0 at its joints unless the control points are aligned
        np.testing.assert_allclose(end, start, atol=1e-9)
    if basis == "bezier":
        np.testing.assert_array_equal(poly[::s], p[::3][np.arange(nseg + 1) % nseg])


def test_linear_periodic_closes():
    p = np.random.default_rng(4).normal(size=(7, 3))
    poly, counts, _ = evaluate(p, [3, 4], type="linear", wrap="periodic")
    assert counts.tolist() == [4, 5]
    np.testing.assert_array_equal(poly, p[[0, 1, 2, 0, 3, 4, 5, 6, 3]])


@pytest.mark.parametrize("basis", ["bspline", "catmullRom"])
@pytest.mark.parametrize("n", [2, 3, 4, 7])
def test_pinned_curves_start_and_end_at_their_end_points(basis, n):
    p = np.random.default_rng(n).normal(size=(n, 3))
    s = 6
    poly, counts, _ = evaluate(p, [n], type="cubic", basis=basis, wrap="pinned", samples_per_segment=s)
    assert counts.tolist() == [(n - 1) * s + 1]
    np.testing.assert_array_equal(poly[0], p[0])
    np.testing.assert_array_equal(poly[-1], p[-1])
    # Exactly the nonperiodic curve with the schema's phantom points 2 P[0] - P[1] and 2 P[n-1] - P[n-2].
    ext = np.vstack([2 * p[0] - p[1], p, 2 * p[-1] - p[-2]])
    open_poly, _, _ = evaluate(ext, [n + 2], type="cubic", basis=basis, samples_per_segment=s)
    np.testing.assert_allclose(poly, open_poly, rtol=0, atol=1e-13)
    if basis == "catmullRom":  # it also passes through every vertex
        np.testing.assert_allclose(poly[::s], p, rtol=0, atol=1e-13)


@pytest.mark.parametrize("type, basis", [("linear", "bezier"), ("cubic", "bezier")])
def test_pinned_is_nonperiodic_where_the_schema_says_it_changes_nothing(type, basis):
    """'Pinned curves are a special case of nonperiodic curves that only affects the behavior of cubic
    Bspline and Catmull-Rom curves' (pxr's ComputeSegmentCounts agrees)."""
    p = np.random.default_rng(5).normal(size=(11, 3))
    a = evaluate(p, [4, 7], type=type, basis=basis, wrap="pinned")
    b = evaluate(p, [4, 7], type=type, basis=basis, wrap="nonperiodic")
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert varying_size([4, 7], type, basis, "pinned") == varying_size([4, 7], type, basis, "nonperiodic")


@pytest.mark.parametrize("type, basis, wrap", COMBOS)
def test_batches_match_the_naive_reference(type, basis, wrap):
    rng = np.random.default_rng(6)
    counts = _valid_counts(type, basis, wrap, rng, k=7)
    p = rng.normal(size=(int(counts.sum()), 3))
    for s in (1, 3, curves.DEFAULT_SAMPLES):
        poly, pc, ev = evaluate(p, counts, type=type, basis=basis, wrap=wrap, samples_per_segment=s)
        ref = _reference(p, counts, type, basis, wrap, s)
        np.testing.assert_allclose(poly, ref, rtol=0, atol=1e-12)
        seg = segment_counts(counts, type, basis, wrap)
        if type == "linear":
            expected = counts + (1 if wrap == "periodic" else 0)
        else:
            expected = seg * s + 1
        assert pc.tolist() == expected.tolist() == ev.polyline_counts.tolist()
        assert poly.shape == (int(expected.sum()), 3) and poly.dtype == np.float64 and pc.dtype == np.int64
        # one curve at a time gives the same polylines
        off, parts = 0, []
        for n in counts:
            parts.append(evaluate(p[off:off + n], [n], type=type, basis=basis, wrap=wrap, samples_per_segment=s)[0])
            off += n
        np.testing.assert_array_equal(poly, np.vstack(parts))


def test_an_empty_batch():
    poly, counts, ev = evaluate(np.zeros((0, 3)), [], type="cubic", basis="bspline", wrap="pinned")
    assert poly.shape == (0, 3) and counts.shape == (0,)
    assert ev.interpolate(np.zeros(0), "varying").shape == (0,)


# --------------------------------------------------------------------------------------------
# primvar interpolation
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("type, basis, wrap", COMBOS)
def test_vertex_data_follows_the_basis(type, basis, wrap):
    rng = np.random.default_rng(7)
    counts = _valid_counts(type, basis, wrap, rng)
    p = rng.normal(size=(int(counts.sum()), 3))
    poly, _, ev = evaluate(p, counts, type=type, basis=basis, wrap=wrap, samples_per_segment=5)
    np.testing.assert_array_equal(ev.interpolate(p, "vertex"), poly)
    # per coordinate, and with trailing shapes: (K,) and (K, 1, 3)
    np.testing.assert_array_equal(ev.interpolate(p[:, 1], "vertex"), poly[:, 1])
    np.testing.assert_array_equal(ev.interpolate(p[:, None, :], "vertex"), poly[:, None, :])
    # a vertex primvar constant along every curve stays constant
    w = np.repeat(rng.uniform(1, 2, len(counts)), counts)
    np.testing.assert_allclose(ev.interpolate(w, "vertex"), np.repeat(w[np.cumsum(counts) - 1], ev.polyline_counts),
                               rtol=1e-13)


@pytest.mark.parametrize("type, basis, wrap", COMBOS)
def test_varying_data_is_linear_in_t_between_segment_ends(type, basis, wrap):
    rng = np.random.default_rng(8)
    counts = _valid_counts(type, basis, wrap, rng)
    s = 4
    ev = Evaluation(counts, type=type, basis=basis, wrap=wrap, samples_per_segment=s)
    vals = rng.normal(size=(ev.expected_size("varying"), 2))
    out = ev.interpolate(vals, "varying")
    np.testing.assert_array_equal(out, ev.interpolate(vals, "faceVarying"))
    seg = segment_counts(counts, type, basis, wrap)
    expected, voff = [], 0
    for m in seg:
        nv = m if wrap == "periodic" else m + 1
        v = vals[voff:voff + nv]
        voff += nv
        if type == "linear":  # varying is per vertex, as the points
            expected.extend(list(v) + ([v[0]] if wrap == "periodic" else []))
            continue
        for k in range(m):
            a, b = v[k], v[(k + 1) % nv]
            expected.extend((1 - j / s) * a + (j / s) * b for j in range(s))
        expected.append(v[0] if wrap == "periodic" else v[-1])
    np.testing.assert_allclose(out, np.array(expected), rtol=0, atol=1e-14)


def test_uniform_and_constant_data():
    counts = [4, 7, 10]
    ev = Evaluation(counts, type="cubic", basis="bezier", samples_per_segment=3)
    assert ev.polyline_counts.tolist() == [4, 7, 10]
    uni = ev.interpolate(np.array([1, 2, 3], dtype=np.int32), "uniform")
    assert uni.dtype == np.int32 and uni.tolist() == [1] * 4 + [2] * 7 + [3] * 10
    const = ev.interpolate(np.array([[0.1, 0.2, 0.3]]), "constant")
    assert const.shape == (21, 3) and (const == [0.1, 0.2, 0.3]).all()


@pytest.mark.parametrize("interpolation, expected", [("constant", 1), ("uniform", 2), ("vertex", 11),
                                                     ("varying", 5), ("faceVarying", 5)])
def test_wrong_primvar_sizes_say_the_size_expected(interpolation, expected):
    ev = Evaluation([4, 7], type="cubic", basis="bezier")
    with pytest.raises(ValidationError, match=rf"attribute 'widths': {interpolation} interpolation needs "
                                              rf"{expected} values, got {expected + 1}"):
        ev.interpolate(np.ones(expected + 1), interpolation, attribute="widths")


def test_bad_primvars():
    ev = Evaluation([4], type="cubic", basis="bspline")
    with pytest.raises(ValidationError, match="unknown interpolation 'perVertex'; valid: constant, uniform"):
        ev.interpolate(np.ones(4), "perVertex")
    with pytest.raises(ValidationError, match="got a scalar"):
        ev.interpolate(1.0, "constant")
    with pytest.raises(ValidationError, match="must be numeric"):
        ev.interpolate(np.array(["a", "b", "c", "d"]), "vertex")


# --------------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------------
def _one_line(err):
    assert "\n" not in str(err.value)
    return str(err.value)


@pytest.mark.parametrize("type, basis, wrap", COMBOS)
def test_too_few_points(type, basis, wrap):
    smallest = min(n for n in range(0, 10) if _spec_valid(n, type, basis, wrap))
    for n in range(smallest):
        with pytest.raises(ValidationError) as err:
            evaluate(np.zeros((smallest + n, 3)), [smallest, n], type=type, basis=basis, wrap=wrap)
        assert _one_line(err).startswith("attribute 'curveVertexCounts'[1]: ")


def test_bezier_counts_must_fit_the_vstep():
    with pytest.raises(ValidationError, match=r"\[1\]: 8 vertices, but a nonperiodic cubic bezier curve needs 4 \+ 3k"):
        evaluate(np.zeros((12, 3)), [4, 8], type="cubic", basis="bezier")
    with pytest.raises(ValidationError, match=r"\[0\]: 7 vertices, but a periodic cubic bezier curve needs a positive "
                                              r"multiple of 3"):
        evaluate(np.zeros((7, 3)), [7], type="cubic", basis="bezier", wrap="periodic")


@pytest.mark.parametrize("kwargs, message", [
    ({"type": "cubic", "basis": "catmullrom"}, "unknown basis 'catmullrom'; valid: bezier, bspline, catmullRom"),
    ({"type": "curvy"}, "unknown type 'curvy'; valid: linear, cubic"),
    ({"type": "cubic", "wrap": "clamped"}, "unknown wrap 'clamped'; valid: nonperiodic, periodic, pinned"),
    ({"type": "cubic", "samples_per_segment": 0}, "samples_per_segment': must be in \\[1, 64\\], got 0"),
    ({"type": "cubic", "samples_per_segment": 65}, "samples_per_segment': must be in \\[1, 64\\], got 65"),
    ({"type": "cubic", "samples_per_segment": 2.0}, "samples_per_segment': must be an integer"),
    ({"type": "cubic", "samples_per_segment": True}, "samples_per_segment': must be an integer"),
])
def test_bad_tokens_and_samples(kwargs, message):
    with pytest.raises(ValidationError, match=message) as err:
        evaluate(np.zeros((4, 3)), [4], **kwargs)
    _one_line(err)


def test_the_basis_of_linear_curves_is_ignored():
    p = np.random.default_rng(9).normal(size=(3, 3))
    np.testing.assert_array_equal(evaluate(p, [3], type="linear", basis="whatever")[0], p)


def test_bad_points_and_counts():
    with pytest.raises(ValidationError, match=r"attribute 'points'\[2, 1\]: value nan is not finite"):
        evaluate(np.array([[0, 0, 0], [1, 0, 0], [2, np.nan, 0], [3, 0, 0]]), [4], type="cubic", basis="bspline")
    with pytest.raises(ValidationError, match=r"'points': must have shape \(N, 3\)"):
        evaluate(np.zeros((4, 2)), [4], type="cubic")
    with pytest.raises(ValidationError, match="has 5 points but curveVertexCounts sums to 4"):
        evaluate(np.zeros((5, 3)), [4], type="cubic")
    with pytest.raises(ValidationError, match=r"'curveVertexCounts'\[0\]: must hold integers"):
        evaluate(np.zeros((4, 3)), [4.5], type="cubic")
    with pytest.raises(ValidationError, match=r"'curveVertexCounts'\[1\]: -1 vertices"):
        segment_counts([4, -1], "cubic", "bspline")
    with pytest.raises(ValidationError, match="overflow"):
        evaluate(np.array([[1e308, 0, 0], [-1e308, 0, 0]]), [2], type="cubic", basis="bspline", wrap="pinned")


def _peak(fn) -> int:
    tracemalloc.start()
    try:
        fn()
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return peak


def test_an_absurd_count_is_refused_before_allocating():
    def run():
        with pytest.raises(LimitError) as err:
            evaluate(np.zeros((4, 3)), [10**12], type="cubic", basis="bspline")
        assert "MAX_POINTS" in _one_line(err)
    assert _peak(run) < 1_000_000


def test_the_polyline_size_is_capped_before_allocating(monkeypatch):
    n = 200_000  # 200k bezier curves of 2 segments: 25.8M polyline points (620 MB) at 64 samples
    counts = np.full(n, 7, dtype=np.int32)
    points = np.zeros((7 * n, 3))
    monkeypatch.setattr(limits, "MAX_POINTS", 10_000_000)

    def run():
        with pytest.raises(LimitError, match="the polylines would have 25800000 points, above the limit of 10000000"):
            evaluate(points, counts, type="cubic", basis="bezier", samples_per_segment=64)
    assert _peak(run) < 20_000_000
    poly, pc, _ = evaluate(points[:7000], counts[:1000], type="cubic", basis="bezier", samples_per_segment=64)
    assert poly.shape == (129_000, 3)
