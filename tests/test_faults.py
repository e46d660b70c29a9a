"""Faults from outside: a full disk for every output format, SIGKILL and SIGINT during long writes,
size bombs under a memory limit. Every case runs the real ``fhm`` in a subprocess and ends in
success or exit 2 with one ``error:`` line, no traceback, the old output intact and no temp file.

(The image formats' disk-full cases live in tests/test_hardening_outputs.py, the readers' mutation
fuzz in tests/test_hardening_io.py, argument abuse in tests/test_hardening_cli.py.)
"""

import resource
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import fhm
import fhm.io

FHM = [sys.executable, "-m", "fhm"]


def _limited(fsize: int | None = None, memory: int | None = None):
    """preexec_fn for a child with a small file-size limit (SIGXFSZ ignored, so writes fail with
    EFBIG the way a full disk fails them with ENOSPC) and/or an address-space limit."""
    def setup():
        if fsize is not None:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # inherited across exec
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))
        if memory is not None:
            resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    return setup


def _run(args, cwd, **limits):
    return subprocess.run([*FHM, *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=300,
                          preexec_fn=_limited(**limits) if limits else None)


def _one_error_line(done, name: str) -> None:
    assert done.returncode == 2, (done.returncode, done.stdout, done.stderr)
    assert "Traceback" not in done.stderr, done.stderr
    lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and name in lines[0], done.stderr
    assert len(lines[0]) < 600, lines[0]


def _temp_files(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if ".tmp" in p.name)


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("in")
    groom = fhm.generate.paper(bundles=300, hairs=6000)
    paths = {"groom": fhm.io.save(groom, d / "g.usdc"),
             "strands": fhm.io.save(fhm.generate.expand(groom), d / "s.usdc")}
    return paths


# (command, output name): each writes far more than the 16 KiB the child may write
OUTPUTS = [
    (["groom", "--preset", "paper", "-o", "{out}"], "out.usda"),
    (["groom", "--preset", "paper", "-o", "{out}"], "out.usdc"),
    (["expand", "{groom}", "-o", "{out}"], "out.usdc"),
    (["import", "{strands}", "-o", "{out}"], "out.hair"),
    (["export", "{groom}", "-o", "{out}", "--target", "blender"], "out.usda"),
    (["animate", "{groom}", "-o", "{out}", "--frames", "3"], "out.usdc"),
    (["fit", "{strands}", "-o", "{out}", "--bundles", "40"], "out.usda"),
    (["inspect", "{groom}", "--screenshot", "{out}"], "out.png"),
]


@pytest.mark.parametrize("args, name", OUTPUTS, ids=[f"{a[0]}-{n}" for a, n in OUTPUTS])
def test_a_full_disk_keeps_the_old_output_and_says_so(tmp_path, inputs, args, name):
    out = tmp_path / name
    old = b"the good file from an earlier run\n"
    out.write_bytes(old)
    argv = [a.format(out=out, **inputs) for a in args]
    done = _run(argv, tmp_path, fsize=16 * 1024)
    _one_error_line(done, name)
    assert out.read_bytes() == old  # not replaced by a truncated file
    assert _temp_files(tmp_path) == []


def _kill_during(argv, cwd, delay, sig):
    proc = subprocess.Popen([*FHM, *map(str, argv)], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    time.sleep(delay)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    return proc.returncode, err


@pytest.mark.parametrize("delay", [0.5, 1.5, 3.0])
def test_sigint_during_a_long_write_leaves_the_old_file_and_no_temp(tmp_path, delay):
    out = tmp_path / "big.usda"
    out.write_bytes(b"old")
    code, err = _kill_during(["groom", "--preset", "paper", "-o", out], tmp_path, delay, signal.SIGINT)
    assert "Traceback" not in err, err
    if code == 0:  # it finished first: a complete new file
        assert type(fhm.io.load(out)).__name__ == "Groom"
    else:
        assert code == 130 and err.strip().splitlines()[-1] == "interrupted", (code, err)
        assert out.read_bytes() == b"old"
    assert _temp_files(tmp_path) == []


@pytest.mark.parametrize("delay", [0.5, 1.5, 3.0])
def test_sigkill_during_a_long_write_never_leaves_a_broken_file(tmp_path, delay):
    out = tmp_path / "big.usda"
    good = fhm.io.save(fhm.generate.fig1("a"), out).read_bytes()
    code, _ = _kill_during(["groom", "--preset", "paper", "-o", out], tmp_path, delay, signal.SIGKILL)
    assert code in (0, -signal.SIGKILL)
    if out.read_bytes() != good:  # finished, or killed after the rename: then the new file is whole
        assert fhm.io.load(out).n_bundles == 1722
    # the next write of the same file sweeps what the killed process left
    assert _run(["groom", "--preset", "fig1", "-o", out], tmp_path).returncode == 0
    assert _temp_files(tmp_path) == []


def _hair_bomb(path: Path, hairs: int, points: int) -> Path:
    """A cyHair header claiming ``hairs`` hairs of ``points`` points in a tiny file."""
    header = struct.pack("<4sIIIIff3f88s", b"HAIR", hairs, points, 2, 0, 1.0, 0.0, 0.0, 0.0, 0.0, b"")
    path.write_bytes(header + np.zeros(30, np.float32).tobytes())
    return path


def _animation_bomb(path: Path, frames: int) -> Path:
    """A 700 KB .usdc whose guides have ``frames`` identical time samples (crate stores one value)."""
    from pxr import Usd, Vt

    fhm.io.save(fhm.generate.paper(), path)
    stage = Usd.Stage.Open(str(path))
    points = stage.GetPrimAtPath("/Groom/Guides").GetAttribute("points")
    value = Vt.Vec3fArray(points.Get())
    for t in range(frames):
        points.Set(value, Usd.TimeCode(float(t)))
    stage.GetRootLayer().Save()
    return path


MEMORY = 3 * 2**30  # address space: enough for Python, numpy, numba's cache and pxr, not for a bomb


@pytest.mark.parametrize("bomb", ["hair-hairs", "hair-points", "hair-segments", "animation"])
def test_size_bombs_fail_before_allocating(tmp_path, bomb):
    if bomb == "animation":
        src = _animation_bomb(tmp_path / "bomb.usdc", 15_000)
        assert src.stat().st_size < 5 * 2**20
        argv = ["render", src, "-o", tmp_path / "r.png", "--frame", "5"]
    else:
        hairs, points = {"hair-hairs": (50_000_000, 100), "hair-points": (10, 4_000_000_000),
                         "hair-segments": (50_000_000, 0)}[bomb]
        src = _hair_bomb(tmp_path / "bomb.hair", hairs, points)
        argv = ["import", src, "-o", tmp_path / "out.usda"]
    done = _run(argv, tmp_path, memory=MEMORY)
    _one_error_line(done, src.name)
    assert "memory" not in done.stderr.lower() or "cap" in done.stderr.lower(), done.stderr
    assert not (tmp_path / "out.usda").exists() and not (tmp_path / "r.png").exists()


# the JSON documents and the report: small files, so the writer itself runs under a tiny file-size limit
WRITERS = {
    "bench --json": "from benchmarks._common import write_json as w; w({'rows': ['x' * 100] * 200}, OUT)",
    "reproduce REPORT.md": "from fhm.study.reproduce import write_report as w; w(OUT, 'a line of the report\\n' * 2000)",
    "fit --json": "import fhm._files as f, fhm.errors as e\n"
                  "with f.atomic_path(OUT, e.FhmError) as t: t.write_text('{\"rows\": 1}' * 3000)",
}


@pytest.mark.parametrize("writer", list(WRITERS))
def test_a_full_disk_keeps_the_old_json_and_report(tmp_path, writer):
    out = tmp_path / ("REPORT.md" if "REPORT" in writer else "out.json")
    out.write_bytes(b"old\n")
    code = (f"import sys\nfrom pathlib import Path\nOUT = Path({str(out)!r})\nimport fhm.errors\ntry:\n"
            + "".join(f"    {line}\n" for line in WRITERS[writer].splitlines())
            + "except fhm.errors.FhmError as exc:\n    print(exc, file=sys.stderr)\n    sys.exit(2)\n")
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                          preexec_fn=_limited(fsize=4096))
    assert done.returncode == 2, (done.returncode, done.stderr)
    assert str(out) in done.stderr and "cannot write" in done.stderr, done.stderr
    assert out.read_bytes() == b"old\n"
    assert _temp_files(tmp_path) == []
    # and without the limit each writes the whole file
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert out.stat().st_size > 4096


@pytest.mark.parametrize("delay", [1.0, 2.0, 3.0, 4.5])
def test_sigint_during_a_tiled_render_on_dask_is_one_line(tmp_path, inputs, delay):
    """Ctrl-C while the LocalCluster starts, while tiles render, or while it closes: ``interrupted``
    alone (no Dask or asyncio traceback, then or at exit), and the old image kept."""
    out = tmp_path / "tiled.png"
    out.write_bytes(b"old")
    code, err = _kill_during(["render", inputs["groom"], "-o", out, "--tiles", "2", "--size", "256"], tmp_path,
                             delay, signal.SIGINT)
    assert "Traceback" not in err and "Task exception" not in err, err
    if code == 0:  # it finished first
        assert out.read_bytes()[:4] == b"\x89PNG"
    else:
        assert code == 130 and err.strip().splitlines() == ["interrupted"], (code, err)
        assert out.read_bytes() == b"old"
    assert _temp_files(tmp_path) == []
