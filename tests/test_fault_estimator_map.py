"""``fault --map --estimator ukf`` (issue 30): the map flown on the filter's estimate.

Checked: the map flies every case with the same sensor noise, so the auto rule's rows
taken from their twins are the flown ones (as without the estimator); a sensor failure the
filter isolates (the pitch-rate gyro bias, the altimeter step) is survivable by continuing
in every cell of the conversion, never lost, and the isolation time is in the row; the
sensor units are refused without an estimator, and the estimator with --turbulence (exit
2, one line).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tiltcli.cli.main import app
from tiltcli.config import load
from tiltcli.sim import faults as F

CONFIG, SCENARIO = load(scenario="transition", overrides=["scenario.duration_s=40.0"])
UKF = ("ukf", "compiled", 3)
runner = CliRunner()


@pytest.fixture(scope="module")
def sensor_map():
    template = F.Fault("pitch-gyro", 1.0)
    return F.run_map(
        CONFIG, SCENARIO, template, ["pitch-gyro", "altimeter"], every_s=3.0, after_s=3.0,
        estimator=UKF,
    )  # fmt: skip


@pytest.mark.slow
def test_isolated_sensor_failures_are_survivable_everywhere(sensor_map):
    rows, summary = sensor_map
    assert summary["estimator"] == "ukf"
    for unit, channel in (("pitch-gyro", "pitch_rate"), ("altimeter", "altitude")):
        mine = [r for r in rows if r["unit"] == unit]
        # continuing (and the auto rule) holds every cell; no cell is lost (aborting in
        # mid-conversion degrades, as it does with the law fed the truth: the chart)
        kept = [r for r in mine if r["policy"] in ("continue", "auto")]
        assert kept and all(r["outcome"] == "held" for r in kept), [
            (r["failure_time_s"], r["policy"], r["reason"]) for r in kept if r["outcome"] != "held"
        ]
        assert all(r["outcome"] != "lost" for r in mine)
        for r in mine:  # detected by the filter, within its stated time, nothing else
            delay = r[f"isolated_{channel}_s"] - r["failure_time_s"]
            assert 0.0 <= delay <= 1.0, (unit, r["failure_time_s"], delay)
        assert summary["units"][unit]["held_with_best_policy"] == summary["units"][unit]["cells"]


@pytest.mark.slow
def test_auto_rows_from_twins_are_the_flown_ones_with_the_estimator():
    kw = {"every_s": 4.0, "after_s": 2.0, "estimator": UKF}
    template = F.Fault("pitot", 1.0)
    derived, _ = F.run_map(CONFIG, SCENARIO, template, ["pitot"], **kw)
    flown, _ = F.run_map(CONFIG, SCENARIO, template, ["pitot"], fly_auto=True, **kw)
    pick = lambda rows: sorted(  # noqa: E731
        (r["failure_time_s"], r["outcome"], r["max_altitude_deviation_m"])
        for r in rows
        if r["policy"] == "auto"
    )
    assert pick(derived) == pick(flown) and len(pick(flown)) > 0


def _invoke(*args: str):
    return runner.invoke(app, ["fault", *args], prog_name="tiltcli", env={"COLUMNS": "200"})


def test_sensor_unit_without_estimator_is_refused(tmp_path: Path):
    out = tmp_path / "run"
    res = _invoke("--map", "--units", "pitch-gyro", "--duration", "40", "--out", str(out))
    assert res.exit_code == 2, res.output
    assert "give --estimator" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_estimator_map_in_turbulence_is_refused(tmp_path: Path):
    out = tmp_path / "run"
    res = _invoke("--map", "--estimator", "ukf", "--turbulence", "light", "--out", str(out))
    assert res.exit_code == 2 and "leave out --turbulence" in res.stderr, res.output
    assert not out.exists()


@pytest.mark.slow
def test_cli_estimator_map_writes_its_chart(tmp_path: Path):
    out = tmp_path / "map"
    res = _invoke(
        *("--map", "--estimator", "ukf", "--units", "pitch-gyro", "--every", "4"),
        *("--after", "2", "--duration", "40", "--out", str(out), "-q"),
    )
    assert res.exit_code in (0, 1), res.output
    assert (out / "decision.png").stat().st_size > 10_000
    ident = json.loads((out / "run.json").read_text())
    assert ident["estimator"] == "ukf"
    assert json.loads((out / "summary.json").read_text())["estimator"] == "ukf"
