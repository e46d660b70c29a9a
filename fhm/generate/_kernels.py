"""Numba kernels of branch expansion (PAPER.md §2.3).

Plain module-level functions on C-contiguous arrays and scalars; the wrappers in
:mod:`fhm.generate.expansion` validate, precompute the per-bundle frames and allocate. The NumPy
twin of every kernel is :mod:`fhm.generate._reference` (the documented slow path, also the
oracle of tests/naive.py).

Random numbers are counter-based: branch ``k`` of bundle ``b`` draws its variates from
``splitmix64`` outputs keyed on ``(seed, b, k, stream)`` only (:func:`branch_state`,
:func:`stream_uniform`), never from a global stream, so any subset of bundles, in any order,
on any number of threads, gives bit-identical hairs. Streams: 0, 1, 2 = rotation (object space
uses all three components of a rotation vector, screen space only stream 0, the in-plane
angle); 3, 4 = the two translation components.

Every variate is a standard normal truncated to [-TRUNCATION, TRUNCATION] by inverse-CDF
sampling (exactly one uniform per variate, no rejection loop): ``z = Phi^-1(PL + u (PU - PL))``
with PL = Phi(-TRUNCATION), PU = 1 - PL. ``Phi^-1`` on that interval is a cubic Hermite
interpolant of a table of TABLE_INTERVALS + 1 exact values and slopes (:data:`NDTRI_Z`,
:data:`NDTRI_DZ`, from the standard library's AS241 ``NormalDist.inv_cdf``): |error| < 1e-9,
an order below float32 resolution, at a fraction of the cost of evaluating AS241 itself. The
result is clamped to the bound against rounding.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, parallel_chunksize, prange

from .._numba import JIT, PARALLEL

TRUNCATION = 2.0
"""Truncation bound of every branch variate, in standard deviations."""

PL = 0.5 * math.erfc(TRUNCATION / math.sqrt(2.0))
"""Phi(-TRUNCATION), the lower CDF bound of the truncated normal."""

PU = 1.0 - PL
"""Phi(TRUNCATION)."""

STREAM_ROTATION = 0
STREAM_TRANSLATION = 3

# Taylor coefficients of sin(x)/x and (1 - cos(x))/x^2 in x^2, exact to 1e-16 for x^2 <= 1/4
_SA1, _SA2, _SA3, _SA4, _SA5, _SA6, _SA7 = (-1 / 6, 1 / 120, -1 / 5040, 1 / 362880, -1 / 39916800,
                                            1 / 6227020800, -1 / 1307674368000)
_CB1, _CB2, _CB3, _CB4, _CB5, _CB6, _CB7 = (-1 / 24, 1 / 720, -1 / 40320, 1 / 3628800, -1 / 479001600,
                                            1 / 87178291200, -1 / 20922789888000)

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S32 = np.uint64(32)
_S11 = np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0  # 2**-53

TABLE_INTERVALS = 2048
"""Intervals of the inverse-CDF table over u in [0, 1]."""


def _ndtri_table(n: int) -> tuple[np.ndarray, np.ndarray]:
    from statistics import NormalDist

    nd = NormalDist()
    u = np.arange(n + 1) / n
    z = np.array([nd.inv_cdf(PL + x * (PU - PL)) for x in u])
    z[0], z[-1] = -TRUNCATION, TRUNCATION
    dz = (PU - PL) / np.array([nd.pdf(x) for x in z]) / n  # dz/du times the interval width
    return z, dz


NDTRI_Z, NDTRI_DZ = _ndtri_table(TABLE_INTERVALS)
"""z and interval-scaled slope dz/du of the truncated normal's inverse CDF at u = j / TABLE_INTERVALS."""
NDTRI_Z.setflags(write=False)
NDTRI_DZ.setflags(write=False)


