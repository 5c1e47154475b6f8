"""The flight control law: gain-scheduled, feedback-linearised PID (paper section 5).

One call of :func:`control_step` is one controller sample:

1. **Tilt loop** (5.1). Desired tilt from the schedule at the measured airspeed; the
   commanded tilt moves at rate K_tau (tau_desired - tau), clipped to the tilt-rate limit,
   and is sent to the nacelle servo.
2. **Gains** (5.2, 7.3). Interpolated linearly in the measured tilt between the knots
   (aeroplane set at ``aeroplane_tilt_deg``, design points, helicopter set at
   ``helicopter_tilt_deg``); static outside. The integrals hold K_I e dt, so a gain
   change never steps the output (bumpless transfer).
3. **Loops** (5.4-5.8, Eq. 6 and 10). Altitude, forward speed and pitch PIDs give the
   desired accelerations a_h, a_x and theta_ddot.
4. **Handover** (5.3). A weight lambda(tau) rises smoothly (smoothstep) from 0 at
   ``handover_start_tilt_deg`` to 1 at ``handover_end_tilt_deg``. Thrust magnitude:
   T = (1 - lambda) T_z + lambda T_x, with T_z the thrust whose vertical component gives
   a_h (Eq. 9, z row) and T_x the thrust whose horizontal component gives a_x (x row).
   Altitude passes from the thrust to the wing: the pitch command adds the angle-of-attack
   change that makes up the lift the thrust leaves (complementary by construction), to an
   attitude blended from the reference (lambda = 0) to the present pitch (lambda = 1).
   In the back-conversion the helicopter side flies speed through pitch: the pitch
   command points the thrust along the force the altitude and speed loops ask for
   (theta = atan2(vertical, horizontal) - tau), with the aeroplane speed gains.
5. **Pitch moment** (Eq. 9, theta row): M_T = J theta_ddot - M_L + J_r tau_ddot, the last
   term cancelling the nacelle reaction torque of Eq. 3.
6. **Allocation** (Eq. 11-12, corrected): see :mod:`tiltcli.controllers.allocation`.

Because every blend is continuous in tilt and the integrators carry over, the mode
switches of 7.3 cause no thrust step (the discontinuity of 7.5/7.7 is removed).

**The back-conversion's braking (issue 29).** ``tiltcli optimize --direction back
--ride`` (corridor and ride limits, 160/240 intervals: 49.29/49.05 s) shows how the
minimum-time conversion brakes: wing-borne, thrust zero, nacelles up along the corridor's
velocity table to 55 m/s (0.6 m/s^2, drag only: nothing else brakes while the nacelles are
below vertical); then the wing taken to its stall angle of attack (14 deg, pitch 11-12) with
the nacelles at 97.5 deg and the thrust aft (2-3.4 m/s^2 from 47 m/s down); it uses the
altitude band as an energy store (down 5 m early, up 10 m by the end). In level flight
(``tiltcli corridor --direction back``'s steady estimate) the braking at the stall pitch
is steep in the margin: pitch capped at 10.9 / 10.6 / 10.0 deg gives 49.1 / 51.5 / 54.2 s,
because the stall blend adds drag in its last degree. The law flies the same phases:

* the plan (:func:`back_reference`) asks what is available at the state flown
  (:func:`braking_available`: the drag, or braking at :func:`best_braking_pitch`), the
  configured schedule only a limit above it;
* rotor-borne, the pitch is the attitude at which the thrust that holds the altitude gives
  the planned deceleration (:func:`back_pitch_attitude`, feedback linearisation of Eq. 9's
  two rows in theta), no higher than the best braking pitch: the soft maximum, over the
  pitch range, of the braking in level flight with the thrust keeping a share of the
  weight. From 55 m/s that is 0-3 deg of pitch with the thrust aft (the wing at its stall
  would lift over the weight there), from 52 m/s the stall pitch, as the optimum flies;
  the tilt schedule takes the nacelles to 97.5 deg from 54.5 m/s (the corridor's bound);
* an altitude plan (:func:`back_altitude_plan`): 2 m down before the lift peak, whose
  crossing (over-lift, the thrust at its floor) climbs 4-6 m, then held at +2 m, so the
  climb's energy is kept and the final braking does not sink (a sink raises the angle of
  attack past the stall);
* the rotor-borne pitch loop at back_pitch_bandwidth_scale its bandwidth and damping, its
  error clipped to back_pitch_rate_max_deg_s kd / kp;
* its Eq. 1 evaluated at the filtered climb and pitch rates (flown on the UKF's estimate,
  their noise reached the thrust through the steep drag, lift and moment near the stall).

Measured (shipped config, calm air; the bound 49.12 s): time to hover 59.80 s (drag only)
-> 57.78 s (the stall pitch once the wing there lifts under the weight) -> 56.88 s
(1.158x; the best braking pitch and the altitude plan), the wing's angle of attack at most
13.85 deg above 5 m/s, altitude 3.04 m, pitch -1.04..10.58 deg, pitch rate at most
3.6 deg/s, largest thrust step 0.25 %, neither group at zero or at its limit. On the
UKF's estimate (sensor seed 0): 56.35 s, altitude 4.20 m, largest thrust step 1.03 % (the
1 % claim still fails; 3.4 % before the filtered rates and the soft maximum). Against
the optimum (``tiltcli optimize --direction back --ride``, 160 intervals, 49.29 s, phase
by phase from the start of the conversion): 70-55 m/s 27.8 s against 23.9 (the optimum
sinks 5 m while the nacelles' rate sets the pace, then climbs 10 m where only drag
brakes: 98 J/kg the drag need not take; the law's thrust, tilted forward there, climbs
without braking), the lift peak 55-45 m/s 10.9 s against 9.8, 45-0.5 m/s 18.8 s against
16.0 (the optimum climbs 7 m while it brakes, which lets it fly 12 deg of pitch at 14 deg
of angle of attack; the law flies the stall pitch in level flight, 10.5 deg).

The paper variant (``--model paper``): its back design points at 66 m/s / 60 deg and
72 m/s / 0 deg are unstable (spectral radius 1.0014, 1.0017), before this law and after
(they are wing-borne, lambda = 1, where the pitch command is the altitude-through-wing
one, unchanged). The mode lives in pitch, climb rate and pitch rate (participation 34 /
27 / 24 %). The back-conversion keeps altitude through pitch in either structure, and
that loop leans on the wing's damping of the flight path (dL/dalpha gamma: a sink raises
the angle of attack and the lift); the paper's zero-flight-path angle of attack takes it
away (alpha = theta, the lift independent of w), so only the altitude loop's kd damps the
heave, through the lagging pitch loop. The forward points fly the paper's structure
(altitude through the speed demand) and stay stable.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from tiltcli._runtime.jit import hot
from tiltcli.controllers.allocation import allocate
from tiltcli.controllers.pid import filter_rate, pid_update
from tiltcli.physics import params as P
from tiltcli.physics.atmosphere import density_scalar
from tiltcli.physics.dynamics import tilt_acceleration
from tiltcli.physics.fused import aero_forces_rho, aero_forces_trig, state_trig
from tiltcli.physics.propulsion import lever_arms_trig, thrust_line

# controller state
(
    CS_IZ,
    CS_IX,
    CS_ITH,
    CS_HDOT_F,
    CS_ACC_F,
    CS_Q_F,
    CS_U_PREV,
    CS_TAU_C,
    CS_MODE,
    CS_SAT_S,
    CS_VREF,
    CS_AREF,
    CS_BOOST,
    CS_BOOST_DOT_F,
    CS_BACK_ON,
) = range(15)
N_CS = 15

# control structures (control.structure)
ALTITUDE_THROUGH_PITCH, PAPER_STRUCTURE = 0, 1

# modes and diagnostics (plain constants in their own module, re-exported here)
from tiltcli.controllers.layout import (  # noqa: E402, F401
    AEROPLANE,
    BROKEN_ALTITUDE,
    BROKEN_PITCH,
    BROKEN_SPEED,
    BROKEN_TILT,
    D_ALTITUDE_OUT,
    D_LAMBDA,
    D_MODE,
    D_PITCH_OUT,
    D_SATURATED,
    D_SPEED_OUT,
    D_TAU_DES,
    D_THETA_CMD,
    D_TILT_OUT,
    HELICOPTER,
    MODE_NAMES,
    N_DIAG,
    TRANSITION,
)


@hot
def interp_clamped(x: float, xs: np.ndarray, ys: np.ndarray) -> float:
    """Piecewise-linear interpolation, held constant outside ``xs`` (ascending)."""
    n = xs.shape[0]
    if x <= xs[0]:
        return ys[0]
    if x >= xs[n - 1]:
        return ys[n - 1]
    i = 1
    while xs[i] < x:
        i += 1
    f = (x - xs[i - 1]) / (xs[i] - xs[i - 1])
    return ys[i - 1] + f * (ys[i] - ys[i - 1])


@hot
def scheduled_gains(
    tau: float, knot_tilt: np.ndarray, knot_gains: np.ndarray, out: np.ndarray
) -> None:
    """Gains at tilt ``tau`` [rad], linear between knots (paper 5.2), into ``out`` [9]:
    the segment is found once and all gains blended with the same weight."""
    n = knot_tilt.shape[0]
    if tau <= knot_tilt[0]:
        i, f = 1, 0.0
    elif tau >= knot_tilt[n - 1]:
        i, f = n - 1, 1.0
    else:
        i = 1
        while knot_tilt[i] < tau:
            i += 1
        f = (tau - knot_tilt[i - 1]) / (knot_tilt[i] - knot_tilt[i - 1])
    for g in range(out.shape[0]):
        out[g] = knot_gains[i - 1, g] + f * (knot_gains[i, g] - knot_gains[i - 1, g])


@hot
def handover_weight(tau: float, p: np.ndarray) -> float:
    """lambda(tau): 0 = altitude on thrust (helicopter), 1 = speed on thrust (aeroplane)."""
    s = (p[P.HANDOVER_START] - tau) / (p[P.HANDOVER_START] - p[P.HANDOVER_END])
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


@hot
def back_handover_weight(airspeed: float, p: np.ndarray) -> float:
    """lambda of the back-conversion: 1 above back_handover_start_speed_m_s, 0 below
    back_handover_end_speed_m_s (smoothstep between)."""
    s = (airspeed - p[P.BACK_V_END]) / (p[P.BACK_V_START] - p[P.BACK_V_END])
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


@hot
def mode_of(tau: float, previous: float, direction: float, p: np.ndarray) -> float:
    """Flight mode from the measured tilt (7.3); it only advances in the direction of the
    conversion (forward: helicopter -> transition -> aeroplane), so servo ripple at a
    threshold cannot toggle it."""
    if tau >= p[P.TAU_HELI]:
        m = HELICOPTER
    elif tau <= p[P.TAU_AERO]:
        m = AEROPLANE
    else:
        m = TRANSITION
    if direction > 0.5:
        return max(float(m), previous)
    if direction < -0.5:
        return min(float(m), previous)
    return float(m)


@hot
def mean_tilt_acceleration(
    tau: float, tau_dot: float, tau_cmd: float, p: np.ndarray, dt: float
) -> float:
    """Mean tau_ddot over the coming control sample with the command held: one RK4 step of
    the servo alone, (tau_dot(t + dt) - tau_dot(t)) / dt. The thrust is held over the
    sample, so this is the reaction torque (Eq. 3) it can cancel."""
    k1v = tilt_acceleration(tau, tau_dot, tau_cmd, p)
    k1x = tau_dot
    k2v = tilt_acceleration(tau + 0.5 * dt * k1x, tau_dot + 0.5 * dt * k1v, tau_cmd, p)
    k2x = tau_dot + 0.5 * dt * k1v
    k3v = tilt_acceleration(tau + 0.5 * dt * k2x, tau_dot + 0.5 * dt * k2v, tau_cmd, p)
    k3x = tau_dot + 0.5 * dt * k2v
    k4v = tilt_acceleration(tau + dt * k3x, tau_dot + dt * k3v, tau_cmd, p)
    return (k1v + 2.0 * k2v + 2.0 * k3v + k4v) / 6.0


@hot
def lift_slope(qbar_s: float, p: np.ndarray) -> float:
    """d(lift)/d(alpha) [N/rad] of wing plus tail in attached flow."""
    return qbar_s * (
        p[P.S_W] * p[P.CLA_W] + p[P.S_T] * p[P.ETA_T] * p[P.CLA_T] * (1.0 - p[P.DOWNWASH])
    )


@hot
def init_controller(cs: np.ndarray, state: np.ndarray, p: np.ndarray) -> None:
    """Controller state at the start of a run: integrators and filters at zero, the tilt
    command at the tilt flown, the mode (7.3) from it."""
    for i in range(N_CS):
        cs[i] = 0.0
    tau0 = state[P.TAU]
    cs[CS_TAU_C] = tau0
    cs[CS_U_PREV] = state[P.U]
    cs[CS_MODE] = mode_of(tau0, 0.0 if tau0 >= p[P.TAU_HELI] else 2.0, 0.0, p)


@hot
def tracked_speed(cs: np.ndarray, diag: np.ndarray, conversion: float, speed_ref: float) -> float:
    """The speed reference the loop tracks (recorded as speed_ref_m_s): the reference
    model's during the forward conversion once the handover has begun, the planned
    deceleration's during the back-conversion."""
    if conversion < 0.0 and cs[CS_BACK_ON] > 0.0:
        return cs[CS_VREF]
    return cs[CS_VREF] if conversion > 0.0 and diag[D_LAMBDA] > 0.0 else speed_ref


