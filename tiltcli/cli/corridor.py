"""``tiltcli corridor``: the conversion corridor (paper section 4, Figure 2).

Registered by the top-level app as ``app.command("corridor")(corridor)``.
"""

from __future__ import annotations

import enum
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from tiltcli.cli.common import (
    ConfigOpt,
    OutOpt,
    SetOpt,
    UsageError,
    run_identity,
    user_errors,
)

if TYPE_CHECKING:  # pragma: no cover
    from tiltcli.config.schema import Config
    from tiltcli.physics.corridor import Corridor, ScheduleViolation

DERIVE_FRACTION = 0.5
"""--derive-schedule: how far from tilt_min towards min(tilt_max, trim line) the schedule lies."""


class Format(enum.StrEnum):
    table = "table"
    json = "json"


FormatOpt = Annotated[
    Format,
    typer.Option("--format", "-f", help="table: a short summary; json: corridor.json on stdout."),
]
DeriveOpt = Annotated[
    int | None,
    typer.Option(
        "--derive-schedule",
        min=1,
        max=50,
        metavar="N",
        help="Print a schedule TOML table inside the corridor, in N linear segments "
        "(halfway between the stall bound and the trim line, ending at 0 deg). The "
        "configured schedule leaving the corridor is then a warning, not an error.",
    ),
]
AltitudeOpt = Annotated[
    float, typer.Option("--altitude-m", help="ISA altitude of the corridor in metres, 0-20000.")
]


def corridor(
    config: ConfigOpt = None,
    set_: SetOpt = None,
    out: OutOpt = None,
    format: FormatOpt = Format.table,
    derive_schedule: DeriveOpt = None,
    altitude_m: AltitudeOpt = 0.0,
    report: Annotated[
        bool, typer.Option("--report", help="Also build report.html in the run directory.")
    ] = False,
) -> None:
    """The conversion corridor (paper section 4, Figure 2): the (speed, tilt) region where
    the wing-stall (Eq. 5), maximum-power and velocity constraints hold with the safety
    margin, the trim line, and whether the configured tilt schedule stays inside
    (section 5.1).

    Writes corridor.json, corridor.png, corridor.svg, run.json and config.toml to the run
    directory. Exit 2 on bad input, an empty corridor, or a schedule leaving the corridor.
    """
    from tiltcli.config import load, to_toml
    from tiltcli.outputs.writers import RunDir, default_run_dir, dumps_json
    from tiltcli.physics import corridor as phys

    with user_errors():
        cfg, _ = load(config, None, list(set_ or []))
        if not (math.isfinite(altitude_m) and 0.0 <= altitude_m <= 20000.0):
            raise UsageError(f"--altitude-m must be within 0-20000 m (got {altitude_m})")
        cor = phys.compute_corridor(cfg, altitude_m)
        if cor.is_empty:
            raise UsageError(
                f"the conversion corridor is empty: no safe tilt at any speed in "
                f"0-{cfg.corridor.speed_max_m_s:g} m/s (T_eff = "
                f"{cor.parameters['max_thrust_eff_n']:.0f} N, "
                f"W = {cor.parameters['weight_n']:.0f} N, "
                f"corridor.safety_margin = {cfg.corridor.safety_margin:g}); raise "
                "corridor.speed_max_m_s or lower the margin"
            )
        violations = phys.schedule_inside(cor, cfg)
        derived: tuple[list[float], list[float]] | None = None
        if derive_schedule is not None:
            try:
                derived = phys.derive_schedule(cor, derive_schedule, DERIVE_FRACTION)
            except ValueError as exc:
                raise UsageError(str(exc)) from None
        elif violations:
            raise UsageError(_violation_text(violations))

    data = corridor_json(cor, cfg, violations, derived)
    path = out or default_run_dir("corridor")
    rd = RunDir(path)
    try:
        rd.write_json("corridor.json", data)
        rd.write_json(
            "run.json",
            run_identity("corridor", cfg, runs=[]),
        )
        rd.write_text("config.toml", to_toml(cfg))
        draw_corridor(cor, cfg, rd.tmp / "corridor.png", rd.tmp / "corridor.svg", derived)
    except BaseException:
        rd.abort()
        raise
    final = rd.commit()
    if report:
        from tiltcli.outputs.report import build_report

        build_report([final])

    if violations:
        typer.echo(f"warning: {_violation_text(violations)}", err=True)
    if format is Format.json:
        typer.echo(dumps_json(data), nl=False)
        typer.echo(f"run directory: {final}", err=True)
    else:
        _summary(cor, cfg, violations, final)
    if derived is not None:
        block = schedule_toml(derived, derive_schedule or 0, cfg, altitude_m)
        typer.echo(block, err=format is Format.json, nl=False)


