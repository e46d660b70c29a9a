"""Every shell command in the documentation runs as written (issue 20).

THE RULE every page follows (README.md and docs/*.md): a page's commands are typed at the root of a
clone with the environment active, and they read only ``tests/data`` and files made by an earlier
command on the same page. This file runs each page's commands in order, as written, in a fresh
temporary directory that holds ``tests`` (a symlink to the repository's ``tests/``, so
``tests/data/...`` reads as it does from the root) and an empty ``docs/`` (the README writes a
screenshot there); everything the commands write lands in that directory, never in the clone.

What is checked, per page (one parametrized test per page, so a failure names the page; its message
names the command, its line and what it printed):

- every command exits with status 0, and every output it names (``-o``/``--output``,
  ``--screenshot``, ``--json``, each frame of an ``-o`` pattern with ``--frames``, ``--out``'s
  REPORT.md) exists and is not empty, inside the temporary directory;
- every picture the page shows, ``![...](path.png)``, is made by a command on the page (the file that
  command writes at the picture's path from the root, or else of the picture's file name) and equals
  the committed PNG byte for byte. fhm's PNGs are deterministic for equal input (the renderer's
  kernels are; OpenImageIO writes no time stamp), and so are ``fhm inspect``'s offscreen VTK
  screenshots on one machine (checked across processes). A screenshot depends on the OpenGL
  implementation (here EGL on Mesa's software rasterizer), so on another one it may differ: the
  failure then gives the pixel difference.

``fhm`` commands run in this process through ``fhm.cli.main(argv)``, the console script's own entry
point, with ``argv`` split as the shell splits the line (quotes, ``#`` comments, ``&&`` chains):
starting a Python process per command (imports, numba's cached kernels) would cost about 1.5 s
each, which this file's budget (about 90 s for all pages, CI being near its limit) cannot pay.

Commands that are not run are listed below with the reason, and still checked:

- ``HEAVY``: too slow for the budget (each over about 20 s, or too slow for the file's total).
  They run with ``--help`` instead: every flag the page gives them must be in that help (parsed from
  its output), and fhm's own parser must accept the whole command line. ``FHM_DOCS_ALL=1`` runs them
  too, as written, in their place in the page (``fhm reproduce`` alone takes about 12 minutes).
- ``NOT_RUN``: commands no test can run as written (a window, a DCC, a cluster at a placeholder
  address, installing the environment, the whole test suite, or a README line that is wrong as
  written). They get the same ``--help`` check when their program is installed here.

Every entry of those lists must still name a command on its page (a test fails on stale entries).
"""

from __future__ import annotations

import contextlib
import functools
import io
import os
import re
import shlex
import shutil
import struct
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = ["README.md"] + sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("*.md"))
RUN_ALL = os.environ.get("FHM_DOCS_ALL", "") not in ("", "0")
"""``FHM_DOCS_ALL=1``: run the HEAVY commands too."""
UPDATE = os.environ.get("FHM_DOCS_UPDATE", "") not in ("", "0")
"""``FHM_DOCS_UPDATE=1``: write what the commands make over a docs page's own pictures (docs/<page>_*.png)
instead of failing when they differ, e.g. after a change to the renderer; then look at them."""

SHELL_LANGUAGES = {"sh", "console", "shell", "bash"}
"""Fenced blocks in these languages hold commands; an unlabelled block does when its first command is a
known program (the README's unlabelled blocks also hold file layouts)."""

PROGRAMS = {"fhm", "python3", "dask", "dask-scheduler", "dask-worker", "usdview",
            ".venv/bin/fhm", ".venv/bin/python", ".venv/bin/pip", ".venv/bin/ruff"}
"""Programs the pages run; ``fhm`` (and ``.venv/bin/fhm``) is the only one this file runs."""

MAX_PICTURE = 512
"""A docs page's own pictures (docs/<page>_*.png) are at most this many pixels on a side."""

