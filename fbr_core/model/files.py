"""Model files as model presets: ``--set model=file:PATH`` reads, checks, compiles and registers one.

:func:`load_model` is the one way in: it reads the file (at most
:data:`~fbr_core.model.file_format.MAX_MODEL_BYTES`, UTF-8), checks it
(:mod:`fbr_core.model.file_checks`), compiles it
(:mod:`fbr_core.model.file_model`) and registers it in
:data:`~fbr_core.model.base.MODELS` under the name ``file:PATH`` itself, so
that the settings, the CLI, the dashboard and every child process name it
the same way and each process can load it again from the path.  A file
read before is not read again unless its time or size changed, nor
compiled again unless its bytes did; one deleted since stays in use.

Every fault is an :class:`~fbr_core.errors.InputError` of the key ``model``
whose message names the file, the key path in it and what is wrong.
"""

from __future__ import annotations

import hashlib
import os
import threading

from fbr_core.errors import InputError
from fbr_core.model.base import MODELS, ModelSpec
from fbr_core.model.file_checks import check_model
from fbr_core.model.file_format import MAX_MODEL_BYTES, FileProblem, read_model_text
from fbr_core.model.file_model import FileModel

__all__ = ["PREFIX", "is_file_reference", "load_model", "loaded_model", "model_from_text", "preset_again",
           "MODEL_FILE_SUFFIX"]

#: how a setting names a model file
PREFIX = "file:"

#: the ending a model file's name has
MODEL_FILE_SUFFIX = ".toml"

_LOCK = threading.RLock()
_LOADED: dict[str, FileModel] = {}
_STAMPS: dict[str, tuple] = {}


def is_file_reference(value) -> bool:
    """True for a ``model`` value that names a file (``file:PATH``)."""
    return isinstance(value, str) and value.startswith(PREFIX)


def _fail(reference: str, where: str, what: str):
    raise InputError("model", reference, f"{where}: {what}" if where else what)


def _read(reference: str) -> bytes:
    path = reference[len(PREFIX):]
    if not path.endswith(MODEL_FILE_SUFFIX):
        _fail(reference, "", f"a TOML model file, whose name ends in {MODEL_FILE_SUFFIX}")
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_MODEL_BYTES + 1)
    except OSError as exc:
        _fail(reference, "", f"a readable model file ({exc.strerror or exc})")
    if len(data) > MAX_MODEL_BYTES:
        _fail(reference, "", f"a model file of at most {MAX_MODEL_BYTES // 1000} kB")
    return data


def model_from_text(data: bytes, reference: str) -> FileModel:
    """Check and compile the bytes of a model file; :class:`InputError` names ``reference`` and the fault."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        _fail(reference, "", f"a UTF-8 text file (byte {exc.start} is not UTF-8)")
    try:
        checked = check_model(read_model_text(text))
    except FileProblem as exc:
        _fail(reference, exc.where, exc.what)
    return FileModel(checked, reference, hashlib.sha256(data).hexdigest(), rebuild=preset_again)


def preset_again(reference: str, fields: dict):
    """The preset of ``reference`` with ``fields`` (the bed and the parameters), the file loaded if need be."""
    return load_model(reference).preset_class(**fields)


def load_model(reference: str) -> FileModel:
    """The model of ``file:PATH``, read and registered (again only when the file's bytes changed)."""
    if not is_file_reference(reference) or len(reference) == len(PREFIX):
        raise InputError("model", reference, f"{PREFIX}PATH naming a model file")
    stamp = _stamp(reference)
    with _LOCK:
        known = _LOADED.get(reference)
        if known is not None and reference in MODELS and (stamp is None or _STAMPS.get(reference) == stamp):
            return known  # unchanged, or gone from the disk since: the model this process has stays in use
        data = _read(reference)
        digest = hashlib.sha256(data).hexdigest()
        if known is None or known.digest != digest or reference not in MODELS:
            known = model_from_text(data, reference)
            _register(known)
            _LOADED[reference] = known
        _STAMPS[reference] = stamp
        return known


def _stamp(reference: str):
    """(modification time ns, size) of the file, or None when it cannot be read."""
    try:
        st = os.stat(reference[len(PREFIX):])
    except OSError:
        return None
    return st.st_mtime_ns, st.st_size


def loaded_model(reference: str) -> FileModel | None:
    """The model registered under ``reference`` in this process, or None."""
    return _LOADED.get(reference) if isinstance(reference, str) and reference in MODELS else None


def _register(model: FileModel) -> None:
    spec = ModelSpec(name=model.reference, doc=_doc(model), fields=model.fields(),
                     build=lambda v, A, H: model.preset(v, A, H), defaults=model.defaults())
    try:
        MODELS.register(spec, replace=True)
    except ValueError as exc:  # a listener refused it: a parameter named like another setting
        raise InputError("model", model.reference, f"parameters: {exc}") from None


def _doc(model: FileModel) -> str:
    where = os.path.basename(model.reference[len(PREFIX):])
    text = f"{model.name} ({where})"
    if model.description:
        text += f": {model.description}"
    if model.source:
        text += f" [{model.source}]"
    return text
