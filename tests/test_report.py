"""The HTML report: content, escaping, determinism, comparisons, errors, CLI, real Chromium."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from tiltcli.cli.report import report as report_command
from tiltcli.outputs import plots
from tiltcli.outputs.report import ReportError, build_report
from tiltcli.outputs.rundir import read_timeseries

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _rundir import (  # the helper module lives next to this file
    EVIL_NAME,
    corridor_dict,
    make_step_run,
    make_transition_run,
)

CHROMIUM = Path("/usr/bin/chromium")

FETCH = re.compile(r"""(?:src|href|action|poster)\s*=\s*["']?\s*(?:https?:)?//""", re.I)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("runs")
    return {
        "transition": make_transition_run(root / "transition-a", aircraft_name=EVIL_NAME),
        "transition_b": make_transition_run(root / "transition-b", end_s=14.8, corridor=False),
        "heli": make_step_run(root / "step-heli", mode="helicopter", overshoot_pct=4.0),
        "plane": make_step_run(root / "step-plane", mode="aeroplane", overshoot_pct=22.0),
    }


@pytest.fixture(scope="module")
def transition_report(runs: dict[str, Path]) -> Path:
    return build_report([runs["transition"]])


def test_transition_report_is_self_contained(transition_report: Path) -> None:
    html = transition_report.read_text(encoding="utf-8")
    assert transition_report.name == "report.html"
    assert not FETCH.search(html), FETCH.search(html)
    assert "<link" not in html
    assert "<script" not in html.lower()
    assert "@import" not in html
    assert not re.search(r"""url\(\s*["']?\s*(?:https?:)?//""", html, re.I)
    assert html.count("<svg") >= 6
    for key in ("altitude", "pitch", "speed", "tilt", "thrust", "corridor", "aircraft"):
        assert f'id="plot-{key}"' in html


def test_transition_report_shows_identity_metrics_and_claims(transition_report: Path) -> None:
    html = transition_report.read_text(encoding="utf-8")
    for text in (
        "tiltcli simulate transition",
        "0123456789ab",
        "0.1.0",
        "2026-12-13T14:00:00Z",
        'id="metrics"',
        "transition_time_s",
        "max_altitude_deviation_m",
        "11.6",
        "Full conversion in under 14 s",
        "No slower than the XV-15",
        "max_thrust_step_ratio",
    ):
        assert text in html, text
    # The run and all 8 claims its metrics hold pass; the synthetic run has no saturation
    # times, zero-thrust times or power ratios, so those six claims are not available
    # (never a pass).
    assert "9 passed, 0 failed, 6 not available" in html


def test_aircraft_name_and_config_are_escaped(transition_report: Path) -> None:
    html = transition_report.read_text(encoding="utf-8")
    assert "<script>" not in html
    assert "&lt;script&gt;alert(" in html
    assert 'id="config"' in html and "<pre>" in html
    assert "wing_pivot_x_m = 2.6" in html


def test_rebuilt_report_is_byte_identical(runs: dict[str, Path], tmp_path: Path) -> None:
    first = build_report([runs["transition"]], tmp_path / "a.html").read_bytes()
    second = build_report([runs["transition"]], tmp_path / "b.html").read_bytes()
    assert first == second
    assert len(first) < 600_000


def test_step_report_claims(runs: dict[str, Path]) -> None:
    html = build_report([runs["heli"]]).read_text(encoding="utf-8")
    assert "Altitude step settles" in html and "Pitch step settles" in html
    assert "3 passed, 0 failed" in html
    assert "altitude.overshoot_pct" in html
    assert "Helicopter mode overshoots less" not in html  # needs two runs


def test_step_claim_fails_when_the_step_does_not_settle(tmp_path: Path) -> None:
    """The report judges by the claims module (the CLI's verdicts): a step whose error
    never enters the 2 % band has no settling time (tiltcli.sim.metrics), and fails."""
    import json

    from tiltcli.sim.claims import judge

    run = make_step_run(tmp_path / "bad", sse_altitude_m=7.0)
    metrics = json.loads((run / "metrics.json").read_text(encoding="utf-8"))
    metrics["altitude"]["settling_time_s"] = None
    (run / "metrics.json").write_text(json.dumps(metrics), encoding="utf-8")
    html = build_report([run]).read_text(encoding="utf-8")
    assert "2 passed, 1 failed" in html
    verdicts = {r["metric"]: r["pass"] for r in judge(metrics, "step")}
    assert verdicts["altitude.settling_time_s"] is False


