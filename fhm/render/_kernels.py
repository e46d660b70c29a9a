"""Numba kernels of the renderer (PAPER.md §3): projection, shading, binning, rasterization.

Pipeline stages (each a module-level function on contiguous arrays):

1. :func:`project_points` - world points -> pixel x, y, camera depth and pixel width, and
   whether the ellipsoid head hides each point;
2. :func:`shade_segments` - the paper's thin-cylinder shading per segment: the specular term
   ``D = cos^n(alpha)`` with ``cos(alpha) = sqrt(1 - (t.h)^2)`` (the normal is the half vector
   projected onto the plane perpendicular to the tangent ``t``). The colour of a segment is
   ``base + D * highlight`` (constant ambient plus specular), so the rasterizer composites the
   scalar D and forms colours once per pixel;
3. :func:`bin_segments` - segments -> screen tiles (counting pass, prefix sum, fill pass);
4. :func:`raster_tiles` - one ``prange`` iteration per tile, each writing only its own pixels
   (no shared framebuffer): the tile's segments sorted near to far and composited front to
   back, each depositing its analytic area coverage per pixel (width x length of the centre
   line inside the pixel, sub-pixel widths), or, aliased, 1-pixel z-buffered lines;
5. :func:`head_ellipsoid` - the opaque ellipsoid head by per-sample ray casting.

A hair is a run of points (``offsets``); its segments are the pairs of consecutive points, and a
segment is named by the index ``a`` of its first point (points a and a + 1).

Coverage of a segment of pixel width ``w <= 1`` in a pixel is ``w x`` the length of its centre
line inside that pixel, so the coverage a segment deposits sums to exactly ``length x width``
(before the per-pixel clamp at 1). Wider segments are split into ``ceil(w)`` parallel strips.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba.core import types
from numba.cpython.unsafe.numbers import leading_zeros, trailing_zeros
from numba.extending import overload

from .._numba import FAST, JIT, PARALLEL

INLINE = {**JIT, "inline": "always"}
"""Small helpers inlined into the kernels that call them (no per-fragment call overhead)."""


def threads() -> int:
    """Threads the parallel kernels run on (``NUMBA_NUM_THREADS`` limits them)."""
    return numba.get_num_threads()


TILE_SHIFT = 6
TILE = 1 << TILE_SHIFT
"""Side of the exact compositor's square screen tiles (pixels); a power of two, so that tile indices are
shifts, and at most 64, the bits of the opacity masks' words. 64 rather than 32: a segment crosses fewer
tile edges (1.30M tile-list entries for the paper frame's 1.45M segments against 1.60M), so the fill
pass writes a fifth fewer records and each tile's setup is paid a quarter as often (one thread's paper
frame 162-170 ms against 178-185, fresh processes alternated). The binning functions below take the
shift as an argument: the binned compositor (:mod:`fhm.render.binned`) keeps tiles of its own."""
NEAR = 1e-4
FAR = float(np.finfo(np.float32).max)
"""Depths at or beyond this do not fit the projected points' float32: such a point (a corrupt
file's coordinates of 1e38 framed by the automatic camera) is not drawn, as one behind the camera."""
PROJ_FIELDS = 4
"""Columns of the projected points: x, y (pixels, y down), z (camera depth), w (pixel diameter)."""

TILE_DEPTH_BUCKETS = 4096


@numba.njit(**PARALLEL)
def shade_segments(points, seg_a, eye, light, gloss, out):
    """Specular term ``D = cos^gloss(alpha)`` of segments ``points[a] -> points[a + 1]``, a in ``seg_a``.

    ``light`` is the unit direction towards the light; the view vector runs from the segment's
    midpoint to ``eye``; h is their normalised sum. A segment's colour is
    ``ambient * hair_rgb + specular * D * highlight_rgb``. A degenerate (zero-length) segment
    gets D = 0 (ambient only).
    """
    for s in numba.prange(seg_a.shape[0]):
        a = seg_a[s]
        tx = points[a + 1, 0] - points[a, 0]
        ty = points[a + 1, 1] - points[a, 1]
        tz = points[a + 1, 2] - points[a, 2]
        tl = math.sqrt(tx * tx + ty * ty + tz * tz)
        d = 0.0
        if tl > 0.0:
            mx = 0.5 * (points[a + 1, 0] + points[a, 0])
            my = 0.5 * (points[a + 1, 1] + points[a, 1])
            mz = 0.5 * (points[a + 1, 2] + points[a, 2])
            vx, vy, vz = eye[0] - mx, eye[1] - my, eye[2] - mz
            vl = math.sqrt(vx * vx + vy * vy + vz * vz)
            hx, hy, hz = vx / vl + light[0], vy / vl + light[1], vz / vl + light[2]
            hl = math.sqrt(hx * hx + hy * hy + hz * hz)
            if hl > 0.0:
                th = (tx * hx + ty * hy + tz * hz) / (tl * hl)
                c2 = 1.0 - th * th
                d = max(c2, 0.0) ** (0.5 * gloss)
        out[s] = d


@numba.njit(**INLINE)
def _behind_ellipsoid(dx, dy, dz, o, inv_r, c):
    """True when the sight line from the eye to a point meets the ellipsoid before the point.

    (dx, dy, dz) is the point minus the eye; ``o`` the eye in the ellipsoid's unit-sphere frame,
    ``inv_r`` the inverse radii and ``c = |o|^2 - 1``. The line o + t q (q the offset in that
    frame, the point at t = 1) first meets the unit sphere at t a = -b - sqrt(b^2 - a c).
    """
    qx, qy, qz = dx * inv_r[0], dy * inv_r[1], dz * inv_r[2]
    a = qx * qx + qy * qy + qz * qz
    b = o[0] * qx + o[1] * qy + o[2] * qz
    disc = b * b - a * c
    if disc < 0.0:
        return False
    ta = -b - math.sqrt(disc)
    return 0.0 < ta < a


def occluder_frame(camera_basis, center, radii):
    """(near_head, o, inv_r, c) of an ellipsoid head for :func:`project_points` (see :func:`_behind_ellipsoid`).

    ``near_head`` is the nearest camera depth the head can have: nothing nearer can be hidden.
    """
    center = np.asarray(center, np.float64)
    radii = np.asarray(radii, np.float64)
    eye = np.asarray(camera_basis[0], np.float64)
    near_head = float(np.dot(center - eye, camera_basis[3]) - radii.max())
    o = (eye - center) / radii
    return near_head, o, 1.0 / radii, float(o @ o - 1.0)


@numba.njit(**INLINE)
def _view(points, p, basis):
    """Point p seen by the camera ``basis`` (eye, right, up, forward rows): its offset from the eye
    (dx, dy, dz) and its camera coordinates (x right, y up, z depth)."""
    dx = points[p, 0] - basis[0, 0]
    dy = points[p, 1] - basis[0, 1]
    dz = points[p, 2] - basis[0, 2]
    x = dx * basis[1, 0] + dy * basis[1, 1] + dz * basis[1, 2]
    y = dx * basis[2, 0] + dy * basis[2, 1] + dz * basis[2, 2]
    z = dx * basis[3, 0] + dy * basis[3, 1] + dz * basis[3, 2]
    return dx, dy, dz, x, y, z


@numba.njit(**INLINE)
def _project_point(points, widths, p, basis, focal, cx, cy, occluder, near_head, o, inv_r, c, out, hidden):
    """Project point p into ``out[p]`` (x, y, z, w) and set ``hidden[p]`` (see :func:`project_points`)."""
    dx, dy, dz, x, y, z = _view(points, p, basis)
    out[p, 2] = z
    if NEAR < z < FAR:
        scale = focal / z
        out[p, 0] = cx + x * scale
        out[p, 1] = cy - y * scale
        out[p, 3] = widths[p] * scale
    else:
        out[p, 0] = np.nan
        out[p, 1] = np.nan
        out[p, 3] = 0.0
    hidden[p] = 1 if occluder and z > near_head and _behind_ellipsoid(dx, dy, dz, o, inv_r, c) else 0


@numba.njit(**PARALLEL)
def project_points(points, widths, basis, focal, cx, cy, occluder, near_head, o, inv_r, c, out, hidden):
    """Project every point into ``out`` (P, 4) float32 and flag the ones the head hides.

    Columns: pixel x, y (y down), camera depth z, pixel diameter w (the world width,
    perspective-scaled). A point behind the camera (or at a depth of :data:`FAR` or more) gets NaN
    pixels and w = 0: its segments are never drawn. With ``occluder``, ``hidden[p] = 1`` when the ellipsoid (``near_head``, ``o``,
    ``inv_r``, ``c`` from :func:`occluder_frame`) hides point p; binning drops a segment whose two
    points are hidden: the head is convex, so its front surface depth is a convex function over
    its silhouette and a segment whose ends lie behind it lies behind it everywhere.
    """
    for p in numba.prange(points.shape[0]):
        _project_point(points, widths, p, basis, focal, cx, cy, occluder, near_head, o, inv_r, c, out, hidden)


@numba.njit(**PARALLEL)
def split_tips(points, widths, offsets, pieces, out_points, out_widths):
    """Hair i's points ``offsets[i]:offsets[i + 1]`` into ``out_points`` from ``offsets[i] + i (pieces - 1)``
    with ``pieces - 1`` points inserted between its last two, a and b: ``a + (b - a) j / pieces``,
    j = 1 .. pieces - 1 (widths alike), so that its last segment becomes ``pieces`` equal ones."""
    n = offsets.shape[0] - 1
    extra = pieces - 1
    for i in numba.prange(n):
        src, end = offsets[i], offsets[i + 1]
        dst = src + i * extra
        for q in range(src, end - 1):
            for c in range(3):
                out_points[dst, c] = points[q, c]
            out_widths[dst] = widths[q]
            dst += 1
        a = end - 2
        for j in range(1, pieces):
            f = np.float32(j) / np.float32(pieces)
            for c in range(3):
                out_points[dst, c] = points[a, c] + (points[a + 1, c] - points[a, c]) * f
            out_widths[dst] = widths[a] + (widths[a + 1] - widths[a]) * f
            dst += 1
        for c in range(3):
            out_points[dst, c] = points[end - 1, c]
        out_widths[dst] = widths[end - 1]


@numba.njit(**JIT)
def _guide_of(bundle_id, is_guide):
    """Hair index of each bundle's guide (-1 where the bundle has none)."""
    top = -1
    for i in range(bundle_id.shape[0]):
        top = max(top, bundle_id[i])
    guide_of = np.full(top + 1, -1, np.int64)
    for i in range(bundle_id.shape[0]):
        if is_guide[i] and bundle_id[i] >= 0:
            guide_of[bundle_id[i]] = i
    return guide_of


