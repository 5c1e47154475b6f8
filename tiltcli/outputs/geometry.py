"""The aircraft side view: geometry from the run's resolved config, outlines per frame.

Pure numpy, shared by the rerun sink (a moving side view) and the report's snapshot
figure. Body axes x forward, z down, origin at the CG (the paper's Eq. 1-4 frame).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import Any

import numpy as np

from tiltcli.outputs.split import Columns


@dataclass(frozen=True)
class AircraftGeometry:
    """Side-view drawing of the aircraft, body axes x forward, z down, origin at the CG.

    Built from the run's resolved config by :func:`geometry_from_config` (or
    :func:`default_geometry` for the shipped aircraft): pivots, aerodynamic centres,
    chords, rotor size and thrust limits are the config's; only the drawing's outline
    sizes (fuselage, nacelles, arrow scale) are fixed here.

    Attributes
    ----------
    wing_pivot_x_m, wing_pivot_z_m, tail_pivot_x_m, tail_pivot_z_m
        Wing (F1) and tail (F2) nacelle pivots in body axes
        (``aircraft.propulsion.*_pivot_*_m``).
    wing_ac_x_m, tail_ac_x_m
        Aerodynamic centres of the wing (``aircraft.wing.arm_m`` ahead) and of the tail
        (``aircraft.tail.arm_m`` behind), where the sections are drawn (quarter chord).
    wing_chord_m, tail_chord_m
        Chords: span / aspect ratio, and sqrt(area / aspect ratio).
    rotor_diameter_m
        Rotor diameter, drawn as the rotor disc seen edge-on.
    f1_max_n, f2_max_n
        Group thrust limits; the arrows share one scale (``arrow_m_per_n``).
    fuselage_length_m, fuselage_height_m, nacelle_length_m, nacelle_width_m
        Outline sizes of the drawing.
    arrow_length_at_f1_max_m
        Length of the F1 arrow at ``f1_max_n``.
    weight_n
        Weight m g [N], the scale of the rerun side view's lift arrow (0: unknown).
    """

    wing_pivot_x_m: float
    wing_pivot_z_m: float
    tail_pivot_x_m: float
    tail_pivot_z_m: float
    wing_ac_x_m: float
    wing_chord_m: float
    tail_ac_x_m: float
    tail_chord_m: float
    rotor_diameter_m: float
    f1_max_n: float
    f2_max_n: float
    fuselage_length_m: float = 19.0
    fuselage_height_m: float = 2.4
    nacelle_length_m: float = 3.2
    nacelle_width_m: float = 0.9
    arrow_length_at_f1_max_m: float = 10.0
    weight_n: float = 0.0

    @property
    def arrow_m_per_n(self) -> float:
        """Arrow length per newton of thrust, the same for both groups [m/N]."""
        return self.arrow_length_at_f1_max_m / self.f1_max_n


@dataclass(frozen=True)
class SideView:
    """Aircraft outlines and thrust arrows for ``n`` frames, in CG-relative earth axes.

    Coordinates are (x forward, z down) relative to the CG, rotated by pitch: add
    the CG position (x_m, -altitude_m) for world coordinates. For a y-up plot use
    (x, -z).

    Attributes
    ----------
    strips
        Part name -> list of polylines, each of shape (n, points, 2).
    arrow_origins_m, arrow_vectors_m
        Shape (n, 2, 2): the F1 and F2 arrows of each frame.
    """

    strips: dict[str, list[np.ndarray]]
    arrow_origins_m: np.ndarray
    arrow_vectors_m: np.ndarray


def _body_outlines(geometry: AircraftGeometry) -> dict[str, list[np.ndarray]]:
    """Fixed outlines in body axes (x forward, z down), one array (points, 2) each."""
    half_l = geometry.fuselage_length_m / 2.0
    half_h = geometry.fuselage_height_m / 2.0
    fuselage = np.array(
        [
            [half_l, 0.1],
            [half_l - 0.8, -0.6 * half_h],
            [half_l - 2.5, -half_h],
            [-0.35 * half_l, -half_h],
            [-half_l, -0.8 * half_h - 0.6],
            [-half_l, -0.8 * half_h],
            [-0.55 * half_l, half_h * 0.35],
            [-0.2 * half_l, half_h],
            [half_l - 2.5, half_h],
            [half_l - 0.6, 0.6 * half_h],
            [half_l, 0.1],
        ]
    )
    # Sections at the aerodynamic centres (quarter chord), at the height of the pivots:
    # x in chords from the centre, z in metres from the pivot height.
    wx, wz, chord = geometry.wing_ac_x_m, geometry.wing_pivot_z_m, geometry.wing_chord_m
    wing_x = np.array([0.25, 0.10, -0.40, -0.75, -0.40, 0.10, 0.25])
    wing = np.stack([wx + wing_x * chord, wz + np.array([0, -0.25, -0.22, 0, 0.12, 0.12, 0])], -1)
    tx, tz, tchord = geometry.tail_ac_x_m, geometry.tail_pivot_z_m, geometry.tail_chord_m
    tail_x, tail_z = np.array([0.25, -0.75, -0.75, 0.25]), np.array([0, -0.12, 0.12, 0])
    tailplane = np.stack([tx + tail_x * tchord, tz + tail_z], -1)
    fin = np.array(
        [
            [-half_l + 2.2, -half_h],
            [-half_l + 0.4, -half_h - 2.6],
            [-half_l - 0.3, -half_h - 2.6],
            [-half_l, -0.8 * half_h - 0.6],
        ]
    )
    return {"fuselage": [fuselage], "wing": [wing], "tail": [tailplane, fin]}


def _rotate(points_xz: np.ndarray, pitch_rad: np.ndarray) -> np.ndarray:
    """Rotate body (x, z) points into earth axes by pitch.

    Parameters
    ----------
    points_xz
        Shape (n, p, 2) or (p, 2) body coordinates.
    pitch_rad
        Shape (n,) pitch angles, positive nose up.

    Returns
    -------
    numpy.ndarray
        Shape (n, p, 2): x_e = x cos(theta) + z sin(theta), z_e = -x sin(theta) + z cos(theta).
    """
    c = np.cos(pitch_rad)[:, None]
    s = np.sin(pitch_rad)[:, None]
    x = points_xz[..., 0]
    z = points_xz[..., 1]
    return np.stack([x * c + z * s, -x * s + z * c], axis=-1)


def side_view(
    frames: Mapping[str, Any], geometry: AircraftGeometry | None = None, pitch_scale: float = 1.0
) -> SideView:
    """Outlines of the aircraft at given pitch, nacelle tilt and thrust, frame by frame.

    Parameters
    ----------
    frames
        Shape (n,) arrays: ``pitch_deg`` (nose up positive), ``tilt_deg`` (nacelle tilt:
        90 deg = thrust straight up in body axes, 0 = forward, past 90 deg tilted back)
        and, when recorded, ``f1_n``/``f2_n`` (wing and tail group thrust; no arrows
        without them).
    geometry
        Drawing dimensions; default :func:`default_geometry`.
    pitch_scale
        Factor on the drawn pitch (1: true attitude; a stated exaggeration otherwise).

    Returns
    -------
    SideView
        Parts ``fuselage``, ``wing``, ``tail``, ``nacelle_wing``, ``nacelle_tail``
        (each nacelle outline plus its rotor disc) and the two thrust arrows.
    """
    geometry = geometry or default_geometry()
    pitch_rad = pitch_scale * np.radians(_frame(frames, "pitch_deg"))
    tilt_rad = np.radians(_frame(frames, "tilt_deg"))
    n = pitch_rad.shape[0]
    f1, f2 = (np.nan_to_num(_frame(frames, k, n)) for k in ("f1_n", "f2_n"))

    strips: dict[str, list[np.ndarray]] = {}
    for name, outlines in _body_outlines(geometry).items():
        strips[name] = [_rotate(np.broadcast_to(o, (n, *o.shape)), pitch_rad) for o in outlines]

    d, perp = thrust_direction(tilt_rad)
    half_len = geometry.nacelle_length_m / 2.0
    half_w = geometry.nacelle_width_m / 2.0
    radius = geometry.rotor_diameter_m / 2.0
    origins = np.empty((n, 2, 2))
    vectors = np.empty((n, 2, 2))
    for k, (name, pivot) in enumerate(_pivots(geometry).items()):
        box = ((-1, -1), (1, -1), (1, 1), (-1, 1), (-1, -1))
        corners = [pivot + a * half_len * d + b * half_w * perp for a, b in box]
        nacelle = np.stack(corners, axis=1)  # (n, 5, 2)
        hub = pivot + (half_len + 0.15) * d
        rotor = np.stack([hub - radius * perp, hub + radius * perp], axis=1)  # (n, 2, 2)
        strips[name] = [_rotate(nacelle, pitch_rad), _rotate(rotor, pitch_rad)]
        force = f1 if k == 0 else f2
        origin_b = np.broadcast_to(pivot, (n, 2))[:, None, :]
        vector_b = (d * (force * geometry.arrow_m_per_n)[:, None])[:, None, :]
        origins[:, k, :] = _rotate(origin_b, pitch_rad)[:, 0, :]
        vectors[:, k, :] = _rotate(vector_b, pitch_rad)[:, 0, :]
    return SideView(strips=strips, arrow_origins_m=origins, arrow_vectors_m=vectors)


def _frame(frames: Mapping[str, Any], name: str, n: int | None = None) -> np.ndarray:
    """``frames[name]`` as a 1-D float array; zeros of length ``n`` when absent."""
    if name not in frames and n is not None:
        return np.zeros(n)
    return np.atleast_1d(np.asarray(frames[name], dtype=np.float64))


def _pivots(geometry: AircraftGeometry) -> dict[str, np.ndarray]:
    """The nacelle pivots (body x, z) of the wing (F1) and tail (F2) groups."""
    return {
        "nacelle_wing": np.array([geometry.wing_pivot_x_m, geometry.wing_pivot_z_m]),
        "nacelle_tail": np.array([geometry.tail_pivot_x_m, geometry.tail_pivot_z_m]),
    }


def thrust_direction(tilt_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit thrust direction in body axes (x forward, z down) and its normal, each (n, 2):
    tilt 90 deg -> -z (up), tilt 0 -> +x (forward), past 90 deg up and backwards
    (the paper's Eq. 1-2 thrust components F cos(tau), -F sin(tau))."""
    d = np.stack([np.cos(tilt_rad), -np.sin(tilt_rad)], axis=-1)
    perp = np.stack([np.sin(tilt_rad), np.cos(tilt_rad)], axis=-1)
    return d, perp


