"""Model files in the dashboard: an upload stored on the server, the paths a link may name, a switch of model.

An uploaded file is checked first (its faults name the file the user chose), then written under the upload
directory by its content (:func:`store_upload`), and the settings name it ``file:<that path>``.  A link or a
widget may name a model file only inside the upload directory or the repository's ``models/`` directory
(:func:`check_reference`): a hostile link must not make the server read any other file.
"""

from __future__ import annotations

import hashlib
import os
import pathlib
import tempfile

from fbr_core.errors import InputError
from fbr_core.experiment.settings import model_spec
from fbr_core.model.base import MODELS
from fbr_core.model.file_format import MAX_MODEL_BYTES
from fbr_core.model.files import MODEL_FILE_SUFFIX, PREFIX, is_file_reference, load_model, model_from_text

__all__ = ["MAX_MODEL_FILES", "MODELS_DIR", "UPLOAD_DIR_NAME", "allowed_path", "check_reference",
           "default_upload_dir", "registered_files", "store_upload", "switch_model"]

#: the repository's model files (a link may name them)
MODELS_DIR = pathlib.Path(__file__).resolve().parent.parent / "models"

#: the upload directory's name under the temporary directory (unless the server names another)
UPLOAD_DIR_NAME = "fbr-models"

#: hex digits of the content's SHA-256 an uploaded file is named by
DIGEST_DIGITS = 16

#: most model files one server registers (each stays registered for every session, and every child loads each)
MAX_MODEL_FILES = 50


def registered_files() -> tuple:
    """The model files this process registered (``file:PATH``), in registration order."""
    return MODELS.names(lambda spec: is_file_reference(spec.name))


def _check_room(reference: str, shown: str) -> None:
    if reference not in MODELS and len(registered_files()) >= MAX_MODEL_FILES:
        raise InputError("model", shown, f"one of the {MAX_MODEL_FILES} model files this server holds already (it "
                                         "takes no more until it restarts)")


def default_upload_dir() -> str:
    """Where uploaded model files go unless the server names a directory: ``<tmp>/fbr-models``."""
    return os.path.join(tempfile.gettempdir(), UPLOAD_DIR_NAME)


def _inside(real: str, directory) -> bool:
    top = os.path.realpath(directory)
    return real != top and os.path.commonpath([real, top]) == top


def allowed_path(path: str, upload_dir: str) -> bool:
    """Whether ``path`` resolves (symbolic links and ``..`` followed) inside ``upload_dir`` or :data:`MODELS_DIR`."""
    if not isinstance(path, str) or not path or "\0" in path:
        return False
    real = os.path.realpath(path)
    return _inside(real, upload_dir) or _inside(real, MODELS_DIR)


def check_reference(value, upload_dir: str) -> None:
    """Refuse a ``model`` value ``file:PATH`` whose path is outside the allowed directories (:class:`InputError`);
    a preset's name passes (the settings check it)."""
    if is_file_reference(value) and not allowed_path(value[len(PREFIX):], upload_dir):
        raise InputError("model", value, f"a preset or {PREFIX}PATH of a model file uploaded here or in the "
                                         "repository's models/ directory")


def store_upload(data: bytes, filename: str, upload_dir: str) -> tuple[str, tuple]:
    """Check an uploaded model file and store it; returns ``(reference, warnings)``.

    Parameters
    ----------
    data : bytes
        The file's content.
    filename : str
        The name the user's file has: the messages name it.
    upload_dir : str
        The directory it is written to, as ``<SHA-256, first 16 hex digits>.toml`` (created when missing).

    Raises
    ------
    InputError
        A file over :data:`~fbr_core.model.file_format.MAX_MODEL_BYTES`, any fault of its content (the message
        names ``filename``, the key path and what is wrong), or a directory that cannot be written.
    """
    shown = PREFIX + (filename or "upload" + MODEL_FILE_SUFFIX)
    if len(data) > MAX_MODEL_BYTES:
        raise InputError("model", shown, f"a model file of at most {MAX_MODEL_BYTES // 1000} kB (this one has "
                                         f"{len(data) / 1000:.3g} kB)")
    checked = model_from_text(data, shown)
    name = hashlib.sha256(data).hexdigest()[:DIGEST_DIGITS] + MODEL_FILE_SUFFIX
    path = os.path.join(os.path.abspath(upload_dir), name)
    _check_room(PREFIX + path, shown)
    try:
        os.makedirs(os.path.dirname(path), mode=0o700, exist_ok=True)
        fd, partial = tempfile.mkstemp(suffix=".part", dir=os.path.dirname(path))
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
            os.replace(partial, path)  # whole or not at all: a child reading it never sees half a file
        finally:
            if os.path.exists(partial):
                os.unlink(partial)
    except OSError as exc:
        raise InputError("model", shown, f"a file the server can store in {upload_dir} "
                                         f"({exc.strerror or exc})") from None
    return PREFIX + path, tuple(checked.warnings)


def switch_model(values: dict, model, upload_dir: str) -> dict:
    """``values`` with model ``model`` (checked, and loaded when it is a file): each key the old model left at its
    default takes the new model's default (a file's parameters, its bed's A and H)."""
    check_reference(model, upload_dir)
    if is_file_reference(model):
        _check_room(model, model)
        load_model(model)
    old = values.get("model")
    out = {**values, "model": model}
    if old == model or old not in MODELS or model not in MODELS:
        return out
    for key in {*MODELS[old].keys, *MODELS[old].defaults, *MODELS[model].keys, *MODELS[model].defaults}:
        if key in out and out[key] == model_spec(old, key).default:
            out[key] = model_spec(model, key).default
    return out
