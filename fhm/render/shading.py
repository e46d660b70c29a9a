"""Shading models: the one home of how a hair segment gets its colour (PAPER.md §3).

A shading model turns the segments to be drawn into per-fragment *channels*, and says how a
pixel's accumulated channels become its colour. The compositor (:func:`fhm.render._kernels.raster_tiles`)
knows nothing else about shading: each fragment of coverage c deposits ``T c v`` into its pixel's
channel accumulators (T the transmittance in front of it) and leaves ``T (1 - c)``, and a pixel's
colour is ``base_rgb (1 - T) + acc @ value_rgb + T background``.

- :class:`Shading` - the paper's model (§3): constant ambient plus specular ``D = cos^n(alpha)``
  per segment, branches taking their guide's D (§4). Its per-fragment colour is affine in the one
  scalar D (``ambient hair_rgb + D specular highlight_rgb``), so it composites a single channel and
  forms colours once per pixel: the fast special case (``channels = 1``).
- :class:`BundleColorShading` - the same lighting with per-fragment RGB: each bundle's hair takes
  the groom's optional per-bundle colour (``primvars:displayColor``). Three channels, ``base_rgb``
  0 and ``value_rgb`` the identity: the general path any model with RGB per fragment takes
  (physical hair shading, tinted lobes).
- :class:`DiagramShading` - a line drawing (the paper's Fig. 1): dark lines of one fixed pixel width
  (``line_width``) on white, no highlight.

A model is a frozen dataclass deriving from :class:`ShadingModel`; it also carries the head
(Lambert skin) and background parameters, which the head ray-caster reads. To add one, define
``channels``, :meth:`ShadingModel.shade` and :meth:`ShadingModel.basis`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property, lru_cache
from typing import ClassVar

import numpy as np

from ..camera import Camera
from . import _kernels as K
from .hair import color_from_sigma_a as volume_color

__all__ = ["ShadingModel", "Shading", "PaperShading", "BundleColorShading", "DiagramShading", "PhysicalShading",
           "Segments", "MODELS", "model", "paper_specular", "volume_color", "DIAGRAM_LINE_WIDTH", "MAX_LINE_WIDTH"]

DIAGRAM_LINE_WIDTH = 1.2
"""Pixel width of :class:`DiagramShading`'s lines (``fhm render --shading diagram``; Fig. 1)."""

MAX_LINE_WIDTH = 64.0
"""Largest ``line_width`` in pixels (``fhm render --line-width``)."""


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)


class Segments:
    """The segments a model shades: segment s runs from ``points[seg_a[s]]`` to ``points[seg_a[s] + 1]``.

    Parameters
    ----------
    points : (P, 3) float32
        Every hair's points, hair after hair (``offsets`` delimit the hairs).
    seg_a : (S,) int64
        First point of each segment to shade.
    offsets : (N + 1,) int64
        Hair i is points ``offsets[i]:offsets[i + 1]``.
    bundle_id : (N,) int32
        Bundle of each hair (-1: none).
    camera : Camera
    bundle_color : (B, 3) float32 or None
        The groom's optional per-bundle colour (linear RGB).
    head : fhm.model.Head or None
        The ellipsoid head drawn with the hair (an occluder of the light), if any.
    context : object or None
        What the model's :meth:`ShadingModel.context` made for this frame (the physical model's
        deep opacity maps), or None.
    is_guide : (N,) bool or None
        Which hairs are their bundle's guide (None: not known; a model then shades every hair alone).
    """

    def __init__(self, points, seg_a, offsets, bundle_id, camera: Camera, bundle_color=None, *, head=None,
                 context=None, is_guide=None) -> None:
        self.points, self.seg_a, self.offsets = points, seg_a, offsets
        self.bundle_id, self.camera, self.bundle_color = bundle_id, camera, bundle_color
        self.head, self.context, self.is_guide = head, context, is_guide

    def __len__(self) -> int:
        return len(self.seg_a)

    @cached_property
    def bundle(self) -> np.ndarray:
        """(S,) int32 bundle of each segment's hair (-1: none); computed when a model asks."""
        if len(self.seg_a) == 0:
            return np.zeros(0, np.int32)
        counts = np.diff(np.asarray(self.offsets, np.int64))
        hair_of_point = np.repeat(np.arange(len(counts), dtype=np.int32), counts)  # O(points), no search
        return np.asarray(self.bundle_id, np.int32)[hair_of_point[self.seg_a]]


def paper_specular(points, seg_a, eye, light, gloss: float) -> np.ndarray:
    """(S,) float32 specular term ``D = cos^gloss(alpha)`` of segments ``points[a] -> points[a + 1]`` (§3).

    ``cos(alpha) = sqrt(1 - (t.h)^2)``: the normal is the half vector h of the light and the view
    (from the segment's midpoint to ``eye``) projected perpendicular to the tangent t. A
    zero-length segment gets D = 0.
    """
    seg_a = np.asarray(seg_a, np.int64)
    out = np.empty(len(seg_a), np.float32)
    K.shade_segments(points, seg_a, np.asarray(eye, np.float64), _unit(light), float(gloss), out)
    return out


