"""Kept for old imports: the camera lives in :mod:`fhm.camera` (``fhm.render.Camera`` is that class)."""

from ..camera import Camera

__all__ = ["Camera"]
