"""The ``fbr`` command.

Exit codes: 0 success; 2 bad input (one line on stderr naming the key, the
value and what is allowed); 3 numerical failure (one line saying what
happened and what to change).  No traceback is ever printed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings

import numpy as np

from fbr_core.cli_data import add_data_arguments, add_fit_parser, cmd_fit, log_of
from fbr_core.cli_benchmark import add_benchmark_parser, cmd_benchmark
from fbr_core.cli_model import add_model_parser
from fbr_core.control.base import CONTROLLERS
from fbr_core.data.driven import run_on_log
from fbr_core.errors import InputError, SimulationError, SteadyStateError
from fbr_core.experiment.runner import run, spectrum_of
from fbr_core.experiment.scenarios import SCENARIOS, scenario_settings
from fbr_core.experiment.settings import (FIELDS, GROUP_ORDER, Settings, check_read_keys, parse_assignment,
                                         settings_from_json, spec_of)
from fbr_core.experiment.verdicts import assess
from fbr_core.model.base import MODELS
from fbr_core.model.files import loaded_model
from fbr_core.plugins import load_plugins
from fbr_core.spatial.base import SCHEMES
from fbr_core.spatial.collocation import Collocation, ElementCollocation
from fbr_core.studies import bench as wp
from fbr_core.studies.reproduce import STAGES as REPRODUCE_STAGES
from fbr_core.studies.reproduce import reproduce
from fbr_core.studies.sweep import (
    DEFAULT_MEASURES,
    check_grid,
    check_scheduler_address,
    check_resume,
    fingerprint,
    OUT_FORMATS,
    cell_measures,
    parse_spec,
    points_of,
    read_rows,
    sweep,
    sweep_measures,
    write_fingerprint,
    write_plot,
    write_rows,
)

__all__ = ["main", "SPECTRUM_MAX_STATES"]

EXIT_OK, EXIT_INPUT, EXIT_NUMERICAL = 0, 2, 3


class _InputExit(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, no usage dump
        raise _InputExit(f"{self.prog}: {message}")


def _settings(args):
    overrides = {}
    for item in args.set or []:
        key, value = parse_assignment(item)
        overrides[key] = value
    if getattr(args, "scenario", None):
        base = scenario_settings(args.scenario)
    else:
        base = Settings()
    if getattr(args, "settings", None):
        base = settings_from_json(_read_settings_file(args.settings), base, source=args.settings)
    s = Settings.from_mapping(overrides, base) if overrides else base
    check_read_keys(s, overrides)
    model = loaded_model(s.model)
    for warning in model.warnings if model is not None else ():
        print(f"fbr: warning: {model.reference}: {warning}", file=sys.stderr)
    return s


#: largest settings file read, bytes
MAX_SETTINGS_BYTES = 1_000_000


def _read_settings_file(path: str) -> str:
    """The text of a settings file: UTF-8 (a byte-order mark is accepted), at most 1 MB."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_SETTINGS_BYTES + 1)
    except OSError as exc:
        raise InputError("--settings", path, f"a readable JSON file ({exc.strerror})") from None
    if len(raw) > MAX_SETTINGS_BYTES:
        raise InputError("--settings", path, "a settings file of at most 1 MB")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError("--settings", path, f"a UTF-8 text file (byte {exc.start} is not UTF-8)") from None


def _cmd_collocation(args):
    from_field = {key: spec_of(key).coerce(value) for key, value in
                  (("p", args.p), ("alpha", args.alpha), ("beta", args.beta), ("H", args.height),
                   ("elements", args.elements))}
    SCHEMES["collocation"].rules(from_field)
    if from_field["elements"] > 1:
        _print_elements(ElementCollocation(**from_field), args.json)
        return
    del from_field["elements"]
    c = Collocation(**from_field)
    if args.json:
        print(json.dumps({"p": c.p, "alpha": c.alpha, "beta": c.beta, "H": c.H,
                          "nodes": c.nodes.tolist(), "B": c.B.tolist()}))
        return
    print(f"# {c.label}, H = {c.H:g} m")
    print("# nodes z_0 .. z_{p+1} (m)")
    print(" ".join(f"{z:.5f}" for z in c.nodes))
    print("# b_ij (1/m): rows i = 1..p+1, columns j = 0..p+1")
    for row in c.B:
        print(" ".join(f"{b:11.5f}" for b in row))


