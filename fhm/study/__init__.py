"""The study layer: ``fhm reproduce``'s report and the paper's figures, built on the library and the benchmarks.

- :mod:`fhm.study.reproduce` - regenerate reports/REPORT.md (:func:`fhm.study.reproduce.run`);
- :mod:`fhm.study.figures` - every figure of the paper with its caption and command.

This package (with :mod:`fhm.cli`) is the only part of ``fhm`` that imports the top-level
``benchmarks`` package, which itself imports ``fhm``: the library below never depends on its
benchmarks (tests/test_study.py checks the import graph). Its modules are imported lazily.
"""

from __future__ import annotations

import importlib

_MODULES = {"figures", "reproduce"}

__all__ = sorted(_MODULES)


def __getattr__(name: str):
    if name in _MODULES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module 'fhm.study' has no attribute {name!r}")
