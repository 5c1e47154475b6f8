"""Send a run to rerun: time series, a default blueprint and a moving side view.

The API takes the time series as a mapping of column name to array (the names of
the run directory contract, see :mod:`tiltcli.outputs.rundir`), so a simulation
can log what it holds in memory: :func:`log_run` takes contract columns (a ``run``
column or (n_runs, n_samples) batch arrays), :func:`log_tables` one table per run
(runs may differ in length), and :func:`log_run_dir` reads a run directory.

Each batch run becomes its own recording (``rr.RecordingStream("tiltcli",
recording_id=<uuid4>)``, never ``rr.init``), all under the same application id,
so the viewer lists them side by side and a user can scrub through a Monte Carlo
campaign. Scalar series go out whole with ``send_columns``; the aircraft side
view is decimated (10 Hz by default) and also sent as columns.

Entity layout (units in the names)::

    /state/altitude_m, /state/pitch_deg, /state/airspeed_m_s, /state/tilt_deg, ...
    /reference/altitude_ref_m, /reference/pitch_ref_deg, /reference/speed_ref_m_s
    /control/tilt_cmd_deg, /control/tilt_desired_deg
    /thrust/f1_n, /thrust/f1_max_n, /thrust/f2_n, /thrust/f2_max_n
    /mode            text log, one row per mode change
    /mode/code       scalar: 0 helicopter, 1 transition, 2 aeroplane
    /gust/<name>     gust_<name> columns
    /estimate/<name> est_<name> columns
    /other/<name>    any other numeric column
    /aircraft        Transform3D: the CG position (x_m, z_m = -altitude_m) per frame
    /aircraft/...    fuselage, wing, tail, nacelles and rotors, thrust arrows
    /flight_path     the whole flown path (static)

The 2-D views use rerun's image convention (y down), which is exactly the
paper's earth frame (X forward, Z down): altitude grows upwards on screen.

rerun is imported lazily inside the functions.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import sys
import time
import uuid
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal
from urllib.parse import urlsplit

import numpy as np

from tiltcli.outputs import rerun_views as RV
from tiltcli.outputs.geometry import (
    AircraftGeometry,
    SideView,
    default_geometry,
    geometry_for_run,
    side_view,
    side_view_at,
)
from tiltcli.outputs.split import split_runs
from tiltcli.sim import columns as columns_table

__all__ = [
    "AircraftGeometry",
    "RerunResult",
    "RerunUnavailable",
    "SideView",
    "default_blueprint",
    "entity_path",
    "log_run",
    "log_run_dir",
    "log_tables",
    "side_view",
    "split_runs",
]

SinkMode = Literal["spawn", "save", "connect", "serve"]
"""Where the recording goes: a spawned viewer, an .rrd file, a running viewer, or a server."""

DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
"""Default gRPC proxy of a rerun viewer (``connect``) or of our server (``serve``)."""

APPLICATION_ID = "tiltcli"

MODE_CODES: dict[str, int] = {"helicopter": 0, "transition": 1, "aeroplane": 2}
"""Scalar code logged at ``/mode/code`` for each flight mode."""

_PROBE_TIMEOUT_S = 1.0


class RerunUnavailable(RuntimeError):  # noqa: N818 - the name callers catch
    """The rerun sink asked for cannot be reached (no display, nobody listening, ...).

    Callers print the message and carry on: a missing viewer never fails a run.
    """


def entity_path(column: str) -> str | None:
    """Entity path of a scalar column: the rerun path of the table of columns
    (:func:`tiltcli.sim.columns.entity_path`), ``/other/<name>`` for a numeric column the
    table does not know, None for ``run``, ``time_s`` and ``mode``."""
    if column in ("run", "time_s", "mode"):
        return None
    if column in RV.DEVIATIONS:
        return f"/deviation/{column}"
    return columns_table.entity_path(column) or f"/other/{column}"


_SERIES_COLORS: dict[str, tuple[int, int, int]] = {
    "altitude_m": (31, 119, 180),
    "altitude_ref_m": (60, 60, 60),
    "pitch_deg": (31, 119, 180),
    "pitch_ref_deg": (60, 60, 60),
    "airspeed_m_s": (31, 119, 180),
    "speed_ref_m_s": (60, 60, 60),
    "u_m_s": (148, 103, 189),
    "tilt_deg": (31, 119, 180),
    "tilt_cmd_deg": (255, 127, 14),
    "tilt_desired_deg": (44, 160, 44),
    "f1_n": (31, 119, 180),
    "f1_max_n": RV.lighter((31, 119, 180)),
    "f2_n": (214, 39, 40),
    "f2_max_n": RV.lighter((214, 39, 40)),
    "altitude_error_m": (31, 119, 180),
    "pitch_error_deg": (31, 119, 180),
}
"""Line colours of the series in the viewer (labels and units come from the table)."""


def series_label(column: str) -> str:
    """``description [unit]`` of a column from the table of columns (or of a deviation
    series), else its name."""
    col = columns_table.ALL_BY_NAME.get(column)
    if col is not None:
        return col.label
    return RV.DEVIATION_LABELS.get(column, column)


def panel_columns(
    runs: Sequence[tuple[str, Mapping[str, np.ndarray]]], column_names: Sequence[str]
) -> list[str]:
    """The columns the layout should make panels for: a gust column only if some run met
    a gust (tables always carry them, zero in calm air)."""
    return [
        c
        for c in column_names
        if not c.startswith("gust_")
        or any(np.any(np.asarray(cols.get(c, 0.0), float) != 0.0) for _, cols in runs)
    ]


def default_blueprint(
    columns: Sequence[str] = (),
    *,
    ranges: Mapping[str, tuple[float, float]] | None = None,
    corners: Mapping[str, str] | None = None,
    corridor: RV.CorridorView | None = None,
    time_span_s: tuple[float, float] | None = None,
) -> Any:
    """The default rerun layout: time series on the left (:data:`RV.PANELS`, each with its
    unit, a y range from the data and its legend in the emptiest corner), the live
    corridor, side views and mode log on the right.

    Parameters
    ----------
    columns
        Column names of the run; gust and estimate views are added when present.
    ranges, corners
        Per panel key: the y range and the legend corner (see :func:`_panel_layout`).
    corridor
        The corridor drawn in the live corridor view (no such view when None).
    time_span_s
        The time axis every panel opens on (the whole run); the viewer's own window
        when None.

    Returns
    -------
    rerun.blueprint.Blueprint
    """
    import rerun.blueprint as rrb

    ranges, corners = ranges or {}, corners or {}
    axis_x = None
    if time_span_s is not None:
        import rerun as rr

        start, end = (rr.TimeRangeBoundary.absolute(seconds=v) for v in time_span_s)
        axis_x = rrb.TimeAxis(view_range=rr.TimeRange(start=start, end=end))

    def view(panel: RV.Panel) -> Any:
        paths = [p for p in (entity_path(n) for n in panel.columns) if p is not None]
        if panel.key == "tilt":
            paths.append("/control/**")
        paths.append(f"/mode_marks/{panel.key}")
        axis = ranges.get(panel.key)
        return rrb.TimeSeriesView(
            name=panel.title,
            origin="/",
            contents=paths,
            axis_x=axis_x,
            axis_y=rrb.ScalarAxis(range=axis, zoom_lock=False) if axis else None,
            plot_legend=rrb.PlotLegend(
                corner=corners.get(panel.key, "RightTop"),  # type: ignore[arg-type]
                visible=True,
            ),
        )

    series = [view(panel) for panel in RV.PANELS]
    if any(c.startswith("gust_") for c in columns):
        series.append(rrb.TimeSeriesView(name="Gust [m/s]", origin="/gust"))
    side: list[Any] = []
    if corridor is not None:
        v_max, t_max = corridor.speed_max_m_s, corridor.tilt_max_deg
        side.append(
            rrb.Spatial2DView(
                name=f"Corridor ({corridor.direction}): airspeed [m/s] across, tilt [deg] up",
                origin="/corridor",
                visual_bounds=rrb.VisualBounds2D(
                    x_range=[-12.0, v_max + 6.0], y_range=[-RV.TILT_SCALE * t_max - 12.0, 8.0]
                ),
            )
        )
    side += [
        rrb.Spatial2DView(
            name="Side view (follows the aircraft)",
            origin="/aircraft",
            contents=["/aircraft/**", "/flight_path/**"],
            visual_bounds=rrb.VisualBounds2D(x_range=[-22.0, 22.0], y_range=[-16.0, 12.0]),
        ),
        rrb.TextLogView(name="Mode", origin="/mode"),
    ]
    if any(c.startswith("est_") for c in columns):
        side.append(rrb.TimeSeriesView(name="Estimates", origin="/estimate"))
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(*series), rrb.Vertical(*side), column_shares=[3, 2]),
        collapse_panels=True,
    )


def _panel_layout(
    tables: Sequence[Mapping[str, np.ndarray]],
) -> tuple[dict[str, tuple[float, float]], dict[str, str]]:
    """Each panel's y range (over every run, :func:`RV.panel_range`) and legend corner."""
    ranges: dict[str, tuple[float, float]] = {}
    corners: dict[str, str] = {}
    for panel in RV.PANELS:
        y = RV.panel_range(tables, panel)
        if y is not None:
            ranges[panel.key] = y
            corners[panel.key] = RV.legend_corner(tables, panel, y)
    return ranges, corners


