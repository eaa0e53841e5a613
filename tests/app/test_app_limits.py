"""The dashboard's limits without a browser: budget, child processes, cancellation, links, downloads, escaping.

The cost model of :func:`app.runtime.budget.predicted_seconds` was fitted to these
runs (this 2-core machine, OPENBLAS_NUM_THREADS=1, one run at a time, the
dashboard's compute path ``app.stages.compute_main``):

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
stopped there and refused from then on (:data:`app.runtime.budget.REFUSED`).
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

from app import page, pipeline, server, shims
from app.comparison import DEFAULT_FD_SCHEME
from app.runtime import budget
from app.runtime.budget import DASHBOARD_BUDGET, DASHBOARD_SECONDS, OverBudget, predicted_seconds, run_key
from app.runtime.cache import RUNS
from app.runtime.children import POOL, OverLimit
from app.runtime.job import Job
from app.runtime.runs import budgeted, cached_run, run_uncached
from app.session import DashboardState
from app.stages import compute_main, compute_verdicts
from app.url import query_to_values
from fbr_core import cli
from fbr_core.cancel import CancelToken, cancellable
from fbr_core.errors import Cancelled, InputError, UnstableDiscretisation
from fbr_core.experiment.budget import CLI_BUDGET
from fbr_core.experiment.scenarios import SCENARIOS
from fbr_core.experiment.settings import Settings, settings_from_json
from tests.helpers import cli_error, grandchildren, DIGITS

ROOT = Path(__file__).resolve().parents[2]
CANCEL_BOUND = 2.0  # s from start to Cancelled when the cancel comes at 0.3 s (tests/core/test_cancel.py allows 3 s)


def _key(name, **over):
    return run_key(SCENARIOS[name].settings(**over))


# ---------------------------------------------------------------- budget

def test_the_dashboard_budget_is_tighter_than_the_command_lines():
    for f in ("stored", "sample_work", "reference_work", "reference_steps"):
        assert getattr(DASHBOARD_BUDGET, f) < getattr(CLI_BUDGET, f), f


def test_the_paper_views_are_cheap_enough_to_come_with_the_page():
    for name in ("fig3", "fig5", "fig8", "fig9"):
        assert predicted_seconds(_key(name)) <= pipeline.SYNC_SECONDS, name
    assert predicted_seconds(_key("fig3", method="upwind1", N=3000)) > budget.THREAD_SECONDS  # in a child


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
        budget.check_dashboard_budget(run_key(s))
    assert err.value.key == key
    out = compute_main(s)
    assert out.result is None and out.error.startswith("Too heavy for the dashboard")
    assert f"{key}=" in out.error and out.error.endswith(f"Change {key}.") and "\n" not in out.error


def test_the_heaviest_sampled_loop_the_settings_allow_is_within_the_budget():
    s = _key("fig9", Ts=0.01)  # 20000 samples: fbr_core.experiment.settings.MAX_SAMPLES
    assert 10.0 < budget.check_dashboard_budget(s) <= DASHBOARD_SECONDS
    assert budget.cost_key(s) == "Ts"


# ---------------------------------------------------------------- child processes

def test_a_heavy_computation_runs_in_a_low_priority_child_and_its_errors_come_back():
    assert POOL.available()
    assert POOL.run(Job(), os.getpid) != os.getpid()
    assert POOL.run(Job(), os.nice, 0) == 19  # the lowest priority
    with pytest.raises(UnstableDiscretisation, match="use p <= 7"):
        POOL.run(Job(), run_uncached, _key("fig3", p=9))
    with pytest.raises(InputError) as err:
        POOL.run(Job(), Settings.from_mapping, {"p": 0})
    assert err.value.key == "p"
    r = POOL.run(Job(), run_uncached, _key("fig3", method="upwind1", N=500, t_end=20.0))
    assert r.info["nodes_kept"] == "101 of 500" and r.flowing_profile.shape[2] == 101


def test_a_child_over_its_cpu_or_memory_limit_is_stopped(monkeypatch):
    monkeypatch.setattr(POOL, "limits", (1, POOL.limits[1]))
    start = time.monotonic()
    with pytest.raises(OverLimit) as err:
        POOL.run(Job(), sum, range(10**12))
    assert err.value.what == "cpu" and time.monotonic() - start < 5.0
    monkeypatch.setattr(POOL, "limits", (POOL.limits[0], 100 * 2**20))
    with pytest.raises(OverLimit) as err:
        POOL.run(Job(), bytearray, 400 * 2**20)
    assert err.value.what == "memory"


def test_a_run_stopped_at_a_limit_is_refused_naming_its_key_and_remembered(monkeypatch):
    key = _key("fig3", method="upwind1", N=3500)
    assert budget.check_dashboard_budget(key) > budget.THREAD_SECONDS  # computed in a child
    monkeypatch.setattr(POOL, "limits", (1, POOL.limits[1]))
    with pytest.raises(OverBudget, match="more than 1 s of computing") as err:
        budgeted(key, Job(), sum, range(10**12))  # a computation that outlasts the limit
    assert err.value.key == "N"
    with pytest.raises(OverBudget):  # at once, from REFUSED
        budget.check_dashboard_budget(key)


def _cancel_later(token, seconds):
    threading.Timer(seconds, token.cancel).start()


def test_a_cancelled_token_kills_the_child_at_once_and_nothing_is_cached():
    token = CancelToken()
    _cancel_later(token, 0.5)
    start = time.monotonic()
    with pytest.raises(Cancelled):
        RUNS.get("never", lambda: POOL.run(Job(token=token), time.sleep, 60))
    assert time.monotonic() - start < 2.0
    assert "never" not in RUNS
    assert not [p for p in __import__("multiprocessing").active_children() if p.name == "fbr-child"]


def test_work_no_longer_wanted_is_withdrawn():
    gone = threading.Event()
    threading.Timer(0.3, gone.set).start()
    token = CancelToken()
    with pytest.raises(Cancelled):
        POOL.run(Job(token=token, wanted=lambda: not gone.is_set()), time.sleep, 60)
    assert token.cancelled


def test_a_stage_ends_with_cancelled_when_its_token_was_cancelled():
    token = CancelToken()
    token.cancel()
    with cancellable(token), pytest.raises(Cancelled):
        compute_verdicts(SCENARIOS["fig5"].settings(), Job(token=token))  # assess would turn it into a message: refused after


@pytest.mark.parametrize(("name", "over"), [
    ("fig9", {"Ts": 0.01}),  # sampled loop, about 1.4 s (compiled kernels)
    ("fig5", {"plant": "upwind1", "plant_N": 1000}),  # continuous loop on a 2000-state plant, about 4 s
    ("fig3", {"method": "upwind1", "N": 5000, "t_end": 400.0}),  # open loop, about 4 s
    ("fig3", {"method": "characteristics", "N": 1600}),  # the reference, about 2 s
])
def test_a_cancelled_run_in_a_thread_stops_at_the_solvers_next_checkpoint(name, over):
    token = CancelToken()
    _cancel_later(token, 0.3)
    start = time.monotonic()
    with cancellable(token), pytest.raises(Cancelled):
        run_uncached(_key(name, **over))
    # 0.2-0.5 s on an idle machine; the bound leaves room for a loaded CI machine and is still under the runs' length
    assert time.monotonic() - start < CANCEL_BOUND


def test_the_child_dies_with_its_parent(tmp_path):
    script = tmp_path / "parent.py"
    script.write_text(
        "import sys, threading, time\n"
        f"sys.path.insert(0, {str(ROOT)!r})\n"
        "from app.runtime.children import POOL\n"
        "from app.runtime.job import Job\n"
        "if __name__ == '__main__':\n"
        "    threading.Thread(target=POOL.run, args=(Job(), time.sleep, 600), daemon=True).start()\n"
        "    time.sleep(600)\n")
    parent = subprocess.Popen([sys.executable, str(script)])
    try:
        children = _wait_for(lambda: grandchildren(parent.pid), 30.0)  # forked by the fork server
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


def _cmdline(pid):
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


# ---------------------------------------------------------------- links

@pytest.mark.parametrize(("query", "argv"), [
    ({"scenario": "fig8", "controller": "PI"}, ["--scenario", "fig8", "--set", "controller=PI"]),
    ({"scenario": "fig8", "method": "upwind3"}, ["--scenario", "fig8", "--set", "method=upwind3"]),
    ({"scenario": "fig5", "plant": "Upwind1"}, ["--scenario", "fig5", "--set", "plant=Upwind1"]),
    ({"lamda": "3"}, ["--set", "lamda=3"]),
    ({"alpha": DIGITS}, ["--set", f"alpha={DIGITS}"]),
])
def test_a_refused_link_gives_the_command_lines_message_and_the_scenarios_settings(query, argv):
    st = DashboardState()
    st.apply_url(*query_to_values(query))
    name = query.get("scenario", "fig5")
    base = SCENARIOS[name].settings()
    assert cli_error(*argv) in st.message and "\n" not in st.message
    assert st.settings == base and st.values == base.to_dict() and st.scenario == name
    assert st.query() == f"?scenario={name}"  # the address bar shows what the page shows
    assert st.recompute() and st.message == st.refused  # the message stays with the run of the good settings
    st.set_values(lam=2.5)
    assert st.recompute() and st.message == ""  # until the next change


def test_an_unknown_scenario_5000_keys_and_a_bad_fd_scheme_are_refused():
    st = DashboardState()
    st.apply_url(*query_to_values({"scenario": "nosuch"}))
    cli_text = cli_error("--scenario", "nosuch")
    assert cli_text.removeprefix("--") in st.message and st.scenario == "fig5"
    st = DashboardState()
    st.apply_url(*query_to_values({f"k{i}": "1" for i in range(5000)}))
    assert cli_error("--set", "k0=1") in st.message and len(st.message) < 1000
    st = DashboardState()
    st.apply_url(*query_to_values({"scenario": "fig3", "fd_scheme": "upwind9"}))
    assert "fd_scheme='upwind9' is not allowed" in st.message and st.fd_scheme == DEFAULT_FD_SCHEME


def test_a_link_too_heavy_for_the_dashboard_is_refused_at_once():
    st = DashboardState()
    st.apply_url(*query_to_values({"scenario": "fig3", "method": "upwind1", "N": "20000", "t_end": "400"}))
    assert "Too heavy for the dashboard" in st.message and "N=20000" in st.message
    assert st.settings == SCENARIOS["fig3"].settings()


def test_a_good_link_is_taken_whole():
    st = DashboardState()
    s = st.apply_url(*query_to_values({"scenario": "fig8", "Kp": "0.12", "fd_scheme": "upwind2"}))
    assert s == SCENARIOS["fig8"].settings(Kp=0.12) and st.message == "" and st.fd_scheme == "upwind2"


def test_panels_location_parser_fails_on_5000_digits_and_the_dashboards_does_not_parse():
    from panel.io.location import Location

    with pytest.raises(ValueError, match="4300 digits"):
        Location().search = "?alpha=" + DIGITS
    loc = shims.QuietLocation()
    loc.search = "?alpha=" + DIGITS
    assert loc.search.endswith("1")


def test_5000_keys_are_refused_by_tornados_http_layer_unless_the_server_raises_its_limit():
    uri = "/app?" + "&".join(f"k{i}=1" for i in range(5000))
    previous = httputil._DEFAULT_PARSE_BODY_CONFIG
    try:
        httputil.set_parse_body_config(httputil.ParseBodyConfig())
        with pytest.raises(httputil.HTTPInputError, match="Invalid query string"):
            httputil.HTTPServerRequest(method="GET", uri=uri)
        server.configure_server()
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
    d = page.Dashboard(query={"Z0": value})
    assert isinstance(d.messages.message, pn.pane.HTML) and not isinstance(d.messages.message, pn.pane.Markdown)
    text = d.messages.message.object
    assert text.count("<") == 2 and "&lt;img src=x&gt;" in text  # the box's own <div> and </div> only
    assert "![i](http://127.0.0.1:5112/p.png)" in text
    assert d.state.settings == SCENARIOS["fig5"].settings()


def test_a_newer_schedule_cancels_the_older_token():
    d = page.Dashboard(query={"scenario": "fig3", "t_end": "10"})
    old = d.ui.generations.token
    d.state.set_values(t_end=12.0)
    d.pipeline.schedule()
    assert old.cancelled and not d.ui.generations.token.cancelled
    assert np.isclose(d.state.result.t[-1], 12.0)


def test_a_destroyed_session_cancels_its_work():
    d = page.Dashboard(query={"scenario": "fig3", "t_end": "10"})
    token = d.ui.generations.token
    d.shutdown(None)
    assert token.cancelled and not d.wanted()


def test_changing_a_heavy_run_does_not_leak_into_the_cache_when_cancelled():
    key = _key("fig9", Ts=0.02)
    token = CancelToken()
    _cancel_later(token, 0.5)
    with cancellable(token), pytest.raises(Cancelled):
        cached_run(replace(SCENARIOS["fig9"].settings(), Ts=0.02), Job(token=token))
    assert key not in RUNS


def test_at_most_max_children_compute_at_once_and_a_waiting_one_can_be_withdrawn(monkeypatch):
    monkeypatch.setattr(POOL, "slots", threading.BoundedSemaphore(1))
    busy = threading.Thread(target=POOL.run, args=(Job(), time.sleep, 2.0))
    busy.start()
    time.sleep(0.5)  # the slot is taken
    token = CancelToken()
    _cancel_later(token, 0.3)
    start = time.monotonic()
    with pytest.raises(Cancelled):
        POOL.run(Job(token=token), os.getpid)  # waits for the slot, then is withdrawn
    assert time.monotonic() - start < 2.0
    busy.join()
    assert POOL.run(Job(), os.getpid) != os.getpid()  # the slot came back
