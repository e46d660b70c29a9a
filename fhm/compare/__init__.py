"""The comparison study: which representation stores real hair best, byte for byte, against the floor.

- :mod:`fhm.compare.protocol` - split each groom into halves A and B, store A in every
  representation at matched byte budgets, compare what comes back with the held-out B, against the
  floor of A against B (:func:`compare`, :func:`table`);
- :mod:`fhm.compare.representations` - ``strands``, ``quantized``, ``interpolated``, ``fractional``,
  ``fractional-shape``, each fitted to a byte budget;
- :mod:`fhm.compare.quantized`, :mod:`fhm.compare.interpolated` - the two pipeline baselines;
- :mod:`fhm.compare.metrics` - nearest-strand and matching distances, SSIM and masked FLIP;
- :mod:`fhm.compare.cli` - the ``fhm compare`` command.

Submodules load on first use (``fhm.compare.cli`` loads nothing heavy).
"""

from __future__ import annotations

import importlib

_NAMES = {"compare": "protocol", "table": "protocol", "split": "protocol", "DEFAULT_BUDGETS": "protocol",
          "REPRESENTATIONS": "representations", "for_budget": "representations"}

__all__ = list(_NAMES)


def __getattr__(name: str):
    if name in _NAMES:
        return getattr(importlib.import_module(f"{__name__}.{_NAMES[name]}"), name)
    if name in ("protocol", "representations", "quantized", "interpolated", "metrics", "cli"):
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