@dataclass(frozen=True)
class ShadingModel:
    """Base of the shading models: the head, the background and the interface the compositor uses.

    light : direction towards the light (normalised); default from the upper front left, so that
        the highlight of hair falling over the crown forms the "angel ring" band of Fig. 5.
    skin_color, skin_ambient, skin_diffuse : the head (Lambert-shaded, opaque, linear RGB).
    background : linear RGB behind everything, or None for a transparent background.
    shade_branches_by_guide : the paper's choice (§4): a branch takes its guide's shading result
        segment by segment (only guide segments are shaded); False shades every hair by its own
        tangents, for comparison.
    line_width : None (default): every hair is drawn at its real width, perspective-scaled (an 80 um
        hair is a fraction of a pixel and deposits its area coverage). A number in (0,
        :data:`MAX_LINE_WIDTH`]: every hair is drawn that many pixels wide wherever it is, as the
        lines of a diagram (:class:`DiagramShading`; ``fhm render --line-width PX``). It sets the
        anti-aliased drawing's width only: aliased drawing (``aa=False``) is 1-pixel lines, and the
        physical model's shadows still see the real widths.
    """

    light: tuple = (-0.2, 0.55, 0.85)
    skin_color: tuple = (0.80, 0.58, 0.46)
    skin_ambient: float = 0.25
    skin_diffuse: float = 0.75
    background: tuple | None = (0.62, 0.66, 0.72)
    shade_branches_by_guide: bool = True
    line_width: float | None = None

    def __post_init__(self) -> None:
        w = self.line_width
        if w is not None:
            if isinstance(w, bool) or not isinstance(w, (int, float, np.integer, np.floating)) \
                    or not 0.0 < float(w) <= MAX_LINE_WIDTH:
                from ..errors import ValidationError

                raise ValidationError(f"must be a number of pixels in (0, {MAX_LINE_WIDTH:g}] or None, got {w!r}",
                                      attribute="line_width")
            object.__setattr__(self, "line_width", float(w))

    channels: ClassVar[int] = 1
    """Channels a fragment carries: 1 for a colour affine in one scalar, 3 for RGB."""

    name: ClassVar[str] = ""

    def shade(self, segments: Segments) -> np.ndarray:
        """(S, channels) float32: the channels of every segment's fragments."""
        raise NotImplementedError

    def context(self, points, widths, offsets, head):
        """What this model computes once per frame from all the hair before shading any of it
        (e.g. a shadow map), handed to :meth:`shade` and :meth:`head_image`; None by default."""
        return None

    def head_image(self, head, camera: Camera, samples: int, context):
        """``(rgba (H, W, 4), depth (H, W), cover (H, W))`` of the ellipsoid ``head`` over the
        background (its nearest depth, and the fraction of each pixel it covers), or None for the
        renderer's own Lambert head (the default)."""
        return None

    def basis(self) -> tuple[np.ndarray, np.ndarray]:
        """``(base_rgb (3,), value_rgb (channels, 3))`` float64: a pixel with transmittance T and
        accumulated channels acc has colour ``base_rgb (1 - T) + acc @ value_rgb + T background``."""
        raise NotImplementedError

    def with_(self, **changes) -> ShadingModel:
        """A copy with some parameters changed."""
        return replace(self, **changes)


@dataclass(frozen=True)
class Shading(ShadingModel):
    """The paper's shading model (§3): constant ambient plus specular D = cos^n(alpha), no diffuse.

    ambient : constant ambient factor applied to ``hair_color``.
    specular, gloss : highlight strength and the exponent n of D = cos^n(alpha).
    hair_color, highlight_color : linear RGB.

    A segment's colour is ``ambient hair_color + specular D highlight_color``; the compositor
    accumulates D alone (one channel). The head and background parameters are
    :class:`ShadingModel`'s.

    Examples
    --------
    >>> base, value = Shading().basis()
    >>> base.shape, value.shape
    ((3,), (1, 3))
    """

    ambient: float = 1.0
    specular: float = 1.0
    gloss: float = 250.0
    hair_color: tuple = (0.05, 0.035, 0.025)
    highlight_color: tuple = (1.0, 0.92, 0.82)

    channels: ClassVar[int] = 1
    name: ClassVar[str] = "paper"

    def shade(self, segments: Segments) -> np.ndarray:
        return paper_specular(segments.points, segments.seg_a, segments.camera.eye, self.light,
                              self.gloss).reshape(-1, 1)

    def basis(self) -> tuple[np.ndarray, np.ndarray]:
        return (float(self.ambient) * np.asarray(self.hair_color, np.float64),
                (float(self.specular) * np.asarray(self.highlight_color, np.float64)).reshape(1, 3))


PaperShading = Shading
"""The paper's model under its descriptive name."""


@dataclass(frozen=True)
class BundleColorShading(Shading):
    """The paper's lighting with per-fragment RGB: each bundle's hair takes its groom colour.

    A segment of bundle b has colour ``ambient color[b] + specular D highlight_color``, with
    ``color`` the groom's per-bundle colour (``Groom.color``, ``primvars:displayColor``), or
    ``hair_color`` for hair without one. Three channels: with no groom colour it draws the image
    of :class:`Shading` up to float rounding, through the general RGB compositing path.
    """

    channels: ClassVar[int] = 3
    name: ClassVar[str] = "bundle-color"

    def shade(self, segments: Segments) -> np.ndarray:
        d = paper_specular(segments.points, segments.seg_a, segments.camera.eye, self.light, self.gloss)
        rgb = np.empty((len(d), 3), np.float64)
        rgb[:] = np.asarray(self.hair_color, np.float64)
        colors = segments.bundle_color
        if colors is not None and len(d):
            b = segments.bundle
            known = (b >= 0) & (b < len(colors))
            rgb[known] = np.asarray(colors, np.float64)[b[known]]
        rgb *= float(self.ambient)
        rgb += d[:, None] * (float(self.specular) * np.asarray(self.highlight_color, np.float64))
        return rgb.astype(np.float32)

    def basis(self) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(3), np.eye(3)


