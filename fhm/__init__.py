"""fhm: the fractional hair model (Nakajima & Saruta) as a study suite.

Hair is stored as bundles - one guide polyline plus four attributes (branch count, thickness,
randomness, scalp direction) - and expanded into branch hairs on demand. See PAPER.md for the
model and DESIGN.md for the contracts.

Subpackages are imported lazily so that ``import fhm`` stays cheap: ``fhm.io`` (USD, pxr),
``fhm.generate``, ``fhm.render`` (numba), ``fhm.animate``, ``fhm.inspect`` (pyvista).
"""

from __future__ import annotations

import importlib

from .errors import FhmError, FileFormatError, LimitError, SchemaVersionError, ValidationError

__version__ = "0.1.0"

_LAZY = {"camera", "io", "generate", "render", "animate", "inspect", "fit", "model", "cli", "study"}

__all__ = ["FhmError", "ValidationError", "LimitError", "FileFormatError", "SchemaVersionError",
           "Animation", "Groom", "Head", "Strands", "__version__", *sorted(_LAZY)]


_MODEL = {"Animation", "Groom", "Head", "Strands"}
"""The data classes, loaded (with numpy) on first use: ``import fhm`` itself imports only the errors,
so the ``fhm`` command starts, and a Ctrl-C during its start is caught, before numpy loads."""


def __getattr__(name: str):
    if name in _MODEL:
        from . import model

        return getattr(model, name)
    if name in _LAZY:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module 'fhm' has no attribute {name!r}")
