"""The CLI: every subcommand is registered, bad input exits 2 with `error: ...`, never a traceback."""

import subprocess
import sys

import numpy as np
import pytest

import fhm
from fhm.cli import BENCHMARKS, build_parser, main

from grooms import random_groom

COMMANDS = ("groom", "expand", "render", "animate", "inspect", "export", "import", "fit", "bench", "reproduce")


def test_all_design_subcommands_are_registered():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert set(sub.choices) == set(COMMANDS)


@pytest.mark.parametrize("command", COMMANDS)
def test_help_works_for_each_subcommand(command, capsys):
    with pytest.raises(SystemExit) as exit_:
        main([command, "--help"])
    assert exit_.value.code == 0
    assert command in capsys.readouterr().out


@pytest.mark.parametrize("argv,issue", [
    (["render", "x.usda", "-o", "x.png"], 4),
    (["animate", "x.usda", "-o", "y.usdc"], 5),
    (["inspect", "x.usda"], 6),
    (["export", "x.usda", "-o", "y.usda", "--target", "unreal"], 7),
    (["fit", "x.usda", "-o", "y.usda", "--bundles", "10"], 9),
])
def test_not_yet_built_commands_say_so_and_exit_2(argv, issue, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: `fhm {argv[0]}` is not built yet (issue #{issue})")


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
