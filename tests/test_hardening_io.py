"""Hardening of the readers (fhm.io.load, open_stage / read_stage, usd_exporters.checker.check)
against corrupt, hostile and odd input, on real files written by fhm and the TressFX samples.

Every bad input must end in one :class:`fhm.FhmError` whose message is one short line naming the
file (and prim / attribute where known), sizes must be checked before anything is allocated, and
non-regular files must be refused before anything reads them. The mutation fuzz at the end
(seeded: a failure names its format and seed) loads byte flips, truncations, spliced blocks and
absurd header counts of a .usda, .usdc, .hair and .tfx file; USD files are loaded in a child
process, since a corrupt crate can crash USD itself. ``FHM_HARDENING_SLOW=1`` adds 1000 mutations
per format and the paper-size animation (``-m slow`` runs just those).
"""

from __future__ import annotations

import json
import math
import os
import random
import re
import shutil
import socket
import struct
import subprocess
import sys
import tracemalloc
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Tf, Usd, Vt

import fhm
import fhm.io
from fhm.cli import main
from fhm.errors import FhmError, FhmWarning, FileFormatError, LimitError, ValidationError
from fhm.io.cyhair import read_hair
from fhm.io.formats import describe, suffixes
from fhm.io.tfx import read_tfx
from fhm.model import limits
from usd_exporters.checker import check

TESTS = Path(__file__).resolve().parent
TFX = TESTS / "data" / "tressfx" / "ponytail_tail.tfx"
SLOW_VARIABLE = "FHM_HARDENING_SLOW"
SLOW = bool(os.environ.get(SLOW_VARIABLE))
"""Set FHM_HARDENING_SLOW=1 for the slow cases: 1000 mutations per format, the paper-size animation."""
MAX_MESSAGE = 700
"""Longest acceptable error message: a path, a prim, an attribute and at most ~300 characters of USD text."""


def _one_line(exc: BaseException, path) -> str:
    """``str(exc)``, checked to be one short line that names ``path``."""
    text = str(exc)
    assert "\n" not in text and "\r" not in text, text
    assert str(path) in text, text
    assert len(text) <= MAX_MESSAGE, f"{len(text)} characters: {text}"
    return text


def _error(call, *args, cls=FhmError, **kwargs) -> FhmError:
    with pytest.raises(cls) as err:
        call(*args, **kwargs)
    return err.value


# --------------------------------------------------------------------------------------------
# real files
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """Real files written by fhm: a 50-bundle paper groom (.usda, .usdc), the 20-bundle paper groom
    (.usda, .usdc) and its expanded strands (branch counts capped at 10 to keep the files small) as .usdc,
    .usda and .hair, and the TressFX ponytail tail."""
    d = tmp_path_factory.mktemp("real")
    g50 = fhm.generate.paper(bundles=50)
    g20 = fhm.generate.paper(bundles=20)
    strands = fhm.generate.expand(g20.with_(branch_count=np.minimum(g20.branch_count, 10)))
    out = {
        "groom50.usda": fhm.io.save(g50, d / "groom50.usda"),
        "groom50.usdc": fhm.io.save(g50, d / "groom50.usdc"),
        "groom.usda": fhm.io.save(g20, d / "groom.usda"),
        "groom.usdc": fhm.io.save(g20, d / "groom.usdc"),
        "strands.usdc": fhm.io.save(strands, d / "strands.usdc"),
        "strands.usda": fhm.io.save(strands, d / "strands.usda"),
        "strands.hair": fhm.io.save(strands, d / "strands.hair"),
        "ponytail.tfx": Path(shutil.copy(TFX, d / "ponytail.tfx")),
    }
    return out


def _copy_layer(src: Path) -> Sdf.Layer:
    """An anonymous copy of ``src``'s layer, to edit with Sdf (which does not enforce schema types)."""
    layer = Sdf.Layer.CreateAnonymous(src.suffix)
    layer.TransferContent(Sdf.Layer.OpenAsAnonymous(str(src)))
    return layer


def _retype(src: Path, dst: Path, prim: str, name: str, type_name, value) -> Path:
    """``src`` with attribute ``prim.name`` re-authored as ``type_name`` holding ``value``."""
    layer = _copy_layer(src)
    spec = layer.GetPrimAtPath(prim)
    old = spec.properties.get(name)
    if old is not None:
        spec.RemoveProperty(old)
    attr = Sdf.AttributeSpec(spec, name, type_name)
    attr.default = value
    assert layer.Export(str(dst))
    return dst


def _errors_of_every_reader(path: Path) -> list[FhmError]:
    """The FhmError of fhm.io.load and of usd_exporters.checker.check on ``path``."""
    return [_error(fhm.io.load, path), _error(check, path)]


# --------------------------------------------------------------------------------------------
# 1. corrupt USD: one FhmError, one short line, from every reader
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("where", ["header", "points"])
def test_invalid_utf8_in_usda_is_a_one_line_error(files, tmp_path, where):
    text = files["groom50.usda"].read_bytes()
    at = 200 if where == "header" else text.index(b"point3f[] points") + 60
    path = tmp_path / f"utf8-{where}.usda"
    path.write_bytes(text[:at] + b"\xff\xfe" + text[at + 2:])
    for reader in (fhm.io.load, fhm.io.open_stage, check):
        line = _one_line(_error(reader, path, cls=FileFormatError), path)
        assert "not UTF-8" in line and f"at byte {at}" in line, line


def _patch_array_count(src: Path, dst: Path, values: np.ndarray) -> Path:
    """``src`` (a crate) with the element count stored before the raw bytes of ``values`` made to
    run past the end of the file: USD opens the file, and fails only when the value is read."""
    data = bytearray(src.read_bytes())
    raw = np.ascontiguousarray(values, "<f4").tobytes()
    at = data.find(raw)
    assert at > 8 and data.find(raw, at + 1) == -1, "the array's bytes are not unique in the file"
    (count,) = struct.unpack_from("<Q", data, at - 8)
    assert count == len(values)
    struct.pack_into("<Q", data, at - 8, len(data))
    dst.write_bytes(bytes(data))
    return dst


@pytest.mark.parametrize("prim,attribute", [("/Groom/Guides", "points"),
                                            ("/Groom/Guides", "primvars:fhm:scalpDirection"),
                                            ("/Groom/Head", "points")])
