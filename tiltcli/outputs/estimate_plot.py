"""Estimate against truth with the filter's 3-sigma band (issue 30), for an estimated run.

One panel per estimated quantity that the run records with its 1-sigma
(``est_<name>`` and ``est_sigma_<name>``, :data:`tiltcli.sim.estimated.SIGMAS`): the truth
(black), the estimate (orange) and the band estimate +- 3 sigma (shaded). A consistent
filter keeps the truth inside the band for all but about 0.3 % of the time (a Gaussian's
two-sided 3-sigma tail); each panel's title says the fraction of samples outside it, so an
overconfident filter shows at a glance. The wind panels read the truth from the recorded
gust columns (``gust_u_m_s``, ``gust_w_m_s``) when the run has them, else calm air.

The rerun view draws the same band around the estimate error
(:func:`tiltcli.outputs.rerun_views.estimate_series`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tiltcli.outputs.split import Columns

#: the band's half-width in the filter's 1-sigmas
BAND_SIGMAS = 3.0
#: quantity (column name) -> panel label, in panel order; the wind's truth column
QUANTITIES = {
    "altitude_m": "altitude [m]",
    "u_m_s": "ground speed u [m/s]",
    "w_m_s": "vertical speed w (down) [m/s]",
    "pitch_deg": "pitch [deg]",
    "pitch_rate_deg_s": "pitch rate [deg/s]",
    "airspeed_m_s": "airspeed [m/s]",
    "wind_u_m_s": "wind, forward [m/s]",
    "wind_w_m_s": "wind, down [m/s]",
}
WIND_TRUTH = {"wind_u_m_s": "gust_u_m_s", "wind_w_m_s": "gust_w_m_s"}


def truth_of(cols: Columns, name: str) -> np.ndarray | None:
    """The true series of quantity ``name`` (the wind: the gust columns, calm air without)."""
    if name in WIND_TRUTH:
        return np.asarray(cols.get(WIND_TRUTH[name], np.zeros(len(cols["time_s"]))), float)
    return np.asarray(cols[name], float) if name in cols else None


def banded(cols: Columns) -> list[str]:
    """The quantities of :data:`QUANTITIES` the run records with an estimate and 1-sigma."""
    return [
        n
        for n in QUANTITIES
        if f"est_{n}" in cols and f"est_sigma_{n}" in cols and truth_of(cols, n) is not None
    ]


def outside_fraction(cols: Columns, name: str) -> float:
    """Fraction of the samples (finite band) whose truth lies outside the band."""
    truth = truth_of(cols, name)
    assert truth is not None
    est, sd = np.asarray(cols[f"est_{name}"], float), np.asarray(cols[f"est_sigma_{name}"], float)
    ok = np.isfinite(est) & np.isfinite(sd) & np.isfinite(truth)
    if not ok.any():
        return float("nan")
    return float(np.mean(np.abs(truth[ok] - est[ok]) > BAND_SIGMAS * sd[ok]))


def estimate_band_plot(cols: Columns, label: str = "") -> Any:
    """The figure as a report :class:`tiltcli.outputs.plots.Plot` (PNG: dense, noisy
    series), or None when the run records no estimate with its sigma."""
    import io

    from tiltcli.outputs.mpl import agg
    from tiltcli.outputs.plots import png_plot

    names = banded(cols)
    if not names:
        return None
    Figure, _ = agg()
    t = np.asarray(cols["time_s"], float)
    rows = (len(names) + 1) // 2
    fig = Figure(figsize=(11.0, 2.3 * rows + 0.6), layout="constrained")
    axes = fig.subplots(rows, 2, sharex=True, squeeze=False).ravel()
    for ax, name in zip(axes, names, strict=False):
        _panel(ax, t, cols, name)
    for ax in axes[len(names) :]:
        ax.set_visible(False)
    for ax in axes[-2:]:
        ax.set_xlabel("time [s]")
    title = f"Estimate against truth, with the filter's ±{BAND_SIGMAS:g}σ band"
    fig.suptitle(title + (f" ({label})" if label else ""), fontsize=11)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
    return png_plot("estimate-band", title, buf.getvalue())


def _panel(ax: Any, t: np.ndarray, cols: Columns, name: str) -> None:
    truth = truth_of(cols, name)
    est, sd = np.asarray(cols[f"est_{name}"], float), np.asarray(cols[f"est_sigma_{name}"], float)
    ax.fill_between(
        t,
        est - BAND_SIGMAS * sd,
        est + BAND_SIGMAS * sd,
        color="#f28e2b",
        alpha=0.25,
        linewidth=0,
        label=f"±{BAND_SIGMAS:g}σ",
    )
    ax.plot(t, truth, color="black", linewidth=1.0, label="truth")
    ax.plot(t, est, color="#e15759", linewidth=0.8, label="estimate")
    out = outside_fraction(cols, name)
    ax.set_title(f"{QUANTITIES[name]}: truth outside the band {100 * out:.2f} %", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