def _print_elements(c, as_json: bool):
    """``fbr collocation --elements E`` (E > 1): the nodes, each element's span and nodes, its b_ij."""
    if as_json:
        print(json.dumps({"p": c.p, "alpha": c.alpha, "beta": c.beta, "H": c.H, "elements": c.elements,
                          "nodes": c.nodes.tolist(), "element_nodes": c.element_nodes.tolist(), "B": c.B.tolist()}))
        return
    print(f"# {c.label}, H = {c.H:g} m, element length h = {c.h:g} m")
    print("# nodes z_0 .. z_M (m): the inlet, then each element's p interior nodes and its right end")
    print(" ".join(f"{z:.5f}" for z in c.nodes))
    print("# element e: its nodes (m), the left end first (the upstream element's right end)")
    for e, zs in enumerate(c.element_nodes, start=1):
        print(f"{e:4d} " + " ".join(f"{z:.5f}" for z in zs))
    print("# b_ij of every element (1/m): rows i = 1..p+1, columns j = 0..p+1 (j = 0: the element's inlet)")
    for row in c.B:
        print(" ".join(f"{b:11.5f}" for b in row))


def _write(text: str, out: str):
    if out == "-":
        sys.stdout.write(text)
        return
    try:
        with open(out, "w", encoding="utf-8") as fh:
            fh.write(text)
    except OSError as exc:
        raise InputError("--out", out, f"a file that can be written ({exc.strerror})") from None


def check_writable(flag: str, path: str) -> None:
    """Refuse, before any computing, a ``path`` that is a directory or a device or cannot be created.

    The file is opened for appending (and removed again when this made it),
    so a folder that looks writable but is not (``/proc``) is found out now.
    """
    if os.path.isdir(path) or (os.path.exists(path) and not os.path.isfile(path)):
        raise InputError(flag, path, "a regular file (this is a directory or a device)")
    existed = os.path.exists(path)
    try:
        with open(path, "a", encoding="utf-8"):
            pass
    except OSError as exc:
        raise InputError(flag, path, f"a file in an existing, writable directory ({exc.strerror})") from None
    if not existed:
        os.remove(path)


def _check_out(out: str):
    """Refuse, before any computing, an --out that cannot be written."""
    if out == "-":
        return
    ext = os.path.splitext(out)[1].lower()
    if ext not in (".csv", ".json"):
        raise InputError("--out", out, "a path ending in .csv or .json, or - for CSV on stdout")
    if os.path.islink(out) and not os.path.exists(out):
        raise InputError("--out", out, "a file path, not a symbolic link to nothing")
    if os.path.exists(out) and not os.path.isfile(out):
        raise InputError("--out", out, "a regular file (this is a directory or a device)")
    folder = os.path.dirname(os.path.abspath(out))
    unwritable = os.path.exists(out) and not os.access(out, os.W_OK)
    if not os.path.isdir(folder) or not os.access(folder, os.W_OK) or unwritable:
        raise InputError("--out", out, "a file in an existing, writable directory")
    check_writable("--out", out)


def _cmd_simulate(args):
    s = _settings(args)
    if args.repeat < 1 or args.repeat > 10000:
        raise InputError("--repeat", args.repeat, "an integer from 1 to 10000")
    _check_out(args.out)
    log = log_of(args) if args.data else None
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        res = run(s) if log is None else run_on_log(s, log, args.interp).result
        times.append(time.perf_counter() - t0)
    if not res.is_finite():
        raise SimulationError(f"{res.label}: the solution is not finite; choose a stable discretisation")
    if args.repeat > 1:
        print(f"fbr simulate: {args.repeat} runs, median {1e3 * float(np.median(times)):.2f} ms, "
              f"min {1e3 * min(times):.2f} ms", file=sys.stderr)
    ext = os.path.splitext(args.out)[1].lower()
    _write(res.to_json() + "\n" if ext == ".json" else res.to_csv(), args.out)


def _cmd_spectrum(args):
    s = _settings(args)
    sp_ = spectrum_of(s)
    payload = {
        "label": sp_.label,
        "max_real": sp_.max_real,
        "stable": sp_.stable,
        "eigenvalues": [[float(e.real), float(e.imag)] for e in sorted(sp_.eigenvalues, key=lambda e: -e.real)],
    }
    lines = [sp_.verdict]
    lines += _control_verdicts(s, payload)
    if args.json:
        print(json.dumps(payload))
    else:
        print("\n".join(lines))


