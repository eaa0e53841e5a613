"""Which settings each part reads, derived from the registries, and caches keyed by exactly those.

Every builder of :mod:`fbr_core.experiment.build` reads the keys its part
declares (a model preset's fields, a scheme's fields, a controller's
fields) plus a few common ones.  The functions here list them from the
registries, so that a new part's fields join every key by themselves, and
:func:`keyed_cache` caches a function of the settings under the values of
those keys only.  The function is handed a :class:`RestrictedSettings`
that refuses any other key: a builder that reads an undeclared key fails
loudly instead of giving a stale cache hit.
"""

from __future__ import annotations

import functools
from typing import Callable

from fbr_core.control.base import CONTROLLERS
from fbr_core.experiment.settings import FIELDS, INPUT_FIELDS, LOOP_FIELDS, PLANT_PREFIX, Settings
from fbr_core.model.base import MODELS
from fbr_core.spatial.base import SCHEMES

__all__ = ["model_keys", "scheme_keys", "plant_keys", "controller_keys", "input_keys", "run_keys", "unused_keys",
           "RestrictedSettings", "keyed_cache", "clear_caches", "INPUT_KEYS", "LOOP_KEYS"]

#: the inputs of time and the run's horizon (every run reads them)
INPUT_KEYS = tuple(f.key for f in INPUT_FIELDS)
#: the digital loop and the actuator (every closed loop reads them)
LOOP_KEYS = tuple(f.key for f in LOOP_FIELDS)


def model_keys(s) -> tuple[str, ...]:
    """The settings the model preset reads: ``model``, the bed (A, H, Dax) and the preset's own fields."""
    return ("model", "A", "H", "Dax", *MODELS[s.model].keys)


def scheme_keys(s) -> tuple[str, ...]:
    """The settings the controller's model (``method``) reads."""
    return ("method", *SCHEMES[s.method].keys)


def plant_keys(s) -> tuple[str, ...]:
    """The settings the plant reads: ``plant`` and, unless it is the model itself, its ``plant_`` fields and Dax."""
    if s.plant == "same":
        return ("plant",)
    return ("plant", *(PLANT_PREFIX + k for k in SCHEMES[s.plant].keys), "plant_Dax", "Dax")


def controller_keys(s) -> tuple[str, ...]:
    """The settings the controller reads: ``controller``, its fields and, for a closed loop, the loop's and the plant's."""
    spec = CONTROLLERS[s.controller]
    if not spec.closed_loop:
        return ("controller",)
    return ("controller", *spec.keys, *LOOP_KEYS, *plant_keys(s))


def input_keys(s) -> tuple[str, ...]:
    """The inputs of time and the horizon."""
    return INPUT_KEYS


def run_keys(s) -> tuple[str, ...]:
    """Every setting that :func:`fbr_core.experiment.runner.run` reads for ``s``."""
    return _unique((*model_keys(s), *scheme_keys(s), "init", *input_keys(s), *controller_keys(s)))


def unused_keys(s) -> tuple[str, ...]:
    """The settings a run of ``s`` does not read (resetting them changes nothing)."""
    used = set(run_keys(s))
    return tuple(k for k in FIELDS.keys() if k not in used)


def _unique(keys) -> tuple[str, ...]:
    return tuple(dict.fromkeys(keys))


class RestrictedSettings:
    """Read-only view of settings that allows only the keys a cached builder declared.

    Reading any other key raises ``AttributeError`` naming it, so that a
    cache key cannot silently miss a setting the builder depends on.
    """

    __slots__ = ("_s", "_allowed")

    def __init__(self, s: Settings, allowed):
        object.__setattr__(self, "_s", s)
        object.__setattr__(self, "_allowed", frozenset(allowed))

    def __getattr__(self, key):
        if key not in object.__getattribute__(self, "_allowed"):
            raise AttributeError(f"{key!r} is read but not declared in this cache's keys; add it to the part's fields")
        return getattr(object.__getattribute__(self, "_s"), key)

    def __setattr__(self, key, value):
        raise AttributeError("settings are read-only")

    def unrestricted(self) -> Settings:
        """The settings behind the view (for a value object whose own fields are all declared)."""
        return object.__getattribute__(self, "_s")


_CACHES: list = []


def keyed_cache(keys_of: Callable[[Settings], tuple], maxsize: int = 32):
    """Cache ``fn(s, *args)`` by the values of ``keys_of(s)`` (and ``args``); ``fn`` sees only those keys.

    ``keys_of`` lists the settings ``fn`` reads (from the registries, never
    by hand); :func:`clear_caches` empties every such cache.
    """
    def decorate(fn):
        @functools.lru_cache(maxsize=maxsize)
        def cached(key, args, _box):
            return fn(RestrictedSettings(_box.s, [k for k, _ in key]), *args)

        @functools.wraps(fn)
        def wrapper(s, *args):
            s = s.unrestricted() if isinstance(s, RestrictedSettings) else s
            key = tuple((k, getattr(s, k)) for k in keys_of(s))
            return cached(key, args, _Box(s))

        wrapper.cache_clear = cached.cache_clear
        wrapper.keys_of = keys_of
        _CACHES.append(cached)
        return wrapper

    return decorate


class _Box:
    """Carries the settings into the cached function without taking part in the cache key."""

    __slots__ = ("s",)

    def __init__(self, s):
        self.s = s

    def __eq__(self, other):
        return isinstance(other, _Box)

    def __hash__(self):
        return 0


def clear_caches() -> None:
    """Empty every cache made by :func:`keyed_cache` (spectra, operating points)."""
    for c in _CACHES:
        c.cache_clear()