def test_diverged_transition_fails_claims(tmp_path: Path) -> None:
    metrics = {
        "status": "diverged",
        "diverged_reason": "pitch past 30 deg at t=8.2 s",
        "transition_time_s": None,
        "max_altitude_deviation_m": 42.0,
        "max_pitch_deviation_deg": 31.0,
        "peak_f1_ratio": 1.2,
        "peak_f2_ratio": 0.8,
        "max_thrust_step_ratio": None,
        "final_airspeed_m_s": 12.0,
    }
    run = make_transition_run(tmp_path / "div", metrics=metrics)
    html = build_report([run]).read_text(encoding="utf-8")
    assert "pitch past 30 deg at t=8.2 s" in html
    # as the CLI judges (tiltcli.sim.claims): a metric held as null (no transition time, no
    # thrust step: the run diverged first) fails its claim; only a metric the directory
    # does not hold at all (the thrust-limit and power metrics here) is "not available"
    assert "1 passed, 8 failed, 6 not available" in html


def test_back_conversion_report_uses_the_back_claims(tmp_path: Path) -> None:
    metrics = {
        "status": "ok",
        "diverged_reason": None,
        "transition_time_s": 76.6,
        "max_altitude_deviation_m": 1.4,
        "max_pitch_deviation_deg": 5.7,
        "peak_f1_ratio": 0.67,
        "peak_f2_ratio": 0.67,
        "max_thrust_step_ratio": 0.005,
        "f1_saturated_s": 0.0,
        "f2_saturated_s": 0.0,
        "f1_at_zero_s": 0.0,
        "f2_at_zero_s": 0.0,
        "peak_f1_power_ratio": 0.35,
        "peak_f2_power_ratio": 0.35,
        "final_airspeed_m_s": 0.003,
        "time_to_hover_s": 38.0,
        "min_pitch_deg": -2.0,
        "max_pitch_deg": 5.7,
    }
    run = make_transition_run(tmp_path / "back", metrics=metrics)
    meta = json.loads((run / "run.json").read_text())
    (run / "run.json").write_text(json.dumps({**meta, "direction": "back"}))
    html = build_report([run]).read_text(encoding="utf-8")
    assert "Airspeed under 1 m/s at the end of the run" in html
    assert "Full conversion in under 14 s" not in html  # a forward claim means nothing here
    assert "15 passed, 0 failed" in html  # run completed + the 14 back claims


def test_comparison_of_step_runs(runs: dict[str, Path]) -> None:
    out = build_report([runs["heli"], runs["plane"]])
    assert out == runs["heli"].parent / "comparison-report.html"
    html = out.read_text(encoding="utf-8")
    assert "step-heli" in html and "step-plane" in html
    assert "Helicopter mode overshoots less than aeroplane mode" in html
    assert "4 % vs 22 %" in html
    # Metrics side by side: one header cell per run.
    head = html[html.index('id="metrics"') :]
    head = head[: head.index("</thead>")]
    assert head.count("<th>") == 2
    assert "no mode bands are shaded" in html


def test_comparison_of_transition_runs_overlays_series(
    runs: dict[str, Path], tmp_path: Path
) -> None:
    out = build_report([runs["transition"], runs["transition_b"]], tmp_path / "cmp.html")
    html = out.read_text(encoding="utf-8")
    assert out == tmp_path / "cmp.html"
    assert html.count("<svg") >= 6
    altitude_svg = html[html.index('id="plot-altitude"') :]
    altitude_svg = altitude_svg[: altitude_svg.index("</figure>")]
    # The legend names both run directories (SVG text, fonttype none).
    assert "transition-a" in altitude_svg and "transition-b" in altitude_svg
    assert "(bands of transition-a)" in html


def test_gust_estimates_and_batch_use_png(tmp_path: Path) -> None:
    run = make_transition_run(tmp_path / "mc", gust=True, estimates=True, n_runs=12)
    html = build_report([run]).read_text(encoding="utf-8")
    assert 'id="plot-gust"' in html and 'id="plot-estimate"' in html
    assert "data:image/png;base64," in html
    assert not FETCH.search(html)


