"""The plant integrator (tiltcli.physics.fused.rk4_step) against an independent one.

Open-loop plant, inputs held (no controller): the reference is SciPy's 8th-order
Dormand-Prince ``solve_ivp(method="DOP853", rtol=1e-10, atol=1e-10)`` on the same
right-hand side ``derivatives``. The flight case is deliberately non-trivial: 40 m/s
forward flight at tilt 45 deg with a pitch rate, a climb rate and the tilt servo
commanded to 30 deg so tau, tau_dot and the nacelle reaction torque (Eq. 3) all move;
F1 and F2 are constant. Every state variable changes over the 5 s.

Errors are per state component, max over the trajectory, relative to that component's
largest magnitude along the reference trajectory.

Measured (recorded when the test was written):
  dt = 0.04: 2.5e-4   dt = 0.02: 1.4e-5   dt = 0.01: 8.4e-7   dt = 0.005: 5.1e-8
  (worst component: tau_dot), fitted slope 4.09.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tiltcli.config import load
from tiltcli.physics import params as prm
from tiltcli.physics.dynamics import derivatives
from tiltcli.physics.fused import rk4_step
from tiltcli.physics.trim import trim_hover

DURATION_S = 5.0
DTS = (0.04, 0.02, 0.01, 0.005)


def _make_case() -> dict:
    config = load()[0]
    p = prm.pack(config)
    weight = config.aircraft.weight_n
    x0 = np.zeros(prm.N_STATE)
    x0[prm.Z], x0[prm.U], x0[prm.W] = -300.0, 40.0, 0.5
    x0[prm.THETA], x0[prm.Q] = math.radians(2.0), math.radians(3.0)
    x0[prm.TAU], x0[prm.TAU_DOT] = math.radians(45.0), 0.0
    u = np.zeros(prm.N_INPUT)
    u[prm.F1], u[prm.F2], u[prm.TAU_CMD] = 0.45 * weight, 0.22 * weight, math.radians(30.0)
    ref = solve_ivp(
        lambda t, y: derivatives(y, u, p)[0],
        (0.0, DURATION_S),
        x0,
        method="DOP853",
        rtol=1e-10,
        atol=1e-10,
        dense_output=True,
    )
    assert ref.success
    times = np.linspace(0.0, DURATION_S, 501)
    scale = np.max(np.abs(ref.sol(times)), axis=1)
    return {"p": p, "x0": x0, "u": u, "ref": ref, "scale": scale}


@pytest.fixture(scope="module")
def case():
    return _make_case()


def _rk4_error(case, dt: float) -> np.ndarray:
    """Per-component max |RK4 - reference| / max |reference| over the trajectory."""
    state = case["x0"].copy()
    work = np.empty((5, prm.N_STATE))
    err = np.zeros(prm.N_STATE)
    for k in range(round(DURATION_S / dt)):
        rk4_step(state, case["u"], case["p"], dt, work)
        err = np.maximum(err, np.abs(state - case["ref"].sol((k + 1) * dt)))
    return err / case["scale"]


def test_case_is_non_trivial(case):
    """Every state component moves: the servo slews, the aircraft pitches and climbs."""
    end = case["ref"].y[:, -1]
    start = case["x0"]
    traj = case["ref"].sol(np.linspace(0.0, DURATION_S, 501))
    assert np.all(np.ptp(traj, axis=1) > 1e-2)
    assert math.degrees(end[prm.TAU]) == pytest.approx(30.0, abs=0.1)  # servo settled
    assert np.max(np.abs(case["ref"].sol(np.linspace(0, 1, 101))[prm.TAU_DOT])) > 0.1
    assert abs(end[prm.THETA] - start[prm.THETA]) > math.radians(5.0)
    assert abs(end[prm.U] - start[prm.U]) > 5.0
    assert abs(end[prm.W] - start[prm.W]) > 5.0


def test_rk4_agrees_with_dop853_at_control_rate(case):
    """At dt = 0.01 s (the 100 Hz control rate, one substep) RK4 agrees with DOP853 to
    2e-6 of each component's range over 5 s (measured 8.4e-7, tau_dot)."""
    err = _rk4_error(case, 0.01)
    assert np.max(err) < 2e-6, dict(zip(prm.STATE_NAMES, err, strict=True))


def test_rk4_is_fourth_order(case):
    """The fitted slope of log(error) against log(dt) over dt = 0.04 ... 0.005 is 4."""
    errs = np.array([np.max(_rk4_error(case, dt)) for dt in DTS])
    assert np.all(np.diff(errs) < 0)
    slope = np.polyfit(np.log(DTS), np.log(errs), 1)[0]
    assert 3.7 < slope < 4.3, (slope, errs)
    # the finest step is still well above the reference's own error
    assert errs[-1] > 1e-9


def test_rk4_step_matches_hand_written_classical_rk4(case):
    """One rk4_step equals the textbook tableau built from ``derivatives`` (to rounding)."""
    p, u, x = case["p"], case["u"], case["x0"]
    dt = 0.01

    def f(y):
        return derivatives(y, u, p)[0]

    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    expected = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    state = x.copy()
    rk4_step(state, u, p, dt, np.empty((5, prm.N_STATE)))
    np.testing.assert_allclose(state, expected, rtol=1e-14, atol=1e-14)


def test_trimmed_hover_stays_put_for_10_s():
    """Equilibrium invariant: from the hover trim with its thrusts held and the servo at
    90 deg, RK4 at dt = 0.01 keeps position and attitude fixed (drift < 1e-9 m, rad)."""
    config = load()[0]
    p = prm.pack(config)
    tr = trim_hover(config, 300.0)
    u = np.zeros(prm.N_INPUT)
    u[prm.F1], u[prm.F2], u[prm.TAU_CMD] = tr.f1_n, tr.f2_n, tr.state[prm.TAU]
    state = tr.state.copy()
    work = np.empty((5, prm.N_STATE))
    for _ in range(1000):
        rk4_step(state, u, p, 0.01, work)
    drift = np.abs(state - tr.state)
    assert drift[prm.X] < 1e-9 and drift[prm.Z] < 1e-9
    assert drift[prm.THETA] < 1e-9 and drift[prm.TAU] < 1e-9
    assert np.max(drift[[prm.U, prm.W, prm.Q, prm.TAU_DOT]]) < 1e-9
