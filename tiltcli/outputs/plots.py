"""Report figures with the matplotlib object API (``Figure`` + Agg), never pyplot.

Every time plot carries the flight-mode bands (helicopter / transition /
aeroplane) of the first trace. Figures render to inline SVG (smooth curves,
long series decimated to at most ``MAX_SVG_POINTS`` points per line, always
keeping the last sample) or to PNG (dense or noisy series), both byte-identical
for identical inputs: SVG without a date and with a fixed ``svg.hashsalt`` per
figure, PNG without the ``Software`` tag.

matplotlib is imported lazily inside the functions.
"""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np

from tiltcli.outputs.split import Columns, every_kth
from tiltcli.sim.columns import ALL_BY_NAME

Spans = Sequence[tuple[float, float, str]]
"""Flight-mode bands: (start [s], end [s], mode) each (:func:`mode_spans`)."""

MAX_SVG_POINTS = 2000
"""Most points drawn per line in an SVG figure."""

PNG_POINT_BUDGET = 24_000
"""Above this many plotted points in one figure, render PNG instead of SVG."""

PNG_DPI = 110

PNG_PIL_KWARGS: Mapping[str, Any] = {"compress_level": 1}
"""Pillow's PNG options for the figures tiltcli writes: zlib level 1 instead of 6, the same
pixels (measured on the corridor figure, 1100 x 836 RGBA: 24 ms instead of 50 ms to
encode, 180 kB instead of 173 kB)."""

MODE_COLORS: dict[str, str] = {
    "helicopter": "#dbe9f6",
    "transition": "#fde7c8",
    "aeroplane": "#dcefd8",
}
"""Background colour of each flight-mode band (also used by the report legend)."""

RUN_COLOR_HEX: dict[str, str] = {
    "red": "#d62728", "orange": "#ff7f0e", "purple": "#9467bd", "brown": "#8c564b",
    "pink": "#e377c2", "olive": "#bcbd22", "cyan": "#17becf", "blue": "#1f77b4",
    "green": "#2ca02c", "grey": "#7f7f7f",
}  # fmt: skip
"""matplotlib's tab10 colours by name (in its order from red): the runs of a report and of a
comparison recording (:mod:`tiltcli.outputs.rerun_entities`)."""
_REPORT_ORDER = ("blue", "red", "green", "purple", "orange", "brown", "pink", "cyan", "grey")
RUN_COLORS = tuple(RUN_COLOR_HEX[name] for name in (*_REPORT_ORDER, "olive"))
"""The colours of a report's runs, in turn."""

FIG_WIDTH_IN = 9.0

_RC: dict[str, Any] = {
    "axes.formatter.useoffset": False,  # 300.02 m on the axis, not 0.02 and "+3e2"
    "svg.fonttype": "none",
    "font.family": "DejaVu Sans",
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.labelsize": 9.0,
    "legend.fontsize": 8.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "axes.grid": True,
    "grid.color": "#d8d8d8",
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "lines.linewidth": 1.4,
    "path.simplify": True,
}


@dataclass(frozen=True)
class Trace:
    """One run's time series as drawn in a figure.

    Attributes
    ----------
    label
        Legend text (run directory name and/or batch run label).
    color
        Line colour of this run.
    columns
        Contract column name -> 1-D array (``time_s`` required).
    linewidth, alpha
        Line style; thin and transparent for large Monte Carlo batches.
    in_legend
        Whether this trace gets a legend entry.
    """

    label: str
    color: str
    columns: Mapping[str, np.ndarray]
    linewidth: float = 1.4
    alpha: float = 1.0
    in_legend: bool = True

    def has(self, name: str) -> bool:
        """Whether the column exists and holds at least one finite number."""
        arr = self.columns.get(name)
        if arr is None or np.asarray(arr).dtype.kind not in "fiu":
            return False
        return bool(np.isfinite(np.asarray(arr, dtype=np.float64)).any())


@dataclass(frozen=True)
class Plot:
    """A rendered figure ready to inline in HTML.

    Attributes
    ----------
    key
        Stable identifier (used as the HTML id and the SVG hash salt).
    title
        Caption shown above the figure.
    fmt
        ``svg`` (``content`` is the ``<svg>`` element) or ``png`` (``content`` is base64).
    content
        The SVG markup or the base64-encoded PNG.
    note
        Optional explanatory text shown under the figure.
    """

    key: str
    title: str
    fmt: Literal["svg", "png"]
    content: str
    note: str = ""


