"""Where the engine's time goes, per compiled function: prints a table (not a test).

    python benchmarks/profile_engine.py                  # the 60 s conversion
    python benchmarks/profile_engine.py --dryden         # 8 moderate-Dryden conversions
    python benchmarks/profile_engine.py --seconds 10 --top 30

Numba's JIT code has no symbols a sampling profiler can name, but the ahead-of-time
engine (:mod:`tiltcli.sim.aot`) is an ordinary shared library: every function that is not
inlined keeps its name in it. This flies that engine for ``--seconds`` under Linux
``perf record`` and prints each function's share of the samples, tiltcli's by module
and name (``fused.rk4_step_shared``), the maths library's as ``libm: exp``. A
function inlined into its caller (``hot(inline=True)``) is counted in the caller.

Needs ``perf`` (``apt-get install linux-perf``) and a built ahead-of-time engine (any
single flight builds it).
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FLY = """
import sys, time
import numpy as np
from tiltcli.config import load
from tiltcli.sim import aot, campaign as C, scenarios as S, summary as SM
seconds, dryden = float(sys.argv[1]), sys.argv[2] == "1"
config, scenario = load(scenario="transition", overrides=["scenario.duration_s=60.0"])
if dryden:
    kind = C.Disturbance(kind="dryden", severity="moderate")
    spec = C.make_spec(config, scenario, kind, seed=1, n_runs=8)
    camp = C.prepare(spec)
    batch = S.transition_batch(config, scenario, n_runs=8)
    C.disturb(spec, batch, camp.config, np.arange(8))
    corr = SM.corridor_arrays(camp.limits)
else:
    batch = S.build_batch(config, scenario)
    corr = SM.corridor_arrays(None)
inputs, sched = batch.inputs(), S.law_schedule(config, batch)
rec = S.new_recording(batch)
aot.fly(inputs, sched, corr, rec)
if "numba" in sys.modules:
    sys.exit("the ahead-of-time engine is not in use (TILTCLI_AOT=0, or its build failed)")
t0, n = time.perf_counter(), 0
while time.perf_counter() - t0 < seconds:
    aot.fly(inputs, sched, corr, S.new_recording(batch, 1, rec.out))
    n += 1
runs = n * inputs.x0.shape[0]
print(f"{runs} runs in {time.perf_counter() - t0:.2f} s: "
      f"{(time.perf_counter() - t0) / runs * 1e3:.2f} ms per 60 s run", file=sys.stderr)
"""


def _short(symbol: str, dso: str) -> str:
    """``tiltcli::physics::fused::rk4_step_shared[abi:...]`` -> ``fused.rk4_step_shared``;
    numba's mangled ``_ZN7tiltcli3sim4step7fly_run...`` -> ``step.fly_run``."""
    symbol = symbol.split()[0]  # perf's IPC columns follow the name
    if "tiltcli::" in symbol:
        parts = symbol.split("[", 1)[0].split("::")
        return ".".join(parts[-2:])
    mangled = re.match(r"_ZN7tiltcli((?:\d+\w+?)+?)B\d", symbol)
    if mangled:
        names, rest = [], mangled.group(1)
        while rest and rest[0].isdigit():
            length = int(re.match(r"\d+", rest).group())  # type: ignore[union-attr]
            digits = len(str(length))
            names.append(rest[digits : digits + length])
            rest = rest[digits + length :]
        return ".".join(names[-2:])
    if dso.startswith("libm"):
        name = symbol.split("@", 1)[0].replace("__ieee754_", "").lstrip("_")
        return "libm: " + (name.removesuffix("_fma") or "call stubs")
    if dso.startswith("tiltcli_engine_"):
        return "engine: " + symbol  # the library's call stubs (exp@plt, ...)
    return f"{dso.split('.so', 1)[0]}: {symbol}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=6.0)
    parser.add_argument("--top", type=int, default=20)
    parser.add_argument("--dryden", action="store_true", help="8 moderate-Dryden runs")
    args = parser.parse_args()
    if shutil.which("perf") is None:
        print("error: perf is not installed (apt-get install linux-perf)", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "perf.data"
        fly = [sys.executable, "-c", FLY, str(args.seconds), "1" if args.dryden else "0"]
        subprocess.run([sys.executable, "-c", FLY, "0.1", fly[-1]], check=True)  # build
        t0 = time.perf_counter()
        subprocess.run(["perf", "record", "-q", "-o", str(data), *fly], check=True)
        print(f"perf record: {time.perf_counter() - t0:.1f} s")
        options = ["--no-children", "--sort", "dso,symbol", "-g", "none", "--stdio"]
        report = subprocess.run(
            ["perf", "report", "-i", str(data), *options],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    shares: dict[str, float] = {}
    for line in report.splitlines():
        m = re.match(r"\s*([\d.]+)%\s+(\S+)\s+\[\.\]\s+(.+?)\s*$", line)
        if m:
            name = _short(m.group(3), m.group(2))
            shares[name] = shares.get(name, 0.0) + float(m.group(1))
    engine = sum(v for k, v in shares.items() if ":" not in k or k.startswith(("libm", "engine")))
    print(f"{'function':44s} {'% of samples':>12s}")
    for name, share in sorted(shares.items(), key=lambda kv: -kv[1])[: args.top]:
        print(f"{name[:44]:44s} {share:12.2f}")
    libm = sum(v for k, v in shares.items() if k.startswith("libm"))
    print(f"engine (tiltcli functions and libm): {engine:.1f} % of samples; libm {libm:.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
