"""The compiled estimator (numba EKF/UKF in the batched loop) against the filterpy path.

What is checked:

* the pieces: Merwe weights as filterpy's, the sensors' noise and sample-and-hold
  schedule drawn ahead as the filterpy loop draws them;
* one filter, step by step (the same measurements, the same controls, fresh channels
  changing, the pitot below its minimum airspeed): compiled and filterpy predict/update
  agree to 1e-12 relative, UKF and EKF;
* the closed loop (a 20 s conversion with the default sensors): the UKF's estimates, the
  true trajectory and the metrics agree to 1e-9 relative (to each column's largest
  magnitude); the EKF's to 1e-3 only (see :func:`test_closed_loop_ekf_matches_filterpy`);
* a batch flown in one compiled call equals its runs flown one at a time, bit for bit;
  seeds reproduce bit for bit; the campaign's estimator rows agree between backends.

Measured when written (20 s conversion, seed 7; relative to each column's largest
magnitude): UKF 1.4e-10 (estimates), 3.9e-10 (true states), 1.9e-10 (RMSE); EKF 6.1e-5
(the wind states), 5e-7 (the other estimates), 3.8e-7 (true states): the filterpy EKF
differs from itself by 3e-5 under a 1-ulp change of P0 (see the EKF test). The 60 s
conversion: UKF 3.2e-10, 5.3e-10, 6.3e-10; EKF 4.9e-5, 5e-7, 3.8e-7.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from tiltcli.config import load
from tiltcli.estimation import compiled as EC
from tiltcli.estimation import default_suite, make_estimator
from tiltcli.estimation import sensors as SN
from tiltcli.estimation.filters import ProcessNoise
from tiltcli.physics import params as P
from tiltcli.physics.trim import trim_hover, trim_level
from tiltcli.sim import campaign as C
from tiltcli.sim import scenarios
from tiltcli.sim.estimated import run_with_estimator
from tiltcli.sim.metrics import transition_metrics

SEED = 7
KINDS = ("ukf", "ekf")


def _max_rel(a: dict, b: dict) -> float:
    """Largest |a - b| over each numeric column, relative to the column's largest |b|."""
    worst = 0.0
    for key, col in b.items():
        col = np.asarray(col)
        if col.dtype.kind != "f":
            continue
        scale = np.nanmax(np.abs(col)) if np.isfinite(col).any() else 0.0
        d = np.nanmax(np.abs(np.asarray(a[key]) - col)) if np.isfinite(col).any() else 0.0
        worst = max(worst, d / scale if scale > 0 else d)
    return worst


