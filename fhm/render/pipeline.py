"""The renderer: groom or strands -> (H, W, 4) float32 linear RGBA (PAPER.md §3-4).

groom -> expand (screen or object space) -> project -> shade each segment as a thin cylinder
(constant ambient + specular cos^n(alpha), branches taking their guide's shading) -> bin into
screen tiles -> rasterize with analytic area coverage, far-to-near per tile, over the ray-cast
head -> RGBA.
"""

from __future__ import annotations

import threading
from typing import NamedTuple

import numpy as np

from ..camera import Camera, auto
from ..errors import ValidationError
from ..model import Groom, Strands
from . import _kernels as K
from .shading import Segments, Shading, ShadingModel, _unit, paper_specular
from .shading import model as shading_model

__all__ = ["render", "raster", "prepare_strands", "project_segments", "shade_values", "segment_starts",
           "guide_segment_source", "split_tips"]


_WORK = threading.local()


def _workspace(name: str, shape: tuple, dtype) -> np.ndarray:
    """A scratch array reused across renders in this thread (fresh memory costs page faults:
    tens of milliseconds per frame for the paper head's 46 MB of projected segments)."""
    cache = getattr(_WORK, "arrays", None)
    if cache is None:
        cache = _WORK.arrays = {}
    size = int(np.prod(shape))
    buf = cache.get(name)
    if buf is None or buf.dtype != np.dtype(dtype) or buf.size < size:
        buf = cache[name] = np.empty(size, dtype)
    return buf[:size].reshape(shape)


def release_workspace() -> None:
    """Free this thread's reusable render buffers (the next render allocates them again)."""
    _WORK.__dict__.clear()


def segment_starts(counts: np.ndarray) -> np.ndarray:
    """(S,) int64 index of the first point of every segment of hairs with ``counts`` points."""
    counts = np.asarray(counts, np.int64)
    offsets = np.concatenate([[0], np.cumsum(counts)])
    keep = np.ones(int(offsets[-1]), bool)
    keep[offsets[1:] - 1] = False
    return np.flatnonzero(keep)


def guide_segment_source(strands: Strands) -> np.ndarray:
    """(S,) int64: for every segment, the segment whose shading it takes (its guide's, §4).

    A hair of a bundle whose guide is present (``is_guide`` and the same ``bundle_id``) with the
    same point count takes the guide's segment of the same index; every other hair (imported
    hair, bundle id -1, guides themselves) shades itself.
    """
    return K.guide_source(strands.counts, strands.offsets, strands.bundle_id, strands.is_guide)


def prepare_strands(obj, *, camera: Camera, space: str = "screen", guides_only: bool = False,
                    translate_axis=None) -> Strands:
    """The explicit hairs to draw for ``obj`` (a Groom is expanded in ``space``; see :func:`fhm.generate.expand`)."""
    if isinstance(obj, Strands):
        return obj
    if not isinstance(obj, Groom):
        raise ValidationError(f"can render a Groom or Strands, got {type(obj).__name__}")
    if guides_only:
        b = obj.n_bundles
        return Strands(obj.guides, bundle_id=np.arange(b), is_guide=np.ones(b, bool), widths=obj.hair_width,
                       head=obj.head)
    from .. import generate

    if space not in ("screen", "object"):
        raise ValidationError(f"space must be 'screen' or 'object', got {space!r}", attribute="space")
    return generate.expand(obj, space=space, camera=camera if space == "screen" else None,
                           translate_axis=translate_axis)


class _Hairs(NamedTuple):
    """The arrays of Strands that drawing reads, for hairs expanded here (already valid: no checks)."""

    flat_points: np.ndarray
    widths: np.ndarray
    counts: np.ndarray
    offsets: np.ndarray
    bundle_id: np.ndarray
    is_guide: np.ndarray
    first_hair: int = 0
    """The binned compositor's chunks (:mod:`fhm.render.binned`): the chunk's first hair in its stream,"""
    hair_index: np.ndarray | None = None
    """and each hair's index in the whole object's own order (a groom's: bundle after bundle)."""

    @property
    def n_points(self) -> int:
        return len(self.flat_points)

    @property
    def n_strands(self) -> int:
        return len(self.counts)


