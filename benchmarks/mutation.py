"""Plant small mutations in copies of the numerical modules and run the tests that should catch them.

Not a test and not in CI (a few minutes).  A self-written planter, not mutmut: every mutant is one
exact text substitution (an operator swapped, a constant changed, a row of a stencil moved) listed in
:data:`MUTANTS` with the tests that guard that module.  For each mutant the repository is copied once to
a scratch directory, the one file is changed there, the tests run with that copy first on
``sys.path``, and the file is restored.  A mutant is *killed* when the tests fail, *survives* when
they pass; a substitution that no longer matches the source is reported as *stale* (update the list).
With ``--auto`` it also generates a mutant from every operator (``+ - * / ** < <= > >= == !=``
swapped) and every number (int + 1, float x 1.1, 0.0 -> 1.0) inside the function bodies of the four
numerical modules of :data:`AUTO` (369 mutants with the hand list: 13.8 minutes with ``--jobs 2`` on two
cores).  Each survivor is explained in :data:`EXPLAINED` (its report says NOT EXPLAINED otherwise).  This
planter needs nothing outside the standard library; mutmut 3.10 (a maintained tool, see :data:`MUTMUT`) was
compared on performance.py.

Usage::

    .venv/bin/python benchmarks/mutation.py            # hand-planted list, writes benchmarks/results/mutation.md
    .venv/bin/python benchmarks/mutation.py --auto     # + the generated mutants
    .venv/bin/python benchmarks/mutation.py --module performance --auto-only --out /tmp/perf.md
    .venv/bin/python benchmarks/mutation.py --auto --jobs 2   # two scratch copies in parallel
"""

from __future__ import annotations

import argparse
import ast
import io
import os
import queue
import shutil
import subprocess
import sys
import tempfile
import time
import tokenize
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Mutant:
    """One planted bug: replace ``old`` (which must occur exactly once) by ``new`` in ``path``."""

    module: str
    path: str
    old: str
    new: str
    what: str


PERF = "fbr_core/analysis/performance.py"
KIN = "fbr_core/model/kinetics.py"
FD = "fbr_core/spatial/finite_differences.py"
CHAR = "fbr_core/solvers/characteristics.py"
PRESET = "fbr_core/model/presets.py"
BENCH = "fbr_core/studies/bench.py"
ZD = "fbr_core/analysis/zero_dynamics.py"
COLL = "fbr_core/spatial/collocation.py"

#: one step of the characteristics solver: react dt/2, shift, feed, react dt/2
_STRANG = """        xi1, xi2 = _react(network, xi1, xi2, 0.5 * dt)
        xi2[:, 1:] = xi2[:, :-1]
        t_new = (n + 1) * dt
        xi2[:, 0] = feed[n + 1]
        xi1, xi2 = _react(network, xi1, xi2, 0.5 * dt)
"""

#: the tests run against each module's mutants
TESTS = {
    "performance": ["tests/test_independent_performance.py", "tests/test_mutation_kills.py", "tests/test_controllers.py"],
    "kinetics": ["tests/test_independent_kinetics.py", "tests/test_mutation_kills.py"],
    "finite_differences": ["tests/test_independent_schemes.py", "tests/test_convergence.py", "tests/test_dispersion.py"],
    "characteristics": ["tests/test_independent_reference.py", "tests/test_mutation_kills.py",
                        "tests/test_convergence.py"],
    "digester_jacobian": ["tests/test_independent_kinetics.py"],
    "bench_reference": ["tests/test_independent_bench.py"],
    "zero_dynamics": ["tests/test_independent_zero_dynamics.py", "tests/test_mutation_kills.py"],
    "collocation": ["tests/test_independent_steady_bias.py"],
}

