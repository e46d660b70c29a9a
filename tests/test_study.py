"""The study layer and the benchmark registry: the library never imports `benchmarks`; `fhm bench` uses the registry."""

import ast
import inspect
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import benchmarks
from benchmarks import OPTIONS, REGISTRY, Benchmark
from fhm.cli import BENCHMARKS, main
from fhm.errors import FhmError

ROOT = Path(__file__).resolve().parents[1]
FHM = ROOT / "fhm"


def test_registry_lists_every_benchmark_module_in_order():
    assert tuple(REGISTRY) == ("storage", "generate", "render", "animate", "io", "scale", "fit") == BENCHMARKS
    on_disk = {p.stem for p in (ROOT / "benchmarks").glob("*.py") if not p.stem.startswith("_")}
    assert set(REGISTRY) == on_disk
    for name, entry in REGISTRY.items():
        assert entry.name == name and entry.module == f"benchmarks.{name}" and entry.description


@pytest.mark.parametrize("entry", REGISTRY.values(), ids=REGISTRY)
def test_declared_options_are_what_the_module_run_takes(entry):
    params = inspect.signature(entry.load().run).parameters
    assert entry.options == frozenset(OPTIONS) & set(params)
    assert all(p.default is not p.empty for p in params.values())  # run() alone is a valid call


def test_table_is_the_module_table_or_the_generic_one(monkeypatch):
    from benchmarks._common import generic_table

    doc = {"benchmark": "x", "machine": {}, "cases": [{"name": "x", "median_s": 1.0, "runs": 3}]}
    own = SimpleNamespace(table=lambda d: "own table")
    monkeypatch.setattr(Benchmark, "load", lambda self: own if self.name == "scale" else SimpleNamespace())
    assert REGISTRY["scale"].table(doc) == "own table"
    assert REGISTRY["io"].table(doc) == generic_table(doc)


def test_registry_rejects_an_unknown_option():
    with pytest.raises(ValueError, match="frames"):
        Benchmark("x", "benchmarks.x", "x", frozenset({"frames"}))


@pytest.fixture
def fake_runs(monkeypatch):
    """Replace every benchmark module by one whose run() records its keyword arguments."""
    calls = []

    def load(self):
        def run(**kwargs):
            calls.append((self.name, kwargs))
            return {"benchmark": self.name, "machine": {}, "cases": []}
        return SimpleNamespace(run=run, table=lambda doc: f"table of {doc['benchmark']}")

    monkeypatch.setattr(Benchmark, "load", load)
    return calls


def test_run_passes_the_declared_options_only(fake_runs):
    REGISTRY["scale"].run(quick=True, workers="1,2", scheduler="tcp://h:1")
    REGISTRY["scale"].run(workers=[3])
    REGISTRY["render"].run(quick=True)
    REGISTRY["storage"].run()
    assert fake_runs == [("scale", {"quick": True, "workers": [1, 2], "scheduler": "tcp://h:1"}),
                         ("scale", {"quick": False, "workers": [3]}),
                         ("render", {"quick": True}), ("storage", {})]


@pytest.mark.parametrize("name,options,words", [
    ("render", {"workers": "2"}, "--workers applies to `fhm bench scale`, not `render`"),
    ("fit", {"scheduler": "tcp://h:1"}, "--scheduler applies to `fhm bench scale`, not `fit`"),
    ("storage", {"quick": True}, "--quick applies to `fhm bench generate|render|animate|io|scale|fit`, not `storage`"),
])
def test_run_refuses_an_option_the_benchmark_does_not_take(fake_runs, name, options, words):
    with pytest.raises(FhmError) as err:
        REGISTRY[name].run(**options)
    assert str(err.value) == words and not fake_runs


def test_bad_worker_counts_fail_before_the_benchmark_runs(fake_runs):
    with pytest.raises(FhmError, match="--workers takes worker counts"):
        REGISTRY["scale"].run(workers="0,x")
    assert not fake_runs


def test_get_names_the_known_benchmarks():
    assert benchmarks.get("io") is REGISTRY["io"]
    with pytest.raises(FhmError, match="known: storage, generate"):
        benchmarks.get("nonsense")


