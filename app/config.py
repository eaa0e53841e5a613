"""How a dashboard server is configured: what ``app/main.py`` reads, once, from ``panel serve`` and the environment."""

from __future__ import annotations

from dataclasses import dataclass, field

from .model_files import default_upload_dir

__all__ = ["AppConfig"]


@dataclass(frozen=True)
class AppConfig:
    """The server's switches, the same for every session.

    Attributes
    ----------
    children : bool
        Heavy computations run in child processes (low priority, bounded in CPU time and memory); False keeps
        them in the sessions' threads.
    plant_view : bool
        Every design is also run on the faithful plant (one more heavy stage per change); False on a server whose
        cores are scarce.
    model_dir : str
        The directory uploaded model files are stored in (and the only one besides the repository's ``models/``
        a link may name a model file in).
    scheduler : str or None
        ``tcp://HOST:PORT`` of a running Dask scheduler: the map's points are computed on its workers (as
        ``fbr sweep --scheduler`` computes a sweep's); None computes them in this machine's children.
    """

    children: bool = True
    plant_view: bool = True
    model_dir: str = field(default_factory=default_upload_dir)
    scheduler: str | None = None