def test_crate_value_that_fails_only_when_read(files, tmp_path, prim, attribute):
    g = fhm.io.load(files["groom50.usdc"])
    values = {("/Groom/Guides", "points"): g.guides.reshape(-1, 3),
              ("/Groom/Guides", "primvars:fhm:scalpDirection"): g.scalp_direction,
              ("/Groom/Head", "points"): g.head.vertices}[prim, attribute]
    path = _patch_array_count(files["groom50.usdc"], tmp_path / "lazy.usdc", values)
    # the file opens, and USD raises only when the value is read: outside open_stage
    stage = Usd.Stage.Open(str(path))
    with pytest.raises(Tf.ErrorException):
        stage.GetPrimAtPath(prim).GetAttribute(attribute).Get()
    del stage
    for err in _errors_of_every_reader(path):
        line = _one_line(err, path)
        assert isinstance(err, FileFormatError) and err.prim == prim and err.attribute == attribute, line
        assert "USD cannot read the value" in line


def test_read_stage_of_an_open_stage_wraps_lazy_errors(files, tmp_path):
    g = fhm.io.load(files["groom50.usdc"])
    path = _patch_array_count(files["groom50.usdc"], tmp_path / "lazy.usdc", g.guides.reshape(-1, 3))
    stage = fhm.io.open_stage(path)
    err = _error(fhm.io.read_stage, stage, source=str(path), cls=FileFormatError)
    assert err.attribute == "points" and err.prim == "/Groom/Guides"
    _one_line(err, path)


_T = Sdf.ValueTypeNames

TYPE_CONFUSION = {
    "string[] points": ("groom.usda", "/Groom/Guides", "points", _T.StringArray, ["a", "b"], "holds strings"),
    "string[] widths": ("groom.usda", "/Groom/Guides", "widths", _T.StringArray, ["a"], "holds strings"),
    "float widths": ("groom.usda", "/Groom/Guides", "widths", _T.Float, 8e-5, "holds a single"),
    "string[] counts": ("groom.usda", "/Groom/Guides", "curveVertexCounts", _T.StringArray, ["20"], "holds strings"),
    "float4[] points": ("strands.usda", "/Groom/Strands", "points", _T.Float4Array,
                        Vt.Vec4fArray([(0, 0, 0, 1)] * 4400), "holds 4-component vectors"),
    "string[] head points": ("groom.usda", "/Groom/Head", "points", _T.StringArray, ["a"], "holds strings"),
    "int curve type": ("groom.usda", "/Groom/Guides", "type", _T.Int, 3, "expected a token"),
}


@pytest.mark.parametrize("case", sorted(TYPE_CONFUSION))
def test_type_confusion_is_a_one_line_error(files, tmp_path, case):
    src, prim, name, type_name, value, words = TYPE_CONFUSION[case]
    path = _retype(files[src], tmp_path / f"confused{Path(src).suffix}", prim, name, type_name, value)
    readers = [fhm.io.load] + ([check] if name != "type" else [])  # the checker reports the type as a finding
    for reader in readers:
        err = _error(reader, path, cls=FileFormatError)
        line = _one_line(err, path)
        assert (err.prim, err.attribute) == (prim, name) and words in line, line


def test_checker_extent_of_strings(files, tmp_path):
    path = _retype(files["strands.usda"], tmp_path / "extent.usda", "/Groom/Strands", "extent", _T.StringArray, ["a"])
    err = _error(check, path, cls=FileFormatError)
    assert err.attribute == "extent" and "holds strings" in _one_line(err, path)


@pytest.mark.parametrize("primvar,indices,bad", [
    ("primvars:fhm:thickness", [0] * 19 + [999], 19),
    ("primvars:displayColor", [0] * 19 + [-1], 19),
])
def test_indexed_primvar_with_indices_out_of_range(files, tmp_path, primvar, indices, bad):
    layer = _copy_layer(files["groom.usda"])
    spec = layer.GetPrimAtPath("/Groom/Guides")
    Sdf.AttributeSpec(spec, f"{primvar}:indices", _T.IntArray).default = Vt.IntArray(indices)
    path = tmp_path / "indexed.usda"
    assert layer.Export(str(path))
    assert Usd.Stage.Open(str(path)).GetPrimAtPath("/Groom/Guides").GetAttribute(primvar).Get() is not None
    err = _error(fhm.io.load, path, cls=FileFormatError)
    line = _one_line(err, path)
    assert err.attribute == f"{primvar}:indices" and err.index == bad and "outside" in line
    rules = {f.rule for f in check(path)}  # the checker reports it (and does not crash on the flattening)
    assert "primvar.indices" in rules


@pytest.mark.parametrize("native", [True, False], ids=["native", "foreign"])
@pytest.mark.parametrize("mpu", [0.0, -1.0, math.nan, math.inf, -math.inf])
def test_meters_per_unit_must_be_positive_and_finite(files, tmp_path, native, mpu):
    layer = _copy_layer(files["strands.usda"])
    layer.pseudoRoot.SetInfo("metersPerUnit", mpu)
    if not native:
        layer.customLayerData = {}
    path = tmp_path / "mpu.usda"
    assert layer.Export(str(path))
    for err in _errors_of_every_reader(path):
        assert isinstance(err, FileFormatError)
        line = _one_line(err, path)
        assert "metersPerUnit" in line and "positive" in line, line


def test_long_usd_parse_errors_are_cut_short(files, tmp_path):
    text = files["strands.usda"].read_text()
    path = tmp_path / "parse.usda"
    path.write_text(text.replace("point3f[] points = [(", "point3f[] points = [((", 1))
    for err in (_error(fhm.io.load, path), _error(fhm.io.open_stage, path), _error(check, path)):
        line = _one_line(err, path)
        assert "not a readable USD file" in line and "pxrInternal" not in line


def test_usd_message_is_one_short_line():
    from fhm.io.usd import MESSAGE_CAP, usd_message

    class Fake:
        commentary = "a\n\tlong   message " * 100

    text = usd_message(Tf.ErrorException(Fake(), Fake()))
    assert "\n" not in text and "\t" not in text and len(text) <= MESSAGE_CAP and text.startswith("a long message a")
    assert "not UTF-8" in usd_message(UnicodeDecodeError("utf-8", b"\xff", 0, 1, "invalid start byte"))


