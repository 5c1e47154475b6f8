"""The decision chart of a fault map (``tiltcli fault --map``).

Failure time across (the airspeed at the failure along the top), one band per failed unit
down; each band holds one strip per reaction policy (continue, abort and, when flown,
auto), every cell coloured by its outcome: held, degraded, lost; the unfailed reference
run is the strip at the top, its altitude loss and pitch excursion written on it (every
cell reads against them). The conversion's start and end are dashed; each unit's decision
point (the airspeed below which aborting and above which continuing keeps the claims) is
a black tick on its band.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

COLOURS = {"held": "#2e9e4f", "degraded": "#f0a30a", "lost": "#c8102e"}
POLICY_ORDER = ("continue", "abort", "auto")
Style = dict[str, Any]


def _strips(rows: Sequence[Mapping[str, Any]], unit: str) -> list[str]:
    present = {r["policy"] for r in rows if r["unit"] == unit}
    return [p for p in POLICY_ORDER if p in present]


def plot_decision(
    rows: Sequence[Mapping[str, Any]],
    summary: Mapping[str, Any],
    title: str,
    png: Path,
    svg: Path | None = None,
) -> None:
    """Draw the chart of ``rows`` (faults.csv records) into ``png`` (and ``svg``)."""
    from tiltcli.outputs.mpl import agg, save_png_and_svg

    agg(pyplot=True)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch, Rectangle

    units = list(summary["units"])
    times = np.array(summary["failure_times_s"], float)
    step = float(times[1] - times[0]) if times.size > 1 else 0.5
    bands = [(u, _strips(rows, u)) for u in units]
    height = sum(len(s) for _, s in bands) + 0.6 * len(bands) + 1.6 * ("reference" in summary)
    fig, ax = plt.subplots(figsize=(12, 1.2 + 0.42 * height))
    y, ticks = 0.0, []
    cells = {(r["unit"], r["policy"], r["failure_time_s"]): r for r in rows}
    for unit, strips in reversed(bands):
        for policy in reversed(strips):
            for t in times:
                r = cells.get((unit, policy, float(t)))
                if r is not None:
                    cell: Style = {"facecolor": COLOURS[r["outcome"]], "edgecolor": "white"}
                    ax.add_patch(Rectangle((t - 0.5 * step, y), step, 0.9, lw=0.5, **cell))
            ticks.append((y + 0.45, f"{unit}: {policy}"))
            y += 1.0
        _decision_tick(ax, summary["units"][unit], times, y - len(strips), y)
        y += 0.6
    ref = summary.get("reference")
    if ref is not None:  # the unfailed run across the top, its losses written on it
        x0, width = times[0] - 0.5 * step, times[-1] - times[0] + step
        look: Style = {"facecolor": COLOURS.get(str(ref["outcome"]), "0.6"), "alpha": 0.45}
        ax.add_patch(Rectangle((x0, y), width, 0.9, edgecolor="white", **look))
        loss, pitch = ref.get("altitude_loss_m"), ref.get("max_pitch_deviation_deg")
        deviation = ref.get("max_altitude_deviation_m")
        text = (
            f"no failure: {ref['outcome']}, altitude loss {_num(loss)} m, pitch excursion "
            f"{_num(pitch)} deg, max altitude deviation {_num(deviation)} m"
        )
        ax.text(x0 + 0.3 * step, y + 0.45, text, va="center", fontsize=8)
        ticks.append((y + 0.45, "none: reference"))
        y += 1.6
    conv = summary["conversion"]
    for t in (conv["start_s"], conv["end_s"]):
        ax.axvline(t, color="0.3", linestyle="--", linewidth=1.0)
    ax.set_xlim(times[0] - step, times[-1] + step)
    ax.set_ylim(-0.3, y - 0.3)
    ax.set_yticks([at for at, _ in ticks], [label for _, label in ticks])
    ax.set_xlabel("failure time [s] (dashed: conversion start and end)", labelpad=2)
    top = ax.secondary_xaxis("top")
    at = times[:: max(1, len(times) // 12)]
    top.set_xticks(at, [f"{v:.0f}" for v in np.interp(at, conv["time_s"], conv["v_m_s"])])
    top.set_xlabel("airspeed at failure [m/s]")
    handles = [Patch(color=c, label=k) for k, c in COLOURS.items()]
    handles.append(Patch(facecolor="none", edgecolor="black", label="| decision point"))
    fig_h = fig.get_size_inches()[1]
    fig.legend(handles=handles, loc="lower center", ncol=4, frameon=False)
    ax.set_title(title, fontsize=10)
    fig.tight_layout(rect=(0.0, 0.45 / fig_h, 1.0, 1.0))
    save_png_and_svg(fig, png, svg, {"dpi": 110}, {})
    plt.close(fig)


def _num(v: Any) -> str:
    return "-" if v is None else f"{float(v):.2f}"


def _decision_tick(
    ax: Any, unit_summary: Mapping[str, Any], times: np.ndarray, y0: float, y1: float
) -> None:
    """A black tick where the unit's decision speed is met (at detection) on its band."""
    speed = unit_summary["decision_speed_m_s"]
    if speed is None or not math.isfinite(speed) or speed <= 0.0:
        return
    v_det = np.array(unit_summary["airspeed_at_detection_m_s"], float)
    order = np.argsort(v_det)
    t_cross = float(np.interp(speed, v_det[order], times[order]))
    ax.plot([t_cross, t_cross], [y0 - 0.1, y1 - 0.1], color="black", linewidth=2.5)
    at = {"xytext": (3, 0), "textcoords": "offset points", "fontsize": 8, "va": "bottom"}
    ax.annotate(f"{speed:.1f} m/s", (t_cross, y1 - 0.1), **at)


