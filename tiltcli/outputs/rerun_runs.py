"""Runs side by side in one rerun recording: a gust campaign's worst runs against its median
run, a tilt-rate sweep's rates against each other
(:func:`tiltcli.outputs.rerun_sink.log_comparison`: each run under ``/runs/<slug>/``, a
blueprint overlaying them).

The cost stays bounded for big campaigns: only :data:`CAMPAIGN_WORST` worst runs (the
ranking of ``summary.json`` ``worst_runs``, by peak altitude deviation) and the median run
are re-flown (deterministically, the same runs) and recorded, whatever the campaign's size;
a sweep records at most :data:`SWEEP_MAX_RATES` of its rates (evenly spread, the fastest
within the limits always among them).

Labels are those of the campaign and the report: ``run <index>`` (the index of
``runs.csv``, ``summary.json`` and ``--run-index``) with its role, and ``tilt rate <rate>
deg/s`` with the rate as the report prints it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from tiltcli.outputs import rerun_entities as RE

CAMPAIGN_WORST = 5
"""How many of a campaign's worst runs its recording holds (with the median run)."""
SWEEP_MAX_RATES = 10
"""The most rates a sweep's recording holds (one named colour each)."""
SWEEP_COLOR_ORDER = (
    "blue", "cyan", "green", "olive", "orange", "red", "pink", "purple", "brown", "grey"
)  # fmt: skip
"""The colours of a sweep's rates, slowest first."""


def campaign_selection(
    rows: Sequence[Mapping[str, Any]], summary: Mapping[str, Any], worst: int = CAMPAIGN_WORST
) -> list[tuple[int, str]]:
    """(run index, label) of the runs a campaign's recording holds: its median run first
    (the run whose peak altitude deviation is nearest the campaign's median, the worst runs
    left out where the campaign has others), then its worst runs in the order of
    ``summary["worst_runs"]``."""
    worst_runs = [int(r["run"]) for r in summary.get("worst_runs", [])][:worst]
    devs = {
        int(r["run"]): float(r["max_altitude_deviation_m"])
        for r in rows
        if r.get("max_altitude_deviation_m") is not None
    }
    if not devs:
        return [(i, f"run {i} (worst {k + 1})") for k, i in enumerate(worst_runs)]
    median = float(np.median(list(devs.values())))
    others = {i: d for i, d in devs.items() if i not in worst_runs} or devs
    mid = min(others, key=lambda i: (abs(others[i] - median), i))
    out = [(mid, f"run {mid} (median)")]
    out += [(i, f"run {i} (worst {k + 1})") for k, i in enumerate(worst_runs) if i != mid]
    return out


def log_campaign(
    spec: Any,
    rows: Sequence[Mapping[str, Any]],
    summary: Mapping[str, Any],
    config: Any,
    worst: int = CAMPAIGN_WORST,
    **sink: Any,
) -> Any:
    """Re-fly a campaign's median and worst runs (:func:`campaign_selection`) and log them
    as one recording (the worst run's side view and mode log shown); ``sink``: ``mode``,
    ``url``, ``save_path`` as for :func:`tiltcli.outputs.rerun_sink.log_comparison`.

    Returns
    -------
    tiltcli.outputs.rerun_sink.RerunResult
    """
    from tiltcli.sim import campaign as C

    chosen = campaign_selection(rows, summary, worst)
    result, _, _ = C.fly_indices(spec, [i for i, _ in chosen])
    tables = [result.table(k) for k in range(len(chosen))]
    colors = [RE.REFERENCE_COLOR, *RE.RUN_COLORS]
    shown = {
        "title": f"{config.aircraft.name}: gust campaign, worst runs against the median run",
        "colors": colors,
        "side": 1 if len(chosen) > 1 else 0,
        "note": f"{len(chosen) - 1} worst of {len(rows)} runs (by peak altitude deviation, as "
        "`summary.json` `worst_runs`) and the median run; re-fly one with "
        "`tiltcli gust ... --run-index K`.",
    }
    return _log(tables, [label for _, label in chosen], config, shown, sink)


def sweep_selection(rates_deg_s: Sequence[float], fastest: float | None = None) -> list[int]:
    """Indices of the rates a sweep's recording holds: all of them up to
    :data:`SWEEP_MAX_RATES`, else that many evenly spread, ``fastest`` (the fastest rate
    within the limits) among them."""
    n = len(rates_deg_s)
    if n <= SWEEP_MAX_RATES:
        return list(range(n))
    picked = {round(v) for v in np.linspace(0, n - 1, SWEEP_MAX_RATES)}
    if fastest is not None:
        best = int(np.argmin(np.abs(np.asarray(rates_deg_s, float) - fastest)))
        if best not in picked:
            picked.discard(min(picked - {0, n - 1}, key=lambda i: abs(i - best)))
            picked.add(best)
    return sorted(picked)


def sweep_label(rate_deg_s: float) -> str:
    """A rate's label: ``tilt rate <rate> deg/s``, the rate as the report's table prints it."""
    from tiltcli.outputs.report import fmt_value

    return f"tilt rate {fmt_value(float(rate_deg_s))} deg/s"


def log_sweep(sweep: Any, config: Any, **sink: Any) -> Any:
    """Log a tilt-rate sweep's runs (:func:`sweep_selection`) as one recording, coloured
    in :data:`SWEEP_COLOR_ORDER` from the slowest rate; the side view shows the fastest rate
    within the limits (or the slowest when none is); ``sink`` as for :func:`log_campaign`.

    Returns
    -------
    tiltcli.outputs.rerun_sink.RerunResult
    """
    rates = np.asarray(sweep.rates_deg_s, float)
    best = sweep.fastest_within_limits
    fastest = float(best["tilt_rate_deg_s"]) if isinstance(best, Mapping) else None
    idx = sweep_selection(rates.tolist(), fastest)
    tables = [sweep.result.table(k) for k in idx]
    by_name = dict(zip(RE.RUN_COLOR_HEX, RE.RUN_COLORS, strict=True))
    colors = [by_name[name] for name in SWEEP_COLOR_ORDER]
    side = idx.index(int(np.argmin(np.abs(rates - fastest)))) if fastest is not None else 0
    shown = {
        "title": f"{config.aircraft.name}: tilt-rate study",
        "colors": colors,
        "side": side,
        "note": f"{len(idx)} of {len(rates)} rates, slowest first; the side view flies "
        f"{sweep_label(rates[idx[side]])}.",
    }
    return _log(tables, [sweep_label(rates[k]) for k in idx], config, shown, sink)


def _log(
    tables: Sequence[Mapping[str, np.ndarray]],
    labels: list[str],
    config: Any,
    shown: dict[str, Any],
    sink: dict[str, Any],
) -> Any:
    """:func:`tiltcli.outputs.rerun_sink.log_comparison` with the config's geometry, the
    live corridor of the first run and the config for the wing's lift."""
    from tiltcli.outputs import rerun_sink
    from tiltcli.outputs.geometry import geometry_for_run
    from tiltcli.outputs.rerun_views import corridor_for_run

    drawing = {
        "geometry": geometry_for_run(config.model_dump(mode="json"), tables[0]),
        "corridor": corridor_for_run(config, tables[0]),
        "config": config,
    }
    return rerun_sink.log_comparison(tables, labels, **shown, **drawing, **sink)
