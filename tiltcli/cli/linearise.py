"""``tiltcli linearise``: the linear model at a flight condition and the loop margins."""

from __future__ import annotations

from typing import Annotated, Any

import typer

from tiltcli.cli import common
from tiltcli.cli.common import (
    RunOptions,
    TableFormat,
    UsageError,
    opt,
    print_json,
    run_identity,
    user_errors,
    write_identity,
)
from tiltcli.cli.common import fmt as _fmt


def linearise(
    speed_m_s: Annotated[
        float,
        opt("--speed-m-s", "M_S", "Forward speed of the trim [m/s] (0: hover)."),
    ],
    tilt_deg: Annotated[
        float,
        opt("--tilt-deg", "DEG", "Nacelle tilt of the trim [deg], 0 to aircraft.tilt.max_deg."),
    ],
    altitude_m: common.AltitudeOpt = common.ALTITUDE_M,
    config: common.ConfigOpt = None,
    set_: common.SetOpt = None,
    out: common.OutOpt = None,
    overwrite: common.OverwriteOpt = False,
    format_: common.TableFormatOpt = TableFormat.table,
    quiet: common.QuietOpt = False,
) -> None:
    """Trim at (speed, tilt, altitude), linearise the plant (states z, u, w, theta, q,
    tau, tau_dot; inputs F1, F2, tilt command) and each loop (altitude, speed, pitch,
    tilt) broken at its controller output, and report the matrices, the open-loop poles
    and the gain, phase and delay margins of each loop (-q: the exit code
    alone, and the run directory with --out). --out writes
    linear-model.json and linear-model.mat (scipy.io.savemat) to a run directory.

    Exit codes: 0 every flown loop is stable, 1 one is not, 2 bad input or no trim."""
    from tiltcli.app.linearise import linearise as linearised
    from tiltcli.config import load, to_toml
    from tiltcli.physics.trim import TrimError

    with user_errors():
        cfg, _ = load(config, None, list(set_ or []))
        try:
            lm = linearised(cfg, speed_m_s=speed_m_s, tilt_deg=tilt_deg, altitude_m=altitude_m)
        except (ValueError, TrimError) as exc:
            raise UsageError(str(exc)) from None
        ok = all(m.closed_loop_stable for m in lm.margins().values() if m.active)
        path = None
        if out is not None:
            with common.open_run_dir(RunOptions(None, [], out, overwrite), "linearise") as rd:
                write_identity(rd, run_identity("linearise", cfg, runs=[]), to_toml(cfg, None))
                lm.save_json(rd.file("linear-model.json"))
                lm.save_mat(rd.file("linear-model.mat"))
                rd.write_json("metrics.json", {k: m.to_dict() for k, m in lm.margins().items()})
            path = rd.path
    if format_ is TableFormat.json:
        where = {} if path is None else {"run_directory": str(path)}
        print_json({**where, **lm.to_dict()})
    elif quiet:
        if path is not None:
            typer.echo(str(path))
    else:
        _print(lm, cfg.aircraft.name)
        if path is not None:
            typer.echo(f"run directory: {path}")
    raise typer.Exit(0 if ok else 1)


def _print(lm: Any, aircraft: str) -> None:
    from rich.console import Console
    from rich.markup import escape

    from tiltcli.cli.tables import keep_whole, new_table

    console = Console()
    tr = lm.trim
    console.print(
        f"{aircraft}: trim at {lm.speed_m_s:g} m/s, tilt {lm.tilt_deg:g} deg, "
        f"{lm.altitude_m:g} m: pitch {tr.theta_deg:.4g} deg, F1 {tr.f1_n:.6g} N, "
        f"F2 {tr.f2_n:.6g} N"
    )
    poles = ", ".join(
        f"{p.real:.4g}" + (f"{p.imag:+.4g}j" if abs(p.imag) > 1e-12 else "") for p in lm.poles
    )
    console.print(f"open-loop poles [1/s]: {escape(poles)}")
    numbers = ("GM [dB]", "GM down", "PM [deg]", "delay [s]", "w_gc [rad/s]")
    table = new_table(
        "loops broken at the controller output (sampled)",
        *("loop", *numbers, "closed loop"),
        right=numbers,
    )
    for name, m in lm.margins().items():
        if not m.active:
            table.add_row(name, *["-"] * 5, "[dim]not flown[/dim]")
            continue
        table.add_row(
            name,
            _fmt(m.gain_margin_db, 3),
            _fmt(m.gain_reduction_margin, 3),
            _fmt(m.phase_margin_deg, 3),
            _fmt(m.delay_margin_s, 3),
            _fmt(m.gain_crossover_rad_s, 3),
            "[green]stable[/green]" if m.closed_loop_stable else "[red]UNSTABLE[/red]",
        )
    console.print(keep_whole(table))
    console.print(
        "  GM: gain increase margin (inf: none); GM down: the factor a conditionally stable "
        "loop may lose; PM at the gain crossover w_gc; delay: the pure delay it tolerates"
    )
    for note in lm.notes:
        console.print(f"note: {escape(note)}")
