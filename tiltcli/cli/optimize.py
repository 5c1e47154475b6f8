"""``tiltcli optimize``: the minimum-time conversion (parse, call
:func:`tiltcli.app.optimize.optimize`, print)."""

from __future__ import annotations

import json
from typing import Annotated, Any

import typer

from tiltcli.cli import common
from tiltcli.cli.common import Direction, TableFormat, UsageError, named, opt
from tiltcli.cli.simulate import ModelChoice, ModelOpt


def optimize(
    direction: common.DirectionOpt = Direction.forward,
    config: common.ConfigOpt = None,
    set_: common.SetOpt = None,
    model: ModelOpt = ModelChoice.exact,
    tilt_rate_deg_s: Annotated[
        float | None,
        opt(
            "--tilt-rate-deg-s",
            "DEG_S",
            "Tilt-command rate limit [deg/s] (default: aircraft.tilt.rate_max_deg_s).",
        ),
    ] = None,
    no_tilt_rate: Annotated[bool, named("--no-tilt-rate", "No tilt-rate limit.")] = False,
    no_tilt_range: Annotated[
        bool, named("--no-tilt-range", "No tilt range (aircraft.tilt.min_deg .. max_deg).")
    ] = False,
    altitude_band_m: Annotated[
        float | None,
        opt(
            "--altitude-band-m",
            "M",
            "Largest altitude change [m] (default: the claims' 2 m forward, 5 m back).",
        ),
    ] = None,
    no_altitude_band: Annotated[bool, named("--no-altitude-band", "No altitude band.")] = False,
    pitch_min_deg: Annotated[
        float | None,
        opt("--pitch-min-deg", "DEG", "Lowest pitch [deg] (default: -0.1 forward, -5 back)."),
    ] = None,
    pitch_max_deg: Annotated[
        float | None,
        opt("--pitch-max-deg", "DEG", "Highest pitch [deg] (default: +0.1 forward, +12 back)."),
    ] = None,
    no_pitch_band: Annotated[bool, named("--no-pitch-band", "No pitch band.")] = False,
    thrust_ratio: Annotated[
        float | None,
        opt("--thrust-ratio", "RATIO", "Each group within this fraction of its limit (default 1)."),
    ] = None,
    no_thrust_limit: Annotated[
        bool, named("--no-thrust-limit", "No upper thrust limit (thrust stays >= 0).")
    ] = False,
    no_stall: Annotated[bool, named("--no-stall", "Wing and tail may stall.")] = False,
    no_ground: Annotated[bool, named("--no-ground", "No ground-contact limit.")] = False,
    corridor: Annotated[
        bool,
        named(
            "--corridor/--no-corridor",
            "Airspeed within the envelope's velocity table V_max(tilt) (whirl flutter).",
        ),
    ] = True,
    power: Annotated[
        bool | None,
        named(
            "--power/--no-power",
            "Each group's thrust within what its engines' power gives at the state "
            "(default: model.power_limit).",
        ),
    ] = None,
    thrust_rate_per_s: Annotated[
        float | None,
        opt(
            "--thrust-rate-per-s",
            "PER_S",
            "Each group's thrust changes by at most this fraction of its limit per "
            "second (off by default; 1 is the claims' no-thrust-discontinuity step).",
        ),
    ] = None,
    ride: Annotated[
        bool,
        named("--ride", "Ride limits: pitch rate 5 deg/s, vertical load 0.3 g (or as given)."),
    ] = False,
    pitch_rate_deg_s: Annotated[
        float | None, opt("--pitch-rate-deg-s", "DEG_S", "Ride limit on |pitch rate| [deg/s].")
    ] = None,
    load_factor_g: Annotated[
        float | None,
        opt("--load-factor-g", "G", "Ride limit on |n - 1| of the vertical load factor [g]."),
    ] = None,
    intervals: Annotated[
        int | None,
        opt(
            "--intervals", "N", "Mesh intervals in the counted time (default 60 forward, 160 back)."
        ),
    ] = None,
    degree: Annotated[int, opt("--degree", "D", "Radau collocation degree.")] = 3,
    hold_s: Annotated[
        float, opt("--hold-s", "S", "The end condition is held this long, ending steady [s].")
    ] = 3.0,
    refine: Annotated[
        bool,
        named(
            "--refine/--no-refine",
            "Solve again on a 1.5x finer mesh; the bound must change by < 0.1 %.",
        ),
    ] = True,
    open_loop: Annotated[
        bool, named("--open-loop", "Re-fly without the tracking feedback.")
    ] = False,
    max_iter: Annotated[int, opt("--max-iter", "N", "IPOPT iteration limit.")] = 3000,
    pareto: Annotated[
        bool,
        named(
            "--pareto",
            "The front: minimum time against the tilt-rate limit (4-12 deg/s), "
            "the thrust ratio and the altitude band.",
        ),
    ] = False,
    out: common.OutOpt = None,
    overwrite: common.OverwriteOpt = False,
    format_: common.TableFormatOpt = TableFormat.table,
    quiet: common.QuietOpt = False,
) -> None:
    """The minimum-time conversion and its bound (CasADi + IPOPT).

    Direct collocation on the aircraft's own model, from the simulator's start trim to
    the end condition of its metric (forward: transition_time_s; back: time_to_hover_s)
    held steady, under the config's limits; re-flown in the engine's plant and checked
    at every sample.

    Exit codes: 0 converged, the mesh check and every re-flown check hold; 1 the solve did
    not converge or a check fails (what binds or breaks is named); 2 bad input."""
    import dataclasses
    import sys

    result: Any
    from tiltcli.app import optimize as AO
    from tiltcli.config.loader import load
    from tiltcli.optimal import problem as OP
    from tiltcli.sim.flight import PAPER_MODEL

    overrides = list(set_ or [])
    if model is ModelChoice.paper:
        overrides += [f'{k}="{v}"' for k, v in PAPER_MODEL]
    with common.user_errors():
        cfg, _ = load(config, None, overrides)
        d = direction.value
        lim = OP.Limits.defaults(cfg, d)
        lo, hi = lim.pitch_band_deg or (0.0, 0.0)
        lim = dataclasses.replace(
            lim,
            tilt_rate_deg_s=None if no_tilt_rate else (tilt_rate_deg_s or lim.tilt_rate_deg_s),
            tilt_range_deg=None if no_tilt_range else lim.tilt_range_deg,
            altitude_band_m=None if no_altitude_band else (altitude_band_m or lim.altitude_band_m),
            pitch_band_deg=None
            if no_pitch_band
            else (
                lo if pitch_min_deg is None else pitch_min_deg,
                hi if pitch_max_deg is None else pitch_max_deg,
            ),
            thrust_ratio=None if no_thrust_limit else (thrust_ratio or 1.0),
            stall=not no_stall,
            min_altitude_m=None if no_ground else lim.min_altitude_m,
            corridor=corridor,
            power=lim.power if power is None else power,
            thrust_rate_per_s=thrust_rate_per_s,
        )
        for name, value in (
            ("--tilt-rate-deg-s", tilt_rate_deg_s),
            ("--altitude-band-m", altitude_band_m),
            ("--thrust-ratio", thrust_ratio),
        ):
            if value is not None and not value > 0:
                raise UsageError(f"{name} must be a positive number (got {value})")
        if ride or pitch_rate_deg_s is not None or load_factor_g is not None:
            default = (5.0, 0.3) if ride else (None, None)
            lim = dataclasses.replace(
                lim,
                pitch_rate_deg_s=default[0] if pitch_rate_deg_s is None else pitch_rate_deg_s,
                load_factor_g=default[1] if load_factor_g is None else load_factor_g,
            )
        if not 1 <= max_iter <= 100000:
            raise UsageError(f"--max-iter must be 1 .. 100000 (got {max_iter})")
        n_default = OP.Mesh.default(d).intervals
        mesh = OP.Mesh(intervals=n_default if intervals is None else intervals, degree=degree)
        try:
            AO.check_inputs(d, lim, mesh, hold_s)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        command = "tiltcli " + " ".join(sys.argv[1:])

        def progress(p: Any, what: str = "") -> None:
            if quiet or p is None or p.iteration % 25:
                return
            typer.echo(
                f"{what}iteration {p.iteration:5d}  objective {p.objective:10.5f} s  "
                f"infeasibility {p.infeasibility:.2e}",
                err=True,
            )

        if pareto:
            front = AO.pareto(
                cfg, d, lim, mesh, hold_s, progress=lambda what, p: progress(p, f"[{what}] ")
            )
            path = front.write(out, overwrite, command)
            data, result = {**front.to_dict(), "run_directory": str(path)}, front
        else:  # one result object or the other: both print, write and exit alike
            result = AO.optimize(
                cfg,
                d,
                lim,
                mesh,
                hold_s,
                refine=refine,
                feedback=not open_loop,
                progress=progress,
                max_iter=max_iter,
            )
            path = result.write(out, overwrite, command)
            data = {**result.to_dict(), "run_directory": str(path)}
    if format_ is TableFormat.json:
        typer.echo(json.dumps(data, default=None if pareto else str))
    elif quiet:
        typer.echo(str(path))
    else:
        (_print_pareto if pareto else _print_result)(result)
        typer.echo(f"run directory: {path}")
    if pareto:
        for p in (p for p in result.points if not p.converged):
            typer.echo(f"not converged: {p.sweep} = {p.value:g} (IPOPT: {p.status})", err=True)
    else:
        problems = result.problems()
        for line in problems:
            typer.echo(f"FAIL: {line}", err=True)
        if problems:
            typer.echo(f"binding: {result.binding_text() or 'none'}", err=True)
    raise typer.Exit(result.exit_code)


