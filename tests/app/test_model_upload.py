"""A model file uploaded in the Model group drives the dashboard; a link names only files of the allowed directories."""

import json
import os
from pathlib import Path
from urllib.parse import parse_qs

import pytest

from app import page
from app.config import AppConfig
from app.model_files import MODELS_DIR, allowed_path, check_reference, registered_files, store_upload
from app.runtime.children import POOL, static_parts
from app.runtime.job import Job
from app.session import DashboardState
from app.url import query_to_values
from app.views.sidebar import Sidebar
from fbr_core.errors import InputError
from fbr_core.experiment.settings import Settings
from fbr_core.model.base import MODELS
from fbr_core.model.file_format import MAX_MODEL_BYTES
from fbr_core.model.files import is_file_reference

ROOT = Path(__file__).resolve().parents[2]
TFBBR = ROOT / "models" / "tfbbr.toml"


@pytest.fixture(autouse=True)
def no_model_file_left():
    """Each test's model files are unregistered after it (the settings table loses their keys)."""
    yield
    for name in MODELS.names(lambda spec: is_file_reference(spec.name)):
        MODELS.unregister(name)


@pytest.fixture
def sidebar(tmp_path):
    """The controls of a session on fig3 (no pipeline: nothing is run), uploads going to ``tmp_path``."""
    return Sidebar(state=DashboardState("fig3", model_dir=str(tmp_path)))


def test_the_allowed_path_check_refuses_files_outside_and_escapes(tmp_path, monkeypatch):
    uploads = tmp_path / "uploads"
    uploads.mkdir()
    (uploads / "outside.toml").symlink_to("/etc/passwd")
    monkeypatch.chdir(ROOT)
    for path in ("/etc/passwd", "models/../../etc/passwd", str(uploads / ".." / "x.toml"), str(uploads),
                 str(MODELS_DIR / ".." / "pyproject.toml"), str(uploads / "outside.toml"), "", "models/\0.toml"):
        assert not allowed_path(path, str(uploads)), path
    assert allowed_path("models/tfbbr.toml", str(uploads)) and allowed_path(str(TFBBR), str(uploads))
    ref, warnings = store_upload(TFBBR.read_bytes(), "tfbbr.toml", str(uploads))
    assert allowed_path(ref[len("file:"):], str(uploads)) and warnings == ()
    assert Path(ref[len("file:"):]).parent == uploads and len(Path(ref).stem) == 16
    with pytest.raises(InputError, match=r"model='file:/etc/passwd' is not allowed: a preset or file:PATH"):
        check_reference("file:/etc/passwd", str(uploads))
    check_reference("digester", str(uploads))  # a preset's name is for the settings to check


def test_a_link_naming_a_file_outside_is_refused_and_the_page_renders_the_default_model(tmp_path):
    d = page.Dashboard(query={"scenario": "fig3", "t_end": "4", "model": "file:/etc/passwd"},
                       config=AppConfig(model_dir=str(tmp_path)))
    assert "model='file:/etc/passwd' is not allowed" in d.state.message
    assert "The link was not applied" in d.state.message and d.state.settings.model == "digester"
    assert d.state.result is not None and registered_files() == ()
    escape = "file:" + str(tmp_path / ".." / ".." / "etc" / "hosts.toml")
    st = DashboardState("fig3", model_dir=str(tmp_path))
    assert st.set_values(model=escape) is None and "is not allowed" in st.message
    assert st.values["model"] == "digester"  # the refused value is not kept: no later change reads the file


def test_an_uploaded_model_gets_sliders_with_the_files_ranges_shown_while_selected(sidebar):
    st = sidebar.state
    assert sidebar.upload.load(TFBBR.read_bytes(), "tfbbr.toml")
    ref = st.settings.model
    assert ref.startswith("file:" + st.model_dir) and st.message == ""
    assert (st.settings.A, st.settings.kd, st.settings.mu0) == (0.002, 0.01, 0.4)  # the file's defaults
    expected = {"mu0": (0.05, 1.0, 0.01, "1/h"), "k0": (0.5, 5.0, 0.1, "g/g"), "kd": (0.002, 0.05, 0.001, "1/h"),
                "KS": (0.1, 5.0, 0.1, "g/g"), "KI": (0.2, 20.0, 0.1, "g/l")}
    sidebar.cards[sidebar.card_titles.index("Model")].collapsed = False
    for key, (start, end, step, unit) in expected.items():
        w = sidebar.controls[key]
        assert (w.start, w.end, w.step, w.name, w.visible) == (start, end, step, f"{key} ({unit})", True), key
        assert w.value == getattr(st.settings, key)
    assert sidebar.upload.abouts["mu0"].visible and "maximal specific growth rate" in sidebar.upload.abouts[
        "mu0"].object
    assert not sidebar.controls["mumax"].visible
    select = sidebar.controls["model"]
    assert select.value == ref and select.options["tfbbr (file tfbbr.toml)"] == ref
    assert "Model tfbbr from tfbbr.toml: parameters mu0, k0, kd, KS, KI." in sidebar.upload.message.object
    select.value = "digester"  # kd is the digester's again: its range, its default
    kd = sidebar.controls["kd"]
    assert (st.settings.kd, st.settings.A, kd.start, kd.end, kd.step) == (0.05, 0.02, 0.01, 0.2, 0.005)
    assert not sidebar.controls["mu0"].visible and not sidebar.upload.abouts["mu0"].visible