def test_corridor_only_run(tmp_path: Path) -> None:
    run = tmp_path / "corridor"
    run.mkdir()
    (run / "run.json").write_text(
        json.dumps(
            {
                "command": "tiltcli corridor",
                "kind": "corridor",
                "mode": None,
                "config_hash": "abcdefabcdef",
                "tiltcli_version": "0.1.0",
                "created_utc": "2026-12-13T14:00:00Z",
                "aircraft_name": "X",
                "runs": [],
            }
        )
    )
    (run / "metrics.json").write_text(
        json.dumps({"feasible": True, "speeds": {"min_m_s": 0, "max_m_s": 100}})
    )
    (run / "corridor.json").write_text(json.dumps(corridor_dict()))
    html = build_report([run]).read_text(encoding="utf-8")
    assert 'id="plot-corridor"' in html
    assert "speeds.max_m_s" in html
    assert "Paper claims" not in html


def test_explicit_corridor_file(runs: dict[str, Path], tmp_path: Path) -> None:
    corridor = tmp_path / "c.json"
    corridor.write_text(json.dumps(corridor_dict()))
    html = build_report([runs["transition_b"]], tmp_path / "r.html", corridor=corridor).read_text(
        encoding="utf-8"
    )
    assert 'id="plot-corridor"' in html


@pytest.mark.parametrize(
    ("setup", "message"),
    [
        ("missing", "does not exist"),
        ("no_run_json", "no run.json"),
        ("bad_json", "invalid JSON"),
        ("ragged_csv", "line 3 has"),
        ("no_time", "no time_s column"),
    ],
)
def test_bad_run_dirs_raise_report_error(tmp_path: Path, setup: str, message: str) -> None:
    run = make_transition_run(tmp_path / "r", corridor=False)
    if setup == "missing":
        run = tmp_path / "nope"
    elif setup == "no_run_json":
        (run / "run.json").unlink()
    elif setup == "bad_json":
        (run / "metrics.json").write_text("{not json")
    elif setup == "ragged_csv":
        lines = (run / "timeseries.csv").read_text().splitlines()
        lines[2] = lines[2] + ",1"
        (run / "timeseries.csv").write_text("\n".join(lines))
    elif setup == "no_time":
        (run / "timeseries.csv").write_text("run,x_m\n0,1\n")
    with pytest.raises(ReportError, match=message) as info:
        build_report([run])
    assert "\n" not in str(info.value)
    assert isinstance(info.value, ValueError)
    assert not (run / "report.html").exists() if run.exists() else True


def test_read_timeseries_csv_types(runs: dict[str, Path]) -> None:
    cols = read_timeseries(runs["heli"] / "timeseries.csv")
    assert cols["run"].dtype == np.int64 and set(cols["run"].tolist()) == {0, 1}
    assert cols["time_s"].shape == (24002,)
    assert cols["mode"].dtype.kind == "U"


def test_decimation_and_mode_spans() -> None:
    idx = plots.decimate_indices(6001)
    assert idx.shape[0] <= plots.MAX_SVG_POINTS and idx[0] == 0 and idx[-1] == 6000
    assert np.all(np.diff(idx) > 0)
    assert plots.decimate_indices(10).tolist() == list(range(10))
    t = np.arange(6) * 1.0
    mode = np.array(
        ["helicopter", "helicopter", "transition", "transition", "aeroplane", "aeroplane"]
    )
    assert plots.mode_spans(t, mode) == [
        (0.0, 2.0, "helicopter"),
        (2.0, 4.0, "transition"),
        (4.0, 5.0, "aeroplane"),
    ]


def test_modules_import_lazily() -> None:
    code = (
        "import sys; import tiltcli.outputs.report, tiltcli.outputs.plots, "
        "tiltcli.outputs.rerun_sink, tiltcli.cli.report; "
        "print(sorted(m for m in ('rerun', 'matplotlib', 'jinja2') if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        cwd=Path(__file__).resolve().parents[1],
    )
    assert out.stdout.strip() == "[]"


# ----------------------------------------------------------------------------- CLI


def _cli_app() -> typer.Typer:
    app = typer.Typer()

    @app.callback()
    def _root() -> None:
        """Test root."""

    app.command("report")(report_command)
    return app


