"""Sensor-fault isolation by analytic redundancy: checks on the raw measurements that do
not go through the filter (issue 30).

Why not the filter's innovations alone: a per-channel CUSUM of the normalised
innovations blames the sensor the filter trusts least, not the one that failed. Measured
before these checks (UKF, calm conversion, sensor seed 2, failure at 8 s): a pitch-rate
gyro bias of 2 deg/s was taken into the pitch-rate state and the PITCH was declared
failed (8.36 s), then every channel; a frozen pitot was absorbed by the wind states until
the vertical speed (15.2 s) and the altimeter (16.4 s) were declared failed; a pitot
drifting 1 m/s per s was absorbed by the forward wind and never declared. Three checks,
each on a relation the sensors must keep whatever the filter believes:

Stuck (every channel)
    A sensor with white noise never delivers the same value twice: :data:`STUCK_REPEATS`
    fresh samples in a row equal to the one before (bit for bit) declare the channel stuck.
    No false alarm is possible on a channel with noise (the probability that two draws of
    a continuous distribution coincide is zero); a real sensor's quantisation step would
    need the test "variance below a floor" instead. Channels configured noise-free are not
    checked. Detection: STUCK_REPEATS samples of the channel (pitot at 50 Hz: 0.08 s).

Kinematic parity (pitch and pitch rate)
    In the 3-DOF model theta_dot = q exactly (:mod:`tiltcli.physics.dynamics`), so over a
    sliding window of :data:`WINDOW_S`
    ``r = (theta_k - theta_k-N) - sum (q_j + q_j-1) / 2 dt`` is measurement noise only:
    ``var r = 2 sigma_theta^2 + N dt^2 sigma_q^2`` (white noise; the trapezoid's error on a
    smooth q is below 1e-4 deg). ``|r| > PARITY_SIGMAS sigma_r`` declares a failure of the
    pair, and it is blamed on the gyro. With the defaults (pitch 0.2 deg, gyro 0.5 deg/s
    at 100 Hz, window 1 s) sigma_r = 0.287 deg and the threshold 1.44 deg: a gyro bias b
    ramps r to b times the window, so a bias above 1.44 deg/s is caught, after 1.44 / b
    seconds (0.72 s at 2 deg/s). A failed pitch sensor (step or drift) would be blamed on
    the gyro as well: the sensor set has no third measure of attitude (a stated limit; the
    issue's fault set has no pitch failure). Tried first and measured wrong: telling a
    pitch step (r jumps in one sample) from a gyro bias (r ramps) by r against its running
    average at the trip blamed the pitch for a 2 deg/s gyro bias in 3 of 4 cells of the
    fault map (the trip is an upward noise crossing, so r is biased up there). The
    filter's per-channel CUSUM does not isolate these two channels
    (:data:`tiltcli.estimation.filters.PARITY_CHANNELS`); its gate
    still refuses a wild sample.

Pitot parity (airspeed against ground speed and climb rate)
    ``r = V_pitot - |(u, w)|_ground`` is minus the wind along the flight path plus the
    pitot's error. The wind changes slowly against a drift, so the difference of a fast
    and a slow exponential average of r (:data:`PITOT_FAST_S`, :data:`PITOT_SLOW_S`) stays
    near zero in calm air and within about 1 m/s in moderate Dryden turbulence (measured:
    the benchmark), while a drift of a m/s per s brings it to a (slow - fast) = 4.5 a m/s.
    ``|fast - slow| > PITOT_LIMIT_M_S`` declares the pitot failed. Checked above
    :data:`PITOT_MIN_M_S` of ground airspeed only (below, the magnitude's nonlinearity in
    the wind dominates).

Everything here is compiled and allocation-free (one call per control sample, both
estimator backends: the same numbers). A channel declared failed is never fused again.

Measured (UKF, calm 30 s conversion, sensor seed 2, failure at 8 s; the tests): the
altimeter +5 m step isolated at once by the CUSUM, the stuck pitot after 0.08 s, the pitot
drifting 1 m/s per s after 5.71 s, the gyro +2 deg/s bias after 0.59 s, each that channel
alone, the altitude held within 0.4 m. Detection times over sensor seeds, calm and
moderate Dryden, and false alarms per hour: ``benchmarks/bench_fault_detection.py``.
"""

from __future__ import annotations

import math

import numpy as np

from tiltcli._runtime.jit import hot
from tiltcli.estimation import sensors as S

#: fresh samples in a row equal to the one before that declare a channel stuck
STUCK_REPEATS = 4
#: kinematic parity: window [s], threshold [sigmas of the residual]
WINDOW_S = 1.0
PARITY_SIGMAS = 5.0
#: pitot parity: the two averages' time constants [s], the limit on their difference
#: [m/s], the ground airspeed below which it is not checked [m/s]
PITOT_FAST_S, PITOT_SLOW_S = 0.5, 5.0
PITOT_LIMIT_M_S = 3.0
PITOT_MIN_M_S = 10.0

