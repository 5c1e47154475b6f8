"""Hostile input and a hostile environment (issue 12.4-12.5, 12.7; 13.3): every probe is
one case (command, expected exit code, expected message fragment, files that must and
must not exist afterwards). Bad input: exit 2, one ``error:`` line naming the file, key or
option, no traceback, no library warning in front of it, nothing written.

Most probes are refused before anything flies, in-process through typer's CliRunner; the
few that fly use a short scenario.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tiltcli.cli.main import app

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _rundir import make_transition_run  # the helper module lives next to this file

runner = CliRunner()
BIG_INT = "1" + "0" * 400
HUGE = "x" * 200_000  # a value that must not be echoed whole


@dataclass(frozen=True)
class Probe:
    """One hostile input. ``args`` may hold ``{tmp}`` (the test's folder) and ``{out}``
    (``{tmp}/out``); ``setup`` writes the files the probe reads."""

    id: str
    args: tuple[str, ...]
    code: int
    message: str
    must_exist: tuple[str, ...] = ()
    must_not_exist: tuple[str, ...] = ("out",)
    env: dict[str, str] = field(default_factory=dict)
    setup: Callable[[Path], None] | None = None
    typer_usage: bool = False  # refused by typer's own parser: its Usage block, exit 2


def _files(tmp: Path) -> None:
    (tmp / "binary.toml").write_bytes(bytes(range(256)) * 4)
    (tmp / "latin1.toml").write_bytes('[scenario]\nname = "caf\xe9"\n'.encode("latin-1"))
    (tmp / "deep.toml").write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    (tmp / "folder.toml").mkdir()


def _run(tmp: Path, name: str = "run") -> Path:
    return make_transition_run(tmp / name)


def _corrupt(how: str) -> Callable[[Path], None]:
    def setup(tmp: Path) -> None:
        run = _run(tmp)
        if how == "run-json":
            (run / "run.json").write_text("{not json")
        elif how == "kind":
            meta = json.loads((run / "run.json").read_text())
            (run / "run.json").write_text(json.dumps({**meta, "kind": 5}))
        elif how == "runs":
            meta = json.loads((run / "run.json").read_text())
            (run / "run.json").write_text(json.dumps({**meta, "runs": "all"}))
        elif how == "truncated":
            text = (run / "timeseries.csv").read_text()
            (run / "timeseries.csv").write_text(text[: len(text) // 2 - 3])
        elif how == "binary-metrics":
            (run / "metrics.json").write_bytes(bytes(range(256)))
        elif how == "metrics-list":
            (run / "metrics.json").write_text("[1, 2]")
        elif how == "fields":
            lines = (run / "timeseries.csv").read_text().splitlines(keepends=True)
            lines[4] = "1,2,abc\n"
            (run / "timeseries.csv").write_text("".join(lines))

    return setup


def _report_probe(name: str, how: str, message: str) -> Probe:
    """``report`` on a run directory corrupted ``how``: refused, no report.html."""
    return Probe(
        f"report: {name}",
        ("report", "{tmp}/run"),
        2,
        message,
        must_not_exist=("run/report.html",),
        setup=_corrupt(how),
    )


SIM = ("simulate", "transition", "--out", "{out}")
GUST = ("gust", "--out", "{out}")
SWEEP = ("sweep", "tilt-rate", "--out", "{out}")

PROBES = [
    # files that are not TOML text (12.4)
    Probe(
        "config binary",
        (*SIM, "--config", "{tmp}/binary.toml"),
        2,
        "binary.toml: a binary file",
        setup=_files,
    ),
    Probe(
        "scenario latin-1",
        (*SIM, "--scenario", "{tmp}/latin1.toml"),
        2,
        "latin1.toml: not UTF-8 text",
        setup=_files,
    ),
    Probe(
        "gust scenario latin-1",
        (*GUST, "--scenario", "{tmp}/latin1.toml"),
        2,
        "latin1.toml: not UTF-8 text",
        setup=_files,
    ),
    Probe(
        "config nested 100000 deep",
        (*SIM, "--config", "{tmp}/deep.toml"),
        2,
        "deep.toml: malformed TOML: nested too deeply",
        setup=_files,
    ),
    Probe(
        "config is a folder",
        (*SIM, "--config", "{tmp}/folder.toml"),
        2,
        "folder.toml' is a directory",
        setup=_files,
        typer_usage=True,
    ),
    Probe(
        "--set nested 100000 deep",
        (*SIM, "--set", "aircraft.name=" + "[" * 100_000),
        2,
        "--set aircraft.name: value nested too deeply",
    ),
    # values that overflow, or that the schema allows but memory does not
    Probe(
        "span_m=1e200",
        (*SIM, "--set", "aircraft.wing.span_m=1e200"),
        2,
        "aircraft.wing.span_m: must lie within +-1e+09",
    ),
    Probe(
        "400-digit integer",
        (*SIM, "--set", f"aircraft.mass_kg={BIG_INT}"),
        2,
        "aircraft.mass_kg: must lie within +-1e+09 (got 1000",
    ),
    Probe(
        "duration_s=1e12",
        (*SIM, "--set", "scenario.duration_s=1e12"),
        2,
        "scenario.duration_s: 1e+12 s at control.rate_hz = 100 Hz is 1e+14 control samples, "
        "which would need about",
    ),
    Probe(
        "corridor 100000 x 100000",
        (
            "corridor",
            "--out",
            "{out}",
            "--set",
            "corridor.speed_points=100000",
            "--set",
            "corridor.tilt_points=100000",
        ),
        2,
        "1e+10 grid cells would need about 960 GB",
    ),
    Probe(
        "huge unknown value not echoed",
        (*SIM, "--set", f"aircraft.wingspan={HUGE}"),
        2,
        "(200002 characters)",
    ),
    Probe(
        "sweep of 10000 long recorded runs",
        (*SWEEP, "--runs", "10000", "--set", "scenario.duration_s=600"),
        2,
        "--runs: 10000 recorded runs of 60001 samples would need about 192 GB; at most 208 fit",
    ),
    # runs too short to mean anything (12.5)
    Probe(
        "duration_s=1e-9",
        (*SIM, "--set", "scenario.duration_s=1e-9"),
        2,
        "scenario.duration_s: 1e-09 s at control.rate_hz = 100 Hz is 0 control samples",
    ),
    Probe(
        "rate_hz=1e-300",
        (*SIM, "--set", "control.rate_hz=1e-300"),
        2,
        "control.rate_hz = 1e-300 Hz is 0 control samples",
    ),
    Probe(
        "conversion never starts",
        (*SIM, "--set", "scenario.transition_start_s=100"),
        2,
        "scenario.transition_start_s: the conversion starts at 100 s, not within the 60 s run",
    ),
    Probe(
        "step never comes",
        ("simulate", "helicopter", "--out", "{out}", "--set", "scenario.step_time_s=500"),
        2,
        "scenario.step_time_s: the step comes at 500 s",
    ),
    Probe(
        "gust run never starts",
        (*GUST, "--set", "scenario.transition_start_s=61"),
        2,
        "scenario.transition_start_s",
    ),
    # NaN, infinity and numbers past 64 bits, in options and keys
    Probe("--set nan", (*SIM, "--set", "aircraft.mass_kg=nan"), 2, "aircraft.mass_kg"),
    Probe(
        "--set inf",
        (*SIM, "--set", "scenario.altitude_m=inf"),
        2,
        "scenario.altitude_m: Input should be a finite number (got inf)",
    ),
    Probe("gust --onset nan", (*GUST, "--onset", "nan"), 2, "--onset must be within the run"),
    Probe("gust --amplitude nan", (*GUST, "--amplitude", "nan"), 2, "--amplitude must be finite"),
    Probe(
        "gust --gradient inf", (*GUST, "--gradient", "inf"), 2, "--gradient must be within 9-107 m"
    ),
    Probe(
        "gust --w20 inf", (*GUST, "--w20", "inf", "--runs", "2"), 2, "--w20 must be within 0-60 m/s"
    ),
    Probe(
        "gust --onsets with nan",
        (*GUST, "--onsets", "5,nan"),
        2,
        "--onsets: expected finite comma-separated numbers",
    ),
    Probe(
        "gust --run-index past a C long",
        (*GUST, "--run-index", "99999999999999999999999"),
        2,
        "--run-index must be within 0-999999 (got 99999999999999999999999)",
    ),
    Probe(
        "gust --seed 400 digits",
        (*GUST, "--turbulence", "light", "--runs", "2", "--seed", BIG_INT),
        2,
        "--seed must be within 0-9223372036854775807 (got 10000000000000000000... (401 digits))",
    ),
    Probe("sweep --max inf", (*SWEEP, "--max", "inf"), 2, "--max inf"),
    Probe("sweep --min nan", (*SWEEP, "--min", "nan"), 2, "--min nan"),
    Probe("sweep --runs 10**30", (*SWEEP, "--runs", "1" + "0" * 30), 2, "--runs"),
    Probe(
        "simulate --sensor-seed negative",
        (*SIM, "--estimator", "ukf", "--sensor-seed", "-1"),
        2,
        "--sensor-seed: a seed is at least 0 (got -1)",
    ),
    Probe(
        "fault --map --seed negative",
        ("fault", "--map", "--turbulence", "light", "-n", "2", "--seed", "-1", "-o", "{out}"),
        2,
        "--seed must be within 0-9223372036854775807 (got -1)",
    ),
    Probe(
        "simulate --sensor-seed past 64 bits",
        (*SIM, "--sensor-seed", BIG_INT),
        2,
        "--sensor-seed: must fit in a 64-bit integer",
    ),
    Probe(
        "corridor --altitude-m nan",
        ("corridor", "--out", "{out}", "--altitude-m", "nan"),
        2,
        "--altitude-m: must be a finite number (got nan)",
    ),
    # options that cannot mean anything together (13.3)
    Probe(
        "Monte Carlo of nothing random",
        (*GUST, "--runs", "2000", "--seed", "1"),
        2,
        "--runs 2000 would fly the same deterministic gust 2000 times (nothing in it is "
        "random): add --turbulence",
    ),
    *(
        Probe(f"{a} with {b}", (*GUST, a, *va, b, *vb), 2, f"{a} and {b} contradict each other")
        for (a, *va), (b, *vb) in (
            (("--turbulence", "moderate"), ("--amplitude", "9")),
            (("--turbulence", "moderate"), ("--onset", "5")),
            (("--turbulence", "light"), ("--w20", "5")),
            (("--turbulence", "light"), ("--gust-direction", "horizontal")),
            (("--w20", "5"), ("--gradient", "50")),
            (("--amplitude", "9"), ("--amplitudes", "1,2")),
            (("--amplitude", "9"), ("--design-gust",)),
            (("--max-gust",), ("--amplitude", "9")),
        )
    ),
    Probe(
        "--scenario neither a name nor a file",
        (*GUST, "--scenario", "nowhere"),
        2,
        "--scenario 'nowhere': no such file, and not a shipped scenario (helicopter,",
    ),
    Probe(
        "gust --seed of nothing random",
        (*GUST, "--seed", "3"),
        2,
        "--seed has no effect: nothing in a discrete 1-cosine gust is random",
    ),
    Probe(
        "--rerun-url without --rerun",
        (*SIM, "--rerun-url", "rerun+http://127.0.0.1:9876/proxy"),
        2,
        "--rerun-url has no effect without --rerun spawn, connect or serve (got --rerun not given)",
    ),
    Probe(
        "--rerun-url with --rerun save",
        (*SWEEP, "--rerun", "save", "--rerun-url", "x"),
        2,
        "--rerun-url has no effect without --rerun spawn, connect or serve (got --rerun save)",
    ),
    Probe(
        "--sensor-seed without --estimator",
        (*SIM, "--sensor-seed", "4"),
        2,
        "--sensor-seed has no effect without --estimator ekf or ukf",
    ),
    # a bad environment
    Probe(
        "NUMBA_NUM_THREADS=0",
        SIM,
        2,
        "NUMBA_NUM_THREADS must be a positive integer (got '0')",
        env={"NUMBA_NUM_THREADS": "0"},
    ),
    Probe(
        "NUMBA_NUM_THREADS=abc",
        SIM,
        2,
        "NUMBA_NUM_THREADS must be a positive integer (got 'abc')",
        env={"NUMBA_NUM_THREADS": "abc"},
    ),
    # hand-edited or corrupted run directories given to report
    Probe(
        "report: no such folder",
        ("report", "{tmp}/nothing"),
        2,
        "run directory {tmp}/nothing does not exist",
        must_not_exist=("nothing",),
    ),
    *(
        _report_probe(name, how, message)
        for name, (how, message) in {
            "run.json not JSON": ("run-json", "run.json: invalid JSON"),
            "kind not a string": ("kind", "run.json: kind must be a string"),
            "runs not a list": ("runs", "run.json: runs must be a list"),
            "truncated timeseries": ("truncated", "timeseries.csv: truncated"),
            "binary metrics": ("binary-metrics", "metrics.json: cannot read"),
            "metrics a list": ("metrics-list", "metrics.json: expected a JSON object"),
            "short csv line": ("fields", "timeseries.csv: line 5 has 3 fields"),
        }.items()
    ),
    # hostile text that must be drawn as text: a whole campaign, not thrown away (12.4)
    Probe(
        "mathtext in aircraft.name",
        (
            *GUST,
            "--turbulence",
            "light",
            "--runs",
            "2",
            "--quiet",
            "--set",
            "scenario.duration_s=5",
            "--set",
            "aircraft.name='$\\frac{a$ ^_'",
        ),
        0,
        "",
        must_exist=("out/campaign.png", "out/campaign.svg", "out/summary.json"),
        must_not_exist=(),
    ),
]


def _fill(text: str, tmp: Path) -> str:
    return text.replace("{tmp}", str(tmp)).replace("{out}", str(tmp / "out"))


@pytest.mark.parametrize("probe", PROBES, ids=[p.id for p in PROBES])
def test_probe(probe: Probe, tmp_path: Path) -> None:
    if probe.setup is not None:
        probe.setup(tmp_path)
    before = {p.name for p in tmp_path.iterdir()}
    args = [_fill(a, tmp_path) for a in probe.args]
    res = runner.invoke(app, args, prog_name="tiltcli", env={"COLUMNS": "200", **probe.env})
    err = res.stderr
    assert res.exit_code == probe.code, (res.exit_code, err[-2000:], res.stdout[-2000:])
    assert "Traceback" not in err and "Warning" not in err and "WARN" not in err, err[-2000:]
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    if probe.typer_usage:
        assert probe.code == 2 and "Error: Invalid value" in err and probe.message in err
    elif probe.code == 2:
        lines = err.splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), err[-2000:]
        assert len(lines[0]) < 1000, "the offending value must be shortened"
        assert _fill(probe.message, tmp_path) in lines[0], lines[0]
        assert res.stdout == ""
        # nothing half-written: no new file or folder, no partial folder
        assert {p.name for p in tmp_path.iterdir()} == before
        assert not list(tmp_path.rglob("*.partial*"))
    else:
        assert _fill(probe.message, tmp_path) in err
    for name in probe.must_exist:
        assert (tmp_path / name).exists(), name
    for name in probe.must_not_exist:
        assert not (tmp_path / name).exists(), name


def test_probe_ids_are_unique() -> None:
    assert len({p.id for p in PROBES}) == len(PROBES)


def test_json_output_is_strict(tmp_path: Path) -> None:
    """corridor --format json and every JSON file of a run: no NaN / Infinity tokens."""

    def refuse(token: str) -> None:
        raise ValueError(f"not strict JSON: {token}")

    res = runner.invoke(
        app,
        ["corridor", "--format", "json", "--out", str(tmp_path / "c")],
        prog_name="tiltcli",
        env={"COLUMNS": "200"},
    )
    assert res.exit_code in (0, 1), res.stderr
    json.loads(res.stdout, parse_constant=refuse)
    for path in (tmp_path / "c").glob("*.json"):
        json.loads(path.read_text(), parse_constant=refuse)


def test_non_finite_values_are_null_with_a_reason() -> None:
    from tiltcli.outputs.formats import dumps_json

    text = dumps_json({"a": float("nan"), "b": {"c": float("inf")}, "d": 1.0})
    data = json.loads(text, parse_constant=lambda t: pytest.fail(t))
    assert data["a"] is None and data["b"]["c"] is None and data["d"] == 1.0
    assert data["null_reasons"] == {
        "a": "not a finite number (nan)",
        "b.c": "not a finite number (inf)",
    }


def test_a_recording_not_written_whole_is_removed(tmp_path: Path, monkeypatch) -> None:
    """A run.rrd whose writing fails half-way is removed, not left truncated."""
    from tiltcli.outputs import rerun_sink

    calls = []

    def fail_half_way(rec, cols, *args, **kwargs):
        calls.append(1)
        rec.log("/partial", __import__("rerun").Scalars(1.0))
        raise OSError("disk full")

    monkeypatch.setattr(rerun_sink, "_log_one_run", fail_half_way)
    run = make_transition_run(tmp_path / "run")
    target = tmp_path / "run.rrd"
    from tiltcli.outputs.rundir import read_run_dir

    tables = [cols for _, _, cols in read_run_dir(run).batch_runs()]
    with pytest.raises(OSError, match="disk full"):
        rerun_sink.log_tables(tables, ["run 0"], mode="save", save_path=target)
    assert calls and not target.exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["simulate", "transition", "--model", "nope"], "error: Invalid value for '--model'"),
        (["gust", "--runs", "abc"], "error: Invalid value for '--runs' / '-n'"),
        (["simulate", "transition", "--config", "."], "is a directory"),
        (["report"], "error: Missing argument 'RUN_DIR'."),
    ],
)
def test_console_parser_errors_are_one_line(tmp_path: Path, args: list[str], message: str):
    """The console script turns typer's own parser errors into one ``error:`` line too."""
    import _spawn

    res = _spawn.run(args, tmp_path, timeout=120)
    lines = res.stderr.splitlines()
    assert res.returncode == 2 and len(lines) == 1, res.stderr
    assert lines[0].startswith("error: ") and message in lines[0]
    assert "--help" in lines[0] and list(tmp_path.iterdir()) == []


class _SilentViewer:
    """A local TCP port that accepts connections and never reads from them; with
    ``handshake``, it first sends an HTTP/2 SETTINGS frame (passing for a gRPC server),
    then stalls."""

    def __init__(self, handshake: bool):
        import socket
        import threading

        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(64)
        self.port = self.sock.getsockname()[1]
        self.conns: list[socket.socket] = []
        self.handshake, self.accepted = handshake, 0
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.accepted += 1
            self.conns.append(conn)
            if self.handshake:
                conn.sendall(b"\x00\x00\x00\x04\x00\x00\x00\x00\x00")

    def close(self) -> None:
        for c in self.conns:
            c.close()
        self.sock.close()


HANGING_VIEWER_RUNS = {
    "simulate": (("simulate", "transition"), ("timeseries.csv", "metrics.json")),
    "gust-campaign": (
        ("gust", "--turbulence", "light", "--runs", "4", "--no-plot"),
        ("runs.csv", "summary.json"),
    ),
    "sweep": (("sweep", "tilt-rate", "--runs", "3"), ("sweep.csv", "sweep.json")),
}


@pytest.mark.parametrize(
    ("command", "handshake"),
    [("simulate", False), ("gust-campaign", True), ("sweep", False)],
    ids=["simulate-never-answers", "gust-campaign-stalls-after-hello", "sweep-never-answers"],
)
def test_a_viewer_that_never_answers_does_not_hang(tmp_path: Path, command: str, handshake: bool):
    """--rerun connect to a port that accepts but never answers (or answers the
    handshake, then stops reading): the command ends within the flush timeout (10 s)
    plus start-up, with one warning line and its run directory complete."""
    import os
    import subprocess
    import time

    viewer = _SilentViewer(handshake)
    args, files = HANGING_VIEWER_RUNS[command]
    url = f"rerun+http://127.0.0.1:{viewer.port}/proxy"
    sink = ("--rerun", "connect", "--rerun-url", url)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    env.pop("RUST_LOG", None)
    start = time.monotonic()
    try:
        res = subprocess.run(
            [sys.executable, "-m", "tiltcli", *args, "--out", str(out), "-q", *sink],
            env=env,
            capture_output=True,
            text=True,
            timeout=240,
        )
    finally:
        viewer.close()
    elapsed = time.monotonic() - start
    assert res.returncode in (0, 1), res.stderr
    assert viewer.accepted >= 1  # the viewer was reached, it did not answer
    warnings = [line for line in res.stderr.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "the run directory is complete" in warnings[0], res.stderr
    assert "WARN" not in res.stderr and "Traceback" not in res.stderr
    assert res.stdout.strip() == str(out)
    for name in ("run.json", "config.toml", *files):
        assert (out / name).is_file(), name
    # a flight takes seconds; the viewer's part at most the 10 s flush timeout and 1 s
    assert elapsed < 90, elapsed
