"""Sensors, Kalman filters (EKF, UKF) and the closed loop flown on the estimated state.

What is checked:

* sensor models: ideal values (the pitot reads air-relative speed), sample-and-hold at
  the sensor rate, bias and noise statistics, deterministic seeding, the config mapping;
* filters: the process model is the plant's RK4 map, x is dead-reckoned, stale samples
  are not fused, filterpy is imported lazily;
* closed loop (default shipped aircraft, seed fixed): the estimate is well inside the raw
  sensor noise on a hover (helicopter steps, 20 s) and on the conversion; with near-perfect
  sensors the estimated-state loop reproduces truth feedback (scenarios.run); the
  conversion with the UKF in the loop still meets the paper's claims; the recorded
  layout, divergence codes and seeding behave as the engine's.

Measured when written (conversion, default suite, seed 7; truth feedback 12.45 s,
0.092 m, 0.082 deg): UKF and EKF both 12.45 s, 0.176 m, 0.104 deg; altitude RMSE
0.054 m (raw sensor 0.498 m), pitch RMSE 0.032 deg (raw sensor 0.200 deg).
"""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import FrozenInstanceError, replace

import numpy as np
import pytest

from tiltcli.config import load
from tiltcli.config.loader import with_updates
from tiltcli.estimation import (
    ProcessNoise,
    SensorSpec,
    SensorSuite,
    default_suite,
    ideal,
    make_estimator,
    perfect_suite,
)
from tiltcli.estimation import sensors as SN
from tiltcli.physics import params as P
from tiltcli.physics.fused import rk4_step
from tiltcli.sim import columns as COL
from tiltcli.sim import engine as E
from tiltcli.sim import scenarios
from tiltcli.sim.estimated import run_with_estimator
from tiltcli.sim.metrics import transition_metrics

SEED = 7
KINDS = ("ukf", "ekf")


# --- fixtures ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def transition():
    config, scenario = load(scenario="transition")
    batch = scenarios.build_batch(config, scenario)
    truth = scenarios.run(config, batch)
    return config, batch, truth


@pytest.fixture(scope="module")
def hover():
    # helicopter mode from trimmed hover: run 0 a 100 m climb, run 1 a 6 deg pitch step
    config, scenario = load(scenario="helicopter", overrides=["scenario.duration_s=20.0"])
    batch = scenarios.build_batch(config, scenario)
    return config, batch, scenarios.run(config, batch)


@pytest.fixture(scope="module")
def estimated_transition(transition):
    config, batch, _ = transition
    return {k: run_with_estimator(config, batch, k, default_suite(), SEED) for k in KINDS}


@pytest.fixture(scope="module")
def estimated_hover(hover):
    config, batch, _ = hover
    return {k: run_with_estimator(config, batch, k, default_suite(), SEED) for k in KINDS}


def _state(config, speed=0.0):
    from tiltcli.physics.trim import trim_hover, trim_level

    return (trim_hover(config, 300.0) if speed == 0 else trim_level(config, speed, 300.0)).state


# --- sensors ----------------------------------------------------------------------------
def test_ideal_measurement_reads_each_channel_and_air_relative_speed():
    x = np.array([5.0, -300.0, 60.0, 2.0, 0.03, 0.01, 0.5, 0.02])
    z = ideal(x, (10.0, -1.0))
    assert z[SN.ALTITUDE] == 300.0 and z[SN.VERTICAL_SPEED] == -2.0
    assert z[SN.GROUND_SPEED] == 60.0 and z[SN.PITCH] == 0.03 and z[SN.PITCH_RATE] == 0.01
    assert z[SN.TILT] == 0.5
    assert z[SN.AIRSPEED] == pytest.approx(math.hypot(50.0, 3.0))


