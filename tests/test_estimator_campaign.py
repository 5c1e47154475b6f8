"""Campaign rows carry the estimator's consistency metrics (issue 30).

An estimated campaign's rows hold each run's NIS/NEES fractions (the same numbers as
the run flown alone through :func:`tiltcli.sim.estimated.run_with_estimator`), the
summary aggregates every ``nis_`` / ``nees_`` column, and the estimator claim is judged
on the run furthest from 95 % inside, as a single run's is.
"""

from __future__ import annotations

import math

from tiltcli.config import load
from tiltcli.sim import campaign as C
from tiltcli.sim import claims as CL


def _spec(n_runs: int = 3):
    config, scenario = load(scenario="transition", overrides=["scenario.duration_s=30.0"])
    dist = C.Disturbance(kind="dryden", severity="moderate")
    return C.make_spec(config, scenario, dist, seed=4, n_runs=n_runs, estimator="ukf")


def test_rows_and_summary_carry_nis_and_nees():
    spec = _spec()
    rows = C.run_local(spec, chunk_size=3, workers=1)
    for r in rows:
        assert 0.85 < r["nis_inside_95"] < 1.0 and 0.0 < r["nees_inside_95"] <= 1.0
        assert r["estimator_consistent"] == (0.90 <= r["nis_inside_95"] <= 0.99)
    # a row of the campaign is the run flown alone (its own batch)
    _, alone = C.fly_with_estimator(spec, 1, "ukf", rows[1]["sensor_seed"], record=False)
    assert alone["metrics"]["nis_inside_95"] == rows[1]["nis_inside_95"]
    summary = C.summarise(rows, spec)
    stats = summary["metrics"]["nis_inside_95"]
    values = [r["nis_inside_95"] for r in rows]
    assert stats["count"] == 3 and math.isclose(stats["min"], min(values))
    assert "nees_inside_95" in summary["metrics"] and "nis_mean_per_dof" in summary["metrics"]
    assert "nis_inside_95_altitude" in summary["metrics"]
    worst = max(values, key=lambda v: abs(v - 0.95))
    verdicts = summary["estimator_claims"]
    assert [v["metric"] for v in verdicts] == [c.metric for c in CL.ESTIMATOR_CLAIMS]
    assert all(v["value"] == worst for v in verdicts)
    assert all(v["pass"] == (0.90 <= worst <= 0.99) for v in verdicts)


def test_summary_judges_an_inconsistent_run_as_failing():
    """One row below 90 % inside fails the campaign's estimator claim, the others pass it."""
    spec = _spec()
    rows = [
        {"run": i, "seed": i, "status": "ok", "max_altitude_deviation_m": 1.0, "nis_inside_95": v}
        for i, v in enumerate((0.95, 0.951, 0.40))
    ]
    summary = C.summarise(rows, spec)
    assert [v["pass"] for v in summary["estimator_claims"]] == [False, True]
    assert summary["estimator_claims"][0]["value"] == 0.40
