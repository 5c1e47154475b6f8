"""``tiltcli gust``: gusts, turbulence, Monte Carlo campaigns and the largest survivable gust."""

from __future__ import annotations

import enum
import functools
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import typer

from tiltcli.app.campaign import (
    CampaignPublisher,
    CampaignRun,
    Partial,
    check_resumed,
    check_scheduler,
    config_text,
    gust_spec,
    read_partial,
    shipped_name,
)
from tiltcli.cli import common
from tiltcli.cli.common import (
    EstimatorChoice,
    ReportOpt,
    RerunUrlOpt,
    RunOptions,
    UsageError,
    named,
    opt,
)

Severity = common.Severity
Direction = enum.StrEnum("Direction", ["vertical", "horizontal"])


W20Opt = Annotated[
    float | None,
    opt("--w20", "M_S", "Dryden: wind speed at 20 ft [m/s] instead of a severity."),
]
AmplitudeOpt = Annotated[float, opt("--amplitude", "M_S", "1-cosine gust amplitude [m/s, TAS].")]
GradientOpt = Annotated[
    float, opt("--gradient", "M", "1-cosine gradient distance H [m] (CS-25.341: 9-107 m).")
]
OnsetOpt = Annotated[float, opt("--onset", "S", "Time the aircraft meets the gust [s].")]
DirectionOpt = Annotated[
    Direction,
    named(
        "--gust-direction",
        "vertical (up) or horizontal (head-on); a negative amplitude reverses it.",
    ),
]
DesignGustOpt = Annotated[
    bool,
    named(
        "--design-gust",
        "Use the CS-25.341(a) design gust "
        "velocity for --gradient at the scenario altitude (F_g = 1) as the amplitude.",
    ),
]
AmplitudesOpt = Annotated[
    str | None, opt("--amplitudes", "LIST", 'Grid campaign: amplitudes [m/s], e.g. "2,4,6".')
]
GradientsOpt = Annotated[
    str | None, opt("--gradients", "LIST", "Grid campaign: gradient distances [m].")
]
OnsetsOpt = Annotated[str | None, opt("--onsets", "LIST", "Grid campaign: onset times [s].")]
MaxGustOpt = Annotated[
    bool,
    named(
        "--max-gust",
        "Search (bisection) the largest 1-cosine gust "
        "the conversion survives within its limits, over onsets across the conversion.",
    ),
]
RunIndexOpt = Annotated[
    int | None,
    opt("--run-index", "K", "Fly run K of the campaign alone, with its full time series."),
]
SchedulerOpt = Annotated[
    str | None,
    opt(
        "--scheduler",
        "URL",
        "Dask scheduler address (tcp://host:8786): run the campaign on that cluster.",
    ),
]
ChunkSizeOpt = Annotated[
    int,
    opt(
        "--chunk-size",
        "N",
        "Runs per engine call / cluster task (default 100; with --estimator, twice the "
        "workers, so the progress moves per run or two). The results do not depend on it.",
    ),
]


ResumeOpt = Annotated[
    Path | None,
    typer.Option(
        "--resume",
        metavar="DIR",
        help="Finish the interrupted campaign in this run directory (summary.json says "
        '"complete": false): fly only its missing runs, from its own config.toml.',
        file_okay=False,
    ),
]
NoPlotOpt = Annotated[bool, named("--no-plot", "Campaigns: no campaign.png/.svg (faster).")]

RESUME_KEEPS = frozenset(
    [
        "workers",
        "scheduler",
        "chunk_size",
        "quiet",
        "report",
        "no_plot",
        "rerun",
        "rerun_url",
        "parquet",
        "format",
        "label",
        "resume",
    ]
)
"""Options --resume takes: the others define the campaign, which comes from the run
directory's config.toml."""


@dataclass(frozen=True)
class _Output:
    """Where and how a gust command writes and prints."""

    run: RunOptions
    quiet: bool
    report: bool
    sink: tuple[str, str | None] | None
    parquet: bool = False
    json: bool = False
    plot: bool = True