def test_sensor_holds_its_last_sample_between_samples():
    suite = default_suite()  # altitude at 50 Hz, pitch at 100 Hz
    rng = np.random.default_rng(0)
    x = _state(load()[0])
    fresh, alt = [], []
    for step in range(10):
        z = suite.measure(x, (0.0, 0.0), rng, step * 0.01)
        fresh.append(suite.fresh.copy())
        alt.append(z[SN.ALTITUDE])
    fresh_arr = np.array(fresh)
    assert fresh_arr[:, SN.PITCH].all()
    assert list(fresh_arr[:, SN.ALTITUDE]) == [True, False] * 5
    assert all(alt[i] == alt[i + 1] for i in range(0, 10, 2))  # held
    assert len(set(alt)) == 5


def test_sensor_rate_slower_than_a_tenth():
    suite = default_suite().with_spec("airspeed", rate_hz=10.0)
    rng = np.random.default_rng(0)
    x = _state(load()[0])
    n_fresh = 0
    for step in range(100):  # 1 s at 100 Hz
        suite.measure(x, (0.0, 0.0), rng, step * 0.01)
        n_fresh += bool(suite.fresh[SN.AIRSPEED])
    assert n_fresh == 10


def test_noise_and_bias_statistics():
    suite = default_suite().with_spec("altitude", bias=1.5, rate_hz=1000.0)
    rng = np.random.default_rng(1)
    x = _state(load()[0])
    z = np.array([suite.measure(x, (0.0, 0.0), rng, k * 0.001)[SN.ALTITUDE] for k in range(4000)])
    err = z - 300.0
    assert np.mean(err) == pytest.approx(1.5, abs=0.05)
    assert np.std(err) == pytest.approx(0.5, rel=0.05)


def test_measurements_are_seeded():
    x = _state(load()[0])

    def seq(seed):
        suite, rng = default_suite(), np.random.default_rng(seed)
        return np.array([suite.measure(x, (0.0, 0.0), rng, k * 0.01) for k in range(20)])

    assert np.array_equal(seq(3), seq(3))
    assert not np.array_equal(seq(3), seq(4))


def test_default_suite_values():
    s = default_suite()
    assert s["altitude"].noise_std == 0.5 and s["vertical_speed"].noise_std == 0.2
    assert s["ground_speed"].noise_std == 0.1 and s["airspeed"].noise_std == 0.5
    assert s["pitch"].noise_std == pytest.approx(math.radians(0.2))
    assert s["pitch_rate"].noise_std == pytest.approx(math.radians(0.5))
    assert s["tilt"].noise_std == pytest.approx(math.radians(0.1))
    assert all(sp.bias == 0.0 and 50.0 <= sp.rate_hz <= 100.0 for sp in s.specs)
    with pytest.raises(FrozenInstanceError):
        s["altitude"].noise_std = 1.0


def test_spec_and_suite_validation():
    with pytest.raises(ValueError, match="noise_std"):
        SensorSpec("altitude", -1.0)
    with pytest.raises(ValueError, match="rate_hz"):
        SensorSpec("altitude", 0.5, 0.0, 0.0)
    with pytest.raises(ValueError, match="unknown sensor"):
        SensorSpec("gps", 0.5)
    with pytest.raises(ValueError, match="each of"):
        SensorSuite(list(default_suite().specs[:-1]))


def test_config_mapping_round_trip_and_errors():
    suite = SensorSuite.from_mapping(
        {"pitch": {"noise_std_deg": 0.5, "rate_hz": 200.0}, "altitude": {"bias_m": 2.0}}
    )
    assert suite["pitch"].noise_std == pytest.approx(math.radians(0.5))
    assert suite["pitch"].rate_hz == 200.0 and suite["altitude"].bias == 2.0
    assert suite["tilt"] == default_suite()["tilt"]
    again = SensorSuite.from_mapping(suite.to_mapping())
    for a, b in zip(again.specs, suite.specs, strict=True):
        assert a.name == b.name and a.rate_hz == b.rate_hz
        assert a.noise_std == pytest.approx(b.noise_std) and a.bias == pytest.approx(b.bias)
    with pytest.raises(ValueError) as exc:
        SensorSuite.from_mapping(
            {"pitch": {"noise_std_m": 1.0}, "gps": {}, "tilt": {"rate_hz": -1}}
        )
    msg = str(exc.value)
    assert "estimation.sensors.pitch.noise_std_m: unknown key (got 1.0)" in msg
    assert "estimation.sensors.gps: unknown sensor" in msg and "rate_hz" in msg


