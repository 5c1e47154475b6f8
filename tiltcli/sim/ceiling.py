"""The conversion ceiling: the highest altitude at which the conversion meets its claims.

The paper sizes its aircraft for a design altitude of 25,000 ft (7620 m, Table 1) and
flies the conversion at 300 m. With the engines' power lapsing with density
(sigma^n, section 2.4) and the rotors needing more induced power in thinner air
(momentum theory, section 4.3), the thrust the groups can give falls with altitude,
so above some altitude the conversion can no longer be flown within its claims.
:func:`conversion_ceiling` flies the scenario's conversion at a grid of ISA altitudes,
then bisects between the highest altitude that holds every claim and the lowest that
does not, and says which limit binds there:

``power``  a group was held at the thrust its engines' power gives;
``thrust`` a group was held at its thrust limit (or at zero thrust);
``stall``  the flown (airspeed, tilt) left the conversion corridor, or the run diverged
           (ground contact or pitch: the wing could not carry the aircraft);
``claim``  another claim failed (time, altitude or pitch deviation, thrust step).

The altitude at which every claim holds need not be one interval (a claim can fail at
one altitude and hold above it); the grid finds the highest altitude that holds with
nothing failing below it on the grid, and says how many grid altitudes above the first
failure hold again (``holds_above``), so a non-monotone result is visible.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tiltcli.config.schema import Config, Scenario
from tiltcli.sim import claims as CL
from tiltcli.sim.flight import fly

#: the scan's step and top [m] unless told otherwise (the schema allows 0-20000 m)
DEFAULT_STEP_M, DEFAULT_TOP_M = 500.0, 12000.0


def default_altitudes(scenario: Scenario) -> list[float]:
    """The scenario's own altitude, then every multiple of :data:`DEFAULT_STEP_M` above
    it up to :data:`DEFAULT_TOP_M` (below the scenario's altitude the ground is near:
    a conversion started at 0 m touches it)."""
    start = float(scenario.altitude_m)
    above = np.arange(
        DEFAULT_STEP_M * (np.floor(start / DEFAULT_STEP_M) + 1), DEFAULT_TOP_M + 1.0, DEFAULT_STEP_M
    )
    return [start, *(float(h) for h in above)]


BINDING = ("power", "thrust", "stall", "claim")


@dataclass(frozen=True)
class AltitudePoint:
    """One conversion flown at ``altitude_m``: whether every claim held, which failed,
    the binding limit (None when all held) and the metrics."""

    altitude_m: float
    holds: bool
    failed: tuple[str, ...]
    binding: str | None
    metrics: dict[str, Any]

    def as_dict(self) -> dict[str, Any]:
        keys = (
            "status",
            "transition_time_s",
            "max_altitude_deviation_m",
            "max_pitch_deviation_deg",
            "peak_f1_ratio",
            "peak_f2_ratio",
            "peak_f1_power_ratio",
            "peak_f2_power_ratio",
            "f1_power_limited_s",
            "f2_power_limited_s",
            "f1_saturated_s",
            "f2_saturated_s",
            "f1_at_zero_s",
            "f2_at_zero_s",
        )
        return {
            "altitude_m": self.altitude_m,
            "holds": self.holds,
            "failed": list(self.failed),
            "binding": self.binding,
            **{k: self.metrics.get(k) for k in keys},
        }


@dataclass(frozen=True)
class Ceiling:
    """The result of :func:`conversion_ceiling`: ``ceiling_m`` (None: the conversion
    fails its claims at the lowest altitude flown), the lowest failing altitude found
    above it (``next_failure_m``, None: none up to the top of the scan) and its binding
    limit, every altitude flown (``points``, ascending), the claims judged."""

    ceiling_m: float | None
    next_failure_m: float | None
    binding: str | None
    failed_claims: tuple[str, ...]
    holds_above: int
    claims: str
    points: list[AltitudePoint] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {
            "ceiling_m": self.ceiling_m,
            "next_failure_m": self.next_failure_m,
            "binding": self.binding,
            "failed_claims": list(self.failed_claims),
            "holds_above": self.holds_above,
            "claims": self.claims,
            "points": [p.as_dict() for p in self.points],
        }


def binding_limit(metrics: dict[str, Any], failed_metrics: Sequence[str]) -> str | None:
    """Which limit a failed conversion ran into (see the module docstring), or None."""
    if not failed_metrics and metrics.get("status") == "ok":
        return None
    if (metrics.get("f1_power_limited_s") or 0.0) > 0.0 or (
        metrics.get("f2_power_limited_s") or 0.0
    ) > 0.0:
        return "power"
    if CL.held_time_s(metrics) > 0.0:
        return "thrust"
    if metrics.get("status") != "ok":
        return "stall"
    return "claim"


def _claims(which: str) -> tuple[CL.Claim, ...]:
    if which == "paper":
        return tuple(c for c in CL.TRANSITION_CLAIMS if c.source.startswith("paper"))
    if which == "all":
        return CL.TRANSITION_CLAIMS
    raise ValueError(f"claims must be 'all' or 'paper' (got {which!r})")


def fly_at(
    config: Config, scenario: Scenario, altitude_m: float, claims: str = "all"
) -> AltitudePoint:
    """The scenario's conversion flown at ``altitude_m`` (ISA), judged by ``claims``
    ("all": every claim of the forward conversion, "paper": the paper's)."""
    scn = scenario.model_copy(update={"altitude_m": float(altitude_m)})
    flight = fly(config, scn)
    rows = CL.check_claims(flight.metrics, _claims(claims))
    failed = tuple(str(r["claim"]) for r in rows if not r["pass"])
    failed_metrics = [str(r["metric"]) for r in rows if not r["pass"]]
    holds = flight.ok and not failed
    binding = None if holds else binding_limit(flight.metrics, failed_metrics)
    return AltitudePoint(float(altitude_m), holds, failed, binding, flight.metrics)


def conversion_ceiling(
    config: Config,
    scenario: Scenario,
    altitudes_m: Sequence[float] | None = None,
    tolerance_m: float = 10.0,
    claims: str = "all",
    progress: Callable[[AltitudePoint], None] | None = None,
) -> Ceiling:
    """The highest altitude [m] at which the forward conversion of ``scenario`` meets
    every claim (``claims`` "all" or "paper"), to within ``tolerance_m``, and the limit
    that binds just above it (see the module docstring). ``altitudes_m``: the scan's
    grid (default :func:`default_altitudes`).

    Raises ValueError for a scenario that is not a forward conversion, an empty or
    out-of-range grid or a tolerance that is not positive."""
    if scenario.kind != "transition" or scenario.direction != "forward":
        raise ValueError(
            "the conversion ceiling flies the forward conversion: use a transition scenario "
            f"with direction forward (got kind {scenario.kind}, direction {scenario.direction})"
        )
    if altitudes_m is None:
        altitudes_m = default_altitudes(scenario)
    grid = sorted({float(h) for h in altitudes_m})
    if not grid or grid[0] < 0.0 or grid[-1] > 20000.0:
        raise ValueError("ceiling altitudes must lie within 0..20000 m (ISA) and be given")
    if not tolerance_m > 0.0:
        raise ValueError(f"ceiling tolerance must be > 0 m (got {tolerance_m:g})")
    points: list[AltitudePoint] = []

    def flown(h: float) -> AltitudePoint:
        point = fly_at(config, scenario, h, claims)
        points.append(point)
        if progress is not None:
            progress(point)
        return point

    scan = [flown(h) for h in grid]
    if not scan[0].holds:
        first = scan[0]
        return Ceiling(
            None, first.altitude_m, first.binding, first.failed, 0, claims, sorted(points, key=_h)
        )
    # the highest grid altitude below which nothing on the grid failed
    top = 0
    while top + 1 < len(scan) and scan[top + 1].holds:
        top += 1
    if top + 1 == len(scan):
        return Ceiling(scan[top].altitude_m, None, None, (), 0, claims, sorted(points, key=_h))
    lo, hi = scan[top], scan[top + 1]
    while hi.altitude_m - lo.altitude_m > tolerance_m:
        mid = flown(0.5 * (lo.altitude_m + hi.altitude_m))
        if mid.holds:
            lo = mid
        else:
            hi = mid
    holds_above = sum(1 for p in scan[top + 2 :] if p.holds)  # holds again above: not monotone
    return Ceiling(
        lo.altitude_m,
        hi.altitude_m,
        hi.binding,
        hi.failed,
        holds_above,
        claims,
        sorted(points, key=_h),
    )


def _h(point: AltitudePoint) -> float:
    return point.altitude_m
