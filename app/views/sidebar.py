"""The sidebar: the scenario preset, the comparison's scheme, the downloads, and one card of controls per group.

Every slider carries the CSS class ``fbr-<key>`` with the key of ``fbr simulate --set``.  A control writes its
value into the session's state (:meth:`app.session.DashboardState.set_values`) and shows the state's values back
(after a preset, a link or a click on the map); it computes nothing itself.

The Model group also takes a model file (:class:`app.views.model_upload.ModelUpload`).  A model preset's fields
show only while it is selected, each slider with the range, step and unit of the selected model
(:func:`app.fields.spec_for`); a model registered after the page was built (a model file) gets its controls when
it is selected.
"""

from __future__ import annotations

import html
import io
from functools import partial

import panel as pn
import param

from app.comparison import FD_SCHEMES
from app.fields import CONTROLS, GROUPS, SPECS, available, label, model_field_keys, rounded, spec_for, step_decimals
from app.messages import alert_html
from app.runtime.budget import run_seconds, state_count
from app.session import DashboardState
from app.shims import PromptFloatSlider, PromptIntSlider
from app.stages import peclet_note
from app.styles import ALERT_CSS, PECLET_CSS
from fbr_core.errors import SteadyStateError
from fbr_core.experiment.build import preset_of, steady_profile_of
from fbr_core.experiment.scenarios import SCENARIOS
from fbr_core.model.base import MODELS

from .model_upload import ModelUpload

__all__ = ["COLLAPSED_GROUPS", "FOLLOW_SECONDS", "FOLLOW_STATES", "Sidebar"]

#: the control groups shown collapsed when the page opens
COLLAPSED_GROUPS = ("Model", "Plant", "Run", "GMV (discrete)", "MPC", "Digital implementation and flow bounds")

#: the dispersion coefficients whose Péclet number shows beside their slider
PECLET_KEYS = ("Dax", "plant_Dax")

#: a drag runs each value it passes when the settings' run is predicted to take at most this long (s) on at most
#: FOLLOW_STATES states; else it runs the value where the drag ends
FOLLOW_SECONDS = 0.1
FOLLOW_STATES = 200

_MISSING = object()


def card_keys(group) -> list:
    """The keys of a group that get a control: a select per choice, a slider per ``ui``."""
    return [k for k in group if available(k) and (SPECS[k].kind == "choice" or k in CONTROLS)]


def slider_format(step: float) -> str:
    """The number format of a float slider of step ``step`` (0.01 -> "0.00")."""
    decimals = step_decimals(step)
    return "0." + "0" * decimals if decimals else "0"


def steady_outlet(s, otherwise: float) -> float:
    """The steady outlet at F0 and Sin0, g/l: the dispersive one, else the plug-flow one (they differ by about
    1/Pe where the first cannot be found, Pe above 1e5), else ``otherwise``; never a failure of the page."""
    for Dax in (s.Dax, 0.0):
        try:
            _, xi2 = steady_profile_of(s, [s.H], Dax=Dax)
            return float(xi2[0, -1])
        except (SteadyStateError, ValueError, FloatingPointError):
            continue
    return otherwise


