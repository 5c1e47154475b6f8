"""``tiltcli gust``: gusts, turbulence, Monte Carlo campaigns and the largest survivable gust."""

from __future__ import annotations

import enum
import os
import shlex
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import typer

from tiltcli.cli import common
from tiltcli.cli.common import (
    EstimatorChoice,
    ReportOpt,
    RerunMode,
    RerunUrlOpt,
    RunOptions,
    UsageError,
)
from tiltcli.cli.export import ParquetOpt, check_parquet, parquet_beside

Severity = enum.StrEnum("Severity", ["light", "moderate", "severe"])
Direction = enum.StrEnum("Direction", ["vertical", "horizontal"])


ScenarioNameOpt = Annotated[
    str,
    typer.Option(
        "--scenario",
        help="transition (default), helicopter, fixed-wing, back-transition, or a "
        "scenario TOML file.",
    ),
]
TurbulenceOpt = Annotated[
    Severity | None,
    typer.Option(
        "--turbulence",
        help="Dryden turbulence (MIL-F-8785C) of this severity instead of a discrete gust.",
    ),
]
W20Opt = Annotated[
    float | None,
    typer.Option("--w20", help="Dryden: wind speed at 20 ft [m/s] instead of a severity."),
]
AmplitudeOpt = Annotated[
    float, typer.Option("--amplitude", help="1-cosine gust amplitude [m/s, TAS].")
]
GradientOpt = Annotated[
    float,
    typer.Option("--gradient", help="1-cosine gradient distance H [m] (CS-25.341: 9-107 m)."),
]
OnsetOpt = Annotated[float, typer.Option("--onset", help="Time the aircraft meets the gust [s].")]
DirectionOpt = Annotated[
    Direction,
    typer.Option(
        "--direction",
        help="vertical (up) or horizontal (head-on); a negative amplitude reverses it.",
    ),
]
DesignGustOpt = Annotated[
    bool,
    typer.Option(
        "--design-gust",
        help="Use the CS-25.341(a) design gust "
        "velocity for --gradient at the scenario altitude (F_g = 1) as the amplitude.",
    ),
]
RunsOpt = Annotated[int, typer.Option("--runs", "-n", help="Monte Carlo runs (Dryden seeds).")]
SeedOpt = Annotated[
    int, typer.Option("--seed", help="Campaign seed; run i's seed derives from it and i.")
]
AmplitudesOpt = Annotated[
    str | None, typer.Option("--amplitudes", help='Grid campaign: amplitudes, e.g. "2,4,6".')
]
GradientsOpt = Annotated[
    str | None, typer.Option("--gradients", help="Grid campaign: gradient distances.")
]
OnsetsOpt = Annotated[str | None, typer.Option("--onsets", help="Grid campaign: onset times.")]
MaxGustOpt = Annotated[
    bool,
    typer.Option(
        "--max-gust",
        help="Search (bisection) the largest 1-cosine gust "
        "the conversion survives within its limits, over onsets across the conversion.",
    ),
]
RunIndexOpt = Annotated[
    int | None,
    typer.Option("--run-index", help="Fly run K of the campaign alone, with its full time series."),
]
WorkersOpt = Annotated[
    int | None,
    typer.Option("--workers", help="Threads for local campaigns (default: all cores)."),
]
SchedulerOpt = Annotated[
    str | None,
    typer.Option(
        "--scheduler",
        help="Dask scheduler address (tcp://host:8786): run the campaign on that cluster.",
    ),
]
ChunkSizeOpt = Annotated[
    int, typer.Option("--chunk-size", help="Runs per engine call / cluster task.")
]
EstimatorOpt = Annotated[
    EstimatorChoice,
    typer.Option(
        "--estimator",
        help="Feed the controller "
        "estimated states (EKF/UKF on noisy sensors) instead of the truth.",
    ),
]
GustQuietOpt = Annotated[
    bool, typer.Option("--quiet", "-q", help="No progress bar; print only the run directory.")
]
GustRerunOpt = Annotated[
    RerunMode | None,
    typer.Option(
        "--rerun",
        help="Stream to the rerun viewer: spawn, save (run.rrd; a campaign "
        "writes one recording per run under rerun/), connect, serve.",
    ),
]


