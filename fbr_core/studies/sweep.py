"""Parameter sweeps: the measures of a grid (or a seeded sample) of settings, on local processes or a Dask cluster.

A sweep varies some settings keys around a base :class:`Settings` and
computes named scalar measures at every point (those of
:data:`~fbr_core.studies.evaluate.MEASURES` whose value is one cell, and the
:data:`DERIVED` ones read in the worker from the run or its performance
indices), with the one study engine (:class:`~fbr_core.studies.evaluate.Study`):

* :func:`parse_spec` reads ``KEY=SPEC`` (``a:b:n`` linear, ``a:b:n:log``
  logarithmic, ``v1,v2,...`` a list; with samples, ``a:b`` or ``a:b:log``);
* :func:`points_of` makes the full grid (the last key varies fastest) or
  ``samples`` seeded uniform (log-uniform) draws;
* :func:`sweep` evaluates the points in chunks on ``workers`` local processes
  or on a running Dask scheduler and returns a :class:`pandas.DataFrame`
  with one row per point, in the points' order: the varied keys, the
  measures, ``status`` (ok | refused | failed) and ``message``.  A refused
  or failed point is a row, never an abort.

A worker process keeps the keyed caches of :mod:`fbr_core.experiment`
between the points of its chunks, so what does not change across points
(collocation matrices, spectra, operating points) is built once per worker.
"""

from __future__ import annotations

import itertools
import json
import math
import re
import os
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from fbr_core.analysis.performance import performance
from fbr_core.cancel import exit_with_parent
from fbr_core.errors import InputError
from fbr_core.experiment.keys import input_keys, model_keys
from fbr_core.experiment.settings import FIELDS, Settings
from fbr_core.studies.bench import reference_outlet
from fbr_core.studies.evaluate import MEASURES, STATUSES, Study

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["Axis", "parse_spec", "check_grid", "check_scheduler_address", "MAX_POINTS", "points_of", "sweep", "sweep_measures", "point_key",
           "read_rows", "write_rows", "connect", "cell_measures", "write_plot", "fingerprint", "fingerprint_path", "write_fingerprint",
           "check_resume", "LOST", "DERIVED", "DEFAULT_MEASURES", "OUT_FORMATS"]

#: measures whose value is an object, not a table cell
_OBJECT_MEASURES = frozenset(("spectrum", "zero_dynamics", "closed_loop", "verdicts", "result", "performance"))

#: what a sweep computes when no measure is named
DEFAULT_MEASURES = ("stable", "max_real", "S_out_final", "iae_after")

#: the file types :func:`write_rows` and :func:`read_rows` know
OUT_FORMATS = (".csv", ".json", ".parquet")


@dataclass(frozen=True)
class Axis:
    """One varied key.

    Attributes
    ----------
    key : str
        The settings key.
    values : tuple
        The grid values (in the key's unit), or ``()`` for a sampled axis.
    lo, hi : float
        The sampling interval of a sampled axis (in the key's unit).
    log : bool
        Logarithmic spacing (grid) or log-uniform draws (samples).
    """

    key: str
    values: tuple = ()
    lo: float = math.nan
    hi: float = math.nan
    log: bool = False