@common.run_command
@common.library_checked(
    "amplitude", "gradient", "onset", "w20", "runs", "seed", "run_index", "workers", "chunk_size"
)
def gust(
    run: RunOptions,
    scenario: common.ScenarioOpt = "transition",
    turbulence: common.TurbulenceOpt = None,
    w20: W20Opt = None,
    amplitude: AmplitudeOpt = 5.0,
    gradient: GradientOpt = 30.0,
    onset: OnsetOpt = 8.0,
    direction: DirectionOpt = Direction.vertical,
    design_gust: DesignGustOpt = False,
    runs: common.RunsOpt = 1,
    seed: common.SeedOpt = 0,
    amplitudes: AmplitudesOpt = None,
    gradients: GradientsOpt = None,
    onsets: OnsetsOpt = None,
    max_gust: MaxGustOpt = False,
    run_index: RunIndexOpt = None,
    workers: common.WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    chunk_size: ChunkSizeOpt = 100,
    estimator: common.EstimatorOpt = EstimatorChoice.none,
    estimator_backend: common.BackendOpt = common.BackendChoice.compiled,
    quiet: common.QuietOpt = False,
    report: ReportOpt = False,
    rerun: common.RerunOpt = None,
    rerun_url: RerunUrlOpt = None,
    parquet: common.ParquetOpt = False,
    format: common.TableFormatOpt = common.TableFormat.table,
    label: common.LabelOpt = None,
    resume: ResumeOpt = None,
    no_plot: NoPlotOpt = False,
) -> None:
    """Fly the conversion (or a step scenario) through a discrete 1-cosine gust
    (CS-25.341) or Dryden turbulence (MIL-F-8785C), one run or a Monte Carlo campaign
    (--runs, or a grid with --amplitudes/--gradients/--onsets): runs.csv with per-run
    metrics, summary.json with distributions, exceedance probabilities and the worst runs.
    --max-gust answers the paper's open question (7.9): the largest gust survived
    (exit 1 when even the smallest gust searched is not). The run directory's
    config.toml holds the gust settings too ([gust]): --config RUN/config.toml flies the
    run again. Ctrl-C or SIGTERM on a campaign writes the runs flown so far (summary.json
    "complete": false; exit 130 / 143); --resume DIR finishes it.

    Exit codes (the campaign's own verdict, for a single run too): 0 done and every run
    within limits (no divergence, altitude within 10 m - not judged for step scenarios,
    whose deviation is from the stepped reference - both thrust groups within their
    limits and never held there), 1 done and a run outside them, 2 bad input, 3 a single
    run (--runs 1 or --run-index) diverged."""
    o = dict(locals())  # the options by name; a config.toml's [gust] table fills some
    given = set(common.given_options())
    from tiltcli.config import load
    from tiltcli.config.loader import ConfigError
    from tiltcli.sim.requests import GustRequest, parse_numbers

    partial = None
    if resume is not None:
        partial = _resumable(resume, given)
        run = RunOptions(resume / "config.toml", [], resume, True)
        try:  # its own config, or one line: not the many of a file that is not one
            load(run.config, scenario, [])
        except ConfigError as exc:
            raise UsageError(
                f"{run.config} is not the config the campaign was flown with (edited "
                f"since?): {exc.lines[0]}{' ...' if len(exc.lines) > 1 else ''}; not resumed"
            ) from None
    common.check_out(run)
    common.check_parquet(parquet)
    run_name = common.run_label(label, run.sets)
    if parquet and max_gust:
        raise UsageError("--parquet has no effect with --max-gust (it writes no run table)")
    if report and max_gust:
        raise UsageError(
            "--report has nothing to show for --max-gust (it writes max_gust.json, no runs)"
        )
    from_table = common.command_settings(run.config, "gust", _TABLE_OPTIONS, o, given)

    def request() -> GustRequest:
        try:
            return GustRequest(
                runs=o["runs"],
                seed=o["seed"],
                amplitude_m_s=o["amplitude"],
                gradient_m=o["gradient"],
                onset_s=o["onset"],
                w20_m_s=o["w20"],
                turbulence=o["turbulence"].value if o["turbulence"] else None,
                amplitudes_m_s=parse_numbers(o["amplitudes"], "--amplitudes"),
                gradients_m=parse_numbers(o["gradients"], "--gradients"),
                onsets_s=parse_numbers(o["onsets"], "--onsets"),
                max_gust=o["max_gust"],
                estimator=None if o["estimator"] is EstimatorChoice.none else o["estimator"].value,
                rerun=rerun is not None,
                chunk_size=chunk_size,
                workers=workers,
                run_index=o["run_index"],
                given=frozenset(given | from_table),
            )
        except ValueError as exc:
            raise UsageError(str(exc)) from None

    req = common.table_checked(from_table, run.config, request)
    cfg, scn = load(run.config, o["scenario"], run.sets)
    assert scn is not None
    direction = o["direction"].value
    backend = o["estimator_backend"].value
    dist, spec = gust_spec(cfg, scn, req, direction, design_gust, backend)
    if req.estimator is not None and not req.dryden and spec.total_runs > 1:
        from tiltcli.estimation.sensors import SensorSuite

        if not SensorSuite.from_mapping(cfg.estimation.sensors).noise_std.any():
            raise UsageError(
                f"--estimator {req.estimator} with every sensor's noise_std 0 flies all "
                f"{spec.total_runs} runs alike (nothing in them is random): give the "
                "sensors noise, or --turbulence, or fly one run"
            )
    try:
        req.check_run_index(spec.total_runs, spec.is_grid)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    ident = common.run_identity("gust", cfg, scn, disturbance=spec.disturbance, seed=spec.seed)
    if run_name is not None:
        ident["label"] = run_name
    sink = (rerun.value, rerun_url) if rerun is not None else None
    as_json = format is common.TableFormat.json
    output = _Output(run, quiet or as_json, report, sink, parquet, as_json, plot=not no_plot)
    run_index = req.run_index
    if req.estimator is not None and "chunk_size" not in given:
        # a filtered run takes ~0.1-1 s: small chunks let the progress move per run or two
        chunk_size = 2 * (workers or os.cpu_count() or 1)
    if partial is not None and resume is not None:
        check_resumed(partial, ident, spec, resume)
    if scheduler and not (req.max_gust or spec.total_runs == 1 or run_index is not None):
        check_scheduler(scheduler)
    if req.max_gust:
        _max_gust(cfg, scn, dist, ident, output)
    elif spec.total_runs == 1 or run_index is not None:
        _single(spec, run_index or 0, cfg, scn, ident, output)
    else:
        _campaign(spec, cfg, scn, ident, output, partial, workers, scheduler, chunk_size)


