"""The one sample step: everything that happens in one control sample of one run.

:func:`sample_step` advances run ``k`` of a batch by one control sample:

1. disturbance: the wind and the Eq. 4 disturbance terms of this sample, and the thrust
   each group can give: the smaller of its thrust limit and what its engines' shaft power
   gives at the density, air-relative velocity and disk angle of the true state
   (momentum theory, :func:`tiltcli.physics.propulsion.rotor_thrust_at_power`), less a
   failed engine (:data:`NO_FAULT` for none);
2. feedback: the true state (``truth_feedback``) or the measurement / estimate the caller
   passes (an estimator loop), with its airspeed and forward acceleration;
3. control law and allocation (:func:`tiltcli.controllers.law.control_step`);
4. record: the row of :data:`tiltcli.sim.columns.RECORDED` (every ``record_every``-th
   sample into the run's table) and the summary (:func:`tiltcli.sim.summary.accumulate`,
   every sample);
5. divergence check on the true state just recorded;
6. plant: ``plant_substeps`` RK4 steps with the controls held (not after the last sample).

The batched engine (:mod:`tiltcli.sim.engine`), the estimator loop
(:mod:`tiltcli.sim.estimated`) and the linearisation (:mod:`tiltcli.sim.linearise`) all
call it; none keeps a copy of the loop. Its inputs travel as named tuples:
:class:`BatchInputs` (what a batch flies), :class:`tiltcli.controllers.law.ScheduleArrays`,
:class:`tiltcli.sim.summary.CorridorArrays`, :class:`Recording` (what comes out) and
:class:`RunState` (one run's working arrays). Python loops (the estimator loop, the
linearisation) call these functions directly: the hot path is compiled without reference
counting, and a compiled caller that counts references must not inline the step (it
would count them on every array the step touches, every sample: :func:`fly_run`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from tiltcli._runtime.jit import hot, njit
from tiltcli.controllers import law
from tiltcli.physics import gusts as G
from tiltcli.physics import params as P
from tiltcli.physics import propulsion as PR
from tiltcli.physics.atmosphere import density_scalar
from tiltcli.physics.fused import rk4_step, rk4_step_shared, state_trig
from tiltcli.physics.propulsion import thrust_line
from tiltcli.sim import columns as COL
from tiltcli.sim import summary as SM

OK, NAN, PITCH, GROUND, SATURATION = range(5)
REASONS = (
    "",
    "state became NaN or infinite",
    "pitch exceeded the configured limit (divergence.pitch_limit_deg)",
    "ground contact (altitude below divergence.min_altitude_m)",
    "thrust demand beyond the engines' limits for longer than divergence.saturation_time_s",
)


class BatchInputs(NamedTuple):
    """What a batch flies. Arrays whose leading axis has length 1 are shared by every run.

    x0 [N, 8]; params [N|1, N_PARAM]; ref_alt, ref_theta, ref_speed [N|1, n_steps + 1];
    conversion_dir, conversion_start_s, altitude_hold [N|1]; wind [N|1, n_steps + 1 | 1, 2]
    (forward, down, m/s); delta [N|1, n_steps + 1 | 1, 3] (Eq. 4 forces and moment);
    fault [N|1, 4]: an engine failure as (time [s], fraction of F1's maximum left,
    fraction of F2's maximum left, detection delay [s]): from its time the group gives at
    most that fraction; the allocation works within it once the delay has passed
    (:data:`NO_FAULT`: none); gust [N|1, 5]: a 1-cosine gust met at the aircraft's own
    airspeed (:data:`tiltcli.physics.gusts.NO_GUST`: none); turbulence [N|1, 5]: Dryden
    intensities and scales (:data:`tiltcli.physics.gusts.NO_TURBULENCE`: none) and noise
    [N|1, n_steps + 1 | 1, 3] its unit normals (row 0 the stationary initial state). The
    wind the aircraft meets is ``wind`` (a prescribed history) plus both fields."""

    x0: np.ndarray
    params: np.ndarray
    ref_alt: np.ndarray
    ref_theta: np.ndarray
    ref_speed: np.ndarray
    conversion_dir: np.ndarray
    conversion_start_s: np.ndarray
    altitude_hold: np.ndarray
    wind: np.ndarray
    delta: np.ndarray
    fault: np.ndarray
    gust: np.ndarray
    turbulence: np.ndarray
    noise: np.ndarray


#: the fault row of a run without a failure
NO_FAULT = (math.inf, 1.0, 1.0, 0.0)
FAULT_TIME, FAULT_F1_LEFT, FAULT_F2_LEFT, FAULT_DELAY = range(4)
# optional further columns of a fault row (a row of 4 columns: their defaults), written by
# :func:`tiltcli.sim.faults.fault_row`: the failed engine's thrust decay time constant
# [s] (0: at once); the fraction of the tilt actuator's rate left (1 healthy, 0 jammed);
# the reaction: abort when the airspeed at detection is below this [m/s] (-inf: always
# continue, +inf: always abort); frozen pitot (1: the law's airspeed held from the failure);
# altimeter error from the failure [m]; the abort's tilt schedule's knot count n; the
# share of an engine's power each turning rotor gets (cross-shafted: (N - 1) / N of it,
# 1 otherwise); then the abort's n speeds [m/s] and n tilts [rad]
(
    FAULT_DECAY_S,
    FAULT_TILT_RATE_LEFT,
    FAULT_ABORT_BELOW,
    FAULT_PITOT_FROZEN,
    FAULT_ALT_STEP,
    FAULT_BACK_N,
    FAULT_POWER_SHARE,
) = range(4, 11)
FAULT_BACK_KNOTS = 11
FAULT_DEFAULTS = (0.0, 1.0, -math.inf, 0.0, 0.0, 0.0, 1.0)
#: the reaction latched at detection (``rs.aux[AUX_REACTION]``)
UNDECIDED, CONTINUE, ABORT = 0.0, 1.0, 2.0


class Recording(NamedTuple):
    """What a batch writes: out [N, n_steps // record_every + 1, N_REC] (``record_every``
    > ``n_steps``: row 0 only); status [N] int; t_stop [N] (time of stop);
    summary [N, N_SUM] (every sample folded in)."""

    out: np.ndarray
    status: np.ndarray
    t_stop: np.ndarray
    summary: np.ndarray
    n_steps: int
    record_every: int


class RunState(NamedTuple):
    """One run's working arrays: true plant state, controls held over the sample, RK4
    work, controller state, scheduled gains, law diagnostics, the record row of this
    sample, the per-sample values of :data:`tiltcli.sim.columns.AUX_TIME` .., the
    summary being folded in, the state of the gust and turbulence fields
    (:data:`tiltcli.physics.gusts.ENV_GUST_S` ..)."""

    state: np.ndarray
    inputs: np.ndarray
    work: np.ndarray
    cs: np.ndarray
    gains: np.ndarray
    diag: np.ndarray
    row: np.ndarray
    aux: np.ndarray
    acc: np.ndarray
    env: np.ndarray


@njit(cache=True)
def new_run_state() -> RunState:
    """Working arrays of one run (the engine makes one per run, on its thread)."""
    return RunState(
        np.zeros(P.N_STATE),
        np.zeros(P.N_INPUT),
        np.zeros((5, P.N_STATE)),
        np.zeros(law.N_CS),
        np.zeros(P.N_GAIN),
        np.zeros(law.N_DIAG),
        np.zeros(COL.N_REC),
        np.zeros(COL.N_AUX),
        np.zeros(SM.N_SUM),
        np.zeros(G.N_ENV),
    )


@hot
def _row(idx: int, n: int) -> np.int64:
    """Row ``idx`` of an array with ``n`` rows, or row 0 of a shared (n = 1) array. One
    integer type on both paths (prange indices are unsigned)."""
    return np.int64(idx) if n > 1 else np.int64(0)


@hot(inline=True)
def _noise(run: BatchInputs, k: int, step: int, c: int) -> float:
    n = run.noise
    return n[_row(k, n.shape[0]), step if n.shape[1] > 1 else 0, c]


@hot(inline=True)
def load_disturbance(
    inputs: np.ndarray, run: BatchInputs, k: int, step: int, env: np.ndarray, t: float
) -> None:
    """Wind and Eq. 4 disturbance of run ``k`` at sample ``step`` (time ``t``) into
    ``inputs``: the prescribed wind plus the gust and turbulence fields at the state
    ``env`` (arrays with one row or one sample are shared by every run or held)."""
    wind, delta = run.wind, run.delta
    wk, dk = _row(k, wind.shape[0]), _row(k, delta.shape[0])
    wi = step if wind.shape[1] > 1 else 0
    di = step if delta.shape[1] > 1 else 0
    gust = run.gust[_row(k, run.gust.shape[0])]
    turb = run.turbulence[_row(k, run.turbulence.shape[0])]
    field_u, field_w = G.field_wind(env, t, gust, turb)
    inputs[P.WIND_U] = wind[wk, wi, 0] + field_u
    inputs[P.WIND_W] = wind[wk, wi, 1] + field_w
    inputs[P.DELTA_X] = delta[dk, di, 0]
    inputs[P.DELTA_Z] = delta[dk, di, 1]
    inputs[P.DELTA_THETA] = delta[dk, di, 2]


@hot(inline=True)
def true_airspeed(state: np.ndarray, inputs: np.ndarray) -> float:
    """|velocity - wind| [m/s] of the true state in the wind of ``inputs``."""
    return math.sqrt((state[P.U] - inputs[P.WIND_U]) ** 2 + (state[P.W] - inputs[P.WIND_W]) ** 2)


@hot(inline=True)
def _same(a: np.ndarray, b: np.ndarray, i: int) -> bool:
    """Whether slot ``i`` of ``a`` and ``b`` hold the same number (NaN: never)."""
    return a[i] == b[i]


@hot(inline=True)
def record_row(rs: RunState) -> None:
    """Fill ``rs.row`` from the sources named by :data:`tiltcli.sim.columns.RECORDED`."""
    for j in range(COL.N_REC):
        src, idx = COL.RECORD_SOURCE[j], COL.RECORD_INDEX[j]
        if src == COL.SRC_STATE:
            rs.row[j] = rs.state[idx]
        elif src == COL.SRC_INPUT:
            rs.row[j] = rs.inputs[idx]
        elif src == COL.SRC_LAW:
            rs.row[j] = rs.diag[idx]
        else:
            rs.row[j] = rs.aux[idx]


@hot
def divergence(state: np.ndarray, cs: np.ndarray, p: np.ndarray) -> int:
    """Divergence code of the (true) state just recorded: NaN, pitch past its limit, ground
    contact, or a thrust demand beyond the engines for too long; OK otherwise."""
    for i in range(P.N_STATE):
        if not math.isfinite(state[i]):
            return NAN
    if abs(state[P.THETA]) > p[P.PITCH_LIMIT]:
        return PITCH
    if -state[P.Z] < p[P.MIN_ALT]:
        return GROUND
    if cs[law.CS_SAT_S] > p[P.SAT_TIME]:
        return SATURATION
    return OK


@hot(inline=True)
def fault_value(f: np.ndarray, j: int) -> float:
    """Column ``j`` of fault row ``f``, or its default when the row is shorter."""
    return f[j] if f.shape[0] > j else FAULT_DEFAULTS[j - FAULT_DECAY_S]


@hot(inline=True)
def _left(fraction: float, since_s: float, decay_s: float) -> float:
    """Fraction of a group left ``since_s`` after the failure: the failed engines' share
    decays first-order with time constant ``decay_s`` (0: at once)."""
    if decay_s <= 0.0 or fraction >= 1.0:
        return fraction
    return fraction + (1.0 - fraction) * math.exp(-since_s / decay_s)


@hot(inline=True)
def group_fractions(run: BatchInputs, k: int, t: float, known: bool) -> tuple:
    """(F1 share, F2 share, engine power share) left at time ``t``: the fractions of each
    group's rotors turning and of an engine's power each of them gets (1, 1, 1 before
    the failure or without one). ``known``: as the allocation knows them, the whole loss
    from the failure's detection on (it learns that the engine is out, not how far its
    thrust has decayed); otherwise what the plant gets, the failed engines' share
    decaying first-order (:data:`FAULT_DECAY_S`)."""
    f = run.fault[_row(k, run.fault.shape[0])]
    since = f[FAULT_TIME] + (f[FAULT_DELAY] if known else 0.0)
    if t < since:
        return 1.0, 1.0, 1.0
    share = fault_value(f, FAULT_POWER_SHARE)
    if known:
        return f[FAULT_F1_LEFT], f[FAULT_F2_LEFT], share
    decay = fault_value(f, FAULT_DECAY_S)
    dt = t - since
    return (
        _left(f[FAULT_F1_LEFT], dt, decay),
        _left(f[FAULT_F2_LEFT], dt, decay),
        _left(share, dt, decay),
    )


@hot(inline=True)
def group_limits(run: BatchInputs, k: int, t: float, p: np.ndarray, known: bool) -> tuple:
    """(F1, F2) thrust limits [N] of the groups at time ``t``, less a failed engine
    (:func:`group_fractions`), before any power limit."""
    a, b, _ = group_fractions(run, k, t, known)
    return p[P.F1_MAX] * a, p[P.F2_MAX] * b


@hot(inline=True)
def rotor_limit(rs: RunState, p: np.ndarray, power_w: float, slot: int, inflow: tuple, rho: float):
    """The thrust [N] one rotor gets from shaft power ``power_w`` at the sample's inflow,
    its induced velocity kept in ``rs.aux[slot]`` to start the next sample's solve."""
    thrust, vi = PR.rotor_thrust_at_power(power_w, inflow[0], inflow[1], rho, p, rs.aux[slot])
    rs.aux[slot] = vi
    return thrust


