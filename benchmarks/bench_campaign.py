"""Campaign benchmark: prints its figures (not a test).

    python benchmarks/bench_campaign.py            # everything
    BENCH_DASK_ONLY=1 python benchmarks/bench_campaign.py  # Dask 1 vs 2 workers only

1000 moderate-Dryden conversions of 60 s without estimator (wall time, all cores), and
one conversion with the UKF in the loop.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np
from _timing import median_s

from tiltcli.config import load
from tiltcli.sim import campaign as C
from tiltcli.sim.flight import fly


def main() -> None:
    config, scenario = load(scenario="transition", overrides=["scenario.duration_s=60.0"])
    spec = C.make_spec(
        config, scenario, C.Disturbance(kind="dryden", severity="moderate"), seed=1, n_runs=1000
    )
    warm = C.make_spec(
        config, scenario, C.Disturbance(kind="dryden", severity="moderate"), seed=1, n_runs=4
    )
    C.run_local(warm, 4, os.cpu_count() or 1)  # compile / load caches, corridor, trim
    cores = os.cpu_count() or 1
    t_campaign = median_s(lambda: C.run_local(spec, 100, cores), repeat=3)
    print(
        f"1000 Dryden conversions x 60 s on {cores} cores: {t_campaign:.2f} s wall, median of 3 "
        f"({t_campaign:.2f} ms per run; target < 3 s)"
    )
    from tiltcli.sim import scenarios as S

    batch = S.transition_batch(config, scenario, n_runs=1000)
    t_bare = median_s(lambda: S.run(config, batch, record_every=6001), repeat=3)
    t_rec = median_s(lambda: S.run(config, batch, record_every=1), repeat=3)
    print(
        f"  of which the engine: 1000 undisturbed conversions in one call {t_bare:.2f} s "
        f"(recording all 6001 x 22 values of every run: {t_rec:.2f} s)"
    )
    camp = C.prepare(spec)
    t_wind = median_s(
        lambda: [
            C.disturb(spec, dataclasses.replace(camp.base), camp.config, np.arange(i, i + 100))
            for i in range(0, 1000, 100)
        ],
        repeat=3,
    )
    print(f"  Dryden noise for 1000 runs: {t_wind:.2f} s (two threads)")
    t_ukf = median_s(lambda: fly(config, scenario, "ukf", 0), repeat=3)
    print(f"one 60 s conversion with the UKF in the loop: {t_ukf:.2f} s (target < 2 s)")


def dask_workers(n_runs: int = 2000, chunk: int = 100, repeat: int = 2) -> None:
    """A 2000-run moderate-Dryden campaign on a Dask LocalCluster of 1 and of 2 workers,
    each worker's numba held to one thread (:func:`tiltcli.sim.campaign.local_cluster`),
    against the same campaign in-process on one thread; the per-task overhead is the
    1-worker time less the in-process one, over the tasks. Min of ``repeat``."""
    import time

    import numba

    config, scenario = load(scenario="transition", overrides=["scenario.duration_s=60.0"])
    dist = C.Disturbance(kind="dryden", severity="moderate")
    spec = C.make_spec(config, scenario, dist, seed=1, n_runs=n_runs)
    warm = C.make_spec(config, scenario, dist, seed=1, n_runs=8)

    def best(fn) -> float:
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return min(times)

    previous = numba.get_num_threads()
    numba.set_num_threads(1)
    C.run_local(warm, 4, 1)
    t_local = best(lambda: C.run_local(spec, chunk, 1))
    numba.set_num_threads(previous)
    times = {}
    rows = {}
    for workers in (1, 2):
        with C.local_cluster(workers, dashboard_address=None) as cluster:
            address = cluster.scheduler_address
            C.run_dask(warm, 1, address)  # every worker loads the compiled engine once
            times[workers] = best(
                lambda a=address, w=workers: rows.__setitem__(w, C.run_dask(spec, chunk, a))
            )
    tasks = -(-n_runs // chunk)
    same = rows[1] == rows[2]
    print(
        f"Dask LocalCluster, {n_runs} moderate-Dryden conversions, {tasks} tasks of {chunk} "
        f"runs, NUMBA_NUM_THREADS=1 per worker (min of {repeat}; noisy shared machine):"
    )
    print(f"  in-process, 1 thread: {t_local:.2f} s")
    print(
        f"  1 worker: {times[1]:.2f} s; 2 workers: {times[2]:.2f} s -> {times[1] / times[2]:.2f}x"
    )
    print(
        f"  per-task overhead (1 worker less in-process, per task): "
        f"{1000 * (times[1] - t_local) / tasks:.0f} ms; rows identical 1 vs 2 workers: {same}"
    )


if __name__ == "__main__" and os.environ.get("BENCH_DASK_ONLY"):
    dask_workers()
elif __name__ == "__main__":
    main()
    dask_workers()
