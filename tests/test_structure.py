"""The package's structure: no import cycles between its modules, no private names borrowed across them.

The imports are read from the source with ``ast``, not run. Every import
counts, those inside functions too (a cycle is a cycle, however late one
side imports the other), except those under ``if TYPE_CHECKING:``, which
never run. An import of a package is an edge to its ``__init__``.
"""
from __future__ import annotations

import ast
from pathlib import Path

import bbweights

PACKAGE = Path(bbweights.__file__).parent

# Module pairs (importer, module) across which private names may be borrowed: none, a helper shared
# across modules is public in its module. The test fails on any pair.
ALLOWED_PRIVATE_IMPORTS: set[tuple[str, str]] = set()


def _modules() -> dict[str, tuple[Path, bool]]:
    """Every module of the package by dotted name: ``(file, whether it is a package's __init__)``."""
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        out[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return out


def _imports(tree: ast.Module):
    """The import statements of a module that can run: all of them but those under ``if TYPE_CHECKING:``."""
    stack = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            stack.extend(node.orelse)
            continue
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        stack.extend(ast.iter_child_nodes(node))


def _target(node: ast.ImportFrom, module: str, is_package: bool) -> str:
    """The absolute name of the module a ``from ... import`` reads from."""
    if node.level == 0:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _graph():
    """``(edges, private)``: each module's imported modules, and every private name imported across modules."""
    modules = _modules()
    edges, private = {}, []
    for module, (path, is_package) in modules.items():
        out = set()
        for node in _imports(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                out.update(a.name for a in node.names)
                continue
            source = _target(node, module, is_package)
            for alias in node.names:
                submodule = f"{source}.{alias.name}"
                if submodule in modules:  # ``from . import cholmod``: the submodule itself
                    out.add(submodule)
                    continue
                out.add(source)
                if alias.name.startswith("_") and not alias.name.startswith("__") and source in modules:
                    private.append((module, source, alias.name))
        edges[module] = {m for m in out if m in modules and m != module}
    return edges, private


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    index, low, on_stack, stack, found = {}, {}, set(), [], []
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def test_the_graph_sees_the_package():
    edges, _ = _graph()
    assert {"bbweights.solvers.factorization", "bbweights.solvers.cholmod", "bbweights.runtime"} <= set(edges)
    assert "bbweights.solvers.cholmod" in edges["bbweights.solvers.factorization"]
    assert "bbweights.solvers.libraries" in edges["bbweights.solvers.cholmod"]


def test_cycles_are_found():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles():
    edges, _ = _graph()
    assert _cycles(edges) == []


def test_no_private_names_borrowed_across_modules():
    _, private = _graph()
    assert sorted((i, m, n) for i, m, n in private if (i, m) not in ALLOWED_PRIVATE_IMPORTS) == []
    assert sorted(ALLOWED_PRIVATE_IMPORTS - {(i, m) for i, m, _ in private}) == []  # an entry no longer needed goes


def test_runtime_depends_on_nothing_in_the_package():
    edges, _ = _graph()
    assert edges["bbweights.runtime"] == set()
