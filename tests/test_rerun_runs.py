"""Issue 19, items 3-5, read back from the saved .rrd: the side view (nacelles at the tilt,
thrust to the group limits, the wing's lift, the stated pitch factor), the flight-path
panel, runs side by side in one recording, failure and detection marks, estimate panels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _rrd import chunks_by_entity as _chunks
from _rrd import column_values
from _rundir import transition_columns

from tiltcli.config import load
from tiltcli.outputs import geometry as G
from tiltcli.outputs import rerun_entities as RE
from tiltcli.outputs import rerun_runs as RR
from tiltcli.outputs import rerun_sink as sink
from tiltcli.outputs import rerun_views as RV

rr = pytest.importorskip("rerun")


def _temporal_rows(chunks: list) -> int:
    return sum(c.num_rows for c in chunks if not c.is_static)


def _column(chunks: list, needle: str, temporal: bool = True) -> list:
    return column_values(chunks, needle, temporal_only=temporal)


# --- the side view ---------------------------------------------------------------------------
def test_nacelles_and_thrust_follow_the_tilt_past_90_degrees() -> None:
    """Tilt 90: thrust straight up; tilt 100 (the back-conversion's overshoot): up and
    backwards by 10 deg (Eq. 1-2 components F cos(tau), -F sin(tau)); the nacelle's long
    axis is the thrust axis."""
    geo = G.default_geometry()
    frames = {"pitch_deg": np.zeros(2), "tilt_deg": np.array([90.0, 100.0])}
    cols = {**frames, "f1_n": np.full(2, geo.f1_max_n), "f2_n": np.full(2, 0.5 * geo.f2_max_n)}
    arrows = G.force_arrows(cols, np.arange(2), geo)
    np.testing.assert_allclose(arrows.vectors_m[0, 0], [0.0, -G.ARROW_AT_LIMIT_M], atol=1e-12)
    np.testing.assert_allclose(arrows.vectors_m[0, 1], [0.0, -0.5 * G.ARROW_AT_LIMIT_M], atol=1e-12)
    back = arrows.vectors_m[1, 0]
    assert back[0] < 0 and back[1] < 0  # backwards and up
    assert np.degrees(np.arctan2(-back[0], -back[1])) == pytest.approx(10.0)
    np.testing.assert_allclose(arrows.fractions[:, :2], [[1.0, 0.5], [1.0, 0.5]])
    view = G.side_view(frames, geo)
    nacelle = view.strips["nacelle_wing"][0][1]  # tilt 100: corners 0 -> 1 run along the thrust
    axis = nacelle[1] - nacelle[0]
    np.testing.assert_allclose(axis / np.hypot(*axis), back / np.hypot(*back), atol=1e-12)


def test_thrust_arrows_scale_to_each_samples_limit() -> None:
    """A group whose limit halves (an engine out) shows the same thrust twice as long."""
    geo = G.default_geometry()
    cols = {
        "pitch_deg": np.zeros(2),
        "tilt_deg": np.zeros(2),
        "f1_n": np.full(2, 0.25 * geo.f1_max_n),
        "f1_max_n": np.array([geo.f1_max_n, 0.5 * geo.f1_max_n]),
        "f2_n": np.zeros(2),
    }
    arrows = G.force_arrows(cols, np.arange(2), geo)
    lengths = np.hypot(*arrows.vectors_m[:, 0].T)
    np.testing.assert_allclose(lengths, [0.25 * G.ARROW_AT_LIMIT_M, 0.5 * G.ARROW_AT_LIMIT_M])
    np.testing.assert_allclose(np.hypot(*arrows.limit_vectors_m[:, 0].T), G.ARROW_AT_LIMIT_M)


def test_wing_lift_carries_the_weight_in_level_cruise() -> None:
    """In the flown conversion's level aeroplane-mode cruise (thrust forward, pitch ~0) the
    wing's lift from the config's aerodynamics is within 5 % of the weight: the lift arrow
    ends near one weight. In hover (no airspeed) it is zero."""
    from tiltcli.sim.flight import fly

    cfg, scenario = load(None, "transition")
    table = fly(cfg, scenario).tables[0]
    t = np.asarray(table["time_s"], float)
    idx = np.flatnonzero((t > 40.0) & (t < 60.0))[::50]
    lift = G.wing_lift_n(cfg, table, idx)
    geo = G.geometry_from_config(cfg.model_dump(mode="json"), table)
    assert lift is not None and geo.weight_n == pytest.approx(
        cfg.aircraft.mass_kg * cfg.aircraft.gravity_m_s2
    )
    np.testing.assert_allclose(lift / geo.weight_n, 1.0, atol=0.05)
    at_start = G.wing_lift_n(cfg, table, np.array([0]))
    assert at_start is not None and at_start[0] == pytest.approx(0.0, abs=1.0)
    assert G.wing_lift_n(None, table, idx) is None


def test_pitch_is_exaggerated_only_when_too_small_to_see() -> None:
    small = {"pitch_deg": np.array([0.0, 0.055, -0.03])}
    assert RV.pitch_exaggeration([small]) == 100  # 5.5 deg drawn
    assert RV.pitch_exaggeration([{"pitch_deg": np.array([0.0, 10.9])}]) == 1
    assert RV.pitch_exaggeration([{"pitch_deg": np.zeros(3)}]) == 1
    assert "x100" in RV.side_view_title(100) and "true pitch" in RV.side_view_title(1)


def test_flight_path_panel_spans_distance_and_deviation() -> None:
    cols = transition_columns(duration_s=20.0)
    view = RV.flight_path_view([cols])
    assert view is not None
    dev = np.asarray(cols["altitude_m"]) - np.asarray(cols["altitude_ref_m"])
    pts = view.to_screen(np.asarray(cols["x_m"]), dev)
    assert pts[:, 0].min() == pytest.approx(0.0) and pts[:, 0].max() == pytest.approx(
        RV.FLIGHT_PATH_WIDTH
    )
    assert pts[:, 1].min() > -RV.FLIGHT_PATH_HEIGHT and pts[:, 1].max() < 0.0
    assert view.exaggeration > 10  # 1.6 m over ~1 km: not drawn flat
    assert f"x{view.exaggeration:,.0f}" in view.title


def test_saved_conversion_has_the_side_view_lift_and_flight_path(tmp_path: Path) -> None:
    cfg = load()[0]
    cols = transition_columns(duration_s=20.0)
    path = tmp_path / "run.rrd"
    sink.log_tables([cols], ["run"], mode="save", save_path=path, config=cfg)
    chunks = _chunks(path)
    n = RE.decimation_indices(np.asarray(cols["time_s"], float), 10.0).shape[0]
    for entity in (
        "/aircraft",
        "/aircraft/fuselage",
        "/aircraft/nacelle_wing",
        "/aircraft/nacelle_tail",
        "/aircraft/thrust",
        "/aircraft/thrust_limit",
        "/flight_path/aircraft",
    ):
        assert _temporal_rows(chunks[entity]) == n, entity
    labels = [lab for row in _column(chunks["/aircraft/thrust"], "labels") for lab in row]
    assert len(labels) == 3 * n  # F1, F2 and the wing's lift each frame
    assert labels[0].startswith("F1") and labels[2].startswith("lift")
    assert all(c.is_static for c in chunks["/flight_path/path"])
    assert all(c.is_static for c in chunks["/flight_path/axes"])


# --- runs side by side -----------------------------------------------------------------------
def test_a_comparison_recording_holds_each_run_under_its_own_path(tmp_path: Path) -> None:
    tables = [transition_columns(duration_s=10.0, seed=k, gust=True) for k in range(3)]
    labels = ["run 7 (median)", "run 2 (worst 1)", "run 9 (worst 2)"]
    path = tmp_path / "run.rrd"
    result = sink.log_comparison(tables, labels, mode="save", save_path=path, config=load()[0])
    assert result.paths == [path] and len(result.recording_ids) == 1
    chunks = _chunks(path)
    n = tables[0]["time_s"].shape[0]
    for slug in ("run_7", "run_2", "run_9"):
        assert _temporal_rows(chunks[f"/runs/{slug}/state/altitude_m"]) == n, slug
        assert _temporal_rows(chunks[f"/runs/{slug}/aircraft/thrust"]) > 0
        assert f"/runs/{slug}/corridor/flown" not in chunks  # no corridor given
    assert "/state/altitude_m" not in chunks  # nothing outside the runs' trees
    key = _column(chunks["/key"], "TextDocument:text", temporal=False)[0][0]
    assert all(label in key for label in labels)
    with pytest.raises(ValueError, match="distinct"):
        sink.log_comparison(tables[:2], ["run 1 (a)", "run 1 (b)"], mode="save", save_path=path)


def test_corridor_labels_drawn_for_one_run_on_hover_in_a_comparison(tmp_path: Path) -> None:
    """The runs of a comparison fly on top of one another in the corridor: their names
    would be drawn over each other, so only a recording of one run draws them."""
    config = load()[0]
    tables = [transition_columns(duration_s=10.0, seed=k) for k in range(2)]
    view = RV.corridor_for_run(config, tables[0])
    sink.log_comparison(
        tables, ["run 1 (median)", "run 2 (worst 1)"], mode="save",
        save_path=tmp_path / "two.rrd", corridor=view,
    )  # fmt: skip
    sink.log_run(tables[0], mode="save", save_path=tmp_path / "one.rrd", corridor=view)
    two, one = _chunks(tmp_path / "two.rrd"), _chunks(tmp_path / "one.rrd")
    for entity in ("corridor/flown", "corridor/aircraft"):
        assert _column(two[f"/runs/run_1/{entity}"], "show_labels", temporal=False)[0] == [False]
        assert _column(one[f"/{entity}"], "show_labels", temporal=False)[0] == [True]


def test_comparison_blueprint_overlays_every_run() -> None:
    tables = [transition_columns(duration_s=5.0, seed=k) for k in range(2)]
    styles = [RE.RunStyle("/runs/a", (0, 0, 0), "a"), RE.RunStyle("/runs/b", (255, 0, 0), "b")]
    layout = RE.layout_for(tables)
    bp = RE.comparison_blueprint(styles, layout, list(tables[0]))
    views: list = []

    def walk(node) -> None:
        for child in getattr(node, "contents", []) or []:
            walk(child)
        if hasattr(node, "origin"):
            views.append(node)

    walk(bp.root_container)
    by_name = {str(v.name): v for v in views}
    altitude = by_name["Altitude error h - h_ref [m]"]
    contents = str(altitude.contents)
    assert "/runs/a/deviation/altitude_error_m" in contents
    assert "/runs/b/deviation/altitude_error_m" in contents
    assert any(n.startswith("Side view") for n in by_name)
    assert "Runs (colour key)" in by_name


def test_campaign_selection_is_the_median_and_the_summarys_worst_runs() -> None:
    rows = [{"run": i, "max_altitude_deviation_m": float(d)} for i, d in enumerate(range(11))]
    summary = {"worst_runs": [{"run": 10}, {"run": 9}, {"run": 8}]}
    chosen = RR.campaign_selection(rows, summary, worst=3)
    assert chosen == [
        (5, "run 5 (median)"),
        (10, "run 10 (worst 1)"),
        (9, "run 9 (worst 2)"),
        (8, "run 8 (worst 3)"),
    ]
    # a campaign of worst runs only: the median is one of them, listed once
    few = RR.campaign_selection(rows[:2], {"worst_runs": [{"run": 1}, {"run": 0}]})
    assert [i for i, _ in few] == sorted({i for i, _ in few}, key=[i for i, _ in few].index)
    assert len(few) == 2


def test_sweep_selection_is_bounded_and_keeps_the_fastest_rate() -> None:
    assert RR.sweep_selection([1.0, 2.0, 3.0]) == [0, 1, 2]
    rates = list(np.linspace(2.0, 20.0, 40))
    picked = RR.sweep_selection(rates, fastest=rates[17])
    assert len(picked) == RR.SWEEP_MAX_RATES and 17 in picked
    assert picked[0] == 0 and picked[-1] == 39
    assert RR.sweep_label(7.5) == "tilt rate 7.5 deg/s"


# --- fault and estimator runs ----------------------------------------------------------------
def test_failure_and_detection_are_marked_on_every_time_axis(tmp_path: Path) -> None:
    cols = transition_columns(duration_s=20.0)
    events = RV.fault_events([{"unit": "wing-engine", "time_s": 6.0, "detection_delay_s": 0.5}])
    assert [(e.kind, e.time_s) for e in events] == [("failure", 6.0), ("detection", 6.5)]
    path = tmp_path / "run.rrd"
    sink.log_tables([cols], ["run"], mode="save", save_path=path, events=events)
    chunks = _chunks(path)
    for panel in RV.PANELS:
        if not any(c in cols for c in panel.columns):  # no data, no panel (power columns)
            continue
        for kind, at in (("failure", 6.0), ("detection", 6.5)):
            marks = chunks[f"/events/{panel.key}/{kind}"]
            assert _temporal_rows(marks) == 1
            times = [v for c in marks if not c.is_static for v in _column([c], "sim_time")]
            assert times and times[0].total_seconds() == pytest.approx(at)
    log = [t for row in _column(chunks["/mode"], "TextLog:text") for t in row]
    assert "failure: wing-engine at 6 s" in log and "detected: wing-engine at 6.5 s" in log
    assert RV.fault_events([]) == [] and RV.fault_events(None) == []


def test_scenario_faults_give_the_same_events() -> None:
    from tiltcli.config.schema import FaultSpec

    spec = FaultSpec(unit="tail-engine", time_s=5.0, detection_delay_s=0.25)
    assert [e.time_s for e in RV.fault_events([spec])] == [5.0, 5.25]


def test_estimate_error_panels_and_the_band_when_sigma_is_recorded(tmp_path: Path) -> None:
    cols = transition_columns(duration_s=10.0, estimates=True)
    series = RV.estimate_series(cols)
    assert "est_error_altitude_m" in series
    assert not any(k.endswith("_sigma") for k in series)  # this table records no sigma
    np.testing.assert_allclose(
        series["est_error_altitude_m"],
        np.asarray(cols["est_altitude_m"]) - np.asarray(cols["altitude_m"]),
    )
    with_sigma = {**cols, "est_sigma_altitude_m": np.full(cols["time_s"].shape, 0.3)}
    band = RV.estimate_series(with_sigma)
    np.testing.assert_allclose(band["est_error_altitude_m_plus_sigma"], 0.3)
    np.testing.assert_allclose(band["est_error_altitude_m_minus_sigma"], -0.3)
    path = tmp_path / "run.rrd"
    sink.log_tables([with_sigma], ["run"], mode="save", save_path=path)
    chunks = _chunks(path)
    assert _temporal_rows(chunks["/estimate_error/altitude_m"]) == cols["time_s"].shape[0]
    assert _temporal_rows(chunks["/estimate_error/altitude_m_plus_sigma"]) > 0


def test_tiltcli_fault_rerun_save_marks_the_failure(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from tiltcli.cli.main import app

    runner = CliRunner()
    out = tmp_path / "fault"
    args = ["fault", "--unit", "wing-engine", "--at", "4", "--delay", "0.5", "--out", str(out)]
    args += ["--set", "scenario.duration_s=20", "--quiet"]
    res = runner.invoke(app, [*args, "--rerun", "save"], prog_name="tiltcli")
    assert res.exit_code in (0, 1), res.output
    chunks = _chunks(out / "run.rrd")
    failure = [c for c in chunks["/events/altitude/failure"] if not c.is_static]
    detection = [c for c in chunks["/events/altitude/detection"] if not c.is_static]
    assert _column(failure, "sim_time")[0].total_seconds() == pytest.approx(4.0)
    assert _column(detection, "sim_time")[0].total_seconds() == pytest.approx(4.5)
    refused = runner.invoke(app, ["fault", "--map", "--rerun", "save"], prog_name="tiltcli")
    assert refused.exit_code == 2 and "leave out --map" in refused.output


def test_simulate_with_scenario_faults_marks_the_failure(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from tiltcli.cli.main import app

    scn = tmp_path / "scn.toml"
    scn.write_text(
        '[scenario]\nname = "x"\nkind = "transition"\nmode = "helicopter"\n'
        "duration_s = 20.0\naltitude_m = 300.0\ntransition_start_s = 2.0\n"
        "accel_ref_m_s2 = 8.0\n"
        '[[scenario.faults]]\nunit = "wing-engine"\ntime_s = 5.0\ndetection_delay_s = 0.25\n'
    )
    out = tmp_path / "run"
    args = ["simulate", "transition", "--scenario", str(scn), "--out", str(out), "--quiet"]
    res = CliRunner().invoke(app, [*args, "--rerun", "save"], prog_name="tiltcli")
    assert res.exit_code in (0, 1), res.output
    chunks = _chunks(out / "run.rrd")
    for kind, at in (("failure", 5.0), ("detection", 5.25)):
        marks = [c for c in chunks[f"/events/tilt/{kind}"] if not c.is_static]
        assert _column(marks, "sim_time")[0].total_seconds() == pytest.approx(at)


def test_a_fault_run_directory_logged_again_keeps_its_marks_and_lift(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from tiltcli.cli.main import app

    out = tmp_path / "fault"
    args = ["fault", "--unit", "wing-engine", "--at", "4", "--out", str(out), "--quiet"]
    res = CliRunner().invoke(app, [*args, "--set", "scenario.duration_s=20"], prog_name="tiltcli")
    assert res.exit_code in (0, 1), res.output
    path = tmp_path / "again.rrd"
    sink.log_run_dir(out, "save", save_path=path)
    chunks = _chunks(path)
    marks = [c for c in chunks["/events/altitude/failure"] if not c.is_static]
    assert _column(marks, "sim_time")[0].total_seconds() == pytest.approx(4.0)
    labels = [lab for row in _column(chunks["/aircraft/thrust"], "labels") for lab in row]
    assert any(lab.startswith("lift") for lab in labels)  # the config.toml's aerodynamics
