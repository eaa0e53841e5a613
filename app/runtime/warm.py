"""What every child would otherwise build for itself, built once in the fork server the children come from.

Imported by the fork server (:meth:`app.runtime.children.ChildPool.start`): a child loads the server's model
files again (the settings carry their keys), and the first one would build the unit registry (half a second)
and load the compiled kernels.  :func:`warm_kernels` is also what the server process runs at its start
(:func:`app.server.configure_server`), so that the kernels are compiled there, once, and not on a user's press.
"""

from __future__ import annotations

import functools

from fbr_core.compiled.plant import warmed_module
from fbr_core.experiment.build import network_of
from fbr_core.experiment.settings import Settings
from fbr_core.model.base import MODELS
from fbr_core.model.units import registry

__all__ = ["warm_kernels"]


@functools.cache
def warm_kernels() -> int:
    """Compile (or load from the cache) the kernels of every registered model with rate expressions; how many."""
    count = 0
    for name in MODELS.names():
        expressions = network_of(Settings(model=name)).expressions
        if expressions is not None:
            warmed_module(expressions)
            count += 1
    return count


registry()
warm_kernels()
