"""The binned compositor: hair streamed in chunks into per-tile depth bins (issue 21).

:func:`fhm.render.render` with ``composite="binned"`` (``fhm render --composite binned``; the default is
still ``"exact"``, until this one meets issue 21's speed target) draws a groom without ever
holding all of its hairs: bundles are expanded, projected, shaded and rasterised a chunk at a
time (about :data:`CHUNK_POINTS` points), and each chunk's fragments go straight into per-tile,
per-pixel depth bins (:mod:`fhm.render.binned._kernels`), composited front to back once at the end. So
memory is the bins (a fixed cost per pixel) plus one chunk, whatever the hair count, and the
work per hair stops once the pixels it falls on are opaque in front of it.

``composite="exact"`` keeps the exact depth-sorted compositor (all segments of a tile sorted
near to far): the reference the binned one is measured against.

Depth bins. Each 32 x 32 tile cuts its own depth range into ``bins`` (default :data:`BINS`)
equal bins. The range comes from a sample of the hair drawn before the chunks: each bundle's
guide and first :data:`SAMPLE_BRANCHES` branches (branch k of a bundle depends only on the
seed, the bundle and k, so these are the very hairs the chunks draw), or every k-th hair of
explicit strands; a tile no sample segment touches takes the whole sample's range, and a
fragment outside its tile's range goes into the first or the last bin. Within a bin fragments
are averaged by coverage (not ordered); across bins compositing is exact. The difference from
the exact compositor is measured in ``fhm bench render`` and tested on Figs. 5, 6 and 8.

Simplification. A bundle so dense that it is nearly opaque (optical depth above :data:`LOD_DEPTH`
across its width: at the paper's bundle size, more than about 10^6 hairs on the head) draws only
as many of its branches as reach that depth, each proportionally wider (:func:`simplification`),
so that the cost stops growing with the hair count where more hairs would not show; the paper's
grooms (44 hairs a bundle) are far below it and are drawn whole.

Determinism. The image is bit-identical whatever ``chunk_points`` and the thread count
(module notes of :mod:`fhm.render.binned._kernels`); aliased drawing (``aa=False``) is the exact
compositor's image bit for bit.

Shading. The paper's model shades only the guides (§4), once, before the chunks; a model that
shades every hair (the physical one) shades each chunk as it comes. A model's per-frame context
(the physical model's deep opacity maps) is made from all the hair when it fits in one chunk
(as the exact compositor does), else from every k-th hair with k times its width, gathered in a
first pass over the chunks (the hairs the exact compositor's maps use, k = ceil(hairs / 32768)).
"""

from __future__ import annotations

import numpy as np

from ...camera import Camera
from ...errors import ValidationError
from ...model import Groom, Strands
from .. import _kernels as K
from ..pipeline import _Hairs as _Chunk
from ..shading import Segments, ShadingModel
from . import _kernels as B

__all__ = ["BINS", "CHUNK_POINTS", "SAMPLE_BRANCHES", "ACCUMULATOR_BUDGET", "LOD_DEPTH", "LOD_OPAQUE", "accumulator_bytes",
           "render_binned", "simplification"]

BINS = 64
"""Depth bins per pixel. Frostbite's strand renderer and its re-implementations use about 32; at
32 the paper's Fig. 5 is 0.0053 RMSE from the exact compositor and Fig. 8 (frame 10) 0.0080, at
64 they are 0.0030 and 0.0047 (issue 21 asks for 0.005), at about 10% more time on the paper frame
(measured alternately; ``fhm bench render`` reports the time, ``fhm.study.accuracy`` the RMSE)."""
CHUNK_POINTS = 1 << 21
"""Points expanded, projected and rasterised at a time (about 2 million: 24 MB of points)."""
SAMPLE_BRANCHES = 4
"""Branches per bundle (besides the guide) in the sample that sets the tiles' depth ranges."""
DEPTH_MARGIN = 0.02
"""A tile's bins reach this fraction of its sample depth range beyond it, at each end."""
ACCUMULATOR_BUDGET = 2 << 30
"""Bytes the depth bins may take; an image that would need more is refused with a message."""
LOD_DEPTH = 4.0
"""Optical depth above which a bundle is drawn with fewer, wider hairs (stochastic simplification, module notes)."""
LOD_OPAQUE = 32.0
"""Optical depth a simplified bundle is drawn with at most (its transmittance e^-32 ~ 1e-14: opaque)."""
SHADOW_HAIRS = 32768
"""Hairs gathered at most for a model's context (shadow maps) when the hair comes in several chunks:
every k-th, k times as wide; the maps then take at most :data:`fhm.render.shadow.MAX_HAIRS` of them."""


