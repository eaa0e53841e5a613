"""Reference pages generated at build time from fbr's own tables.

Directives, for reStructuredText pages (their body is generated reStructuredText, parsed in place):

``fbr-cli``
    Every ``fbr`` command: its one-line help and what ``fbr COMMAND --help`` prints, produced by calling the
    command's entry point :func:`fbr_core.cli.main` at build time, so that the page is the installed code's.
``fbr-settings``
    Every settings key of ``--set KEY=VALUE``, by group: kind, default, unit, allowed values, meaning,
    read from :data:`fbr_core.FIELDS`; then each model preset's own keys (:data:`fbr_core.MODELS`).
``fbr-registry``
    The registered parts of one registry (argument: ``schemes``, ``controllers``, ``models``,
    ``measures``), the scenarios (``scenarios``) or the numbers ``fbr sweep`` derives from the measures
    (``sweep-measures``), with their documentation lines.

Nothing on these pages is typed by hand: a key, a command or a part added to the code appears in the next build.
"""

from __future__ import annotations

import contextlib
import io
import os
import re

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles


def _cell(text) -> str:
    """One list-table cell: the text on one line (an empty cell stays empty)."""
    return " ".join(str(text).split())


def _literal(text) -> str:
    """Literal text for a list-table cell (an empty cell stays empty)."""
    text = " ".join(str(text).split())
    return f"``{text}``" if text else ""


def _escape(text: str) -> str:
    """Text with the characters that RST would read as markup escaped."""
    out = " ".join(str(text).split())
    for ch in ("\\", "*", "`", "|", "_"):
        out = out.replace(ch, "\\" + ch)
    return out


def _list_table(header: list[str], rows: list[list[str]], widths: str = "auto") -> list[str]:
    """The RST lines of a list-table with a header row; cells are RST text already."""
    lines = [".. list-table::", "   :header-rows: 1", f"   :widths: {widths}", ""]
    for row in [header, *rows]:
        lines.append(f"   * - {row[0]}".rstrip())
        lines.extend(f"     - {cell}".rstrip() for cell in row[1:])
    lines.append("")
    return lines


class _RstDirective(SphinxDirective):
    """A directive whose body is RST text made by :meth:`lines`, parsed in place."""

    def lines(self) -> list[str]:
        raise NotImplementedError

    def run(self):
        node = nodes.container()
        nested_parse_with_titles(self.state, StringList(self.lines(), source=f"{self.name} directive"), node)
        return node.children


def _help(*argv: str) -> str:
    """What ``fbr ARGV --help`` prints, from the installed command's own parser, 88 columns wide."""
    from fbr_core.cli import main

    out, before = io.StringIO(), os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "88"
    try:
        with contextlib.redirect_stdout(out):
            try:
                main([*argv, "--help"])
            except SystemExit:  # argparse's --help ends the command
                pass
    finally:
        if before is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = before
    return out.getvalue()


def _commands(top_help: str) -> dict:
    """Command -> its one-line help, read from the listing of ``fbr --help`` (continuation lines joined)."""
    listing = top_help.split("positional arguments:", 1)[1].split("options:", 1)[0].splitlines()[2:]
    commands: dict[str, str] = {}
    last = None
    for line in listing:
        word = re.match(r"^    (\S+)\s+(.*)$", line)
        if word:
            last = word.group(1)
            commands[last] = word.group(2)
        elif last and line.strip():
            commands[last] += " " + line.strip()
    return commands


class CliDirective(_RstDirective):
    """``fbr-cli``: each command of ``fbr``, its one-line help and its ``--help``."""

    def lines(self) -> list[str]:
        top = _help()
        out = [".. code-block:: text", "", *("   " + line for line in top.rstrip().splitlines()), ""]
        for name, summary in _commands(top).items():
            title = f"fbr {name}"
            out += [title, "-" * len(title), "", _escape(summary), "", ".. code-block:: text", ""]
            out += ["   " + line for line in _help(name).rstrip().splitlines()]
            out.append("")
        return out


def _allowed(spec) -> str:
    try:
        return spec.allowed()
    except Exception:  # a field kind without a range sentence
        return ""


class SettingsDirective(_RstDirective):
    """``fbr-settings``: every key of the field table, grouped as the dashboard groups them."""

    def lines(self) -> list[str]:
        from fbr_core import FIELDS, MODELS
        from fbr_core.experiment.settings import GROUP_ORDER

        preset_keys = {k for spec in MODELS.values() for k in spec.keys}
        groups: dict[str, list] = {g: [] for g in GROUP_ORDER}
        for f in FIELDS:
            if f.key not in preset_keys:
                groups.setdefault(f.group or "Other", []).append(f)
        out = []
        for group, specs in groups.items():
            if not specs:
                continue
            out += [group, "-" * len(group), ""]
            out += _list_table(["key", "kind", "default", "unit", "allowed", "meaning"],
                               [self._row(f) for f in specs], "12 8 10 10 25 35")
        for model in MODELS.values():
            title = f"model={model.name}"
            out += [title, "-" * len(title), "", _escape(model.doc), ""]
            out += _list_table(["key", "kind", "default", "unit", "allowed", "meaning"],
                               [self._row(f) for f in model.fields], "12 8 10 10 25 35")
        return out

    @staticmethod
    def _row(f) -> list[str]:
        return [_literal(f.key), _cell(f.kind), _literal(f.default), _literal(f.unit), _escape(_allowed(f)),
                _escape(f.doc)]


_REGISTRIES = {
    "schemes": ("SCHEMES", lambda s: [s.family, ", ".join(f.key for f in s.fields)], ["family", "keys"]),
    "controllers": ("CONTROLLERS", lambda s: [s.label, ", ".join(f.key for f in s.fields)], ["label", "keys"]),
    "models": ("MODELS", lambda s: [", ".join(s.keys)], ["keys"]),
    "measures": ("MEASURES", lambda s: [], []),
}


class RegistryDirective(_RstDirective):
    """``fbr-registry NAME``: the parts registered in one registry, or the scenarios."""

    required_arguments = 1

    def lines(self) -> list[str]:
        import fbr_core

        which = self.arguments[0]
        if which == "scenarios":
            rows = [[_literal(name), _escape(sc.figure), _escape(sc.description)]
                    for name, sc in fbr_core.SCENARIOS.items()]
            return _list_table(["name", "figure", "description"], rows, "12 18 70")
        if which == "sweep-measures":
            from fbr_core.studies.sweep import DERIVED

            rows = [[_literal(name), _literal(source), _escape(doc)] for name, (source, _, doc) in DERIVED.items()]
            return _list_table(["measure", "computed from", "meaning"], rows, "20 20 60")
        attr, extra, extra_header = _REGISTRIES[which]
        registry = getattr(fbr_core, attr)
        rows = [[_literal(spec.name), *map(_escape, extra(spec)), _escape(spec.doc)] for spec in registry.values()]
        return _list_table(["name", *extra_header, "documentation"], rows)


def setup(app):
    app.add_directive("fbr-cli", CliDirective)
    app.add_directive("fbr-settings", SettingsDirective)
    app.add_directive("fbr-registry", RegistryDirective)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
