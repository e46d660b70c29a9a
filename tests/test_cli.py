"""The CLI: every subcommand is registered, bad input exits 2 with `error: ...`, never a traceback."""

import subprocess
import sys

import numpy as np
import pytest

import fhm
from fhm.cli import BENCHMARKS, build_parser, main

from grooms import random_groom

COMMANDS = ("groom", "expand", "render", "animate", "inspect", "export", "import", "fit", "compare", "bench", "reproduce")


def test_all_design_subcommands_are_registered():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert set(sub.choices) == set(COMMANDS)


@pytest.mark.parametrize("command", COMMANDS)
def test_help_works_for_each_subcommand(command, capsys):
    with pytest.raises(SystemExit) as exit_:
        main([command, "--help"])
    assert exit_.value.code == 0
    assert command in capsys.readouterr().out


def test_usage_error_exits_2(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["groom", "--preset", "nonsense", "-o", "x.usda"])
    assert exit_.value.code == 2


def test_bad_input_file_exits_2_with_location(tmp_path, capsys):
    bad = tmp_path / "broken.usda"
    bad.write_text("#usda 1.0\n( nope")
    assert main(["expand", str(bad), "-o", str(tmp_path / "out.usda")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {bad}: not a readable USD file") and "Traceback" not in err
    assert not (tmp_path / "out.usda").exists()


def test_invalid_values_in_file_exit_2_naming_prim_attribute_index(tmp_path, capsys):
    from pxr import UsdGeom, Vt

    stage = fhm.io.write_stage(random_groom(np.random.default_rng(0), bundles=3))
    UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/Groom/Guides")).GetPrimvar("fhm:thickness").Set(
        Vt.FloatArray([0.1, float("nan"), 0.1]))
    path = tmp_path / "nan.usdc"
    stage.GetRootLayer().Export(str(path))
    assert main(["expand", str(path), "-o", str(tmp_path / "o.usda")]) == 2
    assert "</Groom/Guides>: attribute 'primvars:fhm:thickness'[1]" in capsys.readouterr().err


def test_expanding_strands_is_a_clear_error(tmp_path, capsys):
    path = fhm.io.save(fhm.Strands(np.zeros((2, 3, 3))), tmp_path / "s.usda")
    assert main(["expand", str(path), "-o", str(tmp_path / "o.usda")]) == 2
    assert "not a groom" in capsys.readouterr().err


def test_unknown_benchmark_is_a_usage_error():
    with pytest.raises(SystemExit) as exit_:
        main(["bench", "nonsense"])
    assert exit_.value.code == 2
    assert "storage" in BENCHMARKS


def test_console_script_prints_no_traceback(tmp_path):
    missing = tmp_path / "missing.usdc"
    proc = subprocess.run([sys.executable, "-m", "fhm", "expand", str(missing), "-o", str(tmp_path / "o.usdc")],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr == f"error: {missing}: no such file\n"


def test_groom_and_expand_write_valid_files(tmp_path, capsys):
    groom_path = tmp_path / "f.usda"
    assert main(["groom", "--preset", "fig1", "--variant", "f", "-o", str(groom_path)]) == 0
    assert "1 bundle, 101 hairs, 66 values" in capsys.readouterr().out
    groom = fhm.io.load(groom_path)
    assert isinstance(groom, fhm.Groom) and groom.total_hairs == 101
    for space in ("object", "screen"):
        out = tmp_path / f"s-{space}.usdc"
        assert main(["expand", str(groom_path), "-o", str(out), "--space", space]) == 0
        strands = fhm.io.load(out)
        assert isinstance(strands, fhm.Strands) and strands.n_strands == 101 and strands.is_guide.sum() == 1
        assert strands.storage_values == 6060
        np.testing.assert_array_equal(strands.points[strands.is_guide][0], groom.guides[0])


@pytest.mark.parametrize("argv,words", [
    (["groom", "--preset", "paper", "--variant", "c"], "--variant applies to --preset fig1 only"),
    (["groom", "--preset", "paper", "--seed", "-4"], "attribute 'seed'"),
    (["groom", "--preset", "paper", "--randomness-scale", "nan"], "randomness_scale"),
    (["groom", "--preset", "fig1", "--randomness-scale", "2"], "applies to --preset paper only"),
])
def test_groom_bad_arguments_exit_2(tmp_path, capsys, argv, words):
    out = tmp_path / "x.usda"
    assert main([*argv, "-o", str(out)]) == 2
    assert words in capsys.readouterr().err and not out.exists()


def test_bench_storage_json(tmp_path, capsys):
    import json

    out = tmp_path / "storage.json"
    assert main(["bench", "storage", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["benchmark"] == "storage" and "cpu_count" in doc["machine"]
    f1 = doc["summary"]["fig1f"]
    assert (f1["values_per_strand"], f1["values_fractional"]) == (6060, 66)
    assert round(f1["value_ratio"], 1) == 91.8
    head = doc["summary"]["paper-head"]
    assert (head["hairs"], head["bundles"]) == (76_619, 1722)
    assert (head["values_per_strand"], head["values_fractional"]) == (76_619 * 60, 1722 * 66)
    by_name = {c["name"]: c for c in doc["cases"]}
    for subject in ("fig1f", "paper-head"):
        for fmt in ("usda", "usdc"):
            per, frac = by_name[f"{subject}/per-strand/{fmt}"], by_name[f"{subject}/fractional/{fmt}"]
            assert per["bytes"] > frac["bytes"] > 0
    assert "| fig1f | 101 | 1 | 6,060 | 66 | 91.8x |" in capsys.readouterr().out


def test_render_writes_an_image(tmp_path, capsys):
    groom_path = tmp_path / "f.usda"
    assert main(["groom", "--preset", "fig1", "--variant", "e", "-o", str(groom_path)]) == 0
    out = tmp_path / "f.png"
    assert main(["render", str(groom_path), "-o", str(out), "--size", "48"]) == 0
    from fhm.render.image import read_image

    img = read_image(out)
    assert img.shape == (48, 48, 4) and (img[..., 3] == 1).all() and img[..., :3].std() > 0.01


@pytest.mark.parametrize("extra,words", [
    (["--size", "0"], "--size must be in"),
    (["--frame", "3"], "--frame applies to animation files"),
    (["--line-width", "0"], "--line-width must be in (0, 64] pixels, got 0"),
    (["--line-width", "100"], "--line-width must be in (0, 64] pixels"),
    (["--line-width", "2", "--no-aa"], "--line-width sets the width of anti-aliased lines; --no-aa"),
    (["--line-width", "2", "--renderer", "mitsuba", "--space", "object"], "--line-width applies to --renderer fhm"),
    (["--shading", "diagram", "--renderer", "mitsuba", "--space", "object"], "give --shading physical"),
])
def test_render_bad_arguments(tmp_path, capsys, extra, words):
    groom_path = fhm.io.save(fhm.generate.fig1("a"), tmp_path / "a.usda")
    assert main(["render", str(groom_path), "-o", str(tmp_path / "x.png"), *extra]) == 2
    assert words in capsys.readouterr().err and not (tmp_path / "x.png").exists()


def test_render_diagram_and_line_width(tmp_path, capsys):
    """--shading diagram: dark lines on white; --line-width widens them; both are RenderOptions' (the Python path)."""
    from fhm.render import RenderOptions
    from fhm.render.image import read_image, write_image

    groom = fhm.generate.fig1("f")
    groom_path = fhm.io.save(groom, tmp_path / "f.usda")
    images = {}
    for name, extra, options in (("diagram", ["--shading", "diagram"], RenderOptions(size=64, shading="diagram")),
                                 ("wide", ["--shading", "diagram", "--line-width", "3"],
                                  RenderOptions(size=64, shading="diagram", line_width=3.0)),
                                 ("paper-lines", ["--line-width", "2"], RenderOptions(size=64, line_width=2.0))):
        out = tmp_path / f"{name}.png"
        assert main(["-q", "render", str(groom_path), "-o", str(out), "--size", "64", *extra]) == 0
        write_image(options.image(fhm.io.load(groom_path)), tmp_path / f"{name}-py.png")
        assert out.read_bytes() == (tmp_path / f"{name}-py.png").read_bytes()
        images[name] = read_image(out)
    diagram, wide = images["diagram"], images["wide"]
    assert (diagram[0, :, :3] == 1.0).all() and diagram[..., :3].min() < 0.3  # white paper, dark lines
    assert (wide[..., :3] < 0.5).sum() > (diagram[..., :3] < 0.5).sum()  # wider lines darken more pixels
    assert images["paper-lines"][0, 0, :3].max() < 0.9  # the paper's background, with 2-pixel lines
    assert "--line-width PX" in _help("render", capsys) and "diagram" in _help("render", capsys)


def _help(command, capsys) -> str:
    with pytest.raises(SystemExit):
        main([command, "--help"])
    return capsys.readouterr().out
