"""``corridor`` as a library: the conversion corridor (paper section 4, Figure 2), the
tilt schedule checked against it (5.1) or derived from it, and its run directory."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from tiltcli.app.common import run_identity, write_identity
from tiltcli.app.errors import UsageError

if TYPE_CHECKING:  # pragma: no cover
    from tiltcli.config.schema import Config
    from tiltcli.physics.corridor import CorridorMap, ScheduleViolation

DERIVE_FRACTION = 0.5
"""--derive-schedule: how far from tilt_min towards min(tilt_max, trim line) the schedule lies."""


def check_altitude(altitude_m: float) -> None:
    """Refuse an altitude outside the ISA table tiltcli carries (0-20 km)."""
    if not (math.isfinite(altitude_m) and 0.0 <= altitude_m <= 20000.0):
        raise UsageError(f"--altitude-m must be within 0-20000 m (got {altitude_m})")


@dataclass
class CorridorResult:
    """The conversion corridor (paper section 4, Figure 2) and whether the tilt schedule
    stays inside it (5.1): ``violations`` lists where it does not; ``derived`` the
    schedule derived inside it (``--derive-schedule``)."""

    corridor: Any
    violations: list[Any]
    config: Config = field(repr=False)
    altitude_m: float = 0.0
    derived: tuple[list[float], list[float]] | None = None
    segments: int = 0

    @property
    def schedule_inside(self) -> bool:
        return not self.violations

    @property
    def leaves(self) -> bool:
        """Whether the configured schedule, the verdict when none was derived, leaves
        the corridor (the command's exit code 1)."""
        return bool(self.violations) and self.derived is None

    def data(self) -> dict[str, Any]:
        """``corridor.json`` (numbers as computed; non-finite ones as None)."""
        data = corridor_json(self.corridor, self.config, self.violations, self.derived)
        if self.corridor.direction == "back":
            data["deceleration"] = deceleration_json(self.config, self.corridor, self.altitude_m)
        return data

    def to_dict(self) -> dict[str, Any]:
        """The content of the command's ``corridor.json`` as plain JSON values."""
        from tiltcli.outputs.formats import dumps_json

        return dict(json.loads(dumps_json(self.data())))

    def schedule_toml(self) -> str | None:
        """The derived ``[schedule]`` TOML block, or None."""
        if self.derived is None:
            return None
        return schedule_toml(self.derived, self.segments, self.config, self.altitude_m)

    def write(self, rd: Any, data: dict[str, Any] | None = None) -> None:
        """corridor.json, run.json, config.toml, corridor.png and corridor.svg into the
        open run directory ``rd``."""
        from tiltcli.config import to_toml
        from tiltcli.outputs.corridor_plot import draw_corridor

        rd.write_json("corridor.json", self.data() if data is None else data)
        write_identity(rd, run_identity("corridor", self.config, runs=[]), to_toml(self.config))
        cor, cfg = self.corridor, self.config
        draw_corridor(cor, cfg, rd.file("corridor.png"), rd.file("corridor.svg"), self.derived)


def corridor(
    config: Any = None,
    altitude_m: float = 0.0,
    *,
    direction: str = "forward",
    derive_segments: int | None = None,
) -> CorridorResult:
    """The conversion corridor at ``altitude_m``, as ``tiltcli corridor``.

    Raises :class:`~tiltcli.app.errors.UsageError` (a ``ValueError``) for a bad altitude,
    an empty corridor or a schedule that cannot be derived (the CLI's messages). A
    schedule leaving the corridor is returned in ``violations`` (``schedule_inside``
    False), where the command exits 1 after writing its run directory.

    Examples
    --------
    >>> import tiltcli
    >>> res = tiltcli.corridor()
    >>> res.schedule_inside, float(res.corridor.speed_m_s[0])
    (True, 0.0)
    """
    from tiltcli.app.config import as_config
    from tiltcli.physics import corridor as phys

    cfg = as_config(config)
    check_altitude(altitude_m)
    if direction != "forward" and direction != "back":
        raise UsageError(f"unknown direction {direction!r} (expected one of forward, back)")
    if direction == "back" and derive_segments is not None:
        raise UsageError("--derive-schedule derives the forward schedule only")
    try:
        phys.check_grid(cfg.corridor.speed_points, cfg.corridor.tilt_points)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    cor = phys.compute_corridor(
        cfg, altitude_m, direction="back" if direction == "back" else "forward"
    )
    try:
        phys.check_not_empty(cor, cfg)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    violations = list(phys.schedule_inside(cor, cfg))
    derived = None
    if derive_segments is not None:
        try:
            derived = phys.derive_schedule(cor, derive_segments, DERIVE_FRACTION)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    return CorridorResult(cor, violations, cfg, altitude_m, derived, derive_segments or 0)


def deceleration_json(cfg: Config, cor: CorridorMap, altitude_m: float) -> dict[str, Any]:
    """The back corridor's deceleration table: the largest steady deceleration at each
    speed (:func:`tiltcli.physics.corridor.deceleration_available`), the configured
    schedule's deceleration there (``planned_m_s2``: at that reference speed, before its
    jerk limit; since the braking law of issue 29 an upper limit the law plans under, from
    what the model gives at the state flown), and the least time
    from the zero-pitch trim speed to hover the available deceleration allows."""
    import numpy as np

    from tiltcli.controllers.law import planned_deceleration
    from tiltcli.physics import corridor as phys
    from tiltcli.physics import params as P
    from tiltcli.physics import trim as trim_mod

    v_trim = trim_mod.zero_pitch_trim_speed(cfg, altitude_m)
    speeds = np.append(np.arange(1.0, v_trim, 1.0), v_trim)
    avail = phys.deceleration_available(cfg, speeds, altitude_m, cor)
    p = P.pack(cfg)
    p[P.BACK_JERK] = 1e9  # the profile's plateau, without the jerk-limited arrival
    planned = [float(planned_deceleration(float(v), p)) for v in speeds]
    return {
        "speed_m_s": [float(v) for v in speeds],
        "available_m_s2": phys.nan_to_none(avail),
        "planned_m_s2": planned,
        "trim_speed_m_s": float(v_trim),
        "minimum_time_to_hover_s": phys.minimum_time_to_hover_s(speeds, avail),
    }


def violation_text(violations: list[ScheduleViolation]) -> str:
    text = violations[0].message()
    if len(violations) > 1:
        text += (
            f"; {len(violations)} grid speeds in all, {violations[0].speed_m_s:.1f}-"
            f"{violations[-1].speed_m_s:.1f} m/s (tiltcli corridor --derive-schedule 7 "
            "prints one inside)"
        )
    return text


def corridor_json(
    cor: CorridorMap,
    cfg: Config,
    violations: list[ScheduleViolation],
    derived: tuple[list[float], list[float]] | None = None,
) -> dict[str, Any]:
    """The content of ``corridor.json`` (the schedule of the corridor's direction)."""
    from tiltcli.physics.corridor import nan_to_none

    sch = cfg.schedule
    speeds, tilts = sch.speed_m_s, sch.tilt_deg
    if cor.direction == "back":
        speeds, tilts = sch.back_speed_m_s, sch.back_tilt_deg
    data: dict[str, Any] = {
        "direction": cor.direction,
        "speed_m_s": nan_to_none(cor.speed_m_s),
        "tilt_min_deg": nan_to_none(cor.tilt_min_deg),
        "tilt_max_deg": nan_to_none(cor.tilt_max_deg),
        "boundaries": cor.boundaries(),
        "trim_tilt_deg": nan_to_none(cor.trim_tilt_deg),
        "schedule": [{"speed_m_s": v, "tilt_deg": t} for v, t in zip(speeds, tilts, strict=True)],
        "schedule_inside": not violations,
        "violations": [v.to_dict() for v in violations],
        "parameters": {"aircraft_name": cfg.aircraft.name, **cor.parameters},
    }
    if derived is not None:
        data["derived_schedule"] = [
            {"speed_m_s": v, "tilt_deg": t} for v, t in zip(*derived, strict=True)
        ]
    return data


def schedule_toml(
    derived: tuple[list[float], list[float]], segments: int, cfg: Config, altitude_m: float
) -> str:
    """A ``[schedule]`` TOML block to paste into the aircraft file."""
    speeds = ", ".join(f"{v:g}" if v != int(v) else f"{v:.1f}" for v in derived[0])
    tilts = ", ".join(f"{t:g}" if t != int(t) else f"{t:.1f}" for t in derived[1])
    return (
        f"# tiltcli corridor --derive-schedule {segments}: {segments} linear segments "
        f"{DERIVE_FRACTION:g} of the way from the stall bound\n"
        f"# to the lower of tilt_max and the trim line (margin {cfg.corridor.safety_margin:g}, "
        f"pitch {cfg.corridor.design_pitch_deg:g} deg, ISA {altitude_m:g} m)\n"
        "[schedule]\n"
        f"speed_m_s = [{speeds}]\n"
        f"tilt_deg = [{tilts}]\n"
    )
