"""``tiltcli fault``: one failure in the conversion, or the map of every failure."""

from __future__ import annotations

import math
from typing import Annotated, Any

import typer

from tiltcli.app import fault as AF
from tiltcli.cli import common
from tiltcli.cli.common import QuietOpt, ReportOpt, RunOptions, UsageError, named, opt

UnitOpt = Annotated[
    str | None,
    opt(
        "--unit",
        "UNIT",
        "wing-engine, tail-engine, tilt-actuator (jammed or slowed), pitot (frozen), "
        "altimeter (stepped); with --estimator also pitot-drift (1 m/s per s), "
        "pitch-gyro (+2 deg/s bias).",
    ),
]
AtOpt = Annotated[float | None, opt("--at", "S", "Failure time [s].")]
DelayOpt = Annotated[float, opt("--delay", "S", "Detection delay [s]: the controller learns then.")]
DecayOpt = Annotated[float, opt("--decay", "S", "Time constant of the failed engine's thrust [s].")]
LateralOpt = Annotated[
    str,
    opt(
        "--lateral",
        "MODE",
        "asymmetric: the group keeps n-1 engines (roll trimmed outside the 3-DOF "
        "model); shed-partner: the mirror engine is shut down too (n-2).",
    ),
]
CrossShaftOpt = Annotated[
    bool,
    named(
        "--cross-shaft",
        "Cross-shafted rotors: the remaining power drives every rotor, each keeping "
        "((N-1)/N)^(2/3) of its thrust (momentum theory).",
    ),
]
TiltRateOpt = Annotated[
    float,
    opt(
        "--tilt-rate-fraction",
        "FRACTION",
        "tilt-actuator: fraction of the tilt rate left (0: jammed).",
    ),
]
#: the largest altimeter error ``--altimeter-step`` takes: 10 km, more than this aircraft's
#: 7620 m ceiling
MAX_ALTIMETER_STEP_M = 1e4
AltStepOpt = Annotated[
    float,
    opt("--altimeter-step", "M", "altimeter: error [m], within +-10000 m."),
]
PolicyOpt = Annotated[
    str,
    opt(
        "--policy",
        "POLICY",
        "Reaction after detection: continue, abort (back to hover), auto (abort below "
        "the decision speed; derived from a map of the unit unless --decision-speed).",
    ),
]
DecisionOpt = Annotated[
    float | None, opt("--decision-speed", "M_S", "auto: abort below this airspeed [m/s].")
]
MapOpt = Annotated[
    bool,
    named(
        "--map",
        "Every unit x failure time x policy as one batched campaign: faults.csv, "
        "summary.json, decision chart.",
    ),
]
UnitsOpt = Annotated[
    str | None, opt("--units", "LIST", "--map: comma-separated units (default: all).")
]
EveryOpt = Annotated[float, opt("--every", "S", "--map: failure-time step [s].")]
AfterOpt = Annotated[
    float, opt("--after", "S", "--map: failures up to this long after the conversion [s].")
]
DurationOpt = Annotated[
    float,
    opt("--duration", "S", "Run length [s] (long enough for an abort to reach hover)."),
]