@hot(inline=True)
def engine_limits(
    run: BatchInputs,
    k: int,
    t: float,
    p: np.ndarray,
    rs: RunState,
    inflow: tuple,
    rho: float,
    known: bool,
    rotor_healthy: float,
) -> tuple:
    """(F1, F2) the groups can give at time ``t`` [N]: the smaller of the thrust limit
    and what the engines' power gives (``model.power_limit = "on"``), each less a failed
    engine. ``rotor_healthy``: one rotor's power-limited thrust with its own engine's
    power (:func:`rotor_limit`); a cross-shafted failure (power share < 1) solves again."""
    a, b, share = group_fractions(run, k, t, known)
    f1, f2 = p[P.F1_MAX] * a, p[P.F2_MAX] * b
    if p[P.POWER_ON] > 0.5:
        rotor = rotor_healthy
        if share < 1.0:
            slot = COL.AUX_VI_KNOWN if known else COL.AUX_VI_SHARE
            rotor = rotor_limit(rs, p, share * PR.rotor_power_available(rho, p), slot, inflow, rho)
        f1 = min(f1, p[P.N_WING] * a * rotor)
        f2 = min(f2, p[P.N_TAIL] * b * rotor)
    return f1, f2


@hot(inline=True)
def record_power(
    rs: RunState, p: np.ndarray, share: tuple, inflow: tuple, rho: float, rotor_avail: float
) -> None:
    """Shaft power required by each group's thrust this sample and the power its engines
    have (``rs.aux[AUX_P1 ..]``), by the model the limit is solved with
    (:func:`tiltcli.physics.propulsion.rotor_power`): the group's thrust shared equally by
    its turning rotors, each rotor driven by ``share[2]`` of an engine."""
    for g in range(2):
        n = (p[P.N_WING] if g == 0 else p[P.N_TAIL]) * share[g]
        thrust = rs.inputs[P.F1 if g == 0 else P.F2]
        slot = COL.AUX_VI_1 if g == 0 else COL.AUX_VI_2
        power = 0.0
        if n > 0.0:
            per_rotor, vi = PR.rotor_power(thrust / n, inflow[0], inflow[1], rho, p, rs.aux[slot])
            rs.aux[slot] = vi
            power = n * per_rotor
        rs.aux[COL.AUX_P1 if g == 0 else COL.AUX_P2] = power
        rs.aux[COL.AUX_P1_AVAIL if g == 0 else COL.AUX_P2_AVAIL] = n * share[2] * rotor_avail


