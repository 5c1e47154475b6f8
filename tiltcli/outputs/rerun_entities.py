"""What a tiltcli rerun recording holds: the entities of each run and the blueprint.

:mod:`tiltcli.outputs.rerun_sink` opens the streams and calls :func:`log_shared` once per
recording and :func:`log_one_run` per run; the numbers the views are drawn from come from
:mod:`tiltcli.outputs.rerun_views` (pure numpy) and :mod:`tiltcli.outputs.geometry`.

Entity layout of one run (units in the names), under ``prefix`` (empty for a recording of
one run, ``/runs/<slug>`` for each run of a campaign or sweep recording)::

    /state/altitude_m, /state/pitch_deg, /state/airspeed_m_s, /state/tilt_deg, ...
    /reference/..., /control/..., /thrust/f1_n, /thrust/f1_max_n, ...
    /deviation/altitude_error_m, /deviation/pitch_error_deg
    /estimate/<name>, /estimate_error/<name>     (estimator runs)
    /mode (text log), /mode/code, /mode_marks/<panel>, /events/<panel> (faults)
    /aircraft                 Transform3D: the CG (x_m, -altitude_m) per frame
    /aircraft/fuselage, wing, tail, nacelle_wing, nacelle_tail, thrust, thrust_limit, lift
    /flight_path/path         altitude deviation against distance (static)
    /flight_path/aircraft     the aircraft's point on it
    /corridor/flown, /corridor/aircraft

and once per recording: ``/corridor/<line>`` and ``/corridor/axes`` (the corridor's static
geometry), ``/flight_path/axes``.

rerun is imported lazily inside the functions.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tiltcli.outputs import rerun_views as RV
from tiltcli.outputs.geometry import (
    FORCE_NAMES,
    AircraftGeometry,
    default_geometry,
    force_arrows,
    side_view_at,
    wing_lift_n,
)
from tiltcli.outputs.plots import RUN_COLOR_HEX
from tiltcli.outputs.split import Columns, every_kth
from tiltcli.sim import columns as columns_table

MODE_CODES: dict[str, int] = {"helicopter": 0, "transition": 1, "aeroplane": 2}
"""Scalar code logged at ``/mode/code`` for each flight mode."""


def entity_path(column: str) -> str | None:
    """Entity path of a scalar column: the rerun path of the table of columns
    (:func:`tiltcli.sim.columns.entity_path`), ``/deviation/``, ``/estimate_error/`` for
    derived series, ``/other/<name>`` for a numeric column the table does not know, None
    for ``run``, ``time_s`` and ``mode``."""
    if column in ("run", "time_s", "mode"):
        return None
    if column in RV.DEVIATIONS:
        return f"/deviation/{column}"
    if column.startswith("est_error_"):
        return f"/estimate_error/{column[len('est_error_') :]}"
    return columns_table.entity_path(column) or f"/other/{column}"


_BLUE, _RED, _ORANGE = (31, 119, 180), (214, 39, 40), (255, 127, 14)
_SERIES_COLORS: dict[str, tuple[int, int, int]] = {
    # each panel's signal blue (F2 red), its reference dark grey, an estimate orange
    **dict.fromkeys(("altitude_m", "pitch_deg", "airspeed_m_s", "tilt_deg", "f1_n"), _BLUE),
    **dict.fromkeys(("altitude_error_m", "pitch_error_deg"), _BLUE),
    **dict.fromkeys(("altitude_ref_m", "pitch_ref_deg", "speed_ref_m_s"), (60, 60, 60)),
    **dict.fromkeys(("est_altitude_m", "est_pitch_deg", "est_u_m_s", "est_airspeed_m_s"), _ORANGE),
    **dict.fromkeys([f"est_error_{n}" for n in ("altitude_m", "pitch_deg", "u_m_s")], _ORANGE),
    "est_error_airspeed_m_s": (44, 160, 44),
    "u_m_s": (148, 103, 189),
    "tilt_cmd_deg": _ORANGE,
    "tilt_desired_deg": (44, 160, 44),
    "f2_n": _RED,
    "f1_power_w": _BLUE,
    "f2_power_w": _RED,
    "f1_power_available_w": RV.lighter(_BLUE),
    "f2_power_available_w": RV.lighter(_RED),
    # a limit: its signal's colour, lighter
    "f1_max_n": RV.lighter(_BLUE),
    "f2_max_n": RV.lighter(_RED),
}
"""Line colours of the series in the viewer (labels and units come from the table)."""

RUN_COLORS: tuple[tuple[int, int, int], ...] = tuple(
    (int(h[1:3], 16), int(h[3:5], 16), int(h[5:7], 16)) for h in RUN_COLOR_HEX.values()
)
REFERENCE_COLOR = (40, 40, 40)


def series_label(column: str) -> str:
    """``description [unit]`` of a column from the table of columns (or of a derived
    series), else its name."""
    col = columns_table.ALL_BY_NAME.get(column)
    if col is not None:
        return col.label
    if column in RV.DEVIATION_LABELS:
        return RV.DEVIATION_LABELS[column]
    for suffix, words in (
        *(("_plus_sigma", " + sigma"), ("_minus_sigma", " - sigma")),
        *(("_plus_3sigma", " + 3 sigma"), ("_minus_3sigma", " - 3 sigma")),
    ):
        if column.endswith(suffix):
            return series_label(column[: -len(suffix)]) + words
    if column in RV.ESTIMATE_ERRORS:
        truth = RV.ESTIMATE_ERRORS[column][1]
        unit = columns_table.unit_of(truth) or "-"
        return f"estimate - truth, {columns_table.BY_NAME[truth].description} [{unit}]"
    return column


def panel_columns(runs: Sequence[tuple[str, Columns]], column_names: Sequence[str]) -> list[str]:
    """The columns the layout should make panels for: a gust column only if some run met
    a gust (tables always carry them, zero in calm air)."""
    return [
        c
        for c in column_names
        if not c.startswith("gust_")
        or any(np.any(np.asarray(cols.get(c, 0.0), float) != 0.0) for _, cols in runs)
    ]


def derived(cols: Columns) -> dict[str, np.ndarray]:
    """A run's columns with its deviation and estimate-error series added."""
    return {**cols, **RV.deviation_series(cols), **RV.estimate_series(cols)}