# --------------------------------------------------------------------------------------------
# the commands that are not run by default, and why (times: this 2-core machine, warm numba cache)
# --------------------------------------------------------------------------------------------
HEAVY: dict[tuple[str, str], str] = {
    ("README.md", ".venv/bin/fhm reproduce"): "the whole report: about 12 minutes",
    ("docs/reproduce.md", "fhm reproduce"): "the whole report: about 12 minutes",
    ("docs/reproduce.md", "fhm reproduce --quick --out quick-report"): "the quick report: several minutes",
    ("docs/reproduce.md", "fhm reproduce --out my-report --hair tests/data/tressfx/TestHair1.tfx"):
        "the whole report and one more fit sweep: over 12 minutes",
    ("README.md", "fhm render paper.usdc -o poster.exr --size 8192 --tiles 8 --workers 2"):
        "an 8192 x 8192 render on a local cluster: minutes",
    ("docs/farm.md", "fhm render paper.usdc -o poster.exr --size 8192 --tiles 8 --workers 2"):
        "an 8192 x 8192 render on a local cluster: minutes",
    ("README.md", "fhm render paper.usdc -o fig5-mitsuba.exr --renderer mitsuba --spp 256"):
        "path tracing with Mitsuba at 256 samples per pixel: minutes",
    ("README.md", "fhm fit paper-strands.usdc -o refit.usdc --bundles 1722"):
        "76,619 strands into 1722 bundles: about a minute (up to two on a busy machine)",
    ("docs/fit.md", "fhm fit paper-strands.usdc -o refit.usdc --bundles 1722"):
        "76,619 strands into 1722 bundles: about a minute (up to two on a busy machine)",
    ("docs/fit.md", "fhm groom --preset paper -o paper.usdc"): "makes only the input of the heavy fit below",
    ("docs/fit.md", "fhm expand paper.usdc -o paper-strands.usdc"): "makes only the input of the heavy fit below",
    ("README.md", "fhm compare tests/data/tressfx/ponytail_side.tfx tests/data/tressfx/bear.tfx --json compare.json"):
        "the comparison study on two grooms, one the 48,113-hair bear: minutes",
    ("docs/compare.md",
     "fhm compare tests/data/tressfx/ponytail_side.tfx tests/data/tressfx/bear.tfx --json compare-study.json"):
        "the comparison study on two grooms, one the 48,113-hair bear: minutes",
    ("README.md", "fhm bench storage --json storage.json"):
        "writes the paper head's 65 MB per-strand .usda: about 8 s, over the file's budget",
    ("README.md", "fhm render wind.usdc --frames 0-20 -o frames/hair.####.png --workers 2"):
        "21 frames on a local cluster: about 25 s (docs/farm.md runs the same, smaller)",
    ("README.md", "fhm animate paper.usdc -o gale.usdc --frames 100 --wind 12,0,-2 --fps 30"):
        "100 frames of simulation: about 11 s, over the file's budget",
    ("README.md", "fhm groom --head tests/data/heads/head.ply -o mesh.usdc"):
        "cleans the mesh and grows the groom on it: about 9 s, over the file's budget",
    ("README.md", "fhm inspect mesh.usdc --screenshot docs/mesh_head.png --size 900,600"):
        "a 900 x 600 screenshot of the mesh head (and it needs mesh.usdc above): about 9 s",
    ("README.md", "fhm compare tests/data/tressfx/ponytail_side.tfx --budget 10 --budget 35 --splits 3 "
                  "--representation fractional-shape --image-size 0"):
        "three splits at two budgets: over the file's budget (docs/compare.md runs a smaller one)",
    ("README.md", "fhm inspect paper.usdc --screenshot docs/inspector.png --size 1024,768"):
        "a 1024 x 768 screenshot of 76,619 hairs: about 8 s, over the file's budget "
        "(docs/inspect.md runs the same at 512 x 384)",
    ("README.md", "fhm inspect paper.usdc --screenshot rand.png --color-by randomness --envelopes --no-branches"):
        "a 1024 x 768 screenshot: about 8 s, over the file's budget (docs/inspect.md runs the same on a fit)",
    ("README.md", "fhm inspect wind.usdc --screenshot f10.png --frame 10"):
        "a 1024 x 768 screenshot of 76,619 hairs: about 9 s, over the file's budget "
        "(docs/inspect.md runs the same at 512 x 384)",
}
"""(page, command as written): why it runs only with ``--help`` unless ``FHM_DOCS_ALL=1``."""

