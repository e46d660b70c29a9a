"""What each consumer of a pipeline file needs: one table of targets, one table of primvars.

The writer (:mod:`usd_exporters.writer`) and the checker (:mod:`usd_exporters.checker`) both
iterate over these tables; nothing else spells a pipeline primvar name.

What the consumers do with USD hair (from their importer sources and manuals; not run here):

- **Unreal** (USDImporter ``USDGroomConversion.cpp``, ``USDGroomTranslator.cpp``): a prim with
  the ``GroomAPI`` applied schema becomes a groom asset; every BasisCurves prim below it is read;
  only primvars named ``groom_*`` are kept, of scalar type int, float, float3/vector3f,
  texCoord2f/float2, double2 or string, ``uniform`` -> per strand, ``vertex`` -> per point;
  ``widths`` are read separately and scaled by ``metersPerUnit / 0.01`` (Unreal works in cm);
  ``groom_guide`` = 1 marks simulation guides (HairAttributes.cpp names: groom_guide, groom_id,
  groom_group_id, groom_clumpid, groom_root_uv, groom_width, groom_color).
- **Blender** (``usd_reader_curve.cc``): ``linear`` -> poly curves; ``radius = width / 2`` read
  per *point* unless widths are ``constant`` (so ``uniform`` widths are misread); array primvars
  with ``uniform``/``constant`` interpolation land on the curve domain, ``vertex`` on points;
  non-array primvars are skipped.
- **Houdini** (Solaris/SOP groom tools): guides are curves with a ``rest`` point attribute
  (USD: ``vertex`` point3f primvar) and a skin mesh; widths become the ``width`` attribute.
- **usdview** (Storm): draws curves as tubes only when ``widths`` are authored; ``purpose =
  "guide"`` prims are hidden unless Display > Purpose > Guide is on.
"""

from __future__ import annotations

from dataclasses import dataclass

from pxr import Sdf, UsdGeom

from fhm.errors import FhmError
from fhm.io import schema as S

# -- prims --------------------------------------------------------------------------------------
ROOT = "Groom"
HAIR = "Hair"
GUIDES = "Guides"
HEAD = "Head"
GUIDES_OF = S.GUIDES_OF
"""Relationship on the guides prim naming the hair prim its curves are copies of (fhm.io skips it)."""

ELLIPSOID_RADII = S.ELLIPSOID_RADII
ELLIPSOID_CENTER = S.ELLIPSOID_CENTER
"""float3 attributes of an analytic head's Mesh (as in fhm's native file), in the target's frame."""

GROOM_API = "GroomAPI"
"""Unreal's applied API schema that makes a prim (and the curves below it) a groom asset."""

HAIR_WIDTH_KEY = "fhm:hairWidthMeters"
"""customData on each curves prim: the groom's hair diameter in metres (lets the checker catch
radius-for-diameter and unit mistakes in ``widths``)."""

TARGET_KEY = "fhm:exportTarget"
"""customLayerData: the target the file was written for (the checker's default target)."""

EXPORTER_KEY = "fhm:exporter"


# -- targets ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Target:
    """How one consumer wants its hair.

    name : the ``--target`` token
    meters_per_unit, up_axis : stage units and up axis
    unreal_primvars : author the ``groom_*`` primvars and apply ``GroomAPI`` on the root
    rest : author ``primvars:rest`` (vertex point3f) on the guides
    constants_as_arrays : author constant primvars (the seed) as uniform arrays (Blender skips
        non-array primvars; Houdini turns a constant into a detail attribute that its groom tools
        do not carry, so it gets the per-curve array too)
    guides_purpose : ``purpose`` of the guides prim (``"guide"`` hides them in usdview; the
        DCCs need them visible, so they keep ``"default"``)
    skin : the head mesh is part of the target's groom (Houdini's skin); informational
    """

    name: str
    meters_per_unit: float
    up_axis: str
    unreal_primvars: bool = False
    rest: bool = False
    constants_as_arrays: bool = False
    guides_purpose: str = "default"
    skin: bool = False
    summary: str = ""


