"""How soon long commands stop after SIGINT (Ctrl-C) or SIGTERM (issue 31).

Each command is started from the worktree (``python3 -m tiltcli``), given each of ``--waits``
seconds to get into its long work, then sent the signal; the latency is the time from the
signal to the process's exit. Prints one row per command and signal: the exit code, the
median and the largest latency over the waits and ``--repeat`` tries, and what the
command left in its output folder.

    PYTHONPATH=. python3 benchmarks/interrupt_latency.py [--waits 6,12] [--repeat 1]
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

COMMANDS = {
    "gust --runs 4000": ["gust", "--turbulence", "light", "--runs", "4000", "--no-plot"],
    "gust ekf --runs 400": [
        "gust",
        "--turbulence",
        "light",
        "--runs",
        "400",
        "--estimator",
        "ekf",
        "--no-plot",
    ],
    "sweep --runs 1500": ["sweep", "tilt-rate", "--runs", "1500"],
    "fault --map --every 0.05": ["fault", "--map", "--every", "0.05"],
    "fault --map turbulence": ["fault", "--map", "--turbulence", "light", "--runs", "50"],
    "corridor 1e6 cells": [
        "corridor",
        "--set",
        "corridor.speed_points=10000",
        "--set",
        "corridor.tilt_points=100",
    ],
    "simulate 20000 s": ["simulate", "transition", "--set", "scenario.duration_s=20000"],
}


def one(argv: list[str], sig: int, wait_s: float) -> tuple[int, float, str]:
    """(exit code, seconds from the signal to the exit, what is left in the output folder)."""
    work = Path(tempfile.mkdtemp(prefix="latency-"))
    out = work / "out"
    env = {**os.environ, "COLUMNS": "200"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "tiltcli", *argv, "--out", str(out), "--quiet"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    time.sleep(wait_s)
    if proc.poll() is not None:
        shutil.rmtree(work)
        return proc.returncode, float("nan"), "finished before the signal"
    sent = time.perf_counter()
    proc.send_signal(sig)
    try:
        code = proc.wait(timeout=300)
    except subprocess.TimeoutExpired:
        proc.kill()
        code = proc.wait()
    latency = time.perf_counter() - sent
    left = sorted(p.name for p in work.iterdir())
    inner = sorted(p.name for p in out.iterdir()) if out.is_dir() else []
    shutil.rmtree(work)
    what = ", ".join(left) + (f" ({len(inner)} files)" if inner else "")
    return code, latency, what or "nothing"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--waits", default="6,12")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--only", default=None)
    args = ap.parse_args()
    print(f"{'command':28s} {'signal':7s} {'exit':>4s} {'latency s (median)':>19s}  max   left")
    for name, argv in COMMANDS.items():
        if args.only and args.only not in name:
            continue
        for sig in (signal.SIGINT, signal.SIGTERM):
            waits = [float(w) for w in args.waits.split(",")]
            got = [one(argv, sig, w) for w in waits for _ in range(args.repeat)]
            got = [g for g in got if g[1] == g[1]] or got  # NaN: finished before the signal
            lat = [g[1] for g in got]
            print(
                f"{name:28s} {sig.name:7s} {got[-1][0]:4d} {statistics.median(lat):19.2f} "
                f"{max(lat):5.2f}  {got[-1][2]}",
                flush=True,
            )


if __name__ == "__main__":
    main()