def _expanded(groom: Groom, camera: Camera, space: str, translate_axis) -> _Hairs:
    """The branch hairs of ``groom`` expanded into this thread's reusable buffers.

    The same hairs as :func:`prepare_strands` without building (and re-validating) a Strands:
    the groom was validated when it was made and the expansion kernels keep points finite.
    """
    from .. import generate

    if space not in ("screen", "object"):
        raise ValidationError(f"space must be 'screen' or 'object', got {space!r}", attribute="space")
    hairs = groom.branch_count.astype(np.int64) + 1
    n, p = int(hairs.sum()), groom.points_per_guide
    points = generate.expand_points(groom, space=space, camera=camera if space == "screen" else None,
                                    translate_axis=translate_axis, out=_workspace("expanded", (n, p, 3), np.float32))
    widths = _workspace("widths", (n * p,), np.float32)
    widths.fill(groom.hair_width)
    is_guide = np.zeros(n, bool)
    is_guide[np.cumsum(hairs) - hairs] = True
    return _Hairs(points.reshape(-1, 3), widths, np.full(n, p, np.int32), np.arange(0, n * p + 1, p, dtype=np.int64),
                  np.repeat(np.arange(groom.n_bundles, dtype=np.int32), hairs), is_guide)


def render(obj, camera: Camera | None = None, width: int | None = None, height: int | None = None, aa: bool = True,
           space: str = "screen", guides_only: bool = False, shading: ShadingModel | str | None = None,
           head: bool = True, head_samples: int = 2, translate_axis=None, composite: str = "exact",
           bins: int | None = None, chunk_points: int | None = None) -> np.ndarray:
    """Render a Groom or Strands to a (height, width, 4) float32 linear RGBA image.

    Parameters
    ----------
    obj : Groom or Strands
        A Groom is expanded into branch hairs on the fly in ``space`` ("screen": the paper's
        image-plane expansion for this camera; "object": view-independent 3D branches).
    camera : Camera, optional
        Default: the automatic view of ``obj`` (:func:`fhm.camera.auto`: the paper's view for the
        paper head). Drawn at its own size unless ``width`` or ``height`` is given.
    width, height : int, optional
        Image size; default the camera's (512 x 512 for the automatic camera).
    aa : bool
        True: analytic area coverage of sub-pixel-wide segments, composited far to near (§3).
        False: aliased 1-pixel lines with a z-buffer (Fig. 3, Fig. 7).
    guides_only : bool
        Draw only the guides of a Groom (Fig. 3, 4).
    shading : ShadingModel or str, optional
        A model of :mod:`fhm.render.shading` or its name (:data:`~fhm.render.shading.MODELS`:
        "paper", "bundle-color", "diagram", "physical"); default the paper's
        (:class:`~fhm.render.shading.Shading`, which documents light, gloss, colours and
        background). A model's ``line_width`` (:class:`~fhm.render.shading.DiagramShading`'s 1.2)
        draws every hair that many pixels wide instead of at its real width (anti-aliased drawing).
    head : bool
        Draw the head (ray-cast ellipsoid, ``head_samples``^2 rays per pixel) when the object has one.
    translate_axis : (3,) array_like, optional
        Passed to :func:`fhm.generate.expand`: restrict branch translation to one direction
        (Fig. 1(c), (d); :func:`fhm.generate.fig1_options`).
    composite : {"exact", "binned"}
        "exact" (default): every segment of a screen tile sorted near to far before compositing
        (memory grows with the hair count). "binned": the streaming compositor of :mod:`fhm.render.binned`: hair expanded
        and drawn a chunk at a time into ``bins`` depth bins per pixel (default 64), so memory
        does not grow with the hair count.
    bins, chunk_points : int, optional
        The binned compositor's depth bins per pixel and points per chunk (defaults
        :data:`fhm.render.binned.BINS`, :data:`fhm.render.binned.CHUNK_POINTS`); neither
        changes the image's determinism (chunk size and thread count never change it at all).

    Returns
    -------
    (H, W, 4) float32, linear RGB premultiplied by alpha; alpha is 1 where the background is opaque.
    """
    shading = shading_model(shading)
    if camera is None:
        camera = auto(obj, width or height or 512, height or width or 512)
    camera = camera.with_size(width or camera.width, height or camera.height)
    if composite == "binned":
        from . import binned

        return binned.render_binned(obj, camera, shading, aa, space, guides_only, head, head_samples, translate_axis,
                                    bins=binned.BINS if bins is None else bins,
                                    chunk_points=binned.CHUNK_POINTS if chunk_points is None else chunk_points)
    if composite != "exact":
        raise ValidationError(f"composite must be 'binned' or 'exact', got {composite!r}", attribute="composite")
    if isinstance(obj, Groom) and not guides_only:
        strands = _expanded(obj, camera, space, translate_axis)
    else:
        strands = prepare_strands(obj, camera=camera, space=space, guides_only=guides_only,
                                  translate_axis=translate_axis)
    pieces = int(getattr(shading, "tip_pieces", 1))
    if pieces > 1:
        strands = split_tips(strands, pieces)
    occluder = obj.head if head and obj.head is not None and obj.head.is_ellipsoid else None
    context = shading.context(strands.flat_points, strands.widths, strands.offsets, occluder)
    background, head_depth, head_cover = _background(obj.head if head else None, camera, shading, head_samples,
                                                     context)
    return _draw(strands, camera, shading, aa, background, head_depth, occluder,
                 bundle_color=obj.color if isinstance(obj, Groom) else None, context=context, head_cover=head_cover)