@numba.njit(**JIT)
def _guide_rows(counts, bundle_id, is_guide):
    """Each hair's source (its guide, or itself) and the first shading row of each hair that shades
    itself (-1 for the others), and how many rows there are (see :func:`guide_colors`)."""
    n = counts.shape[0]
    guide_of = _guide_of(bundle_id, is_guide)
    row = np.full(n, -1, np.int64)
    source = np.empty(n, np.int64)
    rows = 0
    for i in range(n):
        g = guide_of[bundle_id[i]] if bundle_id[i] >= 0 else -1
        source[i] = g if g >= 0 and counts[g] == counts[i] else i
        if source[i] == i:
            row[i] = rows
            rows += counts[i] - 1
    return source, row, rows


@numba.njit(**PARALLEL)
def guide_colors(counts, offsets, bundle_id, is_guide):
    """The segments to shade and each segment's shading row (see :func:`guide_source`): the rows
    hair by hair, then every point's in parallel over the hairs.

    Returns (shaded (C,), index (P,)): ``shaded`` the first points of the segments that shade
    themselves (guides and hairs without a guide); ``index[a]`` the row among them whose shading
    the segment starting at point a takes (0 at each hair's last point).
    """
    n = counts.shape[0]
    source, row, rows = _guide_rows(counts, bundle_id, is_guide)
    shaded = np.empty(rows, np.int64)
    index = np.empty(offsets[n], np.int32)
    for i in numba.prange(n):
        r = row[source[i]]
        for k in range(counts[i] - 1):
            index[offsets[i] + k] = r + k
        if counts[i] > 0:
            index[offsets[i + 1] - 1] = 0
        if source[i] == i:
            for k in range(counts[i] - 1):
                shaded[r + k] = offsets[i] + k
    return shaded, index


@numba.njit(**PARALLEL)
def own_colors(counts, offsets):
    """The segments to shade and each segment's shading row when every hair shades itself (the
    counterpart of :func:`guide_colors` for models that shade every hair).

    Returns (shaded (S,), index (P,)): ``shaded`` the first points of all segments (every point but
    each hair's last, S = P - hairs); ``index[a]`` the row of the segment starting at point a,
    which is a - i on hair i (at a hair's last point the next hair's first row, at the very last
    point row S - 1: never drawn).
    """
    n = counts.shape[0]
    total = offsets[n]
    rows = total - n
    shaded = np.empty(rows, np.int64)
    index = np.empty(total, np.int32)
    last = max(rows - 1, 0)
    for i in numba.prange(n):
        for a in range(offsets[i], offsets[i + 1]):
            index[a] = min(a - i, last)
        for a in range(offsets[i], offsets[i + 1] - 1):
            shaded[a - i] = a
    return shaded, index


@numba.njit(**JIT)
def guide_source(counts, offsets, bundle_id, is_guide):
    """(S,) int64: the segment whose shading each segment takes (its bundle guide's, same index).

    Hairs of a bundle whose guide is present (``is_guide``, same ``bundle_id`` >= 0) with the same
    point count take the guide's segment of the same index; all other hairs shade themselves.
    """
    n = counts.shape[0]
    guide_of = _guide_of(bundle_id, is_guide)
    src = np.empty(offsets[n] - n, np.int64)
    for i in range(n):
        first = offsets[i] - i  # index of hair i's first segment
        g = guide_of[bundle_id[i]] if bundle_id[i] >= 0 else -1
        base = offsets[g] - g if g >= 0 and counts[g] == counts[i] else first
        for k in range(counts[i] - 1):
            src[first + k] = base + k
    return src


@numba.njit(**INLINE)
def tiles_across(n, shift):
    """How many tiles of ``1 << shift`` pixels cover ``n`` pixels."""
    return (n + (1 << shift) - 1) >> shift


@numba.njit(**INLINE)
def _seg_tiles(proj, a, width, height, ntx, nty, shift):
    """Tiles (tx0, ty0, tx1, ty1) touched by segment a's centre line (grown by half its width
    when it is split into strips); tx0 > tx1 when it is off screen or behind the camera (NaN)."""
    b = a + type(a)(1)
    x0, y0, x1, y1 = proj[a, 0], proj[a, 1], proj[b, 0], proj[b, 1]
    w = 0.5 * (proj[a, 3] + proj[b, 3])
    r = 0.5 * w + 1e-3 if w > 1.0 else 1e-3  # a thin strip covers only pixels its centre line crosses
    bx0, by0, bx1, by1 = min(x0, x1) - r, min(y0, y1) - r, max(x0, x1) + r, max(y0, y1) + r
    if not (bx1 >= 0.0 and by1 >= 0.0 and bx0 < width and by0 < height):
        return 1, 0, 0, 0
    return (max(int(bx0), 0) >> shift, max(int(by0), 0) >> shift,
            min(int(bx1) >> shift, ntx - 1), min(int(by1) >> shift, nty - 1))


@numba.njit(**INLINE)
def _count_segment(proj, hidden, a, width, height, ntx, nty, shift, ranges, counts, c, run_tile, run):
    """Bin segment a: its packed tile range into ``ranges[a]`` (-1: not drawn), +1 per tile in ``counts[c]``.

    A segment in one tile only adds to the current run ``(run_tile, run)`` (the consecutive segments in
    one same tile, counted in a register) and flushes it into ``counts`` when its tile differs: adding 1
    in memory for every segment made each count wait on the store before it (consecutive segments of a
    hair mostly share their tile), 6 of the paper frame's 15 ms of counting at one thread. Returns the run.
    """
    # unsigned indices here and in the fill (_entry, _record, _fill_lists): a signed one costs numba's
    # negative-index wraparound at every access; one thread's paper frame, alternated: counting
    # 10.4 against 12.1 ms, the fill 8.0 against 9.8, tile lists bit-identical
    a = np.uint64(a)
    if hidden[a] and hidden[a + np.uint64(1)]:
        ranges[a] = -1
        return run_tile, run
    tx0, ty0, tx1, ty1 = _seg_tiles(proj, a, width, height, ntx, nty, shift)
    if tx0 > tx1:
        ranges[a] = -1
        return run_tile, run
    ranges[a] = tx0 | (ty0 << 16) | (tx1 << 32) | (ty1 << 48)
    if tx0 == tx1 and ty0 == ty1:
        t = ty0 * ntx + tx0
        if t == run_tile:
            return run_tile, run + 1
        if run > 0:
            counts[c, np.uint64(run_tile)] += run
        return t, 1
    for ty in range(ty0, ty1 + 1):
        for tx in range(tx0, tx1 + 1):
            counts[c, np.uint64(ty * ntx + tx)] += 1
    return run_tile, run


@numba.njit(**PARALLEL)
def bin_count(proj, hidden, offsets, hair_bounds, width, height, ranges, shift):
    """First pass of binning: (chunks, T) how many segments of each chunk of hairs touch each tile
    (tiles of ``1 << shift`` pixels: :data:`TILE_SHIFT` for the exact compositor).

    Chunk c is hairs ``hair_bounds[c]:hair_bounds[c + 1]``. ``ranges[a]`` (P,) int64 receives the
    tile range of segment a packed into 16-bit fields (tx0, ty0, tx1, ty1), or -1 when it is not
    drawn (off screen, behind the camera, hidden by the head, or a hair's last point).
    """
    ntx, nty = tiles_across(width, shift), tiles_across(height, shift)
    chunks = hair_bounds.shape[0] - 1
    counts = np.zeros((chunks, ntx * nty), np.int64)
    for c in numba.prange(chunks):
        run_tile, run = 0, 0
        for h in range(hair_bounds[c], hair_bounds[c + 1]):
            lo, hi = offsets[h], offsets[h + 1]
            for a in range(lo, hi - 1):
                run_tile, run = _count_segment(proj, hidden, a, width, height, ntx, nty, shift, ranges, counts, c,
                                               run_tile, run)
            if hi > lo:
                ranges[hi - 1] = -1
        if run > 0:
            counts[c, run_tile] += run
    return counts


@numba.njit(**JIT)
def _fill_starts(counts):
    """Where each tile's list starts, ``(T + 1,)``, and where chunk c's part of tile t's list starts,
    ``(chunks, T)``: chunk after chunk within a tile, so that a tile's list is in segment order."""
    chunks, nt = counts.shape
    start = np.zeros(nt + 1, np.int64)
    fill = np.empty((chunks, nt), np.int64)
    total = 0
    for t in range(nt):
        start[t] = total
        for c in range(chunks):
            fill[c, t] = total
            total += counts[c, t]
    start[nt] = total
    return start, fill


@numba.njit(**INLINE)
def _record(dst, e, proj, a):
    """``dst[e, :7]`` = segment a's x0, y0, x1, y1, z0, z1 and the mean of its two ends' widths."""
    b = a + type(a)(1)
    dst[e, 0] = proj[a, 0]
    dst[e, 1] = proj[a, 1]
    dst[e, 2] = proj[b, 0]
    dst[e, 3] = proj[b, 1]
    dst[e, 4] = proj[a, 2]
    dst[e, 5] = proj[b, 2]
    dst[e, 6] = np.float32(0.5) * (proj[a, 3] + proj[b, 3])


@numba.njit(**INLINE)
def _entry(out, records, e, proj, color_index, a, as_records):
    """Entry e of the tile lists: segment a's index, or its record and colour row."""
    e, a = np.uint64(e), np.uint64(a)
    if as_records:
        _record(records, e, proj, a)
        out[e] = color_index[a]
    else:
        out[e] = a


@numba.njit(**PARALLEL)
def _fill_lists(ranges, point_bounds, ntx, counts, out, proj, color_index, records):
    """The fill pass of :func:`bin_fill` and :func:`bin_records`: entry e of a tile's list gets the
    segment's index in ``out[e]``, or, when ``records`` has rows, its record in ``records[e]`` and its
    colour row in ``out[e]``."""
    start, fill = _fill_starts(counts)
    as_records = records.shape[0] > 0
    for c in numba.prange(counts.shape[0]):
        run_tile, run_e = -1, 0  # the tile of the last one-tile segment and its next slot, in registers
        for a in range(point_bounds[c], point_bounds[c + 1]):
            r = ranges[np.uint64(a)]
            if r < 0:
                continue
            tx0, ty0, tx1, ty1 = r & 0xFFFF, (r >> 16) & 0xFFFF, (r >> 32) & 0xFFFF, (r >> 48) & 0xFFFF
            if tx0 == tx1 and ty0 == ty1:  # as bin_count's runs: no store and reload of the slot each time
                t = ty0 * ntx + tx0
                if t != run_tile:
                    if run_tile >= 0:
                        fill[c, np.uint64(run_tile)] = run_e
                    run_tile, run_e = t, fill[c, np.uint64(t)]
                _entry(out, records, run_e, proj, color_index, a, as_records)
                run_e += 1
                continue
            if run_tile >= 0:
                fill[c, np.uint64(run_tile)] = run_e
                run_tile = -1
            for ty in range(ty0, ty1 + 1):
                for tx in range(tx0, tx1 + 1):
                    t = np.uint64(ty * ntx + tx)
                    e = fill[c, t]
                    fill[c, t] = e + 1
                    _entry(out, records, e, proj, color_index, a, as_records)
        if run_tile >= 0:
            fill[c, run_tile] = run_e
    return start


