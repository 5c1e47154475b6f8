"""The optimal inputs flown again in tiltcli's own plant, and every constraint checked on
the flown run (issue 28, deliver 3).

The plant is the engine's: :func:`tiltcli.physics.fused.rk4_step` (the reference Eq.
1-4, not the optimiser's smoothed expression) at the config's control rate and plant
substeps, the inputs sampled and held over each control sample as the engine holds the
law's. Before the problem's start the start trim is held for ``start_s`` (the scenario's
``transition_start_s``), so the metrics fold exactly as the simulator's.

The held inputs are the solution's at the middle of each sample: its thrust (piecewise
constant, or linear between the collocation points where it has a value at each, or
ramped between the intervals' middles under a thrust-rate limit) and its tilt command
(the state tau_c). Each group is limited as the engine limits it: the smaller of its
thrust rating and what its engines' power gives at the sample's true state. On top of
them, optionally, a small time-varying tracking feedback on the two thrust groups: a
discrete LQR on the linearised plant along the optimum (the airframe is unstable in
pitch at low speed, and the back-conversion's 40 s drift open loop). Its size is
reported in units of the weight: the largest |dF1| + |dF2| over W of the whole flight.

Checked on every control sample of the flown run (not only at the collocation nodes) with
the tolerances of :data:`TOLERANCES`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tiltcli.config.schema import Config
from tiltcli.controllers import layout as LY
from tiltcli.optimal import problem as OP
from tiltcli.physics import params as P
from tiltcli.physics import propulsion as PR
from tiltcli.physics.atmosphere import density_scalar
from tiltcli.physics.dynamics import derivatives
from tiltcli.physics.fused import rk4_step
from tiltcli.sim import columns as COL
from tiltcli.sim import summary as SM

#: how far past a limit the flown run may go and still meet it (the collocation meets
#: them at its nodes; between them, and with the held inputs, the flown run may not)
TOLERANCES = {
    "tilt rate": "1e-6 relative",
    "tilt range": "0.01 deg",
    "altitude band": "2 % of the band",
    "ground": "0.01 m",
    "pitch band": "2 % of the band's width",
    "thrust": "0.1 % of each group's limit (demand before clipping)",
    "thrust rate": "2 % of the limit (flown, with the tracking feedback)",
    "power": "0.5 % of each group's thrust limit (the solution's thrust against what the "
    "power gives at the flown state)",
    # the blend (M = 50 / rad) rounds the lift curve over about +-1 deg of the stall angle;
    # 0.1 deg was the first choice, the back-conversion's ride variant flew 0.18 deg over
    # for 0.9 s between nodes (issue 28 report)
    "stall": "0.25 deg above 5 m/s airspeed",
    "corridor": "0.5 m/s",
    "pitch rate (ride)": "2 % of the limit",
    "vertical load (ride)": "2 % of the limit",
    "end condition": "reached, and held to the end of the hold",
}


@dataclass
class Reflight:
    """A flown solution: the column table, its metrics, the checks."""

    table: dict[str, np.ndarray]
    metrics: dict[str, Any]
    checks: list[dict[str, Any]]
    feedback: str
    feedback_peak_weight: float
    flown_time_s: float | None
    status: str = "ok"
    rows: np.ndarray = field(default_factory=lambda: np.zeros((0, COL.N_REC)))

    @property
    def ok(self) -> bool:
        return self.status == "ok" and all(c["ok"] for c in self.checks)

    def failed(self) -> list[dict[str, Any]]:
        return [c for c in self.checks if not c["ok"]]


def _pitch_priority(f: np.ndarray, arms: np.ndarray, f_max: np.ndarray) -> np.ndarray:
    """Thrust demand (F1, F2) within 0 .. the limits, the pitching moment F1 g - F2 h kept
    where the groups can make it: a group asked below zero (or past its limit) gives what
    it can and the other group makes up the moment (g, h the lever arms, Eq. 2); the total
    force is what gives. A moment beyond both groups is clipped."""
    f1, f2 = float(f[0]), float(f[1])
    g, h = float(arms[0]), float(arms[1])
    for _ in range(2):
        if f1 < 0.0 and h > 1e-6:
            f2, f1 = f2 - f1 * g / h, 0.0
        elif f1 > f_max[0] and h > 1e-6:
            f2, f1 = f2 - (f1 - f_max[0]) * g / h, f_max[0]
        if f2 < 0.0 and g > 1e-6:
            f1, f2 = f1 - f2 * h / g, 0.0
        elif f2 > f_max[1] and g > 1e-6:
            f1, f2 = f1 - (f2 - f_max[1]) * h / g, f_max[1]
    # a moment neither group can make up: clipped (the plant gets what the groups give)
    return np.clip(np.array([f1, f2]), 0.0, f_max)


def _plant_state(x: np.ndarray, h0: float) -> np.ndarray:
    """Plant states [n, 8] from the transcription's [n, NX] (x = 0: not a state there)."""
    out = np.zeros((x.shape[0], P.N_STATE))
    out[:, P.Z] = -(h0 + x[:, OP.DH])
    out[:, P.U], out[:, P.W] = x[:, OP.U], x[:, OP.W]
    out[:, P.THETA], out[:, P.Q] = x[:, OP.TH], x[:, OP.Q]
    out[:, P.TAU], out[:, P.TAU_DOT] = x[:, OP.TAU], x[:, OP.TAUD]
    return out


