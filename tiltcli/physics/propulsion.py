"""Thrust groups, lever arms and rotor power (paper Eq. 2, 3 and section 4.3).

Lever arms. A thrust F at tilt tau (90 deg = up, 0 = forward) acting through a pivot at
body position (x, z) (z down) gives the nose-up moment F (x sin tau + z cos tau): the
hub offset along the thrust line adds nothing. Hence the exact arms

    g(tau) =  x1 sin tau + z1 cos tau          (wing group F1, ahead of the CG)
    h(tau) = -x2 sin tau - z2 cos tau          (tail group F2, behind the CG)

and Eq. 2's M_T = F1 g(tau) - F2 h(tau). The paper's linear form interpolates g and h
linearly in tau between the same end values g(0), g(90 deg).

Rotor power, momentum theory with forward flight (Glauert; Leishman 2006, Eq. 2.120
and 3.21): T = 2 rho A v_i sqrt((V_ax + v_i)^2 + V_ed^2),
P = kappa T v_i + T V_ax + (sigma C_d0 / 8) rho A (Omega R)^3 (1 + 4.65 mu^2).
"""

from __future__ import annotations

import math

import numpy as np

from tiltcli._runtime.jit import hot
from tiltcli.physics import params as P


@hot
def lever_arms(tau: float, p: np.ndarray) -> tuple[float, float]:
    """g(tau), h(tau) [m] of the wing and tail thrust groups (Eq. 2)."""
    return lever_arms_trig(tau, math.sin(tau), math.cos(tau), p)


@hot
def lever_arms_trig(
    tau: float, sin_tau: float, cos_tau: float, p: np.ndarray
) -> tuple[float, float]:
    """:func:`lever_arms` with sin(tau) and cos(tau) given (the linear form uses tau)."""
    if p[P.LINEAR_ARMS] > 0.5:
        frac = tau / (0.5 * math.pi)
        g0, g90 = p[P.Z1], p[P.X1]
        h0, h90 = -p[P.Z2], -p[P.X2]
        return g0 + (g90 - g0) * frac, h0 + (h90 - h0) * frac
    return p[P.X1] * sin_tau + p[P.Z1] * cos_tau, -p[P.X2] * sin_tau - p[P.Z2] * cos_tau


@hot
def thrust_line(
    sin_theta: float, cos_theta: float, sin_tau: float, cos_tau: float
) -> tuple[float, float]:
    """(sin phi, cos phi) of the thrust line phi = theta + tau from the angle-sum
    formulas (Eq. 2)."""
    return sin_theta * cos_tau + cos_theta * sin_tau, cos_theta * cos_tau - sin_theta * sin_tau


@hot
def thrust_forces(
    f1: float, f2: float, theta: float, tau: float, p: np.ndarray
) -> tuple[float, float, float]:
    """(F_TX, F_TZ, M_T) of Eq. 2, earth axes z down."""
    st, ct = math.sin(theta), math.cos(theta)
    return thrust_forces_trig(f1, f2, tau, st, ct, math.sin(tau), math.cos(tau), p)


@hot
def thrust_forces_trig(
    f1: float,
    f2: float,
    tau: float,
    sin_theta: float,
    cos_theta: float,
    sin_tau: float,
    cos_tau: float,
    p: np.ndarray,
) -> tuple[float, float, float]:
    """:func:`thrust_forces` with the sines and cosines of theta and tau given."""
    g, h = lever_arms_trig(tau, sin_tau, cos_tau, p)
    total = f1 + f2
    sphi, cphi = thrust_line(sin_theta, cos_theta, sin_tau, cos_tau)
    return total * cphi, -total * sphi, f1 * g - f2 * h


# --- rotor power: momentum theory, one model for the corridor and the plant ----------
#: the induced-velocity solves stop after a Newton step under this fraction of v_i: the
#: error left after it is of the order of the step squared (quadratic convergence, about
#: 1e-14 of v_i), and a solve started from the last sample's v_i takes two steps
INFLOW_TOLERANCE = 1e-7
#: Newton iterations at most per solve (a cold start from the hover guess needs ~10-20)
INFLOW_ITERATIONS = 60
#: the relative margin below the power available at which the power-limited thrust is
#: set, so that the power that thrust needs never exceeds the power available by rounding
POWER_LIMIT_MARGIN = 1e-12