# --- filters ----------------------------------------------------------------------------
def test_unknown_kind_and_bad_x0():
    config = load()[0]
    p = P.pack(config)
    with pytest.raises(ValueError, match="unknown estimator kind"):
        make_estimator("pf", p, 0.01, default_suite(), _state(config))
    with pytest.raises(ValueError, match="x0"):
        make_estimator("ukf", p, 0.01, default_suite(), np.zeros(7))


@pytest.mark.parametrize("kind", KINDS)
def test_predict_is_the_plant_rk4_map_and_x_is_dead_reckoned(kind):
    config = load()[0]
    p = P.pack(config)
    x0 = _state(config, 60.0)
    # a certain filter (tiny P and Q): the UKF mean is then f(mean) as well
    tiny = ProcessNoise(1e-14, 1e-14, 1e-14, 1e-14, 1e-14)
    est = make_estimator(
        kind, p, 0.01, default_suite(), x0, process_noise=tiny, p0_std=np.full(7, 1e-7)
    )
    assert est.state.shape == (8,) and np.array_equal(est.state, x0)
    controls = np.zeros(P.N_INPUT)
    controls[P.F1], controls[P.F2], controls[P.TAU_CMD] = 20000.0, 10000.0, 0.1
    controls[P.WIND_U] = 30.0  # the filter must not see this
    truth = x0.copy()
    inputs = controls.copy()
    inputs[P.WIND_U] = 0.0
    work = np.empty((5, P.N_STATE))
    x_pos = x0[P.X]
    for _ in range(50):
        u_before = truth[P.U]
        rk4_step(truth, inputs, p, 0.01, work)
        x_pos += 0.005 * (u_before + truth[P.U])
        est.predict(controls)
    np.testing.assert_allclose(est.state[1:], truth[1:], rtol=0, atol=1e-9)
    assert est.state[P.X] == pytest.approx(x_pos, abs=1e-9)
    assert np.isnan(est.std[P.X])  # not estimated


@pytest.mark.parametrize("kind", KINDS)
def test_covariance_grows_without_measurements_and_shrinks_with_them(kind):
    config = load()[0]
    x0 = _state(config, 60.0)
    est = make_estimator(kind, P.pack(config), 0.01, default_suite(), x0)
    p0 = np.trace(est.covariance)
    controls = np.zeros(P.N_INPUT)
    for _ in range(20):
        est.predict(controls)
    p_prior = np.trace(est.covariance)
    est.update(ideal(est.state))
    assert p_prior > p0 and np.trace(est.covariance) < p_prior
    assert np.allclose(est.covariance, est.covariance.T)


@pytest.mark.parametrize("kind", KINDS)
def test_update_fuses_only_fresh_channels(kind):
    config = load()[0]
    x0 = _state(config)
    # the innovation gate off: a 5 m sample is 7 sigma of this fresh filter's S, and the
    # gate would refuse it (tests/test_estimator_consistency.py checks the gate)
    est = make_estimator(kind, P.pack(config), 0.01, default_suite(), x0, gate_nis=math.inf)
    z = ideal(x0)
    z[SN.ALTITUDE] += 5.0  # a wild altitude sample, marked stale
    fresh = np.ones(SN.N_MEAS, dtype=bool)
    fresh[SN.ALTITUDE] = False
    est.update(z, fresh)
    assert est.state[P.Z] == pytest.approx(x0[P.Z], abs=1e-9)
    est.update(z)  # now fused
    assert -est.state[P.Z] > 300.0 + 1.0
    before = est.state
    est.update(np.full(SN.N_MEAS, np.nan))  # nothing to fuse
    assert np.array_equal(est.state, before)