MUTANTS = [
    Mutant("performance", PERF, "ISE=_trapz(e * e, tw)", "ISE=_trapz(ae, tw)", "ISE computed as IAE"),
    Mutant("performance", PERF, "band * np.abs(r[sel])", "band", "absolute settling band"),
    Mutant("performance", PERF, "band * np.abs(r[sel])", "band * r[sel]", "band without |S*|"),
    Mutant("performance", PERF, "max_deviation=float(ae.max())", "max_deviation=float(e.max())", "max e, not max |e|"),
    Mutant("performance", PERF, "(tw[last + 1] if settled else tw[-1]) - tw[0]",
           "(tw[last] if settled else tw[-1]) - tw[0]", "settled at the last time outside"),
    Mutant("performance", PERF, "- tw[0])", "- t[0])", "settling time from t = 0, not t_from"),
    Mutant("performance", PERF, "0.5 * (y[1:] + y[:-1]) * np.diff(t)", "y[1:] * np.diff(t)", "right rectangles"),
    Mutant("performance", PERF, "sel = t >= t_from", "sel = t > t_from", "window excludes t_from"),
    Mutant("performance", PERF, "np.sum(np.abs(np.diff(Fw)))", "np.abs(np.sum(np.diff(Fw)))", "net change of F"),
    Mutant("kinetics", KIN, "return mumax * S / (Ks + S)\n", "return mumax * S / (Ks + S + 1e-3)\n",
           "Monod denominator shifted"),
    Mutant("kinetics", KIN, "return mumax * Ks / (Ks + S) ** 2", "return mumax * S / (Ks + S) ** 2",
           "Monod derivative numerator"),
    Mutant("kinetics", KIN, "return mumax * S / (Ks + S + S * S / Ki)", "return mumax * S / (Ks + S + S / Ki)",
           "Haldane inhibition linear"),
    Mutant("kinetics", KIN, "mumax * (Ks - S * S / Ki) / den**2", "mumax * (Ks + S * S / Ki) / den**2",
           "Haldane derivative sign"),
    Mutant("kinetics", KIN, "den = Kc * X + S\n    # den", "den = Kc * X + 1.01 * S\n    # den",
           "Contois denominator 1 % off"),
    Mutant("kinetics", KIN, "dX = np.where(den > 0, -mumax * Kc * S / safe / safe, 0.0)\n    return dS, dX\n\n\ndef monod",
           "dX = np.where(den > 0, -1.05 * mumax * Kc * S / safe / safe, 0.0)\n    return dS, dX\n\n\ndef monod",
           "Contois dmu/dX 5 % off"),
    Mutant("kinetics", KIN, "dS = np.where(den > 0, mumax * Kc * X / safe / safe, 0.0)",
           "dS = np.where(den > 0, mumax * X / safe / safe, 0.0)", "Contois dmu/dS without Kc"),
    Mutant("kinetics", KIN, "dS = np.where(den > 0, mumax * (Kc * X - S * S / Ki) / safe / safe, 0.0)",
           "dS = np.where(den > 0, mumax * (Kc * X + S * S / Ki) / safe / safe, 0.0)", "Haldane-Contois dmu/dS sign"),
    Mutant("kinetics", KIN, "return np.where(den > 0, mumax * S / safe, 0.0)",
           "return np.where(den > 0, mumax * X / safe, 0.0)", "Haldane-Contois numerator X"),
    Mutant("kinetics", KIN, "def _pos(a):\n    return np.maximum(a, 0.0)", "def _pos(a):\n    return np.asarray(a)",
           "no clipping of negative concentrations"),
    Mutant("digester_jacobian", PRESET, "J1 = np.stack([mu + dX * X,", "J1 = np.stack([mu + 1.05 * dX * X,",
           "digester d(mu X)/dX: 5 % error in dmu/dX"),
    Mutant("digester_jacobian", PRESET, "J2 = np.stack([dS * X,", "J2 = np.stack([dS,",
           "digester d(mu X)/dS without X"),
    Mutant("finite_differences", FD, 'else np.array([1])  # two-point rows\n        wide = np.arange(2, N + 1)',
           'else np.array([1, 2])  # two-point rows\n        wide = np.arange(3, N + 1)', "upwind2 closure on two rows"),
    Mutant("finite_differences", FD, "np.full(wide.size, 0.5 / h)", "np.full(wide.size, 0.45 / h)",
           "upwind2 coefficient"),
    Mutant("finite_differences", FD, "np.full(first.size, -1.0 / h)", "np.full(first.size, -0.99 / h)",
           "first-order row not consistent"),
    Mutant("finite_differences", FD, "cols = np.concatenate([first, first - 1, wide, wide - 1, wide - 2])",
           "cols = np.concatenate([first, first - 1, wide, wide - 2, wide - 1])", "upwind2 columns swapped"),
    Mutant("finite_differences", FD, "return np.linspace(0.0, self.H, self.N + 1)",
           "return np.linspace(0.0, self.H, self.N + 1) ** 1.0001", "non-uniform nodes"),
    Mutant("finite_differences", FD, "vals = np.column_stack([1.0 - frac, frac]).ravel()",
           "vals = np.column_stack([frac, 1.0 - frac]).ravel()", "interpolation weights swapped"),
    Mutant("finite_differences", FD, "w[0] = w[-1] = self.dz / 2.0", "w[0] = self.dz / 2.0", "trapezoid end weight"),
    Mutant("finite_differences", FD, "return 2.0 * values[..., 0] - values[..., 1]", "return values[..., 0]",
           "inlet extrapolated as constant"),
    Mutant("finite_differences", FD, "k = np.minimum((ze / self.dz).astype(int), self.N - 1)",
           "k = np.minimum((ze / self.dz).astype(int), self.N)", "interpolation cell at the outlet"),
    Mutant("characteristics", CHAR, _STRANG, _STRANG.replace("0.5 * dt", "dt", 1).rsplit("        xi1", 1)[0],
           "Lie splitting (react dt, then shift)"),
    Mutant("characteristics", CHAR, _STRANG, _STRANG.replace("0.5 * dt)\n        xi2[:, 1:]", "0.5 * dt)\n"
                                                             "        xi2[:, 2:] = xi2[:, :-2]\n        xi2[:, 1:]"),
           "shift by two cells"),
    Mutant("zero_dynamics", ZD, "- np.outer(B[keep], A[iy, keep]) / B[iy]", "+ np.outer(B[keep], A[iy, keep]) / B[iy]",
           "feedback of the held output with the wrong sign"),
    Mutant("zero_dynamics", ZD, "np.outer(B[keep], A[iy, keep])", "np.outer(B[keep], A[keep, iy])",
           "outlet column instead of the outlet row"),
    Mutant("zero_dynamics", ZD, "bool(mr < -STABILITY_MARGIN)", "bool(mr < STABILITY_MARGIN)",
           "minimum phase on the wrong side of the margin"),
    Mutant("collocation", COLL, "D = (w[None, :] / w[:, None]) / diff", "D = (w[:, None] / w[None, :]) / diff",
           "barycentric weights inverted"),
    Mutant("collocation", COLL, "np.fill_diagonal(D, -D.sum(axis=1))", "np.fill_diagonal(D, -D.sum(axis=0))",
           "diagonal from the column sums"),
    Mutant("finite_differences", FD, 'else np.array([1])  # two-point rows\n        wide = np.arange(2, N + 1)',
           'else np.array([1])  # two-point rows\n        wide = np.arange(1, N + 1)',
           "upwind2 without its first-row closure (row 1 reads a ghost column)"),
    Mutant("bench_reference", BENCH, "REFERENCE_ERROR = 1.3e-7", "REFERENCE_ERROR = 1.3e-8",
           "reference error stated 10x too small"),
    Mutant("bench_reference", BENCH, "return t, 2.0 * fine - coarse", "return t, fine", "no Richardson step"),
    Mutant("characteristics", CHAR, "xi1 + h / 6.0 * (k1a + 2 * k2a + 2 * k3a + k4a)", "xi1 + h * k1a",
           "explicit Euler for the fixed components"),
    Mutant("characteristics", CHAR, "xi2 + h / 6.0 * (k1b + 2 * k2b + 2 * k3b + k4b)",
           "xi2 + h / 6.0 * (k1b + 4 * k2b + k4b)", "RK weights of the flowing components"),
    Mutant("characteristics", CHAR, "w = (t_out[k_out] - t) / dt", "w = 1.0", "output not interpolated"),
    Mutant("characteristics", CHAR, "dt = dz * network.A / F", "dt = 0.999 * dz * network.A / F",
           "Courant number not 1"),
]


