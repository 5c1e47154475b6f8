"""The filter's recorded uncertainty: ``est_sigma_<name>`` columns of an estimator run.

What is checked:

* both backends record the same 1-sigma (compiled against filterpy, to the tolerance
  the estimates themselves agree to: UKF 1e-9, EKF 1e-5 relative to the column's
  largest value, its wind states 1e-3; see tests/test_estimator_engine.py);
* the 1-sigma is the filter's own: the square root of the covariance diagonal after
  the first update (P0 and one altimeter sample: 0.5 / sqrt(2) m), the airspeed's
  equal to the first-order propagation through |air-relative velocity| checked against
  a finite-difference gradient;
* consistency in a calm 60 s conversion (sensor seeds 1-3, UKF and EKF): the true state
  lies within 3 sigma of the estimate for at least 99 % of the control samples of each
  estimated quantity. Measured when written: altitude 99.88-100 %, u 100 %, w
  99.45-100 %, pitch 99.82-99.95 %, pitch rate 99.93-100 %, tilt and tilt rate 100 %,
  airspeed 100 % (within 1 sigma: 60-77 % altitude, 63-71 % pitch, 84-86 % u; a
  Gaussian would give 68 % and 99.7 %); the wind states too, since issue 30 (see
  :func:`test_calm_wind_states_within_three_sigma`);
* the rerun recording of a real estimator run draws the +-sigma band around each
  estimate error (read back from the .rrd).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _rrd import chunks_by_entity, column_values

from tiltcli.config import load
from tiltcli.estimation import compiled as EC
from tiltcli.estimation import default_suite
from tiltcli.sim import columns as COL
from tiltcli.sim import scenarios
from tiltcli.sim.estimated import SIGMAS, run_with_estimator

STATES = COL.ESTIMATED  # altitude, u, w, pitch, pitch rate, tilt, tilt rate, airspeed


def _batch(duration_s: float):
    config, scenario = load(scenario="transition", overrides=[f"scenario.duration_s={duration_s}"])
    return config, scenarios.build_batch(config, scenario)


def _table(config, batch, kind: str, seed: int, backend: str = "compiled") -> dict:
    result, (est,) = run_with_estimator(config, batch, kind, default_suite(), seed, backend=backend)
    assert result.ok(0)
    return est.merged(result.table(0))


@pytest.fixture(scope="module")
def short():
    return _batch(20.0)


@pytest.fixture(scope="module")
def calm():
    config, batch = _batch(60.0)
    runs = [(kind, seed) for kind in ("ukf", "ekf") for seed in (1, 2, 3)]
    return {(kind, seed): _table(config, batch, kind, seed) for kind, seed in runs}


def test_every_estimate_has_its_sigma_column_in_the_table_of_columns(short):
    config, batch = short
    tb = _table(config, batch, "ukf", 7)
    sigmas = {k for k in tb if k.startswith("est_sigma_")}
    assert sigmas == {f"est_sigma_{n}" for n in SIGMAS}
    for name in sigmas:
        col = COL.ALL_BY_NAME[name]
        assert col.unit == COL.ALL_BY_NAME[name.replace("sigma_", "")].unit
        values = np.asarray(tb[name])
        assert values.shape == tb["time_s"].shape and np.all(np.isfinite(values))
        assert np.all(values > 0.0)
    # after the first update: P0 (the altimeter's 0.5 m) fused with one 0.5 m sample
    assert tb["est_sigma_altitude_m"][0] == pytest.approx(0.5 / np.sqrt(2.0), rel=1e-12)


@pytest.mark.parametrize("kind", ["ukf", "ekf"])
def test_compiled_and_filterpy_sigmas_agree(short, kind):
    config, batch = short
    a = _table(config, batch, kind, 7, "compiled")
    b = _table(config, batch, kind, 7, "filterpy")
    for name in (f"est_sigma_{n}" for n in SIGMAS):
        ref = np.asarray(b[name])
        rel = np.max(np.abs(np.asarray(a[name]) - ref)) / np.max(np.abs(ref))
        tol = 1e-9 if kind == "ukf" else (1e-3 if "wind" in name else 1e-5)
        assert rel < tol, (name, rel)


def test_airspeed_sigma_is_the_first_order_propagation():
    rng = np.random.default_rng(4)
    a = rng.standard_normal((9, 9))
    cov = a @ a.T * 0.1
    s = rng.standard_normal(9)
    s[1], s[2] = 12.0, -1.5  # u, w
    out = np.empty(EC.N_SD)
    EC.state_std(s, cov, out)
    np.testing.assert_allclose(out[:9], np.sqrt(np.diag(cov)), rtol=1e-14)
    # dV/ds by central differences of V(s) = |(u - wind_u, w - wind_w)|
    g = np.zeros(9)
    for j in range(9):
        h = np.zeros(9)
        h[j] = 1e-6
        g[j] = (EC.airspeed(s + h) - EC.airspeed(s - h)) / 2e-6
    assert out[EC.SD_AIRSPEED] == pytest.approx(np.sqrt(g @ cov @ g), rel=1e-8)
    base = np.empty(EC.N_SD)  # no wind states: NaN in their slots
    EC.state_std(s[:7].copy(), cov[:7, :7].copy(), base)
    assert np.all(np.isnan(base[7:9])) and np.isfinite(base[EC.SD_AIRSPEED])


def test_calm_conversion_truth_within_three_sigma(calm):
    for (kind, seed), tb in calm.items():
        for name in STATES:
            err = np.abs(np.asarray(tb[f"est_{name}"]) - np.asarray(tb[name]))
            frac = float(np.mean(err <= 3.0 * np.asarray(tb[f"est_sigma_{name}"])))
            assert frac >= 0.99, (kind, seed, name, frac)


def test_calm_wind_states_within_three_sigma(calm):
    """Issue 30: before the vertical wind was frozen near the lift curve's bend
    (:func:`tiltcli.estimation.filters.wind_w_frozen`) the UKF with sensor seed 1 left
    calm air for the post-stall branch (-33 m/s down, +8 m/s forward from t = 10 s on,
    1-sigma 0.9 and 0.55 m/s; the pitot still read right): only 10-13 % of its samples
    were within 3 sigma (a strict xfail pinned it)."""
    for tb in calm.values():
        for name in ("wind_u_m_s", "wind_w_m_s"):
            err = np.abs(np.asarray(tb[f"est_{name}"]) - np.asarray(tb[f"gust_{name[5:]}"]))
            frac = float(np.mean(err <= 3.0 * np.asarray(tb[f"est_sigma_{name}"])))
            assert frac >= 0.99, name


def test_rerun_draws_the_sigma_band_of_a_real_run(short, tmp_path: Path):
    pytest.importorskip("rerun")
    from tiltcli.outputs import rerun_sink as sink

    config, batch = short
    tb = _table(config, batch, "ukf", 7)
    path = tmp_path / "run.rrd"
    sink.log_tables([tb], ["run"], mode="save", save_path=path)
    chunks = chunks_by_entity(path)
    n = tb["time_s"].shape[0]
    for error, truth in (
        ("altitude_m", "altitude_m"),
        ("pitch_deg", "pitch_deg"),
        ("u_m_s", "u_m_s"),
        ("airspeed_m_s", "airspeed_m_s"),
    ):
        sigma = np.asarray(tb[f"est_sigma_{truth}"])
        for sign, suffix in ((1.0, "plus_sigma"), (-1.0, "minus_sigma")):
            band = chunks[f"/estimate_error/{error}_{suffix}"]
            values = np.array(
                [v for row in column_values(band, "Scalars:scalars", True) for v in row]
            )
            assert values.shape == (n,)
            np.testing.assert_allclose(values, sign * sigma, rtol=1e-12)
