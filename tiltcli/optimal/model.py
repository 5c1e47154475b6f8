"""The equations of motion of :mod:`tiltcli.physics` as CasADi expressions (paper Eq. 1-4).

Written beside the reference, line for line: :func:`tiltcli.physics.dynamics.derivative_values`
(Eq. 4, the tilt servo), :func:`tiltcli.physics.propulsion.thrust_forces_trig` (Eq. 2, the
exact or the paper's linear lever arms), :func:`tiltcli.physics.aero.aero_forces_path`
(Eq. 1: wing and tail with the Beard & McLain stall blend, Eq. 4.9-4.10; the relaxed or
the paper's zero-flight-path angle of attack) and
:func:`tiltcli.physics.atmosphere.isa_scalar` (ISA density); and the power limit of the
groups, :func:`tiltcli.physics.propulsion.rotor_thrust_at_power` (momentum theory, section
4.3) at the state's density, air-relative velocity and disk angle, as the engine's
``engine_limits`` takes it. ``tests/test_optimize_model.py`` holds :func:`derivatives`
with ``smoothing=None`` equal to the reference ``derivatives``, and
:func:`power_limited_rotor` equal to the plant's power-limited thrust, to 1e-9 relative at
10,000 random states, both model variants, with wind: a change to either expression
fails it.

The reference branches (the flight-path angle's floor at V^2 <= 1e-12, the tail damping
switched on above 1 m/s, ``sign(alpha)``, ``|sin alpha|``, the angle wrap) are kept as
``if_else`` when ``smoothing`` is None (the exact expression). An optimiser needs smooth
functions (NOTES-ECOSYSTEM "CasADi 3.7-3.8"): with a :class:`Smoothing` the airspeed is
floored smoothly at ``speed_m_s`` in the flight-path angle (half-angle atan form) and the
tail damping, and ``sign`` and ``abs`` become ``x / sqrt(x^2 + e^2)`` forms. Below a few
metres per second that changes forces that scale with the dynamic pressure (a few pascal):
the re-flown run (:mod:`tiltcli.optimal.refly`) is flown on the reference itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from tiltcli.physics import atmosphere as A
from tiltcli.physics import params as P


@dataclass(frozen=True)
class Smoothing:
    """How the optimiser's expression smooths the reference's non-smooth points.

    Attributes
    ----------
    speed_m_s
        Airspeed floor [m/s] of the flight-path angle and the tail's pitch damping
        (V_s = sqrt(V^2 + speed_m_s^2)).
    sign
        e of sign(x) ~ x / sqrt(x^2 + e^2) and |x| ~ sqrt(x^2 + e^2) (x = sin alpha, the
        paper variant's horizontal airspeed in m/s).
    """

    speed_m_s: float = 0.3
    sign: float = 1e-3


class Aero(NamedTuple):
    """Eq. 1 at one state: force (earth axes, z down) [N], moment [N m], total lift [N],
    wing and tail angles of attack [rad], V^2 [m^2/s^2] as the model counts it."""

    fx: Any
    fz: Any
    moment: Any
    lift: Any
    alpha_wing: Any
    alpha_tail: Any
    v2: Any


def density(altitude_m: Any) -> Any:
    """ISA density [kg/m^3] (:func:`tiltcli.physics.atmosphere.isa_scalar`, both layers)."""
    t_tropo = A.T0_K - A.LAPSE_K_M * altitude_m
    p_tropo = A.P0_PA * ca.exp(A.PRESSURE_EXPONENT * ca.log1p(-A.LAPSE_K_M * altitude_m / A.T0_K))
    p_strato = A.P11_PA * ca.exp(
        -A.G0_M_S2 * (altitude_m - A.H_TROPOPAUSE_M) / (A.R_J_KG_K * A.T11_K)
    )
    strato = altitude_m > A.H_TROPOPAUSE_M
    t = ca.if_else(strato, A.T11_K, t_tropo)
    p = ca.if_else(strato, p_strato, p_tropo)
    return p / (A.R_J_KG_K * t)


def _wrap(alpha: Any) -> Any:
    """alpha into (-pi, pi] (the reference's while loops; one turn is enough for
    |alpha| < 3 pi, which any flyable state gives)."""
    alpha = ca.if_else(alpha > math.pi, alpha - 2.0 * math.pi, alpha)
    return ca.if_else(alpha <= -math.pi, alpha + 2.0 * math.pi, alpha)


def _stall_blend(alpha: Any, sharpness: float, exp_stall: float) -> Any:
    """sigma(alpha) of Beard & McLain Eq. 4.10 (:func:`tiltcli.physics.aero._stall_blend`)."""
    e = ca.exp(ca.fmin(ca.fmax(sharpness * alpha, -300.0), 300.0))
    ea, eb = exp_stall / e, exp_stall * e
    return (1.0 + ea + eb) / ((1.0 + ea) * (1.0 + eb))


def _coefficients(
    alpha: Any,
    sin_alpha: Any,
    cos_alpha: Any,
    surface: tuple[float, float, float, float, float, float, float],
    smoothing: Smoothing | None,
) -> tuple[Any, Any]:
    """C_L, C_D of Beard & McLain Eq. 4.9-4.10 (:func:`tiltcli.physics.aero._coefficients_sc`):
    C_L = (1 - s)(C_L0 + C_La a) + s 2 sign(a) sin^2 a cos a,
    C_D = (1 - s)(C_D0 + C_Llin^2 / (pi e AR)) + s (C_D0 + 2 |sin a|^3)."""
    cl0, cla, exp_stall, sharpness, cd0, oswald, aspect_ratio = surface
    if smoothing is None:
        alpha = _wrap(alpha)
    s = _stall_blend(alpha, sharpness, exp_stall)
    cl_lin = cl0 + cla * alpha
    sa = sin_alpha
    sa2 = sa * sa
    if smoothing is None:
        sign_sa2 = ca.if_else(alpha >= 0.0, 1.0, -1.0) * sa2
        abs_sa = ca.fabs(sa)
    else:  # sign(alpha) = sign(sin alpha) on (-pi, pi]
        root = ca.sqrt(sa2 + smoothing.sign**2)
        sign_sa2 = sa * root
        abs_sa = root
    cl_fp = 2.0 * sign_sa2 * cos_alpha
    cl = (1.0 - s) * cl_lin + s * cl_fp
    cd = (1.0 - s) * (cd0 + cl_lin * cl_lin / (math.pi * oswald * aspect_ratio)) + s * (
        cd0 + 2.0 * sa2 * abs_sa
    )
    return cl, cd


def _flight_path(u_air: Any, w_air: Any, p: np.ndarray, smoothing: Smoothing | None):
    """(V^2, 1/V for the tail damping (0 where off), gamma, sin gamma, cos gamma)
    (:func:`tiltcli.physics.aero.flight_path`)."""
    if p[P.PAPER_AOA] > 0.5:
        return u_air * u_air, 0.0, 0.0, 0.0, 1.0
    v2 = u_air * u_air + w_air * w_air
    if smoothing is None:
        small = v2 <= 1e-12
        v = ca.sqrt(ca.if_else(small, 1.0, v2))
        gamma = ca.if_else(small, 0.0, ca.atan2(-w_air, u_air))
        sg = ca.if_else(small, 0.0, -w_air / v)
        cg = ca.if_else(small, 1.0, u_air / v)
        # the tail damping only above 1 m/s (aero_forces_path: v2 > 1.0)
        inv_v_damping = ca.if_else(v2 > 1.0, 1.0 / v, 0.0)
        return v2, inv_v_damping, gamma, sg, cg
    v_s = ca.sqrt(v2 + smoothing.speed_m_s**2)
    # atan2(y, x) = 2 atan(y / (sqrt(x^2 + y^2) + x)), smooth through hover with the floor
    gamma = 2.0 * ca.atan(-w_air / (v_s + u_air))
    return v2, 1.0 / v_s, gamma, -w_air / v_s, u_air / v_s


def aero_forces(
    theta: Any,
    q_rate: Any,
    u_air: Any,
    w_air: Any,
    rho: Any,
    p: np.ndarray,
    smoothing: Smoothing | None = None,
) -> Aero:
    """Eq. 1 (:func:`tiltcli.physics.aero.aero_forces_path`): wing lift L_w, tail lift L_t,
    drag D; M = L_w X_w - L_t X_t + D Y_D; lift and drag turned by the flight-path angle
    (relaxed model) or vertical and horizontal (the paper's zero flight path)."""
    v2, inv_v, gamma, sg, cg = _flight_path(u_air, w_air, p, smoothing)
    st, ct = ca.sin(theta), ca.cos(theta)
    siw, ciw = math.sin(p[P.INC_W]), math.cos(p[P.INC_W])
    qbar = 0.5 * rho * v2
    alpha_body = theta - gamma
    sin_ab = st * cg - ct * sg
    cos_ab = ct * cg + st * sg
    wing = (p[P.CL0_W], p[P.CLA_W], p[P.EXP_STALL_W], p[P.MSTALL], p[P.CD0_W], p[P.E_W], p[P.AR_W])
    alpha_w = alpha_body + p[P.INC_W]
    cl_w, cd_w = _coefficients(
        alpha_w,
        sin_ab * ciw + cos_ab * siw,
        cos_ab * ciw - sin_ab * siw,
        wing,
        smoothing,
    )
    alpha_t = alpha_body - p[P.DOWNWASH] * sin_ab + p[P.INC_T]
    if p[P.PAPER_AOA] < 0.5:
        alpha_t = alpha_t + q_rate * p[P.X_T] * inv_v  # tail pitch damping (relaxed only)
    alpha_t_w = _wrap(alpha_t) if smoothing is None else alpha_t
    tail = (0.0, p[P.CLA_T], p[P.EXP_STALL_T], p[P.MSTALL], p[P.CD0_T], p[P.E_W], p[P.AR_T])
    cl_t, cd_t = _coefficients(alpha_t_w, ca.sin(alpha_t_w), ca.cos(alpha_t_w), tail, smoothing)
    lift_w = qbar * p[P.S_W] * cl_w
    lift_t = qbar * p[P.S_T] * p[P.ETA_T] * cl_t
    drag = qbar * (p[P.S_W] * cd_w + p[P.S_T] * p[P.ETA_T] * cd_t + p[P.F_FUS])
    lift = lift_w + lift_t
    if p[P.PAPER_AOA] > 0.5:
        if smoothing is None:
            sign_u = ca.sign(u_air)  # 0 at u = 0, as the reference's fx = 0 there
        else:
            sign_u = u_air / ca.sqrt(u_air * u_air + smoothing.sign**2)
        fx = -drag * sign_u
        fz = -lift
    else:
        fx = -lift * sg - drag * cg
        fz = -lift * cg + drag * sg
    moment = lift_w * p[P.X_W] - lift_t * p[P.X_T] + drag * p[P.Y_D]
    return Aero(fx, fz, moment, lift, alpha_w, alpha_t, v2)


def lever_arms(tau: Any, p: np.ndarray) -> tuple[Any, Any]:
    """g(tau), h(tau) [m] (Eq. 2; :func:`tiltcli.physics.propulsion.lever_arms_trig`)."""
    if p[P.LINEAR_ARMS] > 0.5:
        frac = tau / (0.5 * math.pi)
        g0, g90 = p[P.Z1], p[P.X1]
        h0, h90 = -p[P.Z2], -p[P.X2]
        return g0 + (g90 - g0) * frac, h0 + (h90 - h0) * frac
    sta, cta = ca.sin(tau), ca.cos(tau)
    return p[P.X1] * sta + p[P.Z1] * cta, -p[P.X2] * sta - p[P.Z2] * cta


def tilt_acceleration(tau: Any, tau_dot: Any, tau_cmd: Any, p: np.ndarray) -> Any:
    """tau_ddot = wn^2 (tau_c - tau) - 2 zeta wn tau_dot (the second-order tilt servo)."""
    wn = p[P.WN_TAU]
    return wn * wn * (tau_cmd - tau) - 2.0 * p[P.ZETA_TAU] * wn * tau_dot


def derivatives(
    state: Any, inputs: Any, p: np.ndarray, smoothing: Smoothing | None = None
) -> tuple[Any, Aero]:
    """d(state)/dt (8-vector, the order of :data:`tiltcli.physics.params.STATE_NAMES`) and
    the Eq. 1 terms, for ``state`` [8] and ``inputs`` [8] (CasADi vectors, the layout of
    :mod:`tiltcli.physics.params`) and packed parameters ``p`` (numbers: the model
    variant's branches are taken here)::

        m udot = F_LX + F_TX + delta_X,  m wdot = F_LZ + F_TZ + m g + delta_Z
        J qdot = M_L + M_T - J_r tau_ddot + delta_theta                         (Eq. 3-4)
    """
    z, u, w, theta, q = state[P.Z], state[P.U], state[P.W], state[P.THETA], state[P.Q]
    tau, tau_dot = state[P.TAU], state[P.TAU_DOT]
    f1, f2 = inputs[P.F1], inputs[P.F2]
    rho = density(-z)
    aero = aero_forces(theta, q, u - inputs[P.WIND_U], w - inputs[P.WIND_W], rho, p, smoothing)
    st, ct, sta, cta = ca.sin(theta), ca.cos(theta), ca.sin(tau), ca.cos(tau)
    g, h = lever_arms(tau, p)
    total = f1 + f2
    sphi, cphi = st * cta + ct * sta, ct * cta - st * sta  # phi = theta + tau (Eq. 2)
    fxt, fzt, mt = total * cphi, -total * sphi, f1 * g - f2 * h
    tau_dd = tilt_acceleration(tau, tau_dot, inputs[P.TAU_CMD], p)
    m = p[P.MASS]
    xdot = ca.vertcat(
        u,
        w,
        (aero.fx + fxt + inputs[P.DELTA_X]) / m,
        (aero.fz + fzt + m * p[P.GRAV] + inputs[P.DELTA_Z]) / m,
        q,
        (aero.moment + mt - p[P.J_R] * tau_dd + inputs[P.DELTA_THETA]) / p[P.IYY],
        tau_dot,
        tau_dd,
    )
    return xdot, aero


def derivatives_function(p: np.ndarray, smoothing: Smoothing | None = None) -> ca.Function:
    """``f(state[8], inputs[8]) -> state_dot[8]`` as a CasADi Function (SX) for packed
    parameters ``p``."""
    x = ca.SX.sym("x", P.N_STATE)
    u = ca.SX.sym("u", P.N_INPUT)
    xdot, _ = derivatives(x, u, p, smoothing)
    return ca.Function("derivatives", [x, u], [xdot], ["state", "inputs"], ["state_dot"])


# --- the power limit (:func:`tiltcli.physics.propulsion.rotor_thrust_at_power`) ---------
def rotor_inflow(state: Any, inputs: Any) -> tuple[Any, Any, Any]:
    """(density [kg/m^3], axial inflow [m/s], edgewise inflow squared [m^2/s^2]) through
    the disks at ``state`` (:func:`tiltcli.physics.propulsion.inflow_components` of the
    air-relative velocity, the thrust along phi = theta + tau). The edgewise part enters
    the power model only squared: no |.| is needed."""
    theta, tau = state[P.THETA], state[P.TAU]
    st, ct, sta, cta = ca.sin(theta), ca.cos(theta), ca.sin(tau), ca.cos(tau)
    sphi, cphi = st * cta + ct * sta, ct * cta - st * sta
    ua, wa = state[P.U] - inputs[P.WIND_U], state[P.W] - inputs[P.WIND_W]
    edge = ua * sphi + wa * cphi
    return density(-state[P.Z]), ua * cphi - wa * sphi, edge * edge


def rotor_power_terms(
    vi: Any, v_axial: Any, edge2: Any, rho: Any, p: np.ndarray, floor2: float = 0.0
):
    """(thrust [N] of one rotor at induced velocity ``vi`` [m/s], T = 2 rho A v_i
    sqrt((V_ax + v_i)^2 + V_ed^2); the residual [W] T (kappa v_i + V_ax) - (P_avail (1 -
    margin) - profile power) whose zero is the power-limited v_i, with P_avail = P_TO eta
    (rho / rho_0)^n and the profile power (sigma C_d0 / 8) rho A (Omega R)^3 (1 + 4.65
    mu^2); the residual's slope d/dv_i). ``floor2`` [m^2/s^2] is added under the square
    root (0: the reference; the problem's 1e-6 keeps its second derivatives finite at
    iterates where V_ax + v_i and V_ed both vanish, and moves the thrust by under 1e-8
    relative where the power limit can bind)."""
    from tiltcli.physics.propulsion import POWER_LIMIT_MARGIN

    k = 2.0 * rho * p[P.ROTOR_AREA]
    kappa = p[P.KAPPA]
    available = p[P.ROTOR_POWER_SL] * (rho / p[P.RHO0]) ** p[P.POWER_LAPSE]
    mu2 = edge2 / p[P.TIP_SPEED] ** 2
    spare = available * (1.0 - POWER_LIMIT_MARGIN) - p[P.PROFILE_POWER_SL] * rho * (
        1.0 + 4.65 * mu2
    )
    a = v_axial + vi
    root = ca.sqrt(a * a + edge2 + floor2)
    thrust = k * vi * root
    lever = kappa * vi + v_axial
    slope = k * (root + vi * a / root) * lever + kappa * thrust
    return thrust, thrust * lever - spare, slope, spare


def power_limited_rotor(
    state: Any, inputs: Any, p: np.ndarray, iterations: int = 40
) -> tuple[Any, Any]:
    """(thrust [N], induced velocity [m/s]) of one rotor at the power its engine has at
    ``state``: the root in v_i of :func:`rotor_power_terms`'s residual by the reference's
    Newton steps (started above the root from the hover value, each step kept above
    half-way to the floor v_i > -V_ax / kappa; a fixed number of them, unrolled); thrust 0
    where the profile power takes all the power. The problem does not use this (it solves
    the residual as a constraint, :func:`tiltcli.optimal.problem.solve`): it is the same
    expression in closed form, for the equality test and the initial guess."""
    rho, v_axial, edge2 = rotor_inflow(state, inputs)
    _, _, _, spare = rotor_power_terms(0.0, v_axial, edge2, rho, p)
    k = 2.0 * rho * p[P.ROTOR_AREA]
    floor = ca.fmax(-v_axial / p[P.KAPPA], 0.0)
    vi = (ca.fmax(spare, 0.0) / (p[P.KAPPA] * k)) ** (1.0 / 3.0) + floor
    for _ in range(iterations):
        _, res, slope, _ = rotor_power_terms(vi, v_axial, edge2, rho, p)
        vi = ca.fmax(vi - res / slope, 0.5 * (vi + floor))
    thrust = rotor_power_terms(vi, v_axial, edge2, rho, p)[0]
    return ca.if_else(spare > 0.0, thrust, 0.0), vi


def thrust_at_power_function(p: np.ndarray) -> ca.Function:
    """``f(state[8], inputs[8]) -> one rotor's power-limited thrust [N]`` (SX)."""
    x = ca.SX.sym("x", P.N_STATE)
    u = ca.SX.sym("u", P.N_INPUT)
    return ca.Function("thrust_at_power", [x, u], [power_limited_rotor(x, u, p)[0]])
