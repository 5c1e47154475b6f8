"""``tiltcli tune-check``: Routh-Hurwitz stability of every gain set (Eq. 10) and Jury /
spectral-radius stability of the linearised sampled closed loop at every design point."""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path
from typing import Annotated, Any

import typer

from tiltcli.cli import common
from tiltcli.cli.common import (
    ALTITUDE_M,
    AltitudeOpt,
    ConfigOpt,
    OutOpt,
    OverwriteOpt,
    QuietOpt,
    RunOptions,
    SetOpt,
    TableFormat,
    TableFormatOpt,
    UsageError,
    named,
    opt,
)
from tiltcli.cli.common import fmt as _fmt

MAX_POLY_DEGREE = 50
"""Largest --poly degree: the exact Routh table takes about 3 s at degree 50 and grows
fast beyond (24 s at 60, over a minute at 80, measured on all-ones coefficients)."""


def _parse_poly(text: str) -> list[float]:
    """Coefficients highest power first, separated by commas and/or whitespace (both mean
    separate coefficients: "1 2 3" is s^2 + 2 s + 3, never the number 123)."""
    shown = text if len(text) <= 60 else text[:60] + f"... ({len(text)} characters)"
    tokens = [tok for tok in re.split(r"[,\s]+", text.strip()) if tok != ""]
    try:
        coeffs = [float(tok) for tok in tokens]
    except ValueError:
        raise UsageError(
            "--poly: expected numbers separated by commas or spaces, highest power "
            f"first (got {shown!r})"
        ) from None
    if not coeffs:
        raise UsageError("--poly: no coefficients given")
    if not all(math.isfinite(c) for c in coeffs):
        raise UsageError(f"--poly: coefficients must be finite (got {shown!r})")
    if len(coeffs) - 1 > MAX_POLY_DEGREE:
        raise UsageError(
            f"--poly: degree {len(coeffs) - 1} is above the limit of "
            f"{MAX_POLY_DEGREE} (the exact Routh table grows too fast beyond it)"
        )
    return coeffs


def _gains_overrides(path: Path) -> list[str]:
    """--gains FILE: a TOML with [control.gains.helicopter], [control.gains.aeroplane] and/or
    [[control.design_points]] (or the same tables without the 'control.' prefix)."""
    if not path.is_file():
        raise UsageError(f"--gains {path}: file not found")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"--gains {path}: malformed TOML: {exc}") from None
    data = data.get("control", data)
    unknown = set(data) - {"gains", "design_points"}
    if unknown:
        raise UsageError(
            f"--gains {path}: unknown tables {sorted(unknown)} (expected gains, design_points)"
        )
    out = [
        f"control.gains.{mode}.{key}={json.dumps(value)}"
        for mode, table in data.get("gains", {}).items()
        for key, value in table.items()
    ]
    if "design_points" in data:
        items = [
            "{" + ", ".join(f"{k} = {json.dumps(v)}" for k, v in item.items()) + "}"
            for item in data["design_points"]
        ]
        out.append("control.design_points=[" + ", ".join(items) + "]")
    return out


def _check_poly(poly: str, format_: TableFormat, quiet: bool = False) -> None:
    """--poly: the Routh array of one polynomial in s; always exits (0 stable, 1 not, 2 bad)."""
    from tiltcli.controllers.routh import RouthError
    from tiltcli.sim import tunecheck as T

    coeffs = _parse_poly(poly)
    scaled = [c / coeffs[0] for c in coeffs] if coeffs[0] != 0.0 else coeffs
    if not all(math.isfinite(c) for c in scaled):
        raise UsageError(
            "--poly: the coefficients span too many decades (divided by the leading "
            "one they overflow): rescale them"
        )
    try:
        entry, text = T.poly_entry(coeffs)
    except RouthError as exc:
        raise UsageError(f"--poly: {exc}") from None
    if format_ is TableFormat.json:
        common.print_json([entry])  # strict JSON: an infinite time constant is null
    else:
        if not quiet:
            typer.echo(text)
        verdict = "stable" if entry["stable"] else ("marginal" if entry["marginal"] else "UNSTABLE")
        typer.echo(
            f"{entry['sign_changes']} root(s) in the right half plane, "
            f"{entry['imaginary_axis_roots']} on the imaginary axis: {verdict}"
        )
    raise typer.Exit(0 if entry["stable"] else 1)


