"""Pydantic schema of the aircraft and scenario configuration.

Every model forbids unknown keys, is frozen, strict about types (a string is not
a number) and refuses NaN and infinity. Units are in the key names.
"""

from __future__ import annotations

import itertools
import math
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]
Tilt = Annotated[float, Field(ge=0, le=90)]
#: a tilt the nacelles may reach past vertical (thrust aft of the mast: the V-22 goes to 97.5)
WideTilt = Annotated[float, Field(ge=0, le=120)]
Fraction = Annotated[float, Field(gt=0, le=1)]


class Kernel:
    """Marks a field the compiled kernels read: its name in the parameter vector of
    :mod:`tiltcli.physics.params`, which is laid out from these marks (in the order the
    schema declares them) and packed by :func:`tiltcli.physics.params.pack`.

    ``deg``: the value is converted to radians; ``true_if``: a choice packed as 1.0 when
    it is this value, else 0.0. Numbers are packed as float64, integers included.
    """

    __slots__ = ("deg", "name", "true_if")

    def __init__(self, name: str, *, deg: bool = False, true_if: str | None = None) -> None:
        self.name, self.deg, self.true_if = name, deg, true_if


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class Wing(_Model):
    span_m: Pos
    aspect_ratio: Annotated[Pos, Kernel("AR_W")]
    incidence_deg: Annotated[float, Field(ge=-15, le=15), Kernel("INC_W", deg=True)]
    cl0: Annotated[float, Kernel("CL0_W")]
    cl_alpha_per_rad: Annotated[Pos, Kernel("CLA_W")]
    alpha_stall_deg: Annotated[float, Field(gt=0, lt=45), Kernel("ASTALL_W", deg=True)]
    stall_sharpness_per_rad: Annotated[Pos, Kernel("MSTALL")]
    cd0: Annotated[NonNeg, Kernel("CD0_W")]
    oswald_efficiency: Annotated[Fraction, Kernel("E_W")]
    arm_m: Annotated[float, Kernel("X_W")]

    @property
    def area_m2(self) -> float:
        """Wing area S = b^2 / AR of the untapered wing (paper section 2.3)."""
        return self.span_m**2 / self.aspect_ratio

    @property
    def chord_m(self) -> float:
        return self.span_m / self.aspect_ratio


class Tail(_Model):
    area_m2: Annotated[Pos, Kernel("S_T")]
    aspect_ratio: Annotated[Pos, Kernel("AR_T")]
    incidence_deg: Annotated[float, Field(ge=-15, le=15), Kernel("INC_T", deg=True)]
    cl_alpha_per_rad: Annotated[Pos, Kernel("CLA_T")]
    alpha_stall_deg: Annotated[float, Field(gt=0, lt=45), Kernel("ASTALL_T", deg=True)]
    downwash_gradient: Annotated[float, Field(ge=0, lt=1), Kernel("DOWNWASH")]
    efficiency: Annotated[Fraction, Kernel("ETA_T")]
    cd0: Annotated[NonNeg, Kernel("CD0_T")]
    arm_m: Annotated[Pos, Kernel("X_T")]


class Fuselage(_Model):
    parasite_drag_area_m2: Annotated[NonNeg, Kernel("F_FUS")]
    drag_centre_height_m: Annotated[float, Kernel("Y_D")]


class Propulsion(_Model):
    rotor_diameter_m: Pos
    wing_engines: Annotated[int, Field(gt=0), Kernel("N_WING")]
    tail_engines: Annotated[int, Field(gt=0), Kernel("N_TAIL")]
    thrust_safety_factor: Annotated[float, Field(gt=1)]
    wing_pivot_x_m: Annotated[float, Kernel("X1")]
    wing_pivot_z_m: Annotated[float, Kernel("Z1")]
    tail_pivot_x_m: Annotated[float, Kernel("X2")]
    tail_pivot_z_m: Annotated[float, Kernel("Z2")]
    engine_power_kw: Pos
    transmission_efficiency: Fraction
    power_lapse_exponent: Annotated[NonNeg, Kernel("POWER_LAPSE")]
    induced_power_factor: Annotated[float, Field(ge=1), Kernel("KAPPA")]
    rotor_solidity: Fraction
    tip_speed_m_s: Annotated[Pos, Kernel("TIP_SPEED")]
    blade_cd0: NonNeg

    @model_validator(mode="after")
    def _geometry(self) -> Propulsion:
        if self.wing_pivot_x_m <= 0 or self.tail_pivot_x_m >= 0:
            raise ValueError(
                "wing_pivot_x_m must be ahead of the CG (> 0) and tail_pivot_x_m behind it (< 0) "
                f"(got {self.wing_pivot_x_m}, {self.tail_pivot_x_m})"
            )
        if self.wing_pivot_z_m <= self.tail_pivot_z_m:
            raise ValueError(
                "tail_pivot_z_m must be above wing_pivot_z_m (z down) so the groups can pitch "
                f"the aircraft at tilt 0 (got wing {self.wing_pivot_z_m}, "
                f"tail {self.tail_pivot_z_m})"
            )
        return self


