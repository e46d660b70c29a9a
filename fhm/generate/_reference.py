"""NumPy twins of the expansion kernels: the documented slow path and the tests' oracle.

Same arguments and results as :mod:`fhm.generate._kernels` (see there for the random-number
scheme), written as whole-array NumPy over every branch of a chunk of bundles instead of loops,
so that the two are independent implementations of one specification. Results agree with the
kernels to float32 rounding (transcendental functions may differ in the last ulp), not bit for
bit. :func:`fhm.generate.expand_numpy` runs them; the generation benchmark compares the kernels
with them.
"""

from __future__ import annotations

import numpy as np

from ._kernels import NDTRI_DZ, NDTRI_Z, SCREEN_SLACK, STREAM_ROTATION, STREAM_TRANSLATION, TABLE_INTERVALS, TRUNCATION

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)

CHUNK_HAIRS = 65536
"""Hairs per vectorised chunk (bounds the float64 temporaries to a few tens of MB)."""


def mix64(z: np.ndarray) -> np.ndarray:
    """splitmix64 finaliser on a uint64 array (wrapping arithmetic)."""
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


def branch_state(seed: int, bundle: np.ndarray, branch: np.ndarray) -> np.ndarray:
    """uint64 state of each (bundle, branch) pair; arrays of equal shape."""
    key = (np.full(np.shape(bundle), seed, np.uint64) << np.uint64(32)) | np.asarray(bundle, np.uint64)
    h = mix64(key)
    return mix64(h + _GOLDEN * (np.asarray(branch, np.uint64) + np.uint64(1)))