def bin_fill(ranges, point_bounds, ntx, counts, out):
    """Second pass: segments per tile into ``out`` (sum(counts) int32); returns tile_start (T + 1,).

    ``out[tile_start[t]:tile_start[t + 1]]`` are the segments (first point indices) touching
    tile t, in increasing order: chunk c (points ``point_bounds[c]:point_bounds[c + 1]``) fills
    its own slots.
    """
    return _fill_lists(ranges, point_bounds, ntx, counts, out, np.zeros((0, PROJ_FIELDS), np.float32),
                       np.zeros(0, np.int32), np.zeros((0, RECORD_FIELDS), np.float32))


RECORD_FIELDS = 7
"""Floats of a segment's record in a tile list (:func:`bin_records`): x0, y0, x1, y1, z0, z1, w."""


def bin_records(ranges, point_bounds, ntx, counts, proj, color_index, records, rows):
    """:func:`bin_fill` writing each segment's record instead of its index: the tile lists are
    ``records`` (sum(counts), :data:`RECORD_FIELDS`) float32 (x0, y0, x1, y1, z0, z1 and the mean
    of the two ends' widths, from ``proj``) and ``rows`` (sum(counts),) int32 (``color_index`` of
    the segment); returns tile_start (T + 1,). The projected points are read in order here, once,
    instead of at random by every tile that walks the lists (a cache miss per segment and tile)."""
    if len(records) == 0:  # nothing to draw: no records, which the fill would take for "indices"
        return _fill_starts(counts)[0]
    return _fill_lists(ranges, point_bounds, ntx, counts, rows, proj, color_index, records)


def hair_chunks(offsets, chunks: int) -> np.ndarray:
    """(chunks + 1,) hair indices splitting hairs ``offsets`` into runs of about equal point counts."""
    offsets = np.asarray(offsets, np.int64)
    bounds = np.searchsorted(offsets, np.linspace(0, offsets[-1], chunks + 1).astype(np.int64))
    bounds = np.maximum.accumulate(np.clip(bounds, 0, len(offsets) - 1))
    bounds[0], bounds[-1] = 0, len(offsets) - 1
    return bounds


def fill_bins(ranges, offsets, hair_bounds, width, counts, out=None, shift=TILE_SHIFT):
    """Second half of binning: (tile_start (T + 1,), tile_segs), see :func:`bin_fill`.

    ``out`` may be a reusable int32 buffer (grown when too small).
    """
    total = int(counts.sum())
    if out is None or out.size < total:
        out = np.empty(total, np.int32)
    tile_segs = out[:total]
    return (bin_fill(ranges, np.asarray(offsets, np.int64)[hair_bounds], tiles_across(width, shift), counts,
                     tile_segs), tile_segs)


def bin_segments(proj, hidden, offsets, width, height, chunks, ranges=None, out=None, shift=TILE_SHIFT):
    """Screen tiles (of ``1 << shift`` pixels) of the segments of hairs ``offsets``: (tile_start (T + 1,),
    tile_segs), see :func:`bin_fill`.

    ``ranges`` ((P,) int64) and ``out`` (int32) may be reusable buffers (grown when too small).
    """
    offsets = np.asarray(offsets, np.int64)
    hair_bounds = hair_chunks(offsets, chunks)
    if ranges is None or ranges.size < proj.shape[0]:
        ranges = np.empty(proj.shape[0], np.int64)
    counts = bin_count(proj, hidden, offsets, hair_bounds, width, height, ranges, shift)
    return fill_bins(ranges, offsets, hair_bounds, width, counts, out, shift)


def bin_segment_records(proj, hidden, offsets, width, height, chunks, color_index, ranges=None, records=None,
                        rows=None, shift=TILE_SHIFT):
    """Screen tiles (of ``1 << shift`` pixels) of the segments of hairs ``offsets`` as records: ``(tile_start (T + 1,), records,
    rows)``, see :func:`bin_records`. ``ranges`` ((P,) int64), ``records`` and ``rows`` may be
    reusable buffers (grown when too small; the returned records and rows are views of them)."""
    offsets = np.asarray(offsets, np.int64)
    hair_bounds = hair_chunks(offsets, chunks)
    if ranges is None or ranges.size < proj.shape[0]:
        ranges = np.empty(proj.shape[0], np.int64)
    counts = bin_count(proj, hidden, offsets, hair_bounds, width, height, ranges, shift)
    total = int(counts.sum())
    if records is None or records.shape[0] < total:
        records = np.empty((total, RECORD_FIELDS), np.float32)
    if rows is None or rows.shape[0] < total:
        rows = np.empty(total, np.int32)
    records, rows = records[:total], rows[:total]
    start = bin_records(ranges, offsets[hair_bounds], tiles_across(width, shift), counts, proj,
                        np.ascontiguousarray(color_index, np.int32), records, rows)
    return start, records, rows


OPAQUE = 1.0 / 2048.0
"""Transmittance below which a pixel counts as opaque: nothing behind it can change it by more
than 1/2048, under half a step of an 8-bit image. The exact compositor skips the segments whose
pixels are all opaque, walks the others only between the first and last lines of their box that
are not all opaque (:func:`_open_span`; a drawn segment's other fragments on opaque pixels are still
composited) and stops a tile when all its pixels are opaque; the binned one drops fragments behind a
pixel's opaque bin."""


@numba.njit(**INLINE)
def _scan(buf, px, stride, tw, th, rowmask, colmask):
    """Bit masks of the tile's opaque pixels (transmittance ``buf[px i]`` < OPAQUE), per row and per
    column; returns how many there are."""
    total = 0
    for j in range(tw):
        colmask[j] = 0
    for i in range(th):
        m = np.uint64(0)
        for j in range(tw):
            if buf[px * ((i + 1) * stride + j + 1)] < OPAQUE:
                m |= np.uint64(1) << np.uint64(j)
                colmask[j] |= np.uint64(1) << np.uint64(i)
                total += 1
        rowmask[i] = m
    return total


@numba.njit(**INLINE)
def _box(tw, th, ox, oy, x0, y0, x1, y1, w):
    """(bx0, by0, bx1, by1): the tile's pixels (tile-local, clamped) of the bounding box of the segment's
    centre line, grown by half its width when it is split into strips (wider than a pixel)."""
    r = 0.5 * w + 1e-3 if w > 1.0 else 1e-3
    return (max(int(min(x0, x1) - r) - ox, 0), max(int(min(y0, y1) - r) - oy, 0),
            min(int(max(x0, x1) + r) - ox, tw - 1), min(int(max(y0, y1) + r) - oy, th - 1))


@numba.njit(**INLINE)
def _hidden_by_masks(rowmask, colmask, tw, th, ox, oy, x0, y0, x1, y1, w):
    """True when every pixel of the bounding box of the segment's centre line (of its strips when
    it is wider than a pixel) is opaque, by the masks of :func:`_scan`: one word per column of the
    box when it is taller than wide, else one per row (:func:`_open_span` finds no open line)."""
    span = _open_span(rowmask, colmask, tw, th, ox, oy, x0, y0, x1, y1, w)
    return span[0] > span[1]


WHOLE_SPAN = (0, 1 << 30, 0, 1 << 30)
"""The span of :func:`_walk` that leaves every pixel of the tile in."""


@numba.njit(**INLINE)
def _open_span(rowmask, colmask, tw, th, ox, oy, x0, y0, x1, y1, w):
    """The span of :func:`_walk` for a segment of the exact compositor: ``(xlo, xhi, ylo, yhi)``, the
    tile-local columns (rows) of the bounding box that :func:`_hidden_by_masks` tests, along its long axis,
    from the first to the last that is not opaque throughout by the masks of :func:`_scan` (the other
    axis left whole); ``xlo > xhi`` when the whole box is opaque. The fragments that a walk within this span
    leaves out all fall on opaque pixels: beyond its ends, every pixel of the box is opaque."""
    bx0, by0, bx1, by1 = _box(tw, th, ox, oy, x0, y0, x1, y1, w)
    tall = bx1 - bx0 <= by1 - by0
    masks, a0, a1, b0, b1 = (colmask, bx0, bx1, by0, by1) if tall else (rowmask, by0, by1, bx0, bx1)
    m = ~np.uint64(0)  # the lines across the long axis that are opaque in every pixel of the box
    for a in range(a0, a1 + 1):
        m &= masks[a]
    want = ((np.uint64(2) << np.uint64(b1 - b0)) - np.uint64(1)) << np.uint64(b0)  # 2 << (n - 1): n may be 64
    rest = ~m & want
    if rest == 0:
        return 1, 0, 1, 0
    lo, hi = np.int64(trailing_zeros(rest)), np.int64(63) - np.int64(leading_zeros(rest))
    if tall:
        return 0, 1 << 30, lo, hi
    return lo, hi, 0, 1 << 30


# -- channels: one kernel source, three specialisations -----------------------------------------
# A table of values (V,) 1-D is the paper's scalar path (one channel, the specular D: colour =
# base + D x highlight); (V, C) 2-D is the general path of C channels per fragment (RGB); a tuple of
# C (V,) planes is the same table with C known when numba compiles (what the exact compositor is
# given, :func:`fhm.render.pipeline._raster`): each fragment's channels are then a tuple of C floats
# and every per-channel loop is written out, with the pixel's size (1 + C floats) a constant. numba
# compiles raster_tiles once per type of ``values``, and these helpers pick their body by that type,
# so the scalar path runs exactly the arithmetic it always did, with no per-fragment loop.
def _is_planes(values) -> bool:
    return isinstance(values, types.UniTuple) and isinstance(values.dtype, types.Array)


def _is_table(values) -> bool:
    return isinstance(values, types.Array) and values.ndim == 2 or _is_planes(values)


def _written_out(name: str, args: str, lines: list[str]):
    """A Python function ``name(args)`` of the statements ``lines`` (one per channel), for an overload
    to return: numba compiles each channel's statement as its own, with no loop and constant indices."""
    scope: dict = {"np": np}
    exec(f"def {name}({args}):\n" + "".join(f"    {s}\n" for s in lines), scope)
    return scope[name]


def _pixel_floats(values):
    """Floats per pixel of the tile buffer: the transmittance, then one per channel."""


@overload(_pixel_floats, inline="always")
def _ov_pixel_floats(values):
    if _is_planes(values):
        floats = values.count + 1
        return lambda values: floats
    if _is_table(values):
        return lambda values: values.shape[1] + 1
    return lambda values: 2


