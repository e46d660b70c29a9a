"""Numba kernel of the guide dynamics: one frame (all substeps) of every guide (PAPER.md §4).

Plain module-level functions on C-contiguous float64 arrays and scalars; the wrapper
:func:`fhm.animate.simulate` validates, precomputes the rest frames and the wind field, and
allocates. :mod:`fhm.animate._reference` is the NumPy twin of :func:`step_frame` (the same
algorithm vectorised over guides; the benchmark's peer and the tests' oracle). The algorithm is
documented step by step in :mod:`fhm.animate.dynamics`.

Guides are independent, so the ``prange`` over chunks of guides gives results that do not
depend on the thread count or the split (``fastmath`` is off: reruns are bit-identical). Within a
chunk the guides are the lanes of SIMD loops (:func:`_step_chunk`), each doing the arithmetic it
would do alone; the volume grid is splatted in slabs that keep the serial order of every cell's sum
(:func:`splat_slab`). The small helpers are inlined by numba (``inline="always"``): LLVM kept them
as calls (each passing its arrays field by field), and the look-ups and projections run hundreds of
thousands of times a frame.
"""

from __future__ import annotations

import math

import numpy as np
from numba import get_num_threads, njit, parallel_chunksize, prange

from .._numba import JIT, PARALLEL
from ..generate._kernels import tangent_cone_turn

CHUNK_GUIDES = 32
"""Guides per parallel work item, the SIMD lanes of :func:`_step_chunk` (a constant, so that the loops over
them compile to vector code)."""

SDF_PUSH_ITERATIONS = 3
"""Gradient pushes that finally lift a point still inside the mesh's collision surface after its slide
(the push wins over the segment length, as the projection does on an ellipsoid)."""

SEGMENT_ITERATIONS = 4
"""Turns of a segment about its root-side point towards clearing all its samples (mesh heads)."""

SEGMENT_LIFT = 1e-6
"""How far above the collision surface (m) a segment's turn aims its deepest sample (mesh heads): at the
surface exactly, float rounding and the re-extension to the rest length (which lowers the sample by a
second-order amount) left most turned segments just below it, and they took a second and third turn (and
sampling round); 1 micrometre (a hundredth of the default margin, below the field's accuracy) clears most
at the first. Counted on the paper groom on the 50k-triangle head (frames 8-27, default wind): 33.0k ->
13.9k turns and 155k -> 119k sample look-ups a frame."""

MAX_SEGMENT_SAMPLES = 15
"""Most interior samples of one segment (mesh heads)."""

MIDPOINT_ONLY = True
"""Mesh heads: a segment's interior samples (:func:`segment_samples`) are all tested on the last substep of a
frame only; on the frame's other substeps only its midpoint is (model step 4c'). Every frame written is checked
on all the samples; in between, a resting segment is kept out at its middle, where a chord over a convex patch
dips deepest, at a third of the look-ups."""

SAMPLE_T = np.array([[k / (n + 1.0) for k in range(MAX_SEGMENT_SAMPLES + 1)] for n in range(MAX_SEGMENT_SAMPLES + 1)])
"""``SAMPLE_T[n, k] = k / (n + 1)``: where sample k of a segment's n interior samples sits (:func:`segment_samples`;
the same division, done once here instead of at every sample of every substep)."""

SDF_LIPSCHITZ = 2.0
"""Bound on how fast the collision field changes (per metre moved) used to skip its look-ups far from the
head: a distance changes at rate 1, its trilinear interpolant at most sqrt(3) (and the conservative
correction a little more); 2 is safe."""

@njit(inline="always", **JIT)
def _collides(q0, q1, q2, center, inv_radii):
    y0 = (q0 - center[0]) * inv_radii[0]
    y1 = (q1 - center[1]) * inv_radii[1]
    y2 = (q2 - center[2]) * inv_radii[2]
    return y0 * y0 + y1 * y1 + y2 * y2 < 1.0


@njit(inline="always", **JIT)
def _project_out(q0, q1, q2, center, radii, inv_radii):
    """Point pushed out along its scaled radius onto the collision ellipsoid (``radii``)."""
    y0 = (q0 - center[0]) * inv_radii[0]
    y1 = (q1 - center[1]) * inv_radii[1]
    y2 = (q2 - center[2]) * inv_radii[2]
    n = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    if n <= 0.0:
        return center[0], center[1] + radii[1], center[2]
    s = 1.0 / n
    return center[0] + y0 * s * radii[0], center[1] + y1 * s * radii[1], center[2] + y2 * s * radii[2]


@njit(inline="always", **JIT)
def _at_length(a0, a1, a2, q0, q1, q2, length):
    """q moved along a -> q to distance ``length`` from a, and True; (a, False) when q coincides with a."""
    r0 = q0 - a0
    r1 = q1 - a1
    r2 = q2 - a2
    n = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    if n > 0.0:
        k = length / n
        return a0 + r0 * k, a1 + r1 * k, a2 + r2 * k, True
    return q0, q1, q2, False


@njit(inline="always", **JIT)
def _segment_out(a0, a1, a2, f0, f1, f2, length, center, radii, inv_radii):
    """End point f of segment a -> f rotated about a onto the collision ellipsoid's tangent cone, if needed.

    The turn is :func:`fhm.generate._kernels.tangent_cone_turn` (shared with branch expansion, which
    documents the construction); the new end point is at ``length`` from a along the turned direction,
    so the segment touches the ellipsoid at one point and keeps its rest length. Returns the end point
    and whether it moved.
    """
    w0, w1, w2, turned = tangent_cone_turn(a0, a1, a2, f0, f1, f2, center, radii, inv_radii)
    if not turned:
        return f0, f1, f2, False
    k = length / math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    return a0 + w0 * k, a1 + w1 * k, a2 + w2 * k, True


# -- collision against a mesh head, through its signed distance field (model steps 4b', 4c') -------------
# The look-ups are fhm.generate._kernels.sdf_lookup_xyz's arithmetic, operation for operation (the same
# results, bit for bit: tests/test_animate.py checks it), on the grid flattened once per frame, and split
# in two: the distance alone (most look-ups need no gradient) and the gradient where a push needs it.
@njit(inline="always", **JIT)
def segment_samples(length, sample_spacing):
    """Interior samples of a segment of ``length`` (m): ``ceil(length / sample_spacing) - 1``, at least 1
    and at most :data:`MAX_SEGMENT_SAMPLES`; they sit at ``t = k / (n + 1)``, k = 1 .. n."""
    n = int(math.ceil(length / sample_spacing)) - 1
    return min(max(n, 1), MAX_SEGMENT_SAMPLES)


