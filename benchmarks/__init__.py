"""fhm's benchmarks: each module has ``run(...) -> dict`` and a ``__main__``; ``fhm bench`` calls them.

Every result follows DESIGN.md's JSON shape::

    {"benchmark": NAME, "machine": {...}, "cases": [{"name", "median_s", "runs",
      ["peer", "peer_median_s", "ratio"]} | {"name", "values", "bytes"}, ...]}

``ratio`` is peer time / our time (> 1 means faster than the peer), measured in the same run.

:data:`REGISTRY` names every benchmark, its module and the command-line options its ``run``
takes; :meth:`Benchmark.run` is the one way to call them (``fhm bench`` and ``fhm.study`` do).
Importing this package is cheap: a benchmark's module (numpy, numba, pxr...) is imported when
it runs.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from dataclasses import dataclass
from types import ModuleType

OPTIONS = ("quick", "workers", "scheduler")
"""The options ``fhm bench`` passes on, each to the benchmarks that declare it."""


@dataclass(frozen=True)
class Benchmark:
    """One benchmark: ``name`` (``fhm bench NAME``), its ``module``, a one-line ``description``, and the
    ``options`` (a subset of :data:`OPTIONS`) its module's ``run`` takes."""

    name: str
    module: str
    description: str
    options: frozenset[str] = frozenset()

    def __post_init__(self) -> None:
        unknown = set(self.options) - set(OPTIONS)
        if unknown:
            raise ValueError(f"benchmark {self.name!r}: unknown options {sorted(unknown)}")

    def load(self) -> ModuleType:
        """The benchmark's module (imported now)."""
        return importlib.import_module(self.module)

    def check(self, *, quick: bool = False, workers: str | Sequence[int] | None = None,
              scheduler: str | None = None) -> None:
        """Raise :class:`fhm.errors.FhmError` for a given option this benchmark does not take."""
        given = {"quick": quick, "workers": workers, "scheduler": scheduler}
        for option in OPTIONS:
            if given[option] and option not in self.options:
                from fhm.errors import FhmError

                takers = "|".join(n for n, b in REGISTRY.items() if option in b.options)
                raise FhmError(f"--{option} applies to `fhm bench {takers}`, not `{self.name}`")

    def run(self, *, quick: bool = False, workers: str | Sequence[int] | None = None,
            scheduler: str | None = None) -> dict:
        """Run the benchmark with the given options and return its JSON document.

        ``workers`` is a list of worker counts or their text (``"1,2"``, as ``--workers`` takes it).
        An option the benchmark does not declare raises :class:`fhm.errors.FhmError` before anything
        runs; the module's ``run`` is called with its declared options only.
        """
        self.check(quick=quick, workers=workers, scheduler=scheduler)
        kwargs: dict = {}
        if "quick" in self.options:
            kwargs["quick"] = bool(quick)
        if workers:
            from .scale import parse_workers

            kwargs["workers"] = parse_workers(workers) if isinstance(workers, str) else [int(w) for w in workers]
        if scheduler:
            kwargs["scheduler"] = scheduler
        return self.load().run(**kwargs)

    def table(self, doc: dict) -> str:
        """The Markdown table of a result: the module's ``table`` if it has one, else the generic one."""
        from ._common import generic_table

        return getattr(self.load(), "table", generic_table)(doc)


def _entry(name: str, description: str, *options: str) -> tuple[str, Benchmark]:
    return name, Benchmark(name, f"{__name__}.{name}", description, frozenset(options))


REGISTRY: dict[str, Benchmark] = dict((
    _entry("storage", "values and file bytes: the fractional groom against per-strand hair (Fig. 1(f))"),
    _entry("generate", "branch expansion against the memory floor and the NumPy reference", "quick"),
    _entry("render", "the numba renderer against VTK drawing the same polylines; the physical mode against Mitsuba at equal FLIP",
           "quick"),
    _entry("animate", "one simulation frame against the NumPy step; 100 frames to USD", "quick"),
    _entry("io", "USD write and read of the groom against the per-strand baseline file", "quick"),
    _entry("scale", "10^3 to 10^6 hairs: generation, render time and bytes, log-log slopes",
           "quick", "workers", "scheduler"),
    _entry("fit", "fitting 10,000 strands into 500 bundles, and its two inner searches", "quick"),
))
"""Every benchmark by name, in the order ``fhm bench all`` runs them."""


def get(name: str) -> Benchmark:
    """The registry entry ``name``; :class:`fhm.errors.FhmError` naming the known ones otherwise."""
    try:
        return REGISTRY[name]
    except KeyError:
        from fhm.errors import FhmError

        raise FhmError(f"no benchmark {name!r}; known: {', '.join(REGISTRY)}") from None