class TiltSystem(_Model):
    min_deg: Annotated[Tilt, Kernel("TAU_MIN", deg=True)]
    max_deg: Annotated[WideTilt, Kernel("TAU_MAX", deg=True)]
    rate_max_deg_s: Annotated[Pos, Kernel("TAU_RATE_MAX", deg=True)]
    servo_natural_frequency_rad_s: Annotated[Pos, Kernel("WN_TAU")]
    servo_damping_ratio: Annotated[Pos, Kernel("ZETA_TAU")]
    nacelle_inertia_kg_m2: Annotated[NonNeg, Kernel("J_R")]

    @model_validator(mode="after")
    def _order(self) -> TiltSystem:
        if self.min_deg >= self.max_deg:
            raise ValueError(
                f"min_deg must be below max_deg (got {self.min_deg} >= {self.max_deg})"
            )
        return self


class Envelope(_Model):
    cruise_speed_m_s: Pos
    design_altitude_m: Annotated[float, Field(ge=0, le=20000)]
    max_speed_tilt_deg: list[Tilt]
    max_speed_m_s: list[Pos]

    @model_validator(mode="after")
    def _table(self) -> Envelope:
        _check_table(
            self.max_speed_tilt_deg, self.max_speed_m_s, "max_speed_tilt_deg", "max_speed_m_s"
        )
        return self


class Aircraft(_Model):
    name: str
    mass_kg: Annotated[Pos, Kernel("MASS")]
    #: the mass the engines were sized for (the thrust limits are
    #: ``thrust_safety_factor`` x its weight, paper 2.2); None: the flown mass (an aircraft
    #: sized anew for each mass). The shipped aircraft gives it: a heavier flight keeps
    #: the installed engines.
    design_mass_kg: Pos | None = None
    pitch_inertia_kg_m2: Annotated[Pos, Kernel("IYY")]
    gravity_m_s2: Annotated[Pos, Kernel("GRAV")]
    wing: Wing
    tail: Tail
    fuselage: Fuselage
    propulsion: Propulsion
    tilt: TiltSystem
    envelope: Envelope

    @property
    def weight_n(self) -> float:
        return self.mass_kg * self.gravity_m_s2

    @property
    def sized_mass_kg(self) -> float:
        """The mass the engines are sized for: ``design_mass_kg``, or the flown mass."""
        return self.mass_kg if self.design_mass_kg is None else self.design_mass_kg

    @property
    def max_thrust_total_n(self) -> float:
        """Total maximum thrust = safety factor x the design weight (paper section 2.2):
        a property of the installed engines, not of the mass flown."""
        return self.propulsion.thrust_safety_factor * self.sized_mass_kg * self.gravity_m_s2

    def derived_limits(self) -> list[str]:
        """What the limits the time simulations fly are and what each is derived from,
        one line each (``config show`` and the run's ``config.toml`` print them)."""
        pr = self.propulsion
        n = pr.wing_engines + pr.tail_engines
        source = (
            f"design_mass_kg {self.design_mass_kg:g}"
            if self.design_mass_kg is not None
            else f"mass_kg {self.mass_kg:g} (no design_mass_kg: the engines follow the mass)"
        )
        per_engine = pr.engine_power_kw * pr.transmission_efficiency
        return [
            f"f1_max_n = {self.f1_max_n:.1f} N: thrust_safety_factor {pr.thrust_safety_factor:g}"
            f" x {source} x gravity x {pr.wing_engines}/{n} engines",
            f"f2_max_n = {self.f2_max_n:.1f} N: the same x {pr.tail_engines}/{n} engines",
            f"shaft power per rotor = {per_engine:.1f} kW at sea level: engine_power_kw "
            f"{pr.engine_power_kw:g} x transmission_efficiency {pr.transmission_efficiency:g},"
            f" x sigma^{pr.power_lapse_exponent:g} with altitude (not derived from the mass)",
        ]

    @property
    def f1_max_n(self) -> float:
        p = self.propulsion
        return self.max_thrust_total_n * p.wing_engines / (p.wing_engines + p.tail_engines)

    @property
    def f2_max_n(self) -> float:
        p = self.propulsion
        return self.max_thrust_total_n * p.tail_engines / (p.wing_engines + p.tail_engines)