# --------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------


def png_plot(key: str, title: str, png: bytes, note: str = "") -> Plot:
    """PNG bytes as a :class:`Plot` to inline (base64)."""
    content = base64.b64encode(png).decode("ascii")
    return Plot(key=key, title=title, fmt="png", content=content, note=note)


def legend_beside(owner: Any, handles: list | None = None, anchor=(1.01, 1.0)) -> None:
    """A frameless legend whose upper-left corner sits at ``anchor`` (axes or figure
    fraction of ``owner``): beside the data, never over it."""
    kwargs: dict[str, Any] = {} if handles is None else {"handles": handles}
    owner.legend(
        loc="upper left", bbox_to_anchor=anchor, frameon=False, borderaxespad=0.0, **kwargs
    )


def decimate_indices(n: int, max_points: int = MAX_SVG_POINTS) -> np.ndarray:
    """Every k-th index of ``n`` samples so at most ``max_points`` remain, last always kept.

    Parameters
    ----------
    n
        Number of samples.
    max_points
        Upper bound on the number of indices returned.

    Returns
    -------
    numpy.ndarray
        Increasing int64 indices, ending at ``n - 1`` when ``n > 0``.
    """
    return every_kth(n, 1 if n <= max_points else math.ceil((n - 1) / (max_points - 1)))


def mode_spans(time_s: np.ndarray, mode: np.ndarray) -> list[tuple[float, float, str]]:
    """Contiguous flight-mode intervals.

    Parameters
    ----------
    time_s
        Sample times [s].
    mode
        Mode name per sample (``helicopter``, ``transition``, ``aeroplane``).

    Returns
    -------
    list of (t_start_s, t_end_s, mode)
        Each span ends where the next one starts; the last ends at the last sample.
    """
    t = np.asarray(time_s, dtype=np.float64)
    m = np.asarray(mode).astype(str)
    if t.shape[0] == 0:
        return []
    starts = np.flatnonzero(np.r_[True, m[1:] != m[:-1]])
    ends = np.r_[starts[1:], t.shape[0] - 1]
    return [(float(t[s]), float(t[e]), str(m[s])) for s, e in zip(starts, ends, strict=True)]


def _safe_text(text: str) -> str:
    """Text for matplotlib without mathtext interpretation of ``$``."""
    return text.replace("$", r"\$")


@contextmanager
def _style(key: str) -> Iterator[None]:
    import matplotlib as mpl

    params: Any = {**_RC, "svg.hashsalt": f"tiltcli-{key}"}
    with mpl.rc_context(params):
        yield


LEFT_IN = 0.85
"""Fixed left margin [in], so the time axes of all figures line up."""
RIGHT_IN = 1.9
"""Fixed right margin [in], room for the legend."""


def _new_figure(
    panel_height_in: float, rows: int = 1, top_in: float = 0.3
) -> tuple[Any, list[Any]]:
    """A figure with fixed margins (not constrained layout): axes line up across figures."""
    from tiltcli.outputs.mpl import agg

    Figure, FigureCanvasAgg = agg()

    gap_in, bottom_in = 0.25, 0.5
    height_in = top_in + bottom_in + rows * panel_height_in + (rows - 1) * gap_in
    fig = Figure(figsize=(FIG_WIDTH_IN, height_in))
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    fig.subplots_adjust(
        left=LEFT_IN / FIG_WIDTH_IN,
        right=1.0 - RIGHT_IN / FIG_WIDTH_IN,
        top=1.0 - top_in / height_in,
        bottom=bottom_in / height_in,
        hspace=gap_in / panel_height_in,
    )
    return fig, list(axes)


def _legend_text(text: str, width: int = 26) -> str:
    """``text`` in at most ``width`` characters, cut in the middle: run names differ at
    their ends (``simulate-helicopter-20261225-041500``), so both ends stay."""
    text = _safe_text(text)
    if len(text) <= width:
        return text
    head = (width - 1) // 2
    return text[:head] + "…" + text[len(text) - (width - 1 - head) :]


