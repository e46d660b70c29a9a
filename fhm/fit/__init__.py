"""Fitting bundles to measured hair: explicit Strands -> a fractional Groom (the inverse of expansion).

- :func:`fit` - k-means bundles, guides, the four attributes (:mod:`fhm.fit.fitting` documents
  each estimator); :func:`fit_details` also returns the labels and resampled input;
- :func:`evaluate` - storage, geometric error and image error of a fit (:mod:`fhm.fit.metrics`);
- :mod:`fhm.fit.study` - rate-distortion sweeps over the bundle count, and their plot;
- :mod:`fhm.fit.cli` - the ``fhm fit`` command.

>>> import fhm
>>> groom = fhm.fit.fit(fhm.generate.expand(fhm.generate.fig1("f")), bundles=1)
>>> groom.n_bundles, int(groom.branch_count[0])
(1, 100)
"""

from __future__ import annotations

import importlib

_NAMES = {
    **dict.fromkeys(("ITERATIONS", "ROOT_WEIGHT", "SHAPE_SAMPLES", "Fit", "default_points", "features", "fit",
                     "fit_details", "kmeans", "resample"), "fitting"),
    **dict.fromkeys(("SSIM_WINDOW", "evaluate", "geometric_error", "image_error", "luminance", "nearest_strands",
                     "rmse", "ssim", "storage"), "metrics"),
}
"""Public names and the submodule that defines them: loaded on first use, so that ``fhm.fit.cli``
(the ``fhm fit`` parser) does not load numba."""

__all__ = [
    "fit", "fit_details", "Fit", "resample", "features", "kmeans", "default_points", "evaluate", "storage",
    "geometric_error", "image_error", "ssim", "rmse", "luminance", "nearest_strands",
    "ROOT_WEIGHT", "SHAPE_SAMPLES", "ITERATIONS", "SSIM_WINDOW",
]


def __getattr__(name: str):
    if name in _NAMES:
        return getattr(importlib.import_module(f"{__name__}.{_NAMES[name]}"), name)
    if name in ("fitting", "metrics", "study", "cli"):
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
