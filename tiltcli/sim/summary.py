"""The one metrics kernel: a run's summary folded in sample by sample.

The sample step (:mod:`tiltcli.sim.step`) folds every control sample into a run's summary
(:data:`S_*` slots) whatever it records, so a campaign needs no 6001 x 22 table per run;
:func:`fold_rows` folds a recorded table through the very same :func:`accumulate`, so
the metrics of a recorded run and the campaign summary are one computation, not two
that tests must hold equal. :func:`summary_metrics` turns a summary into the metrics
dictionary of ``metrics.json`` and of a campaign row.

Definitions (paper 7.3-7.8): transition time from the tilt leaving its start (90 deg
forward, 0 deg back) by more than 0.5 deg to first reaching within 0.5 deg of the other
end; deviations the largest absolute departures from the initial altitude (from the
reference, for step runs) and pitch; thrust peaks and the largest sample-to-sample step
over the group limit; the time each group was held at the limit it could give (a
clipped group: its demand was not met), apart: at its upper limit (the smaller of its
thrust limit and what its engines' power gives; of that time, how long the power was
the binding limit) and at zero thrust (assumption 3: a demand below zero is clipped
there); the peak ratio of the shaft power each group's thrust needed to the power its
engines had; the flown (airspeed, tilt) checked against the
corridor while converting (0.5 < tilt < 89.5 deg).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from tiltcli._runtime.jit import hot, njit
from tiltcli.sim import columns as COL

(
    S_ALT0,
    S_PITCH0_DEG,
    S_MAX_ALT_DEV,
    S_MAX_ALT_REF_DEV,
    S_MAX_PITCH_DEV_DEG,
    S_PEAK_F1,
    S_PEAK_F2,
    S_MAX_DF1,
    S_MAX_DF2,
    S_T_LEFT,
    S_T_REACHED,
    S_FINAL_AIRSPEED,
    S_MAX_WIND_U,
    S_MAX_WIND_W,
    S_LEFT_CORRIDOR,
    S_F1_PREV,
    S_F2_PREV,
    S_F1_SAT_S,
    S_F2_SAT_S,
    S_T_PREV,
    S_F1_ZERO_S,
    S_F2_ZERO_S,
    S_F1_POWER_S,
    S_F2_POWER_S,
    S_PEAK_P1_RATIO,
    S_PEAK_P2_RATIO,
) = range(26)
N_SUM = 26
#: a group counts as held at its limit within this fraction of it (at zero: within this
#: fraction of its limit above zero)
SATURATION_TOLERANCE = 1e-9
#: a group held at its limit counts as power-limited when its power is within this
#: fraction of the power available (the power limit is solved to 1e-12 of it; a run
#: flown with ``model.power_limit = "off"`` may draw more: it was not held by the power)
POWER_TOLERANCE = 1e-6
RAD2DEG = COL.DEG
TILT_BAND_DEG = 0.5

# record slots the kernel reads
(
    _TIME,
    _Z,
    _THETA,
    _TAU,
    _F1,
    _F2,
    _WU,
    _WW,
    _AIR,
    _ALT_REF,
    _F1_LIM,
    _F2_LIM,
    _P1,
    _P2,
    _P1_AV,
    _P2_AV,
) = (
    COL.SLOT[name]
    for name in (
        "time_s",
        "altitude_m",
        "pitch_deg",
        "tilt_deg",
        "f1_n",
        "f2_n",
        "gust_u_m_s",
        "gust_w_m_s",
        "airspeed_m_s",
        "altitude_ref_m",
        "f1_max_n",
        "f2_max_n",
        "f1_power_w",
        "f2_power_w",
        "f1_power_available_w",
        "f2_power_available_w",
    )
)


class CorridorArrays(NamedTuple):
    """The safe corridor's tilt bounds [deg] against airspeed [m/s]; missing bounds as
    +inf (lo) / -inf (hi); empty arrays: no corridor check."""

    speed: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


def corridor_arrays(limits: tuple[np.ndarray, np.ndarray, np.ndarray] | None) -> CorridorArrays:
    """A :class:`CorridorArrays` from (speed, lowest, highest safe tilt; NaN where none)."""
    if limits is None:
        return CorridorArrays(np.zeros(0), np.zeros(0), np.zeros(0))
    speed, lo, hi = (np.asarray(a, float) for a in limits)
    return CorridorArrays(
        np.ascontiguousarray(speed),
        np.where(np.isfinite(lo), lo, np.inf).astype(float),
        np.where(np.isfinite(hi), hi, -np.inf).astype(float),
    )


@hot
def nanmax(a: float, b: float) -> float:
    """max(a, b) that keeps a NaN once met (numpy.max semantics over a series)."""
    if a != a:
        return a
    return b if (b != b or b > a) else a


@hot
def interp(x: float, xp: np.ndarray, fp: np.ndarray) -> float:
    """numpy.interp for one value, the same arithmetic (so the same float): held outside
    ``xp``, the end value at an end knot, NaN for NaN."""
    n = xp.shape[0]
    if x != x:
        return x
    if x < xp[0]:
        return fp[0]
    if x > xp[n - 1]:
        return fp[n - 1]
    if x == xp[n - 1]:
        return fp[n - 1]
    lo, hi = 0, n - 1  # xp[lo] <= x < xp[hi]
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    if xp[lo] == x:
        return fp[lo]
    slope = (fp[lo + 1] - fp[lo]) / (xp[lo + 1] - xp[lo])
    y = slope * (x - xp[lo]) + fp[lo]
    if y != y:
        y = slope * (x - xp[lo + 1]) + fp[lo + 1]
        if y != y and fp[lo] == fp[lo + 1]:
            y = fp[lo]
    return y


@hot
def outside_corridor(tilt_deg: float, airspeed: float, corr: CorridorArrays) -> bool:
    """Whether a converting sample (0.5 < tilt < 89.5 deg) lies outside the corridor;
    speeds beyond the corridor's grid do not count."""
    if not (0.5 < tilt_deg < 89.5):
        return False
    if airspeed > corr.speed[corr.speed.shape[0] - 1]:
        return False
    lo_i = interp(airspeed, corr.speed, corr.lo)
    hi_i = interp(airspeed, corr.speed, corr.hi)
    return (
        tilt_deg < lo_i - 1e-9
        or tilt_deg > hi_i + 1e-9
        or not math.isfinite(lo_i)
        or not math.isfinite(hi_i)
    )


