"""The aircraft and control parameters packed into one float64 vector.

The numerical core (numba) reads parameters by these integer indices, so one
compiled kernel serves every configuration and every run of a batch can carry its
own vector (Monte Carlo, tilt-rate sweeps). :func:`pack` is the only place a
:class:`~tiltcli.config.schema.Config` becomes numbers; SI units and radians.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from tiltcli.physics.atmosphere import RHO0_KG_M3

if TYPE_CHECKING:  # the schema (pydantic) only types the arguments: not imported at run time
    from tiltcli.config.schema import Config, Gains

# --- state vector (earth axes: x forward, z down) -------------------------------
X, Z, U, W, THETA, Q, TAU, TAU_DOT = range(8)
N_STATE = 8
STATE_NAMES = ("x_m", "z_m", "u_m_s", "w_m_s", "theta_rad", "q_rad_s", "tau_rad", "tau_dot_rad_s")

# --- plant inputs, held over one control sample ---------------------------------
F1, F2, TAU_CMD, DELTA_X, DELTA_Z, DELTA_THETA, WIND_U, WIND_W = range(8)
N_INPUT = 8

# --- aircraft parameters ---------------------------------------------------------
(
    MASS,
    GRAV,
    IYY,
    S_W,
    AR_W,
    INC_W,
    CL0_W,
    CLA_W,
    ASTALL_W,
    MSTALL,
    CD0_W,
    E_W,
    X_W,
    S_T,
    AR_T,
    INC_T,
    CLA_T,
    ASTALL_T,
    DOWNWASH,
    ETA_T,
    CD0_T,
    X_T,
    F_FUS,
    Y_D,
    X1,
    Z1,
    X2,
    Z2,
    F1_MAX,
    F2_MAX,
    WN_TAU,
    ZETA_TAU,
    J_R,
    TAU_MIN,
    TAU_MAX,
    TAU_RATE_MAX,
    LINEAR_ARMS,
    PAPER_AOA,
    # control
    DT_CTRL,
    SUBSTEPS,
    DFILT,
    ILIM_Z,
    ILIM_X,
    ILIM_TH,
    ALIM,
    QDLIM,
    THETA_CMD_LIM,
    K_TAU,
    TAU_HELI,
    TAU_AERO,
    HANDOVER_START,
    HANDOVER_END,
    PITCH_LIMIT,
    SAT_TIME,
    MIN_ALT,
    BACK_KP_X,
    BACK_KI_X,
    BACK_KD_X,
    BACK_EMAX,
    BACK_PITCH_TILT,
    BACK_V_START,
    BACK_V_END,
    VREF_WN,
    EXP_STALL_W,
    EXP_STALL_T,
    STRUCTURE,
    BOOST_LIM,
    BACK_DECEL,
    BACK_DECEL_WB,
    BACK_V_WB,
    BACK_V_FULL,
    BACK_JERK,
    BACK_PITCH_MIN,
    BACK_PITCH_MAX,
    BACK_HANDOVER_PITCH,
    # the engines and their rotors (section 2.4, 4.3): the power-limited plant
    POWER_ON,
    ROTOR_AREA,
    KAPPA,
    PROFILE_POWER_SL,
    TIP_SPEED,
    ROTOR_POWER_SL,
    POWER_LAPSE,
    RHO0,
    N_WING,
    N_TAIL,
    # control, appended (issue 29)
    TILT_LEAD,
    TILT_GOV,
    THRUST_FLOOR,
) = range(88)
N_PARAM = 88

# --- gains: 9 per set, order of Gains fields -------------------------------------
GAIN_NAMES = (
    "kp_z",
    "ki_z",
    "kd_z",
    "kp_xdot",
    "ki_xdot",
    "kd_xdot",
    "kp_theta",
    "ki_theta",
    "kd_theta",
)
KP_Z, KI_Z, KD_Z, KP_X, KI_X, KD_X, KP_TH, KI_TH, KD_TH = range(9)
N_GAIN = 9


def pack(config: Config) -> np.ndarray:
    """Aircraft, model and control parameters of ``config`` as a float64 vector."""
    a = config.aircraft
    w, t, f, pr, tl = a.wing, a.tail, a.fuselage, a.propulsion, a.tilt
    c, d = config.control, config.divergence
    rad = math.radians
    p = np.zeros(N_PARAM)
    p[MASS], p[GRAV], p[IYY] = a.mass_kg, a.gravity_m_s2, a.pitch_inertia_kg_m2
    p[S_W], p[AR_W], p[INC_W] = w.area_m2, w.aspect_ratio, rad(w.incidence_deg)
    p[CL0_W], p[CLA_W], p[ASTALL_W] = w.cl0, w.cl_alpha_per_rad, rad(w.alpha_stall_deg)
    p[MSTALL], p[CD0_W], p[E_W], p[X_W] = (
        w.stall_sharpness_per_rad,
        w.cd0,
        w.oswald_efficiency,
        w.arm_m,
    )
    p[S_T], p[AR_T], p[INC_T] = t.area_m2, t.aspect_ratio, rad(t.incidence_deg)
    p[CLA_T], p[ASTALL_T], p[DOWNWASH] = (
        t.cl_alpha_per_rad,
        rad(t.alpha_stall_deg),
        t.downwash_gradient,
    )
    p[ETA_T], p[CD0_T], p[X_T] = t.efficiency, t.cd0, t.arm_m
    p[F_FUS], p[Y_D] = f.parasite_drag_area_m2, f.drag_centre_height_m
    p[X1], p[Z1], p[X2], p[Z2] = (
        pr.wing_pivot_x_m,
        pr.wing_pivot_z_m,
        pr.tail_pivot_x_m,
        pr.tail_pivot_z_m,
    )
    p[F1_MAX], p[F2_MAX] = a.f1_max_n, a.f2_max_n
    p[WN_TAU], p[ZETA_TAU], p[J_R] = (
        tl.servo_natural_frequency_rad_s,
        tl.servo_damping_ratio,
        tl.nacelle_inertia_kg_m2,
    )
    p[TAU_MIN], p[TAU_MAX], p[TAU_RATE_MAX] = (
        rad(tl.min_deg),
        rad(tl.max_deg),
        rad(tl.rate_max_deg_s),
    )
    p[LINEAR_ARMS] = 1.0 if config.model.lever_arms == "linear" else 0.0
    p[PAPER_AOA] = 1.0 if config.model.angle_of_attack == "zero-flight-path" else 0.0
    p[DT_CTRL], p[SUBSTEPS] = 1.0 / c.rate_hz, c.plant_substeps
    p[DFILT], p[ALIM], p[QDLIM] = (
        c.derivative_filter_s,
        c.accel_limit_m_s2,
        c.pitch_accel_limit_rad_s2,
    )
    p[ILIM_Z], p[ILIM_X], p[ILIM_TH] = (
        c.altitude_integrator_limit_m_s2,
        c.speed_integrator_limit_m_s2,
        c.pitch_integrator_limit_rad_s2,
    )
    p[THETA_CMD_LIM], p[K_TAU] = rad(c.pitch_command_limit_deg), c.tilt_gain_per_s
    p[TILT_LEAD], p[TILT_GOV] = c.tilt_rate_feedback_s, c.tilt_slow_thrust_ratio
    p[THRUST_FLOOR] = c.thrust_floor_ratio
    p[TAU_HELI], p[TAU_AERO] = rad(c.helicopter_tilt_deg), rad(c.aeroplane_tilt_deg)
    p[HANDOVER_START], p[HANDOVER_END] = (
        rad(c.handover_start_tilt_deg),
        rad(c.handover_end_tilt_deg),
    )
    p[PITCH_LIMIT], p[SAT_TIME], p[MIN_ALT] = (
        rad(d.pitch_limit_deg),
        d.saturation_time_s,
        d.min_altitude_m,
    )
    p[BACK_KP_X], p[BACK_KI_X], p[BACK_KD_X] = c.back_kp_xdot, c.back_ki_xdot, c.back_kd_xdot
    p[BACK_EMAX] = c.back_speed_error_max_m_s
    p[BACK_PITCH_TILT] = rad(c.back_pitch_for_speed_tilt_deg)
    p[BACK_V_START], p[BACK_V_END] = c.back_handover_start_speed_m_s, c.back_handover_end_speed_m_s
    p[VREF_WN] = c.speed_reference_bandwidth_rad_s
    p[STRUCTURE] = 1.0 if c.structure == "paper" else 0.0
    p[BOOST_LIM] = c.speed_demand_limit_m_s
    p[BACK_DECEL], p[BACK_DECEL_WB] = c.back_deceleration_m_s2, c.back_wingborne_deceleration_m_s2
    p[BACK_V_WB], p[BACK_V_FULL] = c.back_wingborne_speed_m_s, c.back_full_deceleration_speed_m_s
    p[BACK_JERK] = c.back_jerk_m_s3
    p[BACK_PITCH_MIN], p[BACK_PITCH_MAX] = rad(c.back_pitch_min_deg), rad(c.back_pitch_max_deg)
    p[BACK_HANDOVER_PITCH] = rad(c.back_handover_pitch_deg)
    # one rotor: disk area, kappa, profile power per unit density (sigma C_d0 / 8 A (Omega
    # R)^3), tip speed; one engine's shaft power at sea level (take-off rating x
    # transmission efficiency) and its density lapse
    p[POWER_ON] = 1.0 if config.model.power_limit == "on" else 0.0
    p[ROTOR_AREA] = math.pi * (0.5 * pr.rotor_diameter_m) ** 2
    p[KAPPA], p[TIP_SPEED] = pr.induced_power_factor, pr.tip_speed_m_s
    p[PROFILE_POWER_SL] = (
        pr.rotor_solidity * pr.blade_cd0 / 8.0 * p[ROTOR_AREA] * pr.tip_speed_m_s**3
    )
    p[ROTOR_POWER_SL] = pr.engine_power_kw * 1e3 * pr.transmission_efficiency
    p[POWER_LAPSE], p[RHO0] = pr.power_lapse_exponent, RHO0_KG_M3
    p[N_WING], p[N_TAIL] = pr.wing_engines, pr.tail_engines
    # e^{M alpha_stall} of each surface, precomputed for the stall blend (one exp per call)
    p[EXP_STALL_W] = math.exp(min(p[MSTALL] * p[ASTALL_W], 300.0))
    p[EXP_STALL_T] = math.exp(min(p[MSTALL] * p[ASTALL_T], 300.0))
    return p


def gains_vector(g: Gains) -> np.ndarray:
    return np.array([getattr(g, n) for n in GAIN_NAMES], dtype=float)


def gain_table(config: Config) -> tuple[np.ndarray, np.ndarray]:
    """Gain-schedule table: tilt knots [rad] ascending and gains [n_knots, 9].

    The aeroplane set sits at ``aeroplane_tilt_deg``, the helicopter set at
    ``helicopter_tilt_deg`` and each design point at its own tilt (paper 5.2, 7.3).
    Outside the knots the end sets hold (static gains).
    """
    c = config.control
    knots = [(c.aeroplane_tilt_deg, gains_vector(c.gains["aeroplane"]))]
    knots += [
        (dp.tilt_deg, gains_vector(dp)) for dp in sorted(c.design_points, key=lambda d: d.tilt_deg)
    ]
    knots.append((c.helicopter_tilt_deg, gains_vector(c.gains["helicopter"])))
    tilt = np.radians([k[0] for k in knots])
    return tilt, np.array([k[1] for k in knots])


def schedule_table(config: Config, direction: str = "forward") -> tuple[np.ndarray, np.ndarray]:
    """Tilt schedule: speed knots [m/s] and desired tilt [rad] (paper 5.1); the back
    schedule for the back-conversion."""
    s = config.schedule
    if direction == "back":
        return np.array(s.back_speed_m_s, float), np.radians(s.back_tilt_deg)
    return np.array(s.speed_m_s, float), np.radians(s.tilt_deg)
