"""The documentation site: every tutorial notebook executes and its asserts hold; the site builds with no warning.

The notebooks are stored without outputs. A module fixture copies ``docs/`` to a temporary folder, executes
each notebook there once (two kernels at a time), and the site is built from those executed copies with
Sphinx's notebook execution off, so nothing runs twice. The build is offline (no intersphinx), and its
warnings are errors (``-W --keep-going``). The reference pages are generated from the code at build time;
the tests check that they hold every command and every settings key.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

from fbr_core import FIELDS, MODELS
from fbr_core.model.files import is_file_reference

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
NOTEBOOKS = sorted((DOCS / "tutorials").glob("*.ipynb"))
#: seconds a notebook may take on a loaded 2-core machine; the whole module stays within five minutes
NOTEBOOK_TIMEOUT = 240

pytestmark = pytest.mark.slow


def _execute(path: Path) -> tuple[str, float, str | None]:
    """Execute the notebook at ``path`` in place, in its own folder; (name, seconds, error or None)."""
    nb = nbformat.read(path, as_version=4)
    start = time.perf_counter()
    error = None
    try:
        NotebookClient(nb, timeout=NOTEBOOK_TIMEOUT, kernel_name="python3",
                       resources={"metadata": {"path": str(path.parent)}}).execute()
    except CellExecutionError as exc:
        error = str(exc)
    nbformat.write(nb, path)
    return path.stem, time.perf_counter() - start, error


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The docs copied, their notebooks executed (name -> (seconds, error)), and the built site's folder."""
    work = tmp_path_factory.mktemp("docs")
    src = work / "src"
    shutil.copytree(DOCS, src, ignore=shutil.ignore_patterns("_build", "jupyter_execute", ".ipynb_checkpoints"))
    shutil.copytree(ROOT / "assets", work / "assets")  # the pages show the repository's screenshots, ../../assets
    with ThreadPoolExecutor(2) as pool:
        runs = list(pool.map(_execute, sorted((src / "tutorials").glob("*.ipynb"))))
    executed = {name: (seconds, error) for name, seconds, error in runs}
    for name, (seconds, _) in executed.items():
        print(f"notebook {name}: {seconds:.1f} s")
    out = work / "html"
    start = time.perf_counter()
    build = subprocess.run([sys.executable, "-m", "sphinx", "-b", "html", "-W", "--keep-going", "-q",
                            "-D", "nb_execution_mode=off", str(src), str(out)],
                           capture_output=True, text=True, cwd=work)
    print(f"sphinx build: {time.perf_counter() - start:.1f} s")
    return {"executed": executed, "build": build, "out": out}


def test_there_are_at_least_six_tutorials_stored_without_outputs():
    assert len(NOTEBOOKS) >= 6
    for path in NOTEBOOKS:
        nb = nbformat.read(path, as_version=4)
        nbformat.validate(nb)
        code = [c for c in nb.cells if c.cell_type == "code"]
        assert all(not c.outputs and c.execution_count is None for c in code), f"{path.name} has stored outputs"
        asserts = sum(len(re.findall(r"^\s*assert ", c.source, flags=re.M)) for c in code)
        assert asserts >= 4, f"{path.name} checks only {asserts} numbers"
        assert nb.cells[0].cell_type == "markdown" and nb.cells[0].source.startswith("# ")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_the_notebook_executes_and_its_asserts_hold(site, path):
    seconds, error = site["executed"][path.stem]
    assert error is None, error
    assert seconds < NOTEBOOK_TIMEOUT


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_the_notebook_page_shows_its_figures_and_numbers(site, path):
    page = (site["out"] / "tutorials" / f"{path.stem}.html").read_text()
    assert "<img" in page, f"{path.stem}: no figure rendered"
    assert "cell_output" in page


def test_the_site_builds_without_a_warning(site):
    build = site["build"]
    assert build.returncode == 0, build.stderr[-4000:]
    warnings = [line for line in build.stderr.splitlines() if "WARNING" in line or "ERROR" in line]
    assert not warnings, "\n".join(warnings)


def test_the_site_loads_nothing_from_outside(site):
    loaded = re.compile(r"<(?:script|img|iframe)[^>]*\ssrc=\"(?:https?:)?//|<link[^>]*rel=\"(?:stylesheet|preload)\""
                        r"[^>]*href=\"(?:https?:)?//")
    pages = list(site["out"].rglob("*.html"))
    assert len(pages) > 20
    outside = [p.name for p in pages if loaded.search(p.read_text())]
    assert not outside, outside


def test_the_reference_holds_every_command_and_every_settings_key(site):
    cli = (site["out"] / "reference" / "cli.html").read_text()
    assert "usage: fbr collocation" in cli  # each command's --help, as printed
    top = subprocess.run([sys.executable, "-m", "fbr_core.cli", "--help"], capture_output=True, text=True).stdout
    commands = re.search(r"\{([a-z,]+)\}", top).group(1).split(",")
    assert len(commands) >= 9
    for command in commands:
        assert f"fbr {command}" in cli
    settings = (site["out"] / "reference" / "settings.html").read_text()
    assert settings.count("<table") >= 8 and "list-table::" not in settings  # tables, not their source
    # the built-in models' keys: a model file that an earlier test of this process loaded registered its own
    # keys here, and the site is built in a process that never read it
    built_in = {k for name in MODELS.names() if not is_file_reference(name) for k in MODELS[name].keys}
    files_only = {k for name in MODELS.names() if is_file_reference(name) for k in MODELS[name].keys} - built_in
    keys = [f.key for f in FIELDS if f.key not in files_only] + sorted(built_in)
    missing = [k for k in keys if f">{k}<" not in settings]
    assert not missing, missing


def test_the_index_takes_every_how_to_guide_by_a_glob():
    index = (DOCS / "index.md").read_text()
    assert re.search(r"^howto/\*$", index, flags=re.M)


def test_the_readme_is_short_names_the_two_commands_and_its_links_resolve():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 200
    assert "| start the dashboard at <http://127.0.0.1:5006/app> | `bash scripts/serve.sh` |" in readme
    assert "| run the whole test suite | `bash scripts/test.sh` |" in readme
    links = [link for link in re.findall(r"\]\(([^)#\s]+)\)", readme) if not link.startswith("http")]
    assert len(links) > 20
    missing = [link for link in links if not (ROOT / link).exists()]
    assert not missing, missing
