"""A checked model file compiled into a model preset: vectorised rates and their exact Jacobian.

The rate expressions become sympy expressions (walked from their checked
syntax trees, never executed), are differentiated symbolically, and are
compiled once per file with :func:`sympy.lambdify` into NumPy functions of
the concentrations and the parameters.  :class:`FileModel` holds them;
:meth:`FileModel.preset` gives the preset of one set of parameter values
(a frozen dataclass with the bed and the parameters as fields, following
the preset contract of :mod:`fbr_core.model.base`).

A rate sees every concentration clipped at zero (round-off below zero
cannot make it negative or complex), and 0/0 where concentrations vanish
counts as 0.
"""

from __future__ import annotations

import ast
import dataclasses
import math
from functools import lru_cache

import numpy as np
import sympy

from fbr_core.errors import InputError
from fbr_core.fields import FieldSpec
from fbr_core.inputs import Constant
from fbr_core.model.expressions import evaluate, parse_expression
from fbr_core.model.file_checks import NUMPY_FUNCTIONS, CheckedModel
from fbr_core.model.network import RateExpressions, ReactionNetwork
from fbr_core.model.profile import exact_steady_state

__all__ = ["FileModel", "FilePreset", "SYMPY_FUNCTIONS"]

#: the functions of an expression on sympy symbols
SYMPY_FUNCTIONS = {"exp": sympy.exp, "log": sympy.log, "sqrt": sympy.sqrt, "min": sympy.Min, "max": sympy.Max}


#: the functions of the compiled kernels: on arrays, and on plain floats
NUMPY_NAMESPACE = {"__builtins__": {}, **NUMPY_FUNCTIONS}
FLOAT_NAMESPACE = {"__builtins__": {}, "exp": math.exp, "log": math.log, "sqrt": math.sqrt, "min": min, "max": max}


def _sympy(expr, symbols: dict):
    return sympy.sympify(evaluate(expr, symbols, SYMPY_FUNCTIONS))


def _generated(exprs, args, namespace: dict):
    """``f(*args)`` -> tuple of the expressions' values, compiled from their checked syntax trees.

    The source compiled is regenerated from the trees (:func:`ast.unparse`),
    which hold only names, numbers, arithmetic and the five functions, so
    the arithmetic runs in the order the file writes it.
    """
    body = "".join(f"({ast.unparse(e.tree)}), " for e in exprs)
    code = compile(f"def kernel({', '.join(args)}):\n    return ({body})\n", "<model file>", "exec")
    scope = dict(namespace)
    exec(code, scope)  # noqa: S102 (generated from the checked trees, see above)
    return scope["kernel"]


class _Kernel:
    """Array values of expressions, shape (count,) + shape; 0/0 (NaN) counts as 0."""

    def __init__(self, f, count: int):
        self.f, self.count = f, count

    def __call__(self, conc, params, shape):
        out = np.zeros((self.count,) + shape)
        if self.count == 0:
            return out
        with np.errstate(all="ignore"):
            for k, v in enumerate(self.f(*conc, *params)):
                out[k] = v
        np.copyto(out, 0.0, where=np.isnan(out))
        return out


def _jacobian_kernel(exprs, args):
    f = sympy.lambdify(args, list(exprs), modules="numpy", cse=True) if exprs else None
    return _Kernel(f, len(exprs))


