"""Sensor-fault detection: detection time per fault and false alarms per hour (issue 30).

    PYTHONPATH=. python benchmarks/bench_fault_detection.py [--seeds 10] [--runs 200]

1. Each sensor fault of the stated set (altimeter +5 m step, pitot stuck, pitot drift
   1 m/s per s, pitch-rate gyro +2 deg/s) at t = 8 s of the 60 s forward conversion
   (airspeed about 25 m/s), UKF, sensor seeds 1..N, in calm air and in moderate Dryden
   turbulence: how often the failed channel and only it was declared failed, the
   detection time (median, largest) and the runs that kept the paper's 10 m.
2. False alarms: the healthy campaigns (calm, moderate Dryden; ``--runs`` each, 60 s):
   runs with any channel declared failed, and the rate per flight hour, with its 95 %
   upper bound (no alarm in T hours: -ln(0.05) / T).

The thresholds are those of :mod:`tiltcli.estimation.parity` and the CUSUM of
:mod:`tiltcli.estimation.filters` (printed first).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time

import numpy as np

from tiltcli.config import load
from tiltcli.estimation import filters as FL
from tiltcli.estimation import parity as PY
from tiltcli.estimation import sensors as SN
from tiltcli.estimation.sensors import SensorSuite
from tiltcli.sim import campaign as C
from tiltcli.sim.estimated import run_with_estimator
from tiltcli.sim.metrics import transition_metrics

T_FAIL = 8.0
DURATION_S = 60.0


def _row(channel: int, step: float = 0.0, rate: float = 0.0, stuck: bool = False):
    return np.array([channel, T_FAIL, step, rate, 1.0 if stuck else 0.0])


FAULTS = {
    "altimeter +5 m": (_row(SN.ALTITUDE, step=5.0), "altitude"),
    "pitot stuck": (_row(SN.AIRSPEED, stuck=True), "airspeed"),
    "pitot drift 1 m/s/s": (_row(SN.AIRSPEED, rate=1.0), "airspeed"),
    "gyro +2 deg/s": (_row(SN.PITCH_RATE, step=math.radians(2.0)), "pitch_rate"),
}


def _spec(config, scenario, severity: str | None, n_runs: int):  # type: ignore[no-untyped-def]
    dist = (
        C.Disturbance(kind="dryden", severity=severity)
        if severity
        else C.Disturbance(kind="discrete", amplitude_m_s=0.0)
    )
    return C.make_spec(config, scenario, dist, seed=1, n_runs=n_runs, estimator="ukf")


def _fly(spec, seeds: list[int], faults: np.ndarray):  # type: ignore[no-untyped-def]
    """Runs 0..len(seeds)-1 of the campaign (its disturbance), sensor seed per run, with
    the sensor-fault rows ``faults``."""
    camp = C.prepare(spec)
    batch = dataclasses.replace(camp.base)
    idx = np.arange(len(seeds))
    batch.x0 = np.repeat(camp.base.x0[:1], len(idx), axis=0)
    batch.labels = [f"run {i}" for i in idx]
    C.disturb(camp.spec, batch, camp.config, idx)
    suite = SensorSuite.from_mapping(camp.config.estimation.sensors)
    return run_with_estimator(
        camp.config,
        batch,
        "ukf",
        suite,
        0,
        record_every=1,
        corridor=camp.limits,
        noise_seeds=[[s, 0] for s in seeds],
        sensor_faults=faults,
    )


def detection(config, scenario, n_seeds: int) -> None:  # type: ignore[no-untyped-def]
    print(f"1. detection, failure at {T_FAIL:g} s, UKF, sensor seeds 1-{n_seeds}")
    seeds = list(range(1, n_seeds + 1))
    for severity in (None, "moderate"):
        spec = _spec(config, scenario, severity, n_seeds)
        print(f"  {'calm air' if severity is None else severity + ' Dryden'}:")
        for name, (row, channel) in FAULTS.items():
            res, ests = _fly(spec, seeds, row[None, :])
            delays, right, held = [], 0, 0
            for k, est in enumerate(ests):
                c = est.consistency
                iso = {n for n in SN.CHANNELS if c[f"isolated_{n}_s"] is not None}
                if iso == {channel}:
                    right += 1
                    delays.append(c[f"isolated_{channel}_s"] - T_FAIL)
                m = transition_metrics(res.table(k))
                held += res.ok(k) and m["max_altitude_deviation_m"] < 10.0
            d = np.array(delays)
            times = f"median {np.median(d):.2f} s, largest {np.max(d):.2f} s" if d.size else "-"
            print(
                f"    {name:<20} isolated right {right}/{n_seeds}; detection {times}; "
                f"altitude within 10 m and flown {held}/{n_seeds}"
            )


def false_alarms(config, scenario, n_runs: int) -> None:  # type: ignore[no-untyped-def]
    print(f"2. false alarms: healthy {DURATION_S:g} s conversions, UKF, {n_runs} runs each")
    for severity in (None, "moderate"):
        spec = _spec(config, scenario, severity, n_runs)
        t0 = time.perf_counter()
        rows = C.estimated_row(C.prepare(spec), list(range(n_runs)))
        wall = time.perf_counter() - t0
        alarmed = [
            (r["run"], [n for n in SN.CHANNELS if r.get(f"isolated_{n}_s") is not None])
            for r in rows
        ]
        alarmed = [(i, names) for i, names in alarmed if names]
        hours = n_runs * DURATION_S / 3600.0
        rate = len(alarmed) / hours
        bound = -math.log(0.05) / hours if not alarmed else float("nan")
        where = "calm air" if severity is None else severity + " Dryden"
        print(
            f"  {where}: {len(alarmed)} of {n_runs} runs with a channel declared failed "
            f"({hours:.2f} flight hours): {rate:.2f} per hour"
            + (f" (95 % upper bound {bound:.2f} per hour)" if not alarmed else "")
            + f"; {wall:.1f} s"
        )
        for i, names in alarmed[:5]:
            print(f"      run {i}: {', '.join(names)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--runs", type=int, default=200)
    args = parser.parse_args()
    opts = FL.FilterOptions()
    print(
        f"thresholds: gate y^2/S > {opts.gate_nis:g}; CUSUM k = {opts.fault_cusum_k:g}, "
        f"h = {opts.fault_cusum_h:g} (not on pitch, pitch rate); stuck: "
        f"{PY.STUCK_REPEATS} repeats; kinematic parity {PY.PARITY_SIGMAS:g} sigma over "
        f"{PY.WINDOW_S:g} s; pitot parity |fast - slow| > {PY.PITOT_LIMIT_M_S:g} m/s "
        f"({PY.PITOT_FAST_S:g} / {PY.PITOT_SLOW_S:g} s) above {PY.PITOT_MIN_M_S:g} m/s"
    )
    one, five, _ = os.getloadavg()
    print(f"(load average {one:.2f} / {five:.2f} on {os.cpu_count()} cores)")
    config, scenario = load(scenario="transition", overrides=[f"scenario.duration_s={DURATION_S}"])
    detection(config, scenario, args.seeds)
    false_alarms(config, scenario, args.runs)


if __name__ == "__main__":
    main()
