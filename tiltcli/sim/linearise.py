"""Linearised closed loop about trim at each design point (paper section 5.10).

The closed loop analysed is the one that flies: the one sample step
(:func:`tiltcli.sim.step.sample_step`: the compiled control law sampled and held, the
allocation and the RK4 plant). One control sample maps the augmented state (plant states
without x, plus the controller's integrators, rate filters and tilt command) to the next;
its Jacobian Phi is taken by central differences about the trim.

Stability of a sampled loop is |z| < 1 for the eigenvalues z of Phi; ``tune-check``
judges it by two independent tests, the spectral radius and the Jury test of
det(zI - Phi) computed exactly from the entries of Phi (:mod:`tiltcli.controllers.jury`).
For display each eigenvalue maps to a continuous-time equivalent s = ln(z) / dt (damping,
time constants). Sampled-data modes with no real continuous equivalent, z near 0
(one-sample delays) or on the negative real axis (ringing at the Nyquist rate), are
listed apart with their |z|.

States on which no other retained state depends (a "sink": forward speed in hover, where
the paper flies no speed loop, section 7.2, and the filters that only the inactive speed
loop reads) are set aside and reported with their own eigenvalue: they cannot make the
loops unstable, and a neutral one (z = 1) would otherwise mark every hover "marginal".
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass, field

import numpy as np

from tiltcli.config.schema import Config
from tiltcli.controllers import law
from tiltcli.physics import gusts as G
from tiltcli.physics import params as P
from tiltcli.physics import trim as trim_mod
from tiltcli.sim import columns as COL
from tiltcli.sim import step as ST
from tiltcli.sim import summary as SM
from tiltcli.sim.step import BatchInputs, Recording

PLANT_STATES = (P.Z, P.U, P.W, P.THETA, P.Q, P.TAU, P.TAU_DOT)
PLANT_NAMES = ("z_m", "u_m_s", "w_m_s", "theta_rad", "q_rad_s", "tau_rad", "tau_dot_rad_s")
CTRL_STATES = (
    law.CS_IZ,
    law.CS_IX,
    law.CS_ITH,
    law.CS_HDOT_F,
    law.CS_ACC_F,
    law.CS_Q_F,
    law.CS_U_PREV,
    law.CS_TAU_C,
    law.CS_VREF,
    law.CS_AREF,
    law.CS_BOOST,
    law.CS_BOOST_DOT_F,
)
CTRL_NAMES = (
    "int_altitude",
    "int_speed",
    "int_pitch",
    "hdot_filtered",
    "accel_filtered",
    "q_filtered",
    "u_previous",
    "tilt_command",
    "speed_ref_model",
    "accel_ref_model",
    "speed_boost",
    "speed_boost_rate",
)


@dataclass
class DesignPoint:
    name: str
    mode: str
    tilt_deg: float
    speed_m_s: float
    altitude_m: float
    nominal_speed_m_s: float | None = None
    #: the law flown: +1 the forward conversion's, -1 the back-conversion's (issue 15)
    direction: float = 1.0


@dataclass
class ClosedLoop:
    point: DesignPoint
    trim: trim_mod.Trim
    state_names: list[str]
    excluded: dict[str, str]
    phi: np.ndarray
    z_poles: np.ndarray
    s_poles: np.ndarray
    fast_modes: list[complex]
    spectral_radius: float
    dt_s: float
    notes: list[str] = field(default_factory=list)
    kept_indices: list[int] = field(default_factory=list)


def trimmable_speeds(
    config: Config, tilt_deg: float, altitude_m: float, step_m_s: float = 1.0
) -> list[tuple[float, float]]:
    """The speed ranges [m/s] (on a ``step_m_s`` grid up to the envelope's highest speed)
    at which level flight trims at ``tilt_deg``."""
    top = max(config.aircraft.envelope.max_speed_m_s)
    ranges: list[tuple[float, float]] = []
    for v in np.arange(step_m_s, top + 0.5 * step_m_s, step_m_s):
        try:
            trim_mod.trim_level(config, float(v), altitude_m, tilt_deg)
        except trim_mod.TrimError:
            continue
        if ranges and abs(ranges[-1][1] + step_m_s - v) < 1e-9:
            ranges[-1] = (ranges[-1][0], float(v))
        else:
            ranges.append((float(v), float(v)))
    return ranges


def design_points(config: Config, altitude_m: float) -> list[DesignPoint]:
    """Hover, every configured design point, and the zero-pitch aeroplane trim.

    A design point is a trim at its own tilt and speed (``control.design_points``):
    level unaccelerated flight there, pitch and thrusts solved, so the linearisation is
    about an equilibrium. Where the configured speed has no level trim at that tilt, the
    nearest speed that has one is used (the configured one is kept beside it as
    ``nominal_speed_m_s``); a point with no trim at any speed is left out.
    """
    pts = [DesignPoint("helicopter", "helicopter", 90.0, 0.0, altitude_m)]
    for dp in sorted(config.control.design_points, key=lambda d: -d.tilt_deg):
        speed = dp.speed_m_s
        try:
            trim_mod.trim_level(config, speed, altitude_m, dp.tilt_deg)
        except trim_mod.TrimError:
            ranges = trimmable_speeds(config, dp.tilt_deg, altitude_m)
            ends = [v for r in ranges for v in r]
            if not ends:
                continue
            speed = min(ends, key=lambda v: (abs(v - dp.speed_m_s), v))
        name = f"design point {dp.tilt_deg:g} deg"
        pts.append(DesignPoint(name, "transition", dp.tilt_deg, speed, altitude_m, dp.speed_m_s))
    v_aero = trim_mod.zero_pitch_trim_speed(config, altitude_m)
    pts.append(DesignPoint("aeroplane", "aeroplane", 0.0, v_aero, altitude_m))
    return pts


def _trim_at(config: Config, pt: DesignPoint) -> trim_mod.Trim:
    if pt.speed_m_s == 0.0:
        return trim_mod.trim_hover(config, pt.altitude_m)
    return trim_mod.trim_level(config, pt.speed_m_s, pt.altitude_m, pt.tilt_deg)


def continuous_equivalent(z: complex, dt: float) -> complex:
    """s = ln(z) / dt (principal branch); z = 0 maps to -inf (a one-sample delay)."""
    if abs(z) < 1e-12:
        return complex(-math.inf, 0.0)
    return cmath.log(z) / dt


def closed_loop_map(config: Config, pt: DesignPoint):
    """The sampled closed loop at ``pt`` as a map of the augmented state over one control
    sample, with its trim point: ``(step, x0, names, dt, trim)``. ``step`` runs the one
    sample step (:func:`tiltcli.sim.step.sample_step`: control law, allocation and RK4
    plant exactly as the engine flies them) with the tilt loop holding the design tilt."""
    p = P.pack(config)
    if pt.direction < 0.0:  # the back law about a steady trim: its planned profile held
        p[P.BACK_DECEL] = p[P.BACK_DECEL_WB] = 0.0
    tr = _trim_at(config, pt)
    tau0 = tr.state[P.TAU]
    knot_tilt, knot_gains = P.gain_table(config)
    # tilt loop active, holding the design tilt
    sched = law.ScheduleArrays(knot_tilt, knot_gains, np.array([0.0, 1.0]), np.array([tau0, tau0]))
    dt = float(p[P.DT_CTRL])
    run = BatchInputs(
        x0=tr.state[None, :].copy(),
        params=p[None, :],
        ref_alt=np.full((1, 2), -tr.state[P.Z]),
        ref_theta=np.full((1, 2), tr.state[P.THETA]),
        ref_speed=np.full((1, 2), tr.state[P.U]),
        conversion_dir=np.array([pt.direction]),
        conversion_start_s=np.zeros(1),
        altitude_hold=np.ones(1),
        wind=np.zeros((1, 1, 2)),
        delta=np.zeros((1, 1, 3)),
        fault=np.array([ST.NO_FAULT]),
        gust=np.array([G.NO_GUST]),
        turbulence=np.array([G.NO_TURBULENCE]),
        noise=np.zeros((1, 1, 3)),
    )
    rs = ST.new_run_state()
    ST.start_run(0, run, rs)
    cs0 = rs.cs.copy()
    cs0[law.CS_VREF] = tr.state[P.U]
    if pt.direction < 0.0:
        cs0[law.CS_BACK_ON] = 1.0
    corr = SM.corridor_arrays(None)
    rec = Recording(
        np.zeros((1, 2, COL.N_REC)),
        np.zeros(1, np.int64),
        np.zeros(1),
        np.zeros((1, SM.N_SUM)),
        1,
        1,
    )
    ctrl = list(CTRL_STATES)
    if pt.direction < 0.0:  # the back law's planned profile is a reference, held; an
        held = {law.CS_VREF, law.CS_AREF}  # integrator of zero gain holds: not a mode
        held |= {law.CS_IX} if p[P.BACK_KI_X] == 0.0 else set()
        ctrl = [i for i in ctrl if i not in held]
    names = list(PLANT_NAMES) + [CTRL_NAMES[CTRL_STATES.index(i)] for i in ctrl]
    n_plant = len(PLANT_STATES)

    def pack_vec(state: np.ndarray, cs: np.ndarray) -> np.ndarray:
        return np.concatenate([state[list(PLANT_STATES)], cs[ctrl]])

    def step(vec: np.ndarray) -> np.ndarray:
        rs.state[:] = tr.state
        rs.state[list(PLANT_STATES)] = vec[:n_plant]
        rs.cs[:] = cs0
        rs.cs[ctrl] = vec[n_plant:]
        rs.inputs[:] = 0.0
        ST.sample_step(0, 0, run, sched, corr, rs, rec, True, rs.state, 0.0, 0.0)
        return pack_vec(rs.state, rs.cs)

    return step, pack_vec(tr.state, cs0), names, dt, tr


def linearise(config: Config, pt: DesignPoint, eps: float = 1e-6) -> ClosedLoop:
    """Linearise the sampled closed loop about the trim at ``pt`` (central differences)."""
    step, x0, names, dt, tr = closed_loop_map(config, pt)
    notes = []
    drift = float(np.max(np.abs(step(x0) - x0)))
    if drift > 1e-6:
        notes.append(
            f"trim is not an exact fixed point of the sampled loop "
            f"(max drift {drift:.2e} per sample)"
        )
    scale = np.maximum(np.abs(x0), 1.0)
    n = len(x0)
    phi = np.empty((n, n))
    for j in range(n):
        h = eps * scale[j]
        xp, xm = x0.copy(), x0.copy()
        xp[j] += h
        xm[j] -= h
        phi[:, j] = (step(xp) - step(xm)) / (2 * h)

    # set aside sink states (nothing else retained depends on them), iteratively
    keep = list(range(n))
    excluded: dict[str, str] = {"x_m": "position: nothing depends on it"}
    tol = 1e-10
    changed = True
    while changed:
        changed = False
        for j in list(keep):
            others = [i for i in keep if i != j]
            if others and np.all(np.abs(phi[others, j]) <= tol):
                zj = phi[j, j]
                s = continuous_equivalent(complex(zj), dt)
                excluded[names[j]] = (
                    f"no other state depends on it here; its own mode z = {zj:.6g} "
                    f"(s = {s.real:.4g} 1/s)"
                )
                keep.remove(j)
                changed = True
    sub = phi[np.ix_(keep, keep)]
    z_poles = np.linalg.eigvals(sub)
    fast: list[complex] = []
    s_list = []
    for z in z_poles:
        if abs(z) < 1e-9 or (abs(z.imag) < 1e-12 and z.real < 0.0):
            fast.append(complex(z))
        else:
            s_list.append(continuous_equivalent(complex(z), dt))
    s_poles = np.array(s_list)
    return ClosedLoop(
        pt,
        tr,
        [names[i] for i in keep],
        excluded,
        sub,
        z_poles,
        s_poles,
        fast,
        float(np.max(np.abs(z_poles))),
        dt,
        notes,
        keep,
    )
