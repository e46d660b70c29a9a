"""Numba kernels of the binned (streaming) compositor: depth bins per tile pixel (issue 21).

The exact compositor (:func:`fhm.render._kernels.raster_tiles`) needs every segment of a tile at
once, to sort them near to far. This one takes the segments in any number of chunks, in any
order of depth, and keeps per tile pixel a fixed number of depth bins instead:

- the tile's depth range ``[lo, lo + bins / scale)`` is cut into ``bins`` equal bins (a depth
  outside goes into the first or the last);
- inside a bin, fragments accumulate order-independently: the product of ``(1 - c)`` (the bin's
  transmittance), the sum of their coverages ``c`` and the coverage-weighted sums of their
  channels (:func:`fhm.render._kernels._sink_parts`);
- at the end, bins are composited front to back exactly: bin b adds ``T (1 - T_b) mean_b`` (T
  the transmittance of the bins in front, mean_b its coverage-weighted mean channels), and the
  walk stops once T < OPAQUE.

**Cut.** Every so often (after :data:`CUT_EVERY` pixels of coverage per pixel of the tile) a tile
records, per pixel, the bin at which the front-to-back transmittance first falls below OPAQUE
(:func:`_update_cut`); fragments in bins behind it are dropped, and a segment whose nearest bin
lies behind the cut of every pixel of the tile is skipped. So is one whose depth lies behind the
cut depth of every 4 x 4-pixel block its bounding box meets (:func:`_blocks_cut`: one test per
block instead of one per pixel; 10-20% of the time at 10^7 hairs, the image unchanged). Transmittances only fall as fragments
arrive (float32 products are monotonic), so the bins behind a pixel's cut at any time are behind
its final cut too, where the final walk never looks: dropping them changes nothing. The image is
therefore a function of the fragments alone, in the order they arrive per pixel, which is the
hairs' order whatever the chunk size or the thread count (each tile is one thread's, its
segments in increasing order): bit-identical across both.

Aliased drawing (``aa=False``) keeps a z-buffer per pixel across chunks instead of bins and is the
exact compositor's result bit for bit.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..._numba import FAST, PARALLEL
from .._kernels import INLINE, OPAQUE, WHOLE_SPAN, _compose, _line_aliased, _segment_aa

TILE_SHIFT = 5
TILE = 1 << TILE_SHIFT
"""Side of the binned compositor's screen tiles (pixels): 32, smaller than the exact compositor's
(:data:`fhm.render._kernels.TILE`), as every tile holds depth bins for each of its pixels and its bins
span its own depth range."""

CUT_EVERY = 8.0
"""A tile walks its pixels' bins to update their cuts after this much coverage per pixel."""


@numba.njit(**INLINE)
def _front_to_back(acc, px, bins, q, upto):
    """Transmittance in front of and through bins ``0..upto`` of pixel q, walked front to back:
    returns ``(b, T)``, b the first bin at which T < OPAQUE (``upto + 1`` if none) and T there."""
    tr = np.float32(1.0)
    npad = acc.shape[0] // (bins * px)
    for b in range(upto + 1):
        tr = tr * acc[(b * npad + q) * px]
        if tr < OPAQUE:
            return b, tr
    return upto + 1, tr


@numba.njit(**INLINE)
def _bin_of(edges, z):
    """The bin of depth z: how many of the increasing inner edges are <= z (0..len(edges))."""
    lo, hi = 0, edges.shape[0]
    while lo < hi:
        mid = (lo + hi) >> 1
        if edges[mid] <= z:
            lo = mid + 1
        else:
            hi = mid
    return lo


BLOCK = 4
"""Side (pixels) of the blocks of a tile whose farthest cut depth a segment is tested against."""
BLOCKS = TILE // BLOCK


