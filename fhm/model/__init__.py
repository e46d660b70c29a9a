"""The data model: Head, Groom (bundles), Strands (explicit hairs) and Animation (moving guides).

:func:`load_head` (:mod:`fhm.model.mesh`) makes a Head from a mesh file (.obj, .ply, .stl; pymeshlab).

Data only: structure-of-arrays containers with float32 geometry, validated once at
construction and read-only afterwards. No numba, no pyvista, no pxr here.
"""

from . import limits
from .animation import Animation
from .groom import DEFAULT_HAIR_WIDTH, Groom
from .head import Head
from .mesh import load_head
from .strands import Strands

__all__ = ["Head", "Groom", "Strands", "Animation", "limits", "DEFAULT_HAIR_WIDTH", "load_head"]
