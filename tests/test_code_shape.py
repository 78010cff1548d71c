"""The code's shape: no function longer than 80 lines of code (its docstring apart), in the library,
the adapters, the benchmarks and the examples. (Complexity is ruff's C901, at most 12, in .ci/run.)"""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 80


def _code_lines(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """Lines from the ``def`` (decorators apart) to the function's end, less its docstring's."""
    lines = fn.end_lineno - fn.lineno + 1
    first = fn.body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
        lines -= first.end_lineno - first.lineno + 1
    return lines


def long_functions(text: str, name: str) -> list[str]:
    out = []
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and _code_lines(node) > MAX_LINES:
            out.append(f"{name}:{node.lineno} {node.name} ({_code_lines(node)} lines)")
    return out


def test_the_measure_counts_code_not_docstrings():
    body = "".join(f"    x{k} = {k}\n" for k in range(MAX_LINES - 1))
    doc = '    """A docstring\n' + "    of many lines\n" * 30 + '    """\n'
    assert long_functions(f"def f():\n{doc}{body}", "t") == []
    assert long_functions(f"def f():\n{doc}{body}    y = 1\n", "t") == [f"t:1 f ({MAX_LINES + 1} lines)"]


def test_no_function_is_longer_than_80_lines():
    found = []
    for folder in ("src", "adapters", "benchmarks", "examples"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            found += long_functions(path.read_text(), str(path.relative_to(ROOT)))
    assert not found, "functions over 80 lines of code: " + "; ".join(found)
