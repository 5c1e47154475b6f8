"""Scenario regression and the paper's claims (Kirst & Wang, sections 6.1 and 7.3-7.8).

Regression values were recorded from the code at the time of writing (default aircraft
kirst-wang-12t.toml, shipped scenarios) and are asserted within the stated tolerances;
a change beyond them is a behaviour change that needs a deliberate update here.

Paper claims (abstract, 7.3-7.5): the conversion completes in under 14 s, altitude
variation stays below 10 m and the peak thrust of each group stays below its limit.
"""

from __future__ import annotations

import numpy as np
import pytest

from tiltcli.config import load
from tiltcli.sim import scenarios
from tiltcli.sim.metrics import step_metrics, summarise_step, transition_metrics

PAPER_OPTIONS = ["model.lever_arms=linear", "model.angle_of_attack=zero-flight-path"]

# recorded values and tolerances ------------------------------------------------------
TRANSITION_RECORDED = {  # key: (value, absolute tolerance)
    "transition_time_s": (11.54, 0.3),
    "max_altitude_deviation_m": (0.077, 0.05),
    "max_pitch_deviation_deg": (0.055, 0.02),
    "peak_f1_ratio": (0.8703, 0.02),
    "peak_f2_ratio": (0.8703, 0.02),
    "max_thrust_step_ratio": (0.0043, 0.002),
    "final_airspeed_m_s": (70.37, 0.5),
}
STEP_RECORDED = {  # scenario -> loop -> (rise s, overshoot %, settling s)
    "helicopter": {"altitude": (11.20, 21.57, 72.18), "pitch": (2.87, 20.38, 14.36)},
    "fixed-wing": {"altitude": (15.57, 10.03, 38.70), "pitch": (2.50, 22.27, 19.35)},
}
STEP_TOL = (0.3, 1.0, 2.0)  # rise [s], overshoot [percentage points], settling [s]
STEP_PEAKS = {"helicopter": (1.0, 1.0), "fixed-wing": (0.1330, 0.1724)}  # peak F1, F2 ratio


def _fly(name: str, overrides: list[str] | None = None):
    config, scenario = load(scenario=name, overrides=overrides or [])
    assert scenario is not None
    return scenario, scenarios.run(config, scenarios.build_batch(config, scenario))


@pytest.fixture(scope="module")
def transition():
    scenario, res = _fly("transition")
    return scenario, res, res.table(0)


@pytest.fixture(scope="module")
def paper_model_transition():
    scenario, res = _fly("transition", PAPER_OPTIONS)
    return scenario, res, res.table(0)


@pytest.fixture(scope="module")
def steps():
    return {name: _fly(name) for name in ("helicopter", "fixed-wing")}


def _tail_mean(table, column: str, seconds: float = 5.0) -> float:
    t = table["time_s"]
    return float(np.mean(table[column][t >= t[-1] - seconds]))


def _crossing_time(t: np.ndarray, y: np.ndarray, level: float) -> float:
    """First time a decreasing series crosses ``level``, linearly interpolated."""
    i = int(np.nonzero(y < level)[0][0])
    return float(t[i - 1] + (y[i - 1] - level) / (y[i - 1] - y[i]) * (t[i] - t[i - 1]))


def _blocks(modes: np.ndarray) -> list[str]:
    keep = np.concatenate([[True], modes[1:] != modes[:-1]])
    return list(modes[keep])


# --- step scenarios (paper 6.1) -------------------------------------------------------


@pytest.mark.parametrize("name", ["helicopter", "fixed-wing"])
def test_step_scenarios_settle_on_the_command(steps, name):
    """Altitude step (run 0) ends within 1 m of the commanded altitude and the pitch step
    (run 1) within 0.1 deg of the commanded pitch (mean of the last 5 s)."""
    _, res = steps[name]
    assert res.ok(0) and res.ok(1), (res.reason(0), res.reason(1))
    alt, pit = res.table(0), res.table(1)
    assert abs(_tail_mean(alt, "altitude_m") - alt["altitude_ref_m"][-1]) < 1.0
    assert abs(_tail_mean(pit, "pitch_deg") - pit["pitch_ref_deg"][-1]) < 0.1
    # and the commands really were the scenario's steps
    assert alt["altitude_ref_m"][-1] - alt["altitude_ref_m"][0] == pytest.approx(100.0)
    assert pit["pitch_ref_deg"][-1] - pit["pitch_ref_deg"][0] == pytest.approx(6.0, abs=1e-9)