def render(fig: Any, key: str, title: str, fmt: Literal["svg", "png"], note: str = "") -> Plot:
    """Render a figure to a :class:`Plot` (deterministic bytes).

    Parameters
    ----------
    fig
        A ``matplotlib.figure.Figure`` built inside :func:`_style` for ``key``.
    key, title, note
        See :class:`Plot`.
    fmt
        ``svg`` or ``png``.

    Returns
    -------
    Plot
    """
    with _style(key):
        buf = io.BytesIO()
        if fmt == "svg":
            fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": None})
            text = buf.getvalue().decode("utf-8")
            content = text[text.index("<svg") :].strip()
        else:
            pil = dict(PNG_PIL_KWARGS)
            fig.savefig(buf, format="png", dpi=PNG_DPI, metadata={"Software": None}, pil_kwargs=pil)
            return png_plot(key, title, buf.getvalue(), note)
    return Plot(key=key, title=title, fmt=fmt, content=content, note=note)


def _draw_mode_bands(ax: Any, spans: Spans, label: bool) -> None:
    from matplotlib.transforms import blended_transform_factory

    if not spans:
        return
    t0, t1 = spans[0][0], spans[-1][1]
    width = max(t1 - t0, 1e-9)
    trans = blended_transform_factory(ax.transData, ax.transAxes)
    for start, end, mode in spans:
        ax.axvspan(start, end, color=MODE_COLORS.get(mode, "#eeeeee"), alpha=0.8, lw=0, zorder=0)
        if label and (end - start) / width > 0.07:
            look = {"ha": "center", "va": "bottom", "fontsize": 7.5, "color": "#666666"}
            ax.text((start + end) / 2.0, 1.01, mode, transform=trans, clip_on=False, **look)


@dataclass(frozen=True)
class _Line:
    column: str
    role: str  # main | ref | cmd | desired | limit | estimate
    name: str


_ROLE_STYLE: dict[str, tuple[Any, float, str]] = {
    "main": ("-", 1.0, "#1f77b4"),
    "ref": ((0, (5, 3)), 0.8, "#222222"),
    "cmd": ((0, (1.5, 1.5)), 0.9, "#ff7f0e"),
    "desired": ((0, (6, 2, 1.5, 2)), 0.9, "#2ca02c"),
    "limit": ((0, (4, 2.5)), 1.1, "#555555"),
    "estimate": ((0, (3, 2)), 0.9, "#d62728"),
}
"""Line style, width factor and colour (of a single run's figure) of each role."""


def _start_offsets(traces: Sequence[Trace], column: str) -> list[float] | None:
    """Each trace's first value of ``column`` when overlaid runs start further apart than
    any of them moves (a 100 m step flown at 300 m and at 3000 m): the panel then draws
    each run from its own start, or both would be flat lines. None otherwise."""
    if len(traces) < 2:
        return None
    starts, moves = [], [0.0]
    for tr in traces:
        y = np.asarray(tr.columns[column], dtype=np.float64) if tr.has(column) else np.zeros(0)
        y = y[np.isfinite(y)]
        starts.append(float(y[0]) if y.size else 0.0)
        if y.size:
            moves.append(float(y.max() - y.min()))
    return starts if max(starts) - min(starts) > max(moves) else None


