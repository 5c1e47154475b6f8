"""Whole-process start-up benchmark: prints its figures (not a test).

    python benchmarks/bench_startup.py [--repeat 5] [--no-imports] [--only LABEL ...]

Each command runs as a fresh ``python -m tiltcli`` process (what a user pays: the
interpreter, the imports, numba loading its cached engine, the work, the files), once as
a warm-up (it fills the compile and trim caches) and then ``--repeat`` times; the median
and the minimum are printed with the targets of issue #16. Then ``python -X importtime``
of ``simulate transition`` is summarised: the cumulative import time of the heaviest
top-level packages, and of numba's own start-up.

Run it from a checkout (``PYTHONPATH`` = the checkout) or against the installed package;
the environment (``NUMBA_CACHE_DIR``, ``NUMBA_NUM_THREADS``) is passed through, except
``PYTHONDONTWRITEBYTECODE``, which is dropped (an installed package has its ``.pyc``
files; without them every start compiles tiltcli's sources again, 20-60 ms) unless
``--as-is``. Besides the wall time each figure gives the process's CPU time (user +
system), which a loaded machine inflates less. Timings on a shared machine are noisy:
compare figures from the same run.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

#: (label, arguments after ``python -m tiltcli``, target [s]); ``{out}`` is a fresh folder
COMMANDS = (
    ("--help", ["--help"], 0.15),
    ("config show", ["config", "show"], None),
    ("simulate transition", ["simulate", "transition", "--out", "{out}", "--quiet"], 0.5),
    ("corridor", ["corridor", "--out", "{out}"], 0.8),
    ("tune-check", ["tune-check"], 0.8),
)


ENV = dict(os.environ)


def _cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _run(args: list[str], scratch: Path, k: int) -> tuple[float, float]:
    """Wall and CPU time [s] of one ``python -m tiltcli ARGS`` process."""
    out = scratch / f"run{k}"
    argv = [sys.executable, "-m", "tiltcli", *[a.replace("{out}", str(out)) for a in args]]
    c0, t0 = _cpu(), time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True, env=ENV, cwd=scratch)
    dt, dc = time.perf_counter() - t0, _cpu() - c0
    if proc.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(argv)} exited {proc.returncode}:\n{proc.stderr}")
    return dt, dc


def whole_process(repeat: int, only: list[str] | None = None) -> None:
    """Median and minimum wall time, and median CPU time, of each command (after one
    warm-up run); ``only``: the labels to run (all when None)."""
    print(
        f"whole process, python -m tiltcli ..., after a warm-up, {repeat} runs: "
        "wall median (min), CPU median (min)"
    )
    with tempfile.TemporaryDirectory(prefix="tiltcli-bench-") as tmp:
        scratch = Path(tmp)
        k = 0
        for label, args, target in COMMANDS:
            if only and label.lstrip("-") not in {o.lstrip("-") for o in only}:
                continue
            _run(args, scratch, k)
            k += 1
            runs = []
            for _ in range(repeat):
                runs.append(_run(args, scratch, k))
                k += 1
            wall = [w for w, _ in runs]
            cpu = statistics.median(c for _, c in runs)
            goal = "" if target is None else f"  (target <= {target:.2f} s)"
            print(
                f"  {label:22s} {statistics.median(wall):6.3f} s ({min(wall):.3f})  "
                f"CPU {cpu:.3f} s ({min(c for _, c in runs):.3f}){goal}"
            )


def notice_latency(repeat: int) -> None:
    """Seconds from process start to the compile notice on stderr, with an empty compile
    cache each time (issue 13.4's figure: within 1 s; moved here from a timed test)."""
    times = []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory(prefix="tiltcli-bench-") as tmp:
            env = {k: v for k, v in ENV.items() if k != "NUMBA_CACHE_DIR"}
            env["XDG_CACHE_HOME"] = str(Path(tmp) / "fresh")
            argv = [sys.executable, "-m", "tiltcli", "simulate", "transition"]
            t0 = time.perf_counter()
            proc = subprocess.Popen(
                [*argv, "--out", str(Path(tmp) / "r")],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
                env=env,
            )
            assert proc.stderr is not None
            first = proc.stderr.readline()
            times.append(time.perf_counter() - t0)
            proc.kill()
            proc.communicate()
            if "compiling the flight engine once" not in first:
                raise SystemExit(f"the first stderr line is not the notice: {first!r}")
    print(
        f"compile notice after start, empty cache, {repeat} runs: median "
        f"{statistics.median(times):.3f} s (min {min(times):.3f}; target <= 1 s)"
    )


def import_breakdown(top: int = 14) -> None:
    """Cumulative import time of the heaviest modules of ``simulate transition``."""
    with tempfile.TemporaryDirectory(prefix="tiltcli-bench-") as tmp:
        argv = [sys.executable, "-X", "importtime", "-m", "tiltcli", "simulate", "transition"]
        argv += ["--out", str(Path(tmp) / "run"), "--quiet"]
        proc = subprocess.run(argv, capture_output=True, text=True, env=ENV, cwd=tmp)
    cumulative: dict[str, int] = defaultdict(int)
    pattern = re.compile(r"import time:\s+(\d+) \|\s+(\d+) \|( *)(\S+)")
    for line in proc.stderr.splitlines():
        m = pattern.match(line)
        if m is None:
            continue
        name = m.group(4)
        depth = (len(m.group(3)) - 1) // 2
        # a module imported first at depth <= 1 under the command: count it once
        if depth <= 1 or name.startswith("tiltcli"):
            cumulative[name] = max(cumulative[name], int(m.group(2)))
    wanted = [
        n for n in cumulative if "." not in n or n.startswith("tiltcli.") or n.startswith("scipy.")
    ]
    rows = sorted(wanted, key=lambda n: cumulative[n], reverse=True)[:top]
    print("imports of simulate transition (python -X importtime, cumulative, one run):")
    for name in rows:
        print(f"  {name:40s} {cumulative[name] / 1e6:6.3f} s")
    has_scipy = any(n == "scipy.optimize" for n in cumulative)
    print(f"  scipy.optimize imported: {'yes' if has_scipy else 'no'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--no-imports", action="store_true", help="skip the import breakdown")
    parser.add_argument(
        "--as-is", action="store_true", help="keep PYTHONDONTWRITEBYTECODE if it is set"
    )
    parser.add_argument(
        "--only",
        nargs="+",
        metavar="LABEL",
        help="run only these commands (labels as printed, '--help' as 'help': help, corridor, "
        "tune-check, ...)",
    )
    args = parser.parse_args()
    if not args.as_is:
        ENV.pop("PYTHONDONTWRITEBYTECODE", None)
    print(
        "bytecode (.pyc) written: "
        f"{'no (PYTHONDONTWRITEBYTECODE)' if 'PYTHONDONTWRITEBYTECODE' in ENV else 'yes'}"
    )
    try:
        load = os.getloadavg()[0]
        print(f"load average (1 min) at start: {load:.2f} on {os.cpu_count()} cores")
    except OSError:
        pass
    whole_process(args.repeat, args.only)
    if not args.only:
        notice_latency(args.repeat)
    if not args.no_imports:
        import_breakdown()


if __name__ == "__main__":
    main()
