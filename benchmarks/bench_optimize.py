"""``tiltcli optimize`` benchmark: solve times and the mesh-refinement check (not a test).

    python benchmarks/bench_optimize.py [--repeats 3] [--back] [--back-repeats 3]
        [--back-intervals 160] [--variants [physical ride corridor-ride]]
        [--weights W ...] [--thrust-rate-per-s R] [--figures docs/img] [--no-forward]
        [--command N]

Prints, for the forward problem at the shipped limits on the default mesh (60 intervals,
Radau degree 3): the solve time (IPOPT's, warm-started from the closed-loop run of the
same config; median of ``--repeats``), its iterations, the bound and the bound on the
mesh refined 1.5x, warm-started from the same closed-loop run (target: the change under
0.1 %, the solve under 30 s on this 2-core machine). Wall and CPU time both: on a shared
machine the wall time moves with the others' load. With ``--back`` the same for the back
problem (``--back-repeats`` solves and one refinement; target under 120 s). With
``--variants`` the three back variants of issue 28 (physical limits only; ride limits;
corridor and ride limits), each solved on ``--back-intervals`` and on meshes 1.5x and
2.25x finer, each re-flown and checked: the mesh table, the bounds to four significant
figures, and with ``--figures DIR`` each variant's mesh-refinement figure (``--weights``
a continuation in the regularisation weight, ``--thrust-rate-per-s`` each thrust's rate
limited). With ``--command N`` the whole default ``tiltcli optimize`` command N times:
its CPU time beside the solve's (measured 2026-12-25, one session: 38.6 s of CPU before
the re-flight stopped importing numba and the duration's column was split, 26.1 s after,
medians of 3; on a fresh numba cache 66.4 s before, 24.8 s after).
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


def _solve(cfg, direction, lim, mesh, guess, weights=(OP.REGULARISATION_S2,)):
    """(solution, wall [s], CPU of this process [s]): on a shared machine the CPU time
    is the figure that does not move with the others' load. ``weights``: the
    regularisation's continuation (each solve from the last; the last is the result)."""
    t0, c0 = time.perf_counter(), time.process_time()
    sol = OP.solve_continued(OP.Problem(cfg, direction, lim, mesh), guess, weights)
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
        f"{direction} ({mesh.intervals} intervals, power limit {'on' if lim.power else 'off'}): "
        f"bound {sol.bound_s:.4f} s ({sol.status}), {sol.iterations} iterations; "
        f"IPOPT solve median {statistics.median(times):.1f} s wall of {repeats} "
        f"(min {min(times):.1f}, max {max(times):.1f}); with transcription "
        f"{statistics.median(walls):.1f} s wall (min {min(walls):.1f}), "
        f"{statistics.median(cpus):.1f} s CPU (min {min(cpus):.1f}, max {max(cpus):.1f}); "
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


def _variation(sol: OP.Solution) -> str:
    """The total variation of each thrust over the solution (sum of |steps|, in units of
    the weight): a chattering optimum's grows as the mesh is refined, a converged one's
    does not."""
    import numpy as np

    f = np.concatenate([ph.controls[:2] for ph in sol.phases], axis=1) / sol.weight_n
    return ", ".join(f"{v:.3g}" for v in np.abs(np.diff(f, axis=1)).sum(axis=1))


VARIANTS = {
    "physical": "physical limits only",
    "ride": "ride limits (5 deg/s, 0.3 g)",
    "corridor-ride": "corridor and ride limits",
}


def variant_limits(cfg, name: str, thrust_rate_per_s: float | None = None) -> OP.Limits:
    """The back variants of issue 28 (the power limit as the config has it), with each
    group's thrust rate limited to ``thrust_rate_per_s`` of its limit per second if given
    (1: the claims' "no thrust discontinuity", a step under 1 % of the limit a sample)."""
    base = dataclasses.replace(OP.Limits.defaults(cfg, "back"), thrust_rate_per_s=thrust_rate_per_s)
    if name == "physical":
        return dataclasses.replace(base, corridor=False)
    if name == "ride":
        return dataclasses.replace(base, corridor=False).with_ride()
    return base.with_ride()