@hot
def planned_deceleration(v_ref: float, p: np.ndarray) -> float:
    """The back-conversion's planned deceleration [m/s^2, positive] at reference speed
    ``v_ref`` [m/s]: ``back_wingborne_deceleration_m_s2`` above
    ``back_wingborne_speed_m_s`` (nacelles below vertical, the wing carrying the weight:
    only drag can brake), ``back_deceleration_m_s2`` below
    ``back_full_deceleration_speed_m_s`` (nacelles past vertical, thrust aft), smoothstep
    between; capped by sqrt(j v_ref) so it runs out at constant jerk j / 2
    (j = ``back_jerk_m_s3``, the jerk limit of :func:`back_reference`, which then tracks
    the cap exactly: the plan reaches 0 with its acceleration) as it reaches hover."""
    s = (p[P.BACK_V_WB] - v_ref) / (p[P.BACK_V_WB] - p[P.BACK_V_FULL])
    s = min(max(s, 0.0), 1.0)
    s = s * s * (3.0 - 2.0 * s)
    a = p[P.BACK_DECEL_WB] + s * (p[P.BACK_DECEL] - p[P.BACK_DECEL_WB])
    return min(a, math.sqrt(p[P.BACK_JERK] * max(v_ref, 0.0)))


@hot
def thrust_margin(cmd: Command, p: np.ndarray) -> float:
    """The share of the thrust margin over the weight the groups are known to have left:
    (F1 + F2 - W) / (F1_max + F2_max - W) with F1, F2 the command's known thrust limits
    (``f1_rated_n``: the engines left, not the power they give at the present speed,
    which in wing-borne flight is below the weight by design), in [0, 1]; 1 with every
    engine (an engine failure, once detected, lowers it). The
    back-conversion scales its planned deceleration and its tilt past vertical by it: the
    aft thrust and the pitch it needs come out of that margin."""
    weight = p[P.MASS] * p[P.GRAV]
    full = p[P.F1_MAX] + p[P.F2_MAX] - weight
    f1 = cmd.f1_max_n if math.isnan(cmd.f1_rated_n) else cmd.f1_rated_n
    f2 = cmd.f2_max_n if math.isnan(cmd.f2_rated_n) else cmd.f2_rated_n
    left = f1 + f2 - weight
    return min(max(left / full, 0.0), 1.0) if full > 0.0 else 1.0


