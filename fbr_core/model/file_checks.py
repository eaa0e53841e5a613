"""What a model file means, checked: names, units, balances, and the sign of each rate.

:func:`check_model` takes the records of :mod:`fbr_core.model.file_format`
and raises :class:`~fbr_core.model.file_format.FileProblem` (key path and
what is wrong) at the first of:

* a name that is neither a component nor a parameter, a yield of an unknown
  component, a yield that reads a concentration;
* a unit that cannot be read, a sum of different units, ``yield x rate`` that
  is not the component's unit per hour (:mod:`fbr_core.model.units`);
* a reaction that does not conserve a quantity the components declare
  (``content``), with the residual.

It returns the parsed expressions and the warnings: a rate found negative
at a non-negative state (by sampling states and the parameters' ranges).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fbr_core.model.expressions import FUNCTIONS, Expression, ExpressionError, evaluate, parse_expression
from fbr_core.model.file_format import FileProblem, ModelText
from fbr_core.model.units import Dimensioned, UNIT_FUNCTIONS, UnitCheckError, factor, parse_unit, registry, unit_text

__all__ = ["CheckedModel", "check_model", "rate_units", "conserved_quantities", "NUMPY_FUNCTIONS", "SIGN_SAMPLES"]

#: states (and parameter draws) at which every rate's sign is tried
SIGN_SAMPLES = 2000

#: the functions of an expression on NumPy arrays
NUMPY_FUNCTIONS = {"exp": np.exp, "log": np.log, "sqrt": np.sqrt,
                   "min": lambda *a: np.minimum.reduce(np.broadcast_arrays(*a)),
                   "max": lambda *a: np.maximum.reduce(np.broadcast_arrays(*a))}


@dataclass(frozen=True)
class CheckedModel:
    """A model file whose names, units and balances agree.

    Attributes
    ----------
    text : ModelText
        The records as read.
    fixed, flowing, products : tuple of str
        Component names by phase (products are counted in the balances only).
    rates : tuple of Expression
        One per reaction.
    yields : dict
        (component, reaction) -> Expression in parameters (absent: 0).
    steady, guess : dict
        fixed component -> Expression in flowing components and parameters.
    warnings : tuple of str
        One line each (a rate that can go negative).
    """

    text: ModelText
    fixed: tuple
    flowing: tuple
    products: tuple
    rates: tuple
    yields: dict
    steady: dict
    guess: dict
    warnings: tuple


def check_model(m: ModelText) -> CheckedModel:
    """Check ``m`` (see the module docstring); raise :class:`FileProblem` at the first fault."""
    comps = {c.name: c for c in m.components}
    params = {p.name: p for p in m.parameters}
    by_phase = {ph: tuple(c.name for c in m.components if c.phase == ph) for ph in ("fixed", "flowing", "product")}
    _check_names(m, comps, params, by_phase)
    rates = tuple(_expression(r.rate, f"reactions.{r.name}.rate", set(comps) - set(by_phase["product"]), comps,
                              params) for r in m.reactions)
    yields = {}
    for r in m.reactions:
        for comp, y in r.yields.items():
            where = f"reactions.{r.name}.yields.{comp}"
            if comp not in comps:
                raise FileProblem(where, f"{comp!r} is not a component; the components are {', '.join(comps)}")
            yields[comp, r.name] = _expression(y, where, set(), comps, params, what="a yield reads parameters only")
    steady, guess = {}, {}
    for c in m.components:
        for entry, out in (("steady", steady), ("guess", guess)):
            text = getattr(c, entry)
            if text is not None:
                out[c.name] = _expression(text, f"components.{c.name}.{entry}", set(by_phase["flowing"]), comps,
                                          params, what="it reads the flowing components and parameters")
        if c.phase == "fixed" and c.name not in steady and c.name not in guess:
            raise FileProblem(f"components.{c.name}", "a fixed component needs steady (its living root of "
                              "K1 phi = 0, in the flowing components) or guess (a start for Newton's method)")
    checked = CheckedModel(m, by_phase["fixed"], by_phase["flowing"], by_phase["product"], rates, yields, steady,
                           guess, ())
    _check_units(checked, comps, params)
    _check_balances(checked, comps, params)
    return CheckedModel(**{**checked.__dict__, "warnings": tuple(_sign_warnings(checked, params))})


def rate_units(cm: CheckedModel) -> tuple:
    """The unit of each reaction's rate, as text (``g VSS/l/h``)."""
    env = _units_env({c.name: c for c in cm.text.components}, {p.name: p for p in cm.text.parameters})
    return tuple(unit_text(_unit_of(rate, env, f"reactions.{r.name}.rate"))
                 for r, rate in zip(cm.text.reactions, cm.rates))