def _decimation_indices(time_s: np.ndarray, rate_hz: float) -> np.ndarray:
    """Indices of samples on a ``rate_hz`` grid, always including the last sample."""
    n = time_s.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    if n > 1:
        dt_s = float(np.median(np.diff(time_s)))
        step = max(1, round(1.0 / (rate_hz * dt_s))) if dt_s > 0 else 1
    else:
        step = 1
    idx = np.arange(0, n, step, dtype=np.int64)
    if idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return idx


def _log_one_run(
    rec: Any,
    cols: Mapping[str, np.ndarray],
    geometry: AircraftGeometry,
    aircraft_rate_hz: float,
    ranges: Mapping[str, tuple[float, float]] | None = None,
    corridor: RV.CorridorView | None = None,
) -> None:
    """Send one run's columns (and its deviation series) to an open recording stream;
    the mode changes marked in each panel of ``ranges``, the corridor view if given."""
    import rerun as rr

    cols = {**cols, **RV.deviation_series(cols)}
    t = np.asarray(cols["time_s"], dtype=np.float64)
    time_col = rr.TimeColumn("sim_time", duration=t)
    for name, values in cols.items():
        path = entity_path(name)
        if path is None:
            continue
        arr = np.asarray(values)
        if arr.dtype.kind not in "fiub":
            continue
        rec.send_columns(
            path, indexes=[time_col], columns=rr.Scalars.columns(scalars=arr.astype(np.float64))
        )
        color = _SERIES_COLORS.get(name, (127, 127, 127))
        style: dict[str, Any] = {"names": series_label(name), "colors": [color]}
        if name.endswith("_max_n"):
            style["widths"] = 1.0
        rec.log(path, rr.SeriesLines(**style), static=True)

    if "mode" in cols:
        _log_modes(rec, t, np.asarray(cols["mode"]).astype(str))
        _log_mode_marks(rec, t, np.asarray(cols["mode"]), ranges or {})
    needed = ("x_m", "altitude_m", "pitch_deg", "tilt_deg")
    if all(k in cols for k in needed):
        _log_side_view(rec, t, cols, geometry, aircraft_rate_hz)
    if corridor is not None and "airspeed_m_s" in cols and "tilt_deg" in cols:
        _log_corridor(rec, t, cols, corridor, aircraft_rate_hz)


