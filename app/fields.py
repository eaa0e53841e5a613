"""The settings as the dashboard shows them: fields, slider ranges, groups, labels, all read from the registries.

The flat keys of :class:`fbr_core.experiment.settings.Settings` (with
their ranges, units, groups and slider ranges in
:data:`fbr_core.experiment.settings.FIELDS`) are the only names used, and
every choice (controllers, schemes, model presets) is read from the
registries: :data:`SPECS`, :data:`CONTROLS` and :data:`GROUPS` are live
views, so a part registered later appears in them (a model file's
parameters too).  They hold each key's common field; a model preset may read
a key its own way (a model file's ``kd``, its bed's ``A``), which
:func:`spec_for` gives.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from fbr_core.control.base import CONTROLLERS
from fbr_core.errors import InputError
from fbr_core.experiment.scenarios import SCENARIOS
from fbr_core.experiment.settings import FIELDS, GROUP_ORDER, model_spec
from fbr_core.model.base import MODELS

__all__ = ["CONTROLS", "GROUPS", "SPECS", "available", "coerced", "controllers", "default_scenario", "groups",
           "label", "model_field_keys", "rounded", "spec_for", "step_decimals"]


class _Specs(Mapping):
    """key -> :class:`~fbr_core.fields.FieldSpec` of every setting, read live from :data:`FIELDS`."""

    def __getitem__(self, key):
        if not isinstance(key, str) or not FIELDS.has(key):
            raise KeyError(key)
        return FIELDS.spec(key)

    def __iter__(self):
        return iter(FIELDS.keys())

    def __len__(self):
        return len(FIELDS)


class _Controls(Mapping):
    """key -> slider range ``(start, end, step)`` of every setting whose field declares a ``ui``."""

    def __getitem__(self, key):
        ui = SPECS[key].ui
        if ui is None:
            raise KeyError(key)
        return tuple(ui)

    def __iter__(self):
        return (f.key for f in FIELDS if f.ui is not None)

    def __len__(self):
        return sum(1 for _ in self)


class _Groups(Sequence):
    """The control groups :func:`groups` gives, recomputed on each use (a part registered later joins)."""

    def __getitem__(self, i):
        return groups()[i]

    def __len__(self):
        return len(groups())


#: every setting's field, by key (follows the registries)
SPECS: Mapping = _Specs()

#: slider range (start, end, step) per key, from each field's ``ui`` (always inside the range the field allows)
CONTROLS: Mapping = _Controls()


def group_title(group: str) -> str:
    """The card title of a field's ``group``: the entry of GROUP_ORDER it names (any case), else itself."""
    for title in GROUP_ORDER:
        if title.lower() == group.lower():
            return title
    return group or "Other"


def groups() -> tuple:
    """Control groups in display order: ``((title, keys), ...)``.

    The titles of :data:`~fbr_core.experiment.settings.GROUP_ORDER` first,
    then any other group in the order its first field appears; the keys of
    a group (choices included) in :data:`FIELDS` order.
    """
    by_title: dict = {title: [] for title in GROUP_ORDER}
    for f in FIELDS:
        by_title.setdefault(group_title(f.group), []).append(f.key)
    return tuple((title, tuple(ks)) for title, ks in by_title.items() if ks)


#: control groups in display order: (title, keys), follows the registries (see :func:`groups`)
GROUPS: Sequence = _Groups()


def available(key: str) -> bool:
    """True when ``key`` is a setting of this fbr_core (a part's keys arrive with its registration)."""
    return isinstance(key, str) and FIELDS.has(key)


def default_scenario() -> str:
    """The preset the dashboard opens with: the paper's adaptive-control run when it exists."""
    for name in ("fig5", "fig3"):
        if name in SCENARIOS:
            return name
    return next(iter(SCENARIOS))


def controllers() -> tuple:
    """The registered controllers' names, in registration order."""
    return CONTROLLERS.names()


def model_field_keys() -> dict:
    """key -> names of the model presets that read it, for every preset field (shown with its preset only)."""
    out: dict = {}
    for name in MODELS.names():
        for k in MODELS[name].keys:
            out.setdefault(k, []).append(name)
    return {k: tuple(v) for k, v in out.items()}


def spec_for(key: str, model=None):
    """The field ``key`` as the model preset ``model`` reads it: a model file's own range, slider, unit and
    description for its parameters and its bed's defaults; the common field of :data:`SPECS` otherwise."""
    if isinstance(model, str) and model in MODELS:
        return model_spec(model, key)
    return SPECS[key]


def coerced(key: str, value):
    """The value parsed as the setting ``key`` expects (a URL gives strings); unparsable values stay raw."""
    try:
        return SPECS[key].coerce(value) if key in SPECS else value
    except InputError:
        return value


def step_decimals(step: float) -> int:
    """The decimals a slider of step ``step`` shows (0.1 -> 1, 0.05 -> 2, 1 -> 0)."""
    return max(0, -int(math.floor(math.log10(step)))) if step > 0 else 3


def rounded(key: str, value, step: float | None = None):
    """A slider's float value to its step's decimals (2.0 + 0.1 steps give 2.1, not 2.1000000000000005); ``step``:
    the slider's own, else the one of :data:`CONTROLS`."""
    if isinstance(value, float) and (step is not None or key in CONTROLS):
        return round(value, step_decimals(CONTROLS[key][2] if step is None else step) + 6)
    return value


def label(key: str, spec=None) -> str:
    """The widget label of ``key``: the key and its unit (of ``spec``, else of :data:`SPECS`), e.g. ``"lam (1/h)"``."""
    unit = (spec or SPECS[key]).unit
    return f"{key} ({unit})" if unit else key