def side_view_at(
    columns: Mapping[str, Any],
    idx: np.ndarray,
    geometry: AircraftGeometry | None = None,
    pitch_scale: float = 1.0,
) -> SideView:
    """:func:`side_view` at samples ``idx`` of a run's columns (``pitch_deg``, ``tilt_deg``,
    and ``f1_n``/``f2_n`` when recorded: no arrows without them)."""
    names = ("pitch_deg", "tilt_deg", "f1_n", "f2_n")
    frames = {k: np.asarray(columns[k], dtype=np.float64)[idx] for k in names if k in columns}
    return side_view(frames, geometry, pitch_scale)


ARROW_AT_LIMIT_M = 6.0
"""Length [m] of a thrust arrow at its group's limit, and of the lift arrow at the weight,
in the rerun side view."""

FORCE_NAMES = ("F1", "F2", "lift")
"""The arrows of :class:`ForceArrows`, in order."""


@dataclass(frozen=True)
class ForceArrows:
    """The rerun side view's force arrows for ``n`` frames (CG-relative earth axes, z down).

    Attributes
    ----------
    origins_m, vectors_m
        Shape (n, 3, 2): F1 at the wing pivot and F2 at the tail pivot, each
        :data:`ARROW_AT_LIMIT_M` long at its group's limit of that sample; the wing's lift
        at its aerodynamic centre, as long at the weight, normal to the airflow. Lift is
        NaN when it could not be computed.
    limit_vectors_m
        Shape (n, 2, 2): F1 and F2 arrows at their limits (full length, drawn faint).
    fractions
        Shape (n, 3): F1 / F1 limit, F2 / F2 limit, lift / weight.
    """

    origins_m: np.ndarray
    vectors_m: np.ndarray
    limit_vectors_m: np.ndarray
    fractions: np.ndarray