@hot(inline=True)
def react(run: BatchInputs, k: int, t: float, airspeed: float, aux: np.ndarray) -> bool:
    """Whether run ``k`` aborts at time ``t``: at the first sample after the failure's
    detection the reaction is latched in ``aux[AUX_REACTION]`` (abort when the airspeed
    is below :data:`FAULT_ABORT_BELOW`), and kept to the end of the run."""
    if aux[COL.AUX_REACTION] == UNDECIDED:
        f = run.fault[_row(k, run.fault.shape[0])]
        if t >= f[FAULT_TIME] + f[FAULT_DELAY]:
            below = airspeed < fault_value(f, FAULT_ABORT_BELOW)
            aux[COL.AUX_REACTION] = ABORT if below else CONTINUE
    return aux[COL.AUX_REACTION] == ABORT


@hot(inline=True)
def abort_schedule(run: BatchInputs, k: int, sched: law.ScheduleArrays) -> law.ScheduleArrays:
    """The tilt schedule an aborting run flies: the back-conversion's, carried in its
    fault row (the batch's own when the row has none)."""
    f = run.fault[_row(k, run.fault.shape[0])]
    n = int(fault_value(f, FAULT_BACK_N))
    if n < 2:
        return sched
    a = FAULT_BACK_KNOTS
    return law.ScheduleArrays(sched.knot_tilt, sched.knot_gains, f[a : a + n], f[a + n : a + 2 * n])