@hot
def back_reference(
    cs: np.ndarray, u: float, p: np.ndarray, scale: float = 1.0, available: float = math.inf
) -> None:
    """Advance the back-conversion's planned speed profile by one sample: started at the
    measured speed with zero acceleration, its acceleration ``cs[CS_AREF]`` moves towards
    -min(:func:`planned_deceleration`, ``available``) at no more than the jerk
    ``back_jerk_m_s3``, its speed ``cs[CS_VREF]`` integrates it, is held within
    back_speed_error_max_m_s below the measured speed ``u`` and stops at 0 (hover).
    ``scale``: the deceleration's share flown (:func:`thrust_margin`); ``available``
    [m/s^2]: back_deceleration_share of :func:`braking_available` at the state flown."""
    dt = p[P.DT_CTRL]
    if cs[CS_BACK_ON] <= 0.0:
        cs[CS_BACK_ON] = 1.0
        cs[CS_VREF] = u
        cs[CS_AREF] = 0.0
    step = p[P.BACK_JERK] * dt
    target = -scale * min(planned_deceleration(cs[CS_VREF], p), available)
    cs[CS_AREF] += min(max(target - cs[CS_AREF], -step), step)
    cs[CS_VREF] += cs[CS_AREF] * dt
    # the plan waits for an aircraft that cannot keep up: never more than the clipped
    # error ahead, so its deceleration stays fed forward
    cs[CS_VREF] = max(cs[CS_VREF], u - p[P.BACK_EMAX])
    if cs[CS_VREF] <= 0.0:
        cs[CS_VREF] = 0.0
        cs[CS_AREF] = 0.0


@hot
def back_altitude_plan(cs: np.ndarray, p: np.ndarray) -> tuple[float, float]:
    """(offset [m], its rate [m/s]): the back-conversion's altitude plan above the
    commanded altitude, as a function of the planned speed ``cs[CS_VREF]`` (0 until the
    plan starts): back_altitude_dip_m, then back_altitude_end_m, each reached by a
    smoothstep as the planned speed falls from back_dip_speed_m_s, back_end_speed_m_s by
    BACK_PLAN_SPAN_M_S; the rate is the plan's slope times its acceleration
    ``cs[CS_AREF]``. The altitude band as an energy store (issue 29): the crossing of
    the wing's lift peak onto the stall attitude (50-45 m/s) lifts more than the weight
    with the thrust at its floor and climbs about 6 m whatever the altitude loop asks;
    the plan sinks before it and holds what the crossing climbs to after it, so the
    climb's energy (g dh a kilogram the braking need not take) is kept, not given back
    in a sink that would also raise the wing's angle of attack past its stall."""
    if cs[CS_BACK_ON] <= 0.0:
        return 0.0, 0.0
    v = cs[CS_VREF]
    offset, slope, level = 0.0, 0.0, 0.0
    for v0, target in ((p[P.BACK_V_DIP], p[P.BACK_DIP]), (p[P.BACK_V_END_ALT], p[P.BACK_END])):
        x = min(max((v0 - v) / BACK_PLAN_SPAN_M_S, 0.0), 1.0)
        offset += (target - level) * x * x * (3.0 - 2.0 * x)
        slope -= (target - level) * 6.0 * x * (1.0 - x) / BACK_PLAN_SPAN_M_S
        level = target
    return offset, slope * cs[CS_AREF]


#: the speed span [m/s] of each step of :func:`back_altitude_plan`
BACK_PLAN_SPAN_M_S = 5.0


class ScheduleArrays(NamedTuple):
    """The law's tables, shared by every run of a batch.

    knot_tilt [rad] ascending and knot_gains [n_knots, 9]: the gain schedule (5.2, 7.3);
    speed [m/s] and tilt [rad]: the tilt schedule drawn from the corridor (5.1)."""

    knot_tilt: np.ndarray
    knot_gains: np.ndarray
    speed: np.ndarray
    tilt: np.ndarray


class Command(NamedTuple):
    """The references of one sample (Eq. 6): h_d [m], theta_d [rad], xdot_d [m/s]; the
    conversion flag (0 tilt held, +1 forward, -1 back); altitude_hold (1 normally; 0
    flies pitch attitude in aeroplane mode, the pitch step of 6.1); the thrust each group
    is known to be able to give [N] (its maximum, less a failed engine once the failure
    is detected, and no more than its engines' power gives at the state flown), the
    limits the allocation works within; ``f1_rated_n``, ``f2_rated_n`` the groups'
    thrust limits less a failed engine, without the power limit (NaN: the same as the
    limits; :func:`thrust_margin` reads them); ``broken_loop`` (a
    :data:`tiltcli.controllers.layout.LOOP_CODES` value, 0 in flight) breaks that loop at
    its controller output, ``broken_value`` taking its place downstream (loop margins)."""

    altitude_m: float
    pitch_rad: float
    speed_m_s: float
    conversion: float
    altitude_hold: float
    f1_max_n: float
    f2_max_n: float
    broken_loop: int = 0
    broken_value: float = 0.0
    f1_rated_n: float = math.nan
    f2_rated_n: float = math.nan


@hot
def tilt_loop(
    cs: np.ndarray,
    airspeed: float,
    tau: float,
    conversion: float,
    sched_speed: np.ndarray,
    sched_tilt: np.ndarray,
    p: np.ndarray,
    aft_scale: float = 1.0,
    rate_scale: float = 1.0,
) -> float:
    """Tilt loop (5.1): desired tilt from the schedule at the measured airspeed; the
    command moves at rate K_tau (tau_desired - tau), clipped to the tilt-rate limit and the
    tilt range (``cs[CS_TAU_C]`` updated). Returns tau_desired [rad] (the held command when
    no conversion is active). ``aft_scale``: the part of a desired tilt past 90 deg kept
    (:func:`thrust_margin` in the back-conversion). ``tau`` is the tilt fed back:
    :func:`control_step_shared` passes tau + T tau_dot (T = ``tilt_rate_feedback_s``).
    ``rate_scale``: the share of the tilt-rate limit allowed (:func:`tilt_rate_share`)."""
    if conversion == 0.0:
        return cs[CS_TAU_C]
    tau_des = interp_clamped(airspeed, sched_speed, sched_tilt)
    if tau_des > 0.5 * math.pi:
        tau_des = 0.5 * math.pi + aft_scale * (tau_des - 0.5 * math.pi)
    rate = p[P.K_TAU] * (tau_des - tau)
    rate_max = rate_scale * p[P.TAU_RATE_MAX]
    rate = min(max(rate, -rate_max), rate_max)
    cs[CS_TAU_C] = min(max(cs[CS_TAU_C] + rate * p[P.DT_CTRL], p[P.TAU_MIN]), p[P.TAU_MAX])
    return tau_des


