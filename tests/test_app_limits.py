"""The dashboard's limits without a browser: budget, child processes, cancellation, links, downloads, escaping.

The cost model of :func:`app.state.predicted_seconds` was fitted to these
runs (this 2-core machine, OPENBLAS_NUM_THREADS=1, one run at a time, the
dashboard's compute path ``app.state.compute_main``):

==============================================  ==========  ========  ==========
run (scenario and overrides)                    states      measured  predicted
==============================================  ==========  ========  ==========
fig5 (the default view)                         10          0.03 s    0.02 s
fig8, fig9 (400 samples)                        10          0.45 s    0.46 s
fig9 Ts=0.01 (20000 samples: MAX_SAMPLES)       10          20.3 s    22.8 s
fig5 Ts=0.0125 (20000 samples)                  10          21.9 s    22.8 s
fig8 method=upwind1 N=200 (sampled, own model)  400         7.8 s     10.2 s
fig8 method=upwind1 N=500                       1000        58.7 s    53.6 s
fig9 Ts=0.05 plant=upwind1 plant_N=200          400         46.8 s    44.8 s
fig8 plant=upwind1 plant_N=1000                 2000        13.0 s    12.8 s
fig5 plant=upwind1 plant_N=2000 (continuous)    4000        8.3 s     7.0 s
fig5 plant=upwind1 plant_N=5000                 10000       17.8 s    17.5 s
fig5 plant=upwind2 plant_N=5000                 10000       72.4 s    17.5 s (*)
fig3 method=upwind1 N=3000 (open loop)          6000        1.07 s    0.55 s
fig3 method=upwind1 N=10000 t_end=400           20000       10.6 s    12 s
fig3 method=upwind1 N=20000 t_end=400           40000       74.2 s    32 s
fig3 method=upwind2 N=5000 t_end=400            10000       18.4 s    5 s (*)
fig3 characteristics N=3000 t_end=200           6000        15.0 s    16.2 s
fig3 characteristics N=5000 t_end=400           10000       74.2 s    68.6 s
characteristics N=200 t_end=1e4 (fbr, load 3)   400         35.4 s    30.2 s
==============================================  ==========  ========  ==========

(*) upwind2 costs about four times upwind1; the model takes upwind1's
figures, and a run that passes it but needs more than CHILD_CPU_SECONDS is
stopped there and refused from then on (:data:`app.state.REFUSED`).
"""

import os
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import panel as pn
import pytest
from tornado import httputil

from app import layout, state
from app.state import (
    DASHBOARD_BUDGET,
    DASHBOARD_SECONDS,
    RUNS,
    DashboardState,
    OverBudget,
    compute_main,
    predicted_seconds,
    run_key,
    working,
)
from fbr_core import cli
from fbr_core.cancel import CancelToken
from fbr_core.errors import Cancelled, InputError, UnstableDiscretisation
from fbr_core.experiment.budget import CLI_BUDGET
from fbr_core.experiment.scenarios import SCENARIOS
from fbr_core.experiment.settings import Settings, settings_from_json

ROOT = Path(__file__).resolve().parent.parent
DIGITS = "1" * 5000
CANCEL_BOUND = 2.0  # s from start to Cancelled when the cancel comes at 0.3 s (tests/test_cancel.py allows 3 s)


def _key(name, **over):
    return run_key(SCENARIOS[name].settings(**over))


# ---------------------------------------------------------------- budget

def test_the_dashboard_budget_is_tighter_than_the_command_lines():
    for f in ("stored", "sample_work", "reference_work", "reference_steps"):
        assert getattr(DASHBOARD_BUDGET, f) < getattr(CLI_BUDGET, f), f


def test_the_paper_views_are_cheap_enough_to_come_with_the_page():
    for name in ("fig3", "fig5", "fig8", "fig9"):
        assert predicted_seconds(_key(name)) <= layout._SYNC_SECONDS, name
    assert predicted_seconds(_key("fig3", method="upwind1", N=3000)) > state.THREAD_SECONDS  # in a child


@pytest.mark.parametrize(("over", "key"), [
    ({"scenario": "fig3", "method": "upwind1", "N": 20000, "t_end": 400.0}, "N"),
    ({"scenario": "fig8", "method": "upwind1", "N": 5000}, "N"),
    ({"scenario": "fig5", "plant": "upwind1", "plant_N": 5000, "t_end": 400.0}, "plant_N"),
    ({"scenario": "fig3", "method": "characteristics", "N": 5000, "t_end": 400.0}, "N"),
    ({"scenario": "fig3", "method": "characteristics", "N": 400, "A": 1e-5}, "A"),
])
def test_a_run_too_heavy_for_the_dashboard_is_refused_naming_its_key(over, key):
    s = SCENARIOS[over.pop("scenario")].settings(**over)
    with pytest.raises(OverBudget) as err:
        state.check_dashboard_budget(run_key(s))
    assert err.value.key == key
    out = compute_main(s)
    assert out.result is None and out.error.startswith("Too heavy for the dashboard")
    assert f"{key}=" in out.error and out.error.endswith(f"Change {key}.") and "\n" not in out.error