@dataclass(frozen=True)
class RunStyle:
    """How one run of a recording is drawn: its entity prefix, and in a comparison
    recording its colour and label (every series of the run then takes that colour,
    limits and references lighter, and the label leads each series name)."""

    prefix: str = ""
    color: tuple[int, int, int] | None = None
    label: str | None = None


@dataclass
class Layout:
    """What the runs of one recording share: panel ranges and legend corners over every
    run, the corridor, the side view's geometry and pitch factor, the flight-path panel,
    the config (for the wing's lift), the marked events and the time span."""

    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    corners: dict[str, str] = field(default_factory=dict)
    corridor: RV.CorridorView | None = None
    geometry: AircraftGeometry = field(default_factory=default_geometry)
    rate_hz: float = 10.0
    pitch_scale: float = 1.0
    flight: RV.FlightPathView | None = None
    config: Any = None
    events: list[RV.Event] = field(default_factory=list)
    time_span_s: tuple[float, float] | None = None
    legend_room_s: float = 0.0  # time axes go on this far past the data, for the legends
    entries: dict[str, int] = field(default_factory=dict)  # legend names per panel
    key: str | None = None  # markdown colour key of a comparison recording (``/key``)


SINGLE_PANELS = (*RV.PANELS, *RV.ESTIMATE_PANELS)
"""The time-series panels a recording of one run may show (:func:`default_blueprint`)."""


