"""The back-conversion's braking law (issue 29): the stall pitch, the braking force of
Eq. 9's two rows, the best braking pitch, the feedback-linearised attitude, the
deceleration available and the altitude plan, each against an independent evaluation
written here (the aerodynamics called directly, a brute-force arg max, a bracketing root
solve, the closed form of the aft thrust at hover, the plan's smoothsteps), and the flown
back-conversion against the ride limits and the stall the bound was solved under.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from tiltcli.config import load
from tiltcli.controllers import law
from tiltcli.physics import params as P
from tiltcli.physics.atmosphere import density_scalar
from tiltcli.physics.fused import aero_forces_rho

CFG, _ = load()
PARAMS = P.pack(CFG)
RHO = float(density_scalar(300.0))
W = CFG.aircraft.weight_n
M = CFG.aircraft.mass_kg


def _state(speed_m_s: float, tilt_deg: float, pitch_deg: float = 0.0) -> np.ndarray:
    s = np.zeros(P.N_STATE)
    s[P.U], s[P.Z] = speed_m_s, -300.0
    s[P.TAU], s[P.THETA] = math.radians(tilt_deg), math.radians(pitch_deg)
    return s


def _fx(theta: float, meas: np.ndarray, a_h: float) -> float:
    """Eq. 9 rebuilt here: the thrust along phi = theta + tau meeting the vertical row,
    and the horizontal force it leaves."""
    fxa, fza, _, _, _ = aero_forces_rho(theta, 0.0, meas[P.U], meas[P.W], RHO, PARAMS)
    phi = theta + meas[P.TAU]
    thrust = (W + M * a_h + fza) / math.sin(phi)
    return thrust * math.cos(phi) + fxa


def test_stall_pitch_puts_the_wing_its_margin_under_the_stall_in_level_flight():
    theta = law.stall_pitch(PARAMS)
    # the angle of attack the aerodynamics itself computes at that attitude, level
    alpha_w = aero_forces_rho(theta, 0.0, 40.0, 0.0, RHO, PARAMS)[4]
    wing = CFG.aircraft.wing
    assert math.degrees(alpha_w) == pytest.approx(
        wing.alpha_stall_deg - CFG.control.back_stall_margin_deg, abs=1e-9
    )
    capped = PARAMS.copy()
    capped[P.BACK_PITCH_MAX] = math.radians(5.0)
    assert law.stall_pitch(capped) == pytest.approx(math.radians(5.0))


@pytest.mark.parametrize(
    ("speed", "tilt", "a_h"), [(45.0, 97.5, 0.0), (20.0, 97.5, 0.4), (58.0, 83.0, -0.3)]
)
def test_braking_force_meets_both_rows_of_eq_9(speed, tilt, a_h):
    meas = _state(speed, tilt)
    theta = math.radians(9.0)
    fx, thrust = law.braking_force(theta, meas, a_h, RHO, PARAMS)
    fxa, fza, _, _, _ = aero_forces_rho(theta, 0.0, speed, 0.0, RHO, PARAMS)
    phi = theta + math.radians(tilt)
    assert thrust * math.sin(phi) == pytest.approx(W + M * a_h + fza, rel=1e-12)
    assert fx == pytest.approx(thrust * math.cos(phi) + fxa, rel=1e-12)


def _best(meas: np.ndarray) -> float:
    return law.best_braking_pitch(meas, RHO, PARAMS)[0]


def test_attitude_is_the_root_of_the_horizontal_row_where_the_plan_asks_less():
    meas = _state(8.0, 97.5)
    theta_b = _best(meas)
    for a_x in (-2.5, -1.5, -0.5, 0.0):
        theta = law.back_pitch_attitude(meas, 0.0, a_x, 0.0, RHO, PARAMS, theta_b)
        root = brentq(lambda th, a=a_x: _fx(th, meas, 0.0) - M * a, math.radians(-20.0), theta_b)
        # one secant step from the best braking pitch: near linear there, within 0.3 deg
        assert math.degrees(abs(theta - root)) < 0.3, (a_x, math.degrees(theta), math.degrees(root))


def test_attitude_stays_at_the_best_braking_pitch_when_the_plan_asks_more_than_it_gives():
    meas = _state(40.0, 97.5, 10.0)
    fza = aero_forces_rho(meas[P.THETA], 0.0, 40.0, 0.0, RHO, PARAMS)[1]
    theta_b = _best(meas)
    assert law.back_pitch_attitude(meas, 0.0, -6.0, fza, RHO, PARAMS, theta_b) == theta_b
    # at 40 m/s braking grows with pitch up to the stall pitch: the best is just under it
    theta_s = law.stall_pitch(PARAMS)
    assert theta_s - math.radians(0.5) < theta_b <= theta_s
    assert _fx(theta_s, meas, 0.0) < _fx(theta_s - math.radians(2.0), meas, 0.0) < 0.0


def _brute_best(meas: np.ndarray) -> tuple[float, float]:
    """The hardest braking in level flight on a 0.01 deg grid, the thrust holding the
    altitude at least twice the law's least share (where the law weighs an attitude
    fully), rebuilt from Eq. 9 here."""
    level = meas.copy()
    level[P.W] = 0.0
    best = (math.nan, math.inf)
    for theta in np.radians(np.arange(-4.0, math.degrees(law.stall_pitch(PARAMS)), 0.01)):
        fxa, fza, _, _, _ = aero_forces_rho(theta, 0.0, level[P.U], 0.0, RHO, PARAMS)
        phi = theta + meas[P.TAU]
        thrust = (W + fza) / math.sin(phi)
        fx = thrust * math.cos(phi) + fxa
        if thrust >= 2.0 * law.BRAKE_THRUST_MIN * W and fx < best[1]:
            best = (theta, fx)
    return best


@pytest.mark.parametrize(
    ("speed", "low"), [(54.0, True), (53.0, True), (40.0, False), (20.0, False)]
)
def test_best_braking_pitch_is_the_hardest_braking_the_rows_allow(speed, low):
    """54-53 m/s: low pitch with the thrust aft (the wing near its stall would lift over
    the weight); 40-20 m/s: the stall attitude. The soft maximum within 0.6 deg of the
    brute-force arg max and within 0.02 m/s^2 of its braking."""
    meas = _state(speed, 97.5, 3.0)
    theta_b, fx_b = law.best_braking_pitch(meas, RHO, PARAMS)
    theta_ref, fx_ref = _brute_best(meas)
    assert abs(math.degrees(theta_b - theta_ref)) < 0.6, (
        math.degrees(theta_b),
        math.degrees(theta_ref),
    )
    assert abs(fx_b - fx_ref) / M < 0.02
    assert (math.degrees(theta_b) < 5.0) == low
    # the measured climb rate does not enter the choice (decided level)
    climbing = meas.copy()
    climbing[P.W] = -1.0
    assert law.best_braking_pitch(climbing, RHO, PARAMS) == (theta_b, fx_b)


def test_rates_given_are_the_rates_the_rows_use():
    """The back law evaluates its rows at the filtered climb and pitch rates (the
    estimate's noise): giving (w, q) is the same as a state that has them."""
    meas = _state(30.0, 97.5, 9.0)
    meas[P.W], meas[P.Q] = 0.4, 0.02
    other = meas.copy()
    other[P.W], other[P.Q] = -0.3, -0.05
    th = math.radians(8.0)
    assert law.braking_force(th, meas, 0.1, RHO, PARAMS, -0.3, -0.05) == law.braking_force(
        th, other, 0.1, RHO, PARAMS
    )
    theta_b = law.best_braking_pitch(other, RHO, PARAMS)[0]
    assert law.best_braking_pitch(meas, RHO, PARAMS, -0.05)[0] == theta_b
    for a_x in (-3.0, -1.0):
        assert law.back_pitch_attitude(
            meas, 0.2, a_x, 0.0, RHO, PARAMS, theta_b, -0.3, -0.05
        ) == law.back_pitch_attitude(other, 0.2, a_x, 0.0, RHO, PARAMS, theta_b)


def test_wing_borne_the_attitude_is_held_where_the_wing_alone_carries_the_row():
    # 66 m/s, nacelles at 60 deg, no attitude left to brake by (theta_b NaN): the attitude
    # at which the wing alone carries the vertical row
    meas = _state(66.0, 60.0, 1.0)
    fza = aero_forces_rho(meas[P.THETA], 0.0, 66.0, 0.0, RHO, PARAMS)[1]
    theta = law.back_pitch_attitude(meas, 0.0, -3.0, fza, RHO, PARAMS, math.nan)
    slope = law.lift_slope(0.5 * RHO * 66.0**2, PARAMS)
    assert theta == pytest.approx(meas[P.THETA] + (W + fza) / slope, abs=1e-12)
    assert theta < law.stall_pitch(PARAMS) - math.radians(5.0)
    # and the best braking pitch there: the thrust points forward, so the least thrust
    # brakes hardest: within a degree under that attitude
    theta_b = _best(meas)
    assert theta - math.radians(1.0) < theta_b < theta + math.radians(0.2)


def test_deceleration_available_at_hover_is_the_aft_thrust_closed_form():
    meas = _state(0.01, 97.5)
    fxa = aero_forces_rho(0.0, 0.0, 0.01, 0.0, RHO, PARAMS)[0]
    theta_b, fx_b = law.best_braking_pitch(meas, RHO, PARAMS)
    phi = theta_b + math.radians(97.5)
    g = CFG.aircraft.gravity_m_s2
    share = CFG.control.back_deceleration_share
    assert law.braking_available(fxa, fx_b, PARAMS) == pytest.approx(
        share * g * math.tan(phi - math.pi / 2), rel=1e-4
    )
    # wing-borne at 70 m/s with the nacelles forward: the drag alone
    meas = _state(70.0, 0.0)
    fxa = aero_forces_rho(0.0, 0.0, 70.0, 0.0, RHO, PARAMS)[0]
    _, fx_b = law.best_braking_pitch(meas, RHO, PARAMS)
    assert law.braking_available(fxa, fx_b, PARAMS) == pytest.approx(-share * fxa / M)
    assert law.braking_available(fxa, math.nan, PARAMS) == pytest.approx(-share * fxa / M)


def test_altitude_plan_levels_and_rate():
    """The plan re-derived here: smoothsteps to the dip, then the end level, over 5 m/s
    of planned speed each; its rate the derivative along the plan's deceleration."""
    ctl = CFG.control
    cs = np.zeros(law.N_CS)
    assert law.back_altitude_plan(cs, PARAMS) == (0.0, 0.0)  # before the plan starts
    cs[law.CS_BACK_ON], cs[law.CS_AREF] = 1.0, -0.8

    def level(v: float) -> float:
        def s(x: float) -> float:
            x = min(max(x, 0.0), 1.0)
            return x * x * (3.0 - 2.0 * x)

        dip = ctl.back_altitude_dip_m * s((ctl.back_dip_speed_m_s - v) / 5.0)
        return dip + (ctl.back_altitude_end_m - ctl.back_altitude_dip_m) * s(
            (ctl.back_end_speed_m_s - v) / 5.0
        )

    for v in (70.0, 61.0, 57.0, 52.0, 48.0, 44.0, 0.0):
        cs[law.CS_VREF] = v
        offset, rate = law.back_altitude_plan(cs, PARAMS)
        assert offset == pytest.approx(level(v), abs=1e-12)
        slope = (level(v + 1e-5) - level(v - 1e-5)) / 2e-5
        assert rate == pytest.approx(slope * -0.8, abs=1e-6)
    assert level(0.0) == ctl.back_altitude_end_m


@pytest.fixture(scope="module")
def flown():
    from tiltcli.sim.flight import fly

    cfg, scenario = load(scenario="back-transition")
    return fly(cfg, scenario)


@pytest.mark.slow
def test_flown_back_conversion_within_the_ride_limits_and_short_of_the_stall(flown):
    t = flown.tables[0]
    time_s = np.asarray(t["time_s"])
    dt = time_s[1] - time_s[0]
    u, w = np.asarray(t["u_m_s"]), np.asarray(t["w_m_s"])
    airspeed = np.asarray(t["airspeed_m_s"])
    # the angle of attack rebuilt here (Eq. 1: theta - gamma + i_w), where the bound's
    # stall constraint applies (above 5 m/s), within optimize's 0.25 deg tolerance
    alpha = np.radians(np.asarray(t["pitch_deg"])) - np.arctan2(-w, u)
    alpha += math.radians(CFG.aircraft.wing.incidence_deg)
    assert np.degrees(alpha[airspeed > 5.0]).max() <= CFG.aircraft.wing.alpha_stall_deg + 0.25
    assert np.abs(np.asarray(t["pitch_rate_deg_s"])).max() <= 5.0
    climb = np.gradient(np.asarray(t["altitude_m"]), dt)
    n_minus_1 = np.gradient(climb, dt) / CFG.aircraft.gravity_m_s2
    assert np.abs(n_minus_1).max() <= 0.3
    m = flown.metrics
    assert m["f1_at_zero_s"] == m["f2_at_zero_s"] == 0.0
    assert m["f1_saturated_s"] == m["f2_saturated_s"] == 0.0
    assert m["time_to_settled_hover_s"] == m["time_to_hover_s"]  # no swing after it