@common.run_command
@common.library_checked("at", "delay", "decay", "every", "after", "duration", "runs", "seed")
def fault(
    run: RunOptions,
    scenario: common.ScenarioOpt = "transition",
    unit: UnitOpt = None,
    at: AtOpt = None,
    delay: DelayOpt = 0.5,
    decay: DecayOpt = 0.5,
    lateral: LateralOpt = "asymmetric",
    cross_shaft: CrossShaftOpt = False,
    tilt_rate_fraction: TiltRateOpt = 0.0,
    altimeter_step: AltStepOpt = 20.0,
    policy: PolicyOpt = "continue",
    decision_speed: DecisionOpt = None,
    map_: MapOpt = False,
    rerun: common.RerunOpt = None,
    estimator: common.EstimatorOpt = common.EstimatorChoice.none,
    estimator_backend: common.BackendOpt = common.BackendChoice.compiled,
    sensor_seed: common.SensorSeedOpt = 0,
    units: UnitsOpt = None,
    every: EveryOpt = 0.5,
    after: AfterOpt = 5.0,
    duration: DurationOpt = 150.0,
    turbulence: common.TurbulenceOpt = None,
    runs: common.RunsOpt = 10,
    seed: common.SeedOpt = 0,
    workers: common.WorkersOpt = None,
    quiet: QuietOpt = False,
    report: ReportOpt = False,
    format: common.TableFormatOpt = common.TableFormat.table,
) -> None:
    """One failure in the conversion (--unit wing-engine --at 6.0), or --map: every unit x
    failure time x reaction, flown as one batch, with the conversion decision point (the
    airspeed below which aborting and above which continuing keeps the claims) and the
    trim with the failed unit.

    Outcome of a case: held (flown to the end, altitude within 10 m, pitch excursion within
    10 deg, aeroplane mode or hover reached), degraded (flown, a claim fails), lost
    (diverged). Exit codes: 0 held (--map: the auto rule holds in every cell), 1 degraded
    (--map: some cell not held), 2 bad input, 3 lost (single failure only)."""
    from tiltcli.config import load
    from tiltcli.sim import faults as F

    common.check_out(run)
    as_json = format is common.TableFormat.json
    if duration <= 0 or not math.isfinite(duration):
        raise UsageError(f"--duration must be a positive number of seconds (got {duration:g})")
    if decision_speed is not None and not 0.0 <= decision_speed < 1e3:
        raise UsageError(
            f"--decision-speed must be an airspeed in 0-1000 m/s (got {decision_speed:g})"
        )
    if decision_speed is not None and (map_ or policy != "auto"):
        raise UsageError(
            "--decision-speed is the auto policy's, for one failure: give --policy auto "
            "(without --map), or leave it out"
        )
    if not abs(altimeter_step) <= MAX_ALTIMETER_STEP_M:
        raise UsageError(
            f"--altimeter-step must be within +-{MAX_ALTIMETER_STEP_M:g} m (got {altimeter_step:g})"
        )
    sets = [*run.sets, f"scenario.duration_s={duration!r}"]
    if run.config is not None:  # a gust, sweep or estimator run's config.toml: refused
        common.refuse_other_settings(run.config, None, "tiltcli fault")
    cfg, scn = load(run.config, scenario, sets)
    assert scn is not None
    _threads(workers)
    template = F.Fault(
        unit or "wing-engine",
        at if at is not None else 1.0,
        detection_delay_s=delay,
        decay_time_s=decay,
        lateral=lateral,
        cross_shaft=cross_shaft,
        tilt_rate_fraction=tilt_rate_fraction,
        altimeter_step_m=altimeter_step,
    )
    try:
        F.check_scenario(scn)
        if turbulence is not None and not map_:
            raise UsageError("--turbulence needs --map (the probability of each outcome per cell)")
        if turbulence is None and common.given_options() & {"seed", "runs"}:
            raise UsageError(
                "--seed and --runs shape the turbulent replicates: add --map --turbulence "
                "light|moderate|severe (a calm fault run has nothing random)"
            )
        if map_ and rerun is not None:
            raise UsageError("--rerun shows a single failure's run: leave out --map")
        est = None
        if estimator.value != "none":
            est = (estimator.value, estimator_backend.value, sensor_seed)
        if map_ and est is not None and turbulence is not None:
            raise UsageError("--estimator maps calm air: leave out --turbulence")
        if map_:
            names = AF.map_units(units, unit, est is not None)
            turb = (turbulence.value, runs, seed) if turbulence is not None else None
            fmap = AF.fault_map(cfg, scn, template, names, every, after, turb, est, worst=report)
        else:
            case = AF.single_case(cfg, scn, template, unit, at, policy, decision_speed)
    except F.FaultError as exc:
        raise UsageError(str(exc)) from None
    if not map_:
        flown = AF.fly_case(cfg, scn, case, est)
        with common.open_run_dir(run, "fault") as rd:
            flown.write(rd)
        if rerun is not None:  # the failure and its detection marked on the time axes
            tables, labels = [flown.table], [case.label]
            common.stream_to_rerun(
                tables, labels, rerun.value, None, rd.path / "run.rrd", cfg, [case.fault]
            )
        row = AF.jsonable(flown.row)
        common.finish(rd.path, report, quiet, as_json and {"metrics": row})
        if not (quiet or as_json):
            _print_case(case.label, row, rd.path)
        raise typer.Exit(flown.exit_code)
    with common.open_run_dir(run, "fault-map") as rd:
        fmap.write(rd)
    common.finish(rd.path, report, quiet, as_json and {"summary": fmap.summary})
    if not (quiet or as_json):
        _print_map(fmap.summary, rd.path)
    if fmap.exit_code and not quiet and not as_json:
        typer.echo("verdict: the auto rule does not hold every cell of the map", err=True)
    raise typer.Exit(fmap.exit_code)