@numba.njit(**INLINE)
def _blocks_cut(zc, tw, th, ox, oy, x0, y0, x1, y1, w, zm):
    """True when depth zm lies at or behind the cut depth of every block of the tile that the
    segment's bounding box (its centre line, widened by half its width when wider than a pixel) meets: then it lies behind the cut of every
    pixel there (``zc`` is each block's largest, recorded at the last :func:`_update_cut`; cuts
    only move nearer since), so none of its fragments could be taken."""
    r = 0.5 * w + 1e-3 if w > 1.0 else 1e-3
    bx0 = max(int(min(x0, x1) - r) - ox, 0) // BLOCK
    bx1 = min(int(max(x0, x1) + r) - ox, tw - 1) // BLOCK
    by0 = max(int(min(y0, y1) - r) - oy, 0) // BLOCK
    by1 = min(int(max(y0, y1) + r) - oy, th - 1) // BLOCK
    for by in range(by0, by1 + 1):
        for bx in range(bx0, bx1 + 1):
            if zm < zc[by * BLOCKS + bx]:
                return False
    return True


@numba.njit(**INLINE)
def _update_cut(acc, px, bins, cut, stride, tw, th, front, scale, zc):
    """Each pixel's cut (its first bin where T < OPAQUE; ``bins`` if none), returns the tile's
    largest (the nearest bin behind which nothing in the tile can show is that + 1)."""
    most = -1
    for k in range(zc.shape[0]):
        zc[k] = -np.inf
    for i in range(th):
        for j in range(tw):
            q = (i + 1) * stride + j + 1
            c = cut[q]
            if c >= 0:
                b, _ = _front_to_back(acc, px, bins, q, min(c, bins - 1))
                c = min(c, b)
                cut[q] = c
            most = max(most, c)
            # the pixel's cut depth: a segment at or behind it goes into a bin behind its cut
            # (0.01 of a bin of margin for rounding); none while its last bin is still open
            z = np.inf if c >= bins - 1 else np.float64(front[q]) + (c + 0.01) / np.float64(scale)
            k = (i // BLOCK) * BLOCKS + j // BLOCK
            zc[k] = max(zc[k], z)
    return most


@numba.njit(**PARALLEL)
def setup_tiles(width, height, head_depth, head_cover, aa, bins, px, acc, cut, tile_cut, hd, hv, head_far, head_near, zb):
    """Initialise the per-tile state: bins empty (T = 1), cuts open (``bins``), the padding ring
    closed (cut -1, never drawn), each tile's head depth and uncovered fraction (padded) and the
    farthest / nearest head depth in the tile (see :func:`fhm.render._kernels.raster_tiles`)."""
    ntx = (width + TILE - 1) // TILE
    nt = acc.shape[0]
    for t in numba.prange(nt):
        oy, ox = (t // ntx) * TILE, (t % ntx) * TILE
        th, tw = min(TILE, height - oy), min(TILE, width - ox)
        stride = tw + 2
        a = acc[t]
        for q in range(cut.shape[1]):
            cut[t, q] = -1
            hd[t, q] = np.inf
            hv[t, q] = 1.0
            zb[t, q] = -np.inf
        for k in range(a.shape[0]):
            a[k] = 0.0
        far, near = -np.inf, np.inf
        for i in range(th):
            for j in range(tw):
                q = (i + 1) * stride + j + 1
                d = head_depth[oy + i, ox + j]
                hd[t, q] = d
                hv[t, q] = 1.0 - head_cover[oy + i, ox + j]
                far = max(far, d if hv[t, q] <= 0.0 else np.inf)
                near = min(near, d)
                cut[t, q] = bins if aa else 0
                zb[t, q] = np.inf
                if aa:
                    for b in range(bins):
                        a[(b * cut.shape[1] + q) * px] = 1.0
                else:
                    a[q * px] = 1.0
        head_far[t] = far
        head_near[t] = near
        tile_cut[t] = bins


@numba.njit(**FAST)
def accumulate(records, rows, values, tile_start, tile_order, width, height, front, scale, aa, bins,
               px, acc, cut, tile_cut, since, hd, hv, head_far, head_near, zb, zcut):
    """Deposit one chunk's binned segments (the tile lists of ``records`` and ``rows``, see
    :func:`fhm.render._kernels.bin_records`) into the persistent per-tile state
    (:func:`setup_tiles`); entry e carries the channels ``values[rows[e]]``. A segment goes into the
    bin of its mean depth, all its fragments with it."""
    ntx = (width + TILE - 1) // TILE
    for ti in numba.prange(tile_order.shape[0]):
        t = tile_order[ti]
        n = tile_start[t + 1] - tile_start[t]
        if n == 0:
            continue
        oy, ox = (t // ntx) * TILE, (t % ntx) * TILE
        th, tw = min(TILE, height - oy), min(TILE, width - ox)
        stride = tw + 2
        npx = th * tw
        a_t, c_t, hd_t, hv_t, zb_t = acc[t], cut[t], hd[t], hv[t], zb[t]
        f_t, s_t = front[t], scale[t]
        back = -np.inf  # the farthest pixel front of the tile
        for q in range(f_t.shape[0]):
            if cut[t, q] >= 0:
                back = max(back, f_t[q])
        far, near = head_far[t], head_near[t]
        for i in range(n):
            e = tile_start[t] + i
            if aa and since[t] > CUT_EVERY * npx:
                tile_cut[t] = _update_cut(a_t, px, bins, c_t, stride, tw, th, f_t, s_t, zcut[t])
                since[t] = 0.0
            x0, y0, x1, y1 = records[e, 0], records[e, 1], records[e, 2], records[e, 3]
            z0, z1 = records[e, 4], records[e, 5]
            zmin = min(z0, z1)
            if zmin >= far:
                continue  # entirely behind the head wherever it falls in this tile
            zm = 0.5 * (z0 + z1)
            if aa and min(int(math.floor((zm - back) * s_t)) + 1, bins - 1) > tile_cut[t]:
                continue  # its bin (the last for a depth behind the tile's range) is behind every pixel's cut
            w = records[e, 6]
            if aa and _blocks_cut(zcut[t], tw, th, ox, oy, x0, y0, x1, y1, w, zm):
                continue  # behind the cut in every pixel it could touch
            val = values[rows[e]]
            test_head = max(z0, z1) >= near
            if aa:
                since[t] += _segment_aa((a_t, px, bins, c_t, f_t, s_t, zm), hd_t, hv_t, test_head, stride, tw, th, ox, oy, x0, y0, x1, y1, z0, z1,
                                        w, val, WHOLE_SPAN)
            else:
                _line_aliased(a_t, px, zb_t, hd_t, hv_t, test_head, stride, tw, th, ox, oy, x0, y0, x1, y1, z0, z1,
                              val)


@numba.njit(**FAST)
def resolve(acc, cut, bins, aa, width, height, background, base_rgb, value_rgb, scratch, out):
    """The image from the per-tile state: each pixel's bins composited front to back (the walk
    stops at T < OPAQUE), then ``base_rgb (1 - T) + acc @ value_rgb + T background`` as the exact
    compositor forms it; aliased: the z-buffered pixels as they are. ``scratch`` (threads, C + 1)
    float32."""
    ntx = (width + TILE - 1) // TILE
    nt = acc.shape[0]
    channels = value_rgb.shape[0] if value_rgb.ndim == 2 else 1
    px = channels + 2 if aa else channels + 1
    for t in numba.prange(nt):
        me = numba.get_thread_id()
        oy, ox = (t // ntx) * TILE, (t % ntx) * TILE
        th, tw = min(TILE, height - oy), min(TILE, width - ox)
        stride = tw + 2
        a = acc[t]
        npad = a.shape[0] // (bins * px) if aa else 0
        pix = scratch[me]
        for i in range(th):
            for j in range(tw):
                q = (i + 1) * stride + j + 1
                if aa:
                    for k in range(channels):
                        pix[1 + k] = 0.0
                    tr = np.float32(1.0)
                    for b in range(bins):
                        base = (b * npad + q) * px
                        wsum = a[base + 1]
                        if wsum > 0.0:
                            f = tr * (1.0 - a[base]) / wsum
                            for k in range(channels):
                                pix[1 + k] += f * a[base + 2 + k]
                        tr = tr * a[base]
                        if tr < OPAQUE:
                            break
                    _compose(out, oy + i, ox + j, pix, 1, tr, base_rgb, value_rgb, background)
                else:
                    tr = a[q * px]
                    _compose(out, oy + i, ox + j, a, q * px + 1, tr, base_rgb, value_rgb, background)
                out[oy + i, ox + j, 3] = 1.0 - tr * (1.0 - background[oy + i, ox + j, 3])