@dataclass(frozen=True)
class _Output:
    """Where and how a gust command writes and prints."""

    run: RunOptions
    quiet: bool
    report: bool
    sink: tuple[str, str | None] | None
    parquet: bool = False
    json: bool = False


@common.run_command
@common.library_checked(
    "amplitude", "gradient", "onset", "w20", "runs", "seed", "run_index", "workers", "chunk_size"
)
def gust(
    run: RunOptions,
    scenario: ScenarioNameOpt = "transition",
    turbulence: TurbulenceOpt = None,
    w20: W20Opt = None,
    amplitude: AmplitudeOpt = 5.0,
    gradient: GradientOpt = 30.0,
    onset: OnsetOpt = 8.0,
    direction: DirectionOpt = Direction.vertical,
    design_gust: DesignGustOpt = False,
    runs: RunsOpt = 1,
    seed: SeedOpt = 0,
    amplitudes: AmplitudesOpt = None,
    gradients: GradientsOpt = None,
    onsets: OnsetsOpt = None,
    max_gust: MaxGustOpt = False,
    run_index: RunIndexOpt = None,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    chunk_size: ChunkSizeOpt = 50,
    estimator: EstimatorOpt = EstimatorChoice.none,
    estimator_backend: common.BackendOpt = common.BackendChoice.compiled,
    quiet: GustQuietOpt = False,
    report: ReportOpt = False,
    rerun: GustRerunOpt = None,
    rerun_url: RerunUrlOpt = None,
    parquet: ParquetOpt = False,
    format: common.TableFormatOpt = common.TableFormat.table,
    label: common.LabelOpt = None,
) -> None:
    """Fly the conversion (or a step scenario) through a discrete 1-cosine gust
    (CS-25.341) or Dryden turbulence (MIL-F-8785C), one run or a Monte Carlo campaign
    (--runs, or a grid with --amplitudes/--gradients/--onsets): runs.csv with per-run
    metrics, summary.json with distributions, exceedance probabilities and the worst runs.
    --max-gust answers the paper's open question (7.9): the largest gust survived
    (exit 1 when even the smallest gust searched is not).

    Exit codes (the campaign's own verdict, for a single run too): 0 done and every run
    within limits (no divergence, altitude within 10 m - not judged for step scenarios,
    whose deviation is from the stepped reference - both thrust groups within their
    limits and never held there), 1 done and a run outside them, 2 bad input, 3 a single
    run (--runs 1 or --run-index) diverged."""
    from tiltcli.config import load

    common.check_out(run)
    check_parquet(parquet)
    run_name = common.run_label(label, run.sets)
    if parquet and max_gust:
        raise UsageError("--parquet has no effect with --max-gust (it writes no run table)")
    request = _request(
        runs=runs,
        seed=seed,
        amplitude_m_s=amplitude,
        gradient_m=gradient,
        onset_s=onset,
        w20_m_s=w20,
        turbulence=turbulence.value if turbulence else None,
        amplitudes_m_s=amplitudes,
        gradients_m=gradients,
        onsets_s=onsets,
        max_gust=max_gust,
        estimator=None if estimator is EstimatorChoice.none else estimator.value,
        rerun=rerun is not None,
        chunk_size=chunk_size,
        workers=workers,
        run_index=run_index,
        given=common.given_options(),
    )
    cfg, scn = load(run.config, scenario, run.sets)
    assert scn is not None
    _checked(request.check_scenario, scn.duration_s)
    dist = _disturbance(request, direction, design_gust, scn)
    spec = _spec(request, cfg, scn, dist, estimator_backend.value)
    _checked(request.check_run_index, spec.total_runs, spec.is_grid)
    ident = common.run_identity("gust", cfg, scn, disturbance=spec.disturbance, seed=seed)
    if run_name is not None:
        ident["label"] = run_name
    sink = (rerun.value, rerun_url) if rerun is not None else None
    as_json = format is common.TableFormat.json
    output = _Output(run, quiet or as_json, report, sink, parquet, as_json)
    if max_gust:
        _max_gust(cfg, scn, dist, ident, output)
    elif spec.total_runs == 1 or run_index is not None:
        _single(spec, run_index or 0, cfg, scn, ident, output)
    else:
        _campaign(spec, cfg, scn, ident, output, workers, scheduler, chunk_size)


