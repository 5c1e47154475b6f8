"""The conversion corridor figure in the manner of the paper's Figure 2 (PNG and SVG).

:func:`draw_corridor` draws a :class:`tiltcli.physics.corridor.CorridorMap` with the
configured (and optionally a derived) tilt schedule. Byte-identical for identical
input: SVG without a date and with a fixed hash salt, PNG without the Software tag.
matplotlib is imported lazily.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

if TYPE_CHECKING:  # pragma: no cover
    from tiltcli.config.schema import Config
    from tiltcli.physics.corridor import CorridorMap

Schedule = tuple[list[float], list[float]]
Style = dict[str, Any]
#: a flown (airspeed [m/s], tilt [deg]) path
Path2 = tuple[Any, Any]


def _schedule(cor: CorridorMap, cfg: Config) -> Schedule:
    """The configured schedule of the corridor's direction (the back one for a back
    corridor)."""
    sc = cfg.schedule
    if _back(cor):
        return list(sc.back_speed_m_s), list(sc.back_tilt_deg)
    return list(sc.speed_m_s), list(sc.tilt_deg)


def _back(cor: CorridorMap) -> bool:
    """Whether ``cor`` is a back-conversion corridor."""
    return getattr(cor, "direction", "forward") == "back"


def _tilt_top(cor: CorridorMap) -> float:
    """The top of the tilt grid [deg] (90, or aircraft.tilt.max_deg for a back corridor)."""
    return max(90.0, float(cor.tilt_deg[-1]))


_RC: dict[str, Any] = {
    "svg.fonttype": "none",
    "font.family": "DejaVu Sans",
    "font.size": 9.0,
    "axes.titlesize": 10.5,
    "legend.fontsize": 8.0,
    "path.simplify": True,
}

_COLORS = {
    "safe": "#cfe8c6",
    "safe_edge": "#5f9a4f",
    "stall": "#c0392b",
    "power": "#7d3c98",
    "velocity": "#d35400",
    "trim": "#555555",
    "schedule": "#1f5fa8",
    "derived": "#0e8a8a",
    "stall_region": "#f6d5d1",
    "over_speed": "#e9e9e9",
    "power_region": "#e6dcef",
}


def _tilt_grid(cor: CorridorMap) -> Any:
    """Tilt [deg] on the (speed, tilt) grid [i, j]."""
    import numpy as np

    return np.broadcast_to(cor.tilt_deg[None, :], cor.safe.shape)


class _PowerContours(NamedTuple):
    """The max-power region (slack < 0, filled) and its boundary (slack = 0) with and
    without the margin, as paths in data coordinates (None: not drawn)."""

    region: Any
    margin: Any
    raw: Any


def _power_contours(cor: CorridorMap) -> _PowerContours:
    """The contours of ``power_slack`` (and ``power_slack_raw``) on the (speed, tilt) grid,
    computed once for both panels with contourpy, as ``Axes.contourf`` / ``Axes.contour``
    compute them (algorithm ``mpl2014``, corner mask, masked where not finite): the filled
    band ``-1.01 <= slack <= 0`` when the slack goes negative, the zero line when it
    changes sign."""
    import contourpy
    import numpy as np
    from matplotlib.path import Path as MplPath

    V, T = np.meshgrid(cor.speed_m_s, cor.tilt_deg, indexing="ij")

    def generator(slack: Any) -> Any:
        return contourpy.contour_generator(
            V,
            T,
            np.ma.masked_invalid(np.asarray(slack, np.float64)),
            name="mpl2014",
            corner_mask=True,
            line_type=contourpy.LineType.SeparateCode,
            fill_type=contourpy.FillType.OuterCode,
            chunk_size=0,
        )

    def joined(vertices_and_codes: Any) -> Any:
        vertices, codes = vertices_and_codes
        if not len(vertices):
            return MplPath(np.empty((0, 2)))
        return MplPath(np.concatenate(vertices), np.concatenate(codes))

    region = None
    slack = cor.power_slack
    if np.nanmin(np.where(np.isfinite(slack), slack, np.inf)) < 0.0:
        region = joined(generator(slack).create_filled_contour(-1.01, 0.0))
    lines = []
    for slack in (cor.power_slack, cor.power_slack_raw):
        finite = slack[np.isfinite(slack)]
        changes = finite.size and finite.min() < 0.0 < finite.max()
        lines.append(joined(generator(slack).create_contour(0.0)) if changes else None)
    return _PowerContours(region, *lines)


def _path_collection(path: Any, antialiaseds: bool | None = False, **kw: Any) -> Any:
    """One path as a matplotlib ``Collection``, drawn as a ``ContourSet`` draws it."""
    from matplotlib.collections import Collection

    collection = Collection(antialiaseds=antialiaseds, **kw)
    collection.set_paths([path])
    return collection


def _draw_regions_and_lines(
    ax: Any,
    cor: CorridorMap,
    cfg: Config,
    derived: Schedule | None,
    main: bool,
    power: _PowerContours | None = None,
) -> None:
    """Shaded regions, the three boundaries (margined solid, un-margined dashed), the trim
    line and the schedules, onto ``ax`` (``power``: :func:`_power_contours`, computed here
    when not given)."""
    import numpy as np

    c = _COLORS
    v, tau = cor.speed_m_s, cor.tilt_deg
    v_end = float(v[-1])
    vs, vmax = cor.stall_min_speed_m_s, cor.velocity_max_speed_m_s
    ax.fill_betweenx(tau, 0.0, np.minimum(vs, v_end), color=c["stall_region"], lw=0, zorder=0)
    over = {"where": vmax < v_end, "color": c["over_speed"], "lw": 0, "zorder": 0}
    ax.fill_betweenx(tau, np.minimum(vmax, v_end), v_end, **over)
    ok = np.isfinite(cor.tilt_min_deg)
    lo, hi = np.where(ok, cor.tilt_min_deg, 0.0), np.where(ok, cor.tilt_max_deg, 0.0)
    ax.fill_between(v, lo, hi, where=ok, color=c["safe"], lw=0, zorder=1)
    for speeds, style in ((cor.stall_min_speed_m_s, "-"), (cor.stall_min_speed_raw_m_s, "--")):
        pos = speeds > 0
        k = min(int(np.flatnonzero(pos)[-1]) + 2, tau.size) if pos.any() else 1
        lw = 1.8 if style == "-" else 1.1
        ax.plot(speeds[:k], tau[:k], color=c["stall"], lw=lw, ls=style, zorder=4)
    power = power or _power_contours(cor)
    if power.region is not None:
        region: Style = {"facecolors": [c["power_region"]], "edgecolors": "none", "zorder": 0}
        ax.add_collection(_path_collection(power.region, **region), autolim=False)
    for path, style, lw in ((power.margin, "solid", 1.8), (power.raw, "dashed", 1.1)):
        if path is not None:
            edge: Style = {"facecolors": "none", "edgecolors": [c["power"]], "linewidths": lw}
            edge |= {"linestyles": style, "antialiaseds": None, "zorder": 4}
            ax.add_collection(_path_collection(path, **edge), autolim=False)
    ax.plot(vmax, tau, color=c["velocity"], lw=1.8, zorder=4)
    trim_v, trim_t = v, cor.trim_tilt_deg
    v0 = cor.parameters.get("trim_zero_tilt_speed_m_s", float("nan"))
    has = np.isfinite(trim_t)
    if has.any() and np.isfinite(v0) and v0 > v[has][-1]:
        trim_v, trim_t = np.append(v[has], v0), np.append(trim_t[has], 0.0)
    ax.plot(trim_v, trim_t, color=c["trim"], lw=1.2, ls="-.", zorder=5)
    sched_v, sched_t = _schedule(cor, cfg)
    ms = 4.5 if main else 3.0
    ax.plot(sched_v, sched_t, color=c["schedule"], lw=2.0, marker="o", ms=ms, zorder=6)
    if derived is not None:
        line = {"color": c["derived"], "lw": 1.4, "ls": ":", "marker": "D", "zorder": 6}
        ax.plot(derived[0], derived[1], ms=3.5 if main else 2.5, **line)


def draw_corridor(
    cor: CorridorMap,
    cfg: Config,
    png_path: Path,
    svg_path: Path | None,
    derived: Schedule | None = None,
    flown: Path2 | None = None,
) -> None:
    """Draw the corridor in the manner of the paper's Figure 2 (PNG and, unless
    ``svg_path`` is None, SVG).

    A main panel (speed against tilt: regions, boundaries, trim line, schedules, the two
    operating modes and labels), a zoom strip on the helicopter end (the max-power and
    trim lines run within a few degrees of 90 deg), the legend and a parameter note.
    """
    from tiltcli.outputs.mpl import figure, save
    from tiltcli.outputs.plots import PNG_PIL_KWARGS, legend_beside

    with figure("tiltcli-corridor", _RC, figsize=(10.0, 7.6), dpi=110) as fig:
        ax = fig.add_axes((0.075, 0.075, 0.63, 0.64))
        zoom = fig.add_axes((0.075, 0.765, 0.63, 0.145), sharex=ax)
        power = _power_contours(cor)
        _draw_regions_and_lines(zoom, cor, cfg, derived, main=False, power=power)
        _draw_regions_and_lines(ax, cor, cfg, derived, main=True, power=power)
        if flown is not None:
            for a, lw in ((ax, 1.6), (zoom, 1.2)):
                a.plot(flown[0], flown[1], color="#111111", lw=lw, zorder=10)
        _style_zoom(zoom, _tilt_top(cor), _back(cor))
        box = {"fill": False, "ec": "#888888", "lw": 0.6, "ls": ":", "zorder": 9}
        ax.axhspan(84.0, _tilt_top(cor), xmin=0.0, xmax=1.0, **box)
        _draw_modes(ax, cor, cfg)
        _label_boundaries(ax, cor)
        _style_axes(ax, cor)
        _titles_and_note(fig, cor, cfg)
        handles = _legend_handles(cor, derived)
        if flown is not None:
            from matplotlib.lines import Line2D

            handles.append(Line2D([], [], color="#111111", lw=1.6, label="flown (airspeed, tilt)"))
        legend_beside(fig, handles, anchor=(0.72, 0.91))
        save(fig, png_path, svg_path, 110, pil_kwargs=dict(PNG_PIL_KWARGS))


def draw_flown_path(
    cor: CorridorMap,
    cfg: Config,
    airspeed_m_s: Any,
    tilt_deg: Any,
    png_path: Path,
    svg_path: Path | None,
) -> None:
    """The (airspeed, tilt) path a conversion flew over the corridor of its direction (the
    paper's Figure 2 with the flight on it): :func:`draw_corridor` with ``flown``."""
    draw_corridor(cor, cfg, png_path, svg_path, flown=(airspeed_m_s, tilt_deg))


def _style_zoom(zoom: Any, top: float = 90.0, back: bool = False) -> None:
    """The zoom strip on the helicopter end (84 deg to the top of the tilt grid)."""
    zoom.set_ylim(84.0, top + 0.6)
    zoom.set_yticks([t for t in (84, 86, 88, 90, 92, 94, 96, 98, 100) if t <= top + 0.6])
    zoom.tick_params(labelbottom=False, labelsize=7.5)
    zoom.set_ylabel("\u03c4 [deg]\n(zoom)", fontsize=8)
    zoom.grid(True, color="#dddddd", lw=0.5)
    zoom.set_axisbelow(True)
    text = (
        "back: the thrust holding altitude pushes faster than drag brakes (T_v cos \u03c6 > D) "
        "left of the purple line"
        if back
        else "max power: T_h = D / cos \u03c6 > T_eff above the purple line"
    )
    where = {"transform": zoom.transAxes, "va": "bottom"}
    zoom.text(0.01, 0.06, text, color=_COLORS["power"], fontsize=7.5, **where)


def _draw_modes(ax: Any, cor: CorridorMap, cfg: Config) -> None:
    """The operating modes (paper 4.1): hover at (0, 90 deg), aeroplane along tilt 0."""
    v_end = float(cor.speed_m_s[-1])
    star = {"marker": "*", "ms": 13, "color": "#1a1a1a", "zorder": 7, "clip_on": False}
    ax.plot([0.0], [90.0], **star)
    text = {"textcoords": "offset points", "fontsize": 8.5, "zorder": 8}
    ax.annotate("helicopter mode\n(hover, tilt 90 deg)", (0.0, 90.0), xytext=(8, -30), **text)
    cruise = cfg.aircraft.envelope.cruise_speed_m_s
    v_aero = float(cor.stall_min_speed_m_s[0])
    bar = {"color": "#1a1a1a", "lw": 4.0, "solid_capstyle": "butt", "zorder": 7, "clip_on": False}
    ax.plot([min(v_aero, v_end), v_end], [0.0, 0.0], **bar)
    if cruise <= v_end:
        ax.plot([cruise], [0.0], **star)
        label = f"aeroplane mode (cruise {cruise:g} m/s)"
    else:
        label = f"aeroplane mode (tilt 0 deg; cruise {cruise:g} m/s \u2192)"
    ax.annotate(label, (v_end, 0.0), xytext=(-4, 7), ha="right", **text)


def _label_boundaries(ax: Any, cor: CorridorMap) -> None:
    """Names on the stall, velocity and power boundaries and on the safe region."""
    import numpy as np

    c = _COLORS
    v, tau = cor.speed_m_s, cor.tilt_deg
    v_end = float(v[-1])
    j = int(np.argmin(np.abs(tau - 22.0)))
    vs = cor.stall_min_speed_m_s
    text = {"textcoords": "offset points", "fontsize": 8.5, "zorder": 8}
    stall = {"ha": "right", "va": "top", "color": c["stall"]}
    ax.annotate(
        "wing stall (Eq. 5)", (float(vs[j]), float(tau[j])), xytext=(-10, -4), **stall, **text
    )
    ax.text(0.02 * v_end, 12.0, "unsafe:\nwing stall", color=c["stall"], fontsize=8, zorder=8,
            ha="left", va="center")  # fmt: skip
    vmax = cor.velocity_max_speed_m_s
    j = int(np.argmin(np.abs(vmax - 0.86 * v_end)))
    if vmax[j] <= v_end:
        at = (float(vmax[j]), float(tau[j]))
        speed = {"color": c["velocity"], "va": "bottom"}
        ax.annotate("velocity\nconstraint", at, xytext=(5, 0), **speed, **text)
    low = np.isfinite(cor.power_slack) & (cor.power_slack < 0) & (_tilt_grid(cor) < 45.0)
    if low.any():
        i, jj = np.argwhere(low)[low.sum() // 2]
        arrow = {"arrowstyle": "->", "color": c["power"], "lw": 0.8}
        power = {"color": c["power"], "arrowprops": arrow, "textcoords": "data"}
        at = (float(v[i]), float(tau[jj]))
        ax.annotate("max power", at, xytext=(0.6 * v_end, 27.0), fontsize=8.5, zorder=8, **power)
    _label_safe_region(ax, cor)


def _label_safe_region(ax: Any, cor: CorridorMap) -> None:
    import numpy as np

    v = cor.speed_m_s
    ok = np.isfinite(cor.tilt_min_deg)
    i_mid = int(np.argmin(np.abs(v - 0.8 * float(v[-1]))))
    if ok[i_mid] and cor.tilt_max_deg[i_mid] - cor.tilt_min_deg[i_mid] > 25.0:
        at = (float(v[i_mid]), cor.tilt_min_deg[i_mid] + 18.0)
        look = {"ha": "center", "va": "center", "fontsize": 9.5, "color": _COLORS["safe_edge"]}
        ax.text(*at, "safe conversion\ncorridor", zorder=3, fontweight="bold", **look)


def _style_axes(ax: Any, cor: CorridorMap) -> None:
    import numpy as np

    ax.set_xlim(0.0, float(cor.speed_m_s[-1]))
    top = _tilt_top(cor)
    ax.set_ylim(-3.0, top + 5.0)
    ax.set_yticks(np.arange(0, top + 0.1, 15))
    ax.set_xlabel("forward speed V [m/s]")
    ax.set_ylabel("tilt angle \u03c4 [deg] (90 = helicopter, 0 = aeroplane)")
    ax.grid(True, color="#dddddd", lw=0.6, zorder=-1)
    ax.set_axisbelow(True)


def _titles_and_note(fig: Any, cor: CorridorMap, cfg: Config) -> None:
    """Title, subtitle (margin, pitch, altitude, density) and the parameter note."""
    p = cor.parameters
    name = cfg.aircraft.name.replace("$", r"\$")
    what = (
        "back-conversion corridor (decelerating)"
        if _back(cor)
        else "conversion corridor (paper Figure 2)"
    )
    fig.text(0.075, 0.985, f"{name}: {what}", fontsize=11, va="top", ha="left")
    subtitle = (
        f"safety margin {p['safety_margin']:g} on thrust, lift and power; "
        f"pitch {p['design_pitch_deg']:g} deg; ISA {p['altitude_m']:g} m "
        f"(\u03c1 = {p['air_density_kg_m3']:.3f} kg/m\u00b3)"
    )
    fig.text(0.075, 0.955, subtitle, fontsize=9, va="top", ha="left", color="#333333")
    note = (
        f"W = {p['weight_n'] / 1e3:.1f} kN, T_max = {p['max_thrust_n'] / 1e3:.1f} kN, "
        f"S = {p['wing_area_m2']:.1f} m\u00b2\nC_Lmax = {p['cl_max']:.3f} "
        f"(wing {p['cl_max_wing']:.3f} + tail)\n"
        f"P_avail = {p['power_available_w'] / 1e6:.2f} MW"
    )
    fig.text(0.72, 0.075, note, fontsize=8, va="bottom", ha="left", color="#333333")


def _legend_handles(cor: CorridorMap, derived: Schedule | None) -> list[Any]:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    c = _COLORS
    p = cor.parameters
    m_pct = f"{100 * p['safety_margin']:g} %"
    power, schedule = ("unsafe: max power", "tilt schedule [schedule] (5.1)")
    if _back(cor):
        power, schedule = (
            "unsafe: cannot brake (T_v cos \u03c6 > D)",
            "back tilt schedule [schedule]",
        )

    def line(color: str, label: str, lw: float = 1.8, **kw: Any) -> Any:
        return Line2D([], [], color=color, lw=lw, label=label, **kw)

    handles = [
        Patch(facecolor=c["safe"], edgecolor=c["safe_edge"], label=f"safe region (margin {m_pct})"),
        Patch(facecolor=c["stall_region"], label="unsafe: wing stall"),
        Patch(facecolor=c["power_region"], label=power),
        Patch(facecolor=c["over_speed"], label="unsafe: above the velocity constraint"),
        line(c["stall"], "wing stall (Eq. 5), with margin"),
        line(c["stall"], "wing stall, no margin", 1.1, ls="--"),
        line(c["power"], "max power (4.3), with margin"),
        line(c["power"], "max power, no margin", 1.1, ls="--"),
        line(c["velocity"], "velocity constraint (4.4)"),
        line(c["trim"], f"trim line (level, pitch {p['design_pitch_deg']:g} deg)", 1.2, ls="-."),
        line(c["schedule"], schedule, 2.0, marker="o", ms=4.5),
    ]
    if derived is not None:
        handles.append(line(c["derived"], "derived schedule", 1.6, ls=":", marker="D", ms=3.5))
    handles.append(line("#1a1a1a", "helicopter / aeroplane mode", 4.0, marker="*", ms=10))
    return handles


def flown_path_plot(run: Any, columns: Any) -> Any:
    """The report's figure of a conversion run: its flown (airspeed, tilt) path over the
    corridor of its direction (``run.json`` ``direction``), computed from the run's own
    ``config.toml`` at its starting altitude; a :class:`tiltcli.outputs.plots.Plot` (PNG),
    or None when the run has no configuration or no airspeed and tilt columns."""
    import tempfile

    from tiltcli.config import load
    from tiltcli.outputs.plots import png_plot
    from tiltcli.outputs.rerun_views import start_altitude_m
    from tiltcli.physics.corridor import compute_corridor

    cfg_path = Path(run.path) / "config.toml"
    if not cfg_path.is_file() or "airspeed_m_s" not in columns or "tilt_deg" not in columns:
        return None
    back = run.meta.get("direction") == "back"
    try:
        cfg, _ = load(cfg_path, None, [])
    except (ValueError, OSError):
        return None
    altitude = start_altitude_m(columns)
    cor = compute_corridor(cfg, altitude, direction="back" if back else "forward")
    with tempfile.TemporaryDirectory() as tmp:  # the report embeds the PNG alone
        png = Path(tmp) / "flown.png"
        draw_flown_path(cor, cfg, columns["airspeed_m_s"], columns["tilt_deg"], png, None)
        data = png.read_bytes()
    what = "back-conversion" if back else "conversion"
    title = f"Flown (airspeed, tilt) path over the {what} corridor ({altitude:g} m)"
    return png_plot("flown-corridor", title, data)
