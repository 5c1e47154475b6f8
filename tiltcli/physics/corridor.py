"""The conversion corridor: the safe (forward speed, tilt) region (paper section 4).

The corridor is evaluated on a grid of forward speed V = 0 .. ``corridor.speed_max_m_s``
(``corridor.speed_points``) and tilt tau = 0 .. 90 deg (``corridor.tilt_points``), in
steady level flight (flight-path angle 0, paper 3.2) with the pitch held at
``corridor.design_pitch_deg`` (theta_d, paper 5.2) and the ISA density at the chosen
altitude. Thrust acts at phi = theta_d + tau above the horizontal (Eq. 2).

The safety margin m = ``corridor.safety_margin`` (paper 4.5) is taken off thrust, lift
and power alike::

    T_eff = (1 - m) T_max        C_Lmax_eff = (1 - m) C_Lmax        P_eff = (1 - m) P_avail

Constraints (a point is *safe* where all three hold):

wing stall, Eq. 5 (paper 4.2)
    F_TZ(max) + F_LZ >= W, i.e. ``T_eff sin(phi) + q S C_Lmax_eff >= W`` with
    q = rho V^2 / 2. The boundary in closed form is
    ``V_min(tau) = sqrt(2 (W - T_eff sin phi) / (rho S C_Lmax_eff))`` (0 where the
    numerator <= 0). C_Lmax is the maximum over alpha of the wing lift curve
    (:func:`tiltcli.physics.aero.lift_drag_coefficients`) plus the tail's lift at the
    wing's stall angle, referenced to the wing area (``cl_max``; ``cl_max_wing`` alone).
maximum power (paper 4.3)
    The thrust needed to hold the speed is ``T_req = max(T_v, T_h)`` with the vertical
    balance ``T_v = max(0, W - L_max_eff(V)) / sin(phi)`` (the wing carries what it can,
    up to C_Lmax_eff) and the horizontal balance ``T_h = D(V) / cos(phi)``, where D is
    the drag at the design pitch in level flight from
    :func:`tiltcli.physics.aero.aero_forces` (wing, tail, fuselage). Feasible where
    ``rotor_power_w(T_req, V, phi) <= P_eff`` (momentum theory with profile power,
    :func:`tiltcli.physics.propulsion.rotor_power_w`) and ``T_req <= T_eff``. Modelling
    choices: lift and drag are not evaluated at the same angle of attack (the lift is the
    most the wing could give, the drag that of the design pitch), so the line bounds
    what the engines can hold rather than one trimmed state; with T_v > T_h the excess
    horizontal thrust accelerates the aircraft, which a conversion wants.
    ``T_v <= T_eff`` is Eq. 5 again; what the power line adds is the power limit and,
    at high tilt, the drag the rotors cannot balance (``T_h`` grows as
    1 / cos(phi) and is infinite at phi = 90 deg for V > 0). At sea level it is the
    horizontal balance that binds (tilts within ~5 deg of 90); at altitude, where the
    power available lapses, P(T_v) also bounds the low tilts at low speed.
velocity constraint (paper 4.4)
    ``V <= V_max(tau)``, linear interpolation of ``aircraft.envelope.max_speed_tilt_deg``
    / ``max_speed_m_s`` (held beyond the table ends). No margin is applied.

The trim line is ``trim_free_tilt`` (steady level flight, tilt free) at the design pitch.

The back-conversion's corridor (``direction="back"``, issue 15) evaluates the same bounds
for a decelerating aircraft. Its tilt grid runs to ``aircraft.tilt.max_deg`` (past 90 deg
the thrust points aft; the stall bound's T sin(phi), the velocity table held past its end
and the exact lever arms hold there), at the forward grid's spacing; the power bound needs
only the vertical balance T_v (drag brakes, it is not balanced) and adds that the thrust
holding the altitude must not push the aircraft faster: T_v cos(phi) <= D.
:func:`deceleration_available` is the largest steady deceleration inside it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from tiltcli.config.schema import Config
from tiltcli.physics import params
from tiltcli.physics.aero import aero_forces, lift_drag_coefficients
from tiltcli.physics.atmosphere import RHO0_KG_M3, density_scalar
from tiltcli.physics.propulsion import power_available_w, rotor_power_w

BOUNDARY_NAMES = ("stall", "power", "velocity")
"""Constraint names, in the order of paper sections 4.2-4.4."""

_BISECT_STEPS = 40
_TOL_DEG = 1e-6


@dataclass(frozen=True)
class CorridorMap:
    """The conversion corridor on its (speed, tilt) grid (paper section 4, Figure 2).

    Arrays indexed ``[i]`` run over ``speed_m_s``, ``[j]`` over ``tilt_deg`` and
    ``[i, j]`` over both. A missing value (no safe tilt, no feasible speed, no trim) is
    NaN; :meth:`boundaries` and :func:`nan_to_none` turn it into None for JSON.

    Attributes
    ----------
    speed_m_s, tilt_deg
        The grid [m/s], [deg].
    safe
        All constraints hold (with the margin) [i, j].
    stall_ok, power_ok, velocity_ok
        Each constraint with the margin [i, j].
    stall_ok_raw, power_ok_raw
        The stall and power constraints without the margin (m = 0) [i, j].
    tilt_min_deg, tilt_max_deg
        The safe tilt range at each speed [i], refined between grid tilts by bisection
        (NaN where no tilt is safe).
    stall_min_speed_m_s, stall_min_speed_raw_m_s
        Closed-form stall boundary V_min(tau) with / without the margin [j].
    power_max_speed_m_s, power_max_speed_raw_m_s
        Largest power-feasible grid speed at each tilt with / without margin [j] (NaN if
        none; equal to the grid end where power does not limit on the grid).
    velocity_max_speed_m_s
        The envelope table interpolated at each tilt [j].
    power_slack, power_slack_raw
        min(1 - P_req / P_eff, acos(D / T_eff) - phi) with / without the margin [i, j]:
        its zero contour is the maximum-power line (NaN inside the stall region, where
        T_v > T_eff; clipped at -1).
    trim_tilt_deg
        Free-tilt level-flight trim at the design pitch [i] (NaN where no trim).
    altitude_m
        Altitude of the ISA density used.
    lift_model
        ``cl_max`` or ``design_pitch``: the lift in Eq. 5 (see :func:`compute_corridor`).
    parameters
        Every number needed to check the boundaries by hand (see
        :func:`compute_corridor`).
    """

    speed_m_s: np.ndarray
    tilt_deg: np.ndarray
    safe: np.ndarray
    stall_ok: np.ndarray
    power_ok: np.ndarray
    velocity_ok: np.ndarray
    stall_ok_raw: np.ndarray
    power_ok_raw: np.ndarray
    tilt_min_deg: np.ndarray
    tilt_max_deg: np.ndarray
    stall_min_speed_m_s: np.ndarray
    stall_min_speed_raw_m_s: np.ndarray
    power_max_speed_m_s: np.ndarray
    power_max_speed_raw_m_s: np.ndarray
    velocity_max_speed_m_s: np.ndarray
    power_slack: np.ndarray
    power_slack_raw: np.ndarray
    trim_tilt_deg: np.ndarray
    altitude_m: float
    lift_model: str = "cl_max"
    parameters: dict[str, float] = field(default_factory=dict)
    direction: str = "forward"

    @property
    def is_empty(self) -> bool:
        """True when no grid speed has a safe tilt."""
        return bool(np.all(np.isnan(self.tilt_min_deg)))

    @property
    def safe_area_m_s_deg(self) -> float:
        """Area of the safe region in the (V, tau) plane [m/s deg], from the refined
        tilt range (trapezoidal in speed, missing speeds count as zero width)."""
        width = np.nan_to_num(self.tilt_max_deg - self.tilt_min_deg, nan=0.0)
        return float(np.sum(0.5 * (width[1:] + width[:-1]) * np.diff(self.speed_m_s)))

    def boundaries(self) -> dict[str, list[float | None]]:
        """The raw boundaries by name, JSON-ready (NaN -> None)."""
        return {
            "tilt_deg": nan_to_none(self.tilt_deg),
            "stall_min_speed_m_s": nan_to_none(self.stall_min_speed_m_s),
            "stall_min_speed_no_margin_m_s": nan_to_none(self.stall_min_speed_raw_m_s),
            "power_max_speed_m_s": nan_to_none(self.power_max_speed_m_s),
            "power_max_speed_no_margin_m_s": nan_to_none(self.power_max_speed_raw_m_s),
            "velocity_max_speed_m_s": nan_to_none(self.velocity_max_speed_m_s),
        }


@dataclass(frozen=True)
class ScheduleViolation:
    """A grid speed at which the tilt schedule leaves the safe range (paper 5.1)."""

    speed_m_s: float
    tilt_deg: float
    tilt_min_deg: float | None
    tilt_max_deg: float | None

    def message(self) -> str:
        """One line, e.g. ``schedule leaves the conversion corridor at 12.0 m/s (tilt
        40.0 deg outside [45.1, 90.0])``."""
        where = f"schedule leaves the conversion corridor at {self.speed_m_s:.1f} m/s"
        if self.tilt_min_deg is None or self.tilt_max_deg is None:
            return f"{where} (tilt {self.tilt_deg:.1f} deg; no tilt is safe at this speed)"
        return (
            f"{where} (tilt {self.tilt_deg:.1f} deg outside "
            f"[{self.tilt_min_deg:.1f}, {self.tilt_max_deg:.1f}])"
        )

    def to_dict(self) -> dict[str, float | None]:
        return {
            "speed_m_s": self.speed_m_s,
            "tilt_deg": self.tilt_deg,
            "tilt_min_deg": self.tilt_min_deg,
            "tilt_max_deg": self.tilt_max_deg,
        }


def nan_to_none(values: np.ndarray) -> list[float | None]:
    """A float array as a list with NaN as None (JSON null)."""
    return [None if not math.isfinite(v) else float(v) for v in np.asarray(values, float).ravel()]


# --------------------------------------------------------------------------------------
# Lift capability
# --------------------------------------------------------------------------------------


def wing_coefficient_args(packed: np.ndarray) -> tuple[float, ...]:
    """The wing's arguments of :func:`~tiltcli.physics.aero.lift_drag_coefficients` after
    alpha, from the packed parameters: cl0, cl_alpha [1/rad], stall angle [rad], stall
    sharpness, cd0, Oswald e, AR."""
    p = packed
    names = ("CL0_W", "CLA_W", "ASTALL_W", "MSTALL", "CD0_W", "E_W", "AR_W")
    return tuple(float(p[params.INDEX[n]]) for n in names)


def wing_cl_max(packed: np.ndarray) -> tuple[float, float]:
    """Maximum of the wing lift curve over alpha (paper 4.2), found numerically.

    Returns
    -------
    (cl_max_wing, alpha_wing_rad)
        The peak C_L of :func:`~tiltcli.physics.aero.lift_drag_coefficients` with the
        packed wing parameters and the wing angle of attack where it occurs.
    """
    args = wing_coefficient_args(packed)

    def cl(alpha: float) -> float:
        return float(lift_drag_coefficients(alpha, *args)[0])

    grid = np.radians(np.arange(-89.0, 89.0 + 1e-9, 0.05))
    vals = np.array([cl(float(a)) for a in grid])
    k = int(np.argmax(vals))
    lo, hi = float(grid[max(k - 1, 0)]), float(grid[min(k + 1, grid.size - 1)])
    # golden-section refinement inside the bracketing grid cells
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = cl(c), cl(d)
    for _ in range(60):
        if fc > fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = cl(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = cl(d)
    alpha = 0.5 * (a + b)
    best = max((cl(alpha), alpha), (float(vals[k]), float(grid[k])))
    return best[0], best[1]


def tail_cl_increment(packed: np.ndarray, alpha_wing_rad: float) -> float:
    """Tail lift at the wing angle of attack ``alpha_wing_rad``, as a C_L increment
    referenced to the wing area: eta_t S_t C_Lt(alpha_t) / S (paper Eq. 1, L_t).

    alpha_t = alpha_b - (d eps / d alpha) sin(alpha_b) + i_t with the body angle
    alpha_b = alpha_w - i_w, as in :func:`~tiltcli.physics.aero.aero_forces`.
    """
    p = packed
    alpha_b = alpha_wing_rad - p[params.INC_W]
    alpha_t = alpha_b - p[params.DOWNWASH] * math.sin(alpha_b) + p[params.INC_T]
    cl_t = lift_drag_coefficients(
        alpha_t,
        0.0,
        p[params.CLA_T],
        p[params.ASTALL_T],
        p[params.MSTALL],
        p[params.CD0_T],
        p[params.E_W],
        p[params.AR_T],
    )[0]
    return float(p[params.ETA_T] * p[params.S_T] * cl_t / p[params.S_W])


def level_drag_lift(
    config: Config, speed_m_s: Any, altitude_m: float, pitch_deg: float, packed: Any = None
) -> tuple[np.ndarray, np.ndarray]:
    """Aircraft drag D [N] (paper Eq. 1, F_LX = -D) and wing + tail lift [N] in level flight
    at the given pitch, at each speed: one :func:`aero_forces` evaluation per speed."""
    p = params.pack(config) if packed is None else packed
    theta = math.radians(pitch_deg)
    v = np.asarray(speed_m_s, float)
    forces = np.array([aero_forces(theta, 0.0, float(s), 0.0, altitude_m, p) for s in v.ravel()])
    forces = forces.reshape(*v.shape, -1)
    return -forces[..., 0], forces[..., 3]


def drag_n(config: Config, speed_m_s: Any, altitude_m: float, pitch_deg: float) -> np.ndarray:
    """Aircraft drag D [N] in level flight at the given pitch (:func:`level_drag_lift`)."""
    return level_drag_lift(config, speed_m_s, altitude_m, pitch_deg)[0]


def lift_n(config: Config, speed_m_s: Any, altitude_m: float, pitch_deg: float) -> np.ndarray:
    """Wing + tail lift [N] in level flight at the given pitch (:func:`level_drag_lift`)."""
    return level_drag_lift(config, speed_m_s, altitude_m, pitch_deg)[1]


# --------------------------------------------------------------------------------------
# Constraints
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Consts:
    """Scalars shared by every constraint evaluation."""

    config: Config
    weight_n: float
    thrust_max_n: float
    wing_area_m2: float
    cl_stall: float
    rho: float
    power_available_w: float
    theta_d_rad: float
    vmax_tilt_deg: np.ndarray
    vmax_speed_m_s: np.ndarray
    back: bool = False


def _stall_slack_n(c: _Consts, v: np.ndarray, phi: np.ndarray, margin: float) -> np.ndarray:
    """T_eff sin(phi) + q S C_Lmax_eff - W [N] (Eq. 5): >= 0 where the wing-stall
    constraint holds."""
    k = 1.0 - margin
    q = 0.5 * c.rho * v * v
    return k * c.thrust_max_n * np.sin(phi) + q * c.wing_area_m2 * k * c.cl_stall - c.weight_n


def _power_terms(
    c: _Consts, v: np.ndarray, drag: np.ndarray, phi: np.ndarray, margin: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Maximum-power constraint (paper 4.3): ``(ok, slack, t_v_ok)``.

    ``ok``: T_req <= T_eff and P(T_req) <= P_eff. ``slack``: min(1 - P / P_eff,
    acos(D / T_eff) - phi [rad]), >= 0 where the power and the horizontal balance are
    feasible (clipped at -1; only its zero contour means anything). ``t_v_ok``:
    T_v <= T_eff, which is Eq. 5 again.
    """
    k = 1.0 - margin
    t_eff = k * c.thrust_max_n
    lift_max = 0.5 * c.rho * v * v * c.wing_area_m2 * k * c.cl_stall
    need_v = np.maximum(c.weight_n - lift_max, 0.0)
    s, co = np.sin(phi), np.cos(phi)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_v = np.where(
            need_v <= 0.0, 0.0, np.where(s > 0.0, need_v / np.where(s > 0, s, 1.0), np.inf)
        )
        t_h = np.where(
            drag <= 0.0, 0.0, np.where(co > 0.0, drag / np.where(co > 0, co, 1.0), np.inf)
        )
    if c.back:
        # decelerating: drag brakes, so the thrust need not balance it; instead the
        # thrust that holds the altitude must not push the aircraft faster (its forward
        # part T_v cos(phi) within the drag; aft of vertical it brakes too)
        t_h = np.zeros_like(t_v)
    t_req = np.maximum(t_v, t_h)
    finite = np.isfinite(t_req)
    power = rotor_power_w(np.where(finite, t_req, 0.0), v, phi, c.rho, c.config)
    p_eff = k * c.power_available_w
    ok = (t_req <= t_eff) & (power <= p_eff)
    # T_h <= T_eff  <=>  phi <= acos(D / T_eff): an angle slack, linear in tau, so the
    # contour through the grid is exact even though T_h is singular at phi = 90 deg
    angle_slack = np.arccos(np.clip(drag / t_eff, 0.0, 1.0)) - phi
    if c.back:
        with np.errstate(invalid="ignore"):
            push = np.where(finite, t_v * co, np.inf)
        brakes = push <= drag
        ok = ok & brakes
        angle_slack = np.where(
            np.isfinite(push), np.clip((drag - push) / c.weight_n, -1.0, 1.0), -1.0
        )
    power_slack = np.where(t_req <= t_eff, 1.0 - power / p_eff, 1.0)  # else: the angle decides
    slack = np.maximum(np.minimum(angle_slack, power_slack), -1.0)
    return ok, slack, t_v <= t_eff


