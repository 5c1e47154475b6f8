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

import numpy as np

from tiltcli.jit import hot
from tiltcli.physics import params as P
from tiltcli.physics.aero import aero_forces
from tiltcli.physics.propulsion import thrust_forces


@hot
def tilt_acceleration(tau: float, tau_dot: float, tau_cmd: float, p: np.ndarray) -> float:
    """Second-order tilt-servo acceleration tau_ddot [rad/s^2]."""
    wn = p[P.WN_TAU]
    return wn * wn * (tau_cmd - tau) - 2.0 * p[P.ZETA_TAU] * wn * tau_dot


@hot(inline=True)
def derivatives_into(state: np.ndarray, inputs: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    """Write d(state)/dt of one run into ``out`` (Eq. 4)."""
    theta, q, tau, tau_dot = state[P.THETA], state[P.Q], state[P.TAU], state[P.TAU_DOT]
    u_air = state[P.U] - inputs[P.WIND_U]
    w_air = state[P.W] - inputs[P.WIND_W]
    fxa, fza, ma, _, _ = aero_forces(theta, q, u_air, w_air, -state[P.Z], p)
    fxt, fzt, mt = thrust_forces(inputs[P.F1], inputs[P.F2], theta, tau, p)
    tau_dd = tilt_acceleration(tau, tau_dot, inputs[P.TAU_CMD], p)
    m = p[P.MASS]
    out[P.X] = state[P.U]
    out[P.Z] = state[P.W]
    out[P.U] = (fxa + fxt + inputs[P.DELTA_X]) / m
    out[P.W] = (fza + fzt + m * p[P.GRAV] + inputs[P.DELTA_Z]) / m
    out[P.THETA] = q
    out[P.Q] = (ma + mt - p[P.J_R] * tau_dd + inputs[P.DELTA_THETA]) / p[P.IYY]
    out[P.TAU] = tau_dot
    out[P.TAU_DOT] = tau_dd


@hot
def rk4_step(
    state: np.ndarray, inputs: np.ndarray, p: np.ndarray, dt: float, work: np.ndarray
) -> None:
    """Advance ``state`` in place by one classical RK4 step with inputs held.

    ``work`` is scratch of shape (5, N_STATE)."""
    k1, k2, k3, k4, tmp = work[0], work[1], work[2], work[3], work[4]
    n = state.shape[0]
    derivatives_into(state, inputs, p, k1)
    for i in range(n):
        tmp[i] = state[i] + 0.5 * dt * k1[i]
    derivatives_into(tmp, inputs, p, k2)
    for i in range(n):
        tmp[i] = state[i] + 0.5 * dt * k2[i]
    derivatives_into(tmp, inputs, p, k3)
    for i in range(n):
        tmp[i] = state[i] + dt * k3[i]
    derivatives_into(tmp, inputs, p, k4)
    for i in range(n):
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
