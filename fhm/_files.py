"""Atomic file output: every writer in fhm goes through :func:`atomic_path`, so that nothing is
ever left half-written (the brief's "write to a temp file, then rename")."""

from __future__ import annotations

import glob
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import FhmError, FileFormatError

_TMP = ".tmp"


def remove_orphans(path: str | os.PathLike) -> int:
    """Delete the temporary files :func:`atomic_path` left beside ``path`` when a process writing it
    was killed (SIGKILL leaves no chance to clean up). Only call this once every writer of ``path``
    has finished, e.g. after a render farm's frames are all done. Returns how many were removed."""
    path = Path(path)
    pattern = re.compile(re.escape(f".{path.stem}{_TMP}") + r"\d+" + re.escape(path.suffix))
    removed = 0
    for p in path.parent.glob(f".{glob.escape(path.stem)}{_TMP}*{glob.escape(path.suffix)}"):
        if pattern.fullmatch(p.name):
            p.unlink(missing_ok=True)
            removed += 1
    return removed


@contextmanager
def atomic_path(path: str | os.PathLike, error: type[FhmError] = FileFormatError) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (same suffix, so format-sniffing writers work) and
    rename it over ``path`` when the block succeeds; the temporary file never outlives the block.

    A missing directory or an OSError while writing raises ``error`` naming ``path``.
    """
    path = Path(path)
    if not path.parent.is_dir():
        raise error(f"directory '{path.parent}' does not exist", file=str(path))
    tmp = path.with_name(f".{path.stem}{_TMP}{os.getpid()}{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        raise error(f"cannot write: {exc.strerror or exc}", file=str(path)) from None
    finally:
        if tmp.exists():
            tmp.unlink()
