"""Image output through OpenImageIO: PNG (8-bit sRGB), EXR (float, linear), TIFF (16-bit sRGB or float).

Renders are (H, W, 4) float32 linear RGB premultiplied by alpha. PNG stores straight (not
premultiplied) alpha, so colour is divided by alpha there before the sRGB transfer curve; EXR keeps
linear premultiplied floats, as the format expects.

Writes are checked end to end: every OpenImageIO call's result and error, the file's size, and the
file read back in full must equal the pixels written, before the temporary file replaces ``path``
(a full disk or a file-size limit gives a :class:`~fhm.errors.FileFormatError` and keeps the old
file). No timestamp is written (no ``DateTime``), so the same image gives the same bytes.
"""

from __future__ import annotations

import os
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .._files import atomic_path
from ..errors import FileFormatError, ValidationError

FORMATS = {".png": "png", ".exr": "exr", ".tif": "tiff", ".tiff": "tiff"}

_ROWS = 256  # scanlines per read when checking a written file (bounded memory for huge frames)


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


def _reason(*sources, fallback: str) -> str:
    """The first line of the first non-empty OpenImageIO error of ``sources`` (ImageInput/ImageOutput
    objects, None skipped) or of the global error, else ``fallback``: never an empty reason."""
    import OpenImageIO as oiio

    texts = [s.geterror() for s in sources if s is not None] + [oiio.geterror()]  # geterror() also clears
    for text in texts:
        for line in str(text or "").splitlines():
            if line.strip():
                return line.strip()
    return fallback


def _has_error(obj) -> bool:
    """Whether an OpenImageIO object holds an error (``has_error``: a property in the Python bindings)."""
    flag = getattr(obj, "has_error", False)
    return bool(flag() if callable(flag) else flag)


@contextmanager
def _libpng_quiet():
    """Hold back what libpng prints on stderr itself while OpenImageIO reads a broken PNG (it hands
    the same error to OpenImageIO, whose message fhm reports), so a failure stays one error line.

    The process's stderr (fd 2) goes to a temporary file meanwhile; anything else written there in
    that time (another thread's output) is passed on afterwards.
    """
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):  # no stderr to redirect
        yield
        return
    try:
        sink = tempfile.TemporaryFile()
    except OSError:
        sink = open(os.devnull, "w+b")  # closed below
    try:
        os.dup2(sink.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        try:
            sink.seek(0)
            other = [line for line in sink.read().decode(errors="replace").splitlines(True)
                     if not line.startswith("libpng ")]
        except OSError:
            other = []
        sink.close()
        if other:
            sys.stderr.write("".join(other))
            sys.stderr.flush()


def check_output(path: str | os.PathLike) -> Path:
    """Raise :class:`FileFormatError` when an image cannot be written to ``path`` at all (unsupported
    suffix, missing directory, a directory in its place), before any work is spent on it."""
    path = Path(path)
    if path.is_dir():
        raise FileFormatError("is a directory, not an image file: remove it or give another output name",
                              file=str(path))
    if FORMATS.get(path.suffix.lower()) is None:
        raise FileFormatError(f"unsupported image type '{path.suffix}': use .png, .exr or .tif", file=str(path))
    if not path.parent.is_dir():
        raise FileFormatError(f"directory '{path.parent}' does not exist", file=str(path))
    return path


def image_problem(path: str | os.PathLike) -> str | None:
    """Why ``path`` is not a complete image file (None when it is one).

    A complete image is a regular, non-empty file that OpenImageIO opens (its header: the spec) and
    whose last scanline it reads, which catches truncated files (the last scanline is stored last).
    Cheap next to a render: no full image is held in memory. ``fhm.farm`` uses it to decide
    whether a frame on disk is done.
    """
    import OpenImageIO as oiio

    path = Path(path)
    if path.is_dir():
        return "is a directory"
    if not path.is_file():
        return "does not exist" if not path.exists() else "is not a regular file"
    try:
        if os.path.getsize(path) == 0:
            return "is empty"
    except OSError as exc:
        return f"cannot be read: {exc.strerror or exc}"
    with _libpng_quiet():
        oiio.geterror()
        inp = oiio.ImageInput.open(str(path))
        if inp is None:
            return _reason(fallback="OpenImageIO cannot open it")
        try:
            spec = inp.spec()
            if spec.width < 1 or spec.height < 1 or spec.nchannels < 1:
                return f"holds no pixels ({spec.width}x{spec.height}, {spec.nchannels} channels)"
            row = inp.read_scanline(spec.height - 1, 0, oiio.UINT8)
            if row is None:
                return _reason(inp, fallback="OpenImageIO cannot read its last scanline (truncated?)")
        finally:
            inp.close()
    return None


def _plain(reason: str, tmp: Path, path: Path) -> str:
    """OpenImageIO's ``reason`` naming ``path`` where it names the temporary file."""
    return reason.replace(str(tmp), path.name).replace(tmp.name, path.name)


def _write_failed(path: Path, what: str, hint: str = " (disk full?)") -> FileFormatError:
    what = what.rstrip(". ")
    keep = "; the old file is kept" if path.is_file() else ""
    return FileFormatError(f"cannot write the image{hint}: {what}{keep}", file=str(path))


def _read_back(tmp: Path, pixels: np.ndarray, kind) -> str | None:
    """Why the file ``tmp`` does not hold ``pixels`` (None when it does): read it back in full,
    ``_ROWS`` scanlines at a time, as the type it was written in."""
    import OpenImageIO as oiio

    h, w, c = pixels.shape
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)  # the straight alpha as stored, not premultiplied on read
    with _libpng_quiet():
        oiio.geterror()
        inp = oiio.ImageInput.open(str(tmp), config)
        if inp is None:
            return _reason(fallback="OpenImageIO cannot open the file it wrote")
        try:
            spec = inp.spec()
            if (spec.width, spec.height, spec.nchannels) != (w, h, c):
                return (f"the file read back is {spec.width}x{spec.height} with {spec.nchannels} channels, "
                        f"not {w}x{h} with {c}")
            for y0 in range(0, h, _ROWS):
                y1 = min(h, y0 + _ROWS)
                rows = inp.read_scanlines(0, 0, y0, y1, 0, 0, c, kind)
                if rows is None:
                    return _reason(inp, fallback=f"OpenImageIO cannot read back scanlines {y0}-{y1 - 1}")
                if not np.array_equal(np.asarray(rows).reshape(y1 - y0, w, c), pixels[y0:y1]):
                    return f"scanlines {y0}-{y1 - 1} read back differ from the image written"
        finally:
            inp.close()
    return None


