"""Plant small mutations in copies of the numerical modules and run the tests that should catch them.

Not a test and not in CI (minutes per module).  A self-written planter, not mutmut: every mutant is one
exact text substitution (an operator swapped, a constant changed, a row of a stencil moved) listed in
:data:`MUTANTS` with the tests that guard that module.  For each mutant the repository is copied once to
a scratch directory, the one file is changed there, the tests run with that copy first on
``sys.path``, and the file is restored.  A mutant is *killed* when the tests fail, *survives* when
they pass; a substitution that no longer matches the source is reported as *stale* (update the list).
With ``--auto`` it also generates a mutant from every operator (``+ - * / ** < <= > >= == !=``
swapped) and every number (int + 1, float x 1.1, 0.0 -> 1.0) inside the function bodies of the modules of
:data:`AUTO`.  Each survivor is explained in :data:`EXPLAINED` (its report says NOT EXPLAINED otherwise).

A whole run is long (tens of minutes per module with two scratch copies under ``nice -n 19``; the times
measured: benchmarks/results/design_notes.md, Mutation runs). So modules run one at a time, each run saved
with ``--save run.json``; ``--merge a.json b.json ...`` writes the report from saved runs (those of the report
are in benchmarks/results/mutation_runs/). After new kill tests, ``--rerun run.json`` plants only that run's
survivors again, and ``--skip-killed run.json`` plants a module again (its source changed) except the
substitutions that run killed: both keep the killed ones, which is valid while the module's tests only grew
(a test added can kill a mutant, never revive one). This planter needs nothing outside the standard library;
mutmut 3.10 (a maintained tool, see :data:`MUTMUT`) was compared on performance.py.

Usage::

    .venv/bin/python benchmarks/mutation.py            # hand-planted list, writes benchmarks/results/mutation.md
    .venv/bin/python benchmarks/mutation.py --auto     # + the generated mutants
    .venv/bin/python benchmarks/mutation.py --module performance --auto-only --out /tmp/perf.md
    .venv/bin/python benchmarks/mutation.py --auto --jobs 2   # two scratch copies in parallel
    .venv/bin/python benchmarks/mutation.py --module system --auto-only --jobs 2 --save /tmp/system.json
    .venv/bin/python benchmarks/mutation.py --rerun /tmp/system.json --save /tmp/system.json --jobs 2
    .venv/bin/python benchmarks/mutation.py --merge benchmarks/results/mutation_runs/*.json
"""

from __future__ import annotations

import argparse
import ast
import io
import json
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
SYS = "fbr_core/system.py"
STEADY = "fbr_core/analysis/steady.py"
LOOP = "fbr_core/solvers/closed_loop.py"
OPEN = "fbr_core/solvers/open_loop.py"
STAB = "fbr_core/analysis/stability.py"
RADAU = "fbr_core/solvers/radau.py"
SWITCHED = "fbr_core/solvers/switched.py"

#: one step of the characteristics solver: react dt/2, shift, feed, react dt/2
_STRANG = """        xi1, xi2 = _react(network, xi1, xi2, 0.5 * dt)
        xi2[:, 1:] = xi2[:, :-1]
        t_new = (n + 1) * dt
        xi2[:, 0] = feed[n + 1]
        xi1, xi2 = _react(network, xi1, xi2, 0.5 * dt)
"""

#: the kill tests once in tests/test_mutation_kills.py and tests/test_mutation_kills_core.py, now by subject
_KILLS = ["tests/studies/test_performance_edges.py", "tests/core/test_kinetics_underflow.py",
          "tests/schemes/test_characteristics_steps.py", "tests/control/test_zero_dynamics_margin.py"]
_CORE = ["tests/core/test_collocation_checks.py", "tests/core/test_system_checks.py", "tests/core/test_steady_checks.py",
         "tests/core/test_stability_margin.py", "tests/control/test_zero_dynamics_margin.py",
         "tests/control/test_pi_loop_by_hand.py"]
_STEADY = "tests/core/test_steady_checks.py"
_PI = "tests/control/test_pi_loop_by_hand.py"