def _single(spec: Any, index: int, cfg: Any, scn: Any, ident: dict[str, Any], o: _Output) -> None:
    """Fly run ``index`` of the campaign alone, with its full time series."""
    from tiltcli.outputs.formats import timeseries_csv
    from tiltcli.sim import campaign as C

    camp = C.prepare(spec)
    result, _, _ = C.fly_indices(camp, [index])
    extra: dict[str, Any] = {}
    if spec.estimator is not None:
        seed = C.sensor_seed(camp, index)
        result, extra = C.fly_with_estimator(camp, index, spec.estimator, sensor_seed=seed)
    table = result.table(0)
    table.update(extra.get("columns") or {})
    row = C.run_metrics(camp, result, 0, index)
    if spec.estimator is not None:
        row["sensor_seed"] = C.sensor_seed(spec, index)  # as in the campaign's row
    row.update(extra.get("metrics", {}))
    label = f"run {index}"
    at = {"run_index": index} if spec.total_runs > 1 or index else {}
    with common.open_run_dir(o.run, "gust") as rd:
        runs = [{"run": 0, "label": label}]
        meta = {**ident, "kind": scn.kind, "runs": runs, "run_index": index}
        common.write_identity(rd, meta, config_text(cfg, scn, spec, **at))
        columns = extra.get("columns") or {}
        rd.write_text("timeseries.csv", timeseries_csv([table], extra=columns))
        common.parquet_beside(o.parquet, rd, [label])
        rd.write_json("metrics.json", row)
    if o.sink is not None:
        common.stream_to_rerun([table], [label], o.sink[0], o.sink[1], rd.path / "run.rrd", cfg)
    common.finish(rd.path, o.report, o.quiet, o.json and {"metrics": row})
    if not o.quiet:
        _print_row(row, cfg.aircraft.name, rd.path)
    if row["status"] != "ok":
        typer.echo(f"diverged: {row['diverged_reason']}", err=True)
        raise typer.Exit(3)
    _verdict([row], scn.kind)


def _verdict(rows: list[dict[str, Any]], kind: str) -> None:
    """Exit with the campaign's own verdict (:func:`tiltcli.sim.claims.campaign_verdict`):
    0 every run within limits, else 1 with a line on stderr."""
    from tiltcli.sim.claims import campaign_verdict

    code, line = campaign_verdict(rows, kind)
    if code:
        typer.echo(f"verdict: {line}", err=True)
        raise typer.Exit(code)