def _time_figure(
    key: str,
    title: str,
    traces: Sequence[Trace],
    panels: Sequence[tuple[str, Sequence[_Line], float]],
    spans: Spans,
    fmt: Literal["svg", "png"] | None = None,
    note: str = "",
) -> Plot | None:
    """One figure of stacked time panels; None when no panel has data."""
    from matplotlib.lines import Line2D

    panels = [p for p in panels if any(tr.has(ln.column) for tr in traces for ln in p[1])]
    if not panels:
        return None
    single = len(traces) == 1
    with _style(key):
        fig, axes = _new_figure(2.0, rows=len(panels))
        points = 0
        t_max = 0.0
        t_min = math.inf
        for ax, (ylabel, lines, scale) in zip(axes, panels, strict=True):
            _draw_mode_bands(ax, spans, label=ax is axes[0])
            roles_used: dict[str, str] = {}
            offsets = _start_offsets(traces, lines[0].column)
            if offsets is not None:
                ylabel = f"{ylabel}\nfrom each run's start"
            for k_trace, tr in enumerate(traces):
                t = np.asarray(tr.columns["time_s"], dtype=np.float64)
                if t.shape[0] == 0:
                    continue
                idx = decimate_indices(t.shape[0])
                t_min, t_max = min(t_min, float(t[0])), max(t_max, float(t[-1]))
                for ln in (ln for ln in lines if tr.has(ln.column)):
                    y = np.asarray(tr.columns[ln.column], dtype=np.float64)[idx]
                    y = (y - (0.0 if offsets is None else offsets[k_trace])) * scale
                    style, width, color = _ROLE_STYLE[ln.role]
                    kw = {"linestyle": style, "linewidth": tr.linewidth * width, "alpha": tr.alpha}
                    color = color if single else tr.color
                    ax.plot(t[idx], y, color=color, zorder=3 if ln.role == "main" else 2, **kw)
                    points += idx.shape[0]
                    roles_used.setdefault(ln.role, ln.name)
            ax.set_ylabel(ylabel)
            handles = [
                Line2D([], [], color=tr.color, label=_legend_text(tr.label))
                for tr in traces
                if tr.in_legend and not single
            ]
            for ln in lines:
                if roles_used.get(ln.role) == ln.name and (single or ln.role != "main"):
                    style, _, color = _ROLE_STYLE[ln.role]
                    color = color if single else "#444444"
                    handles.append(Line2D([], [], color=color, linestyle=style, label=ln.name))
            if handles:
                legend_beside(ax, handles)
        if math.isfinite(t_min) and t_max > t_min:
            axes[0].set_xlim(t_min, t_max)
        axes[-1].set_xlabel("time [s]")
        chosen = fmt or ("png" if points > PNG_POINT_BUDGET else "svg")
        return render(fig, key, title, chosen, note)


# --------------------------------------------------------------------------------------
# Figures of the report
# --------------------------------------------------------------------------------------


def _label(column: str, what: str = "", unit: str | None = None) -> str:
    """Axis label from the table of columns: ``description [unit]`` (``what`` appended to
    the description, ``unit`` overriding the table's for scaled series)."""
    col = ALL_BY_NAME.get(column)
    if col is None:
        return f"{column.replace('_', ' ')} {what}".strip()
    text = f"{col.description} {what}".strip()
    return f"{text} [{unit or col.unit}]"


Panel = tuple[str, Sequence[_Line], float]

FIGURE_TITLES = {
    "altitude": "Altitude",
    "pitch": "Pitch attitude",
    "speed": "Airspeed",
    "tilt": "Nacelle tilt (90 deg = helicopter, 0 deg = aeroplane)",
    "thrust": "Group thrust against the limits (dashed)",
    "power": "Shaft power required against the power available (dashed), per group",
    "vertical": "Climb rate and pitch rate",
}
"""The standard time figures, in report order."""

FIGURE_LINES = """
altitude  altitude_m        altitude_m        main     altitude
altitude  altitude_m        altitude_ref_m    ref      reference
pitch     pitch_deg         pitch_deg         main     pitch
pitch     pitch_deg         pitch_ref_deg     ref      reference
speed     airspeed_m_s      airspeed_m_s      main     airspeed
speed     airspeed_m_s      speed_ref_m_s     ref      speed_reference
tilt      tilt_deg          tilt_deg          main     tilt
tilt      tilt_deg          tilt_cmd_deg      cmd      tilt_command
tilt      tilt_deg          tilt_desired_deg  desired  desired_(schedule)
thrust    f1_n              f1_n              main     F1
thrust    f1_n              f1_max_n          limit    F1_max
thrust    f2_n              f2_n              main     F2
thrust    f2_n              f2_max_n          limit    F2_max
power     f1_power_w        f1_power_w        main     F1_required
power     f1_power_w        f1_power_available_w limit F1_available
power     f2_power_w        f2_power_w        main     F2_required
power     f2_power_w        f2_power_available_w limit F2_available
vertical  climb_m_s         climb_m_s         main     climb_rate
vertical  pitch_rate_deg_s  pitch_rate_deg_s  main     pitch_rate
"""
"""figure, panel (the column naming its y axis), line column, role, legend name (``_`` for
a space): one row per drawn series. Labels and units come from the table of columns."""