def layout_for(
    tables: Sequence[Columns],
    *,
    panels: Sequence[RV.Panel] = SINGLE_PANELS,
    legends: bool = True,
    geometry: AircraftGeometry | None = None,
    events: Sequence[RV.Event] = (),
    **drawing: Any,
) -> Layout:
    """The :class:`Layout` of these runs (each a table of contract columns; ``drawing``:
    its ``corridor``, ``rate_hz`` and ``config``, and ``geometry``, ``events``), with the
    ranges of ``panels`` (:data:`SINGLE_PANELS`, or :data:`RV.COMPARE_PANELS` for a
    comparison recording). With ``legends`` the time axes reach past the data's end by
    the room the widest panel legend takes (:func:`RV.legend_room_s`), which is where the
    legends go: beside the data, not over the flat end of a converged signal."""
    full = [derived(c) for c in tables]
    geometry = geometry or default_geometry()
    layout = Layout(geometry=geometry, events=list(events), **drawing)
    layout.pitch_scale = RV.pitch_exaggeration(full)
    layout.flight = RV.flight_path_view(full)
    ends = [float(np.nanmax(np.asarray(c["time_s"], float))) for c in tables if len(c["time_s"])]
    layout.time_span_s = (0.0, max(ends)) if ends else None
    labels = {p.key: legend_labels(full, p, layout.events) for p in panels}
    layout.entries = {key: len(names) for key, names in labels.items()}
    if legends and layout.time_span_s is not None:
        share = max((RV.legend_share(v) for v in labels.values()), default=0.0)
        layout.legend_room_s = RV.legend_room_s(layout.time_span_s[1], share)
    t_end = layout.time_span_s[1] + layout.legend_room_s if layout.time_span_s else None
    for panel in panels:
        y = RV.panel_range(full, panel)
        if y is not None:
            layout.ranges[panel.key] = y
            width = max(RV.legend_share(labels[panel.key]), 0.2)
            layout.corners[panel.key] = RV.legend_corner(full, panel, y, t_end, width)
    return layout


MODE_MARK_NAME = "mode change"
"""The legend's name of the mode-change marks (the mode log names the modes)."""


def legend_labels(
    runs: Sequence[Columns], panel: RV.Panel, events: Sequence[RV.Event] = ()
) -> list[str]:
    """The names a panel's legend lists for a recording of one run: its series the runs
    have, the mode-change marks, one per kind of marked event."""
    labels = [series_label(c) for c in panel.columns if any(c in cols for cols in runs)]
    modes = [RV.mode_change_times(c["time_s"], c["mode"])[0] for c in runs if "mode" in c]
    if any(times.size for times in modes):
        labels.append(MODE_MARK_NAME)
    for kind in RV.EVENT_STYLE:
        texts = [e.text for e in events if e.kind == kind]
        if texts:
            labels.append("; ".join(texts))
    return labels


def slug(label: str) -> str:
    """An entity path part of a run label, its role in parentheses left out
    (``run 17 (worst 1)`` -> ``run_17``, ``tilt rate 7.5 deg/s`` -> ``tilt_rate_7_5_deg_s``)."""
    name = re.sub(r"\s*\([^)]*\)\s*$", "", label)
    return re.sub(r"[^0-9A-Za-z]+", "_", name).strip("_").lower() or "run"


# --- the blueprints ----------------------------------------------------------------------------
def _time_axis(layout: Layout, legend: bool = True) -> Any:
    import rerun as rr
    import rerun.blueprint as rrb

    if layout.time_span_s is None:
        return None
    first, last = layout.time_span_s
    last += layout.legend_room_s if legend else 0.0
    start, end = (rr.TimeRangeBoundary.absolute(seconds=v) for v in (first, last))
    return rrb.TimeAxis(view_range=rr.TimeRange(start=start, end=end))


