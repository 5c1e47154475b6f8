"""``tiltcli replay RUN_DIR`` and ``--config RUN/config.toml`` (issue 13.2): a run
directory holds everything that shaped its run, so it flies again to the same bytes, and
replay says when it does not."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from _spawn import stop_after
from typer.testing import CliRunner

from tiltcli.cli.main import app

runner = CliRunner()


def invoke(*args: str):
    return runner.invoke(app, list(args), catch_exceptions=False)


MODERATE = ("gust", "--turbulence", "moderate")
LIGHT = ("gust", "--turbulence", "light")
RUNS = {
    "conversion": ("simulate", "transition"),
    "back-conversion": ("simulate", "transition", "--direction", "back"),
    "step": ("simulate", "helicopter"),
    "gust": ("gust", "--amplitude", "6", "--gradient", "50", "--onset", "9"),
    "horizontal-gust-step": (
        "gust",
        "--scenario",
        "fixed-wing",
        "--gust-direction",
        "horizontal",
        "--amplitude",
        "-4",
    ),
    "dryden-member": (*MODERATE, "--seed", "5", "--runs", "300", "--run-index", "17"),
    "dryden-campaign": (*LIGHT, "--seed", "2", "--runs", "60", "--no-plot"),
    "grid-campaign": ("gust", "--amplitudes", "2,4", "--onsets", "6,9", "--no-plot"),
    "ukf-run": ("gust", "--estimator", "ukf", "--seed", "3"),
    "simulate-ukf": ("simulate", "transition", "--estimator", "ukf", "--sensor-seed", "4"),
    "sweep": ("sweep", "tilt-rate", "--min", "6", "--max", "14", "--runs", "3"),
}


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("flown")
    out = {}
    for name, args in RUNS.items():
        res = invoke(*args, "--set", "aircraft.mass_kg=12800", "-q", "--out", str(root / name))
        assert res.exit_code in (0, 1), (name, res.output)
        out[name] = root / name
    return out


@pytest.mark.parametrize("name", sorted(RUNS))
def test_replay_matches_the_original(flown: dict[str, Path], name: str):
    res = invoke("replay", str(flown[name]))
    assert res.exit_code == 0, res.output
    assert "files match" in res.output and "DIFFERS" not in res.output


@pytest.mark.parametrize("name", ["gust", "dryden-member", "ukf-run"])
def test_gust_config_of_a_run_flies_it_again_to_the_byte(
    flown: dict[str, Path], tmp_path: Path, name: str
):
    """--config RUN/config.toml alone (no gust options): the same metrics.json and
    timeseries.csv bytes."""
    again = tmp_path / "again"
    res = invoke("gust", "--config", str(flown[name] / "config.toml"), "-q", "--out", str(again))
    assert res.exit_code in (0, 1), res.output
    for f in ("metrics.json", "timeseries.csv", "config.toml"):
        assert (again / f).read_bytes() == (flown[name] / f).read_bytes(), f


def test_gust_settings_are_in_config_toml(flown: dict[str, Path]):
    import tomllib

    table = tomllib.loads((flown["dryden-member"] / "config.toml").read_text())["gust"]
    assert table == {
        "scenario": "transition",
        "kind": "dryden",
        "severity": "moderate",
        "seed": 5,
        "runs": 300,
        "run_index": 17,
    }
    ukf = tomllib.loads((flown["ukf-run"] / "config.toml").read_text())["gust"]
    assert ukf["estimator"] == "ukf" and ukf["estimator_backend"] == "compiled"
    # a command-line option wins over the table (here: another Dryden run)
    assert "seed" not in tomllib.loads((flown["gust"] / "config.toml").read_text())["gust"]


def _bump_metric(path: Path) -> None:
    data = json.loads((path / "metrics.json").read_text())
    data["max_altitude_deviation_m"] += 1e-9
    (path / "metrics.json").write_text(json.dumps(data, indent=2))


def _bump_timeseries(path: Path) -> None:
    f = path / "timeseries.csv"
    lines = f.read_text().split("\n")
    cells = lines[200].split(",")
    cells[3] = cells[3] + "1" if "." in cells[3] else cells[3] + ".1"
    lines[200] = ",".join(cells)
    f.write_text("\n".join(lines))


@pytest.mark.parametrize(
    ("edit", "file"), [(_bump_metric, "metrics.json"), (_bump_timeseries, "timeseries.csv")]
)
def test_replay_names_a_file_that_differs(flown: dict[str, Path], tmp_path: Path, edit, file: str):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(flown["conversion"], copy)
    edit(copy)
    res = invoke("replay", str(copy))
    assert res.exit_code == 1, res.output
    assert f"{file}: DIFFERS" in res.output and "1 of 3 files differ" in res.output


def test_replay_as_json(flown: dict[str, Path], tmp_path: Path):
    import shutil

    res = invoke("replay", str(flown["sweep"]), "-f", "json")
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert data["match"] is True and data["command"] == "tiltcli sweep tilt-rate"
    assert data["files"] == {"config.toml": None, "sweep.csv": None, "sweep.json": None}
    copy = tmp_path / "copy"
    shutil.copytree(flown["conversion"], copy)
    _bump_metric(copy)
    res = invoke("replay", str(copy), "-f", "json")
    assert res.exit_code == 1
    data = json.loads(res.stdout)
    assert data["match"] is False and data["files"]["metrics.json"].startswith(
        "max_altitude_deviation_m:"
    )


def test_replay_keeps_the_reflown_run_with_out(flown: dict[str, Path], tmp_path: Path):
    res = invoke("replay", str(flown["step"]), "--out", str(tmp_path / "kept"))
    assert res.exit_code == 0, res.output
    assert (tmp_path / "kept" / "metrics.json").read_bytes() == (
        flown["step"] / "metrics.json"
    ).read_bytes()


@pytest.mark.parametrize(
    ("name", "command", "files"),
    [
        ("simulate-ukf", ("simulate", "transition"), ("metrics.json", "timeseries.csv")),
        ("sweep", ("sweep", "tilt-rate"), ("sweep.json", "sweep.csv")),
    ],
)
def test_simulate_estimator_and_sweep_fly_again_from_config_toml(
    flown: dict[str, Path], tmp_path: Path, name: str, command: tuple[str, ...], files
):
    """A UKF simulate run and a sweep: --config RUN/config.toml alone flies them to the
    same bytes (the estimator, its backend and sensor seed in [simulate]; the rates in
    [sweep])."""
    again = tmp_path / "again"
    res = invoke(*command, "--config", str(flown[name] / "config.toml"), "-q", "--out", str(again))
    assert res.exit_code in (0, 1), res.output
    for f in (*files, "config.toml"):
        assert (again / f).read_bytes() == (flown[name] / f).read_bytes(), f


def test_simulate_and_sweep_settings_are_in_config_toml(flown: dict[str, Path]):
    import tomllib

    ukf = tomllib.loads((flown["simulate-ukf"] / "config.toml").read_text())
    assert ukf["simulate"] == {
        "estimator": "ukf",
        "estimator_backend": "compiled",
        "sensor_seed": 4,
    }
    assert "est_pitch_deg" in (flown["simulate-ukf"] / "timeseries.csv").read_text().split("\n")[0]
    sweep = tomllib.loads((flown["sweep"] / "config.toml").read_text())["sweep"]
    assert sweep == {"rate_min_deg_s": 6.0, "rate_max_deg_s": 14.0, "runs": 3}
    # a run fed the true state keeps no [simulate] table (nothing beyond the defaults)
    assert "simulate" not in tomllib.loads((flown["conversion"] / "config.toml").read_text())


def test_a_changed_sensor_seed_is_seen_by_replay(flown: dict[str, Path], tmp_path: Path):
    """The sensor seed in [simulate] shapes the run: edited, replay names the metrics."""
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(flown["simulate-ukf"], copy)
    cfg = copy / "config.toml"
    cfg.write_text(cfg.read_text().replace("sensor_seed = 4", "sensor_seed = 5"))
    res = invoke("replay", str(copy))
    assert res.exit_code == 1, res.output
    # flown with the edited seed: the same config, other noise, other metrics
    assert "metrics.json: DIFFERS" in res.output and "config.toml: same" in res.output


@pytest.mark.parametrize(
    ("source", "command", "table"),
    [
        ("gust", ("simulate", "transition"), "[gust]"),
        ("gust", ("sweep", "tilt-rate"), "[gust]"),
        ("simulate-ukf", ("gust",), "[simulate]"),
        ("sweep", ("simulate", "transition"), "[sweep]"),
        ("simulate-ukf", ("fault", "--unit", "wing-engine", "--at", "6"), "[simulate]"),
    ],
)
def test_another_commands_settings_are_refused(
    flown: dict[str, Path], tmp_path: Path, source: str, command: tuple[str, ...], table: str
):
    """A config.toml whose run was flown by another command is refused (one line naming
    the table and the command that flies it), never flown without its settings."""
    out = tmp_path / "x"
    res = runner.invoke(
        app, [*command, "--config", str(flown[source] / "config.toml"), "--out", str(out)]
    )
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and f"holds a {table} table" in lines[0], res.stderr
    assert not out.exists()


def test_replay_refusals(tmp_path: Path, flown: dict[str, Path]):
    (tmp_path / "mine").mkdir()
    res = runner.invoke(app, ["replay", str(tmp_path / "mine")])
    assert res.exit_code == 2 and "not a run directory" in res.output
    # a sweep written before [sweep] existed: refused, not flown with the default rates
    old = tmp_path / "old-sweep"
    import shutil

    shutil.copytree(flown["sweep"], old)
    cfg = old / "config.toml"
    cfg.write_text(cfg.read_text().split("[sweep]")[0])
    res = runner.invoke(app, ["replay", str(old)])
    assert res.exit_code == 2 and "no [sweep] table" in res.output
    corridor = tmp_path / "corridor"
    assert invoke("corridor", "-q", "--out", str(corridor)).exit_code in (0, 1)
    res = runner.invoke(app, ["replay", str(corridor)])
    assert res.exit_code == 2 and "replay flies simulate, gust and sweep" in res.output


def test_replay_refuses_an_interrupted_campaign(tmp_path: Path, monkeypatch):
    stop_after(monkeypatch, 1)
    out = tmp_path / "run"
    args = ("--runs", "100", "--chunk-size", "50", "-q", "--out", str(out))  # two chunks
    assert invoke(*LIGHT, *args).exit_code == 130
    monkeypatch.undo()
    res = runner.invoke(app, ["replay", str(out)])
    assert res.exit_code == 2 and "interrupted campaign" in res.output


def test_a_command_line_option_wins_over_the_simulate_table(flown: dict[str, Path], tmp_path: Path):
    """--sensor-seed with a run's config.toml: accepted (the table names the estimator)
    and flown with the new seed, which the new config.toml records."""
    import tomllib

    out = tmp_path / "seed5"
    cfg = flown["simulate-ukf"] / "config.toml"
    res = invoke(
        "simulate",
        "transition",
        "--config",
        str(cfg),
        "--sensor-seed",
        "5",
        "-q",
        "--out",
        str(out),
    )
    assert res.exit_code in (0, 1), res.output
    table = tomllib.loads((out / "config.toml").read_text())["simulate"]
    assert table == {"estimator": "ukf", "estimator_backend": "compiled", "sensor_seed": 5}
    a = json.loads((out / "metrics.json").read_text())
    b = json.loads((flown["simulate-ukf"] / "metrics.json").read_text())
    assert a != b  # other sensor noise, other run