PANEL_UNITS = dict.fromkeys(("f1_n", "f2_n"), ("kN", 1e-3))
PANEL_UNITS |= dict.fromkeys(("f1_power_w", "f2_power_w"), ("kW", 1e-3))
"""Panels drawn in another unit than the column's: (unit, scale)."""

PANEL_LABELS = {"climb_m_s": "climb rate -w [m/s]"}
"""Panels of derived series (not in the table of columns)."""


def standard_figures() -> list[tuple[str, str, list[Panel]]]:
    """(key, title, panels) of the standard time figures, from :data:`FIGURE_LINES`."""
    panels: dict[str, dict[str, list[_Line]]] = {key: {} for key in FIGURE_TITLES}
    for row in FIGURE_LINES.split("\n"):
        if row.strip():
            figure, panel, column, role, name = row.split()
            line = _Line(column, role, name.replace("_", " "))
            panels[figure].setdefault(panel, []).append(line)
    out = []
    for key, title in FIGURE_TITLES.items():
        figure_panels: list[Panel] = []
        for panel, lines in panels[key].items():
            unit, scale = PANEL_UNITS.get(panel, (None, 1.0))
            label = PANEL_LABELS.get(panel) or _label(panel, unit=unit)
            figure_panels.append((label, lines, scale))
        out.append((key, title, figure_panels))
    return out


def time_plots(traces: Sequence[Trace], spans: Spans, span_note: str = "") -> list[Plot]:
    """The standard time plots: altitude, pitch, speed, tilt, thrust, gust, estimates.

    Parameters
    ----------
    traces
        Runs to overlay (one colour each).
    spans
        Mode bands to shade (see :func:`mode_spans`), usually of the first trace.
    span_note
        Caption note saying whose mode bands are drawn (for overlays).

    Returns
    -------
    list of Plot
        Figures for which data exist, in report order.
    """
    plots = [
        _time_figure(key, title, traces, panels, spans, note=span_note)
        for key, title, panels in standard_figures()
    ]
    plots.append(_gust_figure(traces, spans, span_note))
    plots.append(_estimate_figure(traces, spans, span_note))
    return [p for p in plots if p is not None]


def _gust_figure(traces: Sequence[Trace], spans: Spans, note: str) -> Plot | None:
    """The wind components, when a run met a gust (calm air records zeros)."""
    cols = sorted(
        {c for tr in traces for c in tr.columns if c.startswith("gust_") and _nonzero(tr, c)}
    )
    if not cols:
        return None
    panels = [(_label(c), [_Line(c, "main", c[5:].split("_")[0])], 1.0) for c in cols]
    return _time_figure("gust", "Gust velocity", traces, panels, spans, fmt="png", note=note)


def _estimate_figure(traces: Sequence[Trace], spans: Spans, note: str) -> Plot | None:
    """Estimate minus truth for up to six estimated quantities."""
    est_cols = [
        c
        for c in dict.fromkeys(c for tr in traces for c in tr.columns)
        if c.startswith("est_") and any(tr.has(c[4:]) for tr in traces)
    ][:6]
    if not est_cols:
        return None

    def errors(tr: Trace) -> dict[str, np.ndarray]:
        return {
            f"err_{c[4:]}": np.asarray(tr.columns[c], dtype=np.float64)
            - np.asarray(tr.columns[c[4:]], dtype=np.float64)
            for c in est_cols
            if tr.has(c) and tr.has(c[4:])
        }

    with_errors = [replace(tr, columns={**tr.columns, **errors(tr)}) for tr in traces]
    panels = [
        (_label(c[4:], "error"), [_Line(f"err_{c[4:]}", "main", "error")], 1.0) for c in est_cols
    ]
    title = "Estimation error (estimate − truth)"
    return _time_figure("estimate", title, with_errors, panels, spans, fmt="png", note=note)


def _nonzero(trace: Trace, column: str) -> bool:
    """Whether a numeric column holds a finite non-zero value (an all-zero gust is no gust)."""
    if not trace.has(column):
        return False
    arr = np.asarray(trace.columns[column], dtype=np.float64)
    return bool(np.any(np.abs(arr[np.isfinite(arr)]) > 0.0))


def _nan_array(values: Any, n: int) -> np.ndarray:
    if values is None:
        return np.full(n, np.nan)
    return np.array([np.nan if v is None else float(v) for v in values], dtype=np.float64)


