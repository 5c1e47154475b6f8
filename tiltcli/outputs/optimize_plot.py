"""Figures of ``tiltcli optimize``: the Pareto front (minimum time against each limit
swept) and the optimal conversion's history."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

SWEEPS = (
    ("tilt_rate_deg_s", "tilt-rate limit [deg/s]"),
    ("thrust_ratio", "peak thrust ratio allowed [-]"),
    ("altitude_band_m", "altitude band [m]"),
)


def pareto_figure(points: Sequence[Any], direction: str) -> Any:
    """Three panels, the minimum time against the tilt-rate limit, the thrust ratio and
    the altitude band; converged points filled, the others as red crosses at the top of
    the axis (no bound). The tilt-rate panel carries the servo's full-rate ramp from
    89.5 to 0.5 deg (89 deg / rate) for scale."""
    from tiltcli.outputs.mpl import figure

    with figure(figsize=(10.0, 3.6), layout="constrained") as fig:
        axes = fig.subplots(1, 3)
        for ax, (sweep, label) in zip(axes, SWEEPS, strict=True):
            pts = [p for p in points if p.sweep == sweep]
            ok = [p for p in pts if p.converged and p.bound_s is not None]
            bad = [p for p in pts if not (p.converged and p.bound_s is not None)]
            xs, vals = [p.value for p in ok], [p.bound_s for p in ok]
            if ok:
                ax.plot(xs, vals, "o-", color="#1f5fa8", ms=5, label="minimum time (converged)")
                for x, y in zip(xs, vals, strict=True):
                    at = {"textcoords": "offset points", "xytext": (3, 4)}
                    ax.annotate(f"{y:.4g}", (x, y), fontsize=7, **at)
            if bad:
                top = max(vals, default=1.0) * 1.05
                crosses = {"color": "#b03a2e", "ms": 8, "ls": "none", "label": "not converged"}
                ax.plot([p.value for p in bad], [top] * len(bad), "x", **crosses)
            if sweep == "tilt_rate_deg_s" and direction == "forward" and pts:
                import numpy as np

                r = np.linspace(min(p.value for p in pts), max(p.value for p in pts), 50)
                ax.plot(r, 89.0 / r, ":", color="0.4", lw=1, label="89 deg / rate")
            ax.ticklabel_format(axis="y", useOffset=False)
            if vals and max(vals) - min(vals) < 0.05 * max(vals):  # flat: show it flat
                mid = 0.5 * (max(vals) + min(vals))
                ax.set_ylim(0.95 * mid, 1.05 * mid)
            if sweep == "altitude_band_m":
                ax.set_xscale("log")
            ax.set_xlabel(label)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="best")
        metric = "transition_time_s" if direction == "forward" else "time_to_hover_s"
        for ax in axes:
            ax.set_ylabel(f"minimum {metric} [s]")
        fig.suptitle(f"tiltcli optimize --pareto: the {direction} conversion's bound")
    return fig


def conversion_figure(table: Mapping[str, Any], title: str) -> Any:
    """The re-flown optimal conversion: tilt and command, airspeed, pitch, altitude
    change and each group's thrust over what it can give (the smaller of its limit and
    what its engines' power gives) against time."""
    import numpy as np

    from tiltcli.outputs.mpl import figure

    t = np.asarray(table["time_s"], float)
    with figure(figsize=(8.0, 8.0), layout="constrained") as fig:
        ax = fig.subplots(4, 1, sharex=True)
        ax[0].plot(t, table["tilt_deg"], label="tilt")
        ax[0].plot(t, table["tilt_cmd_deg"], "--", label="command")
        ax[0].set_ylabel("tilt [deg]")
        ax[0].legend(fontsize=7)
        ax[1].plot(t, table["airspeed_m_s"], color="#1e8449")
        ax[1].set_ylabel("airspeed [m/s]")
        ax[2].plot(t, table["pitch_deg"], color="#7d3c98", label="pitch [deg]")
        alt = np.asarray(table["altitude_m"], float)
        ax[2].plot(t, alt - alt[0], color="#d68910", label="altitude change [m]")
        ax[2].legend(fontsize=7)
        f1 = np.asarray(table["f1_n"], float) / np.asarray(table["f1_max_n"], float)
        f2 = np.asarray(table["f2_n"], float) / np.asarray(table["f2_max_n"], float)
        ax[3].plot(t, f1, label="F1 / F1 available")
        ax[3].plot(t, f2, label="F2 / F2 available")
        ax[3].set_ylabel("thrust / available [-]")
        ax[3].set_xlabel("time [s]")
        ax[3].legend(fontsize=7)
        for a in ax:
            a.grid(alpha=0.3)
        fig.suptitle(title)
    return fig


def refinement_figure(solutions: Sequence[tuple[int, Any]], title: str) -> Any:
    """The mesh-refinement check of one problem: the bound against the mesh's intervals
    (the band of +-0.1 % of the finest mesh's bound shaded), and F1 / W, F2 / W
    (piecewise constant, as solved) and pitch against time on each mesh, overlaid."""
    import math

    import numpy as np

    from tiltcli.outputs.mpl import figure

    with figure(figsize=(9.0, 8.0), layout="constrained") as fig:
        grid = fig.add_gridspec(4, 1, height_ratios=(1.2, 1, 1, 1))
        top = fig.add_subplot(grid[0])
        ns = [n for n, _ in solutions]
        bounds = [sol.bound_s if sol.converged else math.nan for _, sol in solutions]
        top.plot(ns, bounds, "o-", color="#1f5fa8")
        for n, b in zip(ns, bounds, strict=True):
            top.annotate(
                f"{b:.4f} s", (n, b), fontsize=7, textcoords="offset points", xytext=(4, 4)
            )
        ref = bounds[-1]
        top.axhspan(ref * 0.999, ref * 1.001, color="#1e8449", alpha=0.15, label="finest +-0.1 %")
        top.set_xlabel("intervals in the counted time")
        top.set_ylabel("bound [s]")
        top.ticklabel_format(axis="y", useOffset=False)
        top.legend(fontsize=7)
        ax = [fig.add_subplot(grid[i]) for i in (1, 2, 3)]
        for n, sol in solutions:
            for ph in sol.phases:
                for k, a in enumerate(ax[:2]):
                    vals = ph.controls[k] / sol.weight_n
                    a.plot(ph.control_times(), vals, color=f"C{ns.index(n)}", lw=0.9,
                           label=f"{n} intervals" if ph is sol.phases[0] else None)  # fmt: skip
                ax[2].plot(ph.node_times(), np.degrees(ph.x_colloc[3]), color=f"C{ns.index(n)}",
                           lw=0.9)  # fmt: skip
        ax[0].set_ylabel("F1 / W")
        ax[1].set_ylabel("F2 / W")
        ax[2].set_ylabel("pitch [deg]")
        ax[2].set_xlabel("time from the start of the problem [s]")
        ax[0].legend(fontsize=7, ncol=3)
        for a in (top, *ax):
            a.grid(alpha=0.3)
        fig.suptitle(title)
    return fig