def _number(key: str, text: str, spec: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InputError(key, spec, "a:b:n, a:b:n:log or v1,v2,... with numbers a, b and a count n") from None
    if not math.isfinite(value):
        raise InputError(key, spec, "finite numbers a and b")
    return value


def _typed(key: str, value):
    """``value`` as the key's kind (int for an integer key, float for a number, text for a choice)."""
    kind = FIELDS.spec(key).kind
    if kind == "choice":
        return str(value)
    try:
        num = float(value)
    except (TypeError, ValueError):
        return str(value).strip()  # refused when the point is evaluated
    if kind == "int" and num == round(num):
        return int(round(num))
    return num


def parse_spec(key: str, spec, sampled: bool = False) -> Axis:
    """The :class:`Axis` of ``--vary KEY=SPEC``; InputError (exit 2) for an unknown key or a bad SPEC.

    Parameters
    ----------
    key : str
        A settings key.
    spec : str or sequence
        ``a:b:n`` (n values from a to b), ``a:b:n:log`` (logarithmic, a, b > 0),
        ``v1,v2,...`` (numbers or words), or a sequence of values; with
        ``sampled``, ``a:b`` or ``a:b:log``.
    sampled : bool
        The axis is drawn (``--samples``) instead of gridded.
    """
    if not FIELDS.has(key):
        keys = " ".join(sorted(FIELDS.keys(), key=str.lower))
        raise InputError(str(key), spec, f"a settings key; the keys are {keys}")
    if not isinstance(spec, str):
        values = tuple(_typed(key, v) for v in spec)
        if not values or sampled:
            raise InputError(key, spec, "a non-empty list of values (and no --samples)")
        return Axis(key, values)
    parts = [p.strip() for p in spec.split(":")]
    log = len(parts) >= 3 and parts[-1].lower() == "log"
    nums = parts[:-1] if log else parts
    if sampled:
        if len(nums) != 2:
            raise InputError(key, spec, "a:b or a:b:log with --samples")
        lo, hi = (_number(key, t, spec) for t in nums)
        _check_log(key, spec, log, lo, hi)
        return Axis(key, (), lo, hi, log)
    if len(parts) == 1 or (len(parts) == 2 and not log):
        if ":" in spec:
            raise InputError(key, spec, "a:b:n, a:b:n:log or v1,v2,... (a:b needs --samples)")
        values = tuple(_typed(key, v.strip()) for v in spec.split(",") if v.strip())
        if not values:
            raise InputError(key, spec, "a non-empty list v1,v2,...")
        return Axis(key, values)
    if len(nums) != 3:
        raise InputError(key, spec, "a:b:n, a:b:n:log or v1,v2,...")
    lo, hi, n = (_number(key, t, spec) for t in nums)
    if n != int(n) or not 1 <= n <= 100_000:
        raise InputError(key, spec, "a count n from 1 to 100000 in a:b:n")
    _check_log(key, spec, log, lo, hi)
    grid = np.geomspace(lo, hi, int(n)) if log else np.linspace(lo, hi, int(n))
    return Axis(key, tuple(_typed(key, float(v)) for v in grid), lo, hi, log)


def _check_log(key: str, spec: str, log: bool, lo: float, hi: float) -> None:
    if log and not (lo > 0 and hi > 0):
        raise InputError(key, spec, "a, b > 0 for a logarithmic range")


#: points a sweep's grid may have (as many as ``--samples`` may draw)
MAX_POINTS = 1_000_000


def check_grid(axes: Sequence[Axis], limit: int = MAX_POINTS, flag: str = "--vary") -> int:
    """The number of points of the full grid of ``axes``, counted before any is built; InputError above ``limit``.

    The message names every axis with its length and the longest one's key, with a length that fits.
    """
    n = math.prod(len(a.values) for a in axes)
    if n > limit:
        longest = max(axes, key=lambda a: len(a.values))
        rest = n // len(longest.values)
        shape = " x ".join(f"{a.key} ({len(a.values)} values)" for a in axes)
        if rest <= limit:
            fix = f"fewer values of {longest.key}, at most {limit // rest} with the other axes as they are"
        else:
            fix = f"fewer values on every axis, at most {math.floor(limit ** (1 / len(axes)))} each"
        raise InputError(flag, shape, f"a grid of at most {limit} points (this one has {n:.4g}): {fix}")
    return n


def points_of(axes: Sequence[Axis], samples: int | None = None, seed: int = 0, limit: int = MAX_POINTS) -> list[dict]:
    """The points of a sweep: the full grid of ``axes`` (last axis fastest) or ``samples`` seeded draws.

    Parameters
    ----------
    axes : sequence of Axis
    samples : int or None
        Number of draws; each sampled axis is uniform (log-uniform) on [lo, hi].
    seed : int
        Seed of :func:`numpy.random.default_rng` (same seed, same points).
    limit : int
        Points the grid may have (:func:`check_grid`, refused before it is built).
    """
    if samples is None:
        check_grid(axes, limit)
        return [dict(zip([a.key for a in axes], combo)) for combo in itertools.product(*[a.values for a in axes])]
    rng = np.random.default_rng(seed)
    columns = {}
    for a in axes:
        if a.log:
            draws = np.exp(rng.uniform(math.log(a.lo), math.log(a.hi), samples))
        else:
            draws = rng.uniform(a.lo, a.hi, samples)
        columns[a.key] = [_typed(a.key, float(v)) if FIELDS.spec(a.key).kind != "int" else int(round(v))
                          for v in draws]
    return [{k: columns[k][i] for k in columns} for i in range(samples)]


def sweep_measures(measures) -> tuple[str, ...]:
    """The measure names of a sweep, checked: InputError for an unknown one or one that is not a table cell."""
    names = tuple(m.strip() for m in (measures.split(",") if isinstance(measures, str) else measures) if m.strip())
    if not names:
        raise InputError("--measures", measures, "one or more measure names")
    cells = cell_measures()
    for m in names:
        if m not in cells:
            raise InputError("--measures", m, "one of " + ", ".join(cells))
    return names


def cell_measures() -> list[str]:
    """The measures a sweep can tabulate: those of :data:`MEASURES` whose value is one cell, and :data:`DERIVED`."""
    return [m for m in MEASURES.names() if m not in _OBJECT_MEASURES] + [m for m in DERIVED if m not in MEASURES]


def point_key(point: Mapping, keys: Sequence[str]) -> tuple:
    """A hashable identity of a point's varied values, equal for a point and its row read back from a file."""
    out = []
    for k in keys:
        v = point[k]
        if isinstance(v, (bool, np.bool_)):
            out.append(str(bool(v)))
        elif isinstance(v, (int, float, np.integer, np.floating)):
            out.append(repr(float(v)))
        else:
            out.append(str(v))
    return tuple(out)


def _cell(value):
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, np.floating)):
        return value.item()
    return value


