"""Reference gust and turbulence generators, used only by the tests.

Moved from :mod:`tiltcli.physics.gusts`, where no product code called them.

The engine builds its winds sample by sample (:func:`tiltcli.physics.gusts.field_wind`,
:func:`~tiltcli.physics.gusts.advance_fields`). These vectorised numpy builders are the
independent textbook forms it is checked against: the 1-cosine gust of CS-25.341(a) over
a whole time series, and the Dryden forming filters, spectra and a whole-series generator
of MIL-F-8785C 3.7.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

from tiltcli._runtime.jit import njit
from tiltcli.physics.gusts import (
    _SQRT2,
    _SQRT3,
    HOVER_AIRSPEED_FLOOR_M_S,
    dryden_parameters,
    g012,
    gust_noise,
)

CS25_ZMO_REF_M = 76200.0
"""CS-25.341(a)(6): F_gz = 1 - Z_mo / 76200 m (250,000 ft)."""


def flight_profile_alleviation(
    mlw_kg: float,
    mtow_kg: float,
    mzfw_kg: float,
    zmo_m: float,
    altitude_m: np.ndarray | float = 0.0,
) -> np.ndarray:
    """Flight profile alleviation factor F_g of CS-25.341(a)(6).

    At sea level F_g = 0.5 (F_gz + F_gm), with F_gz = 1 - Z_mo / 76200 (Z_mo in m;
    250,000 ft in 14 CFR 25.341) and F_gm = sqrt(R2 tan(pi R1 / 4)), R1 = MLW / MTOW,
    R2 = MZFW / MTOW. F_g increases linearly from the sea-level value to 1.0 at the
    maximum operating altitude Z_mo (CS-25.1527) and is 1.0 above it.

    Parameters
    ----------
    mlw_kg, mtow_kg, mzfw_kg : float
        Maximum landing, take-off and zero-fuel masses [kg] (only their ratios matter).
    zmo_m : float
        Maximum operating altitude Z_mo [m], 0 < Z_mo < 76200 m.
    altitude_m : array_like
        Altitude [m] (clamped to [0, Z_mo]).

    Returns
    -------
    numpy.ndarray
        F_g [-], the shape of ``altitude_m``.
    """
    if not (mtow_kg > 0 and 0 < mlw_kg <= mtow_kg and 0 < mzfw_kg <= mtow_kg):
        raise ValueError("masses must satisfy 0 < MLW <= MTOW and 0 < MZFW <= MTOW")
    if not 0 < zmo_m < CS25_ZMO_REF_M:
        raise ValueError("Z_mo must be within (0, 76200) m")
    r1, r2 = mlw_kg / mtow_kg, mzfw_kg / mtow_kg
    fgz = 1.0 - zmo_m / CS25_ZMO_REF_M
    fgm = math.sqrt(r2 * math.tan(math.pi * r1 / 4.0))
    fg0 = 0.5 * (fgz + fgm)
    frac = np.clip(np.asarray(altitude_m, dtype=float) / zmo_m, 0.0, 1.0)
    return fg0 + (1.0 - fg0) * frac


def one_minus_cosine(
    distance_m: np.ndarray | float,
    gradient_m: np.ndarray | float,
    amplitude_m_s: np.ndarray | float,
) -> np.ndarray:
    """The 1-cosine gust profile of CS-25.341(a)(1).

    U(s) = (U_ds / 2) (1 - cos(pi s / H)) for 0 <= s <= 2H, zero outside.

    Parameters
    ----------
    distance_m : array_like
        Distance s penetrated into the gust [m].
    gradient_m : array_like
        Gradient distance H [m] (> 0): the gust peaks at s = H and ends at s = 2H.
    amplitude_m_s : array_like
        Peak gust velocity U_ds [m/s] (any sign; in TAS for a wind array).

    Returns
    -------
    numpy.ndarray
        U(s) [m/s], broadcast shape of the inputs.
    """
    s = np.asarray(distance_m, dtype=float)
    h = np.asarray(gradient_m, dtype=float)
    a = np.asarray(amplitude_m_s, dtype=float)
    if np.any(~(h > 0)):
        raise ValueError("the gradient distance H must be positive")
    inside = (s >= 0.0) & (s <= 2.0 * h)
    return np.where(inside, 0.5 * a * (1.0 - np.cos(np.pi * s / h)), 0.0)


def _per_sample(x: np.ndarray | float, n_samples: int, name: str) -> np.ndarray:
    """``x`` as a 2-D array (runs|1, samples|1): scalar, 1-D series, or 2-D."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        return a.reshape(1, 1)
    if a.ndim == 1:
        if a.shape[0] != n_samples:
            raise ValueError(f"{name}: a 1-D array is a per-sample series of length {n_samples}")
        return a[None, :]
    if a.ndim == 2 and a.shape[1] in (1, n_samples):
        return a
    raise ValueError(f"{name}: expected a scalar, ({n_samples},) or (runs|1, {n_samples}|1)")


