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


def induced_velocity(thrust_n, v_axial_m_s, v_edge_m_s, rho, disk_area_m2, iterations: int = 60):
    """Induced velocity v_i [m/s] from Glauert's momentum theory, solved by fixed-point
    iteration with damping. Arrays broadcast; thrust >= 0."""
    T = np.asarray(thrust_n, float)
    vax = np.asarray(v_axial_m_s, float)
    ved = np.asarray(v_edge_m_s, float)
    vh2 = T / (2.0 * rho * disk_area_m2)
    vi = np.sqrt(np.maximum(vh2, 0.0)) + 0.0 * vax + 0.0 * ved
    for _ in range(iterations):
        new = vh2 / np.maximum(np.sqrt((vax + vi) ** 2 + ved**2), 1e-9)
        vi = 0.5 * vi + 0.5 * new
    return vi


def rotor_power_w(thrust_n, speed_m_s, disk_angle_rad, rho, config) -> np.ndarray:
    """Shaft power [W] required by all rotors together for total thrust ``thrust_n``.

    ``disk_angle_rad`` is the thrust direction above the horizontal (theta + tau);
    the axial inflow is V cos(angle), the edgewise V sin(angle).
    """
    pr = config.aircraft.propulsion
    n = pr.wing_engines + pr.tail_engines
    area = n * math.pi * (0.5 * pr.rotor_diameter_m) ** 2
    v = np.asarray(speed_m_s, float)
    vax = v * np.cos(disk_angle_rad)
    ved = np.abs(v * np.sin(disk_angle_rad))
    vi = induced_velocity(thrust_n, vax, ved, rho, area)
    mu = ved / pr.tip_speed_m_s
    profile = (
        pr.rotor_solidity
        * pr.blade_cd0
        / 8.0
        * rho
        * area
        * pr.tip_speed_m_s**3
        * (1 + 4.65 * mu**2)
    )
    T = np.asarray(thrust_n, float)
    return pr.induced_power_factor * T * vi + T * vax + profile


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
