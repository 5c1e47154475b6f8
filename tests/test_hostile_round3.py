"""Issue 31, round three: work budgets, prompt interrupts and the findings left from the
second round (the kill -9 campaign is tests/test_durable.py, the Dask cluster
tests/test_dask_cluster.py).

Every long command bounds its work before flying (one documented limit each) and flies in
parts of about :data:`tiltcli.sim.campaign.PART_S`, so Ctrl-C and SIGTERM are answered
between two engine calls instead of after one huge one; the parts give the rows one call
gives (checked here against the one-call path).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import _spawn as spawn
import numpy as np
import pytest
from _spawn import stop_after
from typer.testing import CliRunner

from tiltcli.cli.main import app
from tiltcli.sim import campaign as C
from tiltcli.sim import requests as R

runner = CliRunner()


def invoke(*args: str):
    return runner.invoke(app, list(args), env={"COLUMNS": "200"})


def refused(res, *words: str) -> str:
    """The one ``error:`` line of a clean refusal (exit 2, no traceback)."""
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), res.stderr
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


# -- work budgets -----------------------------------------------------------------------
def test_fault_map_every_too_fine_is_refused_before_flying(tmp_path: Path):
    res = invoke("fault", "--map", "--every", "1e-6", "--out", str(tmp_path / "m"))
    line = refused(res, "--every 1e-06 s", "failure times", "100,000")
    assert "runs to fly" in line
    assert list(tmp_path.iterdir()) == []


def test_fault_map_turbulence_runs_past_the_budget_refused_before_the_calm_map(tmp_path):
    res = invoke(
        "fault",
        "--map",
        "--turbulence",
        "light",
        "--runs",
        "10000000",
        "--out",
        str(tmp_path / "m"),
    )
    refused(res, "--runs")
    res = invoke("fault", "--map", "--turbulence", "light", "--runs", "400")
    refused(res, "--runs 400 in turbulence", "100,000")
    assert list(tmp_path.iterdir()) == []


def test_fault_map_budget_counts_cases_as_flown():
    # 5 units, 39 failure times: 2 x 195 + 1 calm runs, and 3 x 195 + 1 per replicate
    assert R.check_fault_map(5, 19.0, 0.5) == 391
    assert R.check_fault_map(5, 19.0, 0.5, replicates=10) == 391 + 10 * 586
    with pytest.raises(ValueError, match="more than the 100,000"):
        R.check_fault_map(1, 14.0, 1e-4)


def test_corridor_grid_past_the_work_budget_is_refused(tmp_path: Path):
    for speeds, tilts in ((100000, 100), (21000, 2), (1500, 1500)):
        res = invoke(
            "corridor",
            "--set",
            f"corridor.speed_points={speeds}",
            "--set",
            f"corridor.tilt_points={tilts}",
            "--out",
            str(tmp_path / "c"),
        )
        refused(res, f"{speeds} x {tilts}", "work budget")
    assert list(tmp_path.iterdir()) == []


def test_simulate_sample_limit_counts_plant_substeps(tmp_path: Path):
    sets = ["control.rate_hz=2000", "control.plant_substeps=100", "scenario.duration_s=1000"]
    res = invoke(
        "simulate", "transition", *[x for s in sets for x in ("--set", s)], "--out", str(tmp_path)
    )
    refused(res, "control.plant_substeps", "2e+08 plant steps", "at most 2e+06")
    from tiltcli.config import load
    from tiltcli.config.loader import check_run

    cfg, scn = load(None, "transition", ["control.plant_substeps=100", "scenario.duration_s=60"])
    assert check_run(cfg, scn) == []  # 6e5 plant steps: within


# -- the parts fly what one engine call flies -------------------------------------------
def test_next_part_size_aims_at_part_s_within_bounds():
    assert C.next_part_size(10, C.PART_S, 2, 100) == 10  # on target: the same
    assert C.next_part_size(10, C.PART_S / 100, 2, 100) == 20  # at most twice the last
    assert C.next_part_size(10, 10 * C.PART_S, 2, 100) == 2  # at least one run per thread
    assert C.next_part_size(80, 0.0, 2, 100) == 100  # at most the largest


def test_in_parts_covers_every_item_once_in_order():
    sizes: list[int] = []

    def fly(part: list[int]) -> list[int]:
        sizes.append(len(part))
        return [10 * i for i in part]

    seen: list[int] = []
    got = C.in_parts(fly, list(range(1000)), largest=64, progress=seen.append)
    assert got == [10 * i for i in range(1000)]
    assert sum(sizes) == 1000 == sum(seen) and max(sizes) <= 64


def test_sweep_in_parts_is_the_one_call_sweep():
    from tiltcli.app.sweep import fly_sweep
    from tiltcli.config import load
    from tiltcli.sim.sweep import tilt_rate_sweep

    cfg, scn = load(None, "transition", [])
    rates = np.linspace(2.0, 20.0, 24)
    one = tilt_rate_sweep(cfg, scn, rates)
    parts = fly_sweep(cfg, scn, rates, keep_result=True)
    assert parts.rows == one.rows
    assert parts.fastest_within_limits == one.fastest_within_limits
    assert np.array_equal(parts.result.data, one.result.data, equal_nan=True)
    assert parts.result.labels == one.result.labels


def test_fault_map_in_parts_is_the_one_batch_map():
    from tiltcli.config import load
    from tiltcli.sim import faults as F

    cfg, scn = load(None, "transition", ["scenario.duration_s=150"])
    template = F.Fault("wing-engine", 1.0)
    rows, _ = F.run_map(cfg, scn, template, ("wing-engine", "pitot"), every_s=2.0)
    nom = F.nominal(cfg, scn)
    times = F.failure_times(nom["start_s"], nom["end_s"], 2.0, 5.0)
    cases = [*F.map_cases(times, ("wing-engine", "pitot"), template), F.Case(None)]
    one = F.fly_cases(cfg, scn, cases).rows
    assert rows[0] == one[-1] and rows[1 : len(one)] == one[:-1]


# -- findings of round two left for this round ------------------------------------------
def test_max_gust_report_is_refused_not_ignored(tmp_path: Path):
    res = invoke("gust", "--max-gust", "--report", "--out", str(tmp_path / "g"))
    refused(res, "--report", "--max-gust")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "sets",
    [
        ["scenario.duration_s=12"],
        ["scenario.step_time_s=9.9", "scenario.duration_s=10"],
    ],
)
def test_max_gust_on_a_short_run_searches_the_onsets_within_it(tmp_path: Path, sets):
    """Was a traceback ("--onsets must all be within the run"): the onsets searched are
    those of the manoeuvre that lie within the run, and the run directory says which."""
    scenario = "helicopter" if "scenario.step_time_s=9.9" in sets else "transition"
    out = tmp_path / "g"
    res = invoke(
        "gust",
        "--max-gust",
        "--scenario",
        scenario,
        *[x for s in sets for x in ("--set", s)],
        "--out",
        str(out),
        "-q",
    )
    assert res.exit_code in (0, 1), res.output
    assert "Traceback" not in res.output
    onsets = json.loads((out / "max_gust.json").read_text())["onsets_s"]
    duration = float(sets[-1].split("=")[1])
    assert onsets and max(onsets) <= duration


def test_grid_summary_does_not_report_the_unflown_template_amplitude(tmp_path: Path):
    out = tmp_path / "g"
    res = invoke("gust", "--amplitudes", "2,4", "--out", str(out), "-q", "--no-plot")
    assert res.exit_code in (0, 1), res.output
    dist = json.loads((out / "summary.json").read_text())["disturbance"]
    assert "amplitude_m_s" not in dist and dist["gradient_m"] == 30.0
    import tiltcli

    assert "amplitude_m_s" not in tiltcli.campaign(amplitudes_m_s=[2.0, 4.0]).summary["disturbance"]


# -- the journal --------------------------------------------------------------------------
def test_journal_chunks_are_read_back_and_edits_refused(tmp_path: Path):
    from tiltcli.app.campaign import JOURNAL, Journal, journal_rows
    from tiltcli.outputs.rundir import RunDirError

    rows = [{"run": i, "x": float(i) / 3, "flag": i % 2 == 0, "none": None} for i in range(6)]
    published: list[int] = []

    def publish() -> Path:
        published.append(1)
        (tmp_path / "run.json").write_text("{}")
        return tmp_path

    j = Journal(publish)
    j.chunk(rows[:2])  # the first chunk publishes the run directory
    assert published == [1] and not (tmp_path / JOURNAL).exists()
    j.chunk(rows[2:4])
    j.chunk(rows[4:])
    assert sorted(p.name for p in (tmp_path / JOURNAL).iterdir()) == [
        "chunk-000000002.json",
        "chunk-000000004.json",
    ]
    (tmp_path / JOURNAL / ".chunk-000000006.json.1.tmp").write_text("[{")  # cut short
    assert journal_rows(tmp_path, rows[:2]) == rows
    assert not (tmp_path / JOURNAL / ".chunk-000000006.json.1.tmp").exists()
    (tmp_path / JOURNAL / "chunk-000000004.json").write_text(json.dumps([{"run": 0, "x": 9.0}]))
    with pytest.raises(RunDirError, match="not a chunk tiltcli wrote"):
        journal_rows(tmp_path, rows[:2])
    j.clear()
    assert not (tmp_path / JOURNAL).exists()


def test_resume_refuses_a_row_moved_to_another_run(tmp_path: Path, monkeypatch):
    """Found by probe 52: a row renumbered to a run not flown yet was taken as that run's
    (and the run never flown). Each resumed row must carry its run's seeds."""
    out = tmp_path / "run"
    with monkeypatch.context() as m:
        stop_after(m, 2)
        args = ("gust", "--turbulence", "light", "--runs", "60", "--chunk-size", "10", "-q")
        assert invoke(*args, "--no-plot", "--out", str(out)).exit_code == 130
    text = (out / "runs.csv").read_text()
    assert text.count("\n") == 21
    lines = text.split("\n")
    lines[5] = "55" + lines[5][lines[5].index(",") :]  # run 4's row, now claiming run 55
    (out / "runs.csv").write_text("\n".join(lines))
    refused(invoke("gust", "--resume", str(out), "-q"), "run 55", "edited?")


