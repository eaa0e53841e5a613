"""Parts installed from outside the repository: the ``fbr.parts`` entry points.

A distribution adds parts (spatial schemes, controllers, model presets,
scenarios, study measures, dashboard views) by naming a module, or a
callable, in the entry-point group ``fbr.parts`` of its ``pyproject.toml``::

    [project.entry-points."fbr.parts"]
    my_parts = "my_package.parts"            # a module: importing it registers the parts
    more_parts = "my_package.more:register"  # a callable: called once, with no arguments

:func:`load_plugins` imports (or calls) every such entry point once per
process.  Importing :mod:`fbr_core` never loads them: the ``fbr`` command
calls :func:`load_plugins` before it reads its arguments, the dashboard at
its start.  A plug-in that fails to load is reported in one line (the entry
point, its distribution and the exception), the parts it registered before
it failed are removed again, and the other plug-ins still load.

A module plug-in that registers its parts at import is the registries'
origin of those parts (:meth:`fbr_core.registry.Registry.origins`), so a
child process that imports the origins knows them; the parts of a callable
plug-in are known to a child process that calls :func:`load_plugins` too.
"""

from __future__ import annotations

import sys
import threading
import warnings
from dataclasses import dataclass
from importlib import metadata
from typing import Callable

__all__ = ["GROUP", "Plugin", "PluginLoader", "PluginWarning", "load_plugins"]

#: the entry-point group of the plug-ins
GROUP = "fbr.parts"


class PluginWarning(UserWarning):
    """A plug-in could not be loaded (the default report of :func:`load_plugins`)."""


@dataclass(frozen=True)
class Plugin:
    """One entry point of the ``fbr.parts`` group, and what loading it gave.

    Attributes
    ----------
    name : str
        The entry point's name (the key left of ``=``).
    value : str
        What it names: ``"package.module"`` or ``"package.module:callable"``.
    distribution : str
        The distribution that declares it, ``"name version"`` (``"an unknown distribution"``
        when the metadata does not say).
    error : str or None
        None when it loaded; otherwise the exception, ``"TypeName: message"`` on one line.
    """

    name: str
    value: str
    distribution: str
    error: str | None = None

    @property
    def loaded(self) -> bool:
        """True when the plug-in loaded without an error."""
        return self.error is None

    def failure_message(self) -> str:
        """The one-line report of a failed plug-in (naming the entry point, its distribution and the error)."""
        return (f"plug-in {self.name} = {self.value} (from {self.distribution}) was not loaded: {self.error}; "
                "the other parts are available")


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _distribution_of(ep) -> str:
    dist = getattr(ep, "dist", None)
    if dist is None:
        return "an unknown distribution"
    try:
        name = dist.metadata["Name"] or dist.name
    except Exception:  # a METADATA file without a Name
        name = None
    return f"{name or '?'} {dist.version or '?'}".strip()


def _part_registries() -> tuple:
    """The registries of fbr_core a plug-in may add to (imported here, after fbr_core's own parts)."""
    from fbr_core.control.base import CONTROLLERS
    from fbr_core.experiment.scenarios import SCENARIOS
    from fbr_core.model.base import MODELS
    from fbr_core.spatial.base import SCHEMES
    from fbr_core.studies.evaluate import MEASURES

    return (SCHEMES, CONTROLLERS, MODELS, MEASURES), SCENARIOS


def _snapshot() -> tuple:
    registries, scenarios = _part_registries()
    origins = set().union(*(r.origins() for r in registries))
    return tuple((r, set(r.names())) for r in registries), set(scenarios), origins, set(sys.modules)


