"""An estimator that knows when it is wrong (issue 30): NIS and NEES against their
chi-square bounds, a mistuned filter flagged, the vertical wind kept off the post-stall
branch, failed sensors detected and isolated.

What is checked:

* the chi-square bounds are scipy's quantiles, and the fraction test reproduces its
  design figures on synthetic chi-square samples (a consistent filter's 0.95; a variance
  underpredicted 2x gives 0.87, outside the claim's [0.90, 0.99]);
* the calm 60 s forward conversion (UKF, sensor seeds 1-3): the joint NIS inside its 95 %
  bounds for 0.90-0.99 of the samples (measured 0.947-0.959 over 200 seeds), the claim
  "estimator consistent" holds; a filter told its sensors are 10 times better than they
  are (noise 1-sigma / 10: R 100x too small) is flagged inconsistent;
* sensor seed 1 (before issue 30 its wind settled on the post-stall branch, -33 m/s
  down): the wind ends within 3 sigma of calm air;
* sensor faults at t = 8 s of the conversion (airspeed about 25 m/s): an altimeter bias
  step of 5 m is declared failed within 0.1 s, that channel and only it, and the flight
  goes on within the paper's limits; a stuck or drifting pitot and a pitch-rate gyro
  bias are isolated by the parity checks of :mod:`tiltcli.estimation.parity` within
  their stated times (0.1 s, 6 s, 1 s); a single wild sample is gated, not isolated; no
  channel is isolated in a healthy flight;
* compiled and filterpy backends give the same NIS, NEES and isolations.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tiltcli.config import load
from tiltcli.estimation import default_suite
from tiltcli.estimation import filters as FL
from tiltcli.estimation import sensors as SN
from tiltcli.sim import claims as CL
from tiltcli.sim import consistency as CN
from tiltcli.sim import estimator_engine as EE
from tiltcli.sim import scenarios
from tiltcli.sim.estimated import run_with_estimator
from tiltcli.sim.metrics import transition_metrics

T_FAIL = 8.0  # s: airspeed about 25 m/s, the tilt at 44 deg


def _batch(duration_s: float, n: int):
    config, scenario = load(scenario="transition", overrides=[f"scenario.duration_s={duration_s}"])
    batch = scenarios.build_batch(config, scenario)
    many = dataclasses.replace(batch)
    many.x0 = np.repeat(batch.x0[:1], n, axis=0)
    many.labels = [f"run {k}" for k in range(n)]
    return config, many


def _fault(channel: int, step: float = 0.0, rate: float = 0.0, stuck: bool = False):
    row = np.zeros(EE.N_SENSOR_FAULT)
    row[:] = (channel, T_FAIL, step, rate, 1.0 if stuck else 0.0)
    return row


# --- the test itself, on synthetic samples ------------------------------------------------
def test_chi2_bounds_are_the_quantiles():
    from scipy.stats import chi2

    lo, hi = CN.chi2_bounds(np.array([1, 7, 9]))
    np.testing.assert_allclose(lo, chi2.ppf(0.025, [1, 7, 9]), rtol=1e-12)
    np.testing.assert_allclose(hi, chi2.ppf(0.975, [1, 7, 9]), rtol=1e-12)
    assert lo[0] == pytest.approx(0.000982, rel=1e-3) and hi[0] == pytest.approx(5.024, rel=1e-3)


@pytest.mark.parametrize(("scale", "low", "high"), [(1.0, 0.945, 0.955), (2.0, 0.86, 0.88)])
def test_fraction_inside_of_chi_square_samples(scale, low, high):
    """A consistent scalar innovation: 95 % inside; one whose variance the filter
    underpredicts twofold: 87 % (the module's design figures)."""
    d = scale * np.random.default_rng(3).chisquare(1, 200_000)
    inside, mean, count = CN._inside(d, np.ones(d.size))
    assert low < inside < high and count == d.size
    assert mean == pytest.approx(scale, rel=0.02)
    assert (CN.INSIDE_MIN <= inside <= CN.INSIDE_MAX) == (scale == 1.0)


def test_screen_gates_a_wild_sample_and_isolates_a_persistent_one():
    gains = (25.0, 4.0, 50.0)
    cusum, failed, keep = np.zeros(7), np.zeros(7), np.zeros(7, dtype=bool)
    idx = np.array([SN.ALTITUDE, SN.PITCH])
    kept = FL.screen_channels(np.array([30.0, 1.0]), idx, 2, cusum, failed, gains, keep)
    assert kept == 1 and not keep[0] and keep[1] and failed[SN.ALTITUDE] == 0.0  # gated only
    assert cusum[SN.ALTITUDE] == 26.0 and cusum[SN.PITCH] == 0.0
    for _ in range(3):  # healthy samples bring the CUSUM down by k - 1 = 3 each
        FL.screen_channels(np.array([1.0, 1.0]), idx, 2, cusum, failed, gains, keep)
    assert cusum[SN.ALTITUDE] == 17.0
    for _ in range(6):  # a 3-sigma bias (d = 10) adds 6 a sample: 17 + 6 * 6 = 53 > 50
        FL.screen_channels(np.array([10.0, 1.0]), idx, 2, cusum, failed, gains, keep)
    assert failed[SN.ALTITUDE] == 1.0 and failed[SN.PITCH] == 0.0
    assert not keep[0] and keep[1]


# --- the conversion --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def calm():
    """Calm 60 s conversions, sensor seeds 1-3: the filter as tuned, and mistuned."""
    config, batch = _batch(60.0, 3)
    seeds = [[s, 0] for s in (1, 2, 3)]
    out = {}
    for scale in (1.0, 0.1):
        # the mistuned filter with the gate and the isolation off: what the consistency
        # monitor says of it alone (with them on it refuses every sample: d is about 100)
        off = {}
        if scale != 1.0:
            off = {"gate_nis": math.inf, "fault_cusum_h": math.inf, "parity_checks": False}
        res, ests = run_with_estimator(
            config, batch, "ukf", default_suite(), 0, noise_seeds=seeds, noise_scale=scale, **off
        )
        out[scale] = (res, ests)
    return out


def test_calm_conversion_is_consistent(calm):
    res, ests = calm[1.0]
    for k, est in enumerate(ests):
        c = est.consistency
        assert res.ok(k)
        assert CN.INSIDE_MIN <= c["nis_inside_95"] <= CN.INSIDE_MAX, c["nis_inside_95"]
        assert 0.8 < c["nis_mean_per_dof"] < 1.2
        assert c["estimator_consistent"]
        assert all(r["pass"] for r in CL.check_claims(c, CL.ESTIMATOR_CLAIMS))
        for name in SN.CHANNELS:  # each channel's marginal too
            assert 0.85 <= c[f"nis_inside_95_{name}"] <= 0.99, name
        assert not any(c[f"isolated_{name}_s"] is not None for name in SN.CHANNELS)
        assert 0.5 < c["nees_inside_95"] <= 1.0  # reported; see the module docstring


def test_mistuned_filter_is_flagged_inconsistent(calm):
    """R 100x too small (noise 1-sigma 10x), gate and isolation off: the innovations dwarf
    what the filter predicts; the claim fails."""
    _, ests = calm[0.1]
    for est in ests:
        c = est.consistency
        assert c["nis_inside_95"] < 0.5 and c["nis_mean_per_dof"] > 5.0, c["nis_inside_95"]
        assert not c["estimator_consistent"]
        assert not all(r["pass"] for r in CL.check_claims(c, CL.ESTIMATOR_CLAIMS))


def test_seed_1_wind_ends_within_three_sigma(calm):
    """Sensor seed 1: before issue 30 the wind settled at -33 m/s down, +8 m/s forward."""
    _, ests = calm[1.0]
    c = ests[0].consistency
    assert c["wind_error_sigmas_final"] < 3.0 and not c["wind_beyond_3_sigma"]
    w = ests[0].columns["est_wind_w_m_s"]
    assert np.max(np.abs(w)) < 3.0


# --- sensor faults -------------------------------------------------------------------------
#: fault -> (row, the channel to isolate, the detection time it must meet [s]): the
#: stated times of tiltcli.estimation.parity (stuck: 4 repeats of a 50 Hz pitot, 0.08 s;
#: drift: the two averages part by 3 m/s after 5.3 s at 1 m/s per s; gyro: the kinematic
#: residual reaches 5 sigma = 1.44 deg after 0.72 s at 2 deg/s) and the CUSUM's (altimeter)
FAULTS = {
    "altimeter +5 m": (_fault(SN.ALTITUDE, step=5.0), "altitude", 0.1),
    "pitot stuck": (_fault(SN.AIRSPEED, stuck=True), "airspeed", 0.1),
    "pitot drift 1 m/s/s": (_fault(SN.AIRSPEED, rate=1.0), "airspeed", 6.0),
    "gyro +2 deg/s": (_fault(SN.PITCH_RATE, step=math.radians(2.0)), "pitch_rate", 1.0),
}
#: what is not yet met (measured, sensor seed 2, failure at 8 s); empty since the parity
#: checks (before: the stuck pitot's wind states tripped the vertical speed at 15.24 s, the
#: drift was never declared, the gyro bias had the pitch declared at 8.36 s)
NOT_YET: dict[str, str] = {}


@pytest.fixture(scope="module")
def faulted():
    config, batch = _batch(30.0, len(FAULTS) + 1)
    rows = np.array([EE.no_sensor_fault()[0], *(f[0] for f in FAULTS.values())])
    seeds = [[2, 0]] * rows.shape[0]
    return run_with_estimator(
        config, batch, "ukf", default_suite(), 0, noise_seeds=seeds, sensor_faults=rows
    )


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=NOT_YET[n]))
        if n in NOT_YET
        else n
        for n in FAULTS
    ],
)
def test_sensor_fault_detected_isolated_and_flown_through(faulted, name):
    res, ests = faulted
    k = 1 + list(FAULTS).index(name)
    _, channel, within_s = FAULTS[name]
    c = ests[k].consistency
    isolated = {n: c[f"isolated_{n}_s"] for n in SN.CHANNELS if c[f"isolated_{n}_s"] is not None}
    assert set(isolated) == {channel}, isolated
    assert T_FAIL <= isolated[channel] <= T_FAIL + within_s, isolated
    assert res.ok(k)
    m = transition_metrics(res.table(k))
    assert m["max_altitude_deviation_m"] < CL.ALTITUDE_LIMIT_M


