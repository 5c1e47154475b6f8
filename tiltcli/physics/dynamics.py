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
from tiltcli.physics.aero import aero_forces_path, flight_path
from tiltcli.physics.atmosphere import density_scalar
from tiltcli.physics.propulsion import thrust_forces_trig


@hot
def tilt_acceleration(tau: float, tau_dot: float, tau_cmd: float, p: np.ndarray) -> float:
    """Second-order tilt-servo acceleration tau_ddot [rad/s^2]."""
    wn = p[P.WN_TAU]
    return wn * wn * (tau_cmd - tau) - 2.0 * p[P.ZETA_TAU] * wn * tau_dot


@hot(inline=True)
def derivatives_into(state: np.ndarray, inputs: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    """Write d(state)/dt of one run into ``out`` (Eq. 4): the reference equations of
    motion, Eq. 1 (:func:`tiltcli.physics.aero.aero_forces_path`) and Eq. 2 at the
    state's own trigonometry and density (:mod:`tiltcli.physics.fused` shares them
    between the RK4 stages of one step)."""
    theta, tau, inc_w = state[P.THETA], state[P.TAU], p[P.INC_W]
    st, ct = math.sin(theta), math.cos(theta)
    u_air = state[P.U] - inputs[P.WIND_U]
    w_air = state[P.W] - inputs[P.WIND_W]
    path = flight_path(u_air, w_air, p)
    rho = density_scalar(-state[P.Z])
    aero = aero_forces_path(
        theta, st, ct, state[P.Q], u_air, path, rho, math.sin(inc_w), math.cos(inc_w), p
    )
    trig = (st, ct, math.sin(tau), math.cos(tau))
    d = derivative_values(state, inputs, p, trig, (aero[0], aero[1], aero[2]))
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