def _variants(
    cfg, intervals: int, names: list[str], figures: str | None, weights, rate: float | None
) -> None:
    """Each variant solved on ``intervals`` (through the regularisation's continuation
    ``weights``), then on meshes 1.5x and 2.25x finer (each warm-started from the last,
    at the last weight), each solution re-flown and checked: the mesh table."""
    from tiltcli.optimal import refly as RF

    guess = OG.closed_loop_guess(cfg, "back", 3.0)
    for name in names:
        lim = variant_limits(cfg, name, rate)
        print(
            f"back, {VARIANTS[name]} (power limit {'on' if lim.power else 'off'}; "
            f"regularisation weight {' -> '.join(f'{w:g}' for w in weights)} s^2; thrust rate "
            f"{'free' if rate is None else f'within {rate:g} of the limit per s'}):"
        )
        print(
            "  intervals  bound [s]   change    status                 it   CPU [s]  "
            "wall [s]  reg [s]   re-flown [s]  checks"
        )
        mesh, prev, done = OP.Mesh(intervals=intervals), guess, []
        for _ in range(3):
            sol, wall, cpu = _solve(
                cfg, "back", lim, mesh, prev, weights if not done else weights[-1:]
            )
            change = abs(sol.bound_s - done[-1][1].bound_s) / sol.bound_s if done else None
            rf = RF.fly(cfg, sol, lim) if sol.converged else None
            flown = "-" if rf is None or rf.flown_time_s is None else f"{rf.flown_time_s:.2f}"
            checks = "-" if rf is None else ("all hold" if rf.ok else "FAIL: " + ", ".join(
                f"{c['constraint']} {AO.fmt_value(c['flown'])}" for c in rf.failed()))  # fmt: skip
            ch = "" if change is None else f"{100 * change:.3f} %"
            print(
                f"  {mesh.intervals:9d}  {sol.bound_s:9.4f}  {ch:>8}  {sol.status:<22}"
                f"{sol.iterations:4d}  {cpu:7.1f}  {wall:8.1f}  {sol.regularisation_s:.1e}  "
                f"{flown:>12}  {checks}"
            )
            if rf is not None:
                print(
                    f"      feedback at most {100 * rf.feedback_peak_weight:.2g} % of the weight; "
                    f"total variation of F1/W, F2/W: {_variation(sol)}"
                )
            done.append((mesh.intervals, sol))
            if sol.converged:
                prev = sol
            mesh = mesh.refined(AO.REFINE_FACTOR)
        last = done[-1][1]
        print(f"  bound {last.bound_s:.4g} s; binding: {AO._binding_text(last.binding)}")
        if figures:
            from tiltcli.outputs.optimize_plot import refinement_figure

            fig = refinement_figure(done, f"back, {VARIANTS[name]}: mesh refinement")
            tail = "" if rate is None else "-thrust-rate"
            path = f"{figures}/optimize-back-{name}{tail}-mesh.png"
            fig.savefig(path, dpi=100)
            print(f"  figure: {path}")


def _command(repeats: int) -> None:
    """The whole default ``tiltcli optimize`` (closed-loop guess, solve, the 1.5x mesh
    check, re-flight, run directory and figure) as a subprocess of this checkout, each
    run's CPU time (user + system, from its resource usage) and wall time; medians."""
    import resource
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    cpus, walls = [], []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "tiltcli", "optimize", "--out", f"{tmp}/o"],
                cwd=root,
                check=True,
                capture_output=True,
            )
            walls.append(time.perf_counter() - t0)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpus.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
    print(
        f"tiltcli optimize (default forward, whole command): CPU median "
        f"{statistics.median(cpus):.1f} s of {repeats} (min {min(cpus):.1f}, max "
        f"{max(cpus):.1f}), wall median {statistics.median(walls):.1f} s; load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--back", action="store_true")
    ap.add_argument("--back-intervals", type=int, default=160)
    ap.add_argument("--back-repeats", type=int, default=1)
    ap.add_argument("--variants", nargs="*", choices=list(VARIANTS), default=None)
    ap.add_argument("--figures", default=None, help="directory for the mesh figures")
    ap.add_argument("--no-forward", action="store_true")
    ap.add_argument(
        "--command",
        type=int,
        default=0,
        metavar="N",
        help="also time the whole default command N times (subprocesses)",
    )
    ap.add_argument(
        "--thrust-rate-per-s",
        type=float,
        default=None,
        help="the back variants with each thrust's rate limited (fraction of its limit per s)",
    )
    ap.add_argument(
        "--weights",
        type=float,
        nargs="+",
        default=[OP.REGULARISATION_S2],
        help="the back variants' regularisation weights [s^2], a continuation (the last "
        "is the result's)",
    )
    args = ap.parse_args()
    cfg = load(None)[0]
    if not args.no_forward:
        _timed(cfg, "forward", OP.Mesh.default("forward"), args.repeats)
    if args.command:
        _command(args.command)
    if args.back:
        _timed(cfg, "back", OP.Mesh(intervals=args.back_intervals), args.back_repeats)
    if args.variants is not None:
        _variants(
            cfg,
            args.back_intervals,
            args.variants or list(VARIANTS),
            args.figures,
            args.weights,
            args.thrust_rate_per_s,
        )


if __name__ == "__main__":
    main()
