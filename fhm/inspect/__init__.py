"""The inspector: hair, head and bundle envelopes in PyVista, interactive or offscreen.

The only package that imports :mod:`pyvista`/``vtk`` (DESIGN.md "Layout"). Submodules are
imported lazily, so ``import fhm.inspect.cli`` (argument parsing) does not load VTK.

- :func:`to_polydata` - every hair as one merged polyline set with per-hair cell arrays;
- :func:`head_polydata`, :func:`envelopes_polydata` - the head mesh, one cone per bundle;
- :class:`Inspector` - the scene (head, guides, branches, envelopes; colour by bundle or by
  an attribute; picking; time slider for animations);
- :func:`screenshot` - the scene rendered offscreen to a PNG; :func:`show` - interactive window.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "to_polydata": "polydata", "head_polydata": "polydata", "envelopes_polydata": "polydata",
    "hair_arrays": "polydata", "HAIR_ARRAYS": "polydata",
    "Inspector": "scene", "screenshot": "scene", "show": "scene", "COLOR_BY": "scene", "CAMERAS": "scene",
    "has_display": "_vtk",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_EXPORTS])
