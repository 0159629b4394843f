"""Structure figures for issue 14: get_settings() call sites, imports inside functions, circles.

Counts, by reading the source with `ast` (nothing is imported):
- calls of `get_settings()` outside config.py (the one place that loads settings, plus the cli
  edge, which is reported separately),
- `import` / `from ... import` statements inside a function body, split into the project's own
  modules (`ites_agent.*` or relative) and third-party ones, and how many of them have no
  comment saying why they are deferred (on the line, or above the block of imports it is in).
And from the import graph (grimp, the library under import-linter; every import, those inside
functions too): import circles between modules, and between the sibling modules or packages of
each package (what the `acyclic` contract of `lint-imports` forbids).

Run: .venv/bin/python benchmarks/structure.py [--list] [--tree DIR] [PATH ...]
(`--tree DIR`: the figures of another checkout, e.g. an older commit's `git archive`.)
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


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


def scan(paths: list[Path], root: Path = ROOT) -> dict[str, Counter]:
    """Per file: get_settings() calls and in-function imports (project, other, unexplained)."""
    per_file: dict[str, Counter] = {}
    for path in paths:
        source = path.read_text()
        lines = source.splitlines()
        tree = ast.parse(source, str(path))
        rel = str(path.relative_to(root))
        c: Counter = Counter()
        if path.name != "config.py" or path.parent != root / "ites_agent":
            c["get_settings"] = sum(_is_get_settings(n) for n in ast.walk(tree))
        for imp in _in_function_imports(tree):
            c["project_imports" if _is_project(imp) else "other_imports"] += 1
            if not _explained(lines, imp):
                c["unexplained"] += 1
        per_file[rel] = c
    return per_file


def _strong_components(nodes: list[str], edges: dict[str, set[str]]) -> list[list[str]]:
    """The import circles: strongly connected components of more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(nodes) + 100))
    for v in nodes:
        if v not in index:
            visit(v)
    return found


def import_circles(tree: Path) -> tuple[list[list[str]], list[list[str]]]:
    """(circles between modules, circles between siblings of a package) of `tree`/ites_agent."""
    import grimp  # deferred: only for this figure (import-linter's graph library)

    sys.path.insert(0, str(tree))
    try:
        graph = grimp.build_graph("ites_agent", cache_dir=None)
    finally:
        sys.path.remove(str(tree))
    modules = sorted(graph.modules)
    edges = {m: graph.find_modules_directly_imported_by(m) & graph.modules for m in modules}
    between_siblings: list[list[str]] = []
    for package in modules:
        children = sorted(graph.find_children(package))
        if len(children) < 2:
            continue
        owner = {m: c for c in children for m in {c} | graph.find_descendants(c)}
        sibling_edges: dict[str, set[str]] = {c: set() for c in children}
        for module, child in owner.items():
            sibling_edges[child] |= {owner[t] for t in edges[module]
                                     if owner.get(t, child) != child}
        between_siblings += _strong_components(children, sibling_edges)
    return _strong_components(modules, edges), between_siblings


def main() -> None:
    """Print the totals (and with --list each file's figures)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="*", type=Path, help="files to scan (default: the package)")
    parser.add_argument("--list", action="store_true", help="print each file's figures")
    parser.add_argument("--tree", type=Path, default=ROOT, help="the checkout to measure")
    args = parser.parse_args()
    tree = args.tree.resolve()
    package = tree / "ites_agent"
    paths = [p.resolve() for p in args.paths] or sorted(package.rglob("*.py"))
    per_file = scan(paths, tree)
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
    if not args.paths:
        modules, siblings = import_circles(tree)
        print(f"import circles: {len(modules)} between modules, {len(siblings)} between the "
              "siblings of a package")
        for circle in modules + siblings:
            print("  circle: " + " <-> ".join(circle))


if __name__ == "__main__":
    main()