@njit(inline="always", **JIT)
def _sdf_corners(flat, ni, nj, nk, origin, spacing, x, y, z):
    """The cell of (x, y, z) in the field's grid (clamped to it): its 8 values, the fractions and the offset
    of the point from the grid's box (0 inside)."""
    fx = (x - origin[0]) / spacing
    fy = (y - origin[1]) / spacing
    fz = (z - origin[2]) / spacing
    cx = min(max(fx, 0.0), ni - 1.0)
    cy = min(max(fy, 0.0), nj - 1.0)
    cz = min(max(fz, 0.0), nk - 1.0)
    i = min(int(cx), ni - 2)
    j = min(int(cy), nj - 2)
    k = min(int(cz), nk - 2)
    # unsigned flat indices (they are >= 0): no negative-index wrap-around code around the 8 loads
    one = np.uint64(1)
    sj = np.uint64(nk)
    si = np.uint64(nj * nk)
    o = np.uint64(i * (nj * nk) + j * nk + k)
    return (flat[o], flat[o + si], flat[o + sj], flat[o + si + sj], flat[o + one], flat[o + si + one],
            flat[o + sj + one], flat[o + si + sj + one], cx - i, cy - j, cz - k, (fx - cx) * spacing,
            (fy - cy) * spacing, (fz - cz) * spacing)


@njit(inline="always", **JIT)
def _sdf_trilinear(flat, ni, nj, nk, origin, spacing, x, y, z):
    """The trilinear interpolant of the field's grid at (x, y, z) clamped to the grid's box and its gradient
    there, ``(d, gx, gy, gz)``, then the offset of the point from the box (0 inside): the arithmetic of
    :func:`fhm.generate._kernels.sdf_lookup_xyz` before its outside-the-box case. Inlined, so a caller that
    ignores the gradient does not compute it."""
    c000, c100, c010, c110, c001, c101, c011, c111, tx, ty, tz, ox, oy, oz = _sdf_corners(
        flat, ni, nj, nk, origin, spacing, x, y, z)
    c00 = c000 + tx * (c100 - c000)
    c10 = c010 + tx * (c110 - c010)
    c01 = c001 + tx * (c101 - c001)
    c11 = c011 + tx * (c111 - c011)
    c0 = c00 + ty * (c10 - c00)
    c1 = c01 + ty * (c11 - c01)
    d = c0 + tz * (c1 - c0)
    dx0 = (c100 - c000) + ty * ((c110 - c010) - (c100 - c000))
    dx1 = (c101 - c001) + ty * ((c111 - c011) - (c101 - c001))
    dy0 = c10 - c00
    dy1 = c11 - c01
    gx = (dx0 + tz * (dx1 - dx0)) / spacing
    gy = (dy0 + tz * (dy1 - dy0)) / spacing
    gz = (c1 - c0) / spacing
    return d, gx, gy, gz, ox, oy, oz


@njit(inline="always", **JIT)
def sdf_distance(flat, ni, nj, nk, origin, spacing, x, y, z):
    """The distance of :func:`fhm.generate._kernels.sdf_lookup_xyz` at (x, y, z) (no gradient), on the
    field's grid ``flat`` (its C-order values) of shape (ni, nj, nk)."""
    d, _, _, _, ox, oy, oz = _sdf_trilinear(flat, ni, nj, nk, origin, spacing, x, y, z)
    if ox != 0.0 or oy != 0.0 or oz != 0.0:
        return d + math.sqrt(ox * ox + oy * oy + oz * oz)
    return d


@njit(inline="always", **JIT)
def sdf_lookup(flat, ni, nj, nk, origin, spacing, x, y, z):
    """:func:`fhm.generate._kernels.sdf_lookup_xyz` at (x, y, z): ``(d, gx, gy, gz)``, on the flattened grid."""
    d, gx, gy, gz, ox, oy, oz = _sdf_trilinear(flat, ni, nj, nk, origin, spacing, x, y, z)
    if ox != 0.0 or oy != 0.0 or oz != 0.0:
        extra = math.sqrt(ox * ox + oy * oy + oz * oz)
        return d + extra, ox / extra, oy / extra, oz / extra
    return d, gx, gy, gz


@njit(inline="always", **JIT)
def _sdf_push(f0, f1, f2, d, gx, gy, gz, margin):
    """The point moved by ``margin - d`` along the normalised gradient (unchanged if the gradient is 0)."""
    g = math.sqrt(gx * gx + gy * gy + gz * gz)
    if g <= 0.0:
        return f0, f1, f2
    k = (margin - d) / g
    return f0 + k * gx, f1 + k * gy, f2 + k * gz


@njit(**JIT)
def _sdf_final_pushes(f0, f1, f2, flat, ni, nj, nk, origin, spacing, margin):
    """Up to :data:`SDF_PUSH_ITERATIONS` pushes of a point inside the collision surface (the push wins over
    the segment length). Returns the point and the field's distance there."""
    d, gx, gy, gz = sdf_lookup(flat, ni, nj, nk, origin, spacing, f0, f1, f2)
    for _ in range(SDF_PUSH_ITERATIONS):
        if d >= margin:
            break
        f0, f1, f2 = _sdf_push(f0, f1, f2, d, gx, gy, gz, margin)
        d, gx, gy, gz = sdf_lookup(flat, ni, nj, nk, origin, spacing, f0, f1, f2)
    return f0, f1, f2, d


@njit(**JIT)
def _mesh_point(a0, a1, a2, f0, f1, f2, length, flat, ni, nj, nk, origin, spacing, margin, iterations):
    """Model step 4b' for a point ``f`` (at ``length`` from point i = ``a``) inside the collision surface:
    slid along the gradient and put back at the segment length, a few times; then the push wins. Returns
    the point and the field's distance there."""
    d, gx, gy, gz = sdf_lookup(flat, ni, nj, nk, origin, spacing, f0, f1, f2)
    for _ in range(iterations):
        f0, f1, f2 = _sdf_push(f0, f1, f2, d, gx, gy, gz, margin)
        f0, f1, f2, _ = _at_length(a0, a1, a2, f0, f1, f2, length)
        d, gx, gy, gz = sdf_lookup(flat, ni, nj, nk, origin, spacing, f0, f1, f2)
        if d >= margin:
            break
    for _ in range(SDF_PUSH_ITERATIONS):
        if d >= margin:
            break
        f0, f1, f2 = _sdf_push(f0, f1, f2, d, gx, gy, gz, margin)
        d, gx, gy, gz = sdf_lookup(flat, ni, nj, nk, origin, spacing, f0, f1, f2)
    return f0, f1, f2, d


