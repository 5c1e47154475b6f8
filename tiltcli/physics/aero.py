"""Wing and tail aerodynamics with stall (paper Eq. 1).

Lift curve: attached flow blended into flat-plate flow past stall (Beard & McLain,
*Small Unmanned Aircraft*, 2012, Eq. 4.9-4.10):

    sigma(a) = [1 + e^{-M(a-a0)} + e^{M(a+a0)}] / [(1 + e^{-M(a-a0)})(1 + e^{M(a+a0)})]
    C_L(a)   = (1 - sigma) (C_L0 + C_La a) + sigma 2 sign(a) sin^2(a) cos(a)
    C_D(a)   = (1 - sigma) (C_D0 + (C_L0 + C_La a)^2 / (pi e AR)) + sigma (C_D0 + 2 |sin a|^3)

Tail: alpha_t = alpha - (d eps/d alpha) sin(alpha) + i_t (+ q X_t / V, relaxed model only).

Forces (Eq. 1): wing lift L_w, tail lift L_t, drag D; pitching moment
M = L_w X_w - L_t X_t + D Y_D. With the paper's zero-flight-path assumption lift is
vertical and drag horizontal; the relaxed model turns them with the flight-path angle.
"""

from __future__ import annotations

import math

import numpy as np

from tiltcli._runtime.jit import hot
from tiltcli.physics import params as P
from tiltcli.physics.atmosphere import density_scalar


@hot
def _stall_blend(alpha: float, sharpness: float, exp_stall: float) -> float:
    """sigma with e^{-M(a - a0)} = C / E and e^{M(a + a0)} = C E, E = e^{M a},
    C = e^{M a0} given: one exponential per call."""
    e = math.exp(min(max(sharpness * alpha, -300.0), 300.0))
    ea, eb = exp_stall / e, exp_stall * e
    return (1.0 + ea + eb) / ((1.0 + ea) * (1.0 + eb))


@hot
def lift_drag_coefficients(
    alpha: float,
    cl0: float,
    cla: float,
    alpha_stall: float,
    sharpness: float,
    cd0: float,
    oswald: float,
    aspect_ratio: float,
) -> tuple[float, float]:
    """C_L and C_D of a lifting surface at angle of attack ``alpha`` [rad], any value:
    ``alpha`` is wrapped into (-pi, pi] so the coefficients are 2 pi periodic."""
    exp_stall = math.exp(min(sharpness * alpha_stall, 300.0))
    return _coefficients(alpha, cl0, cla, exp_stall, sharpness, cd0, oswald, aspect_ratio)


@hot
def _coefficients(
    alpha: float,
    cl0: float,
    cla: float,
    exp_stall: float,
    sharpness: float,
    cd0: float,
    oswald: float,
    aspect_ratio: float,
) -> tuple[float, float]:
    """:func:`lift_drag_coefficients` with e^{M alpha_stall} precomputed."""
    while alpha > math.pi:
        alpha -= 2.0 * math.pi
    while alpha <= -math.pi:
        alpha += 2.0 * math.pi
    surface = (cl0, cla, exp_stall, sharpness, cd0, oswald, aspect_ratio)
    return _coefficients_sc(alpha, math.sin(alpha), math.cos(alpha), surface)


@hot
def _coefficients_sc(
    alpha: float,
    sin_alpha: float,
    cos_alpha: float,
    surface: tuple[float, float, float, float, float, float, float],
) -> tuple[float, float]:
    """:func:`_coefficients` with sin(alpha) and cos(alpha) given (Beard & McLain Eq.
    4.9-4.10); ``alpha`` [rad] is wrapped into (-pi, pi] for the attached-flow line and
    the blend (sine and cosine are periodic). ``surface``: (C_L0, C_La, e^{M alpha_stall},
    M, C_D0, Oswald e, aspect ratio)."""
    cl0, cla, exp_stall, sharpness, cd0, oswald, aspect_ratio = surface
    while alpha > math.pi:
        alpha -= 2.0 * math.pi
    while alpha <= -math.pi:
        alpha += 2.0 * math.pi
    s = _stall_blend(alpha, sharpness, exp_stall)
    cl_lin = cl0 + cla * alpha
    sa = sin_alpha
    sa2 = sa * sa
    cl_fp = 2.0 * math.copysign(1.0, alpha) * sa2 * cos_alpha
    cl = (1.0 - s) * cl_lin + s * cl_fp
    cd = (1.0 - s) * (cd0 + cl_lin * cl_lin / (math.pi * oswald * aspect_ratio)) + s * (
        cd0 + 2.0 * sa2 * abs(sa)
    )
    return cl, cd