def test_the_heaviest_sampled_loop_the_settings_allow_is_within_the_budget():
    s = _key("fig9", Ts=0.01)  # 20000 samples: fbr_core.experiment.settings.MAX_SAMPLES
    assert 10.0 < state.check_dashboard_budget(s) <= DASHBOARD_SECONDS
    assert state.cost_key(s) == "Ts"


# ---------------------------------------------------------------- child processes

def test_a_heavy_computation_runs_in_a_low_priority_child_and_its_errors_come_back():
    assert state.children_available()
    assert state.in_child(os.getpid) != os.getpid()
    assert state.in_child(os.nice, 0) == 19  # the lowest priority
    with pytest.raises(UnstableDiscretisation, match="use p <= 7"):
        state.in_child(state._run_uncached, _key("fig3", p=9))
    with pytest.raises(InputError) as err:
        state.in_child(Settings.from_mapping, {"p": 0})
    assert err.value.key == "p"
    r = state.in_child(state._run_uncached, _key("fig3", method="upwind1", N=500, t_end=20.0))
    assert r.info["nodes_kept"] == "101 of 500" and r.flowing_profile.shape[2] == 101


def test_a_child_over_its_cpu_or_memory_limit_is_stopped(monkeypatch):
    monkeypatch.setattr(state, "CHILD_CPU_SECONDS", 1)
    start = time.monotonic()
    with pytest.raises(state.OverLimit) as err:
        state.in_child(sum, range(10**12))
    assert err.value.what == "cpu" and time.monotonic() - start < 5.0
    monkeypatch.setattr(state, "CHILD_MEMORY_BYTES", 100 * 2**20)
    with pytest.raises(state.OverLimit) as err:
        state.in_child(bytearray, 400 * 2**20)
    assert err.value.what == "memory"


def test_a_run_stopped_at_a_limit_is_refused_naming_its_key_and_remembered(monkeypatch):
    key = _key("fig3", method="upwind1", N=3500)
    assert state.check_dashboard_budget(key) > state.THREAD_SECONDS  # computed in a child
    monkeypatch.setattr(state, "CHILD_CPU_SECONDS", 1)
    with pytest.raises(OverBudget, match="more than 1 s of computing") as err:
        state.budgeted(key, sum, range(10**12))  # a computation that outlasts the limit
    assert err.value.key == "N"
    with pytest.raises(OverBudget):  # at once, from REFUSED
        state.check_dashboard_budget(key)


def _cancel_later(token, seconds):
    threading.Timer(seconds, token.cancel).start()


def test_a_cancelled_token_kills_the_child_at_once_and_nothing_is_cached():
    token = CancelToken()
    _cancel_later(token, 0.5)
    start = time.monotonic()
    with working(token), pytest.raises(Cancelled):
        RUNS.get("never", lambda: state.in_child(time.sleep, 60))
    assert time.monotonic() - start < 2.0
    assert "never" not in RUNS._data
    assert not [p for p in __import__("multiprocessing").active_children() if p.name == "fbr-child"]


def test_work_no_longer_wanted_is_withdrawn():
    gone = threading.Event()
    threading.Timer(0.3, gone.set).start()
    token = CancelToken()
    with working(token, wanted=lambda: not gone.is_set()), pytest.raises(Cancelled):
        state.in_child(time.sleep, 60)
    assert token.cancelled


def test_a_stage_ends_with_cancelled_when_its_token_was_cancelled():
    token = CancelToken()
    token.cancel()
    with working(token), pytest.raises(Cancelled):
        state.compute_verdicts(SCENARIOS["fig5"].settings())  # assess would turn it into a message: refused after


@pytest.mark.parametrize(("name", "over"), [
    ("fig9", {"Ts": 0.05}),  # sampled loop, about 5 s
    ("fig5", {"plant": "upwind1", "plant_N": 1000}),  # continuous loop on a 2000-state plant, about 4 s
    ("fig3", {"method": "upwind1", "N": 5000, "t_end": 400.0}),  # open loop, about 4 s
    ("fig3", {"method": "characteristics", "N": 1600}),  # the reference, about 2 s
])
def test_a_cancelled_run_in_a_thread_stops_at_the_solvers_next_checkpoint(name, over):
    token = CancelToken()
    _cancel_later(token, 0.3)
    start = time.monotonic()
    with working(token), pytest.raises(Cancelled):
        state._run_uncached(_key(name, **over))
    # 0.2-0.5 s on an idle machine; the bound leaves room for a loaded CI machine and is still under the runs' length
    assert time.monotonic() - start < CANCEL_BOUND