def test_ukf_and_ekf_agree_on_one_update():
    config = load()[0]
    x0 = _state(config, 60.0)
    z = ideal(x0) + 0.05
    states = []
    for kind in KINDS:
        est = make_estimator(kind, P.pack(config), 0.01, default_suite(), x0)
        est.update(z)
        states.append(est.state)
    np.testing.assert_allclose(states[0], states[1], atol=1e-6)


def test_filterpy_is_imported_lazily():
    code = "import sys, tiltcli.estimation, tiltcli.sim.estimated; print('filterpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    assert out.stdout.strip() == "False"


# --- closed loop ----------------------------------------------------------------------
def _assert_well_inside_noise(est, suite=None):
    suite = suite or default_suite()
    sd = suite.noise_std
    assert est.rmse["rmse_altitude_m"] < 0.5 * sd[SN.ALTITUDE]
    assert est.rmse["rmse_pitch_deg"] < 0.5 * math.degrees(sd[SN.PITCH])
    # the raw sensors are what the suite says they are
    assert est.measurement_rmse["meas_rmse_altitude_m"] == pytest.approx(sd[SN.ALTITUDE], rel=0.1)
    assert est.measurement_rmse["meas_rmse_pitch_deg"] == pytest.approx(
        math.degrees(sd[SN.PITCH]), rel=0.1
    )
    for name in ("u_m_s", "w_m_s", "pitch_rate_deg_s", "tilt_deg"):
        assert est.rmse[f"rmse_{name}"] < est.measurement_rmse[f"meas_rmse_{name}"]


@pytest.mark.parametrize("kind", KINDS)
def test_rmse_well_below_sensor_noise_in_hover(kind, estimated_hover):
    result, estimates = estimated_hover[kind]
    assert len(estimates) == 2 and result.ok(0) and result.ok(1)
    for est in estimates:
        assert est.kind == kind
        _assert_well_inside_noise(est)


@pytest.mark.parametrize("kind", KINDS)
def test_rmse_well_below_sensor_noise_in_the_conversion(kind, estimated_transition):
    result, (est,) = estimated_transition[kind]
    assert result.ok(0)
    _assert_well_inside_noise(est)


@pytest.mark.parametrize("kind", KINDS)
def test_conversion_with_estimator_meets_the_paper_claims(kind, estimated_transition):
    result, _ = estimated_transition[kind]
    assert result.reason(0) is None
    m = transition_metrics(result.table(0))
    assert m["transition_time_s"] is not None and m["transition_time_s"] < 14.0
    assert m["max_altitude_deviation_m"] < 10.0
    assert m["peak_f1_ratio"] <= 1.0 and m["peak_f2_ratio"] <= 1.0


@pytest.mark.parametrize("kind", KINDS)
def test_perfect_sensors_reproduce_truth_feedback(kind, transition):
    config, batch, truth = transition
    # the loop's plumbing: without the wind states (which perfect sensors pin down only
    # once the pitot is fused, above airspeed_min_m_s) the filter is the truth
    result, (est,) = run_with_estimator(
        config, batch, kind, perfect_suite(), SEED, estimate_wind=False
    )
    m, m0 = transition_metrics(result.table(0)), transition_metrics(truth.table(0))
    assert abs(m["transition_time_s"] - m0["transition_time_s"]) <= 0.05
    assert abs(m["max_altitude_deviation_m"] - m0["max_altitude_deviation_m"]) <= 0.05
    assert abs(m["max_pitch_deviation_deg"] - m0["max_pitch_deviation_deg"]) <= 0.01
    assert abs(m["peak_f1_ratio"] - m0["peak_f1_ratio"]) <= 1e-3
    t, t0 = result.table(0), truth.table(0)
    np.testing.assert_allclose(t["altitude_m"], t0["altitude_m"], atol=0.01)
    np.testing.assert_allclose(t["tilt_deg"], t0["tilt_deg"], atol=0.01)
    assert est.rmse["rmse_altitude_m"] < 1e-3