NOT_RUN: dict[tuple[str, str], str] = {
    ("README.md", "python3 -m venv .venv"): "sets up the environment this test runs in",
    ("README.md", ".venv/bin/pip install -e ."): "installs fhm into the environment this test runs in",
    ("README.md", ".venv/bin/pip install -e '.[test]'"): "installs fhm into the environment this test runs in",
    ("README.md", ".venv/bin/python -m pytest"): "the whole test suite, this file included (CI runs it: .ci/run)",
    ("README.md", '.venv/bin/python -m pytest -m "not slow"'): "the test suite, this file included",
    ("README.md", ".venv/bin/ruff check ."): "lints the clone itself (tests/test_lint.py runs ruff)",
    ("README.md", "FHM_HARDENING_SLOW=1 .venv/bin/python -m pytest -m slow tests/test_hardening_io.py "
                  "tests/test_hardening_fuzz_cli.py"): "the slow hardening suite: many minutes",
    ("README.md", "FHM_REPORT_TESTS=1 .venv/bin/python -m pytest tests/test_reproduce.py"):
        "the report's tests: a whole quick report, about 5 minutes",
    ("README.md", "fhm inspect paper.usdc"): "opens a window",
    ("docs/inspect.md", "fhm inspect paper.usdc"): "opens a window",
    ("docs/exporting.md", "usdview head_hair.usdc"): "a viewer with a window (not in the usd-core wheel)",
    ("docs/farm.md", "dask scheduler"): "a server that runs until it is stopped",
    ("docs/farm.md", "dask worker tcp://HOST:8786 --nthreads 1 --nworkers 4"): "a server, at a placeholder address",
    ("docs/farm.md", "fhm render wind.usdc --frames 0-8 -o /shared/frames/hair.####.png --scheduler tcp://HOST:8786"):
        "needs a running cluster at a placeholder address",
    ("docs/reproduce.md", "fhm reproduce --scheduler tcp://HOST:8786"): "needs a running cluster at a placeholder address",
    ("README.md", "fhm render wind.usdc --frames 0-20 -o frames/hair.####.png --scheduler tcp://farm:8786 --size 2048"):
        "needs a running cluster at a placeholder address",
    ("README.md", "fhm render wind.usdc --frames 0-20 -o /shared/frames/hair.####.png --scheduler tcp://HOST:8786"):
        "needs a running cluster at a placeholder address",
    ("README.md", "dask scheduler"): "a server that runs until it is stopped",
    ("README.md", "dask worker tcp://HOST:8786 --nthreads 1 --nworkers 4"): "a server, at a placeholder address",
    ("README.md", "fhm reproduce --scheduler tcp://HOST:8786"): "needs a running cluster at a placeholder address",
}
"""(page, command as written): why no test runs it; checked with ``--help`` where its program is installed."""

KNOWN_PICTURES: dict[tuple[str, str], str] = {
    ("README.md", "docs/mesh_head.png"): "made by a command this file runs only with FHM_DOCS_ALL=1 (HEAVY)",
    ("README.md", "docs/inspector.png"): "made by a command this file runs only with FHM_DOCS_ALL=1 (HEAVY)",
}
"""(page, picture): why it is not compared with what the page's commands make."""