_LOAD_IN_CHILD = """
import sys
import fhm.io
from usd_exporters.checker import check
for path in sys.argv[1:]:
    for reader in (fhm.io.load, check):
        try:
            reader(path)
            print("read")
        except fhm.FhmError as exc:
            print(exc)
        except MemoryError:
            print("MemoryError")
"""


def _load_in_child(*paths: Path) -> list[str]:
    """What fhm.io.load and check say of each path, in a child process that may not grow past
    CHILD_MEMORY (a crash or an out-of-memory death fails the test, not the machine)."""
    code = _LOAD_IN_CHILD.replace("sys.argv[1:]", repr([str(p) for p in paths]))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, errors="replace",
                          timeout=120, cwd=TESTS, preexec_fn=_limit_memory)
    assert proc.returncode == 0, f"the child died (status {proc.returncode}): {proc.stderr[-1000:]}"
    return proc.stdout.splitlines()


def _crate_sections(data: bytes) -> dict[str, tuple[int, int]]:
    (toc,) = struct.unpack_from("<Q", data, 16)
    (n,) = struct.unpack_from("<Q", data, toc)
    sections = {}
    for i in range(n):
        label, start, size = struct.unpack_from("<16sqq", data, toc + 8 + 32 * i)
        sections[label.rstrip(b"\0").decode()] = (start, size)
    return sections


