"""Terminal tables that keep every number whole (issue 32.2).

Rich squeezes a table wider than the terminal by cutting cells with an ellipsis, so at
80 columns ``0.99999823`` became ``0.999…`` and ``peak_f1_ratio`` ``peak_f…``.
:func:`new_table` builds every command's table the same way: no vertical rules and one
space between columns, names and text wrapped at spaces and folded only inside a word
that cannot fit, and each column at least as wide as its longest number or word, so a
value is never cut. :func:`flat_rows` turns nested metrics (a dict of dicts) into
``parent.child`` rows: a table never shows a Python repr.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from typing import Any

from rich import box
from rich.markup import escape
from rich.table import Table

#: a cell that must stay on one line: a number (with sign, exponent, unit-less), inf, -
_ATOMIC = re.compile(r"^[-+]?(\d[\d,]*\.?\d*|\.\d+)([eE][-+]?\d+)?%?$|^[-+]?inf$|^-$|^n/a$")


def new_table(title: str | None, *columns: str, right: tuple[str, ...] = ()) -> Table:
    """A table with these column headers (plain text: rich markup is escaped);
    ``right``: the headers of columns aligned right (numbers)."""
    table = Table(
        title=None if title is None else escape(title),
        box=box.SIMPLE_HEAD,
        padding=(0, 0),
        show_edge=False,
        show_header=True,
    )
    for name in columns:
        table.add_column(escape(name), justify="right" if name in right else "left")
    return table


def _plain(text: str) -> str:
    """``text`` as printed: rich markup ([green], [/red]) and its escapes take no room."""
    return re.sub(r"(?<!\\)\[/?[a-z ]+\]", "", text).replace("\\[", "[")


def _widest_word(text: str) -> int:
    plain = _plain(text).strip()
    if _ATOMIC.match(plain):
        return len(plain)
    return max((len(w) for w in plain.split()), default=0)


def _longest_line(text: str) -> int:
    return max((len(line) for line in _plain(text).splitlines()), default=0)


def keep_whole(table: Table, width: int | None = None) -> Table:
    """Fix each column's width so that ``table`` fits ``width`` characters (the
    terminal's by default) without cutting a number or a word: every column gets its
    widest number or word (header included), and the room left goes to the columns
    whose cells would otherwise wrap, those that lack least first (so that most headers
    and cells stay on one line and the longest text wraps). A table whose
    numbers and words alone are wider than ``width`` is left to overflow (a cut number
    would be worse); ``tests/test_tables_80.py`` keeps every command's tables inside 80
    columns."""
    if width is None:
        from rich.console import Console

        width = Console().width
    columns = table.columns
    texts = [[str(column.header), *(str(c) for c in column.cells)] for column in columns]
    need = [max(_widest_word(t) for t in cells) for cells in texts]
    want = [max(_longest_line(t) for t in cells) for cells in texts]
    room = width - (len(columns) - 1)  # one space between columns, none at the edges
    widths = list(need)
    if sum(need) <= room:  # the columns that lack least first: most headers on one line
        left = room - sum(need)
        for k in sorted(range(len(columns)), key=lambda k: want[k] - need[k]):
            add = min(want[k] - widths[k], left)
            widths[k] += add
            left -= add
    for column, w in zip(columns, widths, strict=True):
        column.width = w
        column.overflow = "fold"
    return table


def flat_rows(
    data: Any, prefix: str = "", skip: frozenset[str] = frozenset(), lists: bool = False
) -> Iterator[tuple[str, Any]]:
    """(name, value) of every leaf of nested ``data`` (dicts; with ``lists`` lists too, by
    index), names joined with dots; keys in ``skip`` left out."""
    if isinstance(data, dict):
        items: list[tuple[Any, Any]] = [(k, v) for k, v in data.items() if k not in skip]
    elif lists and isinstance(data, list):
        items = list(enumerate(data))
    else:
        yield prefix.rstrip("."), data
        return
    for key, value in items:
        yield from flat_rows(value, f"{prefix}{key}.", skip, lists)
