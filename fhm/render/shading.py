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

A model is a frozen dataclass deriving from :class:`ShadingModel`; it also carries the head
(Lambert skin) and background parameters, which the head ray-caster reads. To add one, define
``channels``, :meth:`ShadingModel.shade` and :meth:`ShadingModel.basis`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property
from typing import ClassVar

import numpy as np

from ..camera import Camera
from . import _kernels as K

__all__ = ["ShadingModel", "Shading", "PaperShading", "BundleColorShading", "Segments", "MODELS", "model",
           "paper_specular"]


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
    """

    def __init__(self, points, seg_a, offsets, bundle_id, camera: Camera, bundle_color=None) -> None:
        self.points, self.seg_a, self.offsets = points, seg_a, offsets
        self.bundle_id, self.camera, self.bundle_color = bundle_id, camera, bundle_color

    def __len__(self) -> int:
        return len(self.seg_a)

    @cached_property
    def bundle(self) -> np.ndarray:
        """(S,) int32 bundle of each segment's hair (-1: none); computed when a model asks."""
        if len(self.seg_a) == 0:
            return np.zeros(0, np.int32)
        hair = np.searchsorted(self.offsets, self.seg_a, side="right") - 1
        return np.asarray(self.bundle_id, np.int32)[hair]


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
    """

    light: tuple = (-0.2, 0.55, 0.85)
    skin_color: tuple = (0.80, 0.58, 0.46)
    skin_ambient: float = 0.25
    skin_diffuse: float = 0.75
    background: tuple | None = (0.62, 0.66, 0.72)
    shade_branches_by_guide: bool = True

    channels: ClassVar[int] = 1
    """Channels a fragment carries: 1 for a colour affine in one scalar, 3 for RGB."""

    name: ClassVar[str] = ""

    def shade(self, segments: Segments) -> np.ndarray:
        """(S, channels) float32: the channels of every segment's fragments."""
        raise NotImplementedError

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


MODELS: dict[str, type[ShadingModel]] = {"paper": Shading, "bundle-color": BundleColorShading}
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
