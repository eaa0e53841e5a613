"""The model file of the sidebar's Model group: its upload, its one message line and what its parameters mean.

An uploaded file is checked, stored on the server (:func:`app.model_files.store_upload`) and selected
(``model=file:<path>``) through the session's state; a file that is refused leaves the model as it was and says
why in one red line.  The model select offers the registered presets and the model files of this session only
(another session's uploads are not shown).
"""

from __future__ import annotations

import html
import os

import panel as pn
import param

from app.fields import spec_for
from app.messages import alert_html
from app.model_files import store_upload
from app.session import DashboardState
from app.styles import ALERT_CSS, PECLET_CSS
from fbr_core.errors import InputError
from fbr_core.model.base import MODELS
from fbr_core.model.files import PREFIX, is_file_reference, loaded_model

__all__ = ["ModelUpload"]


class ModelUpload(pn.viewable.Viewer):
    """The upload of a model file (CSS class ``fbr-model-file``) and its message line (``fbr-model-message``).

    Parameters
    ----------
    state : DashboardState
        The session's state: an upload selects its model there.
    """

    state = param.ClassSelector(class_=DashboardState)

    def __init__(self, **params):
        super().__init__(**params)
        self.file = pn.widgets.FileInput(accept=".toml", multiple=False, css_classes=["fbr-model-file"],
                                         sizing_mode="stretch_width")
        self.message = pn.pane.HTML("", visible=False, css_classes=["fbr-model-message"],
                                    sizing_mode="stretch_width", stylesheets=[ALERT_CSS])
        self.names: dict = {}  # reference -> the name of the file it was uploaded as (or its own file name)
        self.abouts: dict = {}  # key -> the pane of its description under its slider
        self.model = None  # the model whose line the message shows
        self.file.param.watch(self._on_file, "value")
        self.state.param.watch(self._on_settings, ["settings"])
        self._on_settings()

    def panes(self) -> list:
        """What the Model group shows under the model select."""
        return [self.file, self.message]

    def options(self) -> dict:
        """The model select's choices, label -> name: the presets, then this session's model files."""
        out = {name: name for name in MODELS.names() if not is_file_reference(name)}
        for ref, filename in self.names.items():
            model = loaded_model(ref)
            if ref in MODELS and model is not None:
                label = f"{model.name} (file {filename})"
                out[label if label not in out else f"{label}, {os.path.basename(ref)}"] = ref
        return out

    def about(self, key: str):
        """The pane under the slider of ``key`` that says what a model file's parameter is (hidden otherwise)."""
        if key not in self.abouts:
            self.abouts[key] = pn.pane.HTML("", visible=False, css_classes=[f"fbr-about-{key}"],
                                            sizing_mode="stretch_width", stylesheets=[PECLET_CSS])
        return self.abouts[key]

    def show_abouts(self, model, shown) -> None:
        """The descriptions of the parameters of ``model`` when it is a file, for the keys ``shown(key)`` is true."""
        for key, pane in self.abouts.items():
            on = is_file_reference(model) and shown(key)
            pane.object = html.escape(spec_for(key, model).doc) if on else ""
            pane.visible = on

    # ---- an upload
    def _on_file(self, event) -> None:
        if event.new is not None:  # the browser's name of the file, only ever shown (at most 80 characters)
            self.load(event.new, os.path.basename(self.file.filename or "")[:80])

    def load(self, data: bytes, filename: str) -> bool:
        """Check, store and select the model file of content ``data``; False (and one red line) when refused."""
        before = self.state.settings.model
        try:
            ref, _ = store_upload(data, filename, self.state.model_dir)
        except InputError as exc:
            self.say(f"Not loaded: {exc}. The model stays {self.label(before)}.", "danger")
            return False
        self.names[ref] = filename or os.path.basename(ref)
        self.state.set_values(model=ref)
        if self.state.settings.model != ref:  # the state says why in the page's message
            self.say(f"{filename} was read but not selected: see the message above. The model stays "
                     f"{self.label(before)}.", "danger")
            return False
        self.model = None  # the file's line again, even when it was selected before
        self._on_settings()
        return True

    def label(self, model: str) -> str:
        """How the messages name ``model``: a preset by its name, a file by its model's name and file."""
        if model in self.names and loaded_model(model) is not None:
            return f"{loaded_model(model).name} (file {self.names[model]})"
        return model

    def say(self, text: str, kind: str, more: str = "") -> None:
        """The message line: ``text`` in a box of ``kind`` (danger, warning, info), then ``more`` as a warning."""
        self.message.object = alert_html(text, kind) + alert_html(more, "warning")
        self.message.visible = bool(text or more)

    def _on_settings(self, *events) -> None:
        """A model file selected (by an upload, a link or the select): its line and its check's warnings."""
        model = self.state.settings.model
        if model == self.model:
            return
        self.model = model
        found = loaded_model(model) if is_file_reference(model) else None
        if found is None:
            self.say("", "info")
            return
        self.names.setdefault(model, os.path.basename(model[len(PREFIX):]))
        params = ", ".join(found.parameters) or "none"
        self.say(f"Model {found.name} from {self.names[model]}: parameters {params}.", "info",
                 " ".join(found.warnings))
