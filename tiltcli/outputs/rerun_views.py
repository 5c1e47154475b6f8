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

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from tiltcli.physics.corridor import Corridor

TILT_SCALE = 1.0
"""Screen units per degree of tilt in the corridor view (one per m/s across)."""

MIN_SPAN: dict[str, float] = {
    "altitude": 1.0,
    "altitude_error": 0.05,
    "pitch": 0.2,
    "pitch_error": 0.02,
    "speed": 1.0,
    "tilt": 2.0,
    "thrust": 1000.0,
}
"""Smallest y span of each panel [its unit]: a flat signal still shows its resolution."""


@dataclass(frozen=True)
class Panel:
    """One time-series panel: its key, title (with unit) and the columns it draws."""

    key: str
    title: str
    columns: tuple[str, ...]


PANELS: tuple[Panel, ...] = (
    Panel("altitude", "Altitude [m]", ("altitude_m", "altitude_ref_m", "est_altitude_m")),
    Panel("altitude_error", "Altitude error h - h_ref [m]", ("altitude_error_m",)),
    Panel("pitch", "Pitch [deg]", ("pitch_deg", "pitch_ref_deg", "est_pitch_deg")),
    Panel("pitch_error", "Pitch error theta - theta_ref [deg]", ("pitch_error_deg",)),
    Panel("speed", "Speed [m/s]", ("airspeed_m_s", "speed_ref_m_s", "u_m_s", "est_u_m_s")),
    Panel("tilt", "Tilt [deg]", ("tilt_deg", "tilt_cmd_deg", "tilt_desired_deg")),
    Panel("thrust", "Thrust [N]", ("f1_n", "f1_max_n", "f2_n", "f2_max_n")),
)
"""The time-series panels of the default layout, top to bottom."""

DEVIATIONS: dict[str, tuple[str, str]] = {
    "altitude_error_m": ("altitude_m", "altitude_ref_m"),
    "pitch_error_deg": ("pitch_deg", "pitch_ref_deg"),
}
"""Derived series (name -> (signal, reference)): the deviation the absolute value hides."""

DEVIATION_LABELS: dict[str, str] = {
    "altitude_error_m": "altitude - reference [m]",
    "pitch_error_deg": "pitch - command [deg]",
}


def deviation_series(cols: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``signal - reference`` for each of :data:`DEVIATIONS` whose columns the run has."""
    out: dict[str, np.ndarray] = {}
    for name, (signal, ref) in DEVIATIONS.items():
        if signal in cols and ref in cols:
            out[name] = np.asarray(cols[signal], float) - np.asarray(cols[ref], float)
    return out


def panel_range(
    runs: Sequence[Mapping[str, np.ndarray]], panel: Panel, margin: float = 0.08
) -> tuple[float, float] | None:
    """The y range of ``panel`` over every run's finite values of its columns, widened by
    ``margin`` of the span each side and to at least :data:`MIN_SPAN`; None when no run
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
    span = max(hi - lo, MIN_SPAN.get(panel.key, 0.0))
    mid = 0.5 * (lo + hi)
    half = 0.5 * span * (1.0 + 2.0 * margin)
    return mid - half, mid + half


def legend_corner(
    runs: Sequence[Mapping[str, np.ndarray]], panel: Panel, y_range: tuple[float, float]
) -> str:
    """The corner of ``panel`` its legend hides the fewest samples in: the count of samples
    in each corner box (35 % of the time span by 45 % of ``y_range``), least wins; ties go
    to the right top. Names as rerun's ``Corner2D`` (``RightTop``, ...)."""
    lo, hi = y_range
    counts = {"RightTop": 0, "LeftTop": 0, "RightBottom": 0, "LeftBottom": 0}
    for cols in runs:
        t = np.asarray(cols.get("time_s", ()), float)
        if t.size < 2:
            continue
        u = (t - t[0]) / max(t[-1] - t[0], 1e-12)
        for name in panel.columns:
            if name not in cols:
                continue
            v = (np.asarray(cols[name], float) - lo) / max(hi - lo, 1e-12)
            left, right = u < 0.35, u > 0.65  # a legend box: about a third across,
            top, bottom = v > 0.55, v < 0.45  # nearly half the panel's height
            counts["RightTop"] += int(np.count_nonzero(right & top))
            counts["LeftTop"] += int(np.count_nonzero(left & top))
            counts["RightBottom"] += int(np.count_nonzero(right & bottom))
            counts["LeftBottom"] += int(np.count_nonzero(left & bottom))
    return min(counts, key=lambda corner: counts[corner])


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


LINE_COLORS: dict[str, tuple[int, int, int]] = {
    "safe_min": (44, 160, 44),
    "safe_max": (44, 160, 44),
    "stall": (214, 39, 40),
    "power": (255, 127, 14),
    "velocity": (148, 103, 189),
    "trim": (120, 120, 120),
    "schedule": (31, 119, 180),
}
"""Colours of the corridor's lines (safe edges green, stall red, power orange, ...)."""

LINE_LABELS: dict[str, str] = {
    "safe_min": "safe tilt, lowest",
    "safe_max": "safe tilt, highest",
    "stall": "stall (with margin)",
    "power": "maximum power (with margin)",
    "velocity": "velocity constraint",
    "trim": "level-flight trim",
    "schedule": "tilt schedule",
}


def corridor_view(
    corridor: Corridor,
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


def strips(line: np.ndarray) -> list[np.ndarray]:
    """The finite runs (two points or more) of a polyline [k, 2], in screen coordinates."""
    ok = np.all(np.isfinite(line), axis=1)
    out: list[np.ndarray] = []
    start = None
    for i, good in enumerate([*ok, False]):
        if good and start is None:
            start = i
        elif not good and start is not None:
            if i - start >= 2:
                out.append(to_screen(line[start:i, 0], line[start:i, 1]))
            start = None
    return out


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


def run_direction(table: Mapping[str, np.ndarray]) -> str:
    """``back`` when the run ends slower than it started by more than 1 m/s, else
    ``forward``."""
    speed = np.asarray(table.get("airspeed_m_s", ()), float)
    speed = speed[np.isfinite(speed)]
    return "back" if speed.size > 1 and speed[-1] < speed[0] - 1.0 else "forward"


def corridor_for_run(config: Any, table: Mapping[str, np.ndarray]) -> CorridorView | None:
    """The corridor of the run's direction at its starting altitude, with that direction's
    tilt schedule (``config``: a :class:`tiltcli.config.schema.Config`); None when the run
    has no airspeed and tilt columns."""
    from tiltcli.physics.corridor import compute_corridor

    if "airspeed_m_s" not in table or "tilt_deg" not in table:
        return None
    direction = run_direction(table)
    grid = config.corridor.model_copy(
        update={
            "speed_points": min(config.corridor.speed_points, VIEW_SPEED_POINTS),
            "tilt_points": min(config.corridor.tilt_points, VIEW_TILT_POINTS),
        }
    )
    coarse = config.model_copy(update={"corridor": grid})
    alt = np.asarray(table.get("altitude_m", [0.0]), float)
    altitude_m = float(np.clip(alt[0] if alt.size and np.isfinite(alt[0]) else 0.0, 0.0, 20000.0))
    cor = compute_corridor(
        coarse, altitude_m, direction="back" if direction == "back" else "forward"
    )
    sched = config.schedule
    if direction == "back":
        return corridor_view(cor, sched.back_speed_m_s, sched.back_tilt_deg, "back")
    return corridor_view(cor, sched.speed_m_s, sched.tilt_deg, "forward")