def test_stale_partial_folders_of_dead_processes_only_are_removed(tmp_path: Path):
    from tiltcli.app.campaign import remove_stale_partials

    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True
    )
    pid = int(dead.stdout)
    stale = tmp_path / f".run.{pid}-0123abcd.partial"
    live = tmp_path / f".run.{os.getpid()}-0123abcd.partial"
    other = tmp_path / f".other.{pid}-0123abcd.partial"
    for p in (stale, live, other):
        p.mkdir()
    assert remove_stale_partials(tmp_path / "run") == [stale]
    assert live.exists() and other.exists() and not stale.exists()


# -- interrupts ---------------------------------------------------------------------------
def _latency(args: list[str], sig: int, after_s: float, cwd: Path) -> tuple[int, float, str]:
    proc = spawn.start(args, cwd, env=None)
    time.sleep(after_s)
    assert proc.poll() is None, proc.communicate()
    t0 = time.monotonic()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=300)
    return proc.returncode, time.monotonic() - t0, err


@pytest.mark.slow
@pytest.mark.parametrize(
    ("args", "sig", "code"),
    [
        (["sweep", "tilt-rate", "--runs", "1500"], signal.SIGTERM, 143),
        (["sweep", "tilt-rate", "--runs", "1500"], signal.SIGINT, 130),
        (["fault", "--map", "--every", "0.05"], signal.SIGTERM, 143),
        (
            ["gust", "--turbulence", "light", "--runs", "3000", "--chunk-size", "1000"],
            signal.SIGINT,
            130,
        ),
        # one long flight (was one engine call, then one tolist of 2M rows: 2.6-19 s)
        (["simulate", "transition", "--set", "scenario.duration_s=20000"], signal.SIGINT, 130),
        (["simulate", "transition", "--set", "scenario.duration_s=20000"], signal.SIGTERM, 143),
    ],
)
def test_long_commands_stop_soon_after_a_signal(tmp_path: Path, args, sig, code):
    """Was 15-60 s (one engine call for the whole sweep or map, 100 runs per chunk). The
    bound asserted is loose (a loaded machine); benchmarks/interrupt_latency.py measures."""
    out = tmp_path / "out"
    got, latency_s, err = _latency([*args, "--out", str(out), "-q"], sig, 10.0, tmp_path)
    assert got == code, err
    assert "Traceback" not in err
    assert latency_s < 5.0, latency_s
    assert not list(tmp_path.glob(".*.partial"))
    if args[0] != "gust":
        assert not out.exists()  # nothing half-written


