"""Interrupted campaigns are not thrown away (issue 12.6): Ctrl-C, SIGTERM or an error in
the middle of a campaign publishes the runs flown so far as a complete run directory whose
summary.json says ``"complete": false``; ``tiltcli gust --resume DIR`` flies only the
missing runs, and the result is the same bytes as the campaign flown in one go.

The interruptions are made deterministic by wrapping :func:`tiltcli.sim.campaign.fly_chunk`
(raise after K chunks); one test sends real signals to a real process.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from _spawn import stop_after
from typer.testing import CliRunner

from tiltcli.cli.main import app

runner = CliRunner()
DRYDEN = ("gust", "--turbulence", "moderate", "--seed", "7", "--quiet")
"""A seeded moderate-Dryden campaign, as a user types it."""
BYTE_FILES = ("runs.csv", "summary.json", "metrics.json", "config.toml")


def invoke(*args: str):
    return runner.invoke(app, list(args), catch_exceptions=False)


def _summary(path: Path) -> dict:
    return json.loads((path / "summary.json").read_text())


def _no_partials(folder: Path) -> None:
    assert not [p for p in folder.iterdir() if p.name.endswith(".partial")]


@pytest.fixture(scope="module")
def whole(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The 2000-run campaign flown uninterrupted."""
    out = tmp_path_factory.mktemp("whole") / "run"
    res = invoke(*DRYDEN, "--runs", "2000", "--no-plot", "--out", str(out))
    assert res.exit_code in (0, 1), res.output
    assert _summary(out)["complete"] is True
    return out