#: the tests run against each module's mutants (files, or test ids of the files of kill tests)
TESTS = {
    "performance": ["tests/studies/test_performance_indices.py", *_KILLS, "tests/control/test_controllers.py"],
    "kinetics": ["tests/core/test_kinetics_checks.py", *_KILLS],
    "finite_differences": ["tests/schemes/test_upwind_stencils.py", "tests/schemes/test_convergence.py",
                           "tests/schemes/test_dispersion.py"],
    "characteristics": ["tests/schemes/test_characteristics_order.py", *_KILLS, "tests/schemes/test_convergence.py"],
    "digester_jacobian": ["tests/core/test_kinetics_checks.py"],
    "bench_reference": ["tests/studies/test_bench_reference_error.py"],
    "zero_dynamics": ["tests/control/test_zero_dynamics.py", *_KILLS, *_CORE],
    "collocation": [*_CORE, "tests/core/test_collocation.py", "tests/schemes/test_elements.py",
                    "tests/core/test_steady_outlet_closed_forms.py", "tests/schemes/test_collocation_dispersion.py",
                    "-k", "not test_cli_bad_values_exit_2 and not test_cli_simulate_with_dispersion "
                    "and not fine_upwind2_plant and not 400_points"],  # that file's CLI and long runs left out
    "system": [*_CORE, "tests/core/test_linear_terms.py", "tests/core/test_kinetics_checks.py",
               "tests/core/test_steady_outlet_closed_forms.py"],
    "steady": [_STEADY + "::test_discrete_steady_state_of_two_substrates_is_a_root_reached_quadratically",
               _STEADY + "::test_discrete_steady_state_of_a_rich_feed_is_a_root",
               _STEADY + "::test_discrete_steady_state_on_a_fine_grid_stops_on_the_step_not_the_residual",
               "tests/core/test_steady.py", "tests/core/test_steady_outlet_closed_forms.py"],
    "closed_loop": ["tests/control/test_closed_loop_internals.py",
                    _PI + "::test_sampled_pi_loop_is_the_loop_written_out_by_hand",
                    _PI + "::test_continuous_pi_loop_is_the_joint_ode_written_out_by_hand",
                    _PI + "::test_a_failed_sample_truncates_the_sampled_loop_before_its_output",
                    _PI + "::test_the_loop_reports_the_integrators_evaluations_it_made",
                    "tests/control/test_closed_loop.py",
                    "tests/control/test_radau.py"],  # test_radau.py also runs the BDF path that the banded one bypasses
    "open_loop": ["tests/core/test_open_loop_bookkeeping.py", *_CORE, "tests/core/test_open_loop.py"],
    "stability": [*_CORE, "tests/core/test_stability.py"],
    "radau": ["tests/control/test_radau.py", "tests/control/test_closed_loop.py"],
    "switched": ["tests/control/test_switched.py"],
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


_NEAR = ("the search grid of element_gain (offsets +- 4 |Re mu| around each |Im mu|, 81 of them; + and - give the "
         "same symmetric offsets): the result moves by < 4e-8 relative on 30 (p, alpha, beta), within the original's "
         "own 7e-8 from an independent search (the mutant that collapses the offsets moves it by 2.7e-6 and is killed "
         "by test_element_gain_is_the_supremum_of_the_element_transfer_on_the_imaginary_axis)")

_FINE = ("the refinement interval around element_gain's best sample (one more sample on a side, 202 points): "
         "the result moves by < 1.4e-7 relative on 30 (p, alpha, beta), the size of the original's own 7e-8 from an "
         "independent search; the mutants that move it by 1.7e-4 are killed by "
         "test_element_gain_is_the_supremum_of_the_element_transfer_on_the_imaginary_axis")

_RESHAPE = "numpy (2.4) reads any negative size in reshape as the unknown one: reshape(-2) is reshape(-1)"

#: why a mutant that survives may survive: ``(module, text of its source line, change, verdict, reason)``;
#: a survivor matches when its module is ``module``, its line (or the mutated line) contains the text and its
#: description the change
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
    ("collocation", "if p > 1:", "`>` -> `>=`", "equivalent",
     "for p = 1 the slices n[1:] and g[1:] are empty: the branch assigns nothing"),
    ("collocation", "J = np.diag(g) + np.diag(np.sqrt(h), 1) + np.diag(np.sqrt(h), -1)", "`+` -> `-`", "equivalent",
     ("eigvalsh reads only the lower triangle, so the sign of the upper diagonal is never read; a negated lower "
      "diagonal is diag(+-1) J diag(+-1), a similar matrix with the same eigenvalues")),
    ("collocation", "return w / np.max(np.abs(w))", "`/` -> `*`", "equivalent",
     "max |w| is exactly 1.0 already (exp(0) at the node with the smallest log-product), and w / 1 == w * 1"),
    ("collocation", "leggauss(self.p + 4)", "`4` -> `5`", "equivalent in effect",
     ("p + 4 and p + 5 Gauss points both integrate the interpolant (degree p + 1) exactly: the weights agree to "
      "rounding (the tests check them against exact integrals to 1e-13)")),
    ("collocation", "c = Collocation(p=p, alpha=alpha, beta=beta, H=1.0)", "`1.0` -> `1.1`", "equivalent in effect",
     ("on an element of length H, R_H(s) = R_1(H s): the supremum over the imaginary axis is the same and only the "
      "search grid is scaled; on 30 (p, alpha, beta) the result moves by < 1e-8 relative, within the original's own "
      "7e-8 from an independent search (a 400001-point grid refined by SciPy's bounded optimiser)")),
    ("collocation", "near = np.abs(mu.imag)", "`+` -> `-`", "equivalent in effect", _NEAR),
    ("collocation", "near = np.abs(mu.imag)", "`4.0` -> `4.4`", "equivalent in effect", _NEAR),
    ("collocation", "near = np.abs(mu.imag)", "`81` -> `82`", "equivalent in effect", _NEAR),
    ("collocation", "y = np.unique(np.clip(np.concatenate([np.linspace(0.0", "", "equivalent in effect",
     ("the uniform part of element_gain's search grid (its start, top 2 max|mu| + 10, 2001 points): the result "
      "moves by < 9e-8 relative on 30 (p, alpha, beta), as close to an independent search as the original (7e-8); "
      "the peaks lie near |Im mu| <= max|mu| and are covered by the grid around each eigenvalue")),
    ("collocation", "g = np.concatenate([_transfer(c, y[i:i + 256])", "`+` -> `-`", "equivalent in effect",
     ("y[i:i - 256] evaluates y[0:size - 256] once and nothing else: only the top 256 frequencies (above 1.7 "
      "max|mu|, where |R| has decayed; the peaks lie near |Im mu|) are dropped; the result is unchanged (< 7e-8 "
      "from an independent search on 30 cases, as the original)")),
    ("collocation", "y.size + 1)]", "`-` -> `+`", "equivalent in effect",
     ("min(k + 1, y.size + 1) differs from min(k + 1, y.size - 1) only when the best sample is the top frequency "
      "(2 max|mu| + 10, where |R| has decayed), which it never is on 30 (p, alpha, beta)")),
    ("collocation", "fine = np.linspace(y[max(k - 1, 0)], y[min(k + 1, y.size - 1)], 201)", "`1` -> `2`",
     "equivalent in effect", _FINE),
    ("collocation", "fine = np.linspace(y[max(k - 1, 0)], y[min(k + 1, y.size - 1)], 201)", "`0` -> `1`",
     "equivalent in effect", _FINE),
    ("collocation", "fine = np.linspace(y[max(k - 1, 0)], y[min(k + 1, y.size - 1)], 201)", "`201` -> `202`",
     "equivalent in effect", _FINE),
    ("collocation", "A = 1j * y[:, None, None] * np.eye(k) + c.D", "`+` -> `-`", "equivalent",
     ("(i y I - D)^-1 (-d0) = -(-i y I + D)^-1 (-d0): |R(-i y)| = |conj R(i y)| = |R(i y)| for the real D, d0")),
    ("collocation", "b = np.broadcast_to(-c.d0[:, None], (y.size, k, 1))", "`-` -> `+`", "equivalent",
     "|R| is taken: the sign of the right-hand side cancels"),
    ("collocation", "b = np.broadcast_to(-c.d0[:, None], (y.size, k, 1))", "`1` -> `2`", "equivalent",
     "two identical right-hand-side columns; [:, -1, 0] reads the first"),
    ("system", "elif k > 0:", "`>` -> `>=`", "equivalent", "k == 0 is taken by the branch before"),
    ("system", "M = D.shape[0]", "`0` -> `1`", "equivalent", "D is square (M, M)"),
    ("system", "return (P != 0).astype(float) if len(self.groups) > 1 else P", "`>` -> `>=`", "equivalent",
     "one group's pattern is already 0.0 / 1.0: normalising it again changes nothing"),
    ("system", "ks = [k for _, op in self.groups for k, _ in op.bands] or [0]", "`0` -> `1`", "equivalent in effect",
     "the fallback is for an operator without a nonzero entry; an advection operator always has some"),
    ("system", "return min(min(ks), 0), max(max(ks), 0)", "`0` -> `1`", "equivalent in effect",
     ("every advection operator has a nonzero diagonal and a nonzero subdiagonal (k = 0 and k >= 1), so "
      "min(min(ks), 1) = min(ks) <= 0 and max(max(ks), 1) = max(ks) >= 1: the floor never binds")),
    ("system", "return max(lags[1] * c, c - 2), max(", "`1` -> `2`", "equivalent",
     ("the lower bandwidth: every advection operator reaches its upstream neighbour (lags[1] >= 1), so "
      "lags[1] * c >= c and the floor c - 1 (or c - 2) never binds")),
    ("system", "return max(lags[1] * c, c + 1), max(", "`-` -> `+`", "equivalent in effect",
     ("the floor binds only for upwind1 (lags[1] = 1): the band storage gets one more, all-zero, lower diagonal; "
      "the banded solvers' results agree to rounding")),
    ("system", "reshape(-2", "`1` -> `2`", "equivalent", _RESHAPE),
    ("steady", "reshape(-2)", "`1` -> `2`", "equivalent", _RESHAPE),
    ("closed_loop", "reshape(np.size(t), -2)", "`1` -> `2`", "equivalent", _RESHAPE),
    ("steady", "xi1, xi2 = exact_steady_state(system.network, F, xin, system.scheme.z, rtol=1e-8, atol=1e-11)", "",
     "equivalent in effect", ("the tolerances of Newton's start only: the root does not depend on the start "
                              "(test_discrete_steady_state_of_two_substrates... finds it from a start 20 % off)")),
    ("steady", "scale = 1.0 + np.abs(x)", "`1.0` -> `1.1`", "equivalent in effect",
     "the scale of the stopping test: Newton stops at most one quadratically converging step earlier, below 1e-12"),
    ("steady", "system.rhs(0.0,", "`0.0` -> `1.0`", "equivalent",
     "the steady right-hand side does not depend on t (constant flow and feed)"),
    ("steady", "fn = system.rhs(0.0, xn, F, xin)", "`0.0` -> `1.0`", "equivalent",
     "the steady right-hand side does not depend on t (constant flow and feed)"),
    ("steady", "if np.linalg.norm(fn) < nf or lam < 1e-4:", "", "equivalent",
     ("lam runs through 1, 1/2, ..., 2^-13 = 1.2e-4, 2^-14 = 6.1e-5: the first below 1e-4 is also the first "
      "<= 1e-4 and the first below 1.1e-4; norm(fn) == nf exactly (a tie) accepts a step that changes nothing")),
    ("steady", "lam /= 2.0", "`2.0` -> `2.2`", "equivalent in effect",
     "the backtracking factor: other damped iterates on the way, the same root (Newton's quadratic end is undamped)"),
    ("steady", "if np.max(np.abs(lam * dx) / scale) < tol or np.linalg.norm(f) < 1e-14:", "`<` -> `<=`",
     "equivalent in effect", "a tie with the tolerance: at most one more step of size below 1e-12"),
    ("steady", "if np.max(np.abs(lam * dx) / scale) < tol or np.linalg.norm(f) < 1e-14:", "`1e-14` -> `1.1e-14`",
     "equivalent in effect", "the residual threshold of the stopping test: at most one more step below 1e-12"),
    ("steady", "np.max(np.abs(lam * dx) * scale) < tol", "`/` -> `*`", "equivalent in effect",
     ("the step test weighted by (1 + |x|) instead of divided (states are O(1..40) g/l): Newton takes at most "
      "one or two more quadratically converging steps; the root is the same to 1e-12")),
    ("system", "width = int(counts.max()) if counts.size else 0", "`0` -> `1`", "equivalent",
     "without output positions (counts empty) one more pass adds an empty (k, 0) array: the same empty result"),
    ("collocation", "d0 = np.zeros(self.elements * (self.p + 2))", "`1` -> `2`", "equivalent",
     ("dispersion_matrices reads only d0[:K], the first element's rows, which are set: the longer zero tail "
      "is never read")),
    ("system", "max(-lags[0] * c, c + 1)", "`-` -> `+`", "equivalent in effect",
     ("the upper bandwidth's floor c + 1 instead of c - 1: the band storage gets one or two more, all-zero, "
      "upper diagonals; the banded solvers' results agree to rounding")),
    ("system", "return out.reshape(values.shape[:-1] + (-2,))", "`1` -> `2`", "equivalent", _RESHAPE),
    *[("closed_loop", "m[i] += 1e-6 * max(1.0, abs(m[i]))", c, "equivalent in effect",
       "the size of the probe of each measurement: any nonzero change of a measurement the law reads moves F")
      for c in ("`1e-6` -> `1.1e-06`", "`*` -> `/`", "`1.0` -> `1.1`")],
    ("closed_loop", "idx = np.nonzero((self.t > a)", "`>` -> `>=`", "equivalent",
     "the row at t = a is filled already (the first row, or by the segment before), and ~filled drops it"),
    *[("closed_loop", "self.last = -1", c, "equivalent",
       "the first sample (k = 0, t = 0) records before anything reads it; a run failing in that sample keeps "
       "row 0 only, whatever last is (no other row is filled)") for c in ("`-` -> `+`", "`1` -> `2`")],
    ("closed_loop", 'self.stats = {"nfev": 0, "njev": 0, "nlu": 0}', "`0` -> `1`", "equivalent",
     "the constructor's counts: run() sets them to zero again before it integrates"),
    ("closed_loop", "s_in = s_in.reshape(np.size(t), -2)", "`1` -> `2`", "equivalent", _RESHAPE),
    ("closed_loop", "ys = np.reshape(np.asarray(sol.y, float), (self.y.size, -2))", "`1` -> `2`", "equivalent",
     _RESHAPE),
    *[("closed_loop", text, "`1e-9` -> `1.1000000000000001e-09`", "equivalent in effect",
       "the slack of a floor or ceiling of t / Ts (1e-9 of a sample); no output or end time lies that close to a "
       "sample time without being on it") for text in (
        "k = np.floor(self.out.t / self.digital.Ts + 1e-9)", "K = int(np.ceil(t_end / Ts - 1e-9))",
        "idx = np.clip(np.floor(t_out / digital.Ts + 1e-9)")],
    ("closed_loop", "if b > a:", "`>` -> `>=`", "equivalent",
     "the edges are sorted and unique (built from a set), so b > a always"),
    ("closed_loop", "self.out.filled[(self.out.t > a) & (self.out.t <= b)] = False", "`<=` -> `<`",
     "equivalent in effect", "the segment failed before b, so its row at b was never filled: it is pending anyway"),
    ("closed_loop", "event.direction = -2", "`1` -> `2`", "equivalent", "solve_ivp reads only the sign of direction"),
    *[("closed_loop", "abs(a - t_samp[k + 1])", c, "equivalent",
       "the edges hold the sample times themselves (the same floats as t_samp): |a - t_k| is exactly 0 at a "
       "sample, and any non-negative slack accepts it") for c in (
        "`<=` -> `<`", "`1e-9` -> `1.1000000000000001e-09`", "`*` -> `/`", "`1.0` -> `1.1`")],
    ("closed_loop", "if digital.noise > 0:", "`>` -> `>=`", "equivalent in effect",
     "with noise 0 the draw adds 0.0 and max(m, 0) changes only a negative measurement, of a plant driven "
     "below zero (a run the runner refuses, check_non_negative)"),
    *[("closed_loop", "h = 1e-7 * max(1.0, abs(xc[j]))", c, "equivalent in effect",
       "the step of the differences of the controller's own block; the held Jacobian only steers BDF's Newton "
       "iteration, and it matches differences of the held rhs to 1e-4 with each step") for c in (
        "`1e-7` -> `1.1e-07`", "`*` -> `/`", "`1.0` -> `1.1`")],
    ("closed_loop", "dense = self.digital.delay > 0", "`>` -> `>=`", "equivalent in effect",
     "a dense solution is kept that no delay reads (memory only)"),
    ("closed_loop", "ks = np.nonzero((self.t_seen > a)", "`>` -> `>=`", "equivalent",
     "an analyser time at t = a is recorded again with the same state (the segment's start, where the one "
     "before ended); with delay >= 0 instead of > 0 the recorded states are never read (no delay)"),
    *[("closed_loop", text, "`>` -> `>=`", "equivalent", "with stop == i (or j) the slices are empty")
      for text in ("if stop > i:", "if stop > j:")],
    ("closed_loop", "if ks.size else 1", "`0` -> `1`", "equivalent",
     "with no analyser time in the segment ks is empty, so the zip over ks[j:stop] is empty whatever stop is"),
    ("closed_loop", "return np.empty((t_eval.size, 1))", "`0` -> `1`", "equivalent",
     "only for a controller without states, whose rows[:, n:] has no columns: numpy broadcasts (k, 1) into (k, 0)"),
    ("closed_loop", "mxstep=50001", "`50000` -> `50001`", "equivalent in effect",
     "LSODA's step limit per output interval, never reached"),
    ("closed_loop", 'if self.method != "LSODA" and not self.digital.sampled:', "`==` -> `!=`",
     "equivalent in effect", "the continuous loop on a dense plant runs by DOP853 instead of LSODA (and a sparse "
     "one by LSODA instead of BDF): the same trajectory to the tolerance"),
    ("closed_loop", 'if info["message"] == "Integration successful."', "`!=` -> `==`", "equivalent in effect",
     "a successful LSODA segment is redone by DOP853 (cost only)"),
    *[("closed_loop", '(int(info["nfe"][-1]), int(info["nje"]', c, "not killed (a statistic)",
       "LSODA's Jacobian count in info['njev'] and info['nlu'] of the continuous loop: ODEPACK differences its "
       "Jacobian inside, so no count outside can be compared; a wrong index under-reports that statistic only")
      for c in ("`-` -> `+`", "`1` -> `2`")],
    *[("closed_loop", "measure(rows[:, :n].T, t))", c, "equivalent in effect",
       "the guard tested on LSODA's output rows only decides whether the segment is redone by DOP853 with the "
       "guard as an event: a looser test redoes more segments (cost); a guard exactly 0 on a row is the event's")
      for c in ("`<=` -> `<`", "`0` -> `1`")],
    *[("closed_loop", text, "`*` -> `/`", "equivalent", "x / 1.0 == x * 1.0 exactly in IEEE arithmetic")
      for text in ("R = np.asarray(self.setpoint(t_out), float) / np.ones(t_out.size)",
                   "sig[key] = np.asarray(val, float) / np.ones(t_out.size)")],
    *[("open_loop", "n = int(np.floor(t_end / dt_out + 1e-9))", c, "equivalent",
       "n one lower where t_end / dt_out is within 1e-9 of an integer: t_end is then appended as the last time, "
       "the grid it would have ended with") for c in ("`+` -> `-`", "`1e-9` -> `1.1000000000000001e-09`")],
    *[("open_loop", "if t_end - t[-1] > 1e-9 * max(1.0, t_end):", c, "equivalent in effect",
       "the slack under which the last multiple of dt_out counts as t_end: no grid has a gap that close to it")
      for c in ("`>` -> `>=`", "`1e-9` -> `1.1000000000000001e-09`", "`*` -> `/`", "`1.0` -> `1.1`")],
    *[("open_loop", "t1, t2 = a + 0.25 * (b - a), a + 0.75 * (b - a)", c, "equivalent in effect",
       "any two points inside (a, b) give the same affine piece, to rounding")
      for c in ("`0.25` -> `0.275`", "`0.75` -> `0.8250000000000001`")],
    *[("switched", "h = 1e-6 * max(1.0, abs(t))", c, "equivalent in effect",
       "the step of the setpoint's difference quotient: S* is piecewise linear, so any step inside a piece gives "
       "its slope to rounding") for c in ("`1e-6` -> `1.1e-06`", "`*` -> `/`", "`1.0` -> `1.1`")],
    *[("switched", "/ (hi - lo) if hi > lo else 0.0", c, "equivalent",
       "hi <= lo only on a segment of zero length (a = b), which is never integrated")
      for c in ("`>` -> `>=`", "`0.0` -> `1.0`")],
    ("switched", "k = len(switching.surfaces(mode, ", "`0.0` -> `1.0`", "equivalent",
     "only the number of a mode's surfaces is read here, and it does not depend on (e, de, F_law)"),
    ("switched", "if F != clipped:", "`!=` -> `==`", "equivalent in effect",
     "while sliding, F_law stays on the bound (the sliding motion keeps it there), so the clipped law and the "
     "bound differ by its drift only, far below the tolerance"),
    *[("switched", text, c, "equivalent in effect",
       "the Zeno limit of 20000 switches per segment lowered by one or halved: no loop of the tests comes near it")
      for text, c in (("switches = 0", "`0` -> `1`"), ("switches += 1", "`1` -> `2`"))],
    ("switched", "rows = np.asarray(sol.y, float).reshape(y.size, -2)", "`1` -> `2`", "equivalent", _RESHAPE),
    ("switched", "ye = step.y[:, -1]", "`-` -> `+`", "equivalent",
     "the nudge is one step of solve_ivp from t to te: step.y has two columns, and column 1 is the last"),
    *[("switched", text, c, "equivalent in effect",
       "the nudge through a switch that makes no progress (reached by a loop that starts on a bound, "
       "test_switched.py): its threshold, its size and even its direction move the loop by about 1e-7 h of its "
       "motion, below the integration's tolerance") for text, c in (
        ("if te - t <= _NUDGE * max(1.0, t):", "`-` -> `+`"), ("if te - t <= _NUDGE * max(1.0, t):", "`<=` -> `<`"),
        ("if te - t <= _NUDGE * max(1.0, t):", "`*` -> `/`"), ("if te - t <= _NUDGE * max(1.0, t):", "`1.0` -> `1.1`"),
        ("te = min(b, t + _NUDGE * max(1.0, t))", "`+` -> `-`"), ("te = min(b, t + _NUDGE * max(1.0, t))", "`*` -> `/`"),
        ("te = min(b, t + _NUDGE * max(1.0, t))", "`1.0` -> `1.1`"))],
    ("radau", "multiplier = 1.0", "`1.0` -> `1.1`", "equivalent",
     "the multiplier enters as min(1.0, multiplier): 1.1 gives 1.0 as well"),
    ("radau", "or error_norm == 0:", "`0` -> `1`", "equivalent in effect",
     "at error_norm = 0 the other branch gives an infinite multiplier, which min(1.0, ...) caps to 1 as well; "
     "the branch now also takes error_norm = 1.0 exactly, which no accepted step has"),
    *[("radau", "self.newton_tol = max(10 * EPS / self.rtol, min(0.03, self.rtol ** 0.5))", c, "equivalent",
       "for rtol between 1e-11 and 9e-4 (the loops use 1e-6 to 1e-10) max and min pick rtol ** 0.5, which "
       "these constants do not touch") for c in ("`10` -> `11`", "`/` -> `*`", "`0.03` -> `0.033`")],
    *[("radau", text, "`0.0` -> `1.0`", "equivalent", "restart() and step() set it before anything reads it")
      for text in ("self.t = self.t_bound = 0.0", "self.t_old = 0.0")],
    *[("radau", "self.h_abs = 1e-3 * (self.t_bound - self.t)", c, "equivalent in effect",
       "the first step of the first interval when none is given (1e-3 of the interval; at t = 0, where the "
       "loops start, t_bound + t is t_bound - t); the step-size control takes over after one step")
      for c in ("`1e-3` -> `0.0011`", "`*` -> `/`", "`-` -> `+`")],
    *[("radau", "if rate is not None and (rate >= 1 or rate ** (NEWTON_MAXITER - k)", c,
       "not killed (untested path)",
       "the early exit of a Newton iteration that diverges or is predicted to miss its tolerance: the test "
       "problems and the loops converge in a few iterations and never take it (SciPy's Radau, compared step by "
       "step, takes the same steps)") for c in ("`>=` -> `>`", "`/` -> `*`", "`1` -> `2`", "`-` -> `+`",
                                                "`>` -> `>=`")],
    *[("radau", "if dW_norm == 0 or rate is not None and rate / (1 - rate) * dW_norm < self.newton_tol:", c,
       "equivalent in effect", "Newton's convergence test at exactly zero correction or exactly its tolerance, "
       "values no iteration meets") for c in ("`0` -> `1`", "`<` -> `<=`")],
    *[("radau", text, c, "equivalent in effect",
       "the floor of the step size (10 ulps of t), which no integration comes near")
      for text, c in (("min_step = 10 * abs(np.nextafter(t, np.inf) - t)", "`10` -> `11`"),
                      ("if h_abs < min_step:", "`<` -> `<=`"))],
    *[("radau", text, "`>` -> `>=`", "equivalent in effect",
       "an error norm of exactly 1.0, which no step meets") for text in (
        "if rejected and error_norm > 1:", "if error_norm > 1 or not np.isfinite(error_norm):")],
    *[("radau", "recompute_jac = n_iter > 2 and rate > 1e-3", c, "equivalent in effect",
       "when the Jacobian is evaluated again (cost only): the Newton iteration converges either way")
      for c in ("`>` -> `>=`", "`1e-3` -> `0.0011`")],
    ("radau", "if not recompute_jac and factor < 1.2:", "`<` -> `<=`", "equivalent in effect",
     "a step-size factor of exactly 1.2, which no step meets"),
    ("radau", "if x.ndim else np.tile(x, 3)", "`3` -> `4`", "equivalent (unreachable)",
     "_dense is only called with arrays of times (step's Newton start, dense()), never a scalar"),
    *[("stability", "start = a * M if k >= 0 else b * M", c, "equivalent",
       "the two branches differ only for k = b - a = 0, where a = b and a * M == b * M")
      for c in ("`>=` -> `>`", "`0` -> `1`")],
    ("open_loop", "rhs = lambda y, F, xin: system.rhs(0.0, y, F, xin)", "`0.0` -> `1.0`", "equivalent",
     "the discretised system is autonomous: rhs does not read t"),
    ("open_loop", "mxstep=50001", "`50000` -> `50001`", "equivalent in effect",
     "LSODA's step limit per output interval, never reached"),
    *[("open_loop", text, "`*` -> `/`", "equivalent", "x / 1.0 == x * 1.0 exactly in IEEE arithmetic") for text in (
        "F = np.asarray(inputs.F(t_out), float) * np.ones(nt)",
        "sig[key] = np.asarray(f(t_out) if callable(f) else f, float) * np.ones(nt)")],
    ("open_loop", "if b <= a:", "`<=` -> `<`", "equivalent",
     "the edges are 0, the breakpoints inside (0, t_end) from a sorted set, and t_end: b > a always"),
    ("open_loop", "if t_eval.size == 1 or t_eval[-1] < b:", "`0` -> `1`", "equivalent in effect",
     "a one-row segment ending at b gets b again; that extra row lies beyond stop - done and is not stored"),
]