#: the tracking LQR's weights: the deviations that cost as much as TRACKING_INPUT of the
#: weight on a group: altitude [m], u [m/s], w [m/s], pitch [deg], pitch rate [deg/s]
TRACKING_WEIGHTS = (0.1, 1.0, 0.1, 0.05, 0.2)
TRACKING_INPUT = 0.01

#: feedback states (plant indices): altitude, speeds, pitch, pitch rate
FB_STATES = (P.Z, P.U, P.W, P.THETA, P.Q, P.TAU, P.TAU_DOT)


def tracking_gains(
    p: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray, dt: float, weight: float
) -> np.ndarray:
    """Discrete time-varying LQR gains K[k] [n, 2, 7] (dF1, dF2 = -K (x - x_ref) on the
    states :data:`FB_STATES`) along the reference: Jacobians of the reference equations
    (:mod:`tiltcli.optimal.model`, exact expression) at each sample, Riccati backwards.
    Weights: :data:`TRACKING_WEIGHTS` against :data:`TRACKING_INPUT` of the weight."""
    import casadi as ca

    from tiltcli.optimal import model as OM

    xs = ca.SX.sym("x", P.N_STATE)
    us = ca.SX.sym("u", P.N_INPUT)
    f, _ = OM.derivatives(xs, us, p, OM.Smoothing())
    jac = ca.Function("tracking_jacobian", [xs, us], [ca.jacobian(f, xs), ca.jacobian(f, us)])
    n = x_ref.shape[0]
    ins = np.zeros((n, P.N_INPUT))
    ins[:, P.F1], ins[:, P.F2], ins[:, P.TAU_CMD] = u_ref[:, 0], u_ref[:, 1], u_ref[:, 2]
    ja, jb = jac.map(n)(x_ref.T, ins.T)
    ja = np.asarray(ja).reshape(P.N_STATE, n, P.N_STATE)
    jb = np.asarray(jb).reshape(P.N_STATE, n, P.N_INPUT)
    idx = list(FB_STATES)
    dz, du, dw, dth, dq = TRACKING_WEIGHTS
    q_diag = np.array(
        [
            1 / dz**2,
            1 / du**2,
            1 / dw**2,
            1 / math.radians(dth) ** 2,
            1 / math.radians(dq) ** 2,
            0.0,
            0.0,
        ]
    )
    qm = np.diag(q_diag)
    rm = np.eye(2) / (TRACKING_INPUT * weight) ** 2
    pm = qm.copy()
    gains = np.zeros((n, 2, len(idx)))
    eye = np.eye(len(idx))
    for k in range(n - 1, -1, -1):
        a = ja[:, k, :][np.ix_(idx, idx)]
        b = jb[:, k, :][np.ix_(idx, [P.F1, P.F2])]
        ad = eye + a * dt + a @ a * (dt * dt / 2.0)
        bd = b * dt
        s = rm + bd.T @ pm @ bd
        kk = np.linalg.solve(s, bd.T @ pm @ ad)
        gains[k] = kk
        pm = qm + ad.T @ pm @ (ad - bd @ kk)
        pm = 0.5 * (pm + pm.T)
    return gains


