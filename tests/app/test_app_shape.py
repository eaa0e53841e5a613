"""The dashboard's code shape: small modules and classes, no hidden arguments, public names across modules."""

import ast
import pathlib
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
APP = ROOT / "app"
MAX_LINES = 500
MAX_METHODS = 25


def _app_files():
    return sorted(APP.rglob("*.py"))


def test_no_file_of_the_app_is_over_500_lines():
    long = {str(p.relative_to(ROOT)): n for p in _app_files() if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert long == {}


def test_no_class_of_the_app_has_more_than_25_methods():
    big = []
    for path in _app_files():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                n = sum(isinstance(b, (ast.FunctionDef, ast.AsyncFunctionDef)) for b in node.body)
                if n > MAX_METHODS:
                    big.append(f"{path.relative_to(ROOT)}:{node.name} ({n} methods)")
    assert big == []


def _module_level_assignments(tree):
    for node in tree.body:
        if isinstance(node, ast.Assign):
            yield node.targets, node.value
        elif isinstance(node, ast.AnnAssign) and node.value is not None:
            yield [node.target], node.value


def _empty_container(value) -> bool:
    """An empty list, set or dict made at module level (``[]``, ``{}``, ``list()``, ``set()``, ``dict()``)."""
    if isinstance(value, (ast.List, ast.Set)):
        return not value.elts
    if isinstance(value, ast.Dict):
        return not value.keys
    return (isinstance(value, ast.Call) and isinstance(value.func, ast.Name) and value.func.id in ("list", "set", "dict")
            and not value.args and not value.keywords)


def test_no_thread_local_and_no_list_used_as_a_flag_in_the_app():
    found = []
    for path in _app_files():
        text = path.read_text()
        if "threading.local" in text or "contextvars" in text:
            found.append(f"{path.relative_to(ROOT)}: thread-local")
        for targets, value in _module_level_assignments(ast.parse(text)):
            if _empty_container(value):
                found.append(f"{path.relative_to(ROOT)}: {ast.unparse(targets[0])} = {ast.unparse(value)}")
    assert found == []


def test_the_detector_of_empty_module_level_lists_finds_one():
    tree = ast.parse("_flag: list = []\n_seen = set()\nX = (1, 2)\nY = {'a': 1}\n")
    empty = [ast.unparse(t[0]) for t, v in _module_level_assignments(tree) if _empty_container(v)]
    assert empty == ["_flag", "_seen"]


def test_the_environment_is_read_in_app_main_only():
    readers = [str(p.relative_to(ROOT)) for p in _app_files()
               if re.search(r"os\.environ|os\.getenv|environ\.get", p.read_text())]
    assert readers == ["app/main.py"]


def test_no_private_name_is_used_across_modules_in_fbr_core_app_and_benchmarks():
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "check_private.py"), "fbr_core", "app",
                          "benchmarks", "scripts"], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stdout
    assert out.stdout.strip().endswith("0 private cross-module uses in " + out.stdout.split(" in ")[-1].strip())


def test_the_private_use_checker_finds_a_planted_use(tmp_path):
    planted = tmp_path / "planted.py"
    planted.write_text("from fbr_core.system import DiscreteSystem\n\ndef f(s):\n    return s._hidden\n")
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "check_private.py"), str(planted)],
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 1 and "s._hidden" in out.stdout


def test_the_code_names_no_issue_document_or_numbered_rule():
    pattern = re.compile("|".join((r"issue \d+", "SPEC" + " §", r"rule \d+")), re.IGNORECASE)
    hits = []
    for root in ("fbr_core", "app", "benchmarks", "tests"):
        for path in sorted((ROOT / root).rglob("*.py")):
            for i, line in enumerate(path.read_text().splitlines(), 1):
                if pattern.search(line):
                    hits.append(f"{path.relative_to(ROOT)}:{i}")
    assert hits == []
