"""A failed sensor with the estimator in the loop: the filter is given the failure.

With ``--estimator`` the law sees the filter's estimate, so a frozen pitot or a stepped
altimeter must corrupt the MEASUREMENT the filter fuses (not the state fed to the law).
Checked against the same flight without the failure (the same sensor noise): the
filter's estimate is identical before the failure; the measurement handed to the filter
is frozen (pitot) or stepped (altimeter); both are isolated (issue 30: the pitot
declared stuck after 4 repeated samples, the altimeter by the CUSUM at once; the filter
goes on without them); the compiled loop and the filterpy loop (the reference) agree.
"""

from __future__ import annotations

import numpy as np
import pytest

from tiltcli.config import load
from tiltcli.estimation import default_suite
from tiltcli.estimation import sensors as SN
from tiltcli.sim import faults as F
from tiltcli.sim.estimated import run_with_estimator

T_FAIL = 7.0  # airspeed about 17 m/s: the pitot is fused (above airspeed_min)
CONFIG, SCENARIO = load(scenario="transition", overrides=["scenario.duration_s=12.0"])


def _fly(unit: str, backend: str):
    """Run 0 without a failure, run 1 with ``unit`` failed at T_FAIL: the same noise."""
    cases = [F.Case(None), F.Case(F.Fault(unit, T_FAIL))]
    batch = F.fault_batch(CONFIG, SCENARIO, cases)
    seeds = [[7, 0], [7, 0]]
    return run_with_estimator(
        CONFIG, batch, "ukf", default_suite(), 0, noise_seeds=seeds, backend=backend
    )


@pytest.fixture(scope="module")
def flights():
    return {(u, b): _fly(u, b) for u in ("pitot", "altimeter") for b in ("compiled", "filterpy")}


@pytest.mark.parametrize("backend", ["compiled", "filterpy"])
def test_frozen_pitot_is_what_the_filter_sees(flights, backend):
    result, (clean, failed) = flights["pitot", backend]
    assert result.ok(0) and result.ok(1)
    t = result.table(0)["time_s"]
    before, after = t < T_FAIL, t >= T_FAIL
    est = "est_airspeed_m_s"
    np.testing.assert_array_equal(failed.columns[est][before], clean.columns[est][before])
    # the pitot the filter is given holds its reading at the failure
    meas = failed.measurements["meas_airspeed_m_s"][after]
    assert np.all(meas == meas[0])
    assert not np.all(clean.measurements["meas_airspeed_m_s"][after] == meas[0])
    # since issue 30 the filter declares the frozen pitot stuck (4 fresh repeats: 0.08 s at
    # 50 Hz; tiltcli.estimation.parity) and goes on without it: its airspeed stays on the
    # truth flown (which accelerates to 40 m/s; the frozen reading is 17.5 m/s), where
    # before it followed the frozen reading metres per second off
    c = failed.consistency
    assert T_FAIL <= c["isolated_airspeed_s"] <= T_FAIL + 0.1
    assert all(c[f"isolated_{n}_s"] is None for n in SN.CHANNELS if n != "airspeed")
    true_air = result.table(1)["airspeed_m_s"][after]
    assert np.max(np.abs(failed.columns[est][after] - true_air)) < 2.0
    assert np.ptp(true_air) > 10.0  # the truth moved away from the frozen reading