def _power_ok(
    c: _Consts, v: np.ndarray, drag: np.ndarray, phi: np.ndarray, margin: float
) -> np.ndarray:
    return _power_terms(c, v, drag, phi, margin)[0]


def _velocity_ok(c: _Consts, v: np.ndarray, tau_deg: np.ndarray) -> np.ndarray:
    return v <= np.interp(tau_deg, c.vmax_tilt_deg, c.vmax_speed_m_s)


def _safe(
    c: _Consts, v: np.ndarray, drag: np.ndarray, tau_deg: np.ndarray, margin: float
) -> np.ndarray:
    phi = c.theta_d_rad + np.radians(tau_deg)
    return (
        (_stall_slack_n(c, v, phi, margin) >= 0.0)
        & _power_ok(c, v, drag, phi, margin)
        & _velocity_ok(c, v, tau_deg)
    )


def stall_min_speed_m_s(
    tilt_deg: np.ndarray,
    weight_n: float,
    thrust_max_n: float,
    rho: float,
    wing_area_m2: float,
    cl_max: float,
    margin: float,
    design_pitch_deg: float = 0.0,
) -> np.ndarray:
    """Closed-form wing-stall boundary (Eq. 5 solved for V):
    V_min = sqrt(2 (W - T_eff sin(theta_d + tau)) / (rho S C_Lmax_eff)), 0 where the
    numerator <= 0."""
    k = 1.0 - margin
    phi = np.radians(design_pitch_deg + np.asarray(tilt_deg, float))
    num = weight_n - k * thrust_max_n * np.sin(phi)
    return np.sqrt(np.maximum(2.0 * num, 0.0) / (rho * wing_area_m2 * k * cl_max))


