"""``tiltcli optimize`` as a library: the minimum-time conversion of a config, solved,
re-flown and checked (:func:`optimize`), and its Pareto front (:func:`pareto`).

Each returns a result object with ``.write(run_dir)``: a run directory of kind
``transition`` (so ``tiltcli report``, ``replay`` and ``export`` read it) whose
``timeseries.csv`` is the re-flown run in the column table's form
(:mod:`tiltcli.sim.columns`), ``metrics.json`` its metrics (the simulator's kernel),
``optimize.json`` the bound, the solver's status, iterations and time, the constraints
and where they bind, the mesh-refinement check and the re-flown checks.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from tiltcli.config.schema import Config
    from tiltcli.optimal.problem import Limits, Mesh, Progress, Solution
    from tiltcli.optimal.refly import Reflight

#: the mesh-refinement check passes when the bound changes by less than this fraction
REFINE_TOLERANCE = 1e-3
#: the refined mesh has this many times the intervals
REFINE_FACTOR = 1.5
#: the Pareto sweeps (tilt-rate limits of issue 28; thrust ratios; altitude bands)
PARETO_TILT_RATES_DEG_S = (4.0, 6.0, 8.0, 10.0, 12.0)
PARETO_THRUST_RATIOS = (0.7, 0.75, 0.8, 0.9, 1.0)
PARETO_ALTITUDE_BANDS_M = (0.02, 0.05, 0.1, 0.5, 2.0)


def check_inputs(direction: str, limits: Limits | None, mesh: Mesh | None, hold_s: float) -> None:
    """Refuse bad input with one line naming it (ValueError: the CLI's exit 2)."""
    if direction not in ("forward", "back"):
        raise ValueError(f"direction must be forward or back (got {direction!r})")
    if mesh is not None:
        if not 8 <= mesh.intervals <= 2000:
            raise ValueError(f"--intervals must be 8 .. 2000 (got {mesh.intervals})")
        if not 1 <= mesh.degree <= 9:
            raise ValueError(f"--degree must be 1 .. 9 (got {mesh.degree})")
    if not (math.isfinite(hold_s) and 0.5 <= hold_s <= 60.0):
        raise ValueError(f"--hold-s must be 0.5 .. 60 s (got {hold_s})")
    if limits is None:
        return
    for name, value in (
        ("--tilt-rate-deg-s", limits.tilt_rate_deg_s),
        ("--altitude-band-m", limits.altitude_band_m),
        ("--pitch-rate-deg-s", limits.pitch_rate_deg_s),
        ("--load-factor-g", limits.load_factor_g),
        ("--thrust-rate-per-s", limits.thrust_rate_per_s),
    ):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive number (got {value})")
    if limits.thrust_ratio is not None and not (0.0 < limits.thrust_ratio <= 1.5):
        raise ValueError(f"--thrust-ratio must be in (0, 1.5] (got {limits.thrust_ratio})")
    if limits.pitch_band_deg is not None:
        lo, hi = limits.pitch_band_deg
        if not (math.isfinite(lo) and math.isfinite(hi) and -30.0 <= lo < hi <= 30.0):
            raise ValueError(
                f"the pitch band must satisfy -30 <= --pitch-min-deg < --pitch-max-deg <= 30 "
                f"(got {lo} .. {hi})"
            )
    if limits.tilt_range_deg is not None:
        lo, hi = limits.tilt_range_deg
        if not (0.0 <= lo < hi <= 120.0):
            raise ValueError(f"the tilt range must lie in 0 .. 120 deg (got {lo} .. {hi})")


@dataclass
class OptimizeResult:
    """One solved conversion: the bound, the solution, its re-flight, the refinement."""

    config: Config
    direction: str
    limits: Limits
    mesh: Mesh
    solution: Solution
    reflight: Reflight | None
    refined: Solution | None
    guess_metrics: dict[str, Any] | None
    hold_s: float
    wall_time_s: float = 0.0
    refined_mesh: Mesh | None = None

    @property
    def bound_s(self) -> float:
        return self.solution.bound_s

    @property
    def refinement_change(self) -> float | None:
        """|bound(refined) - bound| / bound (None: not refined or not converged)."""
        if self.refined is None or not self.refined.converged:
            return None
        return abs(self.refined.bound_s - self.bound_s) / self.bound_s

    def problems(self) -> list[str]:
        """Why the result is not a bound that holds, one line each (empty: it holds)."""
        out = []
        sol = self.solution
        whys = [v["why"] for v in sol.violated if v.get("why")]
        if whys:
            out.append("the limits are infeasible before any solve: " + "; ".join(whys))
        elif not sol.converged:
            what = (
                _violated_text(sol.violated)
                or "no constraint group is violated at the last iterate"
            )
            out.append(f"the solve did not converge (IPOPT: {sol.status}); {what}")
        if self.refined is not None:
            change = self.refinement_change
            if change is None:
                out.append(f"the refined mesh did not converge (IPOPT: {self.refined.status})")
            elif change >= REFINE_TOLERANCE:
                out.append(
                    f"the bound changes by {100 * change:.3g} % on refining the mesh "
                    f"(at most {100 * REFINE_TOLERANCE:g} %)"
                )
        if self.reflight is not None and sol.converged:
            if self.reflight.status != "ok":
                out.append(f"the re-flown run stopped: {self.reflight.status}")
            for c in self.reflight.failed():
                out.append(
                    f"the re-flown run breaks {c['constraint']} ({c['limit']}; flown "
                    f"{fmt_value(c['flown'])}{_where_text(c.get('where_s'))})"
                )
        return out

    @property
    def exit_code(self) -> int:
        return 0 if not self.problems() else 1

    def binding_text(self) -> str:
        """The constraints that bind, with where (s from the start of the problem)."""
        return _binding_text(self.solution.binding)

    def to_dict(self) -> dict[str, Any]:
        sol = self.solution
        out: dict[str, Any] = {
            "direction": self.direction,
            "metric": "transition_time_s" if self.direction == "forward" else "time_to_hover_s",
            "bound_s": sol.bound_s,
            "converged": sol.converged,
            "solver_status": sol.status,
            "iterations": sol.iterations,
            "solve_time_s": sol.solve_time_s,
            "wall_time_s": self.wall_time_s,
            "objective": sol.objective,
            "regularisation": {
                "what": "weight x integral of the squared rates of F1/W, F2/W and "
                "(1/100) the tilt-command rate / its limit",
                "weight_s2": sol.regularisation_s2,
                "objective_share_s": sol.regularisation_s,
            },
            "phases": [
                {
                    "name": ph.name,
                    "start_s": ph.t0,
                    "duration_s": ph.duration,
                    "intervals": ph.intervals,
                }
                for ph in sol.phases
            ],
            "limits": self.limits.as_dict(),
            "mesh": dataclasses.asdict(self.mesh),
            "hold_s": self.hold_s,
            "binding": sol.binding,
            "violated_at_nodes": sol.violated,
            "closed_loop_guess": self.guess_metrics,
            "problems": self.problems(),
        }
        if self.refined is not None:
            out["mesh_refinement"] = {
                "mesh": dataclasses.asdict(self.refined_mesh) if self.refined_mesh else None,
                "bound_s": self.refined.bound_s,
                "converged": self.refined.converged,
                "solver_status": self.refined.status,
                "iterations": self.refined.iterations,
                "solve_time_s": self.refined.solve_time_s,
                "relative_change": self.refinement_change,
                "tolerance": REFINE_TOLERANCE,
            }
        if self.reflight is not None:
            rf = self.reflight
            out["reflown"] = {
                "feedback": rf.feedback,
                "feedback_peak_per_weight": rf.feedback_peak_weight,
                "status": rf.status,
                "flown_time_s": rf.flown_time_s,
                "checks": rf.checks,
                "ok": rf.ok,
            }
        return out

    def write(self, run_dir: Path | None, overwrite: bool = False, command: str = "") -> Path:
        """Write the run directory (the one writer, :class:`tiltcli.outputs.rundir.RunDir`)."""
        from tiltcli.app.common import run_identity
        from tiltcli.config.loader import load, to_toml
        from tiltcli.outputs.formats import timeseries_csv
        from tiltcli.outputs.rundir import RunDir

        name = "transition" if self.direction == "forward" else "back-transition"
        scenario = load(None, scenario=name)[1]
        label = f"optimal {self.direction} ({self.bound_s:.4g} s)"
        runs = [{"run": 0, "label": label}]
        ident = run_identity("transition", self.config, scenario, optimize=True, runs=runs)
        with RunDir(run_dir, overwrite=overwrite, command=f"optimize-{self.direction}") as rd:
            rd.write_json("run.json", {**ident, "command": command, "label": label})
            rd.write_text("config.toml", to_toml(self.config, scenario))
            if self.reflight is not None:
                rd.write_text("timeseries.csv", timeseries_csv([self.reflight.table]))
                metrics = {"status": self.reflight.status, **self.reflight.metrics}
                rd.write_json("metrics.json", metrics)
            rd.write_json("optimize.json", self.to_dict())
            if self.reflight is not None:
                from tiltcli.outputs.optimize_plot import conversion_figure

                fig = conversion_figure(self.reflight.table, label)
                fig.savefig(rd.file("optimize.png"), dpi=100)
        return Path(rd.path)


def fmt_value(value: Any) -> str:
    """A value of a constraint check as printed: lists as ranges, floats to 4 digits."""
    if isinstance(value, list):
        return " .. ".join(fmt_value(v) for v in value)
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _where_text(where: Any) -> str:
    if not where:
        return ""
    return f", at {where[0]:.2f} .. {where[1]:.2f} s"


def _binding_text(binding: Sequence[dict[str, Any]]) -> str:
    parts = []
    for b in binding:
        spans = ", ".join(f"{a:.2f}-{c:.2f} s" for a, c in b["where_s"][:4])
        more = " ..." if len(b["where_s"]) > 4 else ""
        parts.append(f"{b['constraint']} ({b['bound']}) at {spans}{more}")
    return "; ".join(parts)


def _violated_text(violated: Sequence[dict[str, Any]]) -> str:
    if not violated:
        return ""
    worst = violated[:3]
    return "broken at the last iterate: " + "; ".join(
        f"{v['constraint']} ({v['bound']}, by {v['worst_excess']:.3g} at {v['nodes']} nodes)"
        for v in worst
    )


def start_conflicts(
    config: Config, direction: str, limits: Limits, altitude_m: float
) -> list[dict[str, Any]]:
    """The limits the problem's fixed ends break before any solve: the start trim (the
    simulator's) outside a band, and the back-conversion's steady hover (tilt within 0.5
    deg of 90, so pitch within about 0.5 deg of 0) outside the pitch band. Each as a
    ``violated`` row naming the constraint."""
    from tiltcli.optimal import problem as OP
    from tiltcli.physics import params as P

    start, _ = OP.end_trims(config, direction, altitude_m)
    out: list[dict[str, Any]] = []
    what = "the start trim" if direction == "back" else "the start (hover trim)"

    def row(name: str, bound: str, text: str) -> None:
        out.append(
            {
                "constraint": name,
                "bound": bound,
                "worst_excess": math.nan,
                "where_s": [[0.0, 0.0]],
                "nodes": 0,
                "why": text,
            }
        )

    pitch0 = math.degrees(start.state[P.THETA])
    if limits.pitch_band_deg is not None:
        lo, hi = limits.pitch_band_deg
        if not lo <= pitch0 <= hi:
            row(
                "pitch band",
                "lower" if pitch0 < lo else "upper",
                f"{what} has pitch {pitch0 + 0.0:.2f} deg, "
                f"outside the pitch band {lo:g} .. {hi:g} deg",
            )
        band = math.degrees(OP.HOLD_TILT_MARGIN * OP.TILT_BAND_RAD)
        if direction == "back" and (hi < -band or lo > band):
            row(
                "pitch band",
                "lower" if lo > band else "upper",
                f"a steady hover with the tilt within {band:.2g} deg of 90 deg needs pitch "
                f"within {band:.2g} deg of 0, outside the pitch band {lo:g} .. {hi:g} deg",
            )
    if limits.thrust_ratio is not None:
        for name, f, fmax in (
            ("F1 limit", start.f1_n, config.aircraft.f1_max_n),
            ("F2 limit", start.f2_n, config.aircraft.f2_max_n),
        ):
            if f > limits.thrust_ratio * fmax:
                row(
                    name,
                    "upper",
                    f"{what} needs {name[:2]} at {f / fmax:.3g} of its limit, "
                    f"above the thrust ratio {limits.thrust_ratio:g}",
                )
    if limits.tilt_range_deg is not None:
        lo, hi = limits.tilt_range_deg
        tilt0 = math.degrees(start.state[P.TAU])
        end = 90.0 if direction == "back" else 0.0
        if not (lo <= tilt0 <= hi and lo - 0.5 <= end <= hi + 0.5):
            row(
                "tilt range",
                "upper" if hi < max(tilt0, end) else "lower",
                f"the tilt range {lo:g} .. {hi:g} deg does not hold the start and the end "
                "of the conversion",
            )
    return out


def optimize(
    config: Config,
    direction: str = "forward",
    limits: Limits | None = None,
    mesh: Mesh | None = None,
    hold_s: float = 3.0,
    refine: bool = True,
    reflight: bool = True,
    feedback: bool = True,
    progress: Callable[[Progress], None] | None = None,
    altitude_m: float = 300.0,
    max_iter: int = 3000,
) -> OptimizeResult:
    """The minimum-time conversion of ``config`` (``direction`` forward or back) under
    ``limits`` (default :meth:`tiltcli.optimal.problem.Limits.defaults`), warm-started
    from the closed-loop run of the same config; with ``refine`` solved again on a mesh
    :data:`REFINE_FACTOR` times finer (from the first solution); with ``reflight`` its
    inputs flown in the engine's plant (``feedback``: with the tracking LQR) and checked.
    ``progress`` is called at every IPOPT iteration."""
    from tiltcli.optimal import guess as OG
    from tiltcli.optimal import problem as OP
    from tiltcli.optimal import refly as RF

    mesh = mesh or OP.Mesh.default(direction)
    check_inputs(direction, limits, mesh, hold_s)
    if limits is None:
        limits = OP.Limits.defaults(config, direction)
    t0 = time.perf_counter()
    blocked = start_conflicts(config, direction, limits, altitude_m)
    if blocked:
        sol = OP.Solution(
            direction,
            [],
            math.nan,
            "Infeasible_Limits",
            False,
            0,
            0.0,
            math.nan,
            violated=blocked,
            weight_n=config.aircraft.weight_n,
        )
        return OptimizeResult(
            config, direction, limits, mesh, sol, None, None, None, hold_s, time.perf_counter() - t0
        )
    g = OG.closed_loop_guess(config, direction, hold_s, altitude_m)
    problem = OP.Problem(
        config, direction, limits, mesh, hold_s, altitude_m=altitude_m, max_iter=max_iter
    )
    sol = OP.solve(problem, g, progress)
    refined = refined_mesh = None
    if refine and sol.converged:
        refined_mesh = mesh.refined(REFINE_FACTOR)
        refined = OP.solve(dataclasses.replace(problem, mesh=refined_mesh), sol, progress)
    flown = None
    if reflight and sol.converged:  # an unconverged iterate is no conversion to fly
        flown = RF.fly(config, sol, limits, altitude_m, feedback=feedback)
    return OptimizeResult(
        config,
        direction,
        limits,
        mesh,
        sol,
        flown,
        refined,
        None if g is None else g["metrics"],
        hold_s,
        time.perf_counter() - t0,
        refined_mesh,
    )


@dataclass
class ParetoPoint:
    sweep: str  # "tilt_rate_deg_s", "thrust_ratio", "altitude_band_m"
    value: float
    bound_s: float | None
    converged: bool
    status: str
    iterations: int
    solve_time_s: float
    binding: str

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass
class ParetoResult:
    """The front: minimum time against each limit swept, each point marked converged."""

    config: Config
    direction: str
    points: list[ParetoPoint] = field(default_factory=list)

    @property
    def exit_code(self) -> int:
        return 0 if all(p.converged for p in self.points) else 1

    def to_dict(self) -> dict[str, Any]:
        return {"direction": self.direction, "points": [p.to_dict() for p in self.points]}

    def write(self, run_dir: Path | None, overwrite: bool = False, command: str = "") -> Path:
        from tiltcli.app.common import run_identity
        from tiltcli.config.loader import to_toml
        from tiltcli.outputs.formats import rows_csv
        from tiltcli.outputs.optimize_plot import pareto_figure
        from tiltcli.outputs.rundir import RunDir

        ident = run_identity("optimize-pareto", self.config, command=command)
        ident = {**ident, "direction": self.direction, "runs": []}
        with RunDir(run_dir, overwrite=overwrite, command="optimize-pareto") as rd:
            rd.write_json("run.json", ident)
            rd.write_text("config.toml", to_toml(self.config, None))
            rd.write_json("pareto.json", self.to_dict())
            rows = [p.to_dict() for p in self.points]
            rd.write_text("pareto.csv", rows_csv(rows, list(rows[0]) if rows else ["sweep"]))
            fig = pareto_figure(self.points, self.direction)
            fig.savefig(rd.file("pareto.png"), dpi=110)
            fig.savefig(rd.file("pareto.svg"), metadata={"Date": None})
        return Path(rd.path)


def pareto(
    config: Config,
    direction: str = "forward",
    limits: Limits | None = None,
    mesh: Mesh | None = None,
    hold_s: float = 3.0,
    tilt_rates_deg_s: Sequence[float] = PARETO_TILT_RATES_DEG_S,
    thrust_ratios: Sequence[float] = PARETO_THRUST_RATIOS,
    altitude_bands_m: Sequence[float] = PARETO_ALTITUDE_BANDS_M,
    progress: Callable[[str, Progress | None], None] | None = None,
    altitude_m: float = 300.0,
) -> ParetoResult:
    """Minimum time against the tilt-rate limit, the peak thrust ratio and the altitude
    band (one swept at a time, the others at ``limits``). A tilt rate changes the config
    (``aircraft.tilt.rate_max_deg_s``): each such point is warm-started from its own
    closed-loop run; the others from the solution at the given limits."""
    from tiltcli.config.loader import with_updates
    from tiltcli.optimal import guess as OG
    from tiltcli.optimal import problem as OP

    mesh = mesh or OP.Mesh.default(direction)
    check_inputs(direction, limits, mesh, hold_s)
    base = limits or OP.Limits.defaults(config, direction)
    out = ParetoResult(config, direction)

    def run(sweep: str, value: float, cfg: Config, lim: Limits, guess: Any) -> Solution:
        if progress is not None:
            progress(f"{sweep} = {value:g}", None)
        prob = OP.Problem(cfg, direction, lim, mesh, hold_s, altitude_m=altitude_m)
        each = None if progress is None else (lambda p: progress(f"{sweep} = {value:g}", p))
        sol = OP.solve(prob, guess, each)
        out.points.append(
            ParetoPoint(
                sweep,
                float(value),
                sol.bound_s if sol.converged else None,
                sol.converged,
                sol.status,
                sol.iterations,
                sol.solve_time_s,
                _binding_text(sol.binding),
            )
        )
        return sol

    g0 = OG.closed_loop_guess(config, direction, hold_s, altitude_m)
    centre = OP.solve(OP.Problem(config, direction, base, mesh, hold_s, altitude_m=altitude_m), g0)
    for rate in tilt_rates_deg_s:
        cfg = with_updates(config, {"aircraft.tilt.rate_max_deg_s": float(rate)})
        lim = dataclasses.replace(base, tilt_rate_deg_s=float(rate))
        g = OG.closed_loop_guess(cfg, direction, hold_s, altitude_m) or centre
        run("tilt_rate_deg_s", rate, cfg, lim, g)
    for ratio in thrust_ratios:
        run(
            "thrust_ratio",
            ratio,
            config,
            dataclasses.replace(base, thrust_ratio=float(ratio)),
            centre,
        )
    for band in altitude_bands_m:
        run(
            "altitude_band_m",
            band,
            config,
            dataclasses.replace(base, altitude_band_m=float(band)),
            centre,
        )
    return out
