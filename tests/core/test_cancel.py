"""Withdrawn work stops: a cancelled token ends a long run within a fraction of a second, in every solver."""

import threading
import time

import pytest

from fbr_core.cancel import CancelToken, cancel_all, cancellable, checkpoint
from fbr_core.errors import Cancelled
from fbr_core.experiment.runner import run
from fbr_core.experiment.scenarios import scenario_settings


def test_checkpoint_raises_only_inside_a_cancelled_block():
    checkpoint()  # no token: never raises
    tok = CancelToken()
    with cancellable(tok):
        checkpoint()
        tok.cancel("newer settings")
        with pytest.raises(Cancelled, match="newer settings"):
            checkpoint()
    checkpoint()  # the block is over


@pytest.mark.parametrize("overrides", [
    {"method": "upwind1", "N": 5000, "t_end": 2000.0, "dt_out": 1.0},                       # open loop, banded LSODA
    {"method": "characteristics", "N": 4000, "t_end": 400.0, "dt_out": 1.0},               # the reference
    {"controller": "pi", "Ts": 0.05, "plant": "upwind1", "plant_N": 2000, "t_end": 200.0},  # sampled, large plant
    {"controller": "pi", "plant": "upwind2", "plant_N": 3000, "t_end": 400.0},             # continuous, large plant
])
def test_a_cancelled_run_stops_within_seconds_not_minutes(overrides):
    s = scenario_settings("fig8" if "controller" in overrides else "fig3", overrides)
    tok, outcome = CancelToken(), {}

    def work():
        with cancellable(tok):
            try:
                run(s)
                outcome["done"] = True
            except Cancelled:
                outcome["cancelled"] = time.perf_counter()

    th = threading.Thread(target=work, daemon=True)
    th.start()
    time.sleep(0.6)
    assert th.is_alive(), "the run finished before it could be cancelled: make it longer"
    t0 = time.perf_counter()
    tok.cancel()
    th.join(10.0)
    assert not th.is_alive() and "cancelled" in outcome
    # each of these runs takes tens of seconds to minutes; cancelled, it stops at the next checkpoint (well
    # under a second on an idle machine; the bound leaves room for a loaded CI machine)
    assert outcome["cancelled"] - t0 < 3.0


def test_cancel_all_reaches_every_live_token():
    toks = [CancelToken() for _ in range(3)]
    assert cancel_all() >= 3 and all(t.cancelled for t in toks)