@hot
def tilt_rate_share(controls: np.ndarray, cmd: Command, p: np.ndarray) -> float:
    """The forward conversion's share of the tilt-rate limit, in [0, 1]: 1 while the
    thrust of the last sample (``controls``, before this sample writes it) is below
    ``tilt_slow_thrust_ratio`` of its group's present limit (thrust or power), falling
    linearly to 0 at the limit. Tilting down moves thrust from the vertical to the
    horizontal, so the thrust the altitude needs rises with it until the wing takes over;
    holding the tilt a moment where the engines run out lets the speed (and the lift)
    catch up instead of clipping the thrust. 1 in the back-conversion and with the ratio
    set to 1."""
    start = p[P.TILT_GOV]
    if cmd.conversion <= 0.0 or start >= 1.0 or cmd.f1_max_n <= 0.0 or cmd.f2_max_n <= 0.0:
        return 1.0
    ratio = max(controls[P.F1] / cmd.f1_max_n, controls[P.F2] / cmd.f2_max_n)
    return min(max((1.0 - ratio) / (1.0 - start), 0.0), 1.0)


@hot
def filter_measured_rates(
    cs: np.ndarray, meas: np.ndarray, accel_meas: float, p: np.ndarray
) -> None:
    """Filtered climb rate, pitch rate and forward acceleration (derivative on
    measurement). ``accel_meas`` NaN: the acceleration is differenced from the measured
    speed over the last sample."""
    dt = p[P.DT_CTRL]
    u = meas[P.U]
    cs[CS_HDOT_F] = filter_rate(cs[CS_HDOT_F], -meas[P.W], dt, p[P.DFILT])
    cs[CS_Q_F] = filter_rate(cs[CS_Q_F], meas[P.Q], dt, p[P.DFILT])
    accel = (u - cs[CS_U_PREV]) / dt if math.isnan(accel_meas) else accel_meas
    cs[CS_U_PREV] = u
    cs[CS_ACC_F] = filter_rate(cs[CS_ACC_F], accel, dt, max(p[P.DFILT], 2.0 * dt))


@hot
def altitude_loop(
    cs: np.ndarray, gains: np.ndarray, error_m: float, p: np.ndarray, rate_ref: float = 0.0
) -> float:
    """Altitude PID (Eq. 10, z row): desired vertical acceleration a_h [m/s^2], up;
    ``rate_ref`` [m/s] the reference's climb rate (the derivative then on the error)."""
    a_h, cs[CS_IZ] = pid_update(
        cs[CS_IZ],
        gains[P.KP_Z],
        gains[P.KI_Z],
        gains[P.KD_Z],
        error_m,
        cs[CS_HDOT_F] - rate_ref,
        p[P.DT_CTRL],
        p[P.ALIM],
        p[P.ILIM_Z],
        1.0,
    )
    return a_h


@hot
def speed_loop(
    cs: np.ndarray,
    gains: np.ndarray,
    u: float,
    speed_ref: float,
    lam: float,
    conversion: float,
    p: np.ndarray,
    boost: float = 0.0,
    decel_scale: float = 1.0,
    available: float = math.inf,
) -> float:
    """Forward-speed PID (Eq. 10, x row, in the error-derivative form of 5.8): desired
    forward acceleration a_x [m/s^2]. Integrates only as far as the handover weight makes
    it active (all the time in the back-conversion). ``boost`` [m/s]: the paper
    structure's altitude term of the speed demand (:func:`altitude_speed_boost`), added to
    the error and, through its filtered rate ``cs[CS_BOOST_DOT_F]``, to the error's
    derivative (Eq. 10 on the error, not on the measurement).

    Forward conversion: the loop engages on a reference model started at the measured
    speed and acceleration, settling critically damped on xdot_d; its acceleration is fed
    forward, so engagement neither brakes nor overshoots. Back-conversion: the back gains,
    the error clipped so a reference running ahead of the aircraft does not make it flare;
    the plan (:func:`back_reference`) asks at most ``available`` [m/s^2]
    (:func:`braking_available`).
    """
    dt = p[P.DT_CTRL]
    speed_active = 1.0 if conversion < 0.0 else lam
    kp_x, ki_x, kd_x = gains[P.KP_X], gains[P.KI_X], gains[P.KD_X]
    speed_error = speed_ref - u
    accel_ff = 0.0
    if conversion > 0.0 and p[P.VREF_WN] > 0.0:
        if lam <= 0.0:
            cs[CS_VREF] = u
            cs[CS_AREF] = cs[CS_ACC_F]
        else:
            wn = p[P.VREF_WN]
            jerk = wn * wn * (speed_ref - cs[CS_VREF]) - 2.0 * wn * cs[CS_AREF]
            cs[CS_AREF] += jerk * dt
            cs[CS_VREF] += cs[CS_AREF] * dt
        speed_error = cs[CS_VREF] - u
        accel_ff = cs[CS_AREF]
    if conversion < 0.0:
        kp_x, ki_x, kd_x = p[P.BACK_KP_X], p[P.BACK_KI_X], p[P.BACK_KD_X]
        back_reference(cs, u, p, decel_scale, available)
        speed_error = min(max(cs[CS_VREF] - u, -p[P.BACK_EMAX]), p[P.BACK_EMAX])
        accel_ff = cs[CS_AREF]
    error_rate = 0.0
    if p[P.STRUCTURE] == PAPER_STRUCTURE and conversion >= 0.0:
        speed_error += boost
        error_rate = cs[CS_BOOST_DOT_F]
    a_x, cs[CS_IX] = pid_update(
        cs[CS_IX],
        kp_x,
        ki_x,
        kd_x,
        speed_error,
        cs[CS_ACC_F] - accel_ff - error_rate,
        dt,
        p[P.ALIM],
        p[P.ILIM_X],
        speed_active,
    )
    return a_x + accel_ff


@hot
def paper_structure(cmd: Command, p: np.ndarray) -> bool:
    """Whether this sample flies the paper's structure (control.structure = "paper"):
    hover, the forward conversion and aeroplane flight. The back-conversion is tiltcli's
    own law (the paper flies none) and keeps altitude through pitch in either structure."""
    return p[P.STRUCTURE] == PAPER_STRUCTURE and cmd.conversion >= 0.0


