"""The self-contained HTML report of one run directory, or a comparison of several.

A run directory (written by the simulations, see DESIGN.md) holds:

``run.json``
    identity: command, kind, mode, config hash, tiltcli version, ``created_utc``,
    aircraft name and the list of batch runs with their labels (required).
``config.toml``
    the fully resolved configuration, shown as escaped text.
``timeseries.csv``
    one row per control sample: ``run``, ``time_s``, states, commands, thrusts,
    references and ``mode`` (string); optional ``gust_*`` and ``est_*`` columns.
``metrics.json``
    the run's metrics (layout depends on ``kind``).
``corridor.json``
    optional: the safe conversion corridor, drawn under the flown path.

:func:`build_report` reads only these files; the result is byte-identical when
rebuilt from the same directory (the date shown is ``created_utc``, never the
build time). jinja2 and matplotlib are imported lazily.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tiltcli._version import __version__
from tiltcli.outputs.formats import unit_for
from tiltcli.outputs.geometry import geometry_for_run
from tiltcli.outputs.rundir import RunDirectory, RunDirError, read_run_dir

MAX_TRACES_IN_LEGEND = 10

ReportError = RunDirError
"""A run directory is missing or malformed, or the report cannot go where asked (one line)."""

# --------------------------------------------------------------------------------------
# Formatting and claims
# --------------------------------------------------------------------------------------


def fmt_value(value: Any) -> str:
    """A metric value as short text (5 significant digits, '—' for null)."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "NaN"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return f"{value:.5g}"
    if isinstance(value, list):
        if len(value) <= 6 and all(isinstance(v, int | float | str | None) for v in value):
            return "[" + ", ".join(fmt_value(v) for v in value) + "]"
        return f"list of {len(value)}"
    return str(value)


