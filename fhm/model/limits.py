"""Caps that keep an absurd count from exhausting memory.

They are checked when a :class:`~fhm.model.Groom` or :class:`~fhm.model.Strands` is
constructed or loaded - before branch hairs are expanded or arrays allocated - so that, say,
``branch_count = 10**12`` fails at once with :class:`fhm.errors.LimitError` instead of
running the machine out of memory. The defaults allow about 50 times the paper's head
(76,619 hairs) and a 10^6-10^7 hair scale study; raise them by assignment if a machine has the
memory (``fhm.model.limits.MAX_HAIRS = ...``).
"""

MAX_HAIRS = 50_000_000
"""Most hairs (guides + branches, or explicit strands) one object may describe."""

MAX_POINTS = 500_000_000
"""Most polyline points one object may describe once expanded (6 GB of float32 xyz)."""

MAX_TIME_SAMPLES = 1_000_000
"""Most frames (USD time samples) one animation may have, whatever their size: the sample times
alone are a Python list, read before any frame's points (a corrupt or hostile file can claim billions)."""

MAX_SEED = 2**31 - 1
"""Largest seed: seeds are stored as a USD ``int`` (32-bit) primvar."""

MAX_HEAD_VERTICES = 5_000_000
"""Most vertices of a head mesh (:func:`fhm.model.load_head`): 100 times a dense 50k-triangle scan."""

MAX_HEAD_FACES = 10_000_000
"""Most triangles of a head mesh."""

MAX_HEAD_FILE_BYTES = 2 << 30
"""Largest head mesh file (2 GiB) read at all."""