#: largest state count for which ``fbr spectrum`` solves the dense zero-dynamics and closed-loop eigenproblems
#: (the dashboard, which must answer within a second, uses experiment.verdicts.DENSE_LIMIT = 1000; a command
#: line user asked for this one answer and may wait the tens of seconds a 3000-state problem takes)
SPECTRUM_MAX_STATES = 3000


def _reraise(exc: BaseException):
    """``describe`` for :func:`assess`: the CLI reports a failed verdict as its exit code, not as a message."""
    raise exc


def _control_verdicts(s, payload: dict) -> list:
    """Add the zero-dynamics and (with a controller) closed-loop verdicts to ``payload``; return text lines.

    The verdicts are :func:`fbr_core.experiment.verdicts.assess`'s, for the
    settings' own controller; a verdict refused for its size is reported
    with None in the JSON.
    """
    spec = CONTROLLERS[s.controller]
    loops = (s.controller,) if spec.linearised is not None else ()
    v = assess(s, controllers=loops, max_states=SPECTRUM_MAX_STATES, describe=_reraise)
    lines = []
    zd = v.zero_dynamics
    if isinstance(zd, str):  # refused for its size (a failure was raised)
        payload["zero_dynamics_max_real"] = None
        payload["minimum_phase"] = None
        lines.append(f"zero dynamics not computed: more than {SPECTRUM_MAX_STATES} states")
    else:
        payload["zero_dynamics_max_real"] = zd.max_real
        payload["minimum_phase"] = zd.minimum_phase
        lines.append(zd.verdict)
    if spec.closed_loop:
        lines += _closed_loop_lines(s, v, payload)
    return lines


def _closed_loop_lines(s, v, payload: dict) -> list:
    """The closed-loop verdicts of the settings' controller (before and after the disturbance)."""
    cl = v.closed_loop.get(s.controller)
    if cl is None or isinstance(cl, str):
        payload["closed_loop_max_real"] = None
        payload["closed_loop_stable"] = None
        if cl is None:
            return [f"closed loop ({s.controller}): not computed, the controller gives no linearisation"]
        return [f"closed loop not computed: the plant has more than {SPECTRUM_MAX_STATES} states"]
    payload["closed_loop_max_real"] = cl.max_real
    payload["closed_loop_stable"] = cl.stable
    how = s.controller + (f", Ts = {s.Ts:g} h" if s.Ts > 0 else ", continuous")
    lines = [f"closed loop ({how}): {'stable' if cl.stable else 'UNSTABLE'} (max Re lambda = {cl.max_real:.4g} 1/h)"]
    if s.controller in v.closed_loop_after:
        after, ca = v.closed_loop_after[s.controller]
        payload["closed_loop_after_max_real"] = ca.max_real
        payload["closed_loop_after_stable"] = ca.stable
        lines.append(f"closed loop after the disturbance (Sin = {after.Sin0:g} g/l, S* = {after.S_star0:.4g} "
                     f"g/l): {'stable' if ca.stable else 'UNSTABLE'} (max Re lambda = {ca.max_real:.4g} 1/h)")
    return lines


def _cmd_bench(args):
    methods = tuple(args.method) if args.method else None
    if args.plot is not None:
        if not args.plot.lower().endswith(".html"):
            raise InputError("--plot", args.plot, "a path ending in .html")
        folder = os.path.dirname(os.path.abspath(args.plot))
        if not os.path.isdir(folder) or not os.access(folder, os.W_OK):
            raise InputError("--plot", args.plot, "a file in an existing, writable directory")
        check_writable("--plot", args.plot)
    cases = wp.quick_cases(methods) if args.quick else wp.all_cases(methods)
    overrides = dict(parse_assignment(item) for item in args.set or [])
    base = wp.check_base(Settings.from_mapping(overrides, wp.base_settings()))
    note = wp.reference_note(base)  # the reference first (Dax > 0: seconds), before the bar starts

    bar = _bar(args, len(cases), "fbr bench", "row")

    def progress(row):
        if args.verbose:
            bar.write(wp.rows_to_table([row]).splitlines()[1], file=sys.stderr)
        bar.update(1)

    try:
        rows = wp.bench(cases, repeats=args.repeats, base=base, progress=progress)
    finally:
        bar.close()
    if args.plot is not None:
        wp.write_plot(rows, args.plot, title=wp.title_of(base))
    if args.json:
        print(wp.rows_to_json(rows))
    else:
        sys.stdout.write(wp.rows_to_table(rows, note))


