"""The data model: Head, Groom (bundles) and Strands (explicit hairs).

Data only: structure-of-arrays containers with float32 geometry, validated once at
construction and read-only afterwards. No numba, no pyvista, no pxr here.
"""

from . import limits
from .groom import DEFAULT_HAIR_WIDTH, Groom
from .head import Head
from .strands import Strands

__all__ = ["Head", "Groom", "Strands", "limits", "DEFAULT_HAIR_WIDTH"]