#: why a mutant that survives may survive: ``(module, text of its source line, change, verdict, reason)``;
#: a survivor matches when its module is ``module``, its line contains the text and its description the change
EXPLAINED = [
    ("kinetics", "safe = np.where(den > 0, den, 1.0)", "`1.0` -> `1.1`", "equivalent",
     "the placeholder divides only where den = 0, and np.where discards those values"),
    ("kinetics", "np.where(den > 0, mumax", "`>` -> `>=`", "equivalent",
     "at den = 0 (S = X = 0; Kc > 0) the selected value is 0 / 1 = 0 either way"),
    ("kinetics", "np.where(den > 0, -mumax", "`>` -> `>=`", "equivalent",
     "at den = 0 (S = X = 0; Kc > 0) the selected value is -0 / 1 = -0.0 == 0.0 either way"),
    ("performance", "if t.size > 1 else 0.0", "`>` -> `>=`", "equivalent",
     "for one point the sum of the empty trapezoids is 0.0 too"),
    ("performance", "if t.size > 1 else 0.0", "`0.0` -> `1.0`", "equivalent (unreachable)",
     "indices() refuses a window of fewer than two times before any _trapz call"),
    ("performance", "* np.ones_like(t)", "`*` -> `/`", "equivalent", "x / 1.0 == x * 1.0 exactly in IEEE arithmetic"),
    ("characteristics", "if n % 64 == 0:", "`64` -> `65`", "equivalent",
     ("how often the cancellation token is polled (every 64 or 65 steps): no result changes, and a run "
      "withdrawn before its first step is still refused at step 0")),
    ("characteristics", "if k_out < t_out.size and t_out[k_out] <= t_new + 1e-9 * dt", "`<` -> `<=`",
     "equivalent", ("k_out reaches t_out.size only at the last step (the step count and the output test share "
                    "the slack 1e-9 dt), so t_out[t_out.size] is never read")),
    ("characteristics", "t_out[k_out] <= t_new + 1e-9 * dt", "`<=` -> `<`", "equivalent",
     ("differs only for an output time exactly t_step + 1e-9 dt (a floating-point coincidence): it is then "
      "interpolated in the next step's interval with w = 1e-9 instead of in this one's with w = 1 + 1e-9, "
      "the same value to 1e-9 of one step's second difference")),
    ("characteristics", "while k_out < t_out.size and t_out[k_out] <= t_new + 1e-9 * dt", "`1e-9` -> `1.1",
     "equivalent in effect", ("an output time 1e-9 to 1.1e-9 dt after a step (and only one opened by the test "
                              "above) is extrapolated from that step with w <= 1 + 1.1e-9 instead of interpolated "
                              "in the next: the values differ by about 1e-9 of one step's second difference")),
    ("characteristics", "if k_out < t_out.size and t_out[k_out] <= t_new + 1e-9 * dt", "`1e-9` -> `1.1",
     "equivalent", ("this test only opens the while loop below, which writes with the slack 1e-9 dt: opened "
                    "early, it writes nothing (the finiteness check runs a step early on the same state)")),
]


