"""``tiltcli simulate helicopter | fixed-wing | transition``."""

from __future__ import annotations

import enum
import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from tiltcli.app.simulate import TABLE
from tiltcli.cli import common
from tiltcli.cli.common import (
    EXIT_CODES_HELP,
    EstimatorChoice,
    QuietOpt,
    ReportOpt,
    RerunUrlOpt,
    RunOptions,
    UsageError,
)

app = typer.Typer(
    help="Fly the paper's simulations from one config-driven model: the helicopter and "
    "aeroplane step responses (section 6.1) and the conversion (section 7.3).",
    no_args_is_help=True,
)


ModelChoice = enum.StrEnum("ModelChoice", ["exact", "paper"])
Direction = common.Direction


ModelOpt = Annotated[
    ModelChoice,
    typer.Option(
        "--model",
        help="exact: exact lever arms and alpha from the velocity vector (default); "
        "paper: the paper's linear g(tau), h(tau) and zero flight-path angle.",
    ),
]

FLIGHT_OPTIONS = (
    ("scenario", common.ScenarioOpt, None),
    ("model", ModelOpt, ModelChoice.exact),
    ("rerun", common.RerunOpt, None),
    ("rerun_url", RerunUrlOpt, None),
    ("report", ReportOpt, False),
    ("quiet", QuietOpt, False),
    ("estimator", common.EstimatorOpt, EstimatorChoice.none),
    ("estimator_backend", common.BackendOpt, common.BackendChoice.compiled),
    ("sensor_seed", common.SensorSeedOpt, 0),
    ("parquet", common.ParquetOpt, False),
    ("format", common.TableFormatOpt, common.TableFormat.table),
    ("label", common.LabelOpt, None),
)
"""The options of every ``simulate`` command after the run-directory ones."""


def _execute(kind: str, scenario_name: str, o: dict[str, Any]) -> None:
    """Load, fly, write the run directory, then stream, report and print (options ``o``:
    the command's keyword arguments)."""
    from tiltcli.app.simulate import fly_run, paper_overrides
    from tiltcli.config import load
    from tiltcli.sim.flight import control_samples

    run: RunOptions = o["run"]
    common.check_out(run)
    common.check_parquet(o["parquet"])
    label = common.run_label(o["label"], run.sets)
    given = set(common.given_options())
    common.command_settings(run.config, TABLE, _TABLE_OPTIONS, o, given)
    scenario_name = _scenario_name(o["scenario"], scenario_name, given)
    overrides = list(run.sets)
    if o["model"] is ModelChoice.paper:
        paper = paper_overrides()
        mine = {item.partition("=")[0].strip() for item in run.sets}
        clash = [line for line in paper if line.partition("=")[0] in mine]
        if clash:  # the later --set would silently win over one of them
            raise UsageError(
                f"--model paper sets {', '.join(clash)}: leave out --set "
                f"{', '.join(line.partition('=')[0] for line in clash)}, or --model paper"
            )
        overrides += paper
    config, scenario = load(run.config, o["scenario"] or scenario_name, overrides)
    assert scenario is not None
    # the filterpy loop takes seconds per simulated minute: a bar of control samples
    estimator, backend = o["estimator"].value, o["estimator_backend"].value
    slow = estimator != "none" and backend == "filterpy"
    samples = control_samples(config, scenario) if slow else 0
    with common.progress(samples, o["quiet"], what="samples") as advance:
        flown = fly_run(
            kind,
            config,
            scenario,
            estimator=estimator,
            sensor_seed=o["sensor_seed"],
            estimator_backend=backend,
            progress=advance,
        )
    metrics, claims = flown.raw_metrics, flown.claims
    with common.open_run_dir(run, f"simulate-{scenario_name}") as rd:
        flown.write(rd, label=label, parquet=o["parquet"])
    final = rd.path
    if o["rerun"] is not None:
        common.stream_to_rerun(
            flown.tables,
            flown.labels,
            o["rerun"].value,
            o["rerun_url"],
            final / "run.rrd",
            config,
            scenario.faults,
        )
    as_json = o["format"] is common.TableFormat.json
    if o["report"]:
        from tiltcli.outputs.report import build_report

        typer.echo(f"report: {build_report([final])}", err=as_json)
    if as_json:
        common.print_json({"run_directory": str(final), "metrics": metrics, "claims": claims})
    elif o["quiet"]:
        typer.echo(str(final))
    else:
        _summary(metrics, claims, config.aircraft.name, scenario.name, final)
    if not flown.ok:
        typer.echo(f"diverged: {metrics['diverged_reason']}", err=True)
    code = flown.exit_code
    if code == 1:
        failed = [str(r["claim"]) for r in claims if not r["pass"]]
        typer.echo(f"claims: {len(failed)} of {len(claims)} fail: {'; '.join(failed)}", err=True)
    if code:
        raise typer.Exit(code)


_TABLE_OPTIONS: dict[str, tuple[str, Any]] = {
    "estimator": ("estimator", EstimatorChoice),
    "estimator_backend": ("estimator_backend", common.BackendChoice),
    "sensor_seed": ("sensor_seed", int),
}
"""``[simulate]`` key of a config.toml -> (simulate option, conversion)."""


