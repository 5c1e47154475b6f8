"""What ``--rerun save`` adds to ``tiltcli simulate transition`` (issue 19: at most the
0.44 s it added before the side view, flight path, corridor and marks): prints its figures
(not a test).

    python benchmarks/bench_rerun.py [--repeat 7]

Two figures, each a median over ``--repeat`` (min and max printed too; the machine is
shared, so timings are noisy):

* whole process: ``python -m tiltcli simulate transition`` with and without
  ``--rerun save``, each in a fresh subprocess (imports and numba cache load included,
  as a user pays them), run alternately; the figure is the difference of the medians
  (and of the minima), of wall time and of the child's CPU time (user + system, less
  sensitive to other sessions' load than wall time, but also not counting waits);
* in process: the call the command makes after flying
  (:func:`tiltcli.cli.common.stream_to_rerun`: geometry, live corridor, entities,
  blueprint, the .rrd written) on the flown run, after one warm-up call (rerun's import
  and the first lift evaluation are in the warm-up, not in the figure; the first call's
  time is printed apart).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ISSUE_BUDGET_S = 0.44


def _process_s(rerun: bool) -> tuple[float, float]:
    """Wall and CPU (user + system) seconds of one ``simulate transition`` process."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "tiltcli", "simulate", "transition"]
        cmd += ["--out", str(Path(tmp) / "run"), "-q"]
        if rerun:
            cmd += ["--rerun", "save"]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        return wall, cpu


def _in_process(repeat: int) -> tuple[float, list[float]]:
    from tiltcli.cli import common
    from tiltcli.config import load
    from tiltcli.sim.flight import fly

    config, scenario = load(None, "transition")
    flight = fly(config, scenario)
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(repeat + 1):
            t0 = time.perf_counter()
            common.stream_to_rerun(
                flight.tables, flight.labels, "save", None, Path(tmp) / f"run{k}.rrd", config
            )
            times.append(time.perf_counter() - t0)
    return times[0], times[1:]


def _stats(values: list[float]) -> str:
    med, low, high = statistics.median(values), min(values), max(values)
    return f"median {med:.3f} s (min {low:.3f}, max {high:.3f})"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    _process_s(True)  # warm the numba cache and the OS file cache
    plain, saved = [], []
    for _ in range(args.repeat):
        plain.append(_process_s(False))
        saved.append(_process_s(True))
    first, warm = _in_process(args.repeat)
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    print(f"simulate transition, whole process ({args.repeat} each, alternating; load {load}):")
    for k, what in enumerate(("wall", "CPU (user + system)")):
        without, with_ = [p[k] for p in plain], [p[k] for p in saved]
        added = statistics.median(with_) - statistics.median(without)
        least = min(with_) - min(without)
        print(f"  {what}:")
        print(f"    without --rerun:      {_stats(without)}")
        print(f"    with --rerun save:    {_stats(with_)}")
        print(
            f"    added:                {added:+.3f} s (medians), {least:+.3f} s (minima); "
            f"issue 19 budget {ISSUE_BUDGET_S:.2f} s"
        )
    print("stream_to_rerun in process (the flown run, .rrd written):")
    print(f"  first call:             {first:.3f} s (rerun import, first lift evaluation)")
    print(f"  warm calls:             {_stats(warm)}")


if __name__ == "__main__":
    main()
