"""Equations of motion of the 3-DOF longitudinal model (paper Eq. 1-4).

State (earth axes, x forward, z down): x, z, u = xdot, w = zdot, theta, q, tau, tau_dot.
Inputs held over a control sample: F1, F2, tilt-servo command, the disturbance forces
delta_X, delta_Z, delta_theta of Eq. 4, and the wind (forward, down).

    m udot = F_LX + F_TX + delta_X
    m wdot = F_LZ + F_TZ + W + delta_Z
    J qdot = M_L + M_T + M_tau + delta_theta,   M_tau = -J_r tau_ddot   (Eq. 3)
    tau_ddot = wn^2 (tau_c - tau) - 2 zeta wn tau_dot                    (tilt servo)

Sign of Eq. 3: the servo's torque on the nacelles reacts on the fuselage, so angular
momentum J theta_dot + J_r (theta_dot + tau_dot) changes only by external moments and
the body sees -J_r tau_ddot (J includes the nacelles). The paper writes +J_r tau_ddot
without fixing the sign of tau; here tau grows towards helicopter mode.
"""

from __future__ import annotations

import math

import numpy as np

from tiltcli._runtime.jit import hot
from tiltcli.physics import params as P
from tiltcli.physics.aero import aero_forces_path, aero_forces_trig, flight_path, flight_path_near
from tiltcli.physics.atmosphere import density_near, density_scalar
from tiltcli.physics.propulsion import thrust_forces_trig


@hot
def tilt_acceleration(tau: float, tau_dot: float, tau_cmd: float, p: np.ndarray) -> float:
    """Second-order tilt-servo acceleration tau_ddot [rad/s^2]."""
    wn = p[P.WN_TAU]
    return wn * wn * (tau_cmd - tau) - 2.0 * p[P.ZETA_TAU] * wn * tau_dot


