"""The one table of recorded columns: name, unit, what it holds, where it comes from in the
sample step, and where it goes in the rerun viewer.

Everything that lists columns reads :data:`COLUMNS`: the engine's record layout (the
``R_*`` slots and the compiled copy tables :data:`RECORD_SOURCE` / :data:`RECORD_INDEX`),
:meth:`tiltcli.sim.scenarios.SimResult.table`, the ``timeseries.csv`` header, the rerun
entity paths and the report's series. Adding a column is one row here (and, if its value
is new, one slot in the sample step's ``aux`` vector).

Sources (what the sample step copies from, by index):

* ``state``: the true plant state (:mod:`tiltcli.physics.params` ``X .. TAU_DOT``);
* ``input``: the controls and disturbances held over the sample (``F1 .. WIND_W``);
* ``law``: the control law's diagnostics (:mod:`tiltcli.controllers.law` ``D_*``);
* ``aux``: per-sample values of the step itself (:data:`AUX_TIME` ..: time, airspeed,
  the references, the thrust each group can give this sample);
* ``const``: not recorded, a constant of the run (none at present);

``scale`` turns the recorded SI value into the column's unit (radians to degrees,
down to up). Columns of the estimator loop (``est_*``, ``meas_*``, the filter's 1-sigma
``est_sigma_*``) are built from :data:`ESTIMATED` by :func:`estimate_columns`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tiltcli.controllers import layout as law
from tiltcli.physics import params as P

DEG = 180.0 / math.pi  # numpy.degrees multiplies by exactly this

# per-sample values of the step (the ``aux`` source); AUX_REACTION and
# AUX_FROZEN_AIRSPEED are the fault's latched state (:mod:`tiltcli.sim.step`: reaction
# decided at detection, frozen airspeed), AUX_VI_* the induced velocities the power
# solves start from (the last sample's), not recorded
AUX_TIME, AUX_AIRSPEED, AUX_ALT_REF, AUX_SPEED_REF, AUX_F1_MAX, AUX_F2_MAX = range(6)
AUX_REACTION, AUX_FROZEN_AIRSPEED = 6, 7
AUX_P1, AUX_P2, AUX_P1_AVAIL, AUX_P2_AVAIL = 8, 9, 10, 11
AUX_VI_LIM, AUX_VI_1, AUX_VI_2, AUX_VI_SHARE, AUX_VI_KNOWN = 12, 13, 14, 15, 16
N_AUX = 17

SOURCES = ("state", "input", "law", "aux", "const")
SRC_STATE, SRC_INPUT, SRC_LAW, SRC_AUX, SRC_CONST = range(5)


@dataclass(frozen=True)
class Column:
    """One recorded column.

    Attributes
    ----------
    name : column name, unit suffixed (``altitude_m``)
    unit : unit as printed in plots and tables (``m``, ``deg``, ``N``, ``-``)
    description : what the value is, in words
    source : one of :data:`SOURCES`
    index : slot in that source (ignored for ``const``)
    scale : output value = recorded value * scale
    rerun : entity path in the rerun recording, or None (not a scalar series)
    """

    name: str
    unit: str
    description: str
    source: str
    index: int
    scale: float = 1.0
    rerun: str | None = None

    @property
    def label(self) -> str:
        """``description [unit]`` for axes and legends."""
        return f"{self.description} [{self.unit}]"


def _c(
    name: str,
    unit: str,
    desc: str,
    source: str,
    index: int,
    scale: float = 1.0,
    group: str | None = None,
) -> Column:
    """A column; ``group`` is its rerun entity folder (``gust`` drops the name's prefix)."""
    leaf = name[5:] if group == "gust" else name
    return Column(name, unit, desc, source, index, scale, f"/{group}/{leaf}" if group else None)


COLUMNS: tuple[Column, ...] = (
    _c("time_s", "s", "time", "aux", AUX_TIME),
    _c("x_m", "m", "distance flown", "state", P.X, 1.0, "state"),
    _c("altitude_m", "m", "altitude", "state", P.Z, -1.0, "state"),
    _c("u_m_s", "m/s", "forward speed (earth)", "state", P.U, 1.0, "state"),
    _c("w_m_s", "m/s", "vertical speed (earth, down)", "state", P.W, 1.0, "state"),
    _c("airspeed_m_s", "m/s", "true airspeed", "aux", AUX_AIRSPEED, 1.0, "state"),
    _c("pitch_deg", "deg", "pitch", "state", P.THETA, DEG, "state"),
    _c("pitch_rate_deg_s", "deg/s", "pitch rate", "state", P.Q, DEG, "state"),
    _c("tilt_deg", "deg", "nacelle tilt", "state", P.TAU, DEG, "state"),
    _c("tilt_rate_deg_s", "deg/s", "nacelle tilt rate", "state", P.TAU_DOT, DEG, "state"),
    _c("tilt_cmd_deg", "deg", "tilt command", "input", P.TAU_CMD, DEG, "control"),
    _c("tilt_desired_deg", "deg", "tilt desired (schedule)", "law", law.D_TAU_DES, DEG, "control"),
    _c("f1_n", "N", "F1 wing group thrust", "input", P.F1, 1.0, "thrust"),
    _c("f2_n", "N", "F2 tail group thrust", "input", P.F2, 1.0, "thrust"),
    _c("f1_max_n", "N", "F1 limit (available)", "aux", AUX_F1_MAX, 1.0, "thrust"),
    _c("f2_max_n", "N", "F2 limit (available)", "aux", AUX_F2_MAX, 1.0, "thrust"),
    _c("f1_power_w", "W", "F1 shaft power required", "aux", AUX_P1, 1.0, "power"),
    _c("f1_power_available_w", "W", "F1 shaft power available", "aux", AUX_P1_AVAIL, 1.0, "power"),
    _c("f2_power_w", "W", "F2 shaft power required", "aux", AUX_P2, 1.0, "power"),
    _c("f2_power_available_w", "W", "F2 shaft power available", "aux", AUX_P2_AVAIL, 1.0, "power"),
    _c("altitude_ref_m", "m", "altitude reference", "aux", AUX_ALT_REF, 1.0, "reference"),
    _c("pitch_ref_deg", "deg", "pitch command", "law", law.D_THETA_CMD, DEG, "reference"),
    _c("speed_ref_m_s", "m/s", "speed reference tracked", "aux", AUX_SPEED_REF, 1.0, "reference"),
    _c("handover_weight", "-", "handover weight lambda", "law", law.D_LAMBDA, 1.0, "other"),
    _c("saturated", "-", "allocation saturation code", "law", law.D_SATURATED, 1.0, "other"),
    _c("gust_u_m_s", "m/s", "wind forward", "input", P.WIND_U, 1.0, "gust"),
    _c("gust_w_m_s", "m/s", "wind down", "input", P.WIND_W, 1.0, "gust"),
    _c("mode", "-", "flight mode", "law", law.D_MODE),
)
BY_NAME = {c.name: c for c in COLUMNS}
NAMES = tuple(c.name for c in COLUMNS)

#: the recorded columns (every one but the constants), in record-slot order
RECORDED = tuple(c for c in COLUMNS if c.source != "const")
N_REC = len(RECORDED)
SLOT = {c.name: j for j, c in enumerate(RECORDED)}
#: what the compiled recorder copies into slot j: source code and index
RECORD_SOURCE = np.array([SOURCES.index(c.source) for c in RECORDED], dtype=np.int64)
RECORD_INDEX = np.array([c.index for c in RECORDED], dtype=np.int64)
R_TIME = SLOT["time_s"]
R_MODE = SLOT["mode"]

#: quantities an estimator estimates: name of the truth column; the estimate is
#: ``est_<name>``, the sensor value ``meas_<name>``
ESTIMATED = (
    "altitude_m",
    "u_m_s",
    "w_m_s",
    "pitch_deg",
    "pitch_rate_deg_s",
    "tilt_deg",
    "tilt_rate_deg_s",
    "airspeed_m_s",
)
#: quantities a sensor measures (no sensor reads the tilt rate)
MEASURED = tuple(n for n in ESTIMATED if n != "tilt_rate_deg_s")
WIND_ESTIMATED = ("gust_u_m_s", "gust_w_m_s")


def _estimate_column(name: str, unit: str, description: str, rerun: str) -> Column:
    """A column of the estimator loop (not a slot of the engine's record)."""
    return Column(name, unit, description, "aux", -1, 1.0, rerun)


def estimate_columns() -> tuple[Column, ...]:
    """The ``est_*`` and ``meas_*`` columns of the estimator loop, after :data:`COLUMNS`,
    then the filter's 1-sigma of every estimate, ``est_sigma_<name>`` (the estimate's
    unit; the rerun viewer draws it as a +-sigma band around the estimate's error)."""
    out = []
    for prefix, what, names in (("est_", "estimated", ESTIMATED), ("meas_", "measured", MEASURED)):
        for name in names:
            base = BY_NAME[name]
            folder = "estimate" if prefix == "est_" else "measurement"
            out.append(
                _estimate_column(
                    prefix + name, base.unit, f"{base.description} ({what})", f"/{folder}/{name}"
                )
            )
    winds = {"wind_" + name[5:]: BY_NAME[name] for name in WIND_ESTIMATED}
    for wind, base in winds.items():
        out.append(
            _estimate_column(
                f"est_{wind}", base.unit, f"{base.description} (estimated)", f"/estimate/{wind}"
            )
        )
    for name, base in (*((n, BY_NAME[n]) for n in ESTIMATED), *winds.items()):
        out.append(
            _estimate_column(
                f"est_sigma_{name}",
                base.unit,
                f"{base.description} (estimate 1-sigma)",
                f"/estimate/sigma/{name}",
            )
        )
    return tuple(out)


ESTIMATE_COLUMNS = estimate_columns()
ALL_BY_NAME = {c.name: c for c in (*COLUMNS, *ESTIMATE_COLUMNS)}


def unit_of(name: str) -> str | None:
    """Unit of a column by name (recorded or estimator column), None if unknown."""
    col = ALL_BY_NAME.get(name)
    return col.unit if col is not None else None


def entity_path(name: str) -> str | None:
    """The rerun entity path of a column (None for ``run``, ``time_s``, ``mode`` and
    names not in the table)."""
    col = ALL_BY_NAME.get(name)
    return col.rerun if col is not None else None


SWEEP_COLUMNS = (
    "tilt_rate_deg_s",
    "transition_time_s",
    "peak_f1_ratio",
    "peak_f2_ratio",
    "max_altitude_deviation_m",
    "max_pitch_deviation_deg",
    "max_thrust_step_ratio",
    "within_limits",
    "status",
)
"""Columns of a tilt-rate study's rows (:func:`tiltcli.sim.sweep.tilt_rate_sweep`):
sweep.csv and the report's table."""