# layout of the monitor vector (per run)
M_LAST = 0  # [7] each channel's last fresh sample
M_REPEAT = M_LAST + S.N_MEAS  # [7] how many fresh samples in a row repeated it
M_FAST, M_SLOW, M_PITOT_ON = M_REPEAT + S.N_MEAS, M_REPEAT + S.N_MEAS + 1, M_REPEAT + S.N_MEAS + 2
M_INTEGRAL, M_Q_PREV, M_COUNT, M_HEAD = range(M_PITOT_ON + 1, M_PITOT_ON + 5)
M_RING = M_HEAD + 1  # [2 * n_window]: theta and the gyro's integral at each sample


@hot
def window_samples(dt: float) -> int:
    """Samples in the kinematic parity's window at control sample ``dt`` [s]."""
    return max(1, int(math.floor(WINDOW_S / dt + 0.5)))  # noqa: RUF046 (numba: a float)


def new_monitor(dt: float) -> np.ndarray:
    """The monitor vector of one run (every check not started: :func:`reset`)."""
    mon = np.zeros(M_RING + 2 * window_samples(dt))
    reset(mon)
    return mon


@hot
def reset(mon: np.ndarray) -> None:
    """Start every check afresh (no sample seen)."""
    for i in range(mon.shape[0]):
        mon[i] = math.nan if M_LAST <= i < M_LAST + S.N_MEAS else 0.0


@hot
def screen(
    mon: np.ndarray,
    held: np.ndarray,
    fresh: np.ndarray,
    dt: float,
    r: np.ndarray,
    failed: np.ndarray,
) -> None:
    """The three checks of the module docstring on the measurements ``held`` [7] of one
    control sample (``fresh``: which channels took a new sample); a failed channel gets
    ``failed[c] = 1``. ``r`` [7, 7]: the filter's measurement noise (its diagonal, the
    sensors' variances)."""
    # stuck: fresh samples repeating the last one bit for bit
    for c in range(S.N_MEAS):
        if not fresh[c] or not r[c, c] > 0.0 or not math.isfinite(held[c]):
            continue
        if held[c] == mon[M_LAST + c]:
            mon[M_REPEAT + c] += 1.0
            if mon[M_REPEAT + c] >= STUCK_REPEATS:
                failed[c] = 1.0
        else:
            mon[M_REPEAT + c] = 0.0
        mon[M_LAST + c] = held[c]
    _kinematic(mon, held, dt, r, failed)
    _pitot(mon, held, dt, failed)


@hot(inline=True)
def _kinematic(mon, held, dt: float, r_noise, failed) -> None:
    """The pitch / pitch-rate parity over the sliding window (ring buffer in ``mon``)."""
    theta, q = held[S.PITCH], held[S.PITCH_RATE]
    if failed[S.PITCH] > 0.5 or failed[S.PITCH_RATE] > 0.5:
        return
    if not (math.isfinite(theta) and math.isfinite(q)):
        return
    n = (mon.shape[0] - M_RING) // 2
    count = int(mon[M_COUNT])
    if count > 0:
        mon[M_INTEGRAL] += 0.5 * (q + mon[M_Q_PREV]) * dt
    mon[M_Q_PREV] = q
    head = int(mon[M_HEAD])
    old_theta, old_integral = mon[M_RING + 2 * head], mon[M_RING + 2 * head + 1]
    mon[M_RING + 2 * head], mon[M_RING + 2 * head + 1] = theta, mon[M_INTEGRAL]
    mon[M_HEAD] = (head + 1) % n
    mon[M_COUNT] = count + 1
    if count < n:  # the window is not full yet
        return
    r = (theta - old_theta) - (mon[M_INTEGRAL] - old_integral)
    var_th, var_q = r_noise[S.PITCH, S.PITCH], r_noise[S.PITCH_RATE, S.PITCH_RATE]
    sigma = math.sqrt(2.0 * var_th + n * dt * dt * var_q)
    limit = PARITY_SIGMAS * sigma
    if abs(r) > limit and sigma > 0.0:
        failed[S.PITCH_RATE] = 1.0


@hot(inline=True)
def _pitot(mon, held, dt: float, failed) -> None:
    """The pitot against the ground airspeed: fast minus slow average of their difference."""
    if failed[S.AIRSPEED] > 0.5:
        return
    v_air, u, w = held[S.AIRSPEED], held[S.GROUND_SPEED], -held[S.VERTICAL_SPEED]
    if not (math.isfinite(v_air) and math.isfinite(u) and math.isfinite(w)):
        return
    v_ground = math.sqrt(u * u + w * w)
    if v_ground < PITOT_MIN_M_S or failed[S.GROUND_SPEED] > 0.5:
        mon[M_PITOT_ON] = 0.0  # restarts when back above
        return
    r = v_air - v_ground
    if mon[M_PITOT_ON] < 0.5:
        mon[M_FAST], mon[M_SLOW], mon[M_PITOT_ON] = r, r, 1.0
        return
    mon[M_FAST] += (dt / PITOT_FAST_S) * (r - mon[M_FAST])
    mon[M_SLOW] += (dt / PITOT_SLOW_S) * (r - mon[M_SLOW])
    if abs(mon[M_FAST] - mon[M_SLOW]) > PITOT_LIMIT_M_S:
        failed[S.AIRSPEED] = 1.0