def _final_outlet(res) -> float:
    return float(res.S_out[-1])


def _whole_iae(res) -> float:
    return performance(res, t_from=0.0).IAE


def _whole_tv(res) -> float:
    return performance(res, t_from=0.0).total_variation_F


#: table measures read from a measure of :data:`MEASURES`: name -> (that measure, extractor, what it is)
DERIVED: dict[str, tuple[str, Callable, str]] = {
    "S_out_final": ("result", _final_outlet, "outlet substrate at the end of the run, g/l"),
    "iae": ("result", _whole_iae, "integral of |S_out - S*| over the whole run, g h/l"),
    "F_tv": ("result", _whole_tv, "total variation of the flow F over the whole run, m^3/h"),
    "iae_after": ("performance", lambda v: v["IAE"], "integral of |S_out - S*| after the disturbance, g h/l"),
    "max_dev_after": ("performance", lambda v: v["max_deviation"], "largest |S_out - S*| after the disturbance, g/l"),
    "settling_after": ("performance", lambda v: v["settling_time"],
                       "settling time into a 1 % band after the disturbance, h"),
}


@dataclass(frozen=True)
class _Plan:
    """What a worker gets: the study (of the measures the table's are read from) and the table's measure names."""

    study: Study
    names: tuple[str, ...]


def _value(name: str, row: dict):
    """The table cell of measure ``name`` in a study row (None when its source was not computed)."""
    if name not in DERIVED:
        return _cell(row.get(name))
    source, extract, _ = DERIVED[name]
    return None if row.get(source) is None else _cell(extract(row[source]))


def _rows_of(plan: _Plan, points: list[dict]) -> list[dict]:
    """The table rows of ``points`` (run in a worker): varied keys, measures, status, message."""
    out = []
    for point, row in zip(points, plan.study.run(points)):
        cells = dict(point)
        cells.update({m: _value(m, row) for m in plan.names})
        cells.update(status=row["status"], message=row.get("message", ""))
        out.append(cells)
    return out


