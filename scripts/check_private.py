"""List the private names a module uses from another module: ``from x import _y`` and ``obj._name``.

Usage::

    python scripts/check_private.py [PATH ...]     # default: fbr_core app benchmarks scripts

A use is reported when

* an import takes a name with one leading underscore (``from x import _y``,
  ``import x._y``; relative imports included) from any other module;
* an attribute with one leading underscore is read or written on an object
  (``X._name``) where ``X`` is not ``self`` or ``cls``, not a name the same
  module binds to a class it defines (a class may use its own private
  members through its name) and not a name the enclosing function declares
  to be an instance of such a class (a parameter or variable annotated with
  it, or a name tested by ``isinstance(name, ThatClass)``).

Dunder names (``__name__``, ``__init__`` ...) are public, and so are the
few underscore names the standard library documents as its API
(:data:`DOCUMENTED`).  Overrides of a library's private members are class
attributes of a subclass, not uses: they all live in ``app/shims.py``,
which says which defect each works around.  The exit status is 1 when any
use is found, 0 otherwise.
"""

from __future__ import annotations

import ast
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
DEFAULT = ("fbr_core", "app", "benchmarks", "scripts")
EXTERNAL = ()
#: underscore names the standard library documents as public (``os._exit``: exit without clean-up, in a child)
DOCUMENTED = {"os._exit"}


def _private(name: str) -> bool:
    """True for ``_x`` and ``__x`` (name-mangled), False for dunders ``__x__`` and for public names."""
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _local_classes(tree: ast.Module) -> set[str]:
    """Names of the classes a module defines (at any depth)."""
    return {n.name for n in ast.walk(tree) if isinstance(n, ast.ClassDef)}


def _external_names(tree: ast.Module) -> set[str]:
    """Names the module binds to the dashboard's modules or to names imported from them."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] in EXTERNAL:
                    out.add(a.asname or a.name.split(".")[0])
        elif isinstance(node, ast.ImportFrom) and not node.level and (node.module or "").split(".")[0] in EXTERNAL:
            out.update(a.asname or a.name for a in node.names)
    return out


def _mentions(annotation: ast.expr | None, classes: set[str]) -> bool:
    """True when an annotation names one of ``classes`` (``C``, ``C | None``, ``"C"``, ``list[C]`` ...)."""
    if annotation is None:
        return False
    if isinstance(annotation, ast.Constant) and isinstance(annotation.value, str):
        try:
            annotation = ast.parse(annotation.value, mode="eval").body
        except SyntaxError:
            return False
    return any(isinstance(n, ast.Name) and n.id in classes for n in ast.walk(annotation))


def _typed_names(func: ast.FunctionDef | ast.AsyncFunctionDef, classes: set[str]) -> set[str]:
    """Names ``func`` declares to hold an instance of one of ``classes`` (annotations, ``isinstance`` tests)."""
    a = func.args
    out = {x.arg for x in (*a.posonlyargs, *a.args, *a.kwonlyargs, a.vararg, a.kwarg)
           if x is not None and _mentions(x.annotation, classes)}
    for node in ast.walk(func):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and _mentions(node.annotation, classes):
            out.add(node.target.id)
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "isinstance"
              and len(node.args) == 2 and isinstance(node.args[0], ast.Name)):
            kinds = node.args[1].elts if isinstance(node.args[1], ast.Tuple) else [node.args[1]]
            if all(isinstance(k, ast.Name) and k.id in classes for k in kinds):
                out.add(node.args[0].id)
    return out


def _nodes_with_scope(tree: ast.Module, classes: set[str]):
    """Every node of ``tree`` with the names its enclosing functions declare to be local-class instances."""
    todo = [(tree, frozenset())]
    while todo:
        node, typed = todo.pop()
        yield node, typed
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            typed = typed | _typed_names(node, classes)
        todo.extend((child, typed) for child in ast.iter_child_nodes(node))


def _root_name(node: ast.expr) -> str | None:
    """The name an attribute chain starts from (``a`` for ``a.b.c``), None when it starts elsewhere."""
    while isinstance(node, ast.Attribute):
        node = node.value
    return node.id if isinstance(node, ast.Name) else None


def check(path: pathlib.Path) -> tuple[list[str], list[str]]:
    """Private cross-module uses in one file: (uses, uses of the dashboard's modules), as ``path:line text``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    classes, external = _local_classes(tree), _external_names(tree)
    rel = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
    found, app = [], []
    for node, typed in _nodes_with_scope(tree, classes):
        hits, is_app = [], False
        if isinstance(node, ast.ImportFrom):
            is_app = not node.level and (node.module or "").split(".")[0] in EXTERNAL
            hits = [f"from {'.' * node.level}{node.module or ''} import {a.name}"
                    for a in node.names if _private(a.name)]
        elif isinstance(node, ast.Import):
            hits = [f"import {a.name}" for a in node.names if any(_private(p) for p in a.name.split("."))]
            is_app = any(a.name.split(".")[0] in EXTERNAL for a in node.names)
        elif isinstance(node, ast.Attribute) and _private(node.attr):
            owner = node.value
            if isinstance(owner, ast.Name) and (owner.id in ("self", "cls") or owner.id in classes
                                               or owner.id in typed):
                continue
            if f"{ast.unparse(owner)}.{node.attr}" in DOCUMENTED:
                continue
            hits = [f"{ast.unparse(owner)}.{node.attr}"]
            is_app = _root_name(owner) in external
        for h in hits:
            (app if is_app else found).append(f"{rel}:{node.lineno} {h}")
    found.sort(key=lambda h: int(h.split(":")[1].split()[0]))
    app.sort(key=lambda h: int(h.split(":")[1].split()[0]))
    return found, app


def main(argv: list[str]) -> int:
    """Print every private cross-module use under the given paths and their count; 1 if there is any."""
    paths = [pathlib.Path(p) for p in (argv or DEFAULT)]
    files = sorted(f for p in paths for f in ((ROOT / p).rglob("*.py") if (ROOT / p).is_dir() else [ROOT / p]))
    found, app = [], []
    for f in files:
        a, b = check(f)
        found += a
        app += b
    for line in found:
        print(line)
    if app:
        print(f"\nleft to the dashboard's engineers ({len(app)} uses of app.*):")
        for line in app:
            print("  " + line)
    print(f"\n{len(found)} private cross-module uses in {len(files)} files")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
