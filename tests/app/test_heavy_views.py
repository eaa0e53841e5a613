"""Heavy views without a browser: the MPC's stability map, the one-line messages of a computation too heavy, the
status line, and a closed session's work.

The MPC map of fig5 sampled every 0.5 h costs about 0.6 s of CPU a point on the faithful plant (upwind2 N = 400)
beside the plant's response (1 s): a 6 x 6 map about 25-35 s, in two chunks (app/map_work.py's docstring has the
measurements).  Its points are computed in children, each chunk within a child's CPU limit.
"""

import os
import threading
import time
from dataclasses import replace

from app import page
from app.map_work import MAP_SECONDS, map_cost, map_in_chunks, map_resolution, too_heavy
from app.maps import compute_map, map_chunk, map_data, plan_map
from app.messages import describe_failure
from app.runtime.budget import CHILD_CPU_SECONDS, limit_refusal, run_key
from app.runtime.children import POOL, OverLimit
from app.runtime.job import Job
from app.session import DashboardState
from app.stages import compute_main, compute_verdicts
from app.url import query_to_values
from app.views.base import Request
from app.views.stability_map import MAP_POINTS, MapView
from fbr_core.cancel import CancelToken
from fbr_core.experiment.scenarios import scenario_settings
from tests.helpers import alive, grandchildren

#: seconds a session's withdrawn work may take to stop, and its children to be gone
CANCEL_SECONDS, GONE_SECONDS = 1.0, 2.0


def _mpc(**over):
    return scenario_settings("fig5", {"controller": "mpc", "Ts": 0.5, **over})


def _one_line(text: str) -> str:
    assert text and "\n" not in text and "Internal error" not in text and "OverLimit" not in text, text
    return text


# ---------------------------------------------------------------- the map of the MPC

def test_the_mpc_map_on_its_defaults_is_drawn_part_by_part_in_children_within_their_limit():
    s = _mpc()
    n = map_resolution(s, MAP_POINTS["mpc"])
    assert n == 6 and map_cost(s, n) <= MAP_SECONDS
    parts = []
    t0 = time.monotonic()
    data = map_in_chunks(plan_map(s, n), Job(), lambda d: parts.append((time.monotonic() - t0, d.total - d.pending)))
    took = time.monotonic() - t0
    print(f"MPC map {n} x {n}: {took:.1f} s; first part after {parts[0][0]:.1f} s, {len(parts)} parts")
    assert data.pending == 0 and data.total == 36 and data.failed == 0 and data.stable > 0
    assert parts and parts[0][1] < 36 and parts[0][0] < took / 2  # drawn while it computes
    assert [p[1] for p in parts] == sorted(p[1] for p in parts)


def test_a_map_in_chunks_is_the_map_in_one_go(monkeypatch):
    s = replace(scenario_settings("fig5"), controller="pi", Ts=0.5, Kp=0.00177, Ti=6.26)
    whole = compute_map(s, n=4)
    plan = plan_map(s, 4)
    first = map_chunk(plan, 0, True, 0.0)  # no budget: one batch of one point, the current point before it
    assert len(first.rows) == 1 and first.here is not None
    rest = map_chunk(plan, 1, False, 0.0)
    assert len(rest.rows) == 1 and rest.here is None
    monkeypatch.setattr("app.maps.own_budget", lambda: 0.0)  # every chunk one batch
    parts = []
    data = map_in_chunks(plan, Job(children=False), parts.append)
    assert [p.total - p.pending for p in parts] == list(range(1, 16))
    assert list(data.columns["color"]) == list(whole.columns["color"]) and data.point_unstable == whole.point_unstable
    assert map_data(plan, first.rows, first.here, 0.0).pending == 15


