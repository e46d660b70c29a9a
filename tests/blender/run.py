"""Drive real Blender (the ``bpy`` module in its own interpreter) from fhm's Python, in subprocesses.

bpy can segfault on odd input, so it never runs in this process: ``make_hair`` and ``dump_import`` run
tests/blender/make_hair.py and dump_usd_import.py under Blender's interpreter with a timeout and return
their parsed JSON, raising RuntimeError (with the return code, negative for a signal such as a
segfault, and the tail of stderr) on failure. ``blender_python()`` is None when there is no Blender, so
tests can skip::

    BLENDER = blender_python()
    pytestmark = pytest.mark.skipif(BLENDER is None, reason="no Blender (bpy) interpreter")

Run as a script to rebuild the data: ``.venv/bin/python tests/blender/run.py tests/data/blender``.
"""

import functools
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
MAKE_HAIR = HERE / "make_hair.py"
DUMP_IMPORT = HERE / "dump_usd_import.py"
DEFAULT_BLENDER_PYTHON = Path("/work/bpyenv/bin/python")
TIMEOUT = 300.0
ENV_VAR = "FHM_BLENDER_PYTHON"


def _bpy_works(python: str) -> bool:
    try:
        done = subprocess.run([python, "-c", "import bpy"], capture_output=True, timeout=120, env=_clean_env())
    except (OSError, subprocess.SubprocessError):
        return False
    return done.returncode == 0


@functools.cache
def blender_python() -> str | None:
    """Blender's Python: $FHM_BLENDER_PYTHON (taken as given, looked up on PATH if it is a bare name),
    else /work/bpyenv/bin/python if it exists and imports bpy, else None."""
    chosen = os.environ.get(ENV_VAR, "").strip()
    if chosen:
        return shutil.which(chosen) or chosen
    if DEFAULT_BLENDER_PYTHON.exists() and _bpy_works(str(DEFAULT_BLENDER_PYTHON)):
        return str(DEFAULT_BLENDER_PYTHON)
    return None


def _clean_env() -> dict:
    """This environment without what points Python at fhm's virtual environment."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["PYTHONNOUSERSITE"] = "1"
    return env


def _tail(text: str, lines: int = 40) -> str:
    return "\n".join(text.strip().splitlines()[-lines:])


def _run(script: Path, *args: str, timeout: float = TIMEOUT) -> subprocess.CompletedProcess:
    python = blender_python()
    if python is None:
        raise RuntimeError(f"no Blender Python found (set {ENV_VAR} or install bpy in {DEFAULT_BLENDER_PYTHON})")
    command = [python, str(script), *args]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=timeout, env=_clean_env())
    except subprocess.TimeoutExpired as error:
        stderr = error.stderr.decode(errors="replace") if isinstance(error.stderr, bytes) else error.stderr or ""
        raise RuntimeError(f"{script.name} timed out after {timeout:g} s: {command}\n"
                           f"--- stderr (tail) ---\n{_tail(stderr)}") from None
    if done.returncode != 0:
        signal_note = f" (killed by signal {-done.returncode})" if done.returncode < 0 else ""
        raise RuntimeError(f"{script.name} failed with return code {done.returncode}{signal_note}: {command}\n"
                           f"--- stderr (tail) ---\n{_tail(done.stderr)}\n--- stdout (tail) ---\n"
                           f"{_tail(done.stdout, 10)}")
    return done


def _last_json_line(stdout: str) -> dict:
    """The last stdout line that is a JSON object (Blender may print its own lines before it)."""
    for line in reversed(stdout.splitlines()):
        line = line.strip()
        if line.startswith("{"):
            try:
                return json.loads(line)
            except json.JSONDecodeError:
                continue
    raise RuntimeError(f"no JSON summary on stdout:\n{_tail(stdout)}")


def make_hair(out_dir, timeout: float = TIMEOUT) -> dict:
    """Build the Blender groom and export OUT_DIR/blender_hair.usda and .usdc; the script's JSON summary."""
    out_dir = Path(out_dir)
    done = _run(MAKE_HAIR, str(out_dir), timeout=timeout)
    return _last_json_line(done.stdout)


def dump_import(usd_path, json_path, timeout: float = TIMEOUT) -> dict:
    """Import USD_PATH with Blender's USD importer; what Blender made of it (also written to JSON_PATH)."""
    usd_path, json_path = Path(usd_path), Path(json_path)
    json_path.unlink(missing_ok=True)  # no stale report from an earlier run
    try:
        _run(DUMP_IMPORT, str(usd_path), str(json_path), timeout=timeout)
    except RuntimeError as error:
        reported = ""
        if json_path.is_file():
            try:
                reported = json.loads(json_path.read_text()).get("error", "")
            except (OSError, json.JSONDecodeError):
                pass
        if reported:
            raise RuntimeError(f"Blender's usd_import of {usd_path} failed: {reported}\n{error}") from None
        raise
    return json.loads(json_path.read_text())


def main(argv: list[str]) -> int:
    out_dir = Path(argv[0]) if argv else HERE.parent / "data" / "blender"
    summary = make_hair(out_dir)
    print(json.dumps({k: summary[k] for k in ("blender_version", "curves", "points", "files")}))
    report = dump_import(out_dir / "blender_hair.usda", out_dir / "blender_hair.import.json")
    print(json.dumps(report["object_types"]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