def _log_mode_marks(
    rec: Any, t: np.ndarray, modes: np.ndarray, ranges: Mapping[str, tuple[float, float]]
) -> None:
    """A marker at each mode change near the bottom of every panel (its time axis)."""
    import rerun as rr

    times, names = RV.mode_change_times(t, modes)
    if times.size == 0:
        return
    for key, (lo, hi) in ranges.items():
        path = f"/mode_marks/{key}"
        rec.send_columns(
            path,
            indexes=[rr.TimeColumn("sim_time", duration=times)],
            columns=rr.Scalars.columns(scalars=np.full(times.shape, lo + 0.04 * (hi - lo))),
        )
        rec.log(
            path,
            rr.SeriesPoints(
                names="mode change (" + ", ".join(names) + ")",
                colors=[(90, 90, 90)],
                markers=["down"],
                marker_sizes=[6.0],
            ),
            static=True,
        )


def _log_corridor(
    rec: Any,
    t: np.ndarray,
    cols: Mapping[str, np.ndarray],
    corridor: RV.CorridorView,
    rate_hz: float,
) -> None:
    """The corridor's lines, axes and the flown path (static), and the aircraft's
    (airspeed, tilt) point moving on it (decimated to ``rate_hz``)."""
    import rerun as rr

    for name, line in corridor.lines.items():
        rec.log(
            f"/corridor/{name}",
            rr.LineStrips2D(
                RV.strips(line),
                colors=[RV.LINE_COLORS[name]],
                radii=[-2.5 if name == "schedule" else -1.5],
                labels=[RV.LINE_LABELS[name]],
                show_labels=False,
            ),
            static=True,
        )
    axis_lines, ticks, labels = RV.axes(corridor)
    rec.log(
        "/corridor/axes", rr.LineStrips2D(axis_lines, colors=[(0, 0, 0)], radii=[-1.0]), static=True
    )
    rec.log(
        "/corridor/axes/ticks",
        rr.Points2D(ticks, labels=labels, show_labels=True, colors=[(0, 0, 0)], radii=[-3.0]),
        static=True,
    )
    speed = np.asarray(cols["airspeed_m_s"], float)
    tilt = np.asarray(cols["tilt_deg"], float)
    flown = np.stack([speed, tilt], -1)
    rec.log(
        "/corridor/flown",
        rr.LineStrips2D(RV.strips(flown), colors=[(60, 60, 60)], radii=[-1.0], labels=["flown"]),
        static=True,
    )
    idx = _decimation_indices(t, rate_hz)
    rec.send_columns(
        "/corridor/aircraft",
        indexes=[rr.TimeColumn("sim_time", duration=t[idx])],
        columns=rr.Points2D.columns(positions=np.nan_to_num(RV.to_screen(speed[idx], tilt[idx]))),
    )
    rec.log(
        "/corridor/aircraft",
        rr.Points2D.from_fields(colors=[(214, 39, 40)], radii=[-7.0], labels=["aircraft"]),
        static=True,
    )


