"""Entry point of ``panel serve app``: one independent dashboard per browser session."""

import pathlib
import sys

import panel as pn

_ROOT = str(pathlib.Path(__file__).resolve().parent.parent)
if _ROOT not in sys.path:  # `panel serve app` puts app/ itself on the path, not the repository root
    sys.path.insert(0, _ROOT)

from app.layout import create_app  # noqa: E402

pn.extension(notifications=False)

create_app().servable(title="fbr dashboard")