def conserved_quantities(cm: CheckedModel) -> tuple:
    """The quantities whose balance every reaction was checked for (those some component declares a content of)."""
    return tuple(sorted({q for c in cm.text.components for q in c.content}))


def _check_names(m: ModelText, comps: dict, params: dict, by_phase: dict) -> None:
    if not by_phase["flowing"]:
        raise FileProblem("components", "at least one flowing component (the first is the controlled substrate)")
    for name in comps:
        if name in params:
            raise FileProblem(f"parameters.{name}", f"{name!r} is also a component: give it another name")
    for name in (*comps, *params):
        if name in FUNCTIONS:
            raise FileProblem(f"components.{name}" if name in comps else f"parameters.{name}",
                              f"{name!r} is a function of the expressions: give it another name")
    for c in m.components:
        if isinstance(c.inlet, str) and c.inlet not in params:
            raise FileProblem(f"components.{c.name}.inlet", f"{c.inlet!r} is not a parameter")
    if m.death_rate is not None and m.death_rate not in params:
        raise FileProblem("control.death_rate", f"{m.death_rate!r} is not a parameter; the parameters are "
                          f"{', '.join(params) or 'none'}")


def _expression(text, where: str, states: set, comps: dict, params: dict, what: str = "") -> Expression:
    try:
        expr = parse_expression(text)
    except ExpressionError as exc:
        raise FileProblem(where, f"refused: {exc}") from None
    for name in sorted(expr.names):
        if name in params or name in states:
            continue
        if name in comps:
            raise FileProblem(where, f"reads the component {name!r}, but {what or 'it may not'}")
        raise FileProblem(where, f"unknown name {name!r}; the components are {', '.join(comps)}; the parameters "
                          f"are {', '.join(params) or 'none'}")
    return expr


def _units_env(comps: dict, params: dict) -> dict:
    env = {}
    for c in comps.values():
        try:
            env[c.name] = Dimensioned(1.0, parse_unit(c.unit))
        except UnitCheckError as exc:
            raise FileProblem(f"components.{c.name}.unit", str(exc)) from None
    for p in params.values():
        try:
            env[p.name] = Dimensioned(p.value, parse_unit(p.unit))
        except UnitCheckError as exc:
            raise FileProblem(f"parameters.{p.name}.unit", str(exc)) from None
    return env


def _unit_of(expr: Expression, env: dict, where: str):
    try:
        return Dimensioned.of(evaluate(expr, env, UNIT_FUNCTIONS)).unit
    except UnitCheckError as exc:
        raise FileProblem(where, f"the units disagree: it {exc}") from None
    except (ArithmeticError, ValueError) as exc:
        raise FileProblem(where, f"cannot be evaluated at the parameters' values ({exc})") from None


