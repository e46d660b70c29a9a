"""The file-format registry (fhm.io.formats): one table for load/save dispatch, error messages and help texts."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fhm
from fhm.cli import main
from fhm.errors import FileFormatError
from fhm.io import formats as F
from fhm.io.cyhair import read_hair

from grooms import random_groom, random_strands

DATA = Path(__file__).resolve().parent / "data" / "tressfx"
TFX = DATA / "ponytail_tail.tfx"  # TressFX 3: 296-byte header, 255 strands x 16 float3 vertices, centimetres


def _tfx_positions(path: Path) -> np.ndarray:
    raw = path.read_bytes()
    n, v = (int(x) for x in np.frombuffer(raw, "<u4", 2, 4))
    return np.frombuffer(raw, "<f4", n * v * 3, 296).reshape(n, v, 3)


def _assert_same_strands(a: fhm.Strands, b: fhm.Strands, *, rtol=0.0) -> None:
    assert a.counts.tolist() == b.counts.tolist()
    np.testing.assert_allclose(b.flat_points, a.flat_points, rtol=rtol)
    np.testing.assert_allclose(b.widths, a.widths, rtol=rtol)


# -- the registry --------------------------------------------------------------------------------
def test_every_suffix_is_listed_exactly_once():
    listed = [s for f in F.FORMATS for s in f.suffixes]
    assert len(listed) == len(set(listed))
    assert set(listed) == {".usda", ".usdc", ".usd", ".hair", ".tfx"}
    assert all(s.startswith(".") and s == s.lower() for s in listed)
    assert F.suffixes("read") == tuple(listed)  # every format is read
    assert F.suffixes("write") == (".usda", ".usdc", ".usd", ".hair")  # .tfx is read only
    assert F.suffixes("write", "Groom") == F.suffixes("stage") == F.suffixes("pipeline") == F.USD.suffixes
    assert F.suffixes("write", random_strands(np.random.default_rng(0))) == F.suffixes("write")
    assert fhm.io.usd.USD_SUFFIXES == F.USD.suffixes
    for f in F.FORMATS:
        for s in f.suffixes:
            assert F.lookup(f"a{s}") is f and F.lookup(f"dir.x/A{s.upper()}") is f
    assert F.lookup("a.obj") is None and F.lookup("noext") is None
    assert [f.name for f in F.formats_with("z_up")] == ["cyhair"]
    with pytest.raises(ValueError, match="mode"):
        F.format_for("a.usda", "append")


def test_registry_names_are_exported_by_fhm_io():
    for name in ("FORMATS", "Format", "format_for", "supported", "suffixes", "describe", "formats_with", "lookup"):
        assert getattr(fhm.io, name) is getattr(F, name)
        assert name in fhm.io.__all__
    assert fhm.io.format_for("x.tfx") is F.TFX


def test_describe_is_generated_from_the_registry():
    assert F.describe("read") == ".usda, .usdc, .usd (USD), .hair (cyHair), .tfx (TressFX 3/4)"
    assert F.describe("write") == ".usda, .usdc, .usd (USD), .hair (cyHair, Strands only)"
    assert F.describe("write", "Strands") == ".usda, .usdc, .usd (USD), .hair (cyHair)"
    assert F.describe("write", "Groom") == F.describe("pipeline") == ".usda, .usdc, .usd (USD)"


def test_the_registry_and_the_cli_parser_do_not_load_usd():
    code = ("import sys, fhm.io, fhm.io.formats as F, fhm.cli; F.describe('read'); F.format_for('a.hair'); "
            "heavy = lambda: sorted({m.split('.')[0] for m in sys.modules} & {'pxr', 'numba'}); "
            "print(heavy()); fhm.cli.build_parser(); print('pxr' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[0] == "[]"  # the registry imports no reader
    assert out[1] == "False"  # `fhm --help` builds the import help from the registry without pxr


# -- every reader and writer through load/save ---------------------------------------------------
def _usd_sample(tmp_path, suffix):
    s = random_strands(np.random.default_rng(1))
    return fhm.io.save(s, tmp_path / f"s{suffix}"), s, 0.0


def _hair_sample(tmp_path, suffix):
    s = random_strands(np.random.default_rng(2))
    return fhm.io.save(s, tmp_path / f"s{suffix}"), s, 0.0


def _tfx_sample(tmp_path, suffix):
    pts = _tfx_positions(TFX).astype(np.float64) * 0.01
    return TFX, fhm.Strands(pts.astype(np.float32)), 1e-6


SAMPLES = {".usda": _usd_sample, ".usdc": _usd_sample, ".usd": _usd_sample, ".hair": _hair_sample,
           ".tfx": _tfx_sample}


def test_every_readable_suffix_has_a_sample():
    assert set(SAMPLES) == set(F.suffixes("read"))


@pytest.mark.parametrize("suffix", sorted(SAMPLES))
def test_every_reader_round_trips_a_real_file_through_load(tmp_path, suffix):
    path, expected, rtol = SAMPLES[suffix](tmp_path, suffix)
    assert path.suffix == suffix and path.stat().st_size > 0
    fmt = F.format_for(path)
    got = fhm.io.load(path)
    assert isinstance(got, fhm.Strands)
    _assert_same_strands(expected, got, rtol=rtol)
    _assert_same_strands(got, fmt.read(path))  # load is the registry's reader


def test_load_passes_convert_units_to_the_reader():
    cm = fhm.io.load(TFX, convert_units=False)
    np.testing.assert_allclose(cm.points, _tfx_positions(TFX), rtol=1e-6)
    np.testing.assert_allclose(fhm.io.load(TFX).points, cm.points * 0.01, rtol=1e-6)


@pytest.mark.parametrize("suffix", F.suffixes("write", "Groom"))
def test_groom_writers_round_trip(tmp_path, suffix):
    g = random_groom(np.random.default_rng(3), bundles=3)
    back = fhm.io.load(fhm.io.save(g, tmp_path / f"g{suffix}"))
    assert isinstance(back, fhm.Groom) and back.guides.tobytes() == g.guides.tobytes()


def test_upper_case_suffix_uses_the_same_format(tmp_path):
    s = random_strands(np.random.default_rng(4))
    path = fhm.io.save(s, tmp_path / "S.HAIR")
    assert path.read_bytes()[:4] == b"HAIR"
    _assert_same_strands(s, fhm.io.load(path))


# -- errors --------------------------------------------------------------------------------------
def _error(call, *args, **kwargs):
    with pytest.raises(FileFormatError) as err:
        call(*args, **kwargs)
    return err.value


@pytest.mark.parametrize("name", ["x.obj", "x.abc", "noext"])
def test_unknown_suffix_on_read_lists_every_readable_suffix(tmp_path, name):
    path = tmp_path / name
    path.write_text("v 0 0 0\n")
    for err in (_error(fhm.io.load, path), _error(F.format_for, path, "read")):
        text = str(err)
        assert err.file == str(path) and text.startswith(f"{path}: ") and "\n" not in text
        assert all(s in text for s in F.suffixes("read"))
        assert "unsupported file type" in text


@pytest.mark.parametrize("name", ["g.obj", "g.tfx", "noext"])
def test_unknown_or_read_only_suffix_on_write_lists_every_writable_suffix(tmp_path, name):
    path = tmp_path / name
    s = random_strands(np.random.default_rng(5))
    for err in (_error(fhm.io.save, s, path), _error(F.format_for, path, "write")):
        text = str(err)
        assert err.file == str(path) and text.startswith(f"{path}: ") and "\n" not in text
        assert all(x in text for x in F.suffixes("write")) and "cannot save" in text
    assert not path.exists()
    if name.endswith(".tfx"):
        assert "fhm reads TressFX 3/4 but does not write it" in text


def test_a_groom_is_not_saved_as_hair(tmp_path):
    path = tmp_path / "g.hair"
    err = _error(fhm.io.save, random_groom(np.random.default_rng(6), bundles=2), path)
    assert err.file == str(path) and "cannot save a Groom as '.hair'" in str(err)
    assert "cyHair files hold Strands only" in str(err) and F.describe("write", "Groom") in str(err)
    assert not path.exists()


def test_open_stage_refuses_other_formats_with_the_registry_message(tmp_path):
    path = fhm.io.save(random_strands(np.random.default_rng(7)), tmp_path / "s.hair")
    err = _error(fhm.io.open_stage, path)
    assert err.file == str(path) and F.describe("stage") in str(err) and "cyHair" in str(err)


def test_check_option_message_comes_from_the_registry():
    err = _error(F.TFX.check_option, "z_up", flag="--z-up", file="p.tfx")
    assert str(err).startswith("p.tfx: --z-up applies to .hair (cyHair) files only")
    assert F.TFX.label in str(err) and F.TFX.units in str(err)
    F.CYHAIR.check_option("z_up")  # accepted: no error
    with pytest.raises(FileFormatError, match="z_up applies to"):
        F.USD.read("a.usda", z_up=True)


# -- CLI -----------------------------------------------------------------------------------------
def _one_error_line(capsys, path) -> str:
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {path}: "), err
    return lines[0]


def test_fhm_import_unknown_suffix(tmp_path, capsys):
    src = tmp_path / "x.obj"
    src.write_text("v 0 0 0\n")
    out = tmp_path / "y.usda"
    assert main(["import", str(src), "-o", str(out)]) == 2
    line = _one_error_line(capsys, src)
    assert all(s in line for s in F.suffixes("read"))
    assert not out.exists()


def test_fhm_import_unknown_output_suffix_fails_before_reading(tmp_path, capsys):
    out = tmp_path / "y.obj"
    assert main(["import", str(TFX), "-o", str(out)]) == 2
    line = _one_error_line(capsys, out)
    assert all(s in line for s in F.suffixes("write", "Strands"))


def test_fhm_export_check_refuses_a_non_usd_file(tmp_path, capsys):
    src = tmp_path / "x.obj"
    src.write_text("v 0 0 0\n")
    assert main(["export", str(src), "--check"]) == 2
    line = _one_error_line(capsys, src)
    assert "a pipeline file must be USD" in line and all(s in line for s in F.suffixes("pipeline"))
    hair = fhm.io.save(random_strands(np.random.default_rng(8)), tmp_path / "s.hair")
    assert main(["export", str(hair), "--check"]) == 2
    line = _one_error_line(capsys, hair)
    assert "a pipeline file must be USD" in line and "fhm export s.hair -o OUT.usda" in line


def test_fhm_import_z_up_only_where_the_registry_allows_it(tmp_path, capsys):
    out = tmp_path / "o.usda"
    assert main(["import", str(TFX), "--z-up", "-o", str(out)]) == 2
    line = _one_error_line(capsys, TFX)
    takers = ", ".join(f.listing() for f in F.formats_with("z_up"))
    assert f"--z-up applies to {takers} files only" in line and F.TFX.label in line
    assert not out.exists()
    s = random_strands(np.random.default_rng(9))
    hair = fhm.io.save(s, tmp_path / "s.hair")
    assert main(["-q", "import", str(hair), "--z-up", "--scale", "2", "-o", str(out)]) == 0
    _assert_same_strands(read_hair(hair, scale=2.0, z_up=True), fhm.io.load(out))


def test_fhm_import_scale_of_a_tfx_scales_points_not_the_default_width(tmp_path):
    out = tmp_path / "o.usdc"
    assert main(["-q", "import", str(TFX), "--scale", "3", "-o", str(out)]) == 0
    s, scaled = fhm.io.load(TFX), fhm.io.load(out)
    np.testing.assert_allclose(scaled.flat_points, s.flat_points * 3, rtol=1e-6)
    np.testing.assert_array_equal(scaled.widths, s.widths)  # .tfx holds no widths: the real default stays
    assert (s.widths == fhm.model.DEFAULT_HAIR_WIDTH).all()


def test_fhm_import_help_lists_the_registry(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["import", "--help"])
    assert exc.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert F.describe("read") in text and F.describe("write", "Strands") in text