def _refine_edge(
    c: _Consts,
    v: np.ndarray,
    drag: np.ndarray,
    t_bad: np.ndarray,
    t_good: np.ndarray,
    margin: float,
) -> np.ndarray:
    """Bisection (vectorised over speeds) for the tilt where safety switches between
    ``t_bad`` (unsafe) and ``t_good`` (safe)."""
    bad, good = t_bad.astype(float).copy(), t_good.astype(float).copy()
    for _ in range(_BISECT_STEPS):
        mid = 0.5 * (bad + good)
        ok = _safe(c, v, drag, mid, margin)
        good = np.where(ok, mid, good)
        bad = np.where(ok, bad, mid)
    return good


def compute_corridor(
    config: Config,
    altitude_m: float = 0.0,
    lift_model: Literal["cl_max", "design_pitch"] = "cl_max",
    direction: Literal["forward", "back"] = "forward",
) -> CorridorMap:
    """The corridor of ``config`` at ``altitude_m`` (paper 4, Figure 2; back: module doc).

    Parameters
    ----------
    config
        Aircraft and ``[corridor]`` settings (grid, margin, design pitch).
    altitude_m
        ISA density altitude (0-20000 m); power available lapses as sigma^power_lapse_exponent.
    lift_model
        The lift coefficient in Eq. 5 and T_v: ``cl_max`` (default: the most the wing and
        tail can give, the aircraft may pitch up to the stall angle) or ``design_pitch``
        (the lift at the held design pitch, so the stall bound at tilt 0 is the
        zero-pitch trim speed over sqrt(1 - m), as paper 4.5 describes the end point
        "at the border of the wing stall constraint ... within the margin of safety").

    Returns
    -------
    CorridorMap
        Masks, the refined safe tilt range per speed, the boundaries by name, the trim
        line and ``parameters``: ``weight_n``, ``max_thrust_n`` (T_max before margin),
        ``max_thrust_eff_n``, ``wing_area_m2``, ``cl_max`` (wing + tail at the wing's
        stall angle, referenced to the wing area), ``cl_max_wing``,
        ``wing_alpha_at_cl_max_deg``, ``air_density_kg_m3``, ``altitude_m``,
        ``cl_design`` (wing + tail at the design pitch), ``cl_stall`` (the one used,
        by ``lift_model``), ``safety_margin``, ``design_pitch_deg``, ``power_available_w``
        (before margin), ``power_eff_w``, ``trim_zero_tilt_speed_m_s`` (trim line at 0 deg).

    Raises
    ------
    ValueError
        Altitude outside 0-20000 m, an unknown ``lift_model``, a non-positive lift slope.
    """
    if not (math.isfinite(altitude_m) and 0.0 <= altitude_m <= 20000.0):
        raise ValueError(f"altitude must be within 0-20000 m (got {altitude_m})")
    if lift_model not in ("cl_max", "design_pitch"):
        raise ValueError(f"lift_model must be 'cl_max' or 'design_pitch' (got {lift_model!r})")
    a, cc = config.aircraft, config.corridor
    margin = cc.safety_margin
    packed = params.pack(config)
    c, lift_coefficients = _constants(config, altitude_m, lift_model, packed)
    c, speed, tilt = _direction_grid(config, c, direction)
    drag, lift = level_drag_lift(config, speed, altitude_m, cc.design_pitch_deg, packed)

    V, TAU = np.meshgrid(speed, tilt, indexing="ij")
    Dg = np.broadcast_to(drag[:, None], V.shape)
    PHI = c.theta_d_rad + np.radians(TAU)
    stall_ok = _stall_slack_n(c, V, PHI, margin) >= 0.0
    stall_ok_raw = _stall_slack_n(c, V, PHI, 0.0) >= 0.0
    power_ok, power_slack, tv_ok = _power_terms(c, V, Dg, PHI, margin)
    power_ok_raw, power_slack_raw, tv_ok_raw = _power_terms(c, V, Dg, PHI, 0.0)
    velocity_ok = _velocity_ok(c, V, TAU)
    safe = stall_ok & power_ok & velocity_ok
    tilt_min, tilt_max = _safe_tilt_range(c, speed, tilt, drag, safe, margin)

    stall_args = (a.weight_n, c.thrust_max_n, c.rho, c.wing_area_m2, c.cl_stall)
    numbers: dict[str, float] = {
        "weight_n": a.weight_n,
        "max_thrust_n": c.thrust_max_n,
        "max_thrust_eff_n": (1.0 - margin) * c.thrust_max_n,
        "wing_area_m2": c.wing_area_m2,
        **lift_coefficients,
        "air_density_kg_m3": c.rho,
        "altitude_m": float(altitude_m),
        "safety_margin": margin,
        "design_pitch_deg": cc.design_pitch_deg,
        "power_available_w": c.power_available_w,
        "power_eff_w": (1.0 - margin) * c.power_available_w,
        "trim_zero_tilt_speed_m_s": zero_tilt_trim_speed_m_s(config, altitude_m, packed),
    }
    return CorridorMap(
        speed_m_s=speed,
        tilt_deg=tilt,
        safe=safe,
        stall_ok=stall_ok,
        power_ok=power_ok,
        velocity_ok=velocity_ok,
        stall_ok_raw=stall_ok_raw,
        power_ok_raw=power_ok_raw,
        tilt_min_deg=tilt_min,
        tilt_max_deg=tilt_max,
        stall_min_speed_m_s=stall_min_speed_m_s(tilt, *stall_args, margin, cc.design_pitch_deg),
        stall_min_speed_raw_m_s=stall_min_speed_m_s(tilt, *stall_args, 0.0, cc.design_pitch_deg),
        power_max_speed_m_s=_last_speed(power_ok, speed),
        power_max_speed_raw_m_s=_last_speed(power_ok_raw, speed),
        velocity_max_speed_m_s=np.interp(tilt, c.vmax_tilt_deg, c.vmax_speed_m_s),
        power_slack=np.where(tv_ok, power_slack, np.nan),
        power_slack_raw=np.where(tv_ok_raw, power_slack_raw, np.nan),
        trim_tilt_deg=trim_line_deg(config, speed, altitude_m, lift, drag),
        altitude_m=float(altitude_m),
        lift_model=lift_model,
        parameters=numbers,
        direction=direction,
    )