@pytest.mark.parametrize("name", ["helicopter", "fixed-wing"])
def test_step_scenario_regression(steps, name):
    """Rise time, overshoot and settling time of both runs against recorded values."""
    scenario, res = steps[name]
    config, _ = load()
    ratings = (config.aircraft.f1_max_n, config.aircraft.f2_max_n)
    summary = summarise_step([res.table(0), res.table(1)], scenario.step_time_s, ratings)
    for loop, recorded in STEP_RECORDED[name].items():
        got = summary[loop]
        for key, value, tol in zip(
            ("rise_time_s", "overshoot_pct", "settling_time_s"), recorded, STEP_TOL, strict=True
        ):
            assert got[key] == pytest.approx(value, abs=tol), (name, loop, key, got)
    assert summary["peak_f1_ratio"] == pytest.approx(STEP_PEAKS[name][0], abs=0.02)
    assert summary["peak_f2_ratio"] == pytest.approx(STEP_PEAKS[name][1], abs=0.02)


def test_step_metrics_of_scenario_are_those_of_the_table(steps):
    """summarise_step is step_metrics on the recorded columns (y0 = first sample,
    command = last reference sample)."""
    scenario, res = steps["helicopter"]
    alt = res.table(0)
    direct = step_metrics(
        alt["time_s"],
        alt["altitude_m"],
        alt["altitude_m"][0],
        alt["altitude_ref_m"][-1],
        scenario.step_time_s,
    )
    assert summarise_step([alt, res.table(1)], scenario.step_time_s)["altitude"] == direct


# --- the conversion (paper 7.3-7.8) -----------------------------------------------------


def test_transition_regression(transition):
    """transition_metrics of the default conversion against recorded values."""
    _, res, table = transition
    assert res.ok(0), res.reason(0)
    m = transition_metrics(table)
    for key, (value, tol) in TRANSITION_RECORDED.items():
        assert m[key] == pytest.approx(value, abs=tol), (key, m[key])


def test_transition_meets_paper_claims(transition):
    """Under 14 s, altitude deviation below 10 m, peak thrust ratios <= 1."""
    _, res, table = transition
    assert res.ok(0) and res.reason(0) is None
    m = transition_metrics(table)
    assert m["transition_time_s"] is not None and m["transition_time_s"] < 14.0
    assert m["max_altitude_deviation_m"] < 10.0
    assert m["peak_f1_ratio"] <= 1.0 and m["peak_f2_ratio"] <= 1.0


def test_transition_time_recomputed_from_tilt_column(transition):
    """Independent of transition_metrics: interpolated times at which the tilt passes
    89.5 deg and 0.5 deg; the difference equals transition_time_s to one sample."""
    _, _, table = transition
    t, tilt = table["time_s"], table["tilt_deg"]
    assert tilt[0] == pytest.approx(90.0, abs=1e-9)
    assert abs(tilt[-1]) < 0.01
    own = _crossing_time(t, tilt, 89.5), _crossing_time(t, tilt, 0.5)
    assert own[1] - own[0] == pytest.approx(
        transition_metrics(table)["transition_time_s"], abs=0.02
    )
    # the tilt only moves forward (no overshoot past aeroplane mode, no re-tilt)
    assert np.all(np.diff(tilt) <= 1e-6)


def test_mode_sequence_is_helicopter_transition_aeroplane(transition):
    """Contiguous blocks in that order, each present, ending in aeroplane mode."""
    _, _, table = transition
    assert _blocks(table["mode"]) == ["helicopter", "transition", "aeroplane"]


def test_no_thrust_step_at_mode_switches(transition):
    """Within 0.5 s of each mode switch, max |dF| / F_max between consecutive samples
    < 0.01 for both groups (the paper's 7.5 discontinuity is removed)."""
    _, _, table = transition
    modes = table["mode"]
    switches = np.nonzero(modes[1:] != modes[:-1])[0]
    assert len(switches) == 2
    for i in switches:
        lo, hi = max(i - 50, 0), min(i + 51, len(modes))
        for col, cmax in (("f1_n", "f1_max_n"), ("f2_n", "f2_max_n")):
            jump = np.max(np.abs(np.diff(table[col][lo:hi]))) / table[cmax][0]
            assert jump < 0.01, (modes[i + 1], col, jump)


def test_transition_ends_in_trimmed_aeroplane_flight(transition):
    """The last 5 s: airspeed at the zero-pitch trim speed, pitch ~ 0, altitude held."""
    scenario, _, table = transition
    assert _tail_mean(table, "airspeed_m_s") == pytest.approx(70.37, abs=0.5)
    assert abs(_tail_mean(table, "pitch_deg")) < 0.5
    assert abs(_tail_mean(table, "altitude_m") - scenario.altitude_m) < 1.0


