"""``make lint``'s import contract (pyproject.toml, ``lint-imports``) fails on an upward import or a cycle.

The tree is copied under another root name (so the installed package does not shadow it), a
bad import is written into the copy, and ``lint-imports`` runs on the copy's contract.
"""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT = Path(sys.executable).with_name("lint-imports")
pytestmark = pytest.mark.skipif(not LINT.exists(), reason="import-linter is not installed")


def _copy(tmp_path: Path) -> Path:
    dst = tmp_path / "pronghornfix"
    shutil.copytree(ROOT / "src" / "pronghorn", dst, ignore=shutil.ignore_patterns("*.so", "__pycache__"))
    for f in dst.rglob("*.py"):
        f.write_text(re.sub(r"\bpronghorn\b", "pronghornfix", f.read_text()))
    toml = (ROOT / "pyproject.toml").read_text()
    config = toml[toml.index("[tool.importlinter]") :]
    (tmp_path / "pyproject.toml").write_text(re.sub(r"\bpronghorn\b", "pronghornfix", config))
    return dst


def _lint(tmp_path: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    return subprocess.run([str(LINT)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)


def test_the_tree_keeps_its_contracts(tmp_path):
    _copy(tmp_path)
    out = _lint(tmp_path)
    assert out.returncode == 0, out.stdout[-3000:]


@pytest.mark.parametrize(
    "module, line, broken",
    [
        ("robot/loop.py", "import pronghornfix.sim.io", "never imports the simulator"),
        ("robot/loop.py", "import mujoco", "never imports the simulator"),
        ("geometry.py", "import pronghornfix.planning.gait", "Layers"),
        ("planning/gait.py", "import pronghornfix.modes.walking", "Layers"),
    ],
)
def test_an_upward_import_breaks_the_lint(tmp_path, module, line, broken):
    dst = _copy(tmp_path)
    path = dst / module
    path.write_text(path.read_text() + f"\n{line}  # noqa\n")
    out = _lint(tmp_path)
    assert out.returncode != 0
    assert f"{broken}" in out.stdout and "BROKEN" in out.stdout


def test_a_cycle_breaks_the_lint(tmp_path):
    dst = _copy(tmp_path)
    path = dst / "scenarios" / "course.py"  # course is imported by orca: orca ↔ course
    path.write_text(path.read_text() + "\nimport pronghornfix.scenarios.orca  # noqa\n")
    out = _lint(tmp_path)
    assert out.returncode != 0 and "No import cycles" in out.stdout