def test_crate_with_absurd_section_counts_is_refused_before_usd_allocates(files, tmp_path):
    """A flipped byte in the entry count of a crate's SPECS or FIELDSETS section made USD allocate
    (and touch) gigabytes - an out-of-memory kill, or MemoryError under a limit - before failing:
    the counts are bounded by the section sizes before USD reads them."""
    data = files["strands.usdc"].read_bytes()
    sections = _crate_sections(data)
    paths = []
    for name, byte in (("SPECS", 2), ("FIELDSETS", 3), ("PATHS", 4)):
        bad = bytearray(data)
        bad[sections[name][0] + byte] ^= 0xFF
        paths.append(tmp_path / f"{name}.usdc")
        paths[-1].write_bytes(bytes(bad))
    bad = bytearray(data)
    struct.pack_into("<Q", bad, 16, 2**64 - 1)
    paths.append(tmp_path / "toc.usdc")
    paths[-1].write_bytes(bytes(bad))
    lines = _load_in_child(*paths)
    words = ["its SPECS section claims", "its FIELDSETS section claims", "its PATHS section claims",
             "table of contents"]
    assert len(lines) == 2 * len(paths), lines
    for i, line in enumerate(lines):
        path, what = paths[i // 2], words[i // 2]
        assert line.startswith(f"{path}: not a readable USD file: a corrupt usdc crate") and what in line, line


def _value_reps(data: bytes) -> list[int]:
    """The value rep of every field of a crate (fhm.io._crate decodes them as USD does)."""
    import io

    from fhm.io import _crate

    start, size = _crate_sections(data)["FIELDS"]
    return _crate._field_reps(io.BytesIO(data), start, size, len(data))


def test_crate_array_counts_are_checked_before_usd_allocates(files, tmp_path):
    """The element count of a compressed int array set to 2^32 - 1 made USD allocate and zero-fill
    17 GB (78 s) for this 110 KB file before failing: every array count the fields refer to is
    bounded by the file's size first."""
    data = files["strands.usdc"].read_bytes()
    int_arrays = [r & (2**48 - 1) for r in _value_reps(data) if r >> 63 and (r >> 48) & 0xFF == 3 and r & (2**48 - 1)]
    assert int_arrays, "no int[] value in the file"
    paths = []
    for i, at in enumerate(int_arrays):
        bad = bytearray(data)
        struct.pack_into("<Q", bad, at, 2**32 - 1)
        paths.append(tmp_path / f"count{i}.usdc")
        paths[-1].write_bytes(bytes(bad))
    lines = _load_in_child(*paths)
    assert len(lines) == 2 * len(paths)
    for i, line in enumerate(lines):
        at = int_arrays[i // 2]
        assert line == (f"{paths[i // 2]}: not a readable USD file: a corrupt usdc crate (the array value at byte "
                        f"{at} claims 4,294,967,295 elements; the file has {len(data):,} bytes)"), line


def test_crate_time_sample_counts_are_checked(files, tmp_path):
    path = _time_sampled(files["groom50.usdc"], tmp_path / "anim.usdc", 30)
    data = bytearray(path.read_bytes())
    (rep,) = [r for r in _value_reps(bytes(data)) if (r >> 48) & 0xFF == 46]  # the points' time samples
    at = rep & (2**48 - 1)
    times_at = at + struct.unpack_from("<q", data, at)[0]
    values_at = times_at + 8 + struct.unpack_from("<q", data, times_at + 8)[0]
    assert struct.unpack_from("<Q", data, values_at)[0] == 30
    struct.pack_into("<Q", data, values_at, 2**40)
    path.write_bytes(bytes(data))
    (line, _) = _load_in_child(path)
    assert line.startswith(f"{path}: not a readable USD file: a corrupt usdc crate (the time samples at byte {at} "
                           "claim 1,099,511,627,776 values"), line


def _lookup_tables(data: bytes) -> list[tuple[int, int, int]]:
    """(payload, entries, count) of every float[] field value stored as a lookup table + indexes."""
    out = []
    for r in _value_reps(data):
        at = r & (2**48 - 1)
        if r >> 63 and (r >> 48) & 0xFF == 8 and r >> 61 & 1 and at and data[at + 8:at + 9] == b"t":
            out.append((at, struct.unpack_from("<I", data, at + 9)[0], struct.unpack_from("<Q", data, at)[0]))
    return out


def test_crate_lookup_table_indexes_are_checked(files, tmp_path):
    """A flipped byte in the compressed indexes of a float array stored as a lookup table (the groom's
    thickness and randomness) crashed the interpreter (SIGSEGV: USD reads lut[index] unchecked)."""
    data = files["groom50.usdc"].read_bytes()
    tables = _lookup_tables(data)
    assert tables, "no lookup-table float array in the groom"
    at, entries, count = tables[0]
    packed_at = at + 8 + 1 + 4 + 4 * entries
    (packed,) = struct.unpack_from("<Q", data, packed_at)

    def flipped(offset: int, name: str) -> Path:
        bad = bytearray(data)
        bad[offset] ^= 0xFF
        (tmp_path / name).write_bytes(bytes(bad))
        return tmp_path / name

    from fhm.io import _crate

    # flips of the compressed indexes that still decompress: into indexes USD would read past the
    # data it has, or out of the table (with one entry, a flip makes the common delta nonzero)
    paths = [flipped(at, "lut-count.usdc")]  # the element count: more indexes than data
    for offset in range(packed_at + 8, packed_at + 8 + packed):
        candidate = flipped(offset, f"lut-{offset}.usdc")
        try:
            _crate.check(candidate)
        except FileFormatError as exc:
            if "indexes need more data" in str(exc) or "has an index" in str(exc):
                paths.append(candidate)
    assert len(paths) > 1, "no flip of the compressed indexes decompresses"
    lines = _load_in_child(*paths)
    assert len(lines) == 2 * len(paths), lines
    for line in lines:
        assert f"a corrupt usdc crate (the compressed array at byte {at}" in line, line


def test_crate_lookup_table_decoding_matches_usd(tmp_path):
    """The index decoding (USD's integer coding under LZ4) agrees with USD on a large table: 1.1 M
    floats from 300 distinct values (8- and 16-bit deltas, two decoding chunks)."""
    from fhm.io import _crate

    rng = np.random.default_rng(3)
    table = np.arange(1, 301, dtype=np.float32) / 7
    values = table[rng.integers(0, 300, 1_100_000)]
    values[:300] = table
    layer = Sdf.Layer.CreateAnonymous(".usdc")
    prim = Sdf.PrimSpec(layer, "P", Sdf.SpecifierDef)
    Sdf.AttributeSpec(prim, "v", _T.FloatArray).default = Vt.FloatArray.FromNumpy(values)
    path = tmp_path / "lut.usdc"
    assert layer.Export(str(path))
    data = path.read_bytes()
    ((at, entries, count),) = _lookup_tables(data)
    assert (entries, count) == (300, 1_100_000)
    packed_at = at + 8 + 1 + 4 + 4 * entries
    (packed,) = struct.unpack_from("<Q", data, packed_at)
    encoded = _crate.decompress(data[packed_at + 8:packed_at + 8 + packed], 4 + (2 * count + 7) // 8 + 4 * count)
    assert _crate._max_index(encoded, count) == 299 and _crate._max_index(encoded[:-1], count) is None
    _crate.check(path)
    assert np.array_equal(np.asarray(Sdf.Layer.OpenAsAnonymous(str(path)).GetAttributeAtPath("/P.v").default), values)


def test_crate_checks_accept_real_files(files, tmp_path):
    """No false alarm on real crates: fhm's files, an animation and usd_exporters' pipeline files."""
    import usd_exporters
    from fhm.io import _crate

    g = fhm.io.load(files["groom50.usdc"])
    paths = [files["groom50.usdc"], files["strands.usdc"], _time_sampled(files["groom50.usdc"], tmp_path / "a.usdc", 5)]
    for target in ("generic", "unreal", "houdini"):
        paths.append(usd_exporters.export(g.with_(branch_count=np.minimum(g.branch_count, 3)),
                                          tmp_path / f"{target}.usdc", target))
    for path in paths:
        _crate.check(path)
        assert len(_value_reps(Path(path).read_bytes())) > 10


def test_crate_with_invalid_scene_paths_is_refused_before_usd_composes_it(files, tmp_path):
    """Byte 116 of this crate (its first value) flipped gives specs with empty paths; composing
    such a layer crashed the interpreter (SIGSEGV in Usd.Stage.Open). Run in a child process."""
    bad = bytearray(files["strands.usdc"].read_bytes())
    bad[116] ^= 0xFF
    path = tmp_path / "paths.usdc"
    path.write_bytes(bytes(bad))
    empty = []
    Sdf.Layer.OpenAsAnonymous(str(path)).Traverse("/", lambda p: empty.append(p) if p.isEmpty else None)
    if not empty:
        pytest.skip("the crate writer's layout changed: byte 116 no longer makes an empty path")
    for line in _load_in_child(path):
        assert line == f"{path}: not a readable USD file: it holds an invalid scene path '' (corrupt?)", line


# --------------------------------------------------------------------------------------------
# 2. sizes checked against the caps and the file before anything is allocated
# --------------------------------------------------------------------------------------------
def _time_sampled(src: Path, dst: Path, n: int) -> Path:
    """``src`` (a groom crate) with ``n`` time samples of its guide points, all the same value
    (the crate stores it once: a small file that expands to n copies)."""
    layer = Sdf.Layer.OpenAsAnonymous(str(src))
    path = Sdf.Path("/Groom/Guides.points")
    value = layer.GetAttributeAtPath(path).default
    for t in range(n):
        layer.SetTimeSample(path, float(t), value)
    assert layer.Export(str(dst))
    return dst


def test_animation_time_samples_are_counted_before_any_is_read(files, tmp_path, monkeypatch):
    # 15,000 samples of 50 x 20 guide points: 15 M points, over a cap of 10 M (the paper head gives
    # the same over the real cap of 500 M: a 753 KB file that allocated 6.3 GB before failing)
    path = _time_sampled(files["groom50.usdc"], tmp_path / "anim.usdc", 15_000)
    assert path.stat().st_size < 2_000_000
    monkeypatch.setattr(limits, "MAX_POINTS", 10_000_000)
    tracemalloc.start()
    try:
        err = _error(fhm.io.load, path, cls=LimitError)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    line = _one_line(err, path)
    assert err.prim == "/Groom/Guides" and err.attribute == "points" and "15,000 time samples" in line
    assert peak < 30e6, f"{peak / 1e6:.0f} MB allocated before the limit error"
    assert "15,000 time samples" in _one_line(_error(check, path, cls=LimitError), path)


@pytest.mark.slow
@pytest.mark.skipif(not SLOW, reason=f"5-15 s: set {SLOW_VARIABLE}=1")
def test_paper_animation_of_15000_samples_fails_at_once(tmp_path):
    """The case of the hardening issue: the paper head with 15,000 samples of its guide points, a
    753 KB crate that allocated 6.3 GB before the limit error; now refused before any sample is read."""
    src = fhm.io.save(fhm.generate.paper(), tmp_path / "paper.usdc")
    path = _time_sampled(src, tmp_path / "paper-anim.usdc", 15_000)
    assert path.stat().st_size < 1_000_000
    err, peak = _peak(fhm.io.load, path, cls=LimitError)
    assert "15,000 time samples x 34,440 guide points" in _one_line(err, path) and peak < 50e6


def test_time_sample_count_is_capped_before_the_times_are_read(files, tmp_path, monkeypatch):
    path = _time_sampled(files["groom50.usdc"], tmp_path / "anim.usdc", 150)
    monkeypatch.setattr(limits, "MAX_TIME_SAMPLES", 100)
    for err in (_error(fhm.io.load, path, cls=LimitError), _error(check, path, cls=LimitError)):
        assert "150 time samples exceed the cap of 100" in _one_line(err, path)
    g = fhm.io.load(files["groom50.usdc"])
    with pytest.raises(LimitError, match="150 frames exceed"):
        fhm.Animation(g, np.zeros((150, *g.guides.shape), np.float32), np.zeros((150, g.n_bundles)))


def test_animation_within_the_caps_still_loads(files, tmp_path):
    anim = fhm.io.load(_time_sampled(files["groom50.usdc"], tmp_path / "anim.usdc", 3))
    assert isinstance(anim, fhm.Animation) and anim.n_frames == 3


def _hair_header(src: Path, dst: Path, **fields) -> Path:
    """``src`` (a .hair file) with header fields replaced: hairs (byte 4), points (8), flags (12),
    segments (16: default segments per hair)."""
    data = bytearray(src.read_bytes())
    for name, value in fields.items():
        struct.pack_into("<I", data, {"hairs": 4, "points": 8, "flags": 12, "segments": 16}[name], value)
    dst.write_bytes(bytes(data))
    return dst


def _peak(call, *args, cls=FhmError) -> tuple[FhmError, float]:
    tracemalloc.start()
    try:
        err = _error(call, *args, cls=cls)
        return err, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_cyhair_header_sizes_are_checked_against_the_file_before_allocating(files, tmp_path):
    # 50 M hairs of the default 9 segments: 500 M points, within the caps; no segments array
    path = _hair_header(files["strands.hair"], tmp_path / "claims.hair", hairs=50_000_000, points=500_000_000,
                        flags=2 | 4, segments=9)
    size = path.stat().st_size
    err, peak = _peak(fhm.io.load, path, cls=FileFormatError)
    assert "truncated" in _one_line(err, path)
    assert peak < 4 * size + 10e6, f"{peak / 1e6:.0f} MB allocated for a {size / 1e3:.0f} KB file"
    # the default segment count disagreeing with the point count: said without allocating either
    path = _hair_header(files["strands.hair"], tmp_path / "disagree.hair", hairs=50_000_000, points=4400,
                        flags=2 | 4, segments=9)
    err, peak = _peak(fhm.io.load, path, cls=FileFormatError)
    assert "point count (byte 8)" in _one_line(err, path) and peak < 4 * size + 10e6
    # with a segments array: 50 M uint16 segments do not fit either
    path = _hair_header(files["strands.hair"], tmp_path / "segments.hair", hairs=50_000_000)
    err, peak = _peak(fhm.io.load, path, cls=FileFormatError)
    assert "truncated" in _one_line(err, path) and peak < 4 * size + 10e6


@pytest.mark.parametrize("field,value,words", [
    (4, 2**32 - 1, "over fhm's caps"),
    (4, 31_000_000, "truncated"),
    (8, 2**31 - 1, "over fhm's caps"),
    (144, 2**32 - 1, "truncated"),
])
def test_tfx_header_counts_are_checked_before_allocating(files, tmp_path, field, value, words):
    data = bytearray(files["ponytail.tfx"].read_bytes())
    struct.pack_into("<I", data, field, value)
    path = tmp_path / "claims.tfx"
    path.write_bytes(bytes(data))
    err, peak = _peak(fhm.io.load, path)
    assert words in _one_line(err, path) and peak < 4 * len(data) + 10e6


# --------------------------------------------------------------------------------------------
# 3. non-regular files are refused before anything reads them
# --------------------------------------------------------------------------------------------
def _python(code: str, timeout: float = 30) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, errors="replace",
                          timeout=timeout, cwd=TESTS)


_NON_REGULAR_READERS = """
import json, sys
import fhm.io
from fhm.io.cyhair import read_hair
from fhm.io.tfx import read_tfx
from usd_exporters.checker import check
readers = {"load": fhm.io.load, "open_stage": fhm.io.open_stage, "check": check, "read_hair": read_hair,
           "read_tfx": read_tfx}
for reader, path in json.loads(sys.argv[1]):
    print("START", reader, path, flush=True)
    try:
        readers[reader](path)
        result = "read"
    except fhm.FhmError as exc:
        result = str(exc)
    except Exception as exc:
        result = f"{type(exc).__name__}: {exc}"
    print(json.dumps([reader, path, result]), flush=True)
"""


def test_non_regular_files_are_refused_up_front(tmp_path):
    """A FIFO with no writer would block open() forever, /dev/zero never ends, a directory or a
    socket cannot be read: every reader refuses them at once (in a child process with a timeout,
    so that a hang fails the test instead of hanging it)."""
    cases = []
    for suffix in (".usda", ".usdc", ".hair", ".tfx"):
        fifo = tmp_path / f"fifo{suffix}"
        os.mkfifo(fifo)
        directory = tmp_path / f"dir{suffix}"
        directory.mkdir()
        zero = tmp_path / f"zero{suffix}"
        zero.symlink_to("/dev/zero")
        paths = [fifo, directory, zero]
        readers = ["load"] + {".usda": ["open_stage", "check"], ".usdc": ["open_stage"], ".hair": ["read_hair"],
                              ".tfx": ["read_tfx"]}[suffix]
        cases += [(r, str(p)) for p in paths for r in readers]
    sock_path = tmp_path / "s.usda"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        sock.bind(str(sock_path))
        cases += [("load", str(sock_path)), ("check", str(sock_path))]
        cases.append(("load", "/dev/zero"))
        code = _NON_REGULAR_READERS.replace("json.loads(sys.argv[1])", repr(cases))
        try:
            proc = _python(code, timeout=30)
        except subprocess.TimeoutExpired as exc:
            out = exc.stdout.decode() if isinstance(exc.stdout, bytes) else exc.stdout or ""
            started = [line for line in out.splitlines() if line.startswith("START")]
            pytest.fail(f"a reader hung: {started[-1] if started else 'before the first read'}")
    finally:
        sock.close()
    results = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("[")]
    assert proc.returncode == 0 and len(results) == len(cases), proc.stderr[-2000:]
    for reader, path, result in results:
        assert result.startswith(f"{path}: ") and "is not a regular file" in result and "\n" not in result, \
            (reader, result)


# --------------------------------------------------------------------------------------------
# 4. temp files of killed writers are swept
# --------------------------------------------------------------------------------------------
def _dead_pid() -> int:
    for pid in (999_999, 4_000_000, 3_999_999):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return pid
        except PermissionError:
            continue
    pytest.skip("no free process id found")


def test_save_sweeps_the_temp_files_of_dead_writers_and_keeps_live_ones(files, tmp_path):
    g = fhm.io.load(files["groom50.usda"])
    out = tmp_path / "out.usda"
    dead = _dead_pid()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        stale = [tmp_path / f".out.tmp{dead}.usda", tmp_path / f".out.tmp{dead}.Xy12Ab"]  # fhm's and USD's
        kept = [tmp_path / f".out.tmp{live.pid}.usda",  # a live writer's
                tmp_path / f".out.tmp{os.getpid()}.Ab12Cd",  # this process's own (USD's temp of a write)
                tmp_path / f".other.tmp{dead}.usda",  # another target's
                tmp_path / f".out.tmp{dead}.usda.bak", tmp_path / f".out.tmpx{dead}.usda",  # not temp files
                tmp_path / f".out.tmp{dead}.usdc"]  # out.usdc's
        for p in stale + kept:
            p.write_bytes(b"half written")
        fhm.io.save(g, out)
        assert fhm.io.load(out).n_bundles == 50
        assert not any(p.exists() for p in stale)
        assert all(p.exists() for p in kept)
    finally:
        live.kill()
        live.wait()
    fhm.io.save(g, out)  # the writer is dead now
    assert not (tmp_path / f".out.tmp{live.pid}.usda").exists()


@pytest.mark.parametrize("name", ["out.hair", "out.usdc"])
def test_every_atomic_writer_sweeps(files, tmp_path, name):
    strands = fhm.io.load(files["strands.hair"])
    out = tmp_path / name
    stale = tmp_path / f".out.tmp{_dead_pid()}{out.suffix}"
    stale.write_bytes(b"x")
    fhm.io.save(strands, out)
    assert not stale.exists() and out.exists()


def test_remove_orphans_also_takes_usd_temp_files(tmp_path):
    from fhm._files import remove_orphans

    out = tmp_path / "f.usdc"
    for name in (f".f.tmp{os.getpid()}.usdc", ".f.tmp12.q1W2e3", "f.usdc", ".f.tmp12.usda", ".f.tmp12.q1W2e"):
        (tmp_path / name).write_bytes(b"")
    assert remove_orphans(out) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == [".f.tmp12.q1W2e", ".f.tmp12.usda", "f.usdc"]


# --------------------------------------------------------------------------------------------
# 5. model errors raised while reading a file name the file (and prim, attribute)
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("scale, attribute", [(0.0, "scale"), (-1.0, "scale"), (math.nan, "scale"), (1e39, "widths")])
def test_cyhair_model_errors_name_the_file(files, scale, attribute):
    err = _error(read_hair, files["strands.hair"], scale=scale, cls=ValidationError)
    assert err.file == str(files["strands.hair"]) and err.attribute == attribute
    _one_line(err, files["strands.hair"])


@pytest.mark.parametrize("scale, attribute", [(0.0, "scale"), (math.nan, "scale"), (1e39, "points")])
def test_tfx_model_errors_name_the_file(files, scale, attribute):
    err = _error(read_tfx, files["ponytail.tfx"], scale=scale, cls=ValidationError)
    assert err.file == str(files["ponytail.tfx"]) and err.attribute == attribute
    _one_line(err, files["ponytail.tfx"])


def test_foreign_usd_model_errors_name_the_prim(files, tmp_path):
    layer = _copy_layer(files["strands.usda"])
    layer.customLayerData = {}  # foreign: every BasisCurves prim is read
    Sdf.CopySpec(layer, "/Groom/Strands", layer, "/Groom/More")
    ids = np.array(layer.GetAttributeAtPath("/Groom/Strands.primvars:fhm:bundleId").default, np.int32)
    ids[7] = -5
    layer.GetAttributeAtPath("/Groom/More.primvars:fhm:bundleId").default = Vt.IntArray.FromNumpy(ids)
    path = tmp_path / "two.usda"
    assert layer.Export(str(path))
    err = _error(fhm.io.load, path, strict=True, cls=ValidationError)  # --strict: the whole file refused
    assert (err.file, err.prim, err.attribute, err.index) == (str(path), "/Groom/More", "primvars:fhm:bundleId", 7)
    _one_line(err, path)
    with pytest.warns(FhmWarning) as caught:  # by default: the bad prim skipped, one warning line
        got = fhm.io.load(path)
    assert [str(w.message) for w in caught] == [f"{err}: skipped this prim, read the rest (--strict refuses the file)"]
    assert got.n_strands == len(ids)  # /Groom/Strands alone


def test_native_model_errors_name_file_prim_and_attribute(files, tmp_path):
    layer = _copy_layer(files["groom.usda"])
    attr = layer.GetAttributeAtPath("/Groom/Guides.primvars:fhm:thickness")
    t = np.array(attr.default, np.float32)
    t[3] = np.nan
    attr.default = Vt.FloatArray.FromNumpy(t)
    path = tmp_path / "nan.usda"
    assert layer.Export(str(path))
    err = _error(fhm.io.load, path, cls=ValidationError)
    assert (err.file, err.prim, err.attribute, err.index) == (str(path), "/Groom/Guides", "primvars:fhm:thickness", 3)


# --------------------------------------------------------------------------------------------
# 6. non-USD input to --check and open_stage: the registry's one line
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["x.tfx", "x.hair", "x.obj", "noext"])
def test_check_and_open_stage_of_non_usd_files(files, tmp_path, capsys, name):
    path = tmp_path / name
    if name.endswith(".tfx"):
        shutil.copy(files["ponytail.tfx"], path)
    elif name.endswith(".hair"):
        shutil.copy(files["strands.hair"], path)
    else:
        path.write_text("v 0 0 0\n")
    for err in (_error(check, path, cls=FileFormatError), _error(fhm.io.open_stage, path, cls=FileFormatError)):
        line = _one_line(err, path)
        assert line.startswith(f"{path}: ") and all(s in line for s in suffixes("stage"))
        assert "expected" not in line
    check_line = str(_error(check, path))
    assert "a pipeline file must be USD" in check_line
    if name in ("x.tfx", "x.hair"):
        assert f"`fhm export {name} -o OUT.usda`" in check_line
        assert "read " in str(_error(fhm.io.open_stage, path)) and "with fhm.io.load" in str(_error(fhm.io.open_stage,
                                                                                                     path))
    assert describe("stage") in str(_error(fhm.io.open_stage, path))
    assert main(["export", str(path), "--check"]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0] == f"error: {check_line}"