def _chunks(indices: list[int], workers: int, chunk: int | None) -> list[list[int]]:
    """Consecutive runs of ``indices`` (neighbouring points share caches), about 4 per worker."""
    size = chunk or max(1, min(25, math.ceil(len(indices) / (4 * workers))))
    return [indices[i:i + size] for i in range(0, len(indices), size)]


#: the start of the message of a row whose worker process died under it (not the point's own failure)
LOST = "worker lost"
#: times a chunk whose worker died is run again on its own, before its rows are failed rows
LOST_RETRIES = 2

def _failed_rows(plan: _Plan, points: list[dict], exc: BaseException) -> list[dict]:
    message = f"{LOST} ({type(exc).__name__}): {exc}"
    return [{**p, **{m: None for m in plan.names}, "status": "failed", "message": message} for p in points]


def _run_local(study, points, chunks, workers, on_rows):
    """Evaluate ``chunks`` (lists of indices into ``points``) here or on ``workers`` processes.

    A worker that dies (killed, out of memory) breaks the pool and every chunk not yet returned: they go to a
    fresh pool.  If that one breaks too, the chunks left run one by one, each in a pool of its own, so that the
    chunk that kills its worker is found; it is tried :data:`LOST_RETRIES` more times, then its rows are failed
    rows saying the worker was lost.
    """
    if workers == 1:
        for idx in chunks:
            on_rows(idx, _rows_of(study, [points[i] for i in idx]))
        return
    pending = [idx for idx, _ in _one_pool(study, points, chunks, workers, on_rows)]
    if pending:
        pending = [idx for idx, _ in _one_pool(study, points, pending, workers, on_rows)]
    for idx in pending:
        for _ in range(LOST_RETRIES):
            lost = _one_pool(study, points, [idx], 1, on_rows)
            if not lost:
                break
        else:
            on_rows(idx, _failed_rows(study, [points[i] for i in idx], lost[0][1]))


def _one_pool(study, points, chunks, workers, on_rows) -> list:
    """Run ``chunks`` on one pool; returns (chunk, exception) of the chunks lost with a worker that died."""
    lost = []
    with ProcessPoolExecutor(max_workers=min(workers, len(chunks)), initializer=exit_with_parent,
                             initargs=(os.getpid(),)) as pool:
        futures = {pool.submit(_rows_of, study, [points[i] for i in idx]): idx for idx in chunks}
        for fut in as_completed(futures):
            idx = futures[fut]
            try:
                rows = fut.result()
            except BrokenProcessPool as exc:  # a worker died: this chunk goes to a fresh pool
                lost.append((idx, exc))
                continue
            except Exception as exc:  # the chunk could not be sent or returned: its points are failed rows
                rows = _failed_rows(study, [points[i] for i in idx], exc)
            on_rows(idx, rows)
    return lost


_ADDRESS = re.compile(r"^(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):(\d{1,5})$")


def check_scheduler_address(address) -> None:
    """Refuse, at once, an address that is not ``tcp://HOST:PORT`` (or ``tls://``) with a port 1-65535."""
    m = _ADDRESS.match(address) if isinstance(address, str) else None
    if m is None or not 1 <= int(m.group(3)) <= 65535:
        raise InputError("--scheduler", address, "an address tcp://HOST:PORT of a running dask scheduler (PORT an "
                         "integer from 1 to 65535), e.g. tcp://127.0.0.1:8786")


def connect(address: str, timeout: float = 10.0):
    """A :class:`distributed.Client` of the Dask scheduler at ``address``; InputError when it is unreachable.

    Parameters
    ----------
    address : str
        ``tcp://HOST:PORT`` of a running ``dask scheduler``.
    timeout : float
        Seconds to wait for the connection.
    """
    check_scheduler_address(address)
    from distributed import Client  # imported only for a cluster sweep (it takes about a second)

    try:
        return Client(address, timeout=f"{timeout}s", set_as_default=False)
    except ValueError as exc:  # an address distributed cannot parse after all
        raise InputError("--scheduler", address, f"an address tcp://HOST:PORT of a running dask scheduler "
                         f"({exc})") from None
    except (OSError, TimeoutError) as exc:
        raise InputError("--scheduler", address, f"a reachable dask scheduler (no answer in {timeout:g} s: "
                         f"{type(exc).__name__})") from None


