"""Numba kernels of the renderer (PAPER.md §3): projection, shading, binning, rasterization.

Pipeline stages (each a module-level function on contiguous arrays):

1. :func:`project_points` - world points -> pixel x, y and camera depth;
2. :func:`shade_segments` - the paper's thin-cylinder shading per segment: constant ambient +
   specular ``D = cos^n(alpha)`` with ``cos(alpha) = sqrt(1 - (t.h)^2)`` (the normal is the half
   vector projected onto the plane perpendicular to the tangent ``t``);
3. :func:`bin_segments` - segments -> screen tiles (counting pass, prefix sum, fill pass);
4. :func:`raster_tiles` - one ``prange`` iteration per tile, each writing only its own pixels
   (no shared framebuffer): the tile's segments sorted far to near and composited with the
   "over" operator, each depositing its analytic area coverage per pixel (width x length of
   the centre line inside the pixel, sub-pixel widths), or, aliased, 1-pixel z-buffered lines;
5. :func:`head_ellipsoid` - the opaque ellipsoid head by per-sample ray casting.

Coverage of a segment of pixel width ``w <= 1`` in a pixel is ``w x`` the length of its centre
line inside that pixel, so the coverage a segment deposits sums to exactly ``length x width``
(before the per-pixel clamp at 1). Wider segments are split into ``ceil(w)`` parallel strips.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .._numba import FAST, JIT, PARALLEL

INLINE = {**JIT, "inline": "always"}
"""Small helpers inlined into the kernels that call them (no per-fragment call overhead)."""

def threads() -> int:
    """Threads the parallel kernels run on (``NUMBA_NUM_THREADS`` limits them)."""
    return numba.get_num_threads()


TILE = 32
NEAR = 1e-4


@numba.njit(**PARALLEL)
def shade_segments(points, seg_a, eye, light, ambient, specular, gloss, hair_rgb, highlight_rgb, out_rgb):
    """Thin-cylinder shading of segments ``points[a] -> points[a + 1]`` for each a in ``seg_a``.

    ``light`` is the unit direction towards the light; the view vector runs from the segment's
    midpoint to ``eye``. Colour = ambient * hair_rgb + specular * cos^gloss(alpha) * highlight_rgb.
    A degenerate (zero-length) segment gets the ambient colour only.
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
        for k in range(3):
            out_rgb[s, k] = ambient * hair_rgb[k] + specular * d * highlight_rgb[k]


SEG_FIELDS = 8
"""Columns of the per-segment array: x0, y0, x1, y1 (pixels), z0, z1 (depth), w (pixel width), key."""

TILE_DEPTH_BUCKETS = 4096


@numba.njit(**INLINE)
def _behind_ellipsoid(px, py, pz, ex, ey, ez, center, radii):
    """True when the sight line from the eye to point p meets the ellipsoid before p (p hidden)."""
    ox, oy, oz = (ex - center[0]) / radii[0], (ey - center[1]) / radii[1], (ez - center[2]) / radii[2]
    dx, dy, dz = (px - ex) / radii[0], (py - ey) / radii[1], (pz - ez) / radii[2]
    a = dx * dx + dy * dy + dz * dz
    b = ox * dx + oy * dy + oz * dz
    c = ox * ox + oy * oy + oz * oz - 1.0
    disc = b * b - a * c
    if disc < 0.0:
        return False
    t = (-b - math.sqrt(disc)) / a  # first intersection along eye -> p (p at t = 1)
    return 0.0 < t < 1.0


