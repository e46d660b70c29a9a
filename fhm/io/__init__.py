"""File input/output: native USD storage (the only package that imports ``pxr``) and the format registry.

>>> import fhm
>>> fhm.io.save(groom, "groom.usdc")        # doctest: +SKIP
>>> obj = fhm.io.load("groom.usdc")         # Groom or Strands  # doctest: +SKIP
>>> fhm.io.format_for("ponytail.tfx").label
'TressFX 3/4'

The registry (:mod:`fhm.io.formats`: ``FORMATS``, ``format_for``, ...) is imported with the
package; the USD functions and the reader modules (pxr) load on first use, so that
``import fhm.io.formats`` (the CLI's help texts) stays cheap.
"""

from __future__ import annotations

import importlib

from .formats import FORMATS, Format, describe, format_for, formats_with, lookup, suffixes, supported

_USD = ("load", "save", "read_stage", "write_stage", "open_stage", "new_stage")
_MODULES = ("usd", "cyhair", "tfx", "schema")

__all__ = [*_USD, "FORMATS", "Format", "format_for", "supported", "suffixes", "describe", "formats_with", "lookup"]


def __getattr__(name: str):
    if name in _USD:
        return getattr(importlib.import_module(f"{__name__}.usd"), name)
    if name in _MODULES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__, *_MODULES})
