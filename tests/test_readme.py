"""The README's quick start is what CI runs."""

import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text()
    cmd = re.search(r'^TEST_CMD="(.+)"$', ci, re.M).group(1)
    readme = (ROOT / "README.md").read_text()
    assert f"\n{cmd}\n" in readme, "README.md must show the exact test command .ci/run executes"
    assert "\npython3 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/fhm reproduce\n" in readme


def test_the_readmes_python_examples_run(tmp_path, monkeypatch):
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    assert len(blocks) >= 2
    monkeypatch.chdir(tmp_path)  # the examples write files
    scopes = []
    for block in blocks:
        scopes.append({})
        exec(compile(block, "README.md", "exec"), scopes[-1])  # noqa: S102 (our own documentation)
    (img,) = [scope["img"] for scope in scopes if "img" in scope]  # the shading example's image
    assert img.shape == (512, 512, 4) and img[..., 3].min() == 1.0
    assert (np.abs(img[..., :3] - np.float32([0.2, 0.4, 0.6])).max(axis=-1) < 2e-3).sum() > 1000  # opaque Flat hair


def test_the_real_files_table_is_what_the_files_give_now():
    from fhm.study import real_files

    text = (ROOT / "README.md").read_text()
    assert real_files.BEGIN in text and real_files.END in text
    block = real_files.section()
    assert real_files.replace_section(text, block) == text, "run: python -m fhm.study.real_files --readme README.md"
    assert "0 refused as a whole" in block  # no real curve file refused whole (issue 16)
    assert real_files.main(["--readme", str(ROOT / "README.md"), "--check"]) == 0


def test_the_readme_numbers_are_the_committed_reports():
    from fhm.study import readme

    text = (ROOT / "README.md").read_text()
    made = readme.blocks()
    assert set(made) == set(readme.BLOCKS) and all(readme.begin(n) in text for n in made)
    assert readme.replace(text, made) == text, "run: python -m fhm.study.readme --readme README.md"
    assert readme.main(["--check"]) == 0
    stale = text.replace(made["storage"].splitlines()[-2], "The paper's arithmetic is 6060 / 66 = 99.")
    assert stale != text and readme.replace(stale, made) == text  # a hand-edited number is put back


def test_the_export_docs_python_example_runs(tmp_path, monkeypatch):
    (block,) = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "exporting.md").read_text(), re.S)
    monkeypatch.chdir(tmp_path)
    scope = {}
    exec(compile(block, "docs/exporting.md", "exec"), scope)  # noqa: S102 (our own documentation)
    np.testing.assert_allclose(scope["back"].thickness, scope["groom"].thickness, rtol=1e-6)
    assert scope["strands"].n_strands == scope["groom"].total_hairs