def _pixel_floats(channels: int, aa: bool) -> int:
    return channels + 2 if aa else channels + 1


def accumulator_bytes(width: int, height: int, channels: int = 1, aa: bool = True, bins: int = BINS) -> int:
    """Bytes of the binned compositor's per-tile state for a ``width`` x ``height`` image."""
    ntx, nty = -(-int(width) // B.TILE), -(-int(height) // B.TILE)
    padded = (B.TILE + 2) ** 2
    return ntx * nty * padded * ((bins if aa else 1) * _pixel_floats(channels, aa) * 4 + 4 * 4)


def simplification(groom: Groom, depth: float | None = LOD_DEPTH) -> tuple[np.ndarray, np.ndarray]:
    """Branches drawn per bundle and their width factor: ``(kept (B,) int64, scale (B,) float32)``.

    A bundle of N branches spreads, at a point a distance d along its guide from the root, with a
    lateral standard deviation of about s = sqrt(thickness^2 + (randomness d)^2) per axis (its
    root offsets and rotations; each variate is truncated at 2 sigma, so the bundle is about 4 s
    wide), whatever the view. Its optical depth across that width is tau = N w / (4 s), w the hair
    width: the number of hair widths side by side over the bundle's width, at s's length-weighted
    mean over the guide. Above ``depth`` the bundle is nearly opaque and further hairs change
    almost nothing but the cost: its first ``ceil(N depth / tau)`` branches are drawn, each
    N / kept times as wide, so that its coverage is kept (Cook et al. 2007, "Stochastic
    simplification of aggregate detail"; branch k depends only on the seed, the bundle and k, so
    the first branches are an unbiased sample of all) - but at most ``LOD_OPAQUE / depth`` times
    as wide: a bundle drawn to an optical depth of :data:`LOD_OPAQUE` is as opaque as one drawn to
    any more, and the wider hairs would cost fragments in proportion to the hair count. ``depth=None`` keeps every branch, and so
    does a groom with shape modes (their spread is not in s).
    """
    n = groom.branch_count.astype(np.int64)
    if depth is None or groom.shape is not None or groom.n_bundles == 0:
        return n, np.ones(groom.n_bundles, np.float32)
    if not depth > 0:
        raise ValidationError(f"must be a positive optical depth or None, got {depth!r}", attribute="lod")
    g = groom.guides.astype(np.float64)
    d = np.linalg.norm(g - g[:, :1], axis=2)
    s = np.sqrt(groom.thickness.astype(np.float64)[:, None] ** 2
                + (groom.randomness.astype(np.float64)[:, None] * d) ** 2)
    seg = np.linalg.norm(np.diff(g, axis=1), axis=2)
    length = seg.sum(axis=1)
    mid = 0.5 * (s[:, 1:] + s[:, :-1])
    s_bar = np.where(length > 0, (mid * seg).sum(axis=1) / np.where(length > 0, length, 1.0), s[:, 0])
    w = float(groom.hair_width)
    s_bar = np.maximum(s_bar, w)  # a bundle of (nearly) coincident hairs is never thinned below this
    tau = n * w / (4.0 * s_bar)
    kept = np.where(tau > depth, np.ceil(n * depth / np.maximum(tau, 1e-300)), n).astype(np.int64)
    kept = np.clip(kept, np.minimum(n, 1), n)
    # as wide as it takes to keep the bundle's coverage, but no wider than an optical depth of
    # LOD_OPAQUE needs: past it, more width only costs fragments that cannot show
    scale = np.where(kept > 0, np.minimum(n / np.maximum(kept, 1), max(LOD_OPAQUE / depth, 1.0)), 1.0)
    return kept, scale.astype(np.float32)


class _GroomSource:
    """A groom's hairs, expanded a run of whole bundles at a time (thinned by :func:`simplification`)."""

    def __init__(self, groom: Groom, camera: Camera, space: str, translate_axis, chunk_points: int,
                 lod: float | None = LOD_DEPTH) -> None:
        from ...generate import Expander

        self.groom, self.camera, self.space, self.translate_axis = groom, camera, space, translate_axis
        self.kept, self.scale = simplification(groom, lod)
        self.thinned = bool((self.kept < groom.branch_count).any())
        drawn = groom.with_(branch_count=self.kept.astype(groom.branch_count.dtype)) if self.thinned else groom
        self.expander = Expander(drawn, space, camera if space == "screen" else None, translate_axis=translate_axis)
        p = groom.points_per_guide
        self.hairs = self.kept + 1
        self.n_hairs = int(self.hairs.sum())
        self.n_points = self.n_hairs * p
        # bundles nearest first (by their guide's mean camera depth; ties in bundle order), so that
        # pixels turn opaque early and the hair behind them is dropped cheaply
        _, depth = camera.untiled().project(groom.guides.astype(np.float64))
        self.order = np.argsort(depth.mean(axis=1), kind="stable").astype(np.int64)
        # runs of whole bundles of at most chunk_points points (a bigger bundle is a run alone)
        ends = np.cumsum(self.hairs[self.order] * p)
        self.bounds = [0]
        while self.bounds[-1] < groom.n_bundles:
            b0 = self.bounds[-1]
            base = ends[b0 - 1] if b0 else 0
            b1 = int(np.searchsorted(ends, base + chunk_points, side="right"))
            self.bounds.append(max(b1, b0 + 1))

    def sample(self) -> _Chunk:
        g = self.groom
        capped = g.with_(branch_count=np.minimum(self.kept, SAMPLE_BRANCHES).astype(g.branch_count.dtype))
        return _GroomSource(capped, self.camera, self.space, self.translate_axis, 1 << 62, None).chunk(
            0, g.n_bundles, reuse=False)

    def chunks(self):
        for b0, b1 in zip(self.bounds[:-1], self.bounds[1:]):
            yield self.chunk(b0, b1)

    def chunk(self, b0: int, b1: int, reuse: bool = True) -> _Chunk:
        """Bundles b0..b1 - 1 expanded (into this thread's reusable buffers unless ``reuse`` is False)."""
        from ..pipeline import _workspace

        if not reuse:
            def _workspace(_name, shape, dtype):
                return np.empty(shape, dtype)

        g, p = self.groom, self.groom.points_per_guide
        sel = self.order[b0:b1]
        hairs = self.hairs[sel]
        n = int(hairs.sum())
        points = self.expander(sel, out=_workspace("expanded", (n, p, 3), np.float32))
        widths = _workspace("widths", (n * p,), np.float32)
        is_guide = np.zeros(n, bool)
        is_guide[np.cumsum(hairs) - hairs] = True
        if self.thinned:  # branches of a thinned bundle are wider (the guide keeps its width)
            per_hair = np.repeat(np.float32(g.hair_width) * self.scale[sel], hairs)
            per_hair[is_guide] = np.float32(g.hair_width)
            widths[:] = np.repeat(per_hair, p)
        else:
            widths.fill(g.hair_width)
        first = int(self.hairs[self.order[:b0]].sum())
        bundle_start = np.cumsum(self.hairs) - self.hairs
        index = np.repeat(bundle_start[sel] - (np.cumsum(hairs) - hairs), hairs) + np.arange(n)
        return _Chunk(points.reshape(-1, 3), widths, np.full(n, p, np.int32),
                      np.arange(0, n * p + 1, p, dtype=np.int64), np.repeat(sel.astype(np.int32), hairs), is_guide,
                      first, index)


class _StrandsSource:
    """Explicit hairs (already in memory), drawn a run of hairs at a time; a run ends only where
    the bundle changes, so that a bundle's hairs meet their guide in one run."""

    def __init__(self, strands: Strands, chunk_points: int) -> None:
        self.strands = strands
        self.n_hairs, self.n_points = strands.n_strands, strands.n_points
        off = np.asarray(strands.offsets, np.int64)
        bid = np.asarray(strands.bundle_id)
        n = len(bid)
        # hairs where a run may start: where the bundle changes, or every hair of no bundle
        cuts = np.flatnonzero((bid[1:] != bid[:-1]) | (bid[1:] < 0)) + 1 if n > 1 else np.zeros(0, np.int64)
        cuts = np.concatenate([cuts, [n]]).astype(np.int64)
        pos = off[cuts]
        self.bounds = [0]
        while self.bounds[-1] < n:
            b = self.bounds[-1]
            j = int(np.searchsorted(pos, off[b] + chunk_points, side="right")) - 1
            if j < 0 or cuts[j] <= b:  # a bundle bigger than a chunk is a run alone
                j = int(np.searchsorted(cuts, b, side="right"))
            self.bounds.append(int(cuts[j]))

    def sample(self) -> _Chunk:
        s = self.strands
        k = max(1, -(-s.n_strands // SHADOW_HAIRS))
        return self._subset(np.arange(0, s.n_strands, k))

    def _subset(self, hairs) -> _Chunk:
        s = self.strands
        counts = s.counts[hairs]
        idx = np.concatenate([np.arange(s.offsets[h], s.offsets[h + 1]) for h in hairs]) if len(hairs) else \
            np.zeros(0, np.int64)
        off = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return _Chunk(s.flat_points[idx], np.asarray(s.widths, np.float32)[idx], counts, off, s.bundle_id[hairs],
                      s.is_guide[hairs], 0, hairs)

    def chunks(self):
        s = self.strands
        widths = np.ascontiguousarray(s.widths, np.float32)
        for h0, h1 in zip(self.bounds[:-1], self.bounds[1:]):
            p0, p1 = int(s.offsets[h0]), int(s.offsets[h1])
            yield _Chunk(s.flat_points[p0:p1], widths[p0:p1], s.counts[h0:h1], s.offsets[h0:h1 + 1] - p0,
                         s.bundle_id[h0:h1], s.is_guide[h0:h1], h0, np.arange(h0, h1))


class _TipSource:
    """A groom source whose chunks have every hair's last segment cut into ``pieces``
    (:func:`fhm.render.pipeline.split_tips`, a model's ``tip_pieces``), as the exact compositor draws them."""

    def __init__(self, source: _GroomSource, pieces: int) -> None:
        self.source, self.pieces = source, int(pieces)
        self.bounds, self.n_hairs = source.bounds, source.n_hairs
        self.n_points = source.n_points + source.n_hairs * (self.pieces - 1)

    def sample(self) -> _Chunk:
        from ..pipeline import split_tips

        return split_tips(self.source.sample(), self.pieces, reuse=False)

    def chunks(self):
        from ..pipeline import split_tips

        for chunk in self.source.chunks():
            yield split_tips(chunk, self.pieces)


def _depth_bins(sample: _Chunk, camera: Camera, occluder, bins: int):
    """Each tile's depth bins, from the sample: ``(front (T, padded), scale (T,))`` float32.

    A tile's bins cover the depth range of the sample segments on it, grown by 2% at each end
    (the whole sample's range on a tile none touches): bin 0 holds what lies in front of
    ``front``, bins 1.. are ``1 / scale`` deep behind it (``front`` is per pixel in the kernels;
    here every pixel of a tile has the tile's)."""
    from ..pipeline import _chunks, _project

    w, h = camera.width, camera.height
    nt = (-(-w // B.TILE)) * (-(-h // B.TILE))
    proj, hidden = _project(sample, camera, occluder)
    z = proj[:, 2]
    ok = np.isfinite(z) & ~hidden.astype(bool)
    glo, ghi = (float(z[ok].min()), float(z[ok].max())) if ok.any() else (0.0, 1.0)
    lo, hi = np.full(nt, glo), np.full(nt, ghi)
    start, segs = K.bin_segments(proj, hidden, sample.offsets, w, h, _chunks(max(sample.n_points, 1)),
                                 shift=B.TILE_SHIFT)
    full = np.flatnonzero(np.diff(start) > 0)
    if len(segs):
        s64 = segs.astype(np.int64)
        lo[full] = np.minimum.reduceat(np.minimum(proj[s64, 2], proj[s64 + 1, 2]).astype(np.float64), start[full])
        hi[full] = np.maximum.reduceat(np.maximum(proj[s64, 2], proj[s64 + 1, 2]).astype(np.float64), start[full])
    span = np.maximum(hi - lo, 1e-6 * max(abs(ghi), 1.0))
    front = np.repeat((lo - DEPTH_MARGIN * span)[:, None], (B.TILE + 2) ** 2, axis=1)
    scale = (bins - 1) / (span * (1 + 2 * DEPTH_MARGIN))
    return np.ascontiguousarray(front, np.float32), np.ascontiguousarray(scale, np.float32)


class _State:
    """The binned compositor's per-tile state (:func:`fhm.render.binned._kernels.setup_tiles`)."""

    def __init__(self, w, h, bins, aa, px, head_depth, head_cover):
        nt = (-(-w // B.TILE)) * (-(-h // B.TILE))
        padded = (B.TILE + 2) ** 2
        self.acc = np.empty((nt, padded * (bins if aa else 1) * px), np.float32)
        self.cut = np.empty((nt, padded), np.int32)
        self.tile_cut = np.empty(nt, np.int32)
        self.since = np.zeros(nt, np.float64)
        self.hd = np.empty((nt, padded), np.float32)
        self.hv = np.empty((nt, padded), np.float32)
        self.zb = np.empty((nt, padded), np.float32)
        self.zcut = np.full((nt, B.BLOCKS * B.BLOCKS), np.inf)
        self.head_far = np.empty(nt, np.float32)
        self.head_near = np.empty(nt, np.float32)
        if head_depth is None:
            head_depth = np.full((h, w), np.inf, np.float32)
            head_cover = np.zeros((h, w), np.float32)
        B.setup_tiles(w, h, np.ascontiguousarray(head_depth, np.float32), np.ascontiguousarray(head_cover, np.float32),
                      bool(aa), bins, px, self.acc, self.cut, self.tile_cut, self.hd, self.hv, self.head_far,
                      self.head_near, self.zb)

    def arrays(self):
        return (self.acc, self.cut, self.tile_cut, self.since, self.hd, self.hv, self.head_far, self.head_near,
                self.zb, self.zcut)


def _context(shading: ShadingModel, source, occluder, single: bool):
    """The model's per-frame context, from all the hair when it is one chunk, else from every
    k-th hair (k times as wide) gathered over the chunks (none for a model without one)."""
    if type(shading).context is ShadingModel.context:
        return None, None  # the model makes no context
    if single:
        (chunk,) = list(source.chunks())
        return shading.context(chunk.flat_points, chunk.widths, chunk.offsets, occluder), chunk
    k = max(1, -(-source.n_hairs // SHADOW_HAIRS))
    pts, wid, cnt, order = [], [], [], []
    for chunk in source.chunks():
        for hh in np.flatnonzero(chunk.hair_index % k == 0):
            a, b = chunk.offsets[hh], chunk.offsets[hh + 1]
            pts.append(np.array(chunk.flat_points[a:b]))
            wid.append(chunk.widths[a:b] * np.float32(k) if k > 1 else np.array(chunk.widths[a:b]))
            cnt.append(b - a)
            order.append(chunk.hair_index[hh])
    if pts:  # in the object's own hair order, as the exact compositor makes its context
        rank = np.argsort(order, kind="stable")
        pts, wid, cnt = [pts[i] for i in rank], [wid[i] for i in rank], [cnt[i] for i in rank]
    if not pts:
        return shading.context(np.zeros((0, 3), np.float32), np.zeros(0, np.float32), np.zeros(1, np.int64),
                               occluder), None
    offsets = np.concatenate([[0], np.cumsum(cnt)]).astype(np.int64)
    return shading.context(np.concatenate(pts), np.concatenate(wid), offsets, occluder), None


def render_binned(obj, camera: Camera, shading: ShadingModel, aa: bool, space: str, guides_only: bool, head: bool,
                  head_samples: int, translate_axis, *, bins: int = BINS, chunk_points: int = CHUNK_POINTS,
                  lod: float | None = LOD_DEPTH):
    """The image of :func:`fhm.render.render` through the binned compositor (module notes); ``lod``
    is :func:`simplification`'s optical depth (None: every hair drawn)."""
    from ..pipeline import _background, _basis, _channels, _project, prepare_strands, segment_starts, split_tips

    pieces = int(getattr(shading, "tip_pieces", 1))

    bins, chunk_points = int(bins), int(chunk_points)
    if not 1 <= bins <= 256:
        raise ValidationError(f"must be 1-256 depth bins, got {bins}", attribute="bins")
    if chunk_points < 1:
        raise ValidationError(f"must be at least 1 point per chunk, got {chunk_points}", attribute="chunk_points")
    w, h = camera.width, camera.height
    channels = int(shading.channels)
    need = accumulator_bytes(w, h, channels, aa, bins)
    if need > ACCUMULATOR_BUDGET:
        raise ValidationError(f"a {w}x{h} image needs {need / 2**30:.1f} GiB of depth bins ({bins} per pixel); "
                              f"render it in tiles (fhm render --tiles) or with fewer bins", attribute="bins")
    if isinstance(obj, Groom) and not guides_only:
        if space not in ("screen", "object"):
            raise ValidationError(f"space must be 'screen' or 'object', got {space!r}", attribute="space")
        source = _GroomSource(obj, camera, space, translate_axis, chunk_points, lod)
        by_guide_table = shading.shade_branches_by_guide
        if pieces > 1 and not by_guide_table:  # (the guides' table has the guides' own segments)
            source = _TipSource(source, pieces)
    else:
        strands = prepare_strands(obj, camera=camera, space=space, guides_only=guides_only,
                                  translate_axis=translate_axis)
        if pieces > 1:
            strands = split_tips(strands, pieces, reuse=False)
        source = _StrandsSource(strands, chunk_points)
        by_guide_table = False
    occluder = obj.head if head and obj.head is not None and obj.head.is_ellipsoid else None
    bundle_color = obj.color if isinstance(obj, Groom) else None
    single = len(source.bounds) <= 2
    sample = source.sample()
    context, only = _context(shading, source, occluder, single)
    background, head_depth, head_cover = _background(obj.head if head else None, camera, shading, head_samples,
                                                     context)
    px = _pixel_floats(channels, aa)
    front, scale = _depth_bins(sample, camera, occluder, bins) if aa else (None, None)
    state = _State(w, h, bins, aa, px, head_depth, head_cover)
    if not aa:
        front, scale = state.zb, np.zeros(len(state.zb), np.float32)
    base, value_rgb = _basis(shading)
    table = None
    if by_guide_table:  # the paper's economy: shade the guides once, every chunk's hairs index them
        g = obj
        p = g.points_per_guide
        offsets = np.arange(0, g.n_bundles * p + 1, p, dtype=np.int64)
        counts = np.full(g.n_bundles, p, np.int32)
        table = _channels(shading, Segments(np.ascontiguousarray(g.guides.reshape(-1, 3), np.float32),
                                            segment_starts(counts), offsets, np.arange(g.n_bundles, dtype=np.int32),
                                            camera, bundle_color, head=occluder, context=context,
                                            is_guide=np.ones(g.n_bundles, bool)))
        within = np.minimum(np.arange(p), max(p - 2, 0)).astype(np.int32)
    elif isinstance(source, _StrandsSource):  # explicit hairs: shaded once, as the exact compositor does
        s = source.strands
        if shading.shade_branches_by_guide:
            shaded, full_index = K.guide_colors(s.counts, s.offsets, s.bundle_id, s.is_guide)
        else:
            shaded, full_index = K.own_colors(s.counts, s.offsets)
        table = _channels(shading, Segments(s.flat_points, shaded, s.offsets, s.bundle_id, camera, bundle_color,
                                            head=occluder, context=context, is_guide=s.is_guide))
    threads = K.threads()
    from ..pipeline import _WORK, _chunks, _workspace

    for chunk in ([only] if only is not None else source.chunks()):
        if chunk.n_points == 0:
            continue
        proj, hidden = _project(chunk, camera, occluder)
        if aa and shading.line_width is not None:  # a diagram's lines, as the exact compositor draws them
            proj[~np.isnan(proj[:, 0]), 3] = np.float32(shading.line_width)
        if by_guide_table:
            color_index = (np.repeat(chunk.bundle_id * np.int32(max(p - 1, 1)), p).reshape(-1, p)
                           + within).ravel()
            values = table
        elif isinstance(source, _StrandsSource):
            p0 = int(source.strands.offsets[chunk.first_hair])
            color_index = full_index[p0:p0 + chunk.n_points]
            values = table
        else:  # a model that shades every hair: this chunk's segments
            shaded, color_index = K.own_colors(chunk.counts, chunk.offsets)
            values = _channels(shading, Segments(chunk.flat_points, shaded, chunk.offsets, chunk.bundle_id, camera,
                                                 bundle_color, head=occluder, context=context,
                                                 is_guide=chunk.is_guide))
        n = chunk.n_points
        start, records, rows = K.bin_segment_records(proj, hidden, chunk.offsets, w, h, _chunks(n), color_index,
                                                     _workspace("tile_ranges", (n,), np.int64),
                                                     getattr(_WORK, "records", None), getattr(_WORK, "rows", None),
                                                     shift=B.TILE_SHIFT)
        _WORK.records, _WORK.rows = records.base, rows.base  # kept for the next chunk and render
        B.accumulate(records, rows, values, start, K.balanced_tile_order(start, threads), w, h, front, scale, bool(aa),
                     bins, px, *state.arrays())
    out = np.empty((h, w, 4), np.float32)
    B.resolve(state.acc, state.cut, bins, bool(aa), w, h, np.ascontiguousarray(background, np.float32), np.asarray(base, np.float64),
              np.ascontiguousarray(value_rgb, np.float64), np.zeros((threads, channels + 1), np.float32), out)
    return out