def _threads(workers: int | None) -> None:
    if workers is None:
        return
    import numba

    if workers < 1:
        raise UsageError(f"--workers must be at least 1 (got {workers})")
    numba.set_num_threads(min(workers, int(numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]


def _print_case(label: str, row: dict[str, Any], path: Any) -> None:
    from rich.console import Console
    from rich.markup import escape

    from tiltcli.cli.tables import keep_whole, new_table

    table = new_table(f"{label}: {row['outcome']}", "quantity", "value", right=("value",))
    table.add_row("outcome", escape(f"{row['outcome']} ({row['reason']})"))
    table.add_row("reaction", str(row["reaction"]))
    table.add_row("altitude loss \\[m]", f"{row['altitude_loss_m']:.2f}")
    table.add_row("pitch excursion \\[deg]", f"{row['max_pitch_deviation_deg']:.2f}")
    table.add_row("at a thrust limit \\[s]", f"{row['time_at_thrust_limit_s']:.2f}")
    console = Console()
    console.print(keep_whole(table))
    console.print(f"run directory: {path}")


def _print_map(summary: dict[str, Any], path: Any) -> None:
    from rich.console import Console
    from rich.markup import escape

    console = Console()  # lines wrap at the terminal's width

    def echo(line: str) -> None:
        console.print(escape(line))

    echo(
        f"{summary['runs']} runs flown in {summary['flight_time_s']:.2f} s; conversion "
        f"{summary['conversion']['start_s']:.2f}-{summary['conversion']['end_s']:.2f} s"
    )
    for unit, u in summary["units"].items():
        frac = u["fraction_held_best_policy"]
        up, down = u["abort_holds_up_to_m_s"], u["continue_holds_from_m_s"]
        echo(
            f"  {unit:14s} abort holds up to {'-' if up is None else f'{up:.1f}'} m/s, "
            f"continue from {'-' if down is None else f'{down:.1f}'} m/s (at detection)"
        )
        echo(
            f"  {'':14s} {u['rule']}; best policy holds {u['held_with_best_policy']}/"
            f"{u['cells']} cells ({'-' if frac is None else f'{100 * frac:.0f}'} % of the "
            f"conversion); auto holds {u.get('auto_held', '-')}/{u.get('auto_cells', '-')}"
        )
    turb = summary.get("turbulence")
    if turb:
        ref = turb["p_held_without_failure"]
        echo(
            f"{turb['severity']} Dryden turbulence, {turb['runs']} runs per cell (without a "
            f"failure the conversion is held in {100 * ref:.0f} % of them):"
        )
        for unit, u in turb["units"].items():
            f, low = u["fraction_always_held_best_policy"], u["min_p_held_best_policy"]
            echo(
                f"  {unit:14s} better policy held in every run at "
                f"{'-' if f is None else f'{100 * f:.0f}'} % of the conversion's failure times; "
                f"lowest P(held) {'-' if low is None else f'{low:.2f}'}"
            )
            if "min_p_held_auto" in u:
                echo(
                    f"  {'':14s} auto: held in every run at "
                    f"{100 * u['fraction_always_held_auto']:.0f} %, lowest P(held) "
                    f"{u['min_p_held_auto']:.2f}, mean {u['mean_p_held_auto']:.2f}"
                )
    echo("trim with one engine out (need / left, in W):")
    for r in summary["trim"]:
        echo(
            f"  {r['point']:22s} {r['unit']:12s} F1 {r['f1_need_w']:.3f}/{r['f1_left_w']:.3f}  "
            f"F2 {r['f2_need_w']:.3f}/{r['f2_left_w']:.3f}  "
            f"{'trimmable' if r['trimmable'] else 'NOT trimmable'} "
            f"(margin {100 * r['margin']:+.1f} %)"
        )
    typer.echo(f"run directory: {path}")