CORRIDOR_SPEEDS_MAX = 20_000
"""Work budget of one corridor: at most this many speeds (each is one level-flight trim
for the trim line, ~1.5 ms here when its trim is cached, several times that when not) and
:data:`CORRIDOR_CELLS_MAX` grid cells (speeds x tilts, ~4 us each). The schema allows
100000 x 100000; 100000 x 100 took about 7 min."""
CORRIDOR_CELLS_MAX = 2_000_000


def check_grid(speed_points: int, tilt_points: int) -> None:
    """Refuse a corridor grid past the work budget (:data:`CORRIDOR_SPEEDS_MAX`,
    :data:`CORRIDOR_CELLS_MAX`) before any of it is computed: ``ValueError``, one line."""
    cells = speed_points * tilt_points
    if speed_points > CORRIDOR_SPEEDS_MAX or cells > CORRIDOR_CELLS_MAX:
        raise ValueError(
            f"corridor.speed_points x corridor.tilt_points = {speed_points} x {tilt_points}: "
            f"past the corridor's work budget (at most {CORRIDOR_SPEEDS_MAX} speeds, each a "
            f"trim, and {CORRIDOR_CELLS_MAX:,} cells); give a coarser grid"
        )


def _direction_grid(
    config: Config, c: _Consts, direction: str
) -> tuple[_Consts, np.ndarray, np.ndarray]:
    """The constants, speed grid [m/s] and tilt grid [deg] of a direction: tilt 0-90 deg
    forward; back, to aircraft.tilt.max_deg at the forward grid's spacing, the constants
    marked ``back``."""
    if direction not in ("forward", "back"):
        raise ValueError(f"direction must be 'forward' or 'back' (got {direction!r})")
    cc = config.corridor
    check_grid(cc.speed_points, cc.tilt_points)
    speed, n = np.linspace(0.0, cc.speed_max_m_s, cc.speed_points), cc.tilt_points
    if direction == "forward":
        return c, speed, np.linspace(0.0, 90.0, n)
    end = max(90.0, config.aircraft.tilt.max_deg)
    tilt = np.linspace(0.0, end, round((n - 1) * end / 90) + 1)
    return dataclasses.replace(c, back=True), speed, tilt


