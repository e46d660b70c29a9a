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

from .fitting import (
    ITERATIONS,
    ROOT_WEIGHT,
    SHAPE_SAMPLES,
    Fit,
    default_points,
    features,
    fit,
    fit_details,
    kmeans,
    resample,
)
from .metrics import (
    SSIM_WINDOW,
    evaluate,
    fit_camera,
    geometric_error,
    image_error,
    luminance,
    nearest_strands,
    rmse,
    ssim,
    storage,
)

__all__ = [
    "fit", "fit_details", "Fit", "resample", "features", "kmeans", "default_points", "evaluate", "storage",
    "geometric_error", "image_error", "ssim", "rmse", "luminance", "fit_camera", "nearest_strands",
    "ROOT_WEIGHT", "SHAPE_SAMPLES", "ITERATIONS", "SSIM_WINDOW",
]