def split_tips(strands: Strands | _Hairs, pieces: int, reuse: bool = True) -> _Hairs:
    """``strands`` with the last segment of every hair cut into ``pieces`` equal segments: the
    points ``a + (b - a) j / pieces``, j = 1 .. pieces - 1, inserted between each hair's last two
    points a and b, their widths interpolated alike (a model that asks for it by its
    ``tip_pieces``: :class:`~fhm.render.shading.PhysicalShading`). Every other point, and each
    hair's bundle and guide flag (and a binned chunk's ``first_hair`` and ``hair_index``) stay as
    they are. ``reuse``: into this thread's reusable buffers (the next call overwrites them)."""
    pieces = int(pieces)
    counts = np.asarray(strands.counts, np.int64)
    offsets = np.asarray(strands.offsets, np.int64)
    points = np.asarray(strands.flat_points, np.float32)
    widths = np.broadcast_to(np.asarray(strands.widths, np.float32), (len(points),))
    n = len(counts)
    if pieces <= 1 or n == 0:
        return _Hairs(points, np.ascontiguousarray(widths), counts.astype(np.int32), offsets,
                      np.asarray(strands.bundle_id, np.int32), np.asarray(strands.is_guide, bool))
    if (counts < 2).any():
        raise ValidationError("every hair needs at least 2 points", attribute="points")
    m = len(points) + n * (pieces - 1)
    out_points = _workspace("tip_points", (m, 3), np.float32) if reuse else np.empty((m, 3), np.float32)
    out_widths = _workspace("tip_widths", (m,), np.float32) if reuse else np.empty(m, np.float32)
    K.split_tips(points, np.ascontiguousarray(widths), offsets, pieces, out_points, out_widths)
    return _Hairs(out_points, out_widths, (counts + (pieces - 1)).astype(np.int32),
                  offsets + np.arange(n + 1, dtype=np.int64) * (pieces - 1), np.asarray(strands.bundle_id, np.int32),
                  np.asarray(strands.is_guide, bool), getattr(strands, "first_hair", 0),
                  getattr(strands, "hair_index", None))


def _background(head, camera: Camera, shading: ShadingModel, samples: int, context=None):
    """``(rgba (H, W, 4), depth (H, W), cover (H, W))`` of what lies behind the hair: the background
    and the ray-cast head (its nearest depth, and the fraction of each pixel it covers)."""
    h, w = camera.height, camera.width
    if head is not None and head.is_ellipsoid:
        custom = shading.head_image(head, camera, samples, context)
        if custom is not None:
            return custom
    if head is not None and not head.is_ellipsoid and len(head.faces):  # a real head mesh, rasterised
        from .mesh_head import mesh_head_image, mesh_head_lit
        from .shading import PhysicalShading

        if isinstance(shading, PhysicalShading):  # lit by the model's lights (no hair shadows on a mesh yet)
            dirs, power = shading.directional_lights()
            return mesh_head_lit(head, camera, samples=samples, dirs=dirs, power=power, skin_rgb=shading.skin_color,
                                 environment=float(np.mean(shading.environment)),
                                 background=shading.background if shading.background is not None
                                 else shading.environment)
        return mesh_head_image(head, camera, samples=samples, light=shading.light, skin_rgb=shading.skin_color,
                               ambient=shading.skin_ambient, diffuse=shading.skin_diffuse,
                               background=shading.background)
    depth = np.full((h, w), np.inf, np.float32)
    cover = np.zeros((h, w), np.float32)
    opaque = shading.background is not None
    background = np.asarray(shading.background if opaque else (0.0, 0.0, 0.0), np.float64)
    if head is not None and head.is_ellipsoid:
        bg = np.empty((h, w, 4), np.float32)
        center, radii = head.ellipsoid_center.astype(np.float64), head.ellipsoid_radii.astype(np.float64)
        window = K.head_window(camera.basis, camera.focal_px, camera.cx, camera.cy, center, radii, w, h)
        K.head_ellipsoid(camera.basis, camera.focal_px, camera.cx, camera.cy, center, radii,
                         _unit(shading.light), np.asarray(shading.skin_color, np.float64),
                         float(shading.skin_ambient), float(shading.skin_diffuse), int(samples), background, opaque,
                         window, bg, depth, cover)
    else:
        bg = np.zeros((h, w, 4), np.float32)
        if opaque:
            bg[..., :3] = background
            bg[..., 3] = 1.0
    return bg, depth, cover


