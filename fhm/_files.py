"""Atomic file output: every writer in fhm goes through :func:`atomic_path`, so that nothing is
ever left half-written (the brief's "write to a temp file, then rename")."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import FhmError, FileFormatError


@contextmanager
def atomic_path(path: str | os.PathLike, error: type[FhmError] = FileFormatError) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (same suffix, so format-sniffing writers work) and
    rename it over ``path`` when the block succeeds; the temporary file never outlives the block.

    A missing directory or an OSError while writing raises ``error`` naming ``path``.
    """
    path = Path(path)
    if not path.parent.is_dir():
        raise error(f"directory '{path.parent}' does not exist", file=str(path))
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        raise error(f"cannot write: {exc.strerror or exc}", file=str(path)) from None
    finally:
        if tmp.exists():
            tmp.unlink()
