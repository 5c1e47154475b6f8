"""The fault row of one run: a failure as the sample step takes it
(:data:`tiltcli.sim.step.FAULT_TIME` ..), built from a :class:`Fault` (no batch, no
engine: :mod:`tiltcli.sim.scenarios` builds a scenario's row from here, and
:mod:`tiltcli.sim.faults` flies the analysis). See :mod:`tiltcli.sim.faults` for the
failure model (lateral policy, cross-shafting, reaction policies)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from tiltcli.config.schema import Config, Scenario
from tiltcli.physics import params as P
from tiltcli.sim import step as ST

#: sensor failures only a filter sees (flown with an estimator: tiltcli.sim.faults)
SENSOR_UNITS = ("pitot-drift", "pitch-gyro")
UNITS = ("wing-engine", "tail-engine", "tilt-actuator", "pitot", "altimeter", *SENSOR_UNITS)
ENGINE_UNITS = ("wing-engine", "tail-engine")
LATERAL = ("asymmetric", "shed-partner")
POLICIES = ("continue", "abort", "auto")


class FaultError(ValueError):
    """A failure that cannot be flown as asked (bad unit, time before the run, ...)."""


@dataclass(frozen=True)
class Fault:
    """One failure: ``unit`` (:data:`UNITS`) at ``time_s`` and its parameters."""

    unit: str
    time_s: float
    detection_delay_s: float = 0.5
    decay_time_s: float = 0.5
    lateral: str = "asymmetric"
    cross_shaft: bool = False
    tilt_rate_fraction: float = 0.0
    altimeter_step_m: float = 20.0

    def check(self, duration_s: float) -> None:
        """Refuse what cannot be flown (one-line :class:`FaultError`)."""
        if self.unit not in UNITS:
            raise FaultError(f"unknown unit {self.unit!r} (expected one of {', '.join(UNITS)})")
        if self.lateral not in LATERAL:
            raise FaultError(
                f"unknown lateral policy {self.lateral!r} (expected {' or '.join(LATERAL)})"
            )
        finite = (self.time_s, self.detection_delay_s, self.decay_time_s, self.altimeter_step_m)
        if not all(math.isfinite(v) for v in finite):
            raise FaultError("fault time, delay, decay and altimeter step must be finite")
        if self.time_s <= 0.0:
            raise FaultError(
                f"the failure must come after the run starts (time > 0 s, got {self.time_s:g})"
            )
        if self.time_s >= duration_s:
            raise FaultError(
                f"the failure at {self.time_s:g} s comes after the run ends ({duration_s:g} s)"
            )
        if self.detection_delay_s < 0.0 or self.decay_time_s < 0.0:
            raise FaultError("detection delay and decay time must be >= 0 s")
        if not 0.0 <= self.tilt_rate_fraction < 1.0:
            raise FaultError(
                f"tilt rate fraction must be in [0, 1) (got {self.tilt_rate_fraction:g})"
            )


def scenario_fault_rows(config: Config, scenario: Scenario) -> np.ndarray:
    """The fault row of a scenario's ``[[scenario.faults]]`` entry, [1, n] (shared by the
    batch's runs: :func:`tiltcli.sim.scenarios.build_batch` flies it in ``simulate``)."""
    item = scenario.faults[0]
    fault = _fault_of(item)
    fault.check(scenario.duration_s)
    decision = item.decision_speed_m_s if item.policy == "auto" else None
    return fault_row(config, fault, item.policy, decision)[None, :]


def _fault_of(item: Any) -> Fault:
    """The :class:`Fault` of a ``[[scenario.faults]]`` entry (the schema's model carries
    every field of it, by the same names)."""
    return Fault(**{f.name: getattr(item, f.name) for f in fields(Fault)})