def test_estimator_campaign_with_noiseless_sensors_is_refused(tmp_path: Path):
    """Round two: `gust --estimator ekf --runs 3` with every sensor noise 0 flew three
    identical runs and reported them as statistics."""
    from tiltcli.config.schema import SENSOR_UNITS

    sets = [f"estimation.sensors.{c}.noise_std_{u}=0" for c, u in SENSOR_UNITS.items()]
    args = [x for s in sets for x in ("--set", s)]
    out = tmp_path / "g"
    res = invoke("gust", "--estimator", "ekf", "--runs", "3", *args, "--out", str(out))
    refused(res, "--estimator ekf", "noise_std 0", "3 runs alike")
    assert not out.exists()


SWALLOWED = """
import os, signal, sys, time
import tiltcli.cli.main as M

def app(**_):  # a command whose interrupt a library swallows, as matplotlib's
    try:       # ``except Exception`` around a C extension's import can
        os.kill(os.getpid(), signal.{sig})
        time.sleep(0.5)
    except BaseException:
        pass
    return 0

M.app = app
sys.argv = ["tiltcli", "corridor"]
M.main()
"""


@pytest.mark.parametrize(("sig", "code"), [("SIGTERM", 143), ("SIGINT", 130)])
def test_an_interrupt_a_library_swallowed_is_still_the_exit_code(sig: str, code: int):
    """Probe 74 of round 3: SIGTERM during matplotlib's Axes3D import was lost (exit 0)."""
    res = subprocess.run(
        [sys.executable, "-c", SWALLOWED.format(sig=sig)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == code, res.stderr
    assert f"interrupted ({sig}) where a library swallowed" in res.stderr