def _violation_text(violations: list[ScheduleViolation]) -> str:
    text = violations[0].message()
    if len(violations) > 1:
        text += (
            f"; {len(violations)} grid speeds in all, {violations[0].speed_m_s:.1f}-"
            f"{violations[-1].speed_m_s:.1f} m/s (tiltcli corridor --derive-schedule 7 "
            "prints one inside)"
        )
    return text


def corridor_json(
    cor: Corridor,
    cfg: Config,
    violations: list[ScheduleViolation],
    derived: tuple[list[float], list[float]] | None = None,
) -> dict[str, Any]:
    """The content of ``corridor.json``."""
    from tiltcli.physics.corridor import nan_to_none

    sch = cfg.schedule
    data: dict[str, Any] = {
        "speed_m_s": nan_to_none(cor.speed_m_s),
        "tilt_min_deg": nan_to_none(cor.tilt_min_deg),
        "tilt_max_deg": nan_to_none(cor.tilt_max_deg),
        "boundaries": cor.boundaries(),
        "trim_tilt_deg": nan_to_none(cor.trim_tilt_deg),
        "schedule": [
            {"speed_m_s": v, "tilt_deg": t}
            for v, t in zip(sch.speed_m_s, sch.tilt_deg, strict=True)
        ],
        "schedule_inside": not violations,
        "violations": [v.to_dict() for v in violations],
        "parameters": {"aircraft_name": cfg.aircraft.name, **cor.parameters},
    }
    if derived is not None:
        data["derived_schedule"] = [
            {"speed_m_s": v, "tilt_deg": t} for v, t in zip(*derived, strict=True)
        ]
    return data


def schedule_toml(
    derived: tuple[list[float], list[float]], segments: int, cfg: Config, altitude_m: float
) -> str:
    """A ``[schedule]`` TOML block to paste into the aircraft file."""
    speeds = ", ".join(f"{v:g}" if v != int(v) else f"{v:.1f}" for v in derived[0])
    tilts = ", ".join(f"{t:g}" if t != int(t) else f"{t:.1f}" for t in derived[1])
    return (
        f"# tiltcli corridor --derive-schedule {segments}: {segments} linear segments "
        f"{DERIVE_FRACTION:g} of the way from the stall bound\n"
        f"# to the lower of tilt_max and the trim line (margin {cfg.corridor.safety_margin:g}, "
        f"pitch {cfg.corridor.design_pitch_deg:g} deg, ISA {altitude_m:g} m)\n"
        "[schedule]\n"
        f"speed_m_s = [{speeds}]\n"
        f"tilt_deg = [{tilts}]\n"
    )


def _fmt(value: float | None, unit: str, digits: int = 1) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    return f"{value:.{digits}f} {unit}"


def _summary(cor: Corridor, cfg: Config, violations: list[ScheduleViolation], path: Path) -> None:
    import numpy as np
    from rich.console import Console
    from rich.table import Table

    p = cor.parameters
    v, tau = cor.speed_m_s, cor.tilt_deg
    table = Table(title=f"{cfg.aircraft.name}: conversion corridor", show_header=True)
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_row(
        "margin / design pitch / altitude",
        f"{p['safety_margin']:g} / {p['design_pitch_deg']:g} deg / {p['altitude_m']:g} m",
    )
    table.add_row("C_Lmax (wing + tail) / wing", f"{p['cl_max']:.3f} / {p['cl_max_wing']:.3f}")
    table.add_row(
        "stall speed at tilt 0 deg (no margin)",
        f"{_fmt(float(cor.stall_min_speed_m_s[0]), 'm/s')} "
        f"({_fmt(float(cor.stall_min_speed_raw_m_s[0]), 'm/s')})",
    )
    table.add_row("tilt_min at 0 m/s", _fmt(float(cor.tilt_min_deg[0]), "deg", 2))
    for target in (90.0, 88.0, 85.0):
        j = int(np.argmin(np.abs(tau - target)))
        pw = float(cor.power_max_speed_m_s[j])
        limited = math.isfinite(pw) and pw < v[-1]
        table.add_row(
            f"max-power limit at tilt {tau[j]:g} deg",
            _fmt(pw, "m/s") if limited else f"beyond {v[-1]:g} m/s",
        )
    for target in (90.0, 60.0, 0.0):
        j = int(np.argmin(np.abs(tau - target)))
        table.add_row(
            f"velocity limit at tilt {tau[j]:g} deg",
            _fmt(float(cor.velocity_max_speed_m_s[j]), "m/s"),
        )
    trim = np.isfinite(cor.trim_tilt_deg)
    table.add_row("trim line ends at", _fmt(float(v[trim][-1]), "m/s") if trim.any() else "-")
    inside = (
        "yes"
        if not violations
        else (f"no ({len(violations)} grid speeds, first {violations[0].speed_m_s:.1f} m/s)")
    )
    table.add_row("schedule inside", inside)
    console = Console()
    console.print(table)
    console.print(f"run directory: {path}", markup=False, highlight=False)


# --------------------------------------------------------------------------------------
# Figure 2
# --------------------------------------------------------------------------------------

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


def _tilt_grid(cor: Corridor) -> Any:
    """Tilt [deg] on the (speed, tilt) grid [i, j]."""
    import numpy as np

    return np.broadcast_to(cor.tilt_deg[None, :], cor.safe.shape)


