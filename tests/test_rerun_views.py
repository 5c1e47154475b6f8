"""The readable rerun view (issue 19): panel ranges from the data, deviation series, limit
colours, legends out of the data, mode marks, and the corridor drawn live -- read back
from the saved .rrd where it is recorded."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _rrd import chunks_by_entity as _chunks
from _rrd import column_values as _column
from _rundir import transition_columns

from tiltcli._runtime.state import FLAGS
from tiltcli.config import load
from tiltcli.outputs import rerun_entities as RE
from tiltcli.outputs import rerun_sink as sink
from tiltcli.outputs import rerun_views as RV
from tiltcli.physics.corridor import compute_corridor

rr = pytest.importorskip("rerun")


def _range(runs, panel) -> tuple[float, float]:
    span = RV.panel_range(runs, panel)
    assert span is not None
    return span


def _decade_labels(lo: float, hi: float) -> list[float]:
    """The multiples of the power of ten that divides (lo, hi) into at most four."""
    step = 10.0 ** np.ceil(np.log10((hi - lo) / 4.0))
    return [k * step for k in range(int(np.ceil(lo / step)), int(np.floor(hi / step)) + 1)]


def test_panel_range_covers_the_data_with_margin_a_minimum_span_and_two_labels() -> None:
    t = np.linspace(0.0, 10.0, 101)
    flat = {"time_s": t, "altitude_error_m": np.zeros_like(t)}
    lo, hi = _range([flat], RV.PANELS[1])
    assert hi - lo >= RV.PANELS[1].min_span * 1.16
    assert len(_decade_labels(lo, hi)) >= 2  # the flat line does not leave one label
    wave = {"time_s": t, "altitude_error_m": 0.1 * np.sin(t)}
    lo, hi = _range([flat, wave], RV.PANELS[1])
    w = wave["altitude_error_m"]
    assert lo < w.min() and hi > w.max()
    assert hi - lo == pytest.approx((w.max() - w.min()) * 1.16)  # -0.1, 0, 0.1 inside
    big = {"time_s": t, "altitude_error_m": 0.3 * np.sin(t)}
    lo, hi = _range([big], RV.PANELS[1])  # the next label (1 m) would double the span:
    b = big["altitude_error_m"]
    assert hi - lo == pytest.approx((b.max() - b.min()) * 1.16)  # kept
    assert RV.panel_range([{"time_s": t}], RV.PANELS[1]) is None


@pytest.mark.parametrize(
    ("lo", "hi", "labels"),
    [
        (-5.6, 75.6, [0.0, 100.0]),  # speed 0-70 m/s: "0" alone before
        (299.42, 300.58, [300.0, 301.0]),  # the altitude at 300 m: "300" alone before
        (-0.058, 0.058, [0.0, 0.1]),  # a pitch error of 0.05 deg: "0" alone before
        (-0.12, 0.12, [-0.1, 0.0, 0.1]),  # unchanged
        (-9.0e3, 1.3e5, [0.0, 1.0e5]),  # thrust: unchanged
    ],
)
def test_a_panel_holds_two_labels_of_the_viewer_s_decades(lo, hi, labels) -> None:
    got = RV.two_labels(lo, hi)
    assert got[0] <= lo and got[1] >= hi  # only ever widened
    assert got[1] - got[0] <= 2.0 * (hi - lo)  # the data keeps half the panel at least
    assert _decade_labels(*got) == pytest.approx(labels)
    edge = 0.03 * (got[1] - got[0])
    assert all(got[0] + edge < v < got[1] - edge for v in labels)  # not on the very edge


def test_a_panel_is_not_widened_to_more_than_twice_its_span() -> None:
    assert RV.two_labels(0.05, 0.09) == (0.05, 0.09)  # the next 0.1 would more than double


def test_legend_goes_to_the_corner_without_data() -> None:
    t = np.linspace(0.0, 10.0, 101)
    rising = {"time_s": t, "altitude_error_m": t}  # bottom-left to top-right
    panel = RV.PANELS[1]
    corner = RV.legend_corner([rising], panel, _range([rising], panel))
    assert corner in ("LeftTop", "RightBottom")
    falling = {"time_s": t, "altitude_error_m": -t}
    corner = RV.legend_corner([falling], panel, _range([falling], panel))
    assert corner in ("LeftBottom", "RightTop")


def test_legends_sit_beside_the_data_and_their_panels_fit_them() -> None:
    """Every time axis reaches past the data's end by the room the widest legend takes
    (estimated from its labels), the legend goes to a right corner, in that empty room,
    and a panel with more legend names gets more height; a comparison (no legends) keeps
    its axes to the data."""
    cols = transition_columns(duration_s=30.0)
    layout = RE.layout_for([cols])
    assert layout.time_span_s is not None
    start, end = layout.time_span_s
    assert end == pytest.approx(float(cols["time_s"][-1]))
    room = layout.legend_room_s
    assert room > 0.0
    full = RE.derived(cols)
    for panel in RV.PANELS:
        if not any(c in full for c in panel.columns):  # a run without these columns
            continue
        labels = RE.legend_labels([full], panel)
        assert RE.MODE_MARK_NAME in labels
        assert layout.entries[panel.key] == len(labels)
        # the data end left of where a legend this wide starts
        assert (end - start) / (end + room - start) <= 1.0 - RV.legend_share(labels) + 1e-12
        assert layout.corners[panel.key].startswith("Right")
    thrust, error = layout.entries["thrust"], layout.entries["altitude_error"]
    assert thrust > error and RV.row_share(thrust) > RV.row_share(error)
    assert RV.legend_share(["x" * 29]) > RV.legend_share(["x" * 10]) > 0.0
    assert RV.legend_share([]) == 0.0
    assert RV.legend_share(["x" * 500]) == RV.LEGEND_SHARE_MAX
    assert RE.layout_for([cols], panels=RV.COMPARE_PANELS, legends=False).legend_room_s == 0.0


def test_blueprint_time_axes_reach_the_legend_room() -> None:
    cols = transition_columns(duration_s=30.0)
    layout = RE.layout_for([cols])
    with_room, without = RE._time_axis(layout, True), RE._time_axis(layout, False)

    def end_s(axis) -> float:
        batch = axis.view_range.as_arrow_array().to_pylist()[0]
        return batch["end"] / 1e9  # the boundary [ns]

    assert layout.time_span_s is not None
    assert end_s(with_room) == pytest.approx(layout.time_span_s[1] + layout.legend_room_s)
    assert end_s(without) == pytest.approx(layout.time_span_s[1])


def test_limits_are_lighter_than_their_signal() -> None:
    for signal, limit in (("f1_n", "f1_max_n"), ("f2_n", "f2_max_n")):
        a, b = RE._SERIES_COLORS[signal], RE._SERIES_COLORS[limit]
        assert a != b and sum(b) > sum(a)


def test_blueprint_names_every_view() -> None:
    cols = transition_columns(duration_s=3.0)
    config = load()[0]
    view = RV.corridor_for_run(config, cols)
    layout = RE.layout_for([cols], corridor=view)
    bp = RE.default_blueprint(list(cols), layout)
    names: list[str] = []

    def walk(node) -> None:  # containers hold contents, views have a name
        for child in getattr(node, "contents", []) or []:
            walk(child)
        name = getattr(node, "name", None)
        if name is not None and hasattr(node, "origin"):
            names.append(str(name))

    walk(bp.root_container)
    titles = [p.title for p in RV.PANELS]
    assert all(t in names for t in titles), names
    assert any(n.startswith("Corridor (forward)") for n in names)
    assert all(n for n in names)


def test_saved_recording_has_deviations_marks_and_the_live_corridor(tmp_path: Path) -> None:
    config = load()[0]
    cols = transition_columns(duration_s=20.0)
    view = RV.corridor_for_run(config, cols)
    assert view is not None and view.direction == "forward"
    path = tmp_path / "run.rrd"
    sink.log_run(cols, mode="save", save_path=path, corridor=view)
    chunks = _chunks(path)
    # the deviation the absolute altitude hides
    dev = np.array(_column(chunks["/deviation/altitude_error_m"], "scalars"), float).ravel()
    want = np.asarray(cols["altitude_m"], float) - np.asarray(cols["altitude_ref_m"], float)
    np.testing.assert_allclose(np.sort(dev), np.sort(want), rtol=0, atol=1e-9)
    # one mark per mode change in each panel
    modes = np.asarray(cols["mode"]).astype(str)
    n_changes = int(np.count_nonzero(modes[1:] != modes[:-1]))
    assert n_changes >= 1
    marks = chunks["/mode_marks/altitude"]
    assert sum(c.num_rows for c in marks if not c.is_static) == n_changes
    # the corridor's static lines are those of compute_corridor at the run's altitude
    coarse = config.model_copy(
        update={
            "corridor": config.corridor.model_copy(
                update={"speed_points": RV.VIEW_SPEED_POINTS, "tilt_points": RV.VIEW_TILT_POINTS}
            )
        }
    )
    cor = compute_corridor(coarse, float(cols["altitude_m"][0]))
    stall = chunks["/corridor/stall"]
    assert all(c.is_static for c in stall)
    strips = _column(stall, "strips")[0]
    pts = np.array([p for strip in strips for p in strip], float)
    finite = np.isfinite(cor.stall_min_speed_m_s)
    np.testing.assert_allclose(pts[:, 0], cor.stall_min_speed_m_s[finite], rtol=1e-6)
    np.testing.assert_allclose(-pts[:, 1], cor.tilt_deg[finite] * RV.TILT_SCALE, rtol=1e-6)
    # the aircraft's point moves: one row per decimated sample, at (airspeed, -tilt)
    moving = [c for c in chunks["/corridor/aircraft"] if not c.is_static]
    idx = RE.decimation_indices(np.asarray(cols["time_s"], float), 10.0)
    assert sum(c.num_rows for c in moving) == idx.shape[0]
    positions = np.array([p for row in _column(moving, "positions") for p in row], float)
    np.testing.assert_allclose(positions[:, 0], np.asarray(cols["airspeed_m_s"])[idx], rtol=1e-6)
    np.testing.assert_allclose(-positions[:, 1], np.asarray(cols["tilt_deg"])[idx], rtol=1e-6)


def test_a_back_conversion_gets_the_back_schedule() -> None:
    config = load()[0]
    t = np.linspace(0.0, 10.0, 11)
    table = {"time_s": t, "airspeed_m_s": np.linspace(70.0, 0.0, 11), "tilt_deg": np.zeros(11)}
    view = RV.corridor_for_run(config, table)
    assert view is not None and view.direction == "back"
    np.testing.assert_array_equal(view.lines["schedule"][:, 0], config.schedule.back_speed_m_s)
    assert RV.corridor_for_run(config, {"time_s": t}) is None


def test_a_connect_sink_that_hangs_anywhere_is_given_up(monkeypatch) -> None:
    """Wherever rerun blocks (connect, send, flush or close), the connect sink returns
    within its flush budget plus the watchdog's margin, and marks the process so that
    its exit does not wait on the stalled stream."""
    import threading
    import time

    never = threading.Event()
    monkeypatch.setattr(sink, "_send_runs", lambda *a, **k: never.wait())
    monkeypatch.setattr(sink, "WATCHDOG_EXTRA_S", 0.5)
    monkeypatch.setattr(FLAGS, "rerun_stalled", False)
    cols = transition_columns(duration_s=1.0)
    start = time.monotonic()
    with pytest.raises(sink.RerunUnavailable, match="did not take the recording"):
        sink.log_run(
            cols, mode="connect", url="rerun+http://127.0.0.1:9/proxy", flush_timeout_s=0.5
        )
    assert time.monotonic() - start < 5.0
    assert FLAGS.rerun_stalled
    never.set()