# --------------------------------------------------------------------------------------------
# reading the pages
# --------------------------------------------------------------------------------------------
@dataclass
class Command:
    page: str
    line: int
    text: str  # as written, without its comment and surrounding blanks
    argv: list[str]
    env: dict[str, str] = field(default_factory=dict)

    @property
    def program(self) -> str:
        return self.argv[0]

    @property
    def is_fhm(self) -> bool:
        return self.program in ("fhm", ".venv/bin/fhm")

    @property
    def key(self) -> tuple[str, str]:
        return (self.page, self.text)

    def __str__(self) -> str:
        return f"{self.page}:{self.line}: {self.text}"


def _strip_comment(line: str) -> str:
    """The line without its shell comment: a ``#`` that starts a word, outside quotes (``hair.####.png`` keeps
    its ``#``)."""
    quote = None
    for i, c in enumerate(line):
        if quote:
            if c == quote:
                quote = None
        elif c in "'\"":
            quote = c
        elif c == "#" and (i == 0 or line[i - 1].isspace()):
            return line[:i]
    return line


def _split_chain(text: str) -> list[str]:
    """``a && b`` -> ``["a", "b"]`` (outside quotes); other shell operators are not used by the pages."""
    parts, quote, start, i = [], None, 0, 0
    while i < len(text):
        c = text[i]
        if quote:
            quote = None if c == quote else quote
        elif c in "'\"":
            quote = c
        elif text.startswith("&&", i):
            parts.append(text[start:i])
            start = i + 2
            i += 1
        i += 1
    parts.append(text[start:])
    return [p.strip() for p in parts if p.strip()]


def _command(page: str, line: int, text: str) -> Command:
    words = shlex.split(text)
    env = {}
    while words and re.fullmatch(r"[A-Z_][A-Z0-9_]*=.*", words[0]):
        k, v = words.pop(0).split("=", 1)
        env[k] = v
    return Command(page, line, " ".join(text.split()), words, env)


def _first_program(line: str) -> str:
    words = [w for w in line.split() if not re.fullmatch(r"[A-Z_][A-Z0-9_]*=\S*", w)]
    return words[0] if words else ""


def blocks(page: str) -> list[tuple[str, int, str]]:
    """The fenced code blocks of ``page``: (language, line of the first code line, code)."""
    text = (ROOT / page).read_text()
    out = []
    for m in re.finditer(r"^```([\w+-]*)[^\n]*\n(.*?)^```", text, re.M | re.S):
        out.append((m[1].lower(), text.count("\n", 0, m.start(2)) + 1, m[2]))
    return out


def page_commands(page: str) -> list[Command]:
    """Every shell command of ``page``'s fenced blocks, in order (``$ `` prompts of console blocks dropped)."""
    commands = []
    for language, first, code in blocks(page):
        if language and language not in SHELL_LANGUAGES:
            continue
        lines = [(first + n, raw[2:] if language == "console" and raw.startswith("$ ") else raw)
                 for n, raw in enumerate(code.splitlines())]
        lines = [(n, _strip_comment(line).strip()) for n, line in lines]
        lines = [(n, line) for n, line in lines if line]
        if not language and (not lines or _first_program(lines[0][1]) not in PROGRAMS):
            continue  # an unlabelled block of something else (a file layout, a USD schema)
        commands += [_command(page, n, part) for n, line in lines for part in _split_chain(line)]
    return commands


def pictures(page: str) -> list[str]:
    """The pictures ``page`` shows, as paths from the root."""
    text = (ROOT / page).read_text()
    out = []
    for ref in re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", text):
        if "://" not in ref:
            out.append(os.path.normpath(os.path.join(os.path.dirname(page), ref)))
    return out


# --------------------------------------------------------------------------------------------
# reading the commands
# --------------------------------------------------------------------------------------------
OUTPUT_FLAGS = ("-o", "--output", "--screenshot", "--json")


def _option(argv: list[str], *names: str) -> str | None:
    """The value of the last of ``names`` in ``argv`` (``-o X``, ``--out=X``)."""
    value = None
    for i, a in enumerate(argv):
        for n in names:
            if a == n and i + 1 < len(argv):
                value = argv[i + 1]
            elif a.startswith(n + "=") and n.startswith("--"):
                value = a[len(n) + 1:]
    return value