TARGETS: dict[str, Target] = {
    "generic": Target("generic", 1.0, "Y", guides_purpose="guide",
                      summary="plain UsdGeom (usdview, Omniverse, renderers): metres, Y up; the guides prim is "
                              "purpose = \"guide\" (hidden by default, and not imported by Blender: use the "
                              "blender target for the bundle attributes there)"),
    "blender": Target("blender", 1.0, "Z", constants_as_arrays=True,
                      summary="Blender 4.x/5.x USD import: metres, Z up, vertex widths, curve-domain attributes"),
    "houdini": Target("houdini", 1.0, "Y", rest=True, skin=True, constants_as_arrays=True,
                      summary="Houdini/Solaris: metres, Y up, rest on the guides, head as skin, seed per curve"),
    "unreal": Target("unreal", 0.01, "Y", unreal_primvars=True,
                     summary="Unreal USD groom import: centimetres, Y up, GroomAPI, groom_* primvars"),
}
"""Registry of targets by name."""


def get_target(name: str) -> Target:
    """The :class:`Target` called ``name``, or an FhmError listing the known ones."""
    try:
        return TARGETS[str(name).lower()]
    except KeyError:
        raise FhmError(f"unknown target {name!r}: use one of {', '.join(TARGETS)}") from None


# -- primvars -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Primvar:
    """One primvar of a pipeline file: name, value types accepted, interpolations accepted.

    The first type and interpolation are the ones the writer authors.
    """

    name: str
    types: tuple[Sdf.ValueTypeName, ...]
    interpolations: tuple[str, ...]
    prims: tuple[str, ...] = (HAIR, GUIDES)
    target: str | None = None  # only required for this target (None: all)


_T = Sdf.ValueTypeNames
_U, _C, _V = UsdGeom.Tokens.uniform, UsdGeom.Tokens.constant, UsdGeom.Tokens.vertex

_FHM = {spec.name: spec for spec in S.GROOM_PRIMVARS + S.STRANDS_PRIMVARS}

BUNDLE_ID = Primvar(_FHM["fhm:bundleId"].name, (_T.IntArray,), (_U,))
IS_GUIDE = Primvar(_FHM["fhm:isGuide"].name, (_T.BoolArray,), (_U,), prims=(HAIR,))
DISPLAY_COLOR = Primvar("displayColor", (_T.Color3fArray,), (_U, _C))

BUNDLE_ATTRIBUTES: tuple[tuple[str, Primvar], ...] = tuple(
    (spec.field, Primvar(spec.name, (spec.type_name,) if spec.is_array else (spec.type_name, _T.IntArray),
                         (spec.interpolation,) if spec.is_array else (_C, _U), prims=(GUIDES,)))
    for spec in S.GROOM_PRIMVARS if spec.field != "color"
)
"""(Groom field, primvar) of the four bundle attributes and the seed, on the guides prim: the
native schema's names and types, so the guides prim alone holds the whole fractional groom."""

def shape_primvar(mode: int, knot: int) -> str:
    """Pipeline name of a fractional-shape mode's knot: ``fhm:shape<mode>k<knot>`` (uniform float3[])."""
    return f"fhm:shape{int(mode)}k{int(knot)}"


GROOM_GUIDE = Primvar("groom_guide", (_T.IntArray,), (_U,), target="unreal")
GROOM_GROUP_ID = Primvar("groom_group_id", (_T.IntArray,), (_U,), target="unreal")
GROOM_ID = Primvar("groom_id", (_T.IntArray,), (_U,), target="unreal")
GROOM_CLUMPID = Primvar("groom_clumpid", (_T.IntArray,), (_U,), target="unreal")
GROOM_ROOT_UV = Primvar("groom_root_uv", (_T.TexCoord2fArray, _T.Float2Array), (_U,), target="unreal")
UNREAL_PRIMVARS = (GROOM_GUIDE, GROOM_GROUP_ID, GROOM_ID, GROOM_CLUMPID, GROOM_ROOT_UV)

REST = Primvar("rest", (_T.Point3fArray,), (_V,), prims=(GUIDES,), target="houdini")

KNOWN_PRIMVARS: dict[str, Primvar] = {p.name: p for p in (
    BUNDLE_ID, IS_GUIDE, DISPLAY_COLOR, *(pv for _, pv in BUNDLE_ATTRIBUTES), *UNREAL_PRIMVARS, REST)}
"""Every primvar name the exporter writes -> what the checker accepts for it."""

UNREAL_SCALAR_TYPES = (_T.Int, _T.Float, _T.Float3, _T.Vector3f, _T.TexCoord2f, _T.Float2, _T.Double2, _T.String)
"""Scalar types of ``groom_*`` primvars that Unreal's USD groom import converts (others are dropped)."""