def _cmd_reproduce(args):
    if args.N < 10 or args.N > 5000:
        raise InputError("--faithful-N", args.N, "an integer from 10 to 5000")
    bar = _bar(args, len(REPRODUCE_STAGES), "fbr reproduce", "stage")

    def progress(stage):
        if stage != REPRODUCE_STAGES[0]:
            bar.update(1)
        bar.set_postfix_str(stage)

    try:
        reproduce(args.out, faithful_N=args.N, progress=progress)
    finally:
        bar.close()
    print(os.path.join(args.out, "summary.md"))


def _bar(args, total: int, desc: str, unit: str):
    """The progress bar of a long command on stderr (points done, rate, time left); off with --quiet."""
    from tqdm import tqdm  # imported by the long commands only

    return tqdm(total=total, file=sys.stderr, disable=args.quiet, unit=unit, desc=desc, dynamic_ncols=True)


def _vary_axes(args) -> list:
    """The axes of the ``--vary KEY=SPEC`` arguments (InputError for a bad one)."""
    axes = []
    for item in args.vary or []:
        key, sep, spec = item.partition("=")
        if not sep or not key.strip():
            raise InputError("--vary", item, "KEY=SPEC, e.g. --vary lam=0.5:5:10 or --vary p=3,4,5")
        axes.append(parse_spec(key.strip(), spec.strip(), sampled=args.samples is not None))
    if not axes:
        raise InputError("--vary", "", "at least one KEY=SPEC")
    return axes


def _check_sweep_args(args) -> None:
    """Refuse, before computing, a bad --out, --samples, --workers, --plot, --timeout, or --workers and --scheduler."""
    out = args.out
    if os.path.splitext(out)[1].lower() not in OUT_FORMATS:
        raise InputError("--out", out, "a path ending in " + ", ".join(OUT_FORMATS))
    if os.path.exists(out) and not os.path.isfile(out):
        raise InputError("--out", out, "a regular file (this is a directory or a device)")
    folder = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(folder) or not os.access(folder, os.W_OK):
        raise InputError("--out", out, "a file in an existing, writable directory")
    if args.samples is not None and not 1 <= args.samples <= 1_000_000:
        raise InputError("--samples", args.samples, "an integer from 1 to 1000000")
    if args.workers is not None and not 1 <= args.workers <= 4096:
        raise InputError("--workers", args.workers, "an integer from 1 to 4096")
    if args.plot is not None and (not args.plot.lower().endswith(".html")
                                  or not os.access(os.path.dirname(os.path.abspath(args.plot)) or ".", os.W_OK)):
        raise InputError("--plot", args.plot, "a path ending in .html in an existing, writable directory")
    if args.plot is not None:
        check_writable("--plot", args.plot)
    check_writable("--out", out)
    if not 0 < args.timeout <= 600:
        raise InputError("--timeout", args.timeout, "a number of seconds > 0 and <= 600")
    if args.workers is not None and args.scheduler is not None:
        raise InputError("--workers", args.workers, "absent with --scheduler (the cluster's workers are used)")
    if args.scheduler is not None:
        check_scheduler_address(args.scheduler)


#: shortest interval between two saves of a sweep's rows, s
CHECKPOINT_SECONDS = 0.5


def _sweep_progress(args, total: int):
    """(progress, checkpoint, close): the stderr bar and the throttled writes of the rows done so far."""
    bar = _bar(args, total, "fbr sweep", "pt")
    failures = [0]
    last, spent = [0.0], [0.0]

    def progress(rows):
        failures[0] += sum(r["status"] != "ok" for r in rows)
        bar.set_postfix(failed=failures[0], refresh=False)
        bar.update(len(rows))

    def checkpoint(rows_so_far):
        # the file is rewritten whole: at most every 0.5 s, and then spaced so that writing takes <= 1/10 of
        # the time (a million rows take seconds to write; the sweep's throughput stays flat)
        if time.monotonic() - last[0] >= max(CHECKPOINT_SECONDS, 10.0 * spent[0]):
            t0 = time.monotonic()
            write_rows(rows_so_far(), args.out)
            last[0] = time.monotonic()
            spent[0] = last[0] - t0

    return progress, checkpoint, bar.close


