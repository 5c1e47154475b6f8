"""State estimators for the control loop: an unscented and an extended Kalman filter
(filterpy) whose process model is the tiltcli model itself.

Filter state
    ``s = (z, u, w, theta, q, tau, tau_dot)``, the tiltcli state without the forward
    position x (nothing measures x and nothing in the model depends on it); with
    ``estimate_wind=True`` two wind states (forward, down) [m/s] follow, each a first-order
    Gauss-Markov process (mean-reverting to calm air with the time constant and spread of
    :class:`ProcessNoise`: a random walk let a wind estimate drift onto the post-stall branch
    of the lift curve, where a 30 m/s vertical wind explains the pitot as well as calm air).
    :attr:`Estimator.state` returns the full tiltcli state [8]: x is dead-reckoned from
    the estimated ground speed (trapezoidal), it passes through and is never corrected.

Process model
    ``s_k+1 = f(s_k, c_k)``: the plant's own integrator, ``plant_substeps`` classical RK4
    steps of :func:`tiltcli.physics.fused.rk4_step` over one control sample with the
    applied controls ``c_k`` (F1, F2, tilt command) held. The filter does not know the
    disturbance forces or (unless it estimates them) the wind: both are zero in ``f`` and
    their effect is covered by the process noise ``Q`` (:class:`ProcessNoise`).

Measurement model
    ``z = h(s) + v``, ``v ~ N(0, R)``, ``R = diag(noise_std^2)`` of the sensor suite:
    altitude -z, climb rate -w, ground speed u, pitch theta, pitch rate q, tilt tau (all
    linear) and the pitot airspeed sqrt((u - wind_u)^2 + (w - wind_w)^2) (wind zero unless
    estimated). Only the channels that delivered a new sample are fused; the pitot is
    ignored below ``airspeed_min_m_s`` (it reads noise around zero in hover, and the
    magnitude has no usable gradient there).

The wind states near stall (issue 30)
    The vertical wind is seen only through the wing's lift, and the lift curve bends at
    stall: a vertical wind on the post-stall branch explains the measurements as well as
    the right one. Measured before the fix: in 1 of 20 calm forward conversions (UKF,
    sensor seed 1) the wind states left calm air at 5-10 m/s of airspeed, when the pitot
    is first fused and the vertical wind's 1-sigma was 2.6 m/s (-3.7 m/s down at t = 6 s,
    an estimated wing angle of attack of 22 deg) and settled on the post-stall branch
    (-33 m/s down, +8 m/s forward, 1-sigma under 1 m/s); in the back-conversion's
    slow-down (wing at 13.1-13.8 deg against a 14 deg stall) the UKF's corrections landed
    in the wind states (+0.2 m/s forward, +0.55 m/s down in calm air, 40 seeds).
    The design: the vertical wind is a Schmidt "consider" state while it is unobservable
    (:func:`wind_w_frozen`: the estimated wing angle of attack, widened by 3 of the
    state's 1-sigmas, reaches the bend 3 blend widths below stall): its uncertainty
    still enters every innovation covariance, but the update moves neither its mean nor
    its variance; the Gauss-Markov prior decays it towards calm air meanwhile. The
    forward wind stays observed by the pitot throughout. After: 0 of 200 calm and 0 of
    200 moderate-Dryden conversions end with a wind estimate beyond 3 sigma.

Knowing when it is wrong (issue 30)
    Every update gates each candidate sample on its normalised innovation y^2 / S
    (``gate_nis``), runs a CUSUM per channel and isolates a channel whose CUSUM passes
    ``fault_cusum_h`` (never fused again; not the pitch and the pitch rate, which the
    analytic-redundancy checks of :mod:`tiltcli.estimation.parity` judge, with a stuck
    channel and a drifting pitot), and keeps the normalised innovations
    (:attr:`Estimator.nis`) for the consistency metrics of :mod:`tiltcli.sim.consistency`.

filterpy is imported inside :func:`make_estimator` (``import filterpy.kalman`` costs about
0.7 s). These filters are the reference; the estimator loop flies by default their compiled
twins (:mod:`tiltcli.estimation.compiled`: the same mathematics, Q, R and P0 from
:class:`Estimator`, agreement to round-off checked in ``tests/test_estimator_engine.py``).
The rest of tiltcli sees flat numpy vectors only; filterpy's shapes stay in here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tiltcli._runtime.jit import njit
from tiltcli.estimation import parity
from tiltcli.estimation import sensors as S
from tiltcli.physics import params as P
from tiltcli.physics.fused import rk4_step

# filter state layout
FZ, FU, FW, FTHETA, FQ, FTAU, FTAU_DOT, FWIND_U, FWIND_W = range(9)
N_BASE = 7  # filter states without the wind
#: the normalised-innovation vector of an update: one slot per channel (sensors.CHANNELS
#: order), then the joint NIS of the fused channels and how many were fused
NIS_JOINT, NIS_DOF = S.N_MEAS, S.N_MEAS + 1
N_NIS = S.N_MEAS + 2
KINDS = ("ekf", "ukf")
#: the channels the CUSUM does not isolate: the kinematic parity judges them (it blames
#: the one that failed; the innovations blame the one the filter trusts less)
PARITY_CHANNELS = (S.PITCH, S.PITCH_RATE)


@dataclass(frozen=True)
class ProcessNoise:
    """Continuous white-noise spectral densities of what the process model leaves out.

    Each acceleration enters its (position, rate) pair as discretised white noise:
    ``Q_pair = S [[dt^3/3, dt^2/2], [dt^2/2, dt]]`` (u alone: ``S dt``).

    Parameters
    ----------
    accel_x : float
        Unmodelled forward acceleration [m^2/s^3] (gust drag, delta_X).
    accel_z : float
        Unmodelled vertical acceleration [m^2/s^3] (gust lift, delta_Z).
    pitch_accel : float
        Unmodelled pitch acceleration [rad^2/s^3] (gust moments, delta_theta).
    tilt_accel : float
        Unmodelled tilt-servo acceleration [rad^2/s^3].
    wind_std_m_s : float
        Stationary spread of each wind state [m/s] (only with ``estimate_wind``): about
        twice MIL-F-8785C moderate turbulence's sigma at low altitude.
    wind_time_s : float
        Correlation time of the wind states [s]: the Dryden scale length over the
        conversion's airspeeds (L_u / V, about 5-10 s).
    """

    accel_x: float = 0.02
    accel_z: float = 0.1
    pitch_accel: float = 2e-4
    tilt_accel: float = 1e-3
    wind_std_m_s: float = 3.0
    wind_time_s: float = 10.0

    def wind_decay(self, dt: float) -> float:
        """phi = exp(-dt / wind_time_s): the wind states' mean over one sample."""
        return math.exp(-dt / self.wind_time_s)

    def matrix(self, dt: float, n: int) -> np.ndarray:
        """Discrete process-noise covariance Q [n, n] for one control sample ``dt``."""
        q = np.zeros((n, n))
        for (a, b), s in (
            ((FZ, FW), self.accel_z),
            ((FTHETA, FQ), self.pitch_accel),
            ((FTAU, FTAU_DOT), self.tilt_accel),
        ):
            q[a, a] += s * dt**3 / 3.0
            q[a, b] += s * dt**2 / 2.0
            q[b, a] += s * dt**2 / 2.0
            q[b, b] += s * dt
        q[FU, FU] += self.accel_x * dt
        if n > N_BASE:  # Gauss-Markov: variance sigma^2 (1 - phi^2) per sample
            q_wind = self.wind_std_m_s**2 * (1.0 - self.wind_decay(dt) ** 2)
            q[FWIND_U, FWIND_U] += q_wind
            q[FWIND_W, FWIND_W] += q_wind
        return q