@njit(**JIT)
def _mesh_lanes(st, i, lanes, n_lanes, samples, flat, ni, nj, nk, origin, spacing, margin, iterations, work,
                active, pts, full):
    """Model steps 4b', 4c' for point i + 1 of the chunk's guides ``lanes[:n_lanes]`` (in the scratch ``st``
    of :func:`_step_range`, whose row ``_DIST`` holds the field's distance at point i): the point pushed out
    of a mesh head's collision surface ``sdf = margin``, its segment turned about point i until its
    ``samples[i, lane]`` interior samples (:func:`segment_samples`; with ``full`` False the midpoint alone,
    :data:`MIDPOINT_ONLY`) clear it. Writes the new points and the
    field's distance there (row ``_DIST`` of point i + 1).

    Each guide goes through exactly the steps it would alone (the point, up to
    :data:`SEGMENT_ITERATIONS` turns of the segment, the final pushes); they are taken a step at a time
    for all the guides at once, so that their independent look-ups overlap in the CPU (the samples of
    all the segments in one loop). ``work`` (7, W), ``active`` (W,) and ``pts``
    (W x MAX_SEGMENT_SAMPLES, 5) are scratch.

    Row ``_SEGB`` of point i + 1 holds on entry a lower bound of the field at the segment's samples (carried
    from the previous substep's final segment); a segment whose bound, lowered by SDF_LIPSCHITZ x how far
    the point slid, is >= ``margin`` has no sample below the margin and is not sampled (the same result).
    On return it holds the segment's new bound: the exact smallest sample when its final position was
    sampled, -inf when a turn or a push moved it after its last look-ups.
    """
    for q in range(n_lanes):  # the field at the points
        j = lanes[q]
        work[0, q] = sdf_distance(flat, ni, nj, nk, origin, spacing, st[i + 1, _P, j], st[i + 1, _P + 1, j],
                                  st[i + 1, _P + 2, j])
    n_active = 0
    for q in range(n_lanes):
        j = lanes[q]
        L = st[i, _SL, j]
        # 4b'. the point: slide along the gradient, back at the segment length, a few times; then the push wins
        if work[0, q] < margin:
            g0, g1, g2 = st[i + 1, _P, j], st[i + 1, _P + 1, j], st[i + 1, _P + 2, j]
            f0, f1, f2, d = _mesh_point(st[i, _P, j], st[i, _P + 1, j], st[i, _P + 2, j], st[i + 1, _P, j],
                                        st[i + 1, _P + 1, j], st[i + 1, _P + 2, j], L, flat, ni, nj, nk, origin,
                                        spacing, margin, iterations)
            st[i + 1, _P, j] = f0
            st[i + 1, _P + 1, j] = f1
            st[i + 1, _P + 2, j] = f2
            work[0, q] = d
            # the samples moved by at most as much as the point: the carried bound goes down by that much
            g0 -= f0
            g1 -= f1
            g2 -= f2
            st[i + 1, _SEGB, j] -= SDF_LIPSCHITZ * math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
        work[3, q] = 0.0  # not turned
        work[4, q] = st[i + 1, _SEGB, j]
        # 4c'. the segment's interior samples, unless the distances at its ends rule out any contact
        #      (a distance is 1-Lipschitz: nowhere on the segment below (da + d - length) / 2) or the bound
        #      carried from the samples of the previous substep does
        if not (st[i, _DIST, j] + work[0, q] - L >= 2.0 * margin or st[i + 1, _SEGB, j] >= margin):
            active[n_active] = q
            n_active += 1
            work[4, q] = -math.inf
    for _ in range(SEGMENT_ITERATIONS):
        if n_active == 0:
            break
        # the samples of all the active segments, looked up in one loop (independent look-ups); a sample
        # whose distance from an end rules out contact (the 1-Lipschitz bound of the test above, per sample:
        # no lower than da - t L, nor than d - (1 - t) L while the end point has not been turned) is not
        # looked up: it cannot be the deepest, and its bound counts towards the segment's smallest sample
        e = 0
        for r in range(n_active):
            q = active[r]
            j = lanes[q]
            a0, a1, a2 = st[i, _P, j], st[i, _P + 1, j], st[i, _P + 2, j]
            f0, f1, f2 = st[i + 1, _P, j], st[i + 1, _P + 1, j], st[i + 1, _P + 2, j]
            n = samples[i, j] if full else 1  # SAMPLE_T[1, 1] = 0.5: the midpoint
            L = st[i, _SL, j]
            da = st[i, _DIST, j]
            df = work[0, q] if work[3, q] == 0.0 else -math.inf
            skipped = math.inf
            e0 = e
            for k in range(1, n + 1):
                t = SAMPLE_T[n, k]
                bound = max(da - t * L, df - (1.0 - t) * L)
                if bound >= margin:
                    skipped = min(skipped, bound)
                    continue
                pts[e, 0] = a0 + t * (f0 - a0)
                pts[e, 1] = a1 + t * (f1 - a1)
                pts[e, 2] = a2 + t * (f2 - a2)
                pts[e, 3] = t
                e += 1
            work[5, q] = e - e0
            work[6, q] = skipped
        for u in range(e):
            pts[u, 4] = sdf_distance(flat, ni, nj, nk, origin, spacing, pts[u, 0], pts[u, 1], pts[u, 2])
        e = 0
        for r in range(n_active):  # the deepest sample of each segment (the first of equals)
            q = active[r]
            worst = margin
            wt = 0.0
            least = work[6, q]
            for _k in range(int(work[5, q])):
                ds = pts[e, 4]
                least = min(least, ds)
                deeper = ds < worst
                worst = ds if deeper else worst
                wt = pts[e, 3] if deeper else wt
                e += 1
            work[1, q] = worst
            work[2, q] = wt
            work[4, q] = least
        kept = 0
        for r in range(n_active):
            q = active[r]
            if work[1, q] >= margin:  # all its samples clear: done (its smallest sample is its new bound)
                continue
            work[4, q] = -math.inf  # turned: its samples are not known any more
            j = lanes[q]
            a0, a1, a2 = st[i, _P, j], st[i, _P + 1, j], st[i, _P + 2, j]
            f0, f1, f2 = st[i + 1, _P, j], st[i + 1, _P + 1, j], st[i + 1, _P + 2, j]
            wt = work[2, q]
            # the deepest sample's gradient (the same point, so the same look-up)
            _, wx, wy, wz = sdf_lookup(flat, ni, nj, nk, origin, spacing, a0 + wt * (f0 - a0), a1 + wt * (f1 - a1),
                                       a2 + wt * (f2 - a2))
            g = math.sqrt(wx * wx + wy * wy + wz * wz)
            if g <= 0.0:
                continue
            # lift the deepest sample by its shortfall (and SEGMENT_LIFT): the end point moves 1 / t as far
            # (a turn about a)
            k = (margin + SEGMENT_LIFT - work[1, q]) / (wt * g)
            f0, f1, f2, _ = _at_length(a0, a1, a2, f0 + k * wx, f1 + k * wy, f2 + k * wz, st[i, _SL, j])
            st[i + 1, _P, j] = f0
            st[i + 1, _P + 1, j] = f1
            st[i + 1, _P + 2, j] = f2
            work[3, q] = 1.0
            active[kept] = q
            kept += 1
        n_active = kept
    for q in range(n_lanes):
        j = lanes[q]
        if work[3, q] != 0.0:  # turned: the final pushes if the end point is inside
            f0, f1, f2 = st[i + 1, _P, j], st[i + 1, _P + 1, j], st[i + 1, _P + 2, j]
            d = sdf_distance(flat, ni, nj, nk, origin, spacing, f0, f1, f2)
            if d < margin:
                f0, f1, f2, d = _sdf_final_pushes(f0, f1, f2, flat, ni, nj, nk, origin, spacing, margin)
                st[i + 1, _P, j] = f0
                st[i + 1, _P + 1, j] = f1
                st[i + 1, _P + 2, j] = f2
                work[4, q] = -math.inf
            work[0, q] = d
        st[i + 1, _DIST, j] = work[0, q]
        st[i + 1, _SEGB, j] = work[4, q]


