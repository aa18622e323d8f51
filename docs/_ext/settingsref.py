"""``solcasadi-settings``: tables of :class:`solcasadi.SOLSettings` fields, read from the code.

Each directive names one group of fields (one per line in its content); the table
gives each field's default and the description from the class docstring.  When the
build ends, every dataclass field must have appeared in exactly one group and
every listed name must be a field; otherwise the build warns (an error with -W),
so the settings guide cannot drift from the code.
"""

from __future__ import annotations

import dataclasses
import re

from docutils import nodes
from docutils.statemachine import StringList
from numpydoc.docscrape import NumpyDocString
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective

logger = logging.getLogger(__name__)


def _settings_class():
    import solcasadi
    return solcasadi.SOLSettings


def _descriptions(cls) -> dict[str, tuple[str, str]]:
    """field -> (type text, description).

    From the numpydoc ``Attributes`` section of the class docstring; a field
    documented in place instead (a ``#:`` comment or a string after it, or
    ``metadata={"doc": ...}``) is read from there.
    """
    doc = NumpyDocString(cls.__doc__ or "")
    out = {}
    for item in doc["Attributes"]:
        for name in item.name.split(","):
            out[name.strip()] = (item.type, " ".join(" ".join(item.desc).split()))
    try:
        from sphinx.pycode import ModuleAnalyzer
        attr_docs = ModuleAnalyzer.for_module(cls.__module__).find_attr_docs()
    except Exception:       # no source available: the docstring is all there is
        attr_docs = {}
    for f in dataclasses.fields(cls):
        if out.get(f.name, ("", ""))[1]:
            continue
        text = f.metadata.get("doc") if f.metadata else None
        lines = attr_docs.get((cls.__qualname__, f.name))
        if not text and lines:
            text = " ".join(" ".join(lines).split())
        if text:
            out[f.name] = ("", text)
    return out


_LITERAL = re.compile(r"(``.*?``)")


def _escape_bars(text: str) -> str:
    """``max|P|`` is a substitution reference in reST; escape bars outside literals."""
    return "".join(p if p.startswith("``") else re.sub(r"(?<!\\)\|", r"\\|", p) for p in _LITERAL.split(text))


def _default(f: dataclasses.Field) -> str:
    if f.default is not dataclasses.MISSING:
        return repr(f.default)
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return repr(f.default_factory())  # type: ignore[misc]
    return "(required)"


class SettingsGroup(SphinxDirective):
    has_content = True
    required_arguments = 0

    def run(self):
        cls = _settings_class()
        fields = {f.name: f for f in dataclasses.fields(cls)}
        desc = _descriptions(cls)
        seen = self.env.__dict__.setdefault("solcasadi_settings_seen", {})
        rows = []
        for raw in self.content:
            name = raw.strip()
            if not name:
                continue
            if name not in fields:
                logger.warning(f"settings guide lists {name!r}, which is not a SOLSettings field",
                               location=self.get_location())
                continue
            seen.setdefault(name, []).append(self.env.docname)
            typ, text = desc.get(name, ("", ""))
            if not text:
                logger.warning(f"SOLSettings field {name!r} has no description in the class docstring",
                               location=self.get_location())
            rows.append((name, typ, _default(fields[name]), text))
        lines = [".. list-table::", "   :header-rows: 1", "   :widths: 22 14 64", "",
                 "   * - field", "     - default", "     - meaning"]
        for name, typ, default, text in rows:
            meaning = (f"*{_escape_bars(typ)}.* " if typ else "") + _escape_bars(text)
            lines += [f"   * - ``{name}``", f"     - ``{default}``", f"     - {meaning}"]
        node = nodes.container()
        self.state.nested_parse(StringList(lines, source="SOLSettings"), self.content_offset, node)
        return node.children


def _check_complete(app, env):
    seen = getattr(env, "solcasadi_settings_seen", None)
    if seen is None:
        return
    names = [f.name for f in dataclasses.fields(_settings_class())]
    missing = [n for n in names if n not in seen]
    twice = [n for n, docs in seen.items() if len(docs) > 1]
    if missing:
        logger.warning(f"settings guide does not describe the SOLSettings fields: {', '.join(missing)}")
    if twice:
        logger.warning(f"settings guide lists these fields more than once: {', '.join(twice)}")


def _purge(app, env, docname):
    seen = getattr(env, "solcasadi_settings_seen", None)
    if seen:
        for name in list(seen):
            seen[name] = [d for d in seen[name] if d != docname]
            if not seen[name]:
                del seen[name]


def setup(app):
    app.add_directive("solcasadi-settings", SettingsGroup)
    app.connect("env-check-consistency", _check_complete)
    app.connect("env-purge-doc", _purge)
    return {"version": "1", "parallel_read_safe": False}
