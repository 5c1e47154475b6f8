"""Runs you can fly again (issue 13.2): a config may name a base (``extends``) and give
only the keys it changes; a run directory's config.toml flies its run again;
``tiltcli config show`` prints the resolved config, ``tiltcli config diff`` the keys that
differ."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tiltcli.cli.main import app
from tiltcli.config import ConfigError, load, to_toml

runner = CliRunner()
ENV = {"COLUMNS": "200"}


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="tiltcli", env=ENV)


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def test_an_overlay_gives_only_what_it_changes(tmp_path: Path):
    heavy = _write(
        tmp_path / "heavy.toml", 'extends = "kirst-wang-12t"\n[aircraft]\nmass_kg = 13000\n'
    )
    config, _ = load(heavy)
    default, _ = load()
    assert config.aircraft.mass_kg == 13000.0
    assert config.model_dump()["aircraft"]["wing"] == default.model_dump()["aircraft"]["wing"]
    # a chain: a path relative to the file naming it
    (tmp_path / "sub").mkdir()
    wide = _write(
        tmp_path / "sub" / "wide.toml",
        'extends = "../heavy.toml"\n[aircraft.wing]\nspan_m = 27.0\n',
    )
    config, _ = load(wide)
    assert config.aircraft.mass_kg == 13000.0 and config.aircraft.wing.span_m == 27.0


def test_a_config_without_a_base_must_still_be_complete(tmp_path: Path):
    partial = _write(tmp_path / "partial.toml", "[aircraft]\nmass_kg = 13000\n")
    with pytest.raises(ConfigError):
        load(partial)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('extends = "loop.toml"\n', "names itself (a cycle)"),
        ('extends = "no-such-aircraft"\n', "no such file, and not a shipped aircraft"),
        ("extends = 5\n", "extends must name a shipped aircraft"),
    ],
)
def test_bad_bases_are_one_line(tmp_path: Path, text: str, message: str):
    path = _write(tmp_path / "loop.toml", text)
    res = invoke("simulate", "transition", "--config", str(path), "--out", str(tmp_path / "o"))
    assert res.exit_code == 2 and message in res.stderr
    assert len(res.stderr.splitlines()) == 1 and not (tmp_path / "o").exists()


def test_the_overlay_with_only_mass_flies(tmp_path: Path):
    heavy = _write(
        tmp_path / "heavy.toml", 'extends = "kirst-wang-12t"\n[aircraft]\nmass_kg = 13000\n'
    )
    out = tmp_path / "run"
    res = invoke(
        "simulate", "transition", "--config", str(heavy), "--out", str(out),
        "--set", "scenario.duration_s=20",
    )  # fmt: skip
    assert res.exit_code in (0, 1), res.stderr  # flown; the claims decide 0 or 1
    flown = tomllib.loads((out / "config.toml").read_text())
    assert flown["aircraft"]["mass_kg"] == 13000.0 and "extends" not in flown


def test_a_run_directory_config_flies_the_run_again(tmp_path: Path):
    first, again = tmp_path / "a", tmp_path / "b"
    args = ("simulate", "transition", "--direction", "back", "--set", "scenario.duration_s=30")
    res = invoke(*args, "--out", str(first))
    assert res.exit_code in (0, 1), res.stderr
    res = invoke(
        "simulate", "transition", "--direction", "back",
        "--config", str(first / "config.toml"), "--out", str(again),
    )  # fmt: skip
    assert res.exit_code in (0, 1), res.stderr
    assert (first / "metrics.json").read_bytes() == (again / "metrics.json").read_bytes()
    assert (
        json.loads((again / "run.json").read_text())["config_hash"]
        == json.loads((first / "run.json").read_text())["config_hash"]
    )


def test_config_show_prints_the_resolved_config(tmp_path: Path):
    heavy = _write(
        tmp_path / "heavy.toml", 'extends = "kirst-wang-12t"\n[aircraft]\nmass_kg = 13000\n'
    )
    res = invoke("config", "show", "--config", str(heavy), "--set", "control.rate_hz=50")
    assert res.exit_code == 0, res.stderr
    config, _ = load(heavy, None, ["control.rate_hz=50"])
    assert res.stdout == to_toml(config)
    shown = tomllib.loads(res.stdout)
    assert shown["aircraft"]["mass_kg"] == 13000.0 and shown["control"]["rate_hz"] == 50.0
    res = invoke("config", "show", "--scenario", "transition")
    assert res.exit_code == 0 and tomllib.loads(res.stdout)["scenario"]["kind"] == "transition"


def test_config_diff_lists_the_keys_that_differ(tmp_path: Path):
    base = _write(tmp_path / "base.toml", 'extends = "kirst-wang-12t"\n')
    heavy = _write(
        tmp_path / "heavy.toml",
        'extends = "base.toml"\n[aircraft]\nmass_kg = 13000\n[aircraft.wing]\nspan_m = 27.0\n',
    )
    res = invoke("config", "diff", str(base), str(heavy))
    assert res.exit_code == 1
    assert res.stdout.splitlines() == [
        "aircraft.mass_kg: 12000.0 -> 13000.0",
        "aircraft.wing.span_m: 26.0 -> 27.0",
    ]
    res = invoke("config", "diff", str(base), str(base))
    assert res.exit_code == 0 and res.stdout == ""
    res = invoke("config", "diff", str(base), str(tmp_path / "missing.toml"))
    assert res.exit_code == 2 and "missing.toml: file not found" in res.stderr


def test_config_diff_as_json(tmp_path: Path):
    """-f json: strict JSON of the keys that differ, a side's value absent when the key
    is; the same exit codes as the table."""
    base = _write(tmp_path / "base.toml", 'extends = "kirst-wang-12t"\n')
    heavy = _write(tmp_path / "heavy.toml", 'extends = "base.toml"\n[aircraft]\nmass_kg = 13000\n')
    run = _write(
        tmp_path / "run.toml",
        'extends = "base.toml"\n[simulate]\nestimator = "ukf"\nestimator_backend = '
        '"compiled"\nsensor_seed = 2\n',
    )
    res = invoke("config", "diff", str(base), str(heavy), "-f", "json")
    assert res.exit_code == 1
    assert json.loads(res.stdout) == {
        "a": str(base),
        "b": str(heavy),
        "differ": {"aircraft.mass_kg": {"a": 12000.0, "b": 13000.0}},
    }
    res = invoke("config", "diff", str(base), str(run), "--format", "json")
    assert res.exit_code == 1
    differ = json.loads(res.stdout)["differ"]
    assert differ["simulate.sensor_seed"] == {"b": 2} and len(differ) == 3
    res = invoke("config", "diff", str(heavy), str(heavy), "-f", "json")
    assert res.exit_code == 0 and json.loads(res.stdout)["differ"] == {}
    # a run directory stands for its config.toml
    (tmp_path / "rundir").mkdir()
    (tmp_path / "rundir" / "config.toml").write_text(heavy.read_text())
    (tmp_path / "rundir" / "base.toml").write_text(base.read_text())  # its relative base
    res = invoke("config", "diff", str(heavy), str(tmp_path / "rundir"), "-f", "json")
    assert res.exit_code == 0, res.stdout + res.stderr


def test_config_show_keeps_a_runs_own_settings(tmp_path: Path):
    """A run's config.toml with [simulate]: show prints it too, as TOML."""
    run = _write(
        tmp_path / "run.toml",
        'extends = "kirst-wang-12t"\n[simulate]\nestimator = "ekf"\n'
        'estimator_backend = "compiled"\nsensor_seed = 7\n',
    )
    res = invoke("config", "show", "--config", str(run))
    assert res.exit_code == 0, res.stderr
    shown = tomllib.loads(res.stdout)
    assert shown["simulate"] == {
        "estimator": "ekf",
        "estimator_backend": "compiled",
        "sensor_seed": 7,
    }
    assert shown["aircraft"]["mass_kg"] == 12000.0


def test_config_init_writes_an_overlay_that_flies_as_the_base(tmp_path: Path):
    path = tmp_path / "mine.toml"
    res = invoke("config", "init", str(path))
    assert res.exit_code == 0 and path.is_file(), res.stderr
    config, _ = load(path)
    default, _ = load()
    assert config == default  # every change is commented out
    res = invoke("config", "init", str(path))
    assert res.exit_code == 2 and "already exists" in res.stderr