@njit(inline="always", **JIT)
def _ellipsoid_lane(a0, a1, a2, f0, f1, f2, L, center, radii, inv_radii, iterations):
    """Model steps 4b, 4c for point i + 1 of one guide (``f``, after follow the leader), given the final
    point i (``a``): the new point."""
    # 4b. head collision: slide onto the collision ellipsoid, keeping the length where possible
    if _collides(f0, f1, f2, center, inv_radii):
        for _ in range(iterations):
            f0, f1, f2 = _project_out(f0, f1, f2, center, radii, inv_radii)
            f0, f1, f2, _ = _at_length(a0, a1, a2, f0, f1, f2, L)
            if not _collides(f0, f1, f2, center, inv_radii):
                break
        if _collides(f0, f1, f2, center, inv_radii):
            f0, f1, f2 = _project_out(f0, f1, f2, center, radii, inv_radii)
    # 4c. the segment between the points: if it dips into the head, turn it about point i
    #     until it only touches the collision ellipsoid (exact length, no penetration)
    f0, f1, f2, _ = _segment_out(a0, a1, a2, f0, f1, f2, L, center, radii, inv_radii)
    return f0, f1, f2


# -- one frame of a chunk of guides ----------------------------------------------------------------------
# Rows of a chunk's scratch ``st`` (point, row, guide): state, rest pose, positions of the substep and the
# follow-the-leader corrections (3 rows each), then one row per quantity. Guides along the contiguous last
# axis, every offset fixed when compiling: the loops over guides compile to SIMD code without alias checks.
_X, _V, _R, _P, _D = 0, 3, 6, 9, 12
_AM, _PULL, _SL, _BL, _BOUND, _GUST, _DIST, _NEED, _SEGB = 15, 16, 17, 18, 19, 20, 21, 22, 23
_ROWS = 24

PACK_ROWS = 7
"""Rows per point of :func:`pack_guides`'s layout before the gust terms: rest position (3), wind amplitude,
restoring pull, rest length of the segment to the next point, rest distance to the point after it."""