@hot(inline=True)
def aborted(cmd: law.Command) -> law.Command:
    """``cmd`` turned into the abort's: back-conversion to hover (speed reference 0)."""
    return law.Command(
        cmd.altitude_m,
        cmd.pitch_rad,
        0.0,
        -1.0,
        cmd.altitude_hold,
        cmd.f1_max_n,
        cmd.f2_max_n,
        cmd.broken_loop,
        cmd.broken_value,
        cmd.f1_rated_n,
        cmd.f2_rated_n,
    )


@hot(inline=True)
def sensed(
    run: BatchInputs, k: int, t: float, feedback: np.ndarray, airspeed: float, rs: RunState
) -> tuple:
    """(state, airspeed) the law sees under a sensor failure of run ``k``: the pitot
    frozen at its reading at the failure, the altimeter off by :data:`FAULT_ALT_STEP`
    (the state copied into the RK4 scratch row ``rs.work[4]``, free until the plant
    step). Unchanged before the failure or without one."""
    f = run.fault[_row(k, run.fault.shape[0])]
    if t < f[FAULT_TIME]:
        return feedback, airspeed
    if fault_value(f, FAULT_PITOT_FROZEN) > 0.5:
        if math.isnan(rs.aux[COL.AUX_FROZEN_AIRSPEED]):
            rs.aux[COL.AUX_FROZEN_AIRSPEED] = airspeed
        airspeed = rs.aux[COL.AUX_FROZEN_AIRSPEED]
    step_m = fault_value(f, FAULT_ALT_STEP)
    if step_m != 0.0:
        out = rs.work[4]
        for i in range(P.N_STATE):
            out[i] = feedback[i]
        out[P.Z] = feedback[P.Z] - step_m  # z down: the altimeter reads step_m high
        return out, airspeed
    return feedback, airspeed