@hot
def _start(acc: np.ndarray, alt: float, pitch_deg: float, corr: CorridorArrays) -> None:
    acc[S_ALT0] = alt
    acc[S_PITCH0_DEG] = pitch_deg
    for i in (S_MAX_ALT_DEV, S_MAX_ALT_REF_DEV, S_MAX_PITCH_DEV_DEG, S_PEAK_F1, S_PEAK_F2):
        acc[i] = -np.inf
    for i in (S_MAX_DF1, S_MAX_DF2, S_MAX_WIND_U, S_MAX_WIND_W):
        acc[i] = -np.inf
    acc[S_T_LEFT] = np.nan
    acc[S_T_REACHED] = np.nan
    for i in (S_F1_SAT_S, S_F2_SAT_S, S_F1_ZERO_S, S_F2_ZERO_S, S_F1_POWER_S, S_F2_POWER_S):
        acc[i] = 0.0
    acc[S_PEAK_P1_RATIO] = -np.inf
    acc[S_PEAK_P2_RATIO] = -np.inf
    acc[S_LEFT_CORRIDOR] = 0.0 if corr.speed.shape[0] > 0 else np.nan


@hot
def _power_ratio(power_w: float, available_w: float) -> float:
    """Power required over power available (0 for a group with no rotor turning)."""
    if available_w > 0.0:
        return power_w / available_w
    return 0.0 if power_w <= 0.0 else math.inf


@hot
def _held(
    acc: np.ndarray,
    upper: int,
    zero: int,
    power: int,
    dt: float,
    thrust_n: float,
    limit_n: float,
    power_w: float,
    available_w: float,
) -> None:
    """Add ``dt`` to the time a group was held at its upper limit (``upper``; of which
    ``power`` when that limit was its engines' power) or at zero thrust (``zero``: a
    thrust is never negative, so a demand below zero is clipped there too)."""
    if thrust_n >= limit_n * (1.0 - SATURATION_TOLERANCE):  # a group with none left: too
        acc[upper] += dt
        if abs(power_w - available_w) <= available_w * POWER_TOLERANCE:
            acc[power] += dt  # at the power limit (flown with it off: beyond it, not held)
    elif thrust_n <= limit_n * SATURATION_TOLERANCE:
        acc[zero] += dt


