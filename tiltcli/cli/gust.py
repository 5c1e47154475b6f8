"""``tiltcli gust``: gusts, turbulence, Monte Carlo campaigns and the largest survivable gust."""

from __future__ import annotations

import enum
import math
import os
import shlex
from pathlib import Path
from typing import Annotated, Any

import typer

from tiltcli.cli.common import (
    ConfigOpt,
    EstimatorChoice,
    OutOpt,
    RerunMode,
    SetOpt,
    run_identity,
    stream_to_rerun,
    user_errors,
)


class Severity(str, enum.Enum):
    light = "light"
    moderate = "moderate"
    severe = "severe"


class Direction(str, enum.Enum):
    vertical = "vertical"
    horizontal = "horizontal"


def _floats(text: str | None, name: str) -> tuple[float, ...]:
    if text is None:
        return ()
    try:
        vals = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        _bad(f"{name}: expected comma-separated numbers (got {text!r})")
    if not vals or any(not math.isfinite(v) for v in vals):
        _bad(f"{name}: expected finite comma-separated numbers (got {text!r})")
    return vals


def _bad(message: str) -> None:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(2)


def gust(
    config: ConfigOpt = None,
    scenario: Annotated[
        str,
        typer.Option(
            "--scenario",
            help="transition (default), helicopter, fixed-wing, back-transition, or a "
            "scenario TOML file.",
        ),
    ] = "transition",
    set_: SetOpt = None,
    out: OutOpt = None,
    turbulence: Annotated[
        Severity | None,
        typer.Option(
            "--turbulence",
            help="Dryden turbulence (MIL-F-8785C) of this severity instead of a discrete gust.",
        ),
    ] = None,
    w20: Annotated[
        float | None,
        typer.Option("--w20", help="Dryden: wind speed at 20 ft [m/s] instead of a severity."),
    ] = None,
    amplitude: Annotated[
        float, typer.Option("--amplitude", help="1-cosine gust amplitude [m/s, TAS].")
    ] = 5.0,
    gradient: Annotated[
        float,
        typer.Option("--gradient", help="1-cosine gradient distance H [m] (CS-25.341: 9-107 m)."),
    ] = 30.0,
    onset: Annotated[
        float, typer.Option("--onset", help="Time the aircraft meets the gust [s].")
    ] = 8.0,
    direction: Annotated[
        Direction,
        typer.Option(
            "--direction",
            help="vertical (up) or horizontal (head-on); a negative amplitude reverses it.",
        ),
    ] = Direction.vertical,
    design_gust: Annotated[
        bool,
        typer.Option(
            "--design-gust",
            help="Use the CS-25.341(a) design gust "
            "velocity for --gradient at the scenario altitude (F_g = 1) as the amplitude.",
        ),
    ] = False,
    runs: Annotated[int, typer.Option("--runs", "-n", help="Monte Carlo runs (Dryden seeds).")] = 1,
    seed: Annotated[
        int, typer.Option("--seed", help="Campaign seed; run i's seed derives from it and i.")
    ] = 0,
    amplitudes: Annotated[
        str | None, typer.Option("--amplitudes", help='Grid campaign: amplitudes, e.g. "2,4,6".')
    ] = None,
    gradients: Annotated[
        str | None, typer.Option("--gradients", help="Grid campaign: gradient distances.")
    ] = None,
    onsets: Annotated[
        str | None, typer.Option("--onsets", help="Grid campaign: onset times.")
    ] = None,
    max_gust: Annotated[
        bool,
        typer.Option(
            "--max-gust",
            help="Search (bisection) the largest 1-cosine gust "
            "the conversion survives within its limits, over onsets across the conversion.",
        ),
    ] = False,
    run_index: Annotated[
        int | None,
        typer.Option(
            "--run-index", help="Fly run K of the campaign alone, with its full time series."
        ),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option("--workers", help="Threads for local campaigns (default: all cores)."),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler",
            help="Dask scheduler address (tcp://host:8786): run the campaign on that cluster.",
        ),
    ] = None,
    chunk_size: Annotated[
        int, typer.Option("--chunk-size", help="Runs per engine call / cluster task.")
    ] = 50,
    estimator: Annotated[
        EstimatorChoice,
        typer.Option(
            "--estimator",
            help="Feed the controller "
            "estimated states (filterpy EKF/UKF on noisy sensors) instead of the truth.",
        ),
    ] = EstimatorChoice.none,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="No progress bar; print only the run directory.")
    ] = False,
    report: Annotated[
        bool, typer.Option("--report", help="Also build report.html in the run directory.")
    ] = False,
    rerun: Annotated[
        RerunMode | None,
        typer.Option(
            "--rerun",
            help="Stream to the rerun viewer: spawn, save (run.rrd; a campaign "
            "writes one recording per run under rerun/), connect, serve.",
        ),
    ] = None,
    rerun_url: Annotated[
        str | None, typer.Option("--rerun-url", help="gRPC address for --rerun connect.")
    ] = None,
) -> None:
    """Fly the conversion (or a step scenario) through a discrete 1-cosine gust
    (CS-25.341) or Dryden turbulence (MIL-F-8785C), one run or a Monte Carlo campaign
    (--runs, or a grid with --amplitudes/--gradients/--onsets): runs.csv with per-run
    metrics, summary.json with distributions, exceedance probabilities and the worst runs.
    --max-gust answers the paper's open question (7.9): the largest gust survived."""
    from tiltcli.sim import campaign as C

    if runs < 1 or runs > 1_000_000:
        _bad(f"--runs must be between 1 and 1000000 (got {runs})")
    if chunk_size < 1:
        _bad(f"--chunk-size must be positive (got {chunk_size})")
    if workers is not None and workers < 1:
        _bad(f"--workers must be positive (got {workers})")
    if not 9.0 <= gradient <= 107.0:
        _bad(f"--gradient must be within 9-107 m (CS-25.341) (got {gradient})")
    if not math.isfinite(amplitude) or abs(amplitude) > 100.0:
        _bad(f"--amplitude must be finite and within +-100 m/s (got {amplitude})")
    if w20 is not None and not (0.0 < w20 <= 60.0):
        _bad(f"--w20 must be within 0-60 m/s (got {w20})")
    if seed < 0:
        _bad(f"--seed must be non-negative (got {seed})")
    grid = (
        _floats(amplitudes, "--amplitudes"),
        _floats(gradients, "--gradients"),
        _floats(onsets, "--onsets"),
    )
    if any(not 9.0 <= h <= 107.0 for h in grid[1]):
        _bad("--gradients must all be within 9-107 m (CS-25.341)")
    dryden = turbulence is not None or w20 is not None
    if dryden and any(grid):
        _bad(
            "--amplitudes/--gradients/--onsets make a discrete-gust grid; "
            "they do not combine with --turbulence"
        )
    if max_gust and (dryden or runs > 1 or any(grid)):
        _bad(
            "--max-gust searches a discrete gust alone: "
            "drop --turbulence, --runs and the grid options"
        )
    if estimator is not EstimatorChoice.none and max_gust:
        _bad("--max-gust searches with the true state: drop --estimator")
    if estimator is not EstimatorChoice.none and rerun is not None and (runs > 1 or any(grid)):
        _bad("--rerun with --estimator streams single runs: add --run-index K")

    from tiltcli.config import load, to_toml

    with user_errors():
        cfg, scn = load(config, scenario, set_)
    assert scn is not None
    if onset < 0 or onset > scn.duration_s:
        _bad(f"--onset must be within the run, 0-{scn.duration_s:g} s (got {onset})")
    amp = amplitude
    if design_gust:
        from tiltcli.physics import gusts as G

        amp = float(
            G.eas_to_tas(G.design_gust_velocity_m_s(gradient, scn.altitude_m, 1.0), scn.altitude_m)
        )
    dist = C.Disturbance(
        kind="dryden" if dryden else "discrete",
        direction=direction.value,
        amplitude_m_s=amp,
        gradient_m=gradient,
        onset_s=onset,
        severity=turbulence.value if turbulence else None,
        w20_m_s=w20,
    )
    spec = C.make_spec(
        cfg,
        scn,
        dist,
        seed=seed,
        n_runs=runs,
        amplitudes_m_s=grid[0],
        gradients_m=grid[1],
        onsets_s=grid[2],
        estimator=None if estimator is EstimatorChoice.none else estimator.value,
    )
    # a grid has its runs; Dryden run K exists for any K (its seed derives from the
    # campaign seed and K), so the re-fly commands need no --runs
    if run_index is not None and run_index < 0:
        _bad(f"--run-index must be >= 0 (got {run_index})")
    if run_index is not None and spec.is_grid and run_index >= spec.total_runs:
        _bad(f"--run-index must be within 0-{spec.total_runs - 1} for this grid (got {run_index})")
    ident = run_identity("gust", cfg, scn, disturbance=spec.disturbance, seed=seed)

    sink = (rerun.value, rerun_url) if rerun is not None else None
    if max_gust:
        _max_gust(cfg, scn, dist, ident, out, quiet, to_toml(cfg, scn))
        return
    if spec.total_runs == 1 or run_index is not None:
        text = to_toml(cfg, scn)
        _single(spec, run_index or 0, cfg, scn, ident, out, quiet, report, estimator, text, sink)
        return
    _campaign(
        spec,
        cfg,
        ident,
        out,
        quiet,
        workers,
        scheduler,
        chunk_size,
        to_toml(cfg, scn),
        sink,
        report,
    )