# --------------------------------------------------------------------------------------------
# the mutation fuzz
# --------------------------------------------------------------------------------------------
FUZZ_FORMATS = (".usda", ".usdc", ".hair", ".tfx")
FUZZ_SOURCES = {".usda": ("groom.usda",), ".usdc": ("strands.usdc", "groom.usdc"), ".hair": ("strands.hair",),
                ".tfx": ("ponytail.tfx",)}
"""The real files each format's mutations start from; with two, seeds alternate between them in
blocks of four (each block has every kind of mutation)."""
FUZZ_SEEDS = range(60)
SLOW_SEEDS = range(1000, 2000)
IN_CHILD = {".usda", ".usdc"}
"""Formats loaded in a child process: a corrupt crate can crash USD (SIGSEGV) or make it allocate
until the machine runs out of memory, so the child also runs with an address-space limit."""
CHILD_MEMORY = 6 * 2**30
COUNT_VALUES = (0, -1, 2**31 - 1, 2**32 - 1)
_NUMBER = re.compile(rb"(?<![\w.])\d+(?![\w.])")


def _header_fields(data: bytes, suffix: str) -> list[tuple[int, int]]:
    """(offset, width in bytes) of the count and offset fields of a binary header."""
    if suffix == ".hair":
        return [(4, 4), (8, 4), (12, 4), (16, 4), (128, 2)]
    if suffix == ".tfx":
        return [(4, 4), (8, 4), (12, 4), (16, 4), (144, 4)]
    if suffix == ".usdc":  # the table of contents and, for each section, its start, size and entry count
        (toc,) = struct.unpack_from("<Q", data, 16)
        (n,) = struct.unpack_from("<Q", data, toc)
        fields = [(16, 8), (toc, 8)]
        for i in range(n):
            at = toc + 8 + 32 * i
            (start,) = struct.unpack_from("<q", data, at + 16)
            fields += [(at + 16, 8), (at + 24, 8), (start, 8)]
        return fields
    return []


