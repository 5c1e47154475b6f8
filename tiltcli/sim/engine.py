"""The batched fixed-step engine (numba).

Plant: classical RK4 on :func:`tiltcli.physics.dynamics.derivatives_into`, ``plant_substeps``
steps per control sample. Controller: :func:`tiltcli.controllers.law.control_step`,
sampled and held at ``rate_hz`` (a digital controller, as flown). Every run of a batch has
its own parameter vector, references, disturbances and initial state; one compiled call
flies them all. A run that diverges stops; what it computed is kept and the remaining
rows are NaN.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from tiltcli.controllers import law
from tiltcli.jit import hot
from tiltcli.physics import params as P
from tiltcli.physics.dynamics import rk4_step

# recorded columns
(
    R_TIME,
    R_X,
    R_ALT,
    R_U,
    R_W,
    R_AIRSPEED,
    R_THETA,
    R_Q,
    R_TAU,
    R_TAU_DOT,
    R_TAU_CMD,
    R_TAU_DES,
    R_F1,
    R_F2,
    R_ALT_REF,
    R_THETA_CMD,
    R_SPEED_REF,
    R_MODE,
    R_LAMBDA,
    R_SATURATED,
    R_WIND_U,
    R_WIND_W,
) = range(22)
N_REC = 22

OK, NAN, PITCH, GROUND, SATURATION = range(5)
REASONS = (
    "",
    "state became NaN or infinite",
    "pitch exceeded the configured limit (divergence.pitch_limit_deg)",
    "ground contact (altitude below divergence.min_altitude_m)",
    "thrust demand beyond the engines' limits for longer than divergence.saturation_time_s",
)

# per-run summary, accumulated at every control sample whatever is recorded (a campaign
# needs only these, not the 6001 x 22 rows of a run); over the samples flown, NaN if a
# NaN was met, exactly the values tiltcli.sim.metrics computes from the full-rate table
(
    S_ALT0,
    S_PITCH0_DEG,
    S_MAX_ALT_DEV,
    S_MAX_ALT_REF_DEV,
    S_MAX_PITCH_DEV_DEG,
    S_PEAK_F1,
    S_PEAK_F2,
    S_MAX_DF1,
    S_MAX_DF2,
    S_T_LEFT,
    S_T_REACHED,
    S_FINAL_AIRSPEED,
    S_MAX_WIND_U,
    S_MAX_WIND_W,
    S_LEFT_CORRIDOR,
    S_F1_PREV,
    S_F2_PREV,
) = range(17)
N_SUM = 17
RAD2DEG = 180.0 / math.pi  # numpy.degrees multiplies by exactly this
TILT_BAND_DEG = 0.5  # metrics.transition_metrics: tilt within 0.5 deg of an end


@hot
def _row(idx: int, n: int) -> np.int64:
    """Row ``idx`` of an array with ``n`` rows, or row 0 of a shared (n = 1) array. One
    integer type on both paths (prange indices are unsigned)."""
    return np.int64(idx) if n > 1 else np.int64(0)


@hot
def load_disturbance(
    inputs: np.ndarray, wind: np.ndarray, delta: np.ndarray, k: int, step: int
) -> None:
    """Wind and Eq. 4 disturbance of run ``k`` at sample ``step`` into ``inputs`` (arrays
    with one row or one sample are shared by every run or held over the run)."""
    wk, dk = _row(k, wind.shape[0]), _row(k, delta.shape[0])
    wi = step if wind.shape[1] > 1 else 0
    di = step if delta.shape[1] > 1 else 0
    inputs[P.WIND_U] = wind[wk, wi, 0]
    inputs[P.WIND_W] = wind[wk, wi, 1]
    inputs[P.DELTA_X] = delta[dk, di, 0]
    inputs[P.DELTA_Z] = delta[dk, di, 1]
    inputs[P.DELTA_THETA] = delta[dk, di, 2]


@hot
def record(
    out: np.ndarray,
    k: int,
    j: int,
    t: float,
    state: np.ndarray,
    inputs: np.ndarray,
    diag: np.ndarray,
    airspeed: float,
    altitude_ref: float,
    speed_ref: float,
) -> None:
    """Write recorded row ``out[k, j]`` (the R_* columns) of the sample at time ``t``
    (by index, not through a row view: a view would touch the shared array's reference
    count from every thread)."""
    o = out[k, j]
    o[R_TIME] = t
    o[R_X] = state[P.X]
    o[R_ALT] = -state[P.Z]
    o[R_U] = state[P.U]
    o[R_W] = state[P.W]
    o[R_AIRSPEED] = airspeed
    o[R_THETA] = state[P.THETA]
    o[R_Q] = state[P.Q]
    o[R_TAU] = state[P.TAU]
    o[R_TAU_DOT] = state[P.TAU_DOT]
    o[R_TAU_CMD] = inputs[P.TAU_CMD]
    o[R_TAU_DES] = diag[law.D_TAU_DES]
    o[R_F1] = inputs[P.F1]
    o[R_F2] = inputs[P.F2]
    o[R_ALT_REF] = altitude_ref
    o[R_THETA_CMD] = diag[law.D_THETA_CMD]
    o[R_SPEED_REF] = speed_ref
    o[R_MODE] = diag[law.D_MODE]
    o[R_LAMBDA] = diag[law.D_LAMBDA]
    o[R_SATURATED] = diag[law.D_SATURATED]
    o[R_WIND_U] = inputs[P.WIND_U]
    o[R_WIND_W] = inputs[P.WIND_W]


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


@hot
def nanmax(a: float, b: float) -> float:
    """max(a, b) that keeps a NaN once met (numpy.max semantics over a series)."""
    if a != a:
        return a
    return b if (b != b or b > a) else a


@hot
def interp(x: float, xp: np.ndarray, fp: np.ndarray) -> float:
    """numpy.interp for one value, the same arithmetic (so the same float): held outside
    ``xp``, the end value at an end knot, NaN for NaN."""
    n = xp.shape[0]
    if x != x:
        return x
    if x < xp[0]:
        return fp[0]
    if x > xp[n - 1]:
        return fp[n - 1]
    if x == xp[n - 1]:
        return fp[n - 1]
    lo, hi = 0, n - 1  # xp[lo] <= x < xp[hi]
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    if xp[lo] == x:
        return fp[lo]
    slope = (fp[lo + 1] - fp[lo]) / (xp[lo + 1] - xp[lo])
    y = slope * (x - xp[lo]) + fp[lo]
    if y != y:
        y = slope * (x - xp[lo + 1]) + fp[lo + 1]
        if y != y and fp[lo] == fp[lo + 1]:
            y = fp[lo]
    return y


@hot
def outside_corridor(
    tilt_deg: float, airspeed: float, speed: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> bool:
    """Whether a converting sample (0.5 < tilt < 89.5 deg) lies outside the safe corridor
    (``lo``/``hi`` tilt bounds [deg] against ``speed``, missing bounds as +inf/-inf);
    speeds beyond the corridor's grid do not count."""
    if not (0.5 < tilt_deg < 89.5):
        return False
    if airspeed > speed[speed.shape[0] - 1]:
        return False
    lo_i = interp(airspeed, speed, lo)
    hi_i = interp(airspeed, speed, hi)
    return (
        tilt_deg < lo_i - 1e-9
        or tilt_deg > hi_i + 1e-9
        or not math.isfinite(lo_i)
        or not math.isfinite(hi_i)
    )