def _cmd_sweep(args):
    s = _settings(args)
    axes = _vary_axes(args)
    measures = sweep_measures(args.measures if args.measures is not None else DEFAULT_MEASURES)
    _check_sweep_args(args)
    plotted = args.plot_measure or measures[0]
    if plotted not in measures:
        raise InputError("--plot-measure", plotted, "one of the sweep's measures: " + ", ".join(measures))
    total = len(points_of(axes, args.samples, args.seed))
    fp = fingerprint(s, [a.key for a in axes], measures)
    if args.resume:
        check_resume(args.out, fp)
    done = read_rows(args.out) if args.resume else None
    write_fingerprint(args.out, fp)
    progress, checkpoint, close = _sweep_progress(args, total)
    try:
        table = sweep(s, axes, measures, samples=args.samples, seed=args.seed, workers=args.workers,
                      scheduler=args.scheduler, done=done, progress=progress, checkpoint=checkpoint,
                      timeout=args.timeout)
    finally:
        close()
    write_rows(table, args.out)
    if args.plot is not None:
        write_plot(table, [a.key for a in axes], plotted, args.plot, base=s, sampled=args.samples is not None)
    if not args.quiet:
        counts = table["status"].value_counts().to_dict()
        print(f"fbr sweep: {len(table)} points ({', '.join(f'{n} {k}' for k, n in counts.items())}; "
              f"{table.attrs['computed']} computed) -> {args.out}", file=sys.stderr)


def _cmd_tune(args):
    from fbr_core.studies.tune import MAX_TUNE_POINTS, check_tuned_keys, tune

    s = _settings(args)
    axes = _vary_axes(args) if args.vary else None
    if args.grid < 2 or args.grid > 40:
        raise InputError("--grid", args.grid, "an integer from 2 to 40")
    if args.refine < 0 or args.refine > 500:
        raise InputError("--refine", args.refine, "an integer from 0 to 500")
    if axes:
        check_tuned_keys(args.controller or s.controller, [a.key for a in axes], args.any_key)
        check_grid(axes, MAX_TUNE_POINTS)  # before the bar: a refusal is the one line printed
    bar = _bar(args, None, "fbr tune", "run")
    try:
        result = tune(s, controller=args.controller, vary=axes, n=args.grid, refine=args.refine,
                      workers=args.workers, progress=lambda rows: bar.update(len(rows)), any_key=args.any_key)
    finally:
        bar.close()
    if result.best is None:
        raise SimulationError(f"no tuning of the {result.grid_points}-point grid is stable on the plant and on the "
                              "controller's model; widen the grid (--vary) or choose another controller")
    if args.json:
        print(json.dumps(result.to_dict()))
        return
    sets = " ".join(f"--set {k}={v:.4g}" for k, v in result.best.items())
    print(f"--set controller={result.controller} {sets}")
    print(f"IAE after the disturbance {result.iae_after:.4g} g h/l, largest deviation {result.max_dev_after:.4g} g/l "
          f"(on plant={s.plant}); {result.stable_points} of {result.grid_points} grid points stable on plant and "
          f"model, {result.simulations} closed-loop runs, {result.seconds:.1f} s")


def _add_tune_parser(sub, keys: dict) -> None:
    """The ``fbr tune`` subcommand."""
    tu = sub.add_parser("tune", help="the best IAE after the disturbance among tunings stable on plant and model",
                        **keys)
    _add_settings_arguments(tu, "the experiment (its plant, Ts, disturbance)")
    tu.add_argument("--controller", help="the controller to tune (default: the settings' controller)")
    tu.add_argument("--vary", action="append", metavar="KEY=SPEC",
                    help="a tuned key and its grid, as for fbr sweep (default: the controller's fields, log-spaced)")
    tu.add_argument("--any-key", action="store_true",
                    help="allow --vary to name settings that are not the controller's own (e.g. Ts)")
    tu.add_argument("--grid", type=int, default=8, help="values per key of the default grid (default 8)")
    tu.add_argument("--refine", type=int, default=30,
                    help="closed-loop runs of the Nelder-Mead refinement at most (default 30; 0: the grid only)")
    tu.add_argument("--workers", type=int, help="local processes for the grid's runs (default: every core)")
    tu.add_argument("--json", action="store_true", help="the result as JSON")
    tu.add_argument("--quiet", action="store_true", help="no progress bar")
    tu.set_defaults(func=_cmd_tune, samples=None)


