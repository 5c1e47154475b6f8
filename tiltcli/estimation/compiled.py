"""The EKF and UKF of :mod:`tiltcli.estimation.filters`, compiled (numba, no allocation).

The same mathematics as the filterpy path, step for step, so that the two agree to
round-off (the products and inverses are summed in another order than BLAS/LAPACK sum
them; nothing else differs):

* filter state, process model ``f`` (``plant_substeps`` RK4 steps of the plant's own
  integrator, controls held, disturbances and unestimated wind zero, wind states decaying
  by ``wind_decay``), measurement model ``h`` and its Jacobian, process noise ``Q``,
  ``R = diag(noise_std^2)``, the initial covariance: all built by the filterpy path's own
  code (:class:`tiltcli.estimation.filters.Estimator` gives ``Q``, ``R`` and ``P0``);
* only the channels that delivered a new sample are fused, non-finite samples are skipped,
  and the pitot is ignored below ``airspeed_min_m_s`` of estimated airspeed;
* UKF: Merwe scaled sigma points (``alpha``, ``beta``, ``kappa``), regenerated from the
  prior after the prediction (filterpy 2.0), the update's cross covariance from those
  points, ``P`` symmetrised after each update;
* EKF: ``F`` by central differences of the RK4 map, the Joseph-form update, ``P``
  symmetrised after each update;
* x dead-reckoned from the estimated ground speed (trapezoidal), never corrected.

Everything here runs inside the compiled estimator loop
(:mod:`tiltcli.sim.estimator_engine`) without numba's reference counting: the working
arrays of one run (:class:`FilterWork`) are allocated once per run, outside the hot path.
A covariance that stops being positive definite (numpy would raise ``LinAlgError``) makes
the estimate NaN here, and the run then stops as diverged.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from tiltcli._runtime.jit import hot, njit
from tiltcli.estimation import filters as FL
from tiltcli.estimation import parity as PY
from tiltcli.estimation import sensors as S
from tiltcli.physics import params as P
from tiltcli.physics.fused import rk4_step

#: filter kinds (the codes of :attr:`FilterModel.kind`)
UKF, EKF = 0, 1
KIND_CODES = {"ukf": UKF, "ekf": EKF}

# columns of FilterModel.scalars (per run: they follow the run's parameter vector)
SC_DT, SC_N_SUB, SC_WIND_DECAY = range(3)
N_SCALAR = 3

#: the 1-sigma vector of :func:`state_std`: the filter states (z .. tau_dot, wind_u,
#: wind_w; NaN where the filter has no wind states), then the airspeed's
SD_AIRSPEED = FL.N_BASE + 2
N_SD = SD_AIRSPEED + 1


class FilterModel(NamedTuple):
    """What the filters of a batch are. Arrays whose leading axis has length 1 are
    shared by every run.

    kind: :data:`UKF` or :data:`EKF`; q [N|1, n, n] process noise per control sample;
    r [7, 7] measurement noise (all channels); p0 [n, n] initial covariance; wm, wc
    [2n + 1] Merwe weights of the mean and covariance (UKF); scalars [N|1, N_SCALAR]
    (control sample [s], RK4 steps per sample, wind decay per sample); airspeed_min
    [m/s] below which the pitot is not fused; sigma_scale = n + lambda (UKF); gate,
    cusum_k, cusum_h of :func:`tiltcli.estimation.filters.screen_channels`;
    freeze_sigmas, freeze_margin of :func:`tiltcli.estimation.filters.wind_w_frozen`
    (floats, not tuples: a parallel loop takes no tuple inside a named tuple)."""

    kind: int
    q: np.ndarray
    r: np.ndarray
    p0: np.ndarray
    wm: np.ndarray
    wc: np.ndarray
    scalars: np.ndarray
    airspeed_min: float
    sigma_scale: float
    gate: float
    cusum_k: float
    cusum_h: float
    freeze_sigmas: float
    freeze_margin: float
    parity: bool


class FilterWork(NamedTuple):
    """One run's filter: state ``x`` [n] and covariance ``P`` [n, n], dead-reckoned
    forward position ``x_pos`` [1], the prior's sigma points ``sig`` [2n + 1, n] (UKF),
    the estimated tiltcli state ``x_hat`` [8] handed to the law, the held measurements
    ``held`` [7], scratch for the predict and update (no allocation in the loop), and
    what the monitoring keeps: the last update's normalised innovations ``nis``
    [:data:`~tiltcli.estimation.filters.N_NIS`], each channel's CUSUM, failed flag (1:
    isolated) and count of gated samples [7]."""

    x: np.ndarray
    P: np.ndarray
    x_pos: np.ndarray
    sig: np.ndarray
    x_hat: np.ndarray
    held: np.ndarray
    sig_f: np.ndarray
    sig_h: np.ndarray
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    h: np.ndarray
    s: np.ndarray
    si: np.ndarray
    low: np.ndarray
    k: np.ndarray
    pxz: np.ndarray
    zp: np.ndarray
    y: np.ndarray
    zsel: np.ndarray
    idx: np.ndarray
    vec: np.ndarray
    full: np.ndarray
    inputs: np.ndarray
    rk: np.ndarray
    nis: np.ndarray
    cusum: np.ndarray
    failed: np.ndarray
    gated: np.ndarray
    keep: np.ndarray
    d: np.ndarray
    mon: np.ndarray


@njit(cache=True)
def new_filter_work(n: int, dt: float = 0.01) -> FilterWork:
    """Working arrays of one run's filter with ``n`` states at control sample ``dt`` [s]
    (allocated per run)."""
    m, ns = S.N_MEAS, 2 * n + 1
    return FilterWork(
        np.zeros(n),
        np.zeros((n, n)),
        np.zeros(1),
        np.zeros((ns, n)),
        np.zeros(P.N_STATE),
        np.full(m, np.nan),
        np.zeros((ns, n)),
        np.zeros((ns, m)),
        np.zeros((n, n)),
        np.zeros((n, n)),
        np.zeros((n, n)),
        np.zeros((m, n)),
        np.zeros((m, m)),
        np.zeros((m, m)),
        np.zeros((m, m)),
        np.zeros((n, m)),
        np.zeros((n, m)),
        np.zeros(m),
        np.zeros(m),
        np.zeros(m),
        np.zeros(m, dtype=np.int64),
        np.zeros((4, n)),
        np.zeros(P.N_STATE),
        np.zeros(P.N_INPUT),
        np.zeros((5, P.N_STATE)),
        np.full(FL.N_NIS, np.nan),
        np.zeros(m),
        np.zeros(m),
        np.zeros(m),
        np.zeros(m, dtype=np.bool_),
        np.zeros(m),
        np.zeros(PY.M_RING + 2 * PY.window_samples(dt)),
    )


# --- building the model (Python) ---------------------------------------------------------
def merwe_weights(n: int, alpha: float, beta: float, kappa: float) -> tuple[Any, Any, float]:
    """Merwe scaled sigma-point weights (filterpy ``MerweScaledSigmaPoints``).

    Returns
    -------
    (wm, wc, n + lambda)
        ``lambda = alpha^2 (n + kappa) - n``; ``Wm_0 = lambda / (n + lambda)``,
        ``Wc_0 = Wm_0 + 1 - alpha^2 + beta``, every other weight ``1 / (2 (n + lambda))``.
    """
    lambda_ = alpha**2 * (n + kappa) - n
    c = 0.5 / (n + lambda_)
    wc = np.full(2 * n + 1, c)
    wm = np.full(2 * n + 1, c)
    wc[0] = lambda_ / (n + lambda_) + (1 - alpha**2 + beta)
    wm[0] = lambda_ / (n + lambda_)
    return wm, wc, float(n + lambda_)


def filter_model(
    kind: str,
    params: np.ndarray,
    suite: S.SensorSuite,
    options: FL.FilterOptions | None = None,
    **overrides: Any,
) -> FilterModel:
    """The :class:`FilterModel` of a batch whose runs fly parameter rows ``params``
    [N|1, N_PARAM]: the options and overrides of :func:`tiltcli.estimation.make_estimator`,
    and the same Q, R and P0 (built by the filterpy path's :class:`~filters.Estimator`)."""
    if kind not in KIND_CODES:
        raise ValueError(f"unknown estimator kind {kind!r} (expected one of {', '.join(FL.KINDS)})")
    opts = FL.filter_options(options, **overrides)
    zero = np.zeros(P.N_STATE)
    base = [FL.Estimator(p, float(p[P.DT_CTRL]), suite, zero, opts) for p in np.atleast_2d(params)]
    n = base[0].n
    wm, wc, scale = merwe_weights(n, opts.ukf_alpha, opts.ukf_beta, opts.ukf_kappa)
    return FilterModel(
        KIND_CODES[kind],
        np.ascontiguousarray(np.array([e.Q for e in base])),
        np.ascontiguousarray(base[0].R_full),
        np.ascontiguousarray(base[0]._P0),
        wm,
        wc,
        np.array([[e.dt, float(e.n_sub), e.wind_decay] for e in base]),
        float(opts.airspeed_min_m_s),
        scale,
        float(opts.gate_nis),
        float(opts.fault_cusum_k),
        float(opts.fault_cusum_h),
        float(opts.wind_freeze_sigmas),
        float(opts.wind_freeze_margin),
        bool(opts.parity_checks),
    )


# --- small dense linear algebra (no allocation) -------------------------------------------
@hot
def cholesky_lower(a: np.ndarray, m: int, out: np.ndarray) -> bool:
    """Lower Cholesky factor L (L L' = A) of the leading m x m block of ``a``, reading its
    lower triangle only (as LAPACK's potrf behind numpy.linalg.cholesky). False (and NaN)
    when A is not positive definite."""
    for i in range(m):
        for j in range(i + 1, m):
            out[i, j] = 0.0
        for j in range(i + 1):
            acc = a[i, j]
            for r in range(j):
                acc -= out[i, r] * out[j, r]
            if i == j:
                if not acc > 0.0:
                    for ii in range(m):
                        for jj in range(m):
                            out[ii, jj] = math.nan
                    return False
                out[i, i] = math.sqrt(acc)
            else:
                out[i, j] = acc / out[j, j]
    return True


@hot
def spd_inverse(a: np.ndarray, m: int, chol: np.ndarray, out: np.ndarray) -> None:
    """A^-1 of the symmetric positive definite leading m x m block of ``a``:
    A^-1 = L'^-1 L^-1 with L = cholesky(A) (``chol`` is scratch)."""
    cholesky_lower(a, m, chol)
    # columns of L^-1 by forward substitution, into the lower triangle of out
    for j in range(m):
        for i in range(m):
            out[i, j] = 0.0
        out[j, j] = 1.0 / chol[j, j]
        for i in range(j + 1, m):
            acc = 0.0
            for r in range(j, i):
                acc -= chol[i, r] * out[r, j]
            out[i, j] = acc / chol[i, i]
    # A^-1 = (L^-1)' L^-1 into the upper triangle: entry (j, i), j <= i, reads only
    # L^-1[r, i] and L^-1[r, j] with r >= i (the lower triangle, and the diagonal entry
    # (i, i) that this row writes last), then mirrored
    for i in range(m):
        for j in range(i + 1):
            acc = 0.0
            for r in range(i, m):
                acc += out[r, i] * out[r, j]
            out[j, i] = acc
    for i in range(m):
        for j in range(i):
            out[i, j] = out[j, i]


@hot
def symmetrise(a: np.ndarray, n: int) -> None:
    """P = (P + P') / 2 in place."""
    for i in range(n):
        for j in range(i + 1, n):
            v = 0.5 * (a[i, j] + a[j, i])
            a[i, j] = v
            a[j, i] = v


# --- process and measurement models -----------------------------------------------------
@hot
def propagate(
    s: np.ndarray,
    controls: np.ndarray,
    p: np.ndarray,
    sc: np.ndarray,
    out: np.ndarray,
    full: np.ndarray,
    inputs: np.ndarray,
    rk: np.ndarray,
) -> None:
    """f(s, c): the filter state over one control sample into ``out`` (not ``s``), as
    :func:`tiltcli.estimation.filters._propagate`: x = 0, F1, F2 and the tilt command of
    ``controls`` held, wind = the wind states (zero unless estimated), no disturbance;
    ``n_sub`` RK4 steps of dt / n_sub; the wind states decay by ``wind_decay``.
    Scratch: ``full`` [8], ``inputs`` [8], ``rk`` [5, 8] (``fw.full``, ``fw.inputs``,
    ``fw.rk``: passed alone, not as the whole :class:`FilterWork`, which a call would
    pass as about 200 words)."""
    n = s.shape[0]
    full[0] = 0.0
    for i in range(FL.N_BASE):
        full[i + 1] = s[i]
    for i in range(P.N_INPUT):
        inputs[i] = 0.0
    inputs[P.F1] = controls[P.F1]
    inputs[P.F2] = controls[P.F2]
    inputs[P.TAU_CMD] = controls[P.TAU_CMD]
    if n > FL.N_BASE:
        inputs[P.WIND_U] = s[FL.FWIND_U]
        inputs[P.WIND_W] = s[FL.FWIND_W]
    n_sub = int(sc[SC_N_SUB])
    h = sc[SC_DT] / n_sub
    for _ in range(n_sub):
        rk4_step(full, inputs, p, h, rk)
    for i in range(FL.N_BASE):
        out[i] = full[i + 1]
    for i in range(FL.N_BASE, n):
        out[i] = sc[SC_WIND_DECAY] * s[i]


@hot
def air_relative(s: np.ndarray) -> tuple[float, float]:
    """(u - wind_u, w - wind_w) of the filter state (wind zero unless estimated)."""
    if s.shape[0] > FL.N_BASE:
        return s[FL.FU] - s[FL.FWIND_U], s[FL.FW] - s[FL.FWIND_W]
    return s[FL.FU], s[FL.FW]


@hot
def airspeed(s: np.ndarray) -> float:
    """Estimated airspeed [m/s]: |air-relative velocity| of the filter state."""
    ua, wa = air_relative(s)
    return math.sqrt(ua * ua + wa * wa)


@hot
def measure_model(s: np.ndarray, idx: np.ndarray, m: int, out: np.ndarray) -> None:
    """h(s) of the channels ``idx[:m]`` (sensors.CHANNELS order) into ``out[:m]``."""
    ua, wa = air_relative(s)
    for r in range(m):
        c = idx[r]
        if c == S.ALTITUDE:
            out[r] = -s[FL.FZ]
        elif c == S.VERTICAL_SPEED:
            out[r] = -s[FL.FW]
        elif c == S.GROUND_SPEED:
            out[r] = s[FL.FU]
        elif c == S.PITCH:
            out[r] = s[FL.FTHETA]
        elif c == S.PITCH_RATE:
            out[r] = s[FL.FQ]
        elif c == S.AIRSPEED:
            out[r] = math.sqrt(ua * ua + wa * wa)
        else:
            out[r] = s[FL.FTAU]


@hot
def measure_jacobian(s: np.ndarray, idx: np.ndarray, m: int, H: np.ndarray) -> None:
    """H = dh/ds of the channels ``idx[:m]`` into ``H[:m]`` (linear rows; the pitot row
    (u_a, w_a) / V with V at least 1 mm/s, and minus that on the wind states)."""
    n = s.shape[0]
    ua, wa = air_relative(s)
    v = max(math.sqrt(ua * ua + wa * wa), 1e-3)
    for r in range(m):
        for j in range(n):
            H[r, j] = 0.0
        c = idx[r]
        if c == S.ALTITUDE:
            H[r, FL.FZ] = -1.0
        elif c == S.VERTICAL_SPEED:
            H[r, FL.FW] = -1.0
        elif c == S.GROUND_SPEED:
            H[r, FL.FU] = 1.0
        elif c == S.PITCH:
            H[r, FL.FTHETA] = 1.0
        elif c == S.PITCH_RATE:
            H[r, FL.FQ] = 1.0
        elif c == S.AIRSPEED:
            H[r, FL.FU] = ua / v
            H[r, FL.FW] = wa / v
            if n > FL.N_BASE:
                H[r, FL.FWIND_U] = -ua / v
                H[r, FL.FWIND_W] = -wa / v
        else:
            H[r, FL.FTAU] = 1.0


@hot
def select_channels(fw: FilterWork, fresh: np.ndarray, airspeed_min: float) -> int:
    """The channels to fuse into ``fw.idx`` and their samples into ``fw.zsel``; returns
    how many: the fresh, finite samples, less the pitot below ``airspeed_min`` of
    estimated airspeed and the channels declared failed."""
    too_slow = airspeed(fw.x) < airspeed_min
    m = 0
    for c in range(S.N_MEAS):
        if not fresh[c] or not math.isfinite(fw.held[c]) or fw.failed[c] > 0.5:
            continue
        if c == S.AIRSPEED and too_slow:
            continue
        fw.idx[m] = c
        fw.zsel[m] = fw.held[c]
        m += 1
    return m


# --- UKF ------------------------------------------------------------------------------------
@hot
def sigma_points(x: np.ndarray, cov: np.ndarray, scale: float, fw: FilterWork, out: np.ndarray):
    """Merwe sigma points of (x, P) into ``out`` [2n + 1, n] (``fw.a``, ``fw.b`` scratch)."""
    n = x.shape[0]
    a, low = fw.a, fw.b
    # U'U = (n + lambda) P,   U = L' with L = cholesky((n + lambda) P)
    for i in range(n):
        for j in range(n):
            a[i, j] = scale * cov[i, j]
    cholesky_lower(a, n, low)
    # X_0 = x,   X_i = x + U_i,   X_n+i = x - U_i    (U_i: row i of U, column i of L)
    for j in range(n):
        out[0, j] = x[j]
    for i in range(n):
        for j in range(n):
            out[1 + i, j] = x[j] + low[j, i]
            out[1 + n + i, j] = x[j] - low[j, i]


@hot
def ukf_predict(
    fw: FilterWork, model: FilterModel, p: np.ndarray, sc: np.ndarray, q: np.ndarray, c: np.ndarray
) -> None:
    """UKF prediction over one control sample with the applied controls ``c`` held."""
    x, cov, sig, yf = fw.x, fw.P, fw.sig, fw.sig_f
    n, ns = x.shape[0], sig.shape[0]
    # sigma points of the posterior   X_i = x (+/-) rows of U,  U'U = (n + lambda) P
    sigma_points(x, cov, model.sigma_scale, fw, sig)
    # through f   Y_i = f(X_i, c)   (RK4 of the model, controls held)
    for i in range(ns):
        propagate(sig[i], c, p, sc, yf[i], fw.full, fw.inputs, fw.rk)
    # prior mean and covariance   x- = sum Wm_i Y_i,   P- = sum Wc_i (Y_i - x-)(Y_i - x-)' + Q
    _unscented_moments(yf, model.wm, model.wc, ns, n, x, cov)
    for a in range(n):
        for b in range(n):
            cov[a, b] += q[a, b]
    # the update draws its sigma points from the prior (filterpy 2.0)
    sigma_points(x, cov, model.sigma_scale, fw, sig)


@hot
def _unscented_moments(
    pts: np.ndarray,
    wm: np.ndarray,
    wc: np.ndarray,
    ns: int,
    n: int,
    mean: np.ndarray,
    cov: np.ndarray,
) -> None:
    """Weighted mean and covariance of the first ``n`` columns of ``ns`` transformed
    sigma points ``pts`` (left as deviations from the mean), the sums as filterpy's."""
    for j in range(n):
        acc = 0.0
        for i in range(ns):
            acc += wm[i] * pts[i, j]
        mean[j] = acc
    for i in range(ns):
        for j in range(n):
            pts[i, j] -= mean[j]
    for a in range(n):
        for b in range(n):
            acc = 0.0
            for i in range(ns):
                acc += pts[i, a] * (wc[i] * pts[i, b])
            cov[a, b] = acc


@hot
def ukf_update(fw: FilterWork, model: FilterModel, m: int, p: np.ndarray) -> None:
    """UKF update with the ``m`` candidate channels of ``fw.idx`` / ``fw.zsel``: gated
    and screened (:func:`screen`), the vertical wind a consider state when frozen."""
    x, cov, sig, zh, zp = fw.x, fw.P, fw.sig, fw.sig_h, fw.zp
    s, si, K, pxz, idx = fw.s, fw.si, fw.k, fw.pxz, fw.idx
    n, ns, wm, wc = x.shape[0], sig.shape[0], model.wm, model.wc
    # through h   Z_i = h(X_i)   (X_i: sigma points of the prior; the fused channels)
    for i in range(ns):
        measure_model(sig[i], idx, m, zh[i])
    # predicted measurement and innovation covariance
    #   zp = sum Wm_i Z_i,   S = sum Wc_i (Z_i - zp)(Z_i - zp)' + R
    _unscented_moments(zh, wm, wc, ns, m, zp, s)
    for a in range(m):
        for b in range(m):
            s[a, b] += model.r[idx[a], idx[b]]
    m = screen(fw, model, m, zh, ns)
    if m == 0:
        return
    frozen = FL.wind_w_frozen(x, cov, p, model.freeze_sigmas, model.freeze_margin)
    wind_w, var_w = x[n - 1], cov[n - 1, n - 1]
    # cross covariance   Pxz = sum Wc_i (X_i - x-)(Z_i - zp)'
    for a in range(n):
        for b in range(m):
            acc = 0.0
            for i in range(ns):
                acc += (wc[i] * (sig[i, a] - x[a])) * zh[i, b]
            pxz[a, b] = acc
    # gain   K = Pxz S^-1
    spd_inverse(s, m, fw.low, si)
    _mul(pxz, si, K, n, m, m)
    # posterior   x = x- + K (z - zp),   P = P- - K S K'
    _correct(fw, m, zp)
    _mul(K, s.T, pxz, n, m, m)  # K S'
    _mul(K, pxz.T, fw.a, n, m, n)  # K (K S')' = K S K'
    for a in range(n):
        for b in range(n):
            cov[a, b] -= fw.a[a, b]
    symmetrise(cov, n)
    _joint_nis(fw, m)
    if frozen:  # Schmidt: the consider state's mean and variance as before the update
        x[n - 1], cov[n - 1, n - 1] = wind_w, var_w


@hot
def _mul(a: np.ndarray, b: np.ndarray, out: np.ndarray, rows: int, inner: int, cols: int) -> None:
    """``out[:rows, :cols] = a[:rows, :inner] @ b[:inner, :cols]`` (sums in index order;
    ``b`` may be a transposed view, ``x.T``)."""
    for i in range(rows):
        for j in range(cols):
            acc = 0.0
            for r in range(inner):
                acc += a[i, r] * b[r, j]
            out[i, j] = acc


@hot
def _correct(fw: FilterWork, m: int, zpred: np.ndarray) -> None:
    """x = x + K (z - zpred) with the fused samples ``fw.zsel[:m]``."""
    y = fw.y
    for r in range(m):
        y[r] = fw.zsel[r] - zpred[r]
    for a in range(fw.x.shape[0]):
        acc = 0.0
        for r in range(m):
            acc += fw.k[a, r] * y[r]
        fw.x[a] = fw.x[a] + acc


# --- EKF ------------------------------------------------------------------------------------
@hot
def transition_jacobian(
    fw: FilterWork, c: np.ndarray, p: np.ndarray, sc: np.ndarray, F: np.ndarray
) -> None:
    """F = df/ds at ``fw.x`` by central differences of the RK4 map (step
    1e-6 max(1, |s_j|)), as :func:`tiltcli.estimation.filters._transition_jacobian`."""
    s = fw.x
    n = s.shape[0]
    sp, sm, fp, fm = fw.vec[0], fw.vec[1], fw.vec[2], fw.vec[3]
    for i in range(n):
        sp[i] = s[i]
        sm[i] = s[i]
    for j in range(n):
        h = 1e-6 * max(1.0, abs(s[j]))
        sp[j] = s[j] + h
        sm[j] = s[j] - h
        propagate(sp, c, p, sc, fp, fw.full, fw.inputs, fw.rk)
        propagate(sm, c, p, sc, fm, fw.full, fw.inputs, fw.rk)
        for i in range(n):
            F[i, j] = (fp[i] - fm[i]) / (2.0 * h)
        sp[j] = s[j]
        sm[j] = s[j]


@hot
def ekf_predict(
    fw: FilterWork, p: np.ndarray, sc: np.ndarray, q: np.ndarray, c: np.ndarray
) -> None:
    """EKF prediction over one control sample with the applied controls ``c`` held."""
    x, cov, F, FP = fw.x, fw.P, fw.a, fw.b
    n = x.shape[0]
    # F = df/dx at the posterior mean (central differences of the RK4 map)
    transition_jacobian(fw, c, p, sc, F)
    # x- = f(x, c)
    fx = fw.vec[0]
    propagate(x, c, p, sc, fx, fw.full, fw.inputs, fw.rk)
    for i in range(n):
        x[i] = fx[i]
    # P- = F P F' + Q
    _mul(F, cov, FP, n, n, n)
    _mul(FP, F.T, cov, n, n, n)
    for a in range(n):
        for b in range(n):
            cov[a, b] += q[a, b]


@hot
def ekf_update(fw: FilterWork, model: FilterModel, m: int, p: np.ndarray) -> None:
    """EKF update (Joseph form) with the ``m`` candidate channels of ``fw.idx`` /
    ``fw.zsel``: gated and screened (:func:`screen`), the vertical wind a consider state
    when frozen."""
    x, cov, H, s, si, K, pht, idx = fw.x, fw.P, fw.h, fw.s, fw.si, fw.k, fw.pxz, fw.idx
    ikh, tmp, r_ = fw.a, fw.b, model.r
    n = x.shape[0]
    # H = dh/dx at x-   (linear rows; pitot row (u_a, w_a) / V)
    measure_jacobian(x, idx, m, H)
    # S = H P- H' + R,   zp = h(x-)
    _mul(cov, H.T, pht, n, n, m)
    _mul(H, pht, s, m, n, m)
    for a in range(m):
        for b in range(m):
            s[a, b] += r_[idx[a], idx[b]]
    measure_model(x, idx, m, fw.zp)
    m_all, m = m, screen(fw, model, m, H, n)
    if m == 0:
        return
    if m < m_all:
        _mul(cov, H.T, pht, n, n, m)  # P- H' of the kept rows
    frozen = FL.wind_w_frozen(x, cov, p, model.freeze_sigmas, model.freeze_margin)
    wind_w, var_w = x[n - 1], cov[n - 1, n - 1]
    # K = P- H' S^-1
    spd_inverse(s, m, fw.low, si)
    _mul(pht, si, K, n, m, m)
    # x = x- + K (z - h(x-))
    _correct(fw, m, fw.zp)
    # P = (I - K H) P- (I - K H)' + K R K'
    _mul(K, H, ikh, n, m, n)
    for a in range(n):
        for b in range(n):
            ikh[a, b] = (1.0 if a == b else 0.0) - ikh[a, b]
    _mul(ikh, cov, tmp, n, n, n)
    for a in range(n):
        for b in range(m):
            acc = 0.0
            for r in range(m):
                acc += K[a, r] * r_[idx[r], idx[b]]
            pht[a, b] = acc  # K R
    _mul(tmp, ikh.T, fw.c, n, n, n)
    _mul(pht, K.T, cov, n, m, n)  # P- is spent: cov holds K R K'
    for a in range(n):
        for b in range(n):
            cov[a, b] = fw.c[a, b] + cov[a, b]
    symmetrise(cov, n)
    _joint_nis(fw, m)
    if frozen:  # Schmidt: the consider state's mean and variance as before the update
        x[n - 1], cov[n - 1, n - 1] = wind_w, var_w


# --- monitoring: gating, fault screening, NIS ------------------------------------------------
@hot
def screen(fw: FilterWork, model: FilterModel, m: int, rows: np.ndarray, n_other: int) -> int:
    """Normalised innovations of the ``m`` candidates, d = (z - zp)^2 / S_cc, into
    ``fw.nis``; the gate and each channel's CUSUM
    (:func:`tiltcli.estimation.filters.screen_channels`); the refused samples removed from
    ``fw.idx``, ``fw.zsel``, ``fw.zp``, ``fw.s`` and from ``rows``: its columns (the
    UKF's Z_i - zp, [2n + 1, m]: ``n_other`` = 2n + 1) or its rows (the EKF's H, [m, n]:
    ``n_other`` = n).
    Returns how many channels are kept."""
    s, zp, idx = fw.s, fw.zp, fw.idx
    for r in range(m):
        y = fw.zsel[r] - zp[r]
        fw.d[r] = y * y / s[r, r]
        fw.nis[idx[r]] = fw.d[r]
    gains = (model.gate, model.cusum_k, model.cusum_h)
    kept = FL.screen_channels(fw.d, idx, m, fw.cusum, fw.failed, gains, fw.keep)
    for r in range(m):
        if not fw.keep[r] and fw.failed[idx[r]] < 0.5:
            fw.gated[idx[r]] += 1.0
    if kept == m:
        return m
    j = 0
    for r in range(m):
        if not fw.keep[r]:
            continue
        idx[j], fw.zsel[j], zp[j] = idx[r], fw.zsel[r], zp[r]
        jj = 0
        for r2 in range(m):
            if fw.keep[r2]:
                fw.low[j, jj] = s[r, r2]
                jj += 1
        if model.kind == UKF:
            for i in range(n_other):
                rows[i, j] = rows[i, r]
        else:
            for i in range(n_other):
                rows[j, i] = rows[r, i]
        j += 1
    for a in range(kept):
        for b in range(kept):
            s[a, b] = fw.low[a, b]
    return kept


@hot
def _joint_nis(fw: FilterWork, m: int) -> None:
    """The joint NIS y' S^-1 y of the ``m`` fused channels (``fw.y``, ``fw.si``) and m."""
    acc = 0.0
    for a in range(m):
        for b in range(m):
            acc += fw.y[a] * fw.si[a, b] * fw.y[b]
    fw.nis[FL.NIS_JOINT] = acc
    fw.nis[FL.NIS_DOF] = float(m)


# --- one filter step, as the loop calls it ---------------------------------------------------
@hot
def start_filter(fw: FilterWork, model: FilterModel, x0: np.ndarray) -> None:
    """Initial estimate from the tiltcli state ``x0`` [8] (wind zero), P = P0, nothing
    held; the UKF's first update draws its sigma points from (x0, P0)."""
    n = fw.x.shape[0]
    for i in range(n):
        fw.x[i] = x0[i + 1] if i < FL.N_BASE else 0.0
        for j in range(n):
            fw.P[i, j] = model.p0[i, j]
    fw.x_pos[0] = x0[P.X]
    for c in range(S.N_MEAS):
        fw.held[c] = math.nan
    PY.reset(fw.mon)
    if model.kind == UKF:
        sigma_points(fw.x, fw.P, model.sigma_scale, fw, fw.sig)


@hot
def predict(fw: FilterWork, model: FilterModel, k: int, p: np.ndarray, c: np.ndarray) -> None:
    """Propagate run ``k``'s filter over one control sample with the applied plant inputs
    ``c`` [8] held (F1, F2, tilt command read); x dead-reckoned (trapezoidal)."""
    row = np.int64(k) if model.q.shape[0] > 1 else np.int64(0)  # one type (prange: unsigned)
    sc, q = model.scalars[row], model.q[row]
    u_before = fw.x[FL.FU]
    if model.kind == UKF:
        ukf_predict(fw, model, p, sc, q, c)
    else:
        ekf_predict(fw, p, sc, q, c)
    fw.x_pos[0] += 0.5 * sc[SC_DT] * (u_before + fw.x[FL.FU])


@hot
def update(fw: FilterWork, model: FilterModel, fresh: np.ndarray, p: np.ndarray) -> None:
    """Fuse the held samples of the ``fresh`` channels (see :func:`select_channels`) of
    a run flying parameters ``p``; ``fw.nis`` holds the update's normalised innovations
    (NaN and a count of 0 when nothing is fused)."""
    for c in range(FL.N_NIS):
        fw.nis[c] = math.nan
    fw.nis[FL.NIS_DOF] = 0.0
    if model.parity:  # analytic redundancy first (may declare failures)
        PY.screen(fw.mon, fw.held, fresh, p[P.DT_CTRL], model.r, fw.failed)
    m = select_channels(fw, fresh, model.airspeed_min)
    if m == 0:
        return
    if model.kind == UKF:
        ukf_update(fw, model, m, p)
    else:
        ekf_update(fw, model, m, p)


@hot
def estimated_state(fw: FilterWork) -> None:
    """The tiltcli state [8] of the estimate into ``fw.x_hat`` (x dead-reckoned)."""
    fw.x_hat[P.X] = fw.x_pos[0]
    for i in range(FL.N_BASE):
        fw.x_hat[i + 1] = fw.x[i]


@hot
def state_std(s: np.ndarray, cov: np.ndarray, out: np.ndarray) -> None:
    """The filter's 1-sigma of what it estimates, into ``out`` [:data:`N_SD`]: the square
    roots of the covariance diagonal (filter-state order ``z .. tau_dot``, then the wind
    states, NaN when the filter does not carry them) and, at :data:`SD_AIRSPEED`, the
    airspeed's, propagated to first order through V = |(u - wind_u, w - wind_w)|:
    sigma_V^2 = g P g' with g = dV/ds = (u_a, w_a, -u_a, -w_a) / V on (u, w, wind_u,
    wind_w), V at least 1 mm/s (the pitot row of :func:`measure_jacobian`). A negative
    variance from round-off reads as zero. Both backends log this after each update."""
    n = s.shape[0]
    for i in range(N_SD - 1):
        out[i] = math.sqrt(max(cov[i, i], 0.0)) if i < n else math.nan
    ua, wa = air_relative(s)
    v = max(math.sqrt(ua * ua + wa * wa), 1e-3)
    gu, gw = ua / v, wa / v
    var = gu * gu * cov[FL.FU, FL.FU] + 2.0 * gu * gw * cov[FL.FU, FL.FW]
    var += gw * gw * cov[FL.FW, FL.FW]
    if n > FL.N_BASE:  # the wind states enter with the opposite sign: -g on (wind_u, wind_w)
        iu, iw = FL.FWIND_U, FL.FWIND_W
        var += gu * gu * cov[iu, iu] + 2.0 * gu * gw * cov[iu, iw] + gw * gw * cov[iw, iw]
        var -= 2.0 * (gu * gu * cov[FL.FU, iu] + gu * gw * cov[FL.FU, iw])
        var -= 2.0 * (gw * gu * cov[FL.FW, iu] + gw * gw * cov[FL.FW, iw])
    out[SD_AIRSPEED] = math.sqrt(max(var, 0.0))


@hot
def estimated_wind(fw: FilterWork) -> tuple[float, float]:
    """Estimated wind (forward, down) [m/s]; zero unless the filter carries it."""
    if fw.x.shape[0] > FL.N_BASE:
        return fw.x[FL.FWIND_U], fw.x[FL.FWIND_W]
    return 0.0, 0.0