@dataclass(frozen=True)
class DiagramShading(Shading):
    """Hair drawn as a diagram, as in the paper's Fig. 1: dark lines on white, all one pixel width.

    The paper's model (:class:`Shading`) with no highlight (``specular`` 0), near-black hair
    (``hair_color``) on a white ``background``, and every hair drawn ``line_width`` pixels wide
    (default :data:`DIAGRAM_LINE_WIDTH`) instead of its real width, so that one bundle's branches read
    as lines (a real 80 um hair seen in Fig. 1's close view is 0.07 pixel wide). The lines are
    anti-aliased; with ``aa=False`` they are aliased 1-pixel lines. ``fhm render --shading diagram``
    (``--line-width PX`` for another width).

    Examples
    --------
    >>> d = DiagramShading()
    >>> d.line_width, d.background, d.specular
    (1.2, (1.0, 1.0, 1.0), 0.0)
    """

    background: tuple | None = (1.0, 1.0, 1.0)
    hair_color: tuple = (0.02, 0.02, 0.02)
    specular: float = 0.0
    line_width: float | None = DIAGRAM_LINE_WIDTH

    name: ClassVar[str] = "diagram"


@dataclass(frozen=True)
class PhysicalShading(ShadingModel):
    """Hair that looks like hair: a physically based fibre scattering model, lit and shadowed.

    Each hair is a rough dielectric cylinder with a coloured interior, the model of Chiang et al.
    2016 (after Marschner et al. 2003; the one Mitsuba 3's ``hair`` BSDF and pbrt implement): the R,
    TT and TRT lobes and the residual, each with a longitudinal shift (the cuticle tilt ``alpha``)
    and width (``beta_m``) and an azimuthal term (``beta_n``), absorption from the melanin
    concentrations. Light comes from directional lights (by default the one ``light`` of irradiance
    ``light_irradiance`` on a plane facing it; ``lights`` gives any number) and a constant
    environment of radiance ``environment`` (also the background, as a path tracer sees it); hair
    shadows hair and the head through a deep opacity map from each light. Multiple scattering is the
    dual scattering of Zinke et al. 2008, for each light and for the environment seen through the hair
    (its density grid, from ``environment_directions`` directions, each scattered as a light): what
    arrives unscattered lit by the fibre's lobes, what the hair forward-scattered on the way (Zinke et
    al.'s global transmittance, from the light's deep opacity map or the grid) by the fibre's response
    to it spread (:func:`_forward_tables`), and what the hair about the fibre scatters back (their
    local term, A_b, where there is hair behind it). Per-bundle colour: a groom's ``displayColor`` sets that bundle's
    absorption (the colour the hair would have, by Chiang et al.'s fit), instead of the melanin.

    eumelanin, pheomelanin : melanin concentrations (Chiang et al. 2016: about 8 black, 1.3 brown,
        0.3 blonde eumelanin; pheomelanin reddens).
    beta_m, beta_n : longitudinal and azimuthal roughness in [0, 1].
    alpha : cuticle scale tilt, degrees.
    eta : refractive index of the fibre.
    light_irradiance : irradiance of the directional light (linear, white).
    lights : directional lights as ``((x, y, z), irradiance)`` pairs (direction towards the light),
        replacing ``light`` and ``light_irradiance`` when given (``--light X,Y,Z[:E]``, repeated).
    environment : radiance of the constant environment (linear RGB).
    shadows : hair shadows hair and the head (deep opacity map) when True.
    shadow_size, shadow_layers : the deep opacity map's resolution and layer count. 384 texels a side
        (the paper head's map: 1.1 mm a texel): against the path-traced reference its masked FLIP is
        0.2041 at 256, 0.2009 at 320, 0.2005 at 384, 0.2006 at 448, 0.2004 at 512 (TestHair1 0.0181
        at all five), for about 3% more time at 256 x 256.
    multiple_scattering : weight of the dual scattering's scattered terms (0: single scattering only).
    fiber_samples : quadrature points across each fibre (the offset h in [-1, 1]).
    environment_directions : the environment is seen through the hair from this many directions
        (:func:`fhm.render.shadow.sphere_directions`), each scattered as a light by the dual
        scattering of Zinke et al. 2008 (the direct fraction by the fibre, the forward-scattered rest
        spread), the hair's optical depth along each from :class:`fhm.render.shadow.HairDensity`,
        evaluated at the bundle guides' segments (each branch takes its guide's: sky light varies
        over centimetres; where the head hides the sky the fibre sees the skin, lit by the lights and
        the environment, instead); 0: the environment lights every fibre by the hair volume's colour
        (Chiang et al.'s fit) whatever hair surrounds it. The paper head's masked FLIP against the
        path-traced reference by the number of directions: 8 0.2205, 10 0.2234, 12 0.2005, 14 0.1998,
        16 0.1935, 18 0.1979, 20 0.1996, 24 0.2014, 32 0.2045, 48 0.2150. It does not converge towards
        the reference as the quadrature does (more directions score worse), so 16's lower score is the
        quadrature's error meeting the model's, not a better sky: 12 kept. Likewise the density grid
        (:data:`fhm.render.shadow.DENSITY_CELLS`: 32 0.2177, 48 0.2005, 64 0.2028, 96 0.2243) and an
        extinction by each fibre's direction (``d l sin`` of its angle to the sky direction instead of
        the isotropic ``d l pi / 4``: 0.2029) are no closer.
    tip_pieces : every hair's last segment is drawn and shaded as this many equal segments
        (:func:`fhm.render.pipeline.split_tips`; 1: as it is). A segment gets one colour, shaded at its
        midpoint; at the tips the hair volume ends and the sky a fibre sees brightens within one
        segment (1.5 cm on the paper head). Paper head against the path-traced reference, masked
        FLIP: 0.2091 (1), 0.2041 (2), 0.2040 (3), 0.2011 (4), 0.2007 (8); the shading of every
        segment at 4 points instead (composited in the segments' own depth order) gave 0.1998, and
        the sky alone at 4 points in the last segment 0.2024: the gain is at the tips, and from
        finer shading, not finer depth order (4 pieces shaded as one: 0.2088). 2 by default: each
        piece costs a segment (the physical frame's time is nearly all per segment; the paper head
        has 19 a hair, so 4 pieces add 16% of them, 2 add 5%).
    response_by_guide : a branch hair takes its bundle guide's fibre response, segment by segment
        (the paper's §4 economy, for the scattering lobes only: its shadows, head shadow and volume
        colour stay its own). Branches leave the guide by the bundle's randomness, 0.02 rad on the
        paper head, against lobes about 0.3 rad wide; False looks every segment's own up.
    """

    eumelanin: float = 1.3
    pheomelanin: float = 0.2
    beta_m: float = 0.3
    beta_n: float = 0.3
    alpha: float = 2.0
    eta: float = 1.55
    light_irradiance: float = 3.0
    lights: tuple | None = None
    environment: tuple = (0.18, 0.19, 0.21)
    background: tuple | None = (0.18, 0.19, 0.21)
    skin_ambient: float = 0.18
    skin_diffuse: float = 0.95
    shadows: bool = True
    shadow_size: int = 384
    shadow_layers: int = 16
    multiple_scattering: float = 1.0
    fiber_samples: int = 8
    response_by_guide: bool = True
    shade_branches_by_guide: bool = False
    environment_directions: int = 12
    tip_pieces: int = 2

    channels: ClassVar[int] = 3
    name: ClassVar[str] = "physical"

    def __post_init__(self) -> None:
        super().__post_init__()
        k = self.environment_directions
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= int(k) <= 256:
            from ..errors import ValidationError

            raise ValidationError(f"must be an integer in [0, 256], got {k!r}", attribute="environment_directions")
        k = self.tip_pieces
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= int(k) <= 64:
            from ..errors import ValidationError

            raise ValidationError(f"must be an integer in [1, 64], got {k!r}", attribute="tip_pieces")

    D_F: ClassVar[float] = 0.7
    """Zinke et al. 2008's forward-scattering density factor d_f (their value; 0.6 to 0.8)."""

    D_B: ClassVar[float] = 0.7
    """Zinke et al. 2008's backward-scattering density factor d_b (their value; 0.6 to 0.8)."""

    SKY_STRIDE: ClassVar[int] = 2
    """The sky is evaluated at every SKY_STRIDE-th looked-up segment of each hair (its first and last
    always), the ones between interpolated linearly from them: sky light varies over centimetres, a
    segment of the paper head is 1.5 cm. 2 halves the sky's cost (its 12 look-ups and dual-scattering
    terms per segment); the paper head's masked FLIP against the path-traced reference moved 0.2154 ->
    0.2178 (1: every segment)."""

    def absorption(self, colors=None) -> np.ndarray:
        """(K, 3) absorption coefficients: one row from the melanin, or one per row of ``colors``
        (linear RGB in (0, 1): the colour each bundle's hair should have, Chiang et al.'s fit) plus
        the melanin's row last (for hair without a colour)."""
        from . import hair

        base = np.asarray(hair.sigma_a_from_melanin(self.eumelanin, self.pheomelanin), np.float64).reshape(1, 3)
        if colors is None or not len(colors):
            return base
        c = np.clip(np.asarray(colors, np.float64), 1e-4, 1.0)
        rows = hair.sigma_a_from_color(c, self.beta_n)  # elementwise: one row per colour
        return np.concatenate([rows, base])

    def directional_lights(self) -> tuple[np.ndarray, np.ndarray]:
        """``(directions (L, 3) unit, towards each light; irradiances (L,))`` float64 of the lights
        that shine (irradiance > 0): ``lights`` when given, else ``light`` and ``light_irradiance``."""
        pairs = self.lights if self.lights is not None else ((self.light, self.light_irradiance),)
        dirs, power = [], []
        for k, pair in enumerate(pairs):
            try:
                d, e = pair
                d, e = np.asarray(d, np.float64).reshape(3), float(e)
            except (TypeError, ValueError):
                from ..errors import ValidationError

                raise ValidationError(f"must be ((x, y, z), irradiance) pairs, got {pair!r}", attribute="lights",
                                      index=k) from None
            n = float(np.linalg.norm(d))
            if not (np.isfinite(d).all() and n > 0 and np.isfinite(e) and e >= 0):
                from ..errors import ValidationError

                raise ValidationError("needs a finite non-zero direction and a finite irradiance >= 0, got "
                                      f"{tuple(d)} and {e}", attribute="lights", index=k)
            if e > 0:
                dirs.append(d / n)
                power.append(e)
        return np.asarray(dirs, np.float64).reshape(-1, 3), np.asarray(power, np.float64)

    def context(self, points, widths, offsets, head):
        if not self.shadows:
            return None
        from .shadow import DeepOpacityMap, HairDensity, sphere_directions

        maps = _Context(DeepOpacityMap(points, widths, offsets, d, size=self.shadow_size, layers=self.shadow_layers,
                                       head=head) for d in self.directional_lights()[0])
        k = int(self.environment_directions)
        if k > 0 and (np.asarray(self.environment, np.float64) > 0).any():
            maps.density = HairDensity(points, widths, offsets, head=head)
            maps.directions = sphere_directions(k)
            maps.sky = maps.density.sweep(maps.directions)
        return maps

    def head_image(self, head, camera: Camera, samples: int, context):
        from .shadow import stack

        h, w = camera.height, camera.width
        rgba = np.empty((h, w, 4), np.float32)
        depth = np.full((h, w), np.inf, np.float32)
        alpha = np.zeros((h, w), np.float32)
        center, radii = head.ellipsoid_center.astype(np.float64), head.ellipsoid_radii.astype(np.float64)
        window = K.head_window(camera.basis, camera.focal_px, camera.cx, camera.cy, center, radii, w, h)
        dirs, power = self.directional_lights()
        frames, origins, inv_texels, fronts, cumulatives, layer_depths, _ = stack(context or ())
        softs = np.array([m.texel for m in context] if context else [0.0] * len(dirs), np.float64)
        env = float(np.mean(self.environment))
        K.head_ellipsoid_lit(camera.basis, camera.focal_px, camera.cx, camera.cy, center, radii, dirs,
                             np.asarray(self.skin_color, np.float64), env, power, int(samples),
                             np.asarray(self.background if self.background is not None else self.environment,
                                        np.float64),
                             window, frames, origins, inv_texels, fronts, cumulatives, layer_depths, softs,
                             rgba, depth, alpha)
        return rgba, depth, alpha

    def shade(self, segments: Segments) -> np.ndarray:
        from .shadow import stack_packed

        seg_a = np.ascontiguousarray(segments.seg_a, np.int64)
        n = len(seg_a)
        colors = segments.bundle_color
        params = (float(self.beta_m), float(self.beta_n), float(self.alpha), float(self.eta), int(self.fiber_samples))
        sigma = self.absorption(colors)
        known = 0 if colors is None else len(colors)

        def rows_of(b):  # the absorption row of hair of bundle b: its colour's, else the melanin's (last)
            return np.where((b >= 0) & (b < known), b, known).astype(np.int32) if known else np.zeros(len(b), np.int32)

        # the fibre's response, tabulated for up to TABLES absorptions (the rows grouped by darkness);
        # the volume colour keeps each row's own absorption
        group, centres = _groups(sigma)
        tables = _fiber_tables(tuple(map(tuple, centres)), *params)
        dirs, power = self.directional_lights()
        eye = np.asarray(segments.camera.eye, np.float64)
        points = segments.points
        if self.response_by_guide and segments.is_guide is not None and n:
            counts = np.diff(np.asarray(segments.offsets, np.int64))
            looked, row_of_point = K.guide_colors(counts, np.asarray(segments.offsets, np.int64),
                                                  np.asarray(segments.bundle_id, np.int32),
                                                  np.asarray(segments.is_guide, np.bool_))
            response_row = np.ascontiguousarray(row_of_point[seg_a])
            # the looked-up segments' absorption rows (a branch takes its guide's only in its own bundle)
            hair = np.searchsorted(np.asarray(segments.offsets, np.int64), looked, side="right") - 1
            looked_index = rows_of(np.asarray(segments.bundle_id, np.int32)[hair])
        else:
            looked, response_row = seg_a, np.arange(n, dtype=np.int32)
            looked_index = rows_of(segments.bundle) if known else np.zeros(n, np.int32)
        response = np.empty((len(looked), len(dirs), 3), np.float32)
        K.fiber_responses(points, np.ascontiguousarray(looked, np.int64), eye, dirs, tables,
                          group.astype(np.int32), looked_index, response)
        maps = segments.context or ()
        head = segments.head is not None and segments.head.is_ellipsoid
        center = segments.head.ellipsoid_center.astype(np.float64) if head else np.zeros(3)
        radii = segments.head.ellipsoid_radii.astype(np.float64) if head else np.ones(3)
        # the head's soft shadow edge: two texels of the light's map (1 mm without maps), in its unit frame
        bands = np.array([max((2.0 * m.texel if maps else 1e-3) / float(radii.min()), 1e-9) for m in
                          (maps or [None] * len(dirs))], np.float64).reshape(len(dirs))
        out = np.empty((n, 3), np.float32)
        environment = np.asarray(self.environment, np.float64)
        k = int(self.environment_directions)
        sky = k > 0 and (environment > 0).any()
        from .hair import _kernels as HK

        # Zinke et al. 2008's dual scattering of each light: the parts that depend on the light's
        # direction at the looked-up segments, then each segment's own optical depth towards it
        spread = np.empty_like(response)
        K.fiber_responses(points, np.ascontiguousarray(looked, np.int64), eye, dirs,
                          _forward_tables(tuple(map(tuple, centres)), *params), group.astype(np.int32), looked_index,
                          spread)
        forward, back = _fraction_tables(tuple(map(tuple, centres)), *params)
        coef = np.empty((len(looked), len(dirs), 3, 3), np.float32)
        af = np.empty((len(looked), len(dirs), 3), np.float32)
        HK.light_rows(points, np.ascontiguousarray(looked, np.int64), eye, dirs,
                      np.ascontiguousarray(group[looked_index], np.int32), forward, back, response, spread,
                      float(self.multiple_scattering), float(self.D_F), float(self.D_B), coef, af)
        rows = self._sky(segments, looked, looked_index, group, centres, params, head, center, radii, dirs, power) \
            if sky and n else np.zeros((0, 3))
        # every segment's colour is its own (no branch copies it): the ones the head hides from the eye are
        # never drawn, and need no shading (the head shrunk by 1e-5 of itself, so that they are hidden
        # for the compositors' own test too whatever the rounding)
        basis = segments.camera.basis
        cull = head and not self.shade_branches_by_guide and K.occluder_frame(basis, center, radii)[3] > 0.0
        _, occ_o, occ_inv_r, occ_c = K.occluder_frame(basis, center, radii * (1.0 - 1e-5))
        HK.light_dual(points, seg_a, coef, af, response_row, dirs, power, *stack_packed(maps), head, center, radii, bands,
                      cull, np.ascontiguousarray(basis[0], np.float64), occ_o, occ_inv_r, float(occ_c), rows,
                      environment, float(self.D_F), out)
        if not sky and n:  # the environment scattered by the volume as a whole (its colour, Chiang et al.'s fit)
            index = rows_of(segments.bundle) if known else np.zeros(n, np.int32)  # each segment's absorption row
            out += (float(self.multiple_scattering) * volume_color(sigma, self.beta_n)[index] * environment).astype(
                np.float32)
        return out

    def _sky(self, segments, looked, looked_index, group, centres, params, head, center, radii, lights,
             power) -> np.ndarray:
        """(R, 3) float64: the environment seen through the hair (``environment_directions``) per unit
        sky radiance at the looked-up segments ``looked`` (the guides', or every one), the rows each
        segment takes by its ``response_row``. Where the head hides the sky, the hair sees the skin
        instead (:func:`fhm.render.hair._kernels.environment_guides`), lit by the ``lights`` of
        irradiance ``power`` and the environment."""
        from .hair import _kernels as HK
        from .shadow import HairDensity, sphere_directions

        ctx = segments.context
        k = int(self.environment_directions)
        if isinstance(ctx, _Context) and ctx.density is not None:
            density, dirs, sky = ctx.density, ctx.directions, ctx.sky
        else:  # no shadows: the sky unoccluded by hair (an empty grid)
            density = HairDensity(np.zeros((0, 3), np.float32), np.zeros(0, np.float32), np.zeros(1, np.int64))
            dirs = sphere_directions(k)
            sky = np.zeros((k, *density.sigma.shape))
        eye = np.asarray(segments.camera.eye, np.float64)
        every = len(looked)
        keep = _strided(np.asarray(looked, np.int64), int(self.SKY_STRIDE))
        if keep is not None:
            looked, looked_index = looked[keep], looked_index[keep]
        resp = np.empty((len(looked), k, 3), np.float32)
        K.fiber_responses(segments.points, np.ascontiguousarray(looked, np.int64), eye, dirs,
                          _environment_tables(tuple(map(tuple, centres)), *params, k), group.astype(np.int32),
                          looked_index, resp)
        forward, back = _fraction_tables(tuple(map(tuple, centres)), *params)
        band = max(density.cell / float(radii.min()), 1e-9)
        rows = np.empty((len(looked), 3), np.float64)
        opposite = np.argmin(dirs @ dirs.T, axis=1).astype(np.int64)  # the direction most nearly opposite each
        env = np.asarray(self.environment, np.float64)
        skin = np.where(env > 0, np.asarray(self.skin_color, np.float64) / np.maximum(env, 1e-300), 0.0)
        HK.environment_guides(segments.points, np.ascontiguousarray(looked, np.int64), eye, resp, dirs, opposite,
                              4.0 * np.pi / k, sky, density.lo, 1.0 / density.cell, head, center, radii, band,
                              np.ascontiguousarray(group[looked_index], np.int32), forward, back,
                              float(self.multiple_scattering), float(self.D_F), float(self.D_B), skin, float(np.mean(env)), lights, power, rows)
        if keep is None:
            return rows
        full = np.empty((every, 3), np.float64)  # the segments between, linear in their place along the hair
        for c in range(3):
            full[:, c] = np.interp(np.arange(every), keep, rows[:, c])
        return full

    def basis(self) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(3), np.eye(3)