@hot
def rotor_induced_velocity(
    thrust_n: float,
    v_axial_m_s: float,
    v_edge_m_s: float,
    rho: float,
    area_m2: float,
    guess_m_s: float,
) -> float:
    """Induced velocity v_i [m/s] of one rotor of thrust ``thrust_n`` >= 0 (Glauert,
    Leishman 2006 Eq. 3.21): T = 2 rho A v_i sqrt((V_ax + v_i)^2 + V_ed^2), by Newton from
    ``guess_m_s`` (NaN or <= 0: the hover value sqrt(T / (2 rho A)), which lies above the
    root, where the convex residual makes Newton monotone)."""
    if thrust_n <= 0.0:
        return 0.0
    k = 2.0 * rho * area_m2
    vi = guess_m_s
    if not (vi > 0.0):
        vi = math.sqrt(thrust_n / k) + max(-v_axial_m_s, 0.0)
    for _ in range(INFLOW_ITERATIONS):
        a = v_axial_m_s + vi
        u = math.sqrt(a * a + v_edge_m_s * v_edge_m_s)
        res = k * vi * u - thrust_n
        slope = k * (u + vi * a / u)
        step = res / slope
        vi = max(vi - step, 0.5 * vi)
        if abs(step) <= INFLOW_TOLERANCE * vi:
            break
    return vi


@hot
def rotor_power_from_inflow(
    thrust_n: float,
    vi_m_s: float,
    v_axial_m_s: float,
    v_edge_m_s: float,
    rho: float,
    p: np.ndarray,
) -> float:
    """Shaft power [W] of one rotor at thrust ``thrust_n`` and induced velocity ``vi_m_s``
    (section 4.3; Leishman 2006 Eq. 2.120, 5.60): kappa T v_i + T V_ax + profile power
    (sigma C_d0 / 8) rho A (Omega R)^3 (1 + 4.65 mu^2), mu = V_ed / (Omega R)."""
    mu = v_edge_m_s / p[P.TIP_SPEED]
    profile = p[P.PROFILE_POWER_SL] * rho * (1.0 + 4.65 * mu * mu)
    return p[P.KAPPA] * thrust_n * vi_m_s + thrust_n * v_axial_m_s + profile


@hot
def rotor_power(
    thrust_n: float,
    v_axial_m_s: float,
    v_edge_m_s: float,
    rho: float,
    p: np.ndarray,
    guess_m_s: float,
) -> tuple[float, float]:
    """(shaft power [W], induced velocity [m/s]) of one rotor of the aircraft ``p`` at
    thrust ``thrust_n``; ``guess_m_s`` seeds the inflow solve (NaN: cold)."""
    vi = rotor_induced_velocity(thrust_n, v_axial_m_s, v_edge_m_s, rho, p[P.ROTOR_AREA], guess_m_s)
    return rotor_power_from_inflow(thrust_n, vi, v_axial_m_s, v_edge_m_s, rho, p), vi


@hot
def rotor_thrust_at_power(
    power_w: float,
    v_axial_m_s: float,
    v_edge_m_s: float,
    rho: float,
    p: np.ndarray,
    guess_m_s: float,
) -> tuple[float, float]:
    """(thrust [N], induced velocity [m/s]) of one rotor whose shaft power is
    ``power_w``: the inverse of :func:`rotor_power`, solved in v_i (T(v_i) and P(v_i) are
    explicit), set :data:`POWER_LIMIT_MARGIN` below the power so that the thrust's power
    never exceeds it. 0 when the profile power alone takes it all."""
    area = p[P.ROTOR_AREA]
    k = 2.0 * rho * area
    kappa = p[P.KAPPA]
    target = power_w * (1.0 - POWER_LIMIT_MARGIN)
    mu = v_edge_m_s / p[P.TIP_SPEED]
    profile = p[P.PROFILE_POWER_SL] * rho * (1.0 + 4.65 * mu * mu)
    spare = target - profile
    if spare <= 0.0:
        return 0.0, 0.0
    vi = guess_m_s
    floor = max(-v_axial_m_s / kappa, 0.0)  # below, the rotor would absorb power (Glauert fails)
    if not (vi > floor):
        vi = (spare / (kappa * k)) ** (1.0 / 3.0) + floor  # hover value: above the root
    thrust = 0.0
    for _ in range(INFLOW_ITERATIONS):
        a = v_axial_m_s + vi
        u = math.sqrt(a * a + v_edge_m_s * v_edge_m_s)
        thrust = k * vi * u
        lever = kappa * vi + v_axial_m_s
        res = thrust * lever - spare
        slope = k * (u + vi * a / u) * lever + kappa * thrust
        step = res / slope
        vi = max(vi - step, 0.5 * (vi + floor))
        if abs(step) <= INFLOW_TOLERANCE * vi:
            break
    a = v_axial_m_s + vi
    thrust = k * vi * math.sqrt(a * a + v_edge_m_s * v_edge_m_s)
    # the last step leaves v_i within the tolerance: keep the thrust on the safe side
    while thrust * (kappa * vi + v_axial_m_s) > spare and vi > floor:
        vi = vi * (1.0 - 4.0 * POWER_LIMIT_MARGIN)
        a = v_axial_m_s + vi
        thrust = k * vi * math.sqrt(a * a + v_edge_m_s * v_edge_m_s)
    return thrust, vi


