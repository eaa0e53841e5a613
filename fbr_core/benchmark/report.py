"""The benchmark's outputs from its runs: the ranking, a markdown table, a JSON file and an HTML report.

:func:`ranking` applies the protocol's overall score
(:func:`~fbr_core.benchmark.scores.overall`) to the runs of
:func:`~fbr_core.benchmark.run.run_cases`; :func:`markdown`, :func:`payload`
and :func:`write_html` write them.  Nothing here depends on where or when
the runs were made: a rerun writes the same files.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from fbr_core.benchmark import protocol as P
from fbr_core.benchmark.scores import SCORE_NAMES, SCORE_UNITS, normalised, overall
from fbr_core.errors import SimulationError

__all__ = ["ranking", "markdown", "payload", "write_html", "columns", "colors", "REFERENCE_COLOR"]

#: the report's colour of the benchmark's reference PI (the registered controllers have their own)
REFERENCE_COLOR = "#17becf"


def columns(results: Sequence[dict]) -> list[str]:
    """The ``scenario/plant`` columns of the runs, in their order."""
    return list(dict.fromkeys(f"{r['scenario']}/{r['plant']}" for r in results))


def colors(results: Sequence[dict]) -> dict:
    """The colour of each entry of the runs: the reference PI's own, else its controller's (CSS hex)."""
    from fbr_core.control.base import CONTROLLERS

    return {r["entry"]: REFERENCE_COLOR if r["entry"] == "pi_reference" else CONTROLLERS[r["controller"]].color
            for r in results}


def _iae(result: dict) -> float:
    return math.inf if result["status"] != "ok" else float(result["iae"])


def ranking(results: Sequence[dict]) -> list[dict]:
    """One row per entry, best first: its IAE ratio to the open loop per column, ``overall`` and ``vs_pi``.

    ``overall`` is the geometric mean of the ratios (inf when a run failed); ``vs_pi`` is it divided by the
    best PI entry's (None when no PI entry completed every run).  A failed open-loop run raises
    :class:`SimulationError`: nothing can be normalised.
    """
    cols = columns(results)
    by_entry: dict = {}
    for r in results:
        by_entry.setdefault(r["entry"], {})[f"{r['scenario']}/{r['plant']}"] = r
    if "open" not in by_entry:
        raise ValueError("the runs hold no open loop: the scores are normalised by it")
    opened = by_entry["open"]
    for col in cols:
        if opened[col]["status"] != "ok":
            raise SimulationError(f"the open loop failed on {col}: {opened[col]['message']}")
    iae_open = {c: float(opened[c]["iae"]) for c in cols}
    rows = []
    for name, runs in by_entry.items():
        ratios = normalised({c: _iae(runs[c]) for c in cols}, iae_open)
        failed = [c for c in cols if runs[c]["status"] != "ok"]
        rows.append({"entry": name, "controller": runs[cols[0]]["controller"], "params": runs[cols[0]]["params"],
                     "ratios": ratios, "overall": overall(ratios), "failed": failed})
    pis = [r["overall"] for r in rows if r["controller"] == "pi" and math.isfinite(r["overall"])]
    best_pi = min(pis) if pis else None
    for r in rows:
        r["vs_pi"] = r["overall"] / best_pi if best_pi is not None and math.isfinite(r["overall"]) else None
    rows.sort(key=lambda r: (r["overall"], r["entry"]))
    return rows


def _num(v, fmt: str = ".3g") -> str:
    if v is None:
        return "-"
    return "failed" if not math.isfinite(v) else format(v, fmt)


def _entry_lines(results: Sequence[dict], tuning: Sequence[dict]) -> list:
    seen = {r["entry"]: r for r in results}
    lines = ["", "## Entries", ""]
    for name, r in seen.items():
        params = ", ".join(f"{k} = {v:.4g}" for k, v in r["params"].items()) or "its registered defaults"
        lines.append(f"- {name}: controller {r['controller']}, {params}")
    for row in tuning:
        if row["best"] is None:
            lines.append(f"- {row['controller']}: no tuned entry: none of its {row['points']} grid points completed "
                         "the dry-weather run")
        else:
            lines.append(f"- {row['controller']}_tuned: the least IAE ({row['iae']:.4g} g h/l) of {row['completed']} "
                         f"completed of {row['points']} grid points on dry_weather/plug")
    return lines


def markdown(results: Sequence[dict], quick: bool = False, tuning: Sequence[dict] = ()) -> str:
    """The ranking, the entries and every run's scores as markdown (the protocol's version in the title).

    ``tuning`` are the summary rows of :func:`fbr_core.benchmark.tuning.tuned_entries` (``--tuned``).
    """
    cols, rows = columns(results), ranking(results)
    title = f"# Benchmark {P.VERSION}" + (" (--quick: coarse plant, shortened scenarios: not the protocol)"
                                         if quick else "")
    lines = [title, "", "IAE of S_out - S* over the scoring window divided by the open loop's (1: no better than "
             "F = F0; 0: perfect); overall: geometric mean over the columns; vs best PI: overall divided by the best "
             "PI entry's (< 1: better).", "",
             "| entry | " + " | ".join(cols) + " | overall | vs best PI |",
             "|---" * (len(cols) + 3) + "|"]
    for r in rows:
        lines.append(f"| {r['entry']} | " + " | ".join(_num(r["ratios"][c]) for c in cols)
                     + f" | {_num(r['overall'])} | {_num(r['vs_pi'])} |")
    lines += _entry_lines(results, tuning)
    lines += ["", "## Every run", "",
              "| entry | scenario | plant | " + " | ".join(f"{k} ({SCORE_UNITS[k]})" for k in SCORE_NAMES) + " |",
              "|---" * (len(SCORE_NAMES) + 3) + "|"]
    for r in results:
        vals = [_num(r[k], ".4g") if r["status"] == "ok" else "failed" for k in SCORE_NAMES]
        lines.append(f"| {r['entry']} | {r['scenario']} | {r['plant']} | " + " | ".join(vals) + " |")
    failures = [r for r in results if r["status"] != "ok"]
    if failures:
        lines += ["", "## Failed runs", ""]
        lines += [f"- {r['entry']} on {r['scenario']}/{r['plant']}: {' '.join(r['message'].split())}"
                  for r in failures]
    return "\n".join(lines) + "\n"


def _finite(v):
    return None if v is None or not math.isfinite(v) else v


def payload(results: Sequence[dict], quick: bool = False, tuning: Sequence[dict] = ()) -> dict:
    """The JSON document: the protocol, the ranking, every run's scores (no series, no timings), the tuning."""
    rank = [{**r, "overall": _finite(r["overall"]), "ratios": {c: _finite(v) for c, v in r["ratios"].items()}}
            for r in ranking(results)]
    runs = [{k: v for k, v in r.items() if k != "series"} for r in results]
    proto = {"version": P.VERSION, "Ts_h": P.TS, "noise_std_gpl": P.NOISE_STD, "delay_h": P.DELAY, "seed": P.SEED,
             "Fmin": P.FMIN, "Fmax": P.FMAX, "rate_m3_per_h2": P.RATE, "warmup_h": P.WARMUP, "band": P.BAND,
             "peclet": P.PECLET, "reference_pi": P.REFERENCE_PI, "quick": quick}
    return {"protocol": proto, "ranking": rank, "runs": runs, "tuning": list(tuning)}


