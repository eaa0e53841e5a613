"""Helpers shared by the tests (fixtures live in the conftest.py files).

* Instrumented parts: a system that counts its evaluations (:class:`CountingSystem`), a PI whose guard crosses
  at a set time (:class:`GuardedPI`), and a switch that sends every continuous segment through the mode-by-mode
  integration (:func:`force_mode_by_mode`).
* Checks of a discretised system against central differences of its own ``rhs`` (:func:`fd_linearisation`,
  :func:`transmission_zeros`, :func:`assert_derivatives_match_differences`).  Nothing there reads the analytic
  Jacobian, the flow derivative or the zero dynamics under test: the linearisation comes from
  ``DiscreteSystem.rhs`` alone, so it is a second computation of what those give.
* The command line: :func:`fbr` (a child process), :func:`cli` (in this process), :func:`cli_error` (the one
  line a refused ``fbr simulate`` prints).
* Processes: :func:`children` and :func:`grandchildren` (from /proc); a Dask cluster on 127.0.0.1
  (:func:`local_dask_cluster`).
"""

import contextlib
import io
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import scipy.linalg as sla

import fbr_core.solvers.closed_loop as closed_loop
from fbr_core import cli as fbr_cli
from fbr_core.control.pi import PIController
from fbr_core.errors import ControlLawError, SimulationError
from fbr_core.system import DiscreteSystem

#: a number of 5000 digits, for the limits of what a setting, a link or a command line may hold
DIGITS = "1" * 5000


# ---------------------------------------------------------------- instrumented parts

class CountingSystem(DiscreteSystem):
    """The system, counting its evaluations class-wide (call :meth:`reset` before a run).

    ``calls``: ``rhs``; ``node_major_calls``: ``rhs_node_major``; ``banded_jacobians``: ``jacobian_banded``.
    """

    calls = node_major_calls = banded_jacobians = 0

    @classmethod
    def reset(cls) -> None:
        cls.calls = cls.node_major_calls = cls.banded_jacobians = 0

    def rhs(self, t, x, F, xi2_in):
        type(self).calls += 1
        return super().rhs(t, x, F, xi2_in)

    def rhs_node_major(self, y, F, xi2_in):
        type(self).node_major_calls += 1
        return super().rhs_node_major(y, F, xi2_in)

    def jacobian_banded(self, y, F):
        type(self).banded_jacobians += 1
        return super().jacobian_banded(y, F)


class GuardedPI(PIController):
    """The PI law with a guard that crosses zero, downwards, at ``t_fail`` h (3.2 h by default)."""

    t_fail = 3.2

    def guard(self, t, xc, m):
        return self.t_fail - np.asarray(t, float) * np.ones(np.shape(xc)[1:] or ())

    def check(self, t, xc, m):
        if np.any(self.t_fail - np.asarray(t) <= 1e-9):
            raise ControlLawError(f"guard crossed at t = {float(np.max(t)):.9f} h")


def force_mode_by_mode(monkeypatch) -> None:
    """Make every continuous segment fail its plain integration, so that it is integrated mode by mode."""

    def give_up(self, fun, a, b, dense=False, use_events=False):
        raise SimulationError("forced: every segment goes mode by mode")

    monkeypatch.setattr(closed_loop.ClosedLoop, "_integrate", give_up)


# ---------------------------------------------------------------- central differences of rhs

def fd_linearisation(system, x, F, xin):
    """``(A, B)``: d rhs/dx (1/h) and d rhs/dF (g/l per m^3) at ``(x, F, xin)`` by central differences."""
    f = lambda xx, FF: system.rhs(0.0, xx, FF, xin)  # noqa: E731
    n = system.n
    A = np.empty((n, n))
    for j in range(n):
        h = 1e-6 * max(abs(x[j]), 1e-3)
        e = np.zeros(n)
        e[j] = h
        A[:, j] = (f(x + e, F) - f(x - e, F)) / (2 * h)
    B = (f(x, 1.01 * F) - f(x, 0.99 * F)) / (0.02 * F)  # rhs is affine in F: exact to round-off
    return A, B


def transmission_zeros(system, x, F, xin):
    """Finite generalized eigenvalues (1/h) of ``[[A, B], [C, 0]] - s diag(I, 0)``, C the outlet row (QZ)."""
    A, B = fd_linearisation(system, x, F, xin)
    n = system.n
    C = np.zeros(n)
    C[system.outlet_index()] = 1.0
    M = np.block([[A, B[:, None]], [C[None, :], np.zeros((1, 1))]])
    E = np.zeros((n + 1, n + 1))
    E[:n, :n] = np.eye(n)
    z = sla.eig(M, E, right=False)
    return z[np.isfinite(z)]