def test_recorded_layout_matches_the_engine(transition, estimated_transition):
    _, _, truth = transition
    result, (est,) = estimated_transition["ukf"]
    assert result.data.shape == truth.data.shape
    table, table0 = result.table(0), truth.table(0)
    assert list(table) == list(table0)
    np.testing.assert_array_equal(table["time_s"], table0["time_s"])
    np.testing.assert_array_equal(table["altitude_ref_m"], table0["altitude_ref_m"])
    assert set(table["mode"]) == {"helicopter", "transition", "aeroplane"}
    merged = est.merged(table)
    for name in COL.MEASURED:
        assert len(merged[f"est_{name}"]) == len(table["time_s"])
        assert f"rmse_{name}" in est.rmse and f"meas_rmse_{name}" in est.measurement_rmse
        err = merged[f"est_{name}"] - table[name]
        assert np.sqrt(np.mean(err**2)) == pytest.approx(est.rmse[f"rmse_{name}"], rel=1e-9)


def test_record_every_and_seeding(hover):
    config, batch, _ = hover
    short = replace(
        batch,
        n_steps=300,
        ref_alt=batch.ref_alt[:, :301],
        ref_theta=batch.ref_theta[:, :301],
        ref_speed=batch.ref_speed[:, :301],
    )
    a, ea = run_with_estimator(config, short, "ekf", default_suite(), 11)
    b, eb = run_with_estimator(config, short, "ekf", default_suite(), 11)
    c, ec = run_with_estimator(config, short, "ekf", default_suite(), 12)
    d, ed = run_with_estimator(config, short, "ekf", default_suite(), 11, record_every=10)
    assert np.array_equal(a.data, b.data, equal_nan=True)
    assert ea[1].rmse == eb[1].rmse
    assert not np.array_equal(a.data, c.data, equal_nan=True)
    assert ea[0].rmse != ec[0].rmse
    assert d.data.shape[1] == 31
    np.testing.assert_array_equal(d.data[:, :, :], a.data[:, ::10, :])
    assert len(ed[0].columns["est_altitude_m"]) == 31
    assert ed[0].rmse == ea[0].rmse
    # runs of one batch draw different noise
    assert ea[0].measurement_rmse != ea[1].measurement_rmse


def test_divergence_stops_with_the_engine_code(transition):
    config, batch, _ = transition
    tight = with_updates(config, {"divergence.pitch_limit_deg": 0.03})
    tb = replace(batch, params=P.pack(tight)[None, :])
    truth = scenarios.run(tight, tb)
    result, (est,) = run_with_estimator(tight, tb, "ekf", perfect_suite(), SEED)
    assert int(truth.status[0]) == E.PITCH and int(result.status[0]) == E.PITCH
    assert result.t_stop_s[0] == pytest.approx(truth.t_stop_s[0], abs=0.05)
    assert result.reason(0) is not None and result.reason(0).startswith(E.REASONS[E.PITCH])
    table = result.table(0)
    assert table["time_s"][-1] == pytest.approx(result.t_stop_s[0])
    assert len(est.columns["est_altitude_m"]) == len(table["time_s"])
    assert np.isnan(result.data[0, -1, COL.R_TIME])