def _strided(seg_a: np.ndarray, stride: int):
    """Indices (ascending) of every ``stride``-th of the segments ``seg_a`` (first points, in hair order)
    along each run of consecutive ones (a hair's), its first and last always; None for all of them."""
    n = len(seg_a)
    if stride <= 1 or n <= 2:
        return None
    first = np.ones(n, bool)
    first[1:] = seg_a[1:] != seg_a[:-1] + 1
    last = np.ones(n, bool)
    last[:-1] = first[1:]
    at = np.arange(n)
    pos = at - np.maximum.accumulate(np.where(first, at, 0))  # place along its hair
    return np.flatnonzero((pos % stride == 0) | last)


TABLE_SIZE = (49, 49, 97)
"""Nodes of the tabulated fibre response over theta_i, theta_o (in [-pi/2, pi/2]) and |phi_i - phi_o| (in [0, pi])."""


TABLES = 8
"""Absorptions the fibre response is tabulated for per frame: a groom's per-bundle absorptions are
grouped into this many by darkness, each group tabulated at its mean (the volume colour, which
carries most of a dark groom's colour, keeps each bundle's own)."""


def _groups(sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(group of each row (K,), centres (G, 3))``: the rows of ``sigma`` in up to :data:`TABLES`
    groups of equal count by their mean absorption, each centre its group's mean (rounded, so that
    the cache of tables sees the same centres frame after frame)."""
    k = len(sigma)
    if k <= TABLES:
        return np.arange(k), np.round(sigma, 6)
    order = np.argsort(sigma.mean(axis=1), kind="stable")
    group = np.empty(k, np.int64)
    group[order] = np.arange(k) * TABLES // k
    centres = np.stack([sigma[group == g].mean(axis=0) for g in range(TABLES)])
    return group, np.round(centres, 6)


@lru_cache(maxsize=4)
def _fiber_tables(centres: tuple, *params) -> np.ndarray:
    """(G, Ti, To, P, 3) float32: :func:`_fiber_table` of each absorption in ``centres``, stacked once
    (float32: half the memory the per-segment lookups gather from, at 1e-7 relative rounding)."""
    return np.ascontiguousarray(np.stack([_fiber_table(tuple(c), *params) for c in centres]), np.float32)


@lru_cache(maxsize=4 * TABLES)
def _fiber_table(sigma_a: tuple, beta_m: float, beta_n: float, alpha: float, eta: float, fiber_samples: int):
    """(Ti, To, P, 3) float64: the response of one fibre (:mod:`fhm.render.hair`) to a unit
    directional light on :data:`TABLE_SIZE` nodes."""
    from .hair import _kernels as HK

    ni, no, nphi = TABLE_SIZE
    edge = 0.5 * np.pi - 1e-4  # a direction along the fibre has no azimuth
    theta_i, theta_o = np.linspace(-edge, edge, ni), np.linspace(-edge, edge, no)
    phi = np.linspace(0.0, np.pi, nphi)
    tangents = np.tile(np.float32([0.0, 0.0, 1.0]), (no, 1))
    views = np.stack([np.cos(theta_o), np.zeros(no), np.sin(theta_o)], axis=1).astype(np.float32)
    ti, ph = np.meshgrid(theta_i, phi, indexing="ij")
    lights = np.stack([np.cos(ti) * np.cos(ph), np.cos(ti) * np.sin(ph), np.sin(ti)], axis=-1).reshape(-1, 3)
    out = np.empty((no, ni * nphi, 3), np.float32)
    HK.fiber_response_kernel(tangents, views, np.ascontiguousarray(lights, np.float64),
                             np.asarray(sigma_a, np.float64).reshape(1, 3), np.zeros(no, np.int32), beta_m, beta_n,
                             float(np.radians(alpha)), eta, fiber_samples, out)
    return np.ascontiguousarray(out.reshape(no, ni, nphi, 3).transpose(1, 0, 2, 3), np.float64)


class _Context(list):
    """The physical model's per-frame context: the deep opacity map of each light (the list), and
    for the environment the hair's :class:`~fhm.render.shadow.HairDensity`, the directions it is
    seen from and the optical depth along each (``density``, ``directions``, ``sky``; None without)."""

    density = None
    directions = None
    sky = None


def _table_weights():
    """Trapezoid weights of the fibre table's nodes: over theta_i times cos theta_i (Ti,), and over
    |phi| in [0, pi] times 2 (both signs of phi) (P,): ``sum w_i w_p table[i, o, p]`` integrates the
    response over the sphere of incident directions."""
    ni, _, nphi = TABLE_SIZE
    edge = 0.5 * np.pi - 1e-4
    theta, phi = np.linspace(-edge, edge, ni), np.linspace(0.0, np.pi, nphi)

    def trap(x):
        w = np.zeros_like(x)
        w[:-1] += 0.5 * np.diff(x)
        w[1:] += 0.5 * np.diff(x)
        return w

    return trap(theta) * np.cos(theta), 2.0 * trap(phi), phi


@lru_cache(maxsize=4)
def _fraction_tables(centres: tuple, *params) -> tuple[np.ndarray, np.ndarray]:
    """``(forward, back)`` (G, To, 3) float64 over theta in [-pi/2, pi/2] of each absorption: the
    fraction of the light a fibre scatters into the forward half of azimuths (``|phi| > pi/2``, Zinke
    et al. 2008's a_f), the integral of :func:`_fiber_table` over those incident directions (by
    reciprocity, what light arriving at that theta scatters), and Zinke et al.'s local back-scattering
    A_b (:func:`fhm.render.hair.back_scattering`) of a_f and the rest of the albedo, a_b."""
    from .hair import back_scattering

    w_theta, w_phi, phi = _table_weights()
    fwd, back = [], []
    for c in centres:
        t = _fiber_table(tuple(c), *params)
        albedo = np.einsum("i,iopc,p->oc", w_theta, t, w_phi)
        fwd.append(np.einsum("i,iopc,p->oc", w_theta, t, w_phi * (phi > 0.5 * np.pi)))
        back.append(back_scattering(fwd[-1], np.maximum(albedo - fwd[-1], 0.0)))
    return np.ascontiguousarray(np.stack(fwd)), np.ascontiguousarray(np.stack(back))


FORWARD_SPREAD = 0.25
"""Standard deviation (radians) over theta of the light forward-scattered on its way through the hair,
as :func:`_forward_tables` spreads it: Zinke et al. 2008's ``sigma_f^2 = n beta_f^2`` for the TT lobe
(variance 0.021 at beta_m 0.3) over n of about 3 fibres crossed. One spread for every point (theirs
grows with n), chosen from that formula, not fitted to the path-traced reference (no other value was
tried against it)."""


@lru_cache(maxsize=4)
def _forward_tables(centres: tuple, beta_m, beta_n, alpha, eta, fiber_samples) -> np.ndarray:
    """(G, Ti, To, P, 3) float32: the fibre's response to light that has been forward-scattered on its
    way, Zinke et al. 2008's ``f_s^G``: :func:`_fiber_table` averaged over the incident azimuths within
    pi/2 of the light's (forward scattering leaves light anywhere in the forward half of azimuths) and
    blurred over theta_i by a Gaussian of :data:`FORWARD_SPREAD`, scaled back to the fibre's albedo at
    every theta_o (the spread moves light, it neither adds nor removes it)."""
    from scipy.ndimage import convolve1d, gaussian_filter1d

    ni, _, nphi = TABLE_SIZE
    w_theta, w_phi, _ = _table_weights()
    half = nphi - 1  # nodes over [0, pi): the circle has 2 half of them
    out = []
    for c in centres:
        t = _fiber_table(tuple(c), beta_m, beta_n, alpha, eta, fiber_samples)
        circle = np.concatenate([t[:, :, :0:-1], t[:, :, :-1]], axis=2)  # phi = -pi + j pi / half, j < 2 half
        box = np.ones(half + 1)  # the trapezoid rule over [phi - pi/2, phi + pi/2]
        box[[0, -1]] = 0.5
        avg = convolve1d(circle, box / box.sum(), axis=2, mode="wrap")
        b = np.concatenate([avg[:, :, half:], avg[:, :, :1]], axis=2)  # back to phi in [0, pi]
        b = gaussian_filter1d(b, FORWARD_SPREAD / (np.pi / (ni - 1)), axis=0, mode="nearest")
        own = np.einsum("i,iopc,p->oc", w_theta, t, w_phi)
        spread = np.einsum("i,iopc,p->oc", w_theta, b, w_phi)
        out.append(b * (own / np.maximum(spread, 1e-300))[None, :, None, :])
    return np.ascontiguousarray(np.stack(out), np.float32)


@lru_cache(maxsize=4)
def _environment_tables(centres: tuple, beta_m, beta_n, alpha, eta, fiber_samples, k: int) -> np.ndarray:
    """(G, Ti, To, P, 3) float32: :func:`_fiber_table` of each absorption averaged about each of ``k``
    environment directions (a Gaussian over theta_i and phi of standard deviation ``sqrt(8 / k)``
    radians: twice the one whose area 2 pi sigma^2 is a direction's patch 4 pi / k), scaled back to the
    fibre's own albedo at every theta_o, so that the k directions' responses sum to the integral of the
    response over the sphere (no narrow lobe falls between them): within 4% at any fibre
    orientation for k = 12 (tests/test_physical.py), against 14% at half that width."""
    from scipy.ndimage import gaussian_filter1d

    ni, _, nphi = TABLE_SIZE
    sigma = np.sqrt(8.0 / k)
    w_theta, w_phi, _ = _table_weights()
    out = []
    for c in centres:
        t = _fiber_table(tuple(c), beta_m, beta_n, alpha, eta, fiber_samples)
        b = gaussian_filter1d(t, sigma / (np.pi / (ni - 1)), axis=0, mode="nearest")
        b = gaussian_filter1d(b, sigma / (np.pi / (nphi - 1)), axis=2, mode="reflect")
        own = np.einsum("i,iopc,p->oc", w_theta, t, w_phi)
        blurred = np.einsum("i,iopc,p->oc", w_theta, b, w_phi)
        out.append(b * (own / np.maximum(blurred, 1e-300))[None, :, None, :])
    return np.ascontiguousarray(np.stack(out), np.float32)


MODELS: dict[str, type[ShadingModel]] = {"paper": Shading, "bundle-color": BundleColorShading,
                                         "diagram": DiagramShading, "physical": PhysicalShading}
"""Shading models by name (``fhm render --shading``)."""


def model(name_or_model: str | ShadingModel | None) -> ShadingModel:
    """A shading model from its name (:data:`MODELS`), a model (returned as it is) or None (the paper's)."""
    if name_or_model is None:
        return Shading()
    if isinstance(name_or_model, ShadingModel):
        return name_or_model
    if name_or_model not in MODELS:
        from ..errors import ValidationError

        raise ValidationError(f"unknown shading model {name_or_model!r}: use one of {', '.join(MODELS)}",
                              attribute="shading")
    return MODELS[name_or_model]()
