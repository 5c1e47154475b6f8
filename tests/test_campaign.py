"""Gust campaigns: a zero gust is the undisturbed run, seeds and summaries do not depend on
workers or chunks, a Dask LocalCluster gives the local summary, re-flown runs match their
campaign row, the max-gust search brackets a real limit, and bad arguments exit 2."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from tiltcli.cli.main import app
from tiltcli.config import load
from tiltcli.sim import campaign as C
from tiltcli.sim import scenarios as S

runner = CliRunner()
ENV = {"COLUMNS": "200"}


def _spec(**kw):
    config, scenario = load(scenario="transition", overrides=["scenario.duration_s=30.0"])
    dist = kw.pop("disturbance", C.Disturbance(kind="dryden", severity="moderate"))
    return C.make_spec(config, scenario, dist, **kw), config, scenario


def test_zero_gust_reproduces_undisturbed_run_exactly():
    spec, config, scenario = _spec(disturbance=C.Disturbance(kind="discrete", amplitude_m_s=0.0))
    result, _, _ = C.fly_indices(spec, [0])
    plain = S.run(config, S.build_batch(config, scenario))
    a, b = result.table(0), plain.table(0)
    for col in ("altitude_m", "pitch_deg", "tilt_deg", "f1_n", "f2_n", "u_m_s"):
        assert np.array_equal(a[col], b[col]), col


def test_gust_moves_the_aircraft():
    spec, _, _ = _spec(disturbance=C.Disturbance(kind="discrete", amplitude_m_s=5.0, onset_s=8.0))
    row = C.fly_chunk(spec, [0])[0]
    assert row["max_altitude_deviation_m"] > 0.5
    assert abs(row["max_gust_m_s"] - 5.0) < 0.01


def test_reproducible_across_workers_and_chunks():
    spec, _, _ = _spec(seed=11, n_runs=12)
    a = C.run_local(spec, chunk_size=12, workers=2)
    b = C.run_local(spec, chunk_size=5, workers=1)
    assert a == b
    assert len({r["seed"] for r in a}) == 12
    assert [r["run"] for r in a] == list(range(12))


def test_rerun_alone_matches_campaign_row():
    spec, _, _ = _spec(seed=3, n_runs=6)
    rows = C.run_local(spec, chunk_size=6, workers=2)
    alone = C.fly_chunk(spec, [4])[0]
    assert alone == rows[4]


def test_dask_local_cluster_matches_local_summary():
    distributed = pytest.importorskip("distributed")
    spec, _, _ = _spec(seed=5, n_runs=8)
    local = C.summarise(C.run_local(spec, chunk_size=3, workers=2), spec)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        remote = C.summarise(
            C.run_dask(spec, chunk_size=3, address=cluster.scheduler_address), spec
        )
    assert json.dumps(local, sort_keys=True) == json.dumps(remote, sort_keys=True)


_CLUSTER_SCRIPT = """
import numba  # imported by __main__: a spawned worker imports it before its env applies
from distributed import Client

from tiltcli.config import load
from tiltcli.sim import campaign as C


def threads_after_a_chunk(spec):
    C.fly_chunk(spec, [0])
    return numba.get_num_threads()


if __name__ == "__main__":
    config, scenario = load(scenario="transition", overrides=["scenario.duration_s=5.0"])
    dist = C.Disturbance(kind="dryden", severity="moderate")
    spec = C.make_spec(config, scenario, dist, seed=1, n_runs=1)
    with C.local_cluster(1, dashboard_address=None) as cluster, Client(cluster) as client:
        print("threads", client.submit(threads_after_a_chunk, spec, pure=False).result())