def corridor_plot(corridor: Mapping[str, Any], traces: Sequence[Trace]) -> Plot | None:
    """The safe conversion corridor (tilt against airspeed) with the flown paths.

    Parameters
    ----------
    corridor
        ``corridor.json`` content: ``speed_m_s`` grid, ``tilt_min_deg`` and
        ``tilt_max_deg`` (lists, possibly with nulls, or null: unbounded on that
        side, 0 or 90 deg), ``trim_tilt_deg`` and ``schedule`` (list of
        ``{"speed_m_s", "tilt_deg"}``).
    traces
        Runs whose (airspeed_m_s, tilt_deg) path is drawn over the band.

    Returns
    -------
    Plot or None
        None when the corridor has no speed grid.
    """
    speed = corridor.get("speed_m_s")
    if not isinstance(speed, list) or len(speed) < 2:
        return None
    v = _nan_array(speed, len(speed))
    lo_raw = _nan_array(corridor.get("tilt_min_deg"), len(v))
    hi_raw = _nan_array(corridor.get("tilt_max_deg"), len(v))
    if lo_raw.shape != v.shape or hi_raw.shape != v.shape:
        return None
    both_missing = np.isnan(lo_raw) & np.isnan(hi_raw)
    lo = np.where(np.isnan(lo_raw), 0.0, lo_raw)
    hi = np.where(np.isnan(hi_raw), 90.0, hi_raw)
    feasible = ~both_missing & (hi >= lo)
    if corridor.get("tilt_min_deg") is None and corridor.get("tilt_max_deg") is None:
        feasible = np.zeros_like(feasible)
    key = "corridor"
    with _style(key):
        fig, (ax,) = _new_figure(3.6, rows=1, top_in=0.15)
        if feasible.any():
            band = {"where": feasible, "color": "#cfe3c8", "alpha": 0.9, "lw": 0, "zorder": 1}
            ax.fill_between(v, lo, hi, label="safe corridor", interpolate=False, **band)
            ax.plot(v[feasible], lo[feasible], color="#6a9a5b", lw=0.8, zorder=2)
            ax.plot(v[feasible], hi[feasible], color="#6a9a5b", lw=0.8, zorder=2)
        trim = corridor.get("trim_tilt_deg")
        if isinstance(trim, list) and len(trim) == len(v):
            dashed = {"color": "#555555", "lw": 1.0, "linestyle": (0, (4, 2))}
            ax.plot(v, _nan_array(trim, len(v)), label="trim tilt", zorder=3, **dashed)
        schedule = corridor.get("schedule")
        if isinstance(schedule, list) and schedule:
            sv = [p.get("speed_m_s") for p in schedule if isinstance(p, dict)]
            st = [p.get("tilt_deg") for p in schedule if isinstance(p, dict)]
            line = {"color": "#ff7f0e", "marker": "o", "ms": 3.5, "lw": 1.2, "zorder": 4}
            ax.plot(_nan_array(sv, len(sv)), _nan_array(st, len(st)), label="tilt schedule", **line)
        _draw_flown_paths(ax, traces)
        ax.set_xlabel("airspeed [m/s]")
        ax.set_ylabel("tilt [deg]")
        ax.set_ylim(-3.0, 95.0)
        ax.set_xlim(float(np.nanmin(v)), float(np.nanmax(v)))
        legend_beside(ax)
        title, note = (
            "Conversion corridor and the flown path",
            "Circle: start of the run; square: end.",
        )
        return render(fig, key, title, "svg", note=note)


def _draw_flown_paths(ax: Any, traces: Sequence[Trace]) -> None:
    """Each run's (airspeed, tilt) path: a line, a circle at the start, a square at the end."""
    single = len(traces) == 1
    for tr in traces:
        if not (tr.has("airspeed_m_s") and tr.has("tilt_deg")):
            continue
        n = np.asarray(tr.columns["airspeed_m_s"]).shape[0]
        idx = decimate_indices(n)
        x = np.asarray(tr.columns["airspeed_m_s"], dtype=np.float64)[idx]
        y = np.asarray(tr.columns["tilt_deg"], dtype=np.float64)[idx]
        label = "flown path" if single else (_legend_text(tr.label) if tr.in_legend else None)
        ax.plot(x, y, color=tr.color, lw=tr.linewidth * 1.2, alpha=tr.alpha, zorder=5, label=label)
        ax.plot(x[:1], y[:1], marker="o", color=tr.color, ms=4, zorder=6)
        ax.plot(x[-1:], y[-1:], marker="s", color=tr.color, ms=4, zorder=6)