def _single(
    spec: Any,
    index: int,
    cfg: Any,
    scn: Any,
    ident: dict[str, Any],
    out: Path | None,
    quiet: bool,
    report: bool,
    estimator: EstimatorChoice,
    config_text: str,
    sink: tuple[str, str | None] | None = None,
) -> None:
    from tiltcli.outputs.writers import RunDir, default_run_dir, timeseries_csv
    from tiltcli.sim import campaign as C

    result, _, _ = C.fly_indices(spec, [index])
    extra: dict[str, Any] = {}
    if estimator is not EstimatorChoice.none:
        result, extra = _with_estimator(spec, index, cfg, estimator.value)
    table = result.table(0)
    if extra.get("columns"):
        table.update(extra["columns"])
    limits = C.corridor_limits(cfg, scn.altitude_m) if scn.kind == "transition" else None
    row = C.run_metrics(spec, result, 0, index, limits)
    if estimator is not EstimatorChoice.none:
        row["sensor_seed"] = C.sensor_seed(spec, index)  # as in the campaign's row
    row.update(extra.get("metrics", {}))
    path = out or default_run_dir("gust")
    rd = RunDir(path)
    try:
        rd.write_json(
            "run.json",
            {
                **ident,
                "kind": scn.kind,
                "runs": [{"run": 0, "label": f"run {index}"}],
                "run_index": index,
            },
        )
        rd.write_text("config.toml", config_text)
        rd.write_text(
            "timeseries.csv", timeseries_csv([table], extra=sorted(extra.get("columns", {})))
        )
        rd.write_json("metrics.json", row)
    except BaseException:
        rd.abort()
        raise
    final = rd.commit()
    if sink is not None:
        stream_to_rerun(
            [table], [f"run {index}"], sink[0], sink[1], final / "run.rrd", cfg.aircraft.name
        )
    if report:
        from tiltcli.outputs.report import build_report

        build_report([final])
    if quiet:
        typer.echo(str(final))
    else:
        _print_row(row, cfg.aircraft.name, final)
    if row["status"] != "ok":
        typer.echo(f"diverged: {row['diverged_reason']}", err=True)
        raise typer.Exit(3)