@hot(inline=True)
def tilt_known(run: BatchInputs, k: int, t: float, tau: float, rs: RunState, p: np.ndarray):
    """A failed tilt actuator as the law knows it, from the failure's detection: its tilt
    command is kept within what the actuator can reach from the measured tilt ``tau`` in
    one sample (jammed: the measured tilt itself), so the tilt loop asks no more than the
    actuator gives and the reaction-torque term of Eq. 9 (J_r tau_ddot, predicted from
    the command) does not act on a servo that cannot follow."""
    f = run.fault[_row(k, run.fault.shape[0])]
    left = fault_value(f, FAULT_TILT_RATE_LEFT)
    if left >= 1.0 or t < f[FAULT_TIME] + f[FAULT_DELAY]:
        return
    reach = left * p[P.TAU_RATE_MAX] * p[P.DT_CTRL]
    rs.cs[law.CS_TAU_C] = min(max(rs.cs[law.CS_TAU_C], tau - reach), tau + reach)


@hot(inline=True)
def tilt_actuator(run: BatchInputs, k: int, t: float, before: float, rs: RunState, h: float):
    """A failed tilt actuator of run ``k`` after one plant step of ``h`` [s] from tilt
    ``before``: the nacelles move at most the fraction :data:`FAULT_TILT_RATE_LEFT` of
    ``tilt.rate_max_deg_s`` (0: jammed where they are)."""
    f = run.fault[_row(k, run.fault.shape[0])]
    left = fault_value(f, FAULT_TILT_RATE_LEFT)
    if left >= 1.0 or t < f[FAULT_TIME]:
        return
    p = run.params[_row(k, run.params.shape[0])]
    rate = left * p[P.TAU_RATE_MAX]
    rs.state[P.TAU] = before + min(max(rs.state[P.TAU] - before, -rate * h), rate * h)
    rs.state[P.TAU_DOT] = min(max(rs.state[P.TAU_DOT], -rate), rate)