def outputs(cmd: Command) -> list[str]:
    """The files ``cmd`` says it writes (relative to the working directory)."""
    argv = cmd.argv[1:]
    out = []
    for flag in OUTPUT_FLAGS:
        for i, a in enumerate(argv):
            if a == flag and i + 1 < len(argv):
                out.append(argv[i + 1])
            elif a.startswith(flag + "=") and flag.startswith("--"):
                out.append(a[len(flag) + 1:])
    frames = _option(argv, "--frames")
    if argv[:1] == ["render"] and frames is not None and out:
        from fhm import farm

        pattern = out.pop(0)
        out += [str(farm.frame_path(pattern, f)) for f in farm.parse_frames(frames)]
    if argv[:1] == ["reproduce"]:
        out.append(os.path.join(_option(argv, "--out") or "reports", "REPORT.md"))
    return out


def flags(cmd: Command) -> list[str]:
    """The options ``cmd`` gives its program (``--light=-0.2,...`` -> ``--light``; negative numbers are values)."""
    argv = cmd.argv[1:]
    if cmd.program.endswith(("python", "python3")) and "-m" in argv:
        argv = argv[argv.index("-m") + 2:]  # the module's options
    return [a.split("=", 1)[0] for a in argv if a.startswith("-") and not re.match(r"-[\d.]", a)]


SUBCOMMANDS = {"dask": ("scheduler", "worker"), "ruff": ("check",), "pip": ("install",)}


def help_command(cmd: Command) -> list[str] | None:
    """The ``--help`` command line of ``cmd``'s program (and subcommand), or None when it is not installed."""
    program = cmd.program
    if program.startswith(".venv/bin/"):
        path = Path(sys.executable).parent / Path(program).name  # this environment's
        exe = str(path) if path.exists() else None
    else:
        exe = shutil.which(program, path=os.pathsep.join([str(Path(sys.executable).parent),
                                                          os.environ.get("PATH", "")]))
    if exe is None:
        return None
    argv = cmd.argv[1:]
    name = Path(program).name
    if name.startswith("python") and "-m" in argv:
        return [exe, "-m", argv[argv.index("-m") + 1], "--help"]
    sub = [a for a in argv[:1] if a in SUBCOMMANDS.get(name, ())]
    return [exe, *sub, "--help"]


def _fhm(argv: list[str]) -> tuple[int, str, str]:
    """``fhm.cli.main(argv)`` in this process: (status, stdout, stderr) of Python's streams."""
    from fhm.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status = main(argv)
        except SystemExit as exc:
            status = exc.code if isinstance(exc.code, int) else 2
    return status, out.getvalue(), err.getvalue()


@functools.cache
def _help_output(line: tuple[str, ...]) -> tuple[int, str, str]:
    r = subprocess.run(line, capture_output=True, text=True, timeout=120, cwd=ROOT)
    return r.returncode, r.stdout, r.stderr


def help_problems(cmd: Command) -> list[str]:
    """What is wrong with ``cmd`` checked through ``--help`` (empty: nothing, or its program is not installed)."""
    if cmd.is_fhm:
        sub = cmd.argv[1:2]
        status, text, err = _fhm([*sub, "--help"])
        if status != 0:
            return [f"`fhm {' '.join(sub)} --help` exited with {status}: {err.strip()[-300:]}"]
        from fhm.cli import build_parser

        with contextlib.redirect_stderr(io.StringIO()) as parse_err:
            try:
                build_parser().parse_args(cmd.argv[1:])
            except SystemExit as exc:
                if exc.code:
                    return [f"fhm's parser refuses it: {parse_err.getvalue().strip().splitlines()[-1]}"]
    else:
        line = help_command(cmd)
        if line is None:
            return []  # not installed here: nothing to ask (the entry's reason says what it is)
        status, out, err = _help_output(tuple(line))
        if status != 0:
            return [f"`{' '.join(line)}` exited with {status}: {err.strip()[-300:]}"]
        text = out + err
    known = set(re.findall(r"(?<![\w-])(--?[A-Za-z][\w-]*)", text))
    return [f"its --help does not list {f}" for f in flags(cmd) if f not in known]


