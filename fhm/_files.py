"""Atomic file output: every writer in fhm goes through :func:`atomic_path`, so that nothing is
ever left half-written (the brief's "write to a temp file, then rename").

The temporary file of a write of ``dir/NAME.SUFFIX`` is ``dir/.NAME.tmpPID.SUFFIX`` (PID: the
writing process), and USD, exporting to that path, first writes its own ``dir/.NAME.tmpPID.XXXXXX``
(six random characters) and renames it. A process killed mid-write (SIGKILL, out of memory) leaves
them behind: every :func:`atomic_path` write of ``NAME.SUFFIX`` first removes those of a process
that no longer exists (:func:`sweep_stale`), and :func:`remove_orphans` removes all of them once
every writer is known to be done.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import FhmError, FileFormatError

_TMP = ".tmp"
_USD_TMP = r"\.[A-Za-z0-9]{6}"
"""USD's own temporary file beside the target (``ArchMakeTmpFile``: ``.XXXXXX``, no suffix)."""


def _temp_files(path: Path) -> Iterator[tuple[Path, int]]:
    """The temporary files of writes of ``path`` found beside it, with the PID of their writer.

    One ``os.listdir`` of the directory (the cheapest listing: about 10 ms for 10,000 entries).
    """
    prefix = f".{path.stem}{_TMP}"
    pattern = re.compile(re.escape(prefix) + r"(\d+)(?:" + re.escape(path.suffix) + "|" + _USD_TMP + ")")
    for name in os.listdir(path.parent):
        if name.startswith(prefix):
            m = pattern.fullmatch(name)
            if m:
                yield path.parent / name, int(m.group(1))


def _alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (on this machine)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    except (OverflowError, OSError):  # not a process id at all
        return False
    return True


def sweep_stale(path: str | os.PathLike) -> int:
    """Delete the temporary files of writes of ``path`` whose writing process no longer exists
    (``os.kill(pid, 0)`` raises ProcessLookupError); those of live processes are kept. Returns how
    many were removed; a file that cannot be removed is left alone.

    PIDs are those of this machine: writers on other hosts sharing the directory (a render farm on
    a network file system) look dead here; call :func:`remove_orphans` after such a run instead.
    """
    removed = 0
    for p, pid in _temp_files(Path(path)):
        if not _alive(pid):
            try:
                p.unlink()
                removed += 1
            except OSError:
                pass
    return removed


def remove_orphans(path: str | os.PathLike) -> int:
    """Delete the temporary files :func:`atomic_path` (and USD, writing through it) left beside
    ``path`` when a process writing it was killed (SIGKILL leaves no chance to clean up), live
    writer or not. Only call this once every writer of ``path`` has finished, e.g. after a render
    farm's frames are all done. Returns how many were removed."""
    removed = 0
    for p, _ in _temp_files(Path(path)):
        p.unlink(missing_ok=True)
        removed += 1
    return removed


@contextmanager
def atomic_path(path: str | os.PathLike, error: type[FhmError] = FileFormatError) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (same suffix, so format-sniffing writers work) and
    rename it over ``path`` when the block succeeds; the temporary file never outlives the block.
    Stale temporary files of ``path`` left by killed processes are removed first (:func:`sweep_stale`).

    A missing directory or an OSError while writing raises ``error`` naming ``path``.
    """
    path = Path(path)
    if not path.parent.is_dir():
        raise error(f"directory '{path.parent}' does not exist", file=str(path))
    try:
        sweep_stale(path)
    except OSError:  # an unreadable directory: the write below says so
        pass
    tmp = path.with_name(f".{path.stem}{_TMP}{os.getpid()}{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        raise error(f"cannot write: {exc.strerror or exc}", file=str(path)) from None
    finally:
        if tmp.exists():
            tmp.unlink()