@common.guarded
def tune_check(
    config: ConfigOpt = None,
    set_: SetOpt = None,
    gains: Annotated[
        Path | None,
        opt(
            "--gains",
            "FILE",
            "TOML with gain sets to check instead of the shipped ones: "
            "[control.gains.helicopter], [control.gains.aeroplane], [[control.design_points]].",
            dir_okay=False,
        ),
    ] = None,
    poly: Annotated[
        str | None,
        opt(
            "--poly",
            "COEFFS",
            'Check one polynomial, coefficients highest power first, e.g. "1,2,3,4"; prints '
            "its Routh array.",
        ),
    ] = None,
    format_: TableFormatOpt = TableFormat.table,
    altitude_m: AltitudeOpt = ALTITUDE_M,
    ideal_only: Annotated[bool, named("--ideal-only", "Skip the linearised closed loop.")] = False,
    out: OutOpt = None,
    overwrite: OverwriteOpt = False,
    report: Annotated[
        bool,
        named(
            "--report",
            "Also write a run directory (tune-check.json, metrics.json, poles.png/.svg) "
            "and build report.html in it.",
        ),
    ] = False,
    quiet: QuietOpt = False,
    verbose: common.VerboseOpt = False,
) -> None:
    """Routh-Hurwitz stability (paper 5.10) of the ideal error dynamics of Eq. 10 for every
    loop and gain set, and of the nonlinear model's sampled closed loop linearised about trim
    at every design point: spectral radius of its transition matrix and, independently, the
    Jury test of its characteristic polynomial (both must say stable); -q prints only the
    verdict line of --poly, or the run directory of --out / --report.

    Exit codes: 0 everything is stable, 1 something is not, 2 bad input."""
    from tiltcli.app.corridor import check_altitude
    from tiltcli.app.tune import tune_check as check
    from tiltcli.config import load
    from tiltcli.physics.trim import TrimError

    if poly is not None and (out is not None or report):
        raise UsageError("--out/--report apply to the gain schedule, not to --poly")
    if poly is not None:
        _check_poly(poly, format_, quiet)
    check_altitude(altitude_m)
    overrides = list(set_ or []) + (_gains_overrides(gains) if gains is not None else [])
    cfg, _ = load(config, None, overrides)
    try:
        res = check(cfg, altitude_m, ideal_only=ideal_only)
    except TrimError as exc:
        raise UsageError(f"cannot linearise: {exc}") from None
    path = None
    if out is not None or report:
        with common.open_run_dir(RunOptions(None, [], out, overwrite), "tune-check") as rd:
            res.write(rd, cfg)
        path = rd.path
        common.finish(path, report, False)
    entries = res.entries
    if format_ is TableFormat.json:
        # the entries; with a run directory written, {"run_directory": ..., "entries": ...}
        common.print_json(
            entries if path is None else {"run_directory": str(path), "entries": entries}
        )
    elif quiet:
        if path is not None:
            typer.echo(str(path))
    else:
        _print_tables(entries, cfg.aircraft.name, verbose)
        if path is not None:
            typer.echo(f"run directory: {path}")
    raise typer.Exit(res.exit_code)


def _short_condition(e: dict[str, Any]) -> str:
    g = e["gains"]
    if e["loop"] == "speed":
        return f"Kp={_fmt(g['kp'], 3)}, Ki={_fmt(g['ki'], 3)} > 0"
    return f"KdKp={_fmt(g['kd'] * g['kp'], 3)} > Ki={_fmt(g['ki'], 3)}"


def _verdict(e: dict[str, Any]) -> str:
    if e["kind"] == "closed-loop" and not e["verdicts_agree"]:
        return "[bold red]DISAGREE[/bold red]"
    if e["stable"]:
        return "[green]stable[/green]"
    return "[yellow]marginal[/yellow]" if e.get("marginal") else "[red]UNSTABLE[/red]"


def _jury_cell(e: dict[str, Any]) -> str:
    result = e["jury"]
    if result["verdict"] == "stable":
        return "stable"
    if result["verdict"] == "unstable":
        count = result["roots_outside_unit_circle"]
        return "UNSTABLE" + ("" if count is None else f" ({count} outside)")
    return "[yellow]inconclusive[/yellow]"