def _gather_channels(loc, pos, row, values):
    """``loc[pos, 7:]`` = the channels of table row ``row``."""


@overload(_gather_channels, inline="always")
def _ov_gather_channels(loc, pos, row, values):
    if _is_planes(values):
        return _written_out("planes", "loc, pos, row, values",
                            [f"loc[pos, {7 + k}] = values[{k}][row]" for k in range(values.count)])
    if _is_table(values):
        def table(loc, pos, row, values):
            for k in range(values.shape[1]):
                loc[pos, 7 + k] = values[row, k]
        return table

    def scalar(loc, pos, row, values):
        loc[pos, 7] = values[row]
    return scalar


def _fragment(loc, i, values):
    """The channels of the i-th gathered segment: a float (scalar path) or a (C,) view."""


@overload(_fragment, inline="always")
def _ov_fragment(loc, i, values):
    if _is_planes(values):  # a tuple of C floats
        terms = "".join(f"loc[i, {7 + k}], " for k in range(values.count))
        return _written_out("planes", "loc, i, values", [f"return ({terms})"])
    if _is_table(values):
        return lambda loc, i, values: loc[i, 7:7 + values.shape[1]]
    return lambda loc, i, values: loc[i, 7]


def _deposit(buf, j, wgt, val):
    """``buf[j + k] += wgt val[k]`` for every channel k."""


@overload(_deposit, inline="always")
def _ov_deposit(buf, j, wgt, val):
    if isinstance(val, types.BaseTuple):  # the channels of a fragment from planes
        one = "np.uint64" if isinstance(j, types.Integer) and not j.signed else ""
        return _written_out("planes", "buf, j, wgt, val",
                            [f"buf[j + {one}({k})] += wgt * val[{k}]" for k in range(len(val))])
    if isinstance(val, types.Array):
        unsigned = isinstance(j, types.Integer) and not j.signed

        def table(buf, j, wgt, val):
            for k in range(val.shape[0]):
                buf[j + (np.uint64(k) if unsigned else k)] += wgt * val[k]
        return table

    def scalar(buf, j, wgt, val):
        buf[j] += wgt * val
    return scalar


def _under(buf, j, c, val):
    """Composite a fragment of coverage ``c`` (float64, clamped to 1) under pixel ``buf[j:]`` of the exact
    compositor: ``T c val`` into the channels after the transmittance T, which becomes ``T (1 - c)``."""


@overload(_under, inline="always")
def _ov_under(buf, j, c, val):
    # all in float32, the buffer's type, with no conversion to float64 and back per fragment (one
    # thread's paper raster min 107 against 114 ms, median 115 against 122); T is flushed to 0 below
    # 1e-30, so it never becomes subnormal. ``j`` is unsigned: a signed index costs numba's
    # negative-index wraparound (a shift, a mask and a load of the length) at every access
    def under(buf, j, c, val):
        tr = buf[j]
        wgt = tr * np.float32(min(c, 1.0))
        _deposit(buf, j + np.uint64(1), wgt, val)
        rest = tr - wgt
        buf[j] = rest if rest >= np.float32(1e-30) else np.float32(0.0)
    return under


def _assign(buf, j, val):
    """``buf[j + k] = val[k]`` for every channel k."""


@overload(_assign, inline="always")
def _ov_assign(buf, j, val):
    if isinstance(val, types.BaseTuple):
        return _written_out("planes", "buf, j, val", [f"buf[j + {k}] = val[{k}]" for k in range(len(val))])
    if isinstance(val, types.Array):
        def table(buf, j, val):
            for k in range(val.shape[0]):
                buf[j + k] = val[k]
        return table

    def scalar(buf, j, val):
        buf[j] = val
    return scalar


def _compose(out, y, x, buf, j, tr, base_rgb, value_rgb, background):
    """Pixel (y, x) of ``out``: ``base_rgb (1 - T) + acc @ value_rgb + T background``, acc = buf[j:]."""


@overload(_compose, inline="always")
def _ov_compose(out, y, x, buf, j, tr, base_rgb, value_rgb, background):
    if _is_table(value_rgb):
        def table(out, y, x, buf, j, tr, base_rgb, value_rgb, background):
            for k in range(3):
                rgb = base_rgb[k] * (1.0 - tr)
                for c in range(value_rgb.shape[0]):
                    rgb += value_rgb[c, k] * buf[j + c]
                out[y, x, k] = rgb + tr * background[y, x, k]
        return table

    def scalar(out, y, x, buf, j, tr, base_rgb, value_rgb, background):
        acc = buf[j]
        for k in range(3):
            out[y, x, k] = base_rgb[k] * (1.0 - tr) + value_rgb[k] * acc + tr * background[y, x, k]
    return scalar


def _sink_parts(sink):
    """The parts of a tile's fragment sink, as ``(buf, px, bins, cut, front, scale, zm)``.

    The exact compositor's sink is ``(buf, px)``: a pixel is ``px`` floats of ``buf`` from
    ``px i``, the transmittance T left for what lies behind, then the ``px - 1`` accumulated
    channels (one scalar for the paper's shading, RGB for others); fragments arrive near to far
    and are composited front to back ("under"): a fragment of coverage c adds T c val[k] to
    channel k and leaves T (1 - c) (the padding ring has T = 0, so what falls there adds nothing).
    Its other parts are placeholders.

    The binned compositor's is ``(acc, px, bins, cut, front, scale, zm)``, fragments in any order:
    ``acc`` holds ``bins`` depth bins per pixel, each ``px`` floats from ``px (b npad + i)``
    (bin-major, npad the tile's padded pixel count ``cut.shape[0]``, so that a segment's
    fragments, which share a bin, fall on neighbouring floats; 30% faster on the paper frame than
    pixel-major): the product of (1 - coverage) of its fragments (its transmittance), the sum of
    their coverages, then the coverage-weighted sums of their channels (order-independent inside
    a bin). A segment's fragments all go into the bin of its mean depth zm, ``(zm - front[i])
    scale + 1`` clamped to the tile's bins. A fragment in a bin behind ``cut[i]`` (the bin at
    which the pixel became opaque, see :mod:`fhm.render.binned._kernels`) can no longer show and
    is dropped; the padding ring has cut -1, so it takes nothing. A bin that becomes opaque by
    itself becomes the pixel's cut at once (the front-to-back transmittance through it is below
    its own).
    """


@overload(_sink_parts, inline="always")
def _ov_sink_parts(sink):
    if len(sink) == 2:
        return lambda sink: (sink[0], sink[1], 0, sink[0], sink[0], 0.0, 0.0)
    return lambda sink: (sink[0], sink[1], sink[2], sink[3], sink[4], sink[5], sink[6])


@numba.njit(**INLINE)
def _walk(stride, tw, th, ox, oy, x0, y0, x1, y1, z0, z1, span):
    """Set up the column walk of the centre line p0 -> p1 through a tile (see :func:`_line_aa`).

    The line is clipped to the tile (Liang-Barsky, without branches: an axis-parallel line gets a
    huge inverse) and walked along its major axis u, in increasing u, with v the cross axis
    (both tile-local), over the tile-local columns ``span[0] .. span[1]`` (rows ``span[2] .. span[3]``)
    at most when u is x (y): see :func:`_open_span`. Returns (t0, t1, ua, ub, col, last, off, slope, inv, zoff, dz, ustep,
    vstep, length_per_u): the clipped parameter range (t0 >= t1: outside the tile), the walk's u
    range and columns, v(u) + 1024 = off + u slope (positive, so truncation is the floor),
    1 / slope, depth z(u) = zoff + u dz, the steps of u and v in the padded buffer, and the
    centre line's length per unit of u.
    """
    dx, dy = x1 - x0, y1 - y0
    idx = 1.0 / dx if dx != 0.0 else 1e30
    idy = 1.0 / dy if dy != 0.0 else 1e30
    xa, xb = (ox - x0) * idx, (ox + tw - x0) * idx
    ya, yb = (oy - y0) * idy, (oy + th - y0) * idy
    t0 = max(max(0.0, min(xa, xb)), min(ya, yb))
    t1 = min(min(1.0, max(xa, xb)), max(ya, yb))
    xm = abs(dx) >= abs(dy)
    pu = x0 - ox if xm else y0 - oy
    pv = y0 - oy if xm else x0 - ox
    du = dx if xm else dy
    dv = dy if xm else dx
    umax = tw if xm else th
    ustep = 1 if xm else stride
    vstep = stride if xm else 1
    inv_du = idx if xm else idy  # the clip's inverses serve the walk too: no more divisions
    inv_dv = idy if xm else idx
    ta = t1 if du < 0.0 else t0  # walk in increasing u
    tb = t0 if du < 0.0 else t1
    ua, ub = pu + ta * du, pu + tb * du
    slope = dv * inv_du
    dz = (z1 - z0) * inv_du
    off = pv + ta * dv - ua * slope + 1024.0
    zoff = z0 + ta * (z1 - z0) - ua * dz
    inv = du * inv_dv  # 1 / slope (only used where the line crosses a row, so slope != 0)
    col = max(int(ua), span[0] if xm else span[2])  # ua >= 0 up to rounding, so truncation is the floor
    last = min(int(ub), umax - 1, span[1] if xm else span[3])
    return (t0, t1, ua, ub, col, last, off, slope, inv, zoff, dz, ustep, vstep,
            math.sqrt(dx * dx + dy * dy) * abs(inv_du))


def _line_aa(sink, hd, hv, test_head, stride, tw, th, ox, oy, x0, y0, x1, y1, z0, z1, w, val, span):
    """Deposit one anti-aliased strip (centre line p0 -> p1, pixel width w <= 1) into a tile.

    ``sink`` is the tile's padded ((th + 2) x (tw + 2) pixels, row stride ``stride``) buffer
    (see :func:`_sink_parts`: the exact compositor's pixels of transmittance and channels, or the
    binned one's depth bins), ``val`` the fragment's channels; its one-pixel ring is opaque, so
    fragments that rounding puts just outside the tile do nothing. (ox, oy) is the tile origin in pixels. The centre line is
    clipped to the tile and walked along its major axis one pixel column (or row) at a time;
    within a column it lies in at most two pixels, and each gets coverage w x (length of the
    centre line inside it). With ``test_head``, fragments at or behind the head depth ``hd`` keep
    the part ``hv`` of the pixel the head leaves uncovered (0 behind a fully covered pixel, between
    0 and 1 at the head's anti-aliased silhouette). ``span`` bounds the walk (:func:`_walk`). Returns the
    coverage (w x the clipped length, whatever ``span`` leaves out).
    """


