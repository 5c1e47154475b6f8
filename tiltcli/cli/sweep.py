"""``tiltcli sweep tilt-rate``: the tilt-rate study of section 8.3."""

from __future__ import annotations

import enum
from pathlib import Path
from typing import Annotated, Any

import typer

from tiltcli.cli import common
from tiltcli.cli.common import QuietOpt, ReportOpt, RerunUrlOpt, RunOptions, UsageError, named, opt

app = typer.Typer(help="Parameter studies flown as one batched engine call.", no_args_is_help=True)


RateMinOpt = Annotated[float, opt("--min", "DEG_S", "Smallest tilt-rate limit [deg/s].")]
RateMaxOpt = Annotated[float, opt("--max", "DEG_S", "Largest tilt-rate limit [deg/s].")]
TABLE = "sweep"
"""config.toml table of a sweep's own settings (so --config RUN/config.toml flies it again)."""
_TABLE_OPTIONS: dict[str, tuple[str, Any]] = {
    "rate_min_deg_s": ("rate_min", float),
    "rate_max_deg_s": ("rate_max", float),
    "runs": ("runs", int),
}
"""``[sweep]`` key of a config.toml -> (sweep option, conversion)."""


@app.command("tilt-rate")
@common.run_command
@common.library_checked("rate_min", "rate_max", "runs")
def tilt_rate(
    run: RunOptions,
    rate_min: RateMinOpt = 2.0,
    rate_max: RateMaxOpt = 20.0,
    runs: common.RunsOpt = 25,
    quiet: QuietOpt = False,
    rerun: common.RerunOpt = None,
    rerun_url: RerunUrlOpt = None,
    report: ReportOpt = False,
    format: common.TableFormatOpt = common.TableFormat.table,
    parquet: common.ParquetOpt = False,
) -> None:
    """Fly the conversion at --runs tilt-rate limits evenly spaced between --min and --max
    (paper 8.3) and name the fastest conversion that keeps both thrust groups within their
    limits. Writes sweep.csv, sweep.json and sweep.png/.svg; config.toml holds the sweep
    too ([sweep]): --config RUN/config.toml flies it again.

    Exit codes (the sweep's own verdict): 0 done and some rate converts within the
    limits (no divergence, altitude within 10 m, both thrust groups within their
    limits), 1 done and no rate does, 2 bad input."""
    import numpy as np

    from tiltcli.app.sweep import fly_sweep
    from tiltcli.config import config_hash, load, to_toml
    from tiltcli.config.loader import check_recorded
    from tiltcli.outputs.formats import rows_csv
    from tiltcli.outputs.sweep_plot import plot_tilt_rate_sweep
    from tiltcli.sim.columns import SWEEP_COLUMNS

    rerun = getattr(rerun, "value", rerun)
    common.check_out(run)
    common.check_parquet(parquet)
    values: dict[str, Any] = {"rate_min": rate_min, "rate_max": rate_max, "runs": runs}
    given = set(common.given_options())
    from_table = common.command_settings(run.config, TABLE, _TABLE_OPTIONS, values, given)
    rate_min, rate_max, runs = values["rate_min"], values["rate_max"], values["runs"]
    common.table_checked(from_table, run.config, _validated, lo=rate_min, hi=rate_max, n=runs)
    cfg, scenario = load(run.config, "transition", run.sets)
    assert scenario is not None
    check_recorded(cfg, scenario, runs, "--runs")
    rates = np.linspace(rate_min, rate_max, runs)
    with common.progress(runs, quiet) as advance:  # Ctrl-C / SIGTERM between two parts
        result = fly_sweep(cfg, scenario, rates, advance, keep_result=rerun is not None)
    data = {"rows": result.rows, "fastest_within_limits": result.fastest_within_limits}
    settings = {"rate_min_deg_s": rate_min, "rate_max_deg_s": rate_max, "runs": runs}
    with common.open_run_dir(run, "sweep-tilt-rate") as rd:
        ident = {
            **common.run_identity("sweep", cfg, runs=[]),
            "config_hash": config_hash(cfg, scenario),
        }
        text = to_toml(cfg, scenario) + "\n" + common.settings_toml(TABLE, settings)
        common.write_identity(rd, ident, text)
        rd.write_text("sweep.csv", rows_csv(result.rows, SWEEP_COLUMNS))
        common.parquet_beside(parquet, rd)
        rd.write_json("sweep.json", data)
        title = f"{cfg.aircraft.name}: tilt-rate study"
        plot_tilt_rate_sweep(result.rows, title, rd.file("sweep.png"), rd.file("sweep.svg"))
        if rerun == "save" and result.result is not None:
            _rates_to_rerun(result, rerun, rerun_url, rd.file("run.rrd"), cfg)
    if rerun not in (None, "save") and result.result is not None:  # after publishing
        _rates_to_rerun(result, rerun, rerun_url, None, cfg)
    as_json = format is common.TableFormat.json
    common.finish(rd.path, report, quiet, as_json and data)
    if not (quiet or as_json):
        _print_table(result, cfg.aircraft.name, rd.path)
    if result.fastest_within_limits is None:
        typer.echo("verdict: no tilt rate converts within the limits", err=True)
        raise typer.Exit(1)