def _add_sweep_parser(sub, keys: dict) -> None:
    """The ``fbr sweep`` subcommand."""
    sw = sub.add_parser("sweep", help="measures of a grid or a sample of settings, on local cores or a Dask cluster",
                        **keys)
    _add_settings_arguments(sw, "the base experiment")
    sw.add_argument("--vary", action="append", metavar="KEY=SPEC",
                    help="a varied key (repeatable: full grid): a:b:n, a:b:n:log or v1,v2,...; with --samples a:b "
                    "or a:b:log")
    sw.add_argument("--samples", type=int, help="draw N seeded points (uniform, log-uniform with :log) instead")
    sw.add_argument("--seed", type=int, default=0, help="seed of --samples (default 0)")
    sw.add_argument("--measures", metavar="M1,M2,...",
                    help=f"measures (default {','.join(DEFAULT_MEASURES)}): "
                    + ", ".join(cell_measures()))
    sw.add_argument("--workers", type=int, help="local processes (default: every core)")
    sw.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="a running dask scheduler instead")
    sw.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the scheduler (default 5)")
    sw.add_argument("--resume", action="store_true", help="compute only the points missing from --out")
    sw.add_argument("--out", required=True, help="output file: .csv, .json or .parquet")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.add_argument("--plot", metavar="FILE.html", help="write a chart (heat map for two keys, lines for one, "
                    "histogram for --samples; Bokeh, opens offline)")
    sw.add_argument("--plot-measure", metavar="M", help="the measure drawn by --plot (default: the first)")
    sw.set_defaults(func=_cmd_sweep)


def _keys_help() -> str:
    """The settings keys of ``--set``, by group, then each model preset's own, from the field table and MODELS."""
    preset_keys = {k for spec in MODELS.values() for k in spec.keys}
    canonical = {g.lower(): g for g in GROUP_ORDER}
    groups: dict = {}
    for f in FIELDS:
        if f.key in preset_keys:
            continue
        word = f"{f.key}={'|'.join(f.choices)}" if f.kind == "choice" else f.key
        if f.key == "model":
            word += "|file:PATH (a model file, e.g. models/tfbbr.toml; its parameters become keys)"
        groups.setdefault(canonical.get(f.group.lower(), f.group or "Other"), []).append(word)
    lines = [f"  {g}: {' '.join(words)}" for g, words in groups.items()]
    lines += [f"  model={spec.name}: {' '.join(spec.keys)}" for spec in MODELS.values()]
    return "settings keys (--set KEY=VALUE):\n" + "\n".join(lines)


