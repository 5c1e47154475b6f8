"""The control law's pieces (tiltcli.controllers.law), each on its own.

* Feedback linearisation (paper Eq. 9-12): unsaturated and in still air, the F1, F2 the
  law allocates, fed through the plant's own equations of motion (Eq. 4), give exactly
  the vertical, forward and pitch accelerations its loops demand: hover (altitude on the
  thrust, lambda = 0) and aeroplane mode (speed on the thrust, lambda = 1).
* The handover weight is continuous and monotonic, 0 and 1 at its ends (5.3).
* The flight mode only advances in the direction of the conversion (7.3).
* Gains interpolate between the design points and hold outside them (5.2).
* The tilt loop never commands a rate beyond the limit (5.1).
* Each integrator stays within its own loop's limit, in that loop's units.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltcli.config import load
from tiltcli.controllers import law
from tiltcli.controllers.pid import pid_update
from tiltcli.physics import params as P
from tiltcli.physics import trim as trim_mod
from tiltcli.physics.dynamics import derivatives

CONFIG = load()[0]
PARAMS = P.pack(CONFIG)
KNOT_TILT, KNOT_GAINS = P.gain_table(CONFIG)
SPEED, TILT = P.schedule_table(CONFIG)
SCHED = law.ScheduleArrays(KNOT_TILT, KNOT_GAINS, SPEED, TILT)
LIMITS = (PARAMS[P.F1_MAX], PARAMS[P.F2_MAX])


def _steady_controller(state: np.ndarray) -> np.ndarray:
    """Controller state in which the rate filters already hold the state's rates (so this
    sample's filter update leaves them) and the acceleration is zero."""
    cs = np.zeros(law.N_CS)
    law.init_controller(cs, state, PARAMS)
    cs[law.CS_HDOT_F] = -state[P.W]
    cs[law.CS_Q_F] = state[P.Q]
    cs[law.CS_U_PREV] = state[P.U]
    cs[law.CS_VREF] = state[P.U]
    return cs


def _fly_one_sample(state: np.ndarray, cmd: law.Command, airspeed: float):
    cs = _steady_controller(state)
    before = cs.copy()
    gains, controls, diag = np.zeros(P.N_GAIN), np.zeros(P.N_INPUT), np.zeros(law.N_DIAG)
    law.control_step(state, airspeed, math.nan, cmd, SCHED, cs, PARAMS, gains, controls, diag)
    xdot = derivatives(state[None, :], controls[None, :], PARAMS[None, :])[0]
    return before, gains, controls, diag, xdot


def _pitch_demand(before: np.ndarray, gains: np.ndarray, state: np.ndarray, theta_cmd: float):
    qdd, _ = pid_update(
        before[law.CS_ITH],
        gains[P.KP_TH],
        gains[P.KI_TH],
        gains[P.KD_TH],
        theta_cmd - state[P.THETA],
        before[law.CS_Q_F],
        PARAMS[P.DT_CTRL],
        PARAMS[P.QDLIM],
        PARAMS[P.ILIM_TH],
        1.0,
    )
    return qdd


@settings(max_examples=40, deadline=None)
@given(
    altitude_error_m=st.floats(-20.0, 20.0),
    pitch_deg=st.floats(-3.0, 3.0),
    climb_m_s=st.floats(-2.0, 2.0),
    q_deg_s=st.floats(-2.0, 2.0),
)
def test_hover_allocation_reproduces_the_demanded_accelerations(
    altitude_error_m, pitch_deg, climb_m_s, q_deg_s
):
    state = trim_mod.trim_hover(CONFIG, 300.0).state.copy()
    state[P.THETA] = math.radians(pitch_deg)
    state[P.W] = -climb_m_s
    state[P.Q] = math.radians(q_deg_s)
    cmd = law.Command(300.0 + altitude_error_m, 0.0, 0.0, 0.0, 1.0, *LIMITS, 0, 0.0)
    airspeed = math.hypot(state[P.U], state[P.W])
    before, gains, controls, diag, xdot = _fly_one_sample(state, cmd, airspeed)
    assert diag[law.D_SATURATED] == 0.0 and diag[law.D_LAMBDA] == 0.0
    a_h = law.altitude_loop(before.copy(), gains, altitude_error_m, PARAMS)
    qdd = _pitch_demand(before, gains, state, diag[law.D_THETA_CMD])
    assert -xdot[P.W] == pytest.approx(a_h, rel=1e-9, abs=1e-9)  # vertical row of Eq. 9
    assert xdot[P.Q] == pytest.approx(qdd, rel=1e-9, abs=1e-9)  # pitch row of Eq. 9
    assert controls[P.F1] + controls[P.F2] > 0.0