def _per_run(x: np.ndarray | float, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim > 1:
        raise ValueError(f"{name}: expected a scalar or a 1-D per-run array")
    return np.atleast_1d(a)


def discrete_gust_wind(
    time_s: np.ndarray,
    speed_m_s: np.ndarray | float,
    onset_s: np.ndarray | float,
    gradient_m: np.ndarray | float,
    amplitude_m_s: np.ndarray | float,
    direction: Literal["vertical", "horizontal"] = "vertical",
    *,
    min_speed_m_s: float = HOVER_AIRSPEED_FLOOR_M_S,
) -> np.ndarray:
    """Wind array of a 1-cosine gust (CS-25.341(a)(1)) met at ``onset_s``.

    The distance penetrated is s(t) = integral from onset to t of V dt, with V the
    (floored) airspeed held over each sample as the engine holds its inputs: for a
    constant V, s = V (t - onset) exactly. V is the scheduled / nominal true airspeed, a
    prescribed history; the aircraft's own speed change in the gust is not fed back.

    Parameters
    ----------
    time_s : numpy.ndarray
        Sample times [s], 1-D, increasing (e.g. ``np.arange(n_steps + 1) / rate_hz``).
    speed_m_s : array_like
        True airspeed [m/s]: scalar, per-sample ``(n_samples,)``, or
        ``(runs|1, n_samples|1)``. Floored at ``min_speed_m_s`` (absolute value).
    onset_s : array_like
        Time at which the aircraft enters the gust [s]; scalar or per-run ``(runs,)``.
    gradient_m : array_like
        Gradient distance H [m]; scalar or per-run.
    amplitude_m_s : array_like
        Peak gust velocity [m/s TAS]; scalar or per-run. Positive: an UPWARD gust
        (``"vertical"``) or a HEAD-ON gust (``"horizontal"``); negative reverses it.
        A CS-25 design value is :func:`design_gust_velocity_m_s` (EAS) through
        :func:`eas_to_tas`.
    direction : {"vertical", "horizontal"}
        ``"vertical"`` writes ``wind[..., 1] = -U`` (upward air, z down);
        ``"horizontal"`` writes ``wind[..., 0] = -U`` (headwind: air moving towards -x).
    min_speed_m_s : float
        Airspeed floor [m/s] (:data:`HOVER_AIRSPEED_FLOOR_M_S`).

    Returns
    -------
    numpy.ndarray
        ``wind[runs, n_samples, 2]`` (forward, down) [m/s]; ``runs`` is the broadcast
        length of the per-run inputs (1 if all are scalars or shared).
    """
    t = np.asarray(time_s, dtype=float)
    if t.ndim != 1 or t.size == 0 or np.any(np.diff(t) < 0):
        raise ValueError("time_s must be a non-empty increasing 1-D array")
    if direction not in ("vertical", "horizontal"):
        raise ValueError(f"direction must be 'vertical' or 'horizontal', not {direction!r}")
    n = t.size
    v = _per_sample(speed_m_s, n, "speed_m_s")
    if np.any(~np.isfinite(v)):
        raise ValueError("speed_m_s must be finite")
    v = np.broadcast_to(np.maximum(np.abs(v), min_speed_m_s), (v.shape[0], n))
    onset = _per_run(onset_s, "onset_s")
    grad = _per_run(gradient_m, "gradient_m")
    amp = _per_run(amplitude_m_s, "amplitude_m_s")
    n_runs = np.broadcast_shapes(onset.shape, grad.shape, amp.shape, (v.shape[0],))[0]
    # distance flown since t[0] at each sample, speed held over [t_j, t_j+1)
    dist = np.zeros((v.shape[0], n))
    np.cumsum(v[:, :-1] * np.diff(t), axis=1, out=dist[:, 1:])
    onset_r = np.broadcast_to(onset, (n_runs,))
    j = np.clip(np.searchsorted(t, onset_r, side="right") - 1, 0, n - 1)
    rows = np.arange(n_runs) if v.shape[0] > 1 else np.zeros(n_runs, dtype=int)
    dist_onset = dist[rows, j] + v[rows, j] * (onset_r - t[j])
    s = dist[rows] - dist_onset[:, None]
    u = one_minus_cosine(s, grad[:, None], amp[:, None])
    u = np.broadcast_to(u, (n_runs, n))
    wind = np.zeros((n_runs, n, 2))
    wind[..., 1 if direction == "vertical" else 0] = 0.0 - u
    return wind


def dryden_psd_u(
    omega_rad_m: np.ndarray | float, sigma_u_m_s: float, length_u_m: float
) -> np.ndarray:
    """Longitudinal Dryden spectrum, MIL-F-8785C 3.7.2 (one-sided, spatial).

    Phi_u(Omega) = sigma_u^2 (2 L_u / pi) / (1 + (L_u Omega)^2), with the convention
    integral over Omega from 0 to infinity of Phi_u = sigma_u^2.
    The temporal one-sided spectrum at omega = Omega V [rad/s] is Phi_u(omega / V) / V;
    per hertz (what ``scipy.signal.welch`` estimates) it is Phi_u(2 pi f / V) 2 pi / V.

    Parameters
    ----------
    omega_rad_m : array_like
        Spatial frequency Omega [rad/m], >= 0.
    sigma_u_m_s, length_u_m : float
        Intensity [m/s] and scale length [m].

    Returns
    -------
    numpy.ndarray
        Phi_u [(m/s)^2 / (rad/m)].
    """
    x = length_u_m * np.asarray(omega_rad_m, dtype=float)
    return sigma_u_m_s**2 * (2.0 * length_u_m / np.pi) / (1.0 + x**2)


def dryden_psd_w(
    omega_rad_m: np.ndarray | float, sigma_w_m_s: float, length_w_m: float
) -> np.ndarray:
    """Vertical Dryden spectrum, MIL-F-8785C 3.7.2 (one-sided, spatial).

    Phi_w(Omega) = sigma_w^2 (L_w / pi) (1 + 3 (L_w Omega)^2) / (1 + (L_w Omega)^2)^2,
    integral over Omega from 0 to infinity = sigma_w^2 (same conventions as
    :func:`dryden_psd_u`, whose parameters these are for the vertical component: Phi_w in
    (m/s)^2 / (rad/m)). MIL-HDBK-1797 writes the same spectrum with L_w' = L_w / 2.
    """
    x = length_w_m * np.asarray(omega_rad_m, dtype=float)
    return sigma_w_m_s**2 * (length_w_m / np.pi) * (1.0 + 3.0 * x**2) / (1.0 + x**2) ** 2


def dryden_forming_filters(
    sigma_u_m_s: float,
    length_u_m: float,
    sigma_w_m_s: float,
    length_w_m: float,
    airspeed_m_s: float,
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The standard's forming filters (numerator, denominator in descending powers of s).

    H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u / V) s),
    H_w(s) = sigma_w sqrt(L_w / (pi V)) (1 + sqrt(3) (L_w / V) s) / (1 + (L_w / V) s)^2.

    |H(j omega)|^2 is the temporal one-sided spectrum Phi(omega / V) / V, so these
    filters must be driven by white noise of ONE-SIDED spectral density 1 per rad/s,
    i.e. E[n(t) n(t + tau)] = pi delta(tau): sampled and held over dt, a noise sequence
    of variance pi / dt, not 1 / dt (which gives sigma^2 / pi). :func:`dryden_wind` does
    not use these filters; it samples the same processes exactly (see there).

    Returns
    -------
    dict
        ``{"u": (num, den), "w": (num, den)}``.
    """
    v = float(airspeed_m_s)
    tu, tw = length_u_m / v, length_w_m / v
    ku = sigma_u_m_s * math.sqrt(2.0 * length_u_m / (math.pi * v))
    kw = sigma_w_m_s * math.sqrt(length_w_m / (math.pi * v))
    return {
        "u": (np.array([ku]), np.array([tu, 1.0])),
        "w": (np.array([kw * math.sqrt(3.0) * tw, kw]), np.array([tw * tw, 2.0 * tw, 1.0])),
    }


def _g012(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """g_n(a) = integral from 0 to a of t^n exp(-2t) dt, n = 0, 1, 2, elementwise
    (:func:`g012`, accurate as a -> 0)."""
    arr = np.asarray(a, dtype=float)
    out = np.array([g012(float(x)) for x in arr.ravel()]).reshape((*arr.shape, 3))
    return out[..., 0], out[..., 1], out[..., 2]


@njit(cache=True)
def _dryden_wind_into(noise, phi_u, b_u, phi_w, l11, l21, l22, pa_w, sigma_u, sigma_w, wind):
    """Exact-discretisation recursion of the Dryden states over the samples, and the wind
    they make (compiled).

    noise[r, k, 0:3] unit normals of run r; coefficient arrays [rows 1 | n_runs, cols 1 |
    n_samples] for the interval ending at sample k (column j = k - 1); sigma_u, sigma_w
    [rows 1 | n_runs, cols 1 | n_samples] at sample k. States: z (u, unit variance),
    x1 (variance 1/2), x2 (variance 1/4, covariance with x1 1/4). Writes
    wind[r, k] = (-sigma_u z, -sigma_w (sqrt(3) x1 + (1 - sqrt(3)) x2))."""
    n_runs, n_samples = noise.shape[0], noise.shape[1]
    for r in range(n_runs):
        ru = r if phi_u.shape[0] > 1 else 0
        rw = r if phi_w.shape[0] > 1 else 0
        su = r if sigma_u.shape[0] > 1 else 0
        sw = r if sigma_w.shape[0] > 1 else 0
        z = noise[r, 0, 0]
        x1 = noise[r, 0, 1] / _SQRT2
        x2 = noise[r, 0, 1] * (_SQRT2 / 4.0) + noise[r, 0, 2] / (2.0 * _SQRT2)
        for k in range(n_samples):
            if k > 0:
                j = k - 1
                ju = j if phi_u.shape[1] > 1 else 0
                jw = j if phi_w.shape[1] > 1 else 0
                z_new = phi_u[ru, ju] * z + b_u[ru, ju] * noise[r, k, 0]
                x1_new = phi_w[rw, jw] * x1 + l11[rw, jw] * noise[r, k, 1]
                x2 = (
                    phi_w[rw, jw] * x2
                    + pa_w[rw, jw] * x1
                    + (l21[rw, jw] * noise[r, k, 1] + l22[rw, jw] * noise[r, k, 2])
                )
                z, x1 = z_new, x1_new
            ku = k if sigma_u.shape[1] > 1 else 0
            kw = k if sigma_w.shape[1] > 1 else 0
            wind[r, k, 0] = 0.0 - sigma_u[su, ku] * z
            wind[r, k, 1] = 0.0 - sigma_w[sw, kw] * (_SQRT3 * x1 + (1.0 - _SQRT3) * x2)


def dryden_wind(
    n_runs: int,
    n_samples: int,
    dt_s: float,
    airspeed_m_s: np.ndarray | float,
    altitude_m: np.ndarray | float,
    severity: str | None = None,
    *,
    w20_m_s: float | None = None,
    seeds: Sequence[int] | np.ndarray | Sequence[np.random.Generator],
    min_airspeed_m_s: float = HOVER_AIRSPEED_FLOOR_M_S,
) -> np.ndarray:
    """Dryden turbulence wind arrays (MIL-F-8785C 3.7), one independent stream per run.

    Model. Frozen turbulence (Taylor): the gust field is a random function of distance
    xi along the flight path; the aircraft samples it at xi_k, advancing V_k dt per
    control sample (V the prescribed, floored airspeed, held over the sample). The
    longitudinal gust is the first-order Gauss-Markov process of correlation
    sigma_u^2 exp(-r / L_u) and the vertical gust the process of correlation
    sigma_w^2 (1 - r / (2 L_w)) exp(-r / L_w): exactly the Dryden spectra
    :func:`dryden_psd_u`, :func:`dryden_psd_w` (one-sided in Omega [rad/m], integral =
    sigma^2), i.e. the standard's forming filters :func:`dryden_forming_filters` driven
    by white noise of unit one-sided density per rad/s.

    Discretisation. Exact: with a = V dt / L the step in scale lengths, the states
    (u: one; w: two, the cascade 1 / (1 + L p)^2 with output sqrt(3) x1 + (1 - sqrt(3)) x2)
    advance by their transition matrix exp(A a) and a Gaussian increment of covariance
    integral_0^a exp(A t) B B' exp(A' t) dt in closed form, so the samples have the
    continuous process's variance and autocorrelation at every lag for any dt (no
    zero-order-hold or Tustin approximation). The sampled PSD is therefore the
    continuous one aliased about the Nyquist frequency. The initial state is drawn from
    the stationary distribution (no start-up transient). If L or sigma vary along the
    run (per-sample altitude) the states keep their stationary normalisation and the
    output is rescaled: a locally stationary approximation.

    Random numbers. Run r uses its own ``np.random.default_rng(seeds[r])`` (or the given
    Generator) and draws ``standard_normal((n_samples, 3))``: row 0 the stationary
    initial state (u, w1, w2), row k the increments into sample k. The same seed and
    inputs give bit-identical samples whatever else is in the batch (elementwise
    arithmetic only). Passing Generators consumes their state.

    Parameters
    ----------
    n_runs, n_samples : int
        Batch size and samples per run (``n_steps + 1`` for the engine).
    dt_s : float
        Sample interval [s] (``1 / config.control.rate_hz``).
    airspeed_m_s : array_like
        True airspeed [m/s]: scalar, per-sample ``(n_samples,)`` (e.g. the reference speed
        schedule) or ``(n_runs|1, n_samples|1)``. Its magnitude is floored at
        ``min_airspeed_m_s``: Dryden is a forward-flight model; in hover the field is
        taken to be convected past the aircraft at the floor speed.
    altitude_m : array_like
        Height above ground [m], same shapes as ``airspeed_m_s``.
    severity : {"light", "moderate", "severe"}, optional
        MIL-F-8785C severity (:func:`dryden_parameters`).
    w20_m_s : float, optional
        Wind speed at 20 ft [m/s] instead of the severity's (low altitude).
    seeds : sequence of int, uint64 array, or sequence of numpy Generators
        One per run (:func:`run_seeds`).
    min_airspeed_m_s : float
        Airspeed floor [m/s] (:data:`HOVER_AIRSPEED_FLOOR_M_S`).

    Returns
    -------
    numpy.ndarray
        ``wind[n_runs, n_samples, 2]`` [m/s]: ``[..., 0] = -u_g`` with u_g the head-on
        (towards the aircraft) gust, ``[..., 1] = -w_g`` with w_g the upward gust.
    """
    v, h = _dryden_inputs((n_runs, n_samples), dt_s, airspeed_m_s, altitude_m, seeds)
    if not min_airspeed_m_s > 0:
        raise ValueError("min_airspeed_m_s must be positive")
    v = np.maximum(np.abs(v), min_airspeed_m_s)
    par = dryden_parameters(h, severity, w20_m_s)
    coefficients = _dryden_coefficients(v * dt_s, par)
    # noise[r, k, :]: run r's own stream, drawn straight into place
    noise = np.empty((n_runs, n_samples, 3))
    for r, seed in enumerate(seeds):
        gust_noise(seed, noise[r])
    wind = np.empty((n_runs, n_samples, 2))
    _dryden_wind_into(noise, *coefficients, wind)
    return wind


def _dryden_inputs(
    shape: tuple[int, int], dt_s: float, v: Any, h: Any, seeds: Sequence[Any] | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Checked airspeed and altitude arrays (rows 1 or n_runs, columns 1 or n_samples) of
    :func:`dryden_wind` for ``shape = (n_runs, n_samples)``."""
    n_runs, n_samples = shape
    if n_runs < 1 or n_samples < 1:
        raise ValueError("n_runs and n_samples must be >= 1")
    if not (math.isfinite(dt_s) and dt_s > 0):
        raise ValueError("dt_s must be positive")
    if len(seeds) != n_runs:
        raise ValueError(f"need one seed per run: {len(seeds)} seeds for {n_runs} runs")
    v = _per_sample(v, n_samples, "airspeed_m_s")
    h = _per_sample(h, n_samples, "altitude_m")
    for arr, name in ((v, "airspeed_m_s"), (h, "altitude_m")):
        if arr.shape[0] not in (1, n_runs):
            raise ValueError(f"{name}: leading axis must be 1 or n_runs = {n_runs}")
        if np.any(~np.isfinite(arr)):
            raise ValueError(f"{name} must be finite")
    return v, h


def _dryden_coefficients(step_m: np.ndarray, par: Any) -> list[np.ndarray]:
    """The exact discretisation's coefficients for a step of ``step_m`` = V dt along the
    path (see :func:`dryden_wind`): phi_u, b_u, phi_w, l11, l21, l22, pa_w, sigma_u,
    sigma_w as 2-D contiguous arrays (rows 1 or n_runs, columns 1 or n_samples)."""
    a_u = step_m / par.length_u_m
    a_w = step_m / par.length_w_m
    phi_u = np.exp(-a_u)
    b_u = np.sqrt(-np.expm1(-2.0 * a_u))
    phi_w = np.exp(-a_w)
    g0, g1, g2 = _g012(a_w)
    l11 = np.sqrt(g0)
    l21 = g1 / l11
    l22 = np.sqrt(np.maximum(g2 - g1 * g1 / g0, 0.0))
    pa_w = phi_w * a_w
    values = (phi_u, b_u, phi_w, l11, l21, l22, pa_w, par.sigma_u_m_s, par.sigma_w_m_s)
    return [np.ascontiguousarray(np.atleast_2d(c), dtype=float) for c in values]
