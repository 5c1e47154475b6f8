"""The closed loop with a state estimator: sensors -> Kalman filter -> control law -> plant.

:func:`tiltcli.sim.engine.run_batch` feeds the controller the true state. Here every
control sample

1. loads the sample's disturbance and samples the sensors on the true state (with the
   batch's wind: the pitot reads airspeed); a failed sensor of the run's fault row (a
   frozen pitot, an altimeter step) corrupts these measurements, so the filter sees the
   failure (:func:`tiltcli.sim.estimator_engine.failed_sensors`, both backends),
2. fuses the new samples in the estimator (``update``),
3. runs the one sample step (:func:`tiltcli.sim.step.sample_step`) with the ESTIMATED
   state and airspeed as feedback, the speed loop's acceleration taken from the filter's
   model at the estimate (the truth-fed engine differences the true speed; differencing
   an estimate amplifies its noise a hundredfold): law, record, summary and divergence
   on the TRUE state, plant;
4. propagates the estimator with the applied controls (``predict``).

Two backends fly this loop (``run_with_estimator(..., backend=...)``): ``"compiled"``
(the default), the numba filters of :mod:`tiltcli.estimation.compiled` in the batched
compiled loop of :mod:`tiltcli.sim.estimator_engine` (every run on its own thread), and
``"filterpy"``, filterpy's filters in a Python loop over control samples around the
compiled step (about 1 s per simulated minute with the UKF): the reference. Both draw
the same sensor noise for the same seed and agree to round-off.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tiltcli.config.schema import Config
from tiltcli.controllers.law import CS_U_PREV
from tiltcli.estimation import filters as FL
from tiltcli.estimation import sensors as SN
from tiltcli.estimation.filters import ProcessNoise, make_estimator
from tiltcli.physics import params as P
from tiltcli.physics.dynamics import derivatives_into
from tiltcli.sim import columns as COL
from tiltcli.sim import scenarios as S
from tiltcli.sim import step as ST
from tiltcli.sim import summary as SM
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


SD_AIRSPEED = FL.N_BASE + 2  # = tiltcli.estimation.compiled.SD_AIRSPEED (imported lazily)
#: the filter's 1-sigma columns: ``est_sigma_<name>`` -> (slot of the logged 1-sigma
#: vector, :func:`tiltcli.estimation.compiled.state_std`; factor to the column's unit)
SIGMAS: dict[str, tuple[int, float]] = {
    "altitude_m": (FL.FZ, 1.0),
    "u_m_s": (FL.FU, 1.0),
    "w_m_s": (FL.FW, 1.0),
    "pitch_deg": (FL.FTHETA, COL.DEG),
    "pitch_rate_deg_s": (FL.FQ, COL.DEG),
    "tilt_deg": (FL.FTAU, COL.DEG),
    "tilt_rate_deg_s": (FL.FTAU_DOT, COL.DEG),
    "airspeed_m_s": (SD_AIRSPEED, 1.0),
    "wind_u_m_s": (FL.FWIND_U, 1.0),
    "wind_w_m_s": (FL.FWIND_W, 1.0),
}


@dataclass
class RunEstimates:
    """What the estimator of one run did.

    Attributes
    ----------
    kind : str
        ``"ekf"`` or ``"ukf"``.
    columns : dict
        ``est_<quantity>`` per recorded sample (aligned with ``SimResult.table(run)``),
        and ``est_sigma_<quantity>``: the filter's 1-sigma of it (:data:`SIGMAS`; the
        wind's only when the filter estimates the wind), after the sample's update.
    measurements : dict
        ``meas_<quantity>`` per recorded sample: the sensor values the filter was given
        (held between samples; NaN before a channel's first sample).
    rmse : dict
        ``rmse_<quantity>``: RMS of estimate minus truth over every control sample flown.
    measurement_rmse : dict
        ``meas_rmse_<quantity>``: RMS of raw measurement minus truth over the new samples
        (noise and bias only, no hold error), for comparison with ``rmse``.
    consistency : dict
        NIS and NEES against their chi-square bounds, the wind estimate's final error in
        sigmas, the sensors isolated (:func:`tiltcli.sim.consistency.metrics`).
    """

    kind: str
    columns: dict[str, np.ndarray]
    measurements: dict[str, np.ndarray]
    rmse: dict[str, float]
    measurement_rmse: dict[str, float]
    consistency: dict[str, Any] = field(default_factory=dict)

    def merged(self, table: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """``table`` (from ``SimResult.table``) with the ``est_*`` columns appended."""
        out = dict(table)
        n = len(table["time_s"])
        for key, col in self.columns.items():
            out[key] = col[:n]
        return out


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


BACKENDS = ("compiled", "filterpy")


def run_with_estimator(
    config: Config,
    batch: Batch,
    kind: str,
    suite: SN.SensorSuite,
    seed: int,
    record_every: int = 1,
    corridor: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    backend: str = "compiled",
    noise_seeds: Sequence[Any] | None = None,
    progress: Callable[[int], None] | None = None,
    sensor_faults: np.ndarray | None = None,
    **estimator_options: Any,
) -> tuple[SimResult, list[RunEstimates]]:
    """Fly a batch with a state estimator between the sensors and the controller.

    Parameters
    ----------
    config : Config
        Gain and tilt schedules (as :func:`tiltcli.sim.scenarios.run`).
    batch : Batch
        As for the engine.
    kind : {"ekf", "ukf"}
        The estimator (:func:`tiltcli.estimation.make_estimator`).
    suite : SensorSuite
        Sensor models; copied per run (its sample-and-hold state is not touched).
    seed : int
        Noise seed; run ``k`` draws from ``numpy.random.default_rng([seed, k])``.
    record_every : int
        Record every n-th control sample (as the engine).
    corridor : (speed, lowest, highest safe tilt), optional
        The corridor the summary checks the flown path against (as the engine).
    backend : {"compiled", "filterpy"}
        ``"compiled"``: the numba filters in the batched compiled loop
        (:mod:`tiltcli.sim.estimator_engine`), every run on its own thread;
        ``"filterpy"``: filterpy's filters in a Python loop, run after run (the reference:
        the same numbers to round-off).
    noise_seeds : sequence, optional
        Run ``k`` draws its sensor noise from ``numpy.random.default_rng(noise_seeds[k])``
        instead (one entry per run; ``seed`` is then unused).
    progress : callable, optional
        Called with the number of control samples flown since its last call, the batch's
        ``n_runs * (n_steps + 1)`` in all (a run that stops early counts its rest when it
        stops): with ``"filterpy"`` every hundredth of a run (about 0.3 s of a 60 s
        flight), with ``"compiled"`` once, when the batch has flown (a run takes
        milliseconds there; its compilation is what a caller waits for the first time).
    sensor_faults : np.ndarray, optional
        One failed sensor per run [N|1, N_SENSOR_FAULT] (columns ``SF_*`` of
        :mod:`tiltcli.sim.estimator_engine`: channel, onset, bias step, drift, stuck);
        none when None.
    **estimator_options
        Passed to :func:`make_estimator` (``process_noise``, ``estimate_wind``, ...).

    Returns
    -------
    (SimResult, list of RunEstimates)
        The true flight in the engine's layout (with its summary), and one
        :class:`RunEstimates` per run.
    """
    if backend not in BACKENDS:
        raise ValueError(
            f"unknown estimator backend {backend!r} (expected one of {', '.join(BACKENDS)})"
        )
    if seed < 0:  # numpy's own words ("expected non-negative integer") name no option
        raise ValueError(f"--sensor-seed: a seed is at least 0 (got {seed})")
    est_cfg = config.estimation
    estimator_options.setdefault("estimate_wind", est_cfg.estimate_wind)
    estimator_options.setdefault(
        "process_noise",
        ProcessNoise(wind_std_m_s=est_cfg.wind_std_m_s, wind_time_s=est_cfg.wind_time_s),
    )
    if noise_seeds is None:
        noise_seeds = [[seed, k] for k in range(batch.n_runs)]
    elif len(noise_seeds) != batch.n_runs:
        raise ValueError(
            f"noise_seeds needs one entry per run ({batch.n_runs}), got {len(noise_seeds)}"
        )
    from tiltcli.sim.estimator_engine import no_sensor_fault

    faults = no_sensor_fault() if sensor_faults is None else np.atleast_2d(sensor_faults)
    if faults.shape[0] not in (1, batch.n_runs):
        raise ValueError(f"sensor_faults needs 1 or {batch.n_runs} rows, got {faults.shape[0]}")
    run = batch.inputs()
    sched = S.law_schedule(config, batch)
    corr = SM.corridor_arrays(corridor)
    rec = S.new_recording(batch, record_every)
    if backend == "compiled":
        estimates = _fly_compiled(
            run, kind, suite, noise_seeds, (sched, corr, rec), estimator_options, faults
        )
        if progress is not None:
            progress(batch.n_runs * (batch.n_steps + 1))
        return S.result_of(config, batch, rec), estimates
    estimates = []
    for k in range(batch.n_runs):
        loop = _EstimatorLoop(run, k, kind, suite, noise_seeds[k], batch.n_steps, estimator_options)
        loop.fault = faults[k if faults.shape[0] > 1 else 0]
        last = _fly_filterpy_run(loop, (sched, corr, rec), progress)
        estimates.append(loop.summary(kind, last, record_every))
    return S.result_of(config, batch, rec), estimates


def _fly_filterpy_run(
    loop: _EstimatorLoop,
    flight: tuple[Any, Any, ST.Recording],
    progress: Callable[[int], None] | None,
) -> int:
    """Fly one run of the filterpy loop to its end or its divergence and close it;
    ``progress`` every hundredth of the run. Returns the last sample flown."""
    sched, corr, rec = flight
    n = rec.n_steps + 1
    every = max(1, n // 100)
    last, code, told = rec.n_steps, ST.OK, 0
    for step in range(n):
        code = loop.sample(step, sched, corr, rec)
        if code != ST.OK:
            last = step
            break
        if progress is not None and (step + 1) % every == 0:
            progress(step + 1 - told)
            told = step + 1
    ST.finish_run(loop.k, last, code, loop.run, loop.rs, rec)
    if progress is not None and n > told:
        progress(n - told)
    return last


def sensor_inputs(
    run: ST.BatchInputs,
    suite: SN.SensorSuite,
    noise_seeds: Sequence[Any],
    n_steps: int,
    faults: np.ndarray | None = None,
) -> Any:
    """The sensors of the compiled loop (:class:`tiltcli.sim.estimator_engine.SensorInputs`):
    run ``k``'s noise drawn from ``default_rng(noise_seeds[k])`` as the filterpy loop draws
    it (one vector per control sample) and the channels fresh at each sample
    (:meth:`SensorSuite.fresh_schedule` at ``step * dt``, per parameter row); the
    sensor-fault rows ``faults`` (none when None)."""
    from tiltcli.sim.estimator_engine import SensorInputs, no_sensor_fault

    if faults is None:
        faults = no_sensor_fault()

    n = n_steps + 1
    noise = np.empty((len(noise_seeds), n, SN.N_MEAS))
    for k, entropy in enumerate(noise_seeds):
        noise[k] = SN.draw_noise(np.random.default_rng(entropy), n)
    steps = np.arange(n)
    fresh = np.array([suite.fresh_schedule(steps * float(p[P.DT_CTRL])) for p in run.params])
    fault = np.ascontiguousarray(faults, dtype=float)
    return SensorInputs(noise, fresh, suite.bias.copy(), suite.noise_std.copy(), fault)


def _fly_compiled(
    run: ST.BatchInputs,
    kind: str,
    suite: SN.SensorSuite,
    noise_seeds: Sequence[Any],
    flight: tuple[Any, Any, ST.Recording],
    options: dict[str, Any],
    faults: np.ndarray | None = None,
) -> list[RunEstimates]:
    """Every run through the compiled estimator loop into ``flight``'s recording; the
    :class:`RunEstimates` from its logs (the same summary as the filterpy loop's)."""
    from tiltcli.estimation import compiled as EC
    from tiltcli.sim import estimator_engine as EE

    sched, corr, rec = flight
    model = EC.filter_model(kind, run.params, suite, **options)
    sens = sensor_inputs(run, suite, noise_seeds, rec.n_steps, faults)
    logs = EE.new_logs(run.x0.shape[0], rec.n_steps)
    EE.run_estimated_batch(run, sched, corr, rec, model, sens, logs)
    fresh = np.broadcast_to(sens.fresh, sens.noise.shape)
    with_wind = model.p0.shape[0] > FL.N_BASE
    estimates = []
    for k in range(run.x0.shape[0]):
        n = int(logs.last[k]) + 1
        estimates.append(
            _summarise(
                kind,
                logs.truth[k, :n],
                logs.est[k, :n],
                logs.air[k, :n],
                logs.z[k, :n],
                fresh[k, :n],
                rec.record_every,
                logs.wind[k, :n] if with_wind else None,
                logs.sd[k, :n],
                (logs.nis[k, :n], logs.nees[k, :n], logs.isolated[k], logs.gated[k]),
                float(run.params[k if run.params.shape[0] > 1 else 0, P.DT_CTRL]),
            )
        )
    return estimates


class _EstimatorLoop:
    """One run of the estimator loop: sensors -> filter -> the sample step on the
    estimate -> filter prediction; the logs the RMSE and the est_* columns are made of."""

    def __init__(
        self,
        run: Any,
        k: int,
        kind: str,
        suite: SN.SensorSuite,
        noise_seed: Any,
        n_steps: int,
        options: dict[str, Any],
    ):
        self.run, self.k = run, k
        self.p = run.params[k if run.params.shape[0] > 1 else 0]
        self.rs = ST.new_run_state()
        ST.start_run(k, run, self.rs)
        self.sensors = suite.copy()
        self.rng = np.random.default_rng(noise_seed)
        self.est = make_estimator(
            kind, self.p, float(self.p[P.DT_CTRL]), suite, self.rs.state, **options
        )
        self.model_inputs = np.zeros(P.N_INPUT)
        self.deriv = np.zeros(P.N_STATE)
        n = n_steps + 1
        self.truth_log = np.full((n, P.N_STATE), np.nan)
        self.est_log = np.full((n, P.N_STATE), np.nan)
        self.air_log = np.full((n, 2), np.nan)  # true, estimated
        self.wind_log = np.full((n, 4), np.nan)  # true (forward, down), estimated
        self.z_log = np.full((n, SN.N_MEAS), np.nan)
        self.fresh_log = np.zeros((n, SN.N_MEAS), dtype=bool)
        self.sd_log = np.full((n, SD_AIRSPEED + 1), np.nan)  # the filter's 1-sigma
        self.held = np.full(SN.N_MEAS, np.nan)  # what the filter is given (after failures)
        self.nis_log = np.full((n, FL.N_NIS), np.nan)
        self.nees_log = np.full((n, 2), np.nan)
        self.isolated = np.full(SN.N_MEAS, -1, dtype=np.int64)
        self.stuck = np.full(1, np.nan)  # a stuck sensor's value
        from tiltcli.estimation.compiled import state_std
        from tiltcli.sim.estimator_engine import failed_sensors, no_sensor_fault, sensor_fault

        self.failed_sensors, self.state_std = failed_sensors, state_std
        self.sensor_fault, self.fault = sensor_fault, no_sensor_fault()[0]

    def _model_acceleration(self, x_hat: np.ndarray, inputs: np.ndarray) -> float:
        """The speed loop's acceleration from the filter's model at the estimate (wind as
        estimated, the controls held over the last sample), not by differencing the
        estimated speed at 100 Hz (that made the aeroplane-mode thrust chatter: step RMS
        1300-2300 N, against 150-300 N with this)."""
        self.model_inputs[:] = inputs
        self.model_inputs[P.WIND_U], self.model_inputs[P.WIND_W] = self.est.wind
        self.model_inputs[P.DELTA_X] = self.model_inputs[P.DELTA_Z] = 0.0
        self.model_inputs[P.DELTA_THETA] = 0.0
        derivatives_into(x_hat, self.model_inputs, self.p, self.deriv)
        return float(self.deriv[P.U])

    def sample(self, step: int, sched: Any, corr: Any, rec: Any) -> int:
        rs, est = self.rs, self.est
        t = step * float(self.p[P.DT_CTRL])
        ST.load_disturbance(rs.inputs, self.run, self.k, step, rs.env, t)
        wind = (float(rs.inputs[P.WIND_U]), float(rs.inputs[P.WIND_W]))
        z = self.sensors.measure(rs.state, wind, self.rng, t)
        fresh = self.sensors.fresh
        self.held[fresh] = z[fresh]
        self.failed_sensors(self.run, self.k, t, self.held, fresh, rs.aux)
        self.sensor_fault(self.fault, t, self.held, fresh, self.stuck)
        z = self.held.copy()
        est.update(z, fresh)
        x_hat = est.state
        self.nis_log[step] = est.nis
        self.nees_log[step] = _nees(rs.state, wind, est.s, est.covariance)
        new = (est.failed > 0.5) & (self.isolated < 0)
        self.isolated[new] = step
        if step == 0:  # the law's speed differentiator starts at what the law sees
            rs.cs[CS_U_PREV] = x_hat[P.U]
        accel = self._model_acceleration(x_hat, rs.inputs) if step > 0 else math.nan
        self.truth_log[step] = rs.state
        self.est_log[step] = x_hat
        self.wind_log[step, :2] = wind
        self.wind_log[step, 2:] = est.wind
        self.z_log[step] = z
        self.fresh_log[step] = fresh
        self.state_std(est.s, est.covariance, self.sd_log[step])
        air_hat = est.airspeed
        code = ST.sample_step(
            self.k,
            step,
            self.run,
            sched,
            corr,
            rs,
            rec,
            False,
            np.ascontiguousarray(x_hat),
            air_hat,
            accel,
        )
        self.air_log[step] = rs.aux[COL.AUX_AIRSPEED], air_hat
        if code == ST.OK and step < rec.n_steps:
            est.predict(rs.inputs)
        return code

    def summary(self, kind: str, last: int, record_every: int) -> RunEstimates:
        n = last + 1
        return _summarise(
            kind,
            self.truth_log[:n],
            self.est_log[:n],
            self.air_log[:n],
            self.z_log[:n],
            self.fresh_log[:n],
            record_every,
            self.wind_log[:n] if self.est.estimate_wind else None,
            self.sd_log[:n],
            (self.nis_log[:n], self.nees_log[:n], self.isolated, self.est.gated),
            float(self.p[P.DT_CTRL]),
        )


def _nees(truth: np.ndarray, wind: tuple[float, float], s: np.ndarray, cov: np.ndarray):
    """(e' P^-1 e of the filter state, of its wind states; NaN without them), e = truth -
    estimate in the filter's state order (the Python twin of
    :func:`tiltcli.sim.estimator_engine.nees`)."""
    n = s.shape[0]
    true = np.concatenate((truth[1:], wind))[:n]
    e = true - s
    whole = float(e @ np.linalg.solve(cov, e))
    if n == FL.N_BASE:
        return whole, math.nan
    w = slice(FL.FWIND_U, FL.FWIND_W + 1)
    return whole, float(e[w] @ np.linalg.solve(cov[w, w], e[w]))


def _summarise(
    kind: str,
    truth: np.ndarray,
    est: np.ndarray,
    air: np.ndarray,
    z: np.ndarray,
    fresh: np.ndarray,
    record_every: int,
    wind: np.ndarray | None = None,
    sd: np.ndarray | None = None,
    monitor: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
    dt: float = math.nan,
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
    if sd is not None:  # the filter's 1-sigma, in the columns' units
        for name, (slot, factor) in SIGMAS.items():
            if name.startswith("wind_") and wind is None:
                continue
            columns[f"est_sigma_{name}"] = sd[rec, slot] * factor
    meas_rmse = {}
    for name, channel in QUANTITIES.items():
        if channel is None:
            continue
        sel = fresh[:, channel]
        meas_rmse[f"meas_rmse_{name}"] = _rms(q_meas[name][sel] - q_true[name][sel])
    consistency: dict[str, Any] = {}
    if monitor is not None and sd is not None:
        from tiltcli.sim import consistency as CN

        nis, nees, isolated, gated = monitor
        n_states = FL.N_BASE + (2 if wind is not None else 0)
        consistency = CN.metrics(nis, nees, n_states, wind, sd, isolated, gated, dt)
    return RunEstimates(kind, columns, measurements, rmse, meas_rmse, consistency)
