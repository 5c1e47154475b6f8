"""Gust and turbulence wind histories for the engine (paper 3.5 and 7.9).

Kirst & Wang add a disturbance term to Eq. 4 (section 3.5) and ask, in 7.9, what
external disturbance does to the conversion and where stability is lost. This module
builds the engine's wind, sample by sample (:func:`field_wind`, :func:`advance_fields`),
from the two usual standards:

* the discrete 1-cosine gust of CS-25.341(a) / 14 CFR 25.341(a);
* Dryden continuous turbulence, MIL-F-8785C section 3.7 (also MIL-HDBK-1797).

The whole-series numpy builders these are checked against live in
``tests/_reference_gusts.py``.

Conventions
-----------
Wind array
    ``wind[run, sample, 2]``: the air's velocity over the ground in earth axes (x forward,
    z DOWN), m/s; ``[..., 0]`` forward, ``[..., 1]`` down. One value per control sample
    (``dt = 1 / config.control.rate_hz``), held over the sample by the engine, which
    forms the relative wind ``(u - wind_u, w - wind_w)``.
Gust sign (both builders)
    A positive gust is one that *increases* the loads: a HEAD-ON gust (air moving
    towards the aircraft, which flies towards +x) or an UPWARD gust. Both enter the wind
    array negated: ``wind[..., 0] = -u_gust`` (a headwind is a negative forward air
    velocity and raises the airspeed), ``wind[..., 1] = -w_gust`` (z is down).
Axes
    The standards define the gust along the flight path (MIL-F-8785C: body or
    mean-wind axes). The flight path of the conversion is near level (the paper's
    zero-flight-path assumption), so the along-path and vertical components are put on
    the earth x and z axes unchanged; any mean wind is taken along the flight path.
Paragraph numbers
    CS-25 paragraphs are those of CS-25.341(a) (identical numbering in 14 CFR 25.341(a)).
    MIL-F-8785C paragraph numbers (3.7.2 spectra, 3.7.2.1 medium/high-altitude scales
    and intensities, 3.7.3 low-altitude model; Figures 7, 10, 11) follow the citations
    in JSBSim's FGWinds.cpp; check them against the document before quoting them.
Units
    SI throughout. The standards are written in feet and ft/s: every conversion below
    uses the exact foot (0.3048 m) and knot (1852/3600 m/s); altitudes are metres above
    ground, the low-altitude turbulence formulas are evaluated in feet internally.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from tiltcli._runtime.jit import hot
from tiltcli.physics.atmosphere import RHO0_KG_M3, isa

FT_M = 0.3048
"""One international foot in metres (exact)."""
KT_M_S = 1852.0 / 3600.0
"""One knot in m/s (exact)."""

HOVER_AIRSPEED_FLOOR_M_S = 5.0
"""Airspeed floor [m/s] used to convert a spatial gust to time in hover and slow flight.