def _log_modes(rec: Any, t: np.ndarray, modes: np.ndarray) -> None:
    """The mode changes as a text log, and the mode code as a scalar series."""
    import rerun as rr

    change = np.flatnonzero(np.r_[True, modes[1:] != modes[:-1]])
    rec.send_columns(
        "/mode",
        indexes=[rr.TimeColumn("sim_time", duration=t[change])],
        columns=rr.TextLog.columns(
            text=[f"mode: {m}" for m in modes[change]], level=["INFO"] * change.shape[0]
        ),
    )
    codes = np.array([MODE_CODES.get(m, -1) for m in modes], dtype=np.float64)
    rec.send_columns(
        "/mode/code",
        indexes=[rr.TimeColumn("sim_time", duration=t)],
        columns=rr.Scalars.columns(scalars=codes),
    )
    rec.log(
        "/mode/code",
        rr.SeriesLines(names="mode (0 heli, 1 transition, 2 aeroplane)", colors=[(90, 90, 90)]),
        static=True,
    )


def _log_side_view(
    rec: Any,
    t: np.ndarray,
    cols: Mapping[str, np.ndarray],
    geometry: AircraftGeometry,
    aircraft_rate_hz: float,
) -> None:
    """The flown path (static) and the moving aircraft, decimated to ``aircraft_rate_hz``."""
    import rerun as rr

    x_m = np.asarray(cols["x_m"], dtype=np.float64)
    z_m = -np.asarray(cols["altitude_m"], dtype=np.float64)
    ok = np.isfinite(x_m) & np.isfinite(z_m)
    rec.log(
        "/flight_path",
        rr.LineStrips2D(
            [np.stack([x_m[ok], z_m[ok]], axis=-1)], colors=[(150, 150, 150)], radii=[-1.0]
        ),
        static=True,
    )
    idx = _decimation_indices(t, aircraft_rate_hz)
    view = side_view_at(cols, idx, geometry)
    frames = [rr.TimeColumn("sim_time", duration=t[idx])]
    n = idx.shape[0]
    translation = np.stack([x_m[idx], z_m[idx], np.zeros(n)], axis=-1)
    rec.send_columns(
        "/aircraft",
        indexes=frames,
        columns=rr.Transform3D.columns(translation=np.nan_to_num(translation)),
    )
    colors = {
        "fuselage": (40, 40, 40),
        "wing": (40, 40, 40),
        "tail": (40, 40, 40),
        "nacelle_wing": (31, 119, 180),
        "nacelle_tail": (214, 39, 40),
    }
    for name, outlines in view.strips.items():
        per_frame = [o for i in range(n) for o in (outline[i] for outline in outlines)]
        rec.send_columns(
            f"/aircraft/{name}",
            indexes=frames,
            columns=rr.LineStrips2D.columns(strips=per_frame).partition([len(outlines)] * n),
        )
        rec.log(
            f"/aircraft/{name}",
            rr.LineStrips2D.from_fields(colors=[colors[name]], radii=[-1.5]),
            static=True,
        )
    rec.send_columns(
        "/aircraft/thrust",
        indexes=frames,
        columns=rr.Arrows2D.columns(
            vectors=view.arrow_vectors_m.reshape(-1, 2),
            origins=view.arrow_origins_m.reshape(-1, 2),
        ).partition([2] * n),
    )
    rec.log(
        "/aircraft/thrust",
        rr.Arrows2D.from_fields(
            colors=[(31, 119, 180), (214, 39, 40)], labels=["F1", "F2"], radii=[0.12]
        ),
        static=True,
    )


# --------------------------------------------------------------------------------------
# Sinks
# --------------------------------------------------------------------------------------


def _host_port(url: str) -> tuple[str, int]:
    parts = urlsplit(url)
    if not parts.hostname:
        raise RerunUnavailable(f"rerun: cannot read a host from URL {url!r}")
    try:
        port = parts.port
    except ValueError as exc:
        raise RerunUnavailable(f"rerun: bad port in URL {url!r}") from exc
    if port is None:
        port = 443 if parts.scheme.endswith("https") else 9876
    return parts.hostname, port


