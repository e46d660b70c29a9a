"""The mutation fuzz through every command of the ``fhm`` CLI that reads a file.

The seeded mutations of :func:`test_hardening_io.mutate` (bit flips, truncations, spliced blocks,
header counts set to extremes) of real .usda, .usdc, .hair and .tfx files are given to ``import``,
``render``, ``expand``, ``animate``, ``fit``, ``export`` (write, and ``--check``) and ``inspect
--screenshot``. Each run must end in success (0; ``export --check`` may also report findings, 1) or
in exit 2 with exactly one ``error:`` line on stderr; no traceback, nothing on stderr but ``error:``
and ``warning:`` lines (USD's own warnings about a corrupt file included), and no output left behind
by a failed run: the output directory is empty afterwards.

The commands run in a child process per format (``fhm.cli.main`` in-process, file descriptors 1
and 2 captured per run), under an address-space limit, since a corrupt crate can crash USD; a
crash is recorded against the run that caused it. ``FHM_HARDENING_SLOW=1`` adds 40 more mutations
per format (``-m slow``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import fhm
import fhm.generate
import fhm.io

TESTS = Path(__file__).resolve().parent
sys.path.insert(0, str(TESTS))
from test_hardening_io import CHILD_MEMORY, SLOW, SLOW_VARIABLE, TFX, mutate  # noqa: E402

COMMANDS: dict[str, list[str]] = {
    "import": ["import", "{IN}", "-o", "{OUT}/strands.usdc"],
    "render": ["render", "{IN}", "-o", "{OUT}/image.png", "--size", "40"],
    "expand": ["expand", "{IN}", "-o", "{OUT}/strands.usdc"],
    "animate": ["animate", "{IN}", "-o", "{OUT}/anim.usdc", "--frames", "2"],
    "fit": ["fit", "{IN}", "-o", "{OUT}/fit.usdc", "--bundles", "3", "--no-image", "--json", "{OUT}/fit.json"],
    "export": ["export", "{IN}", "-o", "{OUT}/export.usda", "--target", "blender"],
    "check": ["export", "{IN}", "--check"],
    "inspect": ["inspect", "{IN}", "--screenshot", "{OUT}/shot.png", "--size", "64,48"],
}
"""Every command that reads a file, with small settings; ``{IN}`` is the mutated file, ``{OUT}`` an
empty directory that must stay empty when the command fails."""
FORMATS = {".usda": ("groom.usda",), ".usdc": ("groom.usdc", "strands.usdc"), ".hair": ("strands.hair",),
           ".tfx": ("ponytail.tfx",)}
SEEDS = range(2000, 2012)
"""12 mutations per format (all four kinds, three times) through all 8 commands: 384 runs."""
SLOW_SEEDS = range(3000, 3040)


@dataclass
class Run:
    seed: int
    command: str
    mutation: str
    status: int | str  # exit status, or "crash"
    stderr: str
    left: list[str]  # files in the output directory after a failed run

    def describe(self, fmt: str) -> str:
        return (f"{fmt} seed {self.seed} ({self.mutation}), fhm {self.command}: status {self.status}, "
                f"left {self.left}, stderr: {self.stderr[-600:]!r}")


def problems(r: Run) -> list[str]:
    """What is wrong with a run (empty: it ended as a run must)."""
    out = []
    if r.status == "crash" or r.status not in ((0, 1, 2) if r.command == "check" else (0, 2)):
        out.append(f"exit status {r.status}")
    lines = r.stderr.splitlines()
    if "Traceback" in r.stderr:
        out.append("a traceback")
    stray = [line for line in lines if not line.startswith(("error: ", "warning: ", "check ("))]
    if stray:
        out.append(f"stray stderr lines (first: {stray[0][:200]!r})")
    if r.status == 2 and sum(line.startswith("error: ") for line in lines) != 1:
        out.append("not exactly one error: line")
    if r.status != 0 and r.left:
        out.append(f"left {r.left} behind")
    return out


# --------------------------------------------------------------------------------------------
# the child: runs fhm.cli.main on every (seed, command) of a job, one JSON line per run
# --------------------------------------------------------------------------------------------
def _captured(argv: list[str]) -> tuple[int, str]:
    """``fhm.cli.main(argv)`` with fds 1 and 2 pointed at temporary files: (status, stderr)."""
    from fhm.cli import main

    saved = os.dup(1), os.dup(2)
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(out.fileno(), 1)
        os.dup2(err.fileno(), 2)
        try:
            try:
                status = main(argv)
            except SystemExit as exc:
                status = exc.code if isinstance(exc.code, int) else 2
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
        err.seek(0)
        return status, err.read().decode("utf-8", "replace")


def _child() -> None:
    job = json.loads(sys.stdin.read())
    sources = [Path(p) for p in job["sources"]]
    work = Path(job["directory"])
    for seed, command in job["runs"]:
        print(json.dumps({"start": [seed, command]}), flush=True)
        src = sources[(seed // 4) % len(sources)]
        mutated, what = mutate(src.read_bytes(), job["suffix"], seed)
        path = work / f"mutation-{seed}{job['suffix']}"
        path.write_bytes(mutated)
        out = work / f"out-{seed}-{command}"
        out.mkdir()
        argv = [a.replace("{IN}", str(path)).replace("{OUT}", str(out)) for a in COMMANDS[command]]
        status, err = _captured(argv)
        left = sorted(p.name for p in out.iterdir())
        for p in out.iterdir():
            p.unlink()
        out.rmdir()
        print(json.dumps(Run(seed, command, f"{src.name}: {what}", status, err, left if status else []).__dict__),
              flush=True)


def _limit_memory() -> None:
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (CHILD_MEMORY, CHILD_MEMORY))


def run_in_children(sources: list[Path], suffix: str, runs: list[tuple[int, str]], directory: Path) -> list[Run]:
    """``runs`` in child processes; a child that dies is restarted after the run that killed it."""
    results: dict[tuple[int, str], Run] = {}
    todo = list(runs)
    code = f"import sys; sys.path.insert(0, {str(TESTS)!r}); import test_hardening_fuzz_cli as t; t._child()"
    env = {**os.environ, "FHM_DEBUG": ""}
    while todo:
        job = json.dumps({"sources": [str(p) for p in sources], "suffix": suffix, "runs": todo,
                          "directory": str(directory)})
        proc = subprocess.run([sys.executable, "-c", code], input=job, capture_output=True,
                              text=True, errors="replace", timeout=300 + 10 * len(todo),
                              preexec_fn=_limit_memory, env=env)
        started = None
        for line in proc.stdout.splitlines():
            record = json.loads(line)
            if "start" in record:
                started = tuple(record["start"])
            else:
                results[(record["seed"], record["command"])] = Run(**record)
        if proc.returncode == 0:
            break
        if started is None or started in results:
            raise RuntimeError(f"the fuzz child failed outside a run (status {proc.returncode}): {proc.stderr[-2000:]}")
        seed, command = started
        results[started] = Run(seed, command, "see the seed", "crash", proc.stderr[-600:], [])
        todo = todo[todo.index(list(started)) + 1:]
    return [results[tuple(r)] for r in runs if tuple(r) in results]


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> dict[str, list[Path]]:
    d = tmp_path_factory.mktemp("cli-fuzz-sources")
    g = fhm.generate.paper(bundles=20)
    strands = fhm.generate.expand(g.with_(branch_count=np.minimum(g.branch_count, 10)))
    files = {
        "groom.usda": fhm.io.save(g.with_(head=None), d / "groom.usda"),  # the head's mesh would take most flips
        "groom.usdc": fhm.io.save(g, d / "groom.usdc"),
        "strands.usdc": fhm.io.save(strands, d / "strands.usdc"),
        "strands.hair": fhm.io.save(strands, d / "strands.hair"),
        "ponytail.tfx": d / "ponytail.tfx",
    }
    files["ponytail.tfx"].write_bytes(TFX.read_bytes())
    return {fmt: [files[n] for n in names] for fmt, names in FORMATS.items()}


_CACHE: dict = {}


def fuzz(sources, fmt: str, seeds, tmp_path_factory) -> list[Run]:
    key = (fmt, tuple(seeds))
    if key not in _CACHE:
        runs = [[s, c] for s in seeds for c in COMMANDS]
        _CACHE[key] = run_in_children(sources[fmt], fmt, runs, tmp_path_factory.mktemp(f"cli-fuzz{fmt}"))
    return _CACHE[key]


def test_problems_are_recognised():
    good = Run(1, "render", "m", 2, "error: f.usda: bad\n", [])
    assert problems(good) == []
    assert problems(Run(1, "import", "m", 0, "warning: f.usdc: USD reported a problem\n", [])) == []
    assert problems(Run(1, "check", "m", 1, "error: /G.points: x [curves.points]\ncheck (generic): 1 errors\n", [])) == []
    assert "a traceback" in problems(Run(1, "render", "m", 2, "Traceback (most recent call last):\nerror: x\n", []))
    assert any("stray" in p for p in problems(Run(1, "render", "m", 0, "Warning: in AppendChild at line 8\n", [])))
    assert any("one error" in p for p in problems(Run(1, "render", "m", 2, "error: a\nerror: b\n", [])))
    assert any("left" in p for p in problems(Run(1, "render", "m", 2, "error: a\n", [".image.png.tmp1"])))
    assert problems(Run(1, "render", "m", "crash", "", [])) == ["exit status crash"]
    assert problems(Run(1, "render", "m", 1, "error: a\n", [])) == ["exit status 1"]


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_every_command_on_mutated_files_ends_cleanly(sources, fmt, tmp_path_factory):
    runs = fuzz(sources, fmt, SEEDS, tmp_path_factory)
    assert len(runs) == len(SEEDS) * len(COMMANDS)
    bad = [f"{r.describe(fmt)}: {'; '.join(problems(r))}" for r in runs if problems(r)]
    assert not bad, f"{len(bad)} of {len(runs)} runs:\n" + "\n".join(bad[:20])
    # the fuzz reaches past the readers: on the binary formats some mutations still load and the
    # commands run to the end (in the text file nearly every flip is a USD parse error)
    statuses = {r.status for r in runs}
    assert 2 in statuses, statuses
    if fmt != ".usda":
        assert 0 in statuses, statuses


@pytest.mark.slow
@pytest.mark.skipif(not SLOW, reason=f"40 more mutations per format through every command: set {SLOW_VARIABLE}=1")
@pytest.mark.parametrize("fmt", list(FORMATS))
def test_every_command_on_mutated_files_slow(sources, fmt, tmp_path_factory):
    runs = fuzz(sources, fmt, SLOW_SEEDS, tmp_path_factory)
    bad = [f"{r.describe(fmt)}: {'; '.join(problems(r))}" for r in runs if problems(r)]
    assert not bad, f"{len(bad)} of {len(runs)} runs:\n" + "\n".join(bad[:30])