def write_image(img, path: str | os.PathLike) -> Path:
    """Write a render to ``path`` by its suffix: .png, .exr, .tif/.tiff. Atomic (temp file + rename).

    Every write is checked (OpenImageIO's results and errors, a non-empty file, the file read back
    in full); a failed one raises :class:`FileFormatError` naming ``path`` and leaves any old file
    at ``path`` as it was.

    Parameters
    ----------
    img : (H, W, 4) float32 linear premultiplied RGBA (what :func:`fhm.render.render` returns),
        or (H, W, 3) linear RGB (treated as opaque).
    """
    import OpenImageIO as oiio

    path = check_output(path)
    fmt = FORMATS[path.suffix.lower()]
    a = np.asarray(img, np.float32)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise ValidationError(f"image must be (H, W, 3) or (H, W, 4), got {a.shape}", attribute="img")
    if a.shape[2] == 3:
        a = np.concatenate([a, np.ones(a.shape[:2] + (1,), np.float32)], axis=2)
    if not np.isfinite(a).all():
        raise ValidationError("image holds NaN or inf", attribute="img")
    h, w = a.shape[:2]
    if h < 1 or w < 1:
        raise ValidationError(f"image must have at least one pixel, got {w}x{h}", attribute="img")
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
    spec.attribute("DateTime", "")  # empty: OpenImageIO writes no timestamp, so the bytes are reproducible
    if fmt in ("png", "tiff"):
        spec.attribute("oiio:ColorSpace", "sRGB")
        spec.attribute("oiio:UnassociatedAlpha", 1)
    else:
        spec.attribute("oiio:ColorSpace", "lin_rec709")
        spec.attribute("compression", "zip")
    with atomic_path(path) as tmp:
        oiio.geterror()  # drop a stale error of an earlier call
        out = oiio.ImageOutput.create(str(tmp))
        if out is None:
            raise _write_failed(path, _reason(fallback=f"OpenImageIO has no {fmt.upper()} writer"), "")
        if not out.open(str(tmp), spec):
            raise _write_failed(path, _plain(_reason(out, fallback="OpenImageIO could not create the file"), tmp, path))
        ok = out.write_image(pixels)
        failure = None if ok and not _has_error(out) else _reason(
            out, fallback="OpenImageIO could not write the image")  # PNG reports errors with ok = True
        closed = out.close()
        if failure is None and (not closed or _has_error(out)):
            failure = _reason(out, fallback="OpenImageIO could not finish the file (close failed)")
        if failure is not None:
            raise _write_failed(path, _plain(failure, tmp, path))
        try:
            size = os.path.getsize(tmp)
        except OSError as exc:
            raise _write_failed(path, f"the file written is gone: {exc.strerror or exc}") from None
        if size == 0:
            raise _write_failed(path, "OpenImageIO wrote an empty file")
        problem = _read_back(tmp, pixels, kind)
        if problem is not None:
            raise _write_failed(path, _plain(problem, tmp, path))
    return path


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Read an image back as (H, W, C) float32 as stored (sRGB files are not linearised)."""
    import OpenImageIO as oiio

    if Path(path).is_dir():
        raise FileFormatError("is a directory, not an image file", file=str(path))
    with _libpng_quiet():
        oiio.geterror()
        inp = oiio.ImageInput.open(str(path))
        if inp is None:
            raise FileFormatError(f"cannot read the image: {_reason(fallback='OpenImageIO cannot open it')}",
                                  file=str(path))
        try:
            pixels = inp.read_image(oiio.FLOAT)
            if pixels is None:
                raise FileFormatError(f"cannot read the image: "
                                      f"{_reason(inp, fallback='OpenImageIO cannot read its pixels (truncated?)')}",
                                      file=str(path))
            return np.asarray(pixels, np.float32)
        finally:
            inp.close()
