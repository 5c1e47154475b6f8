"""The aircraft and control parameters packed into one float64 vector.

The numerical core (numba) reads parameters by these integer indices, so one
compiled kernel serves every configuration and every run of a batch can carry its
own vector (Monte Carlo, tilt-rate sweeps). :func:`pack` is the only place a
:class:`~tiltcli.config.schema.Config` becomes numbers; SI units and radians. The layout
is declared in the schema (``Kernel`` marks): adding a parameter touches the schema, the
aircraft file and the equation that reads it, not this module.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import numpy as np
from pydantic import BaseModel

from tiltcli.config.schema import Config, Gains, Kernel
from tiltcli.physics.atmosphere import RHO0_KG_M3

# --- state vector (earth axes: x forward, z down) -------------------------------
X, Z, U, W, THETA, Q, TAU, TAU_DOT = range(8)
N_STATE = 8
STATE_NAMES = ("x_m", "z_m", "u_m_s", "w_m_s", "theta_rad", "q_rad_s", "tau_rad", "tau_dot_rad_s")

# --- plant inputs, held over one control sample ---------------------------------
F1, F2, TAU_CMD, DELTA_X, DELTA_Z, DELTA_THETA, WIND_U, WIND_W = range(8)
N_INPUT = 8

# --- aircraft, model and control parameters ---------------------------------------
# The layout is declared once, in the schema: every field marked ``Kernel("NAME")``
# (tiltcli.config.schema) is one entry of the vector, in the order the schema declares
# them; the quantities derived from several fields follow (:data:`DERIVED`). The index of
# each entry is a module constant of that name (``params.MASS``, ``params.CL0_W``, ...),
# set below; numba reads them as compile-time integers.


def _marked(
    model: type[BaseModel], path: tuple[str, ...] = ()
) -> Iterator[tuple[tuple[str, ...], Kernel]]:
    """(config path, mark) of every ``Kernel``-marked field under ``model``, in order."""
    for name, info in model.model_fields.items():
        for mark in info.metadata:
            if isinstance(mark, Kernel):
                yield (*path, name), mark
        if isinstance(info.annotation, type) and issubclass(info.annotation, BaseModel):
            yield from _marked(info.annotation, (*path, name))


def _profile_power(c: Config) -> float:
    pr = c.aircraft.propulsion
    area = math.pi * (0.5 * pr.rotor_diameter_m) ** 2
    return pr.rotor_solidity * pr.blade_cd0 / 8.0 * area * pr.tip_speed_m_s**3


def _exp_stall(c: Config, alpha_stall_deg: float) -> float:
    return math.exp(
        min(c.aircraft.wing.stall_sharpness_per_rad * math.radians(alpha_stall_deg), 300.0)
    )


#: entries derived from several fields: (name, value of the config)
DERIVED: tuple[tuple[str, Callable[[Config], float]], ...] = (
    ("S_W", lambda c: c.aircraft.wing.area_m2),
    ("F1_MAX", lambda c: c.aircraft.f1_max_n),
    ("F2_MAX", lambda c: c.aircraft.f2_max_n),
    ("DT_CTRL", lambda c: 1.0 / c.control.rate_hz),
    # one rotor: disk area, profile power per unit density (sigma C_d0 / 8 A (Omega R)^3);
    # one engine's shaft power at sea level (take-off rating x transmission efficiency)
    ("ROTOR_AREA", lambda c: math.pi * (0.5 * c.aircraft.propulsion.rotor_diameter_m) ** 2),
    ("PROFILE_POWER_SL", _profile_power),
    (
        "ROTOR_POWER_SL",
        lambda c: (
            c.aircraft.propulsion.engine_power_kw
            * 1e3
            * c.aircraft.propulsion.transmission_efficiency
        ),
    ),
    ("RHO0", lambda c: RHO0_KG_M3),
    # e^{M alpha_stall} of each surface, precomputed for the stall blend (one exp per call)
    ("EXP_STALL_W", lambda c: _exp_stall(c, c.aircraft.wing.alpha_stall_deg)),
    ("EXP_STALL_T", lambda c: _exp_stall(c, c.aircraft.tail.alpha_stall_deg)),
)

FIELDS: tuple[tuple[tuple[str, ...], Kernel], ...] = tuple(_marked(Config))
#: the name of each entry of the vector, in order
PARAM_NAMES: tuple[str, ...] = (*(mark.name for _, mark in FIELDS), *(n for n, _ in DERIVED))
N_PARAM = len(PARAM_NAMES)
INDEX: dict[str, int] = {name: i for i, name in enumerate(PARAM_NAMES)}
if len(INDEX) != N_PARAM:
    raise RuntimeError(f"a parameter name is given twice: {sorted(PARAM_NAMES)}")
globals().update(INDEX)


def __getattr__(name: str) -> int:
    """Typing only: every entry's index is set in the module's namespace above."""
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# --- gains: 9 per set, order of Gains fields -------------------------------------
GAIN_NAMES: tuple[str, ...] = tuple(Gains.model_fields)
KP_Z, KI_Z, KD_Z, KP_X, KI_X, KD_X, KP_TH, KI_TH, KD_TH = range(9)
N_GAIN = 9


def _value(config: Config, path: tuple[str, ...], mark: Kernel) -> float:
    value = config
    for key in path:
        value = getattr(value, key)
    if mark.true_if is not None:
        return 1.0 if value == mark.true_if else 0.0
    return math.radians(value) if mark.deg else float(value)  # type: ignore[arg-type]


def pack(config: Config) -> np.ndarray:
    """Aircraft, model and control parameters of ``config`` as a float64 vector (SI,
    radians), laid out as the schema's ``Kernel`` marks and :data:`DERIVED` say."""
    values = [_value(config, path, mark) for path, mark in FIELDS]
    return np.array(values + [f(config) for _, f in DERIVED], dtype=float)


def gains_vector(g: Gains) -> np.ndarray:
    return np.array([getattr(g, n) for n in GAIN_NAMES], dtype=float)


def gain_table(config: Config) -> tuple[np.ndarray, np.ndarray]:
    """Gain-schedule table: tilt knots [rad] ascending and gains [n_knots, 9].

    The aeroplane set sits at ``aeroplane_tilt_deg``, the helicopter set at
    ``helicopter_tilt_deg`` and each design point at its own tilt (paper 5.2, 7.3).
    Outside the knots the end sets hold (static gains).
    """
    c = config.control
    knots = [(c.aeroplane_tilt_deg, gains_vector(c.gains["aeroplane"]))]
    knots += [
        (dp.tilt_deg, gains_vector(dp)) for dp in sorted(c.design_points, key=lambda d: d.tilt_deg)
    ]
    knots.append((c.helicopter_tilt_deg, gains_vector(c.gains["helicopter"])))
    tilt = np.radians([k[0] for k in knots])
    return tilt, np.array([k[1] for k in knots])


def schedule_table(config: Config, direction: str = "forward") -> tuple[np.ndarray, np.ndarray]:
    """Tilt schedule: speed knots [m/s] and desired tilt [rad] (paper 5.1); the back
    schedule for the back-conversion."""
    s = config.schedule
    if direction == "back":
        return np.array(s.back_speed_m_s, float), np.radians(s.back_tilt_deg)
    return np.array(s.speed_m_s, float), np.radians(s.tilt_deg)
