"""A dashboard served with a Dask cluster: the map's points computed on its workers, the same map as this machine's.

``panel serve app --args --scheduler tcp://HOST:PORT`` (or ``FBR_SCHEDULER``) makes every session's map go to that
scheduler, as ``fbr sweep --scheduler`` sends a sweep; the cluster here is a scheduler and two workers on
127.0.0.1.
"""

import socket
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from app.main import read_config
from app.map_work import map_on_cluster
from app.maps import compute_map, plan_map
from app.runtime.job import Job
from app.views.base import Request
from app.views.stability_map import MapView
from fbr_core.cancel import CancelToken
from fbr_core.errors import Cancelled, InputError
from fbr_core.experiment.scenarios import scenario_settings
from tests.helpers import local_dask_cluster

ROOT = Path(__file__).resolve().parents[2]


def _pi(**over):
    return replace(scenario_settings("fig5"), **{"controller": "pi", "Ts": 0.5, "Kp": 0.00177, "Ti": 6.26, **over})


def _closed_port() -> int:
    """A port of 127.0.0.1 nothing listens on (bound, then released)."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    with local_dask_cluster(tmp_path_factory.mktemp("dask"), ROOT) as (address, _):
        yield address


def test_the_server_reads_its_scheduler_from_the_arguments_or_the_environment():
    assert read_config({}, []).scheduler is None
    assert read_config({}, ["--scheduler", "tcp://127.0.0.1:8786"]).scheduler == "tcp://127.0.0.1:8786"
    assert read_config({}, ["--scheduler=tcp://10.0.0.2:8786"]).scheduler == "tcp://10.0.0.2:8786"
    assert read_config({"FBR_SCHEDULER": "tcp://h:1"}, []).scheduler == "tcp://h:1"
    assert read_config({"FBR_SCHEDULER": "tcp://h:1"}, ["--scheduler", "tcp://g:2"]).scheduler == "tcp://g:2"
    for bad in (["--scheduler"], ["--scheduler", "tcp://127.0.0.1:notaport"], ["--scheduler=tcp://"]):
        with pytest.raises(SystemExit) as info:
            read_config({}, bad)
        text = str(info.value)
        assert "\n" not in text and "--scheduler" in text and "tcp://HOST:PORT" in text


def test_the_map_on_the_cluster_is_the_map_computed_here(cluster):
    s = _pi()
    here = compute_map(s, n=4)
    parts = []
    job = Job(cluster=cluster, progress=lambda done, total: parts.append((done, total)))
    there = map_on_cluster(plan_map(s, 4), job)
    assert there.pending == 0 and there.total == here.total == 16
    assert list(there.columns["color"]) == list(here.columns["color"])
    np.testing.assert_array_equal(there.columns["unstable"], here.columns["unstable"])
    assert there.point_unstable == here.point_unstable and there.stable == here.stable
    assert parts and parts[-1] == (17, 17)  # the grid's points and the current one


def test_the_map_view_sends_its_points_to_the_servers_cluster(cluster):
    s = _pi()
    view = MapView()
    outcome = view.compute(Request(s, "upwind2"), Job(cluster=cluster, children=False))
    assert outcome[0] == "map", outcome
    local = MapView().compute(Request(s, "upwind2"), Job(children=False))
    assert list(outcome[2].columns["color"]) == list(local[2].columns["color"])


def test_a_withdrawn_map_on_the_cluster_stops_at_its_next_chunk(cluster):
    token = CancelToken()
    token.cancel("a newer setting")
    with pytest.raises(Cancelled):
        map_on_cluster(plan_map(_pi(), 4), Job(token=token, cluster=cluster))


def test_settings_the_controller_refuses_are_said_before_anything_is_sent(cluster):
    with pytest.raises(InputError):
        map_on_cluster(plan_map(_pi(controller="gmv", Ts=0.0), 4), Job(cluster="tcp://127.0.0.1:1"))


def test_a_cluster_that_does_not_answer_is_one_line_in_the_map_view():
    s = _pi()
    outcome = MapView().compute(Request(s, "upwind2"), Job(cluster=f"tcp://127.0.0.1:{_closed_port()}", children=False))
    assert outcome[0] == "note" and outcome[1].startswith("No map:") and "--scheduler" in outcome[1]
    assert "\n" not in outcome[1]
