"""Scenarios: from a config and a scenario to a batch for the engine, and back to tables.

Step simulations (paper 6.1) fly two runs in one batch, run 0 the altitude step and run 1
the pitch step, from the trim of their mode. The conversion (7.3) starts in trimmed hover
and flies to trimmed aeroplane flight at the zero-pitch trim speed; the back-conversion
flies the reverse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tiltcli.config.schema import Config, Scenario
from tiltcli.controllers.law import MODE_NAMES
from tiltcli.physics import params as P
from tiltcli.physics import trim as trim_mod
from tiltcli.sim import engine as E


@dataclass
class Batch:
    """Everything the engine needs for one call."""

    x0: np.ndarray
    params: np.ndarray
    ref_alt: np.ndarray
    ref_theta: np.ndarray
    ref_speed: np.ndarray
    conversion_dir: np.ndarray
    conversion_start_s: np.ndarray
    altitude_hold: np.ndarray
    labels: list[str]
    n_steps: int
    wind: np.ndarray = field(default_factory=lambda: np.zeros((1, 1, 2)))
    delta: np.ndarray = field(default_factory=lambda: np.zeros((1, 1, 3)))


@dataclass
class SimResult:
    """Recorded series of every run: ``data[run, sample, column]`` (engine.R_* columns)."""

    data: np.ndarray
    status: np.ndarray
    t_stop_s: np.ndarray
    labels: list[str]
    f1_max_n: float
    f2_max_n: float
    summary: np.ndarray | None = None  # [run, engine.S_*]: folded in at every sample

    def ok(self, run: int) -> bool:
        return int(self.status[run]) == E.OK

    def reason(self, run: int) -> str | None:
        code = int(self.status[run])
        return None if code == E.OK else f"{E.REASONS[code]} at t = {self.t_stop_s[run]:.2f} s"

    def table(self, run: int, with_mode: bool = True) -> dict[str, np.ndarray]:
        """Columns of one run (rows up to where it stopped), in output units; ``mode`` as
        strings unless ``with_mode`` is False (campaign metrics do not need it)."""
        d = self.data[run]
        # rows after a stop are NaN and only ever trail: slice (a view), do not mask (a copy)
        d = d[: int(np.count_nonzero(np.isfinite(d[:, E.R_TIME])))]
        deg = np.degrees
        return {
            "time_s": d[:, E.R_TIME],
            "x_m": d[:, E.R_X],
            "altitude_m": d[:, E.R_ALT],
            "u_m_s": d[:, E.R_U],
            "w_m_s": d[:, E.R_W],
            "airspeed_m_s": d[:, E.R_AIRSPEED],
            "pitch_deg": deg(d[:, E.R_THETA]),
            "pitch_rate_deg_s": deg(d[:, E.R_Q]),
            "tilt_deg": deg(d[:, E.R_TAU]),
            "tilt_rate_deg_s": deg(d[:, E.R_TAU_DOT]),
            "tilt_cmd_deg": deg(d[:, E.R_TAU_CMD]),
            "tilt_desired_deg": deg(d[:, E.R_TAU_DES]),
            "f1_n": d[:, E.R_F1],
            "f2_n": d[:, E.R_F2],
            "f1_max_n": np.full(len(d), self.f1_max_n),
            "f2_max_n": np.full(len(d), self.f2_max_n),
            "altitude_ref_m": d[:, E.R_ALT_REF],
            "pitch_ref_deg": deg(d[:, E.R_THETA_CMD]),
            "speed_ref_m_s": d[:, E.R_SPEED_REF],
            "handover_weight": d[:, E.R_LAMBDA],
            "saturated": d[:, E.R_SATURATED],
            "gust_u_m_s": d[:, E.R_WIND_U],
            "gust_w_m_s": d[:, E.R_WIND_W],
            "mode": (
                np.array([MODE_NAMES[int(m)] for m in d[:, E.R_MODE]])
                if with_mode
                else d[:, E.R_MODE]
            ),
        }


def _steps(duration_s: float, config: Config) -> int:
    return round(duration_s * config.control.rate_hz)


def _times(n_steps: int, config: Config) -> np.ndarray:
    return np.arange(n_steps + 1) / config.control.rate_hz


def final_speed(config: Config, scenario: Scenario) -> float:
    """The conversion's end speed: the scenario's, or the zero-pitch aeroplane trim speed."""
    if scenario.final_speed_m_s > 0:
        return scenario.final_speed_m_s
    return trim_mod.zero_pitch_trim_speed(config, scenario.altitude_m)


def step_batch(config: Config, scenario: Scenario) -> Batch:
    """Two runs from the trim of the scenario's mode: altitude step, then pitch step."""
    if scenario.mode == "helicopter":
        tr = trim_mod.trim_hover(config, scenario.altitude_m)
        if scenario.speed_m_s != 0:
            raise ValueError("helicopter step starts from hover: scenario.speed_m_s must be 0")
        hold = np.array([1.0, 1.0])
    else:
        tr = trim_mod.trim_level(config, scenario.speed_m_s, scenario.altitude_m)
        hold = np.array([1.0, 0.0])  # pitch step flown in pitch-attitude mode (no altitude hold)
    n = _steps(scenario.duration_s, config)
    t = _times(n, config)
    stepped = (t >= scenario.step_time_s).astype(float)
    h0, th0 = scenario.altitude_m, tr.state[P.THETA]
    ref_alt = np.vstack([h0 + scenario.altitude_step_m * stepped, np.full_like(t, h0)])
    ref_theta = np.vstack(
        [np.full_like(t, th0), th0 + math.radians(scenario.pitch_step_deg) * stepped]
    )
    ref_speed = np.full((1, n + 1), tr.speed_m_s)
    return Batch(
        x0=np.vstack([tr.state, tr.state]),
        params=P.pack(config)[None, :],
        ref_alt=ref_alt,
        ref_theta=ref_theta,
        ref_speed=ref_speed,
        conversion_dir=np.zeros(1),
        conversion_start_s=np.zeros(1),
        altitude_hold=hold,
        labels=["altitude step", "pitch step"],
        n_steps=n,
    )