class Model(_Model):
    lever_arms: Annotated[Literal["exact", "linear"], Kernel("LINEAR_ARMS", true_if="linear")]
    angle_of_attack: Annotated[
        Literal["relaxed", "zero-flight-path"], Kernel("PAPER_AOA", true_if="zero-flight-path")
    ]
    gust_airspeed_floor_m_s: Annotated[float, Field(gt=0, le=50)]
    #: "on": each group's thrust is limited, every sample, by what its engines' power
    #: gives at the density, airspeed and disk angle flown (momentum theory, section 4.3);
    #: "off": by the thrust limits alone (the power is still recorded and judged)
    power_limit: Annotated[Literal["on", "off"], Kernel("POWER_ON", true_if="on")] = "on"


class Gains(_Model):
    """One PID gain set (paper Table 2, Eq. 10)."""

    kp_z: NonNeg
    ki_z: NonNeg
    kd_z: NonNeg
    kp_xdot: NonNeg
    ki_xdot: NonNeg
    kd_xdot: NonNeg
    kp_theta: NonNeg
    ki_theta: NonNeg
    kd_theta: NonNeg


class DesignPoint(Gains):
    tilt_deg: Tilt
    speed_m_s: NonNeg


class Control(_Model):
    structure: Annotated[
        Literal["altitude-through-pitch", "paper"], Kernel("STRUCTURE", true_if="paper")
    ]
    speed_demand_limit_m_s: Annotated[Pos, Kernel("BOOST_LIM")]
    rate_hz: Annotated[float, Field(gt=0, le=2000)]
    plant_substeps: Annotated[int, Field(ge=1, le=100), Kernel("SUBSTEPS")]
    derivative_filter_s: Annotated[NonNeg, Kernel("DFILT")]
    altitude_integrator_limit_m_s2: Annotated[Pos, Kernel("ILIM_Z")]
    speed_integrator_limit_m_s2: Annotated[Pos, Kernel("ILIM_X")]
    pitch_integrator_limit_rad_s2: Annotated[Pos, Kernel("ILIM_TH")]
    accel_limit_m_s2: Annotated[Pos, Kernel("ALIM")]
    pitch_accel_limit_rad_s2: Annotated[Pos, Kernel("QDLIM")]
    pitch_command_limit_deg: Annotated[float, Field(gt=0, le=45), Kernel("THETA_CMD_LIM", deg=True)]
    tilt_gain_per_s: Annotated[Pos, Kernel("K_TAU")]
    # the tilt loop feeds back tilt + this x tilt rate (0: the paper's 5.1, the tilt alone)
    tilt_rate_feedback_s: Annotated[float, Field(ge=0, le=5), Kernel("TILT_LEAD")] = 0.0
    # forward: the tilt rate falls from its limit at this thrust ratio to 0 at 1 (1: never)
    tilt_slow_thrust_ratio: Annotated[float, Field(gt=0, le=1), Kernel("TILT_GOV")] = 1.0
    # the allocation keeps each group at least this share of its limit (0: down to zero)
    thrust_floor_ratio: Annotated[float, Field(ge=0, lt=0.5), Kernel("THRUST_FLOOR")] = 0.0
    helicopter_tilt_deg: Annotated[Tilt, Kernel("TAU_HELI", deg=True)]
    aeroplane_tilt_deg: Annotated[Tilt, Kernel("TAU_AERO", deg=True)]
    handover_start_tilt_deg: Annotated[Tilt, Kernel("HANDOVER_START", deg=True)]
    handover_end_tilt_deg: Annotated[Tilt, Kernel("HANDOVER_END", deg=True)]
    speed_reference_bandwidth_rad_s: Annotated[NonNeg, Kernel("VREF_WN")]
    back_kp_xdot: Annotated[NonNeg, Kernel("BACK_KP_X")]
    back_ki_xdot: Annotated[NonNeg, Kernel("BACK_KI_X")]
    back_kd_xdot: Annotated[NonNeg, Kernel("BACK_KD_X")]
    back_speed_error_max_m_s: Annotated[Pos, Kernel("BACK_EMAX")]
    back_handover_start_speed_m_s: Annotated[Pos, Kernel("BACK_V_START")]
    back_handover_end_speed_m_s: Annotated[NonNeg, Kernel("BACK_V_END")]
    # the back-conversion's deceleration law (not in the paper): a planned deceleration
    # profile, flown with tilt, pitch and thrust together (see controllers/law.py)
    back_deceleration_m_s2: Annotated[float, Field(gt=0, le=10), Kernel("BACK_DECEL")] = 2.5
    back_wingborne_deceleration_m_s2: Annotated[
        float, Field(gt=0, le=10), Kernel("BACK_DECEL_WB")
    ] = 0.6
    back_wingborne_speed_m_s: Annotated[Pos, Kernel("BACK_V_WB")] = 58.0
    back_full_deceleration_speed_m_s: Annotated[NonNeg, Kernel("BACK_V_FULL")] = 25.0
    back_jerk_m_s3: Annotated[float, Field(gt=0, le=20), Kernel("BACK_JERK")] = 1.0
    back_pitch_min_deg: Annotated[
        float, Field(ge=-30, le=0), Kernel("BACK_PITCH_MIN", deg=True)
    ] = -4.0
    back_pitch_max_deg: Annotated[float, Field(ge=0, le=30), Kernel("BACK_PITCH_MAX", deg=True)] = (
        10.0
    )
    # braking near the stall (issue 29): the wing's angle of attack kept this far below
    # its stall, the planned deceleration this share of what the model gives there, the
    # pitch error clipped so the pitch loop turns at no more than this rate (0: no clip)
    back_stall_margin_deg: Annotated[
        float, Field(ge=0, le=10), Kernel("BACK_STALL_MARGIN", deg=True)
    ] = 0.15
    back_deceleration_share: Annotated[float, Field(gt=0, le=1), Kernel("BACK_DECEL_SHARE")] = 1.0
    back_pitch_rate_max_deg_s: Annotated[
        float, Field(ge=0, le=30), Kernel("BACK_Q_MAX", deg=True)
    ] = 4.0
    # rotor-borne (lambda -> 0), the pitch loop flies at this times its scheduled bandwidth
    back_pitch_bandwidth_scale: Annotated[float, Field(ge=0.5, le=5), Kernel("BACK_PITCH_BW")] = 1.0
    # the altitude plan (issue 29), levels above the start [m] reached as the planned speed
    # falls from each speed by 5 m/s: back_altitude_dip_m (from back_dip_speed_m_s), then
    # back_altitude_end_m (from back_end_speed_m_s, held to hover)
    back_altitude_dip_m: Annotated[float, Field(ge=-10, le=10), Kernel("BACK_DIP")] = 0.0
    back_altitude_end_m: Annotated[float, Field(ge=-10, le=10), Kernel("BACK_END")] = 0.0
    back_dip_speed_m_s: Annotated[float, Field(gt=0, le=200), Kernel("BACK_V_DIP")] = 62.0
    back_end_speed_m_s: Annotated[float, Field(gt=0, le=200), Kernel("BACK_V_END_ALT")] = 50.0
    gains: dict[Literal["helicopter", "aeroplane"], Gains]
    design_points: list[DesignPoint] = []

    @model_validator(mode="after")
    def _check(self) -> Control:
        if set(self.gains) != {"helicopter", "aeroplane"}:
            raise ValueError(
                "gains needs both [control.gains.helicopter] and [control.gains.aeroplane]"
            )
        if not self.aeroplane_tilt_deg < self.helicopter_tilt_deg:
            raise ValueError(
                f"aeroplane_tilt_deg must be below helicopter_tilt_deg "
                f"(got {self.aeroplane_tilt_deg} >= {self.helicopter_tilt_deg})"
            )
        if not self.handover_end_tilt_deg < self.handover_start_tilt_deg:
            raise ValueError(
                f"handover_end_tilt_deg must be below handover_start_tilt_deg "
                f"(got {self.handover_end_tilt_deg} >= {self.handover_start_tilt_deg})"
            )
        if not self.back_handover_end_speed_m_s < self.back_handover_start_speed_m_s:
            raise ValueError(
                "back_handover_end_speed_m_s must be below back_handover_start_speed_m_s "
                f"(got {self.back_handover_end_speed_m_s} >= {self.back_handover_start_speed_m_s})"
            )
        if not self.back_full_deceleration_speed_m_s < self.back_wingborne_speed_m_s:
            raise ValueError(
                "back_full_deceleration_speed_m_s must be below back_wingborne_speed_m_s "
                f"(got {self.back_full_deceleration_speed_m_s} >= {self.back_wingborne_speed_m_s})"
            )
        for dp in self.design_points:
            if not self.aeroplane_tilt_deg < dp.tilt_deg < self.helicopter_tilt_deg:
                raise ValueError(
                    f"design point tilt_deg must lie between aeroplane_tilt_deg and "
                    f"helicopter_tilt_deg (got {dp.tilt_deg})"
                )
        return self