def aircraft_snapshots_plot(
    trace: Trace, times_s: Sequence[float], geometry: Any = None, fmt: Literal["svg", "png"] = "svg"
) -> Plot | None:
    """Side views of the aircraft (pitch, nacelle tilt, thrust arrows) at a few instants.

    Parameters
    ----------
    trace
        The run (needs ``pitch_deg``, ``tilt_deg``; ``f1_n``, ``f2_n`` for arrows).
    times_s
        Instants to draw [s]; the nearest samples are used.
    geometry
        :class:`tiltcli.outputs.geometry.AircraftGeometry`; the shipped aircraft's if None.
    fmt
        ``svg`` (report) or ``png``.

    Returns
    -------
    Plot or None
        None when pitch or tilt is missing.
    """
    from tiltcli.outputs.geometry import side_view_at

    if not (trace.has("pitch_deg") and trace.has("tilt_deg")) or not times_s:
        return None
    t = np.asarray(trace.columns["time_s"], dtype=np.float64)
    idx = np.array([int(np.argmin(np.abs(t - ts))) for ts in times_s])
    col = trace.columns
    view = side_view_at(col, idx, geometry)
    colors = dict.fromkeys(("fuselage", "wing", "tail"), "#333333")
    colors |= {"nacelle_wing": "#1f77b4", "nacelle_tail": "#d62728"}
    key = "aircraft"
    with _style(key):
        from tiltcli.outputs.mpl import agg

        Figure, FigureCanvasAgg = agg()

        fig = Figure(figsize=(FIG_WIDTH_IN, 2.1))
        FigureCanvasAgg(fig)
        axes = fig.subplots(1, len(idx), squeeze=False)[0]
        fig.subplots_adjust(left=0.01, right=0.99, top=0.80, bottom=0.02, wspace=0.05)
        for k, ax in enumerate(axes):
            for name, outlines in view.strips.items():
                for outline in outlines:
                    ax.plot(outline[k, :, 0], -outline[k, :, 1], color=colors[name], lw=1.1)
            for g, arrow_color in enumerate(("#1f77b4", "#d62728")):
                (ox, oz), (vx, vz) = view.arrow_origins_m[k, g], view.arrow_vectors_m[k, g]
                if math.hypot(vx, vz) > 1e-6:
                    props = {"arrowstyle": "-|>", "color": arrow_color, "lw": 1.6}
                    props |= {"shrinkA": 0, "shrinkB": 0}
                    ax.annotate("", xy=(ox + vx, -(oz + vz)), xytext=(ox, -oz), arrowprops=props)
            ax.set(xlim=(-11.0, 11.0), ylim=(-4.0, 10.0), aspect="equal", xticks=[], yticks=[])
            ax.grid(False)
            for side in ("left", "bottom"):
                ax.spines[side].set_visible(False)
            i = idx[k]
            speed = (
                f", {float(col['airspeed_m_s'][i]):.0f} m/s" if trace.has("airspeed_m_s") else ""
            )
            tilt = f"tilt {float(col['tilt_deg'][i]):.0f}°"
            ax.set_title(f"t = {t[i]:.1f} s\n{tilt}{speed}", fontsize=8)
        note = (
            "Blue: wing group F1; red: tail group F2. Arrow length is "
            "proportional to thrust (same scale for both groups)."
        )
        return render(fig, key, "The aircraft at a few instants (side view)", fmt, note=note)


# --------------------------------------------------------------------------------------
# Estimate against truth (issue 30)
# --------------------------------------------------------------------------------------

#: the band's half-width in the filter's 1-sigmas
BAND_SIGMAS = 3.0
#: quantity (column name) -> panel label, in panel order; the wind's truth column
QUANTITIES = {
    "altitude_m": "altitude [m]",
    "u_m_s": "ground speed u [m/s]",
    "w_m_s": "vertical speed w (down) [m/s]",
    "pitch_deg": "pitch [deg]",
    "pitch_rate_deg_s": "pitch rate [deg/s]",
    "airspeed_m_s": "airspeed [m/s]",
    "wind_u_m_s": "wind, forward [m/s]",
    "wind_w_m_s": "wind, down [m/s]",
}
WIND_TRUTH = {"wind_u_m_s": "gust_u_m_s", "wind_w_m_s": "gust_w_m_s"}


