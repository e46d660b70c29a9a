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
    """Median wall time of ``fn()`` over ``runs`` calls after ``warmup`` untimed calls (a case with no
    peer; a case with one alternates them: :func:`alternated`)."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def alternated(fns: dict[str, Callable[[], object]], *, runs: int | dict[str, int] = 5,
               warmup: int | dict[str, int] = 1) -> dict[str, list[float]]:
    """Wall times of each of ``fns`` (name -> callable), called in turn (A B A B ...) so that the
    machine's noise falls on all of them.

    ``runs`` and ``warmup`` are one count for all or a count per name (a slow peer may run fewer
    times: it then takes part in the first rounds only). The warm-up calls alternate too and are not
    kept. The calls follow each other without pauses: on the shared test machine a call after a 0.5 s
    idle pause ran about 28 ms slower than one right after another call (see :func:`benchmarks.render.run`).
    """
    names = list(fns)
    n_runs = {k: runs[k] if isinstance(runs, dict) else runs for k in names}
    n_warm = {k: warmup[k] if isinstance(warmup, dict) else warmup for k in names}
    times: dict[str, list[float]] = {k: [] for k in names}
    for r in range(max(n_warm.values(), default=0)):
        for k in names:
            if r < n_warm[k]:
                fns[k]()
    for r in range(max(n_runs.values(), default=0)):
        for k in names:
            if r < n_runs[k]:
                t0 = time.perf_counter()
                fns[k]()
                times[k].append(time.perf_counter() - t0)
    return times


def alternated_values(fns: dict[str, Callable[[], float]], *, runs: int | dict[str, int] = 3) -> dict[str, list[float]]:
    """What each of ``fns`` (name -> callable returning seconds it measured itself, e.g. in a fresh
    process: :func:`fresh_process_seconds`) returns, called in turn (A B A B ...) as in
    :func:`alternated`; ``runs`` is one count for all or a count per name. No warm-up: each call is
    its own first call."""
    names = list(fns)
    n_runs = {k: runs[k] if isinstance(runs, dict) else runs for k in names}
    values: dict[str, list[float]] = {k: [] for k in names}
    for r in range(max(n_runs.values(), default=0)):
        for k in names:
            if r < n_runs[k]:
                values[k].append(float(fns[k]()))
    return values


def memory_available() -> int | None:
    """MemAvailable of /proc/meminfo in bytes (None where there is no /proc)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def spread(times: list[float], prefix: str = "") -> dict:
    """``{prefix}min_s``, ``{prefix}median_s``, ``{prefix}max_s`` and ``{prefix}runs`` of ``times``."""
    return {f"{prefix}min_s": min(times), f"{prefix}median_s": statistics.median(times),
            f"{prefix}max_s": max(times), f"{prefix}runs": len(times)}


def with_peer(case: dict, peer: str, times: list[float]) -> dict:
    """``case`` (with its own :func:`spread`) plus the peer's name, spread, ``ratio`` (peer median /
    ours) and ``overlap``: whether the two min-max ranges overlap (then the ratio is within the noise)."""
    case.update(peer=peer, **spread(times, "peer_"))
    med, pmed = case["median_s"], case["peer_median_s"]
    case["ratio"] = pmed / med if med > 0 else float("inf")
    case["overlap"] = bool(max(case["min_s"], case["peer_min_s"]) <= min(case["max_s"], case["peer_max_s"]))
    return case


def timed_case(name: str, fn: Callable[[], object], *, runs: int = 5, warmup: int = 1,
               peer: str | None = None, peer_fn: Callable[[], object] | None = None,
               peer_runs: int | None = None, peer_warmup: int | None = None, **extra) -> dict:
    """One timing case, ours and optionally a peer timed in the same run, alternately (A B A B):
    min / median / max and runs of each, ratio = peer / ours, and whether their ranges overlap.

    The peer gets ``runs`` and ``warmup`` too unless ``peer_runs`` / ``peer_warmup`` say otherwise
    (a slow peer in a quick run).
    """
    if peer_fn is None:
        _, times = timeit(fn, runs=runs, warmup=warmup)
        return {"name": name, **spread(times), **extra}
    t = alternated({"ours": fn, "peer": peer_fn},
                   runs={"ours": runs, "peer": runs if peer_runs is None else peer_runs},
                   warmup={"ours": warmup, "peer": warmup if peer_warmup is None else peer_warmup})
    return {**with_peer({"name": name, **spread(t["ours"])}, peer, t["peer"]), **extra}


def seconds(c: dict, prefix: str = "", digits: int = 4) -> str:
    """A case's time as "min / median / max" seconds (one number when it ran once)."""
    med = c[f"{prefix}median_s"]
    lo, hi = c.get(f"{prefix}min_s", med), c.get(f"{prefix}max_s", med)
    if c.get(f"{prefix}runs", 1) == 1 or lo == hi:
        return f"{med:.{digits}f}"
    return f"{lo:.{digits}f} / {med:.{digits}f} / {hi:.{digits}f}"


def ratio_text(c: dict, digits: int = 2) -> str:
    """A case's ratio, marked when the two ranges overlap (the difference is within the noise); below 0.01
    with two more digits (a one-off cost against a peer's near-zero one would read as 0.00x)."""
    r = c["ratio"]
    d = digits + 2 if 0 < r < 0.01 else digits
    return f"{r:.{d}f}x" + (" (ranges overlap)" if c.get("overlap") else "")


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
    """A Markdown table of any benchmark result (timing cases with their spread, peer and ratio)."""
    rows = ["| case | min / median / max (s) | runs | peer | peer min / median / max (s) | peer runs | "
            "ratio (peer / ours) |", "|---|---:|---:|---|---:|---:|---:|"]
    for c in doc["cases"]:
        if c.get("median_s") is not None:
            peer = (f"| {c['peer']} | {seconds(c, 'peer_')} | {c.get('peer_runs', '')} | {ratio_text(c)} |"
                    if "peer" in c else "| | | | |")
            rows.append(f"| {c['name']} | {seconds(c)} | {c.get('runs', 1)} {peer}")
        elif "skipped" in c:
            rows.append(f"| {c['name']} | {c['skipped']} | | | | | |")
        else:
            rows.append(f"| {c['name']} | values {c.get('values', '')} | bytes {c.get('bytes', '')} | | | | |")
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
