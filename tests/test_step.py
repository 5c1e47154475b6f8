"""The one sample step (tiltcli.sim.step): an engine failure enters it as a fault row.

From the failure the group gives at most what is left of it (the plant never receives
more, whatever the law asks); the allocation works within the reduced limit once the
detection delay has passed; the recorded ``f1_max_n`` / ``f2_max_n`` columns are the limits
available at each sample; the summary counts the time a group is held at its limit.
"""

from __future__ import annotations

import numpy as np
import pytest

from tiltcli.config import load
from tiltcli.sim import scenarios as S
from tiltcli.sim.metrics import result_metrics

CONFIG, SCENARIO = load(scenario="transition", overrides=["scenario.duration_s=12.0"])
F1_MAX, F2_MAX = CONFIG.aircraft.f1_max_n, CONFIG.aircraft.f2_max_n


def _fly(fault: tuple[float, float, float, float] | None) -> S.SimResult:
    batch = S.transition_batch(CONFIG, SCENARIO)
    if fault is not None:
        batch.fault = np.array([fault])
    return S.run(CONFIG, batch)


def test_no_fault_limits_are_the_group_maxima():
    table = _fly(None).table(0)
    # the thrust limits, or below them what the engines' power gives (issue 27): in
    # hover at 300 m the thrust limit binds, accelerating at speed the power
    assert np.all(table["f1_max_n"] <= F1_MAX) and np.all(table["f2_max_n"] <= F2_MAX)
    hover = table["time_s"] < 2.0
    assert np.all(table["f1_max_n"][hover] == F1_MAX) and np.all(table["f2_max_n"][hover] == F2_MAX)
    below = table["f1_max_n"] < F1_MAX
    ratio = table["f1_power_w"][below] / table["f1_power_available_w"][below]
    assert np.all(ratio <= 1.0)


def test_failed_tail_engine_caps_the_tail_group_from_the_failure():
    t_fail = 3.0
    result = _fly((t_fail, 1.0, 0.5, 0.2))
    table = result.table(0)
    after = table["time_s"] >= t_fail
    assert np.all(table["f2_max_n"][after] == 0.5 * F2_MAX)
    assert np.all(table["f2_max_n"][~after] == F2_MAX)
    assert np.all(table["f2_n"][after] <= 0.5 * F2_MAX)
    # hover needs the tail group at W h/(g+h): about 0.57 of its maximum, more than the
    # half that is left: the group is held at its limit from the failure on
    m = result_metrics(result, 0, "transition")
    assert m["f2_saturated_s"] > 1.0
    held = table["f2_n"][after] >= 0.5 * F2_MAX * (1 - 1e-9)
    assert m["f2_saturated_s"] == pytest.approx(np.count_nonzero(held) * 0.01, abs=0.011)


def test_unfaulted_run_is_never_held_at_a_limit():
    m = result_metrics(_fly(None), 0, "transition")
    assert m["f1_saturated_s"] == 0.0 and m["f2_saturated_s"] == 0.0
