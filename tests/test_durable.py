"""A campaign survives kill -9 (issue 31): each finished chunk is durable as it lands (the
first publishes the run directory, each later one is a file of its ``.chunks`` journal,
written to a private name, fsync'd, renamed and the folder fsync'd), so ``tiltcli gust
--resume DIR`` after a SIGKILL at any moment finishes with ``runs.csv``, ``summary.json``,
``metrics.json`` and ``config.toml`` byte-identical to the campaign flown in one go.

The kills are real: SIGKILL sent to a real ``python -m tiltcli gust`` process (no
handler can run), at random moments. A kill before the first chunk landed leaves no run
directory: the user then starts the campaign again, and so does the test.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

CAMPAIGN = (
    "gust",
    "--turbulence",
    "light",
    "--seed",
    "11",
    "--set",
    "scenario.duration_s=20",
    "--no-plot",
    "--quiet",
)
"""A seeded light-Dryden campaign of short conversions (20 s each)."""
BYTE_FILES = ("runs.csv", "summary.json", "metrics.json", "config.toml")


def tiltcli(*args: str, timeout: float = 900) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "tiltcli", *args], capture_output=True, text=True, timeout=timeout
    )


def whole_campaign(folder: Path, runs: int) -> tuple[Path, float]:
    """The campaign flown uninterrupted, and how long it took [s]."""
    out = folder / "whole"
    t0 = time.monotonic()
    res = tiltcli(*CAMPAIGN, "--runs", str(runs), "--chunk-size", "50", "--out", str(out))
    assert res.returncode in (0, 1), res.stderr
    return out, time.monotonic() - t0


def kill_at(out: Path, runs: int, delay_s: float, chunk_size: int = 50) -> str:
    """Start the campaign into ``out`` (or resume it, when ``out`` exists) and SIGKILL it
    ``delay_s`` after the start; what was left: "finished" (a complete campaign, also
    when the kill came as it exited), "nothing" or "partial"."""
    if out.exists():
        args = ["gust", "--resume", str(out), "--quiet", "--no-plot"]
    else:
        args = [*CAMPAIGN, "--runs", str(runs), "--chunk-size", str(chunk_size), "--out", str(out)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "tiltcli", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        proc.wait(timeout=delay_s)
        return "finished"
    except subprocess.TimeoutExpired:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    if not out.exists():
        return "nothing"
    # killed after publishing the last chunk (while exiting): the campaign is complete
    return "finished" if _complete(out) else "partial"


def _complete(out: Path) -> bool:
    summary = out / "summary.json"
    return summary.is_file() and json.loads(summary.read_text())["complete"] is True


def journal_runs(out: Path) -> int:
    """Runs held by an interrupted run directory: runs.csv and its journal."""
    from tiltcli.app.campaign import read_partial

    return len(read_partial(out).rows)


def finish(out: Path, runs: int) -> None:
    """Resume (or, when nothing was left, start again) until the campaign is complete."""
    if out.exists() and _complete(out):
        return  # nothing to resume (``--resume`` refuses a complete campaign, exit 2)
    if out.exists():
        res = tiltcli("gust", "--resume", str(out), "--quiet", "--no-plot")
    else:
        res = tiltcli(*CAMPAIGN, "--runs", str(runs), "--chunk-size", "50", "--out", str(out))
    assert res.returncode in (0, 1), res.stderr
    assert "Traceback" not in res.stderr
    assert json.loads((out / "summary.json").read_text())["complete"] is True


def same_bytes(out: Path, whole: Path) -> None:
    for name in BYTE_FILES:
        assert (out / name).read_bytes() == (whole / name).read_bytes(), name
    assert not (out / ".chunks").exists()  # the journal goes once runs.csv holds it all
    left = [p.name for p in out.parent.iterdir() if p.name.endswith(".partial")]
    assert left == [], left  # a killed process's partial folders are cleared on resume


def test_one_sigkill_mid_campaign_then_resume_is_byte_identical(tmp_path: Path):
    """The fast one: 300 runs in chunks of 25, killed once the journal holds a chunk
    beyond the published one (so both the published rows and a journal file are read
    back), then resumed."""
    whole, _ = whole_campaign(tmp_path, 300)
    out = tmp_path / "killed"
    args = [*CAMPAIGN, "--runs", "300", "--chunk-size", "25", "--out", str(out)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "tiltcli", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / ".chunks").is_dir() and any(
            not p.name.startswith(".") for p in (out / ".chunks").iterdir()
        ):
            break
        time.sleep(0.01)
    assert proc.poll() is None, "the campaign ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False
    held = journal_runs(out)
    assert 50 <= held < 300 and held % 25 == 0, held  # whole chunks only
    assert held > summary["runs"]  # the journal adds to runs.csv
    finish(out, 300)
    same_bytes(out, whole)
    meta = json.loads((out / "run.json").read_text())
    assert [r["runs_before"] for r in meta["resumed"]] == [held]


@pytest.mark.slow
def test_2000_runs_killed_at_random_ten_times_resume_identical(tmp_path: Path):
    """A 2000-run campaign, SIGKILLed at a random moment in each of 10 repetitions (the
    fourth and the eighth are killed a second time, during their resume), each finished
    with --resume: every one byte-identical to the uninterrupted campaign."""
    whole, took_s = whole_campaign(tmp_path, 2000)
    rng = random.Random(31)
    left = []
    for rep in range(10):
        out = tmp_path / f"rep{rep}"
        what = kill_at(out, 2000, rng.uniform(0.05, 0.9) * took_s)
        if what == "partial" and rep in (3, 7):
            what = kill_at(out, 2000, rng.uniform(0.1, 0.5) * took_s)
        held = journal_runs(out) if what == "partial" else None
        left.append((what, held))
        finish(out, 2000)
        same_bytes(out, whole)
    # the kills landed mid-campaign (not all before the first chunk, nor after the end)
    assert sum(what == "partial" for what, _ in left) >= 6, left
