"""``.. solcasadi-cli::``: the command-line reference, written from the argparse parser.

The page is generated at build time from the parser factory of :mod:`solcasadi.cli`, so it
lists exactly the subcommands and flags the installed command accepts.
"""

from __future__ import annotations

import argparse
import os
import re

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles


def _parser() -> argparse.ArgumentParser:
    from solcasadi import cli
    for name in ("_parser", "build_parser", "make_parser", "parser"):
        make = getattr(cli, name, None)
        if callable(make):
            return make()
    raise RuntimeError("solcasadi.cli has no parser factory (_parser, build_parser, make_parser or parser)")


def _subcommands(p: argparse.ArgumentParser):
    for act in p._actions:
        if isinstance(act, argparse._SubParsersAction):
            helps = {c.dest: c.help for c in act._choices_actions}
            for name, sp in act.choices.items():
                yield name, helps.get(name, ""), sp


def _flag(act: argparse.Action) -> str:
    if not act.option_strings:
        return act.metavar or act.dest
    names = ", ".join(act.option_strings)
    if act.nargs == 0:
        return names
    mv = act.metavar or act.dest.upper()
    if isinstance(mv, tuple):
        mv = " ".join(mv)
    if act.nargs in ("+", "*"):
        mv = f"{mv} ..."
    elif isinstance(act.nargs, int) and act.nargs > 1:
        mv = " ".join([mv] * act.nargs)
    return f"{names} {mv}"


def _esc(text: str) -> str:
    """Help text as reST: markup characters escaped (``|u|`` would be a substitution),
    flags such as ``--seed`` as literals (so they are not typeset as dashes)."""
    for ch in "\\*`|_[]":
        text = text.replace(ch, "\\" + ch)
    # a flag's "=value" goes inside the literal: reST cannot end a literal just before "="
    return re.sub(r"(?<![\w-])(--?[A-Za-z][\w-]*(?:=[^\s,;)'\"]*)?)", r"``\1``", text)


_UNDERLINE = "-~^"


def _help_text(parser: argparse.ArgumentParser, a: argparse.Action) -> str:
    text = parser._get_formatter()._expand_help(a) if a.help else ""   # %(default)s and the like
    if not text and a.option_strings and a.default not in (None, False, argparse.SUPPRESS):
        text = f"default {a.default}"
    if a.choices and not a.option_strings and "one of" not in text:
        text += f" (one of {', '.join(map(str, a.choices))})"
    return text


def _command(title: str, short: str, sp: argparse.ArgumentParser, depth: int) -> list[str]:
    lines = [title, _UNDERLINE[min(depth, len(_UNDERLINE) - 1)] * len(title), ""]
    if short:
        lines += [_esc(short.strip()) + ".", ""]
    rows = [a for a in sp._actions if not isinstance(a, argparse._HelpAction)]
    if rows:
        lines += [".. list-table::", "   :header-rows: 1", "   :widths: 30 70", "",
                  "   * - argument", "     - meaning"]
        for a in rows:
            lines += [f"   * - ``{_flag(a)}``", f"     - {_esc(_help_text(sp, a)) or ' '}"]
        lines.append("")
    lines += ["::", ""] + ["   " + ln for ln in sp.format_help().splitlines()] + [""]
    for name, sub_short, sub in _subcommands(sp):      # nested subcommands, if any
        lines += _command(f"{title} {name}", sub_short, sub, depth + 1)
    return lines


def _rst(prog: str = "solcasadi") -> list[str]:
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "100"      # argparse wraps to the terminal; fix it for the page
    try:
        top = _parser()
        lines = [f"``{prog} --help``::", ""]
        lines += ["   " + ln for ln in top.format_help().splitlines()] + [""]
        for name, short, sp in _subcommands(top):
            lines += _command(f"{prog} {name}", short, sp, 0)
        return lines
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old


class SolcasadiCLI(SphinxDirective):
    has_content = False

    def run(self):
        node = nodes.section()
        node.document = self.state.document
        nested_parse_with_titles(self.state, StringList(_rst(), source="solcasadi.cli"), node)
        return node.children


def setup(app):
    app.add_directive("solcasadi-cli", SolcasadiCLI)
    return {"version": "1", "parallel_read_safe": True}