def test_interrupted_twice_then_resumed_is_byte_identical(
    whole: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    out = tmp_path / "run"
    with monkeypatch.context() as m:
        stop_after(m, 7, KeyboardInterrupt())
        res = invoke(
            *DRYDEN, "--runs", "2000", "--chunk-size", "50", "--no-plot", "--out", str(out)
        )
    assert res.exit_code == 130
    assert "350 of 2000 runs written" in res.output and "--resume" in res.output
    s = _summary(out)
    assert (s["complete"], s["runs"], s["runs_total"]) == (False, 350, 2000)
    assert len((out / "runs.csv").read_text().splitlines()) == 351
    assert not (out / "campaign.png").exists()  # no figure of a partial result
    _no_partials(tmp_path)
    # resumed with another chunk size, interrupted again: whole chunks are kept
    with monkeypatch.context() as m:
        stop_after(m, 13, KeyboardInterrupt())
        res = invoke("gust", "--resume", str(out), "--chunk-size", "37", "-q", "--no-plot")
    assert res.exit_code == 130
    assert _summary(out)["runs"] == 350 + 13 * 37
    res = invoke("gust", "--resume", str(out), "-q", "--no-plot")
    assert res.exit_code in (0, 1), res.output
    for name in BYTE_FILES:
        assert (out / name).read_bytes() == (whole / name).read_bytes(), name
    meta = json.loads((out / "run.json").read_text())
    assert [r["runs_before"] for r in meta["resumed"]] == [350, 831]


def test_error_mid_campaign_keeps_the_flown_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    out = tmp_path / "run"
    with monkeypatch.context() as m:
        stop_after(m, 3, RuntimeError("a bug in chunk 4"))
        with pytest.raises(RuntimeError, match="a bug in chunk 4"):
            invoke(*DRYDEN, "--runs", "400", "--chunk-size", "50", "--no-plot", "--out", str(out))
    s = _summary(out)
    assert (s["complete"], s["runs"]) == (False, 150)
    res = invoke("gust", "--resume", str(out), "-q")
    assert res.exit_code in (0, 1), res.output
    assert _summary(out)["complete"] is True
    assert (out / "campaign.png").is_file()  # the finished campaign gets its figure
    ref = tmp_path / "ref"
    invoke(*DRYDEN, "--runs", "400", "--no-plot", "--out", str(ref))
    assert (out / "runs.csv").read_bytes() == (ref / "runs.csv").read_bytes()


def test_interrupt_before_any_run_writes_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    stop_after(monkeypatch, 0, KeyboardInterrupt())
    res = invoke(*DRYDEN, "--runs", "100", "--out", str(tmp_path / "run"))
    assert res.exit_code == 130
    assert "nothing written" in res.output
    assert list(tmp_path.iterdir()) == []


@pytest.fixture()
def partial(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    out = tmp_path / "run"
    with monkeypatch.context() as m:
        stop_after(m, 1, KeyboardInterrupt())
        assert invoke(*DRYDEN, "--runs", "120", "--out", str(out)).exit_code == 130
    return out


def _edit(name: str, old: str, new: str):
    def apply(path: Path) -> None:
        f = path / name
        f.write_text(f.read_text().replace(old, new, 1))

    return apply


@pytest.mark.parametrize(
    ("extra", "edit", "message"),
    [
        (("--runs", "5"), None, "drop --runs"),
        (("--seed", "1"), None, "drop --seed"),
        (("--out", "elsewhere"), None, "drop --out"),
        ((), _edit("config.toml", "mass_kg = ", "mass_kg = 1"), "does not hash"),
        ((), lambda p: (p / "config.toml").write_text("seed = 1\n"), "flown with (edited"),
        ((), _edit("runs.csv", ",0.0,", ",0.00,"), "not a runs.csv as tiltcli writes it"),
        ((), _edit("summary.json", '"complete": false', '"complete": true'), "is complete"),
        ((), lambda p: (p / "runs.csv").unlink(), "runs.csv"),
    ],
)
def test_resume_refusals(partial: Path, extra, edit, message: str):
    if edit is not None:
        edit(partial)
    before = {p.name: p.read_bytes() for p in partial.iterdir()}
    res = runner.invoke(app, ["gust", "--resume", str(partial), *extra])
    assert res.exit_code == 2, res.output
    assert message in res.output
    assert res.output.count("error:") == 1
    assert {p.name: p.read_bytes() for p in partial.iterdir()} == before


def test_resume_of_a_folder_that_is_not_a_campaign(tmp_path: Path):
    (tmp_path / "mine").mkdir()
    res = runner.invoke(app, ["gust", "--resume", str(tmp_path / "mine")])
    assert res.exit_code == 2 and "not a run directory" in res.output


SLOW_CAMPAIGN = textwrap.dedent(
    """
    import signal, sys, time
    from pathlib import Path
    # as at a terminal, whatever the test runner's parent ignores (a background job)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    from tiltcli.sim import campaign as C
    real, marker = C.fly_chunk, Path(sys.argv[1])
    calls = []
    def fly(spec, indices):
        calls.append(1)
        if len(calls) == 3:
            marker.write_text("3 chunks")
        time.sleep(0.2)  # slow enough for the signal to land mid-campaign
        return real(spec, indices)
    C.fly_chunk = fly
    sys.argv = ["tiltcli", *sys.argv[2:]]
    from tiltcli.cli.main import main
    main()
    """
)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_real_signal_writes_partial_result(tmp_path: Path, sig: signal.Signals, code: int):
    out, marker = tmp_path / "run", tmp_path / "marker"
    args = [*DRYDEN, "--runs", "2000", "--chunk-size", "20", "--out", str(out)]
    proc = subprocess.Popen(
        [sys.executable, "-c", SLOW_CAMPAIGN, str(marker), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ},
    )
    deadline = time.monotonic() + 300
    while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert marker.exists(), proc.communicate()
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == code, stderr
    assert "Traceback" not in stderr
    s = _summary(out)
    assert s["complete"] is False and s["runs"] % 20 == 0 and 40 <= s["runs"] < 2000
    assert stdout.strip() == str(out)  # --quiet: the path alone on stdout
    _no_partials(tmp_path)


@pytest.mark.parametrize("quiet", [False, True])
def test_progress_bar_on_stderr_only_and_never_quiet(tmp_path: Path, quiet: bool):
    """The campaign's progress (runs done of the total, elapsed, time left) is drawn on
    stderr when it is a terminal (FORCE_COLOR makes rich treat the pipe as one), never on
    stdout, and not at all with --quiet."""
    import re

    out = tmp_path / "run"
    args = [*DRYDEN[:-1], "--runs", "400", "--chunk-size", "20", "--no-plot", "--out", str(out)]
    env = {**os.environ, "FORCE_COLOR": "1", "COLUMNS": "120"}
    res = subprocess.run(
        [sys.executable, "-m", "tiltcli", *args, *(["-q"] if quiet else [])],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert res.returncode in (0, 1), res.stderr
    counts = re.findall(r"(\d+)/400", res.stderr)
    assert not re.search(r"\d+/400", res.stdout)
    if quiet:
        assert counts == [] and res.stdout.strip() == str(out)
    else:
        assert "0:00:" in res.stderr  # elapsed / time left columns
        assert {int(c) % 20 for c in counts} == {0}  # it moves chunk by chunk
        assert len(set(counts)) >= 2


def test_figures_are_drawn_after_the_results_are_published(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    """A figure that fails to draw loses no result: runs.csv, summary.json are published
    before the figures are drawn (into the same run directory, its files kept)."""
    from tiltcli.outputs import campaign_plot

    seen = {}

    def broken_plot(rows, summary, title, png, svg):
        seen["published"] = sorted(p.name for p in out.iterdir())
        raise RuntimeError("the figure failed")

    out = tmp_path / "run"
    monkeypatch.setattr(campaign_plot, "plot_campaign", broken_plot)
    with pytest.raises(RuntimeError, match="the figure failed"):
        invoke(*DRYDEN, "--runs", "40", "--out", str(out))
    assert {"run.json", "runs.csv", "summary.json", "metrics.json"} <= set(seen["published"])
    assert _summary(out)["complete"] is True and not (out / "campaign.png").exists()
    _no_partials(tmp_path)
    monkeypatch.undo()
    res = invoke(*DRYDEN, "--runs", "40", "--out", str(out), "--overwrite")
    assert res.exit_code in (0, 1) and (out / "campaign.png").is_file()
    res = invoke(*DRYDEN, "--runs", "40", "--out", str(out), "--overwrite", "--no-plot")
    assert res.exit_code in (0, 1) and not (out / "campaign.png").exists()  # stale one gone