def _roll_back(snapshot) -> None:
    """Remove the fbr_core parts registered since ``snapshot`` (by a plug-in that then failed).

    The modules imported since that registered them are forgotten too
    (``sys.modules``), so that a later import registers them again.
    """
    before, scenario_names, origins, modules = snapshot
    registries, scenarios = _part_registries()
    new_origins = set().union(*(r.origins() for r in registries)) - origins
    for registry, names in before:
        for name in registry.names():
            if name not in names:
                registry.unregister(name)
    for name in [n for n in scenarios if n not in scenario_names]:
        del scenarios[name]
    for module in new_origins - modules:
        sys.modules.pop(module, None)


class PluginLoader:
    """Loads the entry points of one group, each once (thread-safe); :func:`load_plugins` is the process's own.

    Parameters
    ----------
    group : str
        The entry-point group (default ``"fbr.parts"``).
    """

    def __init__(self, group: str = GROUP):
        self.group = group
        self._lock = threading.RLock()  # re-entrant: a plug-in may itself call load_plugins() while it loads
        self._seen: dict[tuple[str, str, str], Plugin | None] = {}  # None: being loaded

    def load(self, *, on_failure: Callable[[str], None] | None = None) -> tuple[Plugin, ...]:
        """Load every entry point of the group not tried before.

        Parameters
        ----------
        on_failure : callable, optional
            Called with the one-line message of each plug-in that fails to
            load (default: ``warnings.warn(message, PluginWarning)``).  A
            failure is reported once, by the call that tried it.

        Returns
        -------
        tuple of Plugin
            Every entry point this loader has tried so far, in the order
            they were found, loaded or not (see :attr:`Plugin.loaded`).
        """
        report = on_failure if on_failure is not None else _warn
        with self._lock:
            try:
                found = list(metadata.entry_points(group=self.group))
            except Exception as exc:  # a distribution's metadata that cannot be read
                report(f"the {self.group} entry points could not be read: {type(exc).__name__}: {_one_line(exc)}")
                found = []
            for ep in found:
                key = (_distribution_of(ep), ep.name, ep.value)
                if key in self._seen:
                    continue
                self._seen[key] = None
                plugin = self._load_one(ep, key[0])
                self._seen[key] = plugin
                if not plugin.loaded:
                    report(plugin.failure_message())
            return tuple(p for p in self._seen.values() if p is not None)

    @staticmethod
    def _load_one(ep, distribution: str) -> Plugin:
        import fbr_core  # noqa: F401  (fbr_core's own parts first: a plug-in's clash is the plug-in's error)

        snapshot = _snapshot()
        try:
            target = ep.load()
            if getattr(ep, "attr", None) and callable(target):
                target()
        except (Exception, SystemExit) as exc:  # a broken plug-in must not take fbr down
            _roll_back(snapshot)
            return Plugin(ep.name, ep.value, distribution, f"{type(exc).__name__}: {_one_line(exc)}")
        return Plugin(ep.name, ep.value, distribution)


def _warn(message: str) -> None:
    warnings.warn(message, PluginWarning, stacklevel=4)


_LOADER = PluginLoader()


def load_plugins(*, on_failure: Callable[[str], None] | None = None) -> tuple[Plugin, ...]:
    """Import (or call) every ``fbr.parts`` entry point once: the parts installed from outside the repository.

    Idempotent and thread-safe: an entry point is loaded by the first call
    that finds it; a later call loads only entry points that appeared since
    (a folder added to ``sys.path``).  A plug-in that raises while loading
    is reported in one line, the fbr_core parts it registered before it
    failed are removed, and the others still load.

    Parameters
    ----------
    on_failure : callable, optional
        Called with the one-line message of each plug-in that fails, e.g.
        ``plug-in toy = toy_fbr_plugin (from toy_fbr_plugin 0.1) was not
        loaded: RuntimeError: boom; the other parts are available``.  The
        default issues it as a :class:`PluginWarning`.

    Returns
    -------
    tuple of Plugin
        Every entry point tried in this process, loaded or not
        (:attr:`Plugin.loaded`, :attr:`Plugin.error`).
    """
    return _LOADER.load(on_failure=on_failure)