@hot
def inflow_components(
    airspeed_u_m_s: float, airspeed_w_m_s: float, sin_phi: float, cos_phi: float
) -> tuple[float, float]:
    """(axial, edgewise) inflow [m/s] of a disk whose thrust points at phi = theta + tau
    above the horizontal, in the air-relative velocity (u, w) (earth axes, w down): the
    axial part V . e_T with e_T = (cos phi, -sin phi), the edgewise part the rest."""
    axial = airspeed_u_m_s * cos_phi - airspeed_w_m_s * sin_phi
    edge = abs(airspeed_u_m_s * sin_phi + airspeed_w_m_s * cos_phi)
    return axial, edge


@hot
def rotor_power_batch(
    thrust_n: np.ndarray,
    v_axial_m_s: np.ndarray,
    v_edge_m_s: np.ndarray,
    rho: np.ndarray,
    p: np.ndarray,
    out: np.ndarray,
) -> None:
    """:func:`rotor_power` of one rotor over flat arrays (cold starts), into ``out``."""
    for i in range(thrust_n.shape[0]):
        out[i] = rotor_power(thrust_n[i], v_axial_m_s[i], v_edge_m_s[i], rho[i], p, math.nan)[0]


def _rotor_params(config) -> np.ndarray:
    """The packed parameter vector of ``config`` (the power model reads its rotor slots)."""
    return P.pack(config)


def rotor_power_w(thrust_n, speed_m_s, disk_angle_rad, rho, config) -> np.ndarray:
    """Shaft power [W] required by all rotors together for total thrust ``thrust_n``
    (shared equally), in level flight at ``speed_m_s``: the plant's model
    (:func:`rotor_power`, one rotor) times the number of rotors.

    ``disk_angle_rad`` is the thrust direction above the flight path (theta + tau in
    level flight); the axial inflow is V cos(angle), the edgewise V |sin(angle)|.
    """
    pr = config.aircraft.propulsion
    n = pr.wing_engines + pr.tail_engines
    t, v, ang, r = np.broadcast_arrays(
        np.asarray(thrust_n, float) / n,
        np.asarray(speed_m_s, float),
        np.asarray(disk_angle_rad, float),
        np.asarray(rho, float),
    )
    vax = v * np.cos(ang)
    ved = np.abs(v * np.sin(ang))
    flat = [np.ascontiguousarray(a, dtype=float).ravel() for a in (t, vax, ved, r)]
    out = np.empty(flat[0].shape[0])
    rotor_power_batch(*flat, _rotor_params(config), out)
    return n * out.reshape(t.shape)


def power_available_w(altitude_density_ratio, config) -> np.ndarray:
    """Shaft power available [W] from all engines at density ratio sigma (section 2.4)."""
    pr = config.aircraft.propulsion
    n = pr.wing_engines + pr.tail_engines
    return (
        n
        * pr.engine_power_kw
        * 1e3
        * pr.transmission_efficiency
        * np.asarray(altitude_density_ratio) ** pr.power_lapse_exponent
    )


@hot
def rotor_power_available(rho: float, p: np.ndarray) -> float:
    """Shaft power [W] one engine delivers to its rotor at density ``rho`` (section 2.4):
    P_TO eta (rho / rho_0)^n, the same lapse as :func:`power_available_w`."""
    return p[P.ROTOR_POWER_SL] * (rho / p[P.RHO0]) ** p[P.POWER_LAPSE]