def _print_row(row: dict[str, Any], aircraft: str, path: Path) -> None:
    from rich.console import Console

    from tiltcli.cli.tables import flat_rows, keep_whole, new_table
    from tiltcli.outputs.formats import unit_for

    title = f"{aircraft}: gust run {row['run']}"
    table = new_table(title, "metric", "unit", "value", right=("value",))
    for k, v in flat_rows(row):
        text = "-" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v))
        table.add_row(k, unit_for(k) or "-", text)
    console = Console()
    console.print(keep_whole(table))
    console.print(f"run directory: {path}")


def _campaign(
    spec: Any,
    cfg: Any,
    scn: Any,
    ident: dict[str, Any],
    o: _Output,
    partial: Partial | None,
    workers: int | None,
    scheduler: str | None,
    chunk_size: int,
) -> None:
    """Fly the campaign (or the missing runs of an interrupted one), publish, print and
    exit with its verdict; on Ctrl-C, SIGTERM or an error publish the runs flown so far
    (a partial result that ``--resume`` finishes) and say so."""
    from tiltcli.sim.campaign import CampaignError

    warn = functools.partial(typer.echo, err=True)
    publisher = CampaignPublisher(spec, cfg, scn, ident, o.run, o.parquet, o.plot, o.sink, warn)
    done = partial.rows if partial is not None else []
    campaign = CampaignRun(
        publisher, partial, lambda path: common.finish(path, o.report, o.quiet and not o.json)
    )

    def stopped(why: str) -> None:
        line, path = campaign.stopped(why)
        typer.echo(line, err=True)
        if o.quiet and path is not None:
            typer.echo(str(path))

    try:
        with (
            common.interrupts_as_keyboard(),
            common.progress(spec.total_runs, o.quiet, done=len(done)) as advance,
        ):
            rows = campaign.fly(workers, scheduler, chunk_size, advance)
    except KeyboardInterrupt as exc:
        stopped(f"interrupted ({exc.args[0] if exc.args else 'Ctrl-C'})")
        raise typer.Exit(143 if isinstance(exc, common.Terminated) else 130) from None
    except CampaignError as exc:
        stopped(f"error: {exc}")
        raise typer.Exit(1) from None
    except Exception as exc:
        stopped(f"error: {exc.__class__.__name__}: {exc}")
        raise
    path = campaign.publish(rows, chunk_size)
    if o.json:
        common.print_json({"run_directory": str(path), "summary": publisher.summary(rows)})
    elif not o.quiet:
        _print_summary(publisher.summary(rows), cfg.aircraft.name, path)
    _verdict(rows, scn.kind)


def _resumable(path: Path, given: set[str]) -> Partial:
    """The partial campaign in ``path`` (refused, exit 2, if it is not one, or if an
    option that defines the campaign is given alongside --resume)."""
    clash = sorted(given - RESUME_KEEPS)
    if clash:
        flag = common.option_flag(clash[0])
        raise UsageError(
            f"--resume takes the campaign from {path}/config.toml: drop {flag} (give only "
            "--workers, --scheduler, --chunk-size, --quiet, --report, --no-plot, --rerun)"
        )
    return read_partial(path)


_TABLE_OPTIONS: dict[str, tuple[str, Any]] = {
    "scenario": ("scenario", str),
    "severity": ("turbulence", Severity),
    "w20_m_s": ("w20", float),
    "direction": ("direction", Direction),
    "amplitude_m_s": ("amplitude", float),
    "gradient_m": ("gradient", float),
    "onset_s": ("onset", float),
    "seed": ("seed", int),
    "runs": ("runs", int),
    "amplitudes_m_s": ("amplitudes", lambda v: ",".join(repr(float(x)) for x in v)),
    "gradients_m": ("gradients", lambda v: ",".join(repr(float(x)) for x in v)),
    "onsets_s": ("onsets", lambda v: ",".join(repr(float(x)) for x in v)),
    "estimator": ("estimator", EstimatorChoice),
    "estimator_backend": ("estimator_backend", common.BackendChoice),
    "run_index": ("run_index", int),
    "max_gust": ("max_gust", bool),
}
"""``[gust]`` key of a config.toml -> (gust option, conversion)."""


#: the estimator's columns of a campaign row (issue 30), in a table of their own
_ESTIMATOR_PREFIXES = ("rmse_", "meas_rmse_", "nis_", "nees_")