@hot
def accumulate(
    acc: np.ndarray,
    step: int,
    row: np.ndarray,
    corr: CorridorArrays,
    tilt_start_deg: float,
    tilt_end_deg: float,
) -> None:
    """Fold sample ``step`` (a row in the record layout, SI units) into the summary."""
    t = row[_TIME]
    alt = -row[_Z]
    pitch_deg = row[_THETA] * RAD2DEG
    tilt_deg = row[_TAU] * RAD2DEG
    f1, f2 = row[_F1], row[_F2]
    airspeed = row[_AIR]
    if step == 0:
        _start(acc, alt, pitch_deg, corr)
    else:
        acc[S_MAX_DF1] = nanmax(acc[S_MAX_DF1], abs(f1 - acc[S_F1_PREV]))
        acc[S_MAX_DF2] = nanmax(acc[S_MAX_DF2], abs(f2 - acc[S_F2_PREV]))
        # time held at the limit: the interval since the last sample, if held now
        dt = t - acc[S_T_PREV]
        _held(
            acc, S_F1_SAT_S, S_F1_ZERO_S, S_F1_POWER_S, dt, f1, row[_F1_LIM], row[_P1], row[_P1_AV]
        )
        _held(
            acc, S_F2_SAT_S, S_F2_ZERO_S, S_F2_POWER_S, dt, f2, row[_F2_LIM], row[_P2], row[_P2_AV]
        )
    acc[S_PEAK_P1_RATIO] = nanmax(acc[S_PEAK_P1_RATIO], _power_ratio(row[_P1], row[_P1_AV]))
    acc[S_PEAK_P2_RATIO] = nanmax(acc[S_PEAK_P2_RATIO], _power_ratio(row[_P2], row[_P2_AV]))
    acc[S_F1_PREV], acc[S_F2_PREV] = f1, f2
    acc[S_T_PREV] = t
    acc[S_MAX_ALT_DEV] = nanmax(acc[S_MAX_ALT_DEV], abs(alt - acc[S_ALT0]))
    acc[S_MAX_ALT_REF_DEV] = nanmax(acc[S_MAX_ALT_REF_DEV], abs(alt - row[_ALT_REF]))
    acc[S_MAX_PITCH_DEV_DEG] = nanmax(acc[S_MAX_PITCH_DEV_DEG], abs(pitch_deg - acc[S_PITCH0_DEG]))
    acc[S_PEAK_F1] = nanmax(acc[S_PEAK_F1], f1)
    acc[S_PEAK_F2] = nanmax(acc[S_PEAK_F2], f2)
    acc[S_MAX_WIND_U] = nanmax(acc[S_MAX_WIND_U], abs(row[_WU]))
    acc[S_MAX_WIND_W] = nanmax(acc[S_MAX_WIND_W], abs(row[_WW]))
    if acc[S_T_LEFT] != acc[S_T_LEFT] and abs(tilt_deg - tilt_start_deg) > TILT_BAND_DEG:
        acc[S_T_LEFT] = t
    if (
        acc[S_T_LEFT] == acc[S_T_LEFT]
        and acc[S_T_REACHED] != acc[S_T_REACHED]
        and abs(tilt_deg - tilt_end_deg) <= TILT_BAND_DEG
    ):
        acc[S_T_REACHED] = t
    acc[S_FINAL_AIRSPEED] = airspeed
    if acc[S_LEFT_CORRIDOR] == 0.0 and outside_corridor(tilt_deg, airspeed, corr):
        acc[S_LEFT_CORRIDOR] = 1.0


@njit(cache=True)
def _fold(rows: np.ndarray, corr: CorridorArrays, tilt_start_deg: float, tilt_end_deg: float):
    acc = np.full(N_SUM, np.nan)
    for i in range(rows.shape[0]):
        accumulate(acc, i, rows[i], corr, tilt_start_deg, tilt_end_deg)
    return acc