@hot
def altitude_speed_boost(
    cs: np.ndarray, a_h: float, airspeed: float, lift_n: float, lam: float, p: np.ndarray
) -> float:
    """The paper structure's altitude term of the speed demand (5.3), in m/s:

        V_d = V_ref + m a_h / (dL/dV)

    In aeroplane mode the wing carries the weight and its lift grows with speed (5.3:
    "lift ... directly proportional to the aircraft's velocity"), so the altitude loop's
    vertical demand a_h (Eq. 10, z row) becomes a speed demand: at the present angle of
    attack L = 1/2 rho V^2 S C_L, so dL/dV = 2 L / V, and the extra lift m a_h needs the
    extra speed m a_h V / (2 L). The paper is silent on three points, chosen here: the lift
    is the level-flight lift at the present pitch (the flight-path part of alpha left out,
    as the altitude-through-pitch structure does), dL/dV is floored at 2 W / V_max-ish
    scale by requiring L > 0.2 W (below, the wing cannot be asked: no boost), and the
    term is weighted by the handover weight lambda, so it enters as the speed loop does.
    Its rate is filtered (derivative_filter_s) into ``cs[CS_BOOST_DOT_F]`` for the error
    derivative of Eq. 10; ``cs[CS_BOOST]`` holds the last value.
    """
    weight = p[P.MASS] * p[P.GRAV]
    boost = 0.0
    if lam > 0.0 and airspeed > 1.0 and lift_n > 0.2 * weight:
        boost = p[P.MASS] * a_h * airspeed / (2.0 * lift_n)
        boost = lam * min(max(boost, -p[P.BOOST_LIM]), p[P.BOOST_LIM])
    dt = p[P.DT_CTRL]
    rate = (boost - cs[CS_BOOST]) / dt
    cs[CS_BOOST] = boost
    cs[CS_BOOST_DOT_F] = filter_rate(cs[CS_BOOST_DOT_F], rate, dt, p[P.DFILT])
    return boost


@hot(inline=True)
def _aero(
    meas: np.ndarray,
    w: float,
    rho: float,
    trig: tuple[float, float, float, float, float, float],
    p: np.ndarray,
) -> tuple[float, float, float, float, float]:
    """Eq. 1 at the measured attitude, pitch rate and forward speed with vertical speed
    ``w`` [m/s] (no wind knowledge), the attitude's sines and cosines ``trig`` shared."""
    return aero_forces_trig(
        meas[P.THETA], trig[0], trig[1], meas[P.Q], meas[P.U], w, rho, trig[4], trig[5], p
    )


@hot
def row_lift(
    meas: np.ndarray,
    lam: float,
    back: bool,
    hdot_filtered: float,
    fza: float,
    rho: float,
    trig: tuple[float, float, float, float, float, float],
    p: np.ndarray,
) -> float:
    """F_LZ for the vertical row of Eq. 9: the lift at the measured state ``fza``, except
    while the vertical row counts (lambda < 1, and always in the back-conversion), when it
    is evaluated with the filtered climb rate the altitude loop uses: late in the handover
    the row is divided by sin(theta + tau) ~ 0.1, and the lift's dependence on the flight
    path would pass noise on w ten times over into the thrust. ``trig``: see
    :func:`tiltcli.physics.fused.state_trig`."""
    if lam < 1.0 or back:
        return _aero(meas, -hdot_filtered, rho, trig, p)[1]
    return fza


@hot
def thrust_demand(
    a_h: float, a_x: float, lam: float, fxa: float, fza_z: float, phi: tuple, p: np.ndarray
) -> float:
    """Thrust magnitude along the thrust line from Eq. 9 (4 with the error dynamics):

    vertical row  -T sin(phi) + F_LZ + W = -m a_h   ->  T_z = (W + m a_h + F_LZ) / sin(phi)
    horizontal row T cos(phi) + F_LX = m a_x        ->  T_x = (m a_x - F_LX) / cos(phi)

    with phi = theta + tau, blended T = (1 - lambda) T_z + lambda T_x (5.3) and floored at
    0 (assumption 3). ``fxa``: the aerodynamic force of Eq. 1 at the measured state (no
    wind knowledge); ``fza_z`` the vertical row's lift (:func:`row_lift`); ``phi``: (sin
    phi, cos phi) of the measured state (:func:`tiltcli.physics.propulsion.thrust_line`).
    """
    m = p[P.MASS]
    weight = m * p[P.GRAV]
    sphi = max(phi[0], 0.05)
    cphi = max(phi[1], 0.05)
    thrust_z = (weight + m * a_h + fza_z) / sphi
    thrust_x = (m * a_x - fxa) / cphi
    thrust = (1.0 - lam) * thrust_z + lam * thrust_x
    return max(thrust, 0.0)


@hot
def back_thrust_demand(
    a_h: float, a_x: float, lam: float, fxa: float, fza_z: float, phi: tuple, p: np.ndarray
) -> float:
    """Back-conversion thrust magnitude: the thrust along the line phi = theta + tau
    (past 90 deg: aft of vertical) that best meets both rows of Eq. 9, weighted by the
    handover weight lambda (1 the horizontal row, 0 the vertical row)::

        X = m a_x - F_LX,   Z = W + m a_h + F_LZ
        T = argmin lam (T cos phi - X)^2 + (1 - lam) (T sin phi - Z)^2
          = (lam X cos phi + (1 - lam) Z sin phi) / (lam cos^2 phi + (1 - lam) sin^2 phi)

    lambda = 1 and 0 give the rows of :func:`thrust_demand` alone; between, the blend
    stays well conditioned where the nacelles pass vertical (cos phi -> 0). The vertical
    row carries the lift at the measured state (:func:`row_lift`), so as the wing unloads
    with the speed the thrust rises in the same sample (the handover's feed-forward), the
    altitude loop only trimming what the model misses. Floored at 0 (assumption 3)."""
    m = p[P.MASS]
    s, c = phi
    x_row = m * a_x - fxa
    z_row = m * p[P.GRAV] + m * a_h + fza_z
    den = max(lam * c * c + (1.0 - lam) * s * s, 0.0025)
    return max((lam * x_row * c + (1.0 - lam) * z_row * s) / den, 0.0)


@hot
def stall_pitch(p: np.ndarray) -> float:
    """The highest pitch attitude [rad] the back-conversion brakes at: in level flight
    the wing's angle of attack alpha_w = theta + i_w (Eq. 1) back_stall_margin_deg short of
    its stall, and no higher than back_pitch_max_deg. Level, not the measured flight path
    gamma: following alpha_w itself (theta = alpha - i_w + gamma) took away the wing's
    damping of the flight path (a climb raises the attitude and the lift with it): the
    altitude deviation rose from 3.2 to 6.1 m and the conversion took 0.5 s longer. The
    margin covers the slow sink of the braking instead (0.2-0.4 m/s at 10-40 m/s: up to
    1 deg of angle of attack near 10 m/s, where the wing carries little)."""
    return min(p[P.ASTALL_W] - p[P.BACK_STALL_MARGIN] - p[P.INC_W], p[P.BACK_PITCH_MAX])


@hot
def braking_force(
    theta: float,
    meas: np.ndarray,
    a_h: float,
    rho: float,
    p: np.ndarray,
    w: float = math.nan,
    q: float = math.nan,
) -> tuple[float, float]:
    """(F_x [N], T [N]) at pitch attitude ``theta`` [rad], the measured velocity, pitch
    rate and tilt kept (no wind knowledge): T the thrust whose vertical component, with the
    aerodynamic force of Eq. 1 at that attitude, gives the vertical acceleration ``a_h``
    (Eq. 9, z row: T sin phi = W + m a_h + F_LZ, phi = theta + tau), and F_x = T cos phi +
    F_LX the horizontal force it leaves (Eq. 9, x row; negative: braking). T < 0 where the
    wing alone lifts more than the row asks. ``w``, ``q``: the vertical speed [m/s] and
    pitch rate [rad/s] used instead of the measured ones (NaN: the measured)."""
    w = meas[P.W] if math.isnan(w) else w
    q = meas[P.Q] if math.isnan(q) else q
    fxa, fza, _, _, _ = aero_forces_rho(theta, q, meas[P.U], w, rho, p)
    phi = theta + meas[P.TAU]
    thrust = (p[P.MASS] * (p[P.GRAV] + a_h) + fza) / max(math.sin(phi), 0.05)
    return thrust * math.cos(phi) + fxa, thrust


