"""The compiled module of a network: its kinetics generated from its rate expressions, with the plant and Radau.

For a :class:`~fbr_core.model.network.RateExpressions` the generated source
holds two functions of one node:

* ``node_sources(x, p, K, s)``: ``s = K phi(x)``, the rates written out from
  the expressions' checked syntax trees (the order of the arithmetic is the
  file's), NaN (0/0 where concentrations vanish) counted as 0;
* ``node_jacobian(x, p, K, Jb)``: ``Jb = K dphi/dx``, the partial
  derivatives by sympy, printed as Python.

``x`` are the node's concentrations (clipped at zero by the caller), ``p``
the parameter values, ``K`` the yield matrix ``[K1; K2]``.  The text of
:mod:`fbr_core.compiled.template` follows, and numba compiles the whole with
``cache=True``: the source is written to the kernel directory under its
SHA-256, so a second process, or a second session, loads the machine code
instead of compiling it.  The parameter values and yields are arguments, so
one compilation serves every value of a network's parameters.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.util
import os
import sys
import tempfile
import time
from pathlib import Path

import sympy
from sympy.printing.pycode import PythonCodePrinter

from fbr_core.model.expressions import evaluate, parse_expression
from fbr_core.model.network import RateExpressions

__all__ = ["kernel_source", "kernel_module", "kernel_directory"]

#: the prefix of every name of the network inside the generated functions (a file's names cannot start with _)
PREFIX = "_n_"
_MATH = {"exp": "math.exp", "log": "math.log", "sqrt": "math.sqrt", "min": "min", "max": "max"}
_SYMPY = {"exp": sympy.exp, "log": sympy.log, "sqrt": sympy.sqrt, "min": sympy.Min, "max": sympy.Max}


class _Renamed(ast.NodeTransformer):
    """An expression's tree with the network's names prefixed and the functions taken from ``math``."""

    def visit_Call(self, node):
        node.args = [self.visit(a) for a in node.args]
        node.func = ast.parse(_MATH[node.func.id], mode="eval").body
        return node

    def visit_Name(self, node):
        return ast.copy_location(ast.Name(PREFIX + node.id, ast.Load()), node)


class _Printer(PythonCodePrinter):
    """sympy's Python printer with the step function of a derivative of min or max."""

    def _print_Heaviside(self, expr):
        arg = self._print(expr.args[0])
        half = self._print(expr.args[1]) if len(expr.args) > 1 else "0.5"
        return f"(1.0 if {arg} > 0 else (0.0 if {arg} < 0 else {half}))"


def _rate_lines(ex: RateExpressions) -> list[str]:
    lines = []
    for r, text in enumerate(ex.rates):
        tree = _Renamed().visit(parse_expression(text).tree)
        lines += [f"    r{r} = {ast.unparse(tree)}", f"    if r{r} != r{r}:", f"        r{r} = 0.0"]
    return lines


def _jacobian_lines(ex: RateExpressions) -> list[str]:
    syms = {n: sympy.Symbol(PREFIX + n, real=True) for n in (*ex.names, *ex.parameters)}
    derivs = []
    for text in ex.rates:
        rate = sympy.sympify(evaluate(parse_expression(text), syms, _SYMPY))
        derivs += [sympy.diff(rate, syms[c]) for c in ex.names]
    shared, reduced = sympy.cse(derivs, symbols=sympy.numbered_symbols("_cse"))
    printer = _Printer({"fully_qualified_modules": True})
    lines = [f"    {printer.doprint(s)} = {printer.doprint(e)}" for s, e in shared]
    for i, e in enumerate(reduced):
        lines += [f"    d{i} = {printer.doprint(e)}", f"    if d{i} != d{i}:", f"        d{i} = 0.0"]
    return lines


def _unpack(ex: RateExpressions) -> list[str]:
    return ([f"    {PREFIX}{n} = x[{i}]" for i, n in enumerate(ex.names)]
            + [f"    {PREFIX}{n} = p[{i}]" for i, n in enumerate(ex.parameters)])


def kernel_source(ex: RateExpressions) -> str:
    """The source of the compiled module of ``ex``: ``node_sources``, ``node_jacobian``, then the template.

    It depends on the names and the rate expressions, not on the parameter values.
    """
    return _source(ex.names, ex.parameters, ex.rates)


@functools.lru_cache(maxsize=32)
def _source(names: tuple, parameters: tuple, rates: tuple) -> str:
    ex = RateExpressions(names, parameters, (), rates)
    c, m = len(ex.names), len(ex.rates)
    src = ["def node_sources(x, p, K, s):", *_unpack(ex), *_rate_lines(ex)]
    src += [f"    s[{a}] = " + " + ".join(f"K[{a}, {r}] * r{r}" for r in range(m)) for a in range(c)]
    src += ["", "", "def node_jacobian(x, p, K, Jb):", *_unpack(ex), *_jacobian_lines(ex)]
    src += [f"    Jb[{a}, {b}] = " + " + ".join(f"K[{a}, {r}] * d{r * c + b}" for r in range(m))
            for a in range(c) for b in range(c)]
    template = (Path(__file__).with_name("template.py")).read_text()
    functions = ("node_sources", "node_jacobian", "plant_rhs", "plant_jacobian", "band_lu", "band_solve", "factor",
                 "rms", "predict_factor", "newton", "dense_at", "workspace", "radau_segment", "step", "solve_stages",
                 "accept", "react_node", "characteristics_steps")
    tail = ["", "", "from numba import njit  # noqa: E402", "",
            "_compile = njit(cache=True, error_model='numpy', nogil=True)"]
    tail += [f"{f} = _compile({f})" for f in functions]
    return template + "\n\n" + "\n".join(src) + "\n" + "\n".join(tail) + "\n"


def kernel_directory() -> Path:
    """Where the generated modules and numba's cache of their machine code are kept (created if missing)."""
    for base in (Path.home() / ".cache" / "fbr", Path(tempfile.gettempdir()) / f"fbr-{os.getuid()}"):
        path = base / "kernels"
        try:
            path.mkdir(parents=True, exist_ok=True)
            if os.access(path, os.W_OK):
                return path
        except OSError:
            continue
    raise OSError("no writable directory for the compiled kernels (tried ~/.cache/fbr and the temporary directory)")


_MODULES: dict = {}


def kernel_module(ex: RateExpressions):
    """The compiled module of ``ex`` (imported once per process; its machine code cached on disk)."""
    source = kernel_source(ex)
    digest = hashlib.sha256(source.encode()).hexdigest()[:20]
    if digest in _MODULES:
        return _MODULES[digest]
    path = kernel_directory() / f"fbr_kernel_{digest}.py"
    if not path.exists() or path.read_text() != source:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(source)
        os.replace(tmp, path)
    name = f"fbr_kernel_{digest}"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # numba's cached code names its module: it must be importable by that name
    spec.loader.exec_module(module)
    _MODULES[digest] = module
    return module


def report_compile(module, started: float, label: str) -> None:
    """Say on stderr that the kernels were compiled (not loaded from the cache), and how long it took."""
    misses = sum(sum(f.stats.cache_misses.values())
                 for f in (module.radau_segment, module.plant_rhs, module.characteristics_steps))
    if misses:
        print(f"fbr: compiling kernels, once: {time.perf_counter() - started:.1f} s ({label})", file=sys.stderr)