@settings(max_examples=40, deadline=None)
@given(speed_error_m_s=st.floats(0.0, 3.0), dpitch_deg=st.floats(-1.0, 1.0))
def test_aeroplane_allocation_reproduces_the_demanded_accelerations(speed_error_m_s, dpitch_deg):
    v = trim_mod.zero_pitch_trim_speed(CONFIG, 300.0)
    state = trim_mod.trim_level(CONFIG, v, 300.0).state.copy()
    state[P.THETA] += math.radians(dpitch_deg)
    cmd = law.Command(300.0, 0.0, v + speed_error_m_s, 0.0, 1.0, *LIMITS, 0, 0.0)
    before, gains, _controls, diag, xdot = _fly_one_sample(state, cmd, v)
    assert diag[law.D_SATURATED] == 0.0 and diag[law.D_LAMBDA] == 1.0
    a_x = law.speed_loop(before.copy(), gains, state[P.U], cmd.speed_m_s, 1.0, 0.0, PARAMS)
    qdd = _pitch_demand(before, gains, state, diag[law.D_THETA_CMD])
    assert xdot[P.U] == pytest.approx(a_x, rel=1e-9, abs=1e-9)  # horizontal row of Eq. 9
    assert xdot[P.Q] == pytest.approx(qdd, rel=1e-9, abs=1e-9)


def test_reaction_torque_is_cancelled_while_the_nacelles_swing():
    """Tilt command away from the tilt flown: the nacelles accelerate; the pitch moment
    demand cancels the mean reaction torque (Eq. 3) of the coming sample."""
    state = trim_mod.trim_hover(CONFIG, 300.0).state.copy()
    cs = _steady_controller(state)
    cs[law.CS_TAU_C] = state[P.TAU] - math.radians(2.0)
    tau_c = cs[law.CS_TAU_C]
    gains = np.zeros(P.N_GAIN)
    law.scheduled_gains(state[P.TAU], KNOT_TILT, KNOT_GAINS, gains)
    with_swing = law.pitch_moment(cs.copy(), gains, state, 0.0, 0.0, tau_c, PARAMS)
    held = law.pitch_moment(cs.copy(), gains, state, 0.0, 0.0, state[P.TAU], PARAMS)
    dt = PARAMS[P.DT_CTRL]
    tau_dd = law.mean_tilt_acceleration(state[P.TAU], 0.0, tau_c, PARAMS, dt)
    assert tau_dd < 0.0
    assert with_swing - held == pytest.approx(PARAMS[P.J_R] * tau_dd, rel=1e-12)


@given(st.floats(-0.5, 2.0), st.floats(-0.5, 2.0))
def test_handover_weight_is_continuous_and_monotonic(tau_a, tau_b):
    lo, hi = sorted((tau_a, tau_b))
    w_lo, w_hi = law.handover_weight(lo, PARAMS), law.handover_weight(hi, PARAMS)
    assert 0.0 <= w_hi <= w_lo <= 1.0  # the weight rises as the tilt comes down
    span = PARAMS[P.HANDOVER_START] - PARAMS[P.HANDOVER_END]
    assert w_lo - w_hi <= 1.5 / span * (hi - lo) + 1e-12  # smoothstep: slope <= 1.5/span


def test_handover_weight_ends():
    assert law.handover_weight(PARAMS[P.HANDOVER_START], PARAMS) == 0.0
    assert law.handover_weight(PARAMS[P.HANDOVER_END], PARAMS) == 1.0
    assert law.back_handover_weight(PARAMS[P.BACK_V_START], PARAMS) == 1.0
    assert law.back_handover_weight(PARAMS[P.BACK_V_END], PARAMS) == 0.0


@given(st.floats(0.0, 120.0), st.floats(0.0, 120.0))
def test_back_handover_weight_is_monotonic_in_airspeed(v_a, v_b):
    lo, hi = sorted((v_a, v_b))
    assert law.back_handover_weight(lo, PARAMS) <= law.back_handover_weight(hi, PARAMS)


@given(st.lists(st.floats(0.0, math.pi / 2), min_size=2, max_size=40))
def test_mode_only_advances_in_the_direction_of_the_conversion(tilts):
    for direction, step_ok in ((1.0, lambda a, b: b >= a), (-1.0, lambda a, b: b <= a)):
        mode = law.mode_of(tilts[0], 0.0 if direction > 0 else 2.0, 0.0, PARAMS)
        for tau in tilts[1:]:
            new = law.mode_of(tau, mode, direction, PARAMS)
            assert step_ok(mode, new)
            mode = new


