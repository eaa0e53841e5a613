"""Plant small mutations in copies of the numerical modules and run the tests that should catch them.

Not a test and not in CI (a few minutes).  A self-written planter, not mutmut: every mutant is one
exact text substitution (an operator swapped, a constant changed, a row of a stencil moved) listed in
:data:`MUTANTS` with the tests that guard that module.  For each mutant the repository is copied once to
a scratch directory, the one file is changed there, the tests run with that copy first on
``sys.path``, and the file is restored.  A mutant is *killed* when the tests fail, *survives* when
they pass; a substitution that no longer matches the source is reported as *stale* (update the list).
With ``--auto`` it also generates a mutant from every operator (``+ - * / ** < <= > >= == !=``
swapped) and every number (int + 1, float x 1.1, 0.0 -> 1.0) inside the function bodies of the four
numerical modules of :data:`AUTO` (about 280 mutants, 20-30 minutes on two cores).  mutmut (a
maintained tool) was not tried yet; this planter needs nothing outside the standard library.

Usage::

    .venv/bin/python benchmarks/mutation.py            # hand-planted list, writes benchmarks/results/mutation.md
    .venv/bin/python benchmarks/mutation.py --auto     # + the generated mutants
    .venv/bin/python benchmarks/mutation.py --module performance --auto-only --out /tmp/perf.md
"""

from __future__ import annotations

import argparse
import ast
import io
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tokenize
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
    "performance": ["tests/test_independent_performance.py", "tests/test_controllers.py"],
    "kinetics": ["tests/test_independent_kinetics.py"],
    "finite_differences": ["tests/test_independent_schemes.py", "tests/test_convergence.py"],
    "characteristics": ["tests/test_independent_reference.py", "tests/test_convergence.py"],
    "digester_jacobian": ["tests/test_independent_kinetics.py"],
    "bench_reference": ["tests/test_independent_bench.py"],
    "zero_dynamics": ["tests/test_independent_zero_dynamics.py"],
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
    Mutant("kinetics", KIN, "dX = np.where(den > 0, -mumax * Kc * S / safe**2, 0.0)\n    return dS, dX\n\n\ndef monod",
           "dX = np.where(den > 0, -1.05 * mumax * Kc * S / safe**2, 0.0)\n    return dS, dX\n\n\ndef monod",
           "Contois dmu/dX 5 % off"),
    Mutant("kinetics", KIN, "dS = np.where(den > 0, mumax * Kc * X / safe**2, 0.0)",
           "dS = np.where(den > 0, mumax * X / safe**2, 0.0)", "Contois dmu/dS without Kc"),
    Mutant("kinetics", KIN, "dS = np.where(den > 0, mumax * (Kc * X - S * S / Ki) / safe**2, 0.0)",
           "dS = np.where(den > 0, mumax * (Kc * X + S * S / Ki) / safe**2, 0.0)", "Haldane-Contois dmu/dS sign"),
    Mutant("kinetics", KIN, "return np.where(den > 0, mumax * S / safe, 0.0)",
           "return np.where(den > 0, mumax * X / safe, 0.0)", "Haldane-Contois numerator X"),
    Mutant("kinetics", KIN, "def _pos(a):\n    return np.maximum(a, 0.0)", "def _pos(a):\n    return np.asarray(a)",
           "no clipping of negative concentrations"),
    Mutant("digester_jacobian", PRESET, "J1 = np.stack([mu + dX * X,", "J1 = np.stack([mu + 1.05 * dX * X,",
           "digester d(mu X)/dX: 5 % error in dmu/dX"),
    Mutant("digester_jacobian", PRESET, "J2 = np.stack([dS * X,", "J2 = np.stack([dS,",
           "digester d(mu X)/dS without X"),
    Mutant("finite_differences", FD, 'if self.scheme == "upwind1" or i == 1:', 'if self.scheme == "upwind1" or i <= 2:',
           "upwind2 closure on two rows"),
    Mutant("finite_differences", FD, "vals += [1.5 / h, -2.0 / h, 0.5 / h]", "vals += [1.5 / h, -2.0 / h, 0.45 / h]",
           "upwind2 coefficient"),
    Mutant("finite_differences", FD, "vals += [1.0 / h, -1.0 / h]", "vals += [1.0 / h, -0.99 / h]",
           "first-order row not consistent"),
    Mutant("finite_differences", FD, "cols += [i, i - 1, i - 2]", "cols += [i, i - 2, i - 1]", "upwind2 columns swapped"),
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
    Mutant("finite_differences", FD, 'if self.scheme == "upwind1" or i == 1:', 'if self.scheme == "upwind1":',
           "upwind2 without its first-row closure (reads a ghost column)"),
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


def run(modules: set[str] | None, timeout: float, mutants=None) -> list[tuple[Mutant, str, float]]:
    """Plant each mutant of ``modules`` (all when None); ``[(mutant, 'killed'|'survived'|'stale', s)]``."""
    out = []
    mutants = MUTANTS if mutants is None else mutants
    with tempfile.TemporaryDirectory(prefix="fbr-mutation-") as tmp:
        work = Path(tmp)
        _copy_tree(work)
        for mod in sorted({m.module for m in mutants if not modules or m.module in modules}):
            passed, _ = _run_tests(work, TESTS[mod], timeout)
            if not passed:
                raise SystemExit(f"the unmutated tests of {mod} fail: fix them before planting mutants")
        for m in mutants:
            if modules and m.module not in modules:
                continue
            target = work / m.path
            source = target.read_text()
            if source.count(m.old) != 1:
                out.append((m, "stale", 0.0))
                continue
            target.write_text(source.replace(m.old, m.new))
            try:
                passed, secs = _run_tests(work, TESTS[m.module], timeout)
            finally:
                target.write_text(source)
            out.append((m, "survived" if passed else "killed", secs))
            print(f"{m.module:20s} {out[-1][1]:9s} {secs:6.1f} s  {m.what}", flush=True)
    return out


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
    lines += [f"| {m.module} | {m.what.replace('|', chr(92) + '|')} | {f} | {s:.1f} |" for m, f, s in results]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--module", action="append", choices=sorted(TESTS), help="only this module (repeatable)")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per mutant before it counts as killed")
    ap.add_argument("--auto", action="store_true",
                    help="also every operator and number of the function bodies of " + ", ".join(sorted(AUTO)))
    ap.add_argument("--auto-only", action="store_true", help="only the generated mutants")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "mutation.md"))
    args = ap.parse_args(argv)
    modules = set(args.module) if args.module else None
    text = "# Mutation score of the numerical core\n\n"
    if not args.auto_only:
        text += report(run(modules, args.timeout))
    if args.auto or args.auto_only:
        auto = [m for mod in sorted(AUTO) if not modules or mod in modules for m in generated(mod)]
        text += "\n" + report(run(modules, args.timeout, auto), "Generated mutants (every operator and number)")
    if not args.module or args.out != ap.get_default("out"):
        Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
