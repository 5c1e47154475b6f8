"""What makes the rerun views readable: panel ranges from the data, legends out of the way,
deviation series, limit styles, mode marks, and the conversion corridor drawn live.

Pure numpy (no rerun import): :mod:`tiltcli.outputs.rerun_sink` turns these into entities
and the blueprint.

The corridor view draws the paper's Figure 2 plane with airspeed across [m/s] and tilt up
[deg]. rerun's 2-D views put y down (image convention), so the view's points are
``(airspeed_m_s, -tilt_deg * TILT_SCALE)``: tilt grows upwards on screen. The view has no
axes of its own, so the axes and their ticks are drawn as line strips and labelled points.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from tiltcli.outputs.split import Columns

if TYPE_CHECKING:
    from tiltcli.physics.corridor import CorridorMap

TILT_SCALE = 1.0
"""Screen units per degree of tilt in the corridor view (one per m/s across)."""


@dataclass(frozen=True)
class Panel:
    """One time-series panel: its key, title (with unit), the columns it draws and its
    smallest y span."""

    key: str
    title: str
    columns: tuple[str, ...]
    min_span: float = 0.0
    """Smallest y span [the panel's unit]: a flat signal still shows its resolution."""


PANELS: tuple[Panel, ...] = (
    Panel("altitude", "Altitude [m]", ("altitude_m", "altitude_ref_m", "est_altitude_m"), 1.0),
    Panel("altitude_error", "Altitude error h - h_ref [m]", ("altitude_error_m",), 0.1),
    Panel("pitch", "Pitch [deg]", ("pitch_deg", "pitch_ref_deg", "est_pitch_deg"), 0.2),
    Panel("pitch_error", "Pitch error theta - theta_ref [deg]", ("pitch_error_deg",), 0.02),
    Panel("speed", "Speed [m/s]", ("airspeed_m_s", "speed_ref_m_s", "u_m_s", "est_u_m_s"), 1.0),
    Panel("tilt", "Tilt [deg]", ("tilt_deg", "tilt_cmd_deg", "tilt_desired_deg"), 2.0),
    Panel("thrust", "Thrust [N]", ("f1_n", "f1_max_n", "f2_n", "f2_max_n"), 1000.0),
    Panel(
        "power",
        "Shaft power required and available [W]",
        ("f1_power_w", "f1_power_available_w", "f2_power_w", "f2_power_available_w"),
    ),
)
"""The time-series panels of the default layout, top to bottom."""

COMPARE_PANELS: tuple[Panel, ...] = (
    Panel("altitude_error", "Altitude error h - h_ref [m]", ("altitude_error_m",), 0.1),
    Panel("pitch_error", "Pitch error theta - theta_ref [deg]", ("pitch_error_deg",), 0.02),
    Panel("airspeed", "Airspeed [m/s]", ("airspeed_m_s",), 1.0),
    Panel("tilt", "Tilt [deg]", ("tilt_deg",), 2.0),
    Panel("f1", "F1 wing group thrust [N] (limit lighter)", ("f1_n", "f1_max_n"), 1000.0),
    Panel("f2", "F2 tail group thrust [N] (limit lighter)", ("f2_n", "f2_max_n"), 1000.0),
    Panel("gust", "Gust, wind forward and down [m/s]", ("gust_u_m_s", "gust_w_m_s"), 0.5),
)
"""The panels of a recording of several runs: each overlays every run in its colour (the
gust panel only when a run met a gust)."""

DEVIATIONS: dict[str, tuple[str, str]] = {
    "altitude_error_m": ("altitude_m", "altitude_ref_m"),
    "pitch_error_deg": ("pitch_deg", "pitch_ref_deg"),
}
"""Derived series (name -> (signal, reference)): the deviation the absolute value hides."""

DEVIATION_LABELS: dict[str, str] = {
    "altitude_error_m": "altitude - reference [m]",
    "pitch_error_deg": "pitch - command [deg]",
}


def deviation_series(cols: Columns) -> dict[str, np.ndarray]:
    """``signal - reference`` for each of :data:`DEVIATIONS` whose columns the run has."""
    out: dict[str, np.ndarray] = {}
    for name, (signal, ref) in DEVIATIONS.items():
        if signal in cols and ref in cols:
            out[name] = np.asarray(cols[signal], float) - np.asarray(cols[ref], float)
    return out


def panel_range(
    runs: Sequence[Columns], panel: Panel, margin: float = 0.08
) -> tuple[float, float] | None:
    """The y range of ``panel`` over every run's finite values of its columns, widened by
    ``margin`` of the span each side and to at least :attr:`Panel.min_span`; None when no run
    has a value for it."""
    lo, hi = np.inf, -np.inf
    for cols in runs:
        for name in panel.columns:
            if name in cols:
                values = np.asarray(cols[name], float)
                finite = values[np.isfinite(values)]
                if finite.size:
                    lo, hi = min(lo, float(finite.min())), max(hi, float(finite.max()))
    if not np.isfinite(lo):
        return None
    span = max(hi - lo, panel.min_span)
    mid = 0.5 * (lo + hi)
    half = 0.5 * span * (1.0 + 2.0 * margin)
    return two_labels(mid - half, mid + half)


def two_labels(lo: float, hi: float) -> tuple[float, float]:
    """``(lo, hi)`` widened, if needed, to hold two multiples of the power of ten ``D``
    that divides it into at most four. The viewer labels a time-series axis at powers of
    ten only, and only where they are far enough apart: a panel 80 px high over 0-75 m/s,
    or 299.4-300.6 m, showed the one label "0" or "300". Widened on the side that takes
    less (to the next multiple of ``D``), and never to more than twice the span: the
    data keeps at least half the panel's height. The label is kept :data:`LABEL_PAD` of
    the span inside the edge, where the viewer draws it."""
    span = hi - lo
    if not span > 0.0:
        return lo, hi
    step = 10.0 ** math.ceil(math.log10(span / 4.0))
    first, last = math.ceil(lo / step - 1e-9), math.floor(hi / step + 1e-9)
    if last > first:
        return lo, hi
    below, above = (first - 1) * step, (last + 1) * step  # the multiples just outside
    pad = LABEL_PAD * (span + step)  # the viewer draws no label on the very edge
    widened = (below - pad, hi) if lo - below < above - hi else (lo, above + pad)
    return widened if widened[1] - widened[0] <= 2.0 * span else (lo, hi)


#: room kept beyond a label the range was widened to, as a share of the span
LABEL_PAD = 0.06


def legend_corner(
    runs: Sequence[Columns],
    panel: Panel,
    y_range: tuple[float, float],
    t_end: float | None = None,
    width: float = 0.35,
) -> str:
    """The corner of ``panel`` its legend hides the fewest samples in: the count of samples
    in each corner box (``width`` of the time axis, which runs from the first sample to
    ``t_end``, default the last sample, by 45 % of ``y_range``), least wins; ties go to the
    right top. Names as rerun's ``Corner2D`` (``RightTop``, ...)."""
    lo, hi = y_range
    counts = {"RightTop": 0, "LeftTop": 0, "RightBottom": 0, "LeftBottom": 0}
    for cols in runs:
        t = np.asarray(cols.get("time_s", ()), float)
        if t.size < 2:
            continue
        end = t[-1] if t_end is None else max(t_end, t[-1])
        u = (t - t[0]) / max(end - t[0], 1e-12)
        for name in panel.columns:
            if name not in cols:
                continue
            v = (np.asarray(cols[name], float) - lo) / max(hi - lo, 1e-12)
            left, right = u < width, u > 1.0 - width  # a legend box
            top, bottom = v > 0.55, v < 0.45  # nearly half the panel's height
            counts["RightTop"] += int(np.count_nonzero(right & top))
            counts["LeftTop"] += int(np.count_nonzero(left & top))
            counts["RightBottom"] += int(np.count_nonzero(right & bottom))
            counts["LeftBottom"] += int(np.count_nonzero(left & bottom))
    return min(counts, key=lambda corner: counts[corner])


LEGEND_CHAR_PX = 7.0
LEGEND_PAD_PX = 44.0
"""A legend's width in the viewer [px]: this pad (colour dot, margins, frame) and this
much per character of its longest label (rerun's legend font; measured on a screenshot:
240 px for a 29-character label)."""
SERIES_PLOT_PX = 1000.0
"""Width of a time-series panel's plot area [px] the legend room is sized for: the
default blueprint's time-series column (3/5) of a 1800 px wide viewer, less its y axis.
In a narrower viewer a legend again covers the last samples."""
LEGEND_SHARE_MAX = 0.4
"""The most of a panel's width kept free for its legend."""


LEGEND_ROW_PX = 23.0
PANEL_FRAME_PX = 70.0
"""A time-series panel's height [px]: its title bar, time axis labels and margins, and
this much per legend entry (measured on screenshots of the web viewer)."""


def row_share(entries: int) -> float:
    """The height share of a time-series panel whose legend lists ``entries`` names (at
    least two): what the panel needs [px] for that legend to show whole. The transition's
    seven panels need about 1020 px, what a 1100 px high viewer has for them; with the
    estimator's panels too the legends are cut again."""
    return PANEL_FRAME_PX + LEGEND_ROW_PX * max(entries, 2)


def legend_share(labels: Sequence[str], plot_px: float = SERIES_PLOT_PX) -> float:
    """The share of a time-series panel's width a legend of these labels takes (0 when
    there are none), at most :data:`LEGEND_SHARE_MAX`."""
    if not labels:
        return 0.0
    width_px = LEGEND_PAD_PX + LEGEND_CHAR_PX * max(len(label) for label in labels)
    return min(LEGEND_SHARE_MAX, width_px / plot_px)


def legend_room_s(span_s: float, share: float) -> float:
    """Seconds the time axes go on past the last sample so that a legend taking ``share``
    of the panel's width sits beside the data, not on it (the data then fill ``1 -
    share`` of the width)."""
    if span_s <= 0.0 or share <= 0.0:
        return 0.0
    return span_s * share / (1.0 - share)


def lighter(color: tuple[int, int, int], amount: float = 0.55) -> tuple[int, int, int]:
    """``color`` blended towards white by ``amount`` (0 same, 1 white): limit lines."""
    r, g, b = (round(c + (255 - c) * amount) for c in color)
    return r, g, b


def mode_change_times(t: np.ndarray, modes: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Times [s] and names of the mode changes after the first sample."""
    modes = np.asarray(modes).astype(str)
    change = np.flatnonzero(modes[1:] != modes[:-1]) + 1
    return np.asarray(t, float)[change], [str(m) for m in modes[change]]


# --- the corridor view ----------------------------------------------------------------------
@dataclass(frozen=True)
class CorridorView:
    """A conversion corridor as polylines in the (airspeed [m/s], tilt [deg]) plane.

    Attributes
    ----------
    direction
        ``forward`` or ``back``: the corridor and schedule of that direction.
    lines
        Name -> polyline [k, 2] (airspeed, tilt); NaN rows split a line where a bound
        does not exist (no safe tilt at that speed, no power limit on the grid).
    speed_max_m_s, tilt_max_deg
        Extent of the drawn plane (axes).
    """

    direction: str
    lines: dict[str, np.ndarray] = field(default_factory=dict)
    speed_max_m_s: float = 100.0
    tilt_max_deg: float = 90.0


CORRIDOR_LINES: dict[str, tuple[tuple[int, int, int], str]] = {
    "safe_min": ((44, 160, 44), "safe tilt, lowest"),
    "safe_max": ((44, 160, 44), "safe tilt, highest"),
    "stall": ((214, 39, 40), "stall (with margin)"),
    "power": ((255, 127, 14), "maximum power (with margin)"),
    "velocity": ((148, 103, 189), "velocity constraint"),
    "trim": ((120, 120, 120), "level-flight trim"),
    "schedule": ((31, 119, 180), "tilt schedule"),
}
"""Colour and label of each of the corridor's lines (safe edges green, stall red, ...)."""


def corridor_view(
    corridor: CorridorMap,
    schedule_speed_m_s: Sequence[float],
    schedule_tilt_deg: Sequence[float],
    direction: str = "forward",
) -> CorridorView:
    """The lines of a corridor (paper section 4, Figure 2) and the tilt schedule of
    ``direction`` for the live corridor view."""
    c = corridor
    speed, tilt = np.asarray(c.speed_m_s, float), np.asarray(c.tilt_deg, float)

    def across_speed(values: np.ndarray) -> np.ndarray:
        return np.stack([speed, np.asarray(values, float)], -1)

    def across_tilt(values: np.ndarray) -> np.ndarray:
        return np.stack([np.asarray(values, float), tilt], -1)

    lines = {
        "safe_min": across_speed(c.tilt_min_deg),
        "safe_max": across_speed(c.tilt_max_deg),
        "stall": across_tilt(c.stall_min_speed_m_s),
        "power": across_tilt(c.power_max_speed_m_s),
        "velocity": across_tilt(c.velocity_max_speed_m_s),
        "trim": across_speed(c.trim_tilt_deg),
        "schedule": np.stack(
            [np.asarray(schedule_speed_m_s, float), np.asarray(schedule_tilt_deg, float)], -1
        ),
    }
    return CorridorView(
        direction=direction,
        lines=lines,
        speed_max_m_s=float(np.nanmax(speed)),
        tilt_max_deg=float(np.nanmax(tilt)),
    )


def to_screen(speed_m_s: np.ndarray, tilt_deg: np.ndarray) -> np.ndarray:
    """Points [k, 2] of the corridor view (y down on screen, so tilt is negated)."""
    return np.stack(
        [np.asarray(speed_m_s, float), -TILT_SCALE * np.asarray(tilt_deg, float)], axis=-1
    )


def finite_runs(points: np.ndarray) -> list[np.ndarray]:
    """The finite runs (two points or more) of a polyline [k, 2]."""
    ok = np.all(np.isfinite(points), axis=1)
    edges = np.flatnonzero(np.diff(np.r_[0, ok.astype(np.int8), 0]))
    return [points[a:b] for a, b in zip(edges[::2], edges[1::2], strict=True) if b - a >= 2]


def strips(line: np.ndarray) -> list[np.ndarray]:
    """The finite runs (two points or more) of a corridor polyline [k, 2] (airspeed,
    tilt), in screen coordinates."""
    return [to_screen(run[:, 0], run[:, 1]) for run in finite_runs(np.asarray(line, float))]


def axes(
    view: CorridorView, speed_step: float = 20.0, tilt_step: float = 30.0
) -> tuple[list[np.ndarray], np.ndarray, list[str]]:
    """Axis lines, tick positions and tick labels of the corridor view (the axes span
    every finite point of its lines)."""
    finite = [line[np.all(np.isfinite(line), axis=1)] for line in view.lines.values()]
    top = [float(f.max(axis=0)[0]) for f in finite if f.size] + [view.speed_max_m_s]
    v_max = speed_step * np.ceil(max(top) / speed_step)
    t_max = tilt_step * np.ceil(view.tilt_max_deg / tilt_step)
    lines = [
        to_screen(np.array([0.0, v_max]), np.zeros(2)),
        to_screen(np.zeros(2), np.array([0.0, t_max])),
    ]
    speeds = np.arange(0.0, v_max + 0.5 * speed_step, speed_step)
    tilts = np.arange(tilt_step, t_max + 0.5 * tilt_step, tilt_step)
    ticks = np.concatenate(
        [to_screen(speeds, np.zeros_like(speeds)), to_screen(np.zeros_like(tilts), tilts)]
    )
    labels = [f"{v:g}" for v in speeds[:-1]] + [f"{speeds[-1]:g} m/s"]
    labels += [f"{t:g} deg" for t in tilts]
    return lines, ticks, labels


VIEW_SPEED_POINTS = 41
VIEW_TILT_POINTS = 46
"""Grid of the corridor computed for the live view (at most; the config's when coarser):
the bounds are the same functions, sampled coarser than ``tiltcli corridor`` samples them
so that ``--rerun`` stays cheap."""


def run_direction(table: Columns) -> str:
    """``back`` when the run ends slower than it started by more than 1 m/s, else
    ``forward``."""
    speed = np.asarray(table.get("airspeed_m_s", ()), float)
    speed = speed[np.isfinite(speed)]
    return "back" if speed.size > 1 and speed[-1] < speed[0] - 1.0 else "forward"


def corridor_for_run(config: Any, table: Columns) -> CorridorView | None:
    """The corridor of the run's direction at its starting altitude, with that direction's
    tilt schedule (``config``: a :class:`tiltcli.config.schema.Config`); None when the run
    has no airspeed and tilt columns."""
    from tiltcli.physics.corridor import compute_corridor

    if "airspeed_m_s" not in table or "tilt_deg" not in table:
        return None
    direction = run_direction(table)
    grid = {
        "speed_points": min(config.corridor.speed_points, VIEW_SPEED_POINTS),
        "tilt_points": min(config.corridor.tilt_points, VIEW_TILT_POINTS),
    }
    coarse = config.model_copy(update={"corridor": config.corridor.model_copy(update=grid)})
    back = direction == "back"
    cor = compute_corridor(coarse, start_altitude_m(table), direction="back" if back else "forward")
    sched = config.schedule
    if back:
        return corridor_view(cor, sched.back_speed_m_s, sched.back_tilt_deg, "back")
    return corridor_view(cor, sched.speed_m_s, sched.tilt_deg, "forward")


def start_altitude_m(table: Columns) -> float:
    """The run's first altitude [m] within the atmosphere's 0-20 km (0 when unknown)."""
    alt = np.asarray(table.get("altitude_m", [0.0]), float)
    return float(np.clip(alt[0] if alt.size and np.isfinite(alt[0]) else 0.0, 0.0, 20000.0))


# --- the side view and the flight path -------------------------------------------------------
PITCH_FACTORS = (1, 2, 5, 10, 20, 50, 100, 200)
"""Factors the side view may draw the pitch attitude with."""
PITCH_VISIBLE_DEG = 3.0
"""A run whose pitch reaches this [deg] is drawn at its true attitude."""
PITCH_DRAWN_MAX_DEG = 10.0
"""Otherwise the largest factor of :data:`PITCH_FACTORS` that keeps the drawn peak within
this [deg]."""


def pitch_exaggeration(runs: Sequence[Columns]) -> int:
    """The factor the side view draws the pitch with: 1 when the peak |pitch| of the runs
    reaches :data:`PITCH_VISIBLE_DEG` (or is 0 or unknown), else the largest of
    :data:`PITCH_FACTORS` that keeps the drawn peak within :data:`PITCH_DRAWN_MAX_DEG`
    (stated in the panel's title)."""
    peak = 0.0
    for cols in runs:
        pitch = np.asarray(cols.get("pitch_deg", ()), float)
        pitch = pitch[np.isfinite(pitch)]
        if pitch.size:
            peak = max(peak, float(np.max(np.abs(pitch))))
    if peak <= 0.0 or peak >= PITCH_VISIBLE_DEG:
        return 1
    return max(k for k in PITCH_FACTORS if k == 1 or k * peak <= PITCH_DRAWN_MAX_DEG)


def side_view_bounds(geometry: Any) -> tuple[list[float], list[float]]:
    """x and y ranges (screen, y down) that the aircraft and its arrows fill: the fuselage
    length across, the longest arrow (:data:`tiltcli.outputs.geometry.ARROW_AT_LIMIT_M`)
    above the pivots."""
    from tiltcli.outputs.geometry import ARROW_AT_LIMIT_M

    half = 0.5 * geometry.fuselage_length_m + 0.8
    top = ARROW_AT_LIMIT_M + abs(min(geometry.wing_pivot_z_m, geometry.tail_pivot_z_m)) + 0.6
    return [-half, half], [-top, 0.5 * geometry.fuselage_height_m + 1.2]


def side_view_title(pitch_scale: float) -> str:
    """The side view's title: what is exaggerated and what the arrows are scaled to."""
    pitch = "true pitch" if pitch_scale == 1 else f"pitch drawn x{pitch_scale:g} (too small to see)"
    return f"Side view ({pitch}); arrows: F1, F2 to their limits (faint), lift to the weight"


FLIGHT_PATH_WIDTH = 100.0
FLIGHT_PATH_HEIGHT = 36.0
"""Screen size of the flight-path plane: distance across, altitude deviation up."""


@dataclass(frozen=True)
class FlightPathView:
    """The flight-path panel: altitude deviation [m] (up) against distance flown [m]
    (across), each axis scaled to fill the panel (the vertical exaggeration is stated).

    Attributes
    ----------
    x_range_m, y_range_m
        Distance and altitude-deviation ranges drawn.
    deviation
        The column drawn up: ``altitude_error_m`` (altitude - reference).
    """

    x_range_m: tuple[float, float]
    y_range_m: tuple[float, float]
    deviation: str = "altitude_error_m"

    @property
    def exaggeration(self) -> float:
        """Vertical scale over horizontal scale."""
        x_scale = FLIGHT_PATH_WIDTH / (self.x_range_m[1] - self.x_range_m[0])
        y_scale = FLIGHT_PATH_HEIGHT / (self.y_range_m[1] - self.y_range_m[0])
        return y_scale / x_scale

    def to_screen(self, x_m: np.ndarray, dev_m: np.ndarray) -> np.ndarray:
        """Points [k, 2] of the panel (y down: the deviation is negated)."""
        (x0, x1), (y0, y1) = self.x_range_m, self.y_range_m
        x = (np.asarray(x_m, float) - x0) * FLIGHT_PATH_WIDTH / (x1 - x0)
        y = -(np.asarray(dev_m, float) - y0) * FLIGHT_PATH_HEIGHT / (y1 - y0)
        return np.stack([x, y], axis=-1)

    @property
    def title(self) -> str:
        return (
            "Flight path: altitude - reference [m] up, distance [m] across "
            f"(vertical x{self.exaggeration:,.0f})"
        )


def flight_path_view(runs: Sequence[Columns]) -> FlightPathView | None:
    """The flight-path panel of these runs (every run's distance, the altitude-error
    panel's range); None without ``x_m`` or an altitude deviation."""
    devs = [{**c, **deviation_series(c)} for c in runs]
    y = panel_range(devs, PANELS[1])
    xs = [np.asarray(c["x_m"], float) for c in runs if "x_m" in c]
    xs = [x[np.isfinite(x)] for x in xs]
    xs = [x for x in xs if x.size]
    if y is None or not xs:
        return None
    lo, hi = min(float(x.min()) for x in xs), max(float(x.max()) for x in xs)
    return FlightPathView((lo, hi if hi > lo else lo + 1.0), y)


def nice_step(span: float, count: int = 5) -> float:
    """A 1, 2 or 5 times a power of ten step giving about ``count`` ticks over ``span``."""
    raw = max(span, 1e-12) / count
    base = 10.0 ** np.floor(np.log10(raw))
    return float(next(k * base for k in (1.0, 2.0, 5.0, 10.0) if k * base >= raw))


def flight_path_axes(view: FlightPathView) -> tuple[list[np.ndarray], np.ndarray, list[str]]:
    """Axis lines, tick positions and tick labels of the flight-path panel (the distance
    axis at zero deviation, the deviation axis at the start)."""
    (x0, x1), (y0, y1) = view.x_range_m, view.y_range_m
    x_step, y_step = nice_step(x1 - x0), nice_step(y1 - y0, 4)
    xt = np.arange(np.ceil(x0 / x_step) * x_step, x1 + 1e-9, x_step)
    yt = np.arange(np.ceil(y0 / y_step) * y_step, y1 + 1e-9, y_step)
    zero = min(max(0.0, y0), y1)
    lines = [
        view.to_screen(np.array([x0, x1]), np.full(2, zero)),
        view.to_screen(np.full(2, x0), np.array([y0, y1])),
    ]
    ticks = np.concatenate(
        [view.to_screen(xt, np.full(xt.shape, zero)), view.to_screen(np.full(yt.shape, x0), yt)]
    )
    labels = [f"{v:g}" for v in xt[:-1]] + [f"{xt[-1]:g} m"] if xt.size else []
    labels += [f"{v:+.3g} m" if v else "0" for v in yt]
    return lines, ticks, labels


# --- fault and estimator runs ------------------------------------------------------------------
@dataclass(frozen=True)
class Event:
    """An instant marked on every time axis: a failure or its detection."""

    time_s: float
    kind: str  # "failure" or "detection"
    text: str


EVENT_STYLE: dict[str, tuple[tuple[int, int, int], str]] = {
    "failure": ((214, 39, 40), "cross"),
    "detection": ((255, 127, 14), "diamond"),
}
"""Colour and marker of each kind of event."""


def _field(item: Any, name: str, default: Any = None) -> Any:
    if isinstance(item, Mapping):
        return item.get(name, default)
    return getattr(item, name, default)


def fault_events(faults: Sequence[Any] | None) -> list[Event]:
    """The failure instant and its detection (``time_s`` + ``detection_delay_s``) of each
    fault (a ``[[scenario.faults]]`` entry, a :class:`tiltcli.sim.faults.Fault` or its
    ``run.json`` dict)."""
    out: list[Event] = []
    for f in faults or ():
        at = _field(f, "time_s")
        if not isinstance(at, int | float) or not np.isfinite(at):
            continue
        unit = str(_field(f, "unit", "unit"))
        delay = _field(f, "detection_delay_s", 0.0)
        delay = float(delay) if isinstance(delay, int | float) else 0.0
        out.append(Event(float(at), "failure", f"failure: {unit} at {float(at):g} s"))
        out.append(
            Event(float(at) + delay, "detection", f"detected: {unit} at {float(at) + delay:g} s")
        )
    return out


ESTIMATE_ERRORS: dict[str, tuple[str, str]] = {
    "est_error_altitude_m": ("est_altitude_m", "altitude_m"),
    "est_error_pitch_deg": ("est_pitch_deg", "pitch_deg"),
    "est_error_u_m_s": ("est_u_m_s", "u_m_s"),
    "est_error_airspeed_m_s": ("est_airspeed_m_s", "airspeed_m_s"),
}
"""Estimate minus truth (name -> (estimate, truth)) for the estimator panels."""

SIGMA_PREFIX = "est_sigma_"
"""A column ``est_sigma_<truth name>`` (the filter's 1-sigma of that estimate, recorded by
every estimator run: :func:`tiltcli.sim.columns.estimate_columns`) is drawn as a +-sigma
band around the estimate error."""


def _with_band(*names: str) -> tuple[str, ...]:
    bands = ("", "_plus_sigma", "_minus_sigma", "_plus_3sigma", "_minus_3sigma")
    return tuple(n + b for n in names for b in bands)


ESTIMATE_PANELS: tuple[Panel, ...] = (
    Panel(
        "est_altitude", "Estimate - truth, altitude [m]", _with_band("est_error_altitude_m"), 5e-2
    ),
    Panel("est_pitch", "Estimate - truth, pitch [deg]", _with_band("est_error_pitch_deg"), 0.02),
    Panel(
        "est_speed",
        "Estimate - truth, speed [m/s]",
        _with_band("est_error_u_m_s", "est_error_airspeed_m_s"),
        0.05,
    ),
)
"""The estimator panels (with the +-sigma band lines, drawn when a run records sigma)."""


def estimate_series(cols: Columns) -> dict[str, np.ndarray]:
    """Estimate - truth for each of :data:`ESTIMATE_ERRORS` the run has, and the +-sigma
    band lines (``<error>_plus_sigma`` / ``_minus_sigma``) where a sigma column exists."""
    out: dict[str, np.ndarray] = {}
    for name, (est, truth) in ESTIMATE_ERRORS.items():
        if est in cols and truth in cols:
            out[name] = np.asarray(cols[est], float) - np.asarray(cols[truth], float)
            sigma = cols.get(SIGMA_PREFIX + truth)
            if sigma is not None:
                s = np.asarray(sigma, float)
                out[name + "_plus_sigma"] = s
                out[name + "_minus_sigma"] = -s
                out[name + "_plus_3sigma"], out[name + "_minus_3sigma"] = 3.0 * s, -3.0 * s
    return out
