"""Out-of-tree plug-in distributions written into a folder, as ``pip install`` would leave them.

:func:`write_toy_distribution` writes the module ``toy_fbr_plugin.py`` (the
source next to this file: a scheme, a controller, a model preset, a
scenario and a measure, see its docstring) and ``toy_fbr_plugin-0.1.dist-info/``
whose ``entry_points.txt`` names it in the ``fbr.parts`` group.  With the
folder on ``sys.path`` (``PYTHONPATH`` for a child process),
``importlib.metadata`` finds the distribution and ``fbr_core.load_plugins()``
imports the module.  ``extra_source`` is appended to the module, e.g. a
dashboard view registered through ``app.views``.

:func:`write_distribution` writes any one-module distribution (a broken one,
a callable entry point).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["TOY_MODULE", "TOY_PARTS", "write_distribution", "write_toy_distribution"]

#: the module (and distribution) name of the toy plug-in
TOY_MODULE = "toy_fbr_plugin"

#: what the toy plug-in registers, by kind (registry -> names)
TOY_PARTS = {
    "SCHEMES": ("plugin_upwind",),
    "CONTROLLERS": ("plugin_p",),
    "MODELS": ("plugin_digester",),
    "SCENARIOS": ("plugin_short",),
    "MEASURES": ("plugin_decay",),
}

_SOURCE = Path(__file__).with_name(f"{TOY_MODULE}.py")


def write_distribution(path, module: str, source: str, entry_points: dict[str, str] | None = None,
                       version: str = "0.1") -> Path:
    """Write ``<module>.py`` and ``<module>-<version>.dist-info/`` (METADATA, entry_points.txt) into ``path``.

    Parameters
    ----------
    path : str or Path
        The folder (created if missing) that goes on ``sys.path``.
    module : str
        The module's name, also the distribution's.
    source : str
        The module's text.
    entry_points : dict, optional
        The ``fbr.parts`` entry points, name -> value (default ``{module: module}``:
        the module itself).
    version : str
        The distribution's version.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    (path / f"{module}.py").write_text(source, encoding="utf-8")
    info = path / f"{module}-{version}.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {module}\nVersion: {version}\n", encoding="utf-8")
    lines = "".join(f"{name} = {value}\n" for name, value in (entry_points or {module: module}).items())
    (info / "entry_points.txt").write_text(f"[fbr.parts]\n{lines}", encoding="utf-8")
    return path


def write_toy_distribution(path, extra_source: str = "") -> Path:
    """Write the toy plug-in distribution (entry point ``toy = toy_fbr_plugin``) into ``path``.

    Parameters
    ----------
    path : str or Path
        The folder (created if missing) that goes on ``sys.path``.
    extra_source : str
        Python text appended to the module (more parts, e.g. a dashboard view).

    Returns
    -------
    Path
        ``path``.
    """
    source = _SOURCE.read_text(encoding="utf-8")
    if extra_source:
        source += "\n\n" + extra_source.strip("\n") + "\n"
    return write_distribution(path, TOY_MODULE, source, {"toy": TOY_MODULE})
