"""Entry point of ``panel serve app``: one independent dashboard per browser session.

Also the server's ``--setup`` script (``panel serve app --setup app/main.py``, as scripts/serve.sh runs it): run
once before the first request, outside any session, it only applies the server-wide settings
(:func:`app.server.configure_server`), which every session applies again (idempotent) for a server started
without it.

The one place the dashboard's configuration is read (:class:`app.config.AppConfig`), from the environment or
from ``panel serve app --args ...``:

* ``FBR_DASHBOARD_CHILDREN=0`` or ``--args --no-children``: heavy runs stay in the sessions' threads;
* ``FBR_DASHBOARD_PLANT=0`` or ``--args --no-plant-view``: no run of every design on the faithful plant;
* ``FBR_MODEL_DIR=PATH``: where uploaded model files are stored (default: ``fbr-models`` in the temporary directory).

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

load_plugins()

from app.config import AppConfig  # noqa: E402
from app.model_files import default_upload_dir  # noqa: E402
from app.page import create_app  # noqa: E402
from app.runtime.children import CHILD_ENVIRONMENT  # noqa: E402
from app.server import configure_server  # noqa: E402


def read_config(environ, argv) -> AppConfig:
    """The server's switches from the environment ``environ`` and the script's arguments ``argv``."""
    return AppConfig(children=environ.get("FBR_DASHBOARD_CHILDREN", "1") != "0" and "--no-children" not in argv,
                     plant_view=environ.get("FBR_DASHBOARD_PLANT", "1") != "0" and "--no-plant-view" not in argv,
                     model_dir=environ.get("FBR_MODEL_DIR") or default_upload_dir())


CONFIG = read_config(os.environ, sys.argv[1:])
os.environ.update(CHILD_ENVIRONMENT)  # this process's BLAS has its threads already: its subprocesses get one
configure_server(children=CONFIG.children)

if pn.state.curdoc is not None and pn.state.curdoc.session_context is not None:
    pn.extension(notifications=False)
    dashboard = create_app(CONFIG)
    dashboard.servable(title="fbr dashboard", location=dashboard.location or True)