def test_mode_thresholds():
    heli, aero = PARAMS[P.TAU_HELI], PARAMS[P.TAU_AERO]
    assert law.mode_of(heli + 1e-6, 0.0, 0.0, PARAMS) == law.HELICOPTER
    assert law.mode_of(0.5 * (heli + aero), 0.0, 0.0, PARAMS) == law.TRANSITION
    assert law.mode_of(aero - 1e-6, 0.0, 0.0, PARAMS) == law.AEROPLANE


def test_gains_at_the_knots_are_the_knot_gains():
    out = np.zeros(P.N_GAIN)
    for tilt, gains in zip(KNOT_TILT, KNOT_GAINS, strict=True):
        law.scheduled_gains(float(tilt), KNOT_TILT, KNOT_GAINS, out)
        np.testing.assert_allclose(out, gains, rtol=1e-14, atol=0.0)
    # held outside the knots (as the end segment's blend at weight 0 or 1: to rounding)
    law.scheduled_gains(-1.0, KNOT_TILT, KNOT_GAINS, out)
    np.testing.assert_allclose(out, KNOT_GAINS[0], rtol=1e-14, atol=0.0)
    law.scheduled_gains(3.0, KNOT_TILT, KNOT_GAINS, out)
    np.testing.assert_allclose(out, KNOT_GAINS[-1], rtol=1e-14, atol=0.0)


@given(st.floats(0.0, math.pi / 2))
def test_gains_between_knots_are_the_linear_blend_of_their_neighbours(tau):
    out = np.zeros(P.N_GAIN)
    law.scheduled_gains(tau, KNOT_TILT, KNOT_GAINS, out)
    expected = [np.interp(tau, KNOT_TILT, KNOT_GAINS[:, g]) for g in range(P.N_GAIN)]
    np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-15)


@given(st.floats(0.0, 130.0), st.floats(0.0, math.pi / 2), st.floats(0.0, math.pi / 2))
def test_tilt_loop_respects_the_rate_limit_and_the_range(airspeed, tau, tau_c):
    cs = np.zeros(law.N_CS)
    cs[law.CS_TAU_C] = tau_c
    law.tilt_loop(cs, airspeed, tau, 1.0, SPEED, TILT, PARAMS)
    step = abs(cs[law.CS_TAU_C] - tau_c)
    assert step <= PARAMS[P.TAU_RATE_MAX] * PARAMS[P.DT_CTRL] + 1e-15
    assert PARAMS[P.TAU_MIN] <= cs[law.CS_TAU_C] <= PARAMS[P.TAU_MAX]
    held = np.zeros(law.N_CS)
    held[law.CS_TAU_C] = tau_c
    assert law.tilt_loop(held, airspeed, tau, 0.0, SPEED, TILT, PARAMS) == tau_c
    assert held[law.CS_TAU_C] == tau_c  # no conversion: the command holds


def test_each_integrator_is_clamped_in_its_own_units():
    """A long, large error: each integral stops at its loop's own limit."""
    state = trim_mod.trim_hover(CONFIG, 300.0).state.copy()
    cs = _steady_controller(state)
    gains = np.ones(P.N_GAIN)
    gains[[P.KP_Z, P.KD_Z, P.KP_X, P.KD_X, P.KP_TH, P.KD_TH]] = 0.0  # integral only
    big = 1e6
    for _ in range(200):
        law.altitude_loop(cs, gains, big / 1e4, PARAMS)
        law.speed_loop(cs, gains, 0.0, 1e-3, 1.0, 0.0, PARAMS)
        law.pitch_moment(cs, gains, state, 1e-3, 0.0, state[P.TAU], PARAMS)
    # the output limit is reached first (conditional integration freezes the integral
    # once the output saturates): each integral ends at or below its own limit
    assert 0.0 < cs[law.CS_IZ] <= PARAMS[P.ILIM_Z]
    assert 0.0 < cs[law.CS_IX] <= PARAMS[P.ILIM_X]
    assert 0.0 < cs[law.CS_ITH] <= PARAMS[P.ILIM_TH]
    assert PARAMS[P.ILIM_TH] == CONFIG.control.pitch_integrator_limit_rad_s2
    assert PARAMS[P.ILIM_Z] == CONFIG.control.altitude_integrator_limit_m_s2