def _scenario_name(given_name: str | None, own: str, given: set[str]) -> str:
    """The shipped scenario the command flies: its own, or ``--scenario NAME`` when that
    names the same manoeuvre (``back-transition`` for ``simulate transition`` without
    --direction); another shipped name is refused, naming both."""
    from tiltcli.config.loader import SCENARIOS

    if given_name is None or given_name not in SCENARIOS or given_name == own:
        return own
    pair = {"transition", "back-transition"}
    if {given_name, own} <= pair and "direction" not in given:
        return given_name
    command = "transition" if own in pair else own
    direction = "back" if own == "back-transition" else "forward"
    how = f"simulate {command}" + (f" --direction {direction}" if own in pair else "")
    raise UsageError(
        f"--scenario {given_name} conflicts with {how}, which flies the {own} scenario "
        "(give one of them)"
    )


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _summary(
    metrics: dict[str, Any],
    claims: list[dict[str, Any]],
    aircraft: str,
    scenario: str,
    path: Path,
) -> None:
    from rich.console import Console
    from rich.markup import escape

    from tiltcli.cli.tables import flat_rows, keep_whole, new_table
    from tiltcli.outputs.formats import unit_for

    table = new_table(f"{aircraft}: {scenario}", "metric", "unit", "value", right=("value",))
    back = "time_to_hover_s" in metrics  # the back-conversion's own metrics first
    first = ("status", "diverged_reason", *BACK_FIRST) if back else ()
    ordered = {k: metrics[k] for k in first if k in metrics} | dict(metrics)
    for name, value in flat_rows(ordered):
        table.add_row(escape(name), escape(unit_for(name)), escape(_fmt(value)))
    console = Console()
    console.print(keep_whole(table))
    if claims:
        verdicts = new_table("claims against this run", "claim", "target", "value", "verdict")
        for row in claims:
            verdict = "[green]pass[/green]" if row["pass"] else "[red]FAIL[/red]"
            verdicts.add_row(
                escape(str(row["claim"])),
                escape(str(row["target"])),
                escape(_fmt(row["value"])),
                verdict,
            )
        console.print(keep_whole(verdicts))
    if back:
        console.print(
            "time_to_hover_s: from the start of the conversion to airspeed under 1 m/s with "
            "the tilt within 0.5 deg of 90; transition_time_s: the nacelles alone, from "
            "leaving 0 deg to reaching 90 deg"
        )
    console.print(f"run directory: {escape(str(path))}")


#: the back-conversion's metrics in the order its table shows them, before the rest
BACK_FIRST = (
    "time_to_hover_s",
    "time_to_settled_hover_s",
    "transition_time_s",
    "min_pitch_deg",
    "max_pitch_deg",
    "max_tilt_deg",
)


def _flight_command(
    kind: str, doc: str, scenario_name: Callable[[dict[str, Any]], str], *extra: Any
) -> Callable[..., None]:
    """A ``simulate`` command: the run-directory options, :data:`FLIGHT_OPTIONS` and
    ``extra`` (name, annotation, default) ones; ``scenario_name`` names the shipped
    scenario from the options."""

    def command(run: RunOptions, **options: Any) -> None:
        _execute(kind, scenario_name(options), {**options, "run": run})

    params = common.keyword_parameters(*FLIGHT_OPTIONS, *extra)
    run = inspect.Parameter("run", inspect.Parameter.KEYWORD_ONLY, annotation=RunOptions)
    command.__signature__ = inspect.Signature([run, *params])  # type: ignore[attr-defined]
    command.__doc__ = f"{doc}\n\n    {EXIT_CODES_HELP}"
    return common.run_command(command)


app.command("helicopter")(
    _flight_command(
        "step",
        """Helicopter mode (tilt 90 deg) from trimmed hover: a 100 m altitude step (run 0) and a
    6 deg pitch step (run 1), paper section 6.1. Claims: each step settles within 2 % of
    the step by the end of the run; thrust never held at its limit.""",
        lambda o: "helicopter",
    )
)
app.command("fixed-wing")(
    _flight_command(
        "step",
        """Aeroplane mode (tilt 0 deg) from level trim: a 100 m altitude step with speed hold
    (run 0) and a 6 deg pitch-attitude step (run 1), paper section 6.1. Claims: each step
    settles within 2 % of the step by the end of the run; thrust never held at its limit.""",
        lambda o: "fixed-wing",
    )
)
app.command("transition")(
    _flight_command(
        "transition",
        """The conversion (paper 7.3): trimmed hover, the scheduled tilt-down with gain
    scheduling and altitude-to-speed handover, to trimmed aeroplane flight. Writes
    metrics.json with transition_time_s, max_altitude_deviation_m, max_pitch_deviation_deg,
    peak thrust ratios, the time each group was held at its limit, max_thrust_step_ratio.
    Claims: forward, the paper's (7.3-7.8) and the targets past it; back, hover reached
    (airspeed under 1 m/s, tilt within 0.5 deg of 90) within 40 s, altitude within 5 m,
    pitch within -5..+12 deg, thrust within its limits and never held there, no thrust
    step (back also writes time_to_hover_s, min/max_pitch_deg, max_tilt_deg).""",
        lambda o: "transition" if o["direction"] is Direction.forward else "back-transition",
        ("direction", common.DirectionOpt, Direction.forward),
    )
)