def stream_uniform(state: np.ndarray, stream: int) -> np.ndarray:
    """Uniforms in (0, 1) of ``stream`` for each state (float64)."""
    x = mix64(state + np.uint64((0x9E3779B97F4A7C15 * (stream + 1)) % 2**64))
    return ((x >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0**-53


def truncated_uniform_to_normal(u: np.ndarray) -> np.ndarray:
    """Inverse CDF of the 2-sigma truncated standard normal (the kernels' cubic Hermite table)."""
    x = np.asarray(u, np.float64) * TABLE_INTERVALS
    j = np.minimum(x.astype(np.int64), TABLE_INTERVALS - 1)
    t = x - j
    s = 1.0 - t
    z = ((1.0 + 2.0 * t) * s * s * NDTRI_Z[j] + t * s * s * NDTRI_DZ[j]
         + t * t * (3.0 - 2.0 * t) * NDTRI_Z[j + 1] - t * t * s * NDTRI_DZ[j + 1])
    return np.clip(z, -TRUNCATION, TRUNCATION)


def truncated_normal(state: np.ndarray, stream: int) -> np.ndarray:
    """Standard normals truncated to [-TRUNCATION, TRUNCATION], one per state."""
    return truncated_uniform_to_normal(stream_uniform(state, stream))


def rotation_matrices(w: np.ndarray) -> np.ndarray:
    """(M, 3, 3) rotation matrices exp([w]x) of rotation vectors ``w`` (M, 3) (Rodrigues)."""
    theta = np.linalg.norm(w, axis=1)
    safe = np.where(theta > 0.0, theta, 1.0)
    k = w / safe[:, None]
    ct, st = np.cos(theta), np.sin(theta)
    vt = 1.0 - ct
    kx = np.zeros((len(w), 3, 3))
    kx[:, 0, 1], kx[:, 0, 2] = -k[:, 2], k[:, 1]
    kx[:, 1, 0], kx[:, 1, 2] = k[:, 2], -k[:, 0]
    kx[:, 2, 0], kx[:, 2, 1] = -k[:, 1], k[:, 0]
    m = (ct[:, None, None] * np.eye(3) + st[:, None, None] * kx
         + vt[:, None, None] * k[:, :, None] * k[:, None, :])
    m[theta == 0.0] = np.eye(3)
    return m


def _chunks(branch_count, bundles):
    """Split ``bundles`` into runs of about CHUNK_HAIRS hairs: yields (start, stop) positions."""
    hairs = np.asarray(branch_count, np.int64)[bundles] + 1
    ends = np.cumsum(hairs)
    start = 0
    while start < len(bundles):
        base = ends[start - 1] if start else 0
        stop = int(np.searchsorted(ends, base + CHUNK_HAIRS, side="right"))
        stop = max(stop, start + 1)
        yield start, stop
        start = stop


def _branch_index(branch_count, bundles):
    """Per branch of ``bundles`` (in output order): its bundle, its number k, its output hair."""
    n = np.asarray(branch_count, np.int64)[bundles]
    b = np.repeat(bundles, n)
    first = np.repeat(np.cumsum(n) - n, n)
    k = np.arange(int(n.sum()), dtype=np.int64) - first
    local = np.repeat(np.cumsum(n + 1) - (n + 1), n) + 1 + k  # guide first, then branches
    return b, k, local


def _branch_chunks(guides, branch_count, bundles, hair_offsets, seed, out):
    """Per chunk of bundles: copy the guides into ``out``, then yield (base, b, local, state) of its branches."""
    for lo, hi in _chunks(branch_count, bundles):
        sel = bundles[lo:hi]
        base = hair_offsets[lo]
        guide_rows = base + np.concatenate([[0], np.cumsum(branch_count[sel][:-1] + 1)]).astype(np.int64)
        out[guide_rows] = guides[sel]
        b, k, local = _branch_index(branch_count, sel)
        if len(b):
            yield base, b, local, branch_state(seed, b, k)


def segment_out(a, f, center, scaled_radii):
    """(M, 3) end points of segments ``a -> f`` that dip into the ellipsoids ``center``, ``scaled_radii``
    (M, 3), turned about ``a`` onto their tangent cones at the same length; the others unchanged.

    NumPy twin of :func:`fhm.generate._kernels._segment_out` (see there for the construction).
    """
    def dot(u, v):
        return np.einsum("mi,mi->m", u, v)[:, None]

    A = (a - center) / scaled_radii
    D = (f - a) / scaled_radii
    ad, dd, aa = dot(A, D), dot(D, D), dot(A, A)
    with np.errstate(divide="ignore", invalid="ignore"):
        dips = (ad < 0.0) & (-ad < dd) & (aa - ad * ad / dd < 1.0)
        if not dips.any():
            return f
        n = A / np.sqrt(aa)
        u = D / np.sqrt(dd)
        e = u - dot(u, n) * n
        en = np.sqrt(dot(e, e))
        k = np.argmin(np.abs(n), axis=1)
        straight = np.eye(3)[k] - np.take_along_axis(n, k[:, None], axis=1) * n
        e = np.where(en > 1e-12, e, straight)
        e = e / np.sqrt(dot(e, e))
        sin_a = np.minimum(1.0, 1.0 / np.sqrt(aa))
        cos_a = np.sqrt(np.maximum(0.0, 1.0 - sin_a * sin_a))
        w = (sin_a * e - cos_a * n) * scaled_radii
        moved = a + w * np.sqrt(dot(f - a, f - a) / dot(w, w))
    return np.where(dips, moved, f)


def expand_object(guides, branch_count, randomness, trans_a, trans_b, bundles, hair_offsets, seed,
                  ellipsoid, center, radii, collide, out):
    """NumPy twin of :func:`fhm.generate._kernels.expand_object` (same arguments, fills ``out``)."""
    for base, b, local, state in _branch_chunks(guides, branch_count, bundles, hair_offsets, seed, out):
        w = np.stack([truncated_normal(state, STREAM_ROTATION + i) for i in range(3)], axis=1)
        w *= randomness[b][:, None]
        rot = rotation_matrices(w)
        za = truncated_normal(state, STREAM_TRANSLATION)[:, None]
        zb = truncated_normal(state, STREAM_TRANSLATION + 1)[:, None]
        g = guides[b].astype(np.float64)  # (M, P, 3)
        root = g[:, 0, :]
        new_root = root + za * trans_a[b] + zb * trans_b[b]
        if ellipsoid:
            level0 = (((root - center) / radii) ** 2).sum(axis=1)
            q = (new_root - center) / radii
            scale = np.sqrt(level0 / (q * q).sum(axis=1))
            new_root = center + q * scale[:, None] * radii
        pts = new_root[:, None, :] + np.einsum("mij,mpj->mpi", rot, g - root[:, None, :])
        pts[:, 0, :] = new_root
        if ellipsoid and collide:
            q = (pts - center) / radii
            lv = (q * q).sum(axis=2)
            inside = lv < level0[:, None]
            inside[:, 0] = False
            scale = np.where(inside, np.sqrt(level0[:, None] / np.where(inside, lv, 1.0)), 1.0)
            pts = np.where(inside[..., None], center + q * scale[..., None] * radii, pts)
            # segments, root -> tip: one that dips below the level surface is turned about its first point
            sr = radii * np.sqrt(level0)[:, None]  # (M, 3): the level surface of each branch's root
            for i in range(pts.shape[1] - 1):
                pts[:, i + 1] = segment_out(pts[:, i], pts[:, i + 1], center, sr)
        out[base + local] = pts


def _dot(u, v):
    return np.einsum("...i,...i->...", u, v)


def segment_min_level(a, p):
    """(...) minimum over t in [0, 1] of |a + t (p - a)|^2 for (..., 3) arrays (normalised coordinates)."""
    d = p - a
    dd = _dot(d, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dd > 0.0, np.clip(-_dot(a, d) / dd, 0.0, 1.0), 0.0)
    m = a + t[..., None] * d
    return _dot(m, m)


def _roots(a, h, c):
    """(M, 2) candidate roots of a z^2 + 2 h z + c (NaN where absent; the vertex when the discriminant is
    negative), as in :func:`fhm.generate._kernels._quadratic_roots`."""
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = h * h - a * c
        q = -(h + np.copysign(np.sqrt(np.maximum(disc, 0.0)), h))
        r0 = np.where(disc < 0.0, -h / a, q / a)
        r1 = np.where(disc < 0.0, np.nan, c / q)
        linear = a == 0.0
        r0 = np.where(linear, -0.5 * c / h, r0)
        r1 = np.where(linear, np.nan, r1)
    return np.stack([r0, r1], axis=-1)


def ray_depth_clearing_segment(a, o, r, z):
    """Per row: the depth of ``o + depth r`` nearest to ``z`` at which segment a -> it clears the unit sphere,
    and whether there is one (NumPy twin of :func:`fhm.generate._kernels._ray_depth_clearing_segment`)."""
    u = o - a
    rr, orr, oo, ar = _dot(r, r), _dot(o, r), _dot(o, o), _dot(a, r)
    au, ur, uu, ou = _dot(a, u), _dot(u, r), _dot(u, u), _dot(o, u)
    k = _dot(a, a) - 1.0
    cand = np.concatenate([_roots(rr, orr, oo - 1.0), _roots(np.zeros_like(ar), 0.5 * ar, au),
                           _roots(rr, 0.5 * (orr + ur), ou),
                           _roots(k * rr - ar * ar, k * ur - au * ar, k * uu - au * au)], axis=1)  # (M, 8)
    with np.errstate(invalid="ignore"):
        ok = cand > 0.0
    safe = np.where(ok, cand, 0.0)
    lv = segment_min_level(a[:, None, :], o[:, None, :] + safe[..., None] * r[:, None, :])
    ok &= lv >= 1.0 - SCREEN_SLACK
    dist = np.where(ok, np.abs(safe - z[:, None]), np.inf)
    best = np.argmin(dist, axis=1)
    found = np.isfinite(dist[np.arange(len(z)), best])
    return np.where(found, safe[np.arange(len(z)), best], z), found


def expand_screen(guides, guide_px, guide_depth, branch_count, randomness, trans_u, trans_w, bundles,
                  hair_offsets, seed, basis, focal, cx, cy, center, radii, collide, out):
    """NumPy twin of :func:`fhm.generate._kernels.expand_screen` (same arguments, fills ``out``)."""
    for base, b, local, state in _branch_chunks(guides, branch_count, bundles, hair_offsets, seed, out):
        theta = randomness[b] * truncated_normal(state, STREAM_ROTATION)
        ct, st = np.cos(theta)[:, None], np.sin(theta)[:, None]
        za = truncated_normal(state, STREAM_TRANSLATION)[:, None]
        zb = truncated_normal(state, STREAM_TRANSLATION + 1)[:, None]
        root = guide_px[b, 0, :]
        t = root + za * trans_u[b] + zb * trans_w[b]
        d = guide_px[b] - root[:, None, :]
        qx = t[:, 0:1] + ct * d[..., 0] - st * d[..., 1]
        qy = t[:, 1:2] + st * d[..., 0] + ct * d[..., 1]
        z = guide_depth[b].copy()

        def unproject(qx, qy, z):
            x = (qx - cx) * z / focal
            y = -(qy - cy) * z / focal
            return basis[0] + x[..., None] * basis[1] + y[..., None] * basis[2] + z[..., None] * basis[3]

        pts = unproject(qx, qy, z)
        if collide:
            # the collision surface: the guide root's level surface (normalised: the unit sphere)
            sr = radii * np.sqrt((((guides[b, 0].astype(np.float64) - center) / radii) ** 2).sum(axis=1))[:, None]
            o = (basis[0] - center) / sr  # (M, 3) the eye
            on = _dot(o, o) > 1.0  # (no collision when the eye is inside it)
            ray = ((qx - cx) / focal)[..., None] * basis[1] - ((qy - cy) / focal)[..., None] * basis[2] + basis[3]
            ray = ray / sr[:, None, :]  # (M, P, 3) per unit depth
            # (1) points inside: along the ray onto the nearer crossing of the surface
            x = (pts - center) / sr[:, None, :]
            inside = (_dot(x, x) < 1.0 - SCREEN_SLACK) & on[:, None]
            if inside.any():
                m, i = np.nonzero(inside)
                w, om = ray[m, i], o[m]
                r = _roots(_dot(w, w), _dot(om, w), _dot(om, om) - 1.0)
                two = np.isfinite(r).all(axis=1)
                m, i, r = m[two], i[two], r[two]
                near, far = r.min(axis=1), r.max(axis=1)
                zi = z[m, i]
                z[m, i] = np.where(zi - near <= far - zi, near, far)
                pts[m, i] = unproject(qx[m, i], qy[m, i], z[m, i])
            # (2) segments, root -> tip: the tip-side point along its ray until the segment clears
            for i in range(pts.shape[1] - 1):
                a = (pts[:, i] - center) / sr
                p = (pts[:, i + 1] - center) / sr
                dips = on & (segment_min_level(a, p) < 1.0 - SCREEN_SLACK)
                if not dips.any():
                    continue
                m = np.flatnonzero(dips)
                zn, found = ray_depth_clearing_segment(a[m], o[m], ray[m, i + 1], z[m, i + 1])
                m, zn = m[found], zn[found]
                z[m, i + 1] = zn
                pts[m, i + 1] = unproject(qx[m, i + 1], qy[m, i + 1], zn)
        out[base + local] = pts
