"""Feedback-linearised thrust allocation (paper section 5.6-5.9, Eq. 9-12).

Eq. 9 solved for the thrust gives a required total thrust T along the thrust line and a
required thrust moment M_T. With Eq. 2, F1 + F2 = T and F1 g - F2 h = M_T, so

    F1 = (T h + M_T) / (g + h),     F2 = (T g - M_T) / (g + h).

The paper's Eq. 11-12 write the same split as F1 = C/g + C_theta/(g+h),
F2 = C/h - C_theta/(g+h), which reproduces Eq. 2 only with C = T g h / (g+h) and divides
by g and h separately. With the tail nacelles above the wing nacelles (paper 2.5) the
wing arm g(tau) = x1 sin tau + z1 cos tau changes sign near tau = 0 in some geometries,
and h(0) can vanish, so Eq. 11-12 are singular inside the conversion while the form
above needs only g + h != 0: the two thrust lines must not pass the CG at the same
moment arm, which the config validation guarantees (tail pivots above wing pivots).

Saturation (F in [0, F_max], assumption 3): the pitch moment has priority. The thrust is
clipped to the interval in which both groups stay inside their limits for the demanded
moment; if no such thrust exists, each group is clipped on its own. With a thrust floor
(``control.thrust_floor_ratio``) the lower limits are that share of each group's limit
while the floor and the moment fit together.
"""

from __future__ import annotations

import numpy as np

from tiltcli._runtime.jit import hot


@hot
def _thrust_interval(
    moment_nm: float, g_m: float, h_m: float, f1_lo: float, f1_hi: float, f2_lo: float, f2_hi: float
) -> tuple[float, float]:
    """The total thrusts T for which both groups lie within their bounds at moment M:
    f1_lo <= (T h + M)/(g + h) <= f1_hi and f2_lo <= (T g - M)/(g + h) <= f2_hi."""
    gh = g_m + h_m
    lo, hi = f1_lo + f2_lo, f1_hi + f2_hi
    if h_m > 1e-9:
        lo = max(lo, (f1_lo * gh - moment_nm) / h_m)
        hi = min(hi, (f1_hi * gh - moment_nm) / h_m)
    elif h_m < -1e-9:
        lo = max(lo, (f1_hi * gh - moment_nm) / h_m)
        hi = min(hi, (f1_lo * gh - moment_nm) / h_m)
    if g_m > 1e-9:
        lo = max(lo, (f2_lo * gh + moment_nm) / g_m)
        hi = min(hi, (f2_hi * gh + moment_nm) / g_m)
    elif g_m < -1e-9:
        lo = max(lo, (f2_hi * gh + moment_nm) / g_m)
        hi = min(hi, (f2_lo * gh + moment_nm) / g_m)
    return lo, hi


@hot
def allocate(
    thrust_n: float,
    moment_nm: float,
    g_m: float,
    h_m: float,
    f1_max_n: float,
    f2_max_n: float,
    floor_ratio: float = 0.0,
) -> tuple[float, float, int]:
    """Split total thrust and thrust moment into (F1, F2, saturation).

    ``floor_ratio``: each group is kept at least this share of its limit (a minimum-thrust
    floor: the thrust is raised, the moment kept, so neither group is ever idle and the
    pitch moment keeps both signs of authority), where both limits allow it; else the
    floor is 0 (assumption 3).

    saturation: 0 demand met; 1 thrust clipped (or raised to the floor), moment met;
    2 moment not met either."""
    gh = g_m + h_m
    f1 = (thrust_n * h_m + moment_nm) / gh
    f2 = (thrust_n * g_m - moment_nm) / gh
    f1_lo, f2_lo = floor_ratio * f1_max_n, floor_ratio * f2_max_n
    if f1_lo <= f1 <= f1_max_n and f2_lo <= f2 <= f2_max_n:
        return f1, f2, 0
    lo, hi = _thrust_interval(moment_nm, g_m, h_m, f1_lo, f1_max_n, f2_lo, f2_max_n)
    if lo > hi:  # the floor and the moment do not fit together: no floor
        if 0.0 <= f1 <= f1_max_n and 0.0 <= f2 <= f2_max_n:
            return f1, f2, 0
        f1_lo, f2_lo = 0.0, 0.0
        lo, hi = _thrust_interval(moment_nm, g_m, h_m, 0.0, f1_max_n, 0.0, f2_max_n)
    if lo <= hi:
        t = min(max(thrust_n, lo), hi)
        # clamp: recomputing from the clipped thrust can overshoot a limit by rounding
        f1 = min(max((t * h_m + moment_nm) / gh, f1_lo), f1_max_n)
        f2 = min(max((t * g_m - moment_nm) / gh, f2_lo), f2_max_n)
        return f1, f2, 1
    return min(max(f1, 0.0), f1_max_n), min(max(f2, 0.0), f2_max_n), 2


def allocate_batch(thrust_n, moment_nm, g_m, h_m, f1_max_n, f2_max_n):
    """Vectorised :func:`allocate` over equal-length arrays; returns (F1, F2, saturation code)."""
    args = np.broadcast_arrays(
        *(np.asarray(a, float) for a in (thrust_n, moment_nm, g_m, h_m, f1_max_n, f2_max_n))
    )
    out = np.array([allocate(*vals) for vals in zip(*(a.ravel() for a in args), strict=True)])
    shape = args[0].shape
    return out[:, 0].reshape(shape), out[:, 1].reshape(shape), out[:, 2].astype(int).reshape(shape)
