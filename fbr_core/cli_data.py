"""The command line's plant logs: ``--data LOG.csv --columns ...`` and ``fbr fit``.

``fbr simulate --data LOG.csv`` drives the run by the log's flow and inlet;
``fbr fit`` estimates model keys from the log's measured columns and
reports the estimates, their intervals and whether the log determines them.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys

from fbr_core.data.fit import (CORRELATED, FIT_DISCRETISATION, MAX_RELATIVE_STD, MAX_WORKERS, fit, fit_settings,
                               parse_sigma)
from fbr_core.data.log import INTERPOLATIONS, TIME_UNITS, guess_columns, log_headers, parse_columns, read_log_file
from fbr_core.errors import InputError
from fbr_core.experiment.settings import Settings

__all__ = ["add_data_arguments", "log_of", "add_fit_parser", "cmd_fit", "fit_table"]


def add_data_arguments(parser, required: bool = False) -> None:
    """--data, --columns, --time-unit and --interp."""
    parser.add_argument("--data", metavar="LOG.csv", required=required,
                        help="a plant log (CSV): its flow and inlet drive the run")
    parser.add_argument("--columns", metavar="t=H,F=H,Sin=H,S_out=H,S@z=H",
                        help="which header is which: t (time), F (m^3/h), Sin and S_out (g COD/l), S@z a probe at "
                        "depth z m (default: guessed from headers named t, F, Sin, S_out, S@z)")
    parser.add_argument("--time-unit", default="h", choices=tuple(TIME_UNITS), help="unit of the time column")
    parser.add_argument("--interp", default="linear", choices=INTERPOLATIONS,
                        help="the inputs between rows: linear (default) or held")


def log_of(args):
    """The log of ``--data`` read through ``--columns`` (or the columns guessed from its headers)."""
    if args.columns:
        columns = parse_columns(args.columns)
    else:
        columns = guess_columns(log_headers(_head(args.data)))
    return read_log_file(args.data, columns, args.time_unit)


def _head(path: str) -> str:
    try:
        with open(path, "rb") as fh:
            return fh.read(65536).decode("utf-8-sig", errors="replace")
    except OSError as exc:
        raise InputError("--data", path, f"a readable CSV file ({exc.strerror})") from None


def add_fit_parser(sub, keys: dict, add_settings_arguments, run) -> None:
    """The ``fbr fit`` subcommand; ``run(args)`` carries it out."""
    ft = sub.add_parser("fit", help="estimate model keys from a plant log, with intervals and identifiability",
                        **keys)
    add_settings_arguments(ft, "the start (its model, its discretisation)")
    add_data_arguments(ft, required=True)
    ft.add_argument("--fit", required=True, metavar="K1,K2,...", help="the model keys to estimate, e.g. mumax,Kc,kd")
    ft.add_argument("--sigma", metavar="NAME=S,...", help="σ of measured columns, g COD/l (default: estimated "
                    "from the residuals)")
    default = ",".join(f"{k}={v}" for k, v in FIT_DISCRETISATION.items())
    ft.add_argument("--discretisation", default=default, metavar="KEY=VALUE,...|settings",
                    help=f"the discretisation the fit runs on (default {default}: within 0.2 %% of the truth on a "
                    "log with moving inputs, where the paper's collocation is 33 %% off); 'settings': the settings' "
                    "own")
    ft.add_argument("--profile", action="store_true", help="also the profile-likelihood intervals")
    ft.add_argument("--workers", type=int, default=MAX_WORKERS,
                    help=f"processes for the sensitivities' runs (default {MAX_WORKERS}, every core; at most the "
                    "number of keys are used)")
    ft.add_argument("--json", action="store_true", help="the report as JSON")
    ft.add_argument("--out", metavar="FIT.json", help="also write the JSON report (loadable by --settings)")
    ft.add_argument("--quiet", action="store_true", help="no progress bar")
    ft.set_defaults(func=run)


def _check_json_out(out: str) -> None:
    if not out.lower().endswith(".json"):
        raise InputError("--out", out, "a path ending in .json")
    if os.path.exists(out) and not os.path.isfile(out):
        raise InputError("--out", out, "a regular file (this is a directory or a device)")
    folder = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(folder) or not os.access(folder, os.W_OK):
        raise InputError("--out", out, "a file in an existing, writable directory")


def _discretisation(text: str) -> dict:
    """``--discretisation``: ``settings`` (the settings' own) or ``KEY=VALUE,...`` of the scheme's keys."""
    if text.strip() == "settings":
        return {}
    out = {}
    for item in text.split(","):
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise InputError("--discretisation", text, "settings, or KEY=VALUE,... e.g. method=upwind2,N=50")
        out[key.strip()] = value.strip()
    return out


def cmd_fit(args, settings, bar) -> None:
    """Run ``fbr fit``: ``settings`` are the parsed start settings, ``bar`` the progress bar factory."""
    start = settings(args)
    s = fit_settings(start, _discretisation(args.discretisation))
    log = log_of(args)
    keys = [k.strip() for k in args.fit.split(",") if k.strip()]
    sigma = parse_sigma(args.sigma, tuple(log.measured))
    if args.out:
        _check_json_out(args.out)
    progress = bar(args, None, "fbr fit", "run")
    runs = [0]

    def count(n: int) -> None:
        progress.update(n - runs[0])
        runs[0] = n

    try:
        result = fit(s, log, keys, sigma=sigma, interp=args.interp, profile=args.profile, progress=count,
                     workers=args.workers)
    except KeyboardInterrupt:
        raise KeyboardInterrupt(f"fbr fit: stopped after {runs[0]} model runs; nothing written") from None
    finally:
        progress.close()
    # the fitted bed on the user's own discretisation: what --settings FIT.json gives every other command
    result = dataclasses.replace(result, settings=Settings.from_mapping(result.estimates, start))
    payload = result.to_dict()
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            json.dump(payload, fh, indent=1)
    if args.json:
        print(json.dumps(payload))
    else:
        sys.stdout.write(fit_table(result))


def fit_table(result) -> str:
    """The fit's report as text: one line per key, then σ and the residuals per column, then the warnings."""
    lines = [f"# fit on {result.label}: {sum(result.n_obs.values())} values, {result.runs} model runs, "
             f"{result.seconds:.1f} s{'; ' + result.message if result.message else ''}"]
    lines.append(f"{'key':<8} {'estimate':>11} {'std':>10} {'rel.std':>8}   {'95 % interval (Gauss-Newton)':<27}"
                 + ("   95 % interval (profile)" if result.profile_ci95 else "") + "   identifiable")
    for k in result.keys:
        lo, hi = result.ci95[k]
        row = (f"{k:<8} {result.estimates[k]:>11.5g} {result.std[k]:>10.3g} {100 * result.relative_std[k]:>7.1f}%"
               f"   [{lo:.5g}, {hi:.5g}]".ljust(30))
        if result.profile_ci95:
            plo, phi = result.profile_ci95[k]
            row += f"   [{plo:.5g}, {phi:.5g}]".ljust(28)
        row += "   yes" if result.identifiable[k] else f"   NO (relative std > {100 * MAX_RELATIVE_STD:.0f} %" + (
            " or the profile reaches a bound)" if result.profile_ci95 else ")")
        lines.append(row)
    for name in result.sigma:
        how = "given" if name in result.sigma_given else "estimated"
        lines.append(f"# {name}: {result.n_obs[name]} values, σ = {result.sigma[name]:.4g} g/l ({how}), RMS residual "
                     f"{result.rmse[name]:.4g} g/l, lag-1 autocorrelation {result.lag1[name]:.3f}")
    for a, b in result.correlated:
        i, j = result.keys.index(a), result.keys.index(b)
        c = result.correlation[i, j]
        lines.append(f"# warning: {a} and {b} are strongly correlated (|r| = {abs(c):.3f} > {CORRELATED})"
                     if c == c else f"# warning: {a} and {b} cannot be told apart by this log")
    lines.append("# settings with the estimates: " + " ".join(f"--set {k}={result.estimates[k]:.6g}"
                                                              for k in result.keys))
    return "\n".join(lines) + "\n"
