"""The engine's per-run summary (what a campaign reads instead of recording every run)
gives exactly the metrics tiltcli.sim.metrics computes from the full-rate table: same
floats, same corridor verdicts, for calm, turbulent, diverging, step and back-conversion
runs. Its building blocks equal numpy's own (np.interp, np.degrees)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltcli.config import load
from tiltcli.sim import campaign as C
from tiltcli.sim import engine as E


def _rows_both_ways(spec, indices):
    """(summary-based rows, table-based rows) of the same engine call."""
    result, config, scenario = C.fly_indices(spec, indices, record=True)
    limits = C._limits(spec, config, scenario)
    from_summary = [C.run_metrics(spec, result, k, i) for k, i in enumerate(indices)]
    result.summary = None  # force the table path on the same recorded runs
    from_table = [C.run_metrics(spec, result, k, i, limits) for k, i in enumerate(indices)]
    return from_summary, from_table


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
        ours = E.interp(float(x), xp_a, fp_a)
        ref = float(np.interp(x, xp_a, fp_a))
        assert (ours == ref) or (np.isnan(ours) and np.isnan(ref)), (x, ours, ref)


def test_degree_conversion_is_numpys():
    x = np.random.default_rng(0).normal(0.0, 3.0, 10_000)
    assert np.array_equal(x * E.RAD2DEG, np.degrees(x))
