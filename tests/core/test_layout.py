"""The code's shape: no import cycle, short functions, registries instead of hand-kept name and key lists."""

import ast
import pathlib

import pytest

import fbr_core
from fbr_core.control.base import CONTROLLERS
from fbr_core.experiment.keys import RestrictedSettings, keyed_cache
from fbr_core.experiment.settings import FIELDS, Settings
from fbr_core.model.base import MODELS
from fbr_core.spatial.base import SCHEMES

ROOT = pathlib.Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "fbr_core"
MAX_FUNCTION_LINES = 80


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        yield ".".join(parts), path


def _resolve(name: str, known: set) -> str | None:
    """The fbr_core module an import of ``name`` loads (a name imported from a package may be a submodule)."""
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or None


def _import_graph() -> dict:
    mods = dict(_modules())
    known = set(mods)
    graph = {m: set() for m in mods}
    for mod, path in mods.items():
        for node in ast.walk(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = mod.split(".")[: len(mod.split(".")) - node.level + (1 if path.name == "__init__.py" else 0)]
                    prefix = ".".join(base + ([node.module] if node.module else []))
                else:
                    prefix = node.module or ""
                targets = [f"{prefix}.{a.name}" for a in node.names] + [prefix]
            for t in targets:
                if t.startswith("fbr_core"):
                    r = _resolve(t, known)
                    if r and r != mod:
                        graph[mod].add(r)
    return graph


def _cycles(graph: dict) -> list:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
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

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle_inside_fbr_core_function_level_imports_included():
    # the package __init__ files are the public faces that import their parts: cycles through them are how
    # Python packages work; every edge between two modules of the code itself counts
    graph = {m: {t for t in ts if not PACKAGE.joinpath(*t.split(".")[1:], "__init__.py").exists()}
             for m, ts in _import_graph().items()}
    assert _cycles(graph) == []


def test_the_cycle_detector_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_function_in_fbr_core_or_app_is_longer_than_80_lines():
    long = []
    for root in ("fbr_core", "app"):
        for path in sorted((ROOT / root).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    n = node.end_lineno - node.lineno + 1
                    if n > MAX_FUNCTION_LINES:
                        long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({n} lines)")
    assert long == []


def _string_tuples():
    for root in ("fbr_core", "app"):
        for path in sorted((ROOT / root).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, (ast.Tuple, ast.List, ast.Set)) and node.elts and all(
                        isinstance(e, ast.Constant) and isinstance(e.value, str) for e in node.elts):
                    yield path.relative_to(ROOT), node.lineno, [e.value for e in node.elts]


def test_no_hand_kept_tuple_of_settings_keys_or_part_names():
    keys = set(FIELDS.keys())
    names = set(SCHEMES.names()) | set(CONTROLLERS.names()) | set(MODELS.names())
    found = [(str(p), line, vals) for p, line, vals in _string_tuples()
             if (len(vals) >= 3 and set(vals) <= keys) or (len(vals) >= 2 and set(vals) <= names)]
    assert found == []


def test_restricted_settings_refuse_an_undeclared_key():
    view = RestrictedSettings(Settings(), ["p", "alpha"])
    assert view.p == 4
    with pytest.raises(AttributeError, match="beta"):
        view.beta


def test_a_keyed_cache_recomputes_only_when_a_declared_key_changes():
    calls = []

    @keyed_cache(lambda s: ("p", "alpha"))
    def f(s):
        calls.append(1)
        return s.p + s.alpha

    assert f(Settings(p=3)) == 3 and f(Settings(p=3, lam=5.0)) == 3 and len(calls) == 1
    assert f(Settings(p=5)) == 5 and len(calls) == 2


def test_a_builder_reading_an_undeclared_key_fails_loudly_instead_of_a_stale_hit():
    @keyed_cache(lambda s: ("p",))
    def f(s):
        return s.p + s.alpha

    with pytest.raises(AttributeError, match="alpha"):
        f(Settings())


def test_no_public_name_of_fbr_core_shadows_a_module():
    for name in fbr_core.__all__:
        assert not (PACKAGE / f"{name}.py").exists() and not (PACKAGE / name).is_dir(), name