def port_open(host: str, port: int, timeout_s: float = _PROBE_TIMEOUT_S) -> bool:
    """Whether something accepts TCP connections on ``host:port`` (within ``timeout_s``)."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


_H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"
"""HTTP/2 client connection preface and an empty SETTINGS frame (RFC 9113 3.4)."""
HANDSHAKE_TIMEOUT_S = 3.0
"""How long a viewer has to answer the gRPC (HTTP/2) handshake before it is given up."""


def viewer_answers(host: str, port: int, timeout_s: float = HANDSHAKE_TIMEOUT_S) -> str | None:
    """Whether a gRPC server (a rerun viewer's proxy) answers on ``host:port``: the HTTP/2
    connection preface is sent and its SETTINGS frame awaited for ``timeout_s`` (a rerun
    viewer answers within milliseconds). Returns None when it answers, else why not: a
    port that accepts but never answers would otherwise take the recording into a stream
    that never drains, and rerun waits for it without end when the stream is closed."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            sock.settimeout(timeout_s)
            sock.sendall(_H2_PREFACE)
            deadline = time.monotonic() + timeout_s
            head = b""
            while len(head) < 9:
                sock.settimeout(max(0.01, deadline - time.monotonic()))
                chunk = sock.recv(9 - len(head))
                if not chunk:
                    return "closed the connection without answering"
                head += chunk
    except TimeoutError:
        return f"accepted the connection but did not answer within {timeout_s:g} s"
    except OSError as exc:
        return f"cannot be reached ({exc.strerror or exc.__class__.__name__})"
    if head[3] != 0x04:  # the server's first frame must be SETTINGS
        return "answered, but not as a gRPC (HTTP/2) server"
    return None


def _disconnect_all(streams: Sequence[Any], timeout_s: float) -> str | None:
    """Close every stream (this is when rerun sends what is still buffered), giving up
    after ``timeout_s``: a viewer that stops reading would keep ``disconnect`` (and
    rerun's own exit handler) waiting for ever. Returns None, or why it gave up."""
    import threading

    def close() -> None:
        for rec in streams:
            with contextlib.suppress(Exception):
                rec.disconnect()

    worker = threading.Thread(target=close, name="rerun-disconnect", daemon=True)
    worker.start()
    worker.join(timeout_s)
    if not worker.is_alive():
        return None
    import rerun as rr

    rr.unregister_shutdown()  # its flush at exit would wait on the same stalled stream
    global STALLED
    STALLED = True
    return f"the viewer did not take the recording within {timeout_s:g} s"


def find_rerun_executable() -> str | None:
    """The ``rerun`` executable next to ``sys.executable`` or on PATH, if any."""
    name = "rerun.exe" if sys.platform == "win32" else "rerun"
    beside = Path(sys.executable).parent / name
    if beside.is_file() and os.access(beside, os.X_OK):
        return str(beside)
    return shutil.which("rerun")


@dataclass
class RerunResult:
    """What :func:`log_run` did.

    Attributes
    ----------
    mode
        The sink used.
    recording_ids
        One per run, in run order.
    paths
        Files written (``save``).
    url
        The gRPC URL that got the data (``connect``, ``spawn``, ``serve``).
    streams
        Streams still open: only in ``serve`` mode, where the in-process server
        lives as long as they do. Call :meth:`close` when done serving.
    """

    mode: SinkMode
    recording_ids: list[str]
    paths: list[Path] = field(default_factory=list)
    url: str | None = None
    streams: list[Any] = field(default_factory=list, repr=False)

    def close(self, timeout_s: float = 5.0) -> None:
        """Flush and disconnect any stream still open (stops a ``serve`` server)."""
        for rec in self.streams:
            with contextlib.suppress(RuntimeError):
                rec.flush(timeout_sec=timeout_s)
            rec.disconnect()
        self.streams.clear()

    def __enter__(self) -> RerunResult:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _check_sink(
    mode: SinkMode, url: str | None, timeout_s: float = HANDSHAKE_TIMEOUT_S
) -> tuple[str | None, str | None]:
    """Fail fast, before any data is buffered. Returns (url, executable)."""
    if mode == "spawn":
        if not (
            os.environ.get("DISPLAY")
            or os.environ.get("WAYLAND_DISPLAY")
            or sys.platform in ("darwin", "win32")
        ):
            raise RerunUnavailable(
                "rerun: cannot spawn a viewer: no display (DISPLAY and WAYLAND_DISPLAY are unset); "
                "save the recording to a file and open it later, or use serve/connect"
            )
        exe = find_rerun_executable()
        if exe is None:
            raise RerunUnavailable(
                "rerun: cannot spawn a viewer: no 'rerun' executable found "
                "next to the Python interpreter or on PATH"
            )
        return url or DEFAULT_URL, exe
    if mode == "connect":
        target = url or DEFAULT_URL
        host, port = _host_port(target)
        if not port_open(host, port):
            raise RerunUnavailable(
                f"rerun: no viewer listening at {target} (start a viewer with `rerun`, "
                "or save the recording to a file instead)"
            )
        if not urlsplit(target).scheme.endswith("https"):  # h2c: the handshake can be tried
            why = viewer_answers(host, port, min(timeout_s, HANDSHAKE_TIMEOUT_S))
            if why is not None:
                raise RerunUnavailable(f"rerun: the viewer at {target} {why}; nothing was sent")
        return target, None
    if mode == "serve":
        target = url or DEFAULT_URL
        host, port = _host_port(target)
        if port_open("127.0.0.1", port, timeout_s=0.3):
            raise RerunUnavailable(f"rerun: cannot serve on port {port}: it is already in use")
        return target, None
    if mode == "save":
        return None, None
    raise ValueError(f"unknown rerun sink {mode!r} (expected spawn, save, connect or serve)")


def _save_paths(n_runs: int, save_path: Path | None, run_dir: Path | None) -> list[Path]:
    if save_path is None:
        if run_dir is None:
            raise ValueError("rerun save needs save_path or run_dir")
        save_path = Path(run_dir) / "run.rrd"
    save_path = Path(save_path)
    if not save_path.parent.is_dir():
        raise ValueError(f"cannot save the recording: folder {save_path.parent} does not exist")
    if n_runs == 1:
        return [save_path]
    return [
        save_path.with_name(f"{save_path.stem}-{k:03d}{save_path.suffix}") for k in range(n_runs)
    ]


def log_run(
    columns: Mapping[str, np.ndarray],
    *,
    mode: SinkMode,
    url: str | None = None,
    save_path: Path | None = None,
    run_dir: Path | None = None,
    labels: Sequence[str] | Mapping[int, str] | None = None,
    name: str | None = None,
    geometry: AircraftGeometry | None = None,
    aircraft_rate_hz: float = 10.0,
    flush_timeout_s: float = 10.0,
    serve_block: bool = False,
    corridor: RV.CorridorView | None = None,
) -> RerunResult:
    """Log one or several runs (one recording each) to a rerun sink.

    Parameters
    ----------
    columns
        Column name -> array, names as in ``timeseries.csv``. 1-D columns with a
        ``run`` column, or (n_runs, n_samples) batch arrays; see :func:`split_runs`.
        ``time_s`` is required; ``mode`` may be an array of strings.
    mode
        ``save`` (an .rrd file), ``connect`` (a running viewer at ``url``),
        ``serve`` (an in-process gRPC server on the port of ``url``) or
        ``spawn`` (start a viewer; needs a display).
    url
        gRPC proxy URL for ``connect``/``serve``; default ``DEFAULT_URL``.
    save_path
        File for ``save``; default ``<run_dir>/run.rrd``. With several runs the
        files are ``<stem>-000.rrd``, ``<stem>-001.rrd``, ... (one recording each:
        open them together with ``rerun <dir>/run-*.rrd``).
    run_dir
        Run directory (for the default save path).
    labels
        Run labels (by position or by run index), used as recording names.
    name
        Prefix of the recording names (e.g. the command or run directory name).
    geometry
        Side-view drawing; default :class:`AircraftGeometry`.
    aircraft_rate_hz
        Frame rate of the side view [Hz].
    flush_timeout_s
        Longest wait for each stream to deliver its data [s].
    serve_block
        In ``serve`` mode, serve until Ctrl-C and then close (see :func:`log_tables`).
    corridor
        A corridor (:func:`tiltcli.outputs.rerun_views.corridor_view`) to draw with the
        aircraft's (airspeed, tilt) point moving on it; no corridor view when None.

    Returns
    -------
    RerunResult
        In ``serve`` mode without ``serve_block`` the streams stay open (the
        server lives as long as they do): call ``result.close()`` when done.

    Raises
    ------
    RerunUnavailable
        Within about a second when no display (spawn) or nobody listening
        (connect), or when a flush fails.
    ValueError
        On malformed columns or an unusable save path.
    """
    runs = split_runs(columns)

    def label_of(position: int, run_index: int) -> str:
        if labels is None:
            return f"run {run_index}"
        if isinstance(labels, Mapping):
            return str(labels.get(run_index, f"run {run_index}"))
        return str(labels[position]) if position < len(labels) else f"run {run_index}"

    return _log_runs(
        [(label_of(k, r), cols) for k, (r, cols) in enumerate(runs)],
        list(columns),
        mode=mode,
        url=url,
        save_path=save_path,
        run_dir=run_dir,
        name=name,
        geometry=geometry,
        aircraft_rate_hz=aircraft_rate_hz,
        flush_timeout_s=flush_timeout_s,
        serve_block=serve_block,
        corridor=corridor,
    )


def log_tables(
    tables: Sequence[Mapping[str, np.ndarray]],
    labels: Sequence[str] | None = None,
    *,
    mode: SinkMode,
    url: str | None = None,
    save_path: Path | None = None,
    run_dir: Path | None = None,
    title: str | None = None,
    geometry: AircraftGeometry | None = None,
    aircraft_rate_hz: float = 10.0,
    flush_timeout_s: float = 10.0,
    serve_block: bool = True,
    corridor: RV.CorridorView | None = None,
) -> RerunResult:
    """Log runs held as one table (column name -> 1-D array) per run, as a simulation has them.

    Parameters
    ----------
    tables
        One mapping per run, contract column names, ``time_s`` required.
    labels
        One label per run (recording names); default ``run 0``, ``run 1``, ...
    mode, url, save_path, run_dir, geometry, aircraft_rate_hz, flush_timeout_s, corridor
        As for :func:`log_run`.
    title
        Prefix of the recording names (e.g. the scenario name).
    serve_block
        In ``serve`` mode, keep serving until Ctrl-C (a note goes to stderr), then
        close. Default True, so a command that does not keep the result still
        serves; pass False to get the open streams back instead.

    Returns
    -------
    RerunResult

    Raises
    ------
    RerunUnavailable, ValueError
        As for :func:`log_run`.
    """
    runs = []
    for k, table in enumerate(tables):
        cols = {name: np.asarray(v) for name, v in table.items() if name != "run"}
        split_runs(cols)  # validates lengths and time_s
        label = str(labels[k]) if labels is not None and k < len(labels) else f"run {k}"
        runs.append((label, cols))
    names = list(dict.fromkeys(c for table in tables for c in table))
    return _log_runs(
        runs,
        names,
        mode=mode,
        url=url,
        save_path=save_path,
        run_dir=run_dir,
        name=title,
        geometry=geometry,
        aircraft_rate_hz=aircraft_rate_hz,
        flush_timeout_s=flush_timeout_s,
        serve_block=serve_block,
        corridor=corridor,
    )


def _run_blueprint(
    runs: Sequence[tuple[str, Mapping[str, np.ndarray]]],
    column_names: Sequence[str],
    corridor: RV.CorridorView | None,
) -> tuple[Any, dict[str, tuple[float, float]]]:
    """The layout of these runs (panel ranges and legend corners from their data, the
    time axis over the longest run) and the panel ranges the mode marks are drawn in."""
    ranges, corners = _panel_layout([{**c, **RV.deviation_series(c)} for _, c in runs])
    ends = [float(np.nanmax(np.asarray(c["time_s"], float))) for _, c in runs if len(c["time_s"])]
    blueprint = default_blueprint(
        panel_columns(runs, column_names),
        ranges=ranges,
        corners=corners,
        corridor=corridor,
        time_span_s=(0.0, max(ends)) if ends else None,
    )
    return blueprint, ranges


STALLED = False
"""True once a connect sink was given up while rerun still held the stream: the process
must then end with ``os._exit`` (:func:`tiltcli.cli.main.main` does), because rerun's
clean-up at interpreter exit would wait on the stalled stream for ever."""

WATCHDOG_EXTRA_S = 30.0
"""How long a ``connect`` sink may take beyond its flush budget before it is given up."""


def _log_runs(*args: Any, **kwargs: Any) -> RerunResult:
    """:func:`_send_runs`; for a ``connect`` sink in a watched thread, so that a viewer that
    stalls anywhere (connect, send, flush, close) costs at most the flush budget plus
    :data:`WATCHDOG_EXTRA_S`, never a hang."""
    if kwargs.get("mode") != "connect":
        return _send_runs(*args, **kwargs)
    import threading

    outcome: dict[str, Any] = {}

    def work() -> None:
        try:
            outcome["result"] = _send_runs(*args, **kwargs)
        except BaseException as exc:  # handed to the caller's thread
            outcome["error"] = exc

    worker = threading.Thread(target=work, name="rerun-connect", daemon=True)
    worker.start()
    budget_s = float(kwargs.get("flush_timeout_s", 10.0)) + WATCHDOG_EXTRA_S
    worker.join(budget_s)
    if worker.is_alive():
        global STALLED
        STALLED = True
        import rerun as rr

        rr.unregister_shutdown()
        raise RerunUnavailable(
            f"rerun: the viewer did not take the recording within {budget_s:g} s"
        )
    if "error" in outcome:
        raise outcome["error"]
    return outcome["result"]


def _send_runs(
    runs: Sequence[tuple[str, Mapping[str, np.ndarray]]],
    column_names: Sequence[str],
    *,
    mode: SinkMode,
    url: str | None,
    save_path: Path | None,
    run_dir: Path | None,
    name: str | None,
    geometry: AircraftGeometry | None,
    aircraft_rate_hz: float,
    flush_timeout_s: float,
    serve_block: bool,
    corridor: RV.CorridorView | None = None,
) -> RerunResult:
    """Open one stream per (label, columns) run on the sink, send, flush, disconnect:
    within ``flush_timeout_s`` of the first data sent, or a :class:`RerunUnavailable`
    (rerun's own log lines quietened to errors, unless ``RUST_LOG`` says otherwise)."""
    os.environ.setdefault("RUST_LOG", "error")  # no "will keep waiting" WARN lines
    import rerun as rr

    target, exe = _check_sink(mode, url, flush_timeout_s)
    if not runs:
        raise ValueError("time series holds no run")
    paths = _save_paths(len(runs), save_path, run_dir) if mode == "save" else []
    geometry = geometry or default_geometry()
    blueprint, ranges = _run_blueprint(runs, column_names, corridor)

    deadline = time.monotonic() + flush_timeout_s
    result = RerunResult(mode=mode, recording_ids=[], paths=paths, url=target)
    streams: list[Any] = []
    failures: list[str] = []
    completed = False
    try:
        for position, (label, cols) in enumerate(runs):
            recording_id = str(uuid.uuid4())
            rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
            streams.append(rec)
            result.recording_ids.append(recording_id)
            if mode == "save":
                rec.save(paths[position], default_blueprint=blueprint)
            elif mode == "connect" or position > 0:
                rec.connect_grpc(target, default_blueprint=blueprint)
            elif mode == "serve":
                _, port = _host_port(target or DEFAULT_URL)
                result.url = rec.serve_grpc(grpc_port=port, default_blueprint=blueprint)
                target = result.url
            else:  # spawn
                _, port = _host_port(target or DEFAULT_URL)
                rr.spawn(
                    port=port,
                    connect=True,
                    executable_path=exe,
                    default_blueprint=blueprint,
                    recording=rec,
                )
                if not port_open("127.0.0.1", port):
                    raise RerunUnavailable(f"rerun: the spawned viewer is not listening on {port}")
            rec.send_recording_name(f"{name}: {label}" if name else label)
            _log_one_run(rec, cols, geometry, aircraft_rate_hz, ranges, corridor)
        for rec in streams:  # one time budget for every stream, not one each
            if failures:
                break
            try:
                rec.flush(timeout_sec=max(0.1, deadline - time.monotonic()))
            except RuntimeError as exc:
                failures.append(str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
        completed = not failures
    finally:
        if mode != "serve" or failures:
            stalled = _disconnect_all(streams, max(1.0, deadline - time.monotonic()))
            if stalled is not None:
                failures.append(stalled)
                completed = False
            streams.clear()
        if not completed:  # a recording not written whole is removed, never left truncated
            for path in paths:
                with contextlib.suppress(OSError):
                    path.unlink(missing_ok=True)
    if failures:
        raise RerunUnavailable(
            f"rerun: could not deliver the recording to {mode} sink: {failures[0]}"
        )
    result.streams = streams
    if mode == "serve" and serve_block:
        sys.stderr.write(
            f"rerun: serving {len(runs)} recording(s) at {result.url}; "
            f"view with `rerun {result.url}`; press Ctrl-C to stop\n"
        )
        sys.stderr.flush()
        try:
            while True:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
        finally:
            result.close()
    return result


def log_run_dir(
    run_dir: Path,
    mode: SinkMode,
    url: str | None = None,
    save_path: Path | None = None,
    **kwargs: Any,
) -> RerunResult:
    """Read a run directory (``timeseries.csv``, ``run.json``) and log it with :func:`log_run`.

    Parameters
    ----------
    run_dir
        The run directory.
    mode, url, save_path
        As for :func:`log_run` (``save`` defaults to ``<run_dir>/run.rrd``).
    **kwargs
        Passed on to :func:`log_run`.

    Returns
    -------
    RerunResult

    Raises
    ------
    tiltcli.outputs.rundir.RunDirError
        When the run directory or its time series is missing or malformed.
    RerunUnavailable
        As for :func:`log_run`.
    """
    from tiltcli.outputs.rundir import RunDirError, read_run_dir

    run = read_run_dir(Path(run_dir))
    if run.timeseries is None:
        raise RunDirError(f"{run_dir}: no timeseries.csv to log")
    labels = {
        int(r.get("run", k)): str(r.get("label", f"run {k}"))
        for k, r in enumerate(run.meta.get("runs") or [])
        if isinstance(r, dict)
    }
    kwargs.setdefault("labels", labels or None)
    kwargs.setdefault("name", Path(run_dir).resolve().name)
    kwargs.setdefault("geometry", geometry_for_run(run.config(), run.timeseries))
    return log_run(
        run.timeseries, mode=mode, url=url, save_path=save_path, run_dir=run_dir, **kwargs
    )


def iter_entity_rows(path: Path) -> Iterator[tuple[str, bool, int]]:
    """Yield (entity path, is_static, rows) for each chunk of an .rrd file (for checks)."""
    from rerun.chunk import RrdReader

    for chunk in RrdReader(path).stream():
        yield str(chunk.entity_path), bool(chunk.is_static), int(chunk.num_rows)