# --------------------------------------------------------------------------------------------
# running a page
# --------------------------------------------------------------------------------------------
def _files(top: Path) -> dict[str, tuple[int, int]]:
    """Every file under ``top`` (not through the ``tests`` symlink): relative path -> (size, mtime_ns)."""
    out = {}
    for d, dirs, names in os.walk(top):
        dirs[:] = [x for x in dirs if not (Path(d) / x).is_symlink()]
        for n in names:
            p = Path(d) / n
            st = p.stat()
            out[str(p.relative_to(top))] = (st.st_size, st.st_mtime_ns)
    return out


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    return struct.unpack(">II", head[16:24])


def _pixel_difference(a: Path, b: Path) -> str:
    try:
        import numpy as np

        from fhm.render.image import read_image

        x, y = read_image(str(a)), read_image(str(b))
        if x.shape != y.shape:
            return f"sizes differ: {x.shape} against {y.shape}"
        d = np.abs(x.astype(np.float64) - y)
        return (f"{int((d.max(axis=-1) > 0).sum())} of {d.shape[0] * d.shape[1]} pixels differ, "
                f"by at most {d.max():.3f}")
    except Exception as exc:  # the message is a diagnosis only
        return f"(could not decode them: {exc})"


def run_page(page: str, work: Path, *, run_all: bool = RUN_ALL, log=None) -> dict[str, str]:
    """Run ``page``'s commands in ``work`` (the rule above); returns {made file: command text}. Raises
    AssertionError naming the command that failed."""
    (work / "tests").symlink_to(ROOT / "tests", target_is_directory=True)
    (work / "docs").mkdir()
    made: dict[str, str] = {}
    old = Path.cwd()
    os.chdir(work)
    try:
        for cmd in page_commands(page):
            heavy = cmd.key in HEAVY
            if cmd.key in NOT_RUN or (heavy and not run_all):
                problems = help_problems(cmd)
                assert not problems, f"{cmd} (checked with --help only): " + "; ".join(problems)
                if log is not None:
                    log(f"--help only: {cmd}")
                continue
            assert cmd.is_fhm, f"{cmd}: this file runs only fhm commands; list it in NOT_RUN with a reason"
            named = outputs(cmd)
            for path in named:
                full = (work / path).resolve()
                assert full.is_relative_to(work.resolve()) and not full.is_relative_to((work / "tests").resolve()), \
                    f"{cmd}: writes {path}, outside the page's working directory (the rule: outputs in the root)"
            before = _files(work)
            saved = {k: os.environ.get(k) for k in cmd.env}
            os.environ.update(cmd.env)
            t0 = time.perf_counter()
            try:
                status, out, err = _fhm(cmd.argv[1:])
            finally:
                for k, v in saved.items():
                    if v is None:
                        os.environ.pop(k, None)
                    else:
                        os.environ[k] = v
            took = time.perf_counter() - t0
            if log is not None:
                log(f"{took:6.1f} s  {cmd}")
            assert status == 0, f"{cmd}: exit status {status}\nstdout: {out[-1500:]}\nstderr: {err[-1500:]}"
            for path in named:
                p = work / path
                assert p.is_file() and p.stat().st_size > 0, f"{cmd}: its output {path} is missing or empty"
            after = _files(work)
            made.update({k: cmd.text for k, v in after.items() if before.get(k) != v})
    finally:
        os.chdir(old)
    return made


