"""Time of the full ``tiltcli fault --map`` of the shipped aircraft (issue #18 target:
under 10 s on 2 cores), compile excluded (one warm-up map first).

    python benchmarks/bench_faults.py [--repeat N] [--threads T]

Prints each repetition's wall time of the whole map (nominal conversion, the batch of
every unit x failure time x {continue, abort}, decision points, trim table) and of the
batch alone, then the minimum (timings on a shared machine are noisy: quote min-of-N).
"""

from __future__ import annotations

import argparse
import time


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=0, help="numba threads (0: all)")
    args = ap.parse_args()
    import numba

    from tiltcli.config import load
    from tiltcli.sim import faults as F

    if args.threads:
        numba.set_num_threads(args.threads)
    cfg, scn = load(scenario="transition", overrides=["scenario.duration_s=150.0"])
    template = F.Fault("wing-engine", 1.0)
    F.run_map(cfg, scn, template, ["wing-engine"], every_s=5.0)  # compile / warm up
    totals, batches = [], []
    for i in range(args.repeat):
        t0 = time.perf_counter()
        rows, summary = F.run_map(cfg, scn, template, list(F.UNITS))
        F.trim_table(cfg, scn.altitude_m)
        totals.append(time.perf_counter() - t0)
        batches.append(summary["flight_time_s"])
        print(
            f"run {i}: {len(rows)} rows ({summary['runs']} incl. auto), full map "
            f"{totals[-1]:.2f} s, batch {batches[-1]:.2f} s, threads {numba.get_num_threads()}"
        )
    print(f"min of {args.repeat}: full map {min(totals):.2f} s, batch {min(batches):.2f} s")


if __name__ == "__main__":
    main()
