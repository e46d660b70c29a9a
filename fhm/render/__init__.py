"""Rendering: camera, shading and rasterization (PAPER.md §3).

For now only the :class:`Camera` exists; screen-space branch expansion
(:func:`fhm.generate.expand` with ``space="screen"``) needs it.
"""

from .camera import Camera

__all__ = ["Camera"]
