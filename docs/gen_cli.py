"""The command-line reference (cli.md), made from the console script's own parsers.

MkDocs runs this file as a hook (`hooks:` in mkdocs.yml): `on_files` adds the page
`cli.md` to the site, built from `flighttest.cli.build_parser()` at every build, so the
reference cannot drift from the code. Nothing is written into docs/.

`python docs/gen_cli.py` prints the same page.
"""
from __future__ import annotations

import argparse
import html
import os
import re
import sys
from contextlib import contextmanager

PAGE = "cli.md"
WIDTH = "100"   # the usage lines are wrapped as in a 100-column terminal, whatever runs the build


@contextmanager
def _columns(width: str):
    before = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = width
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = before


def _text(text: str) -> str:
    """Help text as Markdown: code spans kept as they are, everything else escaped."""
    parts = re.split(r"(`[^`]*`)", " ".join(text.split()))
    out = []
    for part in parts:
        if part.startswith("`") and part.endswith("`") and len(part) > 1:
            out.append(part)
        else:
            part = html.escape(part, quote=False)
            out.append(re.sub(r"([\\*_\[\]])", r"\\\1", part))
    return "".join(out)


def _code(text: str) -> str:
    """`text` as one code span, whatever backticks it holds."""
    fence = "``" if "`" in text else "`"
    return f"{fence} {text} {fence}" if fence == "``" else f"`{text}`"


def subcommands(parser: argparse.ArgumentParser) -> list[tuple[str, str, argparse.ArgumentParser]]:
    """(name, one-line help, parser) of every subcommand, in the order `--help` lists them."""
    found = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help or "" for a in action._choices_actions}
            seen = set()
            for name, sub in action.choices.items():
                if id(sub) in seen:   # an alias of a command already listed
                    continue
                seen.add(id(sub))
                found.append((name, helps.get(name, ""), sub))
    return found


def _invocation(action: argparse.Action, parser: argparse.ArgumentParser) -> str:
    if not action.option_strings:
        return parser._get_formatter()._metavar_formatter(action, action.dest)(1)[0]
    if action.nargs == 0:
        return ", ".join(action.option_strings)
    args = parser._get_formatter()._format_args(action, action.dest.upper())
    return ", ".join(f"{opt} {args}" for opt in action.option_strings)


def _default(action: argparse.Action) -> str:
    if action.nargs == 0 or action.default in (None, argparse.SUPPRESS, "") or not action.option_strings:
        return ""
    if isinstance(action.default, (list, tuple)) and not action.default:
        return ""
    value = action.default
    if isinstance(value, (list, tuple)):
        value = " ".join(str(v) for v in value)
    return f" Default: {_code(str(value))}."


def _choices(action: argparse.Action) -> str:
    if not action.choices or action.metavar is None or isinstance(action, argparse._SubParsersAction):
        return ""   # no choices, or the invocation lists them already
    return " Choices: " + ", ".join(_code(str(c)) for c in action.choices) + "."


def _help(formatter: argparse.HelpFormatter, action: argparse.Action) -> str:
    """The help as `--help` prints it (%(default)s and the like filled in)."""
    try:
        return formatter._expand_help(action)
    except (KeyError, TypeError, ValueError):   # a stray % in the text: show it as written
        return str(action.help)


def _arguments(parser: argparse.ArgumentParser) -> list[str]:
    lines = []
    formatter = parser._get_formatter()
    for group in parser._action_groups:
        actions = [a for a in group._group_actions
                   if a.help is not argparse.SUPPRESS and not isinstance(a, argparse._SubParsersAction)]
        if not actions:
            continue
        lines += [f"**{_text(group.title or 'arguments')}**", ""]
        if group.description:
            lines += [_text(group.description), ""]
        for action in actions:
            helptext = _text(_help(formatter, action)) if action.help else ""
            if helptext and not helptext.endswith((".", "!", "?")):
                helptext += "."
            lines.append(f"- {_code(_invocation(action, parser))}: {helptext}{_choices(action)}{_default(action)}")
        lines.append("")
    return lines


def cli_markdown() -> str:
    """The whole reference page, from `flighttest.cli.build_parser()`."""
    from flighttest.cli import build_parser

    with _columns(WIDTH):
        parser = build_parser()
        commands = subcommands(parser)
        lines = [
            "# Command-line reference",
            "",
            "Generated from the `flighttest` console script's own argument parsers "
            "(`flighttest.cli.build_parser()`) each time the site is built, so it always matches "
            "the installed code. `flighttest COMMAND --help` prints the same. Exit codes and "
            "input limits: [Reliability](reliability.md); what each command does in practice: "
            "[Commands in detail](commands.md).",
            "",
            "```text",
            parser.format_usage().strip(),
            "```",
            "",
            _text(parser.description or ""),
            "",
            "| command | what it does |",
            "|---|---|",
        ]
        lines += [f"| [`{name}`](#{name}) | {_text(helptext)} |" for name, helptext, _ in commands]
        lines.append("")
        for name, helptext, sub in commands:
            lines += [f"## {name}", "", _text(helptext), "", "```text", sub.format_usage().strip(), "```", ""]
            if sub.description:
                lines += [_text(sub.description), ""]
            lines += _arguments(sub)
            for nested, nested_help, nested_sub in subcommands(sub):   # e.g. `gnn dataset`
                lines += [f"### {name} {nested}", "", _text(nested_help), "", "```text",
                          nested_sub.format_usage().strip(), "```", ""]
                if nested_sub.description:
                    lines += [_text(nested_sub.description), ""]
                lines += _arguments(nested_sub)
    return "\n".join(lines).rstrip() + "\n"


def on_files(files, config):
    """MkDocs hook: add the generated page to the site's files."""
    from mkdocs.structure.files import File

    files.append(File.generated(config, PAGE, content=cli_markdown()))
    return files


if __name__ == "__main__":
    sys.stdout.write(cli_markdown())
