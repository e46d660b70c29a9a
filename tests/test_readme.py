"""The README's quick start is what CI runs."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text()
    cmd = re.search(r'^TEST_CMD="(.+)"$', ci, re.M).group(1)
    readme = (ROOT / "README.md").read_text()
    assert f"\n{cmd}\n" in readme, "README.md must show the exact test command .ci/run executes"
    assert "\npython3 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/fhm reproduce\n" in readme