class ScheduleSettings(_Model):
    speed_m_s: list[NonNeg]
    tilt_deg: list[Tilt]
    back_speed_m_s: list[NonNeg]
    back_tilt_deg: list[WideTilt]

    @model_validator(mode="after")
    def _table(self) -> ScheduleSettings:
        _check_table(self.speed_m_s, self.tilt_deg, "speed_m_s", "tilt_deg")
        _check_table(self.back_speed_m_s, self.back_tilt_deg, "back_speed_m_s", "back_tilt_deg")
        return self


class CorridorSettings(_Model):
    safety_margin: Annotated[float, Field(ge=0, lt=1)]
    design_pitch_deg: Annotated[float, Field(ge=-20, le=20)]
    speed_max_m_s: Pos
    speed_points: Annotated[int, Field(ge=2, le=100000)]
    tilt_points: Annotated[int, Field(ge=2, le=100000)]


class Divergence(_Model):
    pitch_limit_deg: Annotated[float, Field(gt=0, le=90), Kernel("PITCH_LIMIT", deg=True)]
    saturation_time_s: Annotated[Pos, Kernel("SAT_TIME")]
    min_altitude_m: Annotated[float, Kernel("MIN_ALT")]


#: sensor channels and the unit suffix of their ``noise_std_*`` / ``bias_*`` keys
SENSOR_UNITS = {
    "altitude": "m",
    "vertical_speed": "m_s",
    "ground_speed": "m_s",
    "pitch": "deg",
    "pitch_rate": "deg_s",
    "airspeed": "m_s",
    "tilt": "deg",
}