#: the modules whose every operator and number inside a function is mutated by :func:`generated`
AUTO = {"performance": PERF, "kinetics": KIN, "finite_differences": FD, "characteristics": CHAR}
_SWAP = {"+": "-", "-": "+", "*": "/", "/": "*", "**": "*", "<": "<=", "<=": "<", ">": ">=", ">=": ">",
         "==": "!=", "!=": "=="}


def _function_lines(source: str) -> set[int]:
    lines = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.FunctionDef):
            lines.update(range(node.body[0].lineno, node.end_lineno + 1))
    return lines


def _number_mutant(text: str) -> str | None:
    try:
        value = int(text)
        return str(value + 1)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        return None
    return repr(value * 1.1 if value else 1.0)


def generated(module: str) -> list[Mutant]:
    """One mutant per operator (swapped as in ``_SWAP``) and per number (int + 1, float x 1.1, 0.0 -> 1.0)
    on the lines of the module's function bodies, each as a whole-line substitution that still compiles."""
    path = AUTO[module]
    source = (ROOT / path).read_text()
    keep = _function_lines(source)
    lines = source.splitlines(keepends=True)
    out, in_fstring = [], 0
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        (row, col), (erow, ecol) = tok.start, tok.end
        in_fstring += {"FSTRING_START": 1, "FSTRING_END": -1}.get(tokenize.tok_name[tok.type], 0)
        if in_fstring or row not in keep or row != erow or lines[row - 1].lstrip().startswith(("#", '"', "raise")):
            continue
        if row < len(lines) and lines[row].lstrip().startswith("raise"):
            continue  # the condition of an argument check: validation, not numerics (tests/test_*.py cover it)
        new = _SWAP.get(tok.string) if tok.type == tokenize.OP else (
            _number_mutant(tok.string) if tok.type == tokenize.NUMBER else None)
        if new is None:
            continue
        line = lines[row - 1]
        mutated = line[:col] + new + line[ecol:]
        candidate = "".join(lines[: row - 1]) + mutated + "".join(lines[row:])
        try:
            compile(candidate, path, "exec")
        except SyntaxError:
            continue
        if source.count(line) != 1:  # the substitution must be unambiguous: extend to the previous line
            line, mutated = lines[row - 2] + line, lines[row - 2] + mutated
            if source.count(line) != 1:
                continue
        out.append(Mutant(module, path, line, mutated, f"line {row}: `{tok.string}` -> `{new}`"))
    return out


