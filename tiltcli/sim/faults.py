"""Single failures in the conversion: what is left, how the aircraft reacts, what survives.

A failure enters the one sample step (:mod:`tiltcli.sim.step`) as a *fault row* of the
batch (:func:`fault_row`); one batch flies every case of a map (:func:`fly_cases`).

Units that can fail (:data:`UNITS`):

``wing-engine`` / ``tail-engine``
    One engine of the wing (F1) or tail (F2) group out. Its share of the group's limit
    decays first-order with ``decay_time_s`` (rotor and engine run-down); the allocation
    learns of the loss after ``detection_delay_s`` and works within the reduced limit.
    The 3-DOF model cannot see roll, so the lateral asymmetry is a documented policy
    (:data:`LATERAL`): ``asymmetric`` keeps the n - 1 remaining engines of the group at
    full thrust (roll trimmed by means outside the model: an upper bound), ``shed-partner``
    shuts the failed engine's mirror partner down too (n - 2 left: roll balanced by
    symmetry, a lower bound). ``cross_shaft``: the remaining engines' power drives every
    rotor; with the rotor's thrust limited by the power it gets, momentum theory in hover
    (ideal induced power P = T^(3/2) / sqrt(2 rho A), Leishman 2006, Eq. 2.14) gives
    T ∝ P^(2/3) at a fixed disk area, so every rotor of both groups keeps
    ((N - 1) / N)^(2/3) of its maximum (N engines in all) and the roll asymmetry vanishes.
``tilt-actuator``
    The conversion actuator jammed where it is (``tilt_rate_fraction`` 0) or slowed to
    that fraction of ``tilt.rate_max_deg_s``.
``pitot`` / ``altimeter``
    The airspeed the law sees frozen at its value at the failure (the tilt schedule runs
    on it), or the altitude it sees off by ``altimeter_step_m``. With an estimator in the
    loop the failure is in the measurements the filter fuses (the pitot's reading frozen,
    every altimeter sample from the failure on stepped), and the law sees the filter's
    estimate of them (:func:`tiltcli.sim.estimator_engine.failed_sensors`).
``pitot-drift`` / ``pitch-gyro`` (:data:`SENSOR_UNITS`, with an estimator only)
    The pitot reading drifting by :data:`PITOT_DRIFT_M_S2`, or the pitch-rate gyro off by
    :data:`GYRO_BIAS_DEG_S`, from the failure on (:func:`sensor_fault_rows`). Whether the
    filter isolates them, and the pitot and altimeter failures, is its own doing
    (:mod:`tiltcli.estimation.parity`, the CUSUM); ``detection_delay_s`` is when the
    reaction policy acts.

Reaction after detection (:data:`POLICIES`): ``continue`` (finish the conversion),
``abort`` (back to hover: the run's conversion turns to the back-conversion law, its
tilt schedule and a hover speed reference, from the detection on), ``auto`` (abort when
the airspeed at detection is below the decision speed, else continue). In turbulence
(:func:`turbulence_map`) auto keeps the calm map's decision speed of its unit and
decides run by run on the airspeed that run meets at its detection (the turbulence's
gusts included), so a cell can abort in some runs and continue in others (``p_abort``).

Outcome of a case (:func:`outcome`): **held** when flown to the end with the
:data:`FAULT_CLAIMS` kept (altitude within the paper's 10 m, pitch excursion within
12 deg (the back-conversion's bound), the destination reached: aeroplane mode for
continue, hover for abort);
**degraded** when flown to the end but a claim fails (reason: which); **lost** when the
run diverged (ground, pitch past its limit, thrust held at a limit too long, NaN).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from tiltcli.config.schema import Config, Scenario
from tiltcli.sim import campaign as C
from tiltcli.sim import claims as CL
from tiltcli.sim import columns as COL
from tiltcli.sim import scenarios as S
from tiltcli.sim import summary as SM
from tiltcli.sim.fault_rows import (  # noqa: F401  (the failure model, re-exported)
    ENGINE_UNITS,
    LATERAL,
    POLICIES,
    SENSOR_UNITS,
    UNITS,
    Fault,
    FaultError,
    _fault_of,
    fault_row,
    group_fractions,
    scenario_fault_rows,
    threshold,
)
from tiltcli.sim.requests import SEED_MAX

#: the sensor failures of :data:`SENSOR_UNITS` (a drift of the pitot [m/s per s], a
#: pitch-rate gyro bias step [deg/s]): the ``SF_*`` rows of
#: :mod:`tiltcli.sim.estimator_engine`, flown only with an estimator (the law fed the truth
#: does not read these sensors)
PITOT_DRIFT_M_S2 = 1.0
GYRO_BIAS_DEG_S = 2.0
#: the estimator runs of a map are flown this many at a time (the logs keep ~50 floats a
#: sample and run: 32 runs of 150 s are 190 MB)
ESTIMATED_CHUNK = 32
OUTCOMES = ("held", "degraded", "lost")
PITCH_EXCURSION_LIMIT_DEG = CL.BACK_PITCH_MAX_DEG  # the back-conversion's bound (issue 15)
HOVER_TILT_DEG = 89.5
AEROPLANE_TILT_DEG = 0.5
HOVER_HOLD_S = 10.0

FAULT_CLAIMS: tuple[CL.Claim, ...] = (
    CL.Claim(
        "max_altitude_deviation_m",
        "<=",
        CL.ALTITUDE_LIMIT_M,
        "paper 7.4 bound: altitude within 10 m of the start",
    ),
    CL.Claim(
        "max_pitch_deviation_deg",
        "<=",
        PITCH_EXCURSION_LIMIT_DEG,
        "pitch excursion within 12 deg (as the back-conversion)",
    ),
    CL.Claim(
        "destination_reached",
        "exists",
        0.0,
        "aeroplane mode (continue: tilt under 0.5 deg at the end) or hover (abort: tilt "
        "above 89.5 deg, mean ground speed under 1 m/s over the last 10 s)",
    ),
)


def case_from_scenario(item: Any) -> Case:
    """The :class:`Case` of one ``[[scenario.faults]]`` entry (the schema's model)."""
    decision = item.decision_speed_m_s if item.policy == "auto" else None
    return Case(_fault_of(item), item.policy, decision)


@dataclass(frozen=True)
class Case:
    """One run of a fault batch: the failure (None: the unfailed reference), the policy."""

    fault: Fault | None
    policy: str = "continue"
    decision_m_s: float | None = None

    @property
    def label(self) -> str:
        if self.fault is None:
            return "no failure"
        return f"{self.fault.unit} at {self.fault.time_s:g} s, {self.policy}"


def check_scenario(scenario: Scenario) -> None:
    """Faults are analysed in the forward conversion (hover to aeroplane)."""
    if scenario.kind != "transition" or scenario.direction != "forward":
        raise FaultError(
            "tiltcli fault flies the forward conversion: use a transition scenario with "
            f"direction forward (got kind {scenario.kind}, direction {scenario.direction})"
        )


@dataclass(frozen=True)
class Turbulence:
    """Dryden turbulence (MIL-F-8785C) over a fault batch: ``severity`` light, moderate
    or severe; run k draws its noise from ``seeds[k]``."""

    severity: str
    seeds: tuple[int, ...]


def fault_batch(
    config: Config, scenario: Scenario, cases: list[Case], turbulence: Turbulence | None = None
) -> S.Batch:
    """One batch flying every case from the conversion's start (trimmed hover)."""
    check_scenario(scenario)
    for c in cases:
        if c.fault is not None:
            c.fault.check(scenario.duration_s)
    batch = S.transition_batch(config, scenario, n_runs=len(cases))
    batch.fault = np.array([fault_row(config, c.fault, c.policy, c.decision_m_s) for c in cases])
    batch.labels = [c.label for c in cases]
    if turbulence is not None:
        from tiltcli.physics import gusts as G

        par = G.dryden_parameters(scenario.altitude_m, turbulence.severity)
        floor = config.model.gust_airspeed_floor_m_s
        batch.turbulence = np.array(
            [[par.sigma_u_m_s, par.sigma_w_m_s, par.length_u_m, par.length_w_m, floor]]
        )
        noise = np.empty((len(cases), batch.n_steps + 1, 3))
        for k, seed in enumerate(turbulence.seeds):
            G.gust_noise(seed, noise[k])
        batch.noise = noise
    return batch


@dataclass
class Flown:
    """A flown fault batch: the engine's result, the cases and their rows (metrics); with
    an estimator, each run's estimates (:class:`tiltcli.sim.estimated.RunEstimates`)."""

    result: S.SimResult
    cases: list[Case]
    rows: list[dict[str, Any]]
    record_every: int
    estimates: list[Any] | None = None


def fly_cases(
    config: Config,
    scenario: Scenario,
    cases: list[Case],
    record_every: int = 25,
    turbulence: Turbulence | None = None,
    estimator: tuple[str, str, int] | None = None,
) -> Flown:
    """Fly ``cases`` as ONE batch through the compiled engine (numba threads over runs).

    ``estimator`` (kind "ekf" or "ukf", backend "compiled" or "filterpy", sensor seed):
    the controller flies on the filter's estimate from noisy sensors, and a failed pitot
    or altimeter corrupts what the filter fuses (as ``simulate --estimator`` with the
    failure in ``[[scenario.faults]]``); each row adds the estimation RMSE."""
    if estimator is not None and len(cases) > ESTIMATED_CHUNK:  # the logs: ~50 floats a sample
        parts = [
            fly_cases(
                config, scenario, cases[i : i + ESTIMATED_CHUNK], record_every, None, estimator
            )
            for i in range(0, len(cases), ESTIMATED_CHUNK)
        ]
        r0 = parts[0].result
        joined = S.SimResult(
            np.concatenate([f.result.data for f in parts]),
            np.concatenate([f.result.status for f in parts]),
            np.concatenate([f.result.t_stop_s for f in parts]),
            [lab for f in parts for lab in f.result.labels],
            r0.f1_max_n,
            r0.f2_max_n,
            np.concatenate([f.result.summary for f in parts if f.result.summary is not None]),
        )
        rows = [r for f in parts for r in f.rows]
        return Flown(
            joined, cases, rows, record_every, [e for f in parts for e in f.estimates or []]
        )
    batch = fault_batch(config, scenario, cases, turbulence)
    estimates = None
    if estimator is None:
        result = S.run(config, batch, record_every=record_every)
    else:
        from tiltcli.estimation.sensors import SensorSuite
        from tiltcli.sim.estimated import run_with_estimator

        kind, backend, seed = estimator
        suite = SensorSuite.from_mapping(config.estimation.sensors)
        result, estimates = run_with_estimator(
            config,
            batch,
            kind,
            suite,
            seed,
            record_every=record_every,
            backend=backend,
            noise_seeds=[[seed, 0]] * len(cases),  # every case the same sensor noise
            sensor_faults=sensor_fault_rows(cases),
        )
    rows = [case_metrics(config, result, k, c, record_every) for k, c in enumerate(cases)]
    for row, est in zip(rows, estimates or (), strict=False):
        row.update({**est.rmse, **est.measurement_rmse, **est.consistency})
    return Flown(result, cases, rows, record_every, estimates)


def sensor_fault_rows(cases: list[Case]) -> np.ndarray:
    """The sensor-fault rows of ``cases`` [N, N_SENSOR_FAULT] (no failed sensor unless
    the case's unit is one of :data:`SENSOR_UNITS`: the pitot and the altimeter fail
    through the fault row, :func:`tiltcli.sim.estimator_engine.failed_sensors`)."""
    from tiltcli.estimation import sensors as SN
    from tiltcli.sim import estimator_engine as EE

    rows = np.repeat(EE.no_sensor_fault(), len(cases), axis=0)
    for row, case in zip(rows, cases, strict=True):
        f = case.fault
        if f is not None and f.unit == "pitot-drift":
            row[[EE.SF_CHANNEL, EE.SF_TIME, EE.SF_RATE]] = SN.AIRSPEED, f.time_s, PITOT_DRIFT_M_S2
        elif f is not None and f.unit == "pitch-gyro":
            row[[EE.SF_CHANNEL, EE.SF_TIME]] = SN.PITCH_RATE, f.time_s
            row[EE.SF_STEP] = math.radians(GYRO_BIAS_DEG_S)
    return rows


def _at(rows: np.ndarray, t: float, dt_row: float, slot: int) -> float:
    i = min(max(round(t / dt_row), 0), rows.shape[0] - 1)
    return float(rows[i, slot])


def case_metrics(
    config: Config, result: S.SimResult, k: int, case: Case, record_every: int
) -> dict[str, Any]:
    """One case's row: altitude loss, pitch excursion, time at the thrust limit, the
    reaction taken, the outcome and its reason."""
    assert result.summary is not None
    sm = result.summary[k]
    rows = result.rows(k)
    dt_row = record_every / config.control.rate_hz
    h0 = float(sm[SM.S_ALT0])
    alt = -rows[:, COL.SLOT["altitude_m"]]  # recorded as z (down)
    f = case.fault
    t_det = f.time_s + f.detection_delay_s if f is not None else math.nan
    air = COL.SLOT["airspeed_m_s"]
    row: dict[str, Any] = {
        "unit": f.unit if f is not None else "none",
        "failure_time_s": f.time_s if f is not None else None,
        "policy": case.policy,
        "airspeed_at_detection_m_s": (
            _at(rows, t_det, dt_row, air) if f is not None and rows.shape[0] else None
        ),
        "status": "ok" if result.ok(k) else "diverged",
        "diverged_reason": result.reason(k),
        "altitude_loss_m": float(max(h0 - np.min(alt), 0.0)) if alt.size else None,
        "max_altitude_deviation_m": float(sm[SM.S_MAX_ALT_DEV]),
        "max_pitch_deviation_deg": float(sm[SM.S_MAX_PITCH_DEV_DEG]),
        "f1_at_limit_s": float(sm[SM.S_F1_SAT_S]),
        "f2_at_limit_s": float(sm[SM.S_F2_SAT_S]),
        "time_at_thrust_limit_s": float(max(sm[SM.S_F1_SAT_S], sm[SM.S_F2_SAT_S])),
    }
    final_tilt = float(rows[-1, COL.SLOT["tilt_deg"]]) * COL.DEG if rows.shape[0] else math.nan
    final_air = float(rows[-1, air]) if rows.shape[0] else math.nan
    aborting = f is not None and _aborted(case, row["airspeed_at_detection_m_s"])
    row["reaction"] = "abort" if aborting else "continue"
    if aborting:
        # hover: the nacelles up and the ground speed under 1 m/s over the last 10 s (the
        # airspeed in hover carries the turbulence's own gusts)
        last = rows[-max(1, round(HOVER_HOLD_S / dt_row)) :, COL.SLOT["u_m_s"]]
        hovering = last.size > 0 and float(np.mean(np.abs(last))) < CL.HOVER_SPEED_M_S
        reached = hovering and final_tilt > HOVER_TILT_DEG
    else:
        reached = final_tilt < AEROPLANE_TILT_DEG
    row["final_tilt_deg"] = final_tilt
    row["final_airspeed_m_s"] = final_air
    row["destination_reached"] = 1.0 if (reached and result.ok(k)) else None
    row["outcome"], row["reason"] = outcome(row)
    return row


def _aborted(case: Case, v_detect: float | None) -> bool:
    """The reaction the step latched (the same rule: abort below the threshold)."""
    limit = threshold(case.policy, case.decision_m_s)
    return v_detect is not None and v_detect < limit


def outcome(row: dict[str, Any]) -> tuple[str, str]:
    """(held | degraded | lost, reason) of a case row (see the module docstring)."""
    if row["status"] != "ok":
        return "lost", str(row["diverged_reason"])
    failed = [r["claim"] for r in CL.check_claims(row, FAULT_CLAIMS) if not r["pass"]]
    if failed:
        return "degraded", "; ".join(str(c) for c in failed) + " failed"
    return "held", "claims kept"


def failure_times(start_s: float, end_s: float, every_s: float, after_s: float) -> np.ndarray:
    """Failure times from the conversion's start to ``after_s`` past its end."""
    n = math.floor((end_s + after_s - start_s) / every_s + 1e-9)
    return start_s + every_s * np.arange(n + 1)


def nominal(
    config: Config, scenario: Scenario, estimator: tuple[str, str, int] | None = None
) -> dict[str, Any]:
    """The unfailed conversion: its start and end times [s] and airspeed history."""
    flown = fly_cases(config, scenario, [Case(None)], record_every=1, estimator=estimator)
    res = flown.result
    assert res.summary is not None
    sm = res.summary[0]
    t_left, t_end = float(sm[SM.S_T_LEFT]), float(sm[SM.S_T_REACHED])
    table = res.table(0)
    return {
        "start_s": float(scenario.transition_start_s),
        "tilt_left_s": t_left,
        "end_s": t_end,
        "time_s": table["time_s"],
        "airspeed_m_s": table["airspeed_m_s"],
        "ok": bool(res.ok(0)) and math.isfinite(t_end),
    }


def map_cases(times: np.ndarray, units: Sequence[str], template: Fault) -> list[Case]:
    """Every unit x failure time x {continue, abort}."""
    return [
        Case(replace(template, unit=u, time_s=float(t)), policy)
        for u in units
        for t in times
        for policy in ("continue", "abort")
    ]


def decision(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The conversion decision point of one unit's map rows (continue and abort per
    failure time): the threshold on the airspeed at detection that keeps the most cases
    held with "abort below, continue above", and how far it covers the map."""
    by_time: dict[float, dict[str, dict[str, Any]]] = {}
    for r in rows:
        by_time.setdefault(r["failure_time_s"], {})[r["policy"]] = r
    times = sorted(by_time)
    v = [by_time[t]["continue"]["airspeed_at_detection_m_s"] or 0.0 for t in times]
    cont = [by_time[t]["continue"]["outcome"] == "held" for t in times]
    abort = [by_time[t]["abort"]["outcome"] == "held" for t in times]
    n = len(times)
    best, best_s = -1, 0
    for s in range(n + 1):  # abort for cells before s, continue from s on
        held = sum(abort[:s]) + sum(cont[s:])
        if held > best:
            best, best_s = held, s
    if best_s == 0:
        speed = 0.0
    elif best_s == n:
        speed = math.inf
    else:
        speed = 0.5 * (v[best_s - 1] + v[best_s])
    either = [a or c for a, c in zip(abort, cont, strict=True)]
    clean = best == n
    k_abort = next((i for i, a in enumerate(abort) if not a), n)  # abort holds before it
    k_cont = n - next((i for i, c in enumerate(reversed(cont)) if not c), n)  # and from it
    return {
        "decision_speed_m_s": speed,
        "abort_holds_up_to_m_s": v[k_abort - 1] if k_abort > 0 else None,
        "continue_holds_from_m_s": v[k_cont] if k_cont < n else None,
        "cells": n,
        "held_with_rule": best,
        "held_with_best_policy": int(sum(either)),
        "clean": clean,
        "neither_holds_at_s": [t for t, e in zip(times, either, strict=True) if not e],
    }


def fraction_survivable(
    rows: list[dict[str, Any]], start_s: float, end_s: float, outcomes: tuple[str, ...]
) -> float | None:
    """Fraction of the conversion's failure times (start to end) at which the better of
    continue and abort ends in one of ``outcomes``."""
    by_time: dict[float, bool] = {}
    for r in rows:
        t = r["failure_time_s"]
        if start_s - 1e-9 <= t <= end_s + 1e-9:
            by_time[t] = by_time.get(t, False) or r["outcome"] in outcomes
    return (sum(by_time.values()) / len(by_time)) if by_time else None


def _left_at_trim(
    config: Config, fault: Fault, f1: float, f2: float, tr: Any, speed: float, altitude_m: float
) -> tuple[float, float]:
    """(F1, F2) [N] the groups have left after ``fault`` at a trim point: the thrust
    limits' fractions ``f1``, ``f2`` and, with ``model.power_limit = "on"``, no more than
    the engines left give there (the plant's model,
    :func:`tiltcli.physics.propulsion.rotor_thrust_at_power`, in level flight)."""
    from tiltcli.physics import params as P
    from tiltcli.physics import propulsion as PR
    from tiltcli.physics.atmosphere import density_scalar
    from tiltcli.sim.fault_rows import power_share

    a = config.aircraft
    left1, left2 = f1 * a.f1_max_n, f2 * a.f2_max_n
    if config.model.power_limit != "on":
        return left1, left2
    p = P.pack(config)
    rho = float(density_scalar(altitude_m))
    phi = math.radians(tr.theta_deg + tr.tilt_deg)
    axial, edge = speed * math.cos(phi), abs(speed * math.sin(phi))
    available = power_share(config, fault) * float(PR.rotor_power_available(rho, p))
    rotor = float(PR.rotor_thrust_at_power(available, axial, edge, rho, p, math.nan)[0])
    pr = a.propulsion
    return min(left1, pr.wing_engines * f1 * rotor), min(left2, pr.tail_engines * f2 * rotor)


def trim_table(
    config: Config, altitude_m: float, lateral: str = "asymmetric", cross_shaft: bool = False
) -> list[dict[str, Any]]:
    """Trim with a failed engine at hover, each design point and the aeroplane trim: the
        thrusts level flight needs (the 3-DOF trim does not see which engine gives them)
        against what the group has left (with the power limit on, no more than its engines left
    give there: :func:`_left_at_trim`). At a design point the trim is steady level flight at
        its speed with pitch 0 (the conversion's design pitch) and the tilt solved
        (:func:`tiltcli.physics.trim.trim_free_tilt`); ``tilt_deg`` is that tilt. ``margin``:
        min over groups of left / needed - 1 (trimmable when >= 0)."""
    from tiltcli.physics import trim as T

    points = [("hover", 90.0, 0.0)]
    points += [
        (f"design point {dp.tilt_deg:g} deg", dp.tilt_deg, dp.speed_m_s)
        for dp in sorted(config.control.design_points, key=lambda d: -d.tilt_deg)
    ]
    v_aero = T.zero_pitch_trim_speed(config, altitude_m)
    points.append(("aeroplane", 0.0, v_aero))
    a = config.aircraft
    out = []
    for name, tilt, speed in points:
        tr = (
            T.trim_hover(config, altitude_m)
            if speed == 0.0
            else T.trim_level(config, speed, altitude_m, 0.0)
            if tilt == 0.0
            else T.trim_free_tilt(config, speed, altitude_m, 0.0)
        )
        for unit in ENGINE_UNITS:
            failed = Fault(unit, 1.0, lateral=lateral, cross_shaft=cross_shaft)
            f1, f2 = group_fractions(config, failed)
            left1, left2 = _left_at_trim(config, failed, f1, f2, tr, speed, altitude_m)
            r1, r2 = left1 / tr.f1_n, left2 / max(tr.f2_n, 1e-9)
            margin = min(r1, r2) - 1.0
            out.append(
                {
                    "point": name,
                    "tilt_deg": tr.tilt_deg,
                    "speed_m_s": speed,
                    "pitch_deg": tr.theta_deg,
                    "unit": unit,
                    "f1_need_w": tr.f1_n / a.weight_n,
                    "f2_need_w": tr.f2_n / a.weight_n,
                    "f1_left_w": left1 / a.weight_n,
                    "f2_left_w": left2 / a.weight_n,
                    "trimmable": margin >= 0.0,
                    "margin": margin,
                }
            )
    return out


__all__ = [
    "FAULT_CLAIMS",
    "LATERAL",
    "OUTCOMES",
    "POLICIES",
    "UNITS",
    "Case",
    "Fault",
    "FaultError",
    "decision",
    "fault_batch",
    "fault_row",
    "fly_cases",
    "group_fractions",
    "map_cases",
    "trim_table",
    "turbulence_map",
    "turbulence_summary",
]


def run_map(
    config: Config,
    scenario: Scenario,
    template: Fault,
    units: Sequence[str] = UNITS,
    *,
    every_s: float = 0.5,
    after_s: float = 5.0,
    fly_auto: bool = False,
    replicates: int = 0,
    estimator: tuple[str, str, int] | None = None,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The fault map: every unit x failure time x {continue, abort} and the unfailed
    reference (unit "none", the first row: every cell reads against its altitude loss and
    pitch excursion, also ``summary["reference"]``), flown in engine calls of about
    :data:`tiltcli.sim.campaign.PART_S` each (:func:`tiltcli.sim.campaign.in_parts`, so
    that Ctrl-C is answered between them); each unit's decision point from it, and the
    auto rule's rows: taken from the map (:func:`derived_auto`), or with ``fly_auto``
    flown as a second batch. Returns the case rows and the summary (``summary.json``).
    ``replicates``: the turbulent runs per cell to follow, refused with the map before
    any is flown past :data:`tiltcli.sim.requests.FAULT_MAP_RUNS_MAX`. ``estimator``
    (kind, backend, sensor seed; :func:`fly_cases`): every case flies on the filter's
    estimate, with the same sensor noise (so the auto rule's rows can still be taken from
    their twins), and the sensor units (:data:`SENSOR_UNITS`) can be mapped."""
    import time

    from tiltcli.sim.requests import check_fault_map

    for u in units:
        if u not in UNITS:
            raise FaultError(f"unknown unit {u!r} (expected one of {', '.join(UNITS)})")
        if u in SENSOR_UNITS and estimator is None:
            raise FaultError(f"unit {u!r} is a sensor only a filter reads: give --estimator")
    nom = nominal(config, scenario, estimator)
    if not nom["ok"]:
        raise FaultError("the unfailed conversion does not complete: no fault map to draw")
    try:
        check_fault_map(len(units), nom["end_s"] + after_s - nom["start_s"], every_s, replicates)
    except ValueError as exc:
        raise FaultError(str(exc)) from None
    times = failure_times(nom["start_s"], nom["end_s"], every_s, after_s)
    replace(template, time_s=float(times[-1])).check(scenario.duration_s)
    t0 = time.perf_counter()
    cases = [*map_cases(times, units, template), Case(None)]
    flown = C.in_parts(
        lambda part: fly_cases(config, scenario, part, estimator=estimator).rows, cases
    )
    rows, ref = flown[:-1], flown[-1]
    units_out: dict[str, Any] = {}
    for u in units:
        mine = [r for r in rows if r["unit"] == u]
        dec = decision(mine)
        dec["airspeed_at_detection_m_s"] = [
            r["airspeed_at_detection_m_s"] for r in mine if r["policy"] == "continue"
        ]
        units_out[u] = dec
    if fly_auto:
        auto = [
            Case(replace(template, unit=u, time_s=float(t)), "auto", _finite(units_out[u]))
            for u in units
            for t in times
        ]
        rows = rows + fly_cases(config, scenario, auto, estimator=estimator).rows
    else:
        rows = rows + derived_auto(rows, {u: _finite(units_out[u]) for u in units})
    flight_s = time.perf_counter() - t0
    for u in units:
        _unit_summary(units_out[u], [r for r in rows if r["unit"] == u], nom)
    rows = [ref, *rows]
    summary = {
        "runs": len(rows),
        "reference": ref,
        "flight_time_s": flight_s,
        "failure_times_s": [float(t) for t in times],
        "conversion": {
            "start_s": nom["start_s"],
            "end_s": nom["end_s"],
            "time_s": [float(t) for t in nom["time_s"][::10]],
            "v_m_s": [float(v) for v in nom["airspeed_m_s"][::10]],
        },
        "fault": {k: v for k, v in template.__dict__.items() if k not in ("unit", "time_s")},
        "duration_s": scenario.duration_s,
        "estimator": None if estimator is None else estimator[0],
        "claims": [c.source for c in FAULT_CLAIMS],
        "units": units_out,
    }
    return rows, summary


def derived_auto(rows: list[dict[str, Any]], speeds: dict[str, float]) -> list[dict[str, Any]]:
    """The auto rule's rows without flying them: a run is deterministic and identical to
    its continue and abort twins up to the detection, where the step latches the reaction
    from the airspeed it sees then (the recorded ``airspeed_at_detection_m_s``); so an auto
    case is its abort twin below the decision speed and its continue twin above
    (tests/test_faults.py flies both and compares)."""
    twins = {(r["unit"], r["failure_time_s"], r["policy"]): r for r in rows}
    out = []
    for (unit, t, policy), r in twins.items():
        if policy != "continue":
            continue
        v = r["airspeed_at_detection_m_s"]
        twin = twins[(unit, t, "abort" if v is not None and v < speeds[unit] else "continue")]
        out.append({**twin, "policy": "auto"})
    return out


def turbulence_map(
    config: Config,
    scenario: Scenario,
    template: Fault,
    units: list[str],
    times: list[float],
    severity: str,
    runs: int,
    seed: int = 0,
    decisions: dict[str, float] | None = None,
) -> list[dict[str, Any]]:
    """The probability of each outcome per cell (unit x failure time x policy) in Dryden
    turbulence of ``severity``: ``runs`` replicates, each ONE batch of every case; the
    policies of a cell share the replicate's noise (common random numbers), and one
    unfailed run per replicate (unit "none": the reference). ``decisions`` (unit ->
    decision speed at detection [m/s], the calm map's: :func:`auto_thresholds`): the cells
    are also flown with ``auto``, which in turbulence aborts or continues run by run, from
    the airspeed that run meets at its detection. Returns one row per cell with p_held,
    p_degraded, p_lost and p_abort (the fraction of runs whose reaction was abort)."""
    if runs < 1:
        raise FaultError(f"--runs must be at least 1 (got {runs})")
    if not 0 <= seed <= SEED_MAX:
        raise FaultError(f"--seed must be within 0-{SEED_MAX} (got {seed})")
    pairs = map_cases(np.asarray(times), units, template)
    cases = [*pairs, Case(None)]
    cell = [i // 2 for i in range(len(cases))]  # continue and abort twins share a cell
    if decisions is not None:
        for i in range(0, len(pairs), 2):
            fault = pairs[i].fault
            assert fault is not None
            cases.append(Case(fault, "auto", decisions[fault.unit]))
            cell.append(i // 2)
    counts: dict[tuple[str, float, str], dict[str, int]] = {}
    for j in range(runs):
        seeds = [(c, _cell_seed(seed, j, k)) for c, k in zip(cases, cell, strict=True)]
        for r in C.in_parts(lambda part: _turbulent(config, scenario, part, severity), seeds):
            key = (r["unit"], r["failure_time_s"] or 0.0, r["policy"])
            c = counts.setdefault(key, dict.fromkeys((*OUTCOMES, "abort"), 0))
            c[r["outcome"]] += 1
            c["abort"] += r["reaction"] == "abort"
    return [
        {
            "unit": u,
            "failure_time_s": t,
            "policy": pol,
            "runs": runs,
            **{f"p_{o}": c[o] / runs for o in (*OUTCOMES, "abort")},
        }
        for (u, t, pol), c in counts.items()
    ]


def _turbulent(config: Config, scenario: Scenario, part: list[Any], severity: str) -> list[Any]:
    """The rows of (case, seed) pairs flown in ``severity`` turbulence (one batch)."""
    cases, seeds = [c for c, _ in part], tuple(s for _, s in part)
    return fly_cases(config, scenario, cases, turbulence=Turbulence(severity, seeds)).rows


def _cell_seed(seed: int, replicate: int, cell: int) -> int:
    """The turbulence seed of one cell in one replicate (every policy of the cell)."""
    state = np.random.SeedSequence(int(seed), spawn_key=(replicate, cell)).generate_state(
        1, dtype=np.uint64
    )
    return int(state[0])


def auto_thresholds(summary: dict[str, Any]) -> dict[str, float]:
    """Each unit's auto threshold [m/s at detection] from a calm map's summary
    (:func:`run_map`): its decision speed (always abort: a huge speed)."""
    return {u: _finite(dec) for u, dec in summary["units"].items()}


def turbulence_summary(
    probs: list[dict[str, Any]], summary: dict[str, Any], severity: str, runs: int, seed: int
) -> dict[str, Any]:
    """Per unit, over the conversion's failure times: the fraction at which the better of
    continue and abort is held in every turbulent run and its lowest P(held); with auto
    flown, the same for auto (its threshold the calm map's decision speed), its mean
    P(held), and the cells where it falls short of the better fixed policy."""
    conv = summary["conversion"]
    ref = next((p for p in probs if p["unit"] == "none"), None)
    out: dict[str, Any] = {
        "severity": severity,
        "runs": runs,
        "seed": seed,
        "p_held_without_failure": ref["p_held"] if ref else None,
        "auto_from": "the calm map's decision speed per unit (abort below it at detection)",
        "units": {},
    }
    inside = [
        p for p in probs if conv["start_s"] - 1e-9 <= p["failure_time_s"] <= conv["end_s"] + 1e-9
    ]
    for unit in summary["units"]:
        best: dict[float, float] = {}
        auto: dict[float, float] = {}
        for p in inside:
            if p["unit"] != unit:
                continue
            t = p["failure_time_s"]
            if p["policy"] == "auto":
                auto[t] = p["p_held"]
            else:
                best[t] = max(best.get(t, 0.0), p["p_held"])
        u = _held_fractions(best, "best_policy")
        if auto:
            u |= _held_fractions(auto, "auto")
            u["mean_p_held_auto"] = sum(auto.values()) / len(auto)
            u["auto_below_best_at_s"] = [t for t in sorted(auto) if auto[t] < best.get(t, 0.0)]
        out["units"][unit] = u
    return out


def _held_fractions(p_held: dict[float, float], name: str) -> dict[str, Any]:
    return {
        f"fraction_always_held_{name}": (
            sum(v == 1.0 for v in p_held.values()) / len(p_held) if p_held else None
        ),
        f"min_p_held_{name}": min(p_held.values()) if p_held else None,
    }


def _finite(dec: dict[str, Any]) -> float:
    """The decision speed as the auto rule's threshold (always abort, infinite or None
    once summarised: a huge speed)."""
    v = dec["decision_speed_m_s"]
    return 1e9 if v is None or not math.isfinite(v) else float(v)


def _unit_summary(dec: dict[str, Any], rows: list[dict[str, Any]], nom: dict[str, Any]) -> None:
    """Survivable fractions of the conversion and the auto rule's record into ``dec``."""
    best = [r for r in rows if r["policy"] in ("continue", "abort")]
    start, end = nom["start_s"], nom["end_s"]
    dec["fraction_held_best_policy"] = fraction_survivable(best, start, end, ("held",))
    dec["fraction_not_lost_best_policy"] = fraction_survivable(
        best, start, end, ("held", "degraded")
    )
    auto = [r for r in rows if r["policy"] == "auto"]
    if auto:
        dec["auto_held"] = sum(r["outcome"] == "held" for r in auto)
        dec["auto_cells"] = len(auto)
        dec["fraction_held_auto"] = fraction_survivable(auto, start, end, ("held",))
    if dec["decision_speed_m_s"] == math.inf:
        dec["decision_speed_m_s"] = None
        dec["rule"] = "always abort"
    elif dec["decision_speed_m_s"] == 0.0:
        dec["rule"] = "always continue"
    else:
        dec["rule"] = f"abort below {dec['decision_speed_m_s']:.1f} m/s at detection, else continue"
