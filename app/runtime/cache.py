"""The server-wide caches of results: sessions share computed numbers, never state.

Keys are frozen settings (a run's :func:`~app.runtime.budget.run_key`), values are compacted results (node values
at about 101 nodes: :func:`fbr_core.results.compacted`), bounded in entries and in bytes.
"""

from __future__ import annotations

import collections
import threading

import numpy as np

from fbr_core.results import SimulationResult
from fbr_core.studies.compare import Comparison, SchemeError

__all__ = ["PLANT_RUNS", "REFERENCES", "RUNS", "SCHEME_ROWS", "SPECTRA", "ResultCache", "nbytes"]


def nbytes(obj) -> int:
    """Bytes of the arrays a result (or a comparison of results) holds."""
    if isinstance(obj, SimulationResult):
        arrays = [obj.t, obj.xi1, obj.xi2, obj.inlet, obj.F, *obj.signals.values()]
        # the profiles on z_fine are computed on first access: count them as if they were
        profiles = obj.t.size * (obj.xi1.shape[1] + obj.xi2.shape[1]) * obj.z_fine.size * 8
        return int(sum(np.asarray(a).nbytes for a in arrays)) + profiles
    if isinstance(obj, SchemeError):
        return nbytes(obj.result) if obj.result is not None else 0
    if isinstance(obj, Comparison):
        return sum(nbytes(e) for e in (obj.collocation, obj.fd))
    return 0


class ResultCache:
    """Least-recently-used cache of pure results, bounded in entries and in bytes (thread-safe).

    Keys are frozen settings, so sessions share computed numbers and never
    state.  A value larger than half the budget is returned but not kept.
    """

    def __init__(self, max_bytes: float, max_items: int):
        self.max_bytes, self.max_items = int(max_bytes), int(max_items)
        self._data: collections.OrderedDict = collections.OrderedDict()
        self._sizes: dict = {}
        self._lock = threading.Lock()

    @property
    def nbytes(self) -> int:
        return sum(self._sizes.values())

    def __len__(self) -> int:
        return len(self._data)

    def __contains__(self, key) -> bool:
        with self._lock:
            return key in self._data

    def clear(self) -> None:
        """Forget every value (a benchmark's cold start)."""
        with self._lock:
            self._data.clear()
            self._sizes.clear()

    def lookup(self, key):
        """The value kept for ``key`` (now the most recently used), or None."""
        with self._lock:
            if key in self._data:
                self._data.move_to_end(key)
                return self._data[key]
        return None

    def store(self, key, value):
        """Keep ``value`` for ``key`` unless it is larger than half the budget; returns ``value``."""
        size = nbytes(value)
        if size <= self.max_bytes // 2:
            with self._lock:
                self._data[key] = value
                self._sizes[key] = size
                self._data.move_to_end(key)
                while len(self._data) > self.max_items or self.nbytes > self.max_bytes:
                    old, _ = self._data.popitem(last=False)
                    self._sizes.pop(old, None)
        return value

    def get(self, key, compute):
        """The value kept for ``key``, else ``compute()`` (outside the lock: other keys stay available), kept."""
        found = self.lookup(key)
        return found if found is not None else self.store(key, compute())


#: the server-wide caches (72 MB at most together); the default view's reference (250 h on 400 cells) holds 8 MB
RUNS = ResultCache(24e6, 32)
#: the plant view's runs, thinned (:func:`app.runtime.runs.thinned`: the outlet, and the profiles at 41 points of z)
PLANT_RUNS = ResultCache(24e6, 64)
REFERENCES = ResultCache(20e6, 8)
#: one scheme of the comparison view measured against the reference (a SchemeError), keyed by its run key
SCHEME_ROWS = ResultCache(28e6, 32)
#: the spectra computed in a child (a dense eigenproblem of a thousand states or more: tens of kB each), keyed by the
#: run key of the settings; a cheaper one stays in fbr_core's own cache (:func:`fbr_core.experiment.runner.spectrum_of`)
SPECTRA = ResultCache(8e6, 32)
