"""The dashboard inside a Jupyter notebook: ``from app.jupyter import dashboard; dashboard()`` in a cell.

The notebook's kernel runs from the repository's root (or has it on ``sys.path``) in the environment of
``scripts/setup.sh``.  Outside a served page the dashboard computes each change at once, in the kernel: the cell
shows the same sidebar, status line and tabs as ``panel serve app``, every view with its data when the cell
returns.  The plant view and the child processes of a server are off (a kernel is one process for one user).
"""

from __future__ import annotations

import panel as pn

from fbr_core import load_plugins

from .config import AppConfig
from .page import Dashboard

__all__ = ["dashboard"]


def dashboard(query: dict | None = None, config: AppConfig | None = None) -> Dashboard:
    """The dashboard for a notebook cell (display it by ending the cell with it).

    Parameters
    ----------
    query : dict, optional
        What a link's query would say, e.g. ``{"scenario": "fig3", "p": "6"}``; a refused query leaves the
        scenario's settings and says why, as on a served page.
    config : AppConfig, optional
        The switches; by default no child processes and no plant view.

    Returns
    -------
    Dashboard
        A Panel viewable: ``.views`` (one per tab), ``.tabs``, ``.state`` (the settings and the results).
    """
    load_plugins()
    pn.extension(notifications=False)
    config = config or AppConfig(children=False, plant_view=False)
    return Dashboard(query={k: str(v) for k, v in (query or {}).items()}, config=config)