def _run_dask(study, points, chunks, client, on_rows):
    """Evaluate ``chunks`` on the workers of a Dask ``client``; a lost worker's chunk is rescheduled by Dask."""
    from distributed import as_completed as dask_completed

    futures = client.map(_rows_of, [study] * len(chunks), [[points[i] for i in idx] for idx in chunks],
                         pure=False, retries=2)
    index = {f.key: idx for f, idx in zip(futures, chunks)}
    for fut in dask_completed(futures, loop=client.loop):
        idx = index[fut.key]
        try:
            rows = fut.result()
        except Exception as exc:  # KilledWorker after the retries: the points are failed rows
            rows = _failed_rows(study, [points[i] for i in idx], exc)
        on_rows(idx, rows)


def _study_of(base: Settings, keys, measures, options: dict) -> _Plan:
    """The sweep's plan; the ``error`` measure gets the base's reference (varying only the discretisation)."""
    options = dict(options)
    if "error" in measures and "reference" not in options:
        fixed = set(model_keys(base)) | set(input_keys(base))
        moved = [k for k in keys if k in fixed]
        if moved:
            raise InputError(moved[0], "(varied)", "a discretisation key: the error measure compares against "
                             "one reference of the base settings, so the model and the inputs must not vary")
        options["reference"] = reference_outlet(base)
    sources = tuple(dict.fromkeys(DERIVED[m][0] if m in DERIVED else m for m in measures))
    return _Plan(Study(sources, base=base, **options), tuple(measures))


def _axes_of(vary, samples) -> list[Axis]:
    """The axes of ``vary`` (a mapping or pairs of key and SPEC, or Axis objects), each key once."""
    items = list(vary.items()) if isinstance(vary, Mapping) else list(vary)
    axes = [x if isinstance(x, Axis) else parse_spec(x[0], x[1], sampled=samples is not None) for x in items]
    if not axes:
        raise InputError("--vary", "", "at least one KEY=SPEC")
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        raise InputError("--vary", ",".join(keys), "each key varied once")
    return axes


