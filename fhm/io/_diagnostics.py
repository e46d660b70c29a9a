"""USD's own diagnostics, collected instead of printed.

USD reports what it tolerates in a file (a corrupt crate's invalid scene paths, a sublayer it cannot
find) by printing blocks of ``Warning: in <function> at line N of <file.cpp> -- ...`` straight to
the process's standard error, below Python, at any moment of a read. :func:`collected` points file
descriptor 2 at a temporary file while USD reads, so that a read that fails ends in its one
:class:`fhm.FhmError` line alone, and a read that succeeds despite USD's complaints gives one
:class:`fhm.errors.FhmWarning` naming the file, how many problems USD reported and the first.
``FHM_DEBUG=1`` leaves standard error alone (USD's text printed as it comes).
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import tempfile
import threading
import warnings

from ..errors import FhmWarning

__all__ = ["collected"]

_LOCK = threading.RLock()
_DEPTH = 0
_READ_CAP = 1 << 16
_SOURCE = re.compile(r"^(?:Warning|Error|Coding Error|Runtime Error|Fatal Error): in \S+ at line \d+ of \S+ -- ")


_REPORTED: list[str] = []


def reported(message: str) -> None:
    """Say that fhm has reported ``message`` itself (a warning of its own): the collected USD lines
    holding it are dropped, so that one problem gives one line."""
    if message:
        _REPORTED.append(message)


def _problems(text: str) -> list[str]:
    """The messages of USD's diagnostic lines in ``text`` (the ``in <function> at line N`` part dropped)."""
    out = []
    for line in text.splitlines():
        line = line.strip()
        if not line or any(r in line for r in _REPORTED):
            continue
        message = _SOURCE.sub("", line)
        out.append(message)
    return out


@contextlib.contextmanager
def collected(file: str):
    """Collect what is printed on file descriptor 2 inside the block (USD's diagnostics about ``file``).

    Nested uses collect into the outermost one. On success, a non-empty collection becomes one
    FhmWarning; on an exception, it is dropped (the exception says what is wrong).
    """
    global _DEPTH
    if os.environ.get("FHM_DEBUG"):
        yield
        return
    with _LOCK:
        _DEPTH += 1
        outer = _DEPTH == 1
        saved = sink = None
        try:
            if outer:
                _REPORTED.clear()
                with contextlib.suppress(Exception):
                    sys.stderr.flush()
                sink = tempfile.TemporaryFile()
                saved = os.dup(2)
                os.dup2(sink.fileno(), 2)
            if outer:  # fhm's own warnings wait until fd 2 is back, so they are not taken for USD's
                with warnings.catch_warnings(record=True) as raised:
                    warnings.simplefilter("always")
                    yield
            else:
                yield
        except BaseException:
            if outer and saved is not None:
                os.dup2(saved, 2)
                os.close(saved)
                saved = None
            raise
        else:
            if outer and saved is not None:
                os.dup2(saved, 2)
                os.close(saved)
                saved = None
                for w in raised:
                    warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
                sink.seek(0)
                problems = _problems(sink.read(_READ_CAP).decode("utf-8", "replace"))
                if problems:
                    first = problems[0] if len(problems[0]) <= 200 else problems[0][:199] + "\u2026"
                    what = "a problem" if len(problems) == 1 else f"{len(problems)} problems"
                    lead = ":" if len(problems) == 1 else "; the first:"
                    warnings.warn(FhmWarning(f"{file}: USD reported {what} while reading it{lead} {first}"), stacklevel=3)
        finally:
            if saved is not None:
                os.dup2(saved, 2)
                os.close(saved)
            if sink is not None:
                sink.close()
            _DEPTH -= 1
