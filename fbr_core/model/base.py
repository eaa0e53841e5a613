"""The model-preset contract and the registry of presets (``--set model=NAME``).

A preset is a named reaction network with its parameters: registering a
:class:`ModelSpec` in :data:`MODELS` makes it a choice of ``model`` in the
settings, the CLI and the dashboard, its parameters settings keys.

What the rest of fbr reads of a preset object (rule by rule):

1. ``A``, ``H`` (m^2, m): the bed.
2. ``network()`` -> :class:`~fbr_core.model.network.ReactionNetwork`.
3. ``steady_profile(z, F, xi2_in)`` -> ``(xi1, xi2)``, shapes (n1, nz) and
   (n2, nz), g/l: the steady profile of the distributed model at positions
   ``z`` (m) for flow F (m^3/h) and inlet ``xi2_in`` (n2,) (closed form, or
   :func:`~fbr_core.model.profile.exact_steady_state`).
4. ``inlet(sin)`` -> tuple of n2 inputs: the inlet of every flowing
   component given the input ``sin`` of the controlled one (component 0,
   ``Sin0``/``Sin1`` of the settings), g/l.
5. ``outlet_death_rate`` (1/h): the death rate of the biomass that grows on
   the controlled substrate (the adaptive law's observer uses it).
6. ``outlet_truth(X_out, S_out)`` -> dict of signals: the plant's true
   ``Z_true`` and ``rho_true`` beside the adaptive law's estimates.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Protocol, runtime_checkable

from fbr_core.fields import FieldSpec
from fbr_core.registry import Registry

__all__ = ["ModelPreset", "ModelSpec", "MODELS"]


@runtime_checkable
class ModelPreset(Protocol):
    """What fbr reads of a model preset (see the module rules)."""

    A: float
    H: float
    outlet_death_rate: float

    def network(self): ...

    def steady_profile(self, z, F: float, xi2_in): ...

    def inlet(self, sin) -> tuple: ...

    def outlet_truth(self, X_out, S_out) -> dict: ...


@dataclass(frozen=True)
class ModelSpec:
    """A registered model preset.

    Attributes
    ----------
    name : str
        The word of ``model=``.
    doc : str
        One line: what the network is, and its source.
    fields : tuple of FieldSpec
        Its parameters (the bed's A and H are common to every preset and not listed).
    build : callable
        ``build(params, A, H) -> ModelPreset`` with ``params`` the field values by key.
    rules : callable or None
        ``rules(params)`` raises :class:`~fbr_core.errors.InputError` for values
        that are each in range but not together (mumax must exceed kd).
    defaults : mapping
        Settings outside ``fields`` whose default this model changes (a model
        file's bed: ``A``, ``H``), key -> value.
    """

    name: str
    doc: str
    fields: tuple[FieldSpec, ...]
    build: Callable[[Mapping, float, float], Any]
    rules: Callable[[Mapping], None] | None = None
    defaults: Mapping = field(default_factory=dict)

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(f.key for f in self.fields)

    def params(self, s) -> dict:
        """This preset's field values from settings ``s``."""
        return {k: getattr(s, k) for k in self.keys}


#: every registered model preset, by name
MODELS: Registry[ModelSpec] = Registry("model", reference_prefix="file:")
