"""Plot of the tilt-rate study: transition time and peak thrust ratio against tilt rate."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any


def _why_not(row: dict[str, Any]) -> str | None:
    """Why a rate is not within the limits (None when it is): diverged, did not finish
    the conversion within the run (not judged unsafe), or outside the limits."""
    if row["within_limits"]:
        return None
    if row.get("status") not in (None, "ok"):
        return "diverged"
    if row.get("transition_time_s") is None:
        return "did not finish converting in the run"
    return "outside the limits"


def plot_tilt_rate_sweep(rows: Sequence[dict[str, Any]], title: str, png: Path, svg: Path) -> None:
    """Two panels sharing the tilt-rate axis; the fastest run within limits marked, and
    each other rate marked by why it is not: diverged, outside the limits, or not done
    converting when the run ended."""
    from tiltcli.outputs.mpl import figure, save

    rate = [r["tilt_rate_deg_s"] for r in rows]
    time = [
        r["transition_time_s"] if r["transition_time_s"] is not None else float("nan") for r in rows
    ]
    peak = [max(r["peak_f1_ratio"], r["peak_f2_ratio"]) for r in rows]
    reasons = [_why_not(r) for r in rows]
    with figure(figsize=(7.0, 5.2), layout="constrained") as fig:
        ax1, ax2 = fig.subplots(2, 1, sharex=True)
        ax1.plot(rate, time, "o-", color="#1f5fa8", ms=3)
        ax1.axhline(14.0, color="#b03a2e", ls="--", lw=1, label="paper: 14 s")
        ax1.axhline(12.5, color="#7d3c98", ls=":", lw=1, label="XV-15: 12.5 s")
        ax1.set_ylabel("transition time [s]")
        ax1.legend(loc="upper right", fontsize=8)
        ax1.grid(alpha=0.3)
        ax2.plot(rate, peak, "o-", color="#1e8449", ms=3, label="max(F1/F1max, F2/F2max)")
        ax2.axhline(1.0, color="#b03a2e", ls="--", lw=1, label="thrust limit")
        for why, marker, color in (
            ("diverged", "x", "#b03a2e"),
            ("outside the limits", "x", "#d68910"),
            ("did not finish converting in the run", "s", "0.45"),
        ):
            pts = [(r, p) for r, p, w in zip(rate, peak, reasons, strict=True) if w == why]
            if pts:
                ax2.plot(*zip(*pts, strict=True), marker, color=color, ms=6, ls="none", label=why)
        ax2.set_xlabel("tilt-rate limit [deg/s]")
        ax2.set_ylabel("peak thrust ratio [-]")
        ax2.legend(loc="upper left", fontsize=8)
        ax2.grid(alpha=0.3)
        good = [r for r in rows if r["within_limits"]]
        if good:
            best = min(good, key=lambda r: r["transition_time_s"])
            for ax in (ax1, ax2):
                ax.axvline(best["tilt_rate_deg_s"], color="0.4", lw=0.8)
            ax1.annotate(
                f"fastest within limits: {best['tilt_rate_deg_s']:.3g} deg/s, "
                f"{best['transition_time_s']:.2f} s",
                (best["tilt_rate_deg_s"], best["transition_time_s"]),
                textcoords="offset points",
                xytext=(-6, 24),
                ha="right",
                fontsize=8,
                bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.9},
            )  # on a white box: the reference lines run at about this height
        fig.suptitle(title, parse_math=False)  # an aircraft name is text, not mathtext
        save(fig, png, svg, 130)