def force_arrows(
    columns: Mapping[str, Any],
    idx: np.ndarray,
    geometry: AircraftGeometry,
    lift_n: np.ndarray | None = None,
    pitch_scale: float = 1.0,
) -> ForceArrows:
    """Thrust arrows scaled to the group limits and the wing's lift scaled to the weight,
    at samples ``idx`` (``lift_n`` given at those samples, e.g. :func:`wing_lift_n`)."""
    n = idx.shape[0]

    def at(name: str, default: float = 0.0) -> np.ndarray:
        if name not in columns:
            return np.full(n, default)
        return np.asarray(columns[name], dtype=np.float64)[idx]

    pitch_rad = pitch_scale * np.radians(at("pitch_deg"))
    d, _ = thrust_direction(np.radians(at("tilt_deg")))
    origins, vectors = np.zeros((n, 3, 2)), np.zeros((n, 3, 2))
    limits, fractions = np.zeros((n, 2, 2)), np.full((n, 3), np.nan)
    for k, pivot in enumerate(_pivots(geometry).values()):
        group = ("f1", "f2")[k]
        limit = at(f"{group}_max_n", (geometry.f1_max_n, geometry.f2_max_n)[k])
        limit = np.where(np.isfinite(limit) & (limit > 0), limit, np.nan)
        fractions[:, k] = np.nan_to_num(at(f"{group}_n")) / limit
        origins[:, k] = _rotate(np.broadcast_to(pivot, (n, 1, 2)), pitch_rad)[:, 0]
        vectors[:, k] = _rotate(
            (d * np.nan_to_num(fractions[:, k] * ARROW_AT_LIMIT_M)[:, None])[:, None], pitch_rad
        )[:, 0]
        limits[:, k] = _rotate((d * ARROW_AT_LIMIT_M)[:, None], pitch_rad)[:, 0]
    wing_ac = np.array([geometry.wing_ac_x_m, geometry.wing_pivot_z_m])
    origins[:, 2] = _rotate(np.broadcast_to(wing_ac, (n, 1, 2)), pitch_rad)[:, 0]
    if lift_n is not None and geometry.weight_n > 0:
        u_air = at("u_m_s") - at("gust_u_m_s")
        w_air = at("w_m_s") - at("gust_w_m_s")
        speed = np.hypot(u_air, w_air)
        slow = speed < 1.0
        # normal to the airflow, upwards (earth z down): (w, -u) / |v| for u >= 0
        sign = np.where(u_air >= 0.0, 1.0, -1.0)
        up = np.stack([sign * w_air, -sign * u_air], -1) / np.where(slow, 1.0, speed)[:, None]
        up[slow] = (0.0, -1.0)
        fractions[:, 2] = np.asarray(lift_n, float) / geometry.weight_n
        vectors[:, 2] = up * np.nan_to_num(fractions[:, 2] * ARROW_AT_LIMIT_M)[:, None]
    return ForceArrows(origins, vectors, limits, fractions)


