"""Figure of a gust campaign: the distribution of the altitude deviation against the paper's
10 m bound, and exceedance curves, P(metric > x) against x, of the altitude deviation, the
pitch deviation and the peak thrust ratio with their limits marked."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

ALTITUDE_LIMIT_M = 10.0
"""The paper's altitude bound (section 7), marked on the altitude panels."""
THRUST_LIMIT = 1.0
"""Peak thrust ratio at the group limit."""


def _values(rows: Sequence[dict[str, Any]], *keys: str) -> np.ndarray:
    """The largest of ``keys`` per run; a run without a finite value (diverged) is +inf:
    it exceeds every x."""
    out = []
    for r in rows:
        vals = [r.get(k) for k in keys]
        nums = [float(v) for v in vals if isinstance(v, int | float) and np.isfinite(v)]
        bad = r.get("status") not in (None, "ok") or not nums
        out.append(np.inf if bad else max(nums))
    return np.array(out, float)


def exceedance(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The empirical exceedance P(X > x) at the sorted finite values x_i, as the left
    limits p_i = #(X >= x_i) / N: P(X > x) = p_i on (x_{i-1}, x_i) (a step drawn
    ``where="pre"``); the last point is (max, share of runs at the max). An infinite
    value (a diverged run) exceeds every x, keeping P above 0 past the largest x.

    Returns
    -------
    (x, p) : arrays of equal length
    """
    n = values.size
    finite = np.sort(values[np.isfinite(values)])
    if n == 0 or finite.size == 0:
        return np.array([]), np.array([])
    p = np.array([np.count_nonzero(values >= x) for x in finite], float) / n
    return finite, p


def _exceedance_panel(ax: Any, values: np.ndarray, xlabel: str, limit: float | None) -> None:
    x, p = exceedance(values)
    n = values.size
    if x.size:
        ax.step(x, p, where="pre", color="#1f5fa8", lw=1.4)
        ax.plot(x[-1], p[-1], "o", ms=3, color="#1f5fa8")
    ax.set_yscale("log")
    ax.set_ylim(0.5 / n, 1.3)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("P(> x) [-]")
    if limit is not None:
        share = float(np.count_nonzero(values > limit)) / n
        ax.axvline(limit, color="#b03a2e", ls="--", lw=1.2, label=f"limit {limit:g}")
        ax.legend(
            fontsize=8,
            loc="upper right",
            title=f"P(> {limit:g}) = {100 * share:.1f} %",
            title_fontsize=8,
        )


def _held_note(summary: dict[str, Any]) -> str:
    """The runs held at a limit, as the summary counts them (a thrust ratio never passes
    1: a group held at its limit, the power's or zero, is what fails)."""
    held, power = summary.get("p_thrust_held"), summary.get("p_power_limited")
    lines = []
    if held is not None:
        lines.append(f"held at a limit (upper, power or zero): {100 * held:.1f} % of runs")
    if power is not None:
        lines.append(f"of which power-limited: {100 * power:.1f} % of runs")
    return "\n".join(lines)


def plot_campaign(
    rows: Sequence[dict[str, Any]], summary: dict[str, Any], title: str, png: Path, svg: Path
) -> None:
    """Histogram of the max altitude deviation with the 10 m bound and the exceedance
    probability (95 % interval); exceedance curves of the max altitude deviation, the
    max pitch deviation and the peak thrust ratio max(F1/F1max, F2/F2max), each on a log
    axis down to one run in N (the lowest step) (a diverged run counts as exceeding every x)."""
    from tiltcli.outputs.mpl import figure, save

    alt = _values(rows, "max_altitude_deviation_m")
    pitch = _values(rows, "max_pitch_deviation_deg")
    thrust = _values(rows, "peak_f1_ratio", "peak_f2_ratio")
    diverged = int(np.count_nonzero(~np.isfinite(alt)))
    p = summary.get("p_exceed_altitude_10m")
    ci = summary.get("p_exceed_altitude_10m_ci95") or [float("nan"), float("nan")]
    with figure("tiltcli-campaign", figsize=(9.0, 6.4), layout="constrained") as fig:
        (ax1, ax2), (ax3, ax4) = fig.subplots(2, 2)
        finite = alt[np.isfinite(alt)]
        bins = max(10, min(60, int(np.sqrt(max(len(finite), 1))) * 2))
        ax1.hist(finite, bins=bins, color="#1f5fa8", alpha=0.85)
        ax1.axvline(ALTITUDE_LIMIT_M, color="#b03a2e", ls="--", lw=1.2, label="paper bound 10 m")
        label = (
            "-"
            if p is None
            else f"P(> 10 m or diverged) = {100 * p:.1f} % "
            f"(95 % CI {100 * ci[0]:.1f}-{100 * ci[1]:.1f} %)"
        )
        ax1.set_title(label, fontsize=9)
        ax1.set_xlabel("max altitude deviation [m]")
        ax1.set_ylabel("runs [-]")
        ax1.legend(fontsize=8, loc="center right")
        _exceedance_panel(ax2, alt, "max altitude deviation x [m]", ALTITUDE_LIMIT_M)
        ax2.set_title("exceedance: altitude deviation", fontsize=9)
        _exceedance_panel(ax3, pitch, "max pitch deviation x [deg]", None)
        ax3.set_title("exceedance: pitch deviation", fontsize=9)
        _exceedance_panel(ax4, thrust, "peak thrust ratio x [-]", THRUST_LIMIT)
        ax4.set_title("exceedance: peak thrust max(F1/F1max, F2/F2max)", fontsize=9)
        ax4.text(0.02, 0.03, _held_note(summary), transform=ax4.transAxes, fontsize=8, va="bottom")
        for ax in (ax1, ax2, ax3, ax4):
            ax.grid(alpha=0.3, which="both")
        note = f"\n{diverged} of {len(rows)} runs diverged (they exceed every x)"
        # names are text, not mathtext
        fig.suptitle(f"{title}{note if diverged else ''}", parse_math=False)
        save(fig, png, svg, 120)
