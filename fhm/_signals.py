"""Ctrl-C held over the moments it must not land in (an extension module's import, a Dask cluster's
start-up), and delivered once they are over."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["held_sigint"]


@contextmanager
def held_sigint() -> Iterator[None]:
    """Hold Ctrl-C inside the block and raise KeyboardInterrupt once it is over: extension modules
    (pxr, vtk) swallow one raised while they import, printing its traceback, and a Dask LocalCluster
    interrupted while its workers start cannot be closed any more (its exit handler prints a traceback).
    Outside the main thread (where Python delivers no signal) the block runs as it is."""
    caught = []
    try:
        previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    except ValueError:  # not the main thread: signals go elsewhere
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt
