"""``tiltcli corridor``: the conversion corridor (paper section 4, Figure 2).

Registered by the top-level app as ``app.command("corridor")(corridor)``.
"""

from __future__ import annotations

import enum
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from tiltcli.cli import common
from tiltcli.cli.common import ReportOpt, RunOptions, UsageError

if TYPE_CHECKING:  # pragma: no cover
    from tiltcli.config.schema import Config
    from tiltcli.physics.corridor import Corridor, ScheduleViolation

DERIVE_FRACTION = 0.5
"""--derive-schedule: how far from tilt_min towards min(tilt_max, trim line) the schedule lies."""


class Format(enum.StrEnum):
    table = "table"
    json = "json"
    toml = "toml"


FormatOpt = Annotated[
    Format,
    typer.Option(
        "--format",
        "-f",
        help="table: a short summary; json: corridor.json on stdout; toml: the "
        "--derive-schedule [schedule] table alone on stdout (the summary on stderr), so "
        "'> schedule.toml' is valid TOML.",
    ),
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
Direction = common.Direction


@common.run_command
def corridor(
    run: RunOptions,
    format: FormatOpt = Format.table,
    derive_schedule: DeriveOpt = None,
    altitude_m: common.AltitudeOpt = common.ALTITUDE_M,
    report: ReportOpt = False,
    direction: common.DirectionOpt = Direction.forward,
    quiet: common.QuietOpt = False,
) -> None:
    """The conversion corridor (paper section 4, Figure 2): the (speed, tilt) region where
    the wing-stall (Eq. 5), maximum-power and velocity constraints hold with the safety
    margin, the trim line, and whether the configured tilt schedule stays inside
    (section 5.1). --direction back: the back-conversion's corridor (the same bounds for a
    decelerating aircraft, tilt up to aircraft.tilt.max_deg) with the back schedule, and
    the deceleration available.

    Writes corridor.json, corridor.png, corridor.svg, run.json and config.toml to the run
    directory, also when the schedule leaves the corridor (the figure shows where).

    Exit codes: 0 done and the schedule stays inside the corridor (or --derive-schedule
    derived one), 1 done and the configured schedule leaves it, 2 bad input or an empty
    corridor.
    """
    from tiltcli.config import load, to_toml
    from tiltcli.outputs.corridor_plot import draw_corridor
    from tiltcli.outputs.formats import dumps_json
    from tiltcli.physics import corridor as phys

    with common.user_errors():
        common.check_out(run)
        cfg, _ = load(run.config, None, run.sets)
        if not (math.isfinite(altitude_m) and 0.0 <= altitude_m <= 20000.0):
            raise UsageError(f"--altitude-m must be within 0-20000 m (got {altitude_m})")
        back = direction.value == "back"
        if back and derive_schedule is not None:
            raise UsageError("--derive-schedule derives the forward schedule only")
        if format is Format.toml and derive_schedule is None:
            raise UsageError("--format toml prints the --derive-schedule table: give both")
        cor = phys.compute_corridor(cfg, altitude_m, direction="back" if back else "forward")
        try:
            phys.check_not_empty(cor, cfg)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        violations = phys.schedule_inside(cor, cfg)
        derived: tuple[list[float], list[float]] | None = None
        if derive_schedule is not None:
            try:
                derived = phys.derive_schedule(cor, derive_schedule, DERIVE_FRACTION)
            except ValueError as exc:
                raise UsageError(str(exc)) from None

    data = corridor_json(cor, cfg, violations, derived)
    if back:
        data["deceleration"] = deceleration_json(cfg, cor, altitude_m)
    with common.open_run_dir(run, "corridor") as rd:
        rd.write_json("corridor.json", data)
        common.write_identity(rd, common.run_identity("corridor", cfg, runs=[]), to_toml(cfg))
        draw_corridor(cor, cfg, rd.file("corridor.png"), rd.file("corridor.svg"), derived)
    final = rd.path
    common.finish(final, report, quiet=quiet and format is Format.table)

    leaves = bool(violations) and derived is None  # the configured schedule is the verdict
    if violations and not leaves:
        typer.echo(f"warning: {_violation_text(violations)}", err=True)
    if format is Format.json:
        typer.echo(dumps_json(data), nl=False)
        typer.echo(f"run directory: {final}", err=True)
    elif not quiet:
        decel = data.get("deceleration")
        _summary(cor, cfg, violations, final, decel, err=format is Format.toml)
    if derived is not None:
        block = schedule_toml(derived, derive_schedule or 0, cfg, altitude_m)
        typer.echo(
            block, err=format is not Format.toml and (quiet or format is Format.json), nl=False
        )
    if leaves:
        typer.echo(f"verdict: {_violation_text(violations)}", err=True)
        raise typer.Exit(1)


def deceleration_json(cfg: Config, cor: Corridor, altitude_m: float) -> dict[str, Any]:
    """The back corridor's deceleration table: the largest steady deceleration at each
    speed (:func:`tiltcli.physics.corridor.deceleration_available`), the planned profile's
    deceleration there (at that reference speed, before its jerk limit), and the least time
    from the zero-pitch trim speed to hover the available deceleration allows."""
    import numpy as np

    from tiltcli.controllers.law import planned_deceleration
    from tiltcli.physics import corridor as phys
    from tiltcli.physics import params as P
    from tiltcli.physics import trim as trim_mod

    v_trim = trim_mod.zero_pitch_trim_speed(cfg, altitude_m)
    speeds = np.append(np.arange(1.0, v_trim, 1.0), v_trim)
    avail = phys.deceleration_available(cfg, speeds, altitude_m, cor)
    p = P.pack(cfg)
    p[P.BACK_JERK] = 1e9  # the profile's plateau, without the jerk-limited arrival
    planned = [float(planned_deceleration(float(v), p)) for v in speeds]
    return {
        "speed_m_s": [float(v) for v in speeds],
        "available_m_s2": phys.nan_to_none(avail),
        "planned_m_s2": planned,
        "trim_speed_m_s": float(v_trim),
        "minimum_time_to_hover_s": phys.minimum_time_to_hover_s(speeds, avail),
    }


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
    """The content of ``corridor.json`` (the schedule of the corridor's direction)."""
    from tiltcli.physics.corridor import nan_to_none

    sch = cfg.schedule
    speeds, tilts = sch.speed_m_s, sch.tilt_deg
    if cor.direction == "back":
        speeds, tilts = sch.back_speed_m_s, sch.back_tilt_deg
    data: dict[str, Any] = {
        "direction": cor.direction,
        "speed_m_s": nan_to_none(cor.speed_m_s),
        "tilt_min_deg": nan_to_none(cor.tilt_min_deg),
        "tilt_max_deg": nan_to_none(cor.tilt_max_deg),
        "boundaries": cor.boundaries(),
        "trim_tilt_deg": nan_to_none(cor.trim_tilt_deg),
        "schedule": [{"speed_m_s": v, "tilt_deg": t} for v, t in zip(speeds, tilts, strict=True)],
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


def _summary(
    cor: Corridor,
    cfg: Config,
    violations: list[ScheduleViolation],
    path: Path,
    decel: dict[str, Any] | None = None,
    err: bool = False,
) -> None:
    import numpy as np
    from rich.console import Console
    from rich.table import Table

    p = cor.parameters
    v, tau = cor.speed_m_s, cor.tilt_deg
    what = "back-conversion corridor" if cor.direction == "back" else "conversion corridor"
    table = Table(title=f"{cfg.aircraft.name}: {what}", show_header=True)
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
    if decel is not None:
        for speed, avail, plan in zip(
            decel["speed_m_s"], decel["available_m_s2"], decel["planned_m_s2"], strict=True
        ):
            if round(speed) % 10 == 0 or speed == decel["speed_m_s"][-1]:
                table.add_row(
                    f"deceleration at {speed:.1f} m/s: available / planned",
                    f"{_fmt(avail, 'm/s^2', 2)} / {plan:.2f} m/s^2",
                )
        table.add_row(
            "least time to hover (available deceleration)",
            _fmt(decel["minimum_time_to_hover_s"], "s"),
        )
    console = Console(stderr=err)
    console.print(table)
    console.print(f"run directory: {path}", markup=False, highlight=False)
