"""The start-up and engine benchmarks of two checkouts, interleaved in one run.

    python scripts/compare_checkouts.py OLD_DIR NEW_DIR [--rounds 3]

Each round runs ``benchmarks/bench_startup.py --no-imports`` and ``benchmarks/bench_engine.py``
of OLD, then of NEW (each from its own folder, on its own ``PYTHONPATH`` and compile cache
``DIR/.cache`` when it has one), so that a burst of load on this shared machine falls on
both alike. Every figure the two print is collected by its label; the medians over the
rounds and their ratio NEW / OLD are printed (issue 26: within 5 %).
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

#: (label, pattern of a figure in seconds or milliseconds, scale to ms)
FIGURES = (
    ("engine call, median [ms]", r"engine call only: ([\d.]+) ms", 1.0),
    ("engine call, CPU min [ms]", r"process CPU time, min of \d+: engine ([\d.]+) ms", 1.0),
    ("S.run one 60 s transition [ms]", r"S\.run: ([\d.]+) ms", 1.0),
    ("100 transitions, per run [ms]", r"= ([\d.]+) ms per run", 1.0),
    ("tilt-rate sweep [ms]", r"one engine call: (\d+) ms", 1.0),
    ("helicopter step batch [ms]", r"helicopter step batch \(2 runs x 120 s\): ([\d.]+) ms", 1.0),
)
STARTUP = re.compile(r"^  (\S.*?)\s+([\d.]+) s \(([\d.]+)\)\s+CPU ([\d.]+) s", re.M)


def _env(checkout: Path) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(checkout))
    if (checkout / ".cache").is_dir():
        env["XDG_CACHE_HOME"] = str(checkout / ".cache")
    return env


def _run(checkout: Path, script: str, *args: str) -> str:
    proc = subprocess.run(
        [sys.executable, script, *args],
        cwd=checkout,
        env=_env(checkout),
        capture_output=True,
        text=True,
        check=True,
    )
    return proc.stdout


def one_round(checkout: Path, into: dict[str, list[float]]) -> None:
    out = _run(checkout, "benchmarks/bench_startup.py", "--no-imports", "--repeat", "3")
    for label, wall, _wall_min, cpu in STARTUP.findall(out):
        into[f"start-up {label} wall median [ms]"].append(float(wall) * 1e3)
        into[f"start-up {label} CPU median [ms]"].append(float(cpu) * 1e3)
    out = _run(checkout, "benchmarks/bench_engine.py")
    for label, pattern, scale in FIGURES:
        found = re.search(pattern, out)
        if found:
            into[label].append(float(found.group(1)) * scale)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("old", type=Path)
    parser.add_argument("new", type=Path)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    figures: dict[Path, dict[str, list[float]]] = {args.old: defaultdict(list)}
    figures[args.new] = defaultdict(list)
    for k in range(args.rounds):
        for checkout in (args.old, args.new):
            print(f"round {k + 1}: {checkout}", file=sys.stderr, flush=True)
            one_round(checkout, figures[checkout])
    load = os.getloadavg()[0]
    print(f"{args.rounds} rounds, interleaved; load average (1 min) at the end {load:.2f}")
    print(f"  {'figure':52s} {'old':>9s} {'new':>9s}  new/old")
    for label, old in figures[args.old].items():
        new = figures[args.new].get(label)
        if not new:
            continue
        a, b = statistics.median(old), statistics.median(new)
        print(f"  {label:52s} {a:9.2f} {b:9.2f}  {b / a:6.3f}")


if __name__ == "__main__":
    main()