def assert_derivatives_match_differences(system, x, F, xin):
    """The analytic Jacobian and flow derivative against central differences, and the node-major rhs
    against the component-major one permuted; returns the dense Jacobian."""
    J = system.jacobian(x, F)
    J = J.toarray() if hasattr(J, "toarray") else np.asarray(J)
    eps = 1e-6
    Jfd = np.column_stack([(system.rhs(0, x + eps * e, F, xin) - system.rhs(0, x - eps * e, F, xin)) / (2 * eps)
                           for e in np.eye(system.n)])
    np.testing.assert_allclose(J, Jfd, rtol=1e-5, atol=1e-6 * np.abs(J).max())
    dF = (system.rhs(0, x, F + 1e-7, xin) - system.rhs(0, x, F - 1e-7, xin)) / 2e-7
    np.testing.assert_allclose(system.flow_derivative(x, xin), dF, rtol=1e-6, atol=1e-6)
    perm = system.node_order
    np.testing.assert_allclose(system.rhs_node_major(x[perm], F, xin), system.rhs(0, x, F, xin)[perm],
                               rtol=1e-12, atol=1e-12)
    return J


# ---------------------------------------------------------------- the command line

def fbr(*args, timeout=300):
    """``(exit code, stdout, stderr)`` of ``python -m fbr_core.cli args`` in a child process."""
    proc = subprocess.run([sys.executable, "-m", "fbr_core.cli", *args], capture_output=True, text=True,
                          timeout=timeout)
    return proc.returncode, proc.stdout, proc.stderr


def cli(*argv):
    """``(exit code, stdout, stderr)`` of ``fbr argv`` run in this process."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = fbr_cli.main(list(argv))
    return code, out.getvalue(), err.getvalue()


def cli_error(*argv) -> str:
    """The one line ``fbr simulate ...`` prints for bad input, without its ``fbr: `` prefix."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert fbr_cli.main(["simulate", *argv, "--out", os.devnull]) == 2
    return err.getvalue().strip().removeprefix("fbr: ")


# ---------------------------------------------------------------- processes

def _parents() -> dict:
    """pid -> parent pid of every process (/proc)."""
    parents = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                parents[int(d.name)] = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                pass
    return parents


def children(pid):
    """Process ids one level below ``pid`` (/proc): e.g. a pool's workers."""
    return [c for c, pp in _parents().items() if pp == pid]


def alive(pids) -> list:
    """The processes of ``pids`` that still exist and are not zombies (/proc)."""
    out = []
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            out.append(p)
    return out


def grandchildren(pid):
    """Process ids two levels below ``pid`` (/proc): the children the fork server forked."""
    parents = _parents()
    kids = {c for c, pp in parents.items() if pp == pid}
    return [c for c, pp in parents.items() if pp in kids]


def _dask() -> list[str]:
    exe = shutil.which("dask", path=os.path.dirname(sys.executable))
    # dask[distributed] is a dependency of fbr: its command must be there (a skip here would prove nothing)
    assert exe is not None, "the dask command is missing from the environment; reinstall fbr"
    return [exe]


@contextlib.contextmanager
def local_dask_cluster(directory: Path, root: Path, workers: int = 2):
    """Yield ``(address, worker processes)`` of a dask scheduler and ``workers`` workers on 127.0.0.1, started with
    ``root`` on their path (its scheduler file in ``directory``), all stopped afterwards."""
    dask = _dask()
    file = Path(directory) / "scheduler.json"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": str(root)}
    procs = [subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(file)], cwd=root, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        address, deadline = None, time.monotonic() + 60
        while address is None and time.monotonic() < deadline:
            time.sleep(0.1)
            try:
                address = json.loads(file.read_text())["address"]
            except (OSError, ValueError, KeyError):
                continue
        assert address.startswith("tcp://127.0.0.1:")
        for _ in range(workers):
            procs.append(subprocess.Popen([*dask, "worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                                           "--no-nanny", "--no-dashboard"], cwd=root, env=env,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client

        with Client(address, timeout="20s") as client:
            client.wait_for_workers(workers, timeout=60)
        yield address, procs[1:]
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