def conversion_ends(direction: float) -> tuple[float, float]:
    """(start, end) tilt [deg] of a conversion: forward 90 -> 0 (also for runs that hold
    the tilt), back 0 -> 90."""
    return (0.0, 90.0) if direction < 0.0 else (90.0, 0.0)


def fold_rows(
    rows: np.ndarray,
    direction: float = 1.0,
    corridor: CorridorArrays | None = None,
) -> np.ndarray:
    """The summary of recorded rows [n, N_REC] (the engine's record layout, SI units),
    through the same kernel the sample step uses. Rows must be the full-rate record for
    the thrust-step metrics to match the engine's."""
    start, end = conversion_ends(direction)
    corr = corridor if corridor is not None else corridor_arrays(None)
    return _fold(np.ascontiguousarray(rows, float), corr, start, end)


def rows_from_table(table: Any) -> np.ndarray:
    """The record layout [n, N_REC] (SI) of a table in output units (e.g. read back from
    ``timeseries.csv``): each recorded column divided by its scale."""
    n = len(table["time_s"])
    rows = np.zeros((n, COL.N_REC))
    for j, col in enumerate(COL.RECORDED):
        if col.name == "mode":
            continue
        if col.name in table:
            rows[:, j] = np.asarray(table[col.name], float) / col.scale
    return rows


def _ratio(value: float, limit: float) -> float:
    return 0.0 if value == -np.inf else value / limit


def summary_metrics(
    sm: np.ndarray, kind: str, f1_max_n: float, f2_max_n: float
) -> dict[str, float | None]:
    """The metrics of a run from its summary: ``kind`` "transition" (conversion metrics)
    or "step" (deviations from the reference)."""
    thrust: dict[str, float | None] = {
        "peak_f1_ratio": float(sm[S_PEAK_F1] / f1_max_n),
        "peak_f2_ratio": float(sm[S_PEAK_F2] / f2_max_n),
        "max_thrust_step_ratio": float(
            max(_ratio(sm[S_MAX_DF1], f1_max_n), _ratio(sm[S_MAX_DF2], f2_max_n))
        ),
        "f1_saturated_s": float(sm[S_F1_SAT_S]),
        "f2_saturated_s": float(sm[S_F2_SAT_S]),
        "f1_at_zero_s": float(sm[S_F1_ZERO_S]),
        "f2_at_zero_s": float(sm[S_F2_ZERO_S]),
        "peak_f1_power_ratio": float(sm[S_PEAK_P1_RATIO]),
        "peak_f2_power_ratio": float(sm[S_PEAK_P2_RATIO]),
        "f1_power_limited_s": float(sm[S_F1_POWER_S]),
        "f2_power_limited_s": float(sm[S_F2_POWER_S]),
    }
    if kind != "transition":
        return {
            "max_altitude_deviation_m": float(sm[S_MAX_ALT_REF_DEV]),
            "max_pitch_deviation_deg": float(sm[S_MAX_PITCH_DEV_DEG]),
            **thrust,
        }
    t_left, t_reached = float(sm[S_T_LEFT]), float(sm[S_T_REACHED])
    return {
        "transition_time_s": None if math.isnan(t_reached) else t_reached - t_left,
        "max_altitude_deviation_m": float(sm[S_MAX_ALT_DEV]),
        "max_pitch_deviation_deg": float(sm[S_MAX_PITCH_DEV_DEG]),
        **thrust,
        "final_airspeed_m_s": float(sm[S_FINAL_AIRSPEED]),
    }


def left_corridor(sm: np.ndarray) -> bool | None:
    """Whether the run left the corridor (None: no corridor was checked)."""
    left = float(sm[S_LEFT_CORRIDOR])
    return None if math.isnan(left) else bool(left)


def max_gust_m_s(sm: np.ndarray) -> float:
    """The largest vertical wind met, or the largest horizontal one if none was vertical."""
    gust_w, gust_u = float(sm[S_MAX_WIND_W]), float(sm[S_MAX_WIND_U])
    return gust_w if gust_w != 0.0 else gust_u