def _occluder(camera: Camera, occluder):
    """Arguments of the projection kernels for an ellipsoid head (or none)."""
    if occluder is None:
        return False, np.inf, np.zeros(3), np.ones(3), 0.0
    return (True, *K.occluder_frame(camera.basis, occluder.ellipsoid_center, occluder.ellipsoid_radii))


def _project(strands: Strands, camera: Camera, occluder=None):
    """(P, 4) projected points (x, y, z, pixel width) and (P,) hidden-by-the-head flags, reused buffers.

    A tile's camera (``camera.window``) projects in the full image's pixel frame and then moves
    the points by the tile's whole-pixel origin, so that a tile's pixels are the untiled
    render's (``fhm render --tiles``): the float32 subtraction of an integer origin is exact for
    every point no farther left of (or above) the tile than the tile's own offset.
    """
    n = strands.n_points
    proj = _workspace("proj", (n, K.PROJ_FIELDS), np.float32)
    hidden = _workspace("hidden", (n,), np.uint8)
    x0, y0 = camera.window[:2] if camera.window is not None else (0, 0)
    K.project_points(strands.flat_points, strands.widths, camera.basis, camera.focal_px, camera.cx + x0,
                     camera.cy + y0, *_occluder(camera, occluder), proj, hidden)
    if x0 or y0:
        proj[:, 0] -= np.float32(x0)
        proj[:, 1] -= np.float32(y0)
    return proj, hidden


def project_segments(strands: Strands, camera: Camera) -> np.ndarray:
    """(S, 7) float32 pixel-space segments of ``strands``: x0, y0, x1, y1, z0, z1, w (see :func:`raster`).

    Segments run between consecutive points of each hair, in hair order; w is the mean of the
    two ends' perspective-scaled widths. Segments with an end behind the camera have NaN pixels.
    """
    proj, _ = _project(strands, camera)
    a = segment_starts(strands.counts)
    return np.stack([proj[a, 0], proj[a, 1], proj[a + 1, 0], proj[a + 1, 1], proj[a, 2], proj[a + 1, 2],
                     0.5 * (proj[a, 3] + proj[a + 1, 3])], axis=1).astype(np.float32)


def shade_values(strands: Strands, camera: Camera, shading: Shading, seg_a=None) -> np.ndarray:
    """(S,) float32 specular term D = cos^n(alpha) of every segment (or of those starting at points ``seg_a``).

    A segment's colour is ``ambient * hair_color + specular * D * highlight_color`` (the paper's
    :class:`~fhm.render.shading.Shading`).
    """
    seg_a = segment_starts(strands.counts) if seg_a is None else np.asarray(seg_a, np.int64)
    return paper_specular(strands.flat_points, seg_a, camera.eye, shading.light, shading.gloss)