def wing_lift_n(config: Any, columns: Mapping[str, Any], idx: np.ndarray) -> np.ndarray | None:
    """The wing's lift L_w [N] at samples ``idx`` from the aerodynamics of the run's resolved
    config (``config``: a :class:`tiltcli.config.schema.Config` or its dump), the paper's
    Eq. 1 lift, ``physics.aero.aero_forces`` with the air-relative velocity (state minus
    wind); None when the config or a needed column (``u_m_s``, ``w_m_s``) is missing."""
    needed = ("u_m_s", "w_m_s", "pitch_deg", "pitch_rate_deg_s", "altitude_m")
    if config is None or not all(k in columns for k in needed):
        return None
    from tiltcli.config.schema import Config
    from tiltcli.physics import params as P
    from tiltcli.physics.aero import aero_forces

    try:  # a run directory's config.toml also holds its [scenario]
        own = (
            {k: v for k, v in config.items() if k != "scenario"}
            if isinstance(config, Mapping)
            else config
        )
        cfg = config if isinstance(config, Config) else Config.model_validate(own)
    except ValueError:
        return None
    p = P.pack(cfg)

    def at(name: str) -> np.ndarray:
        if name not in columns:
            return np.zeros(idx.shape[0])
        return np.nan_to_num(np.asarray(columns[name], dtype=np.float64)[idx])

    theta, q = np.radians(at("pitch_deg")), np.radians(at("pitch_rate_deg_s"))
    u_air, w_air = at("u_m_s") - at("gust_u_m_s"), at("w_m_s") - at("gust_w_m_s")
    alt = at("altitude_m")
    return np.array(
        [aero_forces(theta[i], q[i], u_air[i], w_air[i], alt[i], p)[3] for i in range(len(idx))]
    )


