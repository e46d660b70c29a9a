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

from ._kernels import NDTRI_DZ, NDTRI_Z, STREAM_ROTATION, STREAM_TRANSLATION, TABLE_INTERVALS, TRUNCATION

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


def expand_screen(guides, guide_px, guide_depth, branch_count, randomness, trans_u, trans_w, bundles,
                  hair_offsets, seed, basis, focal, cx, cy, out):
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
        z = guide_depth[b]
        x = (qx - cx) * z / focal
        y = -(qy - cy) * z / focal
        pts = basis[0] + x[..., None] * basis[1] + y[..., None] * basis[2] + z[..., None] * basis[3]
        out[base + local] = pts