class Sidebar(pn.viewable.Viewer):
    """The controls of one session.

    Parameters
    ----------
    state : DashboardState
        The session's state: the controls write its values and show them.
    live : bool
        On a served page a collapsed card gets its widgets when first opened.
    """

    state = param.ClassSelector(class_=DashboardState)
    live = param.Boolean(default=False)

    def __init__(self, **params):
        super().__init__(**params)
        st = self.state
        self.controls, self.cards, self.card_keys, self.card_titles, self.peclet = {}, [], [], [], {}
        self.preset_keys = model_field_keys()
        self.upload = ModelUpload(state=st)
        self._showing_state = False  # the widgets are being set from the state (their events are not the user's)
        self._build_cards()
        self.preset = pn.widgets.Select(name="Scenario preset (sets every control)",
                                        options={f"{n}: {sc.figure}": n for n, sc in SCENARIOS.items()},
                                        value=st.scenario, css_classes=["fbr-scenario"], sizing_mode="stretch_width")
        self.preset.param.watch(self._on_preset, "value")
        self.fd_select = pn.widgets.Select(name="finite-difference scheme (comparison view)", options=list(FD_SCHEMES),
                                           value=st.fd_scheme, css_classes=["fbr-fd_scheme"],
                                           sizing_mode="stretch_width")
        self.fd_select.param.watch(self._on_fd, "value")
        self.download_csv = pn.widgets.FileDownload(callback=self._csv_file, filename="fbr_run.csv",
                                                    label="Download run (CSV)", button_type="primary",
                                                    css_classes=["fbr-download-csv"], sizing_mode="stretch_width")
        self.download_json = pn.widgets.FileDownload(callback=self._json_file, filename="fbr_settings.json",
                                                     label="Download settings (JSON)",
                                                     css_classes=["fbr-download-json"], sizing_mode="stretch_width")
        self.downloads_note = pn.pane.HTML("", visible=False, css_classes=["fbr-downloads-note"],
                                           sizing_mode="stretch_width", stylesheets=[ALERT_CSS])
        st.param.watch(self._show_state, ["values", "scenario", "fd_scheme"], onlychanged=False)
        st.param.watch(self._on_settings, ["settings"], onlychanged=False)
        st.param.watch(self._on_message, ["message", "result_settings"], onlychanged=False)
        self._on_message()

    def __panel__(self):
        return pn.Column(pn.pane.Markdown("### fbr: fixed-bed bioreactor\nDochain, Babary & Tali-Maamar (1992)"),
                         self.preset, self.fd_select,
                         pn.Row(self.download_csv, self.download_json, sizing_mode="stretch_width"),
                         self.downloads_note, *self.cards, width=360, scroll=True, height_policy="max",
                         css_classes=["fbr-sidebar"])

    # ---- widgets
    def _build_cards(self):
        """One card per control group (:data:`app.fields.GROUPS`): a select per choice, a slider per ``ui``."""
        for title, group in GROUPS:
            keys = card_keys(group)
            if not keys:
                continue
            collapsed = title in COLLAPSED_GROUPS
            card = pn.Card(title=title, collapsed=collapsed, sizing_mode="stretch_width")
            # a collapsed card of a served page gets its widgets when first opened: until then they cost nothing
            if collapsed and self.live:
                card.param.watch(partial(self._on_card, card, len(self.cards)), "collapsed")
            else:
                self._fill_card(card, keys)
            self.cards.append(card)
            self.card_keys.append(keys)
            self.card_titles.append(title)
        self._show_visibility()

    def _fill_card(self, card, keys):
        """The card's widgets for ``keys`` (those made before are kept: a card is filled again when a model file
        brings new keys); the model select is followed by the model file's upload."""
        objects = []
        for key in keys:
            w = self.controls[key] = self.controls.get(key) or self._widget(key)
            w.visible = self._shown(key)
            objects.append(w)
            if key == "model":
                objects.extend(self.upload.panes())
            if key in PECLET_KEYS:  # the Péclet number the dispersion coefficient makes, beside its slider
                self.peclet[key] = self.peclet.get(key) or pn.pane.HTML(
                    html.escape(peclet_note(self.state.settings, key)), css_classes=[f"fbr-pe-{key}"],
                    sizing_mode="stretch_width", stylesheets=[PECLET_CSS])
                objects.append(self.peclet[key])
            if key in self.preset_keys:
                objects.append(self.upload.about(key))
        card.objects = objects
        self.upload.show_abouts(self._model(), self._shown)

    def _on_card(self, card, index, event):
        if not event.new and not card.objects:
            self._fill_card(card, self.card_keys[index])

    def _model(self) -> str:
        """The model the controls follow: the values' when it is registered, else the valid settings'."""
        model = self.state.values.get("model")
        return model if isinstance(model, str) and model in MODELS else self.state.settings.model

    def _widget(self, key):
        spec = spec_for(key, self._model())
        value = self.state.values.get(key, spec.default)
        common = dict(name=label(key, spec), css_classes=[f"fbr-{key}"], sizing_mode="stretch_width")
        if spec.kind == "choice":
            options = self.upload.options() if key == "model" else list(spec.choices)
            w = pn.widgets.Select(options=options, value=value, description=spec.doc, **common)
            w.param.watch(partial(self._on_value, key), "value")
            return w
        start, end, step = spec.ui or CONTROLS[key]
        shown = self.display_value(key, value)
        start, end = min(start, shown), max(end, shown)
        if spec.kind == "int":
            w = PromptIntSlider(start=int(start), end=int(end), step=int(step), value=int(shown), **common)
        else:
            w = PromptFloatSlider(start=float(start), end=float(end), step=float(step), value=float(shown),
                                  format=slider_format(step), **common)
        w.param.watch(partial(self._on_slide, key), ["value", "value_throttled"])
        return w

    def display_value(self, key, value):
        """The value a control shows for ``value``: an 'auto' (None) setting shows what it stands for, from the
        settings' model preset; an unparsable value from the URL shows the default (the message names it)."""
        spec = spec_for(key, self._model())
        if spec.kind == "choice":
            return value if value in spec.choices else spec.default
        if value is not None and not isinstance(value, str):
            return value
        if isinstance(value, str) and spec.default is not None:
            return spec.default
        s = self.state.settings
        if key == "kd_ctrl":  # the observer's death rate: the preset's, of the biomass on the controlled substrate
            return preset_of(s).outlet_death_rate
        if key == "S_star1" and s.S_star0 is not None:
            return s.S_star0
        if key in ("S_star0", "S_star1"):  # the outlet of the steady state at F0 and Sin0
            return steady_outlet(s, CONTROLS[key][0])
        return CONTROLS[key][0]

    def _shown(self, key) -> bool:
        """Whether ``key``'s control shows: a model preset's field only while that preset is selected."""
        return key not in self.preset_keys or self._model() in self.preset_keys[key]

    def _show_visibility(self):
        """Show a model preset's fields only while that preset is selected (a card with none shown hides)."""
        for key, w in self.controls.items():
            w.visible = self._shown(key)
        for card, keys in zip(self.cards, self.card_keys):
            card.visible = any(self._shown(k) for k in keys)
        self.upload.show_abouts(self._model(), self._shown)

    def _refresh_models(self):
        """After a change of model: controls for the keys of models registered since the page was built (a model
        file), each model field's slider as the selected model reads it, the model select's choices."""
        self.preset_keys = model_field_keys()
        if "model" in self.controls:
            self.controls["model"].options = self.upload.options()
        groups = dict(GROUPS)
        for i, (card, title) in enumerate(zip(self.cards, self.card_titles)):
            keys = card_keys(groups.get(title, ()))
            if keys != self.card_keys[i]:
                self.card_keys[i] = keys
                if card.objects:
                    self._fill_card(card, keys)
        for key in self.preset_keys.keys() & self.controls.keys():
            self._configure(key)

    def _configure(self, key):
        """The slider of ``key`` with the range, step and unit of the selected model, showing its value."""
        w, spec = self.controls[key], spec_for(key, self._model())
        slider = not isinstance(w, pn.widgets.Select) and (spec.kind == "int") == isinstance(w, PromptIntSlider)
        if spec.ui is None or not slider:
            return
        start, end, step = spec.ui
        v = self.display_value(key, self.state.values.get(key))
        more = {} if spec.kind == "int" else {"format": slider_format(step)}
        w.param.update(start=min(start, v), end=max(end, v), step=step, name=label(key, spec), value=v, **more)

    # ---- the user's changes
    def _on_slide(self, key, event):
        """A slider moved: while dragging (``value``) the run follows the hand when it is quick, else it waits for
        the release (``value_throttled``); a value already applied is not run again."""
        if self._showing_state or (event.name == "value" and not self.follows_hand()):
            return
        value = rounded(key, event.new, self.controls[key].step)
        if value == self.state.values.get(key, _MISSING) and not self.state.message:
            return
        self.state.set_values(**{key: value})

    def _on_value(self, key, event):
        if self._showing_state:
            return
        self.state.set_values(**{key: event.new})
        if self.state.values.get(key) != event.new:  # refused and not taken (a model file that cannot be read)
            self._showing_state = True
            try:
                self.controls[key].value = self.display_value(key, self.state.values.get(key))
            finally:
                self._showing_state = False

    def follows_hand(self) -> bool:
        """Whether a drag runs each value it passes: the settings' run is predicted quick and small."""
        s = self.state.settings
        seconds = run_seconds(s)
        return seconds is not None and seconds <= FOLLOW_SECONDS and state_count(s) <= FOLLOW_STATES

    def _on_preset(self, event):
        if not self._showing_state:
            self.state.apply_scenario(event.new)

    def _on_fd(self, event):
        if not self._showing_state:
            self.state.fd_scheme = event.new

    # ---- the state shown
    def _show_state(self, *events):
        """The controls show the state's values that changed (after a preset, a link, a click on the map), and an
        'auto' value anew when the model changed."""
        st = self.state
        changed = self._changed_keys(events)
        self._showing_state = True
        try:
            if "model" in changed:
                self._refresh_models()
            for key in changed & set(self.controls):
                w, v = self.controls[key], self.display_value(key, st.values.get(key))
                if w.value != v:
                    w.param.update(**({} if isinstance(w, pn.widgets.Select) else
                                      {"start": min(w.start, v), "end": max(w.end, v)}), value=v)
            for widget, value in ((self.fd_select, st.fd_scheme), (self.preset, st.scenario)):
                if widget.value != value:  # an equal value set again would still go to the browser
                    widget.value = value
        finally:
            self._showing_state = False
        if "model" in changed:
            self._show_visibility()

    def _changed_keys(self, events) -> set:
        """The keys whose control may show another value after ``events``."""
        values = next((e for e in events if e.name == "values"), None)
        if values is None:
            return set()
        old, new = values.old or {}, values.new or {}
        changed = {k for k in new if k not in old or old[k] != new[k]}
        if "model" in changed:
            changed |= {k for k, v in new.items() if v is None}
        return changed

    def _on_settings(self, event):
        s = event.new
        for key, pane in self.peclet.items():
            pane.object = html.escape(peclet_note(s, key))

    def _on_message(self, *events):
        """Beside a refusal only (a note on every change flickers): which run the downloads describe."""
        note = self.state.downloads_note() if self.state.message else ""
        self.downloads_note.object = alert_html(note, "info")
        self.downloads_note.visible = bool(note)

    # ---- downloads
    def _csv_file(self):
        self.download_csv.filename = f"fbr_{self.state.scenario}.csv"
        return io.StringIO(self.state.run_csv())

    def _json_file(self):
        """The settings of the run the CSV holds (the last good run after a refused change)."""
        self.download_json.filename = f"fbr_{self.state.scenario}_settings.json"
        return io.StringIO(self.state.settings_json() + "\n")