def _chart(col: str, runs: Sequence[dict], colors: dict):
    from bokeh.plotting import figure

    fig = figure(title=f"{col}: outlet COD S_out (g/l)", width=900, height=300, x_axis_label="t (h)",
                 y_axis_label="S_out (g/l)")
    for r in runs:
        ser = r["series"]
        fig.line(ser["t"], ser["S_out"], legend_label=r["entry"], color=colors.get(r["entry"], "#333333"),
                 line_width=1.5)
    fig.legend.click_policy = "hide"
    fig.legend.location = "top_left"
    return fig


def _ranking_chart(rows: list):
    from bokeh.plotting import figure

    shown = [r for r in rows if math.isfinite(r["overall"])]
    names = [r["entry"] for r in shown][::-1]
    fig = figure(title="overall score (geometric mean of IAE / open loop's IAE; smaller is better)", width=900,
                 height=40 + 30 * max(len(names), 1), y_range=names, x_axis_label="overall score")
    fig.hbar(y=names, right=[r["overall"] for r in shown][::-1], height=0.6, color="#1f77b4")
    return fig


def write_html(results: Sequence[dict], path: str, colors: dict) -> None:
    """The self-contained HTML report (BokehJS inline): the ranking chart, then one chart per column."""
    from bokeh.layouts import column
    from bokeh.models import Div

    from fbr_core.studies.pages import write_page

    rows = ranking(results)
    failed = ", ".join(f"{r['entry']} ({len(r['failed'])} failed runs)" for r in rows if r["failed"]) or "none"
    parts = [Div(text=f"<h1>Benchmark {P.VERSION}</h1><p>Failed entries: {failed}</p>"), _ranking_chart(rows)]
    for col in columns(results):
        parts.append(_chart(col, [r for r in results if f"{r['scenario']}/{r['plant']}" == col], colors))
    write_page(column(*parts), f"Benchmark {P.VERSION}", path)