def sweep(base: Settings | None = None, vary=(), measures=DEFAULT_MEASURES, *, samples: int | None = None,
          seed: int = 0, workers: int | None = None, scheduler=None, done=None, chunk: int | None = None,
          progress: Callable[[list], None] | None = None, checkpoint: Callable[[Callable], None] | None = None,
          timeout: float = 10.0, points: Sequence[Mapping] | None = None, **options) -> pd.DataFrame:
    """The measures of every point of a sweep, one row per point in the points' order.

    Parameters
    ----------
    base : Settings or None
        What every point overrides (default: the default settings).
    vary : mapping or sequence of (key, spec) or Axis
        The varied keys, each with a SPEC string or a list of values (see :func:`parse_spec`).
    measures : str or sequence of str
        Scalar measure names (see :func:`sweep_measures`).
    samples, seed : int
        Draw ``samples`` seeded points instead of the full grid.
    workers : int or None
        Local processes (default: every core); 1 runs in this process.
    scheduler : str, distributed.Client or None
        A Dask scheduler address (or client) instead of local processes.
    done : DataFrame or None
        Rows already computed (``--resume``): their points are not computed again.
    chunk : int or None
        Points per task (default: about four tasks per worker, at most 25 points).
    progress : callable or None
        ``progress(rows)`` after every finished chunk with its rows (first with the rows of ``done``, if any).
    checkpoint : callable or None
        ``checkpoint(rows_so_far)`` after every finished chunk; ``rows_so_far()`` builds the DataFrame of the
        rows done so far, in order (to save them): a checkpoint that saves now and then builds it only then.
    timeout : float
        Seconds to wait for the scheduler.
    points : sequence of mappings or None
        The points themselves (key -> value), instead of ``vary``: e.g. the stable candidates of a tuning.
    **options
        Passed to :class:`~fbr_core.studies.evaluate.Study` (``check``, ``repeats``, ...); a closed loop
        that breaks down is a "failed" row (``on_failure="raise"``) unless ``on_failure="truncate"``.

    Returns
    -------
    pandas.DataFrame
        Columns: the varied keys, the measures, ``status``, ``message``; ``attrs["computed"]`` is the
        number of points computed (the others were read back from ``done``).
    """
    import pandas as pd  # imported by a sweep only (it adds half a second to importing fbr_core)

    options.setdefault("on_failure", "raise")
    base = base or Settings()
    measures = sweep_measures(measures)
    if points is None:
        axes = _axes_of(vary, samples)
        points = points_of(axes, samples, seed)
        keys = [a.key for a in axes]
    else:
        points = [dict(p) for p in points]
        keys = list(dict.fromkeys(k for p in points for k in p))
    study = _study_of(base, keys, measures, options)
    rows: list = [None] * len(points)
    _fill_done(rows, points, [*keys, *measures], done)
    todo = [i for i, r in enumerate(rows) if r is None]

    columns = [*keys, *measures, "status", "message"]

    def on_rows(idx, chunk_rows):
        for i, r in zip(idx, chunk_rows):
            rows[i] = r
        if progress is not None:
            progress(chunk_rows)
        if checkpoint is not None:  # the table is built only when the checkpoint writes it
            checkpoint(lambda: pd.DataFrame([r for r in rows if r is not None], columns=columns))

    if progress is not None and len(todo) < len(points):
        progress([r for r in rows if r is not None])
    if todo:
        _dispatch(study, points, todo, workers, scheduler, chunk, timeout, on_rows)
    table = pd.DataFrame(rows, columns=columns)
    table.attrs["computed"] = len(todo)
    return table


def _dispatch(study, points, todo, workers, scheduler, chunk, timeout, on_rows) -> None:
    """Send the ``todo`` points to the scheduler's workers or to local processes."""
    if scheduler is None:
        workers = (os.cpu_count() or 1) if workers is None else workers
        if not isinstance(workers, int) or workers < 1:
            raise InputError("--workers", workers, "an integer >= 1")
        workers = min(workers, os.cpu_count() or 1)  # more processes than cores only share them
        chunks = _chunks(todo, workers, chunk)
        workers = min(workers, len(chunks))  # a process with no chunk to compute is not started
        _run_local(study, points, chunks, workers, on_rows)
        return
    client = connect(scheduler, timeout) if isinstance(scheduler, str) else scheduler
    try:
        n = max(1, len(client.scheduler_info().get("workers", {})))
        _run_dask(study, points, _chunks(todo, n, chunk), client, on_rows)
    finally:
        if isinstance(scheduler, str):
            client.close()


def _fill_done(rows: list, points: list[dict], columns: list[str], done) -> None:
    """Put the rows of ``done`` (a DataFrame read back from ``--out``) at their points; others stay None.

    ``columns`` are the varied keys and the measures: ``done`` must have them all (and ``status``).
    """
    if done is None or len(done) == 0:
        return
    if any(k not in done.columns for k in (*columns, "status")):
        raise InputError("--resume", ", ".join(map(str, done.columns)), "a file of this sweep (its varied keys, "
                         "measures and status)")
    keys = list(points[0]) if points else []
    measures = [c for c in columns if c not in keys]
    have = {}
    for rec in done.to_dict("records"):
        if str(rec.get("message") or "").startswith(LOST):
            continue  # lost with its worker, not the point's own failure: computed again
        if rec.get("status") == "ok" and not all(_readable(rec.get(m)) for m in measures):
            continue  # a cell that is no measure's value (a damaged or edited file): computed again
        if rec.get("status") in STATUSES:
            have[point_key(rec, keys)] = {k: (None if _missing(v) else v) for k, v in rec.items()}
    for i, p in enumerate(points):
        rec = have.get(point_key(p, keys))
        if rec is not None:
            rows[i] = {**rec, **p, "message": rec.get("message") or ""}


