"""Issue 29, flying near the bound: the allocation's thrust floor, the tilt rate eased at
the thrust limit, and the forward conversion against ``tiltcli optimize``'s bound.

The bound 11.2255 s (forward, 8 deg/s, the shipped limits: altitude band 2 m, pitch
+-0.1 deg, thrust and power, corridor) was solved with ``tiltcli optimize`` when this
was written (IPOPT converged, the same value as issue 28's); the closed loop flew
11.54 s (1.028x), the paper's law 12.45 s (1.109x).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltcli.controllers import law
from tiltcli.controllers.allocation import allocate
from tiltcli.physics import params as P

F1MAX, F2MAX = 117679.8, 58839.9
FORWARD_BOUND_S = 11.2255
#: ``tiltcli optimize --direction back --ride`` (corridor and ride limits), 240 intervals
#: (160: 49.29 s); issue 29's yardstick for the back-conversion
BACK_BOUND_S = 49.12


@settings(max_examples=300, deadline=None)
@given(
    st.floats(0.0, F1MAX + F2MAX),
    st.floats(-2e5, 2e5),
    st.floats(0.3, 6.0),
    st.floats(0.3, 6.0),
    st.floats(0.0, 0.1),
)
def test_floor_keeps_both_groups_above_it_with_the_moment_kept(thrust, moment, g, h, ratio):
    f1, f2, code = allocate(thrust, moment, g, h, F1MAX, F2MAX, ratio)
    assert 0.0 <= f1 <= F1MAX and 0.0 <= f2 <= F2MAX
    # the moment can be met with both groups on their floors: it is, and both are there
    lo1, lo2 = ratio * F1MAX, ratio * F2MAX
    t_lo = max(lo1 + lo2, (lo1 * (g + h) - moment) / h, (lo2 * (g + h) + moment) / g)
    t_hi = min(F1MAX + F2MAX, (F1MAX * (g + h) - moment) / h, (F2MAX * (g + h) + moment) / g)
    if t_lo <= t_hi:
        assert code in (0, 1)
        assert f1 >= lo1 * (1 - 1e-12) and f2 >= lo2 * (1 - 1e-12)
        assert f1 * g - f2 * h == pytest.approx(moment, abs=1e-6 * (abs(moment) + F1MAX))
        # the thrust is the demand's, moved only as far as the interval needs
        expected = min(max(thrust, t_lo), t_hi)
        assert f1 + f2 == pytest.approx(expected, rel=1e-9, abs=1e-6)


def test_floor_zero_is_the_unfloored_allocation_and_an_unfitting_floor_is_dropped():
    assert allocate(1000.0, 5e4, 2.0, 3.0, F1MAX, F2MAX, 0.0) == allocate(
        1000.0, 5e4, 2.0, 3.0, F1MAX, F2MAX
    )
    # a moment only one group at its limit and the other at zero can give
    moment = F1MAX * 2.0
    f1, f2, code = allocate(F1MAX, moment, 2.0, 3.0, F1MAX, F2MAX, 0.05)
    assert (f1, f2, code) == allocate(F1MAX, moment, 2.0, 3.0, F1MAX, F2MAX, 0.0)


def _params(start_ratio: float) -> np.ndarray:
    p = np.zeros(P.N_PARAM)
    p[P.TILT_GOV] = start_ratio
    return p


def _cmd(conversion: float) -> law.Command:
    return law.Command(300.0, 0.0, 70.0, conversion, 1.0, F1MAX, F2MAX)


@pytest.mark.parametrize(
    ("ratio", "share"), [(0.5, 1.0), (0.98, 1.0), (0.99, 0.5), (1.0, 0.0), (1.2, 0.0)]
)
def test_tilt_rate_share_falls_linearly_to_zero_at_the_limit(ratio, share):
    controls = np.zeros(P.N_INPUT)
    controls[P.F1] = 0.3 * F1MAX
    controls[P.F2] = ratio * F2MAX  # the group nearer its limit decides
    assert law.tilt_rate_share(controls, _cmd(1.0), _params(0.98)) == pytest.approx(share)
    assert law.tilt_rate_share(controls, _cmd(-1.0), _params(0.98)) == 1.0  # back: never
    assert law.tilt_rate_share(controls, _cmd(1.0), _params(1.0)) == 1.0  # 1: off


def test_tilt_loop_rate_scale_scales_the_rate_limit():
    p = np.zeros(P.N_PARAM)
    p[P.K_TAU], p[P.TAU_RATE_MAX], p[P.DT_CTRL] = 10.0, math.radians(8.0), 0.01
    p[P.TAU_MIN], p[P.TAU_MAX] = 0.0, math.radians(97.5)
    speed, tilt = np.array([0.0, 68.0]), np.array([0.0, 0.0])
    for scale in (1.0, 0.25, 0.0):
        cs = np.zeros(law.N_CS)
        cs[law.CS_TAU_C] = math.radians(45.0)
        law.tilt_loop(cs, 30.0, math.radians(45.0), 1.0, speed, tilt, p, 1.0, scale)
        step = math.radians(45.0) - cs[law.CS_TAU_C]
        assert step == pytest.approx(scale * math.radians(8.0) * 0.01, abs=1e-15)


@pytest.mark.slow
def test_forward_conversion_within_3_percent_of_the_bound_with_the_paper_claims():
    from tiltcli.app.simulate import simulate

    run = simulate("transition")
    m = run.metrics
    assert m["transition_time_s"] / FORWARD_BOUND_S <= 1.03
    assert all(c["pass"] for c in run.claims), [c for c in run.claims if not c["pass"]]
    tilt_rate = np.asarray(run.tables[0]["tilt_rate_deg_s"])
    # the full-rate ramp: the servo runs at the limit for most of the conversion
    assert np.mean(np.abs(tilt_rate) > 7.9) * run.tables[0]["time_s"][-1] > 8.0


@pytest.mark.slow
def test_aeroplane_point_least_damping_at_least_0_4():
    from tiltcli.app.config import load_config
    from tiltcli.sim import linearise as L

    cfg = load_config()
    (pt,) = [p for p in L.design_points(cfg, 300.0) if p.name == "aeroplane"]
    s = L.linearise(cfg, pt).s_poles
    zeta = -s.real / np.abs(s)
    assert zeta.min() >= 0.4


@pytest.fixture(scope="module")
def back_run():
    from tiltcli.app.simulate import simulate

    return simulate("transition", direction="back")


@pytest.mark.slow
def test_back_conversion_brakes_on_aft_thrust_nearer_the_bound(back_run):
    m = back_run.metrics
    # the law braking on drag with the thrust near zero flew 59.80 s (1.217x); braking at
    # the stall pitch once the wing there lifts under the weight, 57.78 s (1.176x); now
    # 56.88 s (1.158x)
    assert m["time_to_hover_s"] / BACK_BOUND_S < 1.17
    failed = [c["metric"] for c in back_run.claims if not c["pass"]]
    assert failed == ["time_to_hover_s"]  # only the 40 s of issue 15
    t = back_run.tables[0]
    decel = -np.gradient(np.asarray(t["u_m_s"]), np.asarray(t["time_s"]))
    tilt = np.asarray(t["tilt_deg"])
    # the nacelles past vertical carry the braking: above 2.5 m/s^2 there
    assert np.max(decel[tilt > 97.0]) > 2.5


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="issue 29's 1.05x: 56.88 s (1.158x); left: the wing-borne drag phase (60-55 m/s, "
    "3.7 s behind the optimum's 10 m zoom climb), the lift peak's crossing (1 s), the stall "
    "attitude (the optimum climbs to fly 12 deg of pitch at 14 deg of angle of attack)",
)
def test_back_conversion_within_5_percent_of_the_bound(back_run):
    assert back_run.metrics["time_to_hover_s"] / BACK_BOUND_S <= 1.05