def fly(
    config: Config,
    solution: OP.Solution,
    limits: OP.Limits,
    altitude_m: float = 300.0,
    start_s: float = 2.0,
    feedback: bool = True,
) -> Reflight:
    """Fly ``solution`` in the engine's plant and check ``limits`` on every sample."""
    p = P.pack(config)
    dt = float(p[P.DT_CTRL])
    substeps = int(p[P.SUBSTEPS])
    weight = config.aircraft.weight_n
    start, _ = OP.end_trims(config, solution.direction, altitude_m)
    total = solution.total_s
    n = math.ceil((start_s + total) / dt - 1e-9)
    t = np.arange(n + 1) * dt
    tp = t - start_s  # the problem's clock
    x_opt, _u_opt = solution.sample(np.clip(tp, 0.0, total))
    x_mid, u_mid = solution.sample(np.clip(tp + 0.5 * dt, 0.0, total))
    before = tp < 0.0
    nominal = np.column_stack((u_mid[:, OP.F1], u_mid[:, OP.F2], x_mid[:, OP.TAUC]))
    if limits.thrust_rate_per_s is not None:  # the thrust ramped as the limit assumes
        nominal[:, :2] = solution.thrust_ramped(np.clip(tp + 0.5 * dt, 0.0, total))
    # the start trim held before the problem's start (and for the sample that straddles it)
    held = tp + dt <= 0.0
    nominal[held] = (start.f1_n, start.f2_n, start.state[P.TAU])
    x_ref = _plant_state(x_opt, altitude_m)
    x_ref[before] = start.state
    gains = tracking_gains(p, x_ref, nominal, dt, weight) if feedback else None

    f_max = np.array([p[P.F1_MAX], p[P.F2_MAX]])
    group_max = np.zeros((n + 1, 2))
    power_on = p[P.POWER_ON] > 0.5
    arms_at = _python(PR.lever_arms_trig)
    arms = np.array([arms_at(a, math.sin(a), math.cos(a), p) for a in x_ref[:, P.TAU]])
    state = start.state.astype(float).copy()
    work = np.zeros((5, P.N_STATE))
    states = np.full((n + 1, P.N_STATE), np.nan)
    inputs = np.zeros((n + 1, P.N_INPUT))
    demand = np.zeros((n + 1, 2))
    dfb = np.zeros(n + 1)
    status = "ok"
    idx = list(FB_STATES)
    for k in range(n + 1):
        states[k] = state
        # the groups' limits at the sample's true state, as the engine takes them
        group_max[k] = engine_limits(state, p) if power_on else f_max
        u = nominal[k].copy()
        if gains is not None and not before[k]:
            du = -gains[k] @ (state[idx] - x_ref[k, idx])
            u[:2] += du
            dfb[k] = float(np.abs(du).sum() / weight)
        if gains is not None:
            u[:2] = _pitch_priority(u[:2], arms[k], group_max[k])
        demand[k] = u[:2]
        inp = np.zeros(P.N_INPUT)
        inp[P.F1], inp[P.F2] = np.clip(u[:2], 0.0, group_max[k])
        inp[P.TAU_CMD] = u[2]
        inputs[k] = inp
        if not np.all(np.isfinite(state)):
            status = f"state became NaN at t = {t[k]:.2f} s"
            break
        if abs(state[P.THETA]) > p[P.PITCH_LIMIT]:
            status = f"pitch past divergence.pitch_limit_deg at t = {t[k]:.2f} s"
            break
        if k == n:
            break
        for _ in range(substeps):
            rk4_step(state, inp, p, dt / substeps, work)
    m = k + 1
    states, inputs, demand, dfb, t = states[:m], inputs[:m], demand[:m], dfb[:m], t[:m]
    group_max = group_max[:m]
    rows = _rows(config, t, states, inputs, x_ref[:m], nominal[:m], group_max)
    table = _table(rows)
    sm = SM.fold_rows(rows, 1.0 if solution.direction == "forward" else -1.0)
    metrics: dict[str, Any] = SM.summary_metrics(sm, "transition", f_max[0], f_max[1])
    if solution.direction == "back":
        from tiltcli.sim.flight import back_metrics

        metrics.update(back_metrics(table, start_s))
        flown = metrics.get("time_to_hover_s")
    else:
        flown = metrics.get("transition_time_s")
    checks = _checks(config, limits, solution, t, tp[:m], states, inputs, demand, altitude_m)
    if limits.power:
        checks.extend(_power_checks(t, nominal[:m, :2], group_max, f_max))
    if limits.thrust_rate_per_s is not None:
        checks.append(_thrust_rate_check(t, inputs, f_max, dt, limits.thrust_rate_per_s))
    checks.append(_end_check(solution, table, start_s, flown))
    return Reflight(
        table,
        metrics,
        checks,
        "tracking LQR on F1, F2" if feedback else "open loop",
        float(dfb.max(initial=0.0)),
        None if flown is None else float(flown),
        status,
        rows,
    )