def test_the_child_dies_with_its_parent(tmp_path):
    script = tmp_path / "parent.py"
    script.write_text(
        "import sys, threading, time\n"
        f"sys.path.insert(0, {str(ROOT)!r})\n"
        "from app import state\n"
        "if __name__ == '__main__':\n"
        "    threading.Thread(target=state.in_child, args=(time.sleep, 600), daemon=True).start()\n"
        "    time.sleep(600)\n")
    parent = subprocess.Popen([sys.executable, str(script)])
    try:
        children = _wait_for(lambda: _grandchildren(parent.pid), 30.0)  # forked by the fork server
    finally:
        parent.kill()
        parent.wait()
    assert _wait_for(lambda: not any(os.path.exists(f"/proc/{c}") and _state(c) != "Z" for c in children), 5.0)


def _wait_for(fn, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = fn()
        if value:
            return value
        time.sleep(0.1)
    return fn()


def _state(pid):
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "gone"


def _grandchildren(pid):
    """Process ids two levels below ``pid`` (/proc): the children the fork server forked."""
    parents = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                parents[int(d.name)] = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                pass
    kids = {c for c, pp in parents.items() if pp == pid}
    return [c for c, pp in parents.items() if pp in kids]


def _cmdline(pid):
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


# ---------------------------------------------------------------- links

def _cli_error(*argv) -> str:
    """The one line ``fbr simulate ...`` prints for bad input, without its ``fbr: `` prefix."""
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert cli.main(["simulate", *argv, "--out", os.devnull]) == 2
    return err.getvalue().strip().removeprefix("fbr: ")


@pytest.mark.parametrize(("query", "argv"), [
    ({"scenario": "fig8", "controller": "PI"}, ["--scenario", "fig8", "--set", "controller=PI"]),
    ({"scenario": "fig8", "method": "upwind3"}, ["--scenario", "fig8", "--set", "method=upwind3"]),
    ({"scenario": "fig5", "plant": "Upwind1"}, ["--scenario", "fig5", "--set", "plant=Upwind1"]),
    ({"lamda": "3"}, ["--set", "lamda=3"]),
    ({"alpha": DIGITS}, ["--set", f"alpha={DIGITS}"]),
])
def test_a_refused_link_gives_the_command_lines_message_and_the_scenarios_settings(query, argv):
    st = DashboardState()
    st.apply_url(*state.query_to_values(query))
    name = query.get("scenario", "fig5")
    base = SCENARIOS[name].settings()
    assert _cli_error(*argv) in st.message and "\n" not in st.message
    assert st.settings == base and st.values == base.to_dict() and st.scenario == name
    assert st.query() == f"?scenario={name}"  # the address bar shows what the page shows
    assert st.recompute() and st.message == st.refused  # the message stays with the run of the good settings
    st.set_values(lam=2.5)
    assert st.recompute() and st.message == ""  # until the next change


def test_an_unknown_scenario_5000_keys_and_a_bad_fd_scheme_are_refused():
    st = DashboardState()
    st.apply_url(*state.query_to_values({"scenario": "nosuch"}))
    cli_text = _cli_error("--scenario", "nosuch")
    assert cli_text.removeprefix("--") in st.message and st.scenario == "fig5"
    st = DashboardState()
    st.apply_url(*state.query_to_values({f"k{i}": "1" for i in range(5000)}))
    assert _cli_error("--set", "k0=1") in st.message and len(st.message) < 1000
    st = DashboardState()
    st.apply_url(*state.query_to_values({"scenario": "fig3", "fd_scheme": "upwind9"}))
    assert "fd_scheme='upwind9' is not allowed" in st.message and st.fd_scheme == state.DEFAULT_FD_SCHEME


def test_a_link_too_heavy_for_the_dashboard_is_refused_at_once():
    st = DashboardState()
    st.apply_url(*state.query_to_values({"scenario": "fig3", "method": "upwind1", "N": "20000", "t_end": "400"}))
    assert "Too heavy for the dashboard" in st.message and "N=20000" in st.message
    assert st.settings == SCENARIOS["fig3"].settings()


def test_a_good_link_is_taken_whole():
    st = DashboardState()
    s = st.apply_url(*state.query_to_values({"scenario": "fig8", "Kp": "0.12", "fd_scheme": "upwind2"}))
    assert s == SCENARIOS["fig8"].settings(Kp=0.12) and st.message == "" and st.fd_scheme == "upwind2"


def test_panels_location_parser_fails_on_5000_digits_and_the_dashboards_does_not_parse():
    from panel.io.location import Location

    with pytest.raises(ValueError, match="4300 digits"):
        Location().search = "?alpha=" + DIGITS
    loc = layout.QuietLocation()
    loc.search = "?alpha=" + DIGITS
    assert loc.search.endswith("1")


def test_5000_keys_are_refused_by_tornados_http_layer_unless_the_server_raises_its_limit():
    uri = "/app?" + "&".join(f"k{i}=1" for i in range(5000))
    previous = httputil._DEFAULT_PARSE_BODY_CONFIG
    try:
        httputil.set_parse_body_config(httputil.ParseBodyConfig())
        with pytest.raises(httputil.HTTPInputError, match="Invalid query string"):
            httputil.HTTPServerRequest(method="GET", uri=uri)
        layout.configure_server()
        assert len(httputil.HTTPServerRequest(method="GET", uri=uri).arguments) == 5000
    finally:
        httputil.set_parse_body_config(previous)


# ---------------------------------------------------------------- downloads and text

def test_after_a_refused_setting_both_downloads_describe_the_last_good_run(tmp_path):
    st = DashboardState(scenario="fig3")
    assert st.recompute()
    good = st.result_settings
    st.set_values(p=9)
    assert not st.accept_main(compute_main(st.settings))
    assert st.settings.p == 9 and settings_from_json(st.settings_json()) == good
    assert "both downloads" in st.message and "p=4" in st.downloads_note()
    path = tmp_path / "settings.json"
    path.write_text(st.settings_json())
    out = tmp_path / "run.csv"
    assert cli.main(["simulate", "--settings", str(path), "--out", str(out)]) == 0
    assert out.read_text().splitlines()[-1] == st.run_csv().splitlines()[-1]


def test_the_settings_download_of_a_thinned_run_has_the_runs_output_interval():
    st = DashboardState(scenario="fig3", overrides={"method": "upwind1", "N": 5000, "t_end": 40.0})
    assert st.recompute(), st.message
    s = settings_from_json(st.settings_json())
    assert s.dt_out > st.settings.dt_out
    assert s.dt_out == pytest.approx(st.result.t[1] - st.result.t[0])


def test_user_text_in_a_message_is_escaped_and_never_markdown():
    value = "![i](http://127.0.0.1:5112/p.png)<img src=x>"
    d = layout.Dashboard(query={"Z0": value})
    assert isinstance(d.message, pn.pane.HTML) and not isinstance(d.message, pn.pane.Markdown)
    text = d.message.object
    assert text.count("<") == 2 and "&lt;img src=x&gt;" in text  # the box's own <div> and </div> only
    assert "![i](http://127.0.0.1:5112/p.png)" in text
    assert d.state.settings == SCENARIOS["fig5"].settings()


def test_a_newer_schedule_cancels_the_older_token():
    d = layout.Dashboard(query={"scenario": "fig3", "t_end": "10"})
    old = d._token
    d.state.set_values(t_end=12.0)
    d.schedule()
    assert old.cancelled and not d._token.cancelled
    assert np.isclose(d.state.result.t[-1], 12.0)


def test_a_destroyed_session_cancels_its_work():
    d = layout.Dashboard(query={"scenario": "fig3", "t_end": "10"})
    token = d._token
    d._shutdown(None)
    assert token.cancelled and not d._wanted()


def test_changing_a_heavy_run_does_not_leak_into_the_cache_when_cancelled():
    key = _key("fig9", Ts=0.02)
    token = CancelToken()
    _cancel_later(token, 0.5)
    with working(token), pytest.raises(Cancelled):
        state.cached_run(replace(SCENARIOS["fig9"].settings(), Ts=0.02))
    assert key not in RUNS._data


def test_at_most_max_children_compute_at_once_and_a_waiting_one_can_be_withdrawn(monkeypatch):
    monkeypatch.setattr(state, "_slots", threading.BoundedSemaphore(1))
    busy = threading.Thread(target=state.in_child, args=(time.sleep, 2.0))
    busy.start()
    time.sleep(0.5)  # the slot is taken
    token = CancelToken()
    _cancel_later(token, 0.3)
    start = time.monotonic()
    with working(token), pytest.raises(Cancelled):
        state.in_child(os.getpid)  # waits for the slot, then is withdrawn
    assert time.monotonic() - start < 2.0
    busy.join()
    assert state.in_child(os.getpid) != os.getpid()  # the slot came back