def _readable(v) -> bool:
    """True for a measure's cell as a file gives it back: a number, a flag, or empty."""
    if v is None or isinstance(v, (bool, int, float, np.bool_, np.number)):
        return True
    text = str(v).strip()
    if text in ("", "True", "False", "true", "false"):
        return True
    try:
        float(text)
    except ValueError:
        return False
    return True


def _missing(v) -> bool:
    return isinstance(v, float) and math.isnan(v)


def write_rows(table: pd.DataFrame, path: str) -> None:
    """Write the rows to ``path`` (.csv, .json or .parquet), atomically (a reader never sees half a file)."""
    ext = os.path.splitext(path)[1].lower()
    tmp = f"{path}.part{os.getpid()}"
    if ext == ".csv":
        table.to_csv(tmp, index=False)
    elif ext == ".json":
        table.to_json(tmp, orient="records", indent=1)
    elif ext == ".parquet":
        table.astype({c: object for c in table.columns if table[c].dtype == object}).to_parquet(tmp, index=False)
    else:
        raise InputError("--out", path, "a path ending in " + ", ".join(OUT_FORMATS))
    os.replace(tmp, path)


def fingerprint(base: Settings, keys: Sequence[str], measures: Sequence[str]) -> dict:
    """What a sweep's rows depend on besides their points: the base settings (the varied keys left out), the
    varied keys, the measures and the version of fbr."""
    from fbr_core import __version__

    return {"base": {k: v for k, v in base.to_dict().items() if k not in set(keys)}, "varied": list(keys),
            "measures": list(measures), "version": __version__}


def fingerprint_path(path: str) -> str:
    """The file beside a sweep's ``--out`` that holds its :func:`fingerprint`."""
    return path + ".fbr.json"


def write_fingerprint(path: str, fp: dict) -> None:
    """Write ``fp`` beside ``path`` (atomically)."""
    tmp = f"{fingerprint_path(path)}.part{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(fp, fh, indent=1, sort_keys=True)
    os.replace(tmp, fingerprint_path(path))


def check_resume(path: str, fp: dict) -> None:
    """Refuse to resume ``path`` unless it was computed with the same :func:`fingerprint` (one line naming what
    differs); a sweep file that does not exist yet is a fresh start."""
    side = fingerprint_path(path)
    if not os.path.exists(path) and not os.path.exists(side):
        return
    try:
        with open(side, encoding="utf-8") as fh:
            old = json.load(fh)
    except (OSError, ValueError):
        raise InputError("--resume", path, f"a sweep file with its fingerprint beside it ({side} is missing or "
                         "unreadable, so what its rows were computed with is unknown); run without --resume") from None
    diffs = []
    for key in ("varied", "measures", "version"):
        if old.get(key) != fp[key]:
            diffs.append(f"{key} {old.get(key)} (now {fp[key]})")
    was, now = old.get("base", {}), fp["base"]
    for k in sorted(set(was) | set(now)):
        if was.get(k) != now.get(k):
            diffs.append(f"{k}={was.get(k)!r} (now {now.get(k)!r})")
    if diffs:
        shown = "; ".join(diffs[:4]) + (f"; and {len(diffs) - 4} more" if len(diffs) > 4 else "")
        raise InputError("--resume", path, f"the same sweep, but its rows were computed with {shown}: run "
                         "without --resume, or with another --out")


def read_rows(path: str) -> pd.DataFrame:
    """The rows of a sweep file written by :func:`write_rows` (an empty table if it does not exist)."""
    import pandas as pd

    if not os.path.exists(path):
        return pd.DataFrame()
    ext = os.path.splitext(path)[1].lower()
    try:
        if ext == ".csv":
            return pd.read_csv(path, keep_default_na=False, na_values=[""])
        if ext == ".json":
            return pd.read_json(path, orient="records")
        return pd.read_parquet(path)
    except Exception as exc:  # a damaged file is refused with its reason
        raise InputError("--resume", path, f"a readable sweep file ({type(exc).__name__})") from None


