"""fhm's benchmarks: each module has ``run(...) -> dict`` and a ``__main__``; ``fhm bench`` calls them.

Every result follows DESIGN.md's JSON shape::

    {"benchmark": NAME, "machine": {...}, "cases": [{"name", "median_s", "runs",
      ["peer", "peer_median_s", "ratio"]} | {"name", "values", "bytes"}, ...]}

``ratio`` is peer time / our time (> 1 means faster than the peer), measured in the same run.
"""
