"""The minimum-time conversion by direct collocation (Radau), solved by IPOPT.

The plant is tiltcli's own (:mod:`tiltcli.optimal.model`, the reference equations of
paper Eq. 1-4 smoothed where the optimiser needs it) with the tilt actuator as the
engine flies it: the law's command tau_c moves at a bounded rate within the tilt range
(:func:`tiltcli.controllers.law.tilt_loop`) and the second-order servo follows it. States
(scaled to O(1)): altitude change, u, w, theta, q, tau, tau_dot, tau_c; controls: F1 / W,
F2 / W and the command's rate / the rate limit, piecewise constant per mesh interval
(the back problem's thrusts one value per collocation point: :class:`Mesh`). Each
group's thrust is also held within what its engines' power gives at the state (an
algebraic induced velocity per collocation point, :attr:`Limits.power`). The objective
is the counted time plus a tiny control-rate regularisation (:data:`REGULARISATION_S2`).

Phases split at the events of the metric, each with its own free duration:

forward (hover trim -> aeroplane; ``transition_time_s`` of :mod:`tiltcli.sim.summary`)
    ``pre``: the tilt from 90 deg until it leaves the 0.5 deg band (not counted, at most
    :data:`PRE_MAX_S`); ``main``: from 89.5 deg to first within 0.5 deg of 0 (the
    objective); ``hold``: ``hold_s`` with the tilt kept within the band, ending steady
    (level, no pitch rate, servo at rest, every acceleration zero).
back (aeroplane trim at the zero-pitch speed -> hover; ``time_to_hover_s`` of
    :func:`tiltcli.sim.flight.back_metrics`)
    ``main``: from the start to airspeed 1 m/s with the tilt within 0.5 deg of 90 deg (the
    objective); ``hold``: ``hold_s`` inside that set, ending in a steady hover.

The constraints (:class:`Limits`) are each switchable; their defaults are the config's
(tilt rate and range, thrust limits, stall angles, the corridor's velocity table, ground)
and the claims' (altitude and pitch bands: :mod:`tiltcli.sim.claims`). They are imposed
at every collocation point; :mod:`tiltcli.optimal.refly` checks them on the flown run,
between the nodes too.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np

from tiltcli.config.schema import Config
from tiltcli.optimal import model as OM
from tiltcli.physics import params as P
from tiltcli.physics import trim as trim_mod
from tiltcli.sim import claims as CL
from tiltcli.sim import summary as SM

#: states of the transcription, their scales and units (value = scaled * scale)
STATES = (
    "altitude_change_m",
    "u_m_s",
    "w_m_s",
    "theta_rad",
    "q_rad_s",
    "tau_rad",
    "tau_dot_rad_s",
    "tau_cmd_rad",
)
CONTROLS = ("f1_per_weight", "f2_per_weight", "tilt_cmd_rate_per_limit")
DH, U, W, TH, Q, TAU, TAUD, TAUC = range(8)
F1, F2, RATE = range(3)
NX, NU = 8, 3
#: the end bands of the metrics (:mod:`tiltcli.sim.summary`, :mod:`tiltcli.sim.flight`)
TILT_BAND_RAD = math.radians(SM.TILT_BAND_DEG)
HOVER_SPEED_M_S = 1.0
#: inside the hold the end bands are kept this fraction of their width (the flown run, not
#: the nodes, is checked against the full bands)
HOLD_MARGIN = 0.9
#: the back hold keeps the tilt within this fraction of its band
HOLD_TILT_MARGIN = 0.5
#: the forward problem's uncounted start (the tilt leaving its band) lasts at most this
PRE_MAX_S = 1.0
#: the stall limits apply above this airspeed [m/s] (below it the dynamic pressure is
#: under 15 Pa: a wing at C_L 1.3 lifts under 1 % of the weight)
STALL_SPEED_M_S = 5.0
#: weight [s^2] of the control-rate regularisation (:func:`solve`): the objective is the
#: counted time plus this times the integral of the squared rates of the scaled controls
#: (F / W per second, the tilt-command rate / its limit per second at 1/100 of that); its
#: share of the objective is reported (:attr:`Solution.regularisation_s`)
REGULARISATION_S2 = 1e-4
#: the back problem's finish phase has this share of the counted intervals (its optimum
#: spends about a sixth of the time after the knot)
BACK_FINISH_SHARE = 0.15
#: the back problem's finish phase keeps its intervals' spacing within this factor of the
#: main phase's
SPACING_RATIO = 1.5
#: the scale of the induced velocity [m/s] (the power limit's algebraic variable)
VI_SCALE_M_S = 10.0
#: the corridor's velocity table is smoothed at its knots over this tilt [rad]
CORRIDOR_KNOT_RAD = math.radians(0.2)


@dataclass(frozen=True)
class Limits:
    """The constraints of the conversion; None (or False) switches one off.

    Attributes
    ----------
    tilt_rate_deg_s : the tilt command's rate limit (``aircraft.tilt.rate_max_deg_s``)
    tilt_range_deg : (min, max) of the command and the tilt (``aircraft.tilt``)
    altitude_band_m : largest altitude change from the start (the claims' 2 m forward,
        5 m back)
    pitch_band_deg : (lowest, highest) pitch [deg] (forward: the start's pitch +-0.1 deg,
        paper 7.4; back: -5 .. +12 deg, the back-conversion's claims)
    thrust_ratio : each group within this fraction of its limit (1: the limits)
    stall : wing and tail angles of attack within +-their stall angles (above
        :data:`STALL_SPEED_M_S`)
    min_altitude_m : no ground contact (``divergence.min_altitude_m``)
    corridor : airspeed within the envelope's velocity table V_max(tilt) (paper 4.4; it
        stands for whirl flutter)
    pitch_rate_deg_s : ride limit |q| (off by default)
    load_factor_g : ride limit |n - 1| of the vertical load factor n = (g - wdot) / g
        (earth vertical; off by default)
    power : each group's thrust within what its engines' power gives at the state
        (density, air-relative velocity, disk angle; momentum theory,
        :func:`tiltcli.optimal.model.rotor_power_terms`), as the engine limits it
        (``model.power_limit``)
    thrust_rate_per_s : each group's thrust changes by at most this fraction of its limit
        per second (off by default; 1 / s is the claims' "no thrust discontinuity", a step
        under 0.01 of the limit a 100 Hz sample): between the intervals' middles, where
        the re-flight ramps the thrust (:mod:`tiltcli.optimal.refly`)
    """

    tilt_rate_deg_s: float | None
    tilt_range_deg: tuple[float, float] | None
    altitude_band_m: float | None
    pitch_band_deg: tuple[float, float] | None
    thrust_ratio: float | None
    stall: bool
    min_altitude_m: float | None
    corridor: bool
    pitch_rate_deg_s: float | None = None
    load_factor_g: float | None = None
    power: bool = False
    thrust_rate_per_s: float | None = None

    @classmethod
    def defaults(cls, config: Config, direction: str, pitch0_deg: float = 0.0) -> Limits:
        """The shipped limits of ``config`` for ``direction`` (forward or back)."""
        tl = config.aircraft.tilt
        if direction == "forward":
            band = min(
                c.target for c in CL.TRANSITION_CLAIMS if c.metric == "max_altitude_deviation_m"
            )
            pitch = next(
                c.target for c in CL.TRANSITION_CLAIMS if c.metric == "max_pitch_deviation_deg"
            )
            pitch_band = (pitch0_deg - pitch, pitch0_deg + pitch)
        else:
            band = CL.BACK_ALTITUDE_LIMIT_M
            pitch_band = (CL.BACK_PITCH_MIN_DEG, CL.BACK_PITCH_MAX_DEG)
        return cls(
            tilt_rate_deg_s=tl.rate_max_deg_s,
            tilt_range_deg=(tl.min_deg, tl.max_deg),
            altitude_band_m=band,
            pitch_band_deg=pitch_band,
            thrust_ratio=1.0,
            stall=True,
            min_altitude_m=config.divergence.min_altitude_m,
            corridor=True,
            power=config.model.power_limit == "on",
        )

    def with_ride(self, pitch_rate_deg_s: float = 5.0, load_factor_g: float = 0.3) -> Limits:
        """These limits with the ride limits of issue 29 (5 deg/s, 0.3 g)."""
        return replace(self, pitch_rate_deg_s=pitch_rate_deg_s, load_factor_g=load_factor_g)

    def as_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


@dataclass(frozen=True)
class Mesh:
    """Collocation mesh: Radau collocation of ``degree`` on ``intervals`` intervals in the
    counted time (``finish_intervals`` of them after its free knot; None: 6 forward, where
    the finish is the tilt command's last second, and :data:`BACK_FINISH_SHARE` of them
    back, where it is the last seconds of the deceleration into hover and needs the main
    phase's spacing), ``hold_intervals`` in the hold, ``pre_intervals`` in the forward
    start. ``point_controls``: the thrusts take a value at each collocation point outside
    the hold (flown
    interpolated linearly between the points; the tilt-command rate keeps one value per
    interval; off by default, :meth:`thrust_at_points`); otherwise one value per interval
    (piecewise constant)."""

    intervals: int = 60
    degree: int = 3
    hold_intervals: int = 8
    pre_intervals: int = 4
    finish_intervals: int | None = None
    point_controls: bool = False

    @classmethod
    def default(cls, direction: str) -> Mesh:
        """The shipped mesh: 60 intervals forward (the bound changes by under 1e-8 on
        refining), 160 back (its bang-bang thrust and stall arcs need them)."""
        return cls(intervals=60 if direction == "forward" else 160)

    def refined(self, factor: float = 1.5) -> Mesh:
        return replace(
            self,
            intervals=round(self.intervals * factor),
            hold_intervals=round(self.hold_intervals * factor),
            pre_intervals=round(self.pre_intervals * factor),
            finish_intervals=None
            if self.finish_intervals is None
            else round(self.finish_intervals * factor),
        )

    def thrust_at_points(self, direction: str) -> bool:
        """Whether the thrusts take a value at each collocation point. Off: measured on
        the back problem with ride limits (issue 28), the bound then converges (44.698 /
        44.701 s at 160 / 240 intervals, 0.007 %) but the optimum is not flown within
        the ride limits (pitch rate 5.6-7.8 deg/s, vertical load 0.58-0.67 g, the
        tracking feedback 16-37 % of the weight: the plant with the thrust interpolated
        between the points is not the collocation's); forward, the extra freedom takes
        IPOPT 9x the iterations."""
        return self.point_controls

    def finish(self, direction: str) -> int:
        """The intervals of the finish phase (after the free knot) for ``direction``."""
        if self.finish_intervals is not None:
            return self.finish_intervals
        return 6 if direction == "forward" else max(6, round(BACK_FINISH_SHARE * self.intervals))


@dataclass
class Progress:
    """One IPOPT iteration: number, objective [s], largest constraint violation (scaled)."""

    iteration: int
    objective: float
    infeasibility: float


@dataclass
class PhaseSolution:
    """One phase's solution: start time [s from the start of the problem], duration,
    interval boundary states [NX, N+1] and collocation states [NX, N d] (physical units,
    the order of :data:`STATES`), controls [NU, N] (F1, F2 [N], tilt-command rate
    [rad/s])."""

    name: str
    t0: float
    duration: float
    x_bounds: np.ndarray
    x_colloc: np.ndarray
    controls: np.ndarray
    tau_points: np.ndarray  # collocation points in (0, 1], degree d

    @property
    def intervals(self) -> int:
        return int(self.x_bounds.shape[1] - 1)

    def control_times(self) -> np.ndarray:
        """Where each control value applies [s]: the collocation points, or the middles
        of the intervals (one value each)."""
        if self.controls.shape[1] == self.intervals * len(self.tau_points):
            return self.node_times()
        n = self.intervals
        return self.t0 + (np.arange(n) + 0.5) * self.duration / n

    def node_controls(self) -> np.ndarray:
        """The controls at the collocation points [NU, N d]."""
        per = self.controls.shape[1] // self.intervals
        return np.repeat(self.controls, len(self.tau_points) // per, axis=1)

    def node_times(self) -> np.ndarray:
        n, _d = self.intervals, len(self.tau_points)
        h = self.duration / n
        return (self.t0 + (np.arange(n)[:, None] + self.tau_points[None, :]) * h).ravel()


@dataclass
class Solution:
    """The solved conversion: its phases, the bound, the solver's report."""

    direction: str
    phases: list[PhaseSolution]
    bound_s: float
    status: str
    converged: bool
    iterations: int
    solve_time_s: float
    objective: float
    binding: list[dict[str, Any]] = field(default_factory=list)
    violated: list[dict[str, Any]] = field(default_factory=list)
    weight_n: float = 0.0
    #: the regularisation weight [s^2] it was solved with (:attr:`Problem.regularisation`)
    regularisation_s2: float = REGULARISATION_S2

    @property
    def regularisation_s(self) -> float:
        """The regularisation's part of the objective [s] (objective - bound)."""
        return self.objective - self.bound_s

    @property
    def total_s(self) -> float:
        return float(sum(ph.duration for ph in self.phases))

    def thrust_ramped(self, t: np.ndarray) -> np.ndarray:
        """(F1, F2) [len(t), 2] [N] ramped linearly between the intervals' middles (held
        beyond the first and last): the thrust a rate-limited solution is flown with."""
        mids = np.concatenate([ph.control_times() for ph in self.phases])
        f = np.concatenate([ph.controls[:2] for ph in self.phases], axis=1)
        t = np.asarray(t, float)
        return np.column_stack([np.interp(t, mids, f[i]) for i in (0, 1)])

    def phase(self, name: str) -> PhaseSolution:
        return next(ph for ph in self.phases if ph.name == name)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States [len(t), NX] (Lagrange interpolation on each interval's points) and
        controls [len(t), NU] (piecewise constant) at times ``t`` [s from the start]."""
        t = np.asarray(t, float)
        xs = np.empty((t.size, NX))
        us = np.empty((t.size, NU))
        for i, ti in enumerate(t):
            ph = self.phases[-1]
            for cand in self.phases:
                if ti <= cand.t0 + cand.duration:
                    ph = cand
                    break
            n = ph.intervals
            s = min(max((ti - ph.t0) / ph.duration, 0.0), 1.0) * n
            k = min(int(s), n - 1)
            r = s - k
            pts = np.concatenate(([0.0], ph.tau_points))
            vals = np.column_stack(
                (
                    ph.x_bounds[:, k],
                    ph.x_colloc[:, k * len(ph.tau_points) :][:, : len(ph.tau_points)],
                )
            )
            xs[i] = vals @ _lagrange_weights(pts, r)
            if ph.controls.shape[1] == n:
                us[i] = ph.controls[:, k]
            else:  # values at the collocation points, linear between them
                tc = ph.control_times()
                us[i] = [np.interp(ti, tc, ph.controls[j]) for j in range(NU)]
        return xs, us


def _lagrange_weights(pts: np.ndarray, r: float) -> np.ndarray:
    w = np.ones(len(pts))
    for j in range(len(pts)):
        for m in range(len(pts)):
            if m != j:
                w[j] *= (r - pts[m]) / (pts[j] - pts[m])
    return w


def collocation_matrices(degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Radau points tau_1..tau_d in (0, 1] and the derivative matrix C [d+1, d+1]:
    C[r, j] = dL_r/dtau at tau_j of the Lagrange basis on (0, tau_1, .., tau_d)."""
    tau = np.array(ca.collocation_points(degree, "radau"))
    pts = np.concatenate(([0.0], tau))
    c = np.zeros((degree + 1, degree + 1))
    for r in range(degree + 1):
        coeff = np.poly1d([1.0])
        for m in range(degree + 1):
            if m != r:
                coeff *= np.poly1d([1.0, -pts[m]]) / (pts[r] - pts[m])
        der = np.polyder(coeff)
        for j in range(degree + 1):
            c[r, j] = der(pts[j])
    return tau, c


@dataclass(frozen=True)
class Problem:
    """A conversion to solve: config, direction, limits, mesh, the hold after the end
    event [s], the model's smoothing, IPOPT's iteration limit."""

    config: Config
    direction: str
    limits: Limits
    mesh: Mesh = Mesh()
    hold_s: float = 3.0
    smoothing: OM.Smoothing = field(default_factory=OM.Smoothing)
    max_iter: int = 3000
    altitude_m: float = 300.0
    regularisation: float = REGULARISATION_S2


class _Groups:
    """Constraint groups by name, to say afterwards which bind and which are broken."""

    def __init__(self) -> None:
        self.items: list[tuple[str, Any, float, float, float, dict[str, Any]]] = []

    def add(self, name: str, expr: Any, lb: float, ub: float, scale: float, times: Any) -> None:
        self.items.append((name, expr, lb, ub, scale, times))


def _path_row(i: int) -> Callable[[dict[str, Any]], tuple[Any, float, float]]:
    """Row ``i`` of a phase's path quantities, at most 0 (the stall rows)."""
    return lambda v: (v["path"][i, :], -math.inf, 0.0)


def _smooth_relu(x: Any, width: float) -> Any:
    return 0.5 * (x + ca.sqrt(x * x + width * width))


def corridor_speed(tau_rad: Any, config: Config, smooth: bool = True) -> Any:
    """V_max(tau) [m/s] of the envelope's velocity table (held beyond its ends), smoothed
    at its knots over :data:`CORRIDOR_KNOT_RAD` (numbers in, numbers out when not
    symbolic and ``smooth`` is False)."""
    env = config.aircraft.envelope
    knots = np.radians(env.max_speed_tilt_deg)
    speeds = np.asarray(env.max_speed_m_s, float)
    if not smooth:
        return np.interp(np.asarray(tau_rad, float), knots, speeds)
    slopes = np.diff(speeds) / np.diff(knots)
    slopes = np.concatenate(([0.0], slopes, [0.0]))
    out = speeds[0]
    for k, tk in enumerate(knots):
        out = out + (slopes[k + 1] - slopes[k]) * _smooth_relu(tau_rad - tk, CORRIDOR_KNOT_RAD)
    return out


def end_trims(config: Config, direction: str, altitude_m: float) -> tuple[trim_mod.Trim, float]:
    """The trim the problem starts from (as the simulator's scenario) and the end speed."""
    from tiltcli.config.loader import load
    from tiltcli.sim.scenarios import final_speed

    scenario = load(None, scenario="transition" if direction == "forward" else "back-transition")[1]
    scenario = scenario.model_copy(update={"altitude_m": altitude_m})
    v_end = final_speed(config, scenario)
    if direction == "forward":
        return trim_mod.trim_hover(config, altitude_m), v_end
    return trim_mod.trim_level(config, v_end, altitude_m), v_end


def solve_continued(
    problem: Problem,
    guess: Solution | dict[str, Any] | None,
    weights: Sequence[float],
    progress: Callable[[Progress], None] | None = None,
) -> Solution:
    """``problem`` solved at each regularisation weight of ``weights`` in turn, each
    from the last solution (the first from ``guess``): a continuation from a smooth
    optimum towards a sharper one. Stops at the first solve that does not converge; the
    result's iterations and solve time are those of every stage together."""
    sol: Any = guess
    iterations, seconds = 0, 0.0
    for weight in weights:
        sol = solve(replace(problem, regularisation=float(weight)), sol, progress)
        iterations, seconds = iterations + sol.iterations, seconds + sol.solve_time_s
        if not sol.converged:
            break
    return replace(sol, iterations=iterations, solve_time_s=seconds)


def solve(
    problem: Problem,
    guess: Solution | dict[str, Any] | None = None,
    progress: Callable[[Progress], None] | None = None,
) -> Solution:
    """Transcribe and solve ``problem``; ``guess`` a previous :class:`Solution` or a
    closed-loop table (:func:`tiltcli.optimal.guess.closed_loop_guess`); ``progress``
    is called at every IPOPT iteration."""
    cfg, lim, mesh = problem.config, problem.limits, problem.mesh
    p = P.pack(cfg)
    weight = cfg.aircraft.weight_n
    start, _ = end_trims(cfg, problem.direction, problem.altitude_m)
    h0 = problem.altitude_m
    rate_ref = math.radians(lim.tilt_rate_deg_s or cfg.aircraft.tilt.rate_max_deg_s)
    xscale = np.array([1.0, 10.0, 1.0, 0.05, 0.05, 1.0, rate_ref, 1.0])
    uscale = np.array([weight, weight, rate_ref])
    tau_pts, cmat = collocation_matrices(mesh.degree)
    d = mesh.degree

    # --- the scaled dynamics and path quantities (SX) ---------------------------------
    xs = ca.SX.sym("x", NX)
    us = ca.SX.sym("u", NU)
    x = xs * xscale
    u = us * uscale
    state = ca.vertcat(0.0, -(h0 + x[DH]), x[U], x[W], x[TH], x[Q], x[TAU], x[TAUD])
    inputs = ca.vertcat(u[F1], u[F2], x[TAUC], 0.0, 0.0, 0.0, 0.0, 0.0)
    xdot, aero = OM.derivatives(state, inputs, p, problem.smoothing)
    dx = ca.vertcat(
        -xdot[P.Z],
        xdot[P.U],
        xdot[P.W],
        xdot[P.THETA],
        xdot[P.Q],
        xdot[P.TAU],
        xdot[P.TAU_DOT],
        u[RATE],
    )
    f_dyn = ca.Function("f", [xs, us], [dx / xscale])
    v2 = x[U] * x[U] + x[W] * x[W]
    airspeed = ca.sqrt(v2 + 1e-4)
    # the stall rows weighted by the airspeed: 0 below STALL_SPEED_M_S - 1 m/s (off), a
    # half at STALL_SPEED_M_S (where the re-flown run is checked), towards 1 above
    ramp = ca.fmax(0.0, airspeed - (STALL_SPEED_M_S - 1.0)) ** 2
    stall_w = ramp / (1.0 + ramp)
    path = ca.vertcat(
        (aero.alpha_wing - p[P.ASTALL_W]) * stall_w,
        (-aero.alpha_wing - p[P.ASTALL_W]) * stall_w,
        (aero.alpha_tail - p[P.ASTALL_T]) * stall_w,
        (-aero.alpha_tail - p[P.ASTALL_T]) * stall_w,
        airspeed - corridor_speed(x[TAU], cfg),
        -xdot[P.W] / p[P.GRAV],  # n - 1 of the vertical load factor
        v2,
        xdot[P.U],
        xdot[P.W],
        xdot[P.Q],
    )
    f_path = ca.Function("path", [xs, us], [path])
    # the power limit: one rotor's induced velocity at the power available (an algebraic
    # variable at each collocation point, scaled by VI_SCALE_M_S), its residual zero, and
    # each group's thrust within its rotors' thrust at that inflow (both groups' disks
    # see the same inflow)
    vs = ca.SX.sym("v")
    rho, v_axial, edge2 = OM.rotor_inflow(state, inputs)
    rotor, residual, _, _ = OM.rotor_power_terms(vs * VI_SCALE_M_S, v_axial, edge2, rho, p, 1e-6)
    f_power = ca.Function(
        "power",
        [xs, us, vs],
        [
            ca.vertcat(
                residual / p[P.ROTOR_POWER_SL],
                (u[F1] - p[P.N_WING] * rotor) / weight,
                (u[F2] - p[P.N_TAIL] * rotor) / weight,
            )
        ],
    )
    f_vi = ca.Function("vi", [xs], [OM.power_limited_rotor(state, inputs, p)[1] / VI_SCALE_M_S])
    STALL_WU, STALL_WL, STALL_TU, STALL_TL, CORR, LOAD, V2, UDOT, WDOT, QDOT = range(10)

    # --- phases ------------------------------------------------------------------------
    phases = [("pre", mesh.pre_intervals)] if problem.direction == "forward" else []
    # the counted time in two phases with a free knot between them: a control that
    # switches near the end (the tilt command reaching its stop) switches at the knot
    # instead of inside an interval, and the bound converges with the mesh
    phases += [
        ("main", mesh.intervals - mesh.finish(problem.direction)),
        ("finish", mesh.finish(problem.direction)),
        ("hold", mesh.hold_intervals),
    ]
    opti = ca.Opti()
    groups = _Groups()
    vars_: list[dict[str, Any]] = []
    t_start: Any = 0.0
    chains: list[tuple[Any, Any, int]] = []
    for name, n in phases:
        xb = opti.variable(NX, n + 1)
        xc = opti.variable(NX, n * d)
        # control values per interval (the hold keeps one: its end, steady, is reached
        # with few intervals, and point values let the pitch swing between its nodes)
        per = d if mesh.thrust_at_points(problem.direction) and name != "hold" else 1
        uc = opti.variable(NU, n * per)
        if name == "hold":
            dur: Any = problem.hold_s
        else:
            dur = opti.variable()
            opti.subject_to(
                opti.bounded(
                    0.05 if name == "pre" else 1.0, dur, PRE_MAX_S if name == "pre" else 400.0
                )
            )
        hstep: Any = dur / n
        if not isinstance(dur, float):
            # one step variable per interval, chained equal: the duration then enters one
            # constraint, not every collocation equation (a dense column of the KKT
            # matrix). Measured, back problem on 160 intervals: 814 iterations and 123 s of
            # CPU, against 1147 and 196 s with the one duration (the forward: 49 against
            # 107 iterations)
            hk = opti.variable(1, n)
            opti.subject_to(hk[0] == dur / n)
            opti.subject_to(hk[1:] == hk[:-1])
            hstep = ca.repmat(hk, NX, 1)
            chains.append((hk, dur, n))
        u_rep = uc if per == d else ca.reshape(ca.repmat(uc, d, 1), NU, n * d)
        for j in range(1, per):  # the tilt-command rate one value per interval: the
            # command is piecewise linear, and meets its rate and range between the points
            opti.subject_to(uc[RATE, j::per] == uc[RATE, 0::per])
        fx = f_dyn.map(n * d)(xc, u_rep)
        for j in range(d):
            lhs = cmat[0, j + 1] * xb[:, :n]
            for r in range(1, d + 1):
                lhs = lhs + cmat[r, j + 1] * xc[:, r - 1 :: d]
            opti.subject_to(lhs == hstep * fx[:, j::d])
        opti.subject_to(xb[:, 1:] == xc[:, d - 1 :: d])
        pth = f_path.map(n * d)(xc, u_rep)
        # the quantities that jump with the control (the load factor) also at each
        # interval's left end, with that interval's control (not a Radau point)
        pth_left = f_path.map(n)(xb[:, :n], uc[:, ::per])
        vi = opti.variable(1, n * d) if lim.power else None
        node_t = (t_start, dur, n)
        vars_.append(
            {
                "name": name,
                "xb": xb,
                "xc": xc,
                "path_left": pth_left,
                "u": uc,
                "dur": dur,
                "path": pth,
                "n": n,
                "t": node_t,
                "urep": u_rep,
                "vi": vi,
                "per": per,
            }
        )
        t_start = t_start + dur
    for a, b in itertools.pairwise(vars_):
        opti.subject_to(b["xb"][:, 0] == a["xb"][:, -1])

    # --- start: the trim the simulator starts from -------------------------------------
    x0 = _start_vector(start.state)
    opti.subject_to(vars_[0]["xb"][:, 0] == x0 / xscale)
    # the thrust the start trim flies with (held before the start: the first interval's
    # thrust steps from it)
    u_trim = ca.DM([start.f1_n / weight, start.f2_n / weight, 0.0])
    if problem.direction == "back":
        # the free knot may move, but not thin one phase's mesh against the other's: a
        # finish stretched to a coarse spacing trades resolution for time (the bound then
        # moves with the mesh, and the nodes hide excursions between them)
        by_name = {v["name"]: v for v in vars_}
        h_main = by_name["main"]["dur"] / by_name["main"]["n"]
        h_fin = by_name["finish"]["dur"] / by_name["finish"]["n"]
        opti.subject_to(opti.bounded(0.0, h_fin - h_main / SPACING_RATIO, ca.inf))
        opti.subject_to(opti.bounded(-ca.inf, h_fin - SPACING_RATIO * h_main, 0.0))

    # --- constraints at every node ------------------------------------------------------
    def every(fn: Callable[[dict[str, Any]], tuple[Any, float, float]], gname: str, scale: float):
        for v in vars_:
            expr, lb, ub = fn(v)
            opti.subject_to(opti.bounded(lb, expr, ub))
            groups.add(gname, expr, lb, ub, scale, v)

    def row(v: dict[str, Any], i: int) -> Any:
        return v["xc"][i, :]

    if lim.tilt_rate_deg_s is not None:
        rate_lim = math.radians(lim.tilt_rate_deg_s) / rate_ref
        for v in vars_:
            opti.subject_to(opti.bounded(-rate_lim, v["u"][RATE, :], rate_lim))
            groups.add(
                "tilt rate", v["u"][RATE, :], -rate_lim, rate_lim, rate_lim, {**v, "control": True}
            )
    if lim.tilt_range_deg is not None:
        lo, hi = (math.radians(t) for t in lim.tilt_range_deg)
        every(lambda v: (row(v, TAUC), lo, hi), "tilt range (command)", hi - lo)
        every(lambda v: (row(v, TAU), lo, hi), "tilt range", hi - lo)
    if lim.altitude_band_m is not None:
        alt_band = lim.altitude_band_m
        every(lambda v: (row(v, DH), -alt_band, alt_band), "altitude band", alt_band)
    if lim.min_altitude_m is not None:
        g0 = lim.min_altitude_m - h0
        every(lambda v: (row(v, DH), g0, ca.inf), "ground", 1.0)
    if lim.pitch_band_deg is not None:
        lo, hi = (math.radians(t) / xscale[TH] for t in lim.pitch_band_deg)
        every(lambda v: (row(v, TH), lo, hi), "pitch band", hi - lo)
    if lim.thrust_ratio is not None:
        r1 = lim.thrust_ratio * p[P.F1_MAX] / weight
        r2 = lim.thrust_ratio * p[P.F2_MAX] / weight
        for v in vars_:
            opti.subject_to(opti.bounded(0.0, v["u"][F1, :], r1))
            opti.subject_to(opti.bounded(0.0, v["u"][F2, :], r2))
            groups.add("F1 limit", v["u"][F1, :], 0.0, r1, r1, {**v, "control": True})
            groups.add("F2 limit", v["u"][F2, :], 0.0, r2, r2, {**v, "control": True})
    else:
        for v in vars_:
            opti.subject_to(v["u"][F1, :] >= 0.0)
            opti.subject_to(v["u"][F2, :] >= 0.0)
    if lim.stall:
        for gname, i in (
            ("wing stall", STALL_WU),
            ("wing stall (negative)", STALL_WL),
            ("tail stall", STALL_TU),
            ("tail stall (negative)", STALL_TL),
        ):
            every(_path_row(i), gname, 0.05)
    if lim.corridor:
        every(lambda v: (v["path"][CORR, :], -ca.inf, 0.0), "corridor", 5.0)
    if lim.power:
        for v in vars_:
            pw = f_power.map(v["n"] * d)(v["xc"], v["urep"], v["vi"])
            opti.subject_to(pw[0, :] == 0.0)
            # above 0.5 m/s: the thrust's sqrt((V_ax + v_i)^2 + V_ed^2) stays away from 0
            opti.subject_to(v["vi"] >= 0.5 / VI_SCALE_M_S)
            for i, gname in ((1, "F1 power"), (2, "F2 power")):
                opti.subject_to(pw[i, :] <= 0.0)
                groups.add(gname, pw[i, :], -ca.inf, 0.0, 0.05, v)
    if lim.thrust_rate_per_s is not None:
        # |u_k+1 - u_k| <= rate x limit x the spacing of the intervals' middles (the
        # thrust ramps between them when re-flown), across the phase boundaries too
        first = vars_[0]
        steps = [(first["u"][:2, 0] - u_trim[:2], 0.5 * first["dur"] / first["n"] / first["per"])]
        for k, v in enumerate(vars_):
            h = v["dur"] / (v["n"] * v["per"])
            steps.append((ca.diff(v["u"][:2, :], 1, 1), h))
            if k:
                prev = vars_[k - 1]
                steps.append(
                    (
                        v["u"][:2, 0] - prev["u"][:2, -1],
                        0.5 * (h + prev["dur"] / (prev["n"] * prev["per"])),
                    )
                )
        for i, fmax in ((F1, p[P.F1_MAX]), (F2, p[P.F2_MAX])):
            room = lim.thrust_rate_per_s * fmax / weight
            for du, h in steps:
                opti.subject_to(opti.bounded(-room * h, du[i, :], room * h))
    if lim.pitch_rate_deg_s is not None:
        qr = math.radians(lim.pitch_rate_deg_s) / xscale[Q]
        every(lambda v: (row(v, Q), -qr, qr), "pitch rate (ride)", qr)
        # and between the points, on each interval's state polynomial (linear in the
        # nodes): with a thrust value at each point the pitch rate can peak between them
        pts = np.concatenate(([0.0], tau_pts))
        mids = 0.5 * (pts[:-1] + pts[1:])
        weights_mid = np.array([_lagrange_weights(pts, r) for r in mids])  # [d, d+1]
        for v in vars_:
            n = v["n"]
            for w in weights_mid:
                q_mid = w[0] * v["xb"][Q, :n]
                for r in range(d):
                    q_mid = q_mid + w[r + 1] * v["xc"][Q, r::d]
                opti.subject_to(opti.bounded(-qr, q_mid, qr))
    if lim.load_factor_g is not None:
        nl = lim.load_factor_g
        every(lambda v: (v["path"][LOAD, :], -nl, nl), "vertical load (ride)", nl)
        for v in vars_:
            opti.subject_to(opti.bounded(-nl, v["path_left"][LOAD, :], nl))
            groups.add(
                "vertical load (ride)", v["path_left"][LOAD, :], -nl, nl, nl, {**v, "left": True}
            )

    # --- the events of the metric and the steady end ------------------------------------
    by = {v["name"]: v for v in vars_}
    if problem.direction == "forward":
        up = math.pi / 2 - TILT_BAND_RAD
        # the metric's clock starts when the tilt leaves the band on either side; before it
        # starts the command moves only towards the end (no wind-up: swung up inside the
        # band and back, the nacelles would pass 89.5 deg already moving, ~0.03 s sooner)
        opti.subject_to(opti.bounded(up, by["pre"]["xc"][TAU, :], math.pi / 2 + TILT_BAND_RAD))
        opti.subject_to(by["pre"]["u"][RATE, :] <= 0.0)
        opti.subject_to(by["pre"]["xb"][TAU, -1] == up)
        opti.subject_to(by["finish"]["xb"][TAU, -1] == TILT_BAND_RAD)
        opti.subject_to(by["hold"]["xc"][TAU, :] <= HOLD_MARGIN * TILT_BAND_RAD)
        groups.add(
            "end band held (tilt)",
            by["hold"]["xc"][TAU, :],
            -ca.inf,
            HOLD_MARGIN * TILT_BAND_RAD,
            TILT_BAND_RAD,
            by["hold"],
        )
    else:
        mid = math.pi / 2
        end = by["finish"]["xb"][:, -1]
        opti.subject_to((end[U] * xscale[U]) ** 2 + end[W] ** 2 <= HOVER_SPEED_M_S**2)
        opti.subject_to(opti.bounded(mid - TILT_BAND_RAD, end[TAU], mid + TILT_BAND_RAD))
        hold = by["hold"]
        opti.subject_to(hold["path"][V2, :] <= (HOLD_MARGIN * HOVER_SPEED_M_S) ** 2)
        # the tilt within half its band (the hold's 8 intervals let the tilt swing 0.05
        # deg between nodes: held to 0.9 of the band, the flown run left it by 0.001 deg)
        band = HOLD_TILT_MARGIN * TILT_BAND_RAD
        opti.subject_to(opti.bounded(mid - band, hold["xc"][TAU, :], mid + band))
        groups.add(
            "end band held (airspeed)", hold["path"][V2, :], -ca.inf, HOLD_MARGIN**2, 1.0, hold
        )
    objective = by["main"]["dur"] + by["finish"]["dur"]
    last = vars_[-1]
    xe = last["xb"][:, -1]
    opti.subject_to(xe[W] == 0.0)
    opti.subject_to(xe[Q] == 0.0)
    opti.subject_to(xe[TAUD] == 0.0)
    opti.subject_to(xe[TAU] == xe[TAUC])
    if problem.direction == "back":
        opti.subject_to(xe[U] == 0.0)
    pe = last["path"][:, -1]
    opti.subject_to(ca.vertcat(pe[UDOT], pe[WDOT], pe[QDOT]) == 0.0)

    # --- initial guess --------------------------------------------------------------------
    _set_guess(opti, vars_, guess, problem, start, xscale, uscale, tau_pts)
    for v in vars_:
        if v["vi"] is not None:
            xc0 = np.asarray(opti.value(v["xc"], opti.initial())).reshape(NX, -1)
            opti.set_initial(v["vi"], f_vi.map(xc0.shape[1])(xc0))

    # --- objective: the counted time, and a tiny penalty on the controls' rates ---------
    # eps * integral of |du/dt|^2 over the problem (du the scaled step between intervals,
    # dt the intervals' spacing, across the phase boundaries and from the start trim's
    # thrust too): a functional of the continuous controls, so the regularised problem
    # converges with the mesh (a penalty on the steps alone charges a jump the same on
    # every mesh and a smooth control less on a finer one: the bound drifts as the mesh is
    # refined). The spacing is the initial guess's (a constant: the penalty stays
    # quadratic in the controls, and IPOPT's iterations with it)
    weights = ca.DM([1.0, 1.0, 0.01])
    spacing = []  # between consecutive control values
    for v in vars_:
        dur0 = (
            v["dur"] if isinstance(v["dur"], float) else float(opti.value(v["dur"], opti.initial()))
        )
        if not dur0 > 0.0:  # no guess: a duration of the order of the conversion's
            dur0 = 10.0
            opti.set_initial(v["dur"], dur0)
        spacing.append(dur0 / (v["n"] * v["per"]))
    for hk, dur, n in chains:
        opti.set_initial(hk, np.full(n, float(opti.value(dur, opti.initial())) / n))
    jump0 = vars_[0]["u"][:, 0] - u_trim
    reg: Any = ca.mtimes(weights.T, jump0 * jump0) / (0.5 * spacing[0])
    for k, v in enumerate(vars_):
        du = ca.diff(v["u"], 1, 1)
        reg = reg + ca.sum2(ca.mtimes(weights.T, du * du)) / spacing[k]
        if k:
            jump = v["u"][:, 0] - vars_[k - 1]["u"][:, -1]
            reg = reg + ca.mtimes(weights.T, jump * jump) / (0.5 * (spacing[k] + spacing[k - 1]))
    opti.minimize(objective + problem.regularisation * reg)

    history: list[Progress] = []
    # the objective and the constraints of an iterate by one function (four debug reads
    # an iteration took 2 s of a 12 s forward solve); the bounds read once
    f_iterate = ca.Function("iterate", [opti.x], [objective, opti.g])
    bounds: list[np.ndarray] = []

    def _callback(it: int) -> None:
        try:
            f_val, g_val = f_iterate(opti.debug.value(opti.x))
            if not bounds:
                bounds.extend(np.asarray(opti.debug.value(b)).ravel() for b in (opti.lbg, opti.ubg))
        except RuntimeError:  # pragma: no cover - a debug read outside an iterate
            return
        f, g = float(f_val), np.asarray(g_val).ravel()
        lbg, ubg = bounds
        inf = float(np.max(np.maximum(lbg - g, 0.0) + np.maximum(g - ubg, 0.0), initial=0.0))
        item = Progress(it, f, inf)
        history.append(item)
        if progress is not None:
            progress(item)

    if progress is not None:
        opti.callback(_callback)
    opti.solver(
        "ipopt",
        {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "expand": True},
        {
            "max_iter": problem.max_iter,
            "tol": 1e-8,
            "acceptable_tol": 1e-6,
            "mu_strategy": "adaptive",
        },
    )
    t0 = time.perf_counter()
    try:
        sol: Any = opti.solve()
        value = sol.value
    except RuntimeError:
        value = opti.debug.value
    elapsed = time.perf_counter() - t0
    stats = opti.stats()
    status = str(stats.get("return_status", "unknown"))
    converged = bool(stats.get("success", False)) and status in (
        "Solve_Succeeded",
        "Solved_To_Acceptable_Level",
    )
    out_phases = []
    t_acc = 0.0
    for v in vars_:
        duration = float(value(v["dur"])) if not isinstance(v["dur"], float) else v["dur"]
        xb = np.asarray(value(v["xb"])).reshape(NX, -1) * xscale[:, None]
        xc = np.asarray(value(v["xc"])).reshape(NX, -1) * xscale[:, None]
        uu = np.asarray(value(v["u"])).reshape(NU, -1) * uscale[:, None]
        xb[DH] += 0.0
        out_phases.append(PhaseSolution(v["name"], t_acc, duration, xb, xc, uu, tau_pts))
        t_acc += duration
    solution = Solution(
        problem.direction,
        out_phases,
        float(value(objective)),
        status,
        converged,
        int(stats.get("iter_count", len(history))),
        elapsed,
        float(value(opti.f)),
        weight_n=weight,
        regularisation_s2=problem.regularisation,
    )
    solution.binding, solution.violated = _activity(groups, value, out_phases)
    return solution


def _start_vector(state: np.ndarray) -> np.ndarray:
    """The transcription's state (:data:`STATES`) of a plant state: no altitude change, the
    tilt command at the tilt."""
    return np.array([0.0, *state[[P.U, P.W, P.THETA, P.Q, P.TAU, P.TAU_DOT, P.TAU]]])


def _set_guess(opti, vars_, guess, problem, start, xscale, uscale, tau_pts) -> None:
    """Initial values: a previous solution, a closed-loop table, or the start trim held."""
    for v in vars_:
        n = v["n"]
        if isinstance(guess, Solution):
            ph = next((q for q in guess.phases if q.name == v["name"]), None)
            if ph is None:
                continue
            t0, dur = ph.t0, ph.duration
            sample = guess.sample
        elif isinstance(guess, dict):
            t0, dur = guess["phases"][v["name"]]
            sample = guess["sample"]
        else:
            continue
        if not isinstance(v["dur"], float):
            opti.set_initial(v["dur"], dur)
        tb = t0 + np.linspace(0.0, dur, n + 1)
        tc = t0 + ((np.arange(n)[:, None] + tau_pts[None, :]) * dur / n).ravel()
        tm = tc if v["per"] > 1 else t0 + (np.arange(n) + 0.5) * dur / n
        xb, _ = sample(tb)
        xc, _ = sample(tc)
        _, um = sample(tm)
        opti.set_initial(v["xb"], (xb / xscale).T)
        opti.set_initial(v["xc"], (xc / xscale).T)
        opti.set_initial(v["u"], (um / uscale).T)
    if guess is None:
        x0 = _start_vector(start.state)
        x0[[W, Q, TAUD]] = 0.0
        for v in vars_:
            opti.set_initial(v["xb"], np.tile((x0 / xscale)[:, None], (1, v["n"] + 1)))
            opti.set_initial(v["xc"], np.tile((x0 / xscale)[:, None], (1, v["n"] * len(tau_pts))))
            u0 = np.array([start.f1_n, start.f2_n, 0.0]) / uscale
            opti.set_initial(v["u"], np.tile(u0[:, None], (1, v["n"] * v["per"])))


def _activity(groups: _Groups, value, phases: list[PhaseSolution]):
    """(binding, violated): for each constraint group, the times where it lies within
    1e-4 of its scale of a bound (binding) or beyond it by more than 1e-6 (violated)."""
    times = {}
    for ph in phases:
        times[ph.name] = ph.node_times()
        n = ph.intervals
        times[ph.name + ":control"] = ph.control_times()
        times[ph.name + ":left"] = ph.t0 + np.arange(n) * ph.duration / n
    found: dict[tuple[str, str], list[float]] = {}
    broken: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for name, expr, lb, ub, scale, v in groups.items:
        vals = np.asarray(value(expr)).ravel()
        key = v["name"] + (":control" if v.get("control") else ":left" if v.get("left") else "")
        ts = times[key][: vals.size]
        for side, bound, sign in (("upper", ub, 1.0), ("lower", lb, -1.0)):
            if not np.isfinite(bound):
                continue
            excess = sign * (vals - bound)
            near = excess > -1e-4 * scale
            if "stall" in name:  # weighted by the airspeed: exactly 0 below 4 m/s (off)
                near &= vals != 0.0
            if np.any(near):
                found.setdefault((name, side), []).extend(ts[near].tolist())
            bad = excess > 1e-6 * max(scale, 1.0)
            if np.any(bad):
                broken.setdefault((name, side), []).extend(
                    zip(ts[bad].tolist(), excess[bad].tolist(), strict=True)
                )
    binding = [
        {"constraint": k[0], "bound": k[1], "where_s": _spans(sorted(v)), "nodes": len(v)}
        for k, v in found.items()
    ]
    violated: list[dict[str, Any]] = [
        {
            "constraint": k[0],
            "bound": k[1],
            "worst_excess": max(e for _, e in v),
            "where_s": _spans(sorted(t for t, _ in v)),
            "nodes": len(v),
        }
        for k, v in broken.items()
    ]
    violated.sort(key=lambda r: -r["nodes"])
    return binding, violated


def _spans(ts: list[float], gap: float = 1.0) -> list[list[float]]:
    """Node times grouped into [start, end] spans (a gap over ``gap`` s splits)."""
    spans: list[list[float]] = []
    for t in ts:
        if spans and t - spans[-1][1] <= gap:
            spans[-1][1] = t
        else:
            spans.append([t, t])
    return [[round(a, 3), round(b, 3)] for a, b in spans]
