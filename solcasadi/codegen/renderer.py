"""Fill the C, header and Makefile templates shipped in ``solcasadi/codegen/templates``.

The templates are plain files (package data, as acados's ``c_templates_tera``) with
``@NAME@`` placeholders: :class:`string.Template` with that delimiter instead of
``$``, so Makefile text (variables, ``$@``) and C need no escaping.  Every placeholder
must be given a value; a missing one is an error, never left in the output.
"""

from __future__ import annotations

import string
from functools import lru_cache
from importlib import resources

__all__ = ["fill", "template_text", "TemplateError"]


class TemplateError(KeyError):
    """A template names a placeholder that was given no value."""


class _AtTemplate(string.Template):
    """``@NAME@`` placeholders (upper case, digits, _); nothing else is special."""

    flags = 0       # case-sensitive: only upper-case names are placeholders
    pattern = r"""
    @(?:
      (?P<escaped>(?!))               |  # no escape: a lone @ is text
      (?P<named>[A-Z][A-Z0-9_]*)@     |
      (?P<braced>(?!))                |
      (?P<invalid>(?!))
    )
    """


@lru_cache(maxsize=None)
def template_text(name: str) -> str:
    """The text of the template file ``name`` (a path under ``templates/``, newlines as in the file)."""
    path = resources.files(__package__).joinpath("templates", *name.split("/"))
    with path.open("r", encoding="utf-8", newline="") as fh:
        return fh.read()


def fill(name: str, values: dict) -> str:
    """Template ``name`` with every ``@KEY@`` replaced by ``str(values[KEY])``."""
    try:
        return _AtTemplate(template_text(name)).substitute({k: str(v) for k, v in values.items()})
    except KeyError as e:
        raise TemplateError(f"template {name} needs a value for @{e.args[0]}@") from None
