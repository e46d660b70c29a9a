"""The data model: Head, Groom (bundles), Strands (explicit hairs) and Animation (moving guides).

Data only: structure-of-arrays containers with float32 geometry, validated once at
construction and read-only afterwards. No numba, no pyvista, no pxr here.
"""

from . import limits
from .animation import Animation
from .groom import DEFAULT_HAIR_WIDTH, Groom
from .head import Head
from .strands import Strands

__all__ = ["Head", "Groom", "Strands", "Animation", "limits", "DEFAULT_HAIR_WIDTH"]
