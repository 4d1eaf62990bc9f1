"""The size limits of issue 14: no Python module over 500 lines, no function over 80.

A module or function past them is hard to read as one piece; the limit makes the split happen
when the code grows, not later. Lines are physical lines, docstrings and comments included.
"""

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "pronghorn"
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 80


def modules() -> list[Path]:
    return sorted(SRC.rglob("*.py"))


def _name(path: Path) -> str:
    return str(path.relative_to(SRC)) if path.is_relative_to(SRC) else path.name


def long_functions(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            first = min([node.lineno] + [d.lineno for d in node.decorator_list])
            length = node.end_lineno - first + 1
            if length > MAX_FUNCTION_LINES:
                found.append(f"{_name(path)}:{node.lineno} {node.name} ({length} lines)")
    return found


def test_no_module_over_500_lines():
    too_long = []
    for path in modules():
        n = len(path.read_text().splitlines())
        if n > MAX_MODULE_LINES:
            too_long.append(f"{_name(path)} ({n} lines)")
    assert not too_long, "modules over 500 lines: " + ", ".join(too_long)


def test_no_function_over_80_lines():
    too_long = [f for path in modules() for f in long_functions(path)]
    assert not too_long, "functions over 80 lines: " + ", ".join(too_long)


def test_the_checker_sees_a_long_function(tmp_path):
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    path = tmp_path / "long.py"
    path.write_text(f"def f():\n{body}\n")
    assert long_functions(path) and "f (81 lines)" in long_functions(path)[0]