@dataclass(frozen=True)
class FilterOptions:
    """The tuning both filter back-ends share: filterpy's (:func:`make_estimator`) and
    the compiled one (:func:`tiltcli.estimation.compiled.filter_model`).

    Attributes
    ----------
    process_noise : ProcessNoise
        Q tuning.
    p0_std : np.ndarray, optional
        Initial 1-sigma of the filter states; the sensor noise (tilt rate 1 deg/s, wind
        2 m/s) when None.
    estimate_wind : bool
        Add forward and vertical wind as Gauss-Markov states (seen through the pitot and
        the aerodynamics); off here, on in run_with_estimator (estimation.estimate_wind).
    airspeed_min_m_s : float
        The pitot is fused only above this estimated airspeed.
    substeps : int, optional
        RK4 steps per sample in the process model; ``plant_substeps`` of the parameter
        vector when None.
    ukf_alpha, ukf_beta, ukf_kappa : float
        Merwe sigma-point parameters (UKF only).
    wind_freeze_sigmas : float
        The vertical wind state is frozen (a Schmidt "consider" state: its uncertainty
        enters the innovation covariance, the update moves neither its mean nor its
        variance) while the wing's estimated angle of attack, widened by this many of the
        state's 1-sigma, reaches the bend of the lift curve (:func:`wind_w_frozen`); 0
        never freezes it (the filter before issue 30).
    wind_freeze_margin : float
        Where the bend starts: ``wind_freeze_margin / M`` below the stall angle (M the
        stall blend's sharpness, Beard & McLain Eq. 4.10: the blend is e^-3 = 5 % at 3
        widths below stall).
    gate_nis : float
        A single sample whose normalised innovation y^2 / S (chi-square, 1 degree of
        freedom when the filter is right) exceeds this is not fused: 25 (a 5-sigma
        innovation; P = 5.7e-7 per sample); inf gates nothing.
    fault_cusum_k, fault_cusum_h : float
        Sensor-fault detection, per channel: the CUSUM ``g = max(0, g + y^2 / S - k)``
        of the channel's normalised innovations; a channel whose ``g`` exceeds ``h`` is
        declared failed and never fused again (isolated; the filter goes on without it).
        k = 4 (a healthy channel's mean is 1: g drifts down by 3 a sample; a bias of
        more than sqrt(3) = 1.7 innovation sigmas drifts it up), h = 50; inf disables.
    noise_scale : float
        The filter's R is ``(noise_scale * noise_std)^2``: 1 is the sensors as they are;
        another value is a deliberately mistuned filter (the consistency tests).
    parity_checks : bool
        The analytic-redundancy checks of :mod:`tiltcli.estimation.parity` (a stuck
        channel, the pitch / pitch-rate kinematics, the pitot against the ground speed)
        declare failed channels before each update; they, not the CUSUM, judge
        :data:`PARITY_CHANNELS`.
    """

    process_noise: ProcessNoise = field(default_factory=ProcessNoise)
    p0_std: np.ndarray | None = None
    estimate_wind: bool = False
    airspeed_min_m_s: float = 5.0
    substeps: int | None = None
    ukf_alpha: float = 0.1
    ukf_beta: float = 2.0
    ukf_kappa: float = 0.0
    wind_freeze_sigmas: float = 3.0
    wind_freeze_margin: float = 3.0
    gate_nis: float = 25.0
    fault_cusum_k: float = 4.0
    fault_cusum_h: float = 50.0
    noise_scale: float = 1.0
    parity_checks: bool = True


