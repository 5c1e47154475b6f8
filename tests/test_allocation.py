"""Thrust allocation (tiltcli.controllers.allocation.allocate), property-based.

Invariants of the split (paper Eq. 2, 9, 11-12, assumption 3):

* code 0 (demand met): F1 + F2 = T and F1 g - F2 h = M exactly (rel 1e-9);
* code 1 (thrust clipped, moment met): F1 g - F2 h = M, and the thrust is the demand
  clipped to the interval of thrusts for which both groups stay inside [0, F_max];
* code 2 (neither): no admissible split meets M, i.e. M lies outside
  [-F2max h, F1max g], and each group is clipped on its own;
* always 0 <= F1 <= F1max, 0 <= F2 <= F2max.

The feasibility interval is recomputed here independently, parametrised by F1
(F2 = (F1 g - M) / h), not by the library's T-interval algebra. g, h come from
``lever_arms`` of the default geometry, where g, h > 0 for every tilt in [0, 90] deg.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltcli.config import load
from tiltcli.controllers.allocation import allocate, allocate_batch
from tiltcli.physics import params as prm
from tiltcli.physics.propulsion import lever_arms

CONFIG = load()[0]
PARAMS = prm.pack(CONFIG)
WEIGHT = CONFIG.aircraft.weight_n
F1MAX, F2MAX = CONFIG.aircraft.f1_max_n, CONFIG.aircraft.f2_max_n
G90, H90 = lever_arms(math.pi / 2, PARAMS)
M_RANGE = 1.5 * WEIGHT * H90  # beyond the largest achievable moment, so code 2 occurs
REL = 1e-9

thrusts = st.floats(0.0, 1.5 * WEIGHT, allow_nan=False)
moments = st.floats(-M_RANGE, M_RANGE, allow_nan=False)
tilts = st.floats(0.0, 90.0, allow_nan=False)


def _arms(tilt_deg: float) -> tuple[float, float]:
    return lever_arms(math.radians(tilt_deg), PARAMS)


def _scale(thrust: float, g: float, h: float) -> tuple[float, float]:
    """Absolute tolerances: thrust to REL of the largest force, moment to REL of the
    largest moment in play."""
    f_scale = max(thrust, F1MAX + F2MAX)
    return REL * f_scale, REL * f_scale * max(g, h)


def _feasible_thrust_interval(moment: float, g: float, h: float) -> tuple[float, float] | None:
    """Thrusts T = F1 + F2 reachable with F1 g - F2 h = M inside the limits (g, h > 0).

    F2 = (F1 g - M) / h, so T = F1 (g + h) / h - M / h grows with F1; F1 is limited by
    0 <= F1 <= F1max and 0 <= F2 <= F2max, i.e. M / g <= F1 <= (F2max h + M) / g."""
    f1_lo = max(0.0, moment / g)
    f1_hi = min(F1MAX, (F2MAX * h + moment) / g)
    if f1_lo > f1_hi:
        return None
    return f1_lo * (g + h) / h - moment / h, f1_hi * (g + h) / h - moment / h


@settings(max_examples=1500, deadline=None)
@given(thrust=thrusts, moment=moments, tilt=tilts)
def test_allocation_invariants(thrust, moment, tilt):
    """Eq. 2 met when code 0; moment met and thrust clipped to the admissible interval
    when code 1; code 2 only when no admissible split meets the moment; limits always."""
    g, h = _arms(tilt)
    assert g > 0 and h > 0
    f1, f2, code = allocate(thrust, moment, g, h, F1MAX, F2MAX)
    tol_f, tol_m = _scale(thrust, g, h)
    interval = _feasible_thrust_interval(moment, g, h)
    if code == 0:
        assert f1 + f2 == pytest.approx(thrust, abs=tol_f)
        assert f1 * g - f2 * h == pytest.approx(moment, abs=tol_m)
    elif code == 1:
        assert f1 * g - f2 * h == pytest.approx(moment, abs=tol_m)
        assert interval is not None
        lo, hi = interval
        assert f1 + f2 == pytest.approx(min(max(thrust, lo), hi), abs=tol_f)
    else:
        assert code == 2
        assert interval is None or interval[1] - interval[0] < tol_f
        assert not -F2MAX * h - tol_m <= moment <= F1MAX * g + tol_m
    # limits hold to rounding (the clipped split is computed, not clamped)
    assert -tol_f <= f1 <= F1MAX + tol_f
    assert -tol_f <= f2 <= F2MAX + tol_f


@settings(max_examples=1000, deadline=None)
@given(thrust=thrusts, moment=moments, tilt=tilts)
def test_demand_inside_limits_is_always_met(thrust, moment, tilt):
    """Converse of code 0: if the exact Eq. 2 split lies inside the limits, allocate
    returns it with code 0 (no needless clipping)."""
    g, h = _arms(tilt)
    f1 = (thrust * h + moment) / (g + h)
    f2 = (thrust * g - moment) / (g + h)
    if 0.0 <= f1 <= F1MAX and 0.0 <= f2 <= F2MAX:
        assert allocate(thrust, moment, g, h, F1MAX, F2MAX)[2] == 0


@settings(max_examples=1000, deadline=None)
@given(thrust=thrusts, moment=moments, tilt=tilts)
def test_equivalent_to_paper_eq_11_12(thrust, moment, tilt):
    """Paper Eq. 11-12, F1 = C/g + C_th/(g+h), F2 = C/h - C_th/(g+h), with
    C = T g h / (g + h) and C_th = M_T, is the same split as the library's
    F1 = (T h + M)/(g+h), F2 = (T g - M)/(g+h) wherever g, h > 0."""
    g, h = _arms(tilt)
    f1, f2, code = allocate(thrust, moment, g, h, F1MAX, F2MAX)
    c = thrust * g * h / (g + h)
    f1_paper = c / g + moment / (g + h)
    f2_paper = c / h - moment / (g + h)
    tol_f = _scale(thrust, g, h)[0]
    if code == 0:
        assert f1 == pytest.approx(f1_paper, abs=tol_f)
        assert f2 == pytest.approx(f2_paper, abs=tol_f)
    # and Eq. 11-12 themselves satisfy Eq. 2 (unconstrained)
    assert f1_paper + f2_paper == pytest.approx(thrust, abs=tol_f)
    assert f1_paper * g - f2_paper * h == pytest.approx(moment, abs=tol_f * max(g, h))


def test_hover_split_and_named_cases():
    """Hand cases at tilt 90 (g = 2.6 m, h = 5.2 m): hover W with M = 0 -> F1 = 2 F2,
    code 0; excess thrust -> code 1 with M kept; impossible moment -> code 2, clipped."""
    f1, f2, code = allocate(WEIGHT, 0.0, G90, H90, F1MAX, F2MAX)
    assert code == 0 and f1 == pytest.approx(2 * f2, rel=1e-12)
    f1, f2, code = allocate(2.0 * WEIGHT, 1e4, G90, H90, F1MAX, F2MAX)
    assert code == 1
    assert f1 * G90 - f2 * H90 == pytest.approx(1e4, rel=1e-9)
    assert f1 + f2 <= F1MAX + F2MAX
    f1, f2, code = allocate(WEIGHT, 2.0 * F1MAX * G90, G90, H90, F1MAX, F2MAX)
    assert code == 2 and f1 == F1MAX and f2 == 0.0


def test_allocate_batch_matches_scalar():
    """The vectorised wrapper returns the scalar results element by element (and the
    sampled demand range of the property tests exercises all three codes)."""
    rng = np.random.default_rng(3)
    n = 400
    t = rng.uniform(0, 1.5 * WEIGHT, n)
    m = rng.uniform(-M_RANGE, M_RANGE, n)
    tau = rng.uniform(0, math.pi / 2, n)
    g, h = np.array([lever_arms(x, PARAMS) for x in tau]).T
    f1, f2, code = allocate_batch(t, m, g, h, F1MAX, F2MAX)
    assert set(code.tolist()) == {0, 1, 2}
    for i in range(n):
        assert (f1[i], f2[i], code[i]) == allocate(t[i], m[i], g[i], h[i], F1MAX, F2MAX)


def test_code_1_split_is_strictly_inside_limits():
    """Assumption 3 read literally: 0 <= F <= F_max with no rounding excess."""
    f1, f2, code = allocate(145521.2580019829, 231312.1600259681, 2.6, 5.2, F1MAX, F2MAX)
    assert code == 1
    assert 0.0 <= f1 <= F1MAX and 0.0 <= f2 <= F2MAX