def test_an_mpc_map_too_heavy_says_in_one_line_which_setting_and_what_fits():
    s = _mpc(mpc_N=80)  # a point holds 2.4 GB: more than a child may use
    assert map_resolution(s, MAP_POINTS["mpc"]) == 0
    text = _one_line(too_heavy(s))
    assert "mpc_N=80" in text and "memory" in text and text.endswith("mpc_N <= 64 fits.")
    assert map_resolution(replace(s, mpc_N=64), MAP_POINTS["mpc"]) >= 3
    slow = replace(scenario_settings("fig5"), controller="pi", Ts=0.5, plant="upwind2", plant_N=2000)
    assert map_resolution(slow, 20) == 0
    other = _one_line(too_heavy(slow))  # the plant's response alone outlasts a chunk
    assert "plant_N=2000" in other and "s of CPU" in other and "plant_N <= " in other
    view = MapView(state=DashboardState())
    view.open()
    t0 = time.monotonic()
    kind, note = view.compute(Request(s, "upwind2"), Job())
    assert (kind, note) == ("note", text) and time.monotonic() - t0 < 2.0  # said before anything is computed
    view.show((kind, note))
    assert view.missing()


def test_a_map_stopped_at_a_childs_cpu_limit_names_its_key_and_a_value_that_fits(monkeypatch):
    monkeypatch.setattr(POOL, "limits", (1, POOL.limits[1]))  # the plant's response alone takes about a second
    view = MapView(state=DashboardState())
    view.open()
    kind, note = view.compute(Request(_mpc(), "upwind2"), Job())
    assert kind == "note"
    _one_line(note)
    assert "needed more than 1 s of CPU" in note and "mpc_N=40" in note and "mpc_N <= " in note


def test_a_map_whose_point_fbr_core_refuses_names_the_key_in_one_line():
    view = MapView(state=DashboardState())
    view.open()
    kind, note = view.compute(Request(_mpc(horizon=10000.0), "upwind2"), Job())
    assert kind == "note" and "horizon=10000" in _one_line(note) and "horizon <= " in note


# ---------------------------------------------------------------- messages

def test_the_mpc_runs_too_heavy_name_horizon_or_mpc_n_never_ts():
    st = DashboardState()
    st.apply_url(*query_to_values({"scenario": "fig5", "controller": "mpc", "Ts": "0.5", "horizon": "10000"}))
    assert "horizon=10000" in _one_line(st.message) and "Change horizon." in st.message
    out = compute_main(_mpc(horizon=10000.0))
    assert out.result is None and _one_line(out.error).endswith("Change horizon.") and "horizon <= " in out.error
    out = compute_main(_mpc(mpc_N=400, Ts=0.05, horizon=100.0))  # the dashboard's seconds
    assert _one_line(out.error).endswith("Change mpc_N.") and "mpc_N <= " in out.error
    out = compute_main(_mpc(mpc_N=301))  # fbr_core's refusal of the filter, before anything is allocated
    assert "Riccati" in _one_line(out.error) and out.error.endswith("mpc_N <= 300. Change mpc_N.")
    # a child stopped at its limit: the key that drives the MPC's cost, with a value of half its work
    error = describe_failure(limit_refusal(run_key(_mpc(mpc_N=300)), "cpu", CHILD_CPU_SECONDS))
    assert "mpc_N=300" in _one_line(error) and "mpc_N <= " in error and "Ts=" not in error


def test_verdicts_stopped_at_a_limit_name_the_grid_and_a_value_that_fits(monkeypatch):
    def over(*args):
        raise OverLimit("memory", 2 * 2**30)

    monkeypatch.setattr(POOL, "compute", over)
    s = scenario_settings("fig3", {"method": "upwind2", "N": 400})
    zd = compute_verdicts(s)["zero_dynamics"]
    assert isinstance(zd, str) and "N=400" in _one_line(zd) and "2 GB of memory" in zd and "N <= " in zd


