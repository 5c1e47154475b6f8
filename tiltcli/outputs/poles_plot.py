"""Pole maps of ``tiltcli tune-check``: where the closed-loop poles of every gain set and
design point lie in the s-plane, with lines of constant damping."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

SLOW_RADIUS = 1.5  # |s| [rad/s] shown in the closed-loop panel; faster poles are counted
DAMPING_LINES = (0.1, 0.3, 0.7)
COLOURS = (
    "#1f5fa8",
    "#1e8449",
    "#b9770e",
    "#7d3c98",
    "#b03a2e",
    "#117a65",
    "#5d6d7e",
    "#d4ac0d",
    "#e67e22",
    "#2e86c1",
    "#a93226",
    "#6c3483",
)
"""Twelve distinct colours: a series never shares its colour with another of its panel
(the closed-loop panel has up to ten design points, forward and back)."""
LOOP_MARKERS = {"altitude": "o", "speed": "s", "pitch": "^"}


def _damping_rays(ax: Any, radius: float, y_top: float) -> None:
    """Rays of constant damping ratio, labelled where they leave the top of the view, and
    the imaginary axis (the stability boundary) in red."""
    for zeta, height in zip(DAMPING_LINES, (0.96, 0.84, 0.72), strict=True):
        angle = math.acos(zeta)  # from the negative real axis
        x, y = -radius * math.cos(angle), radius * math.sin(angle)
        ax.plot([0.0, x], [0.0, y], color="0.75", lw=0.7, zorder=0)
        ax.plot([0.0, x], [0.0, -y], color="0.75", lw=0.7, zorder=0)
        y_label = min(height * y_top, 0.9 * y)
        x_label = -y_label * math.cos(angle) / math.sin(angle)
        ax.annotate(f"zeta {zeta:g}", (x_label, y_label), fontsize=7, color="0.45", ha="right")
    ax.axvline(0.0, color="#b03a2e", lw=1.0, zorder=1)
    ax.axhline(0.0, color="0.6", lw=0.6, zorder=0)


def _right_edge(pole_sets: Sequence[Sequence[Sequence[float]]], default: float) -> float:
    """Right limit of a panel: a margin past the imaginary axis, or past the rightmost
    unstable pole."""
    right = max((p[0] for poles in pole_sets for p in poles), default=0.0)
    return max(default, 1.25 * right) if right > 0 else default


def _mark_unstable(ax: Any, poles: Sequence[Sequence[float]]) -> None:
    rhp = [p for p in poles if p[0] > 0]
    if rhp:
        ax.plot(*zip(*rhp, strict=True), "o", ms=13, mfc="none", mec="#b03a2e", mew=1.4)
        at = {"textcoords": "offset points", "xytext": (-8, 10), "ha": "right"}
        ax.annotate("unstable", (rhp[0][0], rhp[0][1]), color="#b03a2e", fontsize=8, **at)


def _closed_loop_verdict(e: dict[str, Any]) -> str:
    """``max|z| 0.99994, Jury stable`` (or the disagreement) for a closed-loop legend."""
    jury = e["jury"]["verdict"]
    text = f"max|z| {e['spectral_radius']:.6f}, Jury {jury}"
    return text if e["verdicts_agree"] else text + " - VERDICTS DISAGREE"


def plot_poles(entries: Sequence[dict[str, Any]], title: str, png: Path, svg: Path) -> None:
    """Left: the ideal Eq. 10 error dynamics of every active loop and gain set. Right: the
    nonlinear model's sampled closed loop linearised about trim at every design point
    (continuous equivalents s = ln(z) / dt, for damping and time constants), the slow region
    |s| < 1.5 rad/s; faster poles are counted in the legend, which also gives each point's
    verdicts (spectral radius of Phi and Jury test of det(zI - Phi)). The red line is the
    imaginary axis: a pole right of it is unstable."""
    from tiltcli.outputs.mpl import figure, save_png_and_svg
    from tiltcli.outputs.plots import PNG_PIL_KWARGS

    ideal = [e for e in entries if e["kind"] == "ideal" and e.get("active", True)]
    closed = [e for e in entries if e["kind"] == "closed-loop"]
    rows = max(math.ceil(len(ideal) / 3), 2 * len(closed))  # legend lines under the maps
    with figure(figsize=(10.0, 4.6 + 0.15 * rows), layout="constrained") as fig:
        ax1, ax2 = fig.subplots(1, 2)
        sets = list(dict.fromkeys(e["design_point"]["name"] for e in ideal))
        radius = max((math.hypot(*p) for e in ideal for p in e["poles"]), default=1.0) * 1.15
        _damping_rays(ax1, 2.0 * radius, 0.8 * radius)
        for e in ideal:
            colour = COLOURS[sets.index(e["design_point"]["name"]) % len(COLOURS)]
            re, im = zip(*e["poles"], strict=True) if e["poles"] else ((), ())
            label = f"{e['design_point']['name']}: {e['loop']}"
            look = {
                "color": colour,
                "mfc": colour if e["stable"] else "none",
                "ms": 6,
                "alpha": 0.85,
            }
            ax1.plot(re, im, LOOP_MARKERS.get(e["loop"], "o"), label=label, **look)
        ax1.set_xlim(-radius, _right_edge([e["poles"] for e in ideal], 0.15 * radius))
        ax1.set_ylim(-0.8 * radius, 0.8 * radius)
        _mark_unstable(ax1, [p for e in ideal for p in e["poles"]])
        ax1.set_title("ideal error dynamics (Eq. 10) per gain set and loop", fontsize=9)
        ax1.set_xlabel("Re s [1/s]")
        ax1.set_ylabel("Im s [rad/s]")
        if ideal:  # under the figure, where constrained layout keeps it clear of the axes
            below = {"fontsize": 7, "loc": "outside lower left", "ncol": 3}
            fig.legend(*ax1.get_legend_handles_labels(), **below)
        ax1.grid(alpha=0.25)

        _damping_rays(ax2, 2.0 * SLOW_RADIUS, 0.65 * SLOW_RADIUS)
        for i, e in enumerate(closed):
            colour = COLOURS[i % len(COLOURS)]
            slow = [p for p in e["poles"] if math.hypot(*p) <= SLOW_RADIUS]
            fast = [p for p in e["poles"] if math.hypot(*p) > SLOW_RADIUS]
            dp = e["design_point"]
            label = (
                dp["name"]
                + ("" if "m/s" in dp["name"] else f" ({dp['speed_m_s']:.0f} m/s)")
                + f": zeta_min {e['min_damping']:.3f}"
                + (f", {len(fast)} poles beyond |s| = {SLOW_RADIUS:g}" if fast else "")
                + f"\n{_closed_loop_verdict(e)}"
            )
            re, im = zip(*slow, strict=True) if slow else ((), ())
            marker = "+" if dp.get("direction") == "back" else "x"
            ax2.plot(re, im, marker, color=colour, ms=8, mew=1.6, label=label)
        ax2.set_xlim(-SLOW_RADIUS, _right_edge([e["poles"] for e in closed], 0.15 * SLOW_RADIUS))
        slow_poles = [p for e in closed for p in e["poles"] if math.hypot(*p) <= SLOW_RADIUS]
        _mark_unstable(ax2, slow_poles)
        ax2.set_ylim(-0.65 * SLOW_RADIUS, 0.65 * SLOW_RADIUS)
        ax2.set_title("linearised closed loop about trim, slow modes", fontsize=9)
        ax2.set_xlabel("Re s [1/s]")
        if closed:
            fig.legend(*ax2.get_legend_handles_labels(), fontsize=7, loc="outside lower right")
        ax2.grid(alpha=0.25)
        fig.suptitle(title, fontsize=10)
        png_kwargs = {"dpi": 130, "pil_kwargs": dict(PNG_PIL_KWARGS)}
        save_png_and_svg(fig, png, svg, png_kwargs, {"metadata": {"Date": None}})