class Estimation(_Model):
    """Sensors for ``--estimator ekf|ukf``: ``sensors.<channel>`` with ``noise_std_<unit>``
    (1 sigma), ``bias_<unit>`` and ``rate_hz``; channels or keys left out keep the
    defaults of :func:`tiltcli.estimation.sensors.default_suite`. ``estimate_wind``: the
    filter carries the wind (forward, down) as two Gauss-Markov states, so the airspeed it
    hands the tilt schedule includes the gust (without them it is the ground speed);
    ``wind_std_m_s`` and ``wind_time_s`` are their stationary spread and correlation time
    (first-order Gauss-Markov)."""

    estimate_wind: bool = True
    wind_std_m_s: Annotated[float, Field(gt=0, le=50)] = 3.0
    wind_time_s: Annotated[float, Field(gt=0, le=1000)] = 10.0
    sensors: dict[str, dict[str, float]] = {}

    @model_validator(mode="after")
    def _check(self) -> Estimation:
        for name, fields in self.sensors.items():
            if name not in SENSOR_UNITS:
                raise ValueError(
                    f"unknown sensor {name!r} (expected one of {', '.join(SENSOR_UNITS)})"
                )
            unit = SENSOR_UNITS[name]
            for key, value in fields.items():
                if key not in (f"noise_std_{unit}", f"bias_{unit}", "rate_hz"):
                    raise ValueError(f"sensors.{name}.{key}: unknown key (got {value!r})")
                if not math.isfinite(value):
                    raise ValueError(f"sensors.{name}.{key}: must be finite (got {value!r})")
                if key.startswith("noise_std") and value < 0:
                    raise ValueError(f"sensors.{name}.{key}: must be >= 0 (got {value!r})")
                if key == "rate_hz" and value <= 0:
                    raise ValueError(f"sensors.{name}.{key}: must be > 0 (got {value!r})")
        return self