@numba.njit(**PARALLEL)
def project_segments(points, seg_a, widths, basis, focal, cx, cy, occluder, center, radii, out):
    """Project every segment ``points[a] -> points[a + 1]`` into ``out`` (S, 8) float32.

    Columns: pixel x0, y0, x1, y1 (y down), camera depths z0, z1, the pixel width (the mean of
    the two endpoint diameters, perspective-scaled) and the sort key (mean depth). A segment
    with an endpoint behind the camera gets NaN pixels and is never drawn. With ``occluder``,
    a segment whose two endpoints are both hidden by the ellipsoid (``center``, ``radii``) is
    culled the same way: the head is convex, so its front surface depth is a convex function
    over its silhouette and a segment whose ends lie behind it lies behind it everywhere.
    """
    ex, ey, ez = basis[0, 0], basis[0, 1], basis[0, 2]
    # nothing nearer than the head's nearest possible depth can be hidden by it
    near_head = ((center[0] - ex) * basis[3, 0] + (center[1] - ey) * basis[3, 1] + (center[2] - ez) * basis[3, 2]
                 - max(radii[0], max(radii[1], radii[2])))
    for s in numba.prange(seg_a.shape[0]):
        a = seg_a[s]
        hidden = 0
        for e in range(2):
            px, py, pz = points[a + e, 0], points[a + e, 1], points[a + e, 2]
            dx = px - ex
            dy = py - ey
            dz = pz - ez
            x = dx * basis[1, 0] + dy * basis[1, 1] + dz * basis[1, 2]
            y = dx * basis[2, 0] + dy * basis[2, 1] + dz * basis[2, 2]
            z = dx * basis[3, 0] + dy * basis[3, 1] + dz * basis[3, 2]
            out[s, 4 + e] = z
            if z > NEAR:
                out[s, 2 * e] = cx + focal * x / z
                out[s, 2 * e + 1] = cy - focal * y / z
            else:
                out[s, 2 * e] = np.nan
                out[s, 2 * e + 1] = np.nan
            if occluder and z > near_head and _behind_ellipsoid(px, py, pz, ex, ey, ez, center, radii):
                hidden += 1
        if hidden == 2:
            out[s, 0] = np.nan  # never drawn (binning drops NaN)
        z0, z1 = out[s, 4], out[s, 5]
        out[s, 6] = 0.5 * focal * (widths[a] / z0 + widths[a + 1] / z1) if z0 > NEAR and z1 > NEAR else 0.0
        out[s, 7] = 0.5 * (z0 + z1)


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
def guide_colors(counts, offsets, bundle_id, is_guide):
    """The segments to shade and each segment's colour row, in one pass (see :func:`guide_source`).

    Returns (shaded (C,), index (S,)): ``shaded`` the segments that shade themselves (guides and
    hairs without a guide), ``index[s]`` the row of segment s's colour among them.
    """
    n = counts.shape[0]
    guide_of = _guide_of(bundle_id, is_guide)
    row = np.full(n, -1, np.int64)  # first colour row of each hair that shades itself
    source = np.empty(n, np.int64)
    rows = 0
    for i in range(n):
        g = guide_of[bundle_id[i]] if bundle_id[i] >= 0 else -1
        source[i] = g if g >= 0 and counts[g] == counts[i] else i
        if source[i] == i:
            row[i] = rows
            rows += counts[i] - 1
    shaded = np.empty(rows, np.int64)
    index = np.empty(offsets[n] - n, np.int64)
    for i in range(n):
        first = offsets[i] - i
        r = row[source[i]]
        for k in range(counts[i] - 1):
            index[first + k] = r + k
        if source[i] == i:
            for k in range(counts[i] - 1):
                shaded[r + k] = first + k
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
def _tile_range(seg, s, width, height, tile, ntx, nty):
    """Tiles (tx0, ty0, tx1, ty1) touched by segment s's bounding box; tx0 > tx1 when invisible."""
    x0, y0, x1, y1 = seg[s, 0], seg[s, 1], seg[s, 2], seg[s, 3]
    r = 0.5 * seg[s, 6] + 1.0
    bx0, by0, bx1, by1 = min(x0, x1) - r, min(y0, y1) - r, max(x0, x1) + r, max(y0, y1) + r
    if not (bx1 >= 0.0 and by1 >= 0.0 and bx0 < width and by0 < height):
        return 1, 0, 0, 0  # off screen, or NaN (behind the camera)
    return (max(int(bx0), 0) // tile, max(int(by0), 0) // tile,
            min(int(bx1) // tile, ntx - 1), min(int(by1) // tile, nty - 1))


@numba.njit(**PARALLEL)
def bin_count(seg, width, height, tile, chunks):
    """First pass of binning: (chunks, T) how many segments of each chunk touch each tile."""
    ntx = (width + tile - 1) // tile
    nty = (height + tile - 1) // tile
    n = seg.shape[0]
    counts = np.zeros((chunks, ntx * nty), np.int64)
    for c in numba.prange(chunks):
        for s in range(c * n // chunks, (c + 1) * n // chunks):
            tx0, ty0, tx1, ty1 = _tile_range(seg, s, width, height, tile, ntx, nty)
            for ty in range(ty0, ty1 + 1):
                for tx in range(tx0, tx1 + 1):
                    counts[c, ty * ntx + tx] += 1
    return counts


@numba.njit(**PARALLEL)
def bin_fill(seg, width, height, tile, counts, out):
    """Second pass: segment indices per tile into ``out`` (sum(counts) int32); returns tile_start (T + 1,).

    ``out[tile_start[t]:tile_start[t + 1]]`` are the segments whose bounding box (grown by half
    their width + 1 pixel) touches tile t, in increasing order: each chunk fills its own slots.
    """
    ntx = (width + tile - 1) // tile
    nty = (height + tile - 1) // tile
    chunks, nt = counts.shape
    n = seg.shape[0]
    start = np.zeros(nt + 1, np.int64)
    fill = np.empty((chunks, nt), np.int64)
    total = 0
    for t in range(nt):
        start[t] = total
        for c in range(chunks):
            fill[c, t] = total
            total += counts[c, t]
    start[nt] = total
    for c in numba.prange(chunks):
        for s in range(c * n // chunks, (c + 1) * n // chunks):
            tx0, ty0, tx1, ty1 = _tile_range(seg, s, width, height, tile, ntx, nty)
            for ty in range(ty0, ty1 + 1):
                for tx in range(tx0, tx1 + 1):
                    t = ty * ntx + tx
                    out[fill[c, t]] = s
                    fill[c, t] += 1
    return start


def bin_segments(seg, width, height, tile, chunks, out=None):
    """Screen tiles of the segments: (tile_start (T + 1,), tile_segs), see :func:`bin_fill`.

    ``out`` may be a reusable int32 buffer (grown when too small).
    """
    counts = bin_count(seg, width, height, tile, chunks)
    total = int(counts.sum())
    if out is None or out.size < total:
        out = np.empty(total, np.int32)
    tile_segs = out[:total]
    return bin_fill(seg, width, height, tile, counts, tile_segs), tile_segs


@numba.njit(**INLINE)
def _near_to_far(loc, n, key, bucket, order, count):
    """Order of the first n rows of ``loc`` by increasing depth key (counting sort, 4096 buckets).

    Writes the order into ``order[:n]``, using ``key``, ``bucket`` (>= n) and ``count``
    (TILE_DEPTH_BUCKETS + 1) as scratch. Exact up to 1/4096 of the tile's depth range; ties keep
    the input (segment index) order.
    """
    lo, hi = np.inf, -np.inf
    for i in range(n):
        k = 0.5 * (loc[i, 4] + loc[i, 5])
        key[i] = k
        lo = min(lo, k)
        hi = max(hi, k)
    scale = (TILE_DEPTH_BUCKETS - 1) / (hi - lo) if hi > lo else 0.0
    for b in range(TILE_DEPTH_BUCKETS + 1):
        count[b] = 0
    for i in range(n):
        b = int((key[i] - lo) * scale)
        bucket[i] = b
        count[b + 1] += 1
    for b in range(TILE_DEPTH_BUCKETS):
        count[b + 1] += count[b]
    for i in range(n):
        b = bucket[i]
        order[count[b]] = i
        count[b] += 1


@numba.njit(**INLINE)
def _clip(x0, y0, dx, dy, xmin, ymin, xmax, ymax):
    """Liang-Barsky: the parameter range [t0, t1] of p0 + t d inside the box (t0 > t1: outside)."""
    t0, t1 = 0.0, 1.0
    for k in range(4):
        if k == 0:
            p, q = -dx, x0 - xmin
        elif k == 1:
            p, q = dx, xmax - x0
        elif k == 2:
            p, q = -dy, y0 - ymin
        else:
            p, q = dy, ymax - y0
        if p == 0.0:
            if q < 0.0:
                return 1.0, 0.0
        else:
            r = q / p
            if p < 0.0:
                if r > t1:
                    return 1.0, 0.0
                if r > t0:
                    t0 = r
            else:
                if r < t0:
                    return 1.0, 0.0
                if r < t1:
                    t1 = r
    return t0, t1


OPAQUE = 1.0 / 2048.0
"""Transmittance below which a pixel counts as opaque: nothing behind it can change it by more
than 1/2048, under half a step of an 8-bit image. Front-to-back compositing stops there."""


BLOCK = 8
"""Side of the pixel blocks whose opacity each tile tracks, to skip segments hidden behind them."""


@numba.njit(**INLINE)
def _deposit(buf, zb, hd, has_head, blk, nbx, tw, lx, ly, z, c, r, g, b, aa):
    """Composite one fragment (coverage c, depth z) into tile pixel (lx, ly).

    Anti-aliased: front-to-back "under" compositing on premultiplied colour, ``buf[4i:4i+3]``
    the colour so far and ``buf[4i+3]`` the transmittance T left for what lies behind; when this
    fragment makes the pixel opaque (T < OPAQUE) it counts it in its block of ``blk`` and returns
    1, else 0. Aliased: z-buffered opaque writes. Fragments behind the head are hidden.
    """
    i = ly * tw + lx
    if has_head and z >= hd[i]:
        return 0
    j = 4 * i
    if aa:
        tr = buf[j + 3]
        if tr < OPAQUE:
            return 0
        if c > 1.0:
            c = 1.0
        wgt = tr * c
        buf[j] += wgt * r
        buf[j + 1] += wgt * g
        buf[j + 2] += wgt * b
        tr -= wgt
        buf[j + 3] = tr
        if tr < OPAQUE:
            blk[(ly // BLOCK) * nbx + lx // BLOCK] += 1
            return 1
        return 0
    if z < zb[i]:
        zb[i] = z
        buf[j] = r
        buf[j + 1] = g
        buf[j + 2] = b
        buf[j + 3] = 0.0
    return 0


@numba.njit(**INLINE)
def _hidden_by_blocks(blk, cap, nbx, tw, th, ox, oy, x0, y0, x1, y1, w):
    """True when every block the segment's bounding box touches is entirely opaque."""
    r = 0.5 * w + 1.0
    bx0 = max(int(min(x0, x1) - r) - ox, 0) // BLOCK
    bx1 = min(int(max(x0, x1) + r) - ox, tw - 1) // BLOCK
    by0 = max(int(min(y0, y1) - r) - oy, 0) // BLOCK
    by1 = min(int(max(y0, y1) + r) - oy, th - 1) // BLOCK
    for by in range(by0, by1 + 1):
        for bx in range(bx0, bx1 + 1):
            k = by * nbx + bx
            if blk[k] < cap[k]:
                return False
    return True


@numba.njit(**INLINE)
def _line(buf, zb, hd, has_head, blk, nbx, tw, th, ox, oy, x0, y0, x1, y1, z0, z1, w, r, g, b, aa):
    """Deposit one strip (centre line p0 -> p1, pixel width w <= 1) into a tile.

    ``buf`` is the tile's flat (th * tw * 4) RGBA, ``zb`` its z-buffer (aliased mode) and ``hd``
    the head depth under it, (ox, oy) the tile origin in pixels. The centre line is clipped to
    the tile and walked along its major axis one pixel column (or row) at a time; within a column
    it lies in at most two pixels, and each gets coverage = w x (length of the centre line inside
    it). Aliased mode writes the same pixels opaque, z-buffered. Fragments farther than the head
    are hidden. Returns how many pixels became opaque.
    """
    dx, dy = x1 - x0, y1 - y0
    t0, t1 = _clip(x0, y0, dx, dy, float(ox), float(oy), float(ox + tw), float(oy + th))
    if t0 >= t1:
        return 0
    length = math.sqrt(dx * dx + dy * dy)
    xmajor = abs(dx) >= abs(dy)
    if xmajor:  # u: the walk axis, v: the cross axis, both tile-local
        ua, ub, va, du, dv = x0 + t0 * dx - ox, x0 + t1 * dx - ox, y0 + t0 * dy - oy, dx, dy
        umax, vmax = tw, th
    else:
        ua, ub, va, du, dv = y0 + t0 * dy - oy, y0 + t1 * dy - oy, x0 + t0 * dx - ox, dy, dx
        umax, vmax = th, tw
    za = z0 + t0 * (z1 - z0)
    slope = dv / du
    dz = (z1 - z0) / du
    if ub < ua:  # walk in increasing u: start from the other end
        va = va + (ub - ua) * slope
        za = za + (ub - ua) * dz
        ua, ub = ub, ua
    per_u = w * length / abs(du)  # coverage per unit of u: w x (centre-line length per unit u)
    col = max(int(math.floor(ua)), 0)
    last = min(int(math.floor(ub)), umax - 1)
    opaque = 0
    c0 = max(ua, float(col))
    v0 = va + (c0 - ua) * slope
    while col <= last:
        c1 = min(ub, float(col + 1))
        v1 = va + (c1 - ua) * slope
        if c1 > c0:
            zc = za + (0.5 * (c0 + c1) - ua) * dz
            r0 = int(math.floor(v0))
            r1 = int(math.floor(v1))
            amount = (c1 - c0) * per_u
            if r0 != r1:
                f = (float(max(r0, r1)) - v0) / (v1 - v0)
                if 0 <= r1 < vmax:
                    opaque += _deposit(buf, zb, hd, has_head, blk, nbx, tw, col if xmajor else r1, r1 if xmajor else col, zc,
                                       amount * (1.0 - f), r, g, b, aa)
                amount *= f
            if 0 <= r0 < vmax:
                opaque += _deposit(buf, zb, hd, has_head, blk, nbx, tw, col if xmajor else r0, r0 if xmajor else col, zc,
                                   amount, r, g, b, aa)
        c0 = c1  # the next column starts where this one ended
        v0 = v1
        col += 1
    return opaque


def balanced_tile_order(tile_start, threads):
    """A permutation of the tiles that gives each thread's contiguous share similar work.

    numba's default (workqueue) threading layer splits a ``prange`` into equal contiguous
    chunks; dealing the tiles, heaviest first, round-robin into those chunks balances them.
    """
    load = np.diff(tile_start)
    heavy_first = np.argsort(-load, kind="stable")
    return np.ascontiguousarray(np.concatenate([heavy_first[k::threads] for k in range(threads)]), np.int64)


@numba.njit(**FAST)
def raster_tiles(seg, color_index, colors, tile_start, tile_segs, tile_order, background, head_depth, tile, aa,
                 scratch, out):
    """Rasterize binned segments tile by tile into ``out`` (H, W, 4) linear premultiplied RGBA.

    ``seg`` is :func:`project_segments`' output; segment s has colour ``colors[color_index[s]]``
    (so that branches can share their guide's shading without an (S, 3) copy); ``background`` (H, W, 4) what lies behind all hair (the shaded head, premultiplied) and
    ``head_depth`` (H, W) its depth (inf where there is no head).

    ``aa``: each tile's segments are sorted near to far and composited front to back ("under")
    with analytic coverage, the background last; a pixel stops taking fragments once its
    transmittance falls below OPAQUE, and a tile stops when all its pixels have. The result
    equals far-to-near "over" compositing up to that threshold. Otherwise: aliased 1-pixel
    lines with a z-buffer over the background. ``scratch`` is (threads, 2, most, 10) float32 with
    ``most`` >= the largest tile's segment count. Each tile is written by one thread only;
    ``tile_order`` (a permutation of the tiles, see :func:`balanced_tile_order`) spreads the
    heavy tiles over the threads' contiguous shares of the loop.
    """
    height, width = out.shape[0], out.shape[1]
    ntx = (width + tile - 1) // tile
    # per-thread scratch (threads = numba.get_num_threads()): no allocation per tile
    threads, most = scratch.shape[0], scratch.shape[2]
    key_scratch = np.empty((threads, most), np.float32)
    bucket_scratch = np.empty((threads, most), np.int32)
    order_scratch = np.empty((threads, most), np.int64)
    count_scratch = np.empty((threads, TILE_DEPTH_BUCKETS + 1), np.int64)
    for ti in numba.prange(tile_order.shape[0]):
        t = tile_order[ti]
        ty, tx = t // ntx, t % ntx
        oy, ox = ty * tile, tx * tile
        th, tw = min(tile, height - oy), min(tile, width - ox)
        npx = th * tw
        buf = np.zeros(npx * 4, np.float32)
        zb = np.full(npx, np.inf, np.float32)
        hd = np.empty(npx, np.float32)
        head_far = -np.inf  # farthest head depth in the tile (inf if some pixel has no head)
        has_head = False  # does the head cover any pixel of the tile?
        for i in range(th):
            for j in range(tw):
                d = head_depth[oy + i, ox + j]
                hd[i * tw + j] = d
                head_far = max(head_far, d)
                has_head = has_head or d < np.inf
                buf[(i * tw + j) * 4 + 3] = 1.0 if aa else -1.0  # transmittance / "nothing drawn"
        nbx, nby = (tw + BLOCK - 1) // BLOCK, (th + BLOCK - 1) // BLOCK
        blk = np.zeros(nbx * nby, np.int32)  # opaque pixels per block
        cap = np.empty(nbx * nby, np.int32)  # pixels per block
        for by in range(nby):
            for bx in range(nbx):
                cap[by * nbx + bx] = (min(BLOCK, th - by * BLOCK)) * (min(BLOCK, tw - bx * BLOCK))
        ids = tile_segs[tile_start[t]:tile_start[t + 1]]
        n = ids.shape[0]
        me = numba.get_thread_id()
        loc = scratch[me, 0]  # this thread's scratch: no allocation per tile
        # gather the tile's segments (increasing index: a streaming read), then order them
        for i in range(n):
            s = ids[i]
            for k in range(7):
                loc[i, k] = seg[s, k]
            c = color_index[s]
            for k in range(3):
                loc[i, 7 + k] = colors[c, k]
        if aa and n > 1:  # put the tile's segments in near-to-far order, contiguous for the walk below
            order = order_scratch[me]
            _near_to_far(loc, n, key_scratch[me], bucket_scratch[me], order, count_scratch[me])
            sorted_loc = scratch[me, 1]
            for i in range(n):
                for k in range(10):
                    sorted_loc[i, k] = loc[order[i], k]
            loc = sorted_loc
        opaque = 0
        for i in range(n):
            if opaque >= npx:
                break  # every pixel of the tile is opaque: nothing farther can show
            x0, y0, x1, y1 = loc[i, 0], loc[i, 1], loc[i, 2], loc[i, 3]
            z0, z1, w = loc[i, 4], loc[i, 5], loc[i, 6]
            if min(z0, z1) >= head_far:
                continue  # entirely behind the head wherever it falls in this tile
            if aa and _hidden_by_blocks(blk, cap, nbx, tw, th, ox, oy, x0, y0, x1, y1, w):
                continue  # every pixel it could touch is already opaque
            r, g, b = loc[i, 7], loc[i, 8], loc[i, 9]
            if not aa or w <= 1.0:
                opaque += _line(buf, zb, hd, has_head, blk, nbx, tw, th, ox, oy, x0, y0, x1, y1, z0, z1, w, r, g, b, aa)
            else:
                strips = int(math.ceil(w))
                dx, dy = x1 - x0, y1 - y0
                ln = math.sqrt(dx * dx + dy * dy)
                if ln == 0.0:
                    continue
                nx, ny = -dy / ln, dx / ln
                for k in range(strips):
                    off = ((k + 0.5) / strips - 0.5) * w
                    opaque += _line(buf, zb, hd, has_head, blk, nbx, tw, th, ox, oy, x0 + nx * off, y0 + ny * off, x1 + nx * off,
                                    y1 + ny * off, z0, z1, w / strips, r, g, b, aa)
        for i in range(th):
            for j in range(tw):
                p = (i * tw + j) * 4
                if aa:
                    tr = buf[p + 3]
                    for k in range(3):
                        out[oy + i, ox + j, k] = buf[p + k] + tr * background[oy + i, ox + j, k]
                    out[oy + i, ox + j, 3] = 1.0 - tr * (1.0 - background[oy + i, ox + j, 3])
                elif buf[p + 3] == 0.0:  # a hair was drawn here
                    for k in range(3):
                        out[oy + i, ox + j, k] = buf[p + k]
                    out[oy + i, ox + j, 3] = 1.0
                else:
                    for k in range(4):
                        out[oy + i, ox + j, k] = background[oy + i, ox + j, k]


@numba.njit(**FAST)
def head_ellipsoid(basis, focal, cx, cy, center, radii, light, skin_rgb, ambient, diffuse, samples,
                   out_rgba, out_depth):
    """Ray-cast the opaque ellipsoid head: ``samples`` x ``samples`` rays per pixel (box filter).

    Writes premultiplied RGBA (alpha = the fraction of rays that hit) and the nearest hit's
    camera depth (inf where fewer than half the rays hit: hair there is not hidden). Skin is Lambert-shaded: ambient + diffuse max(n.l, 0).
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
            for si in range(samples):
                for sj in range(samples):
                    px = j + (sj + 0.5) * inv_s
                    py = i + (si + 0.5) * inv_s
                    u = (px - cx) / focal
                    v = -(py - cy) / focal
                    dx = basis[3, 0] + u * basis[1, 0] + v * basis[2, 0]
                    dy = basis[3, 1] + u * basis[1, 1] + v * basis[2, 1]
                    dz = basis[3, 2] + u * basis[1, 2] + v * basis[2, 2]
                    qx, qy, qz = dx / radii[0], dy / radii[1], dz / radii[2]
                    aa = qx * qx + qy * qy + qz * qz
                    bb = ox * qx + oy * qy + oz * qz
                    disc = bb * bb - aa * cc
                    if disc < 0.0:
                        continue
                    tt = (-bb - math.sqrt(disc)) / aa
                    if tt <= 0.0:
                        continue
                    hits += 1
                    zmin = min(zmin, tt)  # ray direction has unit forward component: t is depth
                    hx, hy, hz = ox + tt * qx, oy + tt * qy, oz + tt * qz  # unit-sphere hit
                    nx, ny, nz = hx / radii[0], hy / radii[1], hz / radii[2]
                    nl = math.sqrt(nx * nx + ny * ny + nz * nz)
                    lam = max((nx * light[0] + ny * light[1] + nz * light[2]) / nl, 0.0)
                    shade = ambient + diffuse * lam
                    r += shade * skin_rgb[0]
                    g += shade * skin_rgb[1]
                    b += shade * skin_rgb[2]
            n = samples * samples
            out_rgba[i, j, 0] = r / n
            out_rgba[i, j, 1] = g / n
            out_rgba[i, j, 2] = b / n
            out_rgba[i, j, 3] = hits / n
            out_depth[i, j] = zmin if 2 * hits >= n else np.inf