def _assert_same_values(mine: dict, ref: dict) -> None:
    """Every finite float of ``ref`` equal in ``mine`` to 1e-9 relative, the rest exactly."""
    for key, value in ref.items():
        if isinstance(value, float) and math.isfinite(value):
            assert mine[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
        else:
            assert mine[key] == value, key


@pytest.fixture(scope="module")
def conversion():
    config, scenario = load(scenario="transition", overrides=["scenario.duration_s=20.0"])
    return config, scenarios.build_batch(config, scenario)


@pytest.fixture(scope="module")
def both(conversion):
    config, batch = conversion
    return {
        (kind, backend): run_with_estimator(
            config, batch, kind, default_suite(), SEED, backend=backend
        )
        for kind in KINDS
        for backend in ("compiled", "filterpy")
    }


# --- pieces ---------------------------------------------------------------------------------
def test_merwe_weights_are_filterpys():
    from filterpy.kalman import MerweScaledSigmaPoints

    for n, alpha, beta, kappa in ((9, 0.1, 2.0, 0.0), (7, 0.5, 2.0, 1.0)):
        ref = MerweScaledSigmaPoints(n, alpha, beta, kappa)
        wm, wc, scale = EC.merwe_weights(n, alpha, beta, kappa)
        assert np.array_equal(wm, ref.Wm) and np.array_equal(wc, ref.Wc)
        lambda_ = alpha**2 * (n + kappa) - n  # as filterpy's sigma_points scales P
        assert scale == lambda_ + n


def test_noise_and_schedule_drawn_ahead_are_the_measure_calls():
    suite = default_suite().with_spec("altitude", rate_hz=33.0).with_spec("tilt", rate_hz=7.0)
    t = np.arange(601) * 0.01
    rng = np.random.default_rng([3, 1])
    fresh = []
    for tt in t:
        suite.measure(np.zeros(P.N_STATE), (0.0, 0.0), rng, float(tt))
        fresh.append(suite.fresh.copy())
    assert np.array_equal(np.array(fresh), suite.copy().fresh_schedule(t))
    rng = np.random.default_rng([3, 1])
    draws = np.array([rng.standard_normal(SN.N_MEAS) for _ in t])
    assert np.array_equal(SN.draw_noise(np.random.default_rng([3, 1]), len(t)), draws)


# --- one filter, step by step ---------------------------------------------------------------
def _filters(kind: str, config, x0: np.ndarray, wind: bool = True):
    p = P.pack(config)
    suite = default_suite()
    opts: dict[str, Any] = {
        "estimate_wind": wind,
        "process_noise": ProcessNoise(),
        "airspeed_min_m_s": 5.0,
    }
    ref = make_estimator(kind, p, float(p[P.DT_CTRL]), suite, x0, **opts)
    model = EC.filter_model(kind, p[None, :], suite, **opts)
    fw = EC.new_filter_work(model.p0.shape[0])
    EC.start_filter(fw, model, x0)
    return p, ref, model, fw


def _sync(fw, model, ref) -> None:
    """The compiled filter set to the filterpy filter's state (and the UKF's sigma points
    of that state, as filterpy holds them)."""
    fw.x[:] = ref.s
    fw.P[:] = ref.covariance
    fw.x_pos[0] = ref.state[P.X]
    if model.kind == EC.UKF:
        EC.sigma_points(fw.x, fw.P, model.sigma_scale, fw, fw.sig)


def _difference(fw, ref) -> float:
    EC.estimated_state(fw)
    return max(
        np.max(np.abs(a - b)) / np.max(np.abs(b))
        for a, b in ((fw.x_hat, ref.state), (fw.P, ref.covariance))
    )


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize(("speed", "wind"), [(0.0, True), (60.0, True), (60.0, False)])
def test_one_filter_step_by_step_matches_filterpy(kind, speed, wind):
    """60 samples of update and predict on the same measurements and controls (the fresh
    channels change; in hover the pitot is below its minimum): each update and each
    prediction from the same state agrees to 1e-12; the filters run apart agree to 1e-10
    (UKF) and 1e-5 (EKF: its finite-difference F turns round-off into 1e-10 changes of F
    at every sample; measured 1.2e-7 after 60 samples)."""
    config = load()[0]
    trim = trim_hover(config, 300.0) if speed == 0 else trim_level(config, speed, 300.0)
    x0 = trim.state
    p, ref, model, fw = _filters(kind, config, x0, wind)
    _, ref_free, _, fw_free = _filters(kind, config, x0, wind)
    controls = np.zeros(P.N_INPUT)
    controls[P.F1], controls[P.F2], controls[P.TAU_CMD] = trim.f1_n, trim.f2_n, x0[P.TAU]
    suite, rng = default_suite(), np.random.default_rng(5)
    per_step = apart = 0.0
    for step in range(60):
        z = suite.measure(x0, (1.0, -0.5), rng, step * 0.01)
        for f, e in ((fw, ref), (fw_free, ref_free)):
            e.update(z, suite.fresh)
            f.held[:] = z
            EC.update(f, model, suite.fresh, p)
        per_step = max(per_step, _difference(fw, ref))
        _sync(fw, model, ref)
        controls[P.F1] *= 1.0 + 1e-3 * math.sin(step)
        for f, e in ((fw, ref), (fw_free, ref_free)):
            e.predict(controls)
            EC.predict(f, model, 0, p, controls)
        per_step = max(per_step, _difference(fw, ref))
        _sync(fw, model, ref)
        apart = max(apart, _difference(fw_free, ref_free))
    assert per_step < 1e-12
    assert apart < (1e-10 if kind == "ukf" else 1e-5)


# --- the closed loop ------------------------------------------------------------------------
def test_closed_loop_ukf_matches_filterpy(both):
    (rc, (ec,)), (rf, (ef,)) = both["ukf", "compiled"], both["ukf", "filterpy"]
    assert rc.ok(0) and rf.ok(0)
    assert _max_rel(ec.columns, ef.columns) < 1e-9
    assert _max_rel(ec.measurements, ef.measurements) < 1e-9
    assert _max_rel(rc.table(0), rf.table(0)) < 1e-9
    for mine, ref in ((ec.rmse, ef.rmse), (ec.measurement_rmse, ef.measurement_rmse)):
        assert mine.keys() == ref.keys()
        assert all(mine[k] == pytest.approx(ref[k], rel=1e-9) for k in ref)
    _assert_same_values(transition_metrics(rc.table(0)), transition_metrics(rf.table(0)))


def test_closed_loop_ekf_matches_filterpy(both):
    """The EKF's F comes from central differences (step 1e-6 of the state): a round-off
    difference in the state changes F at the 1e-10 level, every sample, and the weakly
    observable wind states integrate it. The filterpy EKF against itself with P0 changed
    by 1 ulp differs by 3e-5 (the UKF: 2e-10), the compiled EKF from filterpy by 6e-5 at
    worst (wind), 5e-7 on the other estimates and the true states: round-off amplified,
    not a different mathematics (each update and prediction agrees to 1e-12)."""
    (rc, (ec,)), (rf, (ef,)) = both["ekf", "compiled"], both["ekf", "filterpy"]
    assert rc.ok(0) and rf.ok(0)
    assert _max_rel(ec.columns, ef.columns) < 1e-3
    base = {k: v for k, v in ef.columns.items() if "wind" not in k}
    assert _max_rel(ec.columns, base) < 1e-5
    assert _max_rel(rc.table(0), rf.table(0)) < 1e-5
    assert all(ec.rmse[k] == pytest.approx(ef.rmse[k], rel=1e-3) for k in ef.rmse)


def test_first_samples_see_the_same_sensor_noise(both):
    for kind in KINDS:
        ec, ef = both[kind, "compiled"][1][0], both[kind, "filterpy"][1][0]
        for key in ef.measurements:
            a, b = ec.measurements[key][:1], ef.measurements[key][:1]
            assert np.allclose(a, b, rtol=1e-15, atol=0.0), key


def test_seeds_reproduce_bit_for_bit(conversion, both):
    config, _ = conversion
    short = scenarios.build_batch(
        config, load(scenario="transition", overrides=["scenario.duration_s=3.0"])[1]
    )
    a, (ea,) = run_with_estimator(config, short, "ukf", default_suite(), SEED)
    b, (eb,) = run_with_estimator(config, short, "ukf", default_suite(), SEED)
    _, (ec,) = run_with_estimator(config, short, "ukf", default_suite(), SEED + 1)
    assert np.array_equal(a.data, b.data, equal_nan=True)
    for key in ea.columns:
        assert np.array_equal(ea.columns[key], eb.columns[key])
    assert not np.array_equal(ea.columns["est_altitude_m"], ec.columns["est_altitude_m"])
    # the 20 s flight's first 3 s are the 3 s flight's
    full = both["ukf", "compiled"][1][0]
    n = len(ea.columns["est_altitude_m"])
    assert np.array_equal(full.columns["est_altitude_m"][:n], ea.columns["est_altitude_m"])


def test_unknown_backend_and_kind_are_refused(conversion):
    config, batch = conversion
    with pytest.raises(ValueError, match="backend"):
        run_with_estimator(config, batch, "ukf", default_suite(), 0, backend="cuda")
    with pytest.raises(ValueError, match="estimator kind"):
        run_with_estimator(config, batch, "pf", default_suite(), 0)


# --- batches and campaigns ------------------------------------------------------------------
@pytest.fixture(scope="module")
def campaign():
    config, scenario = load(scenario="transition", overrides=["scenario.duration_s=8.0"])
    spec = C.make_spec(
        config,
        scenario,
        C.Disturbance(kind="dryden", severity="moderate"),
        seed=3,
        n_runs=4,
        estimator="ukf",
    )
    return C.prepare(spec)


def test_batch_equals_runs_flown_one_at_a_time(campaign):
    rows = C.estimated_row(campaign, [0, 1, 2, 3])
    alone = [C.estimated_row(campaign, i) for i in range(4)]
    assert rows == alone
    assert len({r["rmse_altitude_m"] for r in rows}) == 4  # four different flights
    # and the recorded tables too
    seeds = [C.sensor_seed(campaign.spec, i) for i in (2, 0)]
    res, extras = C.fly_with_estimator(campaign, [2, 0], "ukf", seeds)
    for k, i in enumerate((2, 0)):
        res_i, extra_i = C.fly_with_estimator(campaign, i, "ukf", seeds[k])
        assert np.array_equal(res.data[k], res_i.data[0], equal_nan=True)
        for key, col in extra_i["columns"].items():
            assert np.array_equal(extras[k]["columns"][key], col)


def test_campaign_rows_agree_between_backends(campaign):
    compiled = C.estimated_row(campaign, [1, 3])
    reference = C.estimated_row(campaign, [1, 3], backend="filterpy")
    for mine, ref in zip(compiled, reference, strict=True):
        assert mine.keys() == ref.keys()
        _assert_same_values(mine, ref)


def test_a_diverging_run_stops_alike_in_both_backends(conversion):
    from tiltcli.config.loader import with_updates

    config, _ = conversion
    tight = with_updates(config, {"divergence.pitch_limit_deg": 0.03})
    tb = scenarios.build_batch(tight, load(scenario="transition")[1])
    out = {
        b: run_with_estimator(tight, tb, "ukf", default_suite(), SEED, backend=b)
        for b in ("compiled", "filterpy")
    }
    (rc, (ec,)), (rf, (ef,)) = out["compiled"], out["filterpy"]
    assert not rc.ok(0) and rc.reason(0) == rf.reason(0)
    assert rc.t_stop_s[0] == rf.t_stop_s[0]
    assert len(ec.columns["est_altitude_m"]) == len(ef.columns["est_altitude_m"])
    # in hover the pitot is not fused and the wind states are barely observable: 4e-11
    # m/s apart on a 0.02 m/s estimate, so they are compared absolutely
    calm = {k: v for k, v in ef.columns.items() if "wind" not in k}
    assert _max_rel(ec.columns, calm) < 1e-9
    for key in ("est_wind_u_m_s", "est_wind_w_m_s"):
        assert np.max(np.abs(ec.columns[key] - ef.columns[key])) < 1e-9
    assert np.array_equal(np.isnan(rc.data), np.isnan(rf.data))


def test_fly_takes_the_backend():
    from tiltcli.sim.flight import fly

    config, scenario = load(
        scenario="helicopter",
        overrides=["scenario.duration_s=2.0", "scenario.step_time_s=0.5"],
    )
    a = fly(config, scenario, "ukf", 3)
    b = fly(config, scenario, "ukf", 3, estimator_backend="filterpy")
    assert a.metrics["estimator_backend"] == "compiled"
    assert b.metrics["estimator_backend"] == "filterpy"
    ra, rb = a.metrics["estimation_rmse"], b.metrics["estimation_rmse"]
    for label in rb:
        assert all(ra[label][k] == pytest.approx(v, rel=1e-8) for k, v in rb[label].items())


@pytest.mark.parametrize("backend", ["compiled", "filterpy"])
def test_progress_counts_every_control_sample(conversion, backend):
    config, batch = conversion
    calls: list[int] = []
    run_with_estimator(
        config, batch, "ukf", default_suite(), SEED, backend=backend, progress=calls.append
    )
    assert sum(calls) == batch.n_runs * (batch.n_steps + 1) and min(calls) > 0
    # the filterpy loop (seconds per simulated minute) moves every hundredth of a run
    assert len(calls) == (1 if backend == "compiled" else 101)