def test_healthy_run_of_the_fault_batch_isolates_nothing(faulted):
    _, ests = faulted
    c = ests[0].consistency
    assert all(c[f"isolated_{n}_s"] is None for n in SN.CHANNELS)


def test_sensor_fault_rows_are_checked():
    config, batch = _batch(4.0, 2)
    with pytest.raises(ValueError, match="sensor_faults"):
        run_with_estimator(config, batch, "ukf", default_suite(), 0, sensor_faults=np.zeros((3, 5)))


# --- both backends ----------------------------------------------------------------------------
def test_backends_agree_on_the_monitoring():
    config, batch = _batch(12.0, 2)
    rows = np.array([EE.no_sensor_fault()[0], _fault(SN.ALTITUDE, step=5.0)])
    out = {}
    for backend in ("compiled", "filterpy"):
        _, ests = run_with_estimator(
            config,
            batch,
            "ukf",
            default_suite(),
            7,
            backend=backend,
            sensor_faults=rows,
        )
        out[backend] = [e.consistency for e in ests]
    for a, b in zip(out["compiled"], out["filterpy"], strict=True):
        assert a.keys() == b.keys()
        for key, value in b.items():
            if isinstance(value, float) and math.isfinite(value):
                assert a[key] == pytest.approx(value, rel=1e-6, abs=1e-9), key
            else:
                assert a[key] == value, key