def _print_summary(summary: dict[str, Any], aircraft: str, path: Path) -> None:
    from rich.console import Console

    from tiltcli.cli.tables import keep_whole, new_table
    from tiltcli.outputs.formats import unit_for

    console = Console()
    metrics = summary["metrics"]
    flight = {k: d for k, d in metrics.items() if not k.startswith(_ESTIMATOR_PREFIXES)}
    title = f"{aircraft}: {summary['runs']} runs, seed {summary['seed']}"
    for keys, stats, name in (
        (list(flight), ("mean", "std", "p05", "p50", "p95", "max"), title),
        ([k for k in metrics if k not in flight], ("mean", "p50", "p95", "max"), "estimator"),
    ):
        if not keys:
            continue
        table = new_table(name, "metric", "unit", *stats, right=stats)
        for key in keys:
            table.add_row(key, unit_for(key) or "-", *(f"{metrics[key][c]:.4g}" for c in stats))
        console.print(keep_whole(table))

    n = summary["runs"]

    def count(name: str, of: str = "") -> str:
        p, ci = summary.get(name), summary.get(name + "_ci95")
        if p is None or ci is None:
            return "-"
        return f"{round(p * n)}{of} (95 % CI {100 * ci[0]:.1f}-{100 * ci[1]:.1f} %)"

    console.print(f"failing runs: {count('p_fails', f' of {n}')}; a run may have several reasons:")
    console.print(f"  a thrust group held at a limit: {count('p_thrust_held')}")
    console.print(f"  altitude deviation over 10 m or diverged: {count('p_exceed_altitude_10m')}")
    console.print(f"  left the conversion corridor: {count('p_left_corridor')}")
    console.print(f"  diverged: {round((summary['p_diverged'] or 0) * n)}")
    console.print("worst runs (re-fly any one alone):")
    for w in summary["worst_runs"]:
        console.print(
            f"  run {w['run']}: altitude {w['max_altitude_deviation_m']:.2f} m, "
            f"pitch {w['max_pitch_deviation_deg']:.2f} deg"
        )
        console.print(f"    {w['refly']}", soft_wrap=True)
    console.print(f"run directory: {path}")


def _max_gust(cfg: Any, scn: Any, dist: Any, ident: dict[str, Any], o: _Output) -> None:
    """Bisect the largest 1-cosine gust survived over onsets across the manoeuvre."""
    import numpy as np
    import tomli_w

    from tiltcli.config import to_toml
    from tiltcli.sim import campaign as C

    if scn.kind == "transition":
        start = scn.transition_start_s
        onsets = np.linspace(start, start + 16.0, 17)
    else:
        onsets = np.linspace(scn.step_time_s, scn.step_time_s + 20.0, 11)
    onsets = onsets[onsets <= scn.duration_s]  # a run shorter than the manoeuvre: its part
    result = C.max_gust(cfg, scn, dist, onsets)
    with common.open_run_dir(o.run, "gust-max") as rd:
        table = {"scenario": shipped_name(scn), "kind": "discrete", "max_gust": True}
        table |= {"direction": dist.direction, "gradient_m": dist.gradient_m}
        text = to_toml(cfg, scn) + "\n" + tomli_w.dumps({C.SETTINGS_TABLE: table})
        common.write_identity(rd, {**ident, "kind": "gust", "runs": []}, text)
        rd.write_json("max_gust.json", result)
        rd.write_json("metrics.json", result)
    failed = result["max_amplitude_m_s"] is None
    if o.json:
        common.print_json({"run_directory": str(rd.path), "max_gust": result})
    elif o.quiet:
        typer.echo(str(rd.path))
    else:
        lim = result.get("limiting_case") or {}
        typer.echo(
            result["note"]
            if failed
            else f"largest 1-cosine {dist.direction} gust survived "
            f"(H = {dist.gradient_m:g} m, every onset "
            f"{onsets[0]:g}-{onsets[-1]:g} s, both signs): {result['max_amplitude_m_s']:.2f} m/s; "
            f"at {result['first_failing_amplitude_m_s']:.2f} m/s "
            f"the run with onset {lim['onset_s']:g} s "
            f"fails ({lim['status']}, "
            f"altitude deviation {lim['max_altitude_deviation_m']:.2f} m, peak thrust "
            f"{max(lim['peak_f1_ratio'], lim['peak_f2_ratio']):.3f})"
        )
        typer.echo(f"run directory: {rd.path}")
    if failed:
        raise typer.Exit(1)