@hot(inline=True)
def command(
    run: BatchInputs, k: int, step: int, t: float, p: np.ndarray, limits: tuple
) -> law.Command:
    """The references of run ``k`` at sample ``step`` (time ``t``), with the limits
    ``limits`` the law knows (:func:`engine_limits`)."""
    cdir = run.conversion_dir[_row(k, run.conversion_dir.shape[0])]
    cstart = run.conversion_start_s[_row(k, run.conversion_start_s.shape[0])]
    conv = cdir if (cdir != 0.0 and t >= cstart) else 0.0
    f1_max, f2_max = limits
    f1_rated, f2_rated = group_limits(run, k, t, p, True)
    return law.Command(
        run.ref_alt[_row(k, run.ref_alt.shape[0]), step],
        run.ref_theta[_row(k, run.ref_theta.shape[0]), step],
        run.ref_speed[_row(k, run.ref_speed.shape[0]), step],
        conv,
        run.altitude_hold[_row(k, run.altitude_hold.shape[0])],
        f1_max,
        f2_max,
        0,  # no loop broken in flight
        0.0,
        f1_rated,
        f2_rated,
    )


@hot
def start_run(k: int, run: BatchInputs, rs: RunState) -> None:
    """Run ``k``'s initial state and controller (integrators and filters at zero, the
    tilt command at the tilt flown)."""
    for i in range(P.N_STATE):
        rs.state[i] = run.x0[k, i]
    for i in range(P.N_INPUT):
        rs.inputs[i] = 0.0
    law.init_controller(rs.cs, rs.state, run.params[_row(k, run.params.shape[0])])
    rs.aux[COL.AUX_REACTION] = UNDECIDED
    rs.aux[COL.AUX_FROZEN_AIRSPEED] = math.nan
    for slot in range(COL.AUX_VI_LIM, COL.AUX_VI_KNOWN + 1):
        rs.aux[slot] = math.nan  # the power solves start cold
    rs.env[G.ENV_GUST_S] = 0.0
    G.dryden_start(rs.env, _noise(run, k, 0, 0), _noise(run, k, 0, 1), _noise(run, k, 0, 2))


@hot(inline=True)
def _law(
    feedback: np.ndarray,
    air_feedback: float,
    accel: float,
    cmd: law.Command,
    sched: law.ScheduleArrays,
    rs: RunState,
    p: np.ndarray,
    rho: float,
    trig: tuple,
) -> tuple:
    """:func:`tiltcli.controllers.law.control_step_shared` on run state ``rs``."""
    return law.control_step_shared(
        feedback, air_feedback, accel, cmd, sched, rs.cs, p, rs.gains, rs.inputs, rs.diag, rho, trig
    )


@hot(inline=True)
def _control(
    run: BatchInputs,
    k: int,
    t: float,
    sched: law.ScheduleArrays,
    rs: RunState,
    p: np.ndarray,
    cmd: law.Command,
    feedback: np.ndarray,
    air_feedback: float,
    accel: float,
    trig0: tuple,
    rho0: float,
) -> tuple:
    """The law's sample (the abort's command and schedule once the reaction is to abort).
    ``trig0``, ``rho0``: :func:`~tiltcli.physics.fused.state_trig` and density of the
    true state. Returns (the command flown, the law's Eq. 1 force and moment, whether
    those are the plant's first RK4 stage's). The law's sines, cosines and density are
    the plant's when it sees the true attitude and altitude, and its Eq. 1 evaluation
    too when it sees the true velocity and there is no wind (the law knows none):
    computed once, bit for bit."""
    same = _same(feedback, rs.state, P.THETA) and _same(feedback, rs.state, P.TAU)
    same = same and _same(feedback, rs.state, P.Z)
    trig = trig0 if same else state_trig(feedback, p)
    rho = rho0 if same else density_scalar(-feedback[P.Z])
    if react(run, k, t, air_feedback, rs.aux):
        cmd = aborted(cmd)
        aero0 = _law(
            feedback, air_feedback, accel, cmd, abort_schedule(run, k, sched), rs, p, rho, trig
        )
    else:
        aero0 = _law(feedback, air_feedback, accel, cmd, sched, rs, p, rho, trig)
    same = same and _same(feedback, rs.state, P.Q) and _same(feedback, rs.state, P.U)
    same = same and _same(feedback, rs.state, P.W)
    no_wind = rs.inputs[P.WIND_U] == 0.0 and rs.inputs[P.WIND_W] == 0.0
    return cmd, aero0, same and no_wind


