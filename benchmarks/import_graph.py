"""The layout's figures: the import graph of gradnav/, testbed/ and benchmarks/, and sizes.

Prints the modules, the import edges (module level and inside functions), the import
circles (strongly connected modules) and the edges inside them (the arrows that run
back up), the layers (longest import chain over the circle-free graph, a leaf module
on layer 0), the largest modules, and the functions over 80 code lines (the docstring
apart). ``tests/test_layout.py`` holds the rules; this says how the tree measures::

    python benchmarks/import_graph.py [ROOT]

Read with ``ast`` from the source files, nothing imported, so that it measures any
checkout (``git archive REV gradnav testbed benchmarks | tar -x -C DIR``).
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

PACKAGES = ("gradnav", "testbed", "benchmarks")


def modules(root: Path) -> dict[str, tuple[Path, bool]]:
    """Dotted module name -> (file, is a package's ``__init__``)."""
    out = {}
    for pkg in PACKAGES:
        for f in sorted((root / pkg).rglob("*.py")):
            parts = list(f.relative_to(root).with_suffix("").parts)
            is_pkg = parts[-1] == "__init__"
            out[".".join(parts[:-1] if is_pkg else parts)] = (f, is_pkg)
    return out


def edges(mods: dict[str, tuple[Path, bool]]) -> tuple[set, set]:
    """Import edges (importer, imported) at module level, and only inside functions."""

    def resolve(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    top, inner = set(), set()
    for m, (f, is_pkg) in mods.items():
        tree = ast.parse(f.read_text())
        in_functions = {id(n) for fn in ast.walk(tree)
                        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef))
                        for n in ast.walk(fn)}
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    pkg = m.split(".") if is_pkg else m.split(".")[:-1]
                    pkg = pkg[:len(pkg) - node.level + 1]
                    base = ".".join(pkg + ([base] if base else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base
                           for a in node.names]
            else:
                continue
            for t in targets:
                r = resolve(t)
                if r and r != m:
                    (inner if id(node) in in_functions else top).add((m, r))
    return top, inner - top


def circles(names: list[str], run: set) -> tuple[list[list[str]], dict[str, int]]:
    """Strongly connected components (Tarjan) and each module's component."""
    graph = {m: sorted({b for a, b in run if a == m}) for m in names}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    comps: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            comps.append(comp)

    sys.setrecursionlimit(10_000)
    for v in names:
        if v not in index:
            strong(v)
    return comps, {v: i for i, comp in enumerate(comps) for v in comp}


def layers(comps: list[list[str]], comp_of: dict[str, int], run: set) -> dict[int, int]:
    """Each component's layer: 1 + the highest layer it imports (0 for a leaf)."""
    deps = {i: set() for i in range(len(comps))}
    for a, b in run:
        if comp_of[a] != comp_of[b]:
            deps[comp_of[a]].add(comp_of[b])
    out: dict[int, int] = {}
    for i in range(len(comps)):  # Tarjan emits a component after everything it imports
        out[i] = 1 + max((out[j] for j in deps[i]), default=-1)
    return out


def code_lines(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """A function's lines without its docstring."""
    n = fn.end_lineno - fn.lineno + 1
    first = fn.body[0] if fn.body else None
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and \
            isinstance(first.value.value, str):
        n -= first.end_lineno - first.lineno + 1
    return n


def main(root: Path) -> None:
    """Print the figures of the tree at ``root``."""
    mods = modules(root)
    top, inner = edges(mods)
    run = top | inner
    comps, comp_of = circles(list(mods), run)
    cyc = [sorted(c) for c in comps if len(c) > 1]
    back = [(a, b) for a, b in run if comp_of[a] == comp_of[b]]
    lay = layers(comps, comp_of, run)
    print(f"{len(mods)} modules, {len(run)} import edges ({len(inner)} only inside "
          f"functions), {len(cyc)} circles, {len(back)} edges inside circles (running back "
          f"up), {1 + max(lay.values())} layers")
    for c in cyc:
        print("  circle:", " <-> ".join(c))
    sizes = sorted(((len(f.read_text().splitlines()), m) for m, (f, _) in mods.items()),
                   reverse=True)
    print("largest modules (lines):", ", ".join(f"{m} {n}" for n, m in sizes[:6]))
    funcs = sorted(((code_lines(n), f"{m}.{n.name}") for m, (f, _) in mods.items()
                    for n in ast.walk(ast.parse(f.read_text()))
                    if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))), reverse=True)
    long = [f"{name} {n}" for n, name in funcs if n > 80]
    print(f"functions over 80 code lines: {len(long)}{': ' if long else ''}{', '.join(long)}")
    print("largest functions (code lines):", ", ".join(f"{name} {n}" for n, name in funcs[:6]))


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent.parent)