@overload(_line_aa, inline="always")
def _ov_line_aa(sink, hd, hv, test_head, stride, tw, th, ox, oy, x0, y0, x1, y1, z0, z1, w, val, span):
    # Both sinks' deposits are written out in the walk, on the sink's arrays taken out of its tuple
    # once per strip: passing them to an inlined helper at every fragment made numba count
    # references to them each time (an atomic increment and decrement per array per fragment, not
    # pruned around the helper's branches), about 19% of the exact compositor's paper frame and
    # 20% of the binned one's render at 10^6 hairs. ``exact`` is a constant of each specialisation.
    exact = len(sink) == 2

    def line_aa(sink, hd, hv, test_head, stride, tw, th, ox, oy, x0, y0, x1, y1, z0, z1, w, val, span):
        t0, t1, ua, ub, col, last, off, slope, inv, zoff, dz, ustep, vstep, per_u = _walk(
            stride, tw, th, ox, oy, x0, y0, x1, y1, z0, z1, span)
        if t0 >= t1:
            return 0.0
        buf, px, bins, cut, front, scale, zm = _sink_parts(sink)
        per_u *= w  # coverage per unit of u: w x (centre-line length per unit u)
        c0 = max(ua, float(col))
        r0 = int(off + c0 * slope) - 1024
        base = stride + 1
        if exact and not test_head:
            # the exact compositor away from the head: the walk below, one column a turn (its part in
            # row r0, then its part in the next row where the centre line crosses into it), with the
            # pixel index stepped instead of recomputed and no depth or head test; the same
            # fragments in the same order, so the same image bit for bit, in 4-5% less time (one
            # thread's paper raster, alternated in one process, 16 runs each: min 106.8 against
            # 112.1 ms, median 109.5 against 114.7)
            i = base + col * ustep + r0 * vstep
            while col <= last:
                c1 = min(ub, float(col + 1))
                r1 = int(off + c1 * slope) - 1024
                if r1 == r0:
                    if c1 > c0:
                        _under(buf, np.uint64(px * i), (c1 - c0) * per_u, val)
                else:
                    ce = min(max((float(max(r0, r1) + 1024) - off) * inv, c0), c1)
                    if ce > c0:
                        _under(buf, np.uint64(px * i), (ce - c0) * per_u, val)
                    i += (r1 - r0) * vstep
                    r0 = r1
                    if c1 > ce:
                        _under(buf, np.uint64(px * i), (c1 - ce) * per_u, val)
                c0 = c1
                i += ustep
                col += 1
            return per_u * (ub - ua)
        while col <= last:
            c1 = min(ub, float(col + 1))
            r1 = int(off + c1 * slope) - 1024
            # the part of the column in row r0: all of it, or up to where the centre line crosses
            # into the next row (u = ce); then the rest of the column is walked as a part of its own
            ce = c1 if r0 == r1 else min(max((float(max(r0, r1) + 1024) - off) * inv, c0), c1)
            if ce > c0:
                i = base + col * ustep + r0 * vstep
                # the depth at the middle of the whole column (max(ua, col) is where it begins)
                zc = zoff + 0.5 * (max(ua, float(col)) + c1) * dz
                vis = hv[i] if test_head and zc >= hd[i] else 1.0
                if vis > 0.0:
                    c = (ce - c0) * per_u * vis
                    if exact:  # under: T c val into the channels, T (1 - c) left
                        # no test of the pixel's opacity: as the segments arrive in depth order it
                        # turns from "take" to "skip" once per pixel at an unpredictable fragment, and
                        # the mispredicted branch cost more than the deposit it saves (9% of the paper
                        # frame's raster)
                        _under(buf, np.uint64(px * i), c, val)
                    else:  # into the bin of zm, unless it lies behind the pixel's cut
                        b = min(max(int(math.floor((zm - front[i]) * scale)) + 1, 0), bins - 1)
                        if b <= cut[i]:
                            j = (b * cut.shape[0] + i) * px
                            cc = min(c, 1.0)
                            tr = buf[j] * (1.0 - cc)
                            buf[j] = tr
                            buf[j + 1] += cc
                            _deposit(buf, j + 2, cc, val)
                            if tr < OPAQUE:
                                cut[i] = b
            c0 = ce
            if r0 != r1:
                r0 = r1  # the rest of this column, in the next row
            else:
                col += 1
        return per_u * (ub - ua)
    return line_aa


@numba.njit(**INLINE)
def _segment_aa(sink, hd, hv, test_head, stride, tw, th, ox, oy, x0, y0, x1, y1, z0, z1, w, val, span):
    """One anti-aliased segment of pixel width w into a tile (:func:`_line_aa`): one strip when
    w <= 1, else ``ceil(w)`` parallel strips of width w / ceil(w) across it, each walked within ``span``
    (:func:`_walk`; :data:`WHOLE_SPAN`: the whole tile). Returns the coverage."""
    if w <= 1.0:
        return _line_aa(sink, hd, hv, test_head, stride, tw, th, ox, oy, x0, y0, x1, y1, z0, z1, w, val, span)
    strips = int(math.ceil(w))
    dx, dy = x1 - x0, y1 - y0
    ln = math.sqrt(dx * dx + dy * dy)
    if ln == 0.0:
        return 0.0
    nx, ny = -dy / ln, dx / ln
    total = 0.0
    for k in range(strips):
        off = ((k + 0.5) / strips - 0.5) * w
        total += _line_aa(sink, hd, hv, test_head, stride, tw, th, ox, oy, x0 + nx * off, y0 + ny * off,
                          x1 + nx * off, y1 + ny * off, z0, z1, w / strips, val, span)
    return total


@numba.njit(**INLINE)
def _line_aliased(buf, px, zb, hd, hv, test_head, stride, tw, th, ox, oy, x0, y0, x1, y1, z0, z1, val):
    """Draw one aliased 1-pixel line into a tile, z-buffered (``zb``), opaque.

    The same pixels as :func:`_line_aa` (those the centre line crosses); a drawn pixel gets
    transmittance 0 and the line's channels ``val``. Fragments at or behind the head (``hd``) are
    hidden where it covers at least half the pixel (``hv`` < 0.5). Returns how many pixels it drew
    that had not been drawn before.
    """
    t0, t1, ua, ub, col, last, off, slope, _, zoff, dz, ustep, vstep, _ = _walk(
        stride, tw, th, ox, oy, x0, y0, x1, y1, z0, z1, WHOLE_SPAN)
    if t0 >= t1:
        return 0
    c0 = max(ua, float(col))
    base = stride + 1
    fresh = 0
    while col <= last:
        c1 = min(ub, float(col + 1))
        if c1 > c0:
            zc = zoff + 0.5 * (c0 + c1) * dz
            for r in (int(off + c0 * slope) - 1024, int(off + c1 * slope) - 1024):
                i = base + col * ustep + r * vstep
                if zc < zb[i] and not (test_head and zc >= hd[i] and hv[i] < 0.5):
                    fresh += buf[px * i] > 0.0  # not drawn before (a test of zb against inf fails under fastmath)
                    zb[i] = zc
                    buf[px * i] = 0.0
                    _assign(buf, px * i + 1, val)
        c0 = c1
        col += 1
    return fresh


@numba.njit(**INLINE)
def _scan_far(zb, stride, tw, th, rowmask, colmask, colfar, rowfar):
    """The farthest drawn depth ``zb`` of the aliased tile in blocks of 8: ``colfar[x, k]`` over column x's
    pixels in rows 8k .. 8k + 7, ``rowfar[y, k]`` over row y's in columns 8k .. 8k + 7 (-inf where none
    is drawn); the drawn pixels are those of the masks :func:`_scan` just made."""
    for a in range(colfar.shape[0]):
        for k in range(colfar.shape[1]):
            colfar[a, k] = -np.inf
            rowfar[a, k] = -np.inf
    for i in range(th):
        m = rowmask[i]
        for j in range(tw):
            if m >> np.uint64(j) & np.uint64(1):
                z = zb[(i + 1) * stride + j + 1]
                colfar[j, i >> 3] = max(colfar[j, i >> 3], z)
                rowfar[i, j >> 3] = max(rowfar[i, j >> 3], z)


@numba.njit(**INLINE)
def _behind_drawn(colfar, rowfar, tw, th, ox, oy, x0, y0, x1, y1, w, z):
    """True when depth z is at or behind every drawn depth (by :func:`_scan_far`'s blocks) of the box
    that :func:`_hidden_by_masks` tests, read the same way (by columns when it is taller than wide):
    once that box is all drawn, no fragment of a segment nearest at z can pass the z-test in it."""
    bx0, by0, bx1, by1 = _box(tw, th, ox, oy, x0, y0, x1, y1, w)
    if bx1 - bx0 <= by1 - by0:
        for x in range(bx0, bx1 + 1):
            for k in range(by0 >> 3, (by1 >> 3) + 1):
                if colfar[x, k] > z:
                    return False
    else:
        for y in range(by0, by1 + 1):
            for k in range(bx0 >> 3, (bx1 >> 3) + 1):
                if rowfar[y, k] > z:
                    return False
    return True


@numba.njit(**INLINE)
def _gather(loc, pos, proj, a, color_index, values):
    """Row ``pos`` of the tile's segment table: segment a's x0, y0, x1, y1, z0, z1, width, channels."""
    _record(loc, pos, proj, a)
    _gather_channels(loc, pos, color_index[a], values)


@numba.njit(**INLINE)
def _entry_key(e, as_records, records, proj, tile_segs):
    """Twice the mean depth of tile-list entry e (a record, or a segment index into ``proj``)."""
    if as_records:
        return records[e, 4] + records[e, 5]
    a = tile_segs[e]
    return proj[a, 2] + proj[a + 1, 2]


@numba.njit(**INLINE)
def _entry_gather(loc, pos, e, as_records, records, rows, proj, tile_segs, color_index, values):
    """Row ``pos`` of the tile's segment table from tile-list entry e (a record, or an index)."""
    if as_records:
        for k in range(RECORD_FIELDS):
            loc[pos, k] = records[e, k]
        _gather_channels(loc, pos, rows[e], values)
    else:
        _gather(loc, pos, proj, tile_segs[e], color_index, values)


@numba.njit(**JIT)
def _tile_shares(load, heavy_first, threads):
    """The thread share of each tile: heaviest first, each to the share with the least load so far
    that still has room (share k holds ``ceil((T - k) / threads)`` of the T tiles)."""
    nt = load.shape[0]
    total = np.zeros(threads, np.int64)
    room = np.empty(threads, np.int64)
    for k in range(threads):
        room[k] = (nt - k + threads - 1) // threads
    share = np.empty(nt, np.int64)
    for t in heavy_first:
        best = -1
        for k in range(threads):
            if room[k] > 0 and (best < 0 or total[k] < total[best]):
                best = k
        share[t] = best
        total[best] += load[t]
        room[best] -= 1
    return share