@pytest.mark.parametrize("argv,words", [
    (["bench", "render", "--workers", "2"], "--workers applies to `fhm bench scale`, not `render`"),
    (["bench", "--workers", "2"], "--workers applies to `fhm bench scale`, not `storage`"),
    (["bench", "io", "--scheduler", "tcp://h:1"], "--scheduler applies to `fhm bench scale`, not `io`"),
    (["bench", "storage", "--quick"], "--quick applies to"),
])
def test_bench_option_errors_exit_2_without_running_anything(monkeypatch, capsys, argv, words):
    def load(self):
        raise AssertionError(f"{self.name} was loaded")

    monkeypatch.setattr(Benchmark, "load", load)
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert not out
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0]


def test_bench_all_quick_gives_quick_to_the_benchmarks_that_take_it(fake_runs, capsys, tmp_path):
    out = tmp_path / "all.json"
    assert main(["bench", "--quick", "--json", str(out)]) == 0
    assert fake_runs == [(n, {} if n == "storage" else {"quick": True}) for n in BENCHMARKS]
    printed = capsys.readouterr().out
    assert all(f"## {n}\ntable of {n}\n" in printed for n in BENCHMARKS)
    doc = json.loads(out.read_text())
    assert doc["benchmark"] == "all" and [d["benchmark"] for d in doc["results"]] == list(BENCHMARKS)


def test_bench_storage_writes_the_design_json_shape(tmp_path, capsys):
    out = tmp_path / "storage.json"
    assert main(["bench", "storage", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert {"benchmark", "machine", "cases"} <= set(doc) and doc["benchmark"] == "storage"
    assert "cpu_count" in doc["machine"] and doc["cases"]
    assert all("name" in c and "values" in c and "bytes" in c for c in doc["cases"])
    printed = capsys.readouterr().out
    assert printed.startswith("## storage\n") and REGISTRY["storage"].table(doc) in printed


def _imports_benchmarks(tree: ast.AST) -> list[int]:
    """Line numbers of absolute imports of `benchmarks` (or a submodule), static or by importlib / __import__."""
    def hit(name):
        return name == "benchmarks" or name.startswith("benchmarks.")

    lines = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import) and any(hit(a.name) for a in node.names):
            lines.append(node.lineno)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and hit(node.module or ""):
            lines.append(node.lineno)
        elif (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str) and hit(node.args[0].value)
              and getattr(node.func, "attr", getattr(node.func, "id", None)) in ("import_module", "__import__")):
            lines.append(node.lineno)
    return lines


def test_the_import_graph_check_sees_every_form():
    src = ("import benchmarks\nfrom benchmarks import scale\nimport benchmarks.io as b\nfrom benchmarks._common import x\n"
           "importlib.import_module('benchmarks.fit')\nfrom . import benchmarks_like\nimport benchmarksx\n"
           "from .benchmarks import y\n")
    assert _imports_benchmarks(ast.parse(src)) == [1, 2, 3, 4, 5]


def test_the_library_never_imports_benchmarks():
    allowed = {FHM / "cli.py"}
    files = [p for p in sorted(FHM.rglob("*.py")) if p not in allowed and (FHM / "study") not in p.parents]
    assert len(files) > 20 and FHM / "farm.py" in files
    offenders = {str(p.relative_to(ROOT)): lines for p in files
                 if (lines := _imports_benchmarks(ast.parse(p.read_text(), filename=str(p))))}
    assert not offenders, f"only fhm/study and fhm/cli.py may import benchmarks: {offenders}"


def test_the_study_layer_is_where_reproduce_and_figures_live():
    import fhm
    import fhm.study

    assert fhm.study.reproduce.run and fhm.study.figures.FIGURES and fhm.study is fhm.study
    assert not (FHM / "reproduce.py").exists() and not (FHM / "figures.py").exists()


