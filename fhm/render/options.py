"""What to render, as one value: the options every render path takes (one image, frames, tiles).

``fhm render`` builds one :class:`RenderOptions` from its arguments and hands it to whichever
path runs (:func:`fhm.render.render` here, :func:`fhm.farm.render_frames` or
:func:`fhm.farm.render_tiled` on Dask workers), so an option can never reach one path and not
another. It is a small picklable value: Dask ships it to the workers as it is.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

from ..camera import VIEWS, Camera, auto
from ..errors import ValidationError

__all__ = ["RenderOptions"]


@dataclass(frozen=True)
class RenderOptions:
    """Options of one render, whatever path draws it.

    size : image width and height in pixels.
    camera : ``"auto"`` (:func:`fhm.camera.auto`: framed on the whole object, an animation on its
        rest pose, so every frame and every tile gets the same view) or a name of
        :data:`fhm.camera.VIEWS`.
    aa, space, guides_only, translate_axis, shading : as :func:`fhm.render.render` takes them
        (``shading`` by name, :data:`fhm.render.MODELS`; ``"diagram"`` is the paper's Fig. 1 line
        drawing, :class:`fhm.render.DiagramShading`).
    line_width : draw every hair this many pixels wide, in (0, 64], whatever its real width (the
        lines of a diagram; ``fhm render --line-width PX``); None (default): the shading model's
        (1.2 for ``"diagram"``, real widths for the others). Anti-aliased drawing with the exact
        compositor only: an error with ``aa=False`` (1-pixel lines) or ``composite="binned"``.
    lights : the physical shading's directional lights, ``((x, y, z), irradiance)`` pairs
        (:attr:`fhm.render.PhysicalShading.lights`); None: its default light.
    composite : ``"exact"`` (depth-sorted, the default) or ``"binned"`` (streaming depth bins,
        :mod:`fhm.render.binned`), as :func:`fhm.render.render` takes it.

    Examples
    --------
    >>> RenderOptions(size=64, camera="fig1").camera_for(None) == Camera.fig1(64, 64)
    True
    """

    size: int = 512
    camera: str = "auto"
    aa: bool = True
    space: str = "screen"
    guides_only: bool = False
    translate_axis: tuple | None = None
    shading: str = "paper"
    lights: tuple | None = None
    composite: str = "exact"
    line_width: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.size, bool) or not isinstance(self.size, (int, np.integer)) or not 1 <= self.size <= 65536:
            raise ValidationError(f"must be an integer in [1, 65536], got {self.size!r}", attribute="size")
        if self.camera != "auto" and self.camera not in VIEWS:
            raise ValidationError(f"unknown view {self.camera!r}: use auto or one of {', '.join(VIEWS)}",
                                  attribute="camera")
        if self.space not in ("screen", "object"):
            raise ValidationError(f"must be 'screen' or 'object', got {self.space!r}", attribute="space")
        if self.translate_axis is not None:
            object.__setattr__(self, "translate_axis", tuple(float(v) for v in self.translate_axis))
        from .shading import MODELS

        if self.composite not in ("exact", "binned"):
            raise ValidationError(f"unknown compositor {self.composite!r}: use exact or binned", attribute="composite")
        if self.shading not in MODELS:
            raise ValidationError(f"unknown shading model {self.shading!r}: use one of {', '.join(MODELS)}",
                                  attribute="shading")
        if self.lights is not None:
            if self.shading != "physical":
                raise ValidationError("lights are the physical shading's (the paper's model has its one fixed light): "
                                      "give shading='physical' (--shading physical)", attribute="lights")
            lights = tuple((tuple(float(v) for v in d), float(e)) for d, e in self.lights)
            object.__setattr__(self, "lights", lights)
            self.shading_model().directional_lights()  # checks them
        if self.line_width is not None and not self.aa:
            raise ValidationError("sets the width of anti-aliased lines; aa=False (--no-aa) draws aliased 1-pixel "
                                  "lines: give one of them", attribute="line_width")
        self.shading_model()  # checks line_width's range

    def shading_model(self):
        """The shading model these options name, with their ``lights`` and ``line_width``."""
        from .shading import model

        m = model(self.shading)
        if self.lights is not None:
            m = m.with_(lights=self.lights)
        return m.with_(line_width=self.line_width) if self.line_width is not None else m

    @classmethod
    def coerce(cls, options) -> RenderOptions:
        """``options`` as RenderOptions: one already, a dict of its fields, or None (the defaults)."""
        if isinstance(options, cls):
            return options
        options = dict(options or {})
        unknown = set(options) - {f.name for f in fields(cls)}
        if unknown:
            raise ValidationError(f"unknown render options {sorted(unknown)}", attribute="options")
        return cls(**options)

    def with_(self, **changes) -> RenderOptions:
        return RenderOptions(**{**asdict(self), **changes})

    def camera_for(self, obj) -> Camera:
        """The camera these options give for ``obj`` (the object of the whole file: a Groom,
        Strands or Animation), at ``size`` x ``size``."""
        if self.camera == "auto":
            return auto(obj, self.size, self.size)
        return Camera.named(self.camera, self.size, self.size)

    def check(self, obj, source: str | None = None) -> None:
        """Raise when these options cannot apply to ``obj`` (the file's object; ``source`` names it)."""
        from ..model import Strands

        if self.guides_only and isinstance(obj, Strands):
            raise ValidationError("--guides-only needs a groom; this holds explicit strands", file=source)

    def render(self, obj, camera: Camera | None = None) -> np.ndarray:
        """Render ``obj`` (a Groom or Strands) with these options; ``camera`` overrides :meth:`camera_for`
        (a tile's camera, or the view chosen on a whole animation)."""
        from .pipeline import render

        self.check(obj)
        return render(obj, camera=camera or self.camera_for(obj), aa=self.aa, space=self.space,
                      guides_only=self.guides_only, translate_axis=self.translate_axis, shading=self.shading_model(),
                      composite=self.composite)

    def image(self, obj, frame: float | None = None, tile: tuple | None = None) -> np.ndarray:
        """The image ``fhm render`` makes of a file's object ``obj`` (a Groom, Strands or Animation):
        the camera chosen on the whole object (:meth:`camera_for`; an animation's rest pose), then
        an animation's frame at time code ``frame`` (default its first; a groom or strands is the
        same at every frame) drawn with :meth:`render`.
        ``tile`` (x0, y0, w, h) draws that tile of the image (``--tiles``): the renderer's screen tiles
        that hold it are drawn whole and the tile is cut out of them, so that its pixels are the
        untiled image's bit for bit wherever its edges lie (a screen tile cut by an edge would sort
        and composite fewer segments). One image, ``--frames``
        and ``--tiles`` (:mod:`fhm.farm`) and the report's figures (:mod:`fhm.study.figures`) all
        draw through here.

        Examples
        --------
        >>> import fhm
        >>> img = RenderOptions(size=32, shading="diagram").image(fhm.generate.fig1("b"))
        >>> img.shape, float(img[0, 0, 0])  # white paper
        ((32, 32, 4), 1.0)
        """
        from ..model import Animation

        camera = self.camera_for(obj)
        if isinstance(obj, Animation):
            obj = obj.frame(0) if frame is None else obj.frame_at_time(frame)
        if tile is None:
            return self.render(obj, camera)
        (x0, y0, w, h), (bx, by, bw, bh) = tile, _renderer_tiles(tile, camera.width, camera.height)
        return self.render(obj, camera.tile(bx, by, bw, bh))[y0 - by:y0 - by + h, x0 - bx:x0 - bx + w]


def _renderer_tiles(tile: tuple, width: int, height: int) -> tuple[int, int, int, int]:
    """(x0, y0, w, h) of the renderer's screen tiles (:data:`fhm.render._kernels.TILE`, a multiple of
    the binned compositor's) that hold ``tile`` (x0, y0, w, h) of a ``width`` x ``height`` image.

    >>> _renderer_tiles((100, 0, 50, 20), 300, 200)
    (64, 0, 128, 64)
    >>> _renderer_tiles((256, 128, 44, 72), 300, 200)
    (256, 128, 44, 72)
    """
    from ._kernels import TILE

    x0, y0, w, h = (int(v) for v in tile)
    bx, by = x0 - x0 % TILE, y0 - y0 % TILE
    return (bx, by, min(-(-(x0 + w) // TILE) * TILE, width) - bx, min(-(-(y0 + h) // TILE) * TILE, height) - by)
