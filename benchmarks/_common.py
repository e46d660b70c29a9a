"""Shared benchmark helpers: machine information, timing, the JSON result shape."""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable


def machine() -> dict:
    """Facts about the machine and library versions, recorded with every result."""
    info = {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
    }
    try:
        with open("/proc/meminfo") as fh:
            kb = int(fh.readline().split()[1])
        info["memory_gib"] = round(kb / 2**20, 1)
    except OSError:
        pass
    for mod in ("numpy", "numba", "pxr", "OpenImageIO", "vtk"):
        try:
            m = __import__(mod)
            info[mod] = getattr(m, "__version__", None) or getattr(m, "VERSION_STRING", None) or "present"
        except Exception:  # a missing optional package is not an error here
            continue
    try:  # the package's own version (26.11); Usd.GetVersion() is (0, 26, 11), which reads as "0.26.11"
        from importlib.metadata import version

        info["pxr"] = version("usd-core")
    except Exception:
        try:
            from pxr import Usd

            info["pxr"] = ".".join(str(v) for v in Usd.GetVersion()[1:])
        except Exception:
            pass
    return info


def timeit(fn: Callable[[], object], *, runs: int = 5, warmup: int = 1) -> tuple[float, list[float]]:
    """Median wall time of ``fn()`` over ``runs`` calls after ``warmup`` untimed calls."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def timed_case(name: str, fn: Callable[[], object], *, runs: int = 5, warmup: int = 1,
               peer: str | None = None, peer_fn: Callable[[], object] | None = None, **extra) -> dict:
    """One timing case, optionally against a peer timed in the same run (ratio = peer / ours)."""
    med, times = timeit(fn, runs=runs, warmup=warmup)
    case = {"name": name, "median_s": med, "runs": len(times)}
    if peer_fn is not None:
        pmed, _ = timeit(peer_fn, runs=runs, warmup=warmup)
        case.update(peer=peer, peer_median_s=pmed, ratio=pmed / med if med > 0 else float("inf"))
    case.update(extra)
    return case


def result(benchmark: str, cases: list[dict], **extra) -> dict:
    """The JSON document of one benchmark run."""
    return {"benchmark": benchmark, "machine": machine(), "cases": cases, **extra}


def write_json(doc: dict, path: str | os.PathLike) -> None:
    """Write ``doc`` as JSON atomically (temp file, then rename): a full disk or a missing directory is
    an FhmError naming ``path``, and the old file (if any) is kept."""
    from fhm._files import atomic_path
    from fhm.errors import FhmError

    text = json.dumps(doc, indent=2, sort_keys=False) + "\n"
    with atomic_path(path, FhmError) as tmp:
        tmp.write_text(text)


def fresh_process_seconds(setup: str, stmt: str) -> float:
    """Seconds ``stmt`` takes in a new Python process after ``setup`` (JIT warm-up from numba's cache).

    Warm-up measured inside a process that already ran the kernels would read as zero.
    """
    import subprocess

    code = (f"{setup}\nimport time\nt = time.perf_counter()\n{stmt}\n"
            "print(repr(time.perf_counter() - t))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


QUICK = (("--quick",), {"action": "store_true", "help": "smaller cases, fewer repetitions"})


def generic_table(doc: dict) -> str:
    """A Markdown table of any benchmark result (timing cases with their peer and ratio)."""
    rows = ["| case | median (s) | runs | peer | peer median (s) | ratio (peer / ours) |",
            "|---|---:|---:|---|---:|---:|"]
    for c in doc["cases"]:
        if c.get("median_s") is not None:
            peer = (f"| {c['peer']} | {c['peer_median_s']:.4g} | {c['ratio']:.2f}x |" if "peer" in c else "| | | |")
            rows.append(f"| {c['name']} | {c['median_s']:.4g} | {c['runs']} {peer}")
        else:
            rows.append(f"| {c['name']} | values {c.get('values', '')} | bytes {c.get('bytes', '')} | | | |")
    return "\n".join(rows)


def bench_main(name: str, description: str, run: Callable[[argparse.Namespace], dict],
               table: Callable[[dict], str] = generic_table, argv=None, *, options=(QUICK,),
               after: Callable[[dict, argparse.Namespace], None] | None = None) -> None:
    """The ``python -m benchmarks.<name>`` command: run, print the table, optionally write JSON."""
    ap = argparse.ArgumentParser(prog=f"python -m benchmarks.{name}", description=description.splitlines()[0])
    ap.add_argument("--json", metavar="OUT", help="write the result as JSON (DESIGN.md's shape)")
    for flags, kw in options:
        ap.add_argument(*flags, **kw)
    args = ap.parse_args(argv)
    doc = run(args)
    print(table(doc))  # noqa: T201 - a command's output
    if args.json:
        write_json(doc, args.json)
    if after is not None:
        after(doc, args)
