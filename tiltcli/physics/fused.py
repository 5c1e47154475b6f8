"""The fused fast kernels of the engine, the law and the filters: the reference physics
(:mod:`tiltcli.physics.aero` Eq. 1, :mod:`tiltcli.physics.dynamics` Eq. 4) evaluated
sharing what one sample or one RK4 step computes more than once.

* :func:`rk4_step`: classical RK4 of :func:`tiltcli.physics.dynamics.derivatives_into`
  whose later stages take sin and cos of theta and tau, the density and the flight-path
  angle from the step's start by short series (:func:`sincos_near`,
  :func:`density_near`, :func:`flight_path_near`: the same values within an ulp or two,
  without the library calls); :func:`rk4_step_shared` with the start's trigonometry, and
  the control law's Eq. 1 evaluation at the same state, given.
* :func:`aero_forces_trig`, :func:`aero_forces_rho`: Eq. 1
  (:func:`tiltcli.physics.aero.aero_forces_path`) with the attitude's sine and cosine or
  the density given (the law evaluates the model several times at one attitude).

Every kernel here is held to the reference at random states by
``tests/test_engine_shortcuts.py`` and ``tests/test_integrator.py``.
"""

from __future__ import annotations

import math

import numpy as np

from tiltcli._runtime.jit import hot
from tiltcli.physics import params as P
from tiltcli.physics.aero import aero_forces_path, flight_path
from tiltcli.physics.atmosphere import (
    H_TROPOPAUSE_M,
    LAPSE_K_M,
    PRESSURE_EXPONENT,
    T0_K,
    density_scalar,
)
from tiltcli.physics.dynamics import derivative_values

# density ratio across a small climb in the troposphere: rho(h)/rho(h0) = (1 + x)^m with
# x = -L (h - h0) / T(h0) and m = g0 / (R L) - 1; its binomial series to x^3 is used for
# |x| <= DENSITY_SERIES_MAX, where the first term left out, m (m-1) (m-2) (m-3) / 24 x^4,
# is under 2e-20: far below half an ulp of the ratio (1.1e-16)
_M = PRESSURE_EXPONENT - 1.0
_D2 = _M * (_M - 1.0) / 2.0
_D3 = _D2 * (_M - 2.0) / 3.0
DENSITY_SERIES_MAX = 1e-5


@hot
def density_near(altitude_m: float, altitude0_m: float, rho0: float) -> float:
    """ISA density [kg/m^3] at ``altitude_m`` from ``rho0`` = density at the nearby
    ``altitude0_m``: rho0 (T/T0)^m as a binomial series in the temperature change (the
    RK4 stages of one step lie within a metre of its start); :func:`density_scalar`
    itself for larger steps or above the tropopause. Equal to it within an ulp or two."""
    t0 = T0_K - LAPSE_K_M * altitude0_m
    x = -LAPSE_K_M * (altitude_m - altitude0_m) / t0
    if abs(x) > DENSITY_SERIES_MAX or max(altitude_m, altitude0_m) > H_TROPOPAUSE_M:
        return density_scalar(altitude_m)
    return rho0 * (1.0 + x * (_M + x * (_D2 + x * _D3)))


#: largest turn of the velocity, tan(gamma - gamma0), for which :func:`flight_path_near`
#: uses its series: the first term left out, r^9 / 9, is then under 2.2e-22 rad
ATAN_SERIES_MAX = 0.005
_A3, _A5, _A7 = -1.0 / 3.0, 0.2, -1.0 / 7.0


@hot(inline=True)
def flight_path_near(
    u_air: float, w_air: float, u0_air: float, w0_air: float, gamma0: float, p: np.ndarray
) -> tuple[float, float, float, float, float]:
    """:func:`flight_path` from gamma0 = flight-path angle of a nearby velocity (u0, w0),
    as the RK4 stages of one step are: gamma = gamma0 + atan(r), r = tan of the angle
    between the two velocities = (w0 u - u0 w) / (u0 u + w0 w), atan by its series to
    r^7; :func:`flight_path` itself (atan2) for larger turns. Equal to it within an ulp
    of the angle of attack."""
    v2 = u_air * u_air + w_air * w_air
    dot = u0_air * u_air + w0_air * w_air
    cross = w0_air * u_air - u0_air * w_air
    # gamma0 must be atan2's own (the nearby velocity above flight_path's 1e-12 floor)
    anchored = u0_air * u0_air + w0_air * w0_air > 1e-12 and v2 > 1e-12 and dot > 0.0
    if p[P.PAPER_AOA] > 0.5 or not (anchored and abs(cross) <= ATAN_SERIES_MAX * dot):
        return flight_path(u_air, w_air, p)
    inv_v = 1.0 / math.sqrt(v2)
    r = cross / dot
    r2 = r * r
    gamma = gamma0 + (r + r * r2 * (_A3 + r2 * (_A5 + r2 * _A7)))
    if gamma > math.pi:  # atan2's range (flying backwards, w ~ 0)
        gamma -= 2.0 * math.pi
    elif gamma <= -math.pi:
        gamma += 2.0 * math.pi
    return v2, inv_v, gamma, -w_air * inv_v, u_air * inv_v


@hot(inline=True)
def aero_forces_rho(
    theta: float, q_rate: float, u_air: float, w_air: float, rho: float, p: np.ndarray
) -> tuple[float, float, float, float, float]:
    """:func:`aero_forces` at a given air density ``rho`` [kg/m^3] (the controller
    evaluates the model twice per sample at one altitude)."""
    inc_w = p[P.INC_W]
    return aero_forces_trig(
        theta,
        math.sin(theta),
        math.cos(theta),
        q_rate,
        u_air,
        w_air,
        rho,
        math.sin(inc_w),
        math.cos(inc_w),
        p,
    )


@hot(inline=True)
def aero_forces_trig(
    theta: float,
    sin_theta: float,
    cos_theta: float,
    q_rate: float,
    u_air: float,
    w_air: float,
    rho: float,
    sin_inc_w: float,
    cos_inc_w: float,
    p: np.ndarray,
) -> tuple[float, float, float, float, float]:
    """:func:`aero_forces_rho` with sin(theta), cos(theta) and sin, cos of the wing
    incidence i_w given (Eq. 1): the body and wing angles of attack alpha = theta - gamma
    and alpha + i_w get their sine and cosine from the angle-sum formulas (gamma's from
    the velocity), so one evaluation calls only atan2, the tail's sine and cosine and the
    two stall blends' exponentials. Callers that know sin(theta) already (the RK4 stages,
    the control law's three evaluations at one attitude) share it."""
    path = flight_path(u_air, w_air, p)
    return aero_forces_path(
        theta, sin_theta, cos_theta, q_rate, u_air, path, rho, sin_inc_w, cos_inc_w, p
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
    (:func:`tiltcli.physics.fused.flight_path_near`; ``direct``: atan2 itself). Returns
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
    (:func:`sincos_near`, :func:`tiltcli.physics.fused.density_near`,
    :func:`tiltcli.physics.fused.flight_path_near`: the same values within an ulp or two,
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
