"""Imports inside functions: each defers a heavy dependency and says which, none hides a cycle.

The layers and "no cycle" are the import-linter contracts in pyproject.toml (``make lint``),
which see imports inside functions too. This test holds the other half of the rule: a project
import inside a function carries a comment ``# defers <what>`` (on its line, or on a comment
line just above its block of imports) naming the heavy dependency it keeps out of the
callers that do not need it (Numba, SciPy, rclpy, matplotlib, mcap).

There are no exceptions: every undeclared one fails.
"""

import ast
from collections import Counter
from pathlib import Path

from helpers import PACKAGES

ROOT = Path(__file__).resolve().parents[1]



def function_level_imports() -> list[tuple[str, str, bool]]:
    """(file, imported module, declared) of every project import inside a function."""
    found = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            text = path.read_text(encoding="utf-8")
            lines = text.splitlines()
            seen: set[int] = set()
            for fn in ast.walk(ast.parse(text)):
                if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
                    continue
                for node in ast.walk(fn):
                    if node in seen or not isinstance(node, ast.Import | ast.ImportFrom):
                        continue
                    seen.add(node)
                    names = ([node.module] if isinstance(node, ast.ImportFrom) and node.level == 0
                             else [a.name for a in node.names] if isinstance(node, ast.Import)
                             else [])
                    for name in names:
                        if name and name.split(".")[0] in PACKAGES:
                            found.append((str(path.relative_to(ROOT)), name,
                                          declared(lines, node.lineno, node.end_lineno)))
    return found


def declared(lines: list[str], first: int, last: int) -> bool:
    """A ``# defers`` comment on the import's lines, or just above its block of imports."""
    if any("# defers" in ln for ln in lines[first - 1:last]):
        return True
    k = first - 2
    while k >= 0 and lines[k].lstrip().startswith(("from ", "import ", ")")) or (
            k >= 0 and lines[k].startswith(" " * 8) and lines[k].rstrip().endswith(",")):
        k -= 1
    return k >= 0 and lines[k].lstrip().startswith("# defers")


def test_each_import_inside_a_function_says_what_it_defers():
    found = function_level_imports()
    undeclared = Counter((path, name) for path, name, ok in found if not ok)
    assert not undeclared, ("an import inside a function that does not say what heavy "
                            f"dependency it defers (# defers ...), or hides a cycle: "
                            f"{dict(undeclared)}")
    assert found, "no import inside a function found: the scan is broken"
    print(f"{len(found)} project imports inside functions, each declared")
