"""One vocabulary (issue 13.6): an option that appears in several commands has the same
short flag, value and meaning everywhere, its value reads as a unit or a kind (never
typer's type names), and the README's option table is generated from the app
(scripts/options_table.py)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _table_module():
    spec = importlib.util.spec_from_file_location(
        "options_table", ROOT / "scripts/options_table.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def rows() -> list[dict[str, str]]:
    return [r for r in _table_module().rows() if r["option"].startswith("--")]


def _by_option(rows: list[dict[str, str]]) -> dict[str, list[dict[str, str]]]:
    out: dict[str, list[dict[str, str]]] = defaultdict(list)
    for r in rows:
        out[r["option"]].append(r)
    return out


# (command, option) whose meaning is its own, with why
OWN_MEANING = {
    ("replay", "--out"): "keeps the re-flown run directory (replay writes none otherwise)",
    ("replay", "--quiet"): "replay writes no run directory: only its verdict line",
    ("export", "--quiet"): "export writes into an existing run directory: nothing printed",
    ("report", "--label"): "names each RUN_DIR of the report, repeatable",
    ("config show", "--scenario"): "resolves a scenario beside the config (default none)",
    ("tune-check", "--report"): "tune-check writes a run directory only when asked",
    ("corridor", "--format"): "corridor also prints the derived schedule as TOML",
}
# (option) whose default differs between commands, with why
OWN_DEFAULT = {
    "--runs": "a gust is one run, a fault map cell 10 seeds, a sweep 25 rates",
    "--scenario": "simulate's subcommand names its scenario; gust and fault fly the conversion",
}


def test_a_shared_option_has_one_short_flag_value_and_meaning(rows):
    for option, where in _by_option(rows).items():
        shared = [r for r in where if (r["command"], option) not in OWN_MEANING]
        for field in ("short", "value", "meaning"):
            seen = {r[field] for r in shared}
            assert len(seen) <= 1, (option, field, sorted((r["command"], r[field]) for r in shared))
        if option not in OWN_DEFAULT:
            defaults = {r["default"] for r in shared}
            assert len(defaults) <= 1, (
                option,
                sorted((r["command"], r["default"]) for r in shared),
            )


def test_a_short_flag_means_one_option(rows):
    longs: dict[str, set[str]] = defaultdict(set)
    for r in rows:
        if r["short"]:
            longs[r["short"]].add(r["option"])
    assert {s: o for s, o in longs.items() if len(o) > 1} == {}


def test_values_read_as_units_or_kinds(rows):
    """No typer type names (<float>, <int>, <str>, <path>, <list[str]>): a unit (M, M_S,
    S, DEG, DEG_S), a kind (FILE, DIR, LIST, N, SEED...) or the choices."""
    for r in rows:
        value = r["value"]
        if not value:
            continue  # a flag
        if value.startswith("<"):
            assert "|" in value, (r["command"], r["option"], value)  # the choices
        else:
            assert value.upper() == value and "[" not in value, (r["command"], r["option"], value)


def test_the_options_table_is_generated(tmp_path: Path):
    """The script prints a markdown table with one row per option of every command."""
    res = subprocess.run(
        [sys.executable, str(ROOT / "scripts/options_table.py")],
        capture_output=True,
        text=True,
        check=True,
        cwd=tmp_path,
    )
    lines = res.stdout.splitlines()
    assert lines[0] == "| command | option | short | value | default | meaning |"
    assert any(
        line.startswith("| sweep tilt-rate | `--runs` | `-n` | `N` | `25` |") for line in lines
    )
    assert all(line.count("|") - line.count("\\|") == 7 for line in lines), "a cell holds a |"
    grouped = subprocess.run(
        [sys.executable, str(ROOT / "scripts/options_table.py"), "--grouped"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.splitlines()
    assert grouped[0] == "| option | short | value | default | commands | meaning |"
    assert all(line.count("|") - line.count("\\|") == 7 for line in grouped)
    row = next(line for line in grouped if line.startswith("| `--runs` |"))
    assert "fault (10), gust (1), sweep tilt-rate (25)" in row


def _min_times(argvs: list[list[str]], env: dict[str, str], n: int = 7) -> list[tuple[float, str]]:
    """Min of ``n`` wall times of each command, the commands taken in turn (a burst of
    load then slows each alike), bytecode written first."""
    for argv in argvs:
        subprocess.run(argv, capture_output=True, check=True, env=env)
    times: list[list[float]] = [[] for _ in argvs]
    outs = [""] * len(argvs)
    for _ in range(n):
        for k, argv in enumerate(argvs):
            start = time.perf_counter()
            res = subprocess.run(argv, capture_output=True, text=True, check=True, env=env)
            outs[k] = res.stdout
            times[k].append(time.perf_counter() - start)
    return [(min(t), out) for t, out in zip(times, outs, strict=True)]


def test_help_is_quick_and_offers_completion(tmp_path: Path):
    """Shell completion is on, and --help costs little beyond typer's own import (it
    imports no numpy, numba or pydantic: see test_startup): measured against
    ``import typer.main`` in the same moment, so a loaded machine slows both, with
    bytecode cached as an installed package has it (0.15 s against 0.11 s, min of 7,
    on 2 cores under a load of 3.5); min of 7, taken in turn."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPYCACHEPREFIX"] = str(tmp_path / "pyc")
    (help_s, out), (typer_s, _) = _min_times(
        [[sys.executable, "-m", "tiltcli", "--help"], [sys.executable, "-c", "import typer.main"]],
        env,
    )
    assert "--install-completion" in out and "--show-completion" in out
    assert help_s < 2.0 * typer_s, f"--help took {help_s:.2f} s, import typer {typer_s:.2f} s"


def test_quiet_means_the_same_in_the_commands_without_a_table_flown(tmp_path: Path):
    """tune-check and linearise take -q too: no table, only the verdict (--poly) or the
    run directory (--out); the exit code still carries the verdict."""
    from typer.testing import CliRunner

    from tiltcli.cli.main import app

    runner = CliRunner()
    res = runner.invoke(app, ["tune-check", "--poly", "1,2,3", "-q"])
    assert res.exit_code == 0 and res.stdout.splitlines() == [
        "0 root(s) in the right half plane, 0 on the imaginary axis: stable"
    ]
    res = runner.invoke(app, ["tune-check", "--poly", "1,-2,3", "-q"])
    assert res.exit_code == 1 and "UNSTABLE" in res.stdout and len(res.stdout.splitlines()) == 1
    out = tmp_path / "lm"
    args = ["linearise", "--speed-m-s", "0", "--tilt-deg", "90", "-q", "-o", str(out)]
    res = runner.invoke(app, args)
    assert res.exit_code == 0 and res.stdout.strip() == str(out)
    res = runner.invoke(app, [*args, "--overwrite"])  # --out DIR takes --overwrite everywhere
    assert res.exit_code == 0 and res.stdout.strip() == str(out)


def test_every_command_states_its_exit_codes():
    """Every command's --help names its exit codes, 2 for bad input in each."""
    from typer.testing import CliRunner

    from tiltcli.cli.main import app

    commands = sorted({r["command"] for r in _table_module().rows()})
    assert len(commands) >= 14
    runner = CliRunner()
    for command in commands:
        text = " ".join(runner.invoke(app, [*command.split(), "--help"]).stdout.split())
        assert "Exit codes" in text and "2 bad input" in text, command
