"""The package's import rules: imports run one way (no cycle between
dualarm_drake's modules), every import sits at a module's top (none inside
a function or class body), and every module imports alone in a fresh
interpreter.

Exceptions to "at the top": dualarm_drake/cli.py, which imports its
subcommands lazily for a fast start, and the optional dependencies
(OPTIONAL: dask, distributed), which a module imports only when asked to
use them. Imports under ``if TYPE_CHECKING:`` never run and so neither
count as nested nor make a cycle.
"""

from __future__ import annotations

import ast
import concurrent.futures
import os
import subprocess
import sys
from pathlib import Path

PACKAGE = "dualarm_drake"
PACKAGE_DIR = Path(__file__).resolve().parents[1] / PACKAGE
#: Files (relative to the repository) that may import inside functions.
LAZY_FILES = {f"{PACKAGE}/cli.py"}
#: Top-level names of optional dependencies, imported where they are used.
OPTIONAL = {"dask", "distributed"}
#: Modules that do something when imported (run the command line) and so
#: are not imported by test_each_module_imports_alone.
NOT_IMPORTABLE = {f"{PACKAGE}.__main__"}
IMPORT_TIMEOUT = 120  # s, one module


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE_DIR.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict:
    """{module name: path} of every .py file of the package."""
    return {_module_name(p): p for p in sorted(PACKAGE_DIR.rglob("*.py"))
            if "__pycache__" not in p.parts}


def _relative(path: Path) -> str:
    return path.relative_to(PACKAGE_DIR.parent).as_posix()


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.Module):
    """(import node, nested) for every import statement of a module that
    can run (those under ``if TYPE_CHECKING:`` are left out); nested: it
    sits inside a function or class body."""
    found = []

    def visit(node, nested):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child.test):
                for sub in child.orelse:  # the else branch runs
                    visit_stmt(sub, nested)
                continue
            visit_stmt(child, nested)

    def visit_stmt(child, nested):
        if isinstance(child, (ast.Import, ast.ImportFrom)):
            found.append((child, nested))
        inner = nested or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef,
                                             ast.ClassDef, ast.Lambda))
        visit(child, inner)

    visit(tree, False)
    return found


def _targets(node, module: str, is_package: bool, modules) -> set:
    """The package's modules an import statement of `module` loads."""
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
        # `import a.b.c` loads a.b.c (its packages' __init__ are empty or trivial)
        return {n for n in names if n in modules}
    if node.level:  # a relative import
        base = module.split(".") if is_package else module.split(".")[:-1]
        base = base[:len(base) - (node.level - 1)]
        source = ".".join(base + ([node.module] if node.module else []))
    else:
        source = node.module or ""
    out = set()
    for alias in node.names:
        sub = f"{source}.{alias.name}"
        if sub in modules:  # `from pkg import submodule`
            out.add(sub)
        elif source in modules:
            out.add(source)
    return out


def _parse(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


def _graph() -> dict:
    """{module: {modules it imports when it is imported}} within the package."""
    modules = _modules()
    graph = {}
    for name, path in modules.items():
        edges = set()
        for node, nested in _imports(_parse(path)):
            if not nested:
                edges |= _targets(node, name, path.name == "__init__.py", modules)
        edges.discard(name)
        graph[name] = edges
    return graph


def _cycles(graph: dict) -> list:
    """One cycle (a list of modules, the first repeated at the end) per
    strongly connected component of more than one module (Tarjan)."""
    index, low, on_stack, stack, components = {}, {}, set(), [], []
    counter = [0]

    def strongconnect(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strongconnect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.add(w)
                if w == v:
                    break
            if len(component) > 1:
                components.append(component)

    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 10 * len(graph) + 100))
    try:
        for v in sorted(graph):
            if v not in index:
                strongconnect(v)
    finally:
        sys.setrecursionlimit(limit)

    cycles = []
    for component in components:
        start = min(component)
        # A shortest path from start back to start inside the component (BFS).
        parent, frontier, found = {start: None}, [start], None
        while frontier and found is None:
            nxt = []
            for v in frontier:
                for w in sorted(graph[v] & component):
                    if w == start:
                        found = v
                        break
                    if w not in parent:
                        parent[w] = v
                        nxt.append(w)
                if found is not None:
                    break
            frontier = nxt
        path, v = [], found
        while v is not None:
            path.append(v)
            v = parent[v]
        cycles.append(path[::-1] + [start])
    return cycles


def test_no_import_cycle():
    """The module-level imports between the package's modules form no cycle."""
    cycles = _cycles(_graph())
    assert not cycles, "import cycles (module-level imports):\n" + "\n".join(
        "  " + " -> ".join(c) for c in cycles)


def test_no_nested_imports():
    """No import inside a function or class body, except in cli.py and of
    the optional dependencies."""
    offenders = []
    for name, path in _modules().items():
        rel = _relative(path)
        if rel in LAZY_FILES:
            continue
        for node, nested in _imports(_parse(path)):
            if not nested:
                continue
            if isinstance(node, ast.Import):
                roots = {a.name.split(".")[0] for a in node.names}
            else:
                roots = {(node.module or "").split(".")[0]} if not node.level else {PACKAGE}
            if roots <= OPTIONAL:
                continue
            offenders.append(f"{rel}:{node.lineno}: {ast.unparse(node)}")
    assert not offenders, "imports inside a function or class body:\n" + "\n".join(
        "  " + o for o in offenders)


def _import_alone(module: str):
    """(module, None) when `python -c "import module"` succeeds in a fresh
    interpreter, else (module, its exit status and stderr's tail)."""
    env = dict(os.environ, MPLBACKEND="Agg")
    try:
        p = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True,
                           text=True, timeout=IMPORT_TIMEOUT, env=env,
                           cwd=PACKAGE_DIR.parent)
    except subprocess.TimeoutExpired:
        return module, f"timed out after {IMPORT_TIMEOUT} s"
    if p.returncode != 0:
        tail = "\n".join(p.stderr.strip().splitlines()[-6:])
        return module, f"exit {p.returncode}:\n{tail}"
    return module, None


def test_each_module_imports_alone():
    """Every module imports alone, each in a fresh interpreter (so that no
    module works only because another was imported first)."""
    modules = [m for m in _modules() if m not in NOT_IMPORTABLE]
    workers = max(1, min(4, os.cpu_count() or 1))
    with concurrent.futures.ThreadPoolExecutor(workers) as pool:
        results = list(pool.map(_import_alone, modules))
    failed = [f"{m}: {err}" for m, err in results if err]
    assert not failed, "modules that do not import alone:\n" + "\n\n".join(failed)
