"""One command's worth of simulation: scenario in, tables and metrics out."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from tiltcli.config.schema import Config, Scenario
from tiltcli.sim import metrics as M
from tiltcli.sim import scenarios as S

PAPER_MODEL = (
    ("model.lever_arms", "linear"),
    ("model.angle_of_attack", "zero-flight-path"),
    ("control.structure", "paper"),
    # the paper sizes the engines (2.4: PT6C-67A) and bounds its corridor by their maximum
    # power (4.3): its aircraft is power-limited, so its variant flies the power limit
    ("model.power_limit", "on"),
)


@dataclass
class Flight:
    tables: list[dict[str, np.ndarray]]
    labels: list[str]
    metrics: dict[str, Any]
    ok: bool


#: hover: airspeed under this [m/s] with the tilt within HOVER_TILT_BAND_DEG of 90 deg
HOVER_SPEED_M_S, HOVER_TILT_BAND_DEG, HOVER_TILT_DEG = 1.0, 0.5, 90.0


def back_metrics(table: dict[str, np.ndarray], start_s: float) -> dict[str, float | None]:
    """The back-conversion's own metrics from its table: ``time_to_hover_s``, from the
    start of the conversion to the first sample with the airspeed under 1 m/s and the tilt
    within 0.5 deg of 90 deg (None: never); ``time_to_settled_hover_s`` from the start to
    the sample after which it stays so to the end of the run (None: not in hover at the
    end); the pitch range flown (``min_pitch_deg``, ``max_pitch_deg``) over the whole
    run; ``max_tilt_deg`` the largest tilt."""
    t = np.asarray(table["time_s"], float)
    air = np.asarray(table["airspeed_m_s"], float)
    tilt = np.asarray(table["tilt_deg"], float)
    pitch = np.asarray(table["pitch_deg"], float)
    after = t >= start_s
    hover = after & (air < HOVER_SPEED_M_S) & (np.abs(tilt - HOVER_TILT_DEG) <= HOVER_TILT_BAND_DEG)
    idx = np.flatnonzero(hover)
    out = np.flatnonzero(~hover & after)
    settled = None
    if idx.size and hover[-1]:
        settled = float(t[out[-1] + 1] - start_s) if out.size else float(t[idx[0]] - start_s)
    return {
        "time_to_hover_s": float(t[idx[0]] - start_s) if idx.size else None,
        "time_to_settled_hover_s": settled,
        "min_pitch_deg": float(np.min(pitch)),
        "max_pitch_deg": float(np.max(pitch)),
        "max_tilt_deg": float(np.max(tilt)),
    }


def control_samples(config: Config, scenario: Scenario) -> int:
    """The control samples :func:`fly` flies in all, the total its ``progress`` counts up
    to: every run of the scenario's batch (the two step runs, or the one conversion)."""
    runs = 2 if scenario.kind == "step" else 1
    return runs * (round(scenario.duration_s * config.control.rate_hz) + 1)


def fly(
    config: Config,
    scenario: Scenario,
    estimator: str = "none",
    sensor_seed: int = 0,
    estimator_backend: str = "compiled",
    progress: Callable[[int], None] | None = None,
) -> Flight:
    """Fly ``scenario`` and compute its metrics (step: per stepped quantity).

    ``estimator`` "ekf" or "ukf" feeds the controller an estimate from noisy sensors
    (:mod:`tiltcli.sim.estimated`; ``estimator_backend`` "compiled", the numba filters,
    or "filterpy", the reference); the tables then carry ``est_*`` columns and the metrics
    the estimation RMSE next to the raw sensor RMSE. ``progress``: the estimator loop's
    (:func:`tiltcli.sim.estimated.run_with_estimator`; control samples flown)."""
    batch = S.build_batch(config, scenario)
    rmse: dict[str, Any] = {}
    consistency: dict[str, Any] = {}
    if estimator == "none":
        result = S.run(config, batch)
        tables = [result.table(k) for k in range(len(batch.labels))]
    else:
        from tiltcli.estimation.sensors import SensorSuite
        from tiltcli.sim.estimated import run_with_estimator

        result, estimates = run_with_estimator(
            config,
            batch,
            estimator,
            SensorSuite.from_mapping(config.estimation.sensors),
            sensor_seed,
            backend=estimator_backend,
            progress=progress,
        )
        tables = [est.merged(result.table(k)) for k, est in enumerate(estimates)]
        for label, est in zip(batch.labels, estimates, strict=True):
            rmse[label] = {**est.rmse, **est.measurement_rmse}
            if est.consistency:
                consistency[label] = est.consistency
    reasons = [result.reason(k) for k in range(len(batch.labels))]
    failed = [f"{lab}: {r}" for lab, r in zip(batch.labels, reasons, strict=True) if r]
    metrics: dict[str, Any]
    if scenario.kind == "step":
        ratings = (config.aircraft.f1_max_n, config.aircraft.f2_max_n)
        metrics = M.summarise_step(tables, scenario.step_time_s, ratings)
    else:
        metrics = M.result_metrics(result, 0, "transition")
        if scenario.direction == "back":
            metrics.update(back_metrics(tables[0], scenario.transition_start_s))
    metrics = {
        "status": "diverged" if failed else "ok",
        "diverged_reason": "; ".join(failed) or None,
        **metrics,
    }
    if rmse:
        metrics["estimator"] = estimator
        metrics["estimator_backend"] = estimator_backend
        metrics["estimation_rmse"] = rmse
    if consistency:  # judged by ESTIMATOR_CLAIMS: the run furthest from 95 % inside
        metrics["estimation_consistency"] = consistency
        fractions = [c["nis_inside_95"] for c in consistency.values()]
        metrics["nis_inside_95"] = max(fractions, key=lambda v: abs(v - 0.95))
    return Flight(tables, batch.labels, metrics, not failed)