@hot
def braking_available(fxa: float, fx_best: float, p: np.ndarray) -> float:
    """The deceleration [m/s^2] the back-conversion can fly in level flight from the state
    measured, times back_deceleration_share: the larger of braking at the best braking
    pitch (``fx_best`` [N], :func:`best_braking_pitch`: the thrust holding the altitude,
    aft of vertical once the nacelles are past it; NaN where no attitude leaves the thrust
    its share) and the drag at the present attitude ``fxa`` [N] (Eq. 1) with no thrust
    (the wing-borne phase)."""
    decel = -fxa
    if not math.isnan(fx_best):
        decel = max(decel, -fx_best)
    return p[P.BACK_DECEL_SHARE] * decel / p[P.MASS]


@hot
def best_braking_pitch(
    meas: np.ndarray, rho: float, p: np.ndarray, q: float = math.nan
) -> tuple[float, float]:
    """(theta [rad], F_x [N]): the attitude in back_pitch_min_deg .. :func:`stall_pitch`
    that brakes hardest in level flight (:func:`braking_force` with a_h = 0) while the
    thrust holding the altitude keeps a share of the weight (so it can still move the
    aircraft both ways), and the braking force there; (NaN, NaN) where no attitude leaves
    the thrust that share (the wing carries the weight). ``q`` [rad/s]: the pitch rate
    used (NaN: the measured).

    A soft maximum over a grid of BRAKE_GRID_RAD from the stall pitch down: each attitude
    scored by its F_x plus BRAKE_SHORT_COST W times one less a smoothstep of its thrust
    from BRAKE_THRUST_MIN W up over as much again (0 where the thrust is ample), weighted
    by exp(-(score - least score) / (BRAKE_SOFT W)); theta and F_x are the weighted means.
    Where two attitudes brake about alike (54-48 m/s: low pitch with the thrust aft, or
    the wing near its stall, with over-lift between them) the attitude moves from one to
    the other as their braking changes with the speed, continuously (an arg max jumps
    7 deg in one sample: a 5 % thrust step through the pitch loop). The minimum-time
    conversion flies the same two: 1-3 deg of pitch with the thrust aft from 55 m/s,
    then the stall attitude from 48 m/s (issue 29)."""
    theta_s = stall_pitch(p)
    weight = p[P.MASS] * p[P.GRAV]
    temperature = BRAKE_SOFT * weight
    n = int((theta_s - p[P.BACK_PITCH_MIN]) / BRAKE_GRID_RAD) + 1
    # one pass, the weights kept relative to the best score so far (an online soft max)
    best, total, theta_sum, fx_sum = math.inf, 0.0, 0.0, 0.0
    for i in range(n):
        theta = theta_s - i * BRAKE_GRID_RAD
        # decided level, as the stall pitch is: a climb out of the lift peak's over-lift
        # must not lower the angle of attack the choice sees
        fx, thrust = braking_force(theta, meas, 0.0, rho, p, 0.0, q)
        x = min(max(thrust / (BRAKE_THRUST_MIN * weight) - 1.0, 0.0), 1.0)
        if x <= 0.0:
            continue
        score = fx + (1.0 - x * x * (3.0 - 2.0 * x)) * BRAKE_SHORT_COST * weight
        if score < best:
            rescale = math.exp((score - best) / temperature) if best < math.inf else 0.0
            total, theta_sum, fx_sum = total * rescale, theta_sum * rescale, fx_sum * rescale
            best = score
        w = math.exp(-(score - best) / temperature)
        total += w
        theta_sum += w * theta
        fx_sum += w * fx
    if total <= 0.0:
        return math.nan, math.nan
    return theta_sum / total, fx_sum / total


#: pitch step [rad] of the secant :func:`back_pitch_attitude` takes below the stall pitch;
#: the least horizontal force change over it, as a share of the weight (0.1 m/s^2 a
#: degree; near hover it is 0.18); the thrust at the stall pitch, as a share of the
#: weight, over which the attitude moves from the wing-borne one onto the stall pitch
BRAKE_PITCH_STEP_RAD = math.radians(2.0)
BRAKE_SLOPE_MIN = 0.02
#: :func:`best_braking_pitch`: its grid [rad]; the thrust share of the weight from which
#: an attitude counts (fully from twice it); the soft maximum's temperature and the cost of
#: an attitude whose thrust is short, as shares of the weight (0.02 and 0.2 m/s^2)
BRAKE_GRID_RAD = math.radians(0.5)
BRAKE_THRUST_MIN = 0.03
BRAKE_SOFT = 0.002
BRAKE_SHORT_COST = 0.02


@hot
def back_pitch_attitude(
    meas: np.ndarray,
    a_h: float,
    a_x: float,
    fza: float,
    rho: float,
    p: np.ndarray,
    theta_b: float,
    w: float = math.nan,
    q: float = math.nan,
) -> float:
    """The helicopter side (lambda = 0) of the back-conversion's pitch command: the
    attitude at which the thrust that holds the altitude also gives the acceleration the
    speed loop asks, ``a_x`` (feedback linearisation of Eq. 9's two rows in theta, T
    from the vertical row: :func:`braking_force`), no higher than the best braking pitch
    ``theta_b`` (:func:`best_braking_pitch`):

        F_x(theta) = m a_x,  theta <= theta_b

    * Where the plan asks at least what braking at theta_b gives, theta = theta_b (from
      48 m/s down the stall pitch: the nacelles past vertical, the thrust aft and the wing
      near its stall, the attitude of the minimum-time conversion, issue 29). Else one
      secant step down from theta_b over BRAKE_PITCH_STEP_RAD, then a second from theta_b
      to that estimate: F_x is near linear in theta where the plan asks less (near hover
      0.18 m/s^2 a degree, 0 at the attitude whose thrust is vertical); the slope is
      floored at BRAKE_SLOPE_MIN W, so the step stays finite where braking does not grow
      with pitch.
    * ``theta_b`` NaN (every attitude leaves the thrust less than BRAKE_THRUST_MIN W: the
      wing carries the weight): the attitude at which the wing alone gives the vertical
      row (first order in the attached-flow lift slope, from the lift ``fza`` [N] at the
      measured state).

    ``w``, ``q``: the vertical speed and pitch rate the rows are evaluated at (NaN: the
    measured; :func:`control_step_shared` passes the filtered ones)."""
    theta_s = theta_b
    if math.isnan(theta_s):
        slope = lift_slope(0.5 * rho * (meas[P.U] * meas[P.U] + meas[P.W] * meas[P.W]), p)
        theta_s = stall_pitch(p)
        if slope > 1.0:
            theta_s = min(theta_s, meas[P.THETA] + (p[P.MASS] * (p[P.GRAV] + a_h) + fza) / slope)
        return theta_s
    fx_s, thrust_s = braking_force(theta_s, meas, a_h, rho, p, w, q)
    want = p[P.MASS] * a_x
    if want <= fx_s or thrust_s <= 0.0:  # (thrust_s <= 0: between two attitudes alike)
        return theta_s
    step = BRAKE_PITCH_STEP_RAD
    fx_d, _ = braking_force(theta_s - step, meas, a_h, rho, p, w, q)
    # the slope floored (where braking does not grow with pitch the step stays finite)
    floor = BRAKE_SLOPE_MIN * p[P.MASS] * p[P.GRAV]
    theta = theta_s - step * (want - fx_s) / max(fx_d - fx_s, floor)
    # and a second secant step, from theta_s to the first estimate: the attitude then
    # meets the row to within 0.05 deg near hover (the first alone: 0.6 deg, and the
    # hover's design point, linearised about a trim the law did not hold, had an
    # unstable speed mode, spectral radius 1.0014)
    fx_1, _ = braking_force(theta, meas, a_h, rho, p, w, q)
    if theta_s - theta > 1e-6 and fx_1 - fx_s > floor * (theta_s - theta) / step:
        theta -= (fx_1 - want) * (theta - theta_s) / (fx_1 - fx_s)
    return theta