def _validated(lo: float, hi: float, n: int) -> None:
    from tiltcli.sim.requests import validate_sweep

    try:
        validate_sweep(lo, hi, n)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _rates_to_rerun(result: Any, mode: str, url: str | None, path: Path | None, cfg: Any) -> None:
    """The rates' runs in one recording, saved as ``path`` (``save``) or streamed; a viewer
    that is not there is one warning line."""
    from tiltcli.outputs import rerun_runs, rerun_sink

    try:
        rerun_runs.log_sweep(result, cfg, mode=mode, url=url, save_path=path)
    except rerun_sink.RerunUnavailable as exc:
        typer.echo(f"warning: {exc}; the run directory is complete without it", err=True)


def _print_table(result: Any, aircraft: str, path: Path) -> None:
    from rich.console import Console

    from tiltcli.cli.tables import keep_whole, new_table

    columns = (
        "tilt rate [deg/s]",
        "time [s]",
        "peak F1 [-]",
        "peak F2 [-]",
        "alt dev [m]",
        "pitch dev [deg]",
        "within",
    )
    table = new_table(f"{aircraft}: tilt-rate study", *columns, right=columns)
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
    console.print(keep_whole(table))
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


ClaimsChoice = enum.StrEnum("ClaimsChoice", ["all", "paper"])


@app.command("altitude")
def altitude(
    config: common.ConfigOpt = None,
    set_: common.SetOpt = None,
    claims: Annotated[
        ClaimsChoice,
        named("--claims", "all: every conversion claim; paper: the paper's only."),
    ] = ClaimsChoice.all,
    step_m: Annotated[
        float,
        opt("--step", "M", "Altitude grid step [m].", min=10.0, max=20000.0),
    ] = 500.0,
    top_m: Annotated[float, opt("--top", "M", "Highest altitude flown [m] (ISA).")] = 12000.0,
    tolerance_m: Annotated[
        float,
        typer.Option(
            "--tolerance",
            metavar="M",
            help="The ceiling is bisected to within this.",
            min=0.1,
            max=1000.0,
        ),
    ] = 10.0,
    format_: common.TableFormatOpt = common.TableFormat.table,
    quiet: QuietOpt = False,
) -> None:
    """The conversion ceiling (issue 27): the highest ISA altitude at which the forward
    conversion still meets every claim, flown from the scenario's altitude up the grid and
    bisected, with the limit that binds just above it (power, thrust, stall, or another
    claim). Exit codes: 0 a ceiling found, 1 the conversion fails already at the lowest
    altitude, 2 bad input."""
    import numpy as np

    from tiltcli.config import load
    from tiltcli.sim.ceiling import conversion_ceiling

    with common.user_errors():
        cfg, scn = load(config, "transition", list(set_ or []))
        assert scn is not None
        if not (np.isfinite(top_m) and scn.altitude_m < top_m <= 20000.0):
            raise UsageError(
                f"--top must be above the scenario's {scn.altitude_m:g} m and at most 20000 m "
                f"(got {top_m:g})"
            )
        start = float(scn.altitude_m)
        grid = [start, *np.arange(step_m * (np.floor(start / step_m) + 1), top_m + 1.0, step_m)]
        try:
            res = conversion_ceiling(cfg, scn, [float(h) for h in grid], tolerance_m, claims.value)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    data = res.as_dict()
    if format_ is common.TableFormat.json:
        common.print_json(data)
    elif not quiet:
        for p in data["points"]:
            verdict = "holds" if p["holds"] else f"fails ({p['binding']}: {', '.join(p['failed'])})"
            typer.echo(f"{p['altitude_m']:8.0f} m  {verdict}")
    if res.ceiling_m is None:
        typer.echo(
            "verdict: the conversion fails its claims at the lowest altitude flown", err=True
        )
        raise typer.Exit(1)
    if format_ is not common.TableFormat.json:
        above = (
            f"; above it ({res.next_failure_m:.0f} m) {res.binding} binds"
            if res.next_failure_m is not None
            else f"; it holds up to the top of the scan ({top_m:g} m)"
        )
        typer.echo(f"conversion ceiling: {res.ceiling_m:.0f} m ({claims.value} claims){above}")
