"""The metrics kernel (tiltcli.sim.summary): the summary the sample step folds in while it
flies equals the kernel folded over the run's recorded full-rate rows (the recorder and
the kernel see the same samples), for calm, turbulent, diverging, step and
back-conversion runs; campaign rows do not depend on whether the runs were recorded; the
table metrics agree with an independent numpy computation; the kernel's building blocks
equal numpy's own (np.interp, np.degrees)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltcli.config import load
from tiltcli.sim import campaign as C
from tiltcli.sim import summary as SM
from tiltcli.sim.metrics import transition_metrics


def _rows_both_ways(spec, indices):
    """(rows from the engine's summary, rows from the kernel folded over the recorded
    rows) of the same engine call."""
    camp = C.prepare(spec)
    result, _, scenario = C.fly_indices(camp, indices, record=True)
    from_summary = [C.run_metrics(camp, result, k, i) for k, i in enumerate(indices)]
    direction = -1.0 if scenario.kind == "transition" and scenario.direction == "back" else 1.0
    corridor = SM.corridor_arrays(camp.limits)
    refolded = np.array(
        [SM.fold_rows(result.rows(k), direction, corridor) for k in range(len(indices))]
    )
    assert refolded.shape == result.summary.shape
    result.summary = refolded
    from_rows = [C.run_metrics(camp, result, k, i) for k, i in enumerate(indices)]
    return from_summary, from_rows


def _numpy_transition_metrics(table):
    """The conversion metrics written out again with numpy (definitions of paper 7.3-7.8
    as tiltcli.sim.summary states them), independent of the kernel."""
    t, tilt = table["time_s"], table["tilt_deg"]
    left = np.nonzero(np.abs(tilt - 90.0) > 0.5)[0]
    reached = np.nonzero(np.abs(tilt[left[0] :] - 0.0) <= 0.5)[0]
    f1, f2 = table["f1_n"], table["f2_n"]
    f1m, f2m = table["f1_max_n"][0], table["f2_max_n"][0]
    alt, pitch = table["altitude_m"], table["pitch_deg"]
    return {
        "transition_time_s": float(t[left[0] + reached[0]] - t[left[0]]),
        "max_altitude_deviation_m": float(np.max(np.abs(alt - alt[0]))),
        "max_pitch_deviation_deg": float(np.max(np.abs(pitch - pitch[0]))),
        "peak_f1_ratio": float(np.max(f1) / f1m),
        "peak_f2_ratio": float(np.max(f2) / f2m),
        "max_thrust_step_ratio": float(
            max(np.max(np.abs(np.diff(f1))) / f1m, np.max(np.abs(np.diff(f2))) / f2m)
        ),
        "final_airspeed_m_s": float(table["airspeed_m_s"][-1]),
        **{
            f"f{g}_saturated_s": float(
                np.sum(
                    np.diff(t)[
                        table[f"f{g}_n"][1:]
                        >= table[f"f{g}_max_n"][1:] * (1 - SM.SATURATION_TOLERANCE)
                    ]
                )
            )
            for g in (1, 2)
        },
        **_numpy_power_metrics(table),
    }


def _numpy_power_metrics(table):
    """Time at zero thrust, time at the power limit and the peak power ratio (issue 27),
    written out with numpy from the recorded columns."""
    t = table["time_s"]
    out = {}
    for g in (1, 2):
        f, lim = table[f"f{g}_n"][1:], table[f"f{g}_max_n"][1:]
        power, avail = table[f"f{g}_power_w"], table[f"f{g}_power_available_w"]
        upper = f >= lim * (1 - SM.SATURATION_TOLERANCE)
        zero = ~upper & (f <= lim * SM.SATURATION_TOLERANCE)
        at_power = upper & (np.abs(power[1:] - avail[1:]) <= avail[1:] * SM.POWER_TOLERANCE)
        out[f"f{g}_at_zero_s"] = float(np.sum(np.diff(t)[zero]))
        out[f"peak_f{g}_power_ratio"] = float(np.max(power / avail))
        out[f"f{g}_power_limited_s"] = float(np.sum(np.diff(t)[at_power]))
    return out


# weak engines, flown with the tilt's easing at the thrust limit off (issue 29's law eases
# the tilt before a group saturates): a group is then clipped
WEAK = ("aircraft.propulsion.thrust_safety_factor=1.02", "control.tilt_slow_thrust_ratio=1.0")


@pytest.mark.parametrize("overrides", [(), WEAK])
def test_table_metrics_equal_an_independent_numpy_computation(overrides):
    spec = _spec(seed=5, n_runs=1, overrides=overrides)
    result, _, _ = C.fly_indices(spec, [0], record=True)
    table = result.table(0)
    ours = transition_metrics(table)
    ref = _numpy_transition_metrics(table)
    assert ours.keys() == ref.keys()
    for key, value in ref.items():
        assert ours[key] == pytest.approx(value, rel=1e-12, abs=1e-12), key
    if overrides:  # the engines cannot hold the conversion: a group is clipped
        assert ours["f1_saturated_s"] > 1.0


def _spec(scenario="transition", overrides=(), **kw):
    config, scn = load(scenario=scenario, overrides=["scenario.duration_s=30.0", *overrides])
    dist = kw.pop("disturbance", C.Disturbance(kind="dryden", severity="moderate"))
    return C.make_spec(config, scn, dist, **kw)


def test_dryden_runs_summary_equals_table():
    spec = _spec(seed=7, n_runs=6, disturbance=C.Disturbance(kind="dryden", severity="severe"))
    a, b = _rows_both_ways(spec, list(range(6)))
    assert a == b
    assert all(r["left_corridor"] is not None for r in a)


def test_diverging_and_corridor_leaving_runs_summary_equals_table():
    # a tight pitch limit and strong gusts: some runs stop early, some leave the corridor
    spec = _spec(
        overrides=["divergence.pitch_limit_deg=3.0"],
        disturbance=C.Disturbance(kind="discrete", gradient_m=60.0),
        amplitudes_m_s=(2.0, 12.0, 30.0),
        onsets_s=(4.0, 8.0),
        signs=(1.0, -1.0),
    )
    n = spec.total_runs
    a, b = _rows_both_ways(spec, list(range(n)))
    assert a == b
    assert any(r["status"] != "ok" for r in a), "the case should contain diverged runs"
    assert any(r["status"] == "ok" for r in a)


def test_horizontal_gust_and_step_scenario_summary_equals_table():
    spec = _spec(
        scenario="helicopter",
        disturbance=C.Disturbance(kind="discrete", direction="horizontal", amplitude_m_s=8.0),
    )
    a, b = _rows_both_ways(spec, [0])
    assert a == b
    assert a[0]["left_corridor"] is None  # no corridor check outside a conversion
    assert a[0]["max_gust_m_s"] == pytest.approx(8.0, abs=0.01)


def test_back_conversion_summary_equals_table():
    spec = _spec(
        scenario="back-transition",
        overrides=["scenario.duration_s=120.0"],
        disturbance=C.Disturbance(kind="dryden", severity="light"),
        seed=2,
        n_runs=2,
    )
    a, b = _rows_both_ways(spec, [0, 1])
    assert a == b
    assert a[0]["transition_time_s"] is not None


def test_unrecorded_campaign_rows_equal_recorded_ones():
    spec = _spec(seed=3, n_runs=4)
    recorded, _ = _rows_both_ways(spec, [0, 1, 2, 3])
    assert C.fly_chunk(spec, [0, 1, 2, 3]) == recorded


knots = st.lists(st.floats(-100, 100, allow_nan=False), min_size=2, max_size=12, unique=True).map(
    sorted
)
values = st.one_of(
    st.floats(-1e3, 1e3, allow_nan=False), st.sampled_from([np.inf, -np.inf, np.nan])
)


@settings(max_examples=300, deadline=None)
@given(xp=knots, data=st.data())
def test_interp_equals_numpy(xp, data):
    fp = data.draw(st.lists(values, min_size=len(xp), max_size=len(xp)))
    xs = data.draw(
        st.lists(
            st.one_of(st.floats(-150, 150, allow_nan=False), st.sampled_from([*xp, np.nan])),
            min_size=1,
            max_size=10,
        )
    )
    xp_a, fp_a = np.array(xp, float), np.array(fp, float)
    for x in xs:
        ours = SM.interp(float(x), xp_a, fp_a)
        ref = float(np.interp(x, xp_a, fp_a))
        assert (ours == ref) or (np.isnan(ours) and np.isnan(ref)), (x, ours, ref)


def test_degree_conversion_is_numpys():
    x = np.random.default_rng(0).normal(0.0, 3.0, 10_000)
    assert np.array_equal(x * SM.RAD2DEG, np.degrees(x))
