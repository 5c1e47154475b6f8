"""International Standard Atmosphere (ISO 2533:1975 / ICAO Doc 7488), 0-20 km.

Troposphere (0-11 km): T = T0 - L h, p = p0 (T/T0)^(g0 / (R L)).
Lower stratosphere (11-20 km): isothermal, p = p11 exp(-g0 (h - 11 km) / (R T11)).
Geopotential altitude is used throughout (the difference is < 0.2 % below 20 km).
"""

from __future__ import annotations

import math

import numpy as np

from tiltcli._runtime.jit import hot

T0_K = 288.15
P0_PA = 101325.0
RHO0_KG_M3 = 1.225
LAPSE_K_M = 0.0065
R_J_KG_K = 287.05287
G0_M_S2 = 9.80665
GAMMA = 1.4
H_TROPOPAUSE_M = 11000.0
#: the troposphere's pressure exponent g0 / (R L)
PRESSURE_EXPONENT = G0_M_S2 / (R_J_KG_K * LAPSE_K_M)
T11_K = T0_K - LAPSE_K_M * H_TROPOPAUSE_M
P11_PA = P0_PA * (T11_K / T0_K) ** PRESSURE_EXPONENT


@hot
def isa_scalar(altitude_m: float) -> tuple[float, float, float]:
    """Temperature [K], pressure [Pa] and density [kg/m^3] at one geopotential altitude."""
    if altitude_m <= H_TROPOPAUSE_M:
        t = T0_K - LAPSE_K_M * altitude_m
        # (T/T0)^n as exp(n log1p(-L h / T0)): 4e-16 relative instead of pow's 1e-15, and
        # a quarter faster (it is evaluated seven times per control sample)
        p = P0_PA * math.exp(PRESSURE_EXPONENT * math.log1p(-LAPSE_K_M * altitude_m / T0_K))
    else:
        t = T11_K
        p = P11_PA * math.exp(-G0_M_S2 * (altitude_m - H_TROPOPAUSE_M) / (R_J_KG_K * T11_K))
    return t, p, p / (R_J_KG_K * t)


@hot
def density_scalar(altitude_m: float) -> float:
    """ISA density [kg/m^3] at one geopotential altitude [m]."""
    return isa_scalar(altitude_m)[2]


def isa(altitude_m: np.ndarray | float) -> dict[str, np.ndarray]:
    """ISA properties for an array of altitudes (leading batch axis).

    Returns
    -------
    dict with ``temperature_k``, ``pressure_pa``, ``density_kg_m3``, ``speed_of_sound_m_s``.
    """
    h = np.atleast_1d(np.asarray(altitude_m, dtype=float))
    if np.any(~np.isfinite(h)) or np.any(h < -1000) or np.any(h > 20000):
        raise ValueError("ISA altitude must be finite and within -1000 m to 20000 m")
    out = np.array([isa_scalar(float(v)) for v in h.ravel()]).reshape((*h.shape, 3))
    t, p, rho = out[..., 0], out[..., 1], out[..., 2]
    return {
        "temperature_k": t,
        "pressure_pa": p,
        "density_kg_m3": rho,
        "speed_of_sound_m_s": np.sqrt(GAMMA * R_J_KG_K * t),
    }