@hot
def accumulate(
    acc: np.ndarray,
    step: int,
    t: float,
    state: np.ndarray,
    inputs: np.ndarray,
    airspeed: float,
    altitude_ref: float,
    tilt_start_deg: float,
    tilt_end_deg: float,
    corr_speed: np.ndarray,
    corr_lo: np.ndarray,
    corr_hi: np.ndarray,
) -> None:
    """Fold control sample ``step`` (state as recorded) into the run's summary ``acc``."""
    alt = -state[P.Z]
    pitch_deg = state[P.THETA] * RAD2DEG
    tilt_deg = state[P.TAU] * RAD2DEG
    f1, f2 = inputs[P.F1], inputs[P.F2]
    if step == 0:
        acc[S_ALT0] = alt
        acc[S_PITCH0_DEG] = pitch_deg
        for i in (S_MAX_ALT_DEV, S_MAX_ALT_REF_DEV, S_MAX_PITCH_DEV_DEG, S_PEAK_F1, S_PEAK_F2):
            acc[i] = -np.inf
        for i in (S_MAX_DF1, S_MAX_DF2, S_MAX_WIND_U, S_MAX_WIND_W):
            acc[i] = -np.inf
        acc[S_T_LEFT] = np.nan
        acc[S_T_REACHED] = np.nan
        acc[S_LEFT_CORRIDOR] = 0.0 if corr_speed.shape[0] > 0 else np.nan
    else:
        acc[S_MAX_DF1] = nanmax(acc[S_MAX_DF1], abs(f1 - acc[S_F1_PREV]))
        acc[S_MAX_DF2] = nanmax(acc[S_MAX_DF2], abs(f2 - acc[S_F2_PREV]))
    acc[S_F1_PREV], acc[S_F2_PREV] = f1, f2
    acc[S_MAX_ALT_DEV] = nanmax(acc[S_MAX_ALT_DEV], abs(alt - acc[S_ALT0]))
    acc[S_MAX_ALT_REF_DEV] = nanmax(acc[S_MAX_ALT_REF_DEV], abs(alt - altitude_ref))
    acc[S_MAX_PITCH_DEV_DEG] = nanmax(acc[S_MAX_PITCH_DEV_DEG], abs(pitch_deg - acc[S_PITCH0_DEG]))
    acc[S_PEAK_F1] = nanmax(acc[S_PEAK_F1], f1)
    acc[S_PEAK_F2] = nanmax(acc[S_PEAK_F2], f2)
    acc[S_MAX_WIND_U] = nanmax(acc[S_MAX_WIND_U], abs(inputs[P.WIND_U]))
    acc[S_MAX_WIND_W] = nanmax(acc[S_MAX_WIND_W], abs(inputs[P.WIND_W]))
    if acc[S_T_LEFT] != acc[S_T_LEFT] and abs(tilt_deg - tilt_start_deg) > TILT_BAND_DEG:
        acc[S_T_LEFT] = t
    if (
        acc[S_T_LEFT] == acc[S_T_LEFT]
        and acc[S_T_REACHED] != acc[S_T_REACHED]
        and abs(tilt_deg - tilt_end_deg) <= TILT_BAND_DEG
    ):
        acc[S_T_REACHED] = t
    acc[S_FINAL_AIRSPEED] = airspeed
    if acc[S_LEFT_CORRIDOR] == 0.0 and outside_corridor(
        tilt_deg, airspeed, corr_speed, corr_lo, corr_hi
    ):
        acc[S_LEFT_CORRIDOR] = 1.0