def _series_view(panel: RV.Panel, paths: list[str], layout: Layout, legend: bool = True) -> Any:
    import rerun.blueprint as rrb

    axis = layout.ranges.get(panel.key)
    return rrb.TimeSeriesView(
        name=panel.title,
        origin="/",
        contents=paths,
        axis_x=_time_axis(layout, legend),
        axis_y=rrb.ScalarAxis(range=axis, zoom_lock=False) if axis else None,
        plot_legend=rrb.PlotLegend(
            corner=layout.corners.get(panel.key, "RightTop"),  # type: ignore[arg-type]
            visible=legend,
        ),
    )


def _panel_paths(panel: RV.Panel, prefix: str = "") -> list[str]:
    paths = [prefix + p for p in (entity_path(n) for n in panel.columns) if p is not None]
    if panel.key == "tilt" and not prefix:
        paths.append("/control/**")
    return paths


def _marks(key: str, prefix: str, layout: Layout) -> list[str]:
    marks = [f"{prefix}/mode_marks/{key}"]
    return marks + ([f"{prefix}/events/{key}/**"] if layout.events else [])


def _spatial_views(layout: Layout, styles: Sequence[RunStyle], side_prefix: str) -> list[Any]:
    """Corridor, side view and flight path (every run's path and point in the first and
    the last; the side view of the run at ``side_prefix``)."""
    import rerun.blueprint as rrb

    def view(name: str, origin: str, contents: list[str], x: list[float], y: list[float]) -> Any:
        bounds = rrb.VisualBounds2D(x_range=x, y_range=y)
        return rrb.Spatial2DView(name=name, origin=origin, contents=contents, visual_bounds=bounds)

    views: list[Any] = []
    cor = layout.corridor
    if cor is not None:
        name = f"Corridor ({cor.direction}): airspeed [m/s] across, tilt [deg] up"
        paths = ["/corridor/**", *(f"{s.prefix}/corridor/**" for s in styles if s.prefix)]
        y = [-RV.TILT_SCALE * cor.tilt_max_deg - 12.0, 8.0]
        views.append(view(name, "/", paths, [-12.0, cor.speed_max_m_s + 6.0], y))
    x_range, y_range = RV.side_view_bounds(layout.geometry)
    name, root = RV.side_view_title(layout.pitch_scale), f"{side_prefix}/aircraft"
    views.append(view(name, root, [f"{root}/**"], x_range, y_range))
    if layout.flight is not None:
        paths = ["/flight_path/axes/**", *(f"{s.prefix}/flight_path/**" for s in styles)]
        x, y = [-14.0, RV.FLIGHT_PATH_WIDTH + 6.0], [-RV.FLIGHT_PATH_HEIGHT - 4.0, 6.0]
        views.append(view(layout.flight.title, "/", paths, x, y))
    return views


def _two_columns(left: Any, right: list[Any], shares: list[float]) -> Any:
    """The blueprint: the time series (``left``) and the ``right`` views in two columns."""
    import rerun.blueprint as rrb

    right_column = rrb.Vertical(*right, row_shares=shares)
    return rrb.Blueprint(
        rrb.Horizontal(left, right_column, column_shares=[3, 2]), collapse_panels=True
    )


def _shares(layout: Layout) -> list[float]:
    """Row shares of the right column: corridor, side view, flight path, log."""
    return [
        *([3.0] if layout.corridor is not None else []),
        3.5,
        *([2.5] if layout.flight is not None else []),
        1.2,
    ]


def default_blueprint(columns: Sequence[str] = (), layout: Layout | None = None) -> Any:
    """The layout of a recording of one run: time series on the left (:data:`RV.PANELS`,
    each with its unit, a y range from the data, its legend beside the data's end and
    the panel as high as its legend needs, the mode changes and any failure marked; the
    estimator panels for an estimator run), the live corridor, the side view, the flight
    path and the mode log on the right.

    Returns
    -------
    rerun.blueprint.Blueprint
    """
    import rerun.blueprint as rrb

    layout = layout or Layout()
    panels = list(RV.PANELS)
    if any(c.startswith("est_") for c in columns):
        panels += RV.ESTIMATE_PANELS
    series = [_series_view(p, _panel_paths(p) + _marks(p.key, "", layout), layout) for p in panels]
    heights = [RV.row_share(layout.entries.get(p.key, 0)) for p in panels]
    if any(c.startswith("gust_") for c in columns):
        series.append(rrb.TimeSeriesView(name="Gust [m/s]", origin="/gust"))
        heights.append(RV.row_share(2))
    side = _spatial_views(layout, [RunStyle()], "")
    side.append(rrb.TextLogView(name="Mode and events", origin="/mode"))
    return _two_columns(rrb.Vertical(*series, row_shares=heights), side, _shares(layout))


