"""Small helpers for hair files: checks that a path is a readable regular file, whole-file reads and
atomic writes with clear errors."""

from __future__ import annotations

import math
import os
import stat

from .._files import atomic_path
from ..errors import FileFormatError, ValidationError

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"))


def _not_regular(mode: int, name: str) -> FileFormatError:
    kind = next((what for test, what in _KINDS if test(mode)), "a special file")
    return FileFormatError(f"is not a regular file (it is {kind}): fhm reads regular files only", file=name)


def check_regular(path: str | os.PathLike) -> os.stat_result:
    """The ``os.stat`` of ``path``, or FileFormatError when it is missing, not a regular file (a
    directory, FIFO, socket or device, which would hang or never end a read) or not readable."""
    name = str(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise FileFormatError("no such file", file=name) from None
    except OSError as exc:
        raise FileFormatError(f"cannot read: {exc.strerror or exc}", file=name) from None
    if not stat.S_ISREG(st.st_mode):
        raise _not_regular(st.st_mode, name)
    if not os.access(path, os.R_OK):
        raise FileFormatError("permission denied", file=name)
    return st


def read_file(path: str | os.PathLike) -> bytes:
    """The bytes of ``path``, or FileFormatError saying why they cannot be read (see :func:`check_regular`)."""
    name = str(path)
    check_regular(path)
    try:
        # O_NONBLOCK: should the path have become a FIFO since the check, opening it does not hang
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    except OSError as exc:
        raise FileFormatError(f"cannot read: {exc.strerror or exc}", file=name) from None
    with os.fdopen(fd, "rb") as f:
        try:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode):
                raise _not_regular(st.st_mode, name)
            return f.read()
        except OSError as exc:
            raise FileFormatError(f"cannot read: {exc.strerror or exc}", file=name) from None


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, then rename it over ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def check_scale(scale, name: str) -> float:
    """``scale`` as a float, or ValidationError (naming the file) unless it is positive and finite."""
    try:
        value = float(scale)
    except (TypeError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise ValidationError(f"scale {scale!r} must be a positive, finite factor", attribute="scale", file=name)
    return value
