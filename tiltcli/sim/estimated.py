"""The closed loop with a state estimator: sensors -> Kalman filter -> control law -> plant.

:func:`tiltcli.sim.engine.run_batch` feeds the controller the true state. Here every
control sample

1. samples the sensors on the true state (with the batch's wind: the pitot reads airspeed),
2. fuses the new samples in the estimator (``update``),
3. runs :func:`tiltcli.controllers.law.control_step` on the ESTIMATED state and airspeed,
   the speed loop's acceleration taken from the filter's model at the estimate (the
   truth-fed engine differences the true speed; differencing an estimate amplifies its
   noise a hundredfold),
4. records and checks divergence on the TRUE state (codes and reasons of the engine),
5. propagates the estimator with the applied controls (``predict``) and the plant with
   the same controls plus the batch's wind and disturbance forces (``rk4_step``,
   ``plant_substeps`` per sample).

Everything else (references, conversion start, controller initialisation, recorded
columns, NaN rows after a stop) mirrors the engine, so :meth:`SimResult.table` and the
metrics work unchanged. filterpy is Python, so this is a Python loop over control samples
(about 1 s per simulated minute with the UKF) instead of one compiled call.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from tiltcli.config.schema import Config
from tiltcli.controllers import law
from tiltcli.estimation import sensors as SN
from tiltcli.estimation.filters import ProcessNoise, make_estimator
from tiltcli.physics import params as P
from tiltcli.physics.dynamics import derivatives_into, rk4_step
from tiltcli.sim import engine as E
from tiltcli.sim.scenarios import Batch, SimResult

#: estimated quantities: name (the table column it estimates) -> measurement channel, or
#: None when no sensor measures it
QUANTITIES: dict[str, int | None] = {
    "altitude_m": SN.ALTITUDE,
    "u_m_s": SN.GROUND_SPEED,
    "w_m_s": SN.VERTICAL_SPEED,
    "pitch_deg": SN.PITCH,
    "pitch_rate_deg_s": SN.PITCH_RATE,
    "tilt_deg": SN.TILT,
    "tilt_rate_deg_s": None,
    "airspeed_m_s": SN.AIRSPEED,
}


@dataclass
class RunEstimates:
    """What the estimator of one run did.

    Attributes
    ----------
    kind : str
        ``"ekf"`` or ``"ukf"``.
    columns : dict
        ``est_<quantity>`` per recorded sample (aligned with ``SimResult.table(run)``).
    measurements : dict
        ``meas_<quantity>`` per recorded sample: the sensor values the filter was given
        (held between samples; NaN before a channel's first sample).
    rmse : dict
        ``rmse_<quantity>``: RMS of estimate minus truth over every control sample flown.
    measurement_rmse : dict
        ``meas_rmse_<quantity>``: RMS of raw measurement minus truth over the new samples
        (noise and bias only, no hold error), for comparison with ``rmse``.
    """

    kind: str
    columns: dict[str, np.ndarray]
    measurements: dict[str, np.ndarray]
    rmse: dict[str, float]
    measurement_rmse: dict[str, float]

    def merged(self, table: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """``table`` (from ``SimResult.table``) with the ``est_*`` columns appended."""
        out = dict(table)
        n = len(table["time_s"])
        for key, col in self.columns.items():
            out[key] = col[:n]
        return out


def _row(idx: int, n: int) -> int:
    return idx if n > 1 else 0


def _quantities(states: np.ndarray, airspeed: np.ndarray) -> dict[str, np.ndarray]:
    """QUANTITIES of state rows [k, 8] and airspeeds [k], in output units."""
    deg = np.degrees
    return {
        "altitude_m": -states[:, P.Z],
        "u_m_s": states[:, P.U],
        "w_m_s": states[:, P.W],
        "pitch_deg": deg(states[:, P.THETA]),
        "pitch_rate_deg_s": deg(states[:, P.Q]),
        "tilt_deg": deg(states[:, P.TAU]),
        "tilt_rate_deg_s": deg(states[:, P.TAU_DOT]),
        "airspeed_m_s": airspeed,
    }


def _measured(z: np.ndarray) -> dict[str, np.ndarray]:
    """Measurement rows [k, 7] as the QUANTITIES they measure (output units)."""
    deg = np.degrees
    return {
        "altitude_m": z[:, SN.ALTITUDE],
        "u_m_s": z[:, SN.GROUND_SPEED],
        "w_m_s": -z[:, SN.VERTICAL_SPEED],
        "pitch_deg": deg(z[:, SN.PITCH]),
        "pitch_rate_deg_s": deg(z[:, SN.PITCH_RATE]),
        "tilt_deg": deg(z[:, SN.TILT]),
        "airspeed_m_s": z[:, SN.AIRSPEED],
    }


def _rms(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if len(x) else math.nan


def run_with_estimator(
    config: Config,
    batch: Batch,
    kind: str,
    suite: SN.SensorSuite,
    seed: int,
    record_every: int = 1,
    **estimator_options: Any,
) -> tuple[SimResult, list[RunEstimates]]:
    """Fly a batch with a state estimator between the sensors and the controller.

    Parameters
    ----------
    config : Config
        Gain and tilt schedules (as :func:`tiltcli.sim.scenarios.run`).
    batch : Batch
        As for the engine; runs are flown one after the other.
    kind : {"ekf", "ukf"}
        The estimator (:func:`tiltcli.estimation.make_estimator`).
    suite : SensorSuite
        Sensor models; copied per run (its sample-and-hold state is not touched).
    seed : int
        Noise seed; run ``k`` draws from ``numpy.random.default_rng([seed, k])``.
    record_every : int
        Record every n-th control sample (as the engine).
    **estimator_options
        Passed to :func:`make_estimator` (``process_noise``, ``estimate_wind``, ...).

    Returns
    -------
    (SimResult, list of RunEstimates)
        The true flight in the engine's layout, and one :class:`RunEstimates` per run.
    """
    if record_every < 1:
        raise ValueError(f"record_every must be >= 1 (got {record_every})")
    est_cfg = config.estimation
    estimator_options.setdefault("estimate_wind", est_cfg.estimate_wind)
    estimator_options.setdefault(
        "process_noise",
        ProcessNoise(wind_std_m_s=est_cfg.wind_std_m_s, wind_time_s=est_cfg.wind_time_s),
    )
    knot_tilt, knot_gains = P.gain_table(config)
    back = bool(np.any(np.asarray(batch.conversion_dir) < 0))
    sched_speed, sched_tilt = P.schedule_table(config, "back" if back else "forward")
    x0 = np.ascontiguousarray(batch.x0, dtype=float)
    params = np.ascontiguousarray(batch.params, dtype=float)
    ref_alt = np.ascontiguousarray(batch.ref_alt, float)
    ref_theta = np.ascontiguousarray(batch.ref_theta, float)
    ref_speed = np.ascontiguousarray(batch.ref_speed, float)
    conversion_dir = np.asarray(batch.conversion_dir, float)
    conversion_start_s = np.asarray(batch.conversion_start_s, float)
    altitude_hold = np.asarray(batch.altitude_hold, float)
    wind = np.ascontiguousarray(batch.wind, float)
    delta = np.ascontiguousarray(batch.delta, float)
    n_steps = batch.n_steps
    n_runs = x0.shape[0]
    n_rec = n_steps // record_every + 1
    out = np.full((n_runs, n_rec, E.N_REC), np.nan)
    status = np.zeros(n_runs, dtype=np.int64)
    t_stop = np.zeros(n_runs)
    estimates = []

    inputs = np.zeros(P.N_INPUT)
    model_inputs = np.zeros(P.N_INPUT)
    deriv = np.zeros(P.N_STATE)
    work = np.empty((5, P.N_STATE))
    cs = np.zeros(law.N_CS)
    gains = np.empty(P.N_GAIN)
    diag = np.zeros(law.N_DIAG)
    for k in range(n_runs):
        p = params[_row(k, params.shape[0])]
        dt = float(p[P.DT_CTRL])
        n_sub = int(p[P.SUBSTEPS])
        h_sub = dt / n_sub
        state = x0[k].copy()
        law.init_controller(cs, state, p)
        ra, rt, rs = (
            _row(k, ref_alt.shape[0]),
            _row(k, ref_theta.shape[0]),
            _row(k, ref_speed.shape[0]),
        )
        cdir = float(conversion_dir[_row(k, conversion_dir.shape[0])])
        cstart = float(conversion_start_s[_row(k, conversion_start_s.shape[0])])
        ahold = float(altitude_hold[_row(k, altitude_hold.shape[0])])
        status[k] = E.OK
        t_stop[k] = n_steps * dt

        sensors = suite.copy()
        rng = np.random.default_rng([seed, k])
        est = make_estimator(kind, p, dt, suite, state, **estimator_options)
        truth_log = np.full((n_steps + 1, P.N_STATE), np.nan)
        est_log = np.full((n_steps + 1, P.N_STATE), np.nan)
        air_log = np.full((n_steps + 1, 2), np.nan)  # true, estimated
        wind_log = np.full((n_steps + 1, 4), np.nan)  # true (forward, down), estimated
        z_log = np.full((n_steps + 1, SN.N_MEAS), np.nan)
        fresh_log = np.zeros((n_steps + 1, SN.N_MEAS), dtype=bool)
        last = n_steps
        for step in range(n_steps + 1):
            t = step * dt
            E.load_disturbance(inputs, wind, delta, k, step)
            airspeed = math.sqrt(
                (state[P.U] - inputs[P.WIND_U]) ** 2 + (state[P.W] - inputs[P.WIND_W]) ** 2
            )
            # sensors -> estimator (posterior at t)
            z = sensors.measure(state, (inputs[P.WIND_U], inputs[P.WIND_W]), rng, t)
            est.update(z, sensors.fresh)
            x_hat = est.state
            air_hat = est.airspeed
            wind_log[step, 0], wind_log[step, 1] = inputs[P.WIND_U], inputs[P.WIND_W]
            wind_log[step, 2:] = est.wind
            # the speed loop's acceleration from the filter's model at the estimate (wind as
            # estimated, the controls held over the last sample), not by differencing the
            # estimated speed at 100 Hz (that made the aeroplane-mode thrust chatter: step
            # RMS 1300-2300 N, now 150-300 N as on the truth)
            accel = math.nan
            if step > 0:
                model_inputs[:] = inputs
                model_inputs[P.WIND_U], model_inputs[P.WIND_W] = est.wind
                model_inputs[P.DELTA_X] = model_inputs[P.DELTA_Z] = 0.0
                model_inputs[P.DELTA_THETA] = 0.0
                derivatives_into(x_hat, model_inputs, p, deriv)
                accel = float(deriv[P.U])
            # controller on the estimate
            conv = cdir if (cdir != 0.0 and t >= cstart) else 0.0
            law.control_step(
                x_hat,
                air_hat,
                ref_alt[ra, step],
                ref_theta[rt, step],
                ref_speed[rs, step],
                conv,
                ahold,
                cs,
                p,
                knot_tilt,
                knot_gains,
                sched_speed,
                sched_tilt,
                gains,
                inputs,
                diag,
                accel,
            )
            truth_log[step] = state
            est_log[step] = x_hat
            air_log[step, 0], air_log[step, 1] = airspeed, air_hat
            z_log[step] = z
            fresh_log[step] = sensors.fresh
            if step % record_every == 0:
                speed_out = law.tracked_speed(cs, diag, conv, ref_speed[rs, step])
                E.record(
                    out,
                    k,
                    step // record_every,
                    t,
                    state,
                    inputs,
                    diag,
                    airspeed,
                    ref_alt[ra, step],
                    speed_out,
                )
            # divergence checks on the true state just recorded (engine codes)
            code = E.divergence(state, cs, p)
            if code != E.OK:
                status[k] = code
                t_stop[k] = t
                last = step
                break
            if step == n_steps:
                break
            # estimator and plant over the sample, the applied controls held
            est.predict(inputs)
            for _ in range(n_sub):
                rk4_step(state, inputs, p, h_sub, work)
        estimates.append(
            _summarise(
                kind,
                truth_log[: last + 1],
                est_log[: last + 1],
                air_log[: last + 1],
                z_log[: last + 1],
                fresh_log[: last + 1],
                record_every,
                wind_log[: last + 1] if est.estimate_wind else None,
            )
        )
    a = config.aircraft
    return SimResult(out, status, t_stop, batch.labels, a.f1_max_n, a.f2_max_n), estimates


def _summarise(
    kind: str,
    truth: np.ndarray,
    est: np.ndarray,
    air: np.ndarray,
    z: np.ndarray,
    fresh: np.ndarray,
    record_every: int,
    wind: np.ndarray | None = None,
) -> RunEstimates:
    q_true = _quantities(truth, air[:, 0])
    q_est = _quantities(est, air[:, 1])
    q_meas = _measured(z)
    rec = slice(None, None, record_every)
    columns = {f"est_{name}": q_est[name][rec].copy() for name in QUANTITIES}
    measurements = {f"meas_{name}": q_meas[name][rec].copy() for name in q_meas}
    rmse = {f"rmse_{name}": _rms(q_est[name] - q_true[name]) for name in QUANTITIES}
    if wind is not None:  # the filter's wind states against the wind flown through
        for j, name in enumerate(("wind_u_m_s", "wind_w_m_s")):
            columns[f"est_{name}"] = wind[rec, 2 + j].copy()
            rmse[f"rmse_{name}"] = _rms(wind[:, 2 + j] - wind[:, j])
    meas_rmse = {}
    for name, channel in QUANTITIES.items():
        if channel is None:
            continue
        sel = fresh[:, channel]
        meas_rmse[f"meas_rmse_{name}"] = _rms(q_meas[name][sel] - q_true[name][sel])
    return RunEstimates(kind, columns, measurements, rmse, meas_rmse)