def mutate(data: bytes, suffix: str, seed: int) -> tuple[bytes, str]:
    """The mutation ``seed`` of ``data`` and a description: bit flips, a truncation, a block copied
    from elsewhere in the file (over the original or inserted), or a header count set to 0, -1,
    2^31-1 or 2^32-1 (in a .usda: an integer of the text)."""
    rng = random.Random(f"{suffix}/{seed}")
    kind = ("flip", "truncate", "splice", "count")[seed % 4]
    b = bytearray(data)
    if kind == "flip":
        offsets = [rng.randrange(len(b)) for _ in range(rng.randint(1, 8))]
        for i in offsets:
            b[i] ^= 1 << rng.randrange(8)
        return bytes(b), f"bits flipped at bytes {offsets}"
    if kind == "truncate":
        n = rng.randrange(len(b))
        return bytes(b[:n]), f"truncated to {n} bytes"
    if kind == "splice":
        n = rng.randint(1, min(4096, len(b)))
        src, dst = rng.randrange(len(b) - n + 1), rng.randrange(len(b) - n + 1)
        if rng.random() < 0.5:
            b[dst:dst + n] = data[src:src + n]
            return bytes(b), f"{n} bytes from {src} copied over {dst}"
        return bytes(b[:dst] + data[src:src + n] + b[dst:]), f"{n} bytes from {src} inserted at {dst}"
    value = rng.choice(COUNT_VALUES)
    fields = _header_fields(data, suffix)
    if not fields:  # text: an integer of the file
        numbers = list(_NUMBER.finditer(data))
        m = numbers[rng.randrange(len(numbers))]
        return bytes(b[:m.start()] + str(value).encode() + b[m.end():]), f"integer at byte {m.start()} set to {value}"
    at, width = rng.choice(fields)
    b[at:at + width] = (value % 2 ** (8 * width)).to_bytes(width, "little")
    return bytes(b), f"{width}-byte field at byte {at} set to {value}"


