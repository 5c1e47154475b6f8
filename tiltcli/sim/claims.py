"""The claims a run is judged by and the limits of a campaign: one place that the printed
table, the report, the campaigns, the sweep and the exit code all read.

Three claim sets, one per kind of run; each judges only what that run's metrics hold:

:data:`TRANSITION_CLAIMS` (the forward conversion, hover to aeroplane)
    The paper's claims (section 7.3-7.8: full conversion in under 14 s, altitude
    variation under 10 m, pitch variation under 0.1 deg, peak thrust within the group
    limits, never held at the limit) and the targets past the paper (no slower than the
    XV-15's 12.5 s, altitude deviation under 2 m, no thrust discontinuity).
:data:`BACK_CONVERSION_CLAIMS` (aeroplane to hover; not in the paper)
    Hover reached (airspeed under 1 m/s at the end) within 40 s of the start (airspeed
    under 1 m/s with the tilt within 0.5 deg of 90), altitude deviation under 5 m, pitch
    between -5 and +12 deg, thrust within the group limits and never held there, no
    thrust discontinuity.

Every thrust claim set judges both ends of each group's range (its upper limit, the
smaller of thrust and engine power, and zero thrust) and the shaft power against the
power available.
:data:`STEP_CLAIMS` (the helicopter and aeroplane step responses, paper 6.1)
    Each step settles within 2 % of the step by the end of the run; thrust never held
    at its limit.

"Within limits" (campaign survival, the sweep's verdict) is: flown to the end without
divergence, altitude within the paper's 10 m, both groups within their limits.

Exit codes (:func:`exit_code`), the same for every command: 0 done and every claim
holds, 1 done and a claim fails, 2 bad input (never reached here), 3 diverged.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

ALTITUDE_LIMIT_M = 10.0  # the paper's altitude bound (7.4)
BACK_ALTITUDE_LIMIT_M = 5.0  # the back-conversion (not in the paper): issue 15's targets
BACK_PITCH_MAX_DEG, BACK_PITCH_MIN_DEG = 12.0, -5.0
BACK_HOVER_TIME_S = 40.0
HOVER_SPEED_M_S = 1.0  # "hover reached": airspeed under this at the end

EXIT_OK, EXIT_CLAIM_FAILED, EXIT_BAD_INPUT, EXIT_DIVERGED = 0, 1, 2, 3


class Claim(NamedTuple):
    """One checked statement: ``metric`` (dotted for nested step metrics) ``op``
    ``target``; ``op`` is ``<``, ``<=`` or ``exists`` (the metric has a value)."""

    metric: str
    op: str
    target: float
    source: str


def _thrust_limit_claims(source: str = "") -> tuple[Claim, ...]:
    """Both thrust groups within their limits (thrust and engine power) and never held
    at either end of their range (a clipped demand is a thrust claim failed: at the
    upper limit, or at zero, where the allocation's split of thrust and moment
    (Eq. 11-12) no longer has the group it assumes); ``source`` prefixes where the
    claim comes from. :func:`_held_claims` are the last four."""
    return (
        Claim("peak_f1_ratio", "<=", 1.0, f"{source}F1 within its limit"),
        Claim("peak_f2_ratio", "<=", 1.0, f"{source}F2 within its limit"),
        Claim(
            "peak_f1_power_ratio",
            "<=",
            1.0,
            "F1's shaft power within the power its engines have (section 4.3)",
        ),
        Claim(
            "peak_f2_power_ratio",
            "<=",
            1.0,
            "F2's shaft power within the power its engines have (section 4.3)",
        ),
        *_held_claims(source),
    )


def _held_claims(source: str = "") -> tuple[Claim, ...]:
    """Neither group held at its upper limit (thrust or power) nor at zero thrust."""
    return (
        Claim(
            "f1_saturated_s",
            "<=",
            0.0,
            f"{source}F1 never held at its limit, thrust or power (no clipped demand)",
        ),
        Claim(
            "f2_saturated_s",
            "<=",
            0.0,
            f"{source}F2 never held at its limit, thrust or power (no clipped demand)",
        ),
        Claim(
            "f1_at_zero_s",
            "<=",
            0.0,
            "F1 never held at zero thrust (the allocation then lacks the group it assumes)",
        ),
        Claim(
            "f2_at_zero_s",
            "<=",
            0.0,
            "F2 never held at zero thrust (the allocation then lacks the group it assumes)",
        ),
    )


TRANSITION_CLAIMS: tuple[Claim, ...] = (
    Claim("transition_time_s", "<", 14.0, "paper 7.6: full conversion in under 14 s"),
    Claim(
        "max_altitude_deviation_m",
        "<",
        ALTITUDE_LIMIT_M,
        "paper 7.4: altitude variation under 10 m",
    ),
    Claim("max_pitch_deviation_deg", "<", 0.1, "paper 7.4: pitch variation under 0.1 deg"),
    *_thrust_limit_claims("paper 7.7: "),
    Claim("transition_time_s", "<=", 12.5, "past the paper: no slower than the XV-15 (12.5 s)"),
    Claim("max_altitude_deviation_m", "<", 2.0, "past the paper: altitude deviation under 2 m"),
    Claim("max_thrust_step_ratio", "<", 0.01, "past the paper: no thrust discontinuity"),
)

BACK_CONVERSION_CLAIMS: tuple[Claim, ...] = (
    Claim(
        "final_airspeed_m_s",
        "<",
        HOVER_SPEED_M_S,
        "hover reached: airspeed under 1 m/s at the end of the run",
    ),
    Claim(
        "time_to_hover_s",
        "<=",
        BACK_HOVER_TIME_S,
        "past the paper: hover (airspeed under 1 m/s, tilt within 0.5 deg of 90) "
        "within 40 s of the start",
    ),
    Claim(
        "max_altitude_deviation_m",
        "<",
        BACK_ALTITUDE_LIMIT_M,
        "past the paper: altitude deviation under 5 m",
    ),
    Claim("max_pitch_deg", "<=", BACK_PITCH_MAX_DEG, "past the paper: pitch at most +12 deg"),
    Claim("min_pitch_deg", ">=", BACK_PITCH_MIN_DEG, "past the paper: pitch at least -5 deg"),
    *_thrust_limit_claims(),
    Claim("max_thrust_step_ratio", "<", 0.01, "past the paper: no thrust discontinuity"),
)

STEP_CLAIMS: tuple[Claim, ...] = (
    Claim(
        "altitude.settling_time_s",
        "exists",
        0.0,
        "paper 6.1: altitude step settles within 2 % of the step",
    ),
    Claim(
        "pitch.settling_time_s",
        "exists",
        0.0,
        "paper 6.1: pitch step settles within 2 % of the step",
    ),
    *_held_claims(),
)


def claims_for(kind: str, direction: str = "forward") -> tuple[Claim, ...]:
    """The claim set of a run: ``kind`` "transition" (``direction`` forward or back) or
    "step"; any other kind has none."""
    if kind == "transition":
        return BACK_CONVERSION_CLAIMS if direction == "back" else TRANSITION_CLAIMS
    if kind == "step":
        return STEP_CLAIMS
    return ()


OVERSHOOT_COMPARISON = (
    "paper 6.1, Fig. 4: helicopter mode overshoots less than aeroplane mode (altitude step)"
)
"""The claim that needs two runs (a helicopter and an aeroplane step response)."""


def compare_step_overshoot(
    helicopter: Mapping[str, Any], aeroplane: Mapping[str, Any]
) -> dict[str, Any]:
    """:data:`OVERSHOOT_COMPARISON` judged on the metrics of the two step runs: the two
    altitude overshoots [%] and ``pass`` (None when either run lacks the metric)."""
    h = metric_value(helicopter, "altitude.overshoot_pct")
    a = metric_value(aeroplane, "altitude.overshoot_pct")
    ok = None if not (_number(h) and _number(a)) else bool(h < a)
    return {"claim": OVERSHOOT_COMPARISON, "helicopter": h, "aeroplane": a, "pass": ok}


def _number(value: object) -> bool:
    import math

    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _holds(value: object, op: str, target: float) -> bool:
    if not _number(value):
        return False
    assert isinstance(value, int | float)
    if op == "exists":
        return True
    if op == ">=":
        return value >= target
    return value < target if op == "<" else value <= target


def metric_value(metrics: Mapping[str, Any], key: str) -> Any:
    """``metrics[key]``, following dots into nested tables (None when absent)."""
    node: Any = metrics
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return None
        node = node[part]
    return node


def _target_text(claim: Claim) -> str:
    return "has a value" if claim.op == "exists" else f"{claim.op} {claim.target:g}"


def check_claims(
    metrics: Mapping[str, object], claims: Sequence[Claim] = TRANSITION_CLAIMS
) -> list[dict[str, object]]:
    """Each claim (default: the forward conversion's) with the run's value and whether it
    holds (no value, or NaN: fails)."""
    rows = []
    for claim in claims:
        value = metric_value(metrics, claim.metric)
        rows.append(
            {
                "claim": claim.source,
                "metric": claim.metric,
                "target": _target_text(claim),
                "value": value,
                "pass": _holds(value, claim.op, claim.target),
            }
        )
    return rows


def judge(metrics: Mapping[str, object], kind: str, direction: str = "forward") -> list[dict]:
    """The claim rows of a run of ``kind`` / ``direction`` (see :func:`claims_for`), and
    of its estimator (:data:`ESTIMATOR_CLAIMS`) when it flew on an estimate."""
    return check_claims(metrics, claims_of(metrics, kind, direction))


def claims_of(metrics: Mapping[str, object], kind: str, direction: str = "forward") -> tuple:
    """The claims :func:`judge` judges a run by: its kind's set, and the estimator's when
    the run flew on an estimate (its metrics hold ``nis_inside_95``)."""
    claims = claims_for(kind, direction)
    if "nis_inside_95" in metrics:
        claims = (*claims, *ESTIMATOR_CLAIMS)
    return claims


def exit_code(diverged: bool, rows: Sequence[Mapping[str, object]]) -> int:
    """3 if the run diverged, 1 if a claim fails, else 0."""
    if diverged:
        return EXIT_DIVERGED
    return EXIT_CLAIM_FAILED if any(not r["pass"] for r in rows) else EXIT_OK


def exceeds_altitude_limit(metrics: Mapping[str, Any], flown_to_end: bool) -> bool:
    """Whether a run broke the paper's 10 m altitude bound (a diverged run counts)."""
    return bool(metrics["max_altitude_deviation_m"] > ALTITUDE_LIMIT_M or not flown_to_end)


def _within_power(row: Mapping[str, Any]) -> bool:
    """Neither group drew more shaft power than its engines had (a row without the power
    metrics, written before they existed, is not judged on them)."""
    return all(
        row.get(key) is None or _holds(row.get(key), "<=", 1.0)
        for key in ("peak_f1_power_ratio", "peak_f2_power_ratio")
    )


def within_limits(row: Mapping[str, Any], require_conversion: bool = False) -> bool:
    """Within the limits: no divergence, altitude within the paper's 10 m, thrust within
    both group limits and shaft power within what the engines have; with
    ``require_conversion`` the conversion must also have been completed (a transition
    time exists)."""
    if row["status"] != "ok":
        return False
    if require_conversion and row.get("transition_time_s") is None:
        return False
    return (
        _holds(row.get("max_altitude_deviation_m"), "<=", ALTITUDE_LIMIT_M)
        and _holds(row.get("peak_f1_ratio"), "<=", 1.0)
        and _holds(row.get("peak_f2_ratio"), "<=", 1.0)
        and _within_power(row)
    )


#: the times a group is held at a limit: upper (thrust or power) and zero, per group
HELD_METRICS = ("f1_saturated_s", "f2_saturated_s", "f1_at_zero_s", "f2_at_zero_s")


def held_time_s(row: Mapping[str, Any]) -> float:
    """The longest time either group was held at either end of its range [s]."""
    return max(float(row.get(key) or 0.0) for key in HELD_METRICS)


def clipped(row: Mapping[str, Any]) -> bool:
    """Whether either thrust group was held at a limit (its demand not met): its upper
    limit (thrust or power) or zero thrust."""
    return held_time_s(row) > 0.0


def power_limited(row: Mapping[str, Any]) -> bool:
    """Whether either group was held at the thrust its engines' power gives."""
    return bool(
        (row.get("f1_power_limited_s") or 0.0) > 0.0 or (row.get("f2_power_limited_s") or 0.0) > 0.0
    )


def _step_within_limits(row: Mapping[str, Any]) -> bool:
    """A step run's limits: no divergence, both groups within their limits (its altitude
    deviation is from the stepped reference, so the step itself is not judged as one)."""
    return (
        row["status"] == "ok"
        and _holds(row.get("peak_f1_ratio"), "<=", 1.0)
        and _holds(row.get("peak_f2_ratio"), "<=", 1.0)
    )


def run_holds(row: Mapping[str, Any], kind: str = "transition") -> bool:
    """A campaign run holds: within limits (:func:`within_limits`; for ``kind`` "step"
    without the altitude bound) and neither thrust group held at its limit."""
    inside = _step_within_limits if kind == "step" else within_limits
    return inside(row) and not clipped(row)


def campaign_verdict(
    rows: Sequence[Mapping[str, Any]], kind: str = "transition"
) -> tuple[int, str]:
    """The verdict of a gust campaign (or a single gust run): 0 when every run stayed
    within limits (:func:`within_limits`; for ``kind`` "step" without the altitude bound)
    and no thrust group was held at its limit, else 1, with a line saying how many runs
    failed and how."""
    inside = _step_within_limits if kind == "step" else within_limits
    outside = [r for r in rows if not inside(r)]
    held = [r for r in rows if inside(r) and clipped(r)]
    if not outside and not held:
        return EXIT_OK, f"all {len(rows)} run(s) within limits"
    diverged = sum(1 for r in outside if r.get("status") != "ok")
    why = [
        f"{len(outside)} outside limits" + (f" ({diverged} diverged)" if diverged else ""),
        f"{len(held)} within them but held a thrust group at its limit",
    ]
    fails = len(outside) + len(held)
    return EXIT_CLAIM_FAILED, f"{fails} of {len(rows)} run(s) fail: " + ", ".join(why)


# --- the estimator (issue 30; appended: the rest of this file is another engineer's) --------
#: "estimator consistent": the fraction of the joint NIS samples inside their two-sided
#: 95 % chi-square bounds lies in [0.90, 0.99] (the test and why these limits:
#: :mod:`tiltcli.sim.consistency`); judged on the metrics of ``RunEstimates.consistency``.
ESTIMATOR_CLAIMS: tuple[Claim, ...] = (
    Claim(
        "nis_inside_95",
        ">=",
        0.90,
        "estimator consistent: at least 90 % of the NIS samples inside the 95 % bounds",
    ),
    Claim(
        "nis_inside_95",
        "<=",
        0.99,
        "estimator consistent: at most 99 % of the NIS samples inside the 95 % bounds",
    ),
)
