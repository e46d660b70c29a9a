"""Shadows from a directional light: a deep opacity map of the hair and the head as an occluder.

A deep opacity map (Yuksel and Keyser 2008) stores, per texel of an orthographic view from the
light, the depth of the nearest hair and the optical depth of the hair behind it in ``layers``
slabs of ``layer_depth`` each: each segment deposits its projected area over the texel's area
(how much of the texel it covers). A point's transmittance towards the light is
``exp(-optical depth)`` at its depth, interpolated within its layer and bilinearly between texels,
looked up :data:`BIAS_TEXELS` texels nearer the light than the point (the shadow-map bias against
"acne": a fibre on the lit surface would otherwise take the optical depth that its neighbouring
texels hold at its depth, where the surface lies nearer the light; 1.25 texels brought the
single-scattering image of the paper head closest to Mitsuba's, masked FLIP 0.32 -> 0.24; with the
dual scattering, the sky and the skin seen by the hair, 0.6 texels does: masked FLIP 0.2134 at 1.25,
0.2116 at 1.0, 0.2109 at 0.9, 0.2100 at 0.75, 0.2094 at 0.6, 0.2095 at 0.45; TestHair1 0.0181 at all).
The ellipsoid head blocks the light analytically (a ray towards the light that meets it), with a
soft edge a fraction of a texel wide.

>>> import numpy as np, fhm
>>> groom = fhm.generate.paper(bundles=200, hairs=2000)
>>> hair = fhm.generate.expand(groom)
>>> dom = DeepOpacityMap(hair.flat_points, hair.widths, hair.offsets, light=(0, 1, 0), size=64)
>>> top, below = np.array([[0, 0.2, 0.0]]), groom.head.ellipsoid_center[None] - [0, 0.2, 0]
>>> float(dom.transmittance(top)[0]), float(dom.transmittance(below, head=groom.head)[0])
(1.0, 0.0)
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..errors import ValidationError
from . import _kernels as K

__all__ = ["DeepOpacityMap", "HairDensity", "head_visibility", "stack", "stack_packed", "sphere_directions", "BIAS_TEXELS", "MAX_HAIRS",
           "DENSITY_CELLS", "DENSITY_HAIRS"]

BIAS_TEXELS = 0.6
"""How far towards the light (in texels of the map) a point's optical depth is looked up."""

MAX_HAIRS = 4096
"""Hairs a deep opacity map is made of, at most about (see ``max_hairs``): as many as
:data:`DENSITY_HAIRS`. A quarter of the former 16384: on the paper head (76,619 hairs, every 19th
instead of every 5th, each standing for 19) the map's two passes splat a quarter of the samples, and
the physical mode's masked FLIP against the path-traced reference moved 0.2229 -> 0.2154. Other
counts measured on the same frame: 3000 0.2175, 5000 0.2103, 6000 0.2139, 8192 0.2260, 11000 0.2181,
32768 0.2221: the shadow's sampling noise (about +-0.006), no trend with the count; 4096 was not
picked for its FLIP but for the cost it shares with the density grid."""


DENSITY_CELLS = 48
"""Cells of :class:`HairDensity` along the hair's (and head's) longest extent."""

SPLAT_CHUNKS = 4
"""Chunks of hairs a :class:`HairDensity` is splatted in, in parallel (a fixed number: the grid is the
same whatever the threads)."""

DENSITY_HAIRS = 4096
"""Hairs a :class:`HairDensity` is made of, at most about (every k-th hair with k times its area, as
a deep opacity map's ``max_hairs``). Half the former 8192: the paper head's masked FLIP 0.2232 ->
0.2229, splatting half the hairs."""