def _checked(check: Any, *args: Any) -> None:
    """Run a request check; its ValueError is a usage error (one line, exit 2)."""
    try:
        check(*args)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _request(**options: Any) -> Any:
    """The validated request (grid lists parsed from their comma-separated text)."""
    from tiltcli.sim.requests import GustRequest, parse_numbers

    def build() -> Any:
        for key, flag in (
            ("amplitudes_m_s", "--amplitudes"),
            ("gradients_m", "--gradients"),
            ("onsets_s", "--onsets"),
        ):
            options[key] = parse_numbers(options[key], flag)
        return GustRequest(**options)

    try:
        return build()
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _disturbance(request: Any, direction: Direction, design_gust: bool, scn: Any) -> Any:
    """The disturbance template; ``--design-gust`` takes the CS-25.341(a) amplitude."""
    from tiltcli.sim import campaign as C

    amp = request.amplitude_m_s
    if design_gust:
        from tiltcli.physics import gusts as G

        velocity = G.design_gust_velocity_m_s(request.gradient_m, scn.altitude_m, 1.0)
        amp = float(G.eas_to_tas(velocity, scn.altitude_m))
    return C.Disturbance(
        kind="dryden" if request.dryden else "discrete",
        direction="vertical" if direction is Direction.vertical else "horizontal",
        amplitude_m_s=amp,
        gradient_m=request.gradient_m,
        onset_s=request.onset_s,
        severity=request.turbulence,
        w20_m_s=request.w20_m_s,
    )


def _spec(request: Any, cfg: Any, scn: Any, dist: Any, backend: str = "compiled") -> Any:
    from tiltcli.sim import campaign as C

    return C.make_spec(
        cfg,
        scn,
        dist,
        seed=request.seed,
        n_runs=request.runs,
        amplitudes_m_s=request.amplitudes_m_s,
        gradients_m=request.gradients_m,
        onsets_s=request.onsets_s,
        estimator=request.estimator,
        estimator_backend=backend,
    )


def _single(spec: Any, index: int, cfg: Any, scn: Any, ident: dict[str, Any], o: _Output) -> None:
    """Fly run ``index`` of the campaign alone, with its full time series."""
    from tiltcli.config import to_toml
    from tiltcli.outputs.formats import timeseries_csv
    from tiltcli.sim import campaign as C

    camp = C.prepare(spec)
    result, _, _ = C.fly_indices(camp, [index])
    extra: dict[str, Any] = {}
    if spec.estimator is not None:
        result, extra = _with_estimator(camp, index, cfg, spec.estimator)
    table = result.table(0)
    table.update(extra.get("columns") or {})
    row = C.run_metrics(camp, result, 0, index)
    if spec.estimator is not None:
        row["sensor_seed"] = C.sensor_seed(spec, index)  # as in the campaign's row
    row.update(extra.get("metrics", {}))
    label = f"run {index}"
    with common.open_run_dir(o.run, "gust") as rd:
        runs = [{"run": 0, "label": label}]
        meta = {**ident, "kind": scn.kind, "runs": runs, "run_index": index}
        common.write_identity(rd, meta, to_toml(cfg, scn))
        columns = extra.get("columns") or {}
        rd.write_text("timeseries.csv", timeseries_csv([table], extra=columns))
        parquet_beside(o.parquet, rd, [label])
        rd.write_json("metrics.json", row)
    if o.sink is not None:
        common.stream_to_rerun([table], [label], o.sink[0], o.sink[1], rd.path / "run.rrd", cfg)
    common.finish(rd.path, o.report, o.quiet and not o.json)
    if o.json:
        common.print_json({"run_directory": str(rd.path), "metrics": row})
    elif not o.quiet:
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


def _with_estimator(spec: Any, index: int, cfg: Any, kind: str) -> tuple[Any, dict[str, Any]]:
    from tiltcli.sim import campaign as C

    return C.fly_with_estimator(spec, index, kind, sensor_seed=C.sensor_seed(spec, index))


def _print_row(row: dict[str, Any], aircraft: str, path: Path) -> None:
    from rich.console import Console
    from rich.table import Table

    from tiltcli.outputs.formats import unit_for

    table = Table(title=f"{aircraft}: gust run {row['run']}")
    table.add_column("metric")
    table.add_column("unit")
    table.add_column("value", justify="right")
    for k, v in row.items():
        text = "-" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v))
        table.add_row(k, unit_for(k), text)
    console = Console()
    console.print(table)
    console.print(f"run directory: {path}")