# -- counter-based random numbers -------------------------------------------------------------
@njit(**JIT)
def mix64(z):
    """splitmix64's finaliser: a bijective avalanche of a uint64."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(**JIT)
def branch_state(seed, bundle, branch):
    """uint64 state of branch ``branch`` of bundle ``bundle`` (ints >= 0; seed < 2**31, bundle < 2**32)."""
    h = mix64((np.uint64(seed) << _S32) | np.uint64(bundle))
    return mix64(h + _GOLDEN * (np.uint64(branch) + np.uint64(1)))


@njit(**JIT)
def stream_uniform(state, stream):
    """Uniform in (0, 1), a multiple of 2**-53 offset by half a step, from ``state`` and ``stream``."""
    x = mix64(np.uint64(state) + _GOLDEN * (np.uint64(stream) + np.uint64(1)))
    return (float(x >> _S11) + 0.5) * _INV53


@njit(**JIT)
def truncated_uniform_to_normal(u):
    """Inverse CDF of the standard normal truncated to [-TRUNCATION, TRUNCATION] at u in (0, 1)."""
    x = u * TABLE_INTERVALS
    j = min(int(x), TABLE_INTERVALS - 1)
    t = x - j
    s = 1.0 - t
    z = ((1.0 + 2.0 * t) * s * s * NDTRI_Z[j] + t * s * s * NDTRI_DZ[j]
         + t * t * (3.0 - 2.0 * t) * NDTRI_Z[j + 1] - t * t * s * NDTRI_DZ[j + 1])
    return min(max(z, -TRUNCATION), TRUNCATION)


@njit(**JIT)
def truncated_normal(state, stream):
    """Standard normal truncated to [-TRUNCATION, TRUNCATION] (inverse CDF of one uniform)."""
    return truncated_uniform_to_normal(stream_uniform(state, stream))


# -- work split -------------------------------------------------------------------------------
CHUNK_BUNDLES = 32
"""Bundles per parallel work item. The prange runs over chunks, each expanded by a plain serial
function: numba optimises that better than a prange body (about 2x per thread here), and the
chunks balance the load. Results do not depend on the split."""


@njit(**JIT)
def chunk_count(n):
    return (n + CHUNK_BUNDLES - 1) // CHUNK_BUNDLES


@njit(**JIT)
def chunk_bounds(n, c):
    lo = c * CHUNK_BUNDLES
    return lo, min(lo + CHUNK_BUNDLES, n)


# -- object space -----------------------------------------------------------------------------
@njit(**PARALLEL)
def expand_object_parallel(guides, branch_count, randomness, trans_a, trans_b, bundles, hair_offsets, seed,
                  ellipsoid, center, radii, collide, out):
    """Fill ``out`` with the hairs of ``bundles``, branches made in object space.

    Parameters
    ----------
    guides : (B, P, 3) float32
    branch_count : (B,) int32
    randomness : (B,) float64
        Sigma (radians) of each component of the rotation vector.
    trans_a, trans_b : (B, 3) float64
        Translation axes scaled by sigma (thickness x unit tangent); the root offset is
        ``z3 * trans_a + z4 * trans_b``.
    bundles : (K,) int64
        Bundle indices to expand, in output order.
    hair_offsets : (K + 1,) int64
        First output hair of each selected bundle; bundle ``bundles[j]`` writes hairs
        ``hair_offsets[j] .. hair_offsets[j + 1] - 1`` (its guide first).
    seed : int64
    ellipsoid : bool
        Whether ``center``/``radii`` describe the head: then branch roots are moved back onto
        the guide root's level surface and (with ``collide``) points are kept out of it.
    center, radii : (3,) float64
    collide : bool
    out : (N, P, 3) float32
        Written in place.
    """
    for c in prange(chunk_count(bundles.shape[0])):
        lo, hi = chunk_bounds(bundles.shape[0], c)
        _expand_object_range(guides, branch_count, randomness, trans_a, trans_b, bundles, hair_offsets, seed,
                             ellipsoid, center, radii, collide, out, lo, hi)


@njit(**JIT)
def _expand_object_range(guides, branch_count, randomness, trans_a, trans_b, bundles, hair_offsets, seed,
                         ellipsoid, center, radii, collide, out, lo, hi):
    """Bundles ``bundles[lo:hi]`` of :func:`expand_object` (serial; each writes only its own hairs)."""
    p_count = guides.shape[1]
    ic0 = 1.0 / radii[0]
    ic1 = 1.0 / radii[1]
    ic2 = 1.0 / radii[2]
    r_min = min(radii[0], min(radii[1], radii[2]))
    # scratch, reused bundle after bundle: guide - root, the branch being built, collision margins
    d0 = np.empty(p_count)
    d1 = np.empty(p_count)
    d2 = np.empty(p_count)
    x0 = np.empty(p_count)
    x1 = np.empty(p_count)
    x2 = np.empty(p_count)
    gap = np.empty(p_count)
    dn = np.empty(p_count)
    for j in range(lo, hi):
        b = bundles[j]
        o = hair_offsets[j]
        for i in range(p_count):
            for c in range(3):
                out[o, i, c] = guides[b, i, c]
        r0 = float(guides[b, 0, 0])
        r1 = float(guides[b, 0, 1])
        r2 = float(guides[b, 0, 2])
        # guide relative to its root (float64, structure of arrays) in d0, d1, d2
        for i in range(p_count):
            d0[i] = guides[b, i, 0] - r0
            d1[i] = guides[b, i, 1] - r1
            d2[i] = guides[b, i, 2] - r2
        level0 = 1.0
        if ellipsoid:
            q0 = (r0 - center[0]) * ic0
            q1 = (r1 - center[1]) * ic1
            q2 = (r2 - center[2]) * ic2
            level0 = q0 * q0 + q1 * q1 + q2 * q2
        # collision pre-test: guide point i is at least gap[i] from the scalp's level surface
        # (homothetic ellipsoids are >= (sqrt(L) - sqrt(L0)) * r_min apart) and a branch point
        # lies within |root shift| + theta * |d_i| of its guide point, so only points with
        # gap[i] <= that need the exact test (skipping the others changes nothing)
        if collide:
            sq0 = math.sqrt(level0)
            for i in range(p_count):
                q0 = (guides[b, i, 0] - center[0]) * ic0
                q1 = (guides[b, i, 1] - center[1]) * ic1
                q2 = (guides[b, i, 2] - center[2]) * ic2
                gap[i] = (math.sqrt(q0 * q0 + q1 * q1 + q2 * q2) - sq0) * r_min
                dn[i] = math.sqrt(d0[i] * d0[i] + d1[i] * d1[i] + d2[i] * d2[i])
        sigma = randomness[b]
        for k in range(branch_count[b]):
            state = branch_state(seed, b, k)
            # 1. rotation vector w ~ sigma * TN(0, 1)^3; Rodrigues matrix R = exp([w]x)
            w0 = sigma * truncated_normal(state, STREAM_ROTATION)
            w1 = sigma * truncated_normal(state, STREAM_ROTATION + 1)
            w2 = sigma * truncated_normal(state, STREAM_ROTATION + 2)
            # R = I + A [w]x + B [w]x^2 = (1 - B th^2) I + A [w]x + B w w^T,
            # A = sin(th) / th, B = (1 - cos(th)) / th^2 (Taylor series for small angles)
            th2 = w0 * w0 + w1 * w1 + w2 * w2
            theta = math.sqrt(th2)
            if th2 <= 0.25:
                ca = ((((((_SA7 * th2 + _SA6) * th2 + _SA5) * th2 + _SA4) * th2 + _SA3) * th2 + _SA2) * th2
                      + _SA1) * th2 + 1.0
                cb = ((((((_CB7 * th2 + _CB6) * th2 + _CB5) * th2 + _CB4) * th2 + _CB3) * th2 + _CB2) * th2
                      + _CB1) * th2 + 0.5
            else:
                ca = math.sin(theta) / theta
                cb = (1.0 - math.cos(theta)) / th2
            diag = 1.0 - cb * th2
            m00 = diag + cb * w0 * w0
            m11 = diag + cb * w1 * w1
            m22 = diag + cb * w2 * w2
            b01 = cb * w0 * w1
            b02 = cb * w0 * w2
            b12 = cb * w1 * w2
            m01 = b01 - ca * w2
            m10 = b01 + ca * w2
            m02 = b02 + ca * w1
            m20 = b02 - ca * w1
            m12 = b12 - ca * w0
            m21 = b12 + ca * w0
            # 2. root offset in the scalp's tangent plane, then back onto the scalp
            za = truncated_normal(state, STREAM_TRANSLATION)
            zb = truncated_normal(state, STREAM_TRANSLATION + 1)
            s0 = r0 + za * trans_a[b, 0] + zb * trans_b[b, 0]
            s1 = r1 + za * trans_a[b, 1] + zb * trans_b[b, 1]
            s2 = r2 + za * trans_a[b, 2] + zb * trans_b[b, 2]
            if ellipsoid:
                q0 = (s0 - center[0]) * ic0
                q1 = (s1 - center[1]) * ic1
                q2 = (s2 - center[2]) * ic2
                scale = math.sqrt(level0 / (q0 * q0 + q1 * q1 + q2 * q2))
                s0 = center[0] + q0 * scale * radii[0]
                s1 = center[1] + q1 * scale * radii[1]
                s2 = center[2] + q2 * scale * radii[2]
            # 3. every point: new root + R (guide point - guide root) ...
            for i in range(p_count):
                x0[i] = s0 + m00 * d0[i] + m01 * d1[i] + m02 * d2[i]
                x1[i] = s1 + m10 * d0[i] + m11 * d1[i] + m12 * d2[i]
                x2[i] = s2 + m20 * d0[i] + m21 * d1[i] + m22 * d2[i]
            x0[0] = s0
            x1[0] = s1
            x2[0] = s2
            # ... kept out of the head: radially back onto the root's level surface
            if collide:
                e0 = s0 - r0
                e1 = s1 - r1
                e2 = s2 - r2
                reach = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
                for i in range(1, p_count):
                    if gap[i] > (reach + theta * dn[i]) * 1.000001 + 1e-12:
                        continue
                    q0 = (x0[i] - center[0]) * ic0
                    q1 = (x1[i] - center[1]) * ic1
                    q2 = (x2[i] - center[2]) * ic2
                    lv = q0 * q0 + q1 * q1 + q2 * q2
                    if lv < level0:
                        scale = math.sqrt(level0 / lv)
                        x0[i] = center[0] + q0 * scale * radii[0]
                        x1[i] = center[1] + q1 * scale * radii[1]
                        x2[i] = center[2] + q2 * scale * radii[2]
            h = o + 1 + k
            for i in range(p_count):
                out[h, i, 0] = x0[i]
                out[h, i, 1] = x1[i]
                out[h, i, 2] = x2[i]


# -- screen space -----------------------------------------------------------------------------
@njit(**PARALLEL)
def expand_screen_parallel(guides, guide_px, guide_depth, branch_count, randomness, trans_u, trans_w, bundles,
                  hair_offsets, seed, basis, focal, cx, cy, out):
    """Fill ``out`` with the hairs of ``bundles``, branches made in screen space (the paper, §2.3).

    Each branch is the projected guide rotated about its projected root by ``randomness * z0``
    and translated by ``z3 * trans_u + z4 * trans_w`` pixels; each point keeps the guide
    point's depth and is unprojected back to world space.

    Parameters
    ----------
    guides : (B, P, 3) float32
        Copied unchanged for the guide hair of each bundle.
    guide_px : (B, P, 2) float64
        Projected guides, pixels.
    guide_depth : (B, P) float64
        Camera-frame depth of each guide point (> 0).
    branch_count : (B,) int32
    randomness : (B,) float64
        Sigma of the in-plane rotation angle, radians.
    trans_u, trans_w : (B, 2) float64
        Pixel translation axes scaled by their sigma.
    bundles, hair_offsets : as in :func:`expand_object`
    seed : int64
    basis : (4, 3) float64
        Camera rows eye, right, up, forward.
    focal, cx, cy : float
        Focal length and principal point, pixels.
    out : (N, P, 3) float32
    """
    for c in prange(chunk_count(bundles.shape[0])):
        lo, hi = chunk_bounds(bundles.shape[0], c)
        _expand_screen_range(guides, guide_px, guide_depth, branch_count, randomness, trans_u, trans_w, bundles,
                             hair_offsets, seed, basis, focal, cx, cy, out, lo, hi)


@njit(**JIT)
def _expand_screen_range(guides, guide_px, guide_depth, branch_count, randomness, trans_u, trans_w, bundles,
                         hair_offsets, seed, basis, focal, cx, cy, out, lo, hi):
    """Bundles ``bundles[lo:hi]`` of :func:`expand_screen` (serial)."""
    p_count = guides.shape[1]
    inv_f = 1.0 / focal
    for j in range(lo, hi):
        b = bundles[j]
        o = hair_offsets[j]
        for i in range(p_count):
            for c in range(3):
                out[o, i, c] = guides[b, i, c]
        rx = guide_px[b, 0, 0]
        ry = guide_px[b, 0, 1]
        sigma = randomness[b]
        for k in range(branch_count[b]):
            state = branch_state(seed, b, k)
            theta = sigma * truncated_normal(state, STREAM_ROTATION)
            ct = math.cos(theta)
            st = math.sin(theta)
            za = truncated_normal(state, STREAM_TRANSLATION)
            zb = truncated_normal(state, STREAM_TRANSLATION + 1)
            tx = rx + za * trans_u[b, 0] + zb * trans_w[b, 0]
            ty = ry + za * trans_u[b, 1] + zb * trans_w[b, 1]
            h = o + 1 + k
            for i in range(p_count):
                dx = guide_px[b, i, 0] - rx
                dy = guide_px[b, i, 1] - ry
                qx = tx + ct * dx - st * dy
                qy = ty + st * dx + ct * dy
                z = guide_depth[b, i]
                cxw = (qx - cx) * z * inv_f
                cyw = -(qy - cy) * z * inv_f
                for c in range(3):
                    out[h, i, c] = basis[0, c] + cxw * basis[1, c] + cyw * basis[2, c] + z * basis[3, c]


# -- serial twins (same code, no threads): the determinism tests compare them -----------------
expand_object_serial = njit(**{**JIT, "cache": False})(expand_object_parallel.py_func)
expand_screen_serial = njit(**{**JIT, "cache": False})(expand_screen_parallel.py_func)


def expand_object(*args) -> None:
    """:func:`expand_object_parallel` with its chunks handed out dynamically (one at a time).

    Dynamic scheduling keeps both cores busy when the bundles' work is uneven or another
    process holds a core; the result does not depend on it.
    """
    with parallel_chunksize(1):
        expand_object_parallel(*args)


def expand_screen(*args) -> None:
    """:func:`expand_screen_parallel` with dynamic scheduling (see :func:`expand_object`)."""
    with parallel_chunksize(1):
        expand_screen_parallel(*args)


# -- scalp sampling ---------------------------------------------------------------------------
@njit(**JIT)
def farthest_point_sampling(points, n, start, chosen, nearest):
    """Greedy farthest-point subset: fills ``chosen`` (n,) int64 and ``nearest`` (M,) int64.

    ``points`` (M, 3) float64; the first pick is ``start``; each next pick is the point farthest
    from all picked so far (lowest index on ties); ``nearest[m]`` is the position in ``chosen``
    of the pick nearest to point m.
    """
    m = points.shape[0]
    dist = np.empty(m)
    chosen[0] = start
    for i in range(m):
        d0 = points[i, 0] - points[start, 0]
        d1 = points[i, 1] - points[start, 1]
        d2 = points[i, 2] - points[start, 2]
        dist[i] = d0 * d0 + d1 * d1 + d2 * d2
        nearest[i] = 0
    for j in range(1, n):
        best = 0
        best_d = -1.0
        for i in range(m):
            if dist[i] > best_d:
                best_d = dist[i]
                best = i
        chosen[j] = best
        for i in range(m):
            d0 = points[i, 0] - points[best, 0]
            d1 = points[i, 1] - points[best, 1]
            d2 = points[i, 2] - points[best, 2]
            d = d0 * d0 + d1 * d1 + d2 * d2
            if d < dist[i]:
                dist[i] = d
                nearest[i] = j