def check_pictures(page: str, work: Path, made: dict[str, str]) -> list[str]:
    """Problems with ``page``'s pictures against what its commands made in ``work`` (empty: none)."""
    problems = []
    skipped = [c for c in page_commands(page) if c.key in NOT_RUN or (c.key in HEAVY and not RUN_ALL)]
    for picture in pictures(page):
        committed = ROOT / picture
        if not committed.is_file():
            problems.append(f"{page} shows {picture}, which is not in the repository")
            continue
        if (page, picture) in KNOWN_PICTURES:
            continue
        name = os.path.basename(picture)
        candidates = [p for p in made if p == picture] or [p for p in made if os.path.basename(p) == name]
        if not candidates:
            if any(os.path.basename(o) == name for c in skipped for o in outputs(c)):
                continue  # made by a command that only had its --help checked this run
            problems.append(f"{page} shows {picture}, but no command on the page makes a file of that name")
        for p in candidates:
            if (work / p).read_bytes() == committed.read_bytes():
                continue
            if UPDATE and page.startswith("docs/") and picture.startswith("docs/"):
                shutil.copyfile(work / p, committed)
                print(f"FHM_DOCS_UPDATE: wrote {picture} from `{made[p]}`: look at it")
            else:
                problems.append(f"{page}: {picture} is not what `{made[p]}` makes ({p}): "
                                f"{_pixel_difference(work / p, committed)}")
    return problems


# --------------------------------------------------------------------------------------------
# the tests
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("page", PAGES)
def test_the_pages_commands_run_as_written_and_make_its_pictures(page, tmp_path):
    """The rule at the top of this file, for one page: every command runs (or is --help-checked, with its
    reason in HEAVY or NOT_RUN), every output it names is there, every picture is what its command makes."""
    lines = []
    made = run_page(page, tmp_path, log=lines.append)
    problems = check_pictures(page, tmp_path, made)
    assert not problems, "\n".join(problems)
    print(f"{page}:\n  " + "\n  ".join(lines))


def test_the_lists_of_commands_not_run_are_current():
    """Every HEAVY, NOT_RUN and KNOWN_PICTURES entry names a command (picture) still on its page, so that a
    fixed README line or a changed command is run again instead of being skipped for ever."""
    on_pages = {c.key for page in PAGES for c in page_commands(page)}
    stale = [k for k in (*HEAVY, *NOT_RUN) if k not in on_pages]
    assert not stale, f"not on their pages any more (remove them, or correct the command): {stale}"
    shown = {(page, p) for page in PAGES for p in pictures(page)}
    assert not [k for k in KNOWN_PICTURES if k not in shown], "KNOWN_PICTURES entries no page shows"
    assert not set(HEAVY) & set(NOT_RUN)


def test_every_command_is_one_this_file_knows():
    """A command block holds commands of known programs only (a typo in a program name is caught here), and
    only fhm commands are run."""
    for page in PAGES:
        for cmd in page_commands(page):
            assert cmd.argv and cmd.program in PROGRAMS, f"{cmd}: unknown program"
            if not cmd.is_fhm:
                assert cmd.key in NOT_RUN, f"{cmd}: not an fhm command: list it in NOT_RUN with the reason"


def test_the_docs_pages_pictures_are_small_and_named_after_their_page():
    """docs/<page>.md's own pictures are docs/<page>_*.png, at most MAX_PICTURE pixels on a side (pictures it
    shows from reports/ are the report's)."""
    for page in PAGES:
        if not page.startswith("docs/"):
            continue
        stem = Path(page).stem
        for picture in pictures(page):
            if not picture.startswith("docs/"):
                assert picture.startswith("reports/"), f"{page}: {picture} is neither in docs/ nor the report's"
                continue
            assert Path(picture).name.startswith(stem + "_"), f"{page}: {picture} should be docs/{stem}_*.png"
            w, h = _png_size(ROOT / picture)
            assert max(w, h) <= MAX_PICTURE, f"{picture} is {w} x {h}: at most {MAX_PICTURE} px a side"


