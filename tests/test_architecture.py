"""The shape of mjswarm/: small modules, short functions (read from the source with ``ast``)."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80


def sources() -> list[Path]:
    """Every module of the mjswarm package."""
    return sorted((REPO / "mjswarm").rglob("*.py"))


def long_functions(path: Path, limit: int) -> list[str]:
    """``path:name (lines)`` of every function or method in ``path`` over ``limit`` lines."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            lines = node.end_lineno - node.lineno + 1
            if lines > limit:
                out.append(f"{path.relative_to(REPO)}:{node.name} ({lines})")
    return out


def test_the_finder_sees_a_long_function(tmp_path: Path) -> None:
    probe = REPO / "mjswarm" / "curves" / "bernstein.py"
    assert long_functions(probe, 3), "a limit of 3 lines must flag some function"
    assert not long_functions(probe, 10_000)


def test_no_module_is_over_600_lines() -> None:
    big = [f"{p.relative_to(REPO)} ({n})" for p in sources()
           if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES]  # fmt: skip
    assert not big, f"modules over {MAX_MODULE_LINES} lines: {big}"


def test_no_function_is_over_80_lines() -> None:
    long = [f for p in sources() for f in long_functions(p, MAX_FUNCTION_LINES)]
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines: {long}"