def comparison_blueprint(
    styles: Sequence[RunStyle], layout: Layout, columns: Sequence[str], side: int = 0
) -> Any:
    """The layout of a recording of several runs (a campaign's worst runs against its
    median run, a sweep's rates): one panel per quantity (:data:`RV.COMPARE_PANELS`)
    overlaying every run in its colour (no legends, which would cover the data: the key
    of the colours is a text panel, ``/key``, and hovering names a curve), the mode
    changes of run ``side`` marked; the corridor and flight path with every run's path;
    the side view and mode log of run ``side``."""
    import rerun.blueprint as rrb

    gust = any(c.startswith("gust_") for c in columns)
    series = [
        _series_view(
            p,
            [path for s in styles for path in _panel_paths(p, s.prefix)]
            + _marks(p.key, styles[side].prefix, layout),
            layout,
            legend=False,
        )
        for p in RV.COMPARE_PANELS
        if gust or p.key != "gust"
    ]
    right = _spatial_views(layout, styles, styles[side].prefix)
    right.append(rrb.TextDocumentView(name="Runs (colour key)", origin="/key"))
    right.append(
        rrb.TextLogView(name=f"Mode: {styles[side].label}", origin=f"{styles[side].prefix}/mode")
    )
    shares = _shares(layout)
    shares.insert(-1, 1.6)
    return _two_columns(rrb.Vertical(*series), right, shares)


COLOR_NAMES: dict[tuple[int, int, int], str] = {
    REFERENCE_COLOR: "black",
    **dict(zip(RUN_COLORS, RUN_COLOR_HEX, strict=True)),
}


def color_key(styles: Sequence[RunStyle], note: str = "") -> str:
    """The markdown colour key of a comparison recording: one line per run (its colour's
    name, or its RGB), then ``note``."""
    lines = []
    for s in styles:
        color = s.color or REFERENCE_COLOR
        name = COLOR_NAMES.get(color, "rgb({}, {}, {})".format(*color))
        lines.append(f"- **{name}**: {s.label} (`{s.prefix}`)")
    return "\n".join(lines) + (f"\n\n{note}" if note else "")


# --- the entities ------------------------------------------------------------------------------
def decimation_indices(time_s: np.ndarray, rate_hz: float) -> np.ndarray:
    """Indices of samples on a ``rate_hz`` grid, always including the last sample."""
    n = time_s.shape[0]
    dt_s = float(np.median(np.diff(time_s))) if n > 1 else 0.0
    return every_kth(n, max(1, round(1.0 / (rate_hz * dt_s))) if dt_s > 0 else 1)


def log_shared(rec: Any, layout: Layout) -> None:
    """What every run of a recording shares, logged once: the colour key of a comparison,
    the corridor's static lines and axes, the flight-path panel's axes."""
    import rerun as rr

    if layout.key is not None:
        rec.log("/key", rr.TextDocument(layout.key, media_type="text/markdown"), static=True)
    cor = layout.corridor
    if cor is not None:
        for name, line in cor.lines.items():
            color, label = RV.CORRIDOR_LINES[name]
            radius = -2.5 if name == "schedule" else -1.5
            strips = rr.LineStrips2D(
                RV.strips(line), colors=[color], radii=[radius], labels=[label], show_labels=False
            )
            rec.log(f"/corridor/{name}", strips, static=True)
        _log_axes(rec, "/corridor/axes", *RV.axes(cor))
    if layout.flight is not None:
        _log_axes(rec, "/flight_path/axes", *RV.flight_path_axes(layout.flight))