def _plot_values(table, measure: str) -> np.ndarray:
    """The measure's column as floats (a flag as 0/1, a missing value as NaN)."""
    return np.array([float(v) if isinstance(v, (bool, np.bool_, int, float, np.number)) else np.nan
                     for v in table[measure]], float)


def write_plot(table, keys: Sequence[str], measure: str, path: str, base: Settings | None = None,
               sampled: bool = False) -> None:
    """A self-contained Bokeh chart of one measure: heat map (two keys), line (one key) or histogram (samples).

    Parameters
    ----------
    table : DataFrame
        The rows of :func:`sweep`.
    keys : sequence of str
        The varied keys (the first two are drawn).
    measure : str
        The column drawn (a flag is drawn as 0/1; refused and failed points are blank).
    path : str
        The HTML file written (opens offline).
    base : Settings or None
        The base settings; its point is marked on a heat map.
    sampled : bool
        The points are samples: a histogram of the measure.
    """
    from bokeh.models import ColorBar, ColumnDataSource, HoverTool, LinearColorMapper
    from bokeh.plotting import figure

    from fbr_core.studies.pages import write_page

    values = _plot_values(table, measure)
    title = f"fbr sweep: {measure}"
    if sampled or len(keys) == 1:
        fig = figure(title=title, width=760, height=480, tools="pan,wheel_zoom,box_zoom,reset,save")
        if sampled:
            counts, edges = np.histogram(values[np.isfinite(values)], bins=30)
            fig.quad(left=edges[:-1], right=edges[1:], bottom=0, top=counts)
            fig.xaxis.axis_label, fig.yaxis.axis_label = measure, "points"
        else:
            x = np.asarray(table[keys[0]], float)
            fig.line(x, values, line_width=2)
            fig.scatter(x, values, size=6)
            fig.xaxis.axis_label, fig.yaxis.axis_label = keys[0], measure
        write_page(fig, title, path)
        return
    kx, ky = keys[0], keys[1]
    xs, ys = [_label(v) for v in table[kx]], [_label(v) for v in table[ky]]
    fx, fy = list(dict.fromkeys(xs)), list(dict.fromkeys(ys))
    finite = values[np.isfinite(values)]
    mapper = LinearColorMapper(palette="Viridis256", low=float(finite.min()) if finite.size else 0.0,
                               high=float(finite.max()) if finite.size else 1.0, nan_color="lightgrey")
    src = ColumnDataSource({"x": xs, "y": ys, "v": values, "status": list(table["status"])})
    fig = figure(title=f"{title} (grey: refused or failed)", x_range=fx, y_range=fy, width=760, height=620,
                 x_axis_label=kx, y_axis_label=ky, tools="hover,save,reset")
    fig.rect("x", "y", 1, 1, source=src, fill_color={"field": "v", "transform": mapper}, line_color=None)
    fig.add_layout(ColorBar(color_mapper=mapper, title=measure), "right")
    fig.select_one(HoverTool).tooltips = [(kx, "@x"), (ky, "@y"), (measure, "@v"), ("status", "@status")]
    fig.xaxis.major_label_orientation = 0.9
    if base is not None:
        near = [_nearest(f, getattr(base, k)) for f, k in ((fx, kx), (fy, ky))]
        if None not in near:
            fig.scatter([near[0]], [near[1]], marker="x", size=18, color="red", line_width=3,
                        legend_label="the base settings")
    write_page(fig, title, path)


def _label(value) -> str:
    """A grid value as an axis label (a number with 6 significant digits)."""
    if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
        return f"{float(value):.6g}"
    return str(value)


def _nearest(factors: list[str], value):
    """The factor nearest to ``value`` (a number), or the equal one (a word); None when there is none."""
    try:
        nums = np.array([float(f) for f in factors])
        return factors[int(np.argmin(np.abs(nums - float(value))))]
    except (TypeError, ValueError):
        return str(value) if str(value) in factors else None
