"""No robot's names in the code (issue 16): every robot-specific name lives in its description file.

The names are the shipped descriptions' own (robot names, URDF joint, link and frame names, foot
and prong names), searched for in the string literals of ``src/pronghorn`` (docstrings aside)
outside ``model/robots/``; pronghorn's own frame name ``base`` is not a robot's.
"""

import ast
import re
from pathlib import Path

import pinocchio as pin
import yaml

from pronghorn.model.description import load_robot
from pronghorn.model.robot_file import shipped_robots

SRC = Path(__file__).parents[1] / "src" / "pronghorn"
OURS = {"base", "root", "imu"}  # pronghorn's own names (the base frame, the free joint, the IMU site)


def _robot_names() -> set[str]:
    names = set()
    for name, path in shipped_robots().items():
        robot = load_robot(name)
        doc = yaml.safe_load(path.read_text())
        model = pin.buildModelFromUrdf(robot.urdf_path)
        names |= {name, *robot.joint_names, *(c.name for c in robot.contact_points)}
        names |= {f.name for f in model.frames if f.name != "universe"}
        names |= {doc["base_frame"], doc["imu_frame"]}
    # a plain lowercase word ("handle", "trunk") is English before it is a frame name
    names = {n for n in names if "_" in n or not n.isalpha() or not n.islower()}
    names |= set(shipped_robots()) | {"anymal", "ANYmal"}
    return {n for n in names if n not in OURS and len(n) >= 2}


def _literals(tree: ast.AST):
    """String literals, less the docstrings."""
    docstrings = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                docstrings.add(id(body[0].value))
    for node in ast.walk(tree):
        # an f-string's constant parts (the "_KFE" of f"{leg}_KFE") are constants too
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
            yield node


def test_no_robot_names_in_the_code():
    names = _robot_names()
    # whole words, or a joint-name part such as f"{leg}_KFE" / f"LF_{j}" (a suffix or prefix at "_")
    parts = {p for n in names for p in n.split("_") if len(p) >= 2 and p.isupper()}
    word = re.compile(r"[A-Za-z0-9_]+")
    found = []
    for path in sorted(SRC.rglob("*.py")):
        if "model/robots" in str(path):
            continue
        for node in _literals(ast.parse(path.read_text())):
            for token in word.findall(node.value):
                pieces = {p for p in token.split("_") if p}
                if token in names or (token.startswith("_") or token.endswith("_")) and pieces & parts:
                    found.append(f"{path.relative_to(SRC)}:{node.lineno}: {node.value!r}")
    assert not found, "robot names in the code:\n" + "\n".join(found)


def test_the_check_finds_a_name():
    """The search itself: a literal with a joint name, and an f-string's joint suffix, are found."""
    names = _robot_names()
    assert "LF_KFE" in names and "FL_calf_joint" in names and "anymal_c" in names
    tree = ast.parse('"""a docstring: LF_KFE"""\nx = "LF_KFE"\ny = f"{leg}_KFE"\n')
    values = [n.value for n in _literals(tree)]
    assert "LF_KFE" in values and "_KFE" in values and len(values) == 2
