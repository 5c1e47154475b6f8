"""``fault`` as a library: one failure flown (:func:`fly_case`), the decision map of
every failure (:func:`fault_map`), and their files (``faults.csv``, ``probabilities.csv``)."""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from typing import Any

from tiltcli.app.common import run_identity, write_identity
from tiltcli.app.errors import UsageError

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
    return _csv(COLUMNS, rows)


def _csv(columns: tuple[str, ...], rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([cell(r.get(c)) for c in columns])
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
    cols = ("unit", "failure_time_s", "policy", "runs", "p_held", "p_degraded", "p_lost", "p_abort")
    return _csv(cols, probs)


def _estimator_keys(estimator: tuple[str, str, int] | None) -> dict[str, Any]:
    """run.json's estimator keys of an estimator (kind, backend, sensor seed), or none."""
    if estimator is None:
        return {}
    kind, backend, seed = estimator
    return {"estimator": kind, "estimator_backend": backend, "sensor_seed": seed}


def map_units(units: str | None, unit: str | None, estimated: bool = False) -> list[str]:
    """The units to map (``--units``, comma-separated): all (the sensor units only with an
    estimator) unless given."""
    from tiltcli.sim import faults as F

    if units is None:
        every = [u for u in F.UNITS if estimated or u not in F.SENSOR_UNITS]
        return [unit] if unit else every
    names = [u.strip() for u in units.split(",") if u.strip()]
    if not names:
        raise UsageError("--units: give at least one unit")
    for u in names:
        if u not in F.UNITS:
            raise UsageError(f"--units: unknown unit {u!r} (expected one of {', '.join(F.UNITS)})")
    return names


def single_case(
    cfg: Any,
    scn: Any,
    template: Any,
    unit: str | None,
    at: float | None,
    policy: str,
    decision_speed: float | None,
) -> Any:
    """The case flown alone: from the options, or the scenario's [[scenario.faults]];
    ``--policy auto`` without a decision speed takes the unit's from its map."""
    from dataclasses import replace

    from tiltcli.sim import faults as F

    if unit is None and at is None:
        if not scn.faults:
            raise F.FaultError(
                "give --unit and --at, --map, or a scenario with a [[scenario.faults]] entry"
            )
        case = F.case_from_scenario(scn.faults[0])
        assert case.fault is not None
        case.fault.check(scn.duration_s)
        return case
    if unit is None or at is None:
        raise F.FaultError("a single failure needs both --unit and --at")
    if policy not in F.POLICIES:
        raise F.FaultError(f"--policy must be one of {', '.join(F.POLICIES)} (got {policy!r})")
    fault = replace(template, unit=unit, time_s=at)
    fault.check(scn.duration_s)
    if policy == "auto" and decision_speed is None:
        _, summary = F.run_map(cfg, scn, fault, [unit])
        v = summary["units"][unit]["decision_speed_m_s"]
        decision_speed = 1e9 if v is None else v
    return F.Case(fault, policy, decision_speed if policy == "auto" else None)


@dataclass
class FaultRun:
    """One failure flown (``tiltcli fault --unit U --at T``): ``row`` its metrics,
    ``table`` its time series (the estimates merged in with an estimator)."""

    cfg: Any
    scn: Any
    case: Any
    row: dict[str, Any]
    table: dict[str, Any]
    estimator: tuple[str, str, int] | None = None

    @property
    def exit_code(self) -> int:
        """3 lost, 1 degraded, 0 held."""
        return {"lost": 3, "degraded": 1}.get(self.row["outcome"], 0)

    def write(self, rd: Any) -> None:
        """run.json, config.toml, timeseries.csv and metrics.json into the open run
        directory ``rd``."""
        from tiltcli.config import to_toml
        from tiltcli.outputs.formats import timeseries_csv

        c = self.case
        extra = _estimator_keys(self.estimator)
        ident = run_identity(
            "fault", self.cfg, self.scn, fault=c.fault.__dict__, policy=c.policy, runs=[], **extra
        )
        ident["runs"] = [{"run": 0, "label": c.label}]
        write_identity(rd, ident, to_toml(self.cfg, self.scn))
        extra_columns = [col for col in self.table if col.startswith("est_")]
        rd.write_text("timeseries.csv", timeseries_csv([self.table], extra=extra_columns))
        rd.write_json("metrics.json", jsonable(self.row))


def fly_case(
    cfg: Any, scn: Any, case: Any, estimator: tuple[str, str, int] | None = None
) -> FaultRun:
    """Fly one failure, every sample recorded; ``estimator`` (kind, backend, sensor seed)
    or None (the law fed the true state)."""
    from tiltcli.sim import faults as F

    flown = F.fly_cases(cfg, scn, [case], record_every=1, estimator=estimator)
    table = flown.result.table(0)
    if flown.estimates:
        table = flown.estimates[0].merged(table)
    return FaultRun(cfg, scn, case, flown.rows[0], table, estimator)


@dataclass
class FaultMap:
    """The fault map (``tiltcli fault --map``): ``rows`` as ``faults.csv``, ``summary`` as
    ``summary.json``, ``probs`` the turbulence cells (``probabilities.csv``) or None,
    ``worst`` each unit's worst auto case re-flown (tables, labels) or None."""

    cfg: Any
    scn: Any
    template: Any
    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    probs: list[dict[str, Any]] | None = None
    worst: tuple[list[Any], list[str]] | None = None
    estimator: tuple[str, str, int] | None = None

    @property
    def exit_code(self) -> int:
        """1 when the auto rule does not hold every cell, else 0."""
        auto = [r for r in self.rows if r["policy"] == "auto"]
        return int(any(r["outcome"] != "held" for r in auto))

    def write(self, rd: Any) -> None:
        """run.json, config.toml, faults.csv, summary.json, metrics.json, the decision
        chart (and the turbulence chart, probabilities.csv, the worst cases' time series)
        into the open run directory ``rd``."""
        from tiltcli.config import to_toml
        from tiltcli.outputs.fault_plot import plot_decision, plot_probability
        from tiltcli.outputs.formats import timeseries_csv

        cfg, summary, template = self.cfg, self.summary, self.template
        extra = _estimator_keys(self.estimator)
        ident = run_identity("fault", cfg, self.scn, fault=summary["fault"], runs=[], **extra)
        if self.worst is not None:
            ident["runs"] = [{"run": k, "label": lab} for k, lab in enumerate(self.worst[1])]
            rd.write_text("timeseries.csv", timeseries_csv(self.worst[0]))
        write_identity(rd, ident, to_toml(cfg, self.scn))
        rd.write_text("faults.csv", faults_csv(self.rows))
        rd.write_json("summary.json", summary)
        rd.write_json("metrics.json", {k: v for k, v in summary.items() if k != "conversion"})
        lat = "cross-shafted" if template.cross_shaft else template.lateral
        title = (
            f"{cfg.aircraft.name}: single failures in the conversion ({lat}, detection "
            f"{template.detection_delay_s:g} s, decay {template.decay_time_s:g} s)"
            + (f", flown on the {self.estimator[0].upper()}'s estimate" if self.estimator else "")
        )
        plot_decision(self.rows, summary, title, rd.file("decision.png"), rd.file("decision.svg"))
        if self.probs is not None:
            rd.write_text("probabilities.csv", probabilities_csv(self.probs))
            cells = [p for p in self.probs if p["unit"] != "none"]
            sev, n = summary["turbulence"]["severity"], summary["turbulence"]["runs"]
            plot_probability(
                cells,
                summary["failure_times_s"],
                f"{cfg.aircraft.name}: P(held) per cell, {sev} Dryden turbulence, {n} runs",
                rd.file("decision_turbulence.png"),
            )


def fault_map(
    cfg: Any,
    scn: Any,
    template: Any,
    units: list[str],
    every_s: float,
    after_s: float,
    turbulence: tuple[str, int, int] | None = None,
    estimator: tuple[str, str, int] | None = None,
    worst: bool = False,
) -> FaultMap:
    """Every unit x failure time x policy as one batch (``turbulence``: (severity, runs,
    seed) per cell too), the trim with each failed unit; ``worst``: each unit's worst
    case under the auto rule re-flown with every sample (the report's time series)."""
    from tiltcli.sim import faults as F

    if not (every_s > 0 and math.isfinite(every_s)) or not (
        after_s >= 0 and math.isfinite(after_s)
    ):
        raise UsageError("--every must be > 0 s and --after >= 0 s")
    replicates = turbulence[1] if turbulence is not None else 0
    if turbulence is not None:  # refused before the calm map is flown (it takes a while)
        from tiltcli.sim.requests import SEED_MAX

        if replicates < 1:
            raise UsageError(f"--runs must be at least 1 (got {replicates})")
        if not 0 <= turbulence[2] <= SEED_MAX:
            raise UsageError(f"--seed must be within 0-{SEED_MAX} (got {turbulence[2]})")
    rows, summary = F.run_map(
        cfg,
        scn,
        template,
        units,
        every_s=every_s,
        after_s=after_s,
        replicates=replicates,
        estimator=estimator,
    )
    probs = None
    if turbulence is not None:
        severity, n_runs, seed = turbulence
        times = summary["failure_times_s"]
        thresholds = F.auto_thresholds(summary)  # auto flown from the calm decision points
        probs = F.turbulence_map(
            cfg, scn, template, units, times, severity, n_runs, seed, thresholds
        )
        summary["turbulence"] = F.turbulence_summary(probs, summary, severity, n_runs, seed)
    summary["trim"] = F.trim_table(cfg, scn.altitude_m, template.lateral, template.cross_shaft)
    summary = jsonable(summary)
    result = FaultMap(cfg, scn, template, rows, summary, probs, None, estimator)
    if worst:
        result.worst = _worst_cases(result)
    return result


def _worst_cases(m: FaultMap) -> tuple[list[Any], list[str]]:
    """The worst case of each unit under the auto rule (largest altitude deviation),
    re-flown with every sample recorded."""
    from dataclasses import replace

    from tiltcli.sim import faults as F

    cases = []
    fault = F.Fault(**{"unit": "wing-engine", "time_s": 1.0, **m.summary["fault"]})
    for unit, u in m.summary["units"].items():
        auto = [r for r in m.rows if r["unit"] == unit and r["policy"] == "auto"]
        if not auto:
            continue
        w = max(auto, key=lambda r: r["max_altitude_deviation_m"])
        speed = u["decision_speed_m_s"]
        decision = 1e9 if speed is None else speed
        cases.append(
            F.Case(replace(fault, unit=unit, time_s=w["failure_time_s"]), "auto", decision)
        )
    flown = F.fly_cases(m.cfg, m.scn, cases, record_every=1, estimator=m.estimator)
    tables = [flown.result.table(k) for k in range(len(cases))]
    return tables, [f"worst {c.label}" for c in cases]
