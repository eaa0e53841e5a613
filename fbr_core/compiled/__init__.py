"""Compiled kernels: the plant's right-hand side, its banded Jacobian and the Radau integrator in machine code.

The interpreter, not the arithmetic, bounds a run on a 400-cell plant: every
step of the banded Radau makes about eight right-hand sides and two band
factorisations through dozens of NumPy calls each.  This package generates
one module per network from its rate expressions
(:mod:`fbr_core.compiled.codegen`), compiles it with numba (cached on disk)
and runs whole held intervals of a sampled loop, and the open loop's
right-hand sides, in it (:mod:`fbr_core.compiled.plant`).

The Python path stays: ``kernel = "python"`` (a setting, or
:func:`kernel_mode` here) runs everything as before, and the tests compare
the two on the checks that pin numbers.
"""

from __future__ import annotations

import contextlib
import contextvars

__all__ = ["KERNELS", "kernel_mode", "mode"]

#: the kernel modes: machine code where it applies, or the Python objects everywhere
KERNELS = ("compiled", "python")

_MODE: contextvars.ContextVar = contextvars.ContextVar("fbr_kernel", default="compiled")


def mode() -> str:
    """The kernel mode of the current context: "compiled" (the default) or "python"."""
    return _MODE.get()


@contextlib.contextmanager
def kernel_mode(name: str):
    """Run the body with kernel mode ``name`` ("compiled" or "python"); the previous mode afterwards."""
    if name not in KERNELS:
        raise ValueError(f"kernel must be one of {', '.join(KERNELS)}, got {name!r}")
    token = _MODE.set(name)
    try:
        yield
    finally:
        _MODE.reset(token)