"""


def test_local_cluster_workers_fly_one_numba_thread_each(tmp_path: Path):
    """A Dask worker gets NUMBA_NUM_THREADS=1 only after its process imported numba (a
    script that imports it, as most do: the spawned worker re-imports the script); a
    chunk must still fly on one thread, or two workers fight over both cores (measured
    before the fix: 2 workers 1.04x one)."""
    pytest.importorskip("distributed")
    script = tmp_path / "campaign_on_a_cluster.py"
    script.write_text(_CLUSTER_SCRIPT)
    out = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=300, check=True
    )
    assert "threads 1" in out.stdout.splitlines()


def test_dask_estimator_campaign_matches_local_rows():
    distributed = pytest.importorskip("distributed")
    config, scenario = load(scenario="transition", overrides=["scenario.duration_s=15.0"])
    light = C.Disturbance(kind="dryden", severity="light")
    spec = C.make_spec(config, scenario, light, seed=6, n_runs=2, estimator="ekf")
    local = C.run_local(spec, chunk_size=2, workers=1)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        remote = C.run_dask(spec, chunk_size=1, address=cluster.scheduler_address)
    assert remote == local and "rmse_altitude_m" in remote[0]


def test_unreachable_scheduler_is_a_clear_error():
    spec, _, _ = _spec(n_runs=2)
    with pytest.raises(C.CampaignError, match="cannot reach the Dask scheduler"):
        C.run_dask(spec, 1, "tcp://127.0.0.1:1", connect_timeout_s=2.0)


def test_summary_probabilities_and_worst_runs():
    spec, _, _ = _spec(seed=2, n_runs=10)
    rows = C.run_local(spec, 10, 2)
    s = C.summarise(rows, spec)
    k = sum(r["exceeds_altitude_limit"] for r in rows)
    assert s["p_exceed_altitude_10m"] == k / 10
    lo, hi = s["p_exceed_altitude_10m_ci95"]
    assert lo <= s["p_exceed_altitude_10m"] <= hi
    worst = s["worst_runs"][0]
    assert worst["max_altitude_deviation_m"] == max(r["max_altitude_deviation_m"] for r in rows)
    assert worst["seed"] == rows[worst["run"]]["seed"]


def test_summary_failure_share_is_the_verdict_and_names_only_its_disturbance():
    """p_fails counts exactly the runs the campaign verdict fails (outside limits or a
    thrust group held at its limit); a Dryden campaign's disturbance shows no 1-cosine
    defaults (amplitude 5 m/s, gradient 30 m) that did not shape it."""
    from tiltcli.sim import claims as CL

    spec, _, _ = _spec(seed=3, n_runs=12)
    rows = C.run_local(spec, 12, 2)
    rows[0] = {**rows[0], "f1_saturated_s": 0.3}  # one run held at its limit, say
    s = C.summarise(rows, spec)
    failing = [r for r in rows if not CL.run_holds(r)]
    assert s["p_fails"] == len(failing) / 12 >= 1 / 12
    assert s["p_thrust_held"] == sum(CL.clipped(r) for r in rows) / 12
    assert CL.campaign_verdict(rows)[0] == 1
    assert s["disturbance"] == {"kind": "dryden", "severity": "moderate"}
    gust, _, _ = _spec(disturbance=C.Disturbance(kind="discrete", amplitude_m_s=4.0))
    assert C.summarise(C.run_local(gust, 1, 1), gust)["disturbance"] == {
        "kind": "discrete",
        "direction": "vertical",
        "amplitude_m_s": 4.0,
        "gradient_m": 30.0,
        "onset_s": 8.0,
    }


def test_grid_campaign_enumerates_cases():
    spec, _, _ = _spec(
        disturbance=C.Disturbance(kind="discrete"),
        amplitudes_m_s=(2.0, 4.0),
        gradients_m=(9.0, 30.0),
        onsets_s=(5.0,),
    )
    rows = C.run_local(spec, 10, 2)
    assert [(r["amplitude_m_s"], r["gradient_m"]) for r in rows] == [
        (2.0, 9.0),
        (2.0, 30.0),
        (4.0, 9.0),
        (4.0, 30.0),
    ]


def test_max_gust_brackets_the_limit():
    config, scenario = load(scenario="transition", overrides=["scenario.duration_s=30.0"])
    res = C.max_gust(
        config, scenario, C.Disturbance(kind="discrete", gradient_m=30.0), [6.0, 10.0], tol_m_s=0.5
    )
    a = res["max_amplitude_m_s"]
    assert a is not None and 0 < a < res["first_failing_amplitude_m_s"] <= a + 0.5
    spec_ok = C.make_spec(
        config,
        scenario,
        C.Disturbance(kind="discrete"),
        amplitudes_m_s=(a,),
        onsets_s=(6.0, 10.0),
        signs=(1.0, -1.0),
    )
    assert all(C.survives(r) for r in C.fly_chunk(spec_ok, list(range(4))))
    spec_bad = C.make_spec(
        config,
        scenario,
        C.Disturbance(kind="discrete"),
        amplitudes_m_s=(res["first_failing_amplitude_m_s"],),
        onsets_s=(6.0, 10.0),
        signs=(1.0, -1.0),
    )
    assert not all(C.survives(r) for r in C.fly_chunk(spec_bad, list(range(4))))


def invoke(*args: str):
    return runner.invoke(app, ["gust", *args], prog_name="tiltcli", env=ENV)


def _quiet_20s(out: Path, *args: str):
    """``tiltcli gust ARGS --quiet --out OUT`` over a 20 s conversion."""
    return invoke(*args, "--quiet", "--out", str(out), "--set", "scenario.duration_s=20")


def test_cli_campaign_writes_runs_and_summary(tmp_path: Path):
    out = tmp_path / "camp"
    res = _quiet_20s(out, "--turbulence", "light", "--runs", "4", "--seed", "9")
    lines = (out / "runs.csv").read_text().splitlines()
    assert len(lines) == 5 and lines[0].startswith("run,seed")
    summary = json.loads((out / "summary.json").read_text())
    # the verdict is the summary's: exit 1 when a run fails (held at a limit, zero thrust
    # and power included since issue 27), else 0
    assert res.exit_code == (1 if summary["p_fails"] else 0), res.stderr
    assert (
        summary["runs"] == 4 and "p_exceed_altitude_10m" in summary and "p_left_corridor" in summary
    )
    assert "--run-index" in summary["worst_runs"][0]["refly"]


def test_cli_single_gust_has_gust_columns(tmp_path: Path):
    out = tmp_path / "one"
    res = _quiet_20s(out, "--amplitude", "4", "--onset", "6")
    assert res.exit_code == 0, res.stderr
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert "gust_w_m_s" in header and "gust_u_m_s" in header


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--runs", "0"], "--runs"),
        (["--chunk-size", "0"], "--chunk-size"),
        (["--gradient", "500"], "--gradient"),
        (["--amplitudes", "1,x"], "--amplitudes"),
        (["--turbulence", "moderate", "--amplitudes", "1,2"], "grid"),
        (["--max-gust", "--runs", "5"], "--max-gust"),
        (["--seed", "-1"], "--seed"),
        (["--workers", "0"], "--workers"),
        (["--amplitudes", "1,2", "--run-index", "7"], "--run-index"),
        (["--run-index", "-1"], "--run-index"),
        (["--onset", "500"], "--onset"),
        (["--estimator", "ukf", "--max-gust"], "--estimator"),
        (["--estimator", "ukf", "--runs", "3", "--rerun", "save"], "--run-index"),
    ],
)
def test_bad_campaign_arguments_exit_2(tmp_path: Path, args: list[str], needle: str):
    out = tmp_path / "never"
    res = invoke(*args, "--out", str(out))
    assert res.exit_code == 2, (res.stdout, res.stderr)
    assert needle in res.stderr
    assert not out.exists()


def _rows(path: Path, entity: str) -> int:
    from rerun.chunk import RrdReader

    return sum(
        c.num_rows for c in RrdReader(path).stream() if c.entity_path == entity and not c.is_static
    )


def test_campaign_rerun_save_writes_one_recording_of_its_runs(tmp_path: Path):
    out = tmp_path / "camp"
    res = invoke(
        "--turbulence",
        "light",
        "--runs",
        "3",
        "--quiet",
        "--rerun",
        "save",
        "--out",
        str(out),
        "--set",
        "scenario.duration_s=10",
    )
    assert res.exit_code == 0, res.stderr
    assert not (out / "rerun").exists()  # one recording, the runs under /runs/<label>/
    # 3 runs: the median run and the two others, the worst; 10 s at 100 Hz, a row a sample
    assert sum(_rows(out / "run.rrd", f"/runs/run_{i}/state/altitude_m") for i in range(3)) == 3003


def test_sweep_rerun_save_writes_one_recording_of_its_rates(tmp_path: Path):
    out = tmp_path / "sw"
    res = runner.invoke(
        app,
        [
            "sweep",
            "tilt-rate",
            "--runs",
            "2",
            "--rerun",
            "save",
            "--quiet",
            "--out",
            str(out),
            "--set",
            "scenario.duration_s=10",
        ],
        prog_name="tiltcli",
        env=ENV,
    )
    # 10 s is too short to convert: done, the sweep's verdict is "no rate within limits"
    assert res.exit_code == 1, res.stderr
    assert not (out / "rerun").exists() and (out / "run.rrd").is_file()


def test_report_of_campaign_sweep_and_corridor_inlines_their_figures(tmp_path: Path):
    cases = [
        (
            [
                "gust",
                "--turbulence",
                "light",
                "--runs",
                "3",
                "--quiet",
                "--set",
                "scenario.duration_s=10",
            ],
            "campaign",
        ),
        (
            ["sweep", "tilt-rate", "--runs", "2", "--quiet", "--set", "scenario.duration_s=10"],
            "sweep",
        ),
        (["corridor"], "corridor"),
    ]
    for args, key in cases:
        out = tmp_path / key
        res = runner.invoke(
            app, [*args, "--report", "--out", str(out)], prog_name="tiltcli", env=ENV
        )
        # the 10 s sweep converts at no rate: done, its verdict fails (exit 1)
        assert res.exit_code == (1 if key == "sweep" else 0), res.stderr
        html = (out / "report.html").read_text()
        assert f'id="{key}-figure"' in html or f"{key}-figure" in html
        assert "data:image/png;base64," in html
        assert not re.search(r'(src|href)\s*=\s*["\']https?://', html)  # nothing fetched


def test_estimator_campaign_on_processes_matches_one_process_and_refly():
    spec, _, _ = _spec(seed=4, n_runs=3, estimator="ukf")
    here = C.run_local(spec, chunk_size=3, workers=1)
    pool = C.run_local(spec, chunk_size=1, workers=2)  # spawned worker processes
    assert here == pool
    assert len({r["sensor_seed"] for r in here}) == 3 and len({r["seed"] for r in here}) == 3
    assert C.estimated_row(spec, 1) == here[1]
    # the filter beats the raw altimeter in every run
    assert all(r["rmse_altitude_m"] < r["meas_rmse_altitude_m"] for r in here)
    summary = C.summarise(here, spec)
    assert "rmse_altitude_m" in summary["metrics"] and summary["runs"] == 3


def test_cli_estimator_campaign(tmp_path: Path):
    out = tmp_path / "ekf"
    res = runner.invoke(
        app,
        [
            *("gust", "--turbulence", "light", "--runs", "2", "--estimator", "ekf", "--quiet"),
            *("--workers", "1", "--set", "scenario.duration_s=20", "--out", str(out)),
        ],
        env=ENV,
    )
    summary = json.loads((out / "summary.json").read_text())
    assert res.exit_code == (1 if summary["p_fails"] else 0), res.stderr
    header = (out / "runs.csv").read_text().splitlines()[0].split(",")
    assert "rmse_pitch_deg" in header and "sensor_seed" in header


def test_printed_refly_command_reproduces_the_campaign_row(tmp_path: Path):
    """summary.json names each worst run with a command; that command, run as printed
    (no --runs), must re-fly exactly that run."""
    import shlex
    import subprocess
    import sys

    out = tmp_path / "camp"
    cmd = [sys.executable, "-m", "tiltcli", "gust", "--turbulence", "moderate", "--runs", "6"]
    cmd += ["--seed", "9", "--quiet", "--set", "scenario.duration_s=30", "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True, cwd=tmp_path, text=True)
    summary = json.loads((out / "summary.json").read_text())
    # the campaign's verdict: 1 when a run fails its limits (most moderate runs hold a
    # group at zero thrust since the power issue), else 0
    assert done.returncode == (1 if summary["p_fails"] > 0 else 0), done.stderr
    worst = summary["worst_runs"][0]
    args = shlex.split(worst["refly"])
    assert args[:2] == ["tiltcli", "gust"] and "--runs" not in args
    again = tmp_path / "again"
    res = invoke(*args[2:], "--out", str(again))
    metrics = json.loads((again / "metrics.json").read_text())
    from tiltcli.sim import claims as CL

    assert res.exit_code == (0 if CL.run_holds(metrics) else 1), res.stderr
    assert metrics["max_altitude_deviation_m"] == worst["max_altitude_deviation_m"]
    assert metrics["max_pitch_deviation_deg"] == worst["max_pitch_deviation_deg"]


@pytest.mark.parametrize("cores", [1, 2])
def test_noise_drawn_on_threads_is_each_runs_own_stream(cores: int, monkeypatch) -> None:
    """draw_noise (two threads on two cores) fills row r with exactly the stream of run
    indices[r], drawn alone: the numbers do not depend on the split or the thread."""
    from tiltcli.physics import gusts as G

    monkeypatch.setattr(C.os, "cpu_count", lambda: cores)
    indices = np.array([7, 0, 12, 3, 5])
    noise = np.full((5, 40, 3), np.nan)
    C.draw_noise(11, indices, noise)
    for r, i in enumerate(indices):
        alone = np.empty((40, 3))
        G.gust_noise(G.run_seeds(11, 1, start_index=int(i))[0], alone)
        assert np.array_equal(noise[r], alone), i
    assert len({noise[r, 0, 0] for r in range(5)}) == 5  # five different streams


def test_the_chunk_size_default_is_one_number_everywhere() -> None:
    """The CLI's --chunk-size, the API's and the request's defaults agree (100: the
    fastest of 50/100/250/1000 for 1000 Dryden runs on 2 cores, by benchmark)."""
    import inspect
    import typing

    from tiltcli import api
    from tiltcli.cli import gust
    from tiltcli.sim.requests import GustRequest

    cli = inspect.signature(gust.gust).parameters["chunk_size"].default
    assert cli == inspect.signature(api.campaign).parameters["chunk_size"].default == 100
    assert cli == GustRequest.__dataclass_fields__["chunk_size"].default
    option = typing.get_args(gust.ChunkSizeOpt)[1]  # Annotated[int, typer.Option(...)]
    assert f"default {cli};" in str(option.help)