@hot
def pitch_command(
    meas: np.ndarray,
    cmd: Command,
    lam: float,
    thrust: float,
    a_h: float,
    a_x: float,
    fxa: float,
    fza: float,
    rho: float,
    trig: tuple[float, float, float, float, float, float],
    sin_phi: float,
    p: np.ndarray,
    theta_b: float = math.nan,
    rates: tuple[float, float] = (math.nan, math.nan),
) -> float:
    """Pitch command theta_cmd [rad], limited to +/- pitch_command_limit_deg.

    * Back-conversion: :func:`back_pitch_attitude` on the helicopter side (lambda = 0),
      within back_pitch_min_deg .. back_pitch_max_deg (``theta_b``: the best braking
      pitch, :func:`best_braking_pitch`; ``rates``: the (w, q) it is evaluated at).
    * Altitude through the wing as lambda -> 1 (5.3): the angle-of-attack change that
      makes up the lift the thrust leaves, added to an attitude blended from the reference
      (lambda = 0) to the present pitch (lambda = 1). The lift of level flight at this
      pitch is used (the flight-path part of alpha left out, so the natural damping of
      the flight path, dL/dalpha gamma, stays). ``trig``: sines and cosines of the measured
    state (:func:`tiltcli.physics.fused.state_trig`); ``sin_phi`` sin(theta + tau).
    """
    theta, u, w = meas[P.THETA], meas[P.U], meas[P.W]
    m = p[P.MASS]
    weight = m * p[P.GRAV]
    back = cmd.conversion < 0.0
    theta_cmd = cmd.pitch_rad
    if back:
        theta_cmd = back_pitch_attitude(meas, a_h, a_x, fza, rho, p, theta_b, rates[0], rates[1])
    base = theta_cmd
    if cmd.altitude_hold > 0.5 and lam > 0.0 and not paper_structure(cmd, p):
        fza_level = _aero(meas, 0.0, rho, trig, p)[1]
        lift_missing = weight + m * a_h + fza_level - thrust * sin_phi
        slope = lift_slope(0.5 * rho * (u * u + w * w), p)
        if slope > 1.0:
            d_alpha = lift_missing / slope
            theta_cmd = base + lam * (theta - base) + d_alpha
    if back:
        return min(max(theta_cmd, p[P.BACK_PITCH_MIN]), p[P.BACK_PITCH_MAX])
    lim = p[P.THETA_CMD_LIM]
    return min(max(theta_cmd, -lim), lim)


@hot
def pitch_moment(
    cs: np.ndarray,
    gains: np.ndarray,
    meas: np.ndarray,
    theta_cmd: float,
    ma: float,
    tau_c: float,
    p: np.ndarray,
) -> float:
    """Pitch PID (Eq. 10, theta row) and the thrust moment it needs (Eq. 9, theta row):
    M_T = J theta_ddot - M_L + J_r tau_ddot, the last term cancelling the nacelle reaction
    torque of Eq. 3 over the coming sample."""
    qdd = pitch_loop(cs, gains, meas, theta_cmd, p)
    return moment_demand(qdd, meas, ma, tau_c, p)


@hot
def pitch_loop(
    cs: np.ndarray, gains: np.ndarray, meas: np.ndarray, theta_cmd: float, p: np.ndarray
) -> float:
    """Pitch PID (Eq. 10, theta row): desired pitch acceleration theta_ddot [rad/s^2]."""
    qdd, cs[CS_ITH] = pid_update(
        cs[CS_ITH],
        gains[P.KP_TH],
        gains[P.KI_TH],
        gains[P.KD_TH],
        theta_cmd - meas[P.THETA],
        cs[CS_Q_F],
        p[P.DT_CTRL],
        p[P.QDLIM],
        p[P.ILIM_TH],
        1.0,
    )
    return qdd


@hot
def moment_demand(qdd: float, meas: np.ndarray, ma: float, tau_c: float, p: np.ndarray) -> float:
    """Eq. 9, theta row: the thrust moment for pitch acceleration ``qdd`` [N m], with the
    reaction torque of Eq. 3 cancelled over the coming sample (tilt command ``tau_c``)."""
    tau_dd = mean_tilt_acceleration(meas[P.TAU], meas[P.TAU_DOT], tau_c, p, p[P.DT_CTRL])
    return p[P.IYY] * qdd - ma + p[P.J_R] * tau_dd


@hot
def hold_integrators(
    cs: np.ndarray,
    integrals: tuple[float, float, float],
    thrust: float,
    moment: float,
    f1: float,
    f2: float,
    g: float,
    h: float,
    lam: float,
    back: bool,
    cos_phi: float,
) -> None:
    """Anti-windup against the allocation's limits (the current ones: thrust, engine
    power, zero): when the groups could not give the thrust asked (``f1 + f2`` !=
    ``thrust``), the altitude and speed integrators keep their values of the last sample
    (``integrals``: I_z, I_x, I_theta) if this sample's integration pushed their demand
    further past the limit; so does the pitch integrator when the moment was not met
    either. The thrust rises with a_h while the vertical row counts (lambda < 1), with
    a_x as sign(cos phi) in the back-conversion (the thrust past vertical points aft)
    and positively in the forward conversion while lambda > 0; the moment rises with
    theta_ddot (J > 0)."""
    short = f1 + f2 - thrust  # > 0: given more than asked (held at zero), < 0: less
    if short != 0.0:
        if lam < 1.0 and (cs[CS_IZ] - integrals[0]) * short < 0.0:
            cs[CS_IZ] = integrals[0]
        sign_x = (1.0 if cos_phi >= 0.0 else -1.0) if back else 1.0
        if (lam > 0.0 or back) and (cs[CS_IX] - integrals[1]) * sign_x * short < 0.0:
            cs[CS_IX] = integrals[1]
    short_m = f1 * g - f2 * h - moment
    if abs(short_m) > 1e-9 * (abs(moment) + 1.0) and (cs[CS_ITH] - integrals[2]) * short_m < 0.0:
        cs[CS_ITH] = integrals[2]


@hot
def _output(diag: np.ndarray, slot: int, value: float, cmd: Command, code: int) -> float:
    """Record a loop's own output in ``diag[slot]``; pass on ``cmd.broken_value`` instead
    when the command breaks that loop there (loop margins), else the output."""
    diag[slot] = value
    return cmd.broken_value if cmd.broken_loop == code else value


