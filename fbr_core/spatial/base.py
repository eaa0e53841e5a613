"""The spatial-scheme contract and the registry of schemes.

A spatial scheme replaces ``d/dz`` on the bed [0, H] by a linear map on a
finite set of state nodes.  Any object with the attributes of
:class:`SpatialScheme` can be handed to
:class:`~fbr_core.system.DiscreteSystem`; registering a :class:`SchemeSpec`
in :data:`SCHEMES` makes it a choice of ``method`` (and of ``plant``) in the
settings, the CLI and the dashboard, with its own fields.

The contract, item by item (the code refers to the items by their names):

- **state nodes**: ``z`` (M,), positions of the state nodes (inlet
  excluded), increasing, m; the last is the outlet ``z[-1] = H``.
- **derivative**: ``D`` (M x M, dense ndarray or scipy sparse) and ``d0``
  (M,): ``d xi/dz ~ D xi + d0 xi_in`` at the state nodes, 1/m; constants are
  differentiated exactly (``D 1 + d0 = 0``).
- **nodes**: ``nodes`` (M + 1,), the inlet 0 followed by ``z``, m.
- **interpolant**: ``interpolation_matrix(z_eval)`` -> (nz, M + 1), values
  at ``nodes`` to values at ``z_eval`` (m) through the scheme's interpolant.
- **inlet extrapolation**: ``extrapolate_inlet(values)``, the value at
  z = 0 of a field known only at the state nodes (the fixed components),
  shape ``values.shape[:-1]``.
- **quadrature**: ``quadrature_weights`` (M + 1,), weights on ``nodes`` for
  integrals over [0, H], m.
- **identity**: ``sparse`` (bool), True when ``D`` is sparse (finite
  differences); ``name`` (the registry name) and ``label`` (e.g.
  "upwind1 N=200").
- **bed height**: ``H`` (float), the bed height the scheme spans, m.
- **dispersion operator** (optional, for axial dispersion ``Dax > 0``):
  ``dispersion()`` -> ``(D2, d20)``, shaped like ``D`` and ``d0``, 1/m^2,
  F-independent, such that
  ``-(F/A) (D xi + d0 xi_in) + Dax (D2 xi + d20 xi_in)`` approximates
  ``Dax xi'' - (F/A) xi'`` at the state nodes for every smooth xi obeying the
  Danckwerts conditions ``(F/A) (xi(0+) - xi_in) = Dax xi'(0+)`` and
  ``xi'(H) = 0``, at every F.  The inlet's F-coupled part stays in the
  advection (``d0 xi_in``), so F enters only through ``-(F/A)``.  A scheme
  without it is refused for ``Dax > 0`` (:func:`dispersion_operator`).
  Finite differences (:mod:`~fbr_core.spatial.finite_differences`) and
  collocation, global and on elements (:mod:`~fbr_core.spatial.collocation_dispersion`),
  give it; both keep the outlet a state node.
- **dispersive inlet** (optional, with the dispersion operator): the value
  inside the bed at z = 0+ (Danckwerts' jump), which the interpolant then
  reads at the inlet node instead of the feed: ``inlet_slope_weights()`` ->
  ``(a0, a)``, 1/m, the interpolant's slope at z = 0 ``a0 xi(0) + a @ xi``
  (a profile at a known F solves Danckwerts' condition with it), and
  ``dispersive_inlet_weights()`` -> w (M,), an F-independent
  ``xi(0+) = w @ xi`` (the sensor's, a constant linear map).  Without them
  the interpolant reads the feed there (the upwind schemes: the error stays
  in the first cell).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Protocol, runtime_checkable

import numpy as np

from fbr_core.errors import InputError
from fbr_core.fields import FieldSpec
from fbr_core.registry import Registry

__all__ = ["SpatialScheme", "SchemeSpec", "SCHEMES", "make_scheme", "gradient_weights", "METHODS",
           "dispersion_operator", "dispersive_methods"]


@runtime_checkable
class SpatialScheme(Protocol):
    """What :class:`~fbr_core.system.DiscreteSystem` and the analyses read of a scheme (see the module's contract)."""

    name: str
    label: str
    H: float
    sparse: bool
    z: np.ndarray
    nodes: np.ndarray
    D: Any
    d0: np.ndarray
    quadrature_weights: np.ndarray

    def interpolation_matrix(self, z_eval: np.ndarray): ...

    def extrapolate_inlet(self, values: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class SchemeSpec:
    """A registered spatial scheme (or reference solver): its settings and how to build it.

    Attributes
    ----------
    name : str
        The word of ``method=`` and ``plant=``.
    doc : str
        One line for the CLI help and the dashboard.
    family : str
        "collocation", "finite differences" or "reference": the comparison
        view and the work-precision study group rows by family.
    fields : tuple of FieldSpec
        The settings this scheme reads (unprefixed); fields of the same key
        declared by several schemes (``N``) must be equal.
    build : callable
        ``build(params, H) -> SpatialScheme`` with ``params`` a mapping of
        this scheme's field keys to values.  For a reference solver the
        grid its output lives on.
    nodes : callable
        ``nodes(params) -> M``: state nodes per component, from the settings alone.
    ode : bool
        True for a method-of-lines scheme (spectrum, closed loop, plant);
        False for a reference solver, which must give ``solve``.
    solve : callable or None
        Reference solvers only: ``solve(network, inputs, xi1_0, xi2_0, t_end,
        dt_out, params) -> SimulationResult`` from the initial state on the
        grid's nodes (inlet included).
    plant_changes : dict
        key -> changes of the plant's twin field (``{"N": {"default": 400}}``
        makes ``plant_N`` default to 400).
    order_key : str or None
        The integer field counted down to find a stable setting when the
        scheme is unstable (``p``), for the message's hint.
    hint : str or callable
        What to change when the scheme is unstable: a text, or
        ``hint(params, best) -> str`` with ``best`` the largest stable value of
        ``order_key`` below the current one (None when there is none).
    work_precision : tuple of dict
        Parameter sets of this scheme in the work-precision study (``fbr bench``).
    work_precision_quick : tuple of dict
        The subset of ``fbr bench --quick``.
    rules : callable or None
        ``rules(params, prefix)`` raises :class:`~fbr_core.errors.InputError`
        (naming ``prefix + key``) for field values that are each in range but
        not together (collocation: at most ``MAX_NODES`` nodes E (p + 1)).
    """

    name: str
    doc: str
    family: str
    fields: tuple[FieldSpec, ...]
    build: Callable[[Mapping, float], Any]
    nodes: Callable[[Mapping], int]
    ode: bool = True
    solve: Callable | None = None
    plant_changes: dict = field(default_factory=dict)
    order_key: str | None = None
    hint: str | Callable = "use another scheme or grid"
    work_precision: tuple = ()
    work_precision_quick: tuple = ()
    rules: Callable[[Mapping, str], None] | None = None

    @property
    def keys(self) -> tuple[str, ...]:
        """The settings keys this scheme reads."""
        return tuple(f.key for f in self.fields)

    def params(self, s, prefix: str = "") -> dict:
        """This scheme's field values from settings ``s`` (``prefix="plant_"`` for the plant's twins)."""
        return {k: getattr(s, prefix + k) for k in self.keys}

    def hint_for(self, params: Mapping, best: int | None = None) -> str:
        """The :attr:`hint` for these field values."""
        return self.hint(params, best) if callable(self.hint) else self.hint


#: every registered scheme, by name
SCHEMES: Registry[SchemeSpec] = Registry("scheme")


def method_names(ode_only: bool = False) -> tuple[str, ...]:
    """Registered schemes (only the method-of-lines ones with ``ode_only``)."""
    return SCHEMES.names((lambda s: s.ode) if ode_only else None)


class _Methods:
    """Live tuple-like view of the registered method names (kept for the old ``METHODS`` constant)."""

    def __iter__(self):
        return iter(SCHEMES.names())

    def __contains__(self, name):
        return name in SCHEMES

    def __len__(self):
        return len(SCHEMES)

    def __repr__(self):
        return repr(SCHEMES.names())


METHODS = _Methods()


def make_scheme(method: str, H: float, **params):
    """Build the registered method-of-lines scheme ``method`` with its parameters (missing ones: defaults)."""
    spec = SCHEMES.get(method)
    if spec is None or not spec.ode:
        raise ValueError(f"method must be one of {', '.join(method_names(True))} for a method-of-lines scheme, "
                         f"got {method!r}")
    values = {f.key: params.get(f.key, f.default) for f in spec.fields}
    return spec.build(values, H)


def gradient_weights(scheme) -> np.ndarray:
    """w with G = w @ [S_in, S_1..S_M]: the scheme's outlet row (b_{p+1,0}, b_{p+1,1..p+1} for collocation), 1/m."""
    D = scheme.D
    row = np.asarray(D[-1].toarray()).ravel() if hasattr(D, "toarray") else np.asarray(D)[-1]
    return np.concatenate([[float(scheme.d0[-1])], row])


def dispersive_methods() -> tuple[str, ...]:
    """The registered method-of-lines schemes that give the contract's dispersion operator."""
    def gives(spec):
        built = spec.build({f.key: f.default for f in spec.fields}, 1.0)
        return callable(getattr(built, "dispersion", None))

    return SCHEMES.names(lambda spec: spec.ode and gives(spec))


def dispersion_operator(scheme):
    """The contract's dispersion operator ``(D2, d20)``, 1/m^2 (InputError naming the schemes that have one if none)."""
    make = getattr(scheme, "dispersion", None)
    if not callable(make):
        raise InputError("method", scheme.name, "one of " + ", ".join(dispersive_methods())
                         + " for axial dispersion Dax > 0 (this scheme has no dispersion operator)")
    return make()