def _draw(strands: Strands | _Hairs, camera: Camera, shading: ShadingModel, aa: bool, background, head_depth,
          occluder=None, bundle_color=None, context=None, head_cover=None) -> np.ndarray:
    n = strands.n_points
    proj, hidden = _project(strands, camera, occluder)
    if aa and shading.line_width is not None:  # a diagram's lines: one pixel width wherever the hair is
        proj[~np.isnan(proj[:, 0]), 3] = np.float32(shading.line_width)  # NaN: behind the camera, not drawn
    ranges = _workspace("tile_ranges", (n,), np.int64)
    bounds = K.hair_chunks(strands.offsets, _chunks(n))
    counts = K.bin_count(proj, hidden, strands.offsets, bounds, camera.width, camera.height, ranges, K.TILE_SHIFT)
    if shading.shade_branches_by_guide:  # shade only the segments others copy (the guides'), §4
        shaded, color_index = K.guide_colors(strands.counts, strands.offsets, strands.bundle_id, strands.is_guide)
    else:
        shaded, color_index = K.own_colors(strands.counts, strands.offsets)
    bins = _fill(ranges, strands.offsets, bounds, camera.width, counts, proj, color_index)
    values = _channels(shading, Segments(strands.flat_points, shaded, strands.offsets, strands.bundle_id, camera,
                                         bundle_color, head=occluder, context=context, is_guide=strands.is_guide))
    base, value_rgb = _basis(shading)
    return _raster(proj, bins, color_index, values, camera.width, camera.height, background, head_depth, aa, base,
                   value_rgb, head_cover)


def _channels(shading: ShadingModel, segments: Segments) -> np.ndarray:
    """The channels of the shaded segments, checked: (max(S, 1),) float32 for a one-channel model
    (the compositor's scalar path), else (max(S, 1), C); a table row 0 always exists."""
    c = int(shading.channels)
    values = np.asarray(shading.shade(segments), np.float32).reshape(len(segments), -1)
    if values.shape[1] != c:
        raise ValidationError(f"{type(shading).__name__}.shade gave {values.shape[1]} channels per segment, "
                              f"its channels say {c}", attribute="shading")
    if not len(values):
        values = np.zeros((1, c), np.float32)
    return np.ascontiguousarray(values[:, 0] if c == 1 else values)


def _basis(shading: ShadingModel):
    """(base_rgb (3,), value_rgb): (3,) for a one-channel model, else (C, 3)."""
    c = int(shading.channels)
    base, value_rgb = shading.basis()
    base = np.asarray(base, np.float64).reshape(3)
    value_rgb = np.asarray(value_rgb, np.float64).reshape(c, 3)
    return base, np.ascontiguousarray(value_rgb[0] if c == 1 else value_rgb)