def power_share(config: Config, fault: Fault | None) -> float:
    """The share of an engine's power each turning rotor gets after ``fault``: (N - 1) / N
    when the remaining engines drive every rotor through the cross-shaft, else 1 (each
    rotor keeps its own engine, or stops with it)."""
    if fault is None or fault.unit not in ENGINE_UNITS or not fault.cross_shaft:
        return 1.0
    pr = config.aircraft.propulsion
    n = pr.wing_engines + pr.tail_engines
    return (n - 1) / n


def group_fractions(config: Config, fault: Fault) -> tuple[float, float]:
    """(F1, F2) fractions of each group's rotors left turning after ``fault``, which
    scale its thrust limit (see the module docstring: lateral policy). Cross-shafted,
    every rotor turns: with ``model.power_limit = "on"`` the engine's loss is in the
    power (:func:`power_share`, solved by momentum theory at every sample), so the
    fractions are 1; with it off, hover momentum theory gives every rotor
    ((N - 1) / N)^(2/3) of its maximum (ideal induced power, T ~ P^(2/3))."""
    if fault.unit not in ENGINE_UNITS:
        return 1.0, 1.0
    pr = config.aircraft.propulsion
    n_w, n_t = pr.wing_engines, pr.tail_engines
    if fault.cross_shaft:
        if config.model.power_limit == "on":
            return 1.0, 1.0
        left = ((n_w + n_t - 1) / (n_w + n_t)) ** (2.0 / 3.0)
        return left, left
    lost = 1 if fault.lateral == "asymmetric" else 2
    if fault.unit == "wing-engine":
        return max(n_w - lost, 0) / n_w, 1.0
    return 1.0, max(n_t - lost, 0) / n_t


def threshold(policy: str, decision_speed_m_s: float | None) -> float:
    """The row's abort-below airspeed [m/s] of a reaction policy."""
    if policy == "continue":
        return -math.inf
    if policy == "abort":
        return math.inf
    if policy == "auto":
        if decision_speed_m_s is None or not math.isfinite(decision_speed_m_s):
            raise FaultError("policy auto needs a finite decision speed")
        return float(decision_speed_m_s)
    raise FaultError(f"unknown policy {policy!r} (expected one of {', '.join(POLICIES)})")


def fault_row(
    config: Config, fault: Fault | None, policy: str = "continue", decision_m_s: float | None = None
) -> np.ndarray:
    """The fault row of one run (layout: :data:`tiltcli.sim.step.FAULT_TIME` ..): no
    failure for ``fault`` None."""
    speed, tilt = P.schedule_table(config, "back")
    n = speed.shape[0]
    row = np.zeros(ST.FAULT_BACK_KNOTS + 2 * n)
    row[: ST.FAULT_DECAY_S] = ST.NO_FAULT
    row[ST.FAULT_DECAY_S : ST.FAULT_BACK_KNOTS] = ST.FAULT_DEFAULTS
    row[ST.FAULT_BACK_N] = n
    row[ST.FAULT_POWER_SHARE] = power_share(config, fault)
    row[ST.FAULT_BACK_KNOTS : ST.FAULT_BACK_KNOTS + n] = speed
    row[ST.FAULT_BACK_KNOTS + n :] = tilt
    if fault is None:
        return row
    f1, f2 = group_fractions(config, fault)
    row[ST.FAULT_TIME] = fault.time_s
    row[ST.FAULT_F1_LEFT], row[ST.FAULT_F2_LEFT] = f1, f2
    row[ST.FAULT_DELAY] = fault.detection_delay_s
    row[ST.FAULT_DECAY_S] = fault.decay_time_s
    if fault.unit == "tilt-actuator":
        row[ST.FAULT_TILT_RATE_LEFT] = fault.tilt_rate_fraction
    row[ST.FAULT_PITOT_FROZEN] = 1.0 if fault.unit == "pitot" else 0.0
    row[ST.FAULT_ALT_STEP] = fault.altimeter_step_m if fault.unit == "altimeter" else 0.0
    row[ST.FAULT_ABORT_BELOW] = threshold(policy, decision_m_s)
    return row
