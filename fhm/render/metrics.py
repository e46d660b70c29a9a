"""Image metrics against a reference render: masked HDR FLIP and SSIM.

Plain SSIM over a whole frame is dominated by the background and rewards flat hair; the
physical-rendering issue measures renders against a path-traced reference with NVIDIA's FLIP in
HDR mode (``flip_evaluator``: linear RGB in, its own exposure range) averaged over the pixels that
are not background in either image ("masked FLIP"), and reports SSIM (scikit-image, on luminance
clipped to [0, 1]) beside it.

>>> import numpy as np
>>> a = np.zeros((16, 16, 4), np.float32); a[..., :3] = 0.2; a[4:12, 4:12, :3] = 0.5
>>> m = compare(a, a, background=(0.2, 0.2, 0.2))
>>> m["flip"], round(m["ssim"], 6), m["masked_pixels"]
(0.0, 1.0, 64)
"""

from __future__ import annotations

import numpy as np

from ..errors import ValidationError

__all__ = ["compare", "masked_flip", "foreground", "LUMINANCE"]

LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
"""Rec. 709 weights of linear RGB."""


def _rgb(img, name: str) -> np.ndarray:
    a = np.asarray(img, np.float32)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise ValidationError(f"must be an (H, W, 3 or 4) image, got shape {a.shape}", attribute=name)
    rgb = a[..., :3]
    if not np.isfinite(rgb).all():
        raise ValidationError("holds NaN or inf", attribute=name)
    return np.ascontiguousarray(np.maximum(rgb, 0.0))


def foreground(img, reference, background, tolerance: float = 1e-3, *, img_background=None) -> np.ndarray:
    """(H, W) bool: pixels that differ from the background (linear RGB) by more than ``tolerance`` in
    either image; ``img_background`` is ``img``'s own when it differs from the reference's ``background``."""
    bg = np.asarray(background, np.float32).reshape(1, 1, 3)
    ibg = bg if img_background is None else np.asarray(img_background, np.float32).reshape(1, 1, 3)
    a, b = _rgb(img, "img"), _rgb(reference, "reference")
    return (np.abs(a - ibg).max(axis=-1) > tolerance) | (np.abs(b - bg).max(axis=-1) > tolerance)


def masked_flip(img, reference, mask) -> tuple[float, np.ndarray]:
    """``(mean HDR FLIP over mask, (H, W) error map)`` of linear RGB ``img`` against ``reference``."""
    import flip_evaluator

    a, b = _rgb(img, "img"), _rgb(reference, "reference")
    if a.shape != b.shape:
        raise ValidationError(f"image is {a.shape[:2]}, reference {b.shape[:2]}: render them at one size",
                              attribute="img")
    err, _, _ = flip_evaluator.evaluate(b, a, "HDR", applyMagma=False, computeMeanError=False)
    err = np.asarray(err, np.float64).reshape(a.shape[:2])
    m = np.asarray(mask, bool)
    return (float(err[m].mean()) if m.any() else 0.0), err


def compare(img, reference, *, background, img_background=None) -> dict:
    """``{"flip", "ssim", "masked_pixels"}`` of ``img`` against ``reference`` (both linear RGB(A)):
    masked HDR FLIP (0 identical, 1 worst) over the pixels that are not background in either (the
    reference's ``background``; ``img_background`` for ``img`` when its own differs, as the paper
    shading's does), and SSIM of the clipped luminance over the whole frame (1 identical)."""
    from skimage.metrics import structural_similarity

    a, b = _rgb(img, "img"), _rgb(reference, "reference")
    mask = foreground(a, b, background, img_background=img_background)
    flip, _ = masked_flip(a, b, mask)
    la, lb = np.clip(a @ LUMINANCE, 0, 1), np.clip(b @ LUMINANCE, 0, 1)
    win = min(7, *(d if d % 2 else d - 1 for d in la.shape))
    ssim = float(structural_similarity(lb, la, data_range=1.0, win_size=max(win, 3)))
    return {"flip": flip, "ssim": ssim, "masked_pixels": int(mask.sum())}
