"""The dashboard served beyond one process: ``panel serve --num-procs 2``, and a server whose maps go to a Dask cluster.

With ``--num-procs 2`` each server process keeps its own sessions and its own fork server of child computations
(nothing is shared by accident: a page's settings, runs and children are its process's own).  With ``--args
--scheduler tcp://HOST:PORT`` the map's points are computed on that scheduler's workers (here a scheduler and two
workers on 127.0.0.1), and the page draws the same map as a server without one.
"""

import html
import re
import time
from pathlib import Path

import pytest

from tests.browser.served import DATA, FILLED, Session, served_app
from tests.helpers import children, grandchildren, local_dask_cluster

pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parents[2]
MAP_TAB = "Map: closed-loop stability"
#: the tuned PI of fig5 sampled every 0.5 h: a 20 x 20 map of cheap points on the faithful plant
PI_MAP = "?scenario=fig5&controller=pi&Ts=0.5&Kp=0.00177&Ti=6.26"
STATUS = ("() => [...Bokeh.documents[0]._all_models.values()].find(m => m.css_classes &&"
          " m.css_classes.includes('fbr-status')).text || ''")


def _ready(s) -> bool:
    """The page's status line says "ready" (its text is escaped HTML)."""
    text = html.unescape(s.page.evaluate(STATUS) or "")
    return html.unescape(re.sub(r"<[^>]*>", "", text)).startswith("ready")


def _cmdline(pid) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def _wait(cond, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = cond()
        if got:
            return got
        time.sleep(0.2)
    raise AssertionError(f"{what}: not within {timeout:g} s")


def test_two_server_processes_each_keep_their_own_sessions_and_fork_server(browser):
    with served_app(serve_args=("--num-procs", "2")) as srv:
        workers = _wait(lambda: (lambda w: w if len(w) == 2 else None)(children(srv["proc"].pid)), 60,
                        "two server processes")
        pages, computed = [], set()
        try:
            for _ in range(4):
                pages.append(Session(browser, srv, "?scenario=fig8"))
            for s in pages:  # every page's designs on the faithful plant: a run in a child of its own process
                s.page.wait_for_function(FILLED, arg="outlet_plant", timeout=180000)
                computed.update(w for w in workers if grandchildren(w))
            servers = {w: [c for c in children(w) if "forkserver" in _cmdline(c)] for w in workers}
            assert all(len(f) == 1 for f in servers.values()), servers  # one fork server each, none shared
            pages[0].press("p")  # p = 4 -> 5 on one page only
            pages[0].page.wait_for_function("() => window.location.search.includes('p=5')", timeout=30000)
            for s in pages[1:]:
                assert s.value("p") == 4 and "p=5" not in s.page.evaluate("() => window.location.search")
            for s in pages:
                assert "Internal error" not in s.message()
                s.check_clean()
        finally:
            for s in pages:
                s.close()
    print(f"server processes {workers}; processes whose children computed: {sorted(computed)}")


def test_a_server_with_a_cluster_draws_the_map_its_workers_computed(browser, tmp_path):
    from distributed import Client

    with local_dask_cluster(tmp_path, ROOT) as (address, _):
        maps = {}
        for where, app_args in (("cluster", ("--scheduler", address)), ("here", ())):
            with served_app(app_args=app_args) as srv:
                s = Session(browser, srv, PI_MAP)
                try:
                    t0 = time.monotonic()
                    s.open_tab(MAP_TAB, "map")
                    _wait(lambda: len(s.page.evaluate(DATA, ["map", "color"])) == 400 and _ready(s), 180,
                          "the map's 400 cells and 'ready'")
                    maps[where] = (s.page.evaluate(DATA, ["map", "color"]), time.monotonic() - t0)
                    assert "Internal error" not in s.message()
                    s.check_clean()
                finally:
                    s.close()
        with Client(address, timeout="20s") as client:
            prefixes = client.run_on_scheduler(lambda dask_scheduler: sorted(dask_scheduler.task_prefixes))
    print(f"map on the cluster {maps['cluster'][1]:.1f} s, here {maps['here'][1]:.1f} s; tasks {prefixes}")
    assert len(maps["cluster"][0]) == 400 and maps["cluster"][0] == maps["here"][0]
    assert "rows_of" in prefixes  # the sweep's chunks (fbr_core.studies.sweep._rows_of) ran on the workers