class Config(_Model):
    """The whole aircraft configuration file."""

    aircraft: Aircraft
    model: Model
    control: Control
    schedule: ScheduleSettings
    corridor: CorridorSettings
    divergence: Divergence
    estimation: Estimation = Estimation()

    @model_validator(mode="after")
    def _tilt_limits(self) -> Config:
        tl = self.aircraft.tilt
        for name, tilts in (
            ("schedule.tilt_deg", self.schedule.tilt_deg),
            ("schedule.back_tilt_deg", self.schedule.back_tilt_deg),
        ):
            if max(tilts) > tl.max_deg or min(tilts) < tl.min_deg:
                raise ValueError(
                    f"{name} must lie within aircraft.tilt.min_deg {tl.min_deg:g} .. "
                    f"aircraft.tilt.max_deg {tl.max_deg:g} (got {min(tilts):g} .. {max(tilts):g})"
                )
        return self


class FaultSpec(_Model):
    """One failure of a scenario (``[[scenario.faults]]``, :mod:`tiltcli.sim.faults`):
    ``unit`` fails at ``time_s``; the controller learns of it ``detection_delay_s`` later;
    an engine's thrust decays with ``decay_time_s``; ``lateral`` and ``cross_shaft`` set
    what its group keeps; ``tilt_rate_fraction`` (tilt-actuator: 0 jammed) and
    ``altimeter_step_m`` (altimeter) parameterise the others; ``policy`` is the reaction
    after detection (``auto``: abort below ``decision_speed_m_s`` at detection, else
    continue; the default 0 never aborts)."""

    unit: Literal["wing-engine", "tail-engine", "tilt-actuator", "pitot", "altimeter"]
    time_s: Pos
    detection_delay_s: NonNeg = 0.5
    decay_time_s: NonNeg = 0.5
    lateral: Literal["asymmetric", "shed-partner"] = "asymmetric"
    cross_shaft: bool = False
    tilt_rate_fraction: Annotated[float, Field(ge=0, lt=1)] = 0.0
    altimeter_step_m: Annotated[float, Field(ge=-1000, le=1000)] = 20.0
    policy: Literal["continue", "abort", "auto"] = "continue"
    decision_speed_m_s: Annotated[float, Field(ge=0, le=500)] = 0.0


class Scenario(_Model):
    """A simulation scenario (configs/scenarios/*.toml)."""

    name: str
    kind: Literal["step", "transition"]
    mode: Literal["helicopter", "aeroplane"]
    direction: Literal["forward", "back"] = "forward"
    duration_s: Pos
    altitude_m: Annotated[float, Field(ge=0, le=20000)]
    speed_m_s: NonNeg = 0.0
    altitude_step_m: float = 0.0
    pitch_step_deg: Annotated[float, Field(ge=-20, le=20)] = 0.0
    step_time_s: NonNeg = 1.0
    transition_start_s: NonNeg = 2.0
    accel_ref_m_s2: Pos = 2.0
    final_speed_m_s: Annotated[float, Field(ge=0)] = 0.0
    faults: Annotated[list[FaultSpec], Field(max_length=1)] = []

    @model_validator(mode="after")
    def _faults(self) -> Scenario:
        for f in self.faults:
            if f.time_s >= self.duration_s:
                raise ValueError(
                    f"faults: the failure at {f.time_s:g} s comes after the run ends "
                    f"({self.duration_s:g} s)"
                )
        return self


def _check_table(xs: list[float], ys: list[float], xname: str, yname: str) -> None:
    if len(xs) < 2:
        raise ValueError(f"{xname} needs at least two points (got {len(xs)})")
    if len(xs) != len(ys):
        raise ValueError(f"{xname} and {yname} differ in length ({len(xs)} != {len(ys)})")
    if any(b <= a for a, b in itertools.pairwise(xs)):
        raise ValueError(f"{xname} must increase strictly (got {xs})")