def _print_tables(entries: list[dict[str, Any]], aircraft: str, verbose: bool = False) -> None:
    from rich.console import Console
    from rich.markup import escape

    from tiltcli.cli.tables import keep_whole, new_table

    console = Console()
    ideal = new_table(
        f"{aircraft}: ideal error dynamics (Eq. 10)",
        *("gain set", "loop", "Routh condition", "verdict", "min zeta", "slowest tau [s]"),
        right=("min zeta", "slowest tau [s]"),
    )
    for e in (e for e in entries if e["kind"] == "ideal"):
        name = e["design_point"]["name"]
        if not e["active"]:
            ideal.add_row(name, e["loop"], "not flown (Table 2: N/A)", "[dim]n/a[/dim]", "-", "-")
            continue
        ideal.add_row(
            name,
            e["loop"],
            _short_condition(e),
            _verdict(e),
            _fmt(e["min_damping"], 3),
            _fmt(e["slowest_time_constant_s"], 3),
        )
    console.print(keep_whole(ideal))
    closed = [e for e in entries if e["kind"] == "closed-loop"]
    if not closed:
        return
    numbers = ("tilt", "speed [m/s]", "flown at [m/s]", "max |z|", "min zeta")
    cl = new_table(
        "linearised closed loop about trim (sampled control law + RK4 plant)",
        *("design point", *numbers[:4], "verdict", "min zeta", "slowest tau [s]"),
        right=(*numbers, "slowest tau [s]"),
    )
    for e in closed:
        dp = e["design_point"]
        flown = dp.get("flown_speed_m_s")
        cl.add_row(
            dp["name"],
            _fmt(dp["tilt_deg"]),
            _fmt(dp["speed_m_s"], 4),
            "-" if flown is None else _fmt(flown, 3),
            f"{e['spectral_radius']:.8f}",
            _verdict(e) if e["stable"] or not e["verdicts_agree"] else _jury_cell(e),
            _fmt(e["min_damping"], 3),
            _fmt(e["slowest_time_constant_s"], 3),
        )
    console.print(keep_whole(cl))
    _print_margins(console, entries)
    for e in closed:
        if not e["verdicts_agree"]:
            console.print(
                f"[bold red]{escape(e['design_point']['name'])}: {escape(e['agreement'])}"
            )
    for e in closed:
        for mode in e.get("unstable_modes", []):
            states = ", ".join(
                f"{n} {p:.0%}" for n, p in zip(mode["states"], mode["participation"], strict=True)
            )
            console.print(
                f"[red]{escape(e['design_point']['name'])}: unstable mode |z| = "
                f"{mode['abs_z']:.6f}, in {escape(states)}[/red]"
            )
    for e in closed:
        dp = e["design_point"]
        nominal = dp.get("nominal_speed_m_s")
        if nominal is not None and nominal != dp["speed_m_s"]:
            console.print(
                f"  {escape(dp['name'])}: no level trim at the configured {nominal:g} m/s; "
                f"linearised at {dp['speed_m_s']:g} m/s, the nearest speed that trims"
            )
    console.print(
        "  flown at: the airspeed of the shipped conversion where its tilt passes the "
        "point's (forward points)"
    )
    for e in closed if verbose else []:
        aside = [k for k in e["excluded_states"] if k != "x_m"]
        if aside:
            console.print(
                f"  {e['design_point']['name']}: set aside (nothing depends on them): "
                f"{', '.join(aside)}"
            )
    worst = min(closed, key=lambda e: e["min_damping"])
    console.print(
        f"least damped design point: {worst['design_point']['name']} "
        f"(min damping {worst['min_damping']:.3f}, slowest time constant "
        f"{worst['slowest_time_constant_s']:.3g} s)"
    )


def _print_margins(console: Any, entries: list[dict[str, Any]]) -> None:
    """The loop margins of every design point (each loop broken at its controller output,
    the sampled loop as it flies: :mod:`tiltcli.sim.linear_model`)."""
    from tiltcli.cli.tables import keep_whole, new_table
    from tiltcli.sim.tunecheck import margin_rows

    rows = margin_rows(entries)
    if not rows:
        return
    numbers = ("GM [dB]", "GM down", "PM [deg]", "delay [s]", "w_gc [rad/s]")
    table = new_table(
        "loop margins, each loop broken at its controller output",
        *("design point", "loop", *numbers, "closed loop"),
        right=numbers,
    )
    previous = None
    for r in rows:
        name = r["design_point"].removeprefix("design point ")
        point = "" if name == previous else name
        previous = name
        if not r["active"]:
            table.add_row(point, r["loop"], *["-"] * 5, "[dim]n/a[/dim]")
            continue
        table.add_row(
            point,
            r["loop"],
            _fmt(r["gain_margin_db"], 3) if r["gain_margin_db"] is not None else "inf",
            _fmt(r["gain_reduction_margin"], 3),
            _fmt(r["phase_margin_deg"], 3),
            _fmt(r["delay_margin_s"], 3) if r["delay_margin_s"] is not None else "inf",
            _fmt(r["gain_crossover_rad_s"], 3),
            "[green]stable[/green]" if r["closed_loop_stable"] else "[red]UNSTABLE[/red]",
        )
    console.print(keep_whole(table))
    console.print(
        "  GM: gain increase margin (inf: none); GM down: the factor a conditionally stable "
        "loop may lose; PM at the gain crossover w_gc; delay: the pure delay it tolerates; "
        "n/a: the loop is not flown here"
    )