def truth_of(cols: Columns, name: str) -> np.ndarray | None:
    """The true series of quantity ``name`` (the wind: the gust columns, calm air without)."""
    if name in WIND_TRUTH:
        return np.asarray(cols.get(WIND_TRUTH[name], np.zeros(len(cols["time_s"]))), float)
    return np.asarray(cols[name], float) if name in cols else None


def banded(cols: Columns) -> list[str]:
    """The quantities of :data:`QUANTITIES` the run records with an estimate and 1-sigma."""
    return [
        n
        for n in QUANTITIES
        if f"est_{n}" in cols and f"est_sigma_{n}" in cols and truth_of(cols, n) is not None
    ]


def outside_fraction(cols: Columns, name: str) -> float:
    """Fraction of the samples (finite band) whose truth lies outside the band."""
    truth = truth_of(cols, name)
    assert truth is not None
    est, sd = np.asarray(cols[f"est_{name}"], float), np.asarray(cols[f"est_sigma_{name}"], float)
    ok = np.isfinite(est) & np.isfinite(sd) & np.isfinite(truth)
    if not ok.any():
        return float("nan")
    return float(np.mean(np.abs(truth[ok] - est[ok]) > BAND_SIGMAS * sd[ok]))


def estimate_band_plot(cols: Columns, label: str = "") -> Any:
    """The estimate against truth with the filter's 3-sigma band (issue 30) as a report
    :class:`Plot` (PNG: dense, noisy series), or None when the run records no estimate with
    its sigma.

    One panel per estimated quantity that the run records with its 1-sigma
    (``est_<name>`` and ``est_sigma_<name>``, :data:`tiltcli.sim.estimated.SIGMAS`): the truth
    (black), the estimate (orange) and the band estimate +- 3 sigma (shaded). A consistent
    filter keeps the truth inside the band for all but about 0.3 % of the time (a Gaussian's
    two-sided 3-sigma tail); each panel's title says the fraction of samples outside it, so an
    overconfident filter shows at a glance. The wind panels read the truth from the recorded
    gust columns (``gust_u_m_s``, ``gust_w_m_s``) when the run has them, else calm air.

    The rerun view draws the same band around the estimate error
    (:func:`tiltcli.outputs.rerun_views.estimate_series`).
    """
    from tiltcli.outputs.mpl import agg

    names = banded(cols)
    if not names:
        return None
    Figure, _ = agg()
    t = np.asarray(cols["time_s"], float)
    rows = (len(names) + 1) // 2
    fig = Figure(figsize=(11.0, 2.3 * rows + 0.6), layout="constrained")
    axes = fig.subplots(rows, 2, sharex=True, squeeze=False).ravel()
    for ax, name in zip(axes, names, strict=False):
        _band_panel(ax, t, cols, name)
    for ax in axes[len(names) :]:
        ax.set_visible(False)
    for ax in axes[-2:]:
        ax.set_xlabel("time [s]")
    title = f"Estimate against truth, with the filter's ±{BAND_SIGMAS:g}σ band"
    fig.suptitle(title + (f" ({label})" if label else ""), fontsize=11)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
    return png_plot("estimate-band", title, buf.getvalue())


def _band_panel(ax: Any, t: np.ndarray, cols: Columns, name: str) -> None:
    truth = truth_of(cols, name)
    est, sd = np.asarray(cols[f"est_{name}"], float), np.asarray(cols[f"est_sigma_{name}"], float)
    ax.fill_between(
        t,
        est - BAND_SIGMAS * sd,
        est + BAND_SIGMAS * sd,
        color="#f28e2b",
        alpha=0.25,
        linewidth=0,
        label=f"±{BAND_SIGMAS:g}σ",
    )
    ax.plot(t, truth, color="black", linewidth=1.0, label="truth")
    ax.plot(t, est, color="#e15759", linewidth=0.8, label="estimate")
    out = outside_fraction(cols, name)
    ax.set_title(f"{QUANTITIES[name]}: truth outside the band {100 * out:.2f} %", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
