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
    from tiltcli.physics.corridor import CorridorMap, ScheduleViolation


Format = enum.StrEnum("Format", ["table", "json", "toml"])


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
    from tiltcli.app import corridor as app
    from tiltcli.config import load
    from tiltcli.outputs.formats import dumps_json

    with common.user_errors():
        common.check_out(run)
        cfg, _ = load(run.config, None, run.sets)
        app.check_altitude(altitude_m)
        if format is Format.toml and derive_schedule is None:
            raise UsageError("--format toml prints the --derive-schedule table: give both")
        res = app.corridor(
            cfg, altitude_m, direction=direction.value, derive_segments=derive_schedule
        )

    data = res.data()
    with common.open_run_dir(run, "corridor") as rd:
        res.write(rd, data)
    final = rd.path
    common.finish(final, report, quiet=quiet and format is Format.table)

    violations = res.violations
    if violations and not res.leaves:
        typer.echo(f"warning: {app.violation_text(violations)}", err=True)
    if format is Format.json:
        typer.echo(dumps_json(data), nl=False)
        typer.echo(f"run directory: {final}", err=True)
    elif not quiet:
        decel = data.get("deceleration")
        _summary(res.corridor, cfg, violations, final, decel, err=format is Format.toml)
    block = res.schedule_toml()
    if block is not None:
        typer.echo(
            block, err=format is not Format.toml and (quiet or format is Format.json), nl=False
        )
    if res.leaves:
        typer.echo(f"verdict: {app.violation_text(violations)}", err=True)
        raise typer.Exit(1)


def _fmt(value: float | None, unit: str, digits: int = 1) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    return f"{value:.{digits}f} {unit}"


def _summary(
    cor: CorridorMap,
    cfg: Config,
    violations: list[ScheduleViolation],
    path: Path,
    decel: dict[str, Any] | None = None,
    err: bool = False,
) -> None:
    import numpy as np
    from rich.console import Console

    from tiltcli.cli.tables import keep_whole, new_table

    p = cor.parameters
    v, tau = cor.speed_m_s, cor.tilt_deg
    what = "back-conversion corridor" if cor.direction == "back" else "conversion corridor"
    table = new_table(f"{cfg.aircraft.name}: {what}", "quantity", "value", right=("value",))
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
                    f"deceleration at {speed:.1f} m/s: available / schedule limit",
                    f"{_fmt(avail, 'm/s^2', 2)} / {plan:.2f} m/s^2",
                )
        table.add_row(
            "least time to hover (available deceleration)",
            _fmt(decel["minimum_time_to_hover_s"], "s"),
        )
    console = Console(stderr=err)
    console.print(keep_whole(table))
    console.print(f"run directory: {path}", markup=False, highlight=False)
