"""``fault`` as a library: the file formats of the fault cases and the decision map
(``faults.csv``, ``probabilities.csv``)."""

from __future__ import annotations

import csv
import io
import math
from typing import Any

COLUMNS = (
    "unit",
    "failure_time_s",
    "policy",
    "reaction",
    "airspeed_at_detection_m_s",
    "outcome",
    "reason",
    "altitude_loss_m",
    "max_altitude_deviation_m",
    "max_pitch_deviation_deg",
    "time_at_thrust_limit_s",
    "f1_at_limit_s",
    "f2_at_limit_s",
    "final_tilt_deg",
    "final_airspeed_m_s",
    "status",
)


def faults_csv(rows: list[dict[str, Any]]) -> str:
    """``faults.csv``: one row per case (floats to 6 significant digits)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow([cell(r.get(c)) for c in COLUMNS])
    return buf.getvalue()


def cell(value: Any) -> Any:
    """A CSV cell: None empty, floats to 6 significant digits."""
    if value is None:
        return ""
    return f"{value:.6g}" if isinstance(value, float) else value


def jsonable(data: Any) -> Any:
    """Non-finite floats as None (strict JSON)."""
    if isinstance(data, dict):
        return {k: jsonable(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [jsonable(v) for v in data]
    if isinstance(data, float) and not math.isfinite(data):
        return None
    return data


def probabilities_csv(probs: list[dict[str, Any]]) -> str:
    """``probabilities.csv``: per unit, failure time and policy, the outcome fractions."""
    cols = ["unit", "failure_time_s", "policy", "runs", "p_held", "p_degraded", "p_lost", "p_abort"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for p in probs:
        w.writerow([cell(p[c]) for c in cols])
    return buf.getvalue()
