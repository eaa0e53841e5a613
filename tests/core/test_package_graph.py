"""The layers of fbr_core: the import graph between its packages has no cycle.

Each subpackage (``fbr_core.analysis``, ``fbr_core.control`` ...) is one
node, and so is each module directly in ``fbr_core`` (``fbr_core.system``,
``fbr_core.results``, ``fbr_core.cli`` ...).  Every import counts: at module
level or inside a function, absolute or relative.  A node's imports of
itself are not edges, and the top-level ``fbr_core/__init__.py`` (the public
face, which imports everything) is not a node: a name a module imports from
it counts as an import of the module that defines the name.
"""

import ast
import pathlib
from collections import deque

import fbr_core

PACKAGE = pathlib.Path(fbr_core.__file__).resolve().parent


def _modules(package: pathlib.Path, name: str) -> dict:
    """Dotted module name -> file, for every module and subpackage ``__init__`` under ``package``."""
    out = {}
    for path in sorted(package.rglob("*.py")):
        rel = path.relative_to(package).with_suffix("").parts
        parts = (name, *rel[:-1]) if rel[-1] == "__init__" else (name, *rel)
        out[".".join(parts)] = path
    return out


def _imported(mod: str, path: pathlib.Path) -> list:
    """Every dotted name the module imports (``from m import n`` gives ``m`` and ``m.n``), relative ones resolved."""
    is_init = path.name == "__init__.py"
    out = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                here = mod.split(".") if is_init else mod.split(".")[:-1]
                base = here[: len(here) - node.level + 1]
                prefix = ".".join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module or ""
            out += [prefix] + [f"{prefix}.{a.name}" for a in node.names]
    return out


def _resolve(name: str, known: set) -> str | None:
    """The module an import of ``name`` loads: the longest known prefix (a name from a package may be a module)."""
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or None


def _node(mod: str, root: str) -> str:
    """The package-graph node of a module: ``root.a`` for ``root.a`` and everything under it."""
    return ".".join(mod.split(".")[:2]) if mod != root else root


def _public_face(root: str, path: pathlib.Path, known: set) -> dict:
    """Name -> defining module for the names the top-level ``__init__`` imports (its re-exports)."""
    out = {}
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and not node.level and (node.module or "").startswith(root + "."):
            for a in node.names:
                out[a.asname or a.name] = _resolve(f"{node.module}.{a.name}", known)
    return out


def package_graph(package: pathlib.Path, root: str) -> tuple[dict, dict]:
    """The package graph of ``package`` (imported as ``root``) and the module imports behind each edge.

    Returns
    -------
    graph : dict
        node -> set of nodes it imports.
    why : dict
        (node, node) -> sorted list of ``"module -> module"`` imports that make the edge.
    """
    mods = _modules(package, root)
    known = set(mods)
    face = _public_face(root, mods[root], known) if root in mods else {}
    graph = {_node(m, root): set() for m in mods if m != root}
    why: dict = {}
    for mod, path in mods.items():
        if mod == root:
            continue
        for name in _imported(mod, path):
            if name != root and not name.startswith(root + "."):
                continue
            target = _resolve(name, known)
            if target == root:  # a name re-exported by the public face: the module that defines it
                target = face.get(name[len(root) + 1 :].split(".")[0]) if name != root else None
            if target is None or target == root:
                continue
            a, b = _node(mod, root), _node(target, root)
            if a != b:
                graph[a].add(b)
                why.setdefault((a, b), set()).add(f"{mod} -> {target}")
    return graph, {k: sorted(v) for k, v in why.items()}


def cycles(graph: dict) -> list:
    """One shortest cycle (a list of nodes, first repeated last) in each strongly connected component."""
    index, low, stack, on, comps, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(comp)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return [_shortest_cycle(graph, comp) for comp in sorted(comps, key=min)]


def _shortest_cycle(graph: dict, comp: set) -> list:
    """The shortest cycle through the first node of a strongly connected component, by breadth-first search."""
    start = min(comp)
    parent, todo = {start: None}, deque([start])
    while todo:
        v = todo.popleft()
        for w in sorted(graph[v] & comp):
            if w == start:
                path = [v]
                while parent[path[-1]] is not None:
                    path.append(parent[path[-1]])
                return [start, *reversed(path[:-1]), start]
            if w not in parent:
                parent[w] = v
                todo.append(w)
    raise AssertionError(f"{sorted(comp)} is not strongly connected")


def describe(cycle: list, why: dict) -> str:
    """A cycle with the module imports that make each of its edges."""
    lines = [" -> ".join(cycle)]
    for a, b in zip(cycle, cycle[1:]):
        lines.append(f"  {a} -> {b}: " + "; ".join(why.get((a, b), [])))
    return "\n".join(lines)


def test_the_packages_of_fbr_core_import_each_other_without_a_cycle():
    graph, why = package_graph(PACKAGE, "fbr_core")
    assert {"fbr_core.analysis", "fbr_core.control", "fbr_core.system"} <= set(graph)
    found = cycles(graph)
    assert found == [], "package import cycles:\n" + "\n".join(describe(c, why) for c in found)


def test_the_detector_finds_a_planted_cycle_through_a_function_level_relative_import(tmp_path):
    pkg = tmp_path / "pkg"
    for d in ("a", "b"):
        (pkg / d).mkdir(parents=True)
        (pkg / d / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("from pkg.a.x import f\nfrom pkg.b.y import g\n")
    (pkg / "a" / "x.py").write_text("def f():\n    from ..b.y import g\n    return g\n")
    (pkg / "b" / "y.py").write_text("from pkg.c import h\n\n\ndef g():\n    return h\n")
    (pkg / "c.py").write_text("from pkg import f  # the public face: the module that defines f\n\n\ndef h():\n"
                              "    return f\n")
    (pkg / "d.py").write_text("from . import c\nfrom .a import x\n")
    graph, why = package_graph(pkg, "pkg")
    assert graph == {"pkg.a": {"pkg.b"}, "pkg.b": {"pkg.c"}, "pkg.c": {"pkg.a"}, "pkg.d": {"pkg.a", "pkg.c"}}
    found = cycles(graph)
    assert found == [["pkg.a", "pkg.b", "pkg.c", "pkg.a"]]
    assert describe(found[0], why).splitlines() == [
        "pkg.a -> pkg.b -> pkg.c -> pkg.a",
        "  pkg.a -> pkg.b: pkg.a.x -> pkg.b.y",
        "  pkg.b -> pkg.c: pkg.b.y -> pkg.c",
        "  pkg.c -> pkg.a: pkg.c -> pkg.a.x",
    ]


def test_a_package_importing_its_own_modules_is_no_edge(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "a").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a" / "__init__.py").write_text("from pkg.a import x\nfrom . import y\n")
    (pkg / "a" / "x.py").write_text("from .y import z\n")
    (pkg / "a" / "y.py").write_text("import pkg.a.x\nz = 1\n")
    graph, _ = package_graph(pkg, "pkg")
    assert graph == {"pkg.a": set()} and cycles(graph) == []