def _draw_regions_and_lines(
    ax: Any, cor: Corridor, cfg: Config, derived: tuple[list[float], list[float]] | None, main: bool
) -> None:
    """Shaded regions, the three boundaries (margined solid, un-margined dashed), the trim
    line and the schedules, onto ``ax``."""
    import numpy as np

    c = _COLORS
    v, tau = cor.speed_m_s, cor.tilt_deg
    v_end = float(v[-1])
    vs, vmax = cor.stall_min_speed_m_s, cor.velocity_max_speed_m_s
    ax.fill_betweenx(tau, 0.0, np.minimum(vs, v_end), color=c["stall_region"], lw=0, zorder=0)
    ax.fill_betweenx(
        tau,
        np.minimum(vmax, v_end),
        v_end,
        where=vmax < v_end,
        color=c["over_speed"],
        lw=0,
        zorder=0,
    )
    ok = np.isfinite(cor.tilt_min_deg)
    ax.fill_between(
        v,
        np.where(ok, cor.tilt_min_deg, 0.0),
        np.where(ok, cor.tilt_max_deg, 0.0),
        where=ok,
        color=c["safe"],
        lw=0,
        zorder=1,
    )
    for speeds, style in ((cor.stall_min_speed_m_s, "-"), (cor.stall_min_speed_raw_m_s, "--")):
        pos = speeds > 0
        k = min(int(np.flatnonzero(pos)[-1]) + 2, tau.size) if pos.any() else 1
        ax.plot(
            speeds[:k],
            tau[:k],
            color=c["stall"],
            lw=1.8 if style == "-" else 1.1,
            ls=style,
            zorder=4,
        )
    V, T = np.meshgrid(v, tau, indexing="ij")
    slack = cor.power_slack
    if np.nanmin(np.where(np.isfinite(slack), slack, np.inf)) < 0.0:
        ax.contourf(
            V,
            T,
            np.ma.masked_invalid(slack),
            levels=[-1.01, 0.0],
            colors=[c["power_region"]],
            zorder=0,
        )
    for slack, style, lw in ((cor.power_slack, "solid", 1.8), (cor.power_slack_raw, "dashed", 1.1)):
        finite = slack[np.isfinite(slack)]
        if finite.size and finite.min() < 0.0 < finite.max():
            ax.contour(
                V,
                T,
                np.ma.masked_invalid(slack),
                levels=[0.0],
                colors=[c["power"]],
                linewidths=lw,
                linestyles=style,
                zorder=4,
            )
    ax.plot(vmax, tau, color=c["velocity"], lw=1.8, zorder=4)
    trim_v, trim_t = v, cor.trim_tilt_deg
    v0 = cor.parameters.get("trim_zero_tilt_speed_m_s", float("nan"))
    has = np.isfinite(trim_t)
    if has.any() and np.isfinite(v0) and v0 > v[has][-1]:
        trim_v, trim_t = np.append(v[has], v0), np.append(trim_t[has], 0.0)
    ax.plot(trim_v, trim_t, color=c["trim"], lw=1.2, ls="-.", zorder=5)
    ax.plot(
        list(cfg.schedule.speed_m_s),
        list(cfg.schedule.tilt_deg),
        color=c["schedule"],
        lw=2.0,
        marker="o",
        ms=4.5 if main else 3.0,
        zorder=6,
    )
    if derived is not None:
        ax.plot(
            derived[0],
            derived[1],
            color=c["derived"],
            lw=1.4,
            ls=":",
            marker="D",
            ms=3.5 if main else 2.5,
            zorder=6,
        )


