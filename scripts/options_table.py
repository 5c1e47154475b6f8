"""Generate the README's table of every option of every command, from the typer app.

Usage: python scripts/options_table.py [--format markdown|tsv] [--by-option] [--grouped]

One row per option of every (sub)command: command, option, short flag, value (its
metavar), default, meaning (the first sentence of its help). ``--by-option`` sorts the
rows by option name, so an option that appears in several commands can be compared at a
glance; ``--grouped`` gives one row per option and meaning with the commands that take
it (the README's table); ``--format tsv`` prints tab-separated rows (for diffs between
two versions).
The README's table is this script's output, never typed by hand.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Iterator
from typing import Any

SKIP = {"help", "version"}


def _commands(group: Any, prefix: str) -> Iterator[tuple[str, Any]]:
    """(command path, click command) of every leaf command under ``group``."""
    for name in sorted(group.commands):
        cmd = group.commands[name]
        path = f"{prefix} {name}".strip()
        if hasattr(cmd, "commands"):
            yield from _commands(cmd, path)
        else:
            yield path, cmd


def _meaning(text: str | None) -> str:
    """The first sentence of an option's help, on one line."""
    text = " ".join((text or "").split())
    cut = re.search(r"(?<=[a-z0-9\])])\.\s+(?=[A-Z(])", text)
    if cut:
        text = text[: cut.start() + 1]
    return text


def _default(param: Any) -> str:
    import enum

    if param.is_flag and not param.secondary_opts:
        return "off" if not param.default else "on"
    value = param.default
    if value is None or value == () or value == []:
        return "-"
    if isinstance(value, enum.Enum):
        value = value.value
    if isinstance(value, list | tuple):
        return ",".join(str(v) for v in value)
    return str(value)


def _metavar(param: Any, ctx: Any) -> str:
    if param.is_flag:
        return ""
    return str(param.display_type_rich(ctx=ctx))


def rows() -> list[dict[str, str]]:
    """Every option of every command, in command order."""
    import typer.main
    from typer._click import Context

    from tiltcli.cli.main import app

    root = typer.main.get_command(app)
    out = []
    for path, cmd in _commands(root, ""):
        ctx = Context(cmd, info_name=path)
        for param in cmd.params:
            if param.name in SKIP:
                continue
            if param.param_type_name == "argument":
                long, short = str(param.display_name_raw).upper(), ""
                kind = "argument"
            else:
                longs = [o for o in param.opts if o.startswith("--")]
                shorts = [o for o in param.opts if not o.startswith("--")]
                long = ", ".join(longs + [o for o in param.secondary_opts])
                short = ", ".join(shorts)
                kind = "option"
            out.append(
                {
                    "command": path,
                    "option": long,
                    "short": short,
                    "value": _metavar(param, ctx) if kind == "option" else long,
                    "default": _default(param) if kind == "option" else "(required)",
                    "meaning": _meaning(getattr(param, "help", None)),
                }
            )
    return out


COLUMNS = ("command", "option", "short", "value", "default", "meaning")
NOT_CODE = ("", "-", "(required)", "see commands")


def markdown(table: list[dict[str, str]], columns: tuple[str, ...] = COLUMNS) -> str:
    def cell(row: dict[str, str], col: str) -> str:
        v = row[col].replace("|", "\\|")  # a table cell, code span too
        if col in ("option", "short", "value", "default") and v not in NOT_CODE:
            return f"`{v}`"
        return v

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(cell(r, c) for c in columns) + " |" for r in table]
    return "\n".join(lines)


def grouped(table: list[dict[str, str]]) -> list[dict[str, str]]:
    """One row per option and meaning, naming the commands that take it (with each
    command's default when they differ): the README's table."""
    groups: dict[tuple[str, ...], list[dict[str, str]]] = {}
    for r in table:
        if not r["option"].startswith("--"):
            continue  # arguments: in each command's usage line
        groups.setdefault((r["option"], r["short"], r["value"], r["meaning"]), []).append(r)
    families: dict[str, set[str]] = {}  # "simulate" -> its subcommands
    for r in table:
        head = r["command"].partition(" ")[0]
        families.setdefault(head, set()).add(r["command"])

    def names(rows_: list[dict[str, str]], with_default: bool) -> str:
        shown: list[str] = []
        for r in rows_:
            head = r["command"].partition(" ")[0]
            same = [x for x in rows_ if x["command"].partition(" ")[0] == head]
            whole = len(families[head]) > 1 and {x["command"] for x in same} == families[head]
            text = f"{head} *" if whole and len({x["default"] for x in same}) == 1 else r["command"]
            text += f" ({r['default']})" if with_default else ""
            if text not in shown:
                shown.append(text)
        return ", ".join(shown)

    out = []
    for (option, short, value, meaning), rows_ in sorted(groups.items()):
        defaults = {r["default"] for r in rows_}
        if len(defaults) == 1:
            commands, default = names(rows_, False), defaults.pop()
        else:
            commands, default = names(rows_, True), "see commands"
        out.append(
            {
                "option": option,
                "short": short,
                "value": value,
                "default": default,
                "commands": commands,
                "meaning": meaning,
            }
        )
    return out


GROUPED = ("option", "short", "value", "default", "commands", "meaning")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--format", choices=("markdown", "tsv"), default="markdown")
    parser.add_argument("--by-option", action="store_true", help="sort by option name")
    parser.add_argument(
        "--grouped", action="store_true", help="one row per option, naming its commands"
    )
    args = parser.parse_args(argv)
    table = rows()
    columns = COLUMNS
    if args.by_option:
        table.sort(key=lambda r: (r["option"], r["command"]))
    if args.grouped:
        table, columns = grouped(table), GROUPED
    if args.format == "tsv":
        text = "\n".join("\t".join(r[c] for c in columns) for r in table)
    else:
        text = markdown(table, columns)
    sys.stdout.write(text + "\n")


if __name__ == "__main__":
    main()
