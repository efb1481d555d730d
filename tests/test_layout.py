"""The import graph of gradnav, testbed and benchmarks follows the layout it claims.

Read statically from the source tree (every ``import`` statement, those under
``if TYPE_CHECKING:`` and inside functions included), so the check needs nothing
installed and sees what a reader sees:

* no import circles, between modules or between the areas below;
* each area imports only from the areas beneath it (:data:`MAY_IMPORT`);
* an import inside a function is either the command line's (a subcommand imports its
  work when it runs, so that building the parser for one command loads nothing of the
  others) or one of a heavy or optional third-party package (:data:`HEAVY`); either way
  a comment in the lines just above it says why ("start-up", "optional" or
  "circular").
"""

import ast
from collections import defaultdict
from pathlib import Path

from _support import ROOT

PACKAGES = ("gradnav", "testbed", "benchmarks")

#: Areas, bottom up, and which areas each may import. An area is a package, a
#: subpackage or a module; a module belongs to the longest area that prefixes it.
MAY_IMPORT = {
    "gradnav.exceptions": set(),
    "gradnav.registry": {"gradnav.exceptions"},
    "gradnav.attitude": set(),
    "gradnav.earth": {"gradnav.exceptions"},  # a wrong model name is user input
    "gradnav.solution": {"gradnav.attitude"},
    "gradnav.samples": set(),
    "gradnav.bus": {"gradnav.exceptions", "gradnav.registry", "gradnav.solution",
                    "gradnav.samples"},
    "gradnav.model": {"gradnav.exceptions", "gradnav.registry", "gradnav.attitude",
                      "gradnav.earth"},
    "gradnav.estimation": {"gradnav.exceptions", "gradnav.registry", "gradnav.attitude",
                           "gradnav.earth", "gradnav.samples", "gradnav.model"},
    "gradnav.record": {"gradnav.exceptions", "gradnav.estimation"},
    "gradnav.live": {"gradnav.exceptions", "gradnav.registry", "gradnav.attitude",
                     "gradnav.earth", "gradnav.solution", "gradnav.samples", "gradnav.bus",
                     "gradnav.model", "gradnav.estimation"},
    # signals: the command line installs the handler, a run polls it between samples
    "gradnav.interrupts": {"gradnav.exceptions"},
    "gradnav.cliutil": {"gradnav", "gradnav.exceptions", "gradnav.interrupts"},
    "gradnav.commands": {"gradnav", "gradnav.*"},
    "gradnav.cli": {"gradnav.cliutil"},
    "gradnav": set(),  # the package's __init__: conventions and __version__
    "testbed.plugin": {"gradnav.exceptions"},
    "testbed.socketcan_uml": set(),
    "testbed.bus": {"gradnav", "gradnav.*"},
    "testbed.world": {"gradnav", "gradnav.*", "testbed.plugin", "testbed.bus"},
    "testbed.hil": {"gradnav", "gradnav.*", "testbed.plugin", "testbed.world", "testbed.bus"},
    "testbed.campaign": {"gradnav", "gradnav.*", "testbed.world", "testbed.bus", "testbed.hil"},
    # a suite's runs are campaign-like Dask runs of the HIL loop, judged
    "testbed.verify": {"gradnav", "gradnav.*", "testbed.world", "testbed.bus", "testbed.hil",
                       "testbed.campaign"},
    "testbed.commands": {"gradnav", "gradnav.*", "testbed.*"},
    "testbed.cli": {"gradnav.cliutil"},
    "testbed": set(),
    "benchmarks": {"gradnav", "gradnav.*", "testbed", "testbed.*", "benchmarks"},
}

#: Third-party packages heavy to import (a few tenths of a second and more) or optional.
HEAVY = {"mujoco", "matplotlib", "distributed", "dask", "pandas", "pyarrow", "scipy", "boule",
         "cantools"}
REASONS = ("start-up", "optional", "circular")


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


MODULES = _modules()


def _area(module: str) -> str:
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        if ".".join(parts[:n]) in MAY_IMPORT:
            return ".".join(parts[:n])
    raise AssertionError(f"{module} is in no area of MAY_IMPORT")