class FileModel:
    """A checked model file, compiled (see the module docstring).

    Parameters
    ----------
    checked : CheckedModel
        The file's records and expressions, checked.
    reference : str
        How settings name it: ``file:PATH``.
    digest : str
        SHA-256 of the file's bytes (hex).
    rebuild : callable
        ``rebuild(reference, fields) -> preset``: a module-level function that loads the file again
        (how a preset is unpickled in another process).
    """

    def __init__(self, checked: CheckedModel, reference: str, digest: str, rebuild=None):
        self.checked, self.reference, self.digest, self.rebuild = checked, reference, digest, rebuild
        text = checked.text
        self.name, self.description, self.source = text.name, text.description, text.source
        self.parameters = tuple(p.name for p in text.parameters)
        self.fixed, self.flowing = checked.fixed, checked.flowing
        self.reactions = tuple(r.name for r in text.reactions)
        names = (*self.fixed, *self.flowing, *self.parameters)
        syms = {n: sympy.Symbol(n, real=True) for n in names}
        conc = [syms[n] for n in (*self.fixed, *self.flowing)]
        par = [syms[n] for n in self.parameters]
        rates = [_sympy(e, syms) for e in checked.rates]
        self.rate_exprs = tuple(rates)
        m = len(self.reactions)
        self._rates = _Kernel(_generated(checked.rates, names, NUMPY_NAMESPACE), m)
        self._float_rates = _generated(checked.rates, names, FLOAT_NAMESPACE)
        self._jac1 = _jacobian_kernel([sympy.diff(r, syms[c]) for r in rates for c in self.fixed], conc + par)
        self._jac2 = _jacobian_kernel([sympy.diff(r, syms[c]) for r in rates for c in self.flowing], conc + par)
        zero = parse_expression(0)
        cells = [checked.yields.get((c, r), zero) for c in (*self.fixed, *self.flowing) for r in self.reactions]
        self._yields = _generated(cells, self.parameters, FLOAT_NAMESPACE)
        steady_args = (*self.flowing, *self.parameters)
        self._steady = _Kernel(_generated([checked.steady[c] for c in self.fixed], steady_args, NUMPY_NAMESPACE),
                               len(self.fixed)) if all(c in checked.steady for c in self.fixed) else None
        self._guess = _Kernel(_generated([checked.guess.get(c, checked.steady.get(c)) for c in self.fixed],
                                         steady_args, NUMPY_NAMESPACE), len(self.fixed))
        self.preset_class = _preset_class(self)

    @property
    def warnings(self) -> tuple:
        return self.checked.warnings

    def fields(self) -> tuple:
        """The parameters as settings fields (group Model, the file's ranges, sliders and descriptions)."""
        out = []
        for p in self.checked.text.parameters:
            ui = p.slider or _slider(p)
            out.append(FieldSpec(p.name, "float", p.value, p.unit, p.description or f"parameter of {self.name}",
                                 p.lo, p.hi, p.lo_open, False, (), "Model", ui))
        return tuple(out)

    def defaults(self) -> dict:
        """The settings this model changes the default of: the bed's A and H, m^2 and m."""
        return {"A": self.checked.text.A, "H": self.checked.text.H}

    def preset(self, values, A: float, H: float):
        """The preset of parameter ``values`` (name -> value) in a bed of cross-section A (m^2) and height H (m)."""
        return self.preset_class(A=A, H=H, **{k: float(values[k]) for k in self.parameters})

    # the kernels, for a preset's parameter values ``pv`` (a tuple in the order of ``parameters``)

    def network(self, pv: tuple, A: float, H: float) -> ReactionNetwork:
        """The :class:`ReactionNetwork` of parameter values ``pv`` (g/l/h rates, exact Jacobian)."""
        n1, n2, m = len(self.fixed), len(self.flowing), len(self.reactions)
        K = np.asarray(self._yields(*pv), float).reshape(n1 + n2, m)
        kr, k1, k2, st, gu = self._rates, self._jac1, self._jac2, self._steady, self._guess

        def clipped(rows):
            return [np.maximum(c, 0.0) for c in rows]

        def rates(xi1, xi2):
            return kr(clipped(xi1) + clipped(xi2), pv, np.shape(xi2[0]))

        def rates_jacobian(xi1, xi2):
            c, shape = clipped(xi1) + clipped(xi2), np.shape(xi2[0])
            return (k1(c, pv, shape).reshape((m, n1) + shape), k2(c, pv, shape).reshape((m, n2) + shape))

        def fixed_steady(xi2):
            return st(clipped(xi2), pv, np.shape(xi2[0]))

        def fixed_guess(xi2):
            return gu(clipped(xi2), pv, np.shape(xi2[0]))

        return ReactionNetwork(fixed=self.fixed, flowing=self.flowing, K1=K[:n1] if n1 else np.zeros((0, m)),
                               K2=K[n1:], rates=rates, rates_jacobian=rates_jacobian,
                               fixed_steady=fixed_steady if st is not None else None, fixed_guess=fixed_guess,
                               float_sources=_float_sources(self, K, pv, rates, n1), A=A, H=H,
                               name=self.name,
                               expressions=RateExpressions((*self.fixed, *self.flowing), self.parameters,
                                                           tuple(float(v) for v in pv),
                                                           tuple(e.text for e in self.checked.rates)))