#: the modules whose every operator and number inside a function is mutated by :func:`generated`
AUTO = {"performance": PERF, "kinetics": KIN, "finite_differences": FD, "characteristics": CHAR,
        "collocation": COLL, "system": SYS, "steady": STEADY, "zero_dynamics": ZD, "closed_loop": LOOP,
        "open_loop": OPEN, "stability": STAB, "radau": RADAU, "switched": SWITCHED}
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
            continue  # the condition of an argument check: validation, not numerics (tests/*/test_*.py cover it)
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


#: the scores of the partial run of 2026-12-15 (same planter, older tests), before five modules joined ``AUTO``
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

The pass of 2026-12-19 added collocation, system, steady, zero_dynamics and closed_loop to
`AUTO`.  Their first runs, before the kill tests (then tests/test_mutation_kills_core.py) they prompted:

| module | first run | tests then |
| --- | --- | --- |
| collocation | 192 / 226 (85 %) | the module's own tests (collocation.py before its dispersion operator) |
| system | 120 / 167 (72 %) | with the first kill tests (rhs, Jacobians, node-major forms) |
| steady | 5 / 20 (25 %) | with the first kill tests (Newton's root and its quadratic convergence) |
| zero_dynamics | 8 / 8 (100 %) | with the kill test on the stability margin |
| closed_loop | 91 / 184 (49 %) | the loop tests (hand-written PI loops; test_closed_loop.py) |
| closed_loop | 108 / 184 (59 %) | + test_radau.py (the BDF path) and the first parts tests (pattern, columns, held Jacobian) |
| open_loop | 32 / 83 (39 %) | test_open_loop.py and the kill tests of the core |
| stability | 6 / 10 (60 %) | test_stability.py and the kill tests of the core |
| switched | 20 / 48 (42 %) | test_switched.py (against plain BDF; the issue's limit cycle) |

The survivors of those first runs pointed at a real defect: a closed loop whose output grid rounded above
t_end (7 x 0.1 = 0.7000000000000001) left its last row as uninitialised memory (S_out = 5e241 at t = 0.7 h);
output_times now ends exactly at t_end (tests/core/test_open_loop_bookkeeping.py).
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
    """Markdown: killed / planted per module over hand-planted and generated mutants together, and the score
    once the survivors explained as equivalent (or equivalent in effect) are set aside."""
    lines = ["## Score per module", "", "killed / planted; then with the equivalent survivors set aside (the usual "
             "mutation score), and with those equivalent in effect (a change below the code's own tolerance) set "
             "aside too.", "", "| module | killed | planted | score | equivalent | score without them | "
             "equivalent in effect | score without both | other survivors |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]

    def pct(k, n):
        return "100 %" if k == n else f"{100 * k / max(1, n):.1f} %"

    def row(name, rs):
        fates = [f for _, f, _ in rs if f != "stale"]
        killed = fates.count("killed")
        verdicts = [explain(m)[0] for m, f, _ in rs if f == "survived"]
        eq = sum(1 for v in verdicts if v in ("equivalent", "equivalent (unreachable)"))
        eff = verdicts.count("equivalent in effect")
        rest = len(fates) - eq - eff
        return (f"| {name} | {killed} | {len(fates)} | {pct(killed, len(fates))} | {eq} | "
                f"{pct(killed, len(fates) - eq)} | {eff} | {pct(killed, rest)} | {rest - killed} |")

    for mod in sorted({m.module for m, _, _ in results}):
        lines.append(row(mod, [r for r in results if r[0].module == mod]))
    lines.append(row("**all**", results))
    return "\n".join(lines) + "\n"


def _cell(text: str) -> str:
    return text.replace("|", chr(92) + "|")


def explain(m: Mutant) -> tuple[str, str]:
    """``(verdict, reason)`` of a survivor from :data:`EXPLAINED`, or ``('NOT EXPLAINED', '')``."""
    line = m.old.rstrip("\n").splitlines()[-1]  # the mutated line (a mutant may carry the line before)
    after = m.new.rstrip("\n").splitlines()[-1]
    for module, text, change, verdict, reason in EXPLAINED:
        if m.module == module and (text in line or text in after) and change in m.what:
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


def _load(files) -> tuple[list, list, list[str]]:
    """Hand and generated results and the run lines of saved runs; a later file replaces the modules of earlier ones."""
    hand, auto, runs = [], [], []
    for name in files:
        data = json.loads(Path(name).read_text())
        mods = {r["module"] for r in data["hand"] + data["auto"]}
        hand = [x for x in hand if x[0].module not in mods]
        auto = [x for x in auto if x[0].module not in mods]
        for key, out in (("hand", hand), ("auto", auto)):
            out += [(Mutant(r["module"], r["path"], r["old"], r["new"], r["what"]), r["fate"], r["secs"])
                    for r in data[key]]
        runs.append(f"* {', '.join(sorted(mods))}: {data['run']}")
    return hand, auto, runs


def _save(name: str, hand, auto, run_line: str) -> None:
    def rows(results):
        return [dict(module=m.module, path=m.path, old=m.old, new=m.new, what=m.what, fate=f, secs=round(s, 1))
                for m, f, s in results]
    Path(name).write_text(json.dumps({"run": run_line, "hand": rows(hand), "auto": rows(auto)}, indent=0))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--module", action="append", choices=sorted(TESTS), help="only this module (repeatable)")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per mutant before it counts as killed")
    ap.add_argument("--auto", action="store_true",
                    help="also every operator and number of the function bodies of " + ", ".join(sorted(AUTO)))
    ap.add_argument("--auto-only", action="store_true", help="only the generated mutants")
    ap.add_argument("--jobs", type=int, default=1, help="scratch copies planted in parallel (default 1)")
    ap.add_argument("--save", help="also write this run's results as JSON (for --merge)")
    ap.add_argument("--rerun", metavar="JSON",
                    help="plant again only the survivors of this saved run and keep its killed ones (valid while "
                         "the modules' tests only grew: a test added can kill a mutant, never revive one)")
    ap.add_argument("--timed-out", type=float, default=float("inf"), metavar="SECONDS",
                    help="with --rerun: plant again also the mutants 'killed' after this long (a timeout of a "
                         "loaded machine, not a hang)")
    ap.add_argument("--skip-killed", metavar="JSON",
                    help="do not plant again a mutant (the same text substitution) this saved run killed: count it "
                         "killed (valid while the module's tests only grew)")
    ap.add_argument("--merge", nargs="+", metavar="JSON",
                    help="plant nothing: write the report of these saved runs (a later one replaces a module)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "mutation.md"))
    args = ap.parse_args(argv)
    modules = set(args.module) if args.module else None
    start = time.perf_counter()
    hand, auto = [], []
    command = " ".join(["benchmarks/mutation.py", *(argv if argv is not None else sys.argv[1:])])
    if args.merge:
        hand, auto, runs = _load(args.merge)
        head = "Assembled by `" + command + "` from the runs\n\n" + "\n".join(runs)
    elif args.rerun:
        old_hand, old_auto, _ = _load([args.rerun])
        prev = json.loads(Path(args.rerun).read_text())["run"]
        again = run(None, args.timeout, [m for m, f, s in old_hand + old_auto
                                         if f == "survived" or s >= args.timed_out], jobs=args.jobs)
        fate = {(m.path, m.old, m.new): (f, s) for m, f, s in again}
        hand, auto = ([(m, *fate.get((m.path, m.old, m.new), (f, s))) for m, f, s in old]
                      for old in (old_hand, old_auto))
        head = (f"{prev}; its {len(again)} survivors (and timeouts) planted again on "
                f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} by `{command}` "
                f"({(time.perf_counter() - start) / 60:.1f} min)")
        if args.save:
            _save(args.save, hand, auto, head)
    else:
        done, reused = {}, []
        if args.skip_killed:
            old_hand, old_auto, _ = _load([args.skip_killed])
            done = {(m.path, m.old, m.new): s for m, f, s in old_hand + old_auto if f == "killed"}

        def plant(mutants):
            mutants = [m for m in mutants if not modules or m.module in modules]
            fresh = run(modules, args.timeout, [m for m in mutants if (m.path, m.old, m.new) not in done], args.jobs)
            fate = {(m.path, m.old, m.new): (f, s) for m, f, s in fresh}
            reused.extend(m for m in mutants if (m.path, m.old, m.new) not in fate)
            return [(m, *fate.get(k, ("killed", done.get(k)))) for m in mutants for k in [(m.path, m.old, m.new)]]

        if not args.auto_only:
            hand = plant(MUTANTS)
        if args.auto or args.auto_only:
            auto = plant([m for mod in sorted(AUTO) if not modules or mod in modules for m in generated(mod)])
        head = (f"Run of {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}: `{command}`, {len(hand) + len(auto)} "
                f"mutants in {(time.perf_counter() - start) / 60:.1f} min ({args.jobs} scratch copies in parallel)"
                + (f", {len(reused)} of them killed by that run and not planted again." if done else "."))
        if args.save:
            _save(args.save, hand, auto, head.removeprefix("Run of "))
    text = (f"# Mutation score of the numerical core\n\n{head}\n\n" + BEFORE + "\n" + scores(hand + auto) + "\n")
    if hand:
        text += report(hand) + "\n"
    if auto:
        text += report(auto, "Generated mutants (every operator and number)") + "\n"
    text += survivors(hand + auto) + "\n" + MUTMUT
    if args.merge or not args.module or args.out != ap.get_default("out"):
        Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
