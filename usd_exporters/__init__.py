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
copy with ``rel fhm:guidesOf`` and skipped); :func:`load_groom` reads its bundles back as a Groom
(:mod:`usd_exporters.reader`: the target's units and up axis undone).

The names below are imported lazily (they need ``pxr``), so ``usd_exporters.cli`` - which
``fhm --help`` imports - stays cheap.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "export": "writer", "write_stage": "writer",
    "check": "checker", "errors": "checker", "Finding": "checker",
    "TARGETS": "targets", "Target": "targets", "get_target": "targets",
    "load_groom": "reader",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'usd_exporters' has no attribute {name!r}")
