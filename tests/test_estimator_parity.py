"""The analytic-redundancy checks of :mod:`tiltcli.estimation.parity` on synthetic sensor
streams whose truth is written here (not flown): a smooth pitch history and its exact
derivative, a ground speed ramp with a steady wind; white noise of the default sensors.

Checked: no check trips on healthy streams over an hour of samples; a stuck channel is
declared after STUCK_REPEATS fresh repeats; a gyro bias of 2 deg/s is blamed on the gyro
within its stated time (threshold / bias) (a pitch step too: a stated limit); a pitot drift
of 1 m/s per s is declared within the time the two averages' algebra gives.
"""

from __future__ import annotations

import math

import numpy as np

from tiltcli.estimation import default_suite
from tiltcli.estimation import parity as PY
from tiltcli.estimation import sensors as SN

DT = 0.01
SUITE = default_suite()
R = np.diag(SUITE.noise_std**2)


def _fly(n: int, seed: int, fault=None, fresh_every: int = 1):
    """Stream ``n`` samples through the checks; ``fault(t, z)`` corrupts z in place.
    Returns (failed flags, the sample each channel was declared at, -1 never)."""
    rng = np.random.default_rng(seed)
    mon, failed = PY.new_monitor(DT), np.zeros(SN.N_MEAS)
    at = np.full(SN.N_MEAS, -1)
    fresh = np.ones(SN.N_MEAS, dtype=bool)
    for k in range(n):
        t = k * DT
        theta = math.radians(3.0) * math.sin(0.7 * t)  # pitch and its exact rate
        q = math.radians(3.0) * 0.7 * math.cos(0.7 * t)
        u = 10.0 + 0.8 * (t % 60.0)  # accelerating, 10-58 m/s
        w = 0.5 * math.sin(0.2 * t)
        state = np.array([0.0, -300.0, u, w, theta, q, 0.5, 0.0])
        z = SN.ideal(state, (-3.0, 0.5)) + SUITE.noise_std * rng.standard_normal(SN.N_MEAS)
        if fault is not None:
            fault(t, z)
        PY.screen(mon, z, fresh, DT, R, failed)
        at[(failed > 0.5) & (at < 0)] = k
    return failed, at


def test_healthy_streams_trip_nothing_in_an_hour():
    failed, _ = _fly(360_000, seed=1)
    assert not failed.any()


def test_stuck_channel_is_declared_after_its_repeats():
    def stuck(t, z):
        if t >= 5.0:
            z[SN.ALTITUDE] = 300.25

    failed, at = _fly(600, seed=2, fault=stuck)
    assert [c for c in range(SN.N_MEAS) if failed[c]] == [SN.ALTITUDE]
    assert at[SN.ALTITUDE] == 500 + PY.STUCK_REPEATS  # the first stuck sample, then 4 repeats


def test_gyro_bias_blamed_on_the_gyro_within_threshold_over_bias():
    bias = math.radians(2.0)

    def gyro(t, z):
        if t >= 10.0:
            z[SN.PITCH_RATE] += bias

    n_win = PY.window_samples(DT)
    sigma = math.sqrt(2 * R[SN.PITCH, SN.PITCH] + n_win * DT**2 * R[SN.PITCH_RATE, SN.PITCH_RATE])
    stated_s = PY.PARITY_SIGMAS * sigma / bias  # the ramp reaches the threshold
    for seed in range(5):
        failed, at = _fly(1500, seed=10 + seed, fault=gyro)
        assert [c for c in range(SN.N_MEAS) if failed[c]] == [SN.PITCH_RATE]
        delay = at[SN.PITCH_RATE] * DT - 10.0
        assert 0.0 < delay < stated_s + 0.3, delay  # noise: +-1 sigma of the ramp is 0.14 s


def test_pitch_step_is_blamed_on_the_gyro_a_stated_limit():
    """The kinematic parity sees a pitch step but cannot tell it from the gyro (no third
    attitude measure): it declares the gyro failed, at the step's first sample."""

    def pitch(t, z):
        if t >= 10.0:
            z[SN.PITCH] += math.radians(3.0)

    failed, at = _fly(1200, seed=3, fault=pitch)
    assert [c for c in range(SN.N_MEAS) if failed[c]] == [SN.PITCH_RATE]
    assert at[SN.PITCH_RATE] == 1000


def test_pitot_drift_declared_when_the_averages_part():
    def drift(t, z):
        if t >= 20.0:
            z[SN.AIRSPEED] += 1.0 * (t - 20.0)

    # fast - slow of a ramp a t: a (tau_s (1 - e^(-t/tau_s)) - tau_f (1 - e^(-t/tau_f)))
    ts = np.arange(0.0, 30.0, DT)
    tf, tsl = PY.PITOT_FAST_S, PY.PITOT_SLOW_S
    gap = tsl * (1 - np.exp(-ts / tsl)) - tf * (1 - np.exp(-ts / tf))
    expected_s = ts[np.argmax(gap > PY.PITOT_LIMIT_M_S)]
    failed, at = _fly(3000, seed=4, fault=drift)
    assert [c for c in range(SN.N_MEAS) if failed[c]] == [SN.AIRSPEED]
    assert abs(at[SN.AIRSPEED] * DT - 20.0 - expected_s) < 0.3, (at[SN.AIRSPEED], expected_s)
