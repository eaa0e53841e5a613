"""A registry of named parts of one kind (model presets, spatial schemes, controllers).

Each kind keeps one :class:`Registry`; the settings' choices, the CLI, the
dashboard's widgets and colours, the comparison, the work-precision study
and the verdicts all read it, so a new part is one module that calls
``REGISTRY.register(spec)``.  Listeners (the settings table) are told of
every change.
"""

from __future__ import annotations

import inspect
from typing import Callable, Generic, Iterator, TypeVar

__all__ = ["Registry"]

T = TypeVar("T")


class Registry(Generic[T]):
    """Named specs of one kind, in registration order.

    Parameters
    ----------
    kind : str
        What the entries are ("scheme", "controller", "model"), used in messages.
    reference_prefix : str or None
        Names may also be ``PREFIX...`` (a model file registers under ``file:PATH``).
    """

    def __init__(self, kind: str, reference_prefix: str | None = None):
        self.kind = kind
        self.reference_prefix = reference_prefix
        self._items: dict[str, T] = {}
        self._origins: dict[str, str] = {}
        self._listeners: list[Callable[[], None]] = []

    def register(self, spec: T, *, replace: bool = False) -> T:
        """Add ``spec`` (which has a ``name``); a second spec of the same name needs ``replace=True``."""
        name = spec.name
        reference = isinstance(name, str) and self.reference_prefix is not None and name.startswith(
            self.reference_prefix)
        if not isinstance(name, str) or not (name.isidentifier() or reference):
            raise ValueError(f"a {self.kind} name must be an identifier-like word, got {name!r}")
        if name in self._items and not replace:
            raise ValueError(f"a {self.kind} named {name!r} is already registered")
        previous = self._items.get(name)
        self._items[name] = spec
        try:
            self._changed()
        except Exception:  # a listener refused it (e.g. a field declared twice differently): leave no trace
            if previous is None:
                del self._items[name]
            else:
                self._items[name] = previous
            self._changed()
            raise
        self._origins[name] = _caller_module()
        return spec

    def origins(self) -> set[str]:
        """The modules that registered the entries (a process that imports them knows every entry)."""
        return {self._origins[n] for n in self._items if n in self._origins}

    def unregister(self, name: str) -> None:
        """Remove the entry ``name`` (a test's toy part, for instance)."""
        del self._items[name]
        self._origins.pop(name, None)
        self._changed()

    def subscribe(self, listener: Callable[[], None]) -> None:
        """Call ``listener()`` after every change."""
        self._listeners.append(listener)

    def _changed(self) -> None:
        for f in self._listeners:
            f()

    def __getitem__(self, name: str) -> T:
        try:
            return self._items[name]
        except KeyError:
            raise KeyError(f"no {self.kind} named {name!r}; the {self.kind}s are {', '.join(self._items)}") from None

    def get(self, name: str, default=None):
        return self._items.get(name, default)

    def __contains__(self, name) -> bool:
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(tuple(self._items))

    def __len__(self) -> int:
        return len(self._items)

    def names(self, where: Callable[[T], bool] | None = None) -> tuple[str, ...]:
        """Names of the entries (those for which ``where(spec)`` is true)."""
        return tuple(n for n, s in self._items.items() if where is None or where(s))

    def values(self) -> tuple[T, ...]:
        return tuple(self._items.values())


def _caller_module() -> str:
    """The ``__name__`` of the module whose code called :meth:`Registry.register` ("" if it cannot be told).

    Two frames up from here: ``register``'s caller (an interpreter without
    frame objects gives "").
    """
    frame = inspect.currentframe()
    try:
        caller = frame.f_back.f_back if frame is not None and frame.f_back is not None else None
        return caller.f_globals.get("__name__", "") if caller is not None else ""
    finally:
        del frame