def _add_settings_arguments(parser, scenario_help: str) -> None:
    """--scenario, --set and --settings, shared by simulate and spectrum."""
    parser.add_argument("--scenario", help=f"{scenario_help}: one of {', '.join(SCENARIOS)}")
    parser.add_argument("--set", action="append", metavar="KEY=VALUE",
                        help="override a setting (repeatable); the keys are listed below")
    parser.add_argument("--settings", metavar="FILE.json",
                        help="settings file (JSON object of KEY: VALUE), e.g. from the dashboard")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="fbr", description="Fixed-bed bioreactor models: collocation, simulation, spectra.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    keys = dict(epilog=_keys_help(), formatter_class=argparse.RawDescriptionHelpFormatter)

    c = sub.add_parser("collocation", help="collocation nodes and the b_ij matrix")
    c.add_argument("--p", type=int, default=4, help="interior points (>= 1)")
    c.add_argument("--alpha", type=float, default=0.0, help="Jacobi alpha (> -1)")
    c.add_argument("--beta", type=float, default=4.0, help="Jacobi beta (> -1)")
    c.add_argument("--height", type=float, default=1.0, help="bed height H, m (> 0)")
    c.add_argument("--elements", default="1", help="finite elements E (>= 1; 1: the global collocation)")
    c.add_argument("--json", action="store_true", help="JSON with keys nodes and B")
    c.set_defaults(func=_cmd_collocation)

    s = sub.add_parser("simulate", help="one simulation run", **keys)
    _add_settings_arguments(s, "a named experiment")
    s.add_argument("--out", default="-", help="output file (.csv or .json) or - for CSV on stdout")
    s.add_argument("--repeat", type=int, default=1, help="run N times (timing); writes the last")
    add_data_arguments(s)
    s.set_defaults(func=_cmd_simulate)

    sp_ = sub.add_parser("spectrum", help="stability of the discretised system at its steady state", **keys)
    _add_settings_arguments(sp_, "a named experiment")
    sp_.add_argument("--json", action="store_true", help="JSON with max_real (1/h) and stable")
    sp_.set_defaults(func=_cmd_spectrum)

    b = sub.add_parser("bench", help="work-precision study of the Figs 3-4 experiment (error vs seconds)")
    b.add_argument("--json", action="store_true", help="JSON list of rows (method p alpha beta N error seconds stable)")
    b.add_argument("--plot", metavar="FILE.html", help="write the work-precision chart (Bokeh, opens offline)")
    b.add_argument("--quick", action="store_true", help="a fast subset of the rows")
    b.add_argument("--method", action="append", choices=SCHEMES.names(lambda spec: spec.ode),
                   help="only this method (repeatable)")
    b.add_argument("--repeats", type=int, default=3, help="timed runs per row after one warm-up (default 3)")
    b.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="a setting of the experiment over scenario fig3 (repeatable), e.g. Dax=0.01: with Dax > 0 the "
                   "reference is upwind2 Richardson-extrapolated")
    b.add_argument("--verbose", action="store_true", help="print each row to stderr as it finishes")
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    b.set_defaults(func=_cmd_bench)

    rp = sub.add_parser("reproduce", help="the paper's Figs 3-9 as HTML pages + CSV, and summary.md")
    rp.add_argument("--out", required=True, help="output directory (created if missing)")
    rp.add_argument("--faithful-N", dest="N", type=int, default=400,
                    help="grid of the faithful upwind2 plant the closed loops are also run on")
    rp.add_argument("--quiet", action="store_true", help="no progress bar")
    rp.set_defaults(func=_cmd_reproduce)
    _add_sweep_parser(sub, keys)
    _add_tune_parser(sub, keys)
    add_fit_parser(sub, keys, _add_settings_arguments, run=lambda args: cmd_fit(args, _settings, _bar))
    add_model_parser(sub, keys)
    add_benchmark_parser(sub, run=lambda args: cmd_benchmark(args, _bar))
    return p


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _load_plugins() -> None:
    """Load the installed plug-ins (``fbr.parts``) before the parser lists the parts; one line per failed one."""
    with warnings.catch_warnings():  # a plug-in's own import warnings are not messages for the user either
        warnings.simplefilter("ignore")
        load_plugins(on_failure=lambda message: print(f"fbr: warning: {message}", file=sys.stderr))


def main(argv=None) -> int:
    """Entry point of the ``fbr`` console script; returns the exit code."""
    try:
        _load_plugins()
        args = _parser().parse_args(argv)
        # numerical warnings (ill-conditioned steps, overflow in a diverging trial) are not messages for the
        # user: what matters is reported once, as the result or as the one-line error
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            args.func(args)
        return EXIT_OK
    except _InputExit as exc:
        print(_one_line(exc), file=sys.stderr)
        return EXIT_INPUT
    except InputError as exc:
        print(f"fbr: {_one_line(exc)}", file=sys.stderr)
        return EXIT_INPUT
    except (SimulationError, SteadyStateError, np.linalg.LinAlgError, FloatingPointError, OverflowError) as exc:
        print(f"fbr: numerical failure: {_one_line(exc)}", file=sys.stderr)
        return EXIT_NUMERICAL
    except ValueError as exc:  # raised inside a computation (SciPy, NumPy): the settings were valid
        print(f"fbr: numerical failure: the computation failed ({_one_line(exc)}); the settings are valid but "
              "this case could not be computed: change the model or the discretisation", file=sys.stderr)
        return EXIT_NUMERICAL
    except BrokenPipeError:
        return EXIT_OK
    except KeyboardInterrupt as exc:
        print(str(exc) or "fbr: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # the promise is: never a traceback
        print(f"fbr: internal error ({type(exc).__name__}): {_one_line(exc)}", file=sys.stderr)
        return EXIT_NUMERICAL


if __name__ == "__main__":
    sys.exit(main())