def filter_options(options: FilterOptions | None = None, **overrides: Any) -> FilterOptions:
    """``options`` (the defaults when None) with the named fields of
    :class:`FilterOptions` replaced; a None leaves its field as it is, an unknown name
    is a TypeError."""
    given = {key: value for key, value in overrides.items() if value is not None}
    return replace(options or FilterOptions(), **given)


# --- numba kernels: process and measurement models -----------------------------------
@njit(cache=True)
def _propagate(
    s: np.ndarray,
    controls: np.ndarray,
    p: np.ndarray,
    dt: float,
    n_sub: int,
    out: np.ndarray,
    wind_decay: float = 1.0,
) -> None:
    """f(s, c): filter state over one control sample, controls held, into ``out``; the
    wind states decay by ``wind_decay`` towards calm air."""
    full = np.zeros(P.N_STATE)
    inputs = np.zeros(P.N_INPUT)
    work = np.empty((5, P.N_STATE))
    for i in range(N_BASE):
        full[i + 1] = s[i]
    inputs[P.F1] = controls[P.F1]
    inputs[P.F2] = controls[P.F2]
    inputs[P.TAU_CMD] = controls[P.TAU_CMD]
    if s.shape[0] > N_BASE:
        inputs[P.WIND_U] = s[FWIND_U]
        inputs[P.WIND_W] = s[FWIND_W]
    h = dt / n_sub
    for _ in range(n_sub):
        rk4_step(full, inputs, p, h, work)
    for i in range(N_BASE):
        out[i] = full[i + 1]
    for i in range(N_BASE, s.shape[0]):
        out[i] = wind_decay * s[i]


@njit(cache=True)
def _propagate_all(sigmas: np.ndarray, controls: np.ndarray, model: tuple, out: np.ndarray) -> None:
    """f of every row of ``sigmas`` [2n + 1, n] into ``out`` (one RK4 map per sigma point);
    ``model``: the rest of :func:`_propagate`'s arguments (p, dt, n_sub, wind_decay)."""
    p, dt, n_sub, wind_decay = model
    for i in range(sigmas.shape[0]):
        _propagate(sigmas[i], controls, p, dt, n_sub, out[i], wind_decay)