@dataclass
class FuzzResult:
    seed: int
    mutation: str
    status: str  # "ok", "error" (a proper FhmError), "bad message", "exception", "crash"
    text: str

    def describe(self, fmt: str) -> str:
        return f"{fmt} seed {self.seed} ({self.mutation}): {self.status}: {self.text}"


def _source(sources: list, seed: int):
    return sources[(seed // 4) % len(sources)]


def _load_mutation(sources: list[tuple[str, bytes]], suffix: str, seed: int, directory: Path) -> FuzzResult:
    name, data = _source(sources, seed)
    mutated, what = mutate(data, suffix, seed)
    what = f"{name}: {what}"
    path = directory / f"mutation-{seed}{suffix}"
    path.write_bytes(mutated)
    try:
        fhm.io.load(path)
        return FuzzResult(seed, what, "ok", "")
    except FhmError as exc:
        text = str(exc)
        good = "\n" not in text and str(path) in text and len(text) <= MAX_MESSAGE
        return FuzzResult(seed, what, "error" if good else "bad message", text)
    except Exception as exc:  # noqa: BLE001 - what the fuzz looks for
        import traceback

        frame = traceback.extract_tb(exc.__traceback__)[-1]
        return FuzzResult(seed, what, "exception",
                          f"{type(exc).__name__}: {str(exc)[:300]} ({Path(frame.filename).name}:{frame.lineno})")
    finally:
        path.unlink()


def _fuzz_child() -> None:
    """Entry point of the child process: loads the mutations of stdin's job, one JSON line each."""
    job = json.loads(sys.stdin.read())
    sources = [(Path(p).name, Path(p).read_bytes()) for p in job["sources"]]
    for seed in job["seeds"]:
        print(json.dumps({"start": seed}), flush=True)
        r = _load_mutation(sources, job["suffix"], seed, Path(job["directory"]))
        print(json.dumps(r.__dict__), flush=True)


def _limit_memory() -> None:
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (CHILD_MEMORY, CHILD_MEMORY))


def _run_in_children(sources: list[Path], suffix: str, seeds: list[int], directory: Path) -> dict[int, FuzzResult]:
    """The results of ``seeds``, loaded in child processes; a child that dies is restarted after
    the seed that killed it, which is recorded as a crash."""
    results: dict[int, FuzzResult] = {}
    todo = list(seeds)
    code = f"import sys; sys.path.insert(0, {str(TESTS)!r}); import test_hardening_io as t; t._fuzz_child()"
    while todo:
        job = json.dumps({"sources": [str(p) for p in sources], "suffix": suffix, "seeds": todo,
                          "directory": str(directory)})
        proc = subprocess.run([sys.executable, "-c", code], input=job, stdout=subprocess.PIPE,
                              stderr=subprocess.DEVNULL, text=True, errors="replace", timeout=60 + 5 * len(todo),
                              preexec_fn=_limit_memory)
        started = None
        for line in proc.stdout.splitlines():
            record = json.loads(line)
            if "start" in record:
                started = record["start"]
            else:
                results[record["seed"]] = FuzzResult(**record)
        if proc.returncode == 0:
            break
        if started is None or started in results:
            raise RuntimeError(f"the fuzz child failed outside a load (status {proc.returncode})")
        source = _source(sources, started)
        what = f"{source.name}: {mutate(source.read_bytes(), suffix, started)[1]}"
        results[started] = FuzzResult(started, what, "crash", f"the interpreter died (status {proc.returncode})")
        todo = todo[todo.index(started) + 1:]
    return results


_FUZZ_CACHE: dict[tuple, dict[int, FuzzResult]] = {}


def _fuzz(files, suffix: str, seeds) -> dict[int, FuzzResult]:
    key = (suffix, tuple(seeds))
    if key not in _FUZZ_CACHE:
        sources = [files[name] for name in FUZZ_SOURCES[suffix]]
        directory = sources[0].parent / f"fuzz{suffix}"
        directory.mkdir(exist_ok=True)
        if suffix in IN_CHILD:
            _FUZZ_CACHE[key] = _run_in_children(sources, suffix, list(seeds), directory)
        else:
            data = [(p.name, p.read_bytes()) for p in sources]
            _FUZZ_CACHE[key] = {s: _load_mutation(data, suffix, s, directory) for s in seeds}
    return _FUZZ_CACHE[key]


def test_mutations_differ_and_are_reproducible(files):
    data = files["strands.hair"].read_bytes()
    assert mutate(data, ".hair", 3) == mutate(data, ".hair", 3)
    assert len({mutate(data, ".hair", s)[0] for s in range(40)}) >= 35
    text = files["groom.usda"].read_bytes()
    assert {mutate(text, ".usda", s)[1].split()[0] for s in range(8)} >= {"bits", "truncated", "integer"}


@pytest.mark.parametrize("fmt,seed", [(f, s) for f in FUZZ_FORMATS for s in FUZZ_SEEDS])
def test_fuzz_load_gives_a_result_or_one_line_error(files, fmt, seed):
    r = _fuzz(files, fmt, FUZZ_SEEDS)[seed]
    assert r.status in ("ok", "error"), r.describe(fmt)


@pytest.mark.slow
@pytest.mark.skipif(not SLOW, reason=f"1000 mutations per format: set {SLOW_VARIABLE}=1")
@pytest.mark.parametrize("fmt", FUZZ_FORMATS)
def test_fuzz_load_slow(files, fmt):
    results = _fuzz(files, fmt, SLOW_SEEDS)
    bad = [r.describe(fmt) for r in results.values() if r.status not in ("ok", "error")]
    assert not bad, f"{len(bad)} of {len(results)} mutations:\n" + "\n".join(bad[:30])


# --------------------------------------------------------------------------------------------
# crate pre-check: the counts of dictionaries, variant selections and list ops
# --------------------------------------------------------------------------------------------
def _crate_with_dict_and_list_op(path: Path) -> Path:
    stage = Usd.Stage.CreateNew(str(path))
    prim = stage.DefinePrim("/Hair", "BasisCurves")
    prim.SetCustomData({"a": 1, "b": "two", "c": 3.0})
    prim.SetMetadata("apiSchemas", Sdf.TokenListOp.CreateExplicit(["MaterialBindingAPI", "SkelBindingAPI"]))
    stage.GetRootLayer().Save()
    return path


def _value_offsets(path: Path, kind: int) -> list[int]:
    """The byte offsets of the (non-inlined) values of crate type ``kind`` in ``path``'s FIELDS."""
    from fhm.io import _crate

    data = path.read_bytes()
    with open(path, "rb") as f:
        size = len(data)
        (toc,) = struct.unpack_from("<Q", data, 16)
        (n,) = struct.unpack_from("<Q", data, toc)
        sections = {}
        for i in range(n):
            name, start, length = struct.unpack_from("<16sqq", data, toc + 8 + 32 * i)
            sections[name.rstrip(b"\0")] = (start, length)
        reps = _crate._field_reps(f, *sections[b"FIELDS"], size)
    return [r & _crate._PAYLOAD for r in reps if (r >> 48) & 0xFF == kind and not r >> 62 & 1]


@pytest.mark.parametrize("kind, skip, what", [(31, 0, "dictionary"), (32, 1, "list op")])
def test_crate_check_refuses_absurd_dictionary_and_list_op_counts(tmp_path, kind, skip, what):
    from fhm.io import _crate

    src = _crate_with_dict_and_list_op(tmp_path / "ok.usdc")
    _crate.check(src)  # the real file passes
    stage = fhm.io.usd.open_stage(src)
    assert stage.GetPrimAtPath("/Hair").GetCustomData()["b"] == "two"
    del stage
    offsets = _value_offsets(src, kind)
    assert offsets, f"no {what} value in the crate"
    data = bytearray(src.read_bytes())
    at = offsets[0] + skip  # a list op's count follows its header byte
    assert struct.unpack_from("<Q", data, at)[0] in (2, 3)  # the real count (2 schemas, 3 entries)
    struct.pack_into("<Q", data, at, 2**40)
    bad = tmp_path / "bad.usdc"
    bad.write_bytes(bytes(data))
    err = _error(fhm.io.usd.open_stage, bad, cls=FileFormatError)
    assert f"{what} value at byte" in _one_line(err, bad) and "1,099,511,627,776" in str(err)