@hot(inline=True)
def aero_forces(
    theta: float, q_rate: float, u_air: float, w_air: float, altitude_m: float, p: np.ndarray
) -> tuple[float, float, float, float, float]:
    """Aerodynamic force (earth axes, z down) and pitching moment, Eq. 1.

    Parameters
    ----------
    theta : pitch [rad]; q_rate : pitch rate [rad/s]
    u_air, w_air : air-relative velocity, earth axes (forward, down) [m/s]
    altitude_m : for the ISA density; p : packed parameters

    Returns
    -------
    (F_LX [N], F_LZ [N], M_L [N m], lift [N], alpha_wing [rad])
    """
    inc_w, rho = p[P.INC_W], density_scalar(altitude_m)
    path = flight_path(u_air, w_air, p)
    return aero_forces_path(
        theta,
        math.sin(theta),
        math.cos(theta),
        q_rate,
        u_air,
        path,
        rho,
        math.sin(inc_w),
        math.cos(inc_w),
        p,
    )


@hot(inline=True)
def flight_path(
    u_air: float, w_air: float, p: np.ndarray
) -> tuple[float, float, float, float, float]:
    """(V^2 [m^2/s^2], 1/V [s/m] (0 where the tail damping does not use it), gamma [rad],
    sin gamma, cos gamma) of the air-relative velocity;
    with the paper's zero-flight-path assumption only the horizontal airspeed counts and
    gamma = 0. sin and cos come straight from the velocity (no trigonometry), and level
    flight (w = 0, u > 0) needs no atan2: it would return -0.0, which leaves theta -
    gamma unchanged, as 0.0 does."""
    if p[P.PAPER_AOA] > 0.5:
        return u_air * u_air, 0.0, 0.0, 0.0, 1.0
    v2 = u_air * u_air + w_air * w_air
    if v2 <= 1e-12:
        return v2, 0.0, 0.0, 0.0, 1.0
    inv_v = 1.0 / math.sqrt(v2)  # one division for sin, cos gamma and the damping
    gamma = 0.0 if (w_air == 0.0 and u_air > 0.0) else math.atan2(-w_air, u_air)
    return v2, inv_v, gamma, -w_air * inv_v, u_air * inv_v


@hot(inline=True)
def aero_forces_path(
    theta: float,
    sin_theta: float,
    cos_theta: float,
    q_rate: float,
    u_air: float,
    path: tuple[float, float, float, float, float],
    rho: float,
    sin_inc_w: float,
    cos_inc_w: float,
    p: np.ndarray,
) -> tuple[float, float, float, float, float]:
    """Eq. 1 itself: :func:`aero_forces` with sin and cos of theta and of the wing
    incidence i_w, the flight path (:func:`flight_path`) and the density given. The body
    and wing angles of attack alpha = theta - gamma and alpha + i_w get their sine and
    cosine from the angle-sum formulas (gamma's from the velocity), so one evaluation
    calls only the tail's sine and cosine and the two stall blends' exponentials; the
    fused kernels (:mod:`tiltcli.physics.fused`) share the trigonometry between calls."""
    v2, inv_v, gamma, sg, cg = path
    qbar = 0.5 * rho * v2
    alpha_body = theta - gamma
    sin_ab = sin_theta * cg - cos_theta * sg  # sin(theta - gamma)
    cos_ab = cos_theta * cg + sin_theta * sg
    cl_w, cd_w = _coefficients_sc(
        alpha_body + p[P.INC_W],
        sin_ab * cos_inc_w + cos_ab * sin_inc_w,
        cos_ab * cos_inc_w - sin_ab * sin_inc_w,
        (p[P.CL0_W], p[P.CLA_W], p[P.EXP_STALL_W], p[P.MSTALL], p[P.CD0_W], p[P.E_W], p[P.AR_W]),
    )
    # downwash eps = (d eps / d alpha) sin(alpha): the linear law for small alpha, and
    # 2 pi periodic so reversed flow (helicopter mode flying backwards) stays continuous
    alpha_t = alpha_body - p[P.DOWNWASH] * sin_ab + p[P.INC_T]
    if p[P.PAPER_AOA] < 0.5 and v2 > 1.0:
        alpha_t += q_rate * p[P.X_T] * inv_v  # tail pitch damping (relaxed model only)
    cl_t, cd_t = _coefficients(
        alpha_t, 0.0, p[P.CLA_T], p[P.EXP_STALL_T], p[P.MSTALL], p[P.CD0_T], p[P.E_W], p[P.AR_T]
    )
    lift_w = qbar * p[P.S_W] * cl_w
    lift_t = qbar * p[P.S_T] * p[P.ETA_T] * cl_t
    drag = qbar * (p[P.S_W] * cd_w + p[P.S_T] * p[P.ETA_T] * cd_t + p[P.F_FUS])
    lift = lift_w + lift_t
    if p[P.PAPER_AOA] > 0.5:
        fx = -drag * math.copysign(1.0, u_air) if u_air != 0.0 else 0.0
        fz = -lift
    else:
        fx = -lift * sg - drag * cg
        fz = -lift * cg + drag * sg
    moment = lift_w * p[P.X_W] - lift_t * p[P.X_T] + drag * p[P.Y_D]
    return fx, fz, moment, lift, alpha_body + p[P.INC_W]