def test_a_stage_stopped_at_a_limit_is_one_line_naming_the_keys_and_the_status_names_the_view(monkeypatch):
    d = page.Dashboard(query={"scenario": "fig5", "controller": "mpc", "Ts": "0.5"})
    view = next(v for v in d.views if isinstance(v, MapView))

    def stopped(request, job):
        raise OverLimit("cpu", CHILD_CPU_SECONDS)

    monkeypatch.setattr(view, "compute", stopped)
    d.tabs.active = d.views.index(view)
    _wait(lambda: d.state.message, 30.0)
    text = _one_line(d.state.message)
    assert text.startswith(f"This computation needs more than {CHILD_CPU_SECONDS:g} s of CPU") and "mpc_N" in text
    assert d.state.status == f"{view.title}: failed, see the message"
    d.shutdown(None)


# ---------------------------------------------------------------- the status line

def _wait(cond, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.05)
    return False


def test_the_status_never_says_ready_while_the_open_map_is_empty_or_has_none():
    d = page.Dashboard(query={"scenario": "fig5", "Ts": "0.5", "controller": "pi"})
    assert d.state.status.startswith("ready")
    view = next(v for v in d.views if isinstance(v, MapView))
    seen = []
    d.state.param.watch(lambda e: seen.append((e.new, view.shown_kind)), "status")
    d.tabs.active = d.views.index(view)
    assert "stability map" in d.state.status and d.state.busy  # at once, before its stage runs
    assert _wait(lambda: view.shown_kind == "map" and d.state.status.startswith("ready"), 120.0), d.state.status
    assert all(not text.startswith("ready") for text, kind in seen[:-1]), seen
    d.state.set_values(controller="mpc", mpc_N=80)  # too heavy: a note
    assert not d.state.status.startswith("ready")  # outside a served page the open map is not computed again...
    d.tabs.active = 0
    d.tabs.active = d.views.index(view)  # ... until it is opened again
    assert _wait(lambda: view.shown_kind == "note", 60.0)
    assert _wait(lambda: d.state.status == f"{view.title}: no map, see its note", 30.0), d.state.status
    d.tabs.active = 0  # a view that has its data: ready again
    assert d.state.status.startswith("ready")
    d.shutdown(None)


# ---------------------------------------------------------------- a closed session

def test_a_destroyed_sessions_heavy_work_stops_within_a_second_and_its_children_die():
    d = page.Dashboard(query={"scenario": "fig3"})
    heavy = replace(d.state.settings, elements=300)  # a dense 3000-state spectrum (10 s), then the run
    gen, token = d.ui.generations.start()
    d.workers.submit("main", d.pipeline.main, gen, d.pipeline.job(token), Request(heavy, d.state.fd_scheme))
    time.sleep(2.0)  # well into the spectrum
    kids = grandchildren(os.getpid())
    t0 = time.monotonic()
    d.shutdown(None)
    assert token.cancelled
    assert d.workers.join(CANCEL_SECONDS), "the session's thread is still computing"
    stopped = time.monotonic() - t0
    assert _wait(lambda: not alive(kids), GONE_SECONDS - stopped), f"children left: {alive(kids)}"
    gone = time.monotonic() - t0
    print(f"the session's work stopped {stopped:.2f} s after its destruction, its children {gone:.2f} s")


def test_a_withdrawn_map_kills_its_child_and_stops_at_once():
    token = CancelToken()
    done = threading.Event()
    errors = []

    def compute():
        try:
            map_in_chunks(plan_map(_mpc(), 6), Job(token=token), lambda d: None)
        except Exception as exc:  # noqa: BLE001  (the test reads it)
            errors.append(exc)
        done.set()

    threading.Thread(target=compute, daemon=True).start()
    assert _wait(lambda: grandchildren(os.getpid()), 30.0)
    kids = grandchildren(os.getpid())
    t0 = time.monotonic()
    token.cancel("the page was closed")
    assert done.wait(CANCEL_SECONDS) and type(errors[0]).__name__ == "Cancelled"
    assert _wait(lambda: not alive(kids), GONE_SECONDS - (time.monotonic() - t0))
