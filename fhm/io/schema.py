"""The native USD schema of fhm files (DESIGN.md "USD schema"), as one table.

Nothing else in fhm spells a primvar name: readers and writers iterate over these tables.

Native file layout::

    #usda 1.0  (metersPerUnit = 1, upAxis = "Y", defaultPrim = "Groom",
                customLayerData: fhm:schemaVersion = 1)
    def Xform "Groom"
        def Mesh "Head"           float3 fhm:ellipsoidRadii, float3 fhm:ellipsoidCenter
        def BasisCurves "Guides"  (a Groom)   or   def BasisCurves "Strands"  (per-strand baseline)

Extensions beyond DESIGN.md's listing (documented in the README): ``primvars:fhm:isGuide``
(uniform bool[]) on Strands, so that ``Strands.is_guide`` round-trips, and
``primvars:displayColor`` (uniform color3f[]) for an optional per-bundle colour.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Sdf, UsdGeom

SCHEMA_VERSION = 1
SCHEMA_VERSION_KEY = "fhm:schemaVersion"
METERS_PER_UNIT = 1.0
UP_AXIS = "Y"

ROOT = "Groom"
HEAD = "Head"
GUIDES = "Guides"
STRANDS = "Strands"

GUIDES_OF = "fhm:guidesOf"
"""Relationship on a BasisCurves prim whose curves are copies of curves of another prim.

Pipeline files (usd_exporters) hold every hair, guides included, in one prim and the guides
again in a second prim for the DCC; the second prim says ``rel fhm:guidesOf = </Groom/Hair>``
so that the generic importer reads each hair once (see :func:`fhm.io.usd.load`).
"""

ELLIPSOID_RADII = "fhm:ellipsoidRadii"
ELLIPSOID_CENTER = "fhm:ellipsoidCenter"


@dataclass(frozen=True)
class PrimvarSpec:
    """One primvar of the schema.

    field : attribute of the model class it stores
    name : primvar name (the USD attribute is ``primvars:<name>``)
    type_name : Sdf value type
    interpolation : USD interpolation token
    dtype : numpy dtype of the model array
    width : components per element (3 for vectors, 1 for scalars)
    required : whether a native file must author it
    """

    field: str
    name: str
    type_name: Sdf.ValueTypeName
    interpolation: str
    dtype: type
    width: int = 1
    required: bool = True

    @property
    def attribute(self) -> str:
        """The full USD attribute name, ``primvars:<name>``."""
        return f"primvars:{self.name}"

    @property
    def is_array(self) -> bool:
        return self.type_name.isArray


_U = UsdGeom.Tokens.uniform
_C = UsdGeom.Tokens.constant
_T = Sdf.ValueTypeNames

GROOM_PRIMVARS: tuple[PrimvarSpec, ...] = (
    PrimvarSpec("branch_count", "fhm:branchCount", _T.IntArray, _U, np.int32),
    PrimvarSpec("thickness", "fhm:thickness", _T.FloatArray, _U, np.float32),
    PrimvarSpec("randomness", "fhm:randomness", _T.FloatArray, _U, np.float32),
    PrimvarSpec("scalp_direction", "fhm:scalpDirection", _T.Normal3fArray, _U, np.float32, 3),
    PrimvarSpec("seed", "fhm:seed", _T.Int, _C, np.int32),
    PrimvarSpec("color", "displayColor", _T.Color3fArray, _U, np.float32, 3, required=False),
)
"""Primvars of the ``Guides`` prim of a Groom file."""

STRANDS_PRIMVARS: tuple[PrimvarSpec, ...] = (
    PrimvarSpec("bundle_id", "fhm:bundleId", _T.IntArray, _U, np.int32),
    PrimvarSpec("is_guide", "fhm:isGuide", _T.BoolArray, _U, np.bool_),
)
"""Primvars of the ``Strands`` prim of a per-strand baseline file (optional on foreign files)."""

SHAPE_MODES = "fhm:shapeModes"
"""``Groom.shape`` (the fractional-shape extension): uniform half[] of elementSize R x Q x 3, each
bundle's modes in (mode, knot, component) order; optional. Its rank R is :data:`SHAPE_RANK`."""
SHAPE_RANK = "fhm:shapeRank"
"""Constant int primvar: R, the number of shape modes per bundle (written with :data:`SHAPE_MODES`)."""

MODEL_ATTRIBUTE = {
    "shape": f"primvars:{SHAPE_MODES}",
    "guides": "points",
    "points": "points",
    "flat_points": "points",
    "counts": "curveVertexCounts",
    "hair_width": "widths",
    "widths": "widths",
    **{s.field: s.attribute for s in GROOM_PRIMVARS + STRANDS_PRIMVARS},
}
"""Model field -> USD attribute, to locate model validation errors in a file."""