def test_a_broken_or_oversized_file_is_one_red_line_and_the_model_stays(sidebar):
    st = sidebar.state
    bad = TFBBR.read_bytes().replace(b"mu0 * S", b"Y * S")
    assert not sidebar.upload.load(bad, "mine.toml")
    text = sidebar.upload.message.object
    assert "fbr-alert-danger" in text and "\n" not in text
    assert "model=&#x27;file:mine.toml&#x27; is not allowed: reactions.growth.rate: unknown name &#x27;Y&#x27;" in text
    assert text.endswith("The model stays digester.</div>")
    assert st.settings.model == "digester" and registered_files() == () and os.listdir(st.model_dir) == []
    assert not sidebar.upload.load(b"#" * (MAX_MODEL_BYTES + 1), "big.toml")
    assert f"a model file of at most {MAX_MODEL_BYTES // 1000} kB" in sidebar.upload.message.object
    assert st.set_values(t_end=20.0) is not None and st.settings.model == "digester"  # the dashboard keeps working
    assert sidebar.upload.load(TFBBR.read_bytes(), "tfbbr.toml")  # a good file after a bad one: the red line goes
    assert "fbr-alert-danger" not in sidebar.upload.message.object and "Model tfbbr" in sidebar.upload.message.object


def test_the_checks_warnings_show_in_the_model_groups_message(sidebar):
    odd = TFBBR.read_bytes().replace(b'rate = "kd * X"', b'rate = "kd * (X - KI)"')
    assert sidebar.upload.load(odd, "odd.toml")
    text = sidebar.upload.message.object
    assert "fbr-alert-warning" in text and "reactions.death.rate: negative" in text


def test_the_link_and_the_settings_download_carry_the_model_file(tmp_path):
    st = DashboardState("fig3", model_dir=str(tmp_path))
    ref, _ = store_upload(TFBBR.read_bytes(), "tfbbr.toml", str(tmp_path))
    s = st.set_values(model=ref, t_end=4.0)
    assert json.loads(st.settings_json())["model"] == ref
    query = st.query()
    assert "model=file%3A" in query
    again = DashboardState(model_dir=str(tmp_path))
    again.apply_url(*query_to_values(parse_qs(query[1:])))
    assert again.message == "" and again.settings == s
    shipped = DashboardState(model_dir=str(tmp_path))  # the repository's models/ may be named by a link
    shipped.apply_url(*query_to_values({"scenario": "fig3", "model": f"file:{TFBBR}"}))
    assert shipped.message == "" and shipped.settings.mu0 == 0.4


def test_a_child_process_builds_the_settings_of_a_model_file(tmp_path):
    before = POOL.available()
    ref, _ = store_upload(TFBBR.read_bytes(), "tfbbr.toml", str(tmp_path))
    s = Settings.from_mapping({"model": ref, "kd": 0.02})
    assert POOL.available() == before and static_parts()[3] == tuple(n for n in MODELS.names() if n != ref)
    again = POOL.run(Job(), Settings.from_mapping, {"mu0": 0.5}, s)  # pickled as a dict, loaded again in the child
    assert again.model == ref and (again.kd, again.mu0) == (0.02, 0.5) and again.A == 0.002


def test_a_collapsed_model_group_opened_after_the_upload_has_the_files_sliders(tmp_path):
    side = Sidebar(state=DashboardState("fig3", model_dir=str(tmp_path)), live=True)
    card = side.cards[side.card_titles.index("Model")]
    assert card.collapsed and card.objects == [] and "mu0" not in side.controls
    ref, _ = store_upload(TFBBR.read_bytes(), "tfbbr.toml", str(tmp_path))
    side.state.set_values(model=ref)
    card.collapsed = False
    assert side.upload.file in card.objects and side.upload.file.css_classes == ["fbr-model-file"]
    mu0 = side.controls["mu0"]
    assert (mu0.start, mu0.end, mu0.step, mu0.value, mu0.visible) == (0.05, 1.0, 0.01, 0.4, True)
    assert (side.controls["kd"].start, side.controls["kd"].end) == (0.002, 0.05)


def test_the_server_holds_a_bounded_number_of_model_files(tmp_path, monkeypatch):
    monkeypatch.setattr("app.model_files.MAX_MODEL_FILES", 1)
    first, _ = store_upload(TFBBR.read_bytes(), "tfbbr.toml", str(tmp_path))
    Settings(model=first)
    assert store_upload(TFBBR.read_bytes(), "again.toml", str(tmp_path))[0] == first  # the same file: no new one
    with pytest.raises(InputError, match="one of the 1 model files this server holds already"):
        store_upload(TFBBR.read_bytes() + b"\n# another\n", "other.toml", str(tmp_path))
    st = DashboardState("fig3", model_dir=str(tmp_path))
    assert st.set_values(model=f"file:{TFBBR}") is None and "holds already" in st.message


def test_a_child_that_cannot_load_a_model_file_leaves_the_pool_working_in_threads(tmp_path):
    ref, _ = store_upload(TFBBR.read_bytes(), "tfbbr.toml", str(tmp_path))
    Settings(model=ref)
    os.unlink(ref[len("file:"):])  # gone (a cleaned temporary directory): a child cannot load it again
    other = Settings(model="digester")  # another session's settings carry the file's keys all the same
    assert POOL.compute(1e9, Job(), Settings.from_mapping, {"kd": 0.02}, other).kd == 0.02  # computed here instead
    assert not POOL.broken and not POOL.available()
    MODELS.unregister(ref)
    assert POOL.available()  # other parts: children again
