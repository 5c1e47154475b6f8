"""Every command's table at 80 columns keeps its numbers and names whole (issue 32.2):
no ellipsis, no Python repr, no line wider than the terminal."""

from __future__ import annotations

import io
import re
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from rich.console import Console
from rich.table import Table
from typer.testing import CliRunner

from tiltcli.cli.main import app
from tiltcli.cli.tables import flat_rows, keep_whole, new_table

runner = CliRunner()

COMMANDS = {
    "helicopter": ["simulate", "helicopter"],
    "fixed-wing": ["simulate", "fixed-wing"],
    "transition": ["simulate", "transition"],
    "back": ["simulate", "transition", "--direction", "back"],
    "ukf": ["simulate", "transition", "--estimator", "ukf"],
    "corridor": ["corridor"],
    "corridor-back": ["corridor", "--direction", "back"],
    "tune-check": ["tune-check"],
    "linearise": ["linearise", "--speed-m-s", "0", "--tilt-deg", "90"],
    "gust": ["gust", "--turbulence", "moderate", "--runs", "4", "--seed", "3", "--no-plot"],
    "fault": ["fault", "--unit", "tail-engine", "--at", "9"],
    "sweep": ["sweep", "tilt-rate", "--min", "6", "--max", "10", "--runs", "3"],
}


def defects(text: str, width: int = 80) -> list[str]:
    """The lines of ``text`` that cut a cell (an ellipsis), show a Python repr of a
    mapping, or run past ``width``."""
    bad = []
    for line in text.splitlines():
        too_wide = len(line) > width and not line.startswith("run directory: ")  # a path
        if "…" in line or "{'" in line or too_wide:
            bad.append(line)
    return bad


def _tokens(text: str) -> Counter[str]:
    plain = re.sub(r"(?<!\\)\[/?[a-z ]+\]", "", text).replace("\\[", "[")
    return Counter(plain.split())


def lost_tokens(table: Table, width: int = 80) -> list[str]:
    """The words and numbers of ``table``'s cells and headers that do not come out
    whole when it is printed ``width`` wide (cut, folded or dropped with a column)."""
    out = io.StringIO()
    Console(file=out, width=width, color_system=None).print(table)
    printed = Counter(out.getvalue().split())  # printed text holds no markup
    wanted: Counter[str] = Counter()
    for column in table.columns:
        for cell in [str(column.header), *(str(c) for c in column.cells)]:
            wanted += _tokens(cell)
    return sorted((wanted - printed).elements())


def test_the_check_finds_a_cut_number() -> None:
    """The check itself: rich's default table at 80 columns cuts a long number with an
    ellipsis and the check says so; the same rows through keep_whole are whole."""
    header = [f"column {k} [unit]" for k in range(7)]
    row = ["0.99999823"] * 7

    def render(table: Table) -> str:
        out = io.StringIO()
        Console(file=out, width=80, color_system=None).print(table)
        return out.getvalue()

    plain = Table(*header)
    plain.add_row(*row)
    assert defects(render(plain)) and lost_tokens(plain)
    fitted = new_table(None, *header, right=tuple(header))
    fitted.add_row(*row)
    text = render(keep_whole(fitted, 80))
    assert not defects(text) and text.count("0.99999823") == 7
    assert lost_tokens(fitted) == []


def test_nested_metrics_become_dotted_rows() -> None:
    rows = dict(flat_rows({"a": 1, "rmse": {"u_m_s": 0.1, "deep": {"w": 2}}}))
    assert rows == {"a": 1, "rmse.u_m_s": 0.1, "rmse.deep.w": 2}


@pytest.mark.parametrize("name", list(COMMANDS))
def test_every_table_fits_80_columns(
    name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    tables: list[Table] = []
    original = Console.print

    def recording(self: Console, *objects: Any, **kwargs: Any) -> None:
        tables.extend(o for o in objects if isinstance(o, Table))
        original(self, *objects, **kwargs)

    monkeypatch.setattr(Console, "print", recording)
    args = [*COMMANDS[name], "--out", str(tmp_path / "run")]
    res = runner.invoke(app, args, prog_name="tiltcli", env={"COLUMNS": "80"})
    assert res.exit_code in (0, 1), res.stderr
    assert res.stdout.strip()
    assert not defects(res.stdout), "\n".join(defects(res.stdout))
    monkeypatch.undo()  # lost_tokens prints too: record no more
    for table in list(tables):
        assert lost_tokens(table) == [], f"{table.title}: {lost_tokens(table)}"