Both the 1-cosine gust (a profile in penetrated distance) and the Dryden model (frozen
turbulence, MIL-F-8785C 3.7) are defined for forward flight: at zero airspeed the
aircraft would never penetrate the gust. Below this speed the gust field is taken to be
convected past the aircraft at 5 m/s (about 10 kt, a light mean wind), a documented
modelling choice, not part of either standard.
"""

# ----------------------------------------------------------------------------------
# CS-25.341(a): discrete 1-cosine gust
# ----------------------------------------------------------------------------------

CS25_GRADIENT_MIN_M = 9.0
"""CS-25.341(a)(2): smallest gradient distance H, 9 m (30 ft = 9.144 m in 14 CFR 25.341)."""
CS25_GRADIENT_MAX_M = 107.0
"""CS-25.341(a)(2): largest gradient distance H, 107 m (350 ft = 106.68 m in 14 CFR)."""
CS25_GRADIENT_REF_M = 107.0
"""CS-25.341(a)(4): reference gradient of U_ds = U_ref F_g (H / 107)^(1/6), H in m."""

# CS-25.341(a)(5)(i): reference gust velocity at V_C [m/s EAS] against altitude [m]:
# 17.07 m/s (56.0 ft/s) at sea level, linearly to 13.41 m/s (44.0 ft/s) at 4572 m
# (15,000 ft), then linearly to 6.36 m/s (20.86 ft/s) at 18288 m (60,000 ft).
_UREF_ALT_M = np.array([0.0, 4572.0, 18288.0])
_UREF_VC_M_S = np.array([17.07, 13.41, 6.36])
UREF_VD_FACTOR = 0.5
"""CS-25.341(a)(5)(ii): at V_D the reference gust velocities are 0.5 times those at V_C."""


def reference_gust_velocity_m_s(
    altitude_m: np.ndarray | float, speed: Literal["VC", "VD"] = "VC"
) -> np.ndarray:
    """Reference gust velocity U_ref of CS-25.341(a)(5), m/s EAS.

    Parameters
    ----------
    altitude_m : array_like
        Pressure altitude [m]. Below sea level the sea-level value is used; above
        18288 m (60,000 ft) the standard gives no value and a ``ValueError`` is raised.
    speed : {"VC", "VD"}
        Design speed: ``"VC"`` (a)(5)(i) 17.07 m/s EAS at sea level, 13.41 m/s at
        4572 m, 6.36 m/s at 18288 m, linear in between; ``"VD"`` (a)(5)(ii) half of it.

    Returns
    -------
    numpy.ndarray
        U_ref [m/s EAS], the shape of ``altitude_m``.
    """
    h = np.asarray(altitude_m, dtype=float)
    if np.any(~np.isfinite(h)) or np.any(h > _UREF_ALT_M[-1]):
        raise ValueError("CS-25.341(a)(5) defines U_ref up to 18288 m (60,000 ft)")
    if speed not in ("VC", "VD"):
        raise ValueError(f"speed must be 'VC' or 'VD', not {speed!r}")
    u = np.interp(h, _UREF_ALT_M, _UREF_VC_M_S)
    return u * (UREF_VD_FACTOR if speed == "VD" else 1.0)


def design_gust_velocity_m_s(
    gradient_m: np.ndarray | float,
    altitude_m: np.ndarray | float,
    fg: np.ndarray | float,
    speed: Literal["VC", "VD"] = "VC",
) -> np.ndarray:
    """Design gust velocity U_ds = U_ref F_g (H / 107)^(1/6), CS-25.341(a)(4), m/s EAS.

    (14 CFR 25.341(a)(4) writes (H / 350)^(1/6) with H in ft; 350 ft is 106.68 m, so
    the metric and imperial texts differ by (107 / 106.68)^(1/6) - 1 = 0.05 %.)

    Parameters
    ----------
    gradient_m : array_like
        Gradient distance H [m], within 9-107 m (CS-25.341(a)(2)).
    altitude_m : array_like
        Altitude [m] for U_ref (:func:`reference_gust_velocity_m_s`).
    fg : array_like
        Flight profile alleviation factor (:func:`flight_profile_alleviation`).
    speed : {"VC", "VD"}
        Design speed for U_ref.

    Returns
    -------
    numpy.ndarray
        U_ds [m/s EAS]; convert with :func:`eas_to_tas` before building a wind array.
    """
    h_grad = np.asarray(gradient_m, dtype=float)
    if np.any(h_grad < CS25_GRADIENT_MIN_M) or np.any(h_grad > CS25_GRADIENT_MAX_M):
        raise ValueError("CS-25.341(a)(2): the gradient distance H is 9 m to 107 m")
    uref = reference_gust_velocity_m_s(altitude_m, speed)
    return uref * np.asarray(fg, dtype=float) * (h_grad / CS25_GRADIENT_REF_M) ** (1.0 / 6.0)


def eas_to_tas(velocity_eas_m_s: np.ndarray | float, altitude_m: np.ndarray | float) -> np.ndarray:
    """True from equivalent airspeed: U_TAS = U_EAS / sqrt(sigma), sigma = rho / rho_0 (ISA).

    Parameters
    ----------
    velocity_eas_m_s : array_like
        Velocity [m/s EAS].
    altitude_m : array_like
        Geopotential altitude [m] (ISA, :func:`tiltcli.physics.atmosphere.isa`).

    Returns
    -------
    numpy.ndarray
        Velocity [m/s TAS], broadcast shape of the inputs.
    """
    h = np.asarray(altitude_m, dtype=float)
    sigma = isa(h)["density_kg_m3"].reshape(h.shape) / RHO0_KG_M3
    return np.asarray(velocity_eas_m_s, dtype=float) / np.sqrt(sigma)


# ----------------------------------------------------------------------------------
# MIL-F-8785C 3.7: Dryden continuous turbulence
# ----------------------------------------------------------------------------------

DRYDEN_W20_KT = {"light": 15.0, "moderate": 30.0, "severe": 45.0}
"""MIL-F-8785C low-altitude model (Figure 11 note): wind speed at 20 ft W_20 [kt]."""
DRYDEN_W20_M_S = {k: v * KT_M_S for k, v in DRYDEN_W20_KT.items()}
"""W_20 [m/s]: light 7.72, moderate 15.43, severe 23.15 (15/30/45 kt, exact knots)."""

LOW_ALT_LIMIT_FT = 1000.0
"""MIL-F-8785C 3.7.3: the low-altitude model applies below 1000 ft."""
HIGH_ALT_LIMIT_FT = 2000.0
"""MIL-F-8785C 3.7.2.1: the medium/high-altitude model applies above 2000 ft (linear
interpolation in between, as MIL-HDBK-1797 and the MathWorks Dryden blocks do)."""
MIN_ALT_FT = 10.0
"""The usual floor of the low-altitude formulas (L_w = h -> 0 on the ground): 10 ft."""
HIGH_ALT_SCALE_FT = 1750.0
"""MIL-F-8785C 3.7.2.1, Dryden form: L_u = L_v = L_w = 1750 ft above 2000 ft."""

# MIL-F-8785C Figure 7: turbulence intensity sigma [ft/s] (sigma_u = sigma_v = sigma_w)
# against altitude [ft] for the probability-of-exceedance curves used for light (1e-2),
# moderate (1e-3) and severe (1e-5) turbulence. Values as digitised from the chart in
# JSBSim FGWinds.cpp ("Figure 7 from p. 49 of MIL-F-8785C") and the MathWorks Dryden
# blocks; a chart reading (about +-0.1 ft/s), linear interpolation between the points.
_POE_ALT_FT = np.array(
    [
        500.0,
        1750.0,
        3750.0,
        7500.0,
        15000.0,
        25000.0,
        35000.0,
        45000.0,
        55000.0,
        65000.0,
        75000.0,
        80000.0,
    ]
)
_POE_SIGMA_FT_S = {
    "light": np.array([6.6, 6.9, 7.4, 6.7, 4.6, 2.7, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0]),
    "moderate": np.array([8.6, 9.6, 10.6, 10.1, 8.0, 6.6, 5.0, 4.2, 2.7, 0.0, 0.0, 0.0]),
    "severe": np.array([15.6, 17.6, 23.0, 23.6, 22.1, 20.0, 16.0, 15.1, 12.1, 7.9, 6.2, 5.1]),
}
SEVERITIES = ("light", "moderate", "severe")


@dataclass(frozen=True)
class DrydenParameters:
    """Dryden scale lengths [m] and intensities [m/s] (arrays, shape of the altitude)."""

    length_u_m: np.ndarray
    length_w_m: np.ndarray
    sigma_u_m_s: np.ndarray
    sigma_w_m_s: np.ndarray


def _low_altitude(h_ft: np.ndarray, w20: float) -> tuple[np.ndarray, ...]:
    """MIL-F-8785C 3.7.3 (Figures 10, 11), h in ft: (L_u, L_w) [ft], (sigma_u, sigma_w)."""
    k = 0.177 + 0.000823 * h_ft
    sigma_w = np.full_like(h_ft, 0.1 * w20)
    return h_ft / k**1.2, h_ft, sigma_w / k**0.4, sigma_w


def dryden_parameters(
    altitude_m: np.ndarray | float,
    severity: str | None = None,
    w20_m_s: float | None = None,
) -> DrydenParameters:
    """Dryden scale lengths and intensities of MIL-F-8785C 3.7.

    Low altitude (h < 1000 ft, 3.7.3; h in ft, clamped to >= 10 ft):
    L_w = h, L_u = h / (0.177 + 0.000823 h)^1.2 (Figure 10);
    sigma_w = 0.1 W_20, sigma_u = sigma_w / (0.177 + 0.000823 h)^0.4 (Figure 11).
    Medium/high altitude (h > 2000 ft, 3.7.2.1): L_u = L_w = 1750 ft, sigma_u = sigma_w
    read from Figure 7 for the severity's exceedance probability (light 1e-2,
    moderate 1e-3, severe 1e-5). In between, L and sigma are interpolated linearly in h
    between the low-altitude values at 1000 ft and the high-altitude values at 2000 ft.
    (At 1000 ft the low-altitude model is isotropic: 0.177 + 0.823 = 1, L_u = L_w.)

    Parameters
    ----------
    altitude_m : array_like
        Height above ground [m].
    severity : {"light", "moderate", "severe"}, optional
        Sets W_20 (15 / 30 / 45 kt) and the Figure 7 curve.
    w20_m_s : float, optional
        Wind speed at 20 ft [m/s], overriding the severity's W_20. Without a
        ``severity``, altitudes above 1000 ft raise ``ValueError`` (Figure 7 is
        indexed by exceedance probability, not by W_20).

    Returns
    -------
    DrydenParameters
        L_u, L_w [m], sigma_u, sigma_w [m/s].
    """
    if severity is not None and severity not in SEVERITIES:
        raise ValueError(f"severity must be one of {SEVERITIES}, not {severity!r}")
    if severity is None and w20_m_s is None:
        raise ValueError("give a severity or w20_m_s")
    w20 = float(w20_m_s) if w20_m_s is not None else DRYDEN_W20_M_S[str(severity)]
    if not (math.isfinite(w20) and w20 >= 0):
        raise ValueError("w20_m_s must be finite and >= 0")
    h_m = np.asarray(altitude_m, dtype=float)
    if np.any(~np.isfinite(h_m)):
        raise ValueError("altitude must be finite")
    h_ft = np.maximum(h_m / FT_M, MIN_ALT_FT)
    if severity is None and np.any(h_ft > LOW_ALT_LIMIT_FT):
        raise ValueError("above 1000 ft the Dryden intensity needs a severity (Figure 7)")
    w20_ft_s = w20 / FT_M
    lu, lw, su, sw = _low_altitude(np.minimum(h_ft, LOW_ALT_LIMIT_FT), w20_ft_s)
    if severity is not None and np.any(h_ft > LOW_ALT_LIMIT_FT):
        table = _POE_SIGMA_FT_S[severity]
        s_high = np.interp(np.maximum(h_ft, HIGH_ALT_LIMIT_FT), _POE_ALT_FT, table)
        frac = np.clip((h_ft - LOW_ALT_LIMIT_FT) / (HIGH_ALT_LIMIT_FT - LOW_ALT_LIMIT_FT), 0, 1)
        lu = lu + frac * (HIGH_ALT_SCALE_FT - lu)
        lw = lw + frac * (HIGH_ALT_SCALE_FT - lw)
        su = su + frac * (s_high - su)
        sw = sw + frac * (s_high - sw)
    return DrydenParameters(lu * FT_M, lw * FT_M, su * FT_M, sw * FT_M)


def run_seeds(campaign_seed: int, n_runs: int, start_index: int = 0) -> np.ndarray:
    """Per-run seeds derived from a campaign seed and the run index.

    Run i gets the first 64-bit word of ``SeedSequence(campaign_seed, spawn_key=(i,))``,
    which is the i-th child of ``SeedSequence(campaign_seed).spawn(...)``: the seed
    depends only on (campaign_seed, i), so a campaign split into chunks (``start_index``)
    gets the same seeds as in one piece.

    Parameters
    ----------
    campaign_seed : int
        Non-negative campaign seed.
    n_runs : int
        Number of seeds.
    start_index : int
        Index of the first run.

    Returns
    -------
    numpy.ndarray
        ``uint64[n_runs]``, for the reference generator in ``tests/_reference_gusts.py``.
    """
    if n_runs < 0 or start_index < 0:
        raise ValueError("n_runs and start_index must be >= 0")
    out = np.empty(n_runs, dtype=np.uint64)
    for k in range(n_runs):
        ss = np.random.SeedSequence(int(campaign_seed), spawn_key=(start_index + k,))
        out[k] = ss.generate_state(1, dtype=np.uint64)[0]
    return out


def gust_noise(seed: object, out: np.ndarray) -> None:
    """Run ``seed``'s unit normals for the Dryden states into ``out`` [n_samples, 3]: row 0
    the stationary initial state (u, w1, w2), row k the increments into sample k."""
    _rng(seed).standard_normal(out.shape, out=out)


def _rng(seed: object) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, np.random.SeedSequence):
        return np.random.default_rng(seed)
    return np.random.default_rng(int(seed))  # type: ignore[call-overload]


_SQRT2 = math.sqrt(2.0)
_SQRT3 = math.sqrt(3.0)


# ----------------------------------------------------------------------------------
# The disturbance met at the aircraft's own airspeed (compiled, called every sample by
# tiltcli.sim.step): both fields are frozen in the air mass (Taylor's hypothesis), so the
# aircraft advances through them by its true airspeed, floored in hover and slow flight.
# ----------------------------------------------------------------------------------

#: a run's discrete gust: onset [s], gradient distance H [m], amplitude [m/s] (positive:
#: upward or head-on), axis (0 vertical, 1 horizontal), airspeed floor [m/s]
GUST_ONSET, GUST_H, GUST_AMPLITUDE, GUST_AXIS, GUST_FLOOR = range(5)
NO_GUST = (math.inf, 1.0, 0.0, 0.0, HOVER_AIRSPEED_FLOOR_M_S)
#: a run's Dryden turbulence: sigma_u, sigma_w [m/s], L_u, L_w [m], airspeed floor [m/s]
TURB_SIGMA_U, TURB_SIGMA_W, TURB_L_U, TURB_L_W, TURB_FLOOR = range(5)
NO_TURBULENCE = (0.0, 0.0, 1.0, 1.0, HOVER_AIRSPEED_FLOOR_M_S)
#: the per-run state of both fields: distance flown into the gust [m] (from its onset),
#: the Dryden states z (u), x1, x2 (w)
ENV_GUST_S, ENV_Z, ENV_X1, ENV_X2 = range(4)
N_ENV = 4


_SERIES_NEGLIGIBLE = 2.0**-60  # 8.7e-19: far under half an ulp of 0.083 (6.9e-18)


@hot
def g012(a: float) -> tuple[float, float, float]:
    """g_n(a) = integral_0^a t^n exp(-2t) dt, n = 0, 1, 2: closed form for a >= 0.5, the
    series g_n = a^(n+1) sum_k (-2a)^k / (k! (n + k + 1)) below (at most 30 terms, 2a < 1).

    The series stops at the first term under :data:`_SERIES_NEGLIGIBLE`: the sums are at
    least 1/3 - a/2 > 0.08 and every later term is smaller still, so it would be below
    half an ulp of each sum and leave it unchanged to the bit. A Dryden run's step is
    a ~ 1e-3 scale lengths: 5-6 terms instead of 30 (the turbulence was ~40 % of a
    campaign run's engine time)."""
    if a >= 0.5:
        e = math.exp(-2.0 * a)
        em1 = -math.expm1(-2.0 * a)
        return 0.5 * em1, 0.25 * (em1 - 2.0 * a * e), 0.25 * (em1 - e * (2.0 * a + 2.0 * a * a))
    term, s0, s1, s2 = 1.0, 0.0, 0.0, 0.0
    for k in range(30):
        if k:
            term = term * (-2.0 * a) / k
            if abs(term) < _SERIES_NEGLIGIBLE:
                break
        s0 = s0 + term / (k + 1)
        s1 = s1 + term / (k + 2)
        s2 = s2 + term / (k + 3)
    return a * s0, a * a * s1, a**3 * s2


@hot
def dryden_start(env: np.ndarray, n0: float, n1: float, n2: float) -> None:
    """The Dryden states drawn from their stationary distribution (MIL-F-8785C 3.7)."""
    env[ENV_Z] = n0
    env[ENV_X1] = n1 / _SQRT2
    env[ENV_X2] = n1 * (_SQRT2 / 4.0) + n2 / (2.0 * _SQRT2)


@hot
def dryden_advance(
    env: np.ndarray, step_m: float, turb: np.ndarray, n0: float, n1: float, n2: float
) -> None:
    """Advance the Dryden states by ``step_m`` = V dt along the flight path: the exact
    discretisation of the forming filters, with the step in scale lengths a = V dt / L."""
    a_u = step_m / turb[TURB_L_U]
    a_w = step_m / turb[TURB_L_W]
    phi_w = math.exp(-a_w)
    g0, g1, g2 = g012(a_w)
    l11 = math.sqrt(g0)
    l21 = g1 / l11
    l22 = math.sqrt(max(g2 - g1 * g1 / g0, 0.0))
    z_new = math.exp(-a_u) * env[ENV_Z] + math.sqrt(-math.expm1(-2.0 * a_u)) * n0
    x1_new = phi_w * env[ENV_X1] + l11 * n1
    env[ENV_X2] = phi_w * env[ENV_X2] + (phi_w * a_w) * env[ENV_X1] + (l21 * n1 + l22 * n2)
    env[ENV_Z] = z_new
    env[ENV_X1] = x1_new


@hot
def field_wind(env: np.ndarray, t: float, gust: np.ndarray, turb: np.ndarray) -> tuple:
    """(forward, down) wind [m/s] of the gust and the turbulence at time ``t`` from their
    state ``env``: -U of the 1-cosine profile at the distance flown into it (upward or
    head-on for a positive amplitude), and (-sigma_u z, -sigma_w (sqrt 3 x1 + (1 -
    sqrt 3) x2)) of the Dryden states."""
    wu = 0.0 - turb[TURB_SIGMA_U] * env[ENV_Z]
    ww = 0.0 - turb[TURB_SIGMA_W] * (_SQRT3 * env[ENV_X1] + (1.0 - _SQRT3) * env[ENV_X2])
    h = gust[GUST_H]
    s = env[ENV_GUST_S]
    if t >= gust[GUST_ONSET] and 0.0 <= s <= 2.0 * h and gust[GUST_AMPLITUDE] != 0.0:
        u = 0.5 * gust[GUST_AMPLITUDE] * (1.0 - math.cos(math.pi * s / h))
        if gust[GUST_AXIS] > 0.5:
            wu = wu - u
        else:
            ww = ww - u
    return wu, ww


@hot
def advance_fields(
    env: np.ndarray,
    t: float,
    dt: float,
    airspeed_m_s: float,
    gust: np.ndarray,
    turb: np.ndarray,
    n0: float,
    n1: float,
    n2: float,
) -> None:
    """Move the aircraft through both fields over the sample [t, t + dt] at its true
    airspeed (held over the sample, floored): the gust from its onset, the turbulence
    with the next sample's unit normals ``n0, n1, n2``."""
    if t + dt > gust[GUST_ONSET]:
        v = max(abs(airspeed_m_s), gust[GUST_FLOOR])
        env[ENV_GUST_S] += v * (t + dt - max(t, gust[GUST_ONSET]))
    if turb[TURB_SIGMA_U] != 0.0 or turb[TURB_SIGMA_W] != 0.0:
        v = max(abs(airspeed_m_s), turb[TURB_FLOOR])
        dryden_advance(env, v * dt, turb, n0, n1, n2)