def _log_axes(rec: Any, path: str, lines: list[np.ndarray], ticks: np.ndarray, labels: list[str]):
    import rerun as rr

    rec.log(path, rr.LineStrips2D(lines, colors=[(0, 0, 0)], radii=[-1.0]), static=True)
    points = rr.Points2D(ticks, labels=labels, show_labels=True, colors=[(0, 0, 0)], radii=[-3.0])
    rec.log(f"{path}/ticks", points, static=True)


def _series_style(name: str, style: RunStyle) -> dict[str, Any]:
    """Name, colour and width of one series of a run."""
    faint = name.endswith(("_max_n", "_ref_m", "_ref_deg", "_ref_m_s", "sigma"))
    if style.color is None:
        color = _SERIES_COLORS.get(name, (127, 127, 127))
        if name.endswith("sigma"):  # the +-sigma and +-3 sigma band lines
            color = RV.lighter(_SERIES_COLORS.get(name.rsplit("_", 2)[0], (127, 127, 127)))
    else:
        color = RV.lighter(style.color) if faint else style.color
    label = series_label(name)
    out: dict[str, Any] = {
        "names": f"{style.label}: {label}" if style.label else label,
        "colors": [color],
    }
    if faint:
        out["widths"] = 1.0
    return out


def _send(rec: Any, path: str, times: Any, columns: Any, style: Any = None) -> None:
    """``columns`` at ``path`` on the sim_time axis at ``times``, and its static ``style``."""
    import rerun as rr

    rec.send_columns(path, indexes=[rr.TimeColumn("sim_time", duration=times)], columns=columns)
    if style is not None:
        rec.log(path, style, static=True)


def log_one_run(rec: Any, cols: Columns, layout: Layout, style: RunStyle | None = None) -> None:
    """Send one run's columns (with its deviation and estimate-error series), its mode
    changes and events, its side view, flight path and corridor point to an open stream."""
    import rerun as rr

    style = style or RunStyle()
    cols = derived(cols)
    t = np.asarray(cols["time_s"], dtype=np.float64)
    for name, values in cols.items():
        path = entity_path(name)
        arr = np.asarray(values)
        if path is None or arr.dtype.kind not in "fiub":
            continue
        scalars = rr.Scalars.columns(scalars=arr.astype(np.float64))
        _send(rec, style.prefix + path, t, scalars, rr.SeriesLines(**_series_style(name, style)))
    if "mode" in cols:
        modes = np.asarray(cols["mode"]).astype(str)
        _log_modes(rec, t, modes, style.prefix)
        where = style.prefix + "/mode_marks/{key}"
        _log_marks(rec, where, RV.mode_change_times(t, modes)[0], layout, 0.04)
        _style_marks(rec, where, MODE_MARK_NAME, (90, 90, 90), "down", layout)
    _log_events(rec, layout, style.prefix)
    idx = decimation_indices(t, layout.rate_hz)
    if all(k in cols for k in ("x_m", "altitude_m", "pitch_deg", "tilt_deg")):
        _log_side_view(rec, t[idx], cols, idx, layout, style.prefix)
        _log_flight_path(rec, t[idx], cols, idx, layout, style)
    if layout.corridor is not None and "airspeed_m_s" in cols and "tilt_deg" in cols:
        _log_corridor_run(rec, t[idx], cols, idx, style)


def _log_marks(rec: Any, where: str, times: np.ndarray, layout: Layout, height: float) -> None:
    """Markers at ``times`` at ``height`` (fraction) of every panel's range (its time axis),
    at ``where.format(key=<panel key>)``."""
    import rerun as rr

    for key, (lo, hi) in layout.ranges.items() if times.size else ():
        level = np.full(times.shape, lo + height * (hi - lo))
        _send(rec, where.format(key=key), times, rr.Scalars.columns(scalars=level))