@hot(inline=True)
def _plant(
    run: BatchInputs,
    k: int,
    t: float,
    rs: RunState,
    p: np.ndarray,
    trig0: tuple,
    rho0: float,
    aero0: tuple,
    shared: bool,
) -> None:
    """``plant_substeps`` RK4 steps with the controls held, the first from the sample's
    sines, cosines, density and (``shared``) Eq. 1 evaluation (:func:`_control`)."""
    n_sub = int(p[P.SUBSTEPS])
    h_sub = p[P.DT_CTRL] / n_sub
    for i in range(n_sub):
        before = rs.state[P.TAU]
        if i == 0:
            rk4_step_shared(rs.state, rs.inputs, p, h_sub, rs.work, trig0, rho0, aero0, shared)
        else:
            rk4_step(rs.state, rs.inputs, p, h_sub, rs.work)
        tilt_actuator(run, k, t, before, rs, h_sub)


@hot(inline=True)
def sample_step(
    k: int,
    step: int,
    run: BatchInputs,
    sched: law.ScheduleArrays,
    corr: SM.CorridorArrays,
    rs: RunState,
    rec: Recording,
    truth_feedback: bool,
    meas: np.ndarray,
    meas_airspeed: float,
    accel_meas: float,
) -> int:
    """Advance run ``k`` by control sample ``step`` (see the module docstring). With
    ``truth_feedback`` the law sees the true state and airspeed (``meas`` and
    ``meas_airspeed`` unused) and differences the forward acceleration; otherwise it sees
    ``meas``, ``meas_airspeed`` and ``accel_meas`` (NaN: differenced). Returns the
    divergence code of the sample (the plant is not advanced past a divergence)."""
    p = run.params[_row(k, run.params.shape[0])]
    t = step * p[P.DT_CTRL]
    load_disturbance(rs.inputs, run, k, step, rs.env, t)
    airspeed = true_airspeed(rs.state, rs.inputs)
    # the engines' limits at the true state (their power is measured by the engines
    # themselves, torque and temperature, not inferred from air data): held over the
    # sample, as the thrust is; the inflow through the disks is the air-relative velocity
    trig0, rho0 = state_trig(rs.state, p), density_scalar(-rs.state[P.Z])
    sphi, cphi = thrust_line(trig0[0], trig0[1], trig0[2], trig0[3])
    inflow = PR.inflow_components(
        rs.state[P.U] - rs.inputs[P.WIND_U], rs.state[P.W] - rs.inputs[P.WIND_W], sphi, cphi
    )
    rotor_avail = PR.rotor_power_available(rho0, p)
    rotor = 0.0
    if p[P.POWER_ON] > 0.5:
        rotor = rotor_limit(rs, p, rotor_avail, COL.AUX_VI_LIM, inflow, rho0)
    cmd = command(run, k, step, t, p, engine_limits(run, k, t, p, rs, inflow, rho0, True, rotor))
    feedback = rs.state if truth_feedback else meas
    air_feedback = airspeed if truth_feedback else meas_airspeed
    accel = math.nan if truth_feedback else accel_meas
    if truth_feedback:  # an estimator loop corrupts the measurements its filter is given
        feedback, air_feedback = sensed(run, k, t, feedback, air_feedback, rs)
    tilt_known(run, k, t, feedback[P.TAU], rs, p)
    cmd, aero0, shared = _control(
        run, k, t, sched, rs, p, cmd, feedback, air_feedback, accel, trig0, rho0
    )
    # a failed engine gives nothing, and no group more than its engines' power gives: the
    # group delivers at most what is left of it
    f1_left, f2_left = engine_limits(run, k, t, p, rs, inflow, rho0, False, rotor)
    rs.inputs[P.F1] = min(rs.inputs[P.F1], f1_left)
    rs.inputs[P.F2] = min(rs.inputs[P.F2], f2_left)
    record_power(rs, p, group_fractions(run, k, t, False), inflow, rho0, rotor_avail)
    rs.aux[COL.AUX_F1_MAX] = f1_left
    rs.aux[COL.AUX_F2_MAX] = f2_left
    rs.aux[COL.AUX_TIME] = t
    rs.aux[COL.AUX_AIRSPEED] = airspeed
    # the altitude the law flew to: the command and the back-conversion's altitude plan
    rs.aux[COL.AUX_ALT_REF] = cmd.altitude_m + law.back_altitude_plan(rs.cs, p)[0]
    rs.aux[COL.AUX_SPEED_REF] = law.tracked_speed(rs.cs, rs.diag, cmd.conversion, cmd.speed_m_s)
    record_row(rs)
    if step % rec.record_every == 0:
        j = step // rec.record_every
        for c in range(COL.N_REC):
            rec.out[k, j, c] = rs.row[c]
    backward = run.conversion_dir[_row(k, run.conversion_dir.shape[0])] < 0.0
    start_deg, end_deg = (0.0, 90.0) if backward else (90.0, 0.0)
    SM.accumulate(rs.acc, step, rs.row, corr, start_deg, end_deg)
    code = divergence(rs.state, rs.cs, p)
    if code != OK or step == rec.n_steps:
        return code
    # the aircraft moves on through the gust and the turbulence at its own airspeed
    nxt = step + 1
    G.advance_fields(
        rs.env,
        t,
        p[P.DT_CTRL],
        airspeed,
        run.gust[_row(k, run.gust.shape[0])],
        run.turbulence[_row(k, run.turbulence.shape[0])],
        _noise(run, k, nxt, 0),
        _noise(run, k, nxt, 1),
        _noise(run, k, nxt, 2),
    )
    _plant(run, k, t, rs, p, trig0, rho0, aero0, shared)
    return OK