def _copy_tree(dst: Path) -> None:
    for name in ("fbr_core", "tests"):
        shutil.copytree(ROOT / name, dst / name, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", dst / "pyproject.toml")


def _run_tests(work: Path, tests: list[str], timeout: float) -> tuple[bool, float]:
    env = dict(os.environ, PYTHONPATH=str(work), PYTHONDONTWRITEBYTECODE="1")
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-m", "not browser", *tests]
    start = time.perf_counter()
    try:
        done = subprocess.run(cmd, check=False, cwd=work, env=env, capture_output=True, timeout=timeout)
        passed = done.returncode == 0
    except subprocess.TimeoutExpired:
        passed = False  # a mutant that hangs the tests is caught by the timeout
    return passed, time.perf_counter() - start


def _plant(work: Path, m: Mutant, timeout: float) -> tuple[Mutant, str, float]:
    """Plant ``m`` in the scratch copy ``work``, run its module's tests, restore the file."""
    target = work / m.path
    source = target.read_text()
    if source.count(m.old) != 1:
        return m, "stale", 0.0
    target.write_text(source.replace(m.old, m.new))
    try:
        passed, secs = _run_tests(work, TESTS[m.module], timeout)
    finally:
        target.write_text(source)
    print(f"{m.module:20s} {'survived' if passed else 'killed':9s} {secs:6.1f} s  {m.what}", flush=True)
    return m, "survived" if passed else "killed", secs


def run(modules: set[str] | None, timeout: float, mutants=None, jobs: int = 1) -> list[tuple[Mutant, str, float]]:
    """Plant each mutant of ``modules`` (all when None); ``[(mutant, 'killed'|'survived'|'stale', s)]``.

    ``jobs`` scratch copies are planted in parallel (one mutant at a time in each); the results keep
    the order of ``mutants``.
    """
    mutants = [m for m in (MUTANTS if mutants is None else mutants) if not modules or m.module in modules]
    with tempfile.TemporaryDirectory(prefix="fbr-mutation-") as tmp:
        works = [Path(tmp) / f"w{k}" for k in range(max(1, jobs))]
        for work in works:
            _copy_tree(work)
        for mod in sorted({m.module for m in mutants}):
            passed, _ = _run_tests(works[0], TESTS[mod], timeout)
            if not passed:
                raise SystemExit(f"the unmutated tests of {mod} fail: fix them before planting mutants")
        free: queue.Queue[Path] = queue.Queue()
        for work in works:
            free.put(work)

        def one(m: Mutant):
            work = free.get()
            try:
                return _plant(work, m, timeout)
            finally:
                free.put(work)

        with ThreadPoolExecutor(max_workers=len(works)) as pool:
            return list(pool.map(one, mutants))


def report(results, title="Hand-planted mutants") -> str:
    """Markdown: the score per module and every mutant with its fate."""
    intro = ("`benchmarks/mutation.py` (self-written planter: one text substitution per mutant, the module's "
             "tests run on a scratch copy).")
    lines = [f"## {title}", "", intro, "",
             "| module | killed | planted | score |", "| --- | --- | --- | --- |"]
    modules = dict.fromkeys(m.module for m, _, _ in results)
    for mod in modules:
        fates = [f for m, f, _ in results if m.module == mod and f != "stale"]
        killed = fates.count("killed")
        score = f"{100 * killed / len(fates):.0f} %" if fates else "-"
        lines.append(f"| {mod} | {killed} | {len(fates)} | {score} |")
    lines += ["", "| module | mutant | fate | tests (s) |", "| --- | --- | --- | --- |"]
    lines += [f"| {m.module} | {_cell(m.what)} | {f} | {s:.1f} |" for m, f, s in results]
    return "\n".join(lines) + "\n"


#: the scores of the partial run before issue 15's last part (2026-12-15, same planter, older tests)
BEFORE = """## Before

The partial run before this pass (the hand list in full; generated mutants of characteristics 62 of 102):

| module | hand-planted | generated |
| --- | --- | --- |
| performance | 9 / 9 | 23 / 30 (77 %) |
| kinetics | 10 / 10 | 66 / 75 (88 %) |
| finite_differences | 10 / 10 | 53 / 58 (91 %) |
| characteristics | 6 / 6 | 81 / 93 (87 %) |
| zero_dynamics | 2 / 3 | - |
| digester_jacobian, collocation, bench_reference | 6 / 6 | - |
"""


#: mutmut compared on one module (2026-12-15); not re-run by this script
MUTMUT = """## mutmut on performance.py

mutmut 3.10.0 (`pip install mutmut` into .venv; not a project dependency), run in a scratch copy with a
setup.cfg `[mutmut]` section: `source_paths=fbr_core/`, `only_mutate=fbr_core/analysis/performance.py`, the
tests test_independent_performance.py, test_mutation_kills.py and test_controllers.py; `mutmut run
--max-children 1`.  It makes 141 mutants of performance.py (the planter: 39), also of argument checks, error
messages, keyword arguments and defaults, dtype arguments and constants the planter skips.

* with the planter's kill tests only (a two-point window, the band edge): 114 killed, 26 survived, 1 not
  covered (81 %), 44.6 s wall (first run, with its test-coverage pass);
* with the tests its survivors prompted (scalar and float32 inputs, the reported window and band, the
  messages, performance() defaults): 130 killed, 11 survived (92 %), 15.8 s wall, both with the planter's
  two jobs running alongside (the planter: 39 mutants of this module in about 2 min on one core).  The 11 are equivalent: `t.size > 1` -> `(t.size > 1) or True` / `>= 1`
  (the empty sum is 0.0), `else 0.0` -> `else 1.0` (unreachable), `np.asarray(y, float)` -> `np.asarray(y)`
  or `dtype=None` for y, r and F (r and F are multiplied by the float64 `np.ones_like(t)` and e = y - r is
  float64 either way), and `* np.ones_like(t)` -> `/` for r and F (x / 1 == x).
"""


def scores(results) -> str:
    """Markdown: killed / planted per module over hand-planted and generated mutants together."""
    lines = ["## Score per module (this run)", "", "| module | killed | planted | score |", "| --- | --- | --- | --- |"]
    for mod in sorted({m.module for m, _, _ in results}):
        fates = [f for m, f, _ in results if m.module == mod and f != "stale"]
        killed = fates.count("killed")
        lines.append(f"| {mod} | {killed} | {len(fates)} | {100 * killed / max(1, len(fates)):.0f} % |")
    fates = [f for _, f, _ in results if f != "stale"]
    lines.append(f"| **all** | {fates.count('killed')} | {len(fates)} | "
                 f"{100 * fates.count('killed') / max(1, len(fates)):.0f} % |")
    return "\n".join(lines) + "\n"


def _cell(text: str) -> str:
    return text.replace("|", chr(92) + "|")


def explain(m: Mutant) -> tuple[str, str]:
    """``(verdict, reason)`` of a survivor from :data:`EXPLAINED`, or ``('NOT EXPLAINED', '')``."""
    line = m.old.rstrip("\n").splitlines()[-1]  # the mutated line (a mutant may carry the line before)
    for module, text, change, verdict, reason in EXPLAINED:
        if m.module == module and text in line and change in m.what:
            return verdict, reason
    return "NOT EXPLAINED", ""


def survivors(results) -> str:
    """Markdown: every survivor with its source line, its verdict and the reason."""
    rows = [(m, *explain(m)) for m, f, _ in results if f == "survived"]
    lines = ["## Survivors", "", f"{len(rows)} mutants survived; each with why (`EXPLAINED` in benchmarks/mutation.py).",
             "", "| module | mutant | line | verdict | why |", "| --- | --- | --- | --- | --- |"]
    for m, verdict, reason in rows:
        src = m.old.strip().splitlines()[-1].strip()
        lines.append(f"| {m.module} | {_cell(m.what)} | `{_cell(src)}` | {verdict} | {_cell(reason)} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--module", action="append", choices=sorted(TESTS), help="only this module (repeatable)")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per mutant before it counts as killed")
    ap.add_argument("--auto", action="store_true",
                    help="also every operator and number of the function bodies of " + ", ".join(sorted(AUTO)))
    ap.add_argument("--auto-only", action="store_true", help="only the generated mutants")
    ap.add_argument("--jobs", type=int, default=1, help="scratch copies planted in parallel (default 1)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "mutation.md"))
    args = ap.parse_args(argv)
    modules = set(args.module) if args.module else None
    start = time.perf_counter()
    hand, auto = [], []
    if not args.auto_only:
        hand = run(modules, args.timeout, jobs=args.jobs)
    if args.auto or args.auto_only:
        planted = [m for mod in sorted(AUTO) if not modules or mod in modules for m in generated(mod)]
        auto = run(modules, args.timeout, planted, jobs=args.jobs)
    text = (f"# Mutation score of the numerical core\n\nRun of {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}: "
            f"`{' '.join(['benchmarks/mutation.py', *(argv if argv is not None else sys.argv[1:])])}`, "
            f"{len(hand) + len(auto)} mutants in {(time.perf_counter() - start) / 60:.1f} min "
            f"({args.jobs} scratch copies in parallel).\n\n" + BEFORE + "\n" + scores(hand + auto) + "\n")
    if hand:
        text += report(hand) + "\n"
    if auto:
        text += report(auto, "Generated mutants (every operator and number)") + "\n"
    text += survivors(hand + auto) + "\n" + MUTMUT
    if not args.module or args.out != ap.get_default("out"):
        Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
