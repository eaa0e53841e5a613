"""Pool workers that exit with the process that started their pool, and only then."""

import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor

from fbr_core.cancel import PARENT_POLL, exit_with_parent


def _slow_pid(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


def test_a_forkserver_worker_outlives_its_parent_poll_while_the_pool_lives():
    """From a threaded caller the pools use the "forkserver" context, whose workers' parent is the fork server:
    a worker must not take that for its pool's parent being gone (it did, and every fit longer than a second
    ended with BrokenProcessPool)."""
    context = multiprocessing.get_context("forkserver")
    with ProcessPoolExecutor(1, mp_context=context, initializer=exit_with_parent, initargs=(os.getpid(),)) as pool:
        assert pool.submit(_slow_pid, 2.5 * PARENT_POLL).result(timeout=60) != os.getpid()