def _with_estimator(spec: Any, index: int, cfg: Any, kind: str) -> tuple[Any, dict[str, Any]]:
    from tiltcli.sim import campaign as C

    return C.fly_with_estimator(spec, index, kind, sensor_seed=C.sensor_seed(spec, index))


def _print_row(row: dict[str, Any], aircraft: str, path: Path) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{aircraft}: gust run {row['run']}")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for k, v in row.items():
        table.add_row(k, "-" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v)))
    console = Console()
    console.print(table)
    console.print(f"run directory: {path}")


def _campaign(
    spec: Any,
    cfg: Any,
    ident: dict[str, Any],
    out: Path | None,
    quiet: bool,
    workers: int | None,
    scheduler: str | None,
    chunk_size: int,
    config_text: str,
    sink: tuple[str, str | None] | None = None,
    report: bool = False,
) -> None:
    from tiltcli.outputs.writers import RunDir, default_run_dir
    from tiltcli.sim import campaign as C

    total = spec.total_runs
    rows: list[dict[str, Any]]
    with _Progress(total, quiet) as advance:
        try:
            if scheduler:
                rows = C.run_dask(spec, chunk_size, scheduler, progress=advance)
            else:
                rows = C.run_local(
                    spec, chunk_size, workers or (os.cpu_count() or 1), progress=advance
                )
        except C.CampaignError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(1) from None
    prefix = _refly_prefix(ident["command"])
    summary = C.summarise(rows, spec, command_prefix=prefix)
    cols = sorted({k for r in rows for k in r}, key=lambda k: (k != "run", k != "seed", k))
    lines = [",".join(cols)] + [
        ",".join("" if r.get(c) is None else str(r.get(c)) for c in cols) for r in rows
    ]
    path = out or default_run_dir("gust-campaign")
    rd = RunDir(path)
    try:
        rd.write_json("run.json", {**ident, "kind": "gust", "runs": [], "campaign_runs": total})
        rd.write_text("config.toml", config_text)
        rd.write_text("runs.csv", "\n".join(lines) + "\n")
        rd.write_json("summary.json", summary)
        rd.write_json("metrics.json", {k: v for k, v in summary.items() if k != "worst_runs"})
        from tiltcli.outputs.campaign_plot import plot_campaign

        plot_campaign(
            rows,
            summary,
            f"{cfg.aircraft.name}: {total} runs, {_describe(spec)}",
            rd.tmp / "campaign.png",
            rd.tmp / "campaign.svg",
        )
    except BaseException:
        rd.abort()
        raise
    if sink is not None:
        _campaign_to_rerun(spec, sink, rd.tmp / "rerun", chunk_size, cfg.aircraft.name, quiet)
    final = rd.commit()
    if report:
        from tiltcli.outputs.report import build_report

        build_report([final])
    if quiet:
        typer.echo(str(final))
        return
    _print_summary(summary, cfg.aircraft.name, final)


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
        if toks[i] in ("--quiet", "-q"):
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
    for col in ("metric", "mean", "std", "p05", "p50", "p95", "max"):
        table.add_column(col, justify="right" if col != "metric" else "left")
    for key, d in summary["metrics"].items():
        table.add_row(key, *(f"{d[c]:.4g}" for c in ("mean", "std", "p05", "p50", "p95", "max")))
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