def transition_batch(config: Config, scenario: Scenario, n_runs: int = 1) -> Batch:
    """The conversion (forward: hover -> aeroplane; back: aeroplane -> hover)."""
    n = _steps(scenario.duration_s, config)
    t = _times(n, config)
    v_end = final_speed(config, scenario)
    ramp = np.clip((t - scenario.transition_start_s) * scenario.accel_ref_m_s2, 0.0, None)
    if scenario.direction == "forward":
        tr = trim_mod.trim_hover(config, scenario.altitude_m)
        speed = np.minimum(ramp, v_end)
        direction = 1.0
    else:
        tr = trim_mod.trim_level(config, v_end, scenario.altitude_m)
        speed = np.maximum(v_end - ramp, 0.0)
        direction = -1.0
    return Batch(
        x0=np.repeat(tr.state[None, :], n_runs, axis=0),
        params=P.pack(config)[None, :],
        ref_alt=np.full((1, n + 1), scenario.altitude_m),
        ref_theta=np.zeros((1, n + 1)),
        ref_speed=speed[None, :],
        conversion_dir=np.array([direction]),
        conversion_start_s=np.array([scenario.transition_start_s]),
        altitude_hold=np.ones(1),
        labels=[scenario.name] * n_runs,
        n_steps=n,
    )


def build_batch(config: Config, scenario: Scenario) -> Batch:
    return (
        step_batch(config, scenario)
        if scenario.kind == "step"
        else transition_batch(config, scenario)
    )


def run(
    config: Config,
    batch: Batch,
    record_every: int = 1,
    buffer: np.ndarray | None = None,
    corridor: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> SimResult:
    """Fly a batch through the compiled engine.

    ``record_every`` samples per recorded row (larger than the run: row 0 only; the
    summary is folded in at every sample whatever is recorded). ``buffer`` (optional) is
    a reusable float64 array of at least the recorded size; the result then views into
    it: take what is needed before the next call. ``corridor`` (speed [m/s], lowest and
    highest safe tilt [deg], NaN where none) lets the engine check every sample against the
    conversion corridor (summary column ``S_LEFT_CORRIDOR``)."""
    knot_tilt, knot_gains = P.gain_table(config)
    back = bool(np.any(np.asarray(batch.conversion_dir) < 0))
    sched_speed, sched_tilt = P.schedule_table(config, "back" if back else "forward")
    n_runs = batch.x0.shape[0]
    n_rec = batch.n_steps // record_every + 1
    size = n_runs * n_rec * E.N_REC
    if buffer is not None and buffer.size >= size and buffer.dtype == np.float64:
        out = buffer.reshape(-1)[:size].reshape(n_runs, n_rec, E.N_REC)
    else:
        out = np.empty((n_runs, n_rec, E.N_REC))
    status = np.zeros(n_runs, dtype=np.int64)
    t_stop = np.zeros(n_runs)
    summary = np.empty((n_runs, E.N_SUM))
    if corridor is None:
        corr_speed, corr_lo, corr_hi = np.zeros(0), np.zeros(0), np.zeros(0)
    else:
        corr_speed = np.ascontiguousarray(corridor[0], float)
        corr_lo = np.where(np.isfinite(corridor[1]), corridor[1], np.inf).astype(float)
        corr_hi = np.where(np.isfinite(corridor[2]), corridor[2], -np.inf).astype(float)
    E.run_batch(
        np.ascontiguousarray(batch.x0, dtype=float),
        np.ascontiguousarray(batch.params, dtype=float),
        knot_tilt,
        knot_gains,
        sched_speed,
        sched_tilt,
        np.ascontiguousarray(batch.ref_alt, float),
        np.ascontiguousarray(batch.ref_theta, float),
        np.ascontiguousarray(batch.ref_speed, float),
        np.asarray(batch.conversion_dir, float),
        np.asarray(batch.conversion_start_s, float),
        np.asarray(batch.altitude_hold, float),
        np.ascontiguousarray(batch.wind, float),
        np.ascontiguousarray(batch.delta, float),
        batch.n_steps,
        record_every,
        out,
        status,
        t_stop,
        corr_speed,
        corr_lo,
        corr_hi,
        summary,
    )
    a = config.aircraft
    return SimResult(out, status, t_stop, batch.labels, a.f1_max_n, a.f2_max_n, summary)