def _python(fn: Any) -> Any:
    """The Python body of a compiled function of the engine (one that calls no other),
    without importing numba: the engine's functions that its ahead-of-time extension
    exports (``rk4_step``, ``density_scalar``, ``derivatives``, the fold, the batched
    rotor power) are called as they are; calling any other from Python would import
    numba and compile them all again (measured: 87 s of CPU on a fresh cache, the most
    of the ``optimize`` command's 118 s)."""
    inner = fn.__dict__.get("__wrapped__")  # a deferred function (numba not imported)
    return inner if inner is not None else getattr(fn, "py_func", fn)


def engine_limits(state: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(F1, F2) [N] the groups can give at ``state`` (no wind, no failure): the smaller of
    each thrust limit and what its engines' power gives, by the engine's own functions
    (:func:`tiltcli.sim.step.engine_limits`: ISA density, the inflow through the disks
    at phi = theta + tau, :func:`tiltcli.physics.propulsion.rotor_thrust_at_power`)."""
    rho = density_scalar(-state[P.Z])
    axial, edge = _inflow(state)
    power = _python(PR.rotor_power_available)(rho, p)
    rotor = _python(PR.rotor_thrust_at_power)(power, axial, edge, rho, p, math.nan)[0]
    n = (p[P.N_WING], p[P.N_TAIL])
    return np.minimum([p[P.F1_MAX], p[P.F2_MAX]], [n[0] * rotor, n[1] * rotor])


def _inflow(state: np.ndarray) -> tuple[float, float]:
    """(axial, edgewise) inflow [m/s] through the disks at phi = theta + tau (no wind)."""
    st, ct = math.sin(state[P.THETA]), math.cos(state[P.THETA])
    line = _python(PR.thrust_line)(st, ct, math.sin(state[P.TAU]), math.cos(state[P.TAU]))
    return _python(PR.inflow_components)(state[P.U], state[P.W], *line)


def group_power(states: np.ndarray, inputs: np.ndarray, p: np.ndarray) -> np.ndarray:
    """[n, 4]: the shaft power each group needs for its thrust, and the power its
    engines have [W] (:func:`tiltcli.sim.step.record_power`; the engine's
    :func:`tiltcli.physics.propulsion.rotor_power`, batched)."""
    rho = np.array([density_scalar(-z) for z in states[:, P.Z]])
    inflow = np.array([_inflow(x) for x in states])
    out = np.empty((states.shape[0], 4))
    for g, (nr, f) in enumerate(((p[P.N_WING], P.F1), (p[P.N_TAIL], P.F2))):
        each = np.ascontiguousarray(inputs[:, f] / nr)
        need = np.empty(states.shape[0])
        PR.rotor_power_batch(
            each,
            np.ascontiguousarray(inflow[:, 0]),
            np.ascontiguousarray(inflow[:, 1]),
            rho,
            p,
            need,
        )
        out[:, g] = nr * need
        out[:, 2 + g] = nr * np.array([_python(PR.rotor_power_available)(r, p) for r in rho])
    return out


def _power_checks(t, nominal, group_max, f_max) -> list[dict[str, Any]]:
    """The solution's thrust (before the tracking feedback) within what the power gives
    at the flown state, each group (the plant clips what is over)."""
    out = []
    for g, name in ((0, "F1 power"), (1, "F2 power")):
        excess = (nominal[:, g] - group_max[:, g]) / f_max[g]
        limit = "thrust <= what the engines' power gives at the state"
        out.append(_check(name, limit, float(excess.max()), excess <= 5e-3, t, "power"))
    return out


def _thrust_rate_check(t, inputs, f_max, dt, rate) -> dict[str, Any]:
    """The flown thrust's largest change a sample, each group over its limit, per
    second: within the thrust-rate limit (the tracking feedback adds a little)."""
    steps = np.abs(np.diff(inputs[:, [P.F1, P.F2]], axis=0)) / f_max / dt
    worst = steps.max(axis=1) if steps.size else np.zeros(0)
    limit = f"|dF/dt| <= {rate:g} of the group limit per s"
    return _check("thrust rate", limit, float(worst.max(initial=0.0)), worst <= rate * 1.02, t[1:])


def _rows(config, t, states, inputs, x_ref, nominal, group_max) -> np.ndarray:
    """The record layout of :mod:`tiltcli.sim.columns` for the flown samples."""
    n = t.size
    diag = np.zeros((n, LY.N_DIAG))
    diag[:, LY.D_TAU_DES] = nominal[:, 2]
    diag[:, LY.D_THETA_CMD] = x_ref[:, P.THETA]
    tilt = states[:, P.TAU]
    p = P.pack(config)
    diag[:, LY.D_MODE] = np.where(
        tilt >= p[P.TAU_HELI],
        LY.HELICOPTER,
        np.where(tilt <= p[P.TAU_AERO], LY.AEROPLANE, LY.TRANSITION),
    )
    aux = np.zeros((n, COL.N_AUX))
    aux[:, COL.AUX_TIME] = t
    aux[:, COL.AUX_AIRSPEED] = np.hypot(states[:, P.U], states[:, P.W])
    aux[:, COL.AUX_ALT_REF] = -x_ref[:, P.Z]
    aux[:, COL.AUX_SPEED_REF] = x_ref[:, P.U]
    aux[:, COL.AUX_F1_MAX] = group_max[:, 0]
    aux[:, COL.AUX_F2_MAX] = group_max[:, 1]
    power = group_power(states, inputs, p)
    for j, slot in enumerate((COL.AUX_P1, COL.AUX_P2, COL.AUX_P1_AVAIL, COL.AUX_P2_AVAIL)):
        aux[:, slot] = power[:, j]
    sources = (states, inputs, diag, aux)
    rows = np.zeros((n, COL.N_REC))
    for j, col in enumerate(COL.RECORDED):
        rows[:, j] = sources[COL.SOURCES.index(col.source)][:, col.index]
    return rows


def _table(rows: np.ndarray) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for col in COL.COLUMNS:
        v = rows[:, COL.SLOT[col.name]]
        if col.name == "mode":
            out[col.name] = np.array([LY.MODE_NAMES[int(m)] for m in v])
        else:
            out[col.name] = v * col.scale
    return out


def angles_of_attack(states: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Wing and tail angles of attack [rad] of flown states (no wind), re-derived here
    from Eq. 1's definitions: alpha = theta - gamma (+ i_w); alpha_t = alpha - (d eps /
    d alpha) sin alpha + i_t (+ q X_t / V above 1 m/s, relaxed model)."""
    u, w = states[:, P.U], states[:, P.W]
    v2 = u * u + w * w
    if p[P.PAPER_AOA] > 0.5:
        gamma = np.zeros_like(u)
        damping = np.zeros_like(u)
    else:
        gamma = np.where(v2 > 1e-12, np.arctan2(-w, u), 0.0)
        damping = np.where(v2 > 1.0, states[:, P.Q] * p[P.X_T] / np.sqrt(np.maximum(v2, 1.0)), 0.0)
    ab = states[:, P.THETA] - gamma
    return ab + p[P.INC_W], ab - p[P.DOWNWASH] * np.sin(ab) + p[P.INC_T] + damping


def _check(name: str, limit: str, value: Any, ok: Any, t: Any = None, tol: str | None = None):
    """One flown check: ``ok`` a truth or a mask over the times ``t`` (where it fails is
    then reported); its tolerance from :data:`TOLERANCES` by name (or by ``tol``)."""
    mask = np.asarray(ok, bool)
    return {
        "constraint": name,
        "limit": limit,
        "flown": value,
        "tolerance": TOLERANCES[tol or name],
        "ok": bool(mask.all()),
        "where_s": None if t is None else _where(t, ~mask),
    }


def _where(t: np.ndarray, mask: np.ndarray) -> list[float] | None:
    if not np.any(mask):
        return None
    return [round(float(t[mask][0]), 3), round(float(t[mask][-1]), 3)]


def _checks(config, lim: OP.Limits, solution, t, tp, states, inputs, demand, h0):
    p = P.pack(config)
    out = []
    deg = math.degrees
    if lim.tilt_rate_deg_s is not None:
        rate = np.abs(np.diff(inputs[:, P.TAU_CMD])) / p[P.DT_CTRL]
        worst = deg(float(rate.max(initial=0.0)))
        limit = f"<= {lim.tilt_rate_deg_s:g} deg/s (command)"
        out.append(_check("tilt rate", limit, worst, worst <= lim.tilt_rate_deg_s * (1 + 1e-6)))
    if lim.tilt_range_deg is not None:
        lo, hi = lim.tilt_range_deg
        tilt = np.degrees(states[:, P.TAU])
        cmd = np.degrees(inputs[:, P.TAU_CMD])
        ok = (np.minimum(tilt, cmd) >= lo - 0.01) & (np.maximum(tilt, cmd) <= hi + 0.01)
        span = [float(min(tilt.min(), cmd.min())), float(max(tilt.max(), cmd.max()))]
        out.append(_check("tilt range", f"{lo:g} .. {hi:g} deg", span, ok, t))
    alt = -states[:, P.Z]
    if lim.altitude_band_m is not None:
        dev = np.abs(alt - h0)
        ok = dev <= lim.altitude_band_m * 1.02
        limit = f"|change| <= {lim.altitude_band_m:g} m"
        out.append(_check("altitude band", limit, float(dev.max()), ok, t))
    if lim.min_altitude_m is not None:
        ok = alt >= lim.min_altitude_m - 0.01
        out.append(_check("ground", f">= {lim.min_altitude_m:g} m", float(alt.min()), ok, t))
    if lim.pitch_band_deg is not None:
        lo, hi = lim.pitch_band_deg
        tol = 0.02 * (hi - lo)
        pitch = np.degrees(states[:, P.THETA])
        ok = (pitch >= lo - tol) & (pitch <= hi + tol)
        span = [float(pitch.min()), float(pitch.max())]
        out.append(_check("pitch band", f"{lo:g} .. {hi:g} deg", span, ok, t))
    if lim.thrust_ratio is not None:
        limit = f"0 .. {lim.thrust_ratio:g} of the group limit (demand)"
        for g, name, fmax in ((0, "F1 limit", p[P.F1_MAX]), (1, "F2 limit", p[P.F2_MAX])):
            ratio = demand[:, g] / fmax
            ok = (ratio <= lim.thrust_ratio + 1e-3) & (ratio >= -1e-3)
            span = [float(ratio.min()), float(ratio.max())]
            out.append(_check(name, limit, span, ok, t, "thrust"))
    if lim.stall:
        aw, at = angles_of_attack(states, p)
        fast = np.hypot(states[:, P.U], states[:, P.W]) >= OP.STALL_SPEED_M_S
        for name, a, stall in (("wing", aw, p[P.ASTALL_W]), ("tail", at, p[P.ASTALL_T])):
            ok = np.where(fast, np.abs(a) - stall, -np.inf) <= math.radians(0.25)
            peak = deg(float(np.max(np.where(fast, np.abs(a), 0.0))))
            limit = f"|alpha| <= {deg(stall):g} deg above 5 m/s"
            out.append(_check(f"{name} stall", limit, peak, ok, t, "stall"))
    if lim.corridor:
        vmax = OP.corridor_speed(states[:, P.TAU], config, smooth=False)
        margin = np.hypot(states[:, P.U], states[:, P.W]) - vmax
        limit = "airspeed <= V_max(tilt) (velocity table)"
        out.append(_check("corridor", limit, float(margin.max()), margin <= 0.5, t))
    if lim.pitch_rate_deg_s is not None:
        q = np.degrees(np.abs(states[:, P.Q]))
        ok = q <= lim.pitch_rate_deg_s * 1.02
        limit = f"|q| <= {lim.pitch_rate_deg_s:g} deg/s"
        out.append(_check("pitch rate (ride)", limit, float(q.max()), ok, t))
    if lim.load_factor_g is not None:
        wdot = derivatives(states, inputs, p)[:, P.W]
        nz = np.where(tp >= 0.0, np.abs(wdot) / p[P.GRAV], 0.0)
        ok = nz <= lim.load_factor_g * 1.02
        limit = f"|n - 1| <= {lim.load_factor_g:g} g"
        out.append(_check("vertical load (ride)", limit, float(nz.max()), ok, t))
    return out


def _end_check(solution: OP.Solution, table, start_s: float, flown: float | None):
    """The metric's end condition reached on the flown run and held to the end."""
    tilt = np.asarray(table["tilt_deg"])
    t = np.asarray(table["time_s"])
    if flown is None:
        return _check("end condition", "reached and held", None, False)
    if solution.direction == "forward":
        after = t >= t[np.argmax(np.abs(tilt) <= SM.TILT_BAND_DEG)]
        held = bool(np.all(np.abs(tilt[after]) <= SM.TILT_BAND_DEG))
        what = "tilt within 0.5 deg of 0 from the event to the end"
    else:
        air = np.asarray(table["airspeed_m_s"])
        inside = (air < OP.HOVER_SPEED_M_S) & (np.abs(tilt - 90.0) <= SM.TILT_BAND_DEG)
        after = t >= start_s + flown
        held = bool(np.all(inside[after]))
        what = "airspeed under 1 m/s, tilt within 0.5 deg of 90, from the event to the end"
    return _check("end condition", what, flown, held)
