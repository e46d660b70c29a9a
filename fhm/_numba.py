"""The one place where numba compilation flags are set (STYLE.md habit 1).

This module does not import numba; the ``_kernels.py`` modules do, and pass these dicts to
``numba.njit``. Flags:

- ``cache=True``: compiled kernels are cached on disk next to their module (or in numba's
  user cache directory when that is read-only), so only the first run pays the JIT cost;
- ``fastmath=False`` for kernels whose results must be bit-reproducible (branch expansion: the
  same hair from a parallel or a serial run, from a subset or the whole groom);
  :data:`FAST` allows it for kernels where that does not matter;
- ``error_model="numpy"``: no Python-style ZeroDivisionError checks in inner loops;
- ``parallel=True`` in :data:`PARALLEL`: ``numba.prange`` loops run on all cores
  (``NUMBA_NUM_THREADS`` limits them).

Importing it also sets ``OMP_WAIT_POLICY=PASSIVE`` unless the environment already sets
``OMP_WAIT_POLICY``: numba's OpenMP threading layer (libgomp) then puts its idle worker threads to
sleep at once instead of letting them spin for work. This module is imported by every kernel module
before any parallel kernel runs, and libgomp reads the variable when numba's threading layer loads it
(at the first parallel kernel), so users get it too - unless something in the process loaded libgomp
before (then its own policy stays). Measured on the 2-core shared test machine (the frame of ``fhm
bench animate``, 1722 guides x 20 points, 8 substeps, 2 threads; fresh processes alternated, 63
frames each): under load from other processes (load average 3-4) the ellipsoid frame's median was
16-40 ms with libgomp's default spinning against 3.8-12.6 ms passive (1 thread: 6.9-11 ms), the
50k-triangle mesh head's 42-68 ms against 10-33 ms; a spinning thread holds a core that the working
thread or another process needs. On a quiet machine both give 3.8 ms (ellipsoid) and 10.0 ms (mesh);
waking the sleeping pool costs about 30 microseconds a frame (a 1-guide groom's frame: 105 -> 134 us).
The results do not depend on it.
"""

from __future__ import annotations

import os
import warnings

# idle OpenMP threads sleep instead of spinning (see above); an explicit setting wins
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

# pymeshlab (the head-mesh loader) brings an older TBB than numba's TBB threading layer accepts;
# numba then says so once, at its first parallel kernel, and uses another layer: not the user's concern
warnings.filterwarnings("ignore", message="The TBB threading layer requires TBB version")
# numba's SSA pass has a "pedantic check" that warns, once while compiling the compositor's
# overloaded helpers (fhm.render._kernels._compose), that a variable of an inlined branch "is not in
# scope", and asks for a bug report; the compiled kernel is correct (its results are tested): noise
warnings.filterwarnings("ignore", message=r"variable '.*' is not in scope")

JIT: dict = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}
"""Serial kernels (and small helpers called from other kernels)."""

PARALLEL: dict = {**JIT, "parallel": True}
"""Kernels with a ``prange`` loop over independent items (bundles, tiles)."""

FAST: dict = {**PARALLEL, "fastmath": True}
"""Parallel kernels that may reorder floating-point arithmetic (not bit-reproducible)."""