@hot
def finish_run(
    k: int, step: int, code: int, run: BatchInputs, rs: RunState, rec: Recording
) -> None:
    """Close run ``k`` after sample ``step``: status, stop time, the summary; rows after a
    stop are not flown and are NaN (only they are filled, not the whole array)."""
    p = run.params[_row(k, run.params.shape[0])]
    rec.status[k] = code
    rec.t_stop[k] = step * p[P.DT_CTRL] if code != OK else rec.n_steps * p[P.DT_CTRL]
    if code != OK:
        for j in range(step // rec.record_every + 1, rec.out.shape[1]):
            for c in range(COL.N_REC):
                rec.out[k, j, c] = np.nan
    for i in range(SM.N_SUM):
        rec.summary[k, i] = rs.acc[i]


@hot
def fly_run(
    k: int,
    run: BatchInputs,
    sched: law.ScheduleArrays,
    corr: SM.CorridorArrays,
    rs: RunState,
    rec: Recording,
) -> None:
    """Fly run ``k`` from its start to its end or its divergence, one sample step at a
    time. (Compiled without reference counting, with the step inlined: a caller that
    counts references would count them on every array the step touches, every sample.)"""
    start_run(k, run, rs)
    code, step = fly_steps(k, 0, rec.n_steps + 1, run, sched, corr, rs, rec)
    finish_run(k, step, code, run, rs, rec)


@hot
def fly_steps(
    k: int,
    first: int,
    last: int,
    run: BatchInputs,
    sched: law.ScheduleArrays,
    corr: SM.CorridorArrays,
    rs: RunState,
    rec: Recording,
) -> tuple[int, int]:
    """Samples ``first`` to ``last - 1`` of run ``k``, everything kept in ``rs`` and
    ``rec``: ``(code, step)``, the step it stopped at (``last - 1`` when every sample was
    OK). :func:`fly_run` is one call from 0; :func:`tiltcli.sim.aot.fly_in_parts` flies a
    long run in several, so that signals are handled between them."""
    for step in range(first, last):
        code = sample_step(k, step, run, sched, corr, rs, rec, True, rs.state, 0.0, 0.0)
        if code != OK:
            return code, step
    return OK, last - 1
