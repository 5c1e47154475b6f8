"""Is the estimator consistent? Its normalised innovations (NIS) and, where the truth is
known (every simulated run), its normalised estimation errors (NEES), against their
chi-square bounds; the wind estimate's final error in sigmas; the sensors it isolated.

A filter whose model and noise figures are right has, at every update,

* per channel ``c``: ``d_c = y_c^2 / S_cc`` (the innovation of the prior over its predicted
  variance) distributed chi-square with 1 degree of freedom (the marginal of a Gaussian);
* jointly over the ``m`` channels fused: ``y' S^-1 y`` chi-square with m degrees of
  freedom (Bar-Shalom, Li & Kirubarajan, *Estimation with Applications to Tracking and
  Navigation*, 2001, sections 5.4.2 and 5.4.3);
* with the truth ``x``: ``(x - x_hat)' P^-1 (x - x_hat)`` chi-square with n degrees of
  freedom (n the filter states).

Each is compared sample by sample with its two-sided 95 % bounds, ``chi2.ppf(0.025, dof)``
and ``chi2.ppf(0.975, dof)``: a consistent filter has 95 % of its samples inside.

The test and its tolerance (:data:`INSIDE_MIN`, :data:`INSIDE_MAX`)
    "Consistent" is: the fraction of the joint NIS samples inside their 95 % bounds lies
    in [0.90, 0.99]. Why these limits, and not a binomial interval about 0.95: the
    innovations of a filter on a nonlinear plant with a tuned (not derived) process
    noise are not exactly white, so a confidence interval for independent samples
    (about +-0.5 % over a 60 s run's 6000 updates) would call every real filter
    inconsistent. What the limits allow, worked out for a scalar innovation whose true
    variance is ``c`` times the one the filter predicts: inside = P(chi2_1 in
    [0.00098 / c, 5.02 / c]) is 0.95 at c = 1, 0.904 at c = 1.6 and 0.87 at c = 2
    (overconfident: the lower limit 0.90 admits a variance underpredicted by up to
    1.6x, a 1-sigma by 1.27x); 0.963 at c = 0.5 and 0.99 is not reached by a scalar at
    any c (the lower tail keeps 1-2 %): the upper limit catches a joint NIS whose
    channels are all far too pessimistic. The mean NIS per degree of freedom (1 when
    consistent) is reported with it, because the fraction alone barely sees a pessimistic
    filter. A filter told its sensors are 10 times better than they are (noise 1-sigma
    / 10, gate and isolation off) has c of about 100: inside 0.006-0.008, mean NIS per
    dof 64 (calm 60 s conversion, sensor seeds 1-3; ``tests/test_estimator_consistency.py``);
    with the gate and isolation on it declares every channel failed within 0.25 s of
    fusing it.

Measured (UKF, 60 s forward conversions, 200 runs each): calm air, joint NIS inside
0.9465-0.9593 (mean 0.9526, mean NIS per dof 0.94), NEES inside 0.70-0.80 (mean NEES per
dof about 0.5: the process noise is tuned on the safe side, P is pessimistic); moderate
Dryden, NIS inside 0.9467-0.9595 (mean 0.9529), NEES inside 0.81-0.86. The
back-conversion (sensor seeds 1-4): NIS inside 0.9495-0.9559, NEES 0.72-0.76.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tiltcli.estimation import filters as FL
from tiltcli.estimation import sensors as SN
from tiltcli.sim import claims as CL

#: the two-sided probability of the chi-square bounds
BOUND_PROBABILITY = 0.95
#: "estimator consistent": the fraction of joint-NIS samples inside their 95 % bounds
#: (the targets of :data:`tiltcli.sim.claims.ESTIMATOR_CLAIMS`, written there once)
INSIDE_MIN, INSIDE_MAX = (claim.target for claim in CL.ESTIMATOR_CLAIMS)
#: a wind estimate further than this many of its 1-sigmas from the truth is "run away"
WIND_SIGMAS = 3.0


def chi2_bounds(dof: np.ndarray | int) -> tuple[np.ndarray, np.ndarray]:
    """The two-sided :data:`BOUND_PROBABILITY` bounds of chi-square with ``dof`` degrees of
    freedom (lower, upper)."""
    from scipy.stats import chi2

    tail = 0.5 * (1.0 - BOUND_PROBABILITY)
    d = np.asarray(dof, dtype=float)
    return chi2.ppf(tail, d), chi2.ppf(1.0 - tail, d)


def _inside(values: np.ndarray, dof: np.ndarray) -> tuple[float, float, int]:
    """(fraction inside the bounds, mean value per degree of freedom, count) of the
    finite ``values`` with degrees of freedom ``dof`` (> 0)."""
    ok = np.isfinite(values) & (dof > 0)
    if not ok.any():
        return math.nan, math.nan, 0
    v, d = values[ok], dof[ok]
    lo, hi = chi2_bounds(d)
    return float(np.mean((v >= lo) & (v <= hi))), float(np.mean(v / d)), int(ok.sum())


def metrics(
    nis: np.ndarray,
    nees: np.ndarray,
    n_states: int,
    wind: np.ndarray | None,
    sd: np.ndarray,
    isolated: np.ndarray,
    gated: np.ndarray,
    dt: float,
) -> dict[str, Any]:
    """The consistency metrics of one run from its estimator logs.

    Parameters
    ----------
    nis : np.ndarray
        [k, N_NIS] per control sample flown: the update's per-channel normalised
        innovations, the joint NIS and its degrees of freedom (NaN / 0: nothing fused).
    nees : np.ndarray
        [k, 2] NEES of the whole filter state (``n_states`` degrees of freedom) and of
        the wind states (2).
    wind : np.ndarray or None
        [k, 4] true (forward, down) and estimated wind [m/s]; None without wind states.
    sd : np.ndarray
        [k, N_SD] the filter's 1-sigma (:func:`tiltcli.estimation.compiled.state_std`).
    isolated : np.ndarray
        [7] the sample at which each channel was declared failed (-1: never).
    gated : np.ndarray
        [7] how many samples of each channel the gate refused.
    dt : float
        Control sample [s].

    Returns
    -------
    dict
        ``nis_inside_95`` (fraction of joint-NIS samples inside the bounds),
        ``nis_mean_per_dof``, per channel ``nis_inside_95_<channel>`` and
        ``nis_mean_<channel>``; ``nees_inside_95``, ``nees_mean_per_dof`` (and
        ``nees_wind_*`` with wind states); ``estimator_consistent`` (the claim's test);
        ``wind_error_sigmas_final`` (the larger of the two wind states' |error| / 1-sigma
        at the last sample) and ``wind_beyond_3_sigma``; ``isolated_<channel>_s`` (the
        time a channel was declared failed, None if never), ``gated_<channel>``.
    """
    out: dict[str, Any] = {}
    inside, mean, count = _inside(nis[:, FL.NIS_JOINT], nis[:, FL.NIS_DOF])
    out["nis_inside_95"], out["nis_mean_per_dof"], out["nis_samples"] = inside, mean, count
    ones = np.ones(nis.shape[0])
    for c, name in enumerate(SN.CHANNELS):
        inside, mean, _ = _inside(nis[:, c], ones)
        out[f"nis_inside_95_{name}"], out[f"nis_mean_{name}"] = inside, mean
    inside, mean, _ = _inside(nees[:, 0], np.full(nees.shape[0], float(n_states)))
    out["nees_inside_95"], out["nees_mean_per_dof"] = inside, mean
    out["estimator_consistent"] = bool(INSIDE_MIN <= out["nis_inside_95"] <= INSIDE_MAX)
    if wind is not None:
        inside, mean, _ = _inside(nees[:, 1], np.full(nees.shape[0], 2.0))
        out["nees_wind_inside_95"], out["nees_wind_mean_per_dof"] = inside, mean
        err = np.abs(wind[-1, 2:] - wind[-1, :2])
        sigma = sd[-1, [FL.FWIND_U, FL.FWIND_W]]
        out["wind_error_sigmas_final"] = float(np.max(err / sigma))
        out["wind_beyond_3_sigma"] = bool(out["wind_error_sigmas_final"] > WIND_SIGMAS)
    for c, name in enumerate(SN.CHANNELS):
        out[f"isolated_{name}_s"] = float(isolated[c] * dt) if isolated[c] >= 0 else None
        out[f"gated_{name}"] = int(gated[c])
    return out