def _last_speed(ok: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """Per tilt, the highest grid speed at which ``ok`` holds (NaN if none)."""
    has = ok.any(axis=0)
    i_last = speed.size - 1 - np.argmax(ok[::-1, :], axis=0)
    return np.where(has, speed[i_last], np.nan)


def _constants(
    config: Config, altitude_m: float, lift_model: str, packed: np.ndarray
) -> tuple[_Consts, dict[str, float]]:
    """The corridor's constants and its lift coefficients (``cl_max``, ``cl_max_wing``,
    ``wing_alpha_at_cl_max_deg``, ``cl_design``, ``cl_stall``: the one used)."""
    a, cc = config.aircraft, config.corridor
    rho = float(density_scalar(altitude_m))
    cl_w, alpha_w = wing_cl_max(packed)
    cl_max = cl_w + tail_cl_increment(packed, alpha_w)
    v_ref = 10.0
    cl_design = float(
        level_drag_lift(config, [v_ref], altitude_m, cc.design_pitch_deg, packed)[1][0]
        / (0.5 * rho * v_ref**2 * a.wing.area_m2)
    )
    cl_stall = cl_max if lift_model == "cl_max" else cl_design
    if cl_stall <= 0.0:
        raise ValueError(
            f"the lift coefficient at the design pitch is not positive ({cl_design:.3g})"
        )
    c = _Consts(
        config=config,
        weight_n=a.weight_n,
        thrust_max_n=a.max_thrust_total_n,
        wing_area_m2=a.wing.area_m2,
        cl_stall=cl_stall,
        rho=rho,
        power_available_w=float(power_available_w(rho / RHO0_KG_M3, config)),
        theta_d_rad=math.radians(cc.design_pitch_deg),
        vmax_tilt_deg=np.asarray(a.envelope.max_speed_tilt_deg, float),
        vmax_speed_m_s=np.asarray(a.envelope.max_speed_m_s, float),
    )
    coefficients = {
        "cl_max": cl_max,
        "cl_max_wing": cl_w,
        "wing_alpha_at_cl_max_deg": math.degrees(alpha_w),
        "cl_design": cl_design,
        "cl_stall": cl_stall,
    }
    return c, coefficients


def _safe_tilt_range(
    c: _Consts,
    speed: np.ndarray,
    tilt: np.ndarray,
    drag: np.ndarray,
    safe: np.ndarray,
    margin: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest safe tilt [deg] per speed, refined between grid tilts (NaN where
    no tilt is safe)."""
    any_safe = safe.any(axis=1)
    j_lo = np.argmax(safe, axis=1)
    j_hi = tilt.size - 1 - np.argmax(safe[:, ::-1], axis=1)
    t_lo, t_hi = tilt[j_lo].astype(float), tilt[j_hi].astype(float)
    lo, hi = any_safe & (j_lo > 0), any_safe & (j_hi < tilt.size - 1)
    if lo.any() or hi.any():  # both edges in one bisection (elementwise: the same values)
        edges = _refine_edge(
            c,
            np.concatenate([speed[lo], speed[hi]]),
            np.concatenate([drag[lo], drag[hi]]),
            np.concatenate([tilt[j_lo[lo] - 1], tilt[j_hi[hi] + 1]]),
            np.concatenate([t_lo[lo], t_hi[hi]]),
            margin,
        )
        t_lo[lo], t_hi[hi] = edges[: int(lo.sum())], edges[int(lo.sum()) :]
    return np.where(any_safe, t_lo, np.nan), np.where(any_safe, t_hi, np.nan)


def check_not_empty(cor: CorridorMap, config: Config) -> None:
    """Raise ``ValueError`` (the CLI's one-line message) if no tilt is safe at any speed."""
    if cor.is_empty:
        raise ValueError(
            f"the conversion corridor is empty: no safe tilt at any speed in "
            f"0-{config.corridor.speed_max_m_s:g} m/s (T_eff = "
            f"{cor.parameters['max_thrust_eff_n']:.0f} N, "
            f"W = {cor.parameters['weight_n']:.0f} N, "
            f"corridor.safety_margin = {config.corridor.safety_margin:g}); raise "
            "corridor.speed_max_m_s or lower the margin"
        )


def zero_tilt_trim_speed_m_s(
    config: Config, altitude_m: float, packed: np.ndarray | None = None
) -> float:
    """Speed [m/s] where the trim line reaches tilt 0 at the design pitch: the wing and
    tail lift at that pitch equal the weight, V = sqrt(2 W / (rho S C_L(theta_d)))
    (NaN when that lift coefficient is not positive)."""
    ref = 10.0
    lift = float(
        level_drag_lift(config, [ref], altitude_m, config.corridor.design_pitch_deg, packed)[1][0]
    )
    if lift <= 0.0:
        return math.nan
    return ref * math.sqrt(config.aircraft.weight_n / lift)


def trim_line_deg(
    config: Config,
    speed_m_s: np.ndarray,
    altitude_m: float,
    lift: np.ndarray | None = None,
    drag: np.ndarray | None = None,
) -> np.ndarray:
    """Free-tilt level-flight trim tilt [deg] at the design pitch per speed (NaN: no trim).

    The force balance alone fixes the thrust direction, phi = atan2(W - L, D) at the
    design pitch, so speeds where that gives a tilt outside 0-90 deg have no trim and are
    skipped; the others are solved with :func:`~tiltcli.physics.trim.trim_free_tilt`
    (which also balances the pitching moment with F1 >= 0, F2 >= 0).
    """
    from tiltcli.physics.trim import TrimError, trim_free_tilt

    pitch = config.corridor.design_pitch_deg
    v = np.asarray(speed_m_s, float)
    if lift is None or drag is None:
        level_drag, level_lift = level_drag_lift(config, v, altitude_m, pitch)
        lift = level_lift if lift is None else lift
        drag = level_drag if drag is None else drag
    est = np.degrees(np.arctan2(config.aircraft.weight_n - lift, drag)) - pitch
    out = np.full(v.shape, np.nan)
    for i, s in enumerate(v):
        if not -1e-4 <= est[i] <= 90.0 + 1e-4:
            continue
        try:
            out[i] = trim_free_tilt(config, float(s), altitude_m, pitch).tilt_deg
        except TrimError:
            continue
    return out


# --------------------------------------------------------------------------------------
# Tilt schedule (paper 5.1)
# --------------------------------------------------------------------------------------


def schedule_tilt_deg(speed_knots_m_s: Any, tilt_knots_deg: Any, speed_m_s: Any) -> np.ndarray:
    """The schedule's tilt [deg]: linear between knots, held beyond the end knots."""
    return np.interp(
        np.asarray(speed_m_s, float),
        np.asarray(speed_knots_m_s, float),
        np.asarray(tilt_knots_deg, float),
    )


def schedule_violations(
    corridor: CorridorMap, speed_knots_m_s: Any, tilt_knots_deg: Any
) -> list[ScheduleViolation]:
    """Grid speeds, up to the last knot, where the schedule is outside
    [tilt_min, tilt_max] (or where no tilt is safe)."""
    knots_v = np.asarray(speed_knots_m_s, float)
    v = corridor.speed_m_s[corridor.speed_m_s <= knots_v[-1] + 1e-9]
    tau = schedule_tilt_deg(knots_v, tilt_knots_deg, v)
    lo, hi = corridor.tilt_min_deg[: v.size], corridor.tilt_max_deg[: v.size]
    bad = np.isnan(lo) | (tau < lo - _TOL_DEG) | (tau > hi + _TOL_DEG)
    return [
        ScheduleViolation(
            float(v[i]),
            float(tau[i]),
            None if np.isnan(lo[i]) else float(lo[i]),
            None if np.isnan(hi[i]) else float(hi[i]),
        )
        for i in np.flatnonzero(bad)
    ]


def schedule_inside(corridor: CorridorMap, config: Config) -> list[ScheduleViolation]:
    """Violations of the config's ``[schedule]`` (empty list: the schedule is inside): the
    back schedule for a back corridor."""
    sc = config.schedule
    if corridor.direction == "back":
        return schedule_violations(corridor, sc.back_speed_m_s, sc.back_tilt_deg)
    return schedule_violations(corridor, sc.speed_m_s, sc.tilt_deg)


def deceleration_available(
    config: Config, speed_m_s: Any, altitude_m: float = 0.0, corridor: CorridorMap | None = None
) -> np.ndarray:
    """The largest steady deceleration [m/s^2] the back-conversion can fly at each speed
    (level flight, Eq. 1-2): over tilts within the back corridor's safe range at that speed
    (``corridor``, by default :func:`compute_corridor` with ``direction="back"``) and
    pitch attitudes within control.back_pitch_min_deg .. back_pitch_max_deg (0.05 deg
    steps), the wing short of stall, the thrust T = (W - L) / sin(phi) >= 0 holding the
    altitude within T_eff = (1 - m) T_max, the deceleration is
    -(T cos(phi) + F_LX) / m, phi = theta + tau. NaN where nothing is feasible. It sets
    the planned profile's defaults (control.back_*deceleration*)."""
    from tiltcli.physics.fused import aero_forces_rho

    cor = (
        corridor if corridor is not None else compute_corridor(config, altitude_m, direction="back")
    )
    p = params.pack(config)
    rho = float(density_scalar(altitude_m))
    c = config.control
    pitches = np.radians(np.arange(c.back_pitch_min_deg, c.back_pitch_max_deg + 1e-9, 0.05))
    weight, mass = config.aircraft.weight_n, config.aircraft.mass_kg
    t_eff = (1.0 - config.corridor.safety_margin) * config.aircraft.max_thrust_total_n
    stall = math.radians(config.aircraft.wing.alpha_stall_deg)
    v_all = np.asarray(speed_m_s, float)
    lo = np.interp(v_all, cor.speed_m_s, cor.tilt_min_deg)
    hi = np.interp(v_all, cor.speed_m_s, cor.tilt_max_deg)
    out = np.full(v_all.shape, np.nan)
    for i, v in enumerate(v_all):
        if not (np.isfinite(lo[i]) and np.isfinite(hi[i])):
            continue
        taus = np.radians(np.linspace(lo[i], min(hi[i], config.aircraft.tilt.max_deg), 41))
        for th in pitches:
            fxa, fza, _, _, alpha_w = aero_forces_rho(float(th), 0.0, float(v), 0.0, rho, p)
            if alpha_w >= stall or weight + fza < 0.0:
                continue
            phi = th + taus
            sin_phi = np.sin(phi)
            up = sin_phi > 1e-3
            thrust = np.where(up, (weight + fza) / np.where(up, sin_phi, 1.0), np.inf)
            feasible = up & (thrust <= t_eff)
            if feasible.any():
                dec = -(thrust[feasible] * np.cos(phi[feasible]) + fxa) / mass
                out[i] = np.nanmax([out[i], dec.max()])
    return out


def minimum_time_to_hover_s(speed_m_s: np.ndarray, decel_m_s2: np.ndarray) -> float:
    """The time [s] to slow from the top of ``speed_m_s`` (ascending) to 0 flying the
    deceleration ``decel_m_s2`` at each speed: the integral of dV / a (trapezoidal in
    1/a); inf where a deceleration is missing or not positive. A lower bound on the time
    to hover when ``decel_m_s2`` is :func:`deceleration_available`."""
    v = np.asarray(speed_m_s, float)
    a = np.asarray(decel_m_s2, float)
    if np.any(~np.isfinite(a)) or np.any(a <= 0.0):
        return math.inf
    inv = 1.0 / a
    return float(np.sum(0.5 * (inv[1:] + inv[:-1]) * np.diff(v)))


def derive_schedule(
    corridor: CorridorMap, segments: int, fraction: float = 0.5
) -> tuple[list[float], list[float]]:
    """A tilt schedule inside the safe region, ending at 0 deg (paper 5.1).

    At each grid speed the target tilt lies ``fraction`` of the way from ``tilt_min`` up
    to the lower of ``tilt_max`` and the trim line (past the last trim speed the upper
    end is 0 deg: aeroplane flight), made non-increasing in speed. The schedule ends at
    the first speed where that target reaches 0 deg and is discretised into
    ``segments`` linear segments with equally spaced speed knots (rounded to 0.01); knots
    are raised where a segment would cut below ``tilt_min`` (lowered above ``tilt_max``),
    and if the segments still cannot follow the corridor the end speed moves up the grid
    (0 deg stays safe there).

    Returns
    -------
    (speed_m_s, tilt_deg)
        Knot lists, ready for a ``[schedule]`` table.

    Raises
    ------
    ValueError
        ``segments < 1``, ``fraction`` outside [0, 1], or no schedule reaching 0 deg
        inside the corridor on the grid.
    """
    if segments < 1:
        raise ValueError(f"segments must be at least 1 (got {segments})")
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"fraction must be within [0, 1] (got {fraction})")
    v, lo, hi, trim = (
        corridor.speed_m_s,
        corridor.tilt_min_deg,
        corridor.tilt_max_deg,
        corridor.trim_tilt_deg,
    )
    has_trim = np.isfinite(trim)
    last_trim_v = v[np.flatnonzero(has_trim)[-1]] if has_trim.any() else -1.0
    upper = np.where(has_trim, np.minimum(hi, trim), np.where(v > last_trim_v, 0.0, hi))
    target = np.maximum(lo, lo + fraction * (upper - lo))
    target = np.fmin.accumulate(np.where(np.isnan(lo), np.nan, target))
    ends = np.flatnonzero(target <= 1e-9)
    gap = np.flatnonzero(np.isnan(lo))
    blocked = gap.size > 0 and (ends.size == 0 or gap[0] <= ends[0])
    if blocked or ends.size == 0:
        why = (
            f"{v[gap[0]]:.1f} m/s has no safe tilt"
            if blocked
            else "tilt 0 deg is never reached below the trim line; raise corridor.speed_max_m_s"
        )
        raise ValueError(
            f"no schedule to aeroplane mode inside the corridor on 0-{v[-1]:.1f} m/s ({why})"
        )
    if v[ends[0]] <= 0.0:
        raise ValueError("the corridor allows 0 deg tilt at zero speed: no conversion to schedule")
    # end where the target first reaches 0 deg; if the segments cannot follow the corridor
    # there, end later (0 deg stays safe) in steps of 2.5 % of the grid
    step = max(1, v.size // 40)
    for i_end in range(int(ends[0]), v.size, step):
        if not np.isfinite(lo[i_end]) or lo[i_end] > 0.0:
            break
        fit = _fit_knots(corridor, target, i_end, segments)
        if fit is not None:
            return fit
    raise ValueError(
        f"could not fit {segments} linear segments inside the corridor; try more segments"
    )


def _fit_knots(
    corridor: CorridorMap, target: np.ndarray, i_end: int, segments: int
) -> tuple[list[float], list[float]] | None:
    """Knots on equally spaced speeds 0 .. speed[i_end] through ``target``, ending at
    0 deg, raised (or lowered) until every grid speed is inside; None if that fails."""
    v = corridor.speed_m_s
    knots_v = np.round(np.linspace(0.0, float(v[i_end]), segments + 1), 2)
    knots_t = np.round(np.interp(knots_v, v[: i_end + 1], np.nan_to_num(target[: i_end + 1])), 2)
    knots_t[-1] = 0.0
    knots_t = np.fmin.accumulate(knots_t)
    for _ in range(100):
        bad = schedule_violations(corridor, knots_v, knots_t)
        if not bad:
            return [float(x) for x in knots_v], [float(x) for x in knots_t]
        raise_by = np.zeros(segments + 1)
        lower_by = np.zeros(segments + 1)
        for viol in bad:
            if viol.tilt_min_deg is None or viol.tilt_max_deg is None:
                continue
            k = int(
                np.clip(np.searchsorted(knots_v, viol.speed_m_s, side="right") - 1, 0, segments - 1)
            )
            s = (viol.speed_m_s - knots_v[k]) / (knots_v[k + 1] - knots_v[k])
            if viol.tilt_deg < viol.tilt_min_deg:
                d = viol.tilt_min_deg - viol.tilt_deg + 0.01
                if k + 1 < segments:  # lift the whole segment
                    raise_by[k] = max(raise_by[k], d)
                    raise_by[k + 1] = max(raise_by[k + 1], d)
                else:  # the last knot stays at 0 deg: pivot about it
                    raise_by[k] = max(raise_by[k], d / max(1.0 - s, 1e-3))
            else:
                d = viol.tilt_deg - viol.tilt_max_deg + 0.01
                lower_by[k] = max(lower_by[k], d)
                lower_by[k + 1] = max(lower_by[k + 1], d)
        knots_t = np.clip(knots_t + raise_by - lower_by, 0.0, 90.0)
        knots_t = np.ceil(knots_t * 100.0 - 1e-6) / 100.0
        knots_t[-1] = 0.0
        knots_t = np.maximum.accumulate(knots_t[::-1])[::-1]  # non-increasing, only raises
    return None