@hot(inline=True)
def derivatives_into(state: np.ndarray, inputs: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    """Write d(state)/dt of one run into ``out`` (Eq. 4)."""
    theta, tau, inc_w = state[P.THETA], state[P.TAU], p[P.INC_W]
    derivatives_trig(
        state,
        inputs,
        p,
        out,
        (math.sin(theta), math.cos(theta), math.sin(tau), math.cos(tau)),
        (math.sin(inc_w), math.cos(inc_w)),
        density_scalar(-state[P.Z]),
    )


@hot(inline=True)
def derivatives_trig(
    state: np.ndarray,
    inputs: np.ndarray,
    p: np.ndarray,
    out: np.ndarray,
    trig: tuple[float, float, float, float],
    trig_inc_w: tuple[float, float],
    rho: float,
) -> None:
    """:func:`derivatives_into` with ``trig`` = (sin theta, cos theta, sin tau, cos tau)
    of ``state``, (sin, cos) of the wing incidence and the air density ``rho`` given."""
    u_air = state[P.U] - inputs[P.WIND_U]
    w_air = state[P.W] - inputs[P.WIND_W]
    st, ct = trig[0], trig[1]
    aero = aero_forces_trig(
        state[P.THETA], st, ct, state[P.Q], u_air, w_air, rho, trig_inc_w[0], trig_inc_w[1], p
    )
    derivatives_aero(state, inputs, p, out, trig, (aero[0], aero[1], aero[2]))


@hot(inline=True)
def derivatives_aero(
    state: np.ndarray,
    inputs: np.ndarray,
    p: np.ndarray,
    out: np.ndarray,
    trig: tuple[float, float, float, float],
    aero: tuple[float, float, float],
) -> None:
    """:func:`derivatives_trig` with the aerodynamic force and moment (F_LX, F_LZ, M_L)
    of Eq. 1 at ``state`` given: the thrust (Eq. 2), the tilt servo and Eq. 4, written
    into ``out`` (:func:`derivative_values`)."""
    d = derivative_values(state, inputs, p, trig, aero)
    for i in range(P.N_STATE):
        out[i] = d[i]


@hot(inline=True)
def derivative_values(
    state: np.ndarray,
    inputs: np.ndarray,
    p: np.ndarray,
    trig: tuple[float, float, float, float],
    aero: tuple[float, float, float],
) -> tuple[float, float, float, float, float, float, float, float]:
    """d(state)/dt as a tuple in state order (x, z, u, w, theta, q, tau, tau_dot): Eq. 4
    with the thrust (Eq. 2), the tilt servo and the aerodynamic force and moment
    ``aero`` = (F_LX, F_LZ, M_L) of Eq. 1 at ``state``. A tuple stays in registers: the
    RK4 stages combine it without storing it first (eight scalar stores read back as two
    vector loads stall the load, store forwarding failing, in every stage)."""
    q, tau, tau_dot = state[P.Q], state[P.TAU], state[P.TAU_DOT]
    st, ct, sta, cta = trig
    fxa, fza, ma = aero
    fxt, fzt, mt = thrust_forces_trig(inputs[P.F1], inputs[P.F2], tau, st, ct, sta, cta, p)
    tau_dd = tilt_acceleration(tau, tau_dot, inputs[P.TAU_CMD], p)
    m = p[P.MASS]
    inv_m = 1.0 / m
    return (
        state[P.U],  # x
        state[P.W],  # z
        (fxa + fxt + inputs[P.DELTA_X]) * inv_m,  # u
        (fza + fzt + m * p[P.GRAV] + inputs[P.DELTA_Z]) * inv_m,  # w
        q,  # theta
        (ma + mt - p[P.J_R] * tau_dd + inputs[P.DELTA_THETA]) / p[P.IYY],  # q
        tau_dot,  # tau
        tau_dd,  # tau_dot
    )


#: largest angle step [rad] for which :func:`sincos_near` uses its series: the first term
#: left out, d^9 / 9!, is then under 1.5e-21
SINCOS_SERIES_MAX = 0.02
# the series' coefficients, -1/3!, 1/5!, -1/7! and -1/2!, 1/4!, -1/6!, 1/8! (multiplied,
# not divided by: a division by a constant is a division in the compiled code)
_S3, _S5, _S7 = -1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0
_C2, _C4, _C6, _C8 = -0.5, 1.0 / 24.0, -1.0 / 720.0, 1.0 / 40320.0


@hot(inline=True)
def sincos_near(x: float, x0: float, sin0: float, cos0: float) -> tuple[float, float]:
    """(sin x, cos x) from sin0 = sin x0, cos0 = cos x0 of a nearby angle: the angle-sum
    formulas with the Taylor series of sin d and cos d - 1, d = x - x0, to d^8 (the RK4
    stages of one step turn theta and tau by ~1e-3 rad); the library's sin and cos when
    |d| > :data:`SINCOS_SERIES_MAX`. Equal to them within an ulp."""
    d = x - x0
    if abs(d) > SINCOS_SERIES_MAX:
        return math.sin(x), math.cos(x)
    d2 = d * d
    sin_d = d + d * d2 * (_S3 + d2 * (_S5 + d2 * _S7))
    cos_d_m1 = d2 * (_C2 + d2 * (_C4 + d2 * (_C6 + d2 * _C8)))
    return sin0 + (sin0 * cos_d_m1 + cos0 * sin_d), cos0 + (cos0 * cos_d_m1 - sin0 * sin_d)


@hot(inline=True)
def _stage(
    tmp: np.ndarray,
    inputs: np.ndarray,
    p: np.ndarray,
    anchor: tuple[float, float, float, float, float, float, float, float],
    trig_inc_w: tuple[float, float],
    path0: tuple[float, float, float],
    direct: bool,
) -> tuple[
    tuple[float, float, float, float, float, float, float, float], tuple[float, float, float]
]:
    """One later RK4 stage at ``tmp``: its trigonometry and density from the step's start
    ``anchor`` = (theta0, sin, cos, tau0, sin, cos, altitude0, rho0), its flight-path
    angle from ``path0`` = (u, w air-relative, gamma) of an earlier stage
    (:func:`tiltcli.physics.aero.flight_path_near`; ``direct``: atan2 itself). Returns
    this stage's derivative (:func:`derivative_values`) and its (u, w, gamma)."""
    theta0, st0, ct0, tau0, sta0, cta0, alt0, rho0 = anchor
    st, ct = sincos_near(tmp[P.THETA], theta0, st0, ct0)
    sta, cta = sincos_near(tmp[P.TAU], tau0, sta0, cta0)
    rho = density_near(-tmp[P.Z], alt0, rho0)
    u_air = tmp[P.U] - inputs[P.WIND_U]
    w_air = tmp[P.W] - inputs[P.WIND_W]
    if direct:
        path = flight_path(u_air, w_air, p)
    else:
        path = flight_path_near(u_air, w_air, path0[0], path0[1], path0[2], p)
    aero = aero_forces_path(
        tmp[P.THETA], st, ct, tmp[P.Q], u_air, path, rho, trig_inc_w[0], trig_inc_w[1], p
    )
    d = derivative_values(tmp, inputs, p, (st, ct, sta, cta), (aero[0], aero[1], aero[2]))
    return d, (u_air, w_air, path[2])


@hot
def state_trig(state: np.ndarray, p: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """(sin theta, cos theta, sin tau, cos tau, sin i_w, cos i_w) of ``state``."""
    theta, tau, inc_w = state[P.THETA], state[P.TAU], p[P.INC_W]
    return (
        math.sin(theta),
        math.cos(theta),
        math.sin(tau),
        math.cos(tau),
        math.sin(inc_w),
        math.cos(inc_w),
    )


@hot
def rk4_step(
    state: np.ndarray, inputs: np.ndarray, p: np.ndarray, dt: float, work: np.ndarray
) -> None:
    """Advance ``state`` in place by one classical RK4 step with inputs held.

    ``work`` is scratch of shape (5, N_STATE) (its last row holds the stage input; the
    stage derivatives are tuples). The first stage is
    :func:`derivatives_into` itself; the three later ones, within one step of it, take
    sin and cos of theta and tau, the density and the flight-path angle from it
    (:func:`sincos_near`, :func:`tiltcli.physics.atmosphere.density_near`,
    :func:`tiltcli.physics.aero.flight_path_near`: the same values within an ulp or two,
    without the library calls). Classical RK4 (Eq. 4 integrated with the controls held
    over the step)."""
    rho0 = density_scalar(-state[P.Z])
    rk4_step_shared(state, inputs, p, dt, work, state_trig(state, p), rho0, (0.0, 0.0, 0.0), False)


@hot
def rk4_step_shared(
    state: np.ndarray,
    inputs: np.ndarray,
    p: np.ndarray,
    dt: float,
    work: np.ndarray,
    trig0: tuple[float, float, float, float, float, float],
    rho0: float,
    aero0: tuple[float, float, float],
    have_aero0: bool,
) -> None:
    """:func:`rk4_step` with :func:`state_trig` and the density of ``state`` given and,
    when ``have_aero0``, its Eq. 1 force and moment ``aero0`` (the control law evaluated
    them at the same state and air-relative velocity in this sample)."""
    tmp = work[4]  # the stage input; the stage derivatives are tuples (in registers)
    st0, ct0, sta0, cta0, siw, ciw = trig0
    trig_inc_w = (siw, ciw)
    anchor = (state[P.THETA], st0, ct0, state[P.TAU], sta0, cta0, -state[P.Z], rho0)
    # the flight-path angle of the first stage that computes one with atan2 (the second
    # when the law's evaluation stands for the first) seeds the later stages' series
    u0_air = state[P.U] - inputs[P.WIND_U]
    w0_air = state[P.W] - inputs[P.WIND_W]
    path0 = (u0_air, w0_air, 0.0)
    if have_aero0:
        k1 = derivative_values(state, inputs, p, (st0, ct0, sta0, cta0), aero0)
    else:
        fp0 = flight_path(u0_air, w0_air, p)
        aero = aero_forces_path(
            state[P.THETA], st0, ct0, state[P.Q], u0_air, fp0, rho0, siw, ciw, p
        )
        k1 = derivative_values(
            state, inputs, p, (st0, ct0, sta0, cta0), (aero[0], aero[1], aero[2])
        )
        path0 = (u0_air, w0_air, fp0[2])
    for i in range(P.N_STATE):
        tmp[i] = state[i] + 0.5 * dt * k1[i]
    k2, path2 = _stage(tmp, inputs, p, anchor, trig_inc_w, path0, have_aero0)
    if have_aero0:
        path0 = path2
    for i in range(P.N_STATE):
        tmp[i] = state[i] + 0.5 * dt * k2[i]
    k3 = _stage(tmp, inputs, p, anchor, trig_inc_w, path0, False)[0]
    for i in range(P.N_STATE):
        tmp[i] = state[i] + dt * k3[i]
    k4 = _stage(tmp, inputs, p, anchor, trig_inc_w, path0, False)[0]
    for i in range(P.N_STATE):
        state[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@hot
def _derivatives_batch(
    states: np.ndarray, inputs: np.ndarray, params: np.ndarray, out: np.ndarray
) -> None:
    for k in range(states.shape[0]):
        derivatives_into(states[k], inputs[k], params[k], out[k])


def derivatives(states: np.ndarray, inputs: np.ndarray, params: np.ndarray) -> np.ndarray:
    """Batched equations of motion: arrays [N, 8], [N, 8], [N, N_PARAM] (or one vector
    broadcast to every run) -> d(state)/dt [N, 8]."""
    states = np.atleast_2d(np.asarray(states, float))
    n = states.shape[0]
    inputs = np.broadcast_to(np.atleast_2d(np.asarray(inputs, float)), (n, P.N_INPUT)).copy()
    params = np.broadcast_to(np.atleast_2d(np.asarray(params, float)), (n, P.N_PARAM)).copy()
    out = np.empty_like(states)
    _derivatives_batch(np.ascontiguousarray(states), inputs, params, out)
    return out