# --------------------------------------------------------------------------------------------
# fhm fit's progress display (issue 20: it printed nothing for ~43 s on a large input)
# --------------------------------------------------------------------------------------------
FIT_INPUT = ROOT / "tests" / "data" / "tressfx" / "ponytail_tail.tfx"
FIT_ARGS = ["--bundles", "8", "--image-size", "32"]


def _run_on_a_terminal(argv: list[str], cwd: Path) -> tuple[int, str, str]:
    """Run ``argv`` with its stderr on a pseudo-terminal of 120 x 24 (a real one's size: tqdm fits its line to
    it) and its stdout on a pipe: (status, stdout, everything written to the terminal)."""
    import fcntl
    import pty
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 120, 0, 0))
    proc = subprocess.Popen(argv, cwd=cwd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=slave)
    os.close(slave)
    chunks = []
    try:
        while True:
            try:
                data = os.read(master, 65536)
            except OSError:  # EIO: the child has closed the terminal
                break
            if not data:
                break
            chunks.append(data)
    finally:
        os.close(master)
    out = proc.stdout.read().decode()
    proc.stdout.close()
    return proc.wait(timeout=300), out, b"".join(chunks).decode("utf-8", "replace")


def test_fit_shows_its_stages_on_a_terminal_and_writes_the_same_outputs(tmp_path):
    """On a terminal, ``fhm fit`` draws one progress line on stderr through its stages (k-means with its
    iteration), ending at all stages done; stdout, the groom and the JSON report are what the same command
    gives without a terminal, where stderr stays empty (so scripts and the fuzz suite see no progress), and
    the report's numbers are fhm.fit.evaluate's."""
    import json

    import fhm.fit
    import fhm.io

    shown = ["fit", str(FIT_INPUT), "-o", "shown.usda", "--json", "shown.json", *FIT_ARGS]
    status, out, terminal = _run_on_a_terminal([sys.executable, "-m", "fhm", *shown], tmp_path)
    assert status == 0, terminal[-2000:]
    lines = [x.strip() for x in re.split(r"[\r\n]+", terminal) if x.strip()]
    assert lines and all(x.startswith("fitting: ") for x in lines), lines[:5]
    stages = ["resampling", "k-means", "bundles", "storage and geometric error", "image error", "writing"]
    for stage in stages:
        assert any(x.endswith(f", {stage}]") for x in lines), f"no progress line for {stage!r}: {lines}"
    assert any(", k-means, iteration 1/30]" in x for x in lines)
    done = [int(m[1]) for x in lines if (m := re.match(r"fitting: (\d+)/6 stages \[", x))]
    assert len(done) == len(lines) and done == sorted(done) and done[-1] == 6
    assert lines[-1].endswith(", done]")
    order = [next(i for i, x in enumerate(lines) if x.endswith(f", {stage}]")) for stage in stages]
    assert order == sorted(order), "the stages are shown in order"

    plain = ["fit", str(FIT_INPUT), "-o", str(tmp_path / "plain.usda"), "--json", str(tmp_path / "plain.json"),
             *FIT_ARGS]
    status, plain_out, plain_err = _fhm(plain)
    assert status == 0 and plain_err == ""  # not a terminal: no progress
    timing = re.compile(r" in [0-9.]+ s$", re.M)
    assert timing.sub("", out) == timing.sub("", plain_out) and out.startswith("fitted 255 strands into 8 bundles")
    assert (tmp_path / "shown.usda").read_bytes() == (tmp_path / "plain.usda").read_bytes()
    a, b = (json.loads((tmp_path / f).read_text()) for f in ("shown.json", "plain.json"))
    for doc in (a, b):
        del doc["fit_s"], doc["output"]
    assert a == b

    strands = fhm.io.load(FIT_INPUT)
    expected = fhm.fit.evaluate(strands, fhm.fit.fit_details(strands, 8), image_size=32)
    assert {k: v for k, v in b.items() if k in expected} == json.loads(json.dumps(expected))