def flatten_metrics(metrics: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested metrics as ``{"altitude.rise_time_s": 3.2, ...}`` (insertion order kept)."""
    out: dict[str, Any] = {}
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten_metrics(value, prefix=f"{name}."))
        else:
            out[name] = value
    return out


def _lookup(metrics: Mapping[str, Any] | None, dotted: str) -> tuple[bool, Any]:
    """Whether ``metrics`` holds the dotted key at all, and its value (None if not)."""
    node: Any = metrics or {}
    for part in dotted.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return False, None
        node = node[part]
    return True, node


@dataclass(frozen=True)
class ClaimCell:
    """The outcome of a claim for one run: value text and pass / fail / n/a."""

    value: str
    status: str  # pass | fail | n/a


def _presented(claim: Any) -> tuple[str, str, str, str]:
    """(text, source, target, unit) of a claim of :mod:`tiltcli.sim.claims` as the report
    words it (the claim's own source line, split at its colon)."""
    where, sep, text = claim.source.partition(": ")
    if not sep:
        where, text = "—", claim.source
    source = where.replace("paper ", "paper §") if where.startswith("paper") else where
    source = "stretch" if where == "past the paper" else source  # the note's word
    unit = unit_for(claim.metric)
    unit = f" {unit}" if unit not in ("", "-") else ""
    if claim.op == "exists":
        target, unit = "has a value", ""
    else:
        target = f"{claim.op.replace('<=', '≤').replace('>=', '≥')} {claim.target:g}" + unit
    return text[:1].upper() + text[1:], source, target, unit


def _status_cell(metrics: Mapping[str, Any] | None) -> ClaimCell:
    status = metrics.get("status") if metrics else None
    if status is None:
        return ClaimCell("—", "n/a")
    reason = metrics.get("diverged_reason") if metrics else None
    text = str(status) + (f" ({reason})" if reason else "")
    return ClaimCell(text, "pass" if status == "ok" else "fail")


def claim_rows(run: RunDirectory) -> list[tuple[str, str, str, ClaimCell]]:
    """Claims for one run: (claim text, source, target, outcome) rows, the verdicts of
    :func:`tiltcli.sim.claims.judge` (the ones the printed table and the exit code give).

    Parameters
    ----------
    run
        A run directory of kind ``transition`` or ``step`` (others get no rows).

    Returns
    -------
    list of (text, source, target, ClaimCell)
    """
    from tiltcli.sim import claims as CL

    m = run.metrics
    if run.kind not in ("transition", "step"):
        return []
    direction = str(run.meta.get("direction") or "forward")
    rows = [("Run completed (no divergence)", "—", "status ok", _status_cell(m))]
    verdicts = CL.judge(m or {}, run.kind, direction)
    for claim, verdict in zip(CL.claims_of(m or {}, run.kind, direction), verdicts, strict=True):
        text, source, target, unit = _presented(claim)
        held, v = _lookup(m, claim.metric)
        v = None if isinstance(v, bool) or not isinstance(v, int | float) else float(v)
        status = "pass" if verdict["pass"] else "fail"
        if CL.metric_value(m or {}, claim.metric) is None and not held:
            cell = ClaimCell("—", "n/a")  # a run directory that does not hold the metric
        else:
            cell = ClaimCell("—" if v is None else f"{fmt_value(v)}{unit}", status)
        rows.append((text, source, target, cell))
    return rows


def comparison_rows(runs: Sequence[RunDirectory]) -> list[tuple[str, str, str, ClaimCell]]:
    """Claims that need two runs (:func:`tiltcli.sim.claims.compare_step_overshoot`): the
    helicopter altitude overshoot below the aeroplane's.

    Parameters
    ----------
    runs
        The compared run directories.

    Returns
    -------
    list of (text, source, target, ClaimCell)
        One row when there is a helicopter and an aeroplane step run, else none.
    """
    from tiltcli.sim import claims as CL

    heli = [r for r in runs if r.kind == "step" and r.meta.get("mode") == "helicopter"]
    plane = [r for r in runs if r.kind == "step" and r.meta.get("mode") == "aeroplane"]
    if not heli or not plane:
        return []
    verdict = CL.compare_step_overshoot(heli[0].metrics or {}, plane[0].metrics or {})
    h, a = verdict["helicopter"], verdict["aeroplane"]
    if verdict["pass"] is None:
        cell = ClaimCell("—", "n/a")
    else:
        cell = ClaimCell(
            f"{fmt_value(h)} % vs {fmt_value(a)} % ({heli[0].name} vs {plane[0].name})",
            "pass" if verdict["pass"] else "fail",
        )
    where, _, text = CL.OVERSHOOT_COMPARISON.partition(": ")
    source = where.replace("paper ", "paper §")
    return [(text[:1].upper() + text[1:], source, "overshoot heli < aeroplane", cell)]


# --------------------------------------------------------------------------------------
# Building
# --------------------------------------------------------------------------------------


def _traces(runs: Sequence[RunDirectory], names: Sequence[str] | None = None) -> list[Any]:
    from tiltcli.outputs.plots import RUN_COLORS, Trace

    names = list(names) if names is not None else [r.name for r in runs]
    pairs: list[tuple[str, dict[str, np.ndarray], int]] = []
    for k, run in enumerate(runs):
        batch = run.batch_runs()
        for _, label, cols in batch:
            alone = names[k] if len(batch) == 1 else f"{names[k]}: {label}"
            pairs.append((label if len(runs) == 1 else alone, cols, k))
    many = len(pairs) > MAX_TRACES_IN_LEGEND
    group_sizes = [sum(1 for _, _, g in pairs if g == k) for k in range(len(runs))]
    traces = []
    for i, (name, cols, k) in enumerate(pairs):
        if many:  # a Monte Carlo batch: one legend entry and one colour per run directory
            group = names[k] if len(runs) > 1 else "all runs"
            name = f"{group} ({group_sizes[k]} runs)" if group_sizes[k] > 1 else names[k]
        cols = dict(cols)
        if "w_m_s" in cols and cols["w_m_s"].dtype.kind == "f":
            cols["climb_m_s"] = -cols["w_m_s"]
        look = {"linewidth": 0.7, "alpha": 0.35} if many else {"linewidth": 1.4, "alpha": 1.0}
        color = RUN_COLORS[(k if many else i) % len(RUN_COLORS)]
        in_legend = not many or i == 0 or pairs[i - 1][2] != k
        traces.append(Trace(label=name, color=color, columns=cols, in_legend=in_legend, **look))
    return traces


def _plots(
    runs: Sequence[RunDirectory], names: Sequence[str] | None = None
) -> tuple[list[Any], list[str], str]:
    """The figures, the flight modes shaded in them and a note on whose bands they are."""
    from tiltcli.outputs import plots

    traces = _traces(runs, names)
    out: list[Any] = []
    spans: list[tuple[float, float, str]] = []
    note = ""
    if traces:
        first = traces[0]
        if all("mode" in tr.columns for tr in traces):
            per_trace = [
                plots.mode_spans(tr.columns["time_s"], tr.columns["mode"]) for tr in traces
            ]
            sequences = {tuple(m for _, _, m in sp) for sp in per_trace}
            if len(sequences) == 1:
                spans = per_trace[0]
                if len(traces) > 1 and len({tuple(sp) for sp in per_trace}) > 1:
                    note = f"(bands of {first.label})"
            else:
                note = "The runs fly different mode sequences: no mode bands are shaded."
        out.extend(plots.time_plots(traces, spans))
    corridor = next((r.corridor for r in runs if r.corridor is not None), None)
    figures = [plots.corridor_plot(corridor, traces) if corridor is not None else None]
    single = traces[0] if len(runs) == 1 and traces else None
    if single is not None and runs[0].kind == "transition":
        from tiltcli.outputs.corridor_plot import flown_path_plot  # the flown path (issue 15)

        if corridor is None:
            figures.append(flown_path_plot(runs[0], single.columns))
        geometry = geometry_for_run(runs[0].config(), single.columns)
        times = _snapshot_times(single.columns)
        figures.append(plots.aircraft_snapshots_plot(single, times, geometry))
    if single is not None:  # estimate against truth, 3-sigma band (issue 30)
        figures.append(plots.estimate_band_plot(single.columns, single.label))
    out += [p for p in figures if p is not None] + _figure_files(runs)
    modes = list(dict.fromkeys(m for _, _, m in spans))
    return out, modes, note


FIGURE_FILES = (
    ("corridor.png", "Conversion corridor (written by tiltcli corridor)"),
    ("sweep.png", "Tilt-rate study (written by tiltcli sweep tilt-rate)"),
    ("campaign.png", "Gust campaign: distribution and exceedance curves (written by tiltcli gust)"),
    ("poles.png", "Closed-loop poles of every gain set and design point (tiltcli tune-check)"),
    ("decision.png", "Single failures: outcome of continue and abort (tiltcli fault --map)"),
)


def _figure_files(runs: Sequence[RunDirectory]) -> list[Any]:
    """Figures a command left in its run directory, inlined as PNG (a single run only:
    they do not overlay)."""
    from tiltcli.outputs.plots import png_plot

    if len(runs) != 1:
        return []
    files = [(runs[0].path / name, title) for name, title in FIGURE_FILES]
    return [
        png_plot(f"{p.stem}-figure", title, p.read_bytes()) for p, title in files if p.is_file()
    ]


def _snapshot_times(cols: Mapping[str, np.ndarray]) -> list[float]:
    """Five instants: start, three during the transition (or the run) and the end."""
    t = np.asarray(cols["time_s"], dtype=np.float64)
    t0, t1 = float(t[0]), float(t[-1])
    mode = cols.get("mode")
    if mode is not None:
        in_tr = np.flatnonzero(np.asarray(mode).astype(str) == "transition")
        if in_tr.size >= 2:
            a, b = float(t[in_tr[0]]), float(t[in_tr[-1]])
            return [t0, a + 0.25 * (b - a), a + 0.5 * (b - a), a + 0.75 * (b - a), t1]
    return [float(x) for x in np.linspace(t0, t1, 5)]


def _metrics_table(runs: Sequence[RunDirectory]) -> list[tuple[str, str, list[str]]]:
    """(metric, unit, value per run); a campaign's per-metric statistics are left to its
    own table (:func:`campaign_stats`)."""
    flat = [flatten_metrics(r.metrics) if r.metrics else {} for r in runs]
    for f, r in zip(flat, runs, strict=True):
        if campaign_stats(r) is not None:  # shown in the campaign's tables
            for k in [k for k in f if k.startswith(("metrics.", "p_"))]:
                del f[k]
        if _margin_source(r):  # shown in the margins table
            for k in [k for k in f if ".margins." in k or r.kind == "linearise"]:
                del f[k]
    keys = list(dict.fromkeys(k for f in flat for k in f))
    return [
        (k, unit_for(k) or "", [fmt_value(f.get(k)) if k in f else "" for f in flat]) for k in keys
    ]


def display_names(runs: Sequence[RunDirectory], labels: Sequence[str] | None = None) -> list[str]:
    """The name each run goes by in a report: the label given (``tiltcli report
    --label``), else the run's own (``run.json`` ``label``, from the command's
    ``--label`` or its ``--set`` values), else its directory name; names two runs share
    get their directory name added."""
    given = list(labels or [])
    names = []
    for k, r in enumerate(runs):
        own = r.meta.get("label")
        name = given[k] if k < len(given) and given[k] else own if isinstance(own, str) else ""
        names.append(name.strip() or r.name)
    return [
        f"{n} ({r.name})" if names.count(n) > 1 and n != r.name else n
        for n, r in zip(names, runs, strict=True)
    ]


def _claims_table(runs: Sequence[RunDirectory]) -> list[dict[str, Any]]:
    per_run = [claim_rows(r) for r in runs]
    order: dict[str, tuple[str, str]] = {}
    for rows in per_run:
        for text, source, target, _ in rows:
            order.setdefault(text, (source, target))
    table = []
    for text, (source, target) in order.items():
        none = ClaimCell("", "none")
        cells = [next((c for t, _, _, c in rows if t == text), none) for rows in per_run]
        table.append({"text": text, "source": source, "target": target, "cells": cells})
    return table


MARGIN_GUIDE_DB = 6.0
MARGIN_GUIDE_DEG = 45.0
"""Margins under these are shaded in the report: the usual flight-control guideline
values (MIL-F-9490D: 6 dB gain and 45 deg phase margin), a reading aid, not a claim."""


def _read_extra(run: RunDirectory, name: str) -> Any:
    """A JSON file of the run directory, or None when absent or unreadable."""
    import json

    path = run.path / name
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None


def _margin_source(run: RunDirectory) -> list[dict[str, Any]]:
    """Flat margin rows (design point, tilt, speed, loop, margins) of a tune-check run
    (tune-check.json) or a linearise run (metrics.json at linear-model.json's condition)."""
    entries = _read_extra(run, "tune-check.json")
    if isinstance(entries, list):
        from tiltcli.sim.tunecheck import margin_rows

        try:
            return margin_rows(entries)
        except (KeyError, TypeError):
            return []
    model = _read_extra(run, "linear-model.json")
    if run.kind != "linearise" or not isinstance(model, dict) or not run.metrics:
        return []
    cond = model.get("condition") or {}
    name = f"{fmt_value(cond.get('speed_m_s'))} m/s, tilt {fmt_value(cond.get('tilt_deg'))} deg"
    return [
        {
            "design_point": name,
            "tilt_deg": cond.get("tilt_deg"),
            "speed_m_s": cond.get("speed_m_s"),
            "loop": loop,
            **m,
        }
        for loop, m in run.metrics.items()
        if isinstance(m, Mapping)
    ]


MARGIN_COLUMNS = (
    ("design point", ""),
    ("tilt [deg]", "tilt_deg"),
    ("speed [m/s]", "speed_m_s"),
    ("loop", ""),
    ("gain margin [dB]", "gain_margin_db"),
    ("gain reduction margin [-]", "gain_reduction_margin"),
    ("phase margin [deg]", "phase_margin_deg"),
    ("delay margin [s]", "delay_margin_s"),
    ("gain crossover [rad/s]", "gain_crossover_rad_s"),
    ("closed loop", ""),
)
"""Header (with unit) and key of the report's loop-margin table."""


def margin_table(run: RunDirectory) -> list[dict[str, Any]]:
    """The loop margins of a run directory, one row per design point and loop: cells as
    text, ``low`` when a flown loop's margin is under :data:`MARGIN_GUIDE_DB` /
    :data:`MARGIN_GUIDE_DEG`, ``inactive`` when the loop is not flown there."""
    rows = []
    previous = None
    for r in _margin_source(run):
        point = str(r.get("design_point", "")).removeprefix("design point ")
        active = bool(r.get("active", True))
        gm, pm = r.get("gain_margin_db"), r.get("phase_margin_deg")
        low = active and (
            (isinstance(gm, int | float) and gm < MARGIN_GUIDE_DB)
            or (isinstance(pm, int | float) and pm < MARGIN_GUIDE_DEG)
        )
        cells = [point if point != previous else "", fmt_value(r.get("tilt_deg"))]
        cells += [fmt_value(r.get("speed_m_s")), str(r.get("loop", ""))]
        for _, key in MARGIN_COLUMNS[4:9]:
            value = r.get(key)
            none = "∞" if key in ("gain_margin_db", "delay_margin_s") else "—"
            cells.append(("—" if not active else none) if value is None else fmt_value(value))
        stable = r.get("closed_loop_stable")
        cells.append("not flown" if not active else ("stable" if stable else "UNSTABLE"))
        previous = point
        rows.append({"cells": cells, "low": low, "inactive": not active, "stable": stable})
    return rows


def campaign_stats(run: RunDirectory) -> dict[str, Any] | None:
    """The outcome statistics of a gust campaign (summary.json): per metric its unit,
    mean, std, p5, p50, p95, max and count; the probabilities with their 95 % intervals."""
    summary = _read_extra(run, "summary.json")
    if not isinstance(summary, dict) or not isinstance(summary.get("metrics"), dict):
        return None
    rows = []
    for key, d in summary["metrics"].items():
        if isinstance(d, Mapping):
            values = [fmt_value(d.get(c)) for c in ("mean", "std", "p05", "p50", "p95", "max")]
            rows.append((key, unit_for(key) or "-", values, fmt_value(d.get("count"))))
    probs = []
    for key, text in (
        ("p_fails", "failed its limits (the campaign verdict: any row below)"),
        ("p_exceed_altitude_10m", "altitude deviation over 10 m, or diverged"),
        ("p_thrust_held", "a thrust group held at its limit (demand clipped)"),
        ("p_left_corridor", "left the conversion corridor"),
        ("p_diverged", "diverged"),
    ):
        p, ci = summary.get(key), summary.get(key + "_ci95")
        if isinstance(p, int | float):
            interval = (
                f"{100 * ci[0]:.1f}–{100 * ci[1]:.1f} %"
                if isinstance(ci, list) and len(ci) == 2 and None not in ci
                else "—"
            )
            probs.append((text, f"{100 * p:.1f} %", interval))
    return {"rows": rows, "probabilities": probs, "runs": summary.get("runs")}


def sweep_table(run: RunDirectory) -> dict[str, Any] | None:
    """The tilt-rate study of a sweep run (sweep.json): headers with units, rows as text,
    and the fastest rate within the limits."""
    data = _read_extra(run, "sweep.json")
    if not isinstance(data, dict) or not isinstance(data.get("rows"), list):
        return None
    from tiltcli.outputs.formats import readable_header
    from tiltcli.sim.columns import SWEEP_COLUMNS

    rows = [
        {"cells": [fmt_value(r.get(c)) for c in SWEEP_COLUMNS], "ok": bool(r.get("within_limits"))}
        for r in data["rows"]
        if isinstance(r, Mapping)
    ]
    best = data.get("fastest_within_limits")
    note = (
        "no tilt rate converts within the limits"
        if not isinstance(best, Mapping)
        else f"fastest conversion within the limits: {fmt_value(best.get('tilt_rate_deg_s'))} "
        f"deg/s, {fmt_value(best.get('transition_time_s'))} s"
    )
    header = [readable_header(c) for c in SWEEP_COLUMNS]
    return {"header": header, "rows": rows, "note": note}


def _identity(run: RunDirectory) -> list[tuple[str, str]]:
    m = run.meta
    labels = run.batch_labels()
    return [
        ("run directory", run.name),
        ("label", str(m.get("label") or "—")),
        ("command", str(m.get("command", "—"))),
        ("kind", str(m.get("kind") or "—")),
        ("mode", str(m.get("mode") or "—")),
        ("aircraft", str(m.get("aircraft_name", "—"))),
        ("config hash", str(m.get("config_hash", "—"))),
        ("tiltcli version", str(m.get("tiltcli_version", "—"))),
        ("created (UTC)", str(m.get("created_utc", "—"))),
        ("batch runs", ", ".join(f"{k}: {v}" for k, v in labels.items()) or "—"),
    ]


def _default_out(run_dirs: Sequence[Path]) -> Path:
    if len(run_dirs) == 1:
        return Path(run_dirs[0]) / "report.html"
    return Path(run_dirs[0]).resolve().parent / "comparison-report.html"


def render_html(runs: Sequence[RunDirectory], labels: Sequence[str] | None = None) -> str:
    """The report HTML for already loaded run directories (see :func:`build_report`)."""
    from jinja2 import Environment, PackageLoader, select_autoescape
    from markupsafe import Markup

    from tiltcli.outputs.plots import MODE_COLORS

    env = Environment(
        loader=PackageLoader("tiltcli", "outputs/templates"),
        autoescape=select_autoescape(("html", "j2")),
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    template = env.get_template("report.html.j2")
    names = display_names(runs, labels)
    figures, band_modes, band_note = _plots(runs, names)
    plots = [
        {**vars(p), "svg": Markup(p.content) if p.fmt == "svg" else None}
        | {"png": p.content if p.fmt == "png" else None}
        for p in figures
    ]
    claims = _claims_table(runs)
    identities = [_identity(r) for r in runs]
    identity_rows = [
        (label, [ident[i][1] for ident in identities]) for i, (label, _) in enumerate(identities[0])
    ]
    first = runs[0].meta
    if len(runs) == 1:
        kind = runs[0].kind or "run"
        mode = first.get("mode")
        what = f"{kind} ({mode} mode)" if kind == "step" and mode else kind
        title = f"tiltcli report — {what}"
    else:
        title = f"tiltcli comparison — {len(runs)} runs"
    return template.render(
        title=title,
        aircraft=str(first.get("aircraft_name", "")),
        runs=[
            {"name": n, "config": r.config_text, "kind": r.kind}
            for n, r in zip(names, runs, strict=True)
        ],
        run_names=names,
        margins=[(n, margin_table(r)) for n, r in zip(names, runs, strict=True)],
        margin_columns=[c for c, _ in MARGIN_COLUMNS],
        margin_guide=(MARGIN_GUIDE_DB, MARGIN_GUIDE_DEG),
        campaigns=[(n, campaign_stats(r)) for n, r in zip(names, runs, strict=True)],
        sweeps=[(n, sweep_table(r)) for n, r in zip(names, runs, strict=True)],
        own_tables=any(
            sweep_table(r) is not None or campaign_stats(r) is not None or _margin_source(r)
            for r in runs
        ),
        identity_rows=identity_rows,
        claims=claims,
        claim_counts={
            status.replace("/", ""): sum(c.status == status for row in claims for c in row["cells"])
            for status in ("pass", "fail", "n/a")
        },
        comparison=comparison_rows(runs) if len(runs) > 1 else [],
        metrics=_metrics_table(runs),
        plots=plots,
        mode_legend=[(m, MODE_COLORS.get(m, "#eeeeee")) for m in band_modes],
        band_note=band_note,
        version=__version__,
    )


REPORT_MARK = '<meta name="generator" content="tiltcli '
"""What every report tiltcli writes carries near its top (the template's generator tag)."""


def is_tiltcli_report(path: Path) -> bool:
    """Whether the file ``path`` is an HTML report tiltcli wrote: only those may be
    replaced by a new one (never a file of the user's, whatever its name)."""
    try:
        with open(path, "rb") as f:
            head = f.read(4096).decode("utf-8", errors="replace")
    except OSError:
        return False
    return head.lstrip().lower().startswith("<!doctype html>") and REPORT_MARK in head


def _check_report_target(out: Path, runs: Sequence[RunDirectory], corridor: Path | None) -> None:
    """Refuse an output that is a folder, has no folder, is a file the report reads, or
    exists and is not a report tiltcli wrote (see :func:`is_tiltcli_report`)."""
    if out.exists() and out.is_dir():
        raise ReportError(f"output {out} is a directory")
    if not out.parent.is_dir():
        raise ReportError(f"output folder {out.parent} does not exist")
    if not out.exists():
        return
    if not is_tiltcli_report(out):
        raise ReportError(
            f"output {out} exists and is not a report tiltcli wrote: not replaced (give "
            "another --html, or move it away)"
        )
    target = out.resolve()
    inputs = {corridor.resolve()} if corridor is not None else set()
    for run in runs:
        folder = run.path.resolve()
        if target.parent == folder and target.suffix != ".html":
            raise ReportError(f"output {out} is a file of run directory {run.path}: not replaced")
    if target in inputs:
        raise ReportError(f"output {out} is the corridor file the report reads: not replaced")


def build_report(
    run_dirs: list[Path],
    out_path: Path | None = None,
    *,
    corridor: Path | None = None,
    labels: Sequence[str] | None = None,
) -> Path:
    """Build one self-contained ``report.html`` from one or several run directories.

    Parameters
    ----------
    run_dirs
        Run directories. One: its report. Several: one comparison report with the
        series overlaid (one colour per run) and the metrics side by side.
    out_path
        Output file. Default ``<run_dir>/report.html`` for one run, else
        ``<parent of the first run dir>/comparison-report.html``.
    corridor
        A ``corridor.json`` to draw instead of the one in the (first) run directory.
    labels
        The name of each run in the report, in order (default: :func:`display_names`).

    Returns
    -------
    pathlib.Path
        The file written (atomically: nothing half-written on error).

    Raises
    ------
    ReportError
        No run directory given, or one is missing or malformed.
    """
    if not run_dirs:
        raise ReportError("no run directory given")
    runs = [
        read_run_dir(Path(d), corridor_path=corridor if i == 0 else None)
        for i, d in enumerate(run_dirs)
    ]
    out = Path(out_path) if out_path is not None else _default_out(run_dirs)
    _check_report_target(out, runs, corridor)
    if labels is not None and len(labels) > len(runs):
        raise ReportError(f"{len(labels)} labels given for {len(runs)} run directories")
    html = render_html(runs, labels)
    fd, tmp = tempfile.mkstemp(prefix=".report-", suffix=".html", dir=out.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(html)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out