def _chunks(n_points: int) -> int:
    """How many chunks of hairs the binning passes split the work into."""
    return max(1, min(4 * K.threads(), n_points // 4096 + 1))


EXACT_RECORD_BYTES = 1 << 30
"""Largest tile lists (bytes) the exact compositor holds as records (:func:`fhm.render._kernels.bin_records`:
32 bytes an entry, read in order by the raster) rather than as segment indices (4 bytes an entry, each
looked up at random in the projected points); 1 GiB is about 2 million paper hairs (17 entries a hair). The image is the
same either way."""


def _fill(ranges, offsets, bounds, width, counts, proj, color_index):
    """The tile lists from binned ranges, in this thread's reusable buffers: ``(tile_start, segs,
    records, rows)``, the lists as records (``segs`` empty) when they fit :data:`EXACT_RECORD_BYTES`,
    else as indices (``records`` and ``rows`` empty)."""
    total = int(counts.sum())
    if total * 4 * (K.RECORD_FIELDS + 1) <= EXACT_RECORD_BYTES:
        records = _workspace("tile_records", (total, K.RECORD_FIELDS), np.float32)
        rows = _workspace("tile_rows", (total,), np.int32)
        start = K.bin_records(ranges, np.asarray(offsets, np.int64)[bounds], K.tiles_across(width, K.TILE_SHIFT),
                              counts, proj, np.ascontiguousarray(color_index, np.int32), records, rows)
        return start, np.zeros(0, np.int32), records, rows
    start, segs = K.fill_bins(ranges, offsets, bounds, width, counts, out=getattr(_WORK, "tile_segs", None))
    _WORK.tile_segs = segs.base if segs.base is not None else segs
    return start, segs, np.zeros((0, K.RECORD_FIELDS), np.float32), np.zeros(0, np.int32)


def _raster(proj, bins, color_index, values, width, height, background, head_depth, aa, base, value_rgb,
            head_cover=None):
    if background is None:
        background = np.zeros((height, width, 4), np.float32)
    if head_depth is None:
        head_depth = np.full((height, width), np.inf, np.float32)
    if head_cover is None:  # an occluder given by its depth alone covers its pixels wholly
        head_cover = np.isfinite(head_depth).astype(np.float32)
    threads = K.threads()
    start, segs, records, rows = bins
    out = np.empty((height, width, 4), np.float32)
    most = max(1, int(np.diff(start).max(initial=0)))
    values = np.ascontiguousarray(values, np.float32)  # (V,): the scalar path; (V, C): C channels
    channels = 1 if values.ndim == 1 else values.shape[1]
    value_rgb = np.ascontiguousarray(value_rgb, np.float64).reshape((3,) if values.ndim == 1 else (channels, 3))
    scratch = _workspace("raster_scratch", (threads, most, 7 + channels), np.float32)
    if values.ndim == 2:  # as C planes (views, no copy): the kernel is compiled for C channels, its loops
        # written out (the physical shading's RGB raster at 512^2, one thread: 116-117 ms against 149-150, min
        # of 8, the two in fresh processes alternated twice; the same image bit for bit)
        values = tuple(values[:, k] for k in range(channels))
    K.raster_tiles(proj, np.ascontiguousarray(color_index), values, start, segs, records, rows,
                   K.balanced_tile_order(start, threads), np.ascontiguousarray(background, np.float32),
                   np.ascontiguousarray(head_depth, np.float32), np.ascontiguousarray(head_cover, np.float32), bool(aa),
                   np.asarray(base, np.float64), value_rgb, scratch, out)
    return out


def raster(seg, seg_rgb, width: int, height: int, background=None, head_depth=None, *, aa: bool = True,
           color_index=None) -> np.ndarray:
    """Rasterize pixel-space segments: the last stage of :func:`render`, usable on its own.

    Parameters
    ----------
    seg : (S, 7) float32
        Per segment x0, y0, x1, y1 (pixels, y down), z0, z1 (depth), w (pixel width), e.g. from
        :func:`project_segments` (an eighth column, if present, is ignored). Segments are
        composited in the order of their mean depth.
    seg_rgb : (S, 3) or (C, 3) float32
        Segment colours (linear RGB), or a table of C colours indexed by ``color_index``.
    background : (H, W, 4) float32, optional
        Premultiplied RGBA behind all hair (default transparent).
    head_depth : (H, W) float32, optional
        Depth of an opaque occluder (default none): fragments at or behind it are hidden.
    color_index : (S,) int, optional
        Row of ``seg_rgb`` for each segment (default: segment s has colour ``seg_rgb[s]``).

    Returns
    -------
    (H, W, 4) float32 premultiplied RGBA: the fragments' RGB composited in one pass (three
    channels per pixel, as for any per-fragment RGB shading model).
    """
    seg = np.asarray(seg, np.float32)
    if seg.ndim != 2 or seg.shape[1] not in (7, 8):
        raise ValidationError(f"segments must be (S, 7), got {seg.shape}", attribute="seg")
    seg_rgb = np.asarray(seg_rgb, np.float32)
    if seg_rgb.ndim != 2 or seg_rgb.shape[1] != 3:
        raise ValidationError(f"colours must be (C, 3), got {seg_rgb.shape}", attribute="seg_rgb")
    n = len(seg)
    color_index = np.arange(n) if color_index is None else np.asarray(color_index, np.int64)
    if len(color_index) != n or (n and (color_index.min() < 0 or color_index.max() >= len(seg_rgb))):
        raise ValidationError("color_index must give a row of seg_rgb for every segment", attribute="color_index")
    proj = np.empty((2 * n, K.PROJ_FIELDS), np.float32)  # every segment a two-point hair
    proj[0::2, 0], proj[0::2, 1], proj[0::2, 2], proj[0::2, 3] = seg[:, 0], seg[:, 1], seg[:, 4], seg[:, 6]
    proj[1::2, 0], proj[1::2, 1], proj[1::2, 2], proj[1::2, 3] = seg[:, 2], seg[:, 3], seg[:, 5], seg[:, 6]
    hidden = np.zeros(2 * n, np.uint8)
    offsets = np.arange(0, 2 * n + 1, 2, dtype=np.int64)
    index = np.repeat(np.arange(n, dtype=np.int32), 2)
    start, records, rows = K.bin_segment_records(proj, hidden, offsets, width, height, _chunks(2 * n), index)
    bins = start, np.zeros(0, np.int32), records, rows
    values = np.ascontiguousarray(seg_rgb[color_index] if n else np.zeros((1, 3), np.float32), np.float32)
    return _raster(proj, bins, index, values, width, height, background, head_depth, aa, np.zeros(3), np.eye(3))
