"""``tiltcli optimize`` benchmark: solve times and the mesh-refinement check (not a test).

    python benchmarks/bench_optimize.py [--repeats 3] [--back] [--back-intervals 160]
        [--variants]

Prints, for the forward problem at the shipped limits on the default mesh (60 intervals,
Radau degree 3): the solve time (IPOPT's, warm-started from the closed-loop run of the
same config; median of ``--repeats``), its iterations, the bound and the bound on the
mesh refined 1.5x, warm-started from the same closed-loop run (target: the change under
0.1 %, the solve under 30 s on this 2-core machine). Wall and CPU time both: on a shared
machine the wall time moves with the others' load. With ``--back`` the same for the back
problem (one solve and its refinement; target under 120 s). With ``--variants`` the three
back variants of issue 28 (physical limits only; ride limits; corridor and ride
limits), each solved on ``--back-intervals`` and refined, re-flown and checked: the
bounds to four significant figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import time

from tiltcli.app import optimize as AO
from tiltcli.config import load
from tiltcli.optimal import guess as OG
from tiltcli.optimal import problem as OP


def _solve(cfg, direction, lim, mesh, guess):
    """(solution, wall [s], CPU of this process [s]): on a shared machine the CPU time
    is the figure that does not move with the others' load."""
    t0, c0 = time.perf_counter(), time.process_time()
    sol = OP.solve(OP.Problem(cfg, direction, lim, mesh), guess)
    return sol, time.perf_counter() - t0, time.process_time() - c0


def _timed(cfg, direction: str, mesh: OP.Mesh, repeats: int) -> None:
    lim = OP.Limits.defaults(cfg, direction)
    t0 = time.perf_counter()
    guess = OG.closed_loop_guess(cfg, direction, 3.0)
    t_guess = time.perf_counter() - t0
    runs = [_solve(cfg, direction, lim, mesh, guess) for _ in range(repeats)]
    sol = runs[0][0]
    times = [s.solve_time_s for s, _, _ in runs]
    walls = [w for _, w, _ in runs]
    cpus = [c for _, _, c in runs]
    print(
        f"{direction}: bound {sol.bound_s:.4f} s ({sol.status}), {sol.iterations} iterations; "
        f"IPOPT solve median {statistics.median(times):.1f} s wall of {repeats} "
        f"(min {min(times):.1f}, max {max(times):.1f}); with transcription "
        f"{statistics.median(walls):.1f} s wall, {statistics.median(cpus):.1f} s CPU; "
        f"closed-loop guess {t_guess:.2f} s; load average {os.getloadavg()[0]:.1f} on "
        f"{os.cpu_count()} cores"
    )
    fine = mesh.refined(AO.REFINE_FACTOR)
    ref, wall, cpu = _solve(cfg, direction, lim, fine, guess)
    change = abs(ref.bound_s - sol.bound_s) / sol.bound_s
    print(
        f"  refined to {fine.intervals} intervals: {ref.bound_s:.4f} s ({ref.status}, "
        f"{ref.iterations} iterations, {wall:.1f} s wall, {cpu:.1f} s CPU): change "
        f"{100 * change:.4f} % "
        f"({'within' if change < AO.REFINE_TOLERANCE else 'OVER'} the 0.1 %)"
    )


def _variants(cfg, intervals: int) -> None:
    base = OP.Limits.defaults(cfg, "back")
    variants = {
        "physical limits only": dataclasses.replace(base, corridor=False),
        "ride limits (5 deg/s, 0.3 g)": dataclasses.replace(base, corridor=False).with_ride(),
        "corridor and ride limits": base.with_ride(),
    }
    for name, lim in variants.items():
        res = AO.optimize(cfg, "back", lim, OP.Mesh(intervals=intervals))
        change = res.refinement_change
        rf = res.reflight
        print(
            f"back, {name}: bound {res.bound_s:.4g} s ({res.solution.status}, "
            f"{res.solution.iterations} it, {res.solution.solve_time_s:.0f} s); refined "
            f"{'-' if res.refined is None else f'{res.refined.bound_s:.4g}'} s "
            f"({'-' if change is None else f'{100 * change:.3g} %'}); re-flown "
            f"{'-' if rf is None else rf.flown_time_s} s, "
            f"{'all checks hold' if rf is not None and rf.ok else 'FAILS'}"
        )
        print(f"  binding: {res.binding_text()}")
        for line in res.problems():
            print(f"  problem: {line}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--back", action="store_true")
    ap.add_argument("--back-intervals", type=int, default=160)
    ap.add_argument("--variants", action="store_true")
    args = ap.parse_args()
    cfg = load(None)[0]
    _timed(cfg, "forward", OP.Mesh.default("forward"), args.repeats)
    if args.back:
        _timed(cfg, "back", OP.Mesh(intervals=args.back_intervals), 1)
    if args.variants:
        _variants(cfg, args.back_intervals)


if __name__ == "__main__":
    main()