def _targets(module: str, node: ast.Import | ast.ImportFrom) -> list[str]:
    """First-party modules an import statement names (the longest module prefix)."""
    if isinstance(node, ast.ImportFrom):
        if node.level:
            base = module.split(".")
            if MODULES[module].name != "__init__.py":
                base = base[:-1]
            base = base[:len(base) - node.level + 1]
            head = ".".join(base + ([node.module] if node.module else []))
        else:
            head = node.module or ""
        subs = [f"{head}.{a.name}" for a in node.names]
        names = subs + ([head] if not all(n in MODULES for n in subs) else [])
    else:
        names = [a.name for a in node.names]
    found = set()
    for name in names:
        while name and name not in MODULES:
            name = name.rpartition(".")[0]
        if name and name != module:
            found.add(name)
    return sorted(found)


def _imports():
    """(module, target, lineno, in_function, node) for every import of first-party code."""
    rows, local = [], []
    for module, path in MODULES.items():
        src = path.read_text()
        tree = ast.parse(src)
        in_fn = set()
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                in_fn.update(id(n) for n in ast.walk(fn)
                             if isinstance(n, (ast.Import, ast.ImportFrom)))
        lines = src.splitlines()
        for node in ast.walk(tree):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            for target in _targets(module, node):
                rows.append((module, target, node.lineno))
            if id(node) in in_fn:
                local.append((module, path, node, lines))
    return rows, local


ROWS, LOCAL = _imports()


def _graph() -> dict[str, set[str]]:
    graph = defaultdict(set)
    for module, target, _ in ROWS:
        if not (module.startswith(target + ".") and MODULES[target].name == "__init__.py"):
            graph[module].add(target)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one node (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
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
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(MODULES):
        if v not in index:
            visit(v)
    return out


def test_the_graph_is_read():
    # the checks below mean something only if the parser sees the known edges
    graph = _graph()
    assert "gradnav.bus.frames" in graph["gradnav.bus.receiver"]
    assert "testbed.hil.loop" in graph["testbed.campaign.runner"]
    assert len(MODULES) > 60 and sum(map(len, graph.values())) > 200


def test_no_import_circles_between_modules():
    assert _cycles(_graph()) == []


def test_no_import_circles_between_areas():
    areas = defaultdict(set)
    for module, targets in _graph().items():
        for t in targets:
            if _area(module) != _area(t):
                areas[_area(module)].add(_area(t))
    assert _cycles(areas) == []


def _allowed(area: str, target_area: str) -> bool:
    if target_area == area:
        return True
    for rule in MAY_IMPORT[area]:
        if rule == target_area or (rule.endswith(".*") and target_area.startswith(rule[:-1])):
            return True
    return False


def test_every_import_runs_down_the_layers():
    wrong = sorted(f"{m} ({MODULES[m].relative_to(ROOT)}:{line}) imports {t}"
                   for m, t, line in ROWS if not _allowed(_area(m), _area(t)))
    assert wrong == []


def _comment_above(lines: list[str], lineno: int) -> str:
    """The comment lines (and the import's own line) just above an import."""
    out, i = [lines[lineno - 1]], lineno - 2
    while i >= 0 and (lines[i].strip().startswith(("#", "import ", "from ")) or
                      lines[i].strip().startswith(")") or lines[i].strip().endswith(",")):
        out.append(lines[i])
        i -= 1
    return "\n".join(line for line in out if "#" in line)


def test_imports_inside_functions_say_why():
    wrong = []
    for module, path, node, lines in LOCAL:
        where = f"{path.relative_to(ROOT)}:{node.lineno}: {ast.unparse(node)}"
        cli = _area(module) in ("gradnav.commands", "testbed.commands", "benchmarks")
        top = (node.module if isinstance(node, ast.ImportFrom) else node.names[0].name) or ""
        if _targets(module, node) or (isinstance(node, ast.ImportFrom) and node.level):
            if not cli:
                wrong.append(f"{where}: a first-party import inside a function outside the "
                             "command line: import it at the top of the module")
                continue
        elif top.split(".")[0] not in HEAVY and not cli:
            wrong.append(f"{where}: {top} is light: import it at the top of the module")
            continue
        if not any(r in _comment_above(lines, node.lineno) for r in REASONS):
            wrong.append(f"{where}: no comment just above says why ({' / '.join(REASONS)})")
    assert wrong == []
