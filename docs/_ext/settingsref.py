"""Tables of :class:`solcasadi.SOLSettings` and its components, read from the code.

``.. solcasadi-settings:: COMPONENT`` renders, for each variant of that component
(``loop`` for the fields of SOLSettings itself), the class's summary and a table of
its fields: default and the docstring under the field.  ``.. solcasadi-names::``
renders the flat names of 0.6 with the dotted name each maps to, and the removed
names with what replaces them.  When the build ends, every component must have
appeared exactly once; otherwise the build warns (an error with -W), so the
settings guide cannot drift from :data:`solcasadi.settings.COMPONENTS`.
"""

from __future__ import annotations

import dataclasses
import re

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective

logger = logging.getLogger(__name__)

_LITERAL = re.compile(r"(``.*?``)")


def _escape_bars(text: str) -> str:
    """``max|P|`` is a substitution reference in reST; escape bars outside literals."""
    return "".join(p if p.startswith("``") else re.sub(r"(?<!\\)\|", r"\\|", p) for p in _LITERAL.split(text))


def _field_docs(cls) -> dict[str, str]:
    """field -> the docstring written under it in the class body."""
    from sphinx.pycode import ModuleAnalyzer
    docs = ModuleAnalyzer.for_module(cls.__module__).find_attr_docs()
    return {f.name: " ".join(" ".join(docs.get((cls.__qualname__, f.name), [])).split())
            for f in dataclasses.fields(cls)}


def _default(f: dataclasses.Field) -> str:
    if f.default is not dataclasses.MISSING:
        return repr(f.default)
    return "(required)"


def _summary(cls) -> str:
    return " ".join((cls.__doc__ or "").strip().split("\n\n")[0].split())


def _table(cls, names=None) -> list[str]:
    docs = _field_docs(cls)
    lines = [".. list-table::", "   :header-rows: 1", "   :widths: 22 18 60", "",
             "   * - field", "     - default", "     - meaning"]
    for f in dataclasses.fields(cls):
        if names is not None and f.name not in names:
            continue
        if not docs[f.name]:
            logger.warning(f"{cls.__name__}.{f.name} has no docstring under it")
        lines += [f"   * - ``{f.name}``", f"     - ``{_default(f)}``", f"     - {_escape_bars(docs[f.name])}"]
    return lines + [""]


class SettingsComponent(SphinxDirective):
    required_arguments = 1

    def run(self):
        from solcasadi import settings as S
        name = self.arguments[0]
        seen = self.env.__dict__.setdefault("solcasadi_components_seen", {})
        seen.setdefault(name, []).append(self.env.docname)
        if name == "loop":
            lines = _table(S.SOLSettings, ("h", "control_every", "seed"))
        elif name in S.COMPONENTS:
            lines = []
            for cls in S.COMPONENTS[name]:
                kind = f" (``{cls.kind}``)" if cls.kind and len(S.COMPONENTS[name]) > 1 else ""
                lines += [f":class:`~solcasadi.settings.{cls.__name__}`{kind}: {_escape_bars(_summary(cls))}", ""]
                if dataclasses.fields(cls):
                    lines += _table(cls)
                if cls is S.Identification:
                    lines += [f":class:`~solcasadi.settings.Forgetting`: {_escape_bars(_summary(S.Forgetting))}",
                              ""] + _table(S.Forgetting)
        else:
            logger.warning(f"settings guide names {name!r}, which is not a component of SOLSettings",
                           location=self.get_location())
            return []
        node = nodes.container()
        self.state.nested_parse(StringList(lines, source="SOLSettings"), self.content_offset, node)
        return node.children


class SettingsNames(SphinxDirective):
    def run(self):
        from solcasadi import settings as S
        lines = [".. list-table::", "   :header-rows: 1", "   :widths: 30 70", "",
                 "   * - name of 0.6", "     - is now"]
        for flat, dotted in S.FLAT_NAMES.items():
            lines += [f"   * - ``{flat}``", f"     - ``{dotted}``"]
        lines += ["", ".. list-table::", "   :header-rows: 1", "   :widths: 30 70", "",
                  "   * - removed name", "     - what replaces it"]
        for name, why in S.REMOVED_NAMES.items():
            lines += [f"   * - ``{name}``", f"     - {_escape_bars(why)}"]
        node = nodes.container()
        self.state.nested_parse(StringList(lines, source="SOLSettings"), self.content_offset, node)
        return node.children


def _check_complete(app, env):
    seen = getattr(env, "solcasadi_components_seen", None)
    if seen is None:
        return
    from solcasadi import settings as S
    names = ["loop", *S.COMPONENTS]
    missing = [n for n in names if n not in seen]
    twice = [n for n, docs in seen.items() if len(docs) > 1]
    if missing:
        logger.warning(f"settings guide does not describe the components: {', '.join(missing)}")
    if twice:
        logger.warning(f"settings guide shows these components more than once: {', '.join(twice)}")


def _purge(app, env, docname):
    seen = getattr(env, "solcasadi_components_seen", None)
    if seen:
        for name in list(seen):
            seen[name] = [d for d in seen[name] if d != docname]
            if not seen[name]:
                del seen[name]


def setup(app):
    app.add_directive("solcasadi-settings", SettingsComponent)
    app.add_directive("solcasadi-names", SettingsNames)
    app.connect("env-check-consistency", _check_complete)
    app.connect("env-purge-doc", _purge)
    return {"version": "2", "parallel_read_safe": False}