def _print_result(result: Any) -> None:
    from tiltcli.app.optimize import fmt_value

    sol = result.solution
    metric = "transition_time_s" if result.direction == "forward" else "time_to_hover_s"
    state = "converged" if sol.converged else "NOT converged"
    typer.echo(
        f"minimum {metric} ({result.direction}): {sol.bound_s:.4f} s  [{state}, status "
        f"{sol.status}, {sol.iterations} iterations, {sol.solve_time_s:.1f} s]"
    )
    typer.echo(
        f"objective: the time plus a control-rate regularisation of {sol.regularisation_s:.2g} s "
        f"({100 * sol.regularisation_s / sol.bound_s:.2g} % of the bound)"
    )
    if result.refined is not None:
        change = result.refinement_change
        typer.echo(
            f"mesh refinement: {result.refined.bound_s:.4f} s on "
            f"{result.refined_mesh.intervals} intervals"
            + ("" if change is None else f" (change {100 * change:.3g} %, limit 0.1 %)")
        )
    if result.guess_metrics is not None:
        cl = result.guess_metrics.get(metric)
        if cl is not None:
            typer.echo(
                f"closed loop of the same config: {cl:.4f} s ({cl / sol.bound_s:.3f}x the bound)"
            )
    typer.echo(f"binding: {result.binding_text() or 'none'}")
    rf = result.reflight
    if rf is not None:
        flown = "-" if rf.flown_time_s is None else f"{rf.flown_time_s:.2f} s"
        typer.echo(
            f"re-flown ({rf.feedback}, feedback at most {100 * rf.feedback_peak_weight:.3g} % "
            f"of the weight): {metric} {flown}"
        )
        for c in rf.checks:
            mark = "ok  " if c["ok"] else "FAIL"
            typer.echo(
                f"  {mark} {c['constraint']}: {c['limit']}; flown {fmt_value(c['flown'])} "
                f"(tolerance {c['tolerance']})"
            )


def _print_pareto(front: Any) -> None:
    typer.echo(f"{'sweep':<18}{'value':>8}{'bound [s]':>12}  converged  binding")
    for p in front.points:
        b = "-" if p.bound_s is None else f"{p.bound_s:.4f}"
        typer.echo(
            f"{p.sweep:<18}{p.value:>8g}{b:>12}  {'yes' if p.converged else 'NO ':<9}  {p.binding}"
        )