def draw_corridor(
    cor: Corridor,
    cfg: Config,
    png_path: Path,
    svg_path: Path,
    derived: tuple[list[float], list[float]] | None = None,
) -> None:
    """Draw the corridor in the manner of the paper's Figure 2 (PNG and SVG).

    Byte-identical for identical input: SVG without a date and with a fixed hash salt,
    PNG without the Software tag.
    """
    import matplotlib as mpl
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    rc: Any = {
        "svg.hashsalt": "tiltcli-corridor",
        "svg.fonttype": "none",
        "font.family": "DejaVu Sans",
        "font.size": 9.0,
        "axes.titlesize": 10.5,
        "legend.fontsize": 8.0,
        "path.simplify": True,
    }
    v, tau = cor.speed_m_s, cor.tilt_deg
    v_end = float(v[-1])
    c = _COLORS
    with mpl.rc_context(rc):
        fig = Figure(figsize=(10.0, 7.6), dpi=110)
        FigureCanvasAgg(fig)
        ax = fig.add_axes((0.075, 0.075, 0.63, 0.64))
        # zoom strip on the helicopter end: the max-power (drag) line and the trim line run
        # within a few degrees of 90 deg and would be lost at full scale
        zoom = fig.add_axes((0.075, 0.765, 0.63, 0.145), sharex=ax)
        _draw_regions_and_lines(zoom, cor, cfg, derived, main=False)
        _draw_regions_and_lines(ax, cor, cfg, derived, main=True)
        zoom.set_ylim(84.0, 90.6)
        zoom.set_yticks([84, 86, 88, 90])
        zoom.tick_params(labelbottom=False, labelsize=7.5)
        zoom.set_ylabel("\u03c4 [deg]\n(zoom)", fontsize=8)
        zoom.grid(True, color="#dddddd", lw=0.5)
        zoom.set_axisbelow(True)
        zoom.text(
            0.01,
            0.06,
            "max power: T_h = D / cos \u03c6 > T_eff above the purple line",
            color=c["power"],
            fontsize=7.5,
            transform=zoom.transAxes,
            va="bottom",
        )
        ax.axhspan(
            84.0, 90.0, xmin=0.0, xmax=1.0, fill=False, ec="#888888", lw=0.6, ls=":", zorder=9
        )
        # operating modes (paper 4.1)
        ax.plot([0.0], [90.0], marker="*", ms=13, color="#1a1a1a", zorder=7, clip_on=False)
        ax.annotate(
            "helicopter mode\n(hover, tilt 90 deg)",
            (0.0, 90.0),
            xytext=(8, -30),
            textcoords="offset points",
            fontsize=8.5,
            zorder=8,
        )
        cruise = cfg.aircraft.envelope.cruise_speed_m_s
        v_aero = float(cor.stall_min_speed_m_s[0])
        ax.plot(
            [min(v_aero, v_end), v_end],
            [0.0, 0.0],
            color="#1a1a1a",
            lw=4.0,
            solid_capstyle="butt",
            zorder=7,
            clip_on=False,
        )
        if cruise <= v_end:
            ax.plot([cruise], [0.0], marker="*", ms=13, color="#1a1a1a", zorder=7, clip_on=False)
            text = f"aeroplane mode (cruise {cruise:g} m/s)"
        else:
            text = f"aeroplane mode (tilt 0 deg; cruise {cruise:g} m/s \u2192)"
        ax.annotate(
            text,
            (v_end, 0.0),
            xytext=(-4, 7),
            textcoords="offset points",
            ha="right",
            fontsize=8.5,
            zorder=8,
        )
        # boundary labels
        vs = cor.stall_min_speed_m_s
        j = int(np.argmin(np.abs(tau - 22.0)))
        ax.annotate(
            "wing stall (Eq. 5)",
            (float(vs[j]), float(tau[j])),
            xytext=(-10, -4),
            textcoords="offset points",
            ha="right",
            va="top",
            color=c["stall"],
            fontsize=8.5,
            zorder=8,
        )
        ax.text(
            0.02 * v_end,
            12.0,
            "unsafe:\nwing stall",
            color=c["stall"],
            fontsize=8,
            ha="left",
            va="center",
            zorder=8,
        )
        vmax = cor.velocity_max_speed_m_s
        j = int(np.argmin(np.abs(vmax - 0.86 * v_end)))
        if vmax[j] <= v_end:
            ax.annotate(
                "velocity\nconstraint",
                (float(vmax[j]), float(tau[j])),
                xytext=(5, 0),
                textcoords="offset points",
                color=c["velocity"],
                fontsize=8.5,
                va="bottom",
                zorder=8,
            )
        low = np.isfinite(cor.power_slack) & (cor.power_slack < 0) & (_tilt_grid(cor) < 45.0)
        if low.any():
            i, jj = np.argwhere(low)[low.sum() // 2]
            ax.annotate(
                "max power",
                (float(v[i]), float(tau[jj])),
                xytext=(0.6 * v_end, 27.0),
                textcoords="data",
                color=c["power"],
                fontsize=8.5,
                zorder=8,
                arrowprops={"arrowstyle": "->", "color": c["power"], "lw": 0.8},
            )
        ok = np.isfinite(cor.tilt_min_deg)
        i_mid = int(np.argmin(np.abs(v - 0.8 * v_end)))
        if ok[i_mid] and cor.tilt_max_deg[i_mid] - cor.tilt_min_deg[i_mid] > 25.0:
            ax.text(
                float(v[i_mid]),
                cor.tilt_min_deg[i_mid] + 18.0,
                "safe conversion\ncorridor",
                ha="center",
                va="center",
                fontsize=9.5,
                color=c["safe_edge"],
                zorder=3,
                fontweight="bold",
            )
        ax.set_xlim(0.0, v_end)
        ax.set_ylim(-3.0, 95.0)
        ax.set_yticks(np.arange(0, 91, 15))
        ax.set_xlabel("forward speed V [m/s]")
        ax.set_ylabel("tilt angle \u03c4 [deg] (90 = helicopter, 0 = aeroplane)")
        ax.grid(True, color="#dddddd", lw=0.6, zorder=-1)
        ax.set_axisbelow(True)
        p = cor.parameters
        name = cfg.aircraft.name.replace("$", r"\$")
        fig.text(
            0.075,
            0.985,
            f"{name}: conversion corridor (paper Figure 2)",
            fontsize=11,
            va="top",
            ha="left",
        )
        fig.text(
            0.075,
            0.955,
            f"safety margin {p['safety_margin']:g} on thrust, lift and power; "
            f"pitch {p['design_pitch_deg']:g} deg; ISA {p['altitude_m']:g} m "
            f"(\u03c1 = {p['air_density_kg_m3']:.3f} kg/m\u00b3)",
            fontsize=9,
            va="top",
            ha="left",
            color="#333333",
        )
        m_pct = f"{100 * p['safety_margin']:g} %"
        handles = [
            Patch(
                facecolor=c["safe"], edgecolor=c["safe_edge"], label=f"safe region (margin {m_pct})"
            ),
            Patch(facecolor=c["stall_region"], label="unsafe: wing stall"),
            Patch(facecolor=c["power_region"], label="unsafe: max power"),
            Patch(facecolor=c["over_speed"], label="unsafe: above the velocity constraint"),
            Line2D([], [], color=c["stall"], lw=1.8, label="wing stall (Eq. 5), with margin"),
            Line2D([], [], color=c["stall"], lw=1.1, ls="--", label="wing stall, no margin"),
            Line2D([], [], color=c["power"], lw=1.8, label="max power (4.3), with margin"),
            Line2D([], [], color=c["power"], lw=1.1, ls="--", label="max power, no margin"),
            Line2D([], [], color=c["velocity"], lw=1.8, label="velocity constraint (4.4)"),
            Line2D(
                [],
                [],
                color=c["trim"],
                lw=1.2,
                ls="-.",
                label=f"trim line (level, pitch {p['design_pitch_deg']:g} deg)",
            ),
            Line2D(
                [],
                [],
                color=c["schedule"],
                lw=2.0,
                marker="o",
                ms=4.5,
                label="tilt schedule [schedule] (5.1)",
            ),
        ]
        if derived is not None:
            handles.append(
                Line2D(
                    [],
                    [],
                    color=c["derived"],
                    lw=1.6,
                    ls=":",
                    marker="D",
                    ms=3.5,
                    label="derived schedule",
                )
            )
        handles.append(
            Line2D(
                [],
                [],
                color="#1a1a1a",
                marker="*",
                ms=10,
                lw=4.0,
                label="helicopter / aeroplane mode",
            )
        )
        fig.legend(
            handles=handles,
            loc="upper left",
            bbox_to_anchor=(0.72, 0.91),
            frameon=False,
            borderaxespad=0.0,
        )
        note = (
            f"W = {p['weight_n'] / 1e3:.1f} kN, T_max = {p['max_thrust_n'] / 1e3:.1f} kN, "
            f"S = {p['wing_area_m2']:.1f} m\u00b2\nC_Lmax = {p['cl_max']:.3f} "
            f"(wing {p['cl_max_wing']:.3f} + tail)\n"
            f"P_avail = {p['power_available_w'] / 1e6:.2f} MW"
        )
        fig.text(0.72, 0.075, note, fontsize=8, va="bottom", ha="left", color="#333333")
        fig.savefig(png_path, format="png", metadata={"Software": None})
        fig.savefig(svg_path, format="svg", metadata={"Date": None})
