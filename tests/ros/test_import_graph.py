"""Issue 12, item 4: a tidy import graph in every package of the workspace, read from the sources.

* no two modules import each other, and no longer import cycle either (every import statement,
  at any depth of the file, relative ones resolved);
* an import inside a function says why on its line or the line above (a comment): the lazy
  imports that are really needed (matplotlib's backend, the plotting stack of a report command,
  the plant library for one subcommand) and nothing done only to dodge an import order;
* no module or class stored on ``self`` for later use (``self.LS = LS``,
  ``self.Float64MultiArray = Float64MultiArray``): the module's own top-level name serves.

The expected values come from the sources' syntax trees and from the imported objects themselves,
not from a list kept beside the code.
"""
from __future__ import annotations

import ast
import importlib
import inspect
import io
import tokenize
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: the Python packages of the four ROS packages (docs/architecture.md)
PYTHON_PACKAGES = {"amb_params": "amb_common", "amb_ros": "amb_common", "amb_control": "controller_node",
                   "controller_node": "controller_node", "amb_plant": "sim_node", "sim_node": "sim_node",
                   "amb_daq": "daq_node", "daq_node": "daq_node"}


def _modules() -> dict[str, tuple[Path, bool]]:
    """Dotted module name -> (file, is a package __init__)."""
    out = {}
    for top, ros_pkg in PYTHON_PACKAGES.items():
        base = ROOT / ros_pkg
        for path in sorted((base / top).rglob("*.py")):
            name = ".".join(path.relative_to(base).with_suffix("").parts)
            is_pkg = name.endswith(".__init__")
            out[name.removesuffix(".__init__")] = (path, is_pkg)
    return out


MODULES = _modules()


def _targets(module: str, is_pkg: bool, node) -> list[str]:
    """Modules of the workspace an import statement of ``module`` loads."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name in MODULES]
    if node.level:
        parts = module.split(".")[: None if is_pkg else -1]
        parts = parts[: len(parts) - (node.level - 1)]
        base = ".".join(parts + ([node.module] if node.module else []))
    else:
        base = node.module
    out = []
    for alias in node.names:
        sub = f"{base}.{alias.name}"
        out.append(sub if sub in MODULES else base)
    return [m for m in out if m in MODULES]


def _graph() -> dict[str, set[str]]:
    graph = {}
    for name, (path, is_pkg) in MODULES.items():
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                deps.update(_targets(name, is_pkg, node))
        deps.discard(name)
        graph[name] = deps
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, on_stack, stack, found = {}, {}, set(), [], []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        found.append(sorted(comp))
    return found


def test_the_cycle_finder_finds_a_cycle():
    """The finder itself on a made-up graph: a -> b -> c -> a and a pair d <-> e."""
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"e"}, "e": {"d"}, "f": {"a"}}
    assert sorted(_cycles(graph)) == [["a", "b", "c"], ["d", "e"]]


def test_every_package_module_is_in_the_graph():
    graph = _graph()
    for top in PYTHON_PACKAGES:
        assert top in graph
    # a few edges the sources must show (the graph sees relative and absolute imports)
    assert "amb_ros.lockstep" in graph["sim_node.sim"]
    assert "sim_node.network" in graph["sim_node.bringup"]
    assert "amb_daq.bagmeta" in graph["amb_daq.repair"] and "amb_daq.bagmeta" in graph["amb_daq.bag"]


def test_no_import_cycles_between_modules():
    cycles = _cycles(_graph())
    assert not cycles, f"modules importing each other (directly or round a cycle): {cycles}"


def _comment_lines(source: str) -> set[int]:
    return {tok.start[0] for tok in tokenize.generate_tokens(io.StringIO(source).readline)
            if tok.type == tokenize.COMMENT}


def _function_imports(tree):
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for node in ast.walk(fn):
                if isinstance(node, (ast.Import, ast.ImportFrom)):
                    yield fn, node


def test_imports_inside_functions_say_why():
    unexplained = []
    for name, (path, _) in MODULES.items():
        source = path.read_text()
        comments = _comment_lines(source)
        found = {node.lineno: fn.name for fn, node in _function_imports(ast.parse(source, str(path)))}
        for line, fn in sorted(found.items()):
            # a comment on the import's line, on another import of its group, or on the line above the group
            first, last = line, line
            while first - 1 in found:
                first -= 1
            while last + 1 in found:
                last += 1
            if not set(range(first - 1, last + 1)) & comments:
                unexplained.append(f"{path.relative_to(ROOT)}:{line} in {fn}()")
    assert not unexplained, "imports inside functions without a comment saying why: " + "; ".join(unexplained)


def _stored_on_self(tree):
    """(line, attribute, name) of every ``self.attr = name`` (tuples too)."""
    for node in ast.walk(tree):
        if not isinstance(node, ast.Assign):
            continue
        for target in node.targets:
            pairs = (zip(target.elts, node.value.elts) if isinstance(target, ast.Tuple)
                     and isinstance(node.value, ast.Tuple) else [(target, node.value)])
            for t, v in pairs:
                if (isinstance(t, ast.Attribute) and isinstance(t.value, ast.Name) and t.value.id == "self"
                        and isinstance(v, ast.Name)):
                    yield node.lineno, t.attr, v.id


def test_the_self_store_finder_sees_the_pattern():
    tree = ast.parse("import math\nclass A:\n    def __init__(self):\n        self.m, self.k = math, A\n")
    assert sorted(_stored_on_self(tree)) == [(4, "k", "A"), (4, "m", "math")]


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_module_or_class_stored_on_self(name):
    path, _ = MODULES[name]
    tree = ast.parse(path.read_text(), str(path))
    stores = list(_stored_on_self(tree))
    if not stores:
        return
    module = importlib.import_module(name)
    local_imports = {(a.asname or a.name).split(".")[0] for _fn, node in _function_imports(tree) for a in node.names}
    bad = []
    for line, attr, value in stores:
        obj = getattr(module, value, None)
        if value in local_imports or inspect.ismodule(obj) or inspect.isclass(obj):
            bad.append(f"line {line}: self.{attr} = {value}")
    assert not bad, f"{path.relative_to(ROOT)} stores modules or classes on self: {bad}"
