"""The shape of the package: the import graph between modules runs down the pipeline only,
with no cycles (imports inside functions included), and no module or function is too large.

Layers, from the bottom: ``errors``; ``io``, ``expr``, ``reftable``, ``cache``, ``text``
and ``limits``; ``models``; the settings (``params``); ``control`` (the controller
families, and the experiment that names them: ``control.scenario``,
``control.scenario_file``); ``sim``; ``analysis`` and ``tuning``; ``experiments``;
``reports``; ``cli``. A module may import its own layer (with no cycle) and any layer
below it. Run as a script for the counts::

    python tests/test_architecture.py
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "armsmc"

#: Layer of each top-level module or sub-package (higher imports lower).
LAYERS = {
    "__init__": 0,
    "errors": 0,
    "io": 1,
    "expr": 1,
    "reftable": 1,
    "cache": 1,
    "text": 1,
    "models": 2,
    "params": 3,
    "scenario_file": 3,
    "limits": 1,
    "control": 4,
    "sim": 5,
    "analysis": 6,
    "tuning": 6,
    "experiments": 7,
    "reports": 8,
    "cli": 9,
}
#: Largest module (lines) and function (lines, decorators and docstring included).
MAX_MODULE_LINES = 800
MAX_FUNCTION_LINES = 100


def modules() -> dict[str, Path]:
    """Dotted name (``armsmc.sim.codegen``) → file of every module of the package."""
    out = {}
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _resolve(name: str, level: int, current: str, is_pkg: bool) -> str:
    if level == 0:
        return name
    base = current.split(".")
    base = base if is_pkg else base[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join([*base, name] if name else base)


def imports(mods: dict[str, Path]) -> dict[str, set[str]]:
    """Module → the package modules it imports (anywhere in the file, functions included)."""
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        is_pkg = path.name == "__init__.py"
        for node in ast.walk(tree):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(node.module or "", node.level, mod, is_pkg)
                # `from pkg import sub` imports the module sub; `from mod import name`, mod
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base
                           for a in node.names]  # fmt: skip
            for t in targets:
                while t and t not in mods:  # `from .x import name`: the module x
                    t = t.rpartition(".")[0]
                if t and t != mod and t.startswith("armsmc"):
                    graph[mod].add(t)
    return graph


def layer(mod: str) -> int:
    parts = mod.split(".")
    return LAYERS[parts[1]] if len(parts) > 1 else 0


def upward_edges(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    return sorted((a, b) for a, bs in graph.items() for b in bs if layer(b) > layer(a))


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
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

    sys.setrecursionlimit(max(10000, sys.getrecursionlimit()))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def long_functions(mods: dict[str, Path]) -> list[tuple[str, str, int]]:
    out = []
    for mod, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                start = min([node.lineno, *(d.lineno for d in node.decorator_list)])
                size = node.end_lineno - start + 1
                if size > MAX_FUNCTION_LINES:
                    out.append((mod, node.name, size))
    return sorted(out)


def long_modules(mods: dict[str, Path]) -> list[tuple[str, int]]:
    sizes = ((m, len(p.read_text(encoding="utf-8").splitlines())) for m, p in mods.items())
    return sorted((m, n) for m, n in sizes if n > MAX_MODULE_LINES)


def test_every_module_has_a_layer():
    assert [m for m in modules() if m.count(".") and m.split(".")[1] not in LAYERS] == []


#: Until the layering is complete (issue "One concept, one place"), the graph and size checks
#: report what is left instead of failing; the counts are in the closing note.
_PENDING = pytest.mark.xfail(reason="layering in progress", strict=False)


@_PENDING
@pytest.mark.parametrize(
    "check,what",
    [(upward_edges, "imports up the pipeline"), (cycles, "import cycles")],
)
def test_import_graph(check, what):
    found = check(imports(modules()))
    assert found == [], f"{len(found)} {what}: {found}"


@_PENDING
def test_sizes():
    mods = modules()
    assert long_modules(mods) == []
    assert long_functions(mods) == []


if __name__ == "__main__":  # pragma: no cover
    m = modules()
    g = imports(m)
    edges = sum(len(v) for v in g.values())
    print(f"{len(m)} modules, {edges} import edges")
    for name, fn in (("upward edges", upward_edges), ("cycles", cycles)):
        found = fn(g)
        print(f"{name}: {len(found)}")
        for f in found:
            print("  ", f)
    print(f"modules over {MAX_MODULE_LINES} lines: {long_modules(m)}")
    lf = long_functions(m)
    print(f"functions over {MAX_FUNCTION_LINES} lines: {len(lf)}")
    for f in lf:
        print("  ", f)
