"""Structure figures for issue 14: get_settings() call sites and imports inside functions.

Counts, by reading the source with `ast` (nothing is imported):
- calls of `get_settings()` outside config.py (the one place that loads settings, plus the cli
  edge, which is reported separately),
- `import` / `from ... import` statements inside a function body, split into the project's own
  modules (`ites_agent.*` or relative) and third-party ones, and how many of them have no
  comment saying why they are deferred (on the line, or above the block of imports it is in).

Run: .venv/bin/python benchmarks/structure.py [--list] [PATH ...]
"""

from __future__ import annotations

import argparse
import ast
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "ites_agent"


def _is_get_settings(node: ast.AST) -> bool:
    if not isinstance(node, ast.Call):
        return False
    f = node.func
    return (isinstance(f, ast.Name) and f.id == "get_settings") or (
        isinstance(f, ast.Attribute) and f.attr == "get_settings"
    )


def _is_project(node: ast.Import | ast.ImportFrom) -> bool:
    if isinstance(node, ast.ImportFrom):
        return node.level > 0 or (node.module or "").split(".")[0] == "ites_agent"
    return any(a.name.split(".")[0] == "ites_agent" for a in node.names)


def _in_function_imports(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    found: list[ast.Import | ast.ImportFrom] = []
    functions = ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda

    def visit(node: ast.AST, inside: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if inside and isinstance(child, ast.Import | ast.ImportFrom):
                found.append(child)
            visit(child, inside or isinstance(child, functions))

    visit(tree, False)
    return found


def _explained(lines: list[str], imp: ast.Import | ast.ImportFrom) -> bool:
    """A comment on the import's lines, or right above the block of imports it belongs to."""
    end = imp.end_lineno or imp.lineno
    if any("#" in lines[i - 1] for i in range(imp.lineno, end + 1)):
        return True
    i = imp.lineno - 1
    while i >= 1:
        text = lines[i - 1].strip()
        if text.startswith("#") or (text.startswith(("from ", "import ")) and "#" in text):
            return True  # a comment line above the block, or on an import of the same block
        if not text.startswith(("from ", "import ", ")")) and not text.endswith(","):
            return False
        i -= 1
    return False


def scan(paths: list[Path]) -> dict[str, Counter]:
    """Per file: get_settings() calls and in-function imports (project, other, unexplained)."""
    per_file: dict[str, Counter] = {}
    for path in paths:
        source = path.read_text()
        lines = source.splitlines()
        tree = ast.parse(source, str(path))
        rel = str(path.relative_to(ROOT))
        c: Counter = Counter()
        if path.name != "config.py" or path.parent != PACKAGE:
            c["get_settings"] = sum(_is_get_settings(n) for n in ast.walk(tree))
        for imp in _in_function_imports(tree):
            c["project_imports" if _is_project(imp) else "other_imports"] += 1
            if not _explained(lines, imp):
                c["unexplained"] += 1
        per_file[rel] = c
    return per_file


def main() -> None:
    """Print the totals (and with --list each file's figures)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="*", type=Path, help="files to scan (default: the package)")
    parser.add_argument("--list", action="store_true", help="print each file's figures")
    args = parser.parse_args()
    paths = [p.resolve() for p in args.paths] or sorted(PACKAGE.rglob("*.py"))
    per_file = scan(paths)
    total: Counter = Counter()
    for rel, c in per_file.items():
        total.update(c)
        if args.list and any(c.values()):
            print(f"{rel}: get_settings={c['get_settings']} project_imports={c['project_imports']} "
                  f"other_imports={c['other_imports']} unexplained={c['unexplained']}")
    files_gs = sum(1 for c in per_file.values() if c["get_settings"])
    cli_gs = sum(c["get_settings"] for rel, c in per_file.items()
                 if rel.endswith("ites_agent/cli.py"))
    print(f"get_settings() calls: {total['get_settings']} in {files_gs} files "
          f"({cli_gs} in cli.py, the edge)")
    print(f"imports inside functions: project {total['project_imports']}, "
          f"third-party {total['other_imports']}; without a comment saying why "
          f"{total['unexplained']}")


if __name__ == "__main__":
    main()
