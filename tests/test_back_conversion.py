"""The back-conversion's deceleration law, corridor and claims (issue 15).

Checked against things other than the law itself: the claims of ``sim/claims.py`` on the
flown run, the tilt limits of the config, the forward conversion flown with and without
the back-only settings (it must not see them), the deceleration available at hover
against its closed form g tan(theta + tau - 90 deg), and the planned profile's jerk
limit sample by sample.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from tiltcli.cli.main import app
from tiltcli.config import load
from tiltcli.controllers import law
from tiltcli.physics import params as P
from tiltcli.physics.corridor import compute_corridor, deceleration_available
from tiltcli.sim import claims as CL
from tiltcli.sim.flight import fly

runner = CliRunner()
ENV = {"COLUMNS": "200"}


@pytest.fixture(scope="module")
def back():
    cfg, scenario = load(scenario="back-transition")
    return cfg, fly(cfg, scenario)


def test_claims_met_on_the_default_config_but_the_40_s_hover(back):
    _, flight = back
    rows = CL.judge(flight.metrics, "transition", "back")
    failed = [r["metric"] for r in rows if not r["pass"]]
    assert flight.ok
    # issue 29: the allocation's thrust floor keeps F2 off zero while the wing unloads
    # (issue 27 measured 13.9 s there)
    assert failed == ["time_to_hover_s"], rows
    m = flight.metrics
    assert m["f1_at_zero_s"] == 0.0 and m["f2_at_zero_s"] == 0.0
    assert m["peak_f1_power_ratio"] < 0.5 and m["peak_f2_power_ratio"] < 0.5
    assert m["max_altitude_deviation_m"] < 5.0
    assert m["min_pitch_deg"] >= -5.0 and m["max_pitch_deg"] <= 12.0
    assert m["f1_saturated_s"] == 0.0 and m["f2_saturated_s"] == 0.0
    assert m["max_thrust_step_ratio"] < 0.01
    assert m["time_to_hover_s"] is not None  # hover is reached, only later than 40 s
    # and kept: in hover from some sample to the end, no earlier than first reached
    assert m["time_to_settled_hover_s"] >= m["time_to_hover_s"]


@pytest.mark.xfail(
    strict=True,
    reason="issue 15 40 s is not reached: ~60 s; the deceleration the corridor allows "
    "bounds it below by ~54 s (corridor --direction back)",
)
def test_hover_within_40_s(back):
    _, flight = back
    assert flight.metrics["time_to_hover_s"] <= 40.0


def test_tilt_goes_past_vertical_and_stays_within_its_limit(back):
    cfg, flight = back
    tilt = flight.tables[0]["tilt_deg"]
    assert cfg.aircraft.tilt.max_deg > 90.0
    assert np.max(tilt) > 95.0
    assert np.max(tilt) <= cfg.aircraft.tilt.max_deg + 1e-6
    assert abs(tilt[-1] - 90.0) < 0.5  # and back to hover's 90 deg


def test_forward_conversion_does_not_see_the_back_settings():
    cfg, scenario = load(scenario="transition")
    c = cfg.control.model_copy(
        update={
            "back_deceleration_m_s2": 3.0,
            "back_wingborne_deceleration_m_s2": 0.3,
            "back_pitch_max_deg": 5.0,
            "back_stall_margin_deg": 3.0,
            "back_pitch_bandwidth_scale": 3.0,
            "back_pitch_rate_max_deg_s": 1.0,
        }
    )
    tilt90 = cfg.aircraft.tilt.model_copy(update={"max_deg": 90.0})
    sched = cfg.schedule.model_copy(update={"back_tilt_deg": [90.0, 90.0, 0.0, 0.0]})
    sched = sched.model_copy(update={"back_speed_m_s": [0.0, 20.0, 66.0, 72.0]})
    other = cfg.model_copy(
        update={
            "control": c,
            "aircraft": cfg.aircraft.model_copy(update={"tilt": tilt90}),
            "schedule": sched,
        }
    )
    a, b = fly(cfg, scenario), fly(other, scenario)
    for name in ("altitude_m", "pitch_deg", "tilt_deg", "f1_n", "f2_n", "u_m_s"):
        assert np.array_equal(a.tables[0][name], b.tables[0][name]), name


def test_deceleration_available_at_hover_is_the_closed_form():
    cfg, _ = load()
    cor = compute_corridor(cfg, 300.0, direction="back")
    a0 = float(deceleration_available(cfg, [0.01], 300.0, cor)[0])
    # the highest pitch of the corridor's 0.05 deg grid that keeps the wing short of stall
    c, wing = cfg.control, cfg.aircraft.wing
    pitches = np.arange(c.back_pitch_min_deg, c.back_pitch_max_deg + 1e-9, 0.05)
    pitch = pitches[pitches + wing.incidence_deg < wing.alpha_stall_deg].max()
    phi = math.radians(pitch + cfg.aircraft.tilt.max_deg)
    g = cfg.aircraft.gravity_m_s2
    assert a0 == pytest.approx(g * math.tan(phi - math.pi / 2), rel=2e-3)
    # thrust W / sin(phi) stays within the margined limit there
    assert 1.0 / math.sin(phi) < (1 - cfg.corridor.safety_margin) * 1.5


def test_planned_profile_is_jerk_limited_and_stops_at_hover():
    cfg, _ = load()
    p = P.pack(cfg)
    cs = np.zeros(law.N_CS)
    u = 70.0
    accel = []
    for _ in range(20000):
        law.back_reference(cs, u, p)
        u = cs[law.CS_VREF]  # an aircraft that flies the plan exactly
        accel.append(cs[law.CS_AREF])
    da = np.abs(np.diff(accel))
    step = p[P.BACK_JERK] * p[P.DT_CTRL]
    assert accel[0] < 0.0
    end = int(np.flatnonzero(np.asarray(accel) == 0.0)[0]) - 1  # the step onto 0
    assert np.max(np.delete(da, end)) <= step * (1 + 1e-9)
    assert da[end] <= 1.5 * step  # the sample the plan reaches 0 in: ~sqrt(j V), V ~ a dt
    assert cs[law.CS_VREF] == 0.0 and cs[law.CS_AREF] == 0.0
    assert -min(accel) == pytest.approx(cfg.control.back_deceleration_m_s2, rel=1e-3)


def test_corridor_back_exits_0_and_writes_its_figure(tmp_path):
    out = tmp_path / "cor"
    res = runner.invoke(
        app, ["corridor", "--direction", "back", "--altitude-m", "300", "-o", str(out)], env=ENV
    )
    assert res.exit_code == 0, res.output
    assert (out / "corridor.png").stat().st_size > 10_000
    data = json.loads((out / "corridor.json").read_text())
    assert data["direction"] == "back"
    dec = data["deceleration"]
    assert dec["minimum_time_to_hover_s"] > 40.0  # why issue 15's 40 s is out of reach
    # the law's plan asks what is available at the state flown (issue 29); the configured
    # schedule the corridor prints as planned is a limit above it, never below
    assert all(
        pl >= av
        for pl, av in zip(dec["planned_m_s2"], dec["available_m_s2"], strict=True)
        if av is not None
    )


@pytest.mark.parametrize("command", [["corridor"], ["simulate", "transition"]])
def test_bad_direction_exits_2_and_writes_nothing(tmp_path, command):
    out = tmp_path / "x"
    res = runner.invoke(app, [*command, "--direction", "sideways", "-o", str(out)], env=ENV)
    assert res.exit_code == 2
    assert not out.exists()


def test_exact_lever_arms_past_vertical_are_the_cross_product():
    """Eq. 2's arms at a tilt past 90 deg from r x F of each group's thrust (body axes, x
    forward, z down; thrust along (cos tau, -sin tau); nose-up moment z F_x - x F_z)."""
    from tiltcli.physics.propulsion import lever_arms

    cfg, _ = load()
    p = P.pack(cfg)
    pr = cfg.aircraft.propulsion
    for tau_deg in (90.0, 95.0, cfg.aircraft.tilt.max_deg):
        tau = math.radians(tau_deg)
        fx, fz = math.cos(tau), -math.sin(tau)
        g, h = lever_arms(tau, p)
        assert g == pytest.approx(pr.wing_pivot_z_m * fx - pr.wing_pivot_x_m * fz, abs=1e-12)
        assert -h == pytest.approx(pr.tail_pivot_z_m * fx - pr.tail_pivot_x_m * fz, abs=1e-12)
