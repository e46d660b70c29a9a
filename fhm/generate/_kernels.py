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
sampling (exactly one uniform per variate, no rejection loop): ``z = ndtri(PL + u (PU - PL))``
with PL = Phi(-TRUNCATION), PU = 1 - PL, clamped to the bound against rounding.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .._numba import JIT, PARALLEL

TRUNCATION = 2.0
"""Truncation bound of every branch variate, in standard deviations."""

PL = 0.5 * math.erfc(TRUNCATION / math.sqrt(2.0))
"""Phi(-TRUNCATION), the lower CDF bound of the truncated normal."""

PU = 1.0 - PL
"""Phi(TRUNCATION)."""

STREAM_ROTATION = 0
STREAM_TRANSLATION = 3

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S32 = np.uint64(32)
_S11 = np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0  # 2**-53

# Wichura's AS241 (PPND16) coefficients; the |q| <= 0.425 and r <= 5 branches suffice because
# p stays in [PL, PU] = [0.0228, 0.9772].
_A = (3.3871328727963666080e0, 1.3314166789178437745e2, 1.9715909503065514427e3, 1.3731693765509461125e4,
      4.5921953931549871457e4, 6.7265770927008700853e4, 3.3430575583588128105e4, 2.5090809287301226727e3)
_B = (1.0, 4.2313330701600911252e1, 6.8718700749205790830e2, 5.3941960214247511077e3,
      2.1213794301586595867e4, 3.9307895800092710610e4, 2.8729085735721942674e4, 5.2264952788528545610e3)
_C = (1.42343711074968357734e0, 4.63033784615654529590e0, 5.76949722146069140550e0, 3.64784832476320460504e0,
      1.27045825245236838258e0, 2.41780725177450611770e-1, 2.27238449892691845833e-2, 7.74545014278341407640e-4)
_D = (1.0, 2.05319162663775882187e0, 1.67638483018380384940e0, 6.89767334985100004550e-1,
      1.48103976427480074590e-1, 1.51986665636164571966e-2, 5.47593808499534494600e-4, 1.05075007164441684324e-9)
A0, A1, A2, A3, A4, A5, A6, A7 = _A
B0, B1, B2, B3, B4, B5, B6, B7 = _B
C0, C1, C2, C3, C4, C5, C6, C7 = _C
D0, D1, D2, D3, D4, D5, D6, D7 = _D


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
def ndtri(p):
    """Inverse standard normal CDF for p in [0.0228, 0.9772] (AS241, |error| ~ 1e-16)."""
    q = p - 0.5
    if abs(q) <= 0.425:
        r = 0.180625 - q * q
        num = ((((((A7 * r + A6) * r + A5) * r + A4) * r + A3) * r + A2) * r + A1) * r + A0
        den = ((((((B7 * r + B6) * r + B5) * r + B4) * r + B3) * r + B2) * r + B1) * r + B0
        return q * num / den
    r = p if q < 0.0 else 1.0 - p
    r = math.sqrt(-math.log(r)) - 1.6
    num = ((((((C7 * r + C6) * r + C5) * r + C4) * r + C3) * r + C2) * r + C1) * r + C0
    den = ((((((D7 * r + D6) * r + D5) * r + D4) * r + D3) * r + D2) * r + D1) * r + D0
    v = num / den
    return -v if q < 0.0 else v


@njit(**JIT)
def truncated_normal(state, stream):
    """Standard normal truncated to [-TRUNCATION, TRUNCATION] (inverse CDF of one uniform)."""
    z = ndtri(PL + stream_uniform(state, stream) * (PU - PL))
    return min(max(z, -TRUNCATION), TRUNCATION)