def _campaign(
    spec: Any,
    cfg: Any,
    scn: Any,
    ident: dict[str, Any],
    o: _Output,
    workers: int | None,
    scheduler: str | None,
    chunk_size: int,
) -> None:
    """Fly every run (locally or on a dask cluster) and write the per-run rows and summary."""
    from tiltcli.config import to_toml
    from tiltcli.outputs.campaign_plot import plot_campaign
    from tiltcli.outputs.formats import rows_csv
    from tiltcli.sim import campaign as C

    total = spec.total_runs
    rows = _fly_campaign(spec, o.quiet, workers, scheduler, chunk_size)
    summary = C.summarise(rows, spec, command_prefix=_refly_prefix(ident["command"]))
    cols = sorted({k for r in rows for k in r}, key=lambda k: (k != "run", k != "seed", k))
    with common.open_run_dir(o.run, "gust-campaign") as rd:
        meta = {**ident, "kind": "gust", "runs": [], "campaign_runs": total}
        common.write_identity(rd, meta, to_toml(cfg, scn))
        rd.write_text("runs.csv", rows_csv(rows, cols))
        parquet_beside(o.parquet, rd)
        rd.write_json("summary.json", summary)
        rd.write_json("metrics.json", {k: v for k, v in summary.items() if k != "worst_runs"})
        title = f"{cfg.aircraft.name}: {total} runs, {_describe(spec)}"
        plot_campaign(rows, summary, title, rd.file("campaign.png"), rd.file("campaign.svg"))
        if o.sink is not None:
            _campaign_to_rerun(spec, o.sink, rd.file("rerun"), chunk_size, cfg, o.quiet)
    common.finish(rd.path, o.report, o.quiet and not o.json)
    if o.json:
        common.print_json({"run_directory": str(rd.path), "summary": summary})
    elif not o.quiet:
        _print_summary(summary, cfg.aircraft.name, rd.path)
    _verdict(rows, scn.kind)


def _fly_campaign(
    spec: Any, quiet: bool, workers: int | None, scheduler: str | None, chunk_size: int
) -> list[dict[str, Any]]:
    from tiltcli.sim import campaign as C

    with _Progress(spec.total_runs, quiet) as advance:
        try:
            if scheduler:
                return C.run_dask(spec, chunk_size, scheduler, progress=advance)
            threads = workers or (os.cpu_count() or 1)
            return C.run_local(spec, chunk_size, threads, progress=advance)
        except C.CampaignError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(1) from None


def _describe(spec: Any) -> str:
    """What a campaign flew through, for titles."""
    d = spec.disturbance
    if d["kind"] == "dryden":
        what = (
            f"{d['severity']} Dryden turbulence"
            if d.get("severity")
            else f"Dryden turbulence, W20 = {d['w20_m_s']:g} m/s"
        )
    elif spec.is_grid:
        what = f"1-cosine {d['direction']} gust grid"
    else:
        what = (
            f"1-cosine {d['direction']} gust {d['amplitude_m_s']:g} m/s, H = {d['gradient_m']:g} m"
        )
    estimator = spec.estimator.upper() + " in the loop" if spec.estimator else "true state fed back"
    return f"{what}, {estimator}"


def _refly_prefix(command: str) -> str:
    """The campaign's own command line without the campaign-only options (shell-quoted,
    so it can be pasted back)."""
    toks = shlex.split(command)
    out: list[str] = []
    skip = {"--runs", "-n", "--workers", "--scheduler", "--chunk-size", "--out", "-o"}
    i = 0
    while i < len(toks):
        name = toks[i].split("=", 1)[0]
        if name in skip:
            i += 1 if "=" in toks[i] else 2
            continue
        if toks[i] in ("--quiet", "-q", "--overwrite"):
            i += 1
            continue
        out.append(toks[i])
        i += 1
    return shlex.join(out) if out and out[0] == "tiltcli" else "tiltcli gust"


