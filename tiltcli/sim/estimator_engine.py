"""The estimator loop compiled: every run of a batch on its own thread, each control
sample sensors -> filter update -> the sample step on the estimate -> filter prediction.

The same loop as :mod:`tiltcli.sim.estimated` (its filterpy path is the reference), with
the filters of :mod:`tiltcli.estimation.compiled`. Per control sample of run ``k``:

1. the sample's disturbance (:func:`tiltcli.sim.step.load_disturbance`), and the sensors
   on the true state in that wind: every fresh channel holds
   ``ideal(state, wind) + bias + noise_std * noise``; the noise [N, n + 1, 7] and which
   channels are fresh come in (:class:`SensorInputs`: drawn in Python with the filterpy
   path's generator and sample-and-hold schedule, so the numbers are the same); a failed
   sensor of the run's fault row corrupts what the filter is given
   (:func:`failed_sensors`);
2. the filter fuses the fresh samples (:func:`tiltcli.estimation.compiled.update`);
3. :func:`tiltcli.sim.step.sample_step` with the estimated state and airspeed as
   feedback, the speed loop's acceleration from the filter's model at the estimate (wind
   as estimated, no disturbance, the controls held over the last sample; at the first
   sample, before any control, differenced from the first estimate itself: zero, as the
   truth-fed loop's first difference; the controller was started on the true state, and
   differencing the first estimate against it kicked the thrust by 0.9 % of its maximum);
4. unless the run stopped or ended, the filter predicts over the sample with the controls
   the step applied.

The logs (:class:`EstimatorLogs`) hold every sample's true and estimated state, airspeed
and wind and the measurements handed to the filter: the same arrays the filterpy loop
keeps, summarised by the same Python code.

What a batch flies and writes travels as one named tuple (:class:`EstimatedBatch`),
handed by the parallel driver straight to each run; the loop over samples is compiled
without reference counting with the step inlined (a caller that counts references would
count them on every array the step touches).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from tiltcli._runtime.jit import hot, njit, prange
from tiltcli.controllers import law
from tiltcli.estimation import compiled as EC
from tiltcli.estimation import filters as FL
from tiltcli.estimation import sensors as SN
from tiltcli.physics import params as P
from tiltcli.physics.dynamics import derivatives_into
from tiltcli.sim import columns as COL
from tiltcli.sim import step as ST
from tiltcli.sim import summary as SM
from tiltcli.sim.step import BatchInputs, Recording, RunState

#: columns of a sensor-fault row (:attr:`SensorInputs.fault`): the failed channel
#: (sensors.CHANNELS index; negative: none), its onset [s], a bias step [SI unit], a drift
#: [SI unit per s] and stuck (1: every sample from the onset reads the first one taken)
SF_CHANNEL, SF_TIME, SF_STEP, SF_RATE, SF_STUCK = range(5)
N_SENSOR_FAULT = 5


def no_sensor_fault() -> np.ndarray:
    """The sensor-fault rows of a batch with no failed sensor: [1, N_SENSOR_FAULT]."""
    row = np.zeros((1, N_SENSOR_FAULT))
    row[0, SF_CHANNEL] = -1.0
    return row


class SensorInputs(NamedTuple):
    """The sensors of a batch: noise [N, n_steps + 1, 7] (standard normal, one row per
    control sample), fresh [N|1, n_steps + 1, 7] (bool: the channel takes a new sample),
    bias [7] and noise_std [7] (SI units, sensors.CHANNELS order), fault [N|1,
    N_SENSOR_FAULT] (one failed sensor per run: :func:`sensor_fault`)."""

    noise: np.ndarray
    fresh: np.ndarray
    bias: np.ndarray
    noise_std: np.ndarray
    fault: np.ndarray


class EstimatorLogs(NamedTuple):
    """What the estimator loop keeps of every control sample flown (samples after
    ``last`` are not written: read ``[:last + 1]``): truth
    [N, n + 1, 8] (true state at the start of the sample), est [N, n + 1, 8] (estimate
    handed to the law), air [N, n + 1, 2] (true, estimated airspeed), wind [N, n + 1, 4]
    (true forward, down; estimated forward, down), z [N, n + 1, 7] (the measurements the
    filter was given), sd [N, n + 1, EC.N_SD] (the filter's 1-sigma after the update:
    :func:`tiltcli.estimation.compiled.state_std`), nis [N, n + 1,
    :data:`~tiltcli.estimation.filters.N_NIS`] (the update's normalised innovations),
    nees [N, n + 1, 2] (e' P^-1 e of the whole filter state and of the two wind states,
    e = truth - estimate, after the update), isolated [N, 7] (the sample at which a
    channel was declared failed; -1: never), gated [N, 7] (samples the gate refused),
    stuck [N] (a stuck sensor's value), last [N] (the last sample flown)."""

    truth: np.ndarray
    est: np.ndarray
    air: np.ndarray
    wind: np.ndarray
    z: np.ndarray
    sd: np.ndarray
    nis: np.ndarray
    nees: np.ndarray
    isolated: np.ndarray
    gated: np.ndarray
    stuck: np.ndarray
    last: np.ndarray


def new_logs(n_runs: int, n_steps: int) -> EstimatorLogs:
    """Logs for ``n_runs`` runs of ``n_steps`` control samples (not initialised: the loop
    writes every sample it flies, on the thread that flies it)."""
    n = n_steps + 1

    def full(width: int) -> np.ndarray:
        return np.empty((n_runs, n, width))

    return EstimatorLogs(
        full(P.N_STATE),
        full(P.N_STATE),
        full(2),
        full(4),
        full(SN.N_MEAS),
        full(EC.N_SD),
        full(FL.N_NIS),
        full(2),
        np.full((n_runs, SN.N_MEAS), -1, dtype=np.int64),
        np.zeros((n_runs, SN.N_MEAS)),
        np.full(n_runs, np.nan),
        np.zeros(n_runs, dtype=np.int64),
    )


@hot(inline=True)
def sense(state: np.ndarray, inputs: np.ndarray, sens: SensorInputs, k: int, step: int, held):
    """The sensors at sample ``step``: each fresh channel of ``held`` [7] takes
    ideal + bias + noise_std * noise (the held samples stay)."""
    fresh = sens.fresh[ST._row(k, sens.fresh.shape[0]), step]
    any_fresh = False
    for c in range(SN.N_MEAS):
        any_fresh = any_fresh or fresh[c]
    if not any_fresh:
        return
    noise = sens.noise[k, step]
    wind_u, wind_w = inputs[P.WIND_U], inputs[P.WIND_W]
    for c in range(SN.N_MEAS):
        if not fresh[c]:
            continue
        if c == SN.ALTITUDE:
            ideal = -state[P.Z]
        elif c == SN.VERTICAL_SPEED:
            ideal = -state[P.W]
        elif c == SN.GROUND_SPEED:
            ideal = state[P.U]
        elif c == SN.PITCH:
            ideal = state[P.THETA]
        elif c == SN.PITCH_RATE:
            ideal = state[P.Q]
        elif c == SN.AIRSPEED:
            ideal = math.hypot(state[P.U] - wind_u, state[P.W] - wind_w)
        else:
            ideal = state[P.TAU]
        held[c] = (ideal + sens.bias[c]) + sens.noise_std[c] * noise[c]


@hot(inline=True)
def failed_sensors(run: BatchInputs, k: int, t: float, held, fresh, aux) -> None:
    """A sensor failure of run ``k`` (:data:`tiltcli.sim.step.FAULT_PITOT_FROZEN`,
    :data:`tiltcli.sim.step.FAULT_ALT_STEP`) in the measurements ``held`` [7] the filter
    is given at time ``t``, in place: from the failure on the pitot reads what it read at
    the failure (its value kept in ``aux[AUX_FROZEN_AIRSPEED]``), and every altimeter
    sample taken from the failure on reads ``altimeter_step_m`` high (a sample held from
    before keeps its value). The filter fuses what it is given; the law sees the estimate,
    so :func:`tiltcli.sim.step.sensed` is not applied on top."""
    f = run.fault[ST._row(k, run.fault.shape[0])]
    if t < f[ST.FAULT_TIME]:
        return
    if ST.fault_value(f, ST.FAULT_PITOT_FROZEN) > 0.5:
        if math.isnan(aux[COL.AUX_FROZEN_AIRSPEED]):
            aux[COL.AUX_FROZEN_AIRSPEED] = held[SN.AIRSPEED]
        held[SN.AIRSPEED] = aux[COL.AUX_FROZEN_AIRSPEED]
    if fresh[SN.ALTITUDE]:
        held[SN.ALTITUDE] += ST.fault_value(f, ST.FAULT_ALT_STEP)


@hot(inline=True)
def sensor_fault(row: np.ndarray, t: float, held: np.ndarray, fresh: np.ndarray, memory):
    """A failed sensor of a sensor-fault row (``SF_*`` columns) in the measurements
    ``held`` [7] at time ``t``, in place: from the onset every fresh sample of the channel
    reads ``step + rate (t - onset)`` more (a bias step, a drift), or, stuck, the first
    sample taken from the onset on (kept in ``memory[0]``)."""
    c = int(row[SF_CHANNEL])
    if c < 0 or t < row[SF_TIME] or not fresh[c]:
        return
    if row[SF_STUCK] > 0.5:
        if math.isnan(memory[0]):
            memory[0] = held[c]
        held[c] = memory[0]
    else:
        held[c] += row[SF_STEP] + row[SF_RATE] * (t - row[SF_TIME])


@hot(inline=True)
def nees(k: int, step: int, rs: RunState, fw: EC.FilterWork, logs: EstimatorLogs) -> None:
    """e' P^-1 e of the whole filter state and of its wind states (e = truth - estimate;
    the truth: the state at the start of the sample and the wind flown through) into
    ``logs.nees[k, step]`` (the wind's NaN without wind states)."""
    x, cov = fw.x, fw.P
    n = x.shape[0]
    e = fw.vec[0]
    for i in range(FL.N_BASE):
        e[i] = rs.state[i + 1] - x[i]
    if n > FL.N_BASE:
        e[FL.FWIND_U] = rs.inputs[P.WIND_U] - x[FL.FWIND_U]
        e[FL.FWIND_W] = rs.inputs[P.WIND_W] - x[FL.FWIND_W]
    EC.spd_inverse(cov, n, fw.b, fw.c)
    acc = 0.0
    for a in range(n):
        for b in range(n):
            acc += e[a] * fw.c[a, b] * e[b]
    logs.nees[k, step, 0] = acc
    logs.nees[k, step, 1] = math.nan
    if n > FL.N_BASE:
        iu, iw = FL.FWIND_U, FL.FWIND_W
        puu, pww, puw = cov[iu, iu], cov[iw, iw], cov[iu, iw]
        det = puu * pww - puw * puw
        eu, ew = e[iu], e[iw]
        logs.nees[k, step, 1] = (pww * eu * eu - 2.0 * puw * eu * ew + puu * ew * ew) / det


@hot(inline=True)
def model_acceleration(fw: EC.FilterWork, inputs: np.ndarray, p: np.ndarray) -> float:
    """The speed loop's forward acceleration [m/s^2] from the filter's model at the
    estimate: the plant inputs of the last sample, the wind as estimated, no disturbance
    (``fw.inputs`` and ``fw.full`` serve as scratch)."""
    mi = fw.inputs
    for i in range(P.N_INPUT):
        mi[i] = inputs[i]
    mi[P.WIND_U], mi[P.WIND_W] = EC.estimated_wind(fw)
    mi[P.DELTA_X] = 0.0
    mi[P.DELTA_Z] = 0.0
    mi[P.DELTA_THETA] = 0.0
    derivatives_into(fw.x_hat, mi, p, fw.full)
    return fw.full[P.U]


@hot(inline=True)
def log_sample(k: int, step: int, rs: RunState, fw: EC.FilterWork, logs: EstimatorLogs):
    """The sample's truth (before the plant moves), estimate, winds, measurements and the
    filter's 1-sigma."""
    for i in range(P.N_STATE):
        logs.truth[k, step, i] = rs.state[i]
        logs.est[k, step, i] = fw.x_hat[i]
    logs.wind[k, step, 0] = rs.inputs[P.WIND_U]
    logs.wind[k, step, 1] = rs.inputs[P.WIND_W]
    logs.wind[k, step, 2], logs.wind[k, step, 3] = EC.estimated_wind(fw)
    for c in range(SN.N_MEAS):
        logs.z[k, step, c] = fw.held[c]
        if fw.failed[c] > 0.5 and logs.isolated[k, c] < 0:
            logs.isolated[k, c] = step
    for c in range(FL.N_NIS):
        logs.nis[k, step, c] = fw.nis[c]
    EC.state_std(fw.x, fw.P, logs.sd[k, step])
    nees(k, step, rs, fw, logs)


class EstimatedBatch(NamedTuple):
    """What the estimator loop of a batch flies and writes: the batch (as the engine's),
    its schedule and corridor, the recording, the filters, the sensors and the logs."""

    run: BatchInputs
    sched: law.ScheduleArrays
    corr: SM.CorridorArrays
    rec: Recording
    model: EC.FilterModel
    sens: SensorInputs
    logs: EstimatorLogs


@hot(inline=True)
def estimated_sample(k: int, step: int, eb: EstimatedBatch, rs: RunState, fw: EC.FilterWork) -> int:
    """One control sample of run ``k`` with the estimator in the loop (the module
    docstring's steps 1-4); returns the divergence code of the sample."""
    run, sens = eb.run, eb.sens
    p = run.params[ST._row(k, run.params.shape[0])]
    t = step * p[P.DT_CTRL]
    ST.load_disturbance(rs.inputs, run, k, step, rs.env, t)
    fresh = sens.fresh[ST._row(k, sens.fresh.shape[0]), step]
    sense(rs.state, rs.inputs, sens, k, step, fw.held)
    failed_sensors(run, k, t, fw.held, fresh, rs.aux)
    sf = sens.fault[ST._row(k, sens.fault.shape[0])]
    sensor_fault(sf, t, fw.held, fresh, eb.logs.stuck[k : k + 1])
    EC.update(fw, eb.model, fresh, p)
    EC.estimated_state(fw)
    if step == 0:  # the law's speed differentiator starts at what the law sees
        rs.cs[law.CS_U_PREV] = fw.x_hat[P.U]
    accel = model_acceleration(fw, rs.inputs, p) if step > 0 else math.nan
    log_sample(k, step, rs, fw, eb.logs)
    air_hat = EC.airspeed(fw.x)
    code = ST.sample_step(
        k, step, run, eb.sched, eb.corr, rs, eb.rec, False, fw.x_hat, air_hat, accel
    )
    eb.logs.air[k, step, 0] = rs.aux[COL.AUX_AIRSPEED]
    eb.logs.air[k, step, 1] = air_hat
    if code == ST.OK and step < eb.rec.n_steps:
        EC.predict(fw, eb.model, k, p, rs.inputs)
    return code


@hot
def fly_estimated_run(k: int, eb: EstimatedBatch, rs: RunState, fw: EC.FilterWork) -> None:
    """Fly run ``k`` with its filter from its start to its end or its divergence."""
    ST.start_run(k, eb.run, rs)
    EC.start_filter(fw, eb.model, eb.run.x0[k])
    code, step = ST.OK, 0
    for step in range(eb.rec.n_steps + 1):
        code = estimated_sample(k, step, eb, rs, fw)
        if code != ST.OK:
            break
    eb.logs.last[k] = step
    for c in range(SN.N_MEAS):
        eb.logs.gated[k, c] = fw.gated[c]
    ST.finish_run(k, step, code, eb.run, rs, eb.rec)


@njit(cache=True)
def _fly_one(k: int, eb: EstimatedBatch) -> None:
    """Run ``k`` with its working arrays allocated here (per thread)."""
    rs = ST.new_run_state()
    p = eb.run.params[ST._row(k, eb.run.params.shape[0])]
    fw = EC.new_filter_work(eb.model.p0.shape[0], p[P.DT_CTRL])
    fly_estimated_run(k, eb, rs, fw)


@njit(cache=True, parallel=True)
def run_estimated_batch(
    run: BatchInputs,
    schedule: law.ScheduleArrays,
    corr: SM.CorridorArrays,
    rec: Recording,
    model: EC.FilterModel,
    sens: SensorInputs,
    logs: EstimatorLogs,
) -> None:
    """Fly every run of the batch with its filter into ``rec`` and ``logs`` (one thread
    per run). A parallel loop takes named tuples of arrays but not a tuple of them, so
    the :class:`EstimatedBatch` is put together in the loop body (the schedule not named
    ``sched``: see :func:`tiltcli.sim.engine.run_batch`)."""
    for k in prange(run.x0.shape[0]):  # runs are independent: one thread each
        _fly_one(k, EstimatedBatch(run, schedule, corr, rec, model, sens, logs))