@njit(cache=True)
def _transition_jacobian(
    s: np.ndarray,
    controls: np.ndarray,
    p: np.ndarray,
    dt: float,
    n_sub: int,
    F: np.ndarray,
    wind_decay: float = 1.0,
) -> None:
    """F = df/ds by central differences of the RK4 map, into ``F`` [n, n]."""
    n = s.shape[0]
    sp = s.copy()
    sm = s.copy()
    fp = np.empty(n)
    fm = np.empty(n)
    for j in range(n):
        h = 1e-6 * max(1.0, abs(s[j]))
        sp[j] = s[j] + h
        sm[j] = s[j] - h
        _propagate(sp, controls, p, dt, n_sub, fp, wind_decay)
        _propagate(sm, controls, p, dt, n_sub, fm, wind_decay)
        for i in range(n):
            F[i, j] = (fp[i] - fm[i]) / (2.0 * h)
        sp[j] = s[j]
        sm[j] = s[j]


@njit(cache=True)
def _air_relative(s: np.ndarray) -> tuple[float, float]:
    if s.shape[0] > N_BASE:
        return s[FU] - s[FWIND_U], s[FW] - s[FWIND_W]
    return s[FU], s[FW]


@njit(cache=True)
def _measure_model(s: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """h(s) of the channels ``idx`` (sensors.CHANNELS order)."""
    out = np.empty(idx.shape[0])
    ua, wa = _air_relative(s)
    for r in range(idx.shape[0]):
        c = idx[r]
        if c == S.ALTITUDE:
            out[r] = -s[FZ]
        elif c == S.VERTICAL_SPEED:
            out[r] = -s[FW]
        elif c == S.GROUND_SPEED:
            out[r] = s[FU]
        elif c == S.PITCH:
            out[r] = s[FTHETA]
        elif c == S.PITCH_RATE:
            out[r] = s[FQ]
        elif c == S.AIRSPEED:
            out[r] = math.sqrt(ua * ua + wa * wa)
        else:
            out[r] = s[FTAU]
    return out


@njit(cache=True)
def _measure_jacobian(s: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """H = dh/ds of the channels ``idx`` [len(idx), n] (linear rows, analytic pitot row)."""
    n = s.shape[0]
    H = np.zeros((idx.shape[0], n))
    ua, wa = _air_relative(s)
    v = max(math.sqrt(ua * ua + wa * wa), 1e-3)
    for r in range(idx.shape[0]):
        c = idx[r]
        if c == S.ALTITUDE:
            H[r, FZ] = -1.0
        elif c == S.VERTICAL_SPEED:
            H[r, FW] = -1.0
        elif c == S.GROUND_SPEED:
            H[r, FU] = 1.0
        elif c == S.PITCH:
            H[r, FTHETA] = 1.0
        elif c == S.PITCH_RATE:
            H[r, FQ] = 1.0
        elif c == S.AIRSPEED:
            H[r, FU] = ua / v
            H[r, FW] = wa / v
            if n > N_BASE:
                H[r, FWIND_U] = -ua / v
                H[r, FWIND_W] = -wa / v
        else:
            H[r, FTAU] = 1.0
    return H


# --- knowing when it is wrong: freezing, gating, fault isolation (both back-ends) -----------
@njit(cache=True)
def wind_w_frozen(s: np.ndarray, cov: np.ndarray, p: np.ndarray, k_sigma: float, margin: float):
    """Whether the vertical wind state is frozen for this update (a consider state).

    The vertical wind is seen only through the wing's lift (the pitot's gradient on it is
    sin(alpha), nearly zero): on the attached-flow branch the lift rises with the angle of
    attack, past the bend of the lift curve it falls, so a vertical wind on the post-stall
    branch explains the measurements as well as the right one (issue 30: sensor seed 1
    settled at -33 m/s with a 1-sigma under 1 m/s; the back-conversion's corrections,
    at a wing angle of attack of 13.1-13.8 deg against a 14 deg stall, landed in it).
    Frozen when the wing's estimated angle of attack (Eq. 1: theta - gamma + i_w) widened
    by ``k_sigma`` 1-sigmas of the vertical wind, ``atan(k sigma_w / V)``, reaches the
    bend, ``alpha_stall - margin / M``; also below 1 mm/s of airspeed (no angle of
    attack). Never with ``k_sigma <= 0`` or without wind states."""
    if s.shape[0] <= N_BASE or not k_sigma > 0.0:
        return False
    ua, wa = s[FU] - s[FWIND_U], s[FW] - s[FWIND_W]
    v = math.sqrt(ua * ua + wa * wa)
    if v < 1e-3:
        return True
    alpha_wing = s[FTHETA] + math.atan2(wa, ua) + p[P.INC_W]
    spread = math.atan(k_sigma * math.sqrt(max(cov[FWIND_W, FWIND_W], 0.0)) / v)
    return abs(alpha_wing) + spread > p[P.ASTALL_W] - margin / p[P.MSTALL]


@njit(cache=True)
def screen_channels(
    d: np.ndarray,
    idx: np.ndarray,
    m: int,
    cusum: np.ndarray,
    failed: np.ndarray,
    gains: tuple[float, float, float],
    keep: np.ndarray,
) -> int:
    """Gate and screen the ``m`` candidate channels ``idx[:m]`` by their normalised
    innovations ``d[:m]`` (y^2 / S of the prior): each channel's CUSUM ``cusum[c] =
    max(0, cusum[c] + d - k)``; above ``h`` the channel is declared failed
    (``failed[c] = 1``, isolated from then on); a sample is kept (``keep[r]``) unless its
    channel failed or ``d`` exceeds the gate. ``gains``: (gate, k, h). Returns how many
    are kept (no allocation)."""
    gate, k, h = gains
    kept = 0
    for r in range(m):
        c = idx[r]
        cusum[c] = max(0.0, cusum[c] + d[r] - k)
        if cusum[c] > h and c != S.PITCH and c != S.PITCH_RATE:  # PARITY_CHANNELS
            failed[c] = 1.0
        keep[r] = failed[c] < 0.5 and d[r] <= gate
        if keep[r]:
            kept += 1
    return kept


# --- the estimators -----------------------------------------------------------------------
class Estimator:
    """Common interface of the filters: flat vectors in, the tiltcli state out.

    Use :func:`make_estimator`; the filterpy object is :attr:`filter`.
    """

    kind = ""

    def __init__(
        self,
        p_params: np.ndarray,
        dt: float,
        suite: S.SensorSuite,
        x0: np.ndarray,
        options: FilterOptions,
    ):
        process_noise, p0_std = options.process_noise, options.p0_std
        estimate_wind, substeps = options.estimate_wind, options.substeps
        airspeed_min_m_s = options.airspeed_min_m_s
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (P.N_STATE,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be a finite state vector of length {P.N_STATE}")
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 (got {dt})")
        self.p = np.ascontiguousarray(p_params, dtype=float)
        self.dt = float(dt)
        self.n_sub = int(substeps if substeps is not None else max(1, int(self.p[P.SUBSTEPS])))
        self.n = N_BASE + (2 if estimate_wind else 0)
        self.estimate_wind = estimate_wind
        self.airspeed_min_m_s = float(airspeed_min_m_s)
        self.options = options
        self._freeze = (float(options.wind_freeze_sigmas), float(options.wind_freeze_margin))
        self.process_noise = process_noise
        self.R_full = np.diag(np.maximum(options.noise_scale * suite.noise_std, 1e-9) ** 2)
        self.Q = process_noise.matrix(self.dt, self.n)
        self.wind_decay = process_noise.wind_decay(self.dt)
        s0 = np.zeros(self.n)
        s0[:N_BASE] = x0[1:]
        if p0_std is None:
            sd = suite.noise_std
            p0_std = np.array(
                [
                    sd[S.ALTITUDE],
                    sd[S.GROUND_SPEED],
                    sd[S.VERTICAL_SPEED],
                    sd[S.PITCH],
                    sd[S.PITCH_RATE],
                    sd[S.TILT],
                    math.radians(1.0),
                    2.0,
                    2.0,
                ]
            )[: self.n]
            p0_std = np.maximum(p0_std, 1e-6)
        p0_std = np.asarray(p0_std, dtype=float)
        if p0_std.shape != (self.n,):
            raise ValueError(f"p0_std must have length {self.n} (the filter states)")
        self._s0, self._P0 = s0, np.diag(p0_std**2)
        self._x_pos = float(x0[P.X])
        self._all = np.arange(S.N_MEAS)
        self.filter: Any = None
        self._gains = (
            float(options.gate_nis),
            float(options.fault_cusum_k),
            float(options.fault_cusum_h),
        )
        #: per channel: the CUSUM of its normalised innovations, 1 once declared failed,
        #: how many of its samples the gate refused
        self.cusum = np.zeros(S.N_MEAS)
        self.failed = np.zeros(S.N_MEAS)
        self.gated = np.zeros(S.N_MEAS)
        #: the last update's normalised innovations: y^2 / S per channel (NaN where not a
        #: candidate), then the joint NIS y' S^-1 y of the fused channels and their count
        self.nis = np.full(N_NIS, np.nan)
        #: the analytic-redundancy checks' state (None: switched off)
        self.monitor = parity.new_monitor(self.dt) if options.parity_checks else None

    # filter-specific -------------------------------------------------------------------
    def _predict(self, controls: np.ndarray) -> None:
        raise NotImplementedError

    def _update(self, z: np.ndarray, idx: np.ndarray, R: np.ndarray) -> None:
        raise NotImplementedError

    def _predicted(self, idx: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The prior's predicted measurement zp and innovation covariance S of ``idx``."""
        raise NotImplementedError

    # public ------------------------------------------------------------------------------
    @property
    def s(self) -> np.ndarray:
        """The filter state (flat copy): z, u, w, theta, q, tau, tau_dot[, wind_u, wind_w]."""
        return np.asarray(self.filter.x, dtype=float).reshape(-1).copy()

    @property
    def state(self) -> np.ndarray:
        """Estimated tiltcli state [8] (x dead-reckoned)."""
        out = np.empty(P.N_STATE)
        out[P.X] = self._x_pos
        out[1:] = np.asarray(self.filter.x, dtype=float).reshape(-1)[:N_BASE]
        return out

    @property
    def covariance(self) -> np.ndarray:
        """Covariance of the filter state [n, n] (copy)."""
        return np.array(self.filter.P, dtype=float)

    @property
    def std(self) -> np.ndarray:
        """1-sigma of the tiltcli state [8]; x (not estimated) is NaN."""
        out = np.full(P.N_STATE, np.nan)
        out[1:] = np.sqrt(np.maximum(np.diag(self.filter.P)[:N_BASE], 0.0))
        return out

    @property
    def wind(self) -> np.ndarray:
        """Estimated wind (forward, down) [m/s]; zero unless ``estimate_wind``."""
        s = self.s
        return s[N_BASE:] if self.estimate_wind else np.zeros(2)

    @property
    def airspeed(self) -> float:
        """Estimated airspeed [m/s] (magnitude of the estimated air-relative velocity)."""
        ua, wa = _air_relative(self.s)
        return math.sqrt(ua * ua + wa * wa)

    def predict(self, controls: np.ndarray) -> None:
        """Propagate over one control sample with the applied inputs held.

        Parameters
        ----------
        controls : np.ndarray
            Plant input vector [8] (params.F1 ...); only F1, F2 and TAU_CMD are read (the
            filter does not know the disturbances or the wind).
        """
        c = np.zeros(P.N_INPUT)
        c[P.F1], c[P.F2], c[P.TAU_CMD] = controls[P.F1], controls[P.F2], controls[P.TAU_CMD]
        u_before = float(self.filter.x[FU])
        self._predict(c)
        self._x_pos += 0.5 * self.dt * (u_before + float(self.filter.x[FU]))

    def update(self, z: np.ndarray, fresh: np.ndarray | None = None) -> None:
        """Fuse a measurement vector [7] (sensors.CHANNELS order, SI units).

        Parameters
        ----------
        z : np.ndarray
            Measurements; non-finite entries are skipped.
        fresh : np.ndarray of bool, optional
            Channels that hold a new sample (``SensorSuite.fresh``); all when None.
            Held (stale) samples must not be fused again.
        """
        z = np.asarray(z, dtype=float)
        fresh = np.ones(S.N_MEAS, dtype=bool) if fresh is None else np.asarray(fresh, dtype=bool)
        if self.monitor is not None:  # analytic redundancy first (may declare failures)
            parity.screen(self.monitor, z, fresh, self.dt, self.R_full, self.failed)
        use = fresh & np.isfinite(z)
        if use[S.AIRSPEED] and self.airspeed < self.airspeed_min_m_s:
            use[S.AIRSPEED] = False
        use &= self.failed < 0.5
        idx = self._all[use]
        self.nis[:] = np.nan
        self.nis[NIS_DOF] = 0.0
        if idx.size == 0:
            return
        # normalised innovations of the prior, d_c = (z_c - zp_c)^2 / S_cc; gate; CUSUM
        zp, s_prior = self._predicted(idx, self.R_full[np.ix_(idx, idx)])
        d = (z[idx] - zp) ** 2 / np.diag(s_prior)
        self.nis[idx] = d
        keep = np.zeros(idx.size, dtype=bool)
        screen_channels(d, idx, idx.size, self.cusum, self.failed, self._gains, keep)
        self.gated[idx[~keep & (self.failed[idx] < 0.5)]] += 1.0
        idx = idx[keep]
        if idx.size == 0:
            return
        frozen = wind_w_frozen(self.s, self.covariance, self.p, *self._freeze)
        wind_w, var_w = self.s[-1], self.covariance[-1, -1]
        self._update(z[idx], idx, self.R_full[np.ix_(idx, idx)])
        f = self.filter
        y = np.asarray(f.y, dtype=float).reshape(-1)
        self.nis[NIS_JOINT] = float(y @ np.asarray(f.SI) @ y)
        self.nis[NIS_DOF] = float(idx.size)
        if frozen:  # Schmidt: the consider state's mean and variance as before the update
            f.x[FWIND_W] = wind_w
            f.P[FWIND_W, FWIND_W] = var_w


def _ukf_classes() -> tuple[type, type]:
    """filterpy's UKF and Merwe points with the per-sigma-point Python loops vectorised.

    Same equations and results (to round-off) as the parent classes: the sigma points
    come from one Cholesky factor (numpy's, transposed to filterpy's upper factor), all
    2n + 1 points go through the compiled RK4 map in one call, and the cross covariance
    is one matrix product.
    """
    from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

    class _Points(MerweScaledSigmaPoints):
        def sigma_points(self, x: np.ndarray, P: np.ndarray) -> np.ndarray:
            # X_0 = x,  X_i = x + U_i,  X_n+i = x - U_i,   U'U = (n + lambda) P
            n = self.n
            lambda_ = self.alpha**2 * (n + self.kappa) - n
            U = np.linalg.cholesky((lambda_ + n) * np.asarray(P)).T
            x = np.asarray(x, dtype=float).reshape(n)
            return np.concatenate((x[None, :], x + U, x - U))

    class _UKF(UnscentedKalmanFilter):
        propagate_args: tuple[Any, ...] = ()

        def compute_process_sigmas(self, dt: float, fx: Any = None, **fx_args: Any) -> None:
            # Y_i = f(X_i, c) for every sigma point of the posterior (x, P)
            sigmas = self.points_fn.sigma_points(self.x, self.P)
            p, n_sub, decay = self.propagate_args
            _propagate_all(sigmas, fx_args["controls"], (p, dt, n_sub, decay), self.sigmas_f)

        def cross_variance(
            self, x: np.ndarray, z: np.ndarray, sigmas_f: np.ndarray, sigmas_h: np.ndarray
        ) -> np.ndarray:
            # Pxz = sum_i Wc_i (Y_i - x)(Z_i - z)'
            return (self.Wc[:, None] * (sigmas_f - x)).T @ (sigmas_h - z)

    return _Points, _UKF


class UKFEstimator(Estimator):
    """Unscented Kalman filter (filterpy ``UnscentedKalmanFilter``, Merwe scaled sigma
    points); each sigma point goes through one call of the compiled RK4 map."""

    kind = "ukf"

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        opts = self.options
        alpha, beta, kappa = opts.ukf_alpha, opts.ukf_beta, opts.ukf_kappa
        points_cls, ukf_cls = _ukf_classes()
        p, dt, n_sub, decay = self.p, self.dt, self.n_sub, self.wind_decay

        def fx(s: np.ndarray, dt: float, controls: np.ndarray) -> np.ndarray:
            out = np.empty(s.shape[0])
            _propagate(np.ascontiguousarray(s), controls, p, dt, n_sub, out, decay)
            return out

        def hx(s: np.ndarray, idx: np.ndarray) -> np.ndarray:
            return _measure_model(np.ascontiguousarray(s), idx)

        self.points = points_cls(self.n, alpha=alpha, beta=beta, kappa=kappa)
        ukf = ukf_cls(dim_x=self.n, dim_z=S.N_MEAS, dt=dt, hx=hx, fx=fx, points=self.points)
        ukf.propagate_args = (p, n_sub, decay)
        ukf.x = self._s0.copy()
        ukf.P = self._P0.copy()
        ukf.Q = self.Q
        ukf.R = self.R_full
        # update() may come first: it needs the sigma points of the prior
        ukf.sigmas_f = self.points.sigma_points(ukf.x, ukf.P)
        self.filter = ukf

    def _predict(self, controls: np.ndarray) -> None:
        # sigma points   X_i = x (+/-) rows of U,  U'U = (n + lambda) P,  i = 0..2n
        # through f      Y_i = f(X_i, c)                (RK4 of the model, controls held)
        # prior          x- = sum Wm_i Y_i,   P- = sum Wc_i (Y_i - x-)(Y_i - x-)' + Q
        self.filter.predict(controls=controls)

    def _predicted(self, idx: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # zp = sum Wm_i h(X_i),   S = sum Wc_i (h(X_i) - zp)(h(X_i) - zp)' + R
        f = self.filter
        zh = np.array([_measure_model(np.ascontiguousarray(x), idx) for x in f.sigmas_f])
        zp = f.Wm @ zh
        dz = zh - zp
        return zp, (f.Wc[:, None] * dz).T @ dz + R

    def _update(self, z: np.ndarray, idx: np.ndarray, R: np.ndarray) -> None:
        # through h      Z_i = h(X_i)   (X_i: sigma points of the prior; fresh channels)
        # innovation     zp = sum Wm_i Z_i,  S = sum Wc_i (Z_i - zp)(Z_i - zp)' + R
        # cross cov.     Pxz = sum Wc_i (X_i - x-)(Z_i - zp)'
        # gain, post.    K = Pxz S^-1,  x = x- + K (z - zp),  P = P- - K S K'
        f = self.filter
        f.update(z, R=R, idx=idx)
        f.P = 0.5 * (f.P + f.P.T)  # keep P symmetric against round-off


def _ekf_class() -> type:
    from filterpy.kalman import ExtendedKalmanFilter

    class _ModelEKF(ExtendedKalmanFilter):
        """filterpy's EKF with the nonlinear state propagation x = f(x, u)."""

        fx: Any = None
        x: Any

        def predict_x(self, u: Any = 0) -> None:
            self.x = self.fx(self.x, u)

    return _ModelEKF


class EKFEstimator(Estimator):
    """Extended Kalman filter (filterpy ``ExtendedKalmanFilter``): the mean through the
    RK4 map, the covariance through its Jacobian (central differences of the same map)."""

    kind = "ekf"

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        p, dt, n_sub, decay = self.p, self.dt, self.n_sub, self.wind_decay

        def fx(s: np.ndarray, controls: np.ndarray) -> np.ndarray:
            out = np.empty(s.shape[0])
            _propagate(np.ascontiguousarray(s, dtype=float), controls, p, dt, n_sub, out, decay)
            return out

        ekf = _ekf_class()(dim_x=self.n, dim_z=S.N_MEAS)
        ekf.fx = fx
        ekf.x = self._s0.copy()  # flat (n,), not filterpy's default (n, 1) column
        ekf.P = self._P0.copy()
        ekf.Q = self.Q
        ekf.R = self.R_full
        self.filter = ekf
        self._F = np.zeros((self.n, self.n))

    def _predict(self, controls: np.ndarray) -> None:
        f = self.filter
        # F = df/dx at the posterior mean (central differences of the RK4 map)
        _transition_jacobian(
            np.ascontiguousarray(f.x, dtype=float),
            controls,
            self.p,
            self.dt,
            self.n_sub,
            self._F,
            self.wind_decay,
        )
        f.F = self._F
        # x- = f(x, c)   (predict_x)
        # P- = F P F' + Q
        f.predict(u=controls)

    def _predicted(self, idx: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # zp = h(x-),   S = H P- H' + R
        x = np.ascontiguousarray(self.filter.x, dtype=float)
        H = _measure_jacobian(x, idx)
        return _measure_model(x, idx), H @ self.filter.P @ H.T + R

    def _update(self, z: np.ndarray, idx: np.ndarray, R: np.ndarray) -> None:
        # H = dh/dx at x-   (linear rows; pitot row (u_a, w_a) / V)
        # S = H P- H' + R,  K = P- H' S^-1
        # x = x- + K (z - h(x-))
        # P = (I - K H) P- (I - K H)' + K R K'   (Joseph form)
        f = self.filter
        f.update(
            z, HJacobian=_measure_jacobian, Hx=_measure_model, R=R, args=(idx,), hx_args=(idx,)
        )
        f.P = 0.5 * (f.P + f.P.T)


def make_estimator(
    kind: str,
    p_params: np.ndarray,
    dt: float,
    suite: S.SensorSuite,
    x0: np.ndarray,
    options: FilterOptions | None = None,
    **overrides: Any,
) -> Estimator:
    """Build a state estimator for the control loop.

    Parameters
    ----------
    kind : {"ekf", "ukf"}
        Extended or unscented Kalman filter.
    p_params : np.ndarray
        Packed parameter vector (:func:`tiltcli.physics.params.pack`) of the model.
    dt : float
        Control sample [s]: one ``predict`` spans it.
    suite : SensorSuite
        Gives R (its noise_std); the filter does not model the biases.
    x0 : np.ndarray
        Initial estimate, tiltcli state [8].
    options : FilterOptions, optional
        The filter's tuning; the defaults of :class:`FilterOptions` when None.
    **overrides
        Fields of :class:`FilterOptions` to replace (``estimate_wind=True``, ...).

    Returns
    -------
    Estimator
        With ``predict(controls[8])``, ``update(z[7], fresh)`` and ``state`` [8].
    """
    args = (p_params, dt, suite, x0, filter_options(options, **overrides))
    if kind == "ukf":
        return UKFEstimator(*args)
    if kind == "ekf":
        return EKFEstimator(*args)
    raise ValueError(f"unknown estimator kind {kind!r} (expected one of {', '.join(KINDS)})")