@pytest.mark.xfail(
    strict=True,
    reason="regression found on the merged main of 2026-12-25 (law #29 + estimator #30): "
    "the wind error 1.023 against the bound 0.89 (half the gust's 1.78); not yet bisected",
)
def test_wind_states_track_a_gust(transition):
    """A forward gust in aeroplane flight: without wind states the estimated airspeed is
    the ground speed (wrong by the gust); with them it follows the pitot."""
    config, batch, _ = transition
    n = 3000  # 30 s
    t = np.arange(n + 1) * 0.01
    wind = np.zeros((1, n + 1, 2))
    x = np.clip((t - 22.0) / 4.0, 0.0, 1.0)
    wind[0, :, 0] = 8.0 * 0.5 * (1.0 - np.cos(2.0 * np.pi * x))
    gust = replace(
        batch,
        n_steps=n,
        ref_alt=batch.ref_alt[:, : n + 1],
        ref_theta=batch.ref_theta[:, : n + 1],
        ref_speed=batch.ref_speed[:, : n + 1],
        wind=wind,
    )
    plain, (e_plain,) = run_with_estimator(
        config, gust, "ekf", default_suite(), SEED, estimate_wind=False
    )
    windy, (e_wind,) = run_with_estimator(
        config, gust, "ekf", default_suite(), SEED, estimate_wind=True
    )
    assert plain.ok(0) and windy.ok(0)
    assert e_wind.rmse["rmse_airspeed_m_s"] < 0.5 * e_plain.rmse["rmse_airspeed_m_s"]
    assert e_wind.rmse["rmse_altitude_m"] < 0.25


def test_wind_states_give_the_airspeed_in_turbulence():
    """Without wind states the filter's airspeed is its ground speed; in moderate Dryden
    turbulence the wind states bring the airspeed error down to a fraction and track the
    forward gust itself."""
    from tiltcli.sim import campaign as C

    config, scenario = load(scenario="transition", overrides=["scenario.duration_s=40.0"])
    spec = C.make_spec(config, scenario, C.Disturbance(kind="dryden", severity="moderate"))
    base = C.prepare(spec).base
    batch = replace(base)
    C.disturb(spec, batch, config, np.array([0]))
    rmse = {}
    for estimate_wind in (False, True):
        result, (est,) = run_with_estimator(
            config, batch, "ukf", default_suite(), SEED, estimate_wind=estimate_wind
        )
        assert result.ok(0)
        rmse[estimate_wind] = est.rmse
        gust_u = result.table(0)["gust_u_m_s"]  # the turbulence met at the flown airspeed
    assert rmse[False]["rmse_airspeed_m_s"] > 0.5 * float(np.std(gust_u))  # blind to it
    assert rmse[True]["rmse_airspeed_m_s"] < 0.5 * rmse[False]["rmse_airspeed_m_s"]
    assert rmse[True]["rmse_wind_u_m_s"] < 0.5 * float(np.std(gust_u))
    assert "rmse_wind_u_m_s" not in rmse[False]


def test_wind_estimate_stays_on_the_attached_flow_branch():
    """Run 36 of the seed-2026 moderate-Dryden campaign: with random-walk wind states the
    UKF drifted to a -33 m/s vertical wind on the post-stall branch of the lift curve (it
    explains the pitot as well as calm air); the Gauss-Markov states keep it near the truth."""
    from tiltcli.sim import campaign as C

    config, scenario = load(scenario="transition", overrides=["scenario.duration_s=60.0"])
    spec = C.make_spec(
        config, scenario, C.Disturbance(kind="dryden", severity="moderate"), seed=2026
    )
    _, (est,) = _fly_campaign_run(spec, 36)
    assert est.rmse["rmse_wind_w_m_s"] < 2.0 and est.rmse["rmse_wind_u_m_s"] < 1.0


def _fly_campaign_run(spec, index):
    from tiltcli.estimation.sensors import SensorSuite
    from tiltcli.sim import campaign as C

    camp = C.prepare(spec)
    config, base = camp.config, camp.base
    batch = replace(base)
    C.disturb(spec, batch, config, np.array([index]))
    suite = SensorSuite.from_mapping(config.estimation.sensors)
    return run_with_estimator(config, batch, "ukf", suite, C.sensor_seed(spec, index))


