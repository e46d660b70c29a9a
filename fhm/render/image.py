"""Image output through OpenImageIO: PNG (8-bit sRGB), EXR (float, linear), TIFF (16-bit sRGB or float).

Renders are (H, W, 4) float32 linear RGB premultiplied by alpha. PNG stores straight (not
premultiplied) alpha, so colour is divided by alpha there before the sRGB transfer curve; EXR keeps
linear premultiplied floats, as the format expects.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .._files import atomic_path
from ..errors import FileFormatError, ValidationError

FORMATS = {".png": "png", ".exr": "exr", ".tif": "tiff", ".tiff": "tiff"}


def linear_to_srgb(x: np.ndarray) -> np.ndarray:
    """The sRGB transfer curve (IEC 61966-2-1) on linear values in [0, 1]."""
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def _straight(img: np.ndarray) -> np.ndarray:
    rgb, a = img[..., :3], img[..., 3:4]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(a > 0, rgb / np.maximum(a, 1e-12), 0.0)


def to_srgb8(img: np.ndarray) -> np.ndarray:
    """(H, W, 4) uint8: sRGB colour with straight alpha, as PNG stores it."""
    out = np.empty(img.shape, np.uint8)
    out[..., :3] = np.round(linear_to_srgb(_straight(img)) * 255.0)
    out[..., 3] = np.round(np.clip(img[..., 3], 0.0, 1.0) * 255.0)
    return out


def write_image(img, path: str | os.PathLike) -> Path:
    """Write a render to ``path`` by its suffix: .png, .exr, .tif/.tiff. Atomic (temp file + rename).

    Parameters
    ----------
    img : (H, W, 4) float32 linear premultiplied RGBA (what :func:`fhm.render.render` returns),
        or (H, W, 3) linear RGB (treated as opaque).
    """
    import OpenImageIO as oiio

    path = Path(path)
    fmt = FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise FileFormatError(f"unsupported image type '{path.suffix}': use .png, .exr or .tif", file=str(path))
    if not path.parent.is_dir():
        raise FileFormatError(f"directory '{path.parent}' does not exist", file=str(path))
    a = np.asarray(img, np.float32)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise ValidationError(f"image must be (H, W, 3) or (H, W, 4), got {a.shape}", attribute="img")
    if a.shape[2] == 3:
        a = np.concatenate([a, np.ones(a.shape[:2] + (1,), np.float32)], axis=2)
    if not np.isfinite(a).all():
        raise ValidationError("image holds NaN or inf", attribute="img")
    h, w = a.shape[:2]
    if fmt == "png":
        pixels, kind = to_srgb8(a), oiio.UINT8
    elif fmt == "exr":
        pixels, kind = np.ascontiguousarray(a), oiio.FLOAT
    else:
        pixels = np.empty(a.shape, np.uint16)
        pixels[..., :3] = np.round(linear_to_srgb(_straight(a)) * 65535.0)
        pixels[..., 3] = np.round(np.clip(a[..., 3], 0, 1) * 65535.0)
        kind = oiio.UINT16
    spec = oiio.ImageSpec(w, h, 4, kind)
    spec.channelnames = ("R", "G", "B", "A")
    spec.alpha_channel = 3
    if fmt in ("png", "tiff"):
        spec.attribute("oiio:ColorSpace", "sRGB")
        spec.attribute("oiio:UnassociatedAlpha", 1)
    else:
        spec.attribute("oiio:ColorSpace", "lin_rec709")
        spec.attribute("compression", "zip")
    with atomic_path(path) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None or not out.open(str(tmp), spec):
            raise FileFormatError(f"OpenImageIO cannot write: {oiio.geterror()}", file=str(path))
        ok = out.write_image(pixels)
        out.close()
        if not ok:
            raise FileFormatError(f"OpenImageIO cannot write: {oiio.geterror()}", file=str(path))
    return path


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Read an image back as (H, W, C) float32 as stored (sRGB files are not linearised)."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise FileFormatError(f"OpenImageIO cannot read: {oiio.geterror()}", file=str(path))
    try:
        return np.asarray(inp.read_image(oiio.FLOAT), np.float32)
    finally:
        inp.close()
