"""Metrics of a run: step-response metrics of a recorded table, and the conversion and
thrust metrics through the one metrics kernel (:mod:`tiltcli.sim.summary`).

The table functions read only the table, so a reader can recompute ``metrics.json`` from
``timeseries.csv`` (tests do exactly that). The paper's claims are in
:mod:`tiltcli.sim.claims`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from tiltcli.sim import summary as SM
from tiltcli.sim.scenarios import SimResult

Table = Mapping[str, np.ndarray]


#: a settling time counts when the run stays inside the band for this fraction of it
#: afterwards (a quarter: 18 s of the helicopter's 72 s altitude settling, well inside the
#: 120 s step runs)
CONFIRM_FRACTION = 0.25


def step_metrics(
    time_s: np.ndarray,
    y: np.ndarray,
    y0: float,
    y_final: float,
    t_step: float,
    settling_band: float = 0.02,
    rise: tuple[float, float] = (0.1, 0.9),
) -> dict[str, float | None]:
    """Rise time, overshoot, settling time and steady-state error of a step response.

    Definitions follow python-control's ``step_info``: rise time from ``rise[0]`` to
    ``rise[1]`` of the step, overshoot in percent of the step, settling time the last
    time the response is outside ``settling_band`` of the step around the final value,
    given only when the run goes on inside the band for at least :data:`CONFIRM_FRACTION`
    of that time afterwards (a run cut short just after the response enters the band,
    still rising to its overshoot, does not show that it settled: issue 31).
    The commanded value is ``y_final``; the steady-state error is the mean of the last
    5 % of the run minus the command. Times are measured from ``t_step``.
    """
    sel = time_s >= t_step
    t, yy = time_s[sel] - t_step, y[sel]
    step = y_final - y0
    if abs(step) < 1e-12 or len(t) < 3:
        return {
            "rise_time_s": None,
            "overshoot_pct": None,
            "settling_time_s": None,
            "steady_state_error": None,
        }
    frac = (yy - y0) / step
    i_lo = np.argmax(frac >= rise[0]) if np.any(frac >= rise[0]) else None
    i_hi = np.argmax(frac >= rise[1]) if np.any(frac >= rise[1]) else None
    rise_time = float(t[i_hi] - t[i_lo]) if i_lo is not None and i_hi is not None else None
    overshoot = float(max(0.0, (np.max(frac) - 1.0) * 100.0))
    outside = np.abs(yy - y_final) > settling_band * abs(step)
    settling = (
        None
        if outside[-1]
        else (float(t[np.nonzero(outside)[0][-1] + 1]) if outside.any() else 0.0)
    )
    if settling is not None and t[-1] - settling < max(CONFIRM_FRACTION * settling, 2 * t[1]):
        settling = None  # the run ends too soon after entering the band to show it stays
    tail = yy[-max(3, len(yy) // 20) :]
    return {
        "rise_time_s": rise_time,
        "overshoot_pct": overshoot,
        "settling_time_s": settling,
        "steady_state_error": float(np.mean(tail) - y_final),
    }


def _summary_of_table(table: Table, direction: str = "forward") -> np.ndarray:
    return SM.fold_rows(SM.rows_from_table(table), -1.0 if direction == "back" else 1.0)


Limits = tuple[float, float] | None


def _limits(table: Table, limits: Limits = None) -> tuple[float, float]:
    """The group limits a recorded table's thrust ratios are taken against: ``limits``
    (the thrust ratings, from the config) when given, else the largest limit recorded
    (the rating wherever the power did not bind: with the power limit, issue 27, the
    recorded limit is the smaller of the rating and what the power gives)."""
    if limits is not None:
        return float(limits[0]), float(limits[1])
    return float(np.nanmax(table["f1_max_n"])), float(np.nanmax(table["f2_max_n"]))


def thrust_metrics(table: Table, limits: Limits = None) -> dict[str, float]:
    """Peak thrust ratios and the largest sample-to-sample thrust change over the limit
    (the metrics kernel, :mod:`tiltcli.sim.summary`, on the table)."""
    m = SM.summary_metrics(_summary_of_table(table), "step", *_limits(table, limits))
    return {key: float(m[key] or 0.0) for key in THRUST_KEYS}


THRUST_KEYS = (
    "peak_f1_ratio",
    "peak_f2_ratio",
    "max_thrust_step_ratio",
    "f1_saturated_s",
    "f2_saturated_s",
    "f1_at_zero_s",
    "f2_at_zero_s",
    "peak_f1_power_ratio",
    "peak_f2_power_ratio",
    "f1_power_limited_s",
    "f2_power_limited_s",
)


def transition_metrics(
    table: Table, direction: str = "forward", limits: Limits = None
) -> dict[str, float | None]:
    """Conversion metrics (paper 7.3-7.8) of a recorded table, through the metrics kernel
    (:mod:`tiltcli.sim.summary`, where they are defined): the same numbers the engine
    folds in while it flies (to the last bit when the table is the engine's own; a table
    read back from ``timeseries.csv`` carries its 10 significant digits)."""
    summary = _summary_of_table(table, direction)
    return SM.summary_metrics(summary, "transition", *_limits(table, limits))


def result_metrics(result: SimResult, run: int, kind: str) -> dict[str, float | None]:
    """Metrics of run ``run`` from the summary the engine folded in while flying it
    (``kind`` "transition" or "step")."""
    if result.summary is None:
        raise ValueError("this result has no summary")
    return SM.summary_metrics(result.summary[run], kind, result.f1_max_n, result.f2_max_n)


def summarise_step(
    tables: Sequence[Table], t_step: float, limits: Limits = None
) -> dict[str, object]:
    """Metrics of the two step runs: run 0 altitude step, run 1 pitch step; thrust
    ratios against ``limits`` (the config's ratings; None: see :func:`_limits`)."""
    alt, pit = tables[0], tables[1]
    alt_ref, pit_ref = alt["altitude_ref_m"], pit["pitch_ref_deg"]
    out: dict[str, object] = {
        "altitude": step_metrics(
            alt["time_s"],
            alt["altitude_m"],
            float(alt["altitude_m"][0]),
            float(alt_ref[-1]),
            t_step,
        ),
        "pitch": step_metrics(
            pit["time_s"], pit["pitch_deg"], float(pit["pitch_deg"][0]), float(pit_ref[-1]), t_step
        ),
    }
    th = [thrust_metrics(tb, limits) for tb in tables]
    for key in THRUST_KEYS:
        if key != "max_thrust_step_ratio":
            out[key] = max(x[key] for x in th)  # the longer / higher of the two runs
    return out


def finite_or_none(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else value