@hot
def control_step(
    meas: np.ndarray,
    airspeed: float,
    accel_meas: float,
    cmd: Command,
    sched: ScheduleArrays,
    cs: np.ndarray,
    p: np.ndarray,
    gains: np.ndarray,
    controls: np.ndarray,
    diag: np.ndarray,
) -> tuple[float, float, float]:
    """One controller sample: writes F1, F2 and the tilt command into ``controls``.

    Parameters
    ----------
    meas : measured (or estimated) state [8]; airspeed : measured airspeed [m/s]
    accel_meas : forward acceleration [m/s^2] from elsewhere (an estimator's model), or NaN:
        differenced from the measured speed over the last sample
    cmd : the sample's references (:class:`Command`); sched : the tables (:class:`ScheduleArrays`)
    cs : controller state [N_CS], updated in place; gains : scratch [9]
    controls : plant inputs, F1, F2, TAU_CMD written; diag : the D_* diagnostics written

    Returns
    -------
    (F_LX, F_LZ, M_L) of Eq. 1 at the measured state (no wind knowledge): the sample
    step hands them to the plant's first RK4 stage when that is the same evaluation.
    """
    return control_step_shared(
        meas,
        airspeed,
        accel_meas,
        cmd,
        sched,
        cs,
        p,
        gains,
        controls,
        diag,
        density_scalar(-meas[P.Z]),
        state_trig(meas, p),
    )


@hot
def control_step_shared(
    meas: np.ndarray,
    airspeed: float,
    accel_meas: float,
    cmd: Command,
    sched: ScheduleArrays,
    cs: np.ndarray,
    p: np.ndarray,
    gains: np.ndarray,
    controls: np.ndarray,
    diag: np.ndarray,
    rho: float,
    trig: tuple[float, float, float, float, float, float],
) -> tuple[float, float, float]:
    """:func:`control_step` with the density at the measured altitude and the sines and
    cosines of ``meas`` (:func:`tiltcli.physics.fused.state_trig`) given (the sample
    step has them for the plant)."""
    tau = meas[P.TAU]
    back = cmd.conversion < 0.0
    margin = thrust_margin(cmd, p) if back else 1.0
    # the tilt fed back leads by T tau_dot: with T = 2 zeta / omega_n, the servo's lag on a
    # ramp, it is the tilt the servo is heading for, and a tilt gain well above the paper's
    # 1/s stays damped (phase lead), so the command keeps the full rate until it is within
    # rate / K_tau of the schedule (no slow proportional ending)
    tau_fb = tau + p[P.TILT_LEAD] * meas[P.TAU_DOT]
    share = tilt_rate_share(controls, cmd, p)
    tau_des = tilt_loop(
        cs, airspeed, tau_fb, cmd.conversion, sched.speed, sched.tilt, p, margin, share
    )
    tau_c = _output(diag, D_TILT_OUT, cs[CS_TAU_C], cmd, BROKEN_TILT)
    scheduled_gains(tau, sched.knot_tilt, sched.knot_gains, gains)
    lam = back_handover_weight(airspeed, p) if back else handover_weight(tau, p)
    if back:  # rotor-borne, the pitch loop k times as fast and k times as damped
        k = 1.0 + (p[P.BACK_PITCH_BW] - 1.0) * (1.0 - lam)
        gains[P.KP_TH] *= k * k
        gains[P.KD_TH] *= k * k
    # back-conversion: the wing keeps the altitude while it can carry the weight, so the
    # handover (lam, above) follows the airspeed, not the tilt (nacelles go up at low thrust)
    filter_measured_rates(cs, meas, accel_meas, p)
    integrals = (cs[CS_IZ], cs[CS_IX], cs[CS_ITH])
    dh, dh_rate = back_altitude_plan(cs, p) if back else (0.0, 0.0)
    a_h = altitude_loop(cs, gains, cmd.altitude_m + dh - (-meas[P.Z]), p, dh_rate)
    a_h = _output(diag, D_ALTITUDE_OUT, a_h, cmd, BROKEN_ALTITUDE)
    sin_phi, cos_phi = thrust_line(trig[0], trig[1], trig[2], trig[3])
    boost = 0.0
    if paper_structure(cmd, p) and cmd.altitude_hold > 0.5:
        fza_level = _aero(meas, 0.0, rho, trig, p)[1]
        boost = altitude_speed_boost(cs, a_h, airspeed, -fza_level, lam, p)
    fxa, fza, ma, _, _ = _aero(meas, meas[P.W], rho, trig, p)
    fxa_l, fza_l, ma_l = fxa, fza, ma  # Eq. 1 as the law uses it
    rates = (meas[P.W], meas[P.Q])
    theta_b, fx_b, available = math.nan, math.nan, math.inf
    if back:
        # the back law's Eq. 1 at the filtered climb and pitch rates (derivative_filter_s):
        # flown on an estimate, their noise reached the thrust through the steep drag,
        # lift and moment near the stall (a 1.2-3.4 % thrust step on the UKF's estimate)
        rates = (-cs[CS_HDOT_F], cs[CS_Q_F])
        fxa_l, fza_l, ma_l, _, _ = aero_forces_trig(
            meas[P.THETA], trig[0], trig[1], rates[1], meas[P.U], rates[0], rho, trig[4], trig[5], p
        )
        theta_b, fx_b = best_braking_pitch(meas, rho, p, rates[1])
        available = braking_available(fxa_l, fx_b, p)
    a_x = speed_loop(
        cs, gains, meas[P.U], cmd.speed_m_s, lam, cmd.conversion, p, boost, margin, available
    )
    a_x = _output(diag, D_SPEED_OUT, a_x, cmd, BROKEN_SPEED)
    fza_z = row_lift(meas, lam, back, cs[CS_HDOT_F], fza, rho, trig, p)
    if back:
        thrust = back_thrust_demand(a_h, a_x, lam, fxa_l, fza_z, (sin_phi, cos_phi), p)
    else:
        thrust = thrust_demand(a_h, a_x, lam, fxa, fza_z, (sin_phi, cos_phi), p)
    theta_cmd = pitch_command(
        meas, cmd, lam, thrust, a_h, a_x, fxa_l, fza_l, rho, trig, sin_phi, p, theta_b, rates
    )
    if back and p[P.BACK_Q_MAX] > 0.0 and gains[P.KP_TH] > 0.0:
        # the pitch loop's error clipped to q_max kd / kp: its steady rate kp e / kd (the
        # PD loop's) then stays within the ride limit back_pitch_rate_max_deg_s
        clip = p[P.BACK_Q_MAX] * gains[P.KD_TH] / gains[P.KP_TH]
        theta_cmd = min(max(theta_cmd, meas[P.THETA] - clip), meas[P.THETA] + clip)
    qdd = _output(diag, D_PITCH_OUT, pitch_loop(cs, gains, meas, theta_cmd, p), cmd, BROKEN_PITCH)
    moment = moment_demand(qdd, meas, ma_l, tau_c, p)
    g, hh = lever_arms_trig(tau, trig[2], trig[3], p)
    f1, f2, sat = allocate(thrust, moment, g, hh, cmd.f1_max_n, cmd.f2_max_n, p[P.THRUST_FLOOR])
    if sat > 0:
        hold_integrators(cs, integrals, thrust, moment, f1, f2, g, hh, lam, back, cos_phi)
    controls[P.F1] = f1
    controls[P.F2] = f2
    controls[P.TAU_CMD] = tau_c
    cs[CS_SAT_S] = cs[CS_SAT_S] + p[P.DT_CTRL] if sat == 2 else 0.0
    cs[CS_MODE] = mode_of(tau, cs[CS_MODE], cmd.conversion, p)
    diag[D_TAU_DES] = tau_des
    diag[D_THETA_CMD] = theta_cmd
    diag[D_LAMBDA] = lam
    diag[D_SATURATED] = float(sat)
    diag[D_MODE] = cs[CS_MODE]
    return fxa, fza, ma