def pack_guides(rest, amp, restore, seglen, bendlen, phase) -> np.ndarray:
    """The per-guide constants of the step in the kernel's layout: (chunks, P, PACK_ROWS + 2 J, CHUNK_GUIDES)
    float64, chunk c holding guides ``c * CHUNK_GUIDES ..`` (the last chunk padded with copies of the last
    guide). Rows: :data:`PACK_ROWS` (the lengths past the last segment are 1), then the 2 J gust terms."""
    b, p = rest.shape[:2]
    chunks = -(-b // CHUNK_GUIDES)
    idx = np.minimum(np.arange(chunks * CHUNK_GUIDES), b - 1)
    pack = np.ones((chunks * CHUNK_GUIDES, p, PACK_ROWS + phase.shape[2]))
    pack[:, :, 0:3] = rest[idx]
    pack[:, :, 3] = amp[idx]
    pack[:, :, 4] = restore[idx]
    pack[:, :p - 1, 5] = seglen[idx]
    pack[:, :p - 2, 6] = bendlen[idx]
    pack[:, :, PACK_ROWS:] = phase[idx]
    return np.ascontiguousarray(pack.reshape(chunks, CHUNK_GUIDES, p, -1).transpose(0, 2, 3, 1))


@njit(**JIT)
def _step_chunk(c, x, v, pack, wind, table, dt, bend_stiffness, ftl_damping, decay, center, radii, inv_radii, collide,
                collide_iterations, out, shift, sdf_flat, sdf_shape, sdf_origin, sdf_spacing, sdf_collide, margin,
                sample_spacing, sdf_bound):
    """All substeps of the guides of chunk ``c`` (serial; each guide touches only its own rows).

    The chunk's guides are copied into the scratch ``st`` (point, row, guide), :data:`CHUNK_GUIDES` of
    them (a short last chunk repeats its last guide; the copies are not written back): the loops over
    the guides run over a contiguous axis of a size known when compiling and compile to SIMD code, each
    lane one guide doing the arithmetic it would do alone (no reassociation, no fused multiply-adds: the
    results are those of the guide stepped on its own, bit for bit). The root -> tip sweep decides in
    those loops which guides need the collision code (a point inside the collision ellipsoid or a segment
    dipping into it: the tests of :func:`_collides` and :func:`fhm.generate._kernels.tangent_cone_turn`;
    or a mesh head's distance bound not ruling a contact out) and runs it for those guides only.
    """
    W = CHUNK_GUIDES
    n = x.shape[0]
    n_pts = x.shape[1]
    n_gust = (pack.shape[2] - PACK_ROWS) // 2
    lo = c * W
    m_count = min(W, n - lo)
    ni, nj, nk = sdf_shape[0], sdf_shape[1], sdf_shape[2]
    pk = pack[c]
    st = np.empty((n_pts, _ROWS, W))  # every row is written before it is read
    samples = np.ones((n_pts, W), np.int64)  # interior samples of each segment (mesh heads)
    lanes = np.empty(W, np.int64)
    active = np.empty(W, np.int64)
    work = np.empty((7, W))
    pts = np.empty((W * MAX_SEGMENT_SAMPLES, 5))
    for i in range(n_pts):
        for j in range(W):
            st[i, _R, j] = pk[i, 0, j]
            st[i, _R + 1, j] = pk[i, 1, j]
            st[i, _R + 2, j] = pk[i, 2, j]
            st[i, _P, j] = pk[i, 0, j]  # the root stays pinned at its rest position
            st[i, _P + 1, j] = pk[i, 1, j]
            st[i, _P + 2, j] = pk[i, 2, j]
            st[i, _AM, j] = pk[i, 3, j]
            st[i, _PULL, j] = pk[i, 4, j]
            st[i, _SL, j] = pk[i, 5, j]
            st[i, _BL, j] = pk[i, 6, j]
        for j in range(W):
            b = lo + min(j, m_count - 1)
            st[i, _X, j] = x[b, i, 0]
            st[i, _X + 1, j] = x[b, i, 1]
            st[i, _X + 2, j] = x[b, i, 2]
            st[i, _V, j] = v[b, i, 0]
            st[i, _V + 1, j] = v[b, i, 1]
            st[i, _V + 2, j] = v[b, i, 2]
            st[i, _BOUND, j] = sdf_bound[b, i, 0]
            st[i, _SEGB, j] = sdf_bound[b, i, 1]
    if sdf_collide:
        for j in range(W):  # the root's distance (it does not move)
            st[0, _DIST, j] = sdf_distance(sdf_flat, ni, nj, nk, sdf_origin, sdf_spacing, st[0, _P, j],
                                           st[0, _P + 1, j], st[0, _P + 2, j])
        for i in range(n_pts - 1):
            for j in range(W):
                samples[i, j] = segment_samples(st[i, _SL, j], sample_spacing)
    c0, c1, c2 = center[0], center[1], center[2]
    ir0, ir1, ir2 = inv_radii[0], inv_radii[1], inv_radii[2]
    w0, w1, w2 = wind[0], wind[1], wind[2]
    near = margin  # a bound at or above the collision surface rules the point out
    margin2 = 2.0 * margin
    dt2 = dt * dt
    inv_dt = 1.0 / dt
    for s in range(table.shape[0]):
        onset = table[s, 0]
        # mesh heads: every interior sample of a segment on the frame's last substep, its midpoint alone on
        # the others (MIDPOINT_ONLY); where the set changes, the bounds carried from the other set do not hold
        full = s == table.shape[0] - 1 or not MIDPOINT_ONLY
        if sdf_collide and full != (s == 0 or not MIDPOINT_ONLY):
            for i in range(n_pts):
                for j in range(W):
                    st[i, _SEGB, j] = -math.inf
        # 1. predict under the wind, 2. pull towards the rest pose (linearised gravity: the
        #    "pendulum" restoring term); the root stays pinned at its rest position
        for i in range(1, n_pts):
            for j in range(W):
                st[i, _GUST, j] = 1.0
            for k in range(n_gust):
                ts = table[s, 1 + 2 * k]
                tc = table[s, 2 + 2 * k]
                for j in range(W):
                    st[i, _GUST, j] += ts * pk[i, PACK_ROWS + 2 * k, j] + tc * pk[i, PACK_ROWS + 2 * k + 1, j]
            for j in range(W):
                m = st[i, _AM, j] * onset * max(st[i, _GUST, j], 0.0) * dt2
                r = st[i, _PULL, j]
                q = st[i, _X, j] + dt * st[i, _V, j] + m * w0
                st[i, _P, j] = q + r * (st[i, _R, j] - q)
                q = st[i, _X + 1, j] + dt * st[i, _V + 1, j] + m * w1
                st[i, _P + 1, j] = q + r * (st[i, _R + 1, j] - q)
                q = st[i, _X + 2, j] + dt * st[i, _V + 2, j] + m * w2
                st[i, _P + 2, j] = q + r * (st[i, _R + 2, j] - q)
        # 3. bending: distance constraints between points i and i + 2 at their rest distance
        #    (mass-weighted, the root immovable), one Gauss-Seidel pass root -> tip
        if bend_stiffness > 0.0 and n_pts > 2:
            for j in range(W):
                r0 = st[2, _P, j] - st[0, _P, j]
                r1 = st[2, _P + 1, j] - st[0, _P + 1, j]
                r2 = st[2, _P + 2, j] - st[0, _P + 2, j]
                nr = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
                ok = nr > 0.0
                k = bend_stiffness * (nr - st[0, _BL, j]) / nr
                k = k if ok else 0.0  # coincident points: no move (see below)
                st[2, _P, j] = st[2, _P, j] - k * r0
                st[2, _P + 1, j] = st[2, _P + 1, j] - k * r1
                st[2, _P + 2, j] = st[2, _P + 2, j] - k * r2
            for i in range(1, n_pts - 2):
                for j in range(W):
                    r0 = st[i + 2, _P, j] - st[i, _P, j]
                    r1 = st[i + 2, _P + 1, j] - st[i, _P + 1, j]
                    r2 = st[i + 2, _P + 2, j] - st[i, _P + 2, j]
                    nr = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
                    ok = nr > 0.0
                    k = bend_stiffness * (nr - st[i, _BL, j]) / nr
                    k *= 0.5
                    # coincident points (nr = 0, so r = 0): k = 0 leaves them where they are. The select is
                    # on k, not on the stored points: LLVM turns "store the old value unless ok" into
                    # masked stores (vmaskmovpd), which are slow on AMD cores; the points are the same
                    k = k if ok else 0.0
                    st[i, _P, j] = st[i, _P, j] + k * r0
                    st[i, _P + 1, j] = st[i, _P + 1, j] + k * r1
                    st[i, _P + 2, j] = st[i, _P + 2, j] + k * r2
                    st[i + 2, _P, j] = st[i + 2, _P, j] - k * r0
                    st[i + 2, _P + 1, j] = st[i + 2, _P + 1, j] - k * r1
                    st[i + 2, _P + 2, j] = st[i + 2, _P + 2, j] - k * r2
        # 4. one sweep root -> tip: inextensibility and collision of point i + 1 given the final point i
        for i in range(n_pts - 1):
            for j in range(W):
                L = st[i, _SL, j]
                a0 = st[i, _P, j]
                a1 = st[i, _P + 1, j]
                a2 = st[i, _P + 2, j]
                q0 = st[i + 1, _P, j]
                q1 = st[i + 1, _P + 1, j]
                q2 = st[i + 1, _P + 2, j]
                # 4a. follow the leader: put the point at the rest length from point i (coincident points:
                #     along the rest direction; L / seglen = 1 exactly)
                r0 = q0 - a0
                r1 = q1 - a1
                r2 = q2 - a2
                nr = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
                ok = nr > 0.0
                k = L / nr
                f0 = a0 + r0 * k if ok else a0 + (st[i + 1, _R, j] - st[i, _R, j])
                f1 = a1 + r1 * k if ok else a1 + (st[i + 1, _R + 1, j] - st[i, _R + 1, j])
                f2 = a2 + r2 * k if ok else a2 + (st[i + 1, _R + 2, j] - st[i, _R + 2, j])
                st[i + 1, _D, j] = f0 - q0
                st[i + 1, _D + 1, j] = f1 - q1
                st[i + 1, _D + 2, j] = f2 - q2
                st[i + 1, _P, j] = f0
                st[i + 1, _P + 1, j] = f1
                st[i + 1, _P + 2, j] = f2
            count = 0
            if collide:  # 4b, 4c: the point inside the collision ellipsoid, or the segment dipping into it
                for j in range(W):
                    a0 = st[i, _P, j]
                    a1 = st[i, _P + 1, j]
                    a2 = st[i, _P + 2, j]
                    f0 = st[i + 1, _P, j]
                    f1 = st[i + 1, _P + 1, j]
                    f2 = st[i + 1, _P + 2, j]
                    y0 = (f0 - c0) * ir0
                    y1 = (f1 - c1) * ir1
                    y2 = (f2 - c2) * ir2
                    A0 = (a0 - c0) * ir0
                    A1 = (a1 - c1) * ir1
                    A2 = (a2 - c2) * ir2
                    D0 = (f0 - a0) * ir0
                    D1 = (f1 - a1) * ir1
                    D2 = (f2 - a2) * ir2
                    ad = A0 * D0 + A1 * D1 + A2 * D2
                    dd = D0 * D0 + D1 * D1 + D2 * D2
                    aa = A0 * A0 + A1 * A1 + A2 * A2
                    hit = (y0 * y0 + y1 * y1 + y2 * y2 < 1.0) | ((ad < 0.0) & (-ad < dd) & (not aa - ad * ad / dd >= 1.0))
                    st[i + 1, _NEED, j] = 1.0 if hit else 0.0
                    count += hit
            if sdf_collide:
                # 4b', 4c'. a mesh head. The field's value at the point's previous position, less
                #     SDF_LIPSCHITZ x the distance moved, bounds it from below: when that rules out any
                #     contact of the point and of the segment, no look-up (the result is the same, the
                #     bound is carried on)
                for j in range(W):
                    e0 = st[i + 1, _P, j] - st[i + 1, _X, j]
                    e1 = st[i + 1, _P + 1, j] - st[i + 1, _X + 1, j]
                    e2 = st[i + 1, _P + 2, j] - st[i + 1, _X + 2, j]
                    ef = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
                    e0 = st[i, _P, j] - st[i, _X, j]
                    e1 = st[i, _P + 1, j] - st[i, _X + 1, j]
                    e2 = st[i, _P + 2, j] - st[i, _X + 2, j]
                    ea = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
                    df = st[i + 1, _BOUND, j] - SDF_LIPSCHITZ * ef
                    st[i + 1, _DIST, j] = df
                    # the segment's samples moved by at most the farther of its ends
                    sb = st[i + 1, _SEGB, j] - SDF_LIPSCHITZ * max(ea, ef)
                    st[i + 1, _SEGB, j] = sb
                    hit = not ((df >= near) & ((st[i, _DIST, j] + df - st[i, _SL, j] >= margin2) | (sb >= margin)))
                    if collide:
                        hit |= st[i + 1, _NEED, j] != 0.0
                    st[i + 1, _NEED, j] = 1.0 if hit else 0.0
                    count += hit
            if count > 0:
                n_lanes = 0
                for j in range(m_count):
                    if st[i + 1, _NEED, j] != 0.0:
                        lanes[n_lanes] = j
                        n_lanes += 1
                if collide:
                    for q in range(n_lanes):
                        j = lanes[q]
                        f0, f1, f2 = _ellipsoid_lane(st[i, _P, j], st[i, _P + 1, j], st[i, _P + 2, j],
                                                     st[i + 1, _P, j], st[i + 1, _P + 1, j], st[i + 1, _P + 2, j],
                                                     st[i, _SL, j], center, radii, inv_radii, collide_iterations)
                        st[i + 1, _P, j] = f0
                        st[i + 1, _P + 1, j] = f1
                        st[i + 1, _P + 2, j] = f2
                    if sdf_collide:  # (both heads at once, which Dynamics never asks for) the bound test again
                        n_sdf = 0
                        for q in range(n_lanes):
                            j = lanes[q]
                            e0 = st[i + 1, _P, j] - st[i + 1, _X, j]
                            e1 = st[i + 1, _P + 1, j] - st[i + 1, _X + 1, j]
                            e2 = st[i + 1, _P + 2, j] - st[i + 1, _X + 2, j]
                            df = st[i + 1, _BOUND, j] - SDF_LIPSCHITZ * math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
                            st[i + 1, _DIST, j] = df
                            st[i + 1, _SEGB, j] = -math.inf  # the ellipsoid moved it: its samples anew
                            if not (df >= near and st[i, _DIST, j] + df - st[i, _SL, j] >= margin2):
                                lanes[n_sdf] = j
                                n_sdf += 1
                        n_lanes = n_sdf
                if sdf_collide and n_lanes > 0:
                    _mesh_lanes(st, i, lanes, n_lanes, samples, sdf_flat, ni, nj, nk, sdf_origin, sdf_spacing,
                                margin, collide_iterations, work, active, pts, full)
            if sdf_collide:
                for j in range(W):
                    st[i + 1, _BOUND, j] = st[i + 1, _DIST, j]
        # 5. velocities from the positions, the follow-the-leader correction (DFTL), damping
        for i in range(1, n_pts - 1):
            for j in range(W):
                vel = (st[i, _P, j] - st[i, _X, j]) * inv_dt
                vel -= ftl_damping * st[i + 1, _D, j] * inv_dt
                st[i, _V, j] = vel * decay
                st[i, _X, j] = st[i, _P, j]
                vel = (st[i, _P + 1, j] - st[i, _X + 1, j]) * inv_dt
                vel -= ftl_damping * st[i + 1, _D + 1, j] * inv_dt
                st[i, _V + 1, j] = vel * decay
                st[i, _X + 1, j] = st[i, _P + 1, j]
                vel = (st[i, _P + 2, j] - st[i, _X + 2, j]) * inv_dt
                vel -= ftl_damping * st[i + 1, _D + 2, j] * inv_dt
                st[i, _V + 2, j] = vel * decay
                st[i, _X + 2, j] = st[i, _P + 2, j]
        if n_pts > 1:
            i = n_pts - 1
            for j in range(W):
                vel = (st[i, _P, j] - st[i, _X, j]) * inv_dt
                st[i, _V, j] = vel * decay
                st[i, _X, j] = st[i, _P, j]
                vel = (st[i, _P + 1, j] - st[i, _X + 1, j]) * inv_dt
                st[i, _V + 1, j] = vel * decay
                st[i, _X + 1, j] = st[i, _P + 1, j]
                vel = (st[i, _P + 2, j] - st[i, _X + 2, j]) * inv_dt
                st[i, _V + 2, j] = vel * decay
                st[i, _X + 2, j] = st[i, _P + 2, j]
    # the state back, the frame, the distance from rest (a sum over the points, root -> tip)
    for j in range(W):
        work[0, j] = 0.0
    for i in range(n_pts):
        for j in range(W):
            r0 = st[i, _X, j] - st[i, _R, j]
            r1 = st[i, _X + 1, j] - st[i, _R + 1, j]
            r2 = st[i, _X + 2, j] - st[i, _R + 2, j]
            work[0, j] += math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        for j in range(m_count):
            b = lo + j
            for cc in range(3):
                x[b, i, cc] = st[i, _X + cc, j]
                out[b, i, cc] = st[i, _X + cc, j]
            if i > 0:
                for cc in range(3):
                    v[b, i, cc] = st[i, _V + cc, j]
            if sdf_collide:
                sdf_bound[b, i, 0] = st[i, _BOUND, j]
                sdf_bound[b, i, 1] = st[i, _SEGB, j]
    for j in range(m_count):
        shift[lo + j] = work[0, j]


# -- the volume term: a density / velocity grid over all guide points (couples the guides) ------
DENSITY_FLOOR = 1.0
"""Density (points per cell) below which the volume push fades out linearly: a trace of other hair (or
float rounding of an isolated point's own splat) pushes in proportion to it, not as hard as a crowd."""


@njit(**JIT)
def grid_box(x, origin, inv_h, box):
    """Cells of the lattice (``origin``, spacing 1 / inv_h) that the trilinear stencils of ``x`` touch.

    Writes ``box`` (6,) int64 = first cell (3) and cell counts (3); returns the number of cells.
    """
    lo0 = lo1 = lo2 = math.inf
    hi0 = hi1 = hi2 = -math.inf
    for b in range(x.shape[0]):
        for i in range(x.shape[1]):
            u0 = x[b, i, 0]
            u1 = x[b, i, 1]
            u2 = x[b, i, 2]
            lo0 = min(lo0, u0)
            hi0 = max(hi0, u0)
            lo1 = min(lo1, u1)
            hi1 = max(hi1, u1)
            lo2 = min(lo2, u2)
            hi2 = max(hi2, u2)
    box[0] = int(math.floor((lo0 - origin[0]) * inv_h))
    box[1] = int(math.floor((lo1 - origin[1]) * inv_h))
    box[2] = int(math.floor((lo2 - origin[2]) * inv_h))
    box[3] = int(math.floor((hi0 - origin[0]) * inv_h)) - box[0] + 2
    box[4] = int(math.floor((hi1 - origin[1]) * inv_h)) - box[1] + 2
    box[5] = int(math.floor((hi2 - origin[2]) * inv_h)) - box[2] + 2
    return box[3] * box[4] * box[5]


@njit(inline="always", **JIT)
def _stencil(x0, x1, x2, origin, inv_h, box):
    """Flat index of the stencil's first cell, the fractions (3) and the strides (ny nz, nz) of ``box``."""
    u0 = (x0 - origin[0]) * inv_h
    u1 = (x1 - origin[1]) * inv_h
    u2 = (x2 - origin[2]) * inv_h
    f0 = math.floor(u0)
    f1 = math.floor(u1)
    f2 = math.floor(u2)
    sy = box[5]
    sx = box[4] * sy
    cell = (int(f0) - box[0]) * sx + (int(f1) - box[1]) * sy + (int(f2) - box[2])
    return cell, u0 - f0, u1 - f1, u2 - f2, sx, sy


@njit(**JIT)
def splat_slab(x, v, origin, inv_h, box, grid, velocity, xlo, xhi):
    """The cells of ``grid`` whose x index in ``box`` is in ``xlo .. xhi - 1``, zeroed, then given every point's
    trilinear splat of its unit mass (and, with ``velocity``, its velocity) there. ``grid`` is (4, cells): row 0 the
    mass, rows 1-3 the momentum (left alone without ``velocity``), so the density is one contiguous row.

    Every cell adds its points in their order (guide by guide, root to tip), whatever the slab, so slabs
    splatted side by side on several threads give the grid of one serial splat, bit for bit.
    """
    sx = box[4] * box[5]
    for k in range(xlo * sx, xhi * sx):
        grid[0, k] = 0.0
    if velocity:
        for k in range(xlo * sx, xhi * sx):
            grid[1, k] = 0.0
            grid[2, k] = 0.0
            grid[3, k] = 0.0
    for b in range(x.shape[0]):
        for i in range(x.shape[1]):
            # the stencil's x layer first (as _stencil has it, without its integer division), so that a
            # slab's scan passes over the points of the other slabs before their whole stencil
            ix = int(math.floor((x[b, i, 0] - origin[0]) * inv_h)) - box[0]
            near = xlo <= ix < xhi  # the stencil's two x layers: ix, ix + 1
            far = xlo <= ix + 1 < xhi
            if not (near or far):
                continue
            k, t0, t1, t2, sx, sy = _stencil(x[b, i, 0], x[b, i, 1], x[b, i, 2], origin, inv_h, box)
            s0 = 1.0 - t0
            s1 = 1.0 - t1
            s2 = 1.0 - t2
            w00 = s0 * s1
            w01 = s0 * t1
            w10 = t0 * s1
            w11 = t0 * t1
            if near:
                w000 = w00 * s2
                w001 = w00 * t2
                w010 = w01 * s2
                w011 = w01 * t2
                grid[0, k] += w000
                grid[0, k + 1] += w001
                grid[0, k + sy] += w010
                grid[0, k + sy + 1] += w011
                if velocity:
                    for c in range(3):
                        vc = v[b, i, c]
                        grid[1 + c, k] += w000 * vc
                        grid[1 + c, k + 1] += w001 * vc
                        grid[1 + c, k + sy] += w010 * vc
                        grid[1 + c, k + sy + 1] += w011 * vc
            if far:
                w100 = w10 * s2
                w101 = w10 * t2
                w110 = w11 * s2
                w111 = w11 * t2
                grid[0, k + sx] += w100
                grid[0, k + sx + 1] += w101
                grid[0, k + sx + sy] += w110
                grid[0, k + sx + sy + 1] += w111
                if velocity:
                    for c in range(3):
                        vc = v[b, i, c]
                        grid[1 + c, k + sx] += w100 * vc
                        grid[1 + c, k + sx + 1] += w101 * vc
                        grid[1 + c, k + sx + sy] += w110 * vc
                        grid[1 + c, k + sx + sy + 1] += w111 * vc


@njit(**JIT)
def splat(x, v, origin, inv_h, box, grid, velocity):
    """Trilinear splat of every point's unit mass (and, with ``velocity``, its velocity) into ``grid``
    (4, cells), zeroed first: :func:`splat_slab` of the whole box, serially (a fixed order per cell keeps
    reruns bit-identical)."""
    splat_slab(x, v, origin, inv_h, box, grid, velocity, 0, box[3])


@njit(inline="always", **JIT)
def _sample(x0, x1, x2, origin, inv_h, box, grid):
    """Density of the *other* points at x (the point's own splat removed) and its gradient (1/m):
    (rho, g0, g1, g2); then the grid's stencil (first cell, weights s, t, strides) for the momentum."""
    k, t0, t1, t2, sx, sy = _stencil(x0, x1, x2, origin, inv_h, box)
    s0 = 1.0 - t0
    s1 = 1.0 - t1
    s2 = 1.0 - t2
    r000 = grid[0, k]
    r001 = grid[0, k + 1]
    r010 = grid[0, k + sy]
    r011 = grid[0, k + sy + 1]
    r100 = grid[0, k + sx]
    r101 = grid[0, k + sx + 1]
    r110 = grid[0, k + sx + sy]
    r111 = grid[0, k + sx + sy + 1]
    # the point's own splat: density sum_c w_c^2 = prod over axes of (s^2 + t^2), gradient from it
    q0 = s0 * s0 + t0 * t0
    q1 = s1 * s1 + t1 * t1
    q2 = s2 * s2 + t2 * t2
    # bilinear blends along z, then y, then x, and their derivatives
    a00 = s2 * r000 + t2 * r001
    a01 = s2 * r010 + t2 * r011
    a10 = s2 * r100 + t2 * r101
    a11 = s2 * r110 + t2 * r111
    z00 = r001 - r000
    z01 = r011 - r010
    z10 = r101 - r100
    z11 = r111 - r110
    b0 = s1 * a00 + t1 * a01
    b1 = s1 * a10 + t1 * a11
    rho = s0 * b0 + t0 * b1 - q0 * q1 * q2
    g0 = (b1 - b0 - (2.0 * t0 - 1.0) * q1 * q2) * inv_h
    g1 = (s0 * (a01 - a00) + t0 * (a11 - a10) - q0 * (2.0 * t1 - 1.0) * q2) * inv_h
    g2 = (s0 * (s1 * z00 + t1 * z01) + t0 * (s1 * z10 + t1 * z11) - q0 * q1 * (2.0 * t2 - 1.0)) * inv_h
    return rho, g0, g1, g2, k, s0, s1, s2, t0, t1, t2, sx, sy


@njit(**JIT)
def _volume_range(lo, hi, x, v, rest_density, origin, inv_h, box, grid, dt, volume, friction):
    """The grid's response on the points of guides ``lo .. hi - 1`` (reads the grid, writes their velocities)."""
    for b in range(lo, hi):
        for i in range(1, x.shape[1]):
            rho, g0, g1, g2, k, s0, s1, s2, t0, t1, t2, sx, sy = _sample(x[b, i, 0], x[b, i, 1], x[b, i, 2],
                                                                         origin, inv_h, box, grid)
            if friction > 0.0:  # PIC: towards the grid's velocity (mass-weighted mean of the stencil)
                w000 = s0 * s1 * s2
                w001 = s0 * s1 * t2
                w010 = s0 * t1 * s2
                w011 = s0 * t1 * t2
                w100 = t0 * s1 * s2
                w101 = t0 * s1 * t2
                w110 = t0 * t1 * s2
                w111 = t0 * t1 * t2
                mass = 0.0
                for c in range(4):
                    m = (w000 * grid[c, k] + w001 * grid[c, k + 1] + w010 * grid[c, k + sy]
                         + w011 * grid[c, k + sy + 1] + w100 * grid[c, k + sx] + w101 * grid[c, k + sx + 1]
                         + w110 * grid[c, k + sx + sy] + w111 * grid[c, k + sx + sy + 1])
                    if c == 0:
                        mass = m
                    elif mass > 0.0:
                        v[b, i, c - 1] += friction * (m / mass - v[b, i, c - 1])
            r0 = rest_density[b, i]
            if rho > r0 and rho > 0.0:  # compressed: down the density gradient, in proportion to the excess
                f = dt * volume * (1.0 - r0 / rho) / max(rho, DENSITY_FLOOR)
                v[b, i, 0] -= f * g0
                v[b, i, 1] -= f * g1
                v[b, i, 2] -= f * g2


@njit(**JIT)
def density(x, origin, inv_h, box, grid, out):
    """(B, P) density of the other points at every point of ``x`` (the rest density of the volume term)."""
    splat(x, x, origin, inv_h, box, grid, False)
    for b in range(x.shape[0]):
        for i in range(x.shape[1]):
            out[b, i] = _sample(x[b, i, 0], x[b, i, 1], x[b, i, 2], origin, inv_h, box, grid)[0]


@njit(**PARALLEL)
def step_frame_parallel(x, v, pack, wind, table, dt, bend_stiffness, ftl_damping, decay, center, radii, collide,
                        collide_iterations, out, shift, volume, friction, rest_density, origin, inv_h, box, grid,
                        sdf_grid, sdf_origin, sdf_spacing, sdf_collide, margin, sample_spacing, sdf_bound, threads):
    """Advance every guide by one frame (``table.shape[0]`` substeps) in place; write the frame to ``out``.

    Parameters
    ----------
    x, v : (B, P, 3) float64
        Positions and velocities (m, m/s), updated in place.
    pack : (chunks, P, PACK_ROWS + 2 J, CHUNK_GUIDES) float64
        The per-guide constants, :func:`pack_guides` of: the rest guides (B, P, 3; the root, point 0,
        stays there); the wind amplitude of each point (B, P; arc-length ramp x spatial variation, 0 at
        the root); the per-substep pull towards the rest position (B, P, in [0, 1], 0 at the root); the
        rest segment lengths (B, P - 1, > 0, m); the rest distances between points i and i + 2 (B, P - 2,
        m); the gust terms of each point (B, P, 2 J: (A_j cos theta_j, A_j sin theta_j) for J gust
        components).
    wind : (3,) float64
        Wind acceleration (m/s^2).
    table : (S, 1 + 2 J) float64
        Per substep: onset factor, then (sin(2 pi f_j t), cos(2 pi f_j t)) for each gust component.
    dt : float
        Substep (s).
    bend_stiffness : float
        Fraction in [0, 1] of the error of each (i, i + 2) distance removed per substep.
    ftl_damping : float
        Velocity correction of dynamic follow-the-leader, in [0, 1].
    decay : float
        Velocity factor per substep, exp(-damping dt).
    center, radii : (3,) float64
        Collision ellipsoid (head radii + margin).
    collide : bool
    collide_iterations : int
        Project / re-extend iterations that slide a colliding point onto the head at its segment length.
    out : (B, P, 3) float32
        The frame, written in place.
    shift : (B,) float64
        Sum over each guide's points of their distance from rest (m), written in place
        (:func:`fhm.animate.deformation` divides it by P x the guide length).
    volume, friction : float
        Strengths of the volume term's density push (m^2/s^2) and velocity smoothing (fraction per
        substep); both 0: no grid, every guide on its own, all substeps in one pass.
    rest_density : (B, P) float64
        Density of the other points at each rest point (:func:`density`).
    origin : (3,) float64
        Origin of the grid's lattice; ``inv_h`` is 1 / its cell size (1/m).
    box : (6,) int64
        Scratch for :func:`grid_box`.
    grid : (4, C) float64
        Scratch cells (mass, momentum), C at least the cells of any box the guides can reach.
    sdf_grid, sdf_origin, sdf_spacing : (NI, NJ, NK) float32, (3,) float64, float
        A mesh head's signed distance field (:func:`fhm.generate.signed_distance_field`; any small
        grid when ``sdf_collide`` is False).
    sdf_collide : bool
        Collide with the mesh through the field (model steps 4b', 4c'; ``collide`` is then False).
    margin : float
        Collision margin (m): the mesh's collision surface is the field's level ``margin``.
    sample_spacing : float
        Largest spacing (m) of a segment's interior samples (:func:`segment_samples`).
    sdf_bound : (B, P, 2) float64
        State of the mesh collision, updated in place: lower bounds of the field at each point (``[..., 0]``)
        and at the interior samples of the segment that ends there (``[..., 1]``) (-inf: unknown); they only
        save look-ups, the result does not depend on them.
    threads : int
        Slabs of the volume grid's splat (one per thread; the result does not depend on it).
    """
    inv_radii = 1.0 / radii
    n = x.shape[0]
    chunks = pack.shape[0]
    sdf_flat = sdf_grid.reshape(sdf_grid.size)
    sdf_shape = sdf_grid.shape
    # with the volume term the guides are coupled: first the grid over all of them (once per frame), then
    # each chunk's response to it (a velocity change over the frame's time) and its own substeps
    coupled = (volume != 0.0 or friction != 0.0) and grid_box(x, origin, inv_h, box) <= grid.shape[1]
    # (always within the grid when coupled: points stay within reach of their roots)
    if coupled:  # the splat in slabs along x, one per thread (each cell adds its points in their order)
        parts = max(1, min(threads, box[3]))
        for t in prange(parts):
            splat_slab(x, v, origin, inv_h, box, grid, friction > 0.0, t * box[3] // parts, (t + 1) * box[3] // parts)
    frame_dt = dt * table.shape[0]
    for c in prange(chunks):
        if coupled:
            lo = c * CHUNK_GUIDES
            _volume_range(lo, min(lo + CHUNK_GUIDES, n), x, v, rest_density, origin, inv_h, box, grid, frame_dt,
                          volume, friction)
        _step_chunk(c, x, v, pack, wind, table, dt, bend_stiffness, ftl_damping, decay, center, radii, inv_radii,
                    collide, collide_iterations, out, shift, sdf_flat, sdf_shape, sdf_origin, sdf_spacing, sdf_collide,
                    margin, sample_spacing, sdf_bound)


def step_frame(*args) -> None:
    """:func:`step_frame_parallel` with its chunks handed out dynamically (one at a time).

    Dynamic scheduling keeps both cores busy when the guides' work is uneven (collisions) or another
    process holds a core; the result does not depend on it.
    """
    with parallel_chunksize(1):
        step_frame_parallel(*args, get_num_threads())