class _Progress:
    def __init__(self, total: int, quiet: bool):
        self.total, self.quiet = total, quiet

    def __enter__(self) -> Any:
        if self.quiet:
            return lambda n: None
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.bar = Progress(
            "runs",
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            transient=True,
        )
        self.bar.start()
        task = self.bar.add_task("runs", total=self.total)
        return lambda n: self.bar.advance(task, n)

    def __exit__(self, *exc: object) -> None:
        if not self.quiet:
            self.bar.stop()


def _print_summary(summary: dict[str, Any], aircraft: str, path: Path) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    table = Table(title=f"{aircraft}: {summary['runs']} runs, seed {summary['seed']}")
    from tiltcli.outputs.formats import unit_for

    for col in ("metric", "unit", "mean", "std", "p05", "p50", "p95", "max"):
        table.add_column(col, justify="right" if col not in ("metric", "unit") else "left")
    for key, d in summary["metrics"].items():
        cells = (f"{d[c]:.4g}" for c in ("mean", "std", "p05", "p50", "p95", "max"))
        table.add_row(key, unit_for(key) or "-", *cells)
    console.print(table)

    def pct(name: str) -> str:
        p, ci = summary.get(name), summary.get(name + "_ci95")
        if p is None or ci is None:
            return "-"
        return f"{100 * p:.1f} % (95 % CI {100 * ci[0]:.1f}-{100 * ci[1]:.1f} %)"

    console.print(f"P(altitude deviation > 10 m or divergence): {pct('p_exceed_altitude_10m')}")
    console.print(f"P(leaving the conversion corridor): {pct('p_left_corridor')}")
    console.print(f"P(divergence): {100 * (summary['p_diverged'] or 0):.1f} %")
    console.print("worst runs (re-fly any one alone):")
    for w in summary["worst_runs"]:
        console.print(
            f"  run {w['run']}: altitude {w['max_altitude_deviation_m']:.2f} m, "
            f"pitch {w['max_pitch_deviation_deg']:.2f} deg  ->  {w['refly']}"
        )
    console.print(f"run directory: {path}")


def _max_gust(cfg: Any, scn: Any, dist: Any, ident: dict[str, Any], o: _Output) -> None:
    """Bisect the largest 1-cosine gust survived over onsets across the manoeuvre."""
    import numpy as np

    from tiltcli.config import to_toml
    from tiltcli.sim import campaign as C

    if scn.kind == "transition":
        start = scn.transition_start_s
        onsets = np.linspace(start, start + 16.0, 17)
    else:
        onsets = np.linspace(scn.step_time_s, scn.step_time_s + 20.0, 11)
    result = C.max_gust(cfg, scn, dist, onsets)
    with common.open_run_dir(o.run, "gust-max") as rd:
        common.write_identity(rd, {**ident, "kind": "gust", "runs": []}, to_toml(cfg, scn))
        rd.write_json("max_gust.json", result)
        rd.write_json("metrics.json", result)
    failed = result["max_amplitude_m_s"] is None
    if o.json:
        common.print_json({"run_directory": str(rd.path), "max_gust": result})
        if failed:
            raise typer.Exit(1)
        return
    if o.quiet:
        typer.echo(str(rd.path))
        if failed:
            raise typer.Exit(1)
        return
    if failed:
        typer.echo(result["note"])
    else:
        lim = result["limiting_case"]
        typer.echo(
            f"largest 1-cosine {dist.direction} gust survived "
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


def _campaign_to_rerun(
    spec: Any, sink: tuple[str, str | None], folder: Path, chunk_size: int, cfg: Any, quiet: bool
) -> None:
    """Every run of the campaign as its own recording (re-flown chunk by chunk, the same
    runs: they are deterministic), so a user can scrub through them in the viewer."""
    from tiltcli.sim import campaign as C

    folder.mkdir(parents=True, exist_ok=True)
    with _Progress(spec.total_runs, quiet) as advance:
        for chunk in C.chunks(spec.total_runs, chunk_size):
            result, _, _ = C.fly_indices(spec, chunk)
            for k, i in enumerate(chunk):
                ok = common.stream_to_rerun(
                    [result.table(k)],
                    [f"run {i}"],
                    sink[0],
                    sink[1],
                    folder / f"run-{i:05d}.rrd",
                    cfg,
                )
                if not ok:
                    return
            advance(len(chunk))