# --- the paper's own model options -------------------------------------------------------


def test_paper_model_conversion_itself_meets_paper_claims(paper_model_transition):
    """With linear lever arms and alpha = theta, the conversion (until the tilt reaches
    0.5 deg, plus 2 s) meets the claims: < 14 s, altitude within 10 m, thrust <= 1."""
    _, res, table = paper_model_transition
    assert res.ok(0), res.reason(0)
    m = transition_metrics(table)
    assert m["transition_time_s"] < 14.0
    assert m["peak_f1_ratio"] <= 1.0 and m["peak_f2_ratio"] <= 1.0
    t, tilt = table["time_s"], table["tilt_deg"]
    window = t <= _crossing_time(t, tilt, 0.5) + 2.0
    alt = table["altitude_m"]
    assert np.max(np.abs(alt[window] - alt[0])) < 10.0


@pytest.mark.xfail(
    strict=True,
    reason=(
        "model.angle_of_attack=zero-flight-path (with or without linear lever arms): after "
        "the conversion the aeroplane-mode altitude hold falls into a sustained limit cycle "
        "with the thrust clipped (saturated = 1): over the 60 s run max_altitude_deviation_m "
        "= 51.3 m (> 10 m), max_pitch_deviation_deg = 8.61, final airspeed 72.8 m/s; with "
        "alpha = theta the lift has no flight-path damping and tune-check finds the "
        "linearised aeroplane point unstable (2 RHP roots). transition_time_s = 12.45 s and "
        "peak ratios 0.853/0.853 do meet the claims; the deviation during the conversion "
        "itself is 0.035 m."
    ),
)
def test_paper_model_full_run_meets_paper_claims(paper_model_transition):
    """Same claims as the default aircraft, over the whole 60 s run."""
    _, res, table = paper_model_transition
    m = transition_metrics(table)
    assert res.ok(0)
    assert m["transition_time_s"] < 14.0
    assert m["max_altitude_deviation_m"] < 10.0
    assert m["peak_f1_ratio"] <= 1.0 and m["peak_f2_ratio"] <= 1.0


def test_transition_meets_the_targets_past_the_paper(transition):
    """Past the paper (issue targets): no slower than the XV-15's 12.5 s, altitude deviation
    under 2 m, pitch deviation under the paper's 0.1 deg, no thrust step over 1 % of max."""
    _, _, table = transition
    m = transition_metrics(table)
    assert m["transition_time_s"] is not None and m["transition_time_s"] <= 12.5
    assert m["max_altitude_deviation_m"] < 2.0
    assert m["max_pitch_deviation_deg"] < 0.1
    assert m["max_thrust_step_ratio"] < 0.01


def test_back_transition_ends_in_stable_hover():
    """The back-conversion (not in the paper) ends in hover: tilt 90 deg, speed and pitch
    near zero, altitude held, no ground contact, thrust within limits."""
    _, res = _fly("back-transition")
    table = res.table(0)
    assert res.ok(0), res.reason(0)
    m = transition_metrics(table, "back")
    assert m["transition_time_s"] is not None
    last = table["time_s"] > table["time_s"][-1] - 10.0
    assert np.all(np.abs(table["u_m_s"][last]) < 0.5)
    assert np.all(np.abs(table["tilt_deg"][last] - 90.0) < 0.5)
    assert np.all(np.abs(table["pitch_deg"][last]) < 1.0)
    assert np.min(table["altitude_m"]) > 250.0
    assert m["peak_f1_ratio"] <= 1.0 and m["peak_f2_ratio"] <= 1.0


def test_batch_fields_are_the_sample_steps_inputs():
    """Batch is made from BatchInputs' fields (one declaration): every input is a field,
    the optional ones default to "none", and inputs() hands them over by name."""
    import dataclasses

    from tiltcli.sim import scenarios as S
    from tiltcli.sim.step import NO_FAULT, BatchInputs

    names = [f.name for f in dataclasses.fields(S.Batch)]
    assert [n for n in names if n not in ("labels", "n_steps")] == [
        *(n for n in BatchInputs._fields if n not in S.OPTIONAL_INPUTS),
        *S.OPTIONAL_INPUTS,
    ]
    assert set(BatchInputs._fields) <= set(names)
    required = {n: np.full((1, 1), float(i)) for i, n in enumerate(BatchInputs._fields)}
    for n in S.OPTIONAL_INPUTS:
        del required[n]
    batch = S.Batch(**required, labels=["a"], n_steps=0)
    assert np.array_equal(batch.fault, np.array([NO_FAULT]))
    inputs = batch.inputs()
    for n in required:
        assert np.array_equal(getattr(inputs, n), required[n])