def _float_sources(model: "FileModel", K: np.ndarray, pv: tuple, rates, n1: int):
    """``float_sources(x1, x2)`` of the fused loop: ``K phi`` node by node on plain floats (component-major).

    One generated loop over the nodes with the rates written inline and the
    nonzero yields as constants, so that it costs what the arithmetic costs.
    """
    n2 = len(model.flowing)
    ks = [f"_K{i}_{j}" for i in range(len(K)) for j in range(len(K[0]))]
    lines = [f"def _make({', '.join((*model.parameters, *ks))}):",  # internal names start with _, a file's cannot
             "    def _float_sources(_x1, _x2):",
             f"        _M = _len(_x2) // {n2}",
             f"        _s1 = [0.0] * ({n1} * _M)",
             f"        _s2 = [0.0] * ({n2} * _M)",
             "        for _j in _range(_M):"]
    for c, name in enumerate(model.fixed):
        lines.append(f"            {name} = _x1[{c} * _M + _j]; {name} = {name} if {name} > 0.0 else 0.0")
    for c, name in enumerate(model.flowing):
        lines.append(f"            {name} = _x2[{c} * _M + _j]; {name} = {name} if {name} > 0.0 else 0.0")
    for r, expr in enumerate(model.checked.rates):
        lines.append(f"            _r{r} = ({ast.unparse(expr.tree)})")
    for i in range(len(K)):
        terms = " + ".join(f"_K{i}_{j} * _r{j}" for j in range(len(K[0])) if K[i][j] != 0.0) or "0.0"
        target = f"_s1[{i} * _M + _j]" if i < n1 else f"_s2[{i - n1} * _M + _j]"
        lines.append(f"            {target} = {terms}")
    lines += ["        return _s1, _s2", "    return _float_sources"]
    scope = {**FLOAT_NAMESPACE, "_len": len, "_range": range}
    exec(compile("\n".join(lines) + "\n", "<model file>", "exec"), scope)  # noqa: S102 (from the checked trees)
    fast = scope["_make"](*pv, *(float(k) for k in K.ravel()))
    K_ = K

    def float_sources(x1, x2):
        try:
            return fast(x1, x2)
        except (ArithmeticError, ValueError):  # 0/0 where concentrations vanish: the array kernel's rule
            M = len(x2) // n2
            a1 = np.asarray(x1, float).reshape(n1, M)
            a2 = np.asarray(x2, float).reshape(n2, M)
            s = K_ @ rates(a1, a2)
            return s[:n1].ravel().tolist(), s[n1:].ravel().tolist()

    return float_sources


def _slider(p) -> tuple:
    """A slider for a parameter whose file gives none: from its minimum to twice its value (or its maximum)."""
    end = p.hi if p.hi is not None else max(2.0 * p.value, p.lo + 1.0)
    end = min(end, max(2.0 * p.value, p.lo + 1.0))
    step = 10.0 ** math.floor(math.log10((end - p.lo) / 100.0))
    return (p.lo, end, step)


class FilePreset:
    """What every file model's preset shares (the preset contract); the fields are the bed and the parameters."""

    _model: FileModel

    def _values(self) -> tuple:
        return tuple(getattr(self, k) for k in self._model.parameters)

    def network(self) -> ReactionNetwork:
        return _network(self._model, self._values(), self.A, self.H)

    def steady_profile(self, z, F: float, xi2_in):
        """The steady profile by integration in z (:func:`~fbr_core.model.profile.exact_steady_state`)."""
        return exact_steady_state(self.network(), F, xi2_in, z)

    def inlet(self, sin) -> tuple:
        """The first flowing component from ``sin``; the others constant at their ``inlet`` (number or parameter)."""
        comps = {c.name: c for c in self._model.checked.text.components}
        rest = []
        for name in self._model.flowing[1:]:
            value = comps[name].inlet
            rest.append(Constant(float(getattr(self, value) if isinstance(value, str) else value)))
        return (sin, *rest)

    @property
    def outlet_death_rate(self) -> float:
        """The parameter the file's ``[control] death_rate`` names, 1/h."""
        name = self._model.checked.text.death_rate
        if name is None:
            raise InputError("model", self._model.reference, "a model file with [control] death_rate = "
                             "\"<parameter>\" for this controller (its observer needs the death rate of the biomass "
                             "that grows on the controlled substrate), or controller=open or pi")
        return float(getattr(self, name))

    def outlet_truth(self, X_out, S_out) -> dict:
        """No true Z and rho: a file names no yield and growth law for them (NaN: absent from the plots)."""
        nan = np.full(np.shape(S_out), np.nan)
        return {"Z_true": nan, "rho_true": nan.copy()}

    def __reduce__(self):  # a child process loads the file again from its path
        return (self._model.rebuild, (self._model.reference, dataclasses.asdict(self)))


@lru_cache(maxsize=256)
def _network(model: FileModel, pv: tuple, A: float, H: float) -> ReactionNetwork:
    return model.network(pv, A, H)


def _preset_class(model: FileModel):
    fields = [("A", float), ("H", float)] + [(k, float) for k in model.parameters]
    cls = dataclasses.make_dataclass(f"FilePreset_{model.name}", fields, bases=(FilePreset,), frozen=True)
    cls._model = model
    cls.__doc__ = f"The preset of the model file {model.reference}: {model.description}"
    return cls