def plot_probability(
    cells: Sequence[Mapping[str, Any]],
    times: Sequence[float],
    title: str,
    png: Path,
) -> None:
    """P(held) per cell of a turbulence fault map (``probabilities.csv`` rows): failure
    time across, unit and policy (continue, abort and auto when flown) down, red (0) to
    green (1), the value printed in each cell."""
    from tiltcli.outputs.mpl import agg

    agg(pyplot=True)
    import matplotlib.pyplot as plt

    units = list(dict.fromkeys(c["unit"] for c in cells))
    present = {(c["unit"], c["policy"]) for c in cells}
    strips = [(u, p) for u in units for p in POLICY_ORDER if (u, p) in present]
    t = np.asarray(times, float)
    grid = np.full((len(strips), t.size), np.nan)
    index = {float(v): j for j, v in enumerate(t)}
    for c in cells:
        row = strips.index((c["unit"], c["policy"]))
        grid[row, index[float(c["failure_time_s"])]] = c["p_held"]
    fig, ax = plt.subplots(figsize=(12, 1.2 + 0.42 * len(strips)))
    step = float(t[1] - t[0]) if t.size > 1 else 0.5
    extent = (t[0] - 0.5 * step, t[-1] + 0.5 * step, len(strips) - 0.5, -0.5)
    im = ax.imshow(grid, aspect="auto", cmap="RdYlGn", vmin=0.0, vmax=1.0, extent=extent)
    for i in range(len(strips)):  # the value in every cell (1 and 0 as such, else .xx)
        for j in range(t.size):
            v = grid[i, j]
            if np.isfinite(v):
                label = f"{v:.0f}" if v in (0.0, 1.0) else f"{v:.2f}".lstrip("0")
                ax.text(t[j], i, label, ha="center", va="center", fontsize=6)
    ax.set_yticks(range(len(strips)), [f"{u}: {p}" for u, p in strips])
    ax.set_xlabel("failure time [s]")
    fig.colorbar(im, ax=ax, label="P(held)", pad=0.01)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
