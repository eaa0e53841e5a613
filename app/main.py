"""Entry point of ``panel serve app``: one independent dashboard per browser session.

Also the server's ``--setup`` script (``panel serve app --setup app/main.py``, as scripts/serve.sh runs it): run
once before the first request, outside any session, it only applies the server-wide settings
(:func:`app.server.configure_server`), which every session applies again (idempotent) for a server started
without it.

The one place the dashboard's configuration is read (:class:`app.config.AppConfig`), from the environment or
from ``panel serve app --args ...``:

* ``FBR_DASHBOARD_CHILDREN=0`` or ``--args --no-children``: heavy runs stay in the sessions' threads;
* ``FBR_DASHBOARD_PLANT=0`` or ``--args --no-plant-view``: no run of every design on the faithful plant;
* ``FBR_MODEL_DIR=PATH``: where uploaded model files are stored (default: ``fbr-models`` in the temporary directory);
* ``FBR_SCHEDULER=tcp://HOST:PORT`` or ``--args --scheduler tcp://HOST:PORT``: the map's points are computed on that
  Dask scheduler's workers, as ``fbr sweep --scheduler`` computes a sweep's.

It also gives the server's subprocesses one BLAS thread (:data:`app.runtime.children.CHILD_ENVIRONMENT`) before
the fork server of the child computations starts.

Plug-ins (the ``fbr.parts`` entry points: schemes, controllers, presets, views) are loaded before the app is built.
"""

import os
import pathlib
import sys

import panel as pn

_ROOT = str(pathlib.Path(__file__).resolve().parent.parent)
if _ROOT not in sys.path:  # `panel serve app` puts app/ itself on the path, not the repository root
    sys.path.insert(0, _ROOT)

from fbr_core import load_plugins  # noqa: E402
from fbr_core.errors import InputError  # noqa: E402
from fbr_core.studies.sweep import check_scheduler_address  # noqa: E402

load_plugins()

from app.config import AppConfig  # noqa: E402
from app.model_files import default_upload_dir  # noqa: E402
from app.page import create_app  # noqa: E402
from app.runtime.children import CHILD_ENVIRONMENT  # noqa: E402
from app.server import configure_server, local_resources  # noqa: E402


def _scheduler(environ, argv) -> str | None:
    """The Dask scheduler's address of ``--scheduler ADDRESS`` (or ``--scheduler=ADDRESS``), else of
    ``FBR_SCHEDULER``; SystemExit with one line when it is no ``tcp://HOST:PORT``."""
    address = environ.get("FBR_SCHEDULER") or None
    for i, arg in enumerate(argv):
        if arg == "--scheduler":
            address = argv[i + 1] if i + 1 < len(argv) else ""
        elif arg.startswith("--scheduler="):
            address = arg.split("=", 1)[1]
    if address is not None:
        try:
            check_scheduler_address(address)
        except InputError as exc:
            raise SystemExit(f"fbr dashboard: {exc}") from None
    return address


def read_config(environ, argv) -> AppConfig:
    """The server's switches from the environment ``environ`` and the script's arguments ``argv``."""
    return AppConfig(children=environ.get("FBR_DASHBOARD_CHILDREN", "1") != "0" and "--no-children" not in argv,
                     plant_view=environ.get("FBR_DASHBOARD_PLANT", "1") != "0" and "--no-plant-view" not in argv,
                     model_dir=environ.get("FBR_MODEL_DIR") or default_upload_dir(),
                     scheduler=_scheduler(environ, argv))


CONFIG = read_config(os.environ, sys.argv[1:])
os.environ.update(CHILD_ENVIRONMENT)  # this process's BLAS has its threads already: its subprocesses get one
configure_server(children=CONFIG.children)

if pn.state.curdoc is not None and pn.state.curdoc.session_context is not None:
    pn.extension(notifications=False)
    local_resources(pn.state.curdoc)
    dashboard = create_app(CONFIG)
    dashboard.servable(title="fbr dashboard", location=dashboard.location or True)