# -- object space -----------------------------------------------------------------------------
@njit(**PARALLEL)
def expand_object(guides, branch_count, randomness, trans_a, trans_b, bundles, hair_offsets, seed,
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
    p_count = guides.shape[1]
    for j in prange(bundles.shape[0]):
        b = bundles[j]
        o = hair_offsets[j]
        for i in range(p_count):
            for c in range(3):
                out[o, i, c] = guides[b, i, c]
        r0 = float(guides[b, 0, 0])
        r1 = float(guides[b, 0, 1])
        r2 = float(guides[b, 0, 2])
        level0 = 1.0
        if ellipsoid:
            q0 = (r0 - center[0]) / radii[0]
            q1 = (r1 - center[1]) / radii[1]
            q2 = (r2 - center[2]) / radii[2]
            level0 = q0 * q0 + q1 * q1 + q2 * q2
        sigma = randomness[b]
        for k in range(branch_count[b]):
            state = branch_state(seed, b, k)
            # 1. rotation vector w ~ sigma * TN(0, 1)^3; Rodrigues matrix R = exp([w]x)
            w0 = sigma * truncated_normal(state, STREAM_ROTATION)
            w1 = sigma * truncated_normal(state, STREAM_ROTATION + 1)
            w2 = sigma * truncated_normal(state, STREAM_ROTATION + 2)
            theta = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
            if theta > 0.0:
                k0 = w0 / theta
                k1 = w1 / theta
                k2 = w2 / theta
                ct = math.cos(theta)
                st = math.sin(theta)
                vt = 1.0 - ct
                m00 = ct + k0 * k0 * vt
                m01 = k0 * k1 * vt - k2 * st
                m02 = k0 * k2 * vt + k1 * st
                m10 = k1 * k0 * vt + k2 * st
                m11 = ct + k1 * k1 * vt
                m12 = k1 * k2 * vt - k0 * st
                m20 = k2 * k0 * vt - k1 * st
                m21 = k2 * k1 * vt + k0 * st
                m22 = ct + k2 * k2 * vt
            else:
                m00, m01, m02 = 1.0, 0.0, 0.0
                m10, m11, m12 = 0.0, 1.0, 0.0
                m20, m21, m22 = 0.0, 0.0, 1.0
            # 2. root offset in the scalp's tangent plane, then back onto the scalp
            za = truncated_normal(state, STREAM_TRANSLATION)
            zb = truncated_normal(state, STREAM_TRANSLATION + 1)
            s0 = r0 + za * trans_a[b, 0] + zb * trans_b[b, 0]
            s1 = r1 + za * trans_a[b, 1] + zb * trans_b[b, 1]
            s2 = r2 + za * trans_a[b, 2] + zb * trans_b[b, 2]
            if ellipsoid:
                q0 = (s0 - center[0]) / radii[0]
                q1 = (s1 - center[1]) / radii[1]
                q2 = (s2 - center[2]) / radii[2]
                scale = math.sqrt(level0 / (q0 * q0 + q1 * q1 + q2 * q2))
                s0 = center[0] + q0 * scale * radii[0]
                s1 = center[1] + q1 * scale * radii[1]
                s2 = center[2] + q2 * scale * radii[2]
            # 3. every point: new root + R (guide point - guide root), kept out of the head
            h = o + 1 + k
            out[h, 0, 0] = s0
            out[h, 0, 1] = s1
            out[h, 0, 2] = s2
            for i in range(1, p_count):
                d0 = guides[b, i, 0] - r0
                d1 = guides[b, i, 1] - r1
                d2 = guides[b, i, 2] - r2
                x0 = s0 + m00 * d0 + m01 * d1 + m02 * d2
                x1 = s1 + m10 * d0 + m11 * d1 + m12 * d2
                x2 = s2 + m20 * d0 + m21 * d1 + m22 * d2
                if collide:
                    q0 = (x0 - center[0]) / radii[0]
                    q1 = (x1 - center[1]) / radii[1]
                    q2 = (x2 - center[2]) / radii[2]
                    lv = q0 * q0 + q1 * q1 + q2 * q2
                    if lv < level0:
                        scale = math.sqrt(level0 / lv)
                        x0 = center[0] + q0 * scale * radii[0]
                        x1 = center[1] + q1 * scale * radii[1]
                        x2 = center[2] + q2 * scale * radii[2]
                out[h, i, 0] = x0
                out[h, i, 1] = x1
                out[h, i, 2] = x2


# -- screen space -----------------------------------------------------------------------------
@njit(**PARALLEL)
def expand_screen(guides, guide_px, guide_depth, branch_count, randomness, trans_u, trans_w, bundles,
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
    p_count = guides.shape[1]
    inv_f = 1.0 / focal
    for j in prange(bundles.shape[0]):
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
expand_object_serial = njit(**JIT)(expand_object.py_func)
expand_screen_serial = njit(**JIT)(expand_screen.py_func)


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