def _style_marks(
    rec: Any, where: str, name: str, color: tuple[int, int, int], marker: str, layout: Layout
) -> None:
    import rerun as rr

    points = rr.SeriesPoints(names=name, colors=[color], markers=[marker], marker_sizes=[6.0])  # type: ignore[list-item]
    for key in layout.ranges:
        rec.log(where.format(key=key), points, static=True)


def _log_events(rec: Any, layout: Layout, prefix: str) -> None:
    """Each failure and its detection: a marker near the top of every panel (one entity
    per kind), a line of the mode log."""
    import rerun as rr

    for kind, (color, marker) in RV.EVENT_STYLE.items():
        events = [e for e in layout.events if e.kind == kind]
        if events:
            where = prefix + "/events/{key}/" + kind
            _log_marks(rec, where, np.array([e.time_s for e in events]), layout, 0.94)
            _style_marks(rec, where, "; ".join(e.text for e in events), color, marker, layout)
    if layout.events:
        texts = [e.text for e in layout.events]
        log = rr.TextLog.columns(text=texts, level=["WARN"] * len(texts))
        _send(rec, f"{prefix}/mode", [e.time_s for e in layout.events], log)


def _log_modes(rec: Any, t: np.ndarray, modes: np.ndarray, prefix: str) -> None:
    """The mode changes as a text log, and the mode code as a scalar series."""
    import rerun as rr

    change = np.flatnonzero(np.r_[True, modes[1:] != modes[:-1]])
    texts = [f"mode: {m}" for m in modes[change]]
    _send(
        rec,
        f"{prefix}/mode",
        t[change],
        rr.TextLog.columns(text=texts, level=["INFO"] * len(texts)),
    )
    codes = np.array([MODE_CODES.get(m, -1) for m in modes], dtype=np.float64)
    name = "mode (0 heli, 1 transition, 2 aeroplane)"
    line = rr.SeriesLines(names=name, colors=[(90, 90, 90)])
    _send(rec, f"{prefix}/mode/code", t, rr.Scalars.columns(scalars=codes), line)


_PART_COLORS = {
    **dict.fromkeys(("fuselage", "wing", "tail"), (40, 40, 40)),
    "nacelle_wing": (31, 119, 180),
    "nacelle_tail": (214, 39, 40),
}
_ARROW_COLORS = ((31, 119, 180), (214, 39, 40), (44, 160, 44))


def _frame_strips(outlines: list[np.ndarray]) -> np.ndarray:
    """A part's outlines (each (n, p_i, 2)) as one (n * parts, p, 2) array in frame order,
    the shorter ones padded with their last point (a zero-length segment draws nothing):
    rerun converts an array of equal strips at once, a list strip by strip."""
    width = max(o.shape[1] for o in outlines)
    padded = [np.concatenate([o, np.repeat(o[:, -1:], width - o.shape[1], 1)], 1) for o in outlines]
    return np.stack(padded, axis=1).reshape(-1, width, 2)


