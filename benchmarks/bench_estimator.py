"""Estimator-in-the-loop benchmark: prints its figures (not a test).

    PYTHONPATH=. python benchmarks/bench_estimator.py [--campaign-runs 200]
        [--skip-filterpy-campaign] [--compiled-only] [--skip-per-step]

(run from the worktree root with ``PYTHONPATH=.``: the script's own folder comes first on
``sys.path``, so without it an installed tiltcli is what is timed)

1. One 60 s conversion with the UKF and with the EKF between the sensors and the
   controller, both backends (``compiled``: numba filters in the compiled loop, one
   thread; ``filterpy``: the reference), against the compiled truth-feedback engine: the
   per-control-sample cost of the whole loop and of the filter alone (predict + update,
   all 7 channels fresh). Targets: compiled UKF <= 30 us per sample; <= 20 us for the
   filter alone with the monitoring on (issue 30: NIS per channel and joint, the gate, the
   CUSUM, the vertical wind's freeze test; the NEES is in the loop's figure). The compiled
   filters are timed twice in one run: as they fly (monitoring on) and with the gate,
   CUSUM and freeze switched off (``gate_nis = fault_cusum_h = inf``,
   ``wind_freeze_sigmas = 0``, ``parity_checks = False``; the NIS is still computed), for the ratio.
2. A moderate-Dryden UKF campaign (default 200 runs, 60 s conversions) on 2 cores:
   compiled (the runs as batches of the compiled loop on 2 numba threads, as
   ``campaign.estimated_row(camp, indices)``) against filterpy (chunks on 2 worker
   processes, as ``campaign.run_local`` flies estimator campaigns). Target <= 10 s
   compiled. The statistics of both with their 95 % confidence intervals, and the largest
   per-run difference (the same runs, so they agree to round-off).

Compilation and imports are excluded (a warm-up run); figures are medians (the machine is
shared: the load average is printed with them).
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor

import numba
import numpy as np
from _timing import median_s
from numba import njit

from tiltcli.config import load
from tiltcli.estimation import compiled as EC
from tiltcli.estimation import default_suite, ideal, make_estimator
from tiltcli.physics import params as P
from tiltcli.sim import campaign as C
from tiltcli.sim import scenarios as S
from tiltcli.sim.estimated import run_with_estimator
from tiltcli.sim.metrics import transition_metrics

STATS = ("max_altitude_deviation_m", "max_pitch_deviation_deg", "rmse_altitude_m")


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min) on {os.cpu_count()} cores"


@njit(cache=True)
def _compiled_cycles(model, p, x0, controls, z, reps):  # type: ignore[no-untyped-def]
    """``reps`` predict + update cycles of one compiled filter (all channels fresh)."""
    fw = EC.new_filter_work(model.p0.shape[0])
    EC.start_filter(fw, model, x0)
    fresh = np.ones(z.shape[0], dtype=np.bool_)
    for _ in range(reps):
        EC.predict(fw, model, 0, p, controls)
        for c in range(z.shape[0]):
            fw.held[c] = z[c]
        EC.update(fw, model, fresh, p)
    return fw.x[0]


def per_step(config, batch, backends=("filterpy", "compiled")) -> None:  # type: ignore[no-untyped-def]
    """Part 1: one conversion, both backends, both filters."""
    numba.set_num_threads(1)
    n = batch.n_steps + 1
    t_truth = median_s(lambda: S.run(config, batch), repeat=7)
    print(f"truth feedback (numba engine): {t_truth * 1e3:.2f} ms for {n} control samples")
    p = P.pack(config)
    x0 = batch.x0[0]
    controls = np.zeros(P.N_INPUT)
    controls[P.F1] = controls[P.F2] = config.aircraft.weight_n / 3.0
    controls[P.TAU_CMD] = x0[P.TAU]
    z = ideal(x0)
    reps = 2000
    for kind in ("ukf", "ekf"):
        for backend in backends:

            def fly(k: str = kind, b: str = backend) -> object:
                return run_with_estimator(config, batch, k, default_suite(), 1, backend=b)

            t_loop = median_s(fly, repeat=3 if backend == "filterpy" else 7)
            result, (est,) = fly()  # type: ignore[misc]
            m = transition_metrics(result.table(0))
            if backend == "filterpy":
                est_f = make_estimator(kind, p, 1.0 / config.control.rate_hz, default_suite(), x0)

                def cycle(e=est_f) -> None:  # type: ignore[no-untyped-def]
                    for _ in range(reps):
                        e.predict(controls)
                        e.update(z)

            else:
                model = EC.filter_model(kind, p[None, :], default_suite())
                bare = EC.filter_model(
                    kind,
                    p[None, :],
                    default_suite(),
                    gate_nis=math.inf,
                    fault_cusum_h=math.inf,
                    wind_freeze_sigmas=0.0,
                    parity_checks=False,
                )

                def cycle(mo=model) -> None:  # type: ignore[no-untyped-def]
                    _compiled_cycles(mo, p, x0, controls, z, reps)

                def cycle_bare(mo=bare) -> None:  # type: ignore[no-untyped-def]
                    _compiled_cycles(mo, p, x0, controls, z, reps)

                t_bare = median_s(cycle_bare, repeat=5) / reps

            t_filter = median_s(cycle, repeat=5) / reps
            print(
                f"{kind.upper()} {backend:>8}: {t_loop:.3f} s per 60 s conversion, "
                f"{t_loop / n * 1e6:6.1f} us per control sample; filter alone "
                f"{t_filter * 1e6:6.1f} us; status {'ok' if result.ok(0) else result.reason(0)}, "
                f"altitude dev {m['max_altitude_deviation_m']:.4f} m, RMSE altitude "
                f"{est.rmse['rmse_altitude_m']:.4f} m"
            )
            if backend == "compiled":
                print(
                    f"    {kind.upper()} compiled filter alone, monitoring on "
                    f"{t_filter * 1e6:.1f} us"
                    f" (target <= 20 us), gate/CUSUM/freeze off {t_bare * 1e6:.1f} us: "
                    f"ratio {t_filter / t_bare:.2f}"
                )
    print(f"    ({_load()})")


def loop_breakdown(config, batch, kind: str = "ukf") -> None:  # type: ignore[no-untyped-def]
    """Where the compiled loop's time per control sample goes, in one run: the whole
    ``run_with_estimator`` call, and apart its Python set-up (the sensor noise drawn and the
    fresh schedule), the compiled batch alone, and the summary (RMSE, the chi-square
    bounds and the consistency metrics); the truth-fed engine for scale."""
    from tiltcli.estimation import filters as FL
    from tiltcli.sim import estimated as ES
    from tiltcli.sim import estimator_engine as EE
    from tiltcli.sim import summary as SM

    numba.set_num_threads(1)
    n = batch.n_steps + 1
    suite, seeds = default_suite(), [[1, 0]]
    opts = {"estimate_wind": config.estimation.estimate_wind}
    run = batch.inputs()
    sched, corr = S.law_schedule(config, batch), SM.corridor_arrays(None)
    model = EC.filter_model(kind, run.params, suite, **opts)

    def whole() -> object:
        return run_with_estimator(config, batch, kind, suite, 1, noise_seeds=seeds)

    def setup() -> object:
        return ES.sensor_inputs(run, suite, seeds, batch.n_steps)

    sens = setup()

    def compiled() -> None:
        rec = S.new_recording(batch, 1)
        EE.run_estimated_batch(run, sched, corr, rec, model, sens, EE.new_logs(1, batch.n_steps))

    rec = S.new_recording(batch, 1)
    logs = EE.new_logs(1, batch.n_steps)
    EE.run_estimated_batch(run, sched, corr, rec, model, sens, logs)
    last = int(logs.last[0]) + 1
    fresh = np.broadcast_to(sens.fresh, sens.noise.shape)[0, :last]
    monitor = (logs.nis[0, :last], logs.nees[0, :last], logs.isolated[0], logs.gated[0])

    def summary() -> object:
        return ES._summarise(
            kind, logs.truth[0, :last], logs.est[0, :last], logs.air[0, :last],
            logs.z[0, :last], fresh, 1, logs.wind[0, :last], logs.sd[0, :last], monitor, 0.01,
        )  # fmt: skip

    parts = {
        "whole run_with_estimator": median_s(whole, repeat=7),
        "  sensor noise + fresh schedule (Python)": median_s(setup, repeat=7),
        "  compiled batch (sensors, filter, NEES, logs, step)": median_s(compiled, repeat=7),
        "  summary (RMSE, chi-square bounds, consistency)": median_s(summary, repeat=7),
        "truth-fed engine (for scale)": median_s(lambda: S.run(config, batch), repeat=7),
    }
    print(f"{kind.upper()} loop breakdown, one run, {n} control samples, 1 thread "
          f"({FL.N_BASE + 2 * opts['estimate_wind']} filter states):")  # fmt: skip
    for name, t in parts.items():
        print(f"    {name:<55} {t * 1e3:8.2f} ms  {t / n * 1e6:6.1f} us per sample")
    print(f"    ({_load()})")


def _filterpy_rows(camp: C.Campaign, part: list[int]) -> list[dict]:
    """A chunk of the campaign through filterpy, run after run (in a worker process)."""
    return C.estimated_row(camp, part, backend="filterpy")


def _filterpy_campaign(camp: C.Campaign, n_runs: int, workers: int = 2) -> tuple[float, list]:
    """The filterpy campaign on ``workers`` spawned processes, chunked as run_local does
    (the pool is warmed first: imports and caches are not timed)."""
    per_chunk = max(1, min(50, math.ceil(n_runs / (4 * workers))))
    parts = C.chunks(n_runs, per_chunk)
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        list(pool.map(_filterpy_rows, [camp] * workers, [[0]] * workers))
        t0 = time.perf_counter()
        rows = [r for part in pool.map(_filterpy_rows, [camp] * len(parts), parts) for r in part]
        return time.perf_counter() - t0, rows


def _ci(vals: np.ndarray) -> str:
    half = 1.96 * np.std(vals) / math.sqrt(len(vals))
    return f"{np.mean(vals):.4f} +/- {half:.4f}"


def _compare(compiled: list[dict], reference: list[dict]) -> None:
    """The campaign statistics of both backends, and the largest per-run difference."""
    for key in STATS:
        a = np.array([r[key] for r in compiled], float)
        b = np.array([r[key] for r in reference], float)
        print(f"    {key:>26}: compiled {_ci(a)}, filterpy {_ci(b)} (mean, 95 % CI)")
    for name, rows in (("compiled", compiled), ("filterpy", reference)):
        k = sum(bool(r["exceeds_altitude_limit"]) for r in rows)
        lo, hi = C._wilson(k, len(rows))
        div = sum(r["status"] != "ok" for r in rows)
        print(
            f"    {name}: P(altitude dev > 10 m) {k / len(rows):.3f} [{lo:.3f}, {hi:.3f}], "
            f"diverged {div} of {len(rows)}"
        )
    worst = 0.0
    for a, b in zip(compiled, reference, strict=True):
        for key, v in b.items():
            if isinstance(v, float) and math.isfinite(v) and v != 0.0:
                worst = max(worst, abs(a[key] - v) / abs(v))
    print(f"    largest per-run relative difference of any metric: {worst:.1e}")


def campaign(config, scenario, n_runs: int, with_filterpy: bool) -> None:  # type: ignore[no-untyped-def]
    """Part 2: the moderate-Dryden UKF campaign on 2 cores."""
    spec = C.make_spec(
        config,
        scenario,
        C.Disturbance(kind="dryden", severity="moderate"),
        seed=1,
        n_runs=n_runs,
        estimator="ukf",
    )
    camp = C.prepare(spec)
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    indices = list(range(n_runs))
    compiled = C.estimated_row(camp, indices[:4])  # warm-up
    wall, cpu = [], []
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        compiled = C.estimated_row(camp, indices)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    t_compiled, t_cpu = float(np.median(wall)), float(np.median(cpu))
    threads = numba.get_num_threads()
    print(
        f"{n_runs}-run moderate-Dryden UKF campaign (60 s conversions), compiled on "
        f"{threads} threads: {t_compiled:.2f} s wall, median of 3 (target <= 10 s; {_load()}); "
        f"CPU time {t_cpu:.2f} s, i.e. {t_cpu / threads:.2f} s on {threads} free cores"
    )
    if not with_filterpy:
        return
    t_ref, reference = _filterpy_campaign(camp, n_runs)
    print(f"    filterpy on 2 worker processes: {t_ref:.1f} s wall, once ({_load()})")
    print(f"    speed-up {t_ref / t_compiled:.1f}x")
    _compare(compiled, reference)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--campaign-runs", type=int, default=200)
    parser.add_argument("--skip-filterpy-campaign", action="store_true")
    parser.add_argument("--skip-per-step", action="store_true")
    parser.add_argument("--compiled-only", action="store_true", help="per step: no filterpy")
    args = parser.parse_args()
    config, scenario = load(scenario="transition", overrides=["scenario.duration_s=60.0"])
    assert scenario is not None
    if not args.skip_per_step:
        backends = ("compiled",) if args.compiled_only else ("filterpy", "compiled")
        per_step(config, S.build_batch(config, scenario), backends)
        loop_breakdown(config, S.build_batch(config, scenario))
    if args.campaign_runs <= 0:
        return
    campaign(config, scenario, args.campaign_runs, not args.skip_filterpy_campaign)


if __name__ == "__main__":
    main()