def _max_gust(
    cfg: Any,
    scn: Any,
    dist: Any,
    ident: dict[str, Any],
    out: Path | None,
    quiet: bool,
    config_text: str,
) -> None:
    import numpy as np

    from tiltcli.outputs.writers import RunDir, default_run_dir
    from tiltcli.sim import campaign as C

    if scn.kind == "transition":
        start = scn.transition_start_s
        onsets = np.linspace(start, start + 16.0, 17)
    else:
        onsets = np.linspace(scn.step_time_s, scn.step_time_s + 20.0, 11)
    result = C.max_gust(cfg, scn, dist, onsets)
    path = out or default_run_dir("gust-max")
    rd = RunDir(path)
    try:
        rd.write_json("run.json", {**ident, "kind": "gust", "runs": []})
        rd.write_text("config.toml", config_text)
        rd.write_json("max_gust.json", result)
        rd.write_json("metrics.json", result)
    except BaseException:
        rd.abort()
        raise
    final = rd.commit()
    if quiet:
        typer.echo(str(final))
        return
    if result["max_amplitude_m_s"] is None:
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
    typer.echo(f"run directory: {final}")


def _campaign_to_rerun(
    spec: Any, sink: tuple[str, str | None], folder: Path, chunk_size: int, title: str, quiet: bool
) -> None:
    """Every run of the campaign as its own recording (re-flown chunk by chunk, the same
    runs: they are deterministic), so a user can scrub through them in the viewer."""
    from tiltcli.sim import campaign as C

    folder.mkdir(parents=True, exist_ok=True)
    with _Progress(spec.total_runs, quiet) as advance:
        for chunk in C.chunks(spec.total_runs, chunk_size):
            result, _, _ = C.fly_indices(spec, chunk)
            for k, i in enumerate(chunk):
                ok = stream_to_rerun(
                    [result.table(k)],
                    [f"run {i}"],
                    sink[0],
                    sink[1],
                    folder / f"run-{i:05d}.rrd",
                    title,
                )
                if not ok:
                    return
            advance(len(chunk))