def _number(table: Mapping[str, Any], *keys: str) -> float:
    node: Any = table
    for key in keys:
        if not isinstance(node, Mapping) or key not in node:
            raise KeyError(".".join(keys))
        node = node[key]
    if isinstance(node, bool) or not isinstance(node, int | float):
        raise KeyError(".".join(keys))
    return float(node)


def geometry_from_config(
    config: Mapping[str, Any], columns: Columns | None = None
) -> AircraftGeometry:
    """Side-view geometry from a resolved config (``config.toml`` parsed, or
    ``Config.model_dump()``), thrust limits from the ``f1_max_n``/``f2_max_n`` series when
    given (else from the config: safety factor x weight, split by engine count).

    Raises
    ------
    KeyError
        When the config lacks a key the drawing needs (named in the message).
    """
    ac = config.get("aircraft", {})

    def prop(key: str) -> float:
        return _number(config, "aircraft", "propulsion", key)

    wing_engines = prop("wing_engines")
    engines = wing_engines + prop("tail_engines")
    weight = _number(config, "aircraft", "mass_kg") * _number(config, "aircraft", "gravity_m_s2")
    thrust = prop("thrust_safety_factor") * weight
    limits = {"f1_max_n": thrust * wing_engines / engines}
    limits["f2_max_n"] = thrust - limits["f1_max_n"]
    for key in limits:
        arr = np.asarray((columns or {}).get(key, np.nan), dtype=np.float64)
        if np.isfinite(arr).any() and np.nanmax(arr) > 0:
            limits[key] = float(np.nanmax(arr))
    wing, tail = ac.get("wing", {}), ac.get("tail", {})
    pivots = ("wing_pivot_x_m", "wing_pivot_z_m", "tail_pivot_x_m", "tail_pivot_z_m")
    return AircraftGeometry(
        **{key: prop(key) for key in pivots},
        wing_ac_x_m=_number(wing, "arm_m"),
        wing_chord_m=_number(wing, "span_m") / _number(wing, "aspect_ratio"),
        tail_ac_x_m=-_number(tail, "arm_m"),
        tail_chord_m=math.sqrt(_number(tail, "area_m2") / _number(tail, "aspect_ratio")),
        rotor_diameter_m=prop("rotor_diameter_m"),
        weight_n=weight,
        **limits,
    )


@cache
def default_geometry() -> AircraftGeometry:
    """The geometry of the shipped aircraft (``tiltcli/data/aircraft``), read from its TOML."""
    from tiltcli.config.loader import DEFAULT_AIRCRAFT

    text = (
        resources.files("tiltcli")
        .joinpath("data", "aircraft", DEFAULT_AIRCRAFT)
        .read_text(encoding="utf-8")
    )
    return geometry_from_config(tomllib.loads(text))


def geometry_for_run(config: Mapping[str, Any], columns: Columns | None = None) -> AircraftGeometry:
    """:func:`geometry_from_config`, or the shipped aircraft's when the config of a run
    directory lacks the keys (a hand-made or foreign directory)."""
    try:
        return geometry_from_config(config, columns)
    except KeyError:
        return default_geometry()
