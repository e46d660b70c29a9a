"""Small helpers for binary hair formats: whole-file reads and atomic writes with clear errors."""

from __future__ import annotations

import os
from pathlib import Path

from .._files import atomic_path
from ..errors import FileFormatError


def read_file(path: str | os.PathLike) -> bytes:
    """The bytes of ``path``, or FileFormatError saying why they cannot be read."""
    path = Path(path)
    if not path.exists():
        raise FileFormatError("no such file", file=str(path))
    if path.is_dir():
        raise FileFormatError("is a directory, not a file", file=str(path))
    try:
        return path.read_bytes()
    except OSError as exc:
        raise FileFormatError(f"cannot read: {exc.strerror or exc}", file=str(path)) from None


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, then rename it over ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