def _check_units(cm: CheckedModel, comps: dict, params: dict) -> None:
    """Every ``yield x rate`` is its component's unit per hour; steady roots and inlets are in their units."""
    env = _units_env(comps, params)
    hour = registry().hour
    for r, rate in zip(cm.text.reactions, cm.rates):
        rate_unit = _unit_of(rate, env, f"reactions.{r.name}.rate")
        for comp in r.yields:
            where = f"reactions.{r.name}.yields.{comp}"
            got = _unit_of(cm.yields[comp, r.name], env, where) * rate_unit
            want = env[comp].unit / hour
            f = factor(got, want)
            if math.isnan(f):
                raise FileProblem(where, f"yield x rate is in {unit_text(got)}, but {comp} changes in "
                                  f"{unit_text(want)} (the rate is in {unit_text(rate_unit)})")
            if abs(f - 1.0) > 1e-12:
                raise FileProblem(where, f"yield x rate is in {unit_text(got)}, which is {f:.6g} {unit_text(want)}: "
                                  "fbr computes with the file's numbers and its clock in hours, so write the values "
                                  "in units that agree (factor 1)")
    for entry, exprs in (("steady", cm.steady), ("guess", cm.guess)):
        for name, expr in exprs.items():
            got = _unit_of(expr, env, f"components.{name}.{entry}")
            if abs(factor(got, env[name].unit) - 1.0) > 1e-12:
                raise FileProblem(f"components.{name}.{entry}", f"is in {unit_text(got)}, not "
                                  f"{unit_text(env[name].unit)}")
    for c in comps.values():
        if isinstance(c.inlet, str) and abs(factor(env[c.inlet].unit, env[c.name].unit) - 1.0) > 1e-12:
            raise FileProblem(f"components.{c.name}.inlet", f"the parameter {c.inlet} is in "
                              f"{unit_text(env[c.inlet].unit)}, not {unit_text(env[c.name].unit)}")


def _content(c, quantity: str) -> float:
    """The content of ``quantity`` in a unit of ``c``: declared, or 1 when ``c`` is counted in that currency."""
    if quantity in c.content:
        return c.content[quantity]
    try:
        counted = factor(parse_unit(c.unit), parse_unit(f"g {quantity}/l")) == 1.0
    except UnitCheckError:  # a quantity that is not a currency (declared by content alone)
        counted = False
    return 1.0 if counted else 0.0


def _check_balances(cm: CheckedModel, comps: dict, params: dict) -> None:
    """Each reaction conserves every quantity some component declares a content of (at the parameters' values)."""
    quantities = conserved_quantities(cm)
    values = {p.name: p.value for p in params.values()}
    for r in cm.text.reactions:
        for q in quantities:
            terms = {}
            for comp in r.yields:
                y = float(evaluate(cm.yields[comp, r.name], values, NUMPY_FUNCTIONS))
                terms[comp] = _content(comps[comp], q) * y
            residual = sum(terms.values())
            if abs(residual) > 1e-9 * (1.0 + sum(abs(t) for t in terms.values())):
                shown = ", ".join(f"{k} {v:+.6g}" for k, v in terms.items() if v)
                raise FileProblem(f"reactions.{r.name}", f"does not conserve {q}: content x yield sums to "
                                  f"{residual:+.6g} ({shown or 'no component carries it'}); add the missing product "
                                  "(phase = \"product\" if it is not a state) or correct a yield or a content")


def _sign_warnings(cm: CheckedModel, params: dict) -> list:
    """Rates found negative at sampled non-negative states and parameter values in their ranges."""
    rng = np.random.default_rng(20240601)
    n = SIGN_SAMPLES
    env = {}
    for name in (*cm.fixed, *cm.flowing):
        env[name] = np.concatenate([np.zeros(n // 10), rng.uniform(0.0, 10.0, n - n // 10)])
    for p in params.values():
        hi = p.hi if p.hi is not None else max(2.0 * p.value, p.lo + 1.0)
        lo = max(p.lo, 0.0) if p.lo_open else p.lo
        draws = rng.uniform(max(lo, 0.5 * p.value), min(hi, 2.0 * p.value) if p.value > 0 else hi, n)
        env[p.name] = np.where(np.arange(n) < n // 2, p.value, draws)
    out = []
    with np.errstate(all="ignore"):
        for r, rate in zip(cm.text.reactions, cm.rates):
            value = np.broadcast_to(np.asarray(evaluate(rate, env, NUMPY_FUNCTIONS), float), (n,))
            bad = np.flatnonzero(value < -1e-12 * (1.0 + np.abs(value).max(initial=0.0)))
            if bad.size:
                k = int(bad[0])
                at = ", ".join(f"{c}={env[c][k]:.3g}" for c in (*cm.fixed, *cm.flowing))
                out.append(f"reactions.{r.name}.rate: negative ({value[k]:.3g}) at {at}; a rate is >= 0 at a "
                           "non-negative state, and the direction is the yields' sign")
    return out
