"""``tiltcli sweep tilt-rate``: the tilt-rate study of section 8.3."""

from __future__ import annotations

from typing import Annotated

import typer

from tiltcli.cli.common import (
    ConfigOpt,
    OutOpt,
    SetOpt,
    run_identity,
    stream_to_rerun,
    user_errors,
)

app = typer.Typer(help="Parameter studies flown as one batched engine call.", no_args_is_help=True)


@app.command("tilt-rate")
def tilt_rate(
    config: ConfigOpt = None,
    set_: SetOpt = None,
    out: OutOpt = None,
    rate_min: Annotated[
        float, typer.Option("--min", help="Smallest tilt-rate limit [deg/s].")
    ] = 2.0,
    rate_max: Annotated[
        float, typer.Option("--max", help="Largest tilt-rate limit [deg/s].")
    ] = 20.0,
    count: Annotated[
        int, typer.Option("--count", "-n", help="Number of rates, evenly spaced.")
    ] = 25,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="Print only the run directory.")
    ] = False,
    rerun: Annotated[
        str | None,
        typer.Option(
            "--rerun",
            help="Stream each rate's run to the rerun viewer as its own recording: "
            "spawn, save (rerun/rate-*.rrd), connect, serve.",
        ),
    ] = None,
    rerun_url: Annotated[
        str | None, typer.Option("--rerun-url", help="gRPC address for --rerun connect.")
    ] = None,
    report: Annotated[
        bool, typer.Option("--report", help="Also build report.html in the run directory.")
    ] = False,
) -> None:
    """Fly the conversion at COUNT tilt-rate limits between --min and --max (paper 8.3) and
    name the fastest conversion that keeps both thrust groups within their limits.
    Writes sweep.csv, sweep.json and sweep.png/.svg."""
    import numpy as np

    from tiltcli.config import config_hash, load, to_toml
    from tiltcli.outputs.sweep_plot import plot_tilt_rate_sweep
    from tiltcli.outputs.writers import RunDir, default_run_dir
    from tiltcli.sim.sweep import tilt_rate_sweep

    if rerun is not None and rerun not in ("spawn", "save", "connect", "serve"):
        typer.echo(
            f"error: --rerun must be spawn, save, connect or serve (got {rerun!r})", err=True
        )
        raise typer.Exit(2)
    if not (0 < rate_min <= rate_max) or count < 1 or count > 10000:
        typer.echo(
            f"error: need 0 < --min <= --max and 1 <= --count <= 10000 "
            f"(got --min {rate_min}, --max {rate_max}, --count {count})",
            err=True,
        )
        raise typer.Exit(2)
    with user_errors():
        cfg, scenario = load(config, "transition", set_)
    assert scenario is not None
    rates = np.linspace(rate_min, rate_max, count)
    result = tilt_rate_sweep(cfg, scenario, rates)
    cols = [
        "tilt_rate_deg_s",
        "transition_time_s",
        "peak_f1_ratio",
        "peak_f2_ratio",
        "max_altitude_deviation_m",
        "max_pitch_deviation_deg",
        "max_thrust_step_ratio",
        "within_limits",
        "status",
    ]
    lines = [",".join(cols)]
    for row in result.rows:
        lines.append(",".join("" if row[c] is None else str(row[c]) for c in cols))
    rd = RunDir(out or default_run_dir("sweep-tilt-rate"))
    try:
        rd.write_json(
            "run.json",
            {**run_identity("sweep", cfg, runs=[]), "config_hash": config_hash(cfg, scenario)},
        )
        rd.write_text("config.toml", to_toml(cfg, scenario))
        rd.write_text("sweep.csv", "\n".join(lines) + "\n")
        rd.write_json(
            "sweep.json",
            {"rows": result.rows, "fastest_within_limits": result.fastest_within_limits},
        )
        plot_tilt_rate_sweep(
            result.rows,
            f"{cfg.aircraft.name}: tilt-rate study",
            rd.tmp / "sweep.png",
            rd.tmp / "sweep.svg",
        )
    except BaseException:
        rd.abort()
        raise
    if rerun is not None and result.result is not None:
        folder = rd.tmp / "rerun"
        folder.mkdir()
        for k, rate in enumerate(result.rates_deg_s):
            label = f"tilt rate {rate:.3g} deg/s"
            target = folder / f"rate-{k:03d}.rrd"
            if not stream_to_rerun(
                [result.result.table(k)], [label], rerun, rerun_url, target, cfg.aircraft.name
            ):
                break
    path = rd.commit()
    if report:
        from tiltcli.outputs.report import build_report

        build_report([path])
    if quiet:
        typer.echo(str(path))
        return
    from rich.console import Console
    from rich.markup import escape  # "[s]" in a header is rich markup (strike)
    from rich.table import Table

    table = Table(title=f"{cfg.aircraft.name}: tilt-rate study")
    for c in (
        "tilt rate [deg/s]",
        "time [s]",
        "peak F1",
        "peak F2",
        "alt dev [m]",
        "pitch dev [deg]",
        "within",
    ):
        table.add_column(escape(c), justify="right")
    for r in result.rows:
        t = r["transition_time_s"]
        table.add_row(
            f"{r['tilt_rate_deg_s']:.2f}",
            "-" if t is None else f"{t:.2f}",
            f"{r['peak_f1_ratio']:.3f}",
            f"{r['peak_f2_ratio']:.3f}",
            f"{r['max_altitude_deviation_m']:.2f}",
            f"{r['max_pitch_deviation_deg']:.2f}",
            "yes" if r["within_limits"] else "NO",
        )
    console = Console()
    console.print(table)
    best = result.fastest_within_limits
    if best is None:
        console.print("no tilt rate kept both thrust groups within their limits")
    else:
        console.print(
            f"fastest conversion within the thrust limits: {best['tilt_rate_deg_s']:.2f} deg/s, "
            f"{best['transition_time_s']:.2f} s (peak F1 {best['peak_f1_ratio']:.3f}, "
            f"F2 {best['peak_f2_ratio']:.3f} of max)"
        )
    console.print(f"run directory: {path}")
