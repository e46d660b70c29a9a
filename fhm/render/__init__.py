"""Rendering: camera, the paper's shading, area anti-aliasing, image output (PAPER.md §3-4).

>>> import fhm
>>> img = fhm.render.render(fhm.generate.fig1("f"), camera=fhm.render.Camera.fig1(), width=64, height=64)
>>> img.shape, img.dtype.name
((64, 64, 4), 'float32')

:func:`render` expands a Groom on the fly (screen space as the paper does, or object space),
shades every segment as a thin cylinder (ambient + specular cos^n), rasterizes sub-pixel-wide
segments with analytic area coverage composited in depth order over the ray-cast head, and
returns linear premultiplied RGBA; :func:`write_image` writes PNG, EXR or TIFF.
:class:`RenderOptions` is what ``fhm render`` draws with (its :meth:`~RenderOptions.image`: the
command's image of a file's object); ``shading="diagram"`` (:class:`DiagramShading`) draws the
paper's Fig. 1 style, dark lines of a fixed pixel width on white.
"""

from ..camera import Camera
from .image import write_image
from .options import RenderOptions
from .pipeline import raster, render
from .shading import MODELS, BundleColorShading, DiagramShading, PaperShading, PhysicalShading, Shading, ShadingModel

__all__ = ["Camera", "Shading", "PaperShading", "BundleColorShading", "DiagramShading", "PhysicalShading",
           "ShadingModel", "MODELS", "RenderOptions", "render", "raster",
           "write_image"]