def _log_side_view(
    rec: Any,
    t: np.ndarray,
    cols: Columns,
    idx: np.ndarray,
    layout: Layout,
    prefix: str,
) -> None:
    """The moving aircraft at samples ``idx`` (times ``t``): its outline at the drawn pitch
    and the nacelles at the tilt, the thrust arrows to their limits, the lift arrow."""
    import rerun as rr

    x_m = np.asarray(cols["x_m"], dtype=np.float64)[idx]
    z_m = -np.asarray(cols["altitude_m"], dtype=np.float64)[idx]
    view = side_view_at(cols, idx, layout.geometry, layout.pitch_scale)
    n = idx.shape[0]
    root = f"{prefix}/aircraft"
    translation = np.nan_to_num(np.stack([x_m, z_m, np.zeros(n)], axis=-1))
    _send(rec, root, t, rr.Transform3D.columns(translation=translation))
    for name, outlines in view.strips.items():
        strips = rr.LineStrips2D.columns(strips=_frame_strips(outlines))
        style = rr.LineStrips2D.from_fields(colors=[_PART_COLORS[name]], radii=[-1.5])
        _send(rec, f"{root}/{name}", t, strips.partition([len(outlines)] * n), style)
    lift = wing_lift_n(layout.config, cols, idx)
    arrows = force_arrows(cols, idx, layout.geometry, lift, layout.pitch_scale)
    limits = rr.Arrows2D.columns(
        vectors=arrows.limit_vectors_m.reshape(-1, 2),
        origins=arrows.origins_m[:, :2].reshape(-1, 2),
    )
    faint = [RV.lighter(c, 0.7) for c in _ARROW_COLORS[:2]]
    limit_style = rr.Arrows2D.from_fields(colors=faint, radii=[0.2])
    _send(rec, f"{root}/thrust_limit", t, limits.partition([2] * n), limit_style)
    k = 3 if lift is not None else 2
    scale = ("limit", "limit", "W")
    labels = [
        f"{FORCE_NAMES[j]} {arrows.fractions[i, j]:.2f} {scale[j]}"
        for i in range(n)
        for j in range(k)
    ]
    thrust = rr.Arrows2D.columns(
        vectors=arrows.vectors_m[:, :k].reshape(-1, 2),
        origins=arrows.origins_m[:, :k].reshape(-1, 2),
        labels=labels,
    )
    arrow_style = rr.Arrows2D.from_fields(colors=list(_ARROW_COLORS[:k]), radii=[0.14])
    _send(rec, f"{root}/thrust", t, thrust.partition([k] * n), arrow_style)


def _log_flight_path(
    rec: Any,
    t: np.ndarray,
    cols: Columns,
    idx: np.ndarray,
    layout: Layout,
    style: RunStyle,
) -> None:
    """Altitude deviation against distance (static) and the aircraft's point on it."""
    import rerun as rr

    view = layout.flight
    if view is None or view.deviation not in cols:
        return
    pts = view.to_screen(np.asarray(cols["x_m"], float), np.asarray(cols[view.deviation], float))
    path = rr.LineStrips2D(
        RV.finite_runs(pts), colors=[style.color or (31, 119, 180)], radii=[-1.5]
    )
    rec.log(f"{style.prefix}/flight_path/path", path, static=True)
    point = rr.Points2D.from_fields(colors=[style.color or (214, 39, 40)], radii=[-6.0])
    positions = rr.Points2D.columns(positions=np.nan_to_num(pts[idx]))
    _send(rec, f"{style.prefix}/flight_path/aircraft", t, positions, point)


def _log_corridor_run(
    rec: Any, t: np.ndarray, cols: Columns, idx: np.ndarray, style: RunStyle
) -> None:
    """The run's flown (airspeed, tilt) path (static) and its point moving on the corridor
    (decimated to the layout's rate); their labels drawn for a recording of one run, shown
    on hover only in a comparison (the colour key names the runs)."""
    import rerun as rr

    speed = np.asarray(cols["airspeed_m_s"], float)
    tilt = np.asarray(cols["tilt_deg"], float)
    shown = not style.prefix  # the runs of a comparison sit on one another: named on hover
    flown = rr.LineStrips2D(
        RV.strips(np.stack([speed, tilt], -1)),
        colors=[style.color or (60, 60, 60)],
        radii=[-1.0],
        labels=[style.label or "flown"],
        show_labels=shown,
    )
    rec.log(f"{style.prefix}/corridor/flown", flown, static=True)
    point = rr.Points2D.from_fields(
        colors=[style.color or (214, 39, 40)],
        radii=[-7.0],
        labels=[style.label or "aircraft"],
        show_labels=shown,
    )
    positions = rr.Points2D.columns(positions=np.nan_to_num(RV.to_screen(speed[idx], tilt[idx])))
    _send(rec, f"{style.prefix}/corridor/aircraft", t, positions, point)