@njit(cache=True)
def _fly_run(
    k: int,
    x0: np.ndarray,
    params: np.ndarray,
    knot_tilt: np.ndarray,
    knot_gains: np.ndarray,
    sched_speed: np.ndarray,
    sched_tilt: np.ndarray,
    ref_alt: np.ndarray,
    ref_theta: np.ndarray,
    ref_speed: np.ndarray,
    conversion_dir: np.ndarray,
    conversion_start_s: np.ndarray,
    altitude_hold: np.ndarray,
    wind: np.ndarray,
    delta: np.ndarray,
    n_steps: int,
    record_every: int,
    out: np.ndarray,
    status: np.ndarray,
    t_stop: np.ndarray,
    corr_speed: np.ndarray,
    corr_lo: np.ndarray,
    corr_hi: np.ndarray,
    summary: np.ndarray,
) -> None:
    """Fly run ``k`` of the batch (arguments as :func:`run_batch`)."""
    acc = np.empty(N_SUM)
    state = np.empty(P.N_STATE)
    inputs = np.zeros(P.N_INPUT)
    work = np.empty((5, P.N_STATE))
    cs = np.zeros(law.N_CS)
    gains = np.empty(P.N_GAIN)
    diag = np.zeros(law.N_DIAG)
    p = params[_row(k, params.shape[0])]
    dt = p[P.DT_CTRL]
    n_sub = int(p[P.SUBSTEPS])
    h_sub = dt / n_sub
    for i in range(P.N_STATE):
        state[i] = x0[k, i]
    law.init_controller(cs, state, p)
    ra, rt, rs = (
        _row(k, ref_alt.shape[0]),
        _row(k, ref_theta.shape[0]),
        _row(k, ref_speed.shape[0]),
    )
    cdir = conversion_dir[_row(k, conversion_dir.shape[0])]
    cstart = conversion_start_s[_row(k, conversion_start_s.shape[0])]
    ahold = altitude_hold[_row(k, altitude_hold.shape[0])]
    tilt_start, tilt_end = (0.0, 90.0) if cdir < 0.0 else (90.0, 0.0)
    status[k] = OK
    t_stop[k] = n_steps * dt
    for step in range(n_steps + 1):
        t = step * dt
        load_disturbance(inputs, wind, delta, k, step)
        airspeed = math.sqrt(
            (state[P.U] - inputs[P.WIND_U]) ** 2 + (state[P.W] - inputs[P.WIND_W]) ** 2
        )
        conv = cdir if (cdir != 0.0 and t >= cstart) else 0.0
        law.control_step(
            state,
            airspeed,
            ref_alt[ra, step],
            ref_theta[rt, step],
            ref_speed[rs, step],
            conv,
            ahold,
            cs,
            p,
            knot_tilt,
            knot_gains,
            sched_speed,
            sched_tilt,
            gains,
            inputs,
            diag,
            np.nan,
        )
        if step % record_every == 0:
            speed_out = law.tracked_speed(cs, diag, conv, ref_speed[rs, step])
            record(
                out,
                k,
                step // record_every,
                t,
                state,
                inputs,
                diag,
                airspeed,
                ref_alt[ra, step],
                speed_out,
            )
        accumulate(
            acc,
            step,
            t,
            state,
            inputs,
            airspeed,
            ref_alt[ra, step],
            tilt_start,
            tilt_end,
            corr_speed,
            corr_lo,
            corr_hi,
        )
        code = divergence(state, cs, p)
        if code != OK:
            status[k] = code
            t_stop[k] = t
            # rows after the stop are not flown: NaN (only they are filled, not the whole array)
            for j in range(step // record_every + 1, out.shape[1]):
                for c in range(N_REC):
                    out[k, j, c] = np.nan
            break
        if step == n_steps:
            break
        for _ in range(n_sub):
            rk4_step(state, inputs, p, h_sub, work)
    for i in range(N_SUM):
        summary[k, i] = acc[i]


@njit(cache=True, parallel=True)
def run_batch(
    x0: np.ndarray,
    params: np.ndarray,
    knot_tilt: np.ndarray,
    knot_gains: np.ndarray,
    sched_speed: np.ndarray,
    sched_tilt: np.ndarray,
    ref_alt: np.ndarray,
    ref_theta: np.ndarray,
    ref_speed: np.ndarray,
    conversion_dir: np.ndarray,
    conversion_start_s: np.ndarray,
    altitude_hold: np.ndarray,
    wind: np.ndarray,
    delta: np.ndarray,
    n_steps: int,
    record_every: int,
    out: np.ndarray,
    status: np.ndarray,
    t_stop: np.ndarray,
    corr_speed: np.ndarray,
    corr_lo: np.ndarray,
    corr_hi: np.ndarray,
    summary: np.ndarray,
) -> None:
    """Fly ``x0.shape[0]`` runs for ``n_steps`` control samples.

    Arrays whose leading axis has length 1 are shared by every run. Shapes:
    x0 [N, 8]; params [N|1, N_PARAM]; ref_* [N|1, n_steps + 1]; conversion_dir,
    conversion_start_s, altitude_hold [N|1]; wind [N|1, n_steps + 1 | 1, 2] (forward, down
    m/s); delta [N|1, n_steps + 1 | 1, 3] (Eq. 4 forces and moment); out
    [N, n_steps // record_every + 1, N_REC] (``record_every`` > ``n_steps``: row 0 only);
    status [N] int; t_stop [N] (time of stop); corr_speed, corr_lo, corr_hi [M] the safe
    corridor's tilt bounds [deg] against airspeed [m/s] (missing bounds +inf / -inf; M = 0:
    no corridor check); summary [N, N_SUM] (the S_* columns, every sample folded in).
    """
    for k in prange(x0.shape[0]):  # runs are independent: one thread each
        _fly_run(
            k,
            x0,
            params,
            knot_tilt,
            knot_gains,
            sched_speed,
            sched_tilt,
            ref_alt,
            ref_theta,
            ref_speed,
            conversion_dir,
            conversion_start_s,
            altitude_hold,
            wind,
            delta,
            n_steps,
            record_every,
            out,
            status,
            t_stop,
            corr_speed,
            corr_lo,
            corr_hi,
            summary,
        )