def _stride(offsets, max_hairs) -> int:
    """Every how many hairs a map or grid of at most ``max_hairs`` hairs (None or 0: all) takes one."""
    hairs = len(offsets) - 1
    return max(1, -(-hairs // int(max_hairs))) if max_hairs else 1


def _sampled_bounds(points, offsets, stride: int, frame) -> tuple[np.ndarray, np.ndarray]:
    """``(lo (3,), hi (3,))``: the extent in ``frame``'s rows of the hairs a map or grid is made of (every
    ``stride``-th: the others are not in it, and a point beyond them has none of them towards the light);
    zeros without points."""
    from .hair import _kernels as HK

    bounds = np.empty((2, 3), np.float64)
    HK.strided_bounds(points, offsets, int(stride), np.ascontiguousarray(frame, np.float64), bounds)
    if not np.isfinite(bounds).all():
        return np.zeros(3), np.zeros(3)
    return bounds[0], bounds[1]


def _frame(light) -> np.ndarray:
    """(3, 3) rows u, v, d: d the direction light travels (-light), u and v spanning the map."""
    d = -np.asarray(light, np.float64)
    d /= np.linalg.norm(d)
    helper = np.array([0.0, 1.0, 0.0]) if abs(d[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(helper, d)
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(d, u), d])


class DeepOpacityMap:
    """The deep opacity map of hairs ``points``/``widths``/``offsets`` seen from ``light``.

    Parameters
    ----------
    points, widths, offsets : a Strands' flat points (M, 3), per-point diameters (M,), hair offsets (N + 1,)
    light : direction towards the light
    size : texels per side (the map covers the hair's extent across the light, plus a margin)
    layers : slabs behind each texel's nearest hair
    layer_depth : each slab's thickness (metres); default a quarter of the hair's extent along the
        light over ``layers`` (light crosses a few centimetres of a head of hair)
    head : fhm.model.Head, optional; its bounding box is included in the map's extent
    bias : metres towards the light at which :meth:`optical_depth` looks a point up (default
        :data:`BIAS_TEXELS` texels)
    max_hairs : the map is made of at most about this many hairs: of more, every k-th hair with k
        times its area (k = ceil(hairs / max_hairs); ``stride``), so its cost stops growing with
        the hair count (a bundle's hairs shadow as fewer, wider ones would, on average); None: all
    """

    def __init__(self, points, widths, offsets, light, *, size: int = 256, layers: int = 16,
                 layer_depth: float | None = None, head=None, bias: float | None = None,
                 max_hairs: int | None = MAX_HAIRS) -> None:
        if not (8 <= int(size) <= 4096 and 1 <= int(layers) <= 256):
            raise ValidationError(f"shadow map of {size} texels and {layers} layers: give 8-4096 texels, 1-256 layers",
                                  attribute="shadow_size")
        points = np.ascontiguousarray(points, np.float32)
        widths = np.ascontiguousarray(widths, np.float32)
        offsets = np.ascontiguousarray(offsets, np.int64)
        self.frame = _frame(light)
        self.size, self.layers = int(size), int(layers)
        self.stride = _stride(offsets, max_hairs)
        lo, hi = _sampled_bounds(points, offsets, self.stride, self.frame)
        if head is not None and head.is_ellipsoid:
            corners = head.ellipsoid_center + head.ellipsoid_radii * np.array(
                [[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], np.float64)
            cs = corners @ self.frame.T
            lo, hi = np.minimum(lo, cs.min(axis=0)), np.maximum(hi, cs.max(axis=0))
        extent = max(float((hi - lo)[:2].max()), 1e-6)
        margin = 0.02 * extent
        self.texel = (extent + 2 * margin) / self.size
        self.origin = (lo[0] - margin) * self.frame[0] + (lo[1] - margin) * self.frame[1]  # z measured from 0
        self.inv_texel = 1.0 / self.texel
        self.bias = float(BIAS_TEXELS * self.texel if bias is None else bias)
        depth_extent = max(float(hi[2] - lo[2]), 1e-6)
        self.layer_depth = float(layer_depth) if layer_depth else 0.25 * depth_extent / self.layers
        threads = K.threads()
        bounds = K.hair_chunks(offsets, max(1, min(4 * threads, len(offsets) // 256 + 1)))
        scratch = np.empty((threads, self.size, self.size), np.float32)
        K.dom_front(points, offsets, bounds, self.stride, self.frame, self.origin, self.inv_texel, self.size, scratch)
        self.front = np.ascontiguousarray(scratch.min(axis=0))
        del scratch
        layered = np.empty((threads, self.layers, self.size, self.size), np.float32)
        K.dom_splat(points, widths, offsets, bounds, self.stride, self.frame, self.origin, self.inv_texel, self.size, self.front,
                    self.layer_depth, layered)
        cumulative = layered.sum(axis=0)
        del layered
        for k in range(1, self.layers):  # a running sum over the layers, a texel plane at a time: np.cumsum
            np.add(cumulative[k - 1], cumulative[k], out=cumulative[k])  # along axis 0 takes 25x as long
        self.cumulative = cumulative

    def optical_depth(self, queries) -> np.ndarray:
        """(Q,) float32 optical depth of the hair between each query point (Q, 3) and the light."""
        q = np.ascontiguousarray(queries, np.float32).reshape(-1, 3)
        out = np.empty(len(q), np.float32)
        K.dom_lookup(q, self.frame, self.origin, self.inv_texel, self.front, self.cumulative, self.layer_depth,
                     self.bias, out)
        return out

    def transmittance(self, queries, *, head=None) -> np.ndarray:
        """(Q,) float32 fraction of the light reaching each query point: ``exp(-optical depth)``, times
        :func:`head_visibility` when a ``head`` is given."""
        t = np.exp(-self.optical_depth(queries))
        if head is not None and head.is_ellipsoid:
            t *= head_visibility(queries, -self.frame[2], head, soft=2.0 * self.texel)
        return t.astype(np.float32)


def _frames(maps) -> tuple:
    """``(frames (L, 3, 3), origins (L, 3), inv_texels (L,), layer_depths (L,), biases (L,))`` of ``maps``."""
    if not maps:
        return np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros(0)
    return (np.stack([m.frame for m in maps]), np.stack([m.origin for m in maps]),
            np.array([m.inv_texel for m in maps]), np.array([m.layer_depth for m in maps]),
            np.array([m.bias for m in maps]))


def stack(maps) -> tuple:
    """The deep opacity maps ``maps`` (one per light, of one size and layer count) as the stacked
    arrays the physical kernels take: ``(frames (L, 3, 3), origins (L, 3), inv_texels (L,), fronts
    (L, S, S), cumulatives (L, K, S, S), layer_depths (L,), biases (L,))``; no maps give empty stacks."""
    maps = list(maps)
    frames, origins, inv_texels, layer_depths, biases = _frames(maps)
    if not maps:
        return (frames, origins, inv_texels, np.zeros((0, 1, 1), np.float32), np.zeros((0, 1, 1, 1), np.float32),
                layer_depths, biases)
    return (frames, origins, inv_texels, np.ascontiguousarray(np.stack([m.front for m in maps])),
            np.ascontiguousarray(np.stack([m.cumulative for m in maps])), layer_depths, biases)


def stack_packed(maps) -> tuple:
    """:func:`stack` with each map's texels packed for a look-up that reads one texel's depths together:
    ``(frames, origins, inv_texels, packed (L, S, S, 1 + K), layer_depths, biases)``, ``packed[l, y, x]``
    the front depth of texel (x, y) of light l then its K cumulative optical depths (the layout of
    :func:`fhm.render.hair._kernels.dom_packed`: a texel's 17 numbers in one or two cache lines instead of
    17 lines a layer apart); no maps give empty stacks."""
    maps = list(maps)
    frames, origins, inv_texels, layer_depths, biases = _frames(maps)
    if not maps:
        return frames, origins, inv_texels, np.zeros((0, 1, 1, 2), np.float32), layer_depths, biases
    packed = np.empty((len(maps), maps[0].size, maps[0].size, maps[0].layers + 1), np.float32)
    for m, out in zip(maps, packed):  # straight from each map: no stacked copy in between
        out[..., 0] = m.front
        out[..., 1:] = m.cumulative.transpose(1, 2, 0)
    return frames, origins, inv_texels, packed, layer_depths, biases


def head_visibility(points, light, head, *, soft: float = 0.0) -> np.ndarray:
    """(Q,) float32 in [0, 1]: 1 where the ray from each point towards ``light`` misses the
    ellipsoid ``head``, 0 where it passes through it, a smooth ramp over a band ``soft`` wide (metres,
    measured across the ray at its closest approach) around the silhouette."""
    p = np.ascontiguousarray(points, np.float32).reshape(-1, 3)
    r = np.asarray(head.ellipsoid_radii, np.float64)
    light = np.asarray(light, np.float64)
    out = np.empty(len(p), np.float32)
    # the ray's closest approach to the unit sphere's centre (in the ellipsoid's unit frame); a ray
    # leaving the head behind it sees nothing, unless it starts inside (the scalp's own root points)
    K.head_visibility_kernel(p, light / np.linalg.norm(light), np.asarray(head.ellipsoid_center, np.float64), r,
                             max(soft / float(r.min()), 1e-9), out)
    return out


@lru_cache(maxsize=8)
def _sweep_order(shape: tuple, directions: bytes) -> np.ndarray:
    """(K, cells) int64: a grid's flat cell indices by decreasing projection on each direction (ties
    in index order), for :meth:`HairDensity.sweep` (kept for the next frame of the same grid)."""
    d = np.frombuffer(directions, np.float64).reshape(-1, 3)
    idx = np.indices(shape).reshape(3, -1).T.astype(np.float64)
    return np.ascontiguousarray(np.argsort(-(idx @ d.T), axis=0, kind="stable").T, np.int64)


def sphere_directions(k: int) -> np.ndarray:
    """(k, 3) float64 unit directions spread evenly over the sphere (a Fibonacci lattice: equal areas
    ``4 pi / k`` each), deterministic."""
    i = np.arange(int(k)) + 0.5
    z = 1.0 - 2.0 * i / k
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = np.pi * (1.0 + 5.0 ** 0.5) * i
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


class HairDensity:
    """The hair as a participating medium for light from every direction: a grid of extinction
    coefficients (per metre) over the hair's and the head's bounding box, :data:`DENSITY_CELLS`
    cells along its longest side.

    Each segment of length l and diameter d adds its mean projected area ``d l pi / 4`` (a thin
    cylinder averaged over isotropic directions) over the cell volume, trilinearly, so that the
    optical depth along any ray, :meth:`optical_depth`, is the expected number of fibres it crosses
    (as a deep opacity map's is along its light). It is what the physical model's environment
    light (:class:`fhm.render.shading.PhysicalShading`) sees the sky through.

    >>> import numpy as np, fhm
    >>> hair = fhm.generate.expand(fhm.generate.paper(bundles=200, hairs=2000))
    >>> grid = HairDensity(hair.flat_points, hair.widths, hair.offsets)
    >>> float(grid.optical_depth(np.array([[0.0, 5.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))[0, 0])
    0.0
    """

    def __init__(self, points, widths, offsets, *, head=None, cells: int = DENSITY_CELLS,
                 max_hairs: int | None = DENSITY_HAIRS) -> None:
        from .hair import _kernels as HK

        points = np.ascontiguousarray(points, np.float32)
        widths = np.ascontiguousarray(widths, np.float32)
        offsets = np.ascontiguousarray(offsets, np.int64)
        self.stride = _stride(offsets, max_hairs)
        lo, hi = _sampled_bounds(points, offsets, self.stride, np.eye(3))
        if head is not None and head.is_ellipsoid:
            lo = np.minimum(lo, head.ellipsoid_center - head.ellipsoid_radii)
            hi = np.maximum(hi, head.ellipsoid_center + head.ellipsoid_radii)
        extent = max(float((hi - lo).max()), 1e-6)
        self.cell = extent / int(cells)
        self.lo = lo - self.cell  # one empty cell of margin on every side
        dims = np.ceil((hi - lo) / self.cell).astype(np.int64) + 2
        parts = np.empty((SPLAT_CHUNKS, *(int(d) for d in dims)), np.float64)
        HK.density_splat(points, widths, offsets, self.stride, self.lo, 1.0 / self.cell, parts)
        self.sigma = np.ascontiguousarray(parts.sum(axis=0) / self.cell ** 3)

    def sweep(self, directions) -> np.ndarray:
        """(K, X, Y, Z) float64: the optical depth from every cell centre along each unit direction
        (K, 3) out of the grid (:func:`fhm.render.hair._kernels.sweep_optical_depth`)."""
        from .hair import _kernels as HK

        d = np.ascontiguousarray(directions, np.float64).reshape(-1, 3)
        order = _sweep_order(self.sigma.shape, d.tobytes())
        out = np.empty((len(d), *self.sigma.shape), np.float64)
        HK.sweep_optical_depth(np.ascontiguousarray(self.sigma * self.cell), order, d, out)
        return out

    def optical_depth(self, queries, directions) -> np.ndarray:
        """(Q, K) float64 optical depth from each query point (Q, 3) along each unit direction (K, 3)
        out of the grid, sampled every cell from half a cell out (a fibre does not shadow itself)."""
        from .hair import _kernels as HK

        q = np.ascontiguousarray(queries, np.float64).reshape(-1, 3)
        d = np.ascontiguousarray(directions, np.float64).reshape(-1, 3)
        out = np.empty((len(q), len(d)), np.float64)
        HK.march_kernel(self.sigma, self.lo, 1.0 / self.cell, q, d, 0.5 * self.cell, self.cell, out)
        return out