def test_importing_the_registry_and_building_the_parser_stay_cheap():
    code = ("import sys, benchmarks; before = set(sys.modules)\n"
            "from fhm.cli import build_parser; build_parser()\n"
            "heavy = ('numpy', 'pxr', 'pyvista', 'vtk', 'fhm.study', 'benchmarks.')\n"
            "print(sorted(m for m in before if m.startswith(heavy)))\n"
            "print(sorted(m for m in sys.modules if m.startswith(('pxr', 'pyvista', 'vtk', 'fhm.study', 'benchmarks.'))))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert proc.stdout.splitlines() == ["[]", "[]"]


def test_alternated_calls_in_turn_and_lets_a_slow_peer_run_fewer_times():
    from benchmarks._common import alternated

    calls = []
    times = alternated({"a": lambda: calls.append("a"), "b": lambda: calls.append("b")},
                       runs={"a": 3, "b": 1}, warmup={"a": 1, "b": 2})
    # warm-up rounds first (a b, then b alone), then timed rounds a b, a, a
    assert calls == ["a", "b", "b", "a", "b", "a", "a"]
    assert [len(times["a"]), len(times["b"])] == [3, 1] and all(t >= 0 for t in times["a"] + times["b"])


def test_timed_case_records_the_spread_of_both_and_whether_their_ranges_overlap():
    import itertools

    from benchmarks._common import generic_table, ratio_text, seconds, timed_case, with_peer

    clock = itertools.count()
    case = timed_case("x", lambda: next(clock), runs=4, peer="p", peer_fn=lambda: next(clock), peer_runs=2)
    assert case["runs"] == 4 and case["peer_runs"] == 2
    assert case["min_s"] <= case["median_s"] <= case["max_s"]
    assert case["peer_min_s"] <= case["peer_median_s"] <= case["peer_max_s"]
    assert case["ratio"] == pytest.approx(case["peer_median_s"] / case["median_s"])
    apart = with_peer({"name": "y", "min_s": 1.0, "median_s": 1.5, "max_s": 2.0, "runs": 3}, "p", [3.0, 4.0, 5.0])
    close = with_peer({"name": "z", "min_s": 1.0, "median_s": 1.5, "max_s": 2.0, "runs": 3}, "p", [1.9, 2.5, 3.0])
    assert not apart["overlap"] and apart["ratio"] == pytest.approx(4.0 / 1.5)
    assert close["overlap"] and ratio_text(close) == "1.67x (ranges overlap)" and ratio_text(apart) == "2.67x"
    assert ratio_text({"ratio": 0.0028}) == "0.0028x" and ratio_text({"ratio": 0.0028}, 1) == "0.003x"
    assert seconds(apart) == "1.0000 / 1.5000 / 2.0000" and seconds(apart, "peer_", 1) == "3.0 / 4.0 / 5.0"
    assert seconds({"median_s": 0.5, "runs": 1}) == "0.5000"
    row = generic_table({"cases": [close]}).splitlines()[-1]
    assert "1.0000 / 1.5000 / 2.0000" in row and "1.9000 / 2.5000 / 3.0000" in row and "overlap" in row


# -- the peers of every timing row (issue 20): each case function at a small size, real parts ---------------
def _has_peer(case, runs, peer_runs):
    assert case["runs"] == runs and case["peer_runs"] == peer_runs and case["peer"]
    assert case["min_s"] <= case["median_s"] <= case["max_s"]
    assert case["peer_min_s"] <= case["peer_median_s"] <= case["peer_max_s"]
    assert case["ratio"] == pytest.approx(case["peer_median_s"] / case["median_s"])
    assert isinstance(case["overlap"], bool)


def test_the_jit_warmup_rows_pair_a_fresh_process_with_the_peers_fresh_process():
    from benchmarks import animate, generate, render

    for case in (generate.warmup_case("object", runs=1), animate.warmup_case(runs=1), render.warmup_case(runs=1)):
        _has_peer(case, 1, 1)
        assert "fresh process" in case["peer"]


def test_the_vtk_peer_is_multisampled_as_labelled_and_the_aliased_pair_is_not():
    import fhm
    from benchmarks.render import VTK_SAMPLES, _vtk_frame, _vtk_samples, aliased_case
    from fhm.render import Camera

    strands = fhm.generate.expand(fhm.generate.fig1("f"))
    cam = Camera.fig1()
    given = {}
    for samples in (VTK_SAMPLES, 0):
        frame, plotter = _vtk_frame(strands, cam, 48, samples=samples)
        try:
            img = frame()
            given[samples] = _vtk_samples(plotter)  # what the driver gave (llvmpipe: at most 4)
        finally:
            plotter.close()
        assert img.shape[:2] == (48, 48) and (img[..., :3].min(axis=-1) < 60).any()  # dark hair drawn
    assert 2 <= given[VTK_SAMPLES] <= VTK_SAMPLES and given[0] == 0
    case = aliased_case(strands, cam, runs=1, vtk_runs=1, quick=True, size=48)
    _has_peer(case, 1, 1)
    assert case["name"] == "paper-48/aliased" and "no multisampling (0 samples per pixel" in case["peer"]


def test_the_expansion_peer_is_numpy_and_gives_the_same_points():
    import fhm
    from benchmarks.generate import expand_case

    groom = fhm.generate.paper(seed=0, hairs=6000, bundles=300)
    case = expand_case("x", groom, runs=2, peer_runs=1)
    _has_peer(case, 2, 1)
    assert "expand_numpy" in case["peer"] and case["hairs"] == 6000
    assert case["peer_max_abs_diff_m"] < 1e-5  # float32 rounding of the same hairs
    alone = expand_case("y", groom, runs=1, peer_runs=0)
    assert "peer" not in alone and alone["runs"] == 1


def test_the_distance_field_peer_is_vtk_and_agrees_with_fhms_field():
    import fhm
    from benchmarks.animate import grid_points, sdf_case, vtk_distance

    head = fhm.model.Head.ellipsoid((0.075, 0.095, 0.09))
    mesh = fhm.model.Head(head.vertices, head.faces)  # the distance-field path
    case, sdf = sdf_case(mesh, runs=1, peer_runs=1, spacing=0.008)
    _has_peer(case, 1, 1)
    assert "vtkImplicitPolyDataDistance" in case["peer"] and case["grid_points"] == sdf.grid.size
    assert case["peer_max_abs_diff_m"] < 0.5 * sdf.spacing and case["peer_sign_agreement"] > 0.999
    pts = grid_points(sdf)
    assert pts.shape == (sdf.grid.size, 3) and np.allclose(pts[0], sdf.origin)
    d = vtk_distance(mesh, np.array([[0.0, 0.0, 0.0], [0.0, 0.2, 0.0]]))
    assert d[0] < -0.07 and d[1] == pytest.approx(0.105, abs=1e-3)  # inside negative, outside positive
    quick, _ = sdf_case(mesh, runs=1, peer_runs=0, spacing=0.008)
    assert "peer" not in quick and "skipped in --quick" in quick["peer_skipped"]


def test_the_simulation_peer_steps_the_same_frames_with_numpy():
    import fhm
    from benchmarks.animate import frame_difference, same_animation, simulate_numpy

    groom = fhm.generate.fig1("f")
    ours, numpy_twin = fhm.animate.simulate(groom, frames=5), simulate_numpy(groom, 5)
    assert numpy_twin.points.shape == ours.points.shape and numpy_twin.fps == ours.fps
    np.testing.assert_allclose(numpy_twin.points, ours.points, atol=1e-5)
    np.testing.assert_array_equal(numpy_twin.randomness, ours.randomness)
    diff = frame_difference(ours, numpy_twin)
    assert diff["peer_max_abs_diff_m"] < 1e-5 and diff["peer_first_frame_over_1mm"] is None
    assert frame_difference(ours, ours) == {"peer_max_abs_diff_m": 0.0, "peer_mean_abs_diff_m": 0.0,
                                            "peer_first_frame_over_1mm": None}
    assert same_animation(ours, ours) and not same_animation(ours, fhm.animate.simulate(groom, frames=4))


def test_the_save_peer_writes_the_same_animation_with_plain_usd_core(tmp_path):
    import fhm
    from benchmarks.animate import save_case

    anim = fhm.animate.simulate(fhm.generate.fig1("f"), frames=4, randomness_gain=20.0)  # randomness time samples
    assert (anim.randomness != anim.groom.randomness).any()
    case = save_case(anim, tmp_path, runs=2)
    _has_peer(case, 2, 2)
    assert case["peer_same_content"] is True and case["peer"].startswith("plain usd-core")
    back = fhm.io.load(tmp_path / "anim-pxr.usdc")
    np.testing.assert_array_equal(back.randomness, anim.randomness)


def test_the_explicit_hairs_render_peer_is_vtk():
    from benchmarks.render import million_case

    case = million_case(3000, runs=1, vtk_runs=1, size=64)
    _has_peer(case, 1, 1)
    assert case["hairs"] == 3000 and case["peak_bytes"] > 0 and "VTK 64x64" in case["peer"]


def test_the_streaming_compositor_rows_pair_binned_with_exact_in_fresh_processes():
    from benchmarks.render import scale_cases

    cases = scale_cases((20_000,), runs=1)
    binned, exact = cases
    _has_peer(binned, 1, 1)
    assert binned["name"] == "binned/20,000" and binned["peer"].startswith("the exact compositor")
    assert exact["name"] == "exact/20,000" and exact["peer_of"] == "binned/20,000"
    assert exact["median_s"] == binned["peer_median_s"] and exact["peak_bytes"] > 0 and binned["drawn_hairs"] > 0


def test_the_timings_section_gives_every_row_without_a_peer_its_reason(tmp_path):
    from fhm.study.reproduce import _timings

    def case(name, median, **extra):
        return {"name": name, "min_s": median, "median_s": median, "max_s": median * 1.5, "runs": 3, **extra}

    with_peer = {**case("paired", 1.0), "peer": "the peer", "peer_min_s": 2.0, "peer_median_s": 2.0,
                 "peer_max_s": 3.0, "peer_runs": 2, "ratio": 2.0, "overlap": False}
    docs = {"generate": {"benchmark": "generate", "machine": {}, "cases": [
        with_peer, case("costly", 0.5, no_peer="no peer: nothing else makes it"),
        case("peerless today", 0.25, peer_skipped="skipped in --quick: slow"),
        case("the peer itself", 2.0, peer_of="paired"), {"name": "absent", "skipped": "not installed"}]}}
    text = _timings(tmp_path, False, docs)
    assert "| generate | paired | 1.0000 / 1.0000 / 1.5000 | 3 | the peer | 2.0000 / 2.0000 / 3.0000 | 2 | 2.00x |" in text
    assert "- generate: costly: 0.5000 / 0.5000 / 0.7500 s (min / median / max of 3 runs): no peer: nothing else" in text
    assert "- generate: peerless today: 0.2500 / 0.2500 / 0.3750 s (min / median / max of 3 runs): its peer was " \
           "not measured in this run (skipped in --quick: slow)" in text
    assert "the peer itself" not in text and "- generate: absent: not installed" in text
    assert "In none of the 1 rows" in text and (tmp_path / "bench-generate.json").is_file()


def test_binned_accuracy_table_says_what_its_rows_say():
    from fhm.study import accuracy

    row = {"figure": "fig5", "bins": 64, "rmse": 0.0029, "max_abs": 0.2, "target": 0.005, "met": True}
    bad = {**row, "figure": "fig8-10", "rmse": 0.008, "met": False}
    text = accuracy.table([row, bad])
    assert "| fig5 | 64 | 0.0029 | 0.200 | yes |" in text and "| fig8-10 | 64 | 0.0080 | 0.200 | no |" in text
    assert text.endswith("1 of 2 figures are within issue 21's RMSE of 0.005; not: fig8-10.")
    assert accuracy.table([row, row]).endswith("Both figures are within issue 21's RMSE of 0.005.")
    assert accuracy.table([row] * 3).endswith("All 3 figures are within issue 21's RMSE of 0.005.")
