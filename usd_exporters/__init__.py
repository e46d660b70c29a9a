"""Pipeline-ready USD hair for Blender, Houdini, Unreal and usdview, built on fhm's public API.

>>> import fhm, usd_exporters
>>> usd_exporters.export(fhm.generate.fig1("f"), "fig1f.usda", target="blender")   # doctest: +SKIP
>>> [str(f) for f in usd_exporters.check("fig1f.usda")]                              # doctest: +SKIP
[]

- :func:`export` - a Groom (expanded in object space) or Strands -> hair and guides as separate
  linear BasisCurves prims, widths as vertex diameters, extent with widths, explicit units and
  up axis, displayColor and the bundle attributes as uniform primvars; per target the names,
  units and axes that consumer reads (:mod:`usd_exporters.targets`, :mod:`usd_exporters.writer`).
- :func:`check` - lint a file against USD's curve rules and the target's; returns
  :class:`Finding` records (:mod:`usd_exporters.checker`).

``fhm.io.load`` reads an exported file back as the same hairs (the guides prim is marked as a
copy with ``rel fhm:guidesOf`` and skipped).
"""

from .checker import Finding, check, errors
from .targets import TARGETS, Target, get_target
from .writer import export, write_stage

__all__ = ["export", "write_stage", "check", "errors", "Finding", "TARGETS", "Target", "get_target"]