def balanced_tile_order(tile_start, threads):
    """A permutation of the tiles that gives each thread's contiguous share similar work.

    numba's threading layers split a ``prange`` into equal contiguous chunks (the first ones a
    tile longer when they do not divide evenly); the tiles, heaviest first (by their segment
    counts, which follow their raster time: correlation 0.99 on the paper frame), go each to the
    chunk with the least work so far (longest-processing-time-first). Dealing them round-robin
    instead gave the first chunk the heavier tile of every pair: measured tile by tile on the paper
    frame at 64-pixel tiles, 63.3 against 56.8 ms of one thread's raster for the two threads.
    """
    load = np.diff(np.asarray(tile_start, np.int64))
    heavy_first = np.argsort(-load, kind="stable")
    share = _tile_shares(load, heavy_first, max(int(threads), 1))
    return np.ascontiguousarray(heavy_first[np.argsort(share[heavy_first], kind="stable")], np.int64)


@numba.njit(**FAST)
def raster_tiles(proj, color_index, values, tile_start, tile_segs, records, rows, tile_order, background, head_depth,
                 head_cover, aa, base_rgb, value_rgb, scratch, out):
    """Rasterize binned segments tile by tile into ``out`` (H, W, 4) linear premultiplied RGBA.

    The tile lists are either indices or records. Indices: ``proj`` is :func:`project_points`'
    output and ``tile_segs`` :func:`bin_segments`'; segment a carries the channels
    ``values[color_index[a]]`` (a table, so that branches can share their guide's shading without
    a per-segment copy); ``records`` has no rows. Records (``records`` has rows,
    :func:`bin_segment_records`): entry e of the lists is the record ``records[e]`` with the
    channels ``values[rows[e]]``, read in order instead of looked up in ``proj`` at random (a
    cache miss per entry, twice: the sort key and the gather); ``proj``, ``color_index`` and
    ``tile_segs`` are then unused. Both give the same image. Each pixel composites its fragments' channels,
    and its colour is ``base_rgb (1 - T) + acc @ value_rgb + T background`` (T its transmittance,
    acc its accumulated channels). Two specialisations, by the type of ``values``:

    - (V,) float32 and ``value_rgb`` (3,): one channel, the paper's specular term D (colour
      ambient + D x highlight): the fast scalar path;
    - (V, C) float32 and ``value_rgb`` (C, 3): C channels per fragment; per-fragment RGB has C = 3,
      ``base_rgb`` 0 and ``value_rgb`` the identity.
    ``background`` (H, W, 4) is what lies behind all hair (the shaded head, premultiplied),
    ``head_depth`` (H, W) its depth (inf where there is no head) and ``head_cover`` (H, W) the
    fraction of each pixel it covers: a fragment behind the head deposits its coverage times
    ``1 - head_cover``, so hair shows through the anti-aliased silhouette in proportion.

    ``aa``: each tile's segments are sorted near to far (counting sort on the mean depth, 4096
    buckets over the tile's depth range, ties in segment order) and composited front to back
    with analytic coverage, the background last. Every so often (after about half a pixel of
    coverage per pixel) the tile records its opaque pixels (transmittance below OPAQUE) in bit
    masks, skips the segments whose bounding box is opaque throughout, walks the others only from the
    first to the last row (column, for a box wider than tall) of their box that is not opaque
    throughout, and stops when all its pixels are opaque. The result equals far-to-near "over" compositing up to that threshold. Otherwise:
    aliased 1-pixel lines with a z-buffer over the background, in the same near-to-far order: after
    every sixteenth of the tile's pixels drawn for the first time, the tile records its drawn pixels in
    the masks and the farthest drawn depth of each column's and row's blocks of 8 pixels, and skips
    the segments whose box is drawn throughout at depths no farther than the segment's nearest end
    (none of its fragments could pass the z-test; the image is the z-buffer's, but for which of two
    fragments at exactly one depth shows).

    ``scratch`` is (threads, most, 7 + C) float32 (C = 1 on the scalar path) with ``most`` >= the largest tile's segment count.
    Each tile is written by one thread only; ``tile_order`` (a permutation of the tiles, see
    :func:`balanced_tile_order`) spreads the heavy tiles over the threads' contiguous shares of
    the loop.
    """
    height, width = out.shape[0], out.shape[1]
    tile = TILE
    ntx = (width + tile - 1) // tile
    # per-thread scratch (threads = numba.get_num_threads()): no allocation per tile
    threads, most = scratch.shape[0], scratch.shape[1]
    padded = (tile + 2) * (tile + 2)
    px = _pixel_floats(values)  # floats per pixel: transmittance, channels
    key_scratch = np.empty((threads, most), np.float32)
    bucket_scratch = np.empty((threads, most), np.int32)
    count_scratch = np.empty((threads, TILE_DEPTH_BUCKETS + 1), np.int64)
    buf_scratch = np.empty((threads, px * padded), np.float32)
    zb_scratch = np.empty((threads, padded), np.float32)
    hd_scratch = np.empty((threads, padded), np.float32)
    hv_scratch = np.empty((threads, padded), np.float32)
    mask_scratch = np.zeros((threads, 2, tile), np.uint64)  # opaque pixels per row, per column
    far_scratch = np.empty((threads, 2, tile, (tile + 7) // 8), np.float32)  # aliased: farthest drawn depths
    as_records = records.shape[0] > 0
    for ti in numba.prange(tile_order.shape[0]):
        t = tile_order[ti]
        me = numba.get_thread_id()
        ty, tx = t // ntx, t % ntx
        oy, ox = ty * tile, tx * tile
        th, tw = min(tile, height - oy), min(tile, width - ox)
        stride = tw + 2
        npx = th * tw
        buf, zb, hd, hv = buf_scratch[me], zb_scratch[me], hd_scratch[me], hv_scratch[me]
        rowmask, colmask = mask_scratch[me, 0], mask_scratch[me, 1]
        colfar, rowfar = far_scratch[me, 0], far_scratch[me, 1]
        for i in range((th + 2) * stride):  # the padding ring: opaque, nothing drawn, never nearer
            for k in range(px):
                buf[px * i + k] = 0.0
            zb[i] = -np.inf
            hd[i] = np.inf
            hv[i] = 1.0
        head_far = -np.inf  # farthest head depth in the tile (inf if some pixel is not wholly head)
        head_near = np.inf  # nearest head depth in the tile (inf: no head)
        for i in range(th):
            for j in range(tw):
                q = (i + 1) * stride + j + 1
                d = head_depth[oy + i, ox + j]
                hd[q] = d
                hv[q] = 1.0 - head_cover[oy + i, ox + j]
                head_far = max(head_far, d if hv[q] <= 0.0 else np.inf)
                head_near = min(head_near, d)
                buf[px * q] = 1.0
                zb[q] = np.inf
        e0 = tile_start[t]
        n = tile_start[t + 1] - e0
        loc = scratch[me]
        if n > 1:  # counting sort near to far, gathering straight into sorted order
            key, bucket, count = key_scratch[me], bucket_scratch[me], count_scratch[me]
            lo, hi = np.inf, -np.inf
            for i in range(n):  # unsigned indices, as in binning: no negative-index wraparound
                kz = _entry_key(np.uint64(e0 + i), as_records, records, proj, tile_segs)
                key[i] = kz
                lo = min(lo, kz)
                hi = max(hi, kz)
            scale = (TILE_DEPTH_BUCKETS - 1) / (hi - lo) if hi > lo else 0.0
            for b in range(TILE_DEPTH_BUCKETS + 1):
                count[b] = 0
            for i in range(n):
                # clamped: a depth that is not finite (from raster()'s own segments) must not index past the counts
                b = min(np.uint64((key[i] - lo) * scale), np.uint64(TILE_DEPTH_BUCKETS - 1))
                bucket[i] = b
                count[b + np.uint64(1)] += 1
            for b in range(TILE_DEPTH_BUCKETS):
                count[b + 1] += count[b]
            for i in range(n):
                b = np.uint64(bucket[i])
                _entry_gather(loc, np.uint64(count[b]), np.uint64(e0 + i), as_records, records, rows, proj, tile_segs,
                              color_index, values)
                count[b] += 1
        else:
            for i in range(n):
                _entry_gather(loc, i, e0 + i, as_records, records, rows, proj, tile_segs, color_index, values)
        opaque = 0  # opaque (aliased: drawn) pixels at the last scan
        since = 0.0  # coverage deposited since then (aliased: pixels drawn for the first time)
        for i in range(n):
            if since > (0.5 if aa else 1.0 / 16.0) * npx:
                opaque = _scan(buf, px, stride, tw, th, rowmask, colmask)
                if not aa:
                    _scan_far(zb, stride, tw, th, rowmask, colmask, colfar, rowfar)
                since = 0.0
            if aa and opaque >= npx:
                break  # every pixel of the tile is opaque: nothing farther can show
            x0, y0, x1, y1 = loc[i, 0], loc[i, 1], loc[i, 2], loc[i, 3]
            z0, z1, w = loc[i, 4], loc[i, 5], loc[i, 6]
            val = _fragment(loc, i, values)  # on its own: numba's array analysis fails on a tuple unpacked in a tuple
            if min(z0, z1) >= head_far:
                continue  # entirely behind the head wherever it falls in this tile
            span = WHOLE_SPAN
            if opaque > 0:
                if aa:  # walked only between the first and last lines of its box that are not all opaque
                    span = _open_span(rowmask, colmask, tw, th, ox, oy, x0, y0, x1, y1, w)
                    if span[0] > span[1]:
                        continue  # every pixel it could touch is already opaque
                elif _hidden_by_masks(rowmask, colmask, tw, th, ox, oy, x0, y0, x1, y1, w) and _behind_drawn(
                        colfar, rowfar, tw, th, ox, oy, x0, y0, x1, y1, w, min(z0, z1) * (1.0 - 1e-6)):
                    continue  # every pixel it could touch is drawn, and nearer (a margin for the walk's rounding)
            test_head = max(z0, z1) >= head_near
            if not aa:
                since += _line_aliased(buf, px, zb, hd, hv, test_head, stride, tw, th, ox, oy, x0, y0, x1, y1, z0, z1,
                                       val)
            else:
                since += _segment_aa((buf, px), hd, hv, test_head, stride, tw, th, ox, oy, x0, y0, x1, y1, z0, z1, w,
                                     val, span)
        for i in range(th):
            for j in range(tw):
                q = (i + 1) * stride + j + 1
                tr = buf[px * q]
                _compose(out, oy + i, ox + j, buf, px * q + 1, tr, base_rgb, value_rgb, background)
                out[oy + i, ox + j, 3] = 1.0 - tr * (1.0 - background[oy + i, ox + j, 3])


def head_window(camera_basis, focal, cx, cy, center, radii, width, height) -> np.ndarray:
    """(x0, y0, x1, y1) int64 pixel window that holds the ellipsoid's image (the whole image when
    the ellipsoid's bounding box reaches behind the camera).

    The image of the ellipsoid lies in the convex hull of the images of its bounding box's eight
    corners when they are all in front of the camera; the window is that hull's bounding box,
    grown by a pixel.
    """
    basis = np.asarray(camera_basis, np.float64)
    corners = np.asarray(center, np.float64) + np.asarray(radii, np.float64) * np.array(
        [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], np.float64)
    d = corners - basis[0]
    z = d @ basis[3]
    if (z <= NEAR).any():
        return np.array([0, 0, width, height], np.int64)
    x = cx + focal * (d @ basis[1]) / z
    y = cy - focal * (d @ basis[2]) / z
    return np.array([max(int(np.floor(x.min())) - 1, 0), max(int(np.floor(y.min())) - 1, 0),
                     min(int(np.ceil(x.max())) + 1, width), min(int(np.ceil(y.max())) + 1, height)], np.int64)


@numba.njit(**INLINE)
def _head_ray(basis, focal, cx, cy, px, py, ox, oy, oz, cc, radii):
    """``(t, hx, hy, hz)`` of the camera ray through pixel point (px, py) and the ellipsoid: t its depth
    (the ray's forward component is 1), h the hit in the unit-sphere frame; t = -1 on a miss.
    (ox, oy, oz) is the eye in that frame and cc = |o|^2 - 1."""
    u = (px - cx) / focal
    v = -(py - cy) / focal
    qx = (basis[3, 0] + u * basis[1, 0] + v * basis[2, 0]) / radii[0]
    qy = (basis[3, 1] + u * basis[1, 1] + v * basis[2, 1]) / radii[1]
    qz = (basis[3, 2] + u * basis[1, 2] + v * basis[2, 2]) / radii[2]
    aa = qx * qx + qy * qy + qz * qz
    bb = ox * qx + oy * qy + oz * qz
    disc = bb * bb - aa * cc
    if disc < 0.0:
        return -1.0, 0.0, 0.0, 0.0
    tt = (-bb - math.sqrt(disc)) / aa
    return tt, ox + tt * qx, oy + tt * qy, oz + tt * qz


@numba.njit(**FAST)
def head_ellipsoid_lit(basis, focal, cx, cy, center, radii, lights, skin_rgb, ambient, irradiance, samples,
                       background_rgb, window, frames, origins, inv_texels, fronts, cumulatives, layer_depths, softs,
                       out_rgba, out_depth, out_alpha):
    """The ellipsoid head of the physical mode: a Lambert reflector (reflectance ``skin_rgb``) under
    directional ``lights`` (L, 3) of ``irradiance`` (L,) whose light the hair's deep opacity maps
    (stacked, one per light: ``frames`` ... ``layer_depths``, see :func:`fhm.render.shadow.stack`; none when
    ``fronts.shape[0] == 0``) attenuate, looked up ``softs[l]`` (a texel of light l's map) off the
    surface, plus a constant environment (``ambient`` x reflectance: a convex surface sees the whole
    environment's half).

    ``samples`` x ``samples`` rays per pixel. Writes RGBA over the opaque ``background_rgb``, the
    nearest hit's depth wherever any ray hits (inf elsewhere) and the fraction of rays that hit
    (``out_alpha``: the head's coverage of the pixel, for compositing hair behind its silhouette).
    """
    height, width = out_rgba.shape[0], out_rgba.shape[1]
    ex, ey, ez = basis[0, 0] - center[0], basis[0, 1] - center[1], basis[0, 2] - center[2]
    ox, oy, oz = ex / radii[0], ey / radii[1], ez / radii[2]
    cc = ox * ox + oy * oy + oz * oz - 1.0
    inv_s = 1.0 / samples
    shadowed = fronts.shape[0] > 0
    for i in numba.prange(height):
        for j in range(width):
            r = g = b = 0.0
            hits = 0
            zmin = np.inf
            inside = window[0] <= j < window[2] and window[1] <= i < window[3]
            for si in range(samples if inside else 0):
                for sj in range(samples):
                    tt, hx, hy, hz = _head_ray(basis, focal, cx, cy, j + (sj + 0.5) * inv_s, i + (si + 0.5) * inv_s,
                                               ox, oy, oz, cc, radii)
                    if tt <= 0.0:
                        continue
                    hits += 1
                    zmin = min(zmin, tt)
                    nx, ny, nz = hx / radii[0], hy / radii[1], hz / radii[2]
                    nl = math.sqrt(nx * nx + ny * ny + nz * nz)
                    px, py, pz = center[0] + hx * radii[0], center[1] + hy * radii[1], center[2] + hz * radii[2]
                    shade = ambient
                    for li in range(lights.shape[0]):
                        cos_l = (nx * lights[li, 0] + ny * lights[li, 1] + nz * lights[li, 2]) / nl
                        if cos_l > 0.0:
                            tau = 0.0
                            if shadowed:  # the point, moved off the surface
                                off = softs[li] / nl
                                tau = _dom_bilinear(px + off * nx, py + off * ny, pz + off * nz, frames[li],
                                                    origins[li], inv_texels[li], fronts[li], cumulatives[li],
                                                    layer_depths[li], 0.0)
                            shade += irradiance[li] * cos_l * math.exp(-tau) / math.pi
                    r += shade * skin_rgb[0]
                    g += shade * skin_rgb[1]
                    b += shade * skin_rgb[2]
            n = samples * samples
            alpha = hits / n
            rest = 1.0 - alpha
            out_rgba[i, j, 0] = r / n + rest * background_rgb[0]
            out_rgba[i, j, 1] = g / n + rest * background_rgb[1]
            out_rgba[i, j, 2] = b / n + rest * background_rgb[2]
            out_rgba[i, j, 3] = 1.0
            out_depth[i, j] = zmin if hits else np.inf
            out_alpha[i, j] = alpha


@numba.njit(**FAST)
def head_ellipsoid(basis, focal, cx, cy, center, radii, light, skin_rgb, ambient, diffuse, samples,
                   background_rgb, opaque_background, window, out_rgba, out_depth, out_cover):
    """Ray-cast the opaque ellipsoid head: ``samples`` x ``samples`` rays per pixel (box filter).

    Writes premultiplied RGBA (alpha = the fraction of rays that hit; with
    ``opaque_background``, composited over ``background_rgb``, alpha 1) and the nearest hit's
    camera depth (inf where no ray hits) and the fraction of rays that hit (``out_cover``: hair
    behind the head shows through the rest of the pixel). Skin is
    Lambert-shaded: ambient + diffuse max(n.l, 0). Rays are cast only inside ``window`` (x0, y0,
    x1, y1: pixel columns x0..x1 - 1 and rows y0..y1 - 1, see :func:`head_window`); outside it
    every pixel is background.
    """
    height, width = out_rgba.shape[0], out_rgba.shape[1]
    ex, ey, ez = basis[0, 0] - center[0], basis[0, 1] - center[1], basis[0, 2] - center[2]
    # ray origin in the unit-sphere frame
    ox, oy, oz = ex / radii[0], ey / radii[1], ez / radii[2]
    cc = ox * ox + oy * oy + oz * oz - 1.0
    inv_s = 1.0 / samples
    for i in numba.prange(height):
        for j in range(width):
            r = g = b = 0.0
            hits = 0
            zmin = np.inf
            inside = window[0] <= j < window[2] and window[1] <= i < window[3]
            for si in range(samples if inside else 0):
                for sj in range(samples):
                    tt, hx, hy, hz = _head_ray(basis, focal, cx, cy, j + (sj + 0.5) * inv_s, i + (si + 0.5) * inv_s,
                                               ox, oy, oz, cc, radii)
                    if tt <= 0.0:
                        continue
                    hits += 1
                    zmin = min(zmin, tt)  # ray direction has unit forward component: t is depth
                    nx, ny, nz = hx / radii[0], hy / radii[1], hz / radii[2]
                    nl = math.sqrt(nx * nx + ny * ny + nz * nz)
                    lam = max((nx * light[0] + ny * light[1] + nz * light[2]) / nl, 0.0)
                    shade = ambient + diffuse * lam
                    r += shade * skin_rgb[0]
                    g += shade * skin_rgb[1]
                    b += shade * skin_rgb[2]
            n = samples * samples
            alpha = hits / n
            rest = 1.0 - alpha if opaque_background else 0.0
            out_rgba[i, j, 0] = r / n + rest * background_rgb[0]
            out_rgba[i, j, 1] = g / n + rest * background_rgb[1]
            out_rgba[i, j, 2] = b / n + rest * background_rgb[2]
            out_rgba[i, j, 3] = 1.0 if opaque_background else alpha
            out_depth[i, j] = zmin if hits else np.inf
            out_cover[i, j] = alpha


# --------------------------------------------------------------------------------------------
# deep opacity maps (Yuksel and Keyser 2008): hair shadowing hair, from a directional light
# --------------------------------------------------------------------------------------------
@numba.njit(**INLINE)
def _to_light(p, i, frame, origin, inv_texel):
    """Light-space texel coordinates (x, y) and depth z (metres along the light's travel) of point i."""
    dx, dy, dz = p[i, 0] - origin[0], p[i, 1] - origin[1], p[i, 2] - origin[2]
    x = (dx * frame[0, 0] + dy * frame[0, 1] + dz * frame[0, 2]) * inv_texel
    y = (dx * frame[1, 0] + dy * frame[1, 1] + dz * frame[1, 2]) * inv_texel
    z = dx * frame[2, 0] + dy * frame[2, 1] + dz * frame[2, 2]
    return x, y, z


DOM_SAMPLES_PER_TEXEL = 1.0
"""Samples along a segment per texel it crosses, in both passes of a deep opacity map (each
deposits its share of the segment's area, so the total is exact; 1 per texel makes the map in
half the time of 2 at the same optical depths to within the map's own noise)."""


@numba.njit(**PARALLEL)
def dom_front(points, offsets, hair_bounds, stride, frame, origin, inv_texel, size, scratch):
    """Pass 1 of a deep opacity map: the nearest hair depth per texel, over the samples along the
    segments that :func:`dom_splat` deposits (of every ``stride``-th hair) (``scratch`` (T, size, size) float32, one per thread,
    reduced by the caller with ``min``; inf where no hair is)."""
    for t in range(scratch.shape[0]):
        scratch[t, :, :] = np.inf
    for c in numba.prange(hair_bounds.shape[0] - 1):
        me = numba.get_thread_id()
        for h in range(hair_bounds[c], hair_bounds[c + 1]):
            if h % stride:
                continue
            for i in range(offsets[h], offsets[h + 1] - 1):  # the samples of dom_splat, so every texel
                x0, y0, z0 = _to_light(points, i, frame, origin, inv_texel)  # it fills has a front
                x1, y1, z1 = _to_light(points, i + 1, frame, origin, inv_texel)
                dx, dy = x1 - x0, y1 - y0
                n = max(1, int(DOM_SAMPLES_PER_TEXEL * math.sqrt(dx * dx + dy * dy)) + 1)
                for k in range(n):
                    f = (k + 0.5) / n
                    x, y, z = x0 + f * dx, y0 + f * dy, z0 + f * (z1 - z0)
                    ix, iy = int(x), int(y)
                    if 0 <= ix < size and 0 <= iy < size and z < scratch[me, iy, ix]:
                        scratch[me, iy, ix] = z


@numba.njit(**PARALLEL)
def dom_splat(points, widths, offsets, hair_bounds, stride, frame, origin, inv_texel, size, front, layer_depth,
              scratch):
    """Pass 2: each segment of every ``stride``-th hair deposits ``stride`` times its area as the light
    sees it (width x projected length) over a texel's area (optical depth: how much of the texel it covers) into the layer of its depth behind
    the texel's front, in samples about half a texel apart (``scratch`` (T, layers, size, size) float32 per thread, summed by the caller).
    A sample deeper than the last layer's end goes into the last layer."""
    layers = scratch.shape[1]
    for t in range(scratch.shape[0]):
        scratch[t, :, :, :] = 0.0
    for c in numba.prange(hair_bounds.shape[0] - 1):
        me = numba.get_thread_id()
        for h in range(hair_bounds[c], hair_bounds[c + 1]):
            if h % stride:
                continue
            for i in range(offsets[h], offsets[h + 1] - 1):
                x0, y0, z0 = _to_light(points, i, frame, origin, inv_texel)
                x1, y1, z1 = _to_light(points, i + 1, frame, origin, inv_texel)
                dx, dy = x1 - x0, y1 - y0
                ln = math.sqrt(dx * dx + dy * dy)  # texels: the segment's length as the light sees it
                n = max(1, int(DOM_SAMPLES_PER_TEXEL * ln) + 1)
                w = 0.5 * (widths[i] + widths[i + 1])
                dep = stride * w * inv_texel * ln / n  # (width x projected length) / texel area, per sample
                for k in range(n):
                    f = (k + 0.5) / n
                    x, y, z = x0 + f * dx, y0 + f * dy, z0 + f * (z1 - z0)
                    ix, iy = int(x), int(y)
                    if 0 <= ix < size and 0 <= iy < size:
                        layer = int((z - front[iy, ix]) / layer_depth)
                        layer = min(max(layer, 0), layers - 1)
                        scratch[me, layer, iy, ix] += dep


@numba.njit(**INLINE)
def _dom_tau(front, cumulative, layer_depth, ix, iy, z):
    """Optical depth at depth z in texel (ix, iy): the layers before z's, and z's own in proportion."""
    f = front[iy, ix]
    if not z > f:
        return 0.0
    layers = cumulative.shape[0]
    u = (z - f) / layer_depth
    k = int(u)
    if k >= layers:
        return cumulative[layers - 1, iy, ix]
    before = cumulative[k - 1, iy, ix] if k > 0 else 0.0
    return before + (u - k) * (cumulative[k, iy, ix] - before)


@numba.njit(**INLINE)
def _map_coords(px, py, pz, frame, origin, inv_texel, bias):
    """World point (px, py, pz), moved ``bias`` towards the light, in a deep opacity map's frame:
    ``(x, y, z)``, x and y in texels from the first texel's centre, z the depth along the light."""
    dx = px - bias * frame[2, 0] - origin[0]
    dy = py - bias * frame[2, 1] - origin[1]
    dz = pz - bias * frame[2, 2] - origin[2]
    x = (dx * frame[0, 0] + dy * frame[0, 1] + dz * frame[0, 2]) * inv_texel - 0.5
    y = (dx * frame[1, 0] + dy * frame[1, 1] + dz * frame[1, 2]) * inv_texel - 0.5
    return x, y, dx * frame[2, 0] + dy * frame[2, 1] + dz * frame[2, 2]


@numba.njit(**INLINE)
def _dom_bilinear(px, py, pz, frame, origin, inv_texel, front, cumulative, layer_depth, bias):
    """Optical depth towards the light at world point (px, py, pz) moved ``bias`` towards the light
    (against shadow acne: a surface fibre must not shadow itself through its texel's neighbours),
    bilinear over texels (texel centres at +0.5)."""
    size = front.shape[0]
    x, y, z = _map_coords(px, py, pz, frame, origin, inv_texel, bias)
    ix, iy = int(math.floor(x)), int(math.floor(y))
    fx, fy = x - ix, y - iy
    acc = 0.0
    for oy in range(2):
        for ox in range(2):
            jx, jy = ix + ox, iy + oy
            if 0 <= jx < size and 0 <= jy < size:  # outside the map: no hair
                wgt = (fx if ox else 1.0 - fx) * (fy if oy else 1.0 - fy)
                acc += wgt * _dom_tau(front, cumulative, layer_depth, jx, jy, z)
    return acc


@numba.njit(**PARALLEL)
def dom_lookup(queries, frame, origin, inv_texel, front, cumulative, layer_depth, bias, out):
    """Optical depth towards the light at each query point (:func:`_dom_bilinear`)."""
    for q in numba.prange(queries.shape[0]):
        out[q] = _dom_bilinear(queries[q, 0], queries[q, 1], queries[q, 2], frame, origin, inv_texel, front,
                               cumulative, layer_depth, bias)


@numba.njit(**INLINE)
def _fiber_angles(tx, ty, tz, vx, vy, vz, lx, ly, lz):
    """(theta_i, theta_o, |phi_i - phi_o|) of light and view about a unit tangent."""
    si = min(max(lx * tx + ly * ty + lz * tz, -1.0), 1.0)
    so = min(max(vx * tx + vy * ty + vz * tz, -1.0), 1.0)
    ax, ay, az = lx - si * tx, ly - si * ty, lz - si * tz  # the directions' parts normal to the fibre
    bx, by, bz = vx - so * tx, vy - so * ty, vz - so * tz
    na = math.sqrt(ax * ax + ay * ay + az * az)
    nb = math.sqrt(bx * bx + by * by + bz * bz)
    c = (ax * bx + ay * by + az * bz) / (na * nb) if na * nb > 1e-12 else 1.0
    return math.asin(si), math.asin(so), math.acos(min(max(c, -1.0), 1.0))


@numba.njit(**INLINE)
def _head_vis(px, py, pz, light, center, radii, band):
    """1 where the ray from (px, py, pz) towards the unit ``light`` misses the ellipsoid, 0 where it
    passes through it, smooth over ``band`` (in the ellipsoid's unit frame) about its silhouette."""
    return _head_vis_dir(px, py, pz, light[0], light[1], light[2], center, radii, band)


@numba.njit(**INLINE)
def _head_vis_dir(px, py, pz, lx, ly, lz, center, radii, band):
    """:func:`_head_vis` with the direction as three numbers (lx, ly, lz)."""
    dx, dy, dz = lx / radii[0], ly / radii[1], lz / radii[2]
    dd = dx * dx + dy * dy + dz * dz
    ox = (px - center[0]) / radii[0]
    oy = (py - center[1]) / radii[1]
    oz = (pz - center[2]) / radii[2]
    t = -(ox * dx + oy * dy + oz * dz) / dd
    inside = ox * ox + oy * oy + oz * oz < (1.0 - 1e-6) ** 2
    if t <= 0.0 and not inside:
        return 1.0
    tt = max(t, 0.0)
    cx, cy, cz = ox + tt * dx, oy + tt * dy, oz + tt * dz
    closest = math.sqrt(cx * cx + cy * cy + cz * cz)
    x = min(max((closest - (1.0 - band)) / (2.0 * band), 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


@numba.njit(**PARALLEL)
def head_visibility_kernel(points, light, center, radii, band, out):
    """:func:`fhm.render.shadow.head_visibility` (the smooth ray test, :func:`_head_vis`) for many points."""
    for q in numba.prange(points.shape[0]):
        out[q] = _head_vis(points[q, 0], points[q, 1], points[q, 2], light, center, radii, band)


@numba.njit(**INLINE)
def _segment_frame(points, a, eye):
    """Midpoint, unit tangent and unit direction to ``eye`` of segment ``points[a] -> points[a + 1]``
    (a zero-length segment gets the tangent (0, 1, 0))."""
    tx = points[a + 1, 0] - points[a, 0]
    ty = points[a + 1, 1] - points[a, 1]
    tz = points[a + 1, 2] - points[a, 2]
    ln = math.sqrt(tx * tx + ty * ty + tz * tz)
    if ln > 0.0:
        tx, ty, tz = tx / ln, ty / ln, tz / ln
    else:
        tx, ty, tz = 0.0, 1.0, 0.0
    mx = 0.5 * (points[a, 0] + points[a + 1, 0])
    my = 0.5 * (points[a, 1] + points[a + 1, 1])
    mz = 0.5 * (points[a, 2] + points[a + 1, 2])
    vx, vy, vz = eye[0] - mx, eye[1] - my, eye[2] - mz
    vl = math.sqrt(vx * vx + vy * vy + vz * vz)
    if vl > 0.0:
        vx, vy, vz = vx / vl, vy / vl, vz / vl
    return mx, my, mz, tx, ty, tz, vx, vy, vz


@numba.njit(**FAST)
def fiber_responses(points, seg_a, eye, lights, tables, group, index, out):
    """``out[s, l]`` (S, L, 3): the fibre's response to the unit light ``lights[l]`` of segment
    ``seg_a[s]`` seen from ``eye``, from ``tables[group[index[s]]]`` ((K, Ti, To, P, 3) over theta_i,
    theta_o in [-pi/2, pi/2] and |phi| in [0, pi], trilinear)."""
    ni, no, nphi = tables.shape[1], tables.shape[2], tables.shape[3]
    for s in numba.prange(seg_a.shape[0]):
        _, _, _, tx, ty, tz, vx, vy, vz = _segment_frame(points, seg_a[s], eye)
        table = tables[group[index[s]]]
        for li in range(lights.shape[0]):
            ti, to, ph = _fiber_angles(tx, ty, tz, vx, vy, vz, lights[li, 0], lights[li, 1], lights[li, 2])
            ui = (ti / math.pi + 0.5) * (ni - 1)
            uo = (to / math.pi + 0.5) * (no - 1)
            up = ph / math.pi * (nphi - 1)
            i0, o0, p0 = min(int(ui), ni - 2), min(int(uo), no - 2), min(int(up), nphi - 2)
            fi, fo, fp = ui - i0, uo - o0, up - p0
            for c in range(3):
                acc = 0.0
                for di in range(2):
                    wi = fi if di else 1.0 - fi
                    for do in range(2):
                        wo = fo if do else 1.0 - fo
                        for dp in range(2):
                            wp = fp if dp else 1.0 - fp
                            acc += wi * wo * wp * table[i0 + di, o0 + do, p0 + dp, c]
                out[s, li, c] = acc