@pytest.mark.parametrize("kind", KINDS)
def test_estimated_speed_is_not_differenced_into_thrust_chatter(kind, estimated_transition):
    """In aeroplane mode the speed loop's derivative term takes the filter's model
    acceleration; differencing the estimated speed at 100 Hz made the thrust jump by about
    2 % of its maximum every sample (RMS 2270 N with the UKF)."""
    result, _ = estimated_transition[kind]
    table = result.table(0)
    thrust = table["f1_n"] + table["f2_n"]
    cruise = table["time_s"][1:] > 20.0
    step_rms = float(np.sqrt(np.mean(np.diff(thrust)[cruise] ** 2)))
    assert step_rms < 0.005 * (table["f1_max_n"][0] + table["f2_max_n"][0])


def test_wind_state_spread_is_a_config_key():
    """estimation.wind_std_m_s reaches the filter: wind states pinned near calm air
    (0.01 m/s) cannot follow the gust, and the airspeed error grows back towards the
    no-wind-state figure; a non-physical value is refused."""
    from tiltcli.config.loader import ConfigError
    from tiltcli.sim import campaign as C

    rmse = {}
    for std in (3.0, 0.01):
        overrides = ["scenario.duration_s=40.0", f"estimation.wind_std_m_s={std}"]
        config, scenario = load(scenario="transition", overrides=overrides)
        spec = C.make_spec(config, scenario, C.Disturbance(kind="dryden", severity="moderate"))
        _, (est,) = _fly_campaign_run(spec, 0)
        rmse[std] = est.rmse["rmse_airspeed_m_s"]
    assert rmse[0.01] > 2.0 * rmse[3.0]
    with pytest.raises(ConfigError, match=r"estimation\.wind_time_s"):
        load(overrides=["estimation.wind_time_s=0"])


def test_prediction_is_the_plant_step_in_the_back_conversions_slow_down():
    """The filter's one-step prediction from the TRUE state (calm air, wind states zero)
    is the plant's own next state over the back-conversion's final slow-down (t 54-62 s:
    airspeed 18 -> 1 m/s, tilt 97.5 deg, pitch 10 deg, the wing 1 deg below stall) to
    round-off: the calm-air wind bias the estimator shows there (vertical +0.4..+0.6 m/s)
    is not a process-model mismatch. Measured when written: 1.8e-15 at most."""
    from tiltcli.estimation.filters import _propagate

    config, scenario = load(scenario="back-transition")
    table = scenarios.run(config, scenarios.build_batch(config, scenario)).table(0)
    p = P.pack(config)
    r = np.radians

    def filter_state(k: int) -> np.ndarray:
        return np.array(
            [
                -table["altitude_m"][k],
                table["u_m_s"][k],
                table["w_m_s"][k],
                r(table["pitch_deg"][k]),
                r(table["pitch_rate_deg_s"][k]),
                r(table["tilt_deg"][k]),
                r(table["tilt_rate_deg_s"][k]),
            ]
        )

    t = table["time_s"]
    window = np.flatnonzero((t >= 54.0) & (t < 62.0))
    assert np.max(table["tilt_deg"][window]) > 97.0 and np.max(table["pitch_deg"][window]) > 9.5
    worst, out = 0.0, np.empty(7)
    for k in window:
        c = np.zeros(P.N_INPUT)
        c[P.F1], c[P.F2] = table["f1_n"][k], table["f2_n"][k]
        c[P.TAU_CMD] = r(table["tilt_cmd_deg"][k])
        _propagate(filter_state(k), c, p, float(p[P.DT_CTRL]), int(p[P.SUBSTEPS]), out, 1.0)
        worst = max(worst, float(np.max(np.abs(out - filter_state(k + 1)))))
    assert worst < 1e-12