def test_cli_report_writes_and_prints_path(runs: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "cli.html"
    result = CliRunner().invoke(
        _cli_app(), ["report", str(runs["heli"]), "--html", str(out)], prog_name="tiltcli"
    )
    assert result.exit_code == 0, result.output
    assert result.stdout.strip() == str(out)
    assert out.is_file()


def test_cli_report_bad_input_exits_2(tmp_path: Path) -> None:
    result = CliRunner().invoke(
        _cli_app(),
        ["report", str(tmp_path / "missing")],
        prog_name="tiltcli",
        env={"COLUMNS": "200"},
    )
    assert result.exit_code == 2
    assert result.stderr.startswith("error: ")
    assert len(result.stderr.strip().splitlines()) == 1
    assert "Traceback" not in result.output


# ----------------------------------------------------------------------------- Chromium


def _chromium(args: list[str], profile: Path) -> subprocess.CompletedProcess[str]:
    cmd = [
        str(CHROMIUM),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
        *args,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=90, check=False)


@pytest.mark.skipif(
    not CHROMIUM.exists(),
    reason="/usr/bin/chromium is not installed (apt-get install -y chromium); CI installs it",
)
def test_report_in_headless_chromium(transition_report: Path, tmp_path: Path) -> None:
    url = transition_report.resolve().as_uri()
    dom = _chromium(["--dump-dom", url], tmp_path / "profile-dom")
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert 'id="metrics"' in dom.stdout
    assert "transition_time_s" in dom.stdout
    assert dom.stdout.count("<svg") >= 6
    assert "&lt;script&gt;" in dom.stdout and "<script>alert" not in dom.stdout

    shot = tmp_path / "shot.png"
    res = _chromium(
        [f"--screenshot={shot}", "--window-size=1200,1600", url], tmp_path / "profile-shot"
    )
    assert res.returncode == 0, res.stderr[-2000:]
    data = shot.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 30_000  # a blank 1200x1600 page compresses to a few KiB


def test_template_ships_next_to_the_module() -> None:
    template = Path(plots.__file__).parent / "templates" / "report.html.j2"
    assert template.is_file()


@pytest.mark.parametrize("name", ["notes.html", "data.csv", "paper.tex", "comparison-report.html"])
def test_report_never_replaces_a_file_it_did_not_write(runs: dict[str, Path], tmp_path, name):
    """Issue 31: ``report --html`` replaced any file (the user's notes, another run's
    metrics.json). Only a name that does not exist, or a report tiltcli wrote, is written."""
    from tiltcli.outputs.report import ReportError

    mine = tmp_path / name
    mine.write_text("mine\n", encoding="utf-8")
    with pytest.raises(ReportError, match="not a report tiltcli wrote"):
        build_report([runs["heli"]], mine)
    assert mine.read_text(encoding="utf-8") == "mine\n"
    other = runs["plane"] / "metrics.json"
    before = other.read_bytes()
    with pytest.raises(ReportError):
        build_report([runs["heli"]], other)
    assert other.read_bytes() == before
    fresh = build_report([runs["heli"]], tmp_path / "fresh.html")
    assert build_report([runs["heli"]], fresh) == fresh  # its own report: rebuilt


def test_the_default_comparison_report_keeps_a_users_file(runs: dict[str, Path]) -> None:
    from tiltcli.outputs.report import ReportError

    target = runs["heli"].parent / "comparison-report.html"
    saved = target.read_bytes() if target.exists() else None
    target.write_text("mine\n", encoding="utf-8")
    try:
        with pytest.raises(ReportError, match="not a report tiltcli wrote"):
            build_report([runs["heli"], runs["plane"]])
        assert target.read_text(encoding="utf-8") == "mine\n"
    finally:
        target.unlink()
        if saved is not None:
            target.write_bytes(saved)


def test_overlaid_steps_far_apart_are_drawn_from_each_start() -> None:
    """Issue 32.3: a 100 m step at 300 m against one at 3000 m would be two flat lines on
    one axis; each is drawn from its own start. Runs that start together are not."""
    import numpy as np

    from tiltcli.outputs.plots import Trace, _start_offsets

    t = np.linspace(0.0, 10.0, 11)

    def trace(start: float) -> Trace:
        return Trace("r", "k", {"time_s": t, "altitude_m": start + 10.0 * t})

    assert _start_offsets([trace(300.0), trace(3000.0)], "altitude_m") == [300.0, 3000.0]
    assert _start_offsets([trace(300.0), trace(305.0)], "altitude_m") is None
    assert _start_offsets([trace(300.0)], "altitude_m") is None
