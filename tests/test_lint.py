"""The house rules, enforced: ruff passes, heavy imports are contained, the layers only point down."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _ruff(*args, stdin: str | None = None):
    return subprocess.run([sys.executable, "-m", "ruff", *args], cwd=ROOT, input=stdin, capture_output=True,
                          text=True)


def test_ruff_passes_on_the_repository():
    done = _ruff("check", "fhm", "usd_exporters", "benchmarks", "tests")
    assert done.returncode == 0, done.stdout + done.stderr


HEAVY = ("numba", "pxr", "pyvista", "vtk", "benchmarks")
ALLOWED = {  # DESIGN.md "Layout": where each heavy import may appear
    "fhm/render/pipeline.py": (),
    "fhm/generate/expansion.py": (),
    "fhm/camera.py": (),
    "fhm/model/groom.py": (),
    "fhm/farm.py": (),
    "fhm/io/usd.py": ("pxr",),
    "fhm/inspect/scene.py": ("pyvista", "vtk"),
    "usd_exporters/writer.py": ("pxr",),
    "fhm/render/_kernels.py": HEAVY,  # kernels: numba (the rule does not police them further)
    "fhm/study/reproduce.py": ("benchmarks",),
    "fhm/cli.py": (),  # the CLI imports benchmarks on one marked line, nothing heavy
}


@pytest.mark.parametrize("path", sorted(ALLOWED))
def test_the_containment_rule_bites_where_it_should(path):
    """The lint rule itself (ruff TID251 with the per-package configs), on code that imports everything."""
    code = "".join(f"import {m}\n" for m in HEAVY) + "\nprint(" + ", ".join(HEAVY) + ")\n"
    done = _ruff("check", "--select", "TID251", "--stdin-filename", path, "-", stdin=code)
    flagged = {m for m in HEAVY if f"`{m}` is banned" in done.stdout}
    assert flagged == set(HEAVY) - set(ALLOWED[path]), done.stdout


LAYERS = (
    ("errors",),
    ("_files", "_numba", "_signals", "model"),
    ("camera", "io"),
    ("generate",),
    ("animate",),  # above generate: mesh-head collision looks up generate's signed distance field
    ("render",),
    ("fit", "inspect"),
    ("compare",),
    ("farm",),
    ("study",),
    ("cli",),
    ("__main__",),
)
"""fhm's packages from the bottom up: a package imports only from the layers below it (and itself)."""


def _imports(path: Path, module: list[str]) -> set[str]:
    """The first-level fhm packages (and top-level benchmarks/usd_exporters) a module file imports."""
    found = set()
    package = module if path.name == "__init__.py" else module[:-1]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                targets = [base + node.module.split(".")] if node.module else [base + [a.name] for a in node.names]
            else:
                targets = [node.module.split(".")]
        elif isinstance(node, ast.Import):
            targets = [a.name.split(".") for a in node.names]
        else:
            continue
        for t in targets:
            if t[0] == "fhm" and len(t) > 1:
                found.add(t[1])
            elif t[0] in ("benchmarks", "usd_exporters"):
                found.add(t[0])
    return found


def test_the_layers_only_point_down():
    rank = {name: i for i, layer in enumerate(LAYERS) for name in layer}
    bad = []
    for path in sorted((ROOT / "fhm").rglob("*.py")):
        rel = path.relative_to(ROOT / "fhm").with_suffix("")
        module = ["fhm", *rel.parts]
        if module[-1] == "__init__":
            module = module[:-1]
        me = rel.parts[0]
        if me == "__init__":
            continue  # the package root re-exports errors and model
        assert me in rank, f"{me} is in no layer: add it to LAYERS"
        for target in _imports(path, module) - {me}:
            if target in ("benchmarks", "usd_exporters"):
                if me not in ("study", "cli"):
                    bad.append(f"{path.relative_to(ROOT)} imports {target}")
            elif target == "__version__":
                continue
            elif target in rank and rank[target] >= rank[me]:
                bad.append(f"{path.relative_to(ROOT)} ({me}) imports {target}, a layer at or above it")
    assert not bad, "\n".join(bad)


def test_no_package_imports_the_renderer_for_its_camera():
    for pkg in ("generate", "inspect", "animate", "io", "model", "camera"):
        for path in sorted((ROOT / "fhm" / pkg).rglob("*.py")) if (ROOT / "fhm" / pkg).is_dir() else [
                ROOT / "fhm" / f"{pkg}.py"]:
            rel = path.relative_to(ROOT / "fhm").with_suffix("")
            module = ["fhm", *rel.parts]
            assert "render" not in _imports(path, module), path


def test_help_imports_nothing_heavy_and_lists_every_command():
    code = ("import sys, runpy; sys.argv = ['fhm', '--help']\n"
            "try:\n    runpy.run_module('fhm', run_name='__main__')\nexcept SystemExit:\n    pass\n"
            "bad = [m for m in ('numba', 'pxr', 'pyvista', 'vtk', 'fhm.render', 'benchmarks.render') "
            "if m in sys.modules]\nassert not bad, bad\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    for command in ("groom", "expand", "render", "animate", "inspect", "export", "import", "fit", "bench",
                    "reproduce"):
        assert command in done.stdout