@pytest.mark.parametrize("backend", ["compiled", "filterpy"])
def test_altimeter_step_is_isolated_by_the_filter(flights, backend):
    """The measurement the filter is given steps; since issue 30 the filter declares the
    altimeter failed at the first stepped sample (its normalised innovation, about
    (20 m)^2 / 0.3 m^2, passes the CUSUM's h = 50 at once) and goes on without it: the
    estimate stays on the true altitude and the aircraft holds it (before, the filter
    believed the step and the law holding the estimate sank the aircraft by the step)."""
    result, (clean, failed) = flights["altimeter", backend]
    step = F.Fault("altimeter", T_FAIL).altimeter_step_m
    t = result.table(0)["time_s"]
    before = t < T_FAIL
    est = "est_altitude_m"
    np.testing.assert_array_equal(failed.columns[est][before], clean.columns[est][before])
    # every altimeter sample from the failure on reads the step high (noise 0.5 m)
    late = t >= T_FAIL + 0.1
    meas_err = failed.measurements["meas_altitude_m"][late] - result.table(1)["altitude_m"][late]
    assert abs(np.mean(meas_err) - step) < 0.5
    # isolated: the filter ignores it, and the law holding the estimate holds altitude
    assert T_FAIL <= failed.consistency["isolated_altitude_s"] <= T_FAIL + 0.05
    others = [n for n in SN.CHANNELS if n != "altitude"]
    assert all(failed.consistency[f"isolated_{n}_s"] is None for n in others)
    end = t > t[-1] - 1.0
    est_err = failed.columns[est][end] - result.table(1)["altitude_m"][end]
    assert abs(np.mean(est_err)) < 1.0
    assert abs(result.table(1)["altitude_m"][-1] - result.table(0)["altitude_m"][-1]) < 1.0


@pytest.mark.parametrize("unit", ["pitot", "altimeter"])
def test_compiled_and_filterpy_see_the_same_failure(flights, unit):
    rc, ec = flights[unit, "compiled"]
    rf, ef = flights[unit, "filterpy"]
    for k in (0, 1):
        for key, col in ef[k].columns.items():
            scale = max(np.nanmax(np.abs(col)), 1.0)
            assert np.nanmax(np.abs(ec[k].columns[key] - col)) / scale < 1e-8, key
        for key, col in ef[k].measurements.items():
            np.testing.assert_allclose(ec[k].measurements[key], col, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(rc.data, rf.data, rtol=1e-8, atol=1e-6)


def test_fault_command_with_estimator_flies_what_simulate_flies(tmp_path):
    """``tiltcli fault --unit pitot --at 7 --estimator ukf`` flies the same flight as
    ``simulate transition --estimator ukf`` with the failure in ``[[scenario.faults]]``
    (same sensor seed): the same true and estimated airspeed, sample for sample; the run
    directory carries the est_* columns and the estimation RMSE."""
    import csv
    import json
    import subprocess
    import sys

    scn = tmp_path / "pitot.toml"
    scn.write_text(
        '[scenario]\nname = "pitot"\nkind = "transition"\nmode = "helicopter"\n'
        "duration_s = 12.0\naltitude_m = 300.0\nspeed_m_s = 0.0\n"
        '[[scenario.faults]]\nunit = "pitot"\ntime_s = 7.0\n'
    )
    common = ["--estimator", "ukf", "--sensor-seed", "3", "-q"]
    fault_dir, sim_dir = tmp_path / "fault", tmp_path / "sim"
    for args in (
        ["fault", "--unit", "pitot", "--at", "7", "--duration", "12", "-o", str(fault_dir)],
        ["simulate", "transition", "--scenario", str(scn), "-o", str(sim_dir)],
    ):
        subprocess.run([sys.executable, "-m", "tiltcli", *args, *common], check=False)

    def columns(path, names):
        rows = list(csv.DictReader((path / "timeseries.csv").read_text().splitlines()))
        return {n: np.array([float(r[n]) for r in rows]) for n in names}

    names = ("time_s", "airspeed_m_s", "est_airspeed_m_s", "tilt_deg")
    flown, reference = columns(fault_dir, names), columns(sim_dir, names)
    for n in names:
        np.testing.assert_array_equal(flown[n], reference[n], err_msg=n)
    after = flown["time_s"] > 9.0  # the frozen pitot isolated: the estimate stays on the truth
    assert np.max(np.abs(flown["est_airspeed_m_s"] - flown["airspeed_m_s"])[after]) < 2.0
    metrics = json.loads((fault_dir / "metrics.json").read_text())
    assert 7.0 <= metrics["isolated_airspeed_s"] <= 7.1 and metrics["unit"] == "pitot"
    assert json.loads((fault_dir / "run.json").read_text())["estimator"] == "ukf"
