"""Issue 31, round two of the hostile probes: each probe with its expected, honest answer
(one line on stderr, exit 2, nothing of the user's touched)."""

from __future__ import annotations

import socket
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tiltcli.cli.main import app

runner = CliRunner()


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="tiltcli", env={"COLUMNS": "200"})


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_an_unreachable_scheduler_is_bad_input_within_seconds(tmp_path: Path) -> None:
    """Was exit 1 (the code for "a claim fails") after Dask's own 10 s timeout."""
    start = time.monotonic()
    out = tmp_path / "camp"
    res = invoke(
        "gust", "--turbulence", "light", "--runs", "20", "--out", str(out),
        "--scheduler", f"tcp://127.0.0.1:{_free_port()}",
    )  # fmt: skip
    assert res.exit_code == 2
    assert res.stderr.strip().startswith("error: --scheduler tcp://127.0.0.1:")
    assert "no Dask scheduler answers there" in res.stderr
    assert time.monotonic() - start < 10.0
    assert not out.exists()
    res = invoke("gust", "--turbulence", "light", "--runs", "20", "--scheduler", "http://x")
    assert res.exit_code == 2 and "expected tcp://HOST:PORT" in res.stderr


def test_report_html_leaves_a_users_file_alone(tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert invoke("simulate", "helicopter", "--out", str(run), "-q").exit_code in (0, 1)
    for name in ("notes.html", "data.csv", "paper.tex"):
        mine = tmp_path / name
        mine.write_text("mine\n", encoding="utf-8")
        res = invoke("report", str(run), "--html", str(mine))
        assert res.exit_code == 2, res.stdout
        assert "not a report tiltcli wrote" in res.stderr
        assert mine.read_text(encoding="utf-8") == "mine\n"
    mine = run / "myown.html"
    mine.write_text("mine\n", encoding="utf-8")
    assert invoke("report", str(run), "--html", str(mine)).exit_code == 2
    assert mine.read_text(encoding="utf-8") == "mine\n"
    assert invoke("report", str(run)).exit_code == 0  # its own report.html: written
    assert invoke("report", str(run)).exit_code == 0  # and rebuilt


@pytest.mark.slow
def test_sigterm_leaves_no_partial_folder(tmp_path: Path) -> None:
    """SIGTERM while a run directory is written: exit 143 and nothing half-written (the
    partial folder was left behind; SIGINT already cleaned up)."""
    import os
    import signal
    import subprocess
    import sys

    out = tmp_path / "x" / "long"
    out.parent.mkdir()
    cmd = [sys.executable, "-m", "tiltcli", "simulate", "transition", "--out", str(out)]
    cmd += ["--set", "scenario.duration_s=20000"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while not any(p.name.endswith(".partial") for p in out.parent.iterdir()):
        assert proc.poll() is None and time.monotonic() < deadline, "no partial folder seen"
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "interrupted (SIGTERM)" in err
    assert list(out.parent.iterdir()) == []


@pytest.mark.parametrize(
    ("command", "table"),
    [
        (["gust", "--turbulence", "light"], "[gust]\nseed = 3.7\n"),
        (["gust", "--turbulence", "light"], "[gust]\nruns = 2.9\n"),
        (["simulate", "transition"], '[simulate]\nestimator = "ukf"\nsensor_seed = 4.5\n'),
        (["sweep", "tilt-rate"], '[sweep]\nruns = "3"\n'),
    ],
)
def test_settings_of_the_wrong_type_are_refused_not_truncated(tmp_path, command, table):
    """A run directory's settings table with 3.7 runs was flown as 3 (int() truncated)."""
    cfg = tmp_path / "config.toml"
    cfg.write_text('extends = "kirst-wang-12t"\n\n' + table, encoding="utf-8")
    res = invoke(*command, "--config", str(cfg), "--out", str(tmp_path / "out"))
    assert res.exit_code == 2, res.stdout
    assert "wrong type" in res.stderr and res.stderr.count("\n") == 1
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["gust", "--amplitudes", "2,2,2"], "--amplitudes: 2 is given more than once"),
        (["gust", "--gradients", "30,30"], "--gradients: 30 is given more than once"),
        (["gust", "--w20", "1e-300", "--runs", "5"], "--w20 must be at least 0.5 m/s"),
        (["sweep", "tilt-rate", "--min", "5", "--max", "5", "--runs", "4"], "same rate"),
        (["sweep", "tilt-rate", "--min", "5", "--max", "8", "--runs", "1"], "--max 8 unused"),
    ],
)
def test_degenerate_studies_are_refused(tmp_path: Path, args: list[str], says: str) -> None:
    """A campaign of identical runs reported p_fails_ci95 [0, 0.56] as if it were evidence;
    a sweep flew one rate four times, or ignored --max."""
    res = invoke(*args, "--out", str(tmp_path / "out"))
    assert res.exit_code == 2, res.stdout
    assert says in res.stderr and res.stderr.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_the_api_refuses_what_the_cli_refuses() -> None:
    import tiltcli

    with pytest.raises(ValueError, match="3 is given more than once"):
        tiltcli.campaign(amplitudes_m_s=[3, 3, 3])
    with pytest.raises(ValueError, match="--chunk-size must be within"):
        tiltcli.campaign(chunk_size=0)
    with pytest.raises(ValueError, match="--workers must be within"):
        tiltcli.campaign(workers=0)
    with pytest.raises(TypeError, match="--runs must be a whole number"):
        tiltcli.sweep(count=2.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="same rate"):
        tiltcli.sweep(rate_min_deg_s=5.0, rate_max_deg_s=5.0, count=4)
