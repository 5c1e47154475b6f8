"""``tiltcli fault``: one failure in the conversion, or the map of every failure."""

from __future__ import annotations

import math
from typing import Annotated, Any

import typer

from tiltcli.app.fault import (  # noqa: F401  (COLUMNS, faults_csv re-exported)
    COLUMNS,
    faults_csv,
    jsonable,
    probabilities_csv,
)
from tiltcli.cli import common
from tiltcli.cli.common import QuietOpt, ReportOpt, RunOptions, UsageError

UnitOpt = Annotated[
    str | None,
    common.opt(
        "--unit",
        "UNIT",
        "wing-engine, tail-engine, tilt-actuator (jammed or slowed), pitot (frozen), "
        "altimeter (stepped); with --estimator also pitot-drift (1 m/s per s), "
        "pitch-gyro (+2 deg/s bias).",
    ),
]
AtOpt = Annotated[float | None, common.opt("--at", "S", "Failure time [s].")]
DelayOpt = Annotated[
    float, common.opt("--delay", "S", "Detection delay [s]: the controller learns then.")
]
DecayOpt = Annotated[
    float, common.opt("--decay", "S", "Time constant of the failed engine's thrust [s].")
]
LateralOpt = Annotated[
    str,
    common.opt(
        "--lateral",
        "MODE",
        "asymmetric: the group keeps n-1 engines (roll trimmed outside the 3-DOF "
        "model); shed-partner: the mirror engine is shut down too (n-2).",
    ),
]
CrossShaftOpt = Annotated[
    bool,
    common.named(
        "--cross-shaft",
        "Cross-shafted rotors: the remaining power drives every rotor, each keeping "
        "((N-1)/N)^(2/3) of its thrust (momentum theory).",
    ),
]
TiltRateOpt = Annotated[
    float,
    common.opt(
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
    common.opt("--altimeter-step", "M", "altimeter: error [m], within +-10000 m."),
]
PolicyOpt = Annotated[
    str,
    common.opt(
        "--policy",
        "POLICY",
        "Reaction after detection: continue, abort (back to hover), auto (abort below "
        "the decision speed; derived from a map of the unit unless --decision-speed).",
    ),
]
DecisionOpt = Annotated[
    float | None, common.opt("--decision-speed", "M_S", "auto: abort below this airspeed [m/s].")
]
MapOpt = Annotated[
    bool,
    common.named(
        "--map",
        "Every unit x failure time x policy as one batched campaign: faults.csv, "
        "summary.json, decision chart.",
    ),
]
UnitsOpt = Annotated[
    str | None, common.opt("--units", "LIST", "--map: comma-separated units (default: all).")
]
EveryOpt = Annotated[float, common.opt("--every", "S", "--map: failure-time step [s].")]
AfterOpt = Annotated[
    float, common.opt("--after", "S", "--map: failures up to this long after the conversion [s].")
]
DurationOpt = Annotated[
    float,
    common.opt("--duration", "S", "Run length [s] (long enough for an abort to reach hover)."),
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
        if map_ and rerun is not None:
            raise UsageError("--rerun shows a single failure's run: leave out --map")
        est = None
        if estimator.value != "none":
            est = (estimator.value, estimator_backend.value, sensor_seed)
        if map_ and est is not None and turbulence is not None:
            raise UsageError("--estimator maps calm air: leave out --turbulence")
        if map_:
            names = _units(units, unit, est is not None)
            turb = (turbulence.value, runs, seed) if turbulence is not None else None
            view = (quiet, report, as_json)
            _map(cfg, scn, template, names, (every, after), run, view, turb, est)
            return
        case = _single_case(cfg, scn, template, unit, at, policy, decision_speed)
    except F.FaultError as exc:
        raise UsageError(str(exc)) from None
    _single(cfg, scn, case, run, (quiet, report, as_json), rerun.value if rerun else None, est)


def _threads(workers: int | None) -> None:
    if workers is None:
        return
    import numba

    if workers < 1:
        raise UsageError(f"--workers must be at least 1 (got {workers})")
    numba.set_num_threads(min(workers, int(numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]


def _units(units: str | None, unit: str | None, estimated: bool = False) -> list[str]:
    """The units to map: all (the sensor units only with an estimator) unless given."""
    from tiltcli.sim import faults as F

    if units is None:
        every = [u for u in F.UNITS if estimated or u not in F.SENSOR_UNITS]
        return [unit] if unit else every
    names = [u.strip() for u in units.split(",") if u.strip()]
    if not names:
        raise UsageError("--units: give at least one unit")
    for u in names:
        if u not in F.UNITS:
            raise UsageError(f"--units: unknown unit {u!r} (expected one of {', '.join(F.UNITS)})")
    return names


def _single_case(
    cfg: Any,
    scn: Any,
    template: Any,
    unit: str | None,
    at: float | None,
    policy: str,
    decision_speed: float | None,
) -> Any:
    """The case flown alone: from the options, or the scenario's [[scenario.faults]]."""
    from dataclasses import replace

    from tiltcli.sim import faults as F

    if unit is None and at is None:
        if not scn.faults:
            raise F.FaultError(
                "give --unit and --at, --map, or a scenario with a [[scenario.faults]] entry"
            )
        case = F.case_from_scenario(scn.faults[0])
        assert case.fault is not None
        case.fault.check(scn.duration_s)
        return case
    if unit is None or at is None:
        raise F.FaultError("a single failure needs both --unit and --at")
    if policy not in F.POLICIES:
        raise F.FaultError(f"--policy must be one of {', '.join(F.POLICIES)} (got {policy!r})")
    fault = replace(template, unit=unit, time_s=at)
    fault.check(scn.duration_s)
    if policy == "auto" and decision_speed is None:
        _, summary = F.run_map(cfg, scn, fault, [unit])
        v = summary["units"][unit]["decision_speed_m_s"]
        decision_speed = 1e9 if v is None else v
    return F.Case(fault, policy, decision_speed if policy == "auto" else None)


def _single(
    cfg: Any,
    scn: Any,
    case: Any,
    run: RunOptions,
    show: tuple[bool, bool, bool],
    rerun: str | None = None,
    estimator: tuple[str, str, int] | None = None,
) -> None:
    """Fly one failure; ``show`` is (quiet, report, as_json); ``estimator`` (kind,
    backend, sensor seed) or None (the law fed the true state)."""
    from tiltcli.config import to_toml
    from tiltcli.outputs.formats import timeseries_csv
    from tiltcli.sim import faults as F

    quiet, report, as_json = show
    flown = F.fly_cases(cfg, scn, [case], record_every=1, estimator=estimator)
    row = flown.rows[0]
    extra: dict[str, Any] = {}
    if estimator is not None:
        kind, backend, seed = estimator
        extra = {"estimator": kind, "estimator_backend": backend, "sensor_seed": seed}
    ident = common.run_identity(
        "fault", cfg, scn, fault=case.fault.__dict__, policy=case.policy, runs=[], **extra
    )
    table = flown.result.table(0)
    if flown.estimates:
        table = flown.estimates[0].merged(table)
    with common.open_run_dir(run, "fault") as rd:
        ident["runs"] = [{"run": 0, "label": case.label}]
        common.write_identity(rd, ident, to_toml(cfg, scn))
        extra_columns = [c for c in table if c.startswith("est_")]
        rd.write_text("timeseries.csv", timeseries_csv([table], extra=extra_columns))
        rd.write_json("metrics.json", jsonable(row))
    if rerun is not None:  # the failure and its detection marked on the time axes
        faults = [case.fault]
        common.stream_to_rerun([table], [case.label], rerun, None, rd.path / "run.rrd", cfg, faults)
    common.finish(rd.path, report, quiet and not as_json)
    if as_json:
        common.print_json({"run_directory": str(rd.path), "metrics": jsonable(row)})
    elif not quiet:
        _print_case(case.label, row, rd.path)
    if row["outcome"] == "lost":
        raise typer.Exit(3)
    if row["outcome"] == "degraded":
        raise typer.Exit(1)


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


def _map(
    cfg: Any,
    scn: Any,
    template: Any,
    units: list[str],
    grid: tuple[float, float],
    run: RunOptions,
    view: tuple[bool, bool, bool],
    turbulence: tuple[str, int, int] | None = None,
    estimator: tuple[str, str, int] | None = None,
) -> None:
    """The map; ``view`` is (quiet, report, as_json); ``estimator`` (kind, backend,
    sensor seed) or None."""
    from tiltcli.config import to_toml
    from tiltcli.outputs.fault_plot import plot_decision, plot_probability
    from tiltcli.outputs.formats import timeseries_csv
    from tiltcli.sim import faults as F

    every, after = grid
    quiet, report, as_json = view
    if not (every > 0 and math.isfinite(every)) or not (after >= 0 and math.isfinite(after)):
        raise UsageError("--every must be > 0 s and --after >= 0 s")
    replicates = turbulence[1] if turbulence is not None else 0
    rows, summary = F.run_map(
        cfg,
        scn,
        template,
        units,
        every_s=every,
        after_s=after,
        replicates=replicates,
        estimator=estimator,
    )
    probs = None
    if turbulence is not None:
        severity, n_runs, seed = turbulence
        times = summary["failure_times_s"]
        thresholds = F.auto_thresholds(summary)  # auto flown from the calm decision points
        probs = F.turbulence_map(
            cfg, scn, template, units, times, severity, n_runs, seed, thresholds
        )
        summary["turbulence"] = F.turbulence_summary(probs, summary, severity, n_runs, seed)
    summary["trim"] = F.trim_table(cfg, scn.altitude_m, template.lateral, template.cross_shaft)
    summary = jsonable(summary)
    extra: dict[str, Any] = {}
    if estimator is not None:
        kind, backend, sensor_seed = estimator
        extra = {"estimator": kind, "estimator_backend": backend, "sensor_seed": sensor_seed}
    ident = common.run_identity("fault", cfg, scn, fault=summary["fault"], runs=[], **extra)
    worst = _worst_cases(cfg, scn, rows, summary, estimator) if report else None
    with common.open_run_dir(run, "fault-map") as rd:
        if worst is not None:
            ident["runs"] = [{"run": k, "label": lab} for k, lab in enumerate(worst[1])]
            rd.write_text("timeseries.csv", timeseries_csv(worst[0]))
        common.write_identity(rd, ident, to_toml(cfg, scn))
        rd.write_text("faults.csv", faults_csv(rows))
        rd.write_json("summary.json", summary)
        rd.write_json("metrics.json", {k: v for k, v in summary.items() if k != "conversion"})
        lat = "cross-shafted" if template.cross_shaft else template.lateral
        title = (
            f"{cfg.aircraft.name}: single failures in the conversion ({lat}, detection "
            f"{template.detection_delay_s:g} s, decay {template.decay_time_s:g} s)"
            + (f", flown on the {estimator[0].upper()}'s estimate" if estimator else "")
        )
        plot_decision(rows, summary, title, rd.file("decision.png"), rd.file("decision.svg"))
        if probs is not None:
            rd.write_text("probabilities.csv", probabilities_csv(probs))
            cells = [p for p in probs if p["unit"] != "none"]
            sev, n = summary["turbulence"]["severity"], summary["turbulence"]["runs"]
            plot_probability(
                cells,
                summary["failure_times_s"],
                f"{cfg.aircraft.name}: P(held) per cell, {sev} Dryden turbulence, {n} runs",
                rd.file("decision_turbulence.png"),
            )
    common.finish(rd.path, report, quiet and not as_json)
    if as_json:
        common.print_json({"run_directory": str(rd.path), "summary": summary})
    elif not quiet:
        _print_map(summary, rd.path)
    auto = [r for r in rows if r["policy"] == "auto"]
    if any(r["outcome"] != "held" for r in auto):
        if not quiet and not as_json:
            typer.echo("verdict: the auto rule does not hold every cell of the map", err=True)
        raise typer.Exit(1)


def _worst_cases(
    cfg: Any,
    scn: Any,
    rows: list[dict[str, Any]],
    summary: dict[str, Any],
    estimator: tuple[str, str, int] | None = None,
) -> tuple[list[Any], list[str]]:
    """The worst case of each unit under the auto rule (largest altitude deviation),
    re-flown with every sample recorded, for the report's time series."""
    from dataclasses import replace

    from tiltcli.sim import faults as F

    cases = []
    fault = F.Fault(**{"unit": "wing-engine", "time_s": 1.0, **summary["fault"]})
    for unit, u in summary["units"].items():
        auto = [r for r in rows if r["unit"] == unit and r["policy"] == "auto"]
        if not auto:
            continue
        w = max(auto, key=lambda r: r["max_altitude_deviation_m"])
        speed = u["decision_speed_m_s"]
        decision = 1e9 if speed is None else speed
        cases.append(
            F.Case(replace(fault, unit=unit, time_s=w["failure_time_s"]), "auto", decision)
        )
    flown = F.fly_cases(cfg, scn, cases, record_every=1, estimator=estimator)
    tables = [flown.result.table(k) for k in range(len(cases))]
    return tables, [f"worst {c.label}" for c in cases]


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
