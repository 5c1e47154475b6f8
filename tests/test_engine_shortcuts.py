"""The engine's shortcuts against the library functions they stand in for.

The RK4 stages after the first take sin/cos of theta and tau and the air density from the
step's start (:func:`tiltcli.physics.fused.sincos_near`,
:func:`tiltcli.physics.fused.density_near`); the aerodynamics take the angle of
attack's sine and cosine from the angle-sum formulas. Each is checked here against
``math.sin`` / ``math.cos``, the ISA formula, and a plain RK4 step built from the batched
derivatives, to rounding.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tiltcli.config import load
from tiltcli.physics import params as P
from tiltcli.physics.aero import flight_path, lift_drag_coefficients
from tiltcli.physics.atmosphere import H_TROPOPAUSE_M, density_scalar, isa
from tiltcli.physics.dynamics import derivatives
from tiltcli.physics.fused import (
    DENSITY_SERIES_MAX,
    SINCOS_SERIES_MAX,
    aero_forces_rho,
    density_near,
    flight_path_near,
    rk4_step,
    sincos_near,
)

PARAMS = P.pack(load()[0])


def test_sincos_near_matches_the_library_to_rounding() -> None:
    rng = np.random.default_rng(16)
    for _ in range(5000):
        x0 = rng.uniform(-4.0, 4.0)
        d = rng.uniform(-1.0, 1.0) * SINCOS_SERIES_MAX * 10.0 ** rng.uniform(-5.0, 0.0)
        s, c = sincos_near(x0 + d, x0, math.sin(x0), math.cos(x0))
        assert abs(s - math.sin(x0 + d)) <= 4.5e-16
        assert abs(c - math.cos(x0 + d)) <= 4.5e-16


def test_sincos_near_calls_the_library_for_large_steps() -> None:
    x0, x = 0.3, 0.3 + 2.0 * SINCOS_SERIES_MAX
    assert sincos_near(x, x0, math.sin(x0), math.cos(x0)) == (math.sin(x), math.cos(x))


def test_density_near_matches_the_isa_to_rounding() -> None:
    rng = np.random.default_rng(17)
    for _ in range(5000):
        h0 = rng.uniform(-500.0, 10900.0)
        h = h0 + rng.uniform(-1.0, 1.0)
        rho = density_near(h, h0, density_scalar(h0))
        assert rho == pytest.approx(float(isa(h)["density_kg_m3"][0]), rel=1e-15, abs=0.0)


@pytest.mark.parametrize(("h0", "dh"), [(300.0, 100.0), (H_TROPOPAUSE_M - 0.1, 0.3)])
def test_density_near_falls_back_outside_its_series(h0: float, dh: float) -> None:
    # a step too large for the series, or one crossing the tropopause: the ISA itself
    assert dh * 0.0065 / 288.15 > DENSITY_SERIES_MAX or h0 + dh > H_TROPOPAUSE_M
    assert density_near(h0 + dh, h0, density_scalar(h0)) == density_scalar(h0 + dh)


def test_aero_forces_match_the_angle_of_attack_computed_directly() -> None:
    """Eq. 1 with alpha's sine and cosine from the angle-sum formulas against the wing's
    lift and drag at alpha = theta - atan2(-w, u) + i_w from
    :func:`lift_drag_coefficients` (math.sin and math.cos of alpha itself)."""
    p = PARAMS.copy()
    p[P.S_T] = 0.0  # the wing alone
    p[P.F_FUS] = 0.0
    alpha_stall = math.log(p[P.EXP_STALL_W]) / p[P.MSTALL]
    rho = density_scalar(300.0)
    for theta, u, w in ((0.05, 60.0, 1.0), (0.2, 30.0, -4.0), (-0.1, 15.0, 6.0), (0.4, 20.0, -9.0)):
        fx, fz, _, lift, alpha_w = aero_forces_rho(theta, 0.0, u, w, rho, p)
        alpha = theta - math.atan2(-w, u) + p[P.INC_W]
        cl, cd = lift_drag_coefficients(
            alpha, p[P.CL0_W], p[P.CLA_W], alpha_stall, p[P.MSTALL], p[P.CD0_W], p[P.E_W], p[P.AR_W]
        )
        qbar_s = 0.5 * rho * (u * u + w * w) * p[P.S_W]
        v = math.hypot(u, w)
        sg, cg = -w / v, u / v
        assert alpha_w == pytest.approx(alpha, rel=1e-15)
        assert lift == pytest.approx(qbar_s * cl, rel=1e-13)
        assert fx == pytest.approx(-qbar_s * (cl * sg + cd * cg), rel=1e-13)
        assert fz == pytest.approx(-qbar_s * (cl * cg - cd * sg), rel=1e-13)


def test_rk4_step_matches_plain_rk4_on_the_derivatives() -> None:
    """One RK4 step of the engine (later stages from the step's start) against RK4 built
    from :func:`derivatives` (every stage with the library's trigonometry and the ISA)."""
    state = np.array([0.0, -300.0, 45.0, 1.5, 0.06, 0.03, 0.9, -0.12])
    inputs = np.zeros(P.N_INPUT)
    inputs[P.F1], inputs[P.F2], inputs[P.TAU_CMD] = 6.0e4, 3.0e4, 0.8
    inputs[P.WIND_U], inputs[P.WIND_W] = 2.0, -1.0
    dt = 0.01

    def f(x: np.ndarray) -> np.ndarray:
        return derivatives(x, inputs, PARAMS)[0]

    ks = [f(state)]
    for c in (0.5, 0.5, 1.0):  # the later stages, each from the one before
        ks.append(f(state + c * dt * ks[-1]))
    expected = state + dt / 6.0 * (ks[0] + 2.0 * ks[1] + 2.0 * ks[2] + ks[3])
    got = state.copy()
    rk4_step(got, inputs, PARAMS, dt, np.zeros((5, P.N_STATE)))
    increment, expected_increment = got - state, expected - state
    scale = np.abs(expected_increment).max()
    assert np.abs(increment - expected_increment).max() <= 1e-13 * scale


def test_flight_path_near_matches_atan2_to_rounding() -> None:
    """The later RK4 stages' flight-path angle, gamma0 + atan(r) by its series, against
    atan2 of the stage's own velocity: within two ulps of the angle, or of 0.05 rad near
    level flight (gamma enters as part of the angle of attack, ~0.05 rad), also across
    atan2's branch cut (flying backwards)."""
    rng = np.random.default_rng(18)
    for _ in range(5000):
        speed, g = rng.uniform(1.0, 90.0), rng.uniform(-math.pi, math.pi)
        u0, w0 = speed * math.cos(g), -speed * math.sin(g)
        u, w = u0 + rng.normal(0.0, 0.05), w0 + rng.normal(0.0, 0.05)
        gamma0 = flight_path(u0, w0, PARAMS)[2]
        near, direct = flight_path_near(u, w, u0, w0, gamma0, PARAMS), flight_path(u, w, PARAMS)
        d = abs(near[2] - direct[2])
        assert min(d, abs(d - 2.0 * math.pi)) <= 2.0 * math.ulp(max(abs(direct[2]), 0.05))
        assert near[0] == direct[0] and near[3:] == direct[3:]


def test_flight_path_near_calls_atan2_for_large_turns() -> None:
    u0, w0, u, w = 40.0, 0.0, 40.0, -2.0  # 2.9 deg: beyond the series' range
    gamma0 = flight_path(u0, w0, PARAMS)[2]
    assert flight_path_near(u, w, u0, w0, gamma0, PARAMS) == flight_path(u, w, PARAMS)


@pytest.mark.parametrize(
    ("u0", "w0", "u", "w"),
    [
        (0.0, 0.0, 0.0, -0.01),
        (0.0, -1e-7, 0.0, -0.01),
        (1e-7, 0.0, 0.0, 3.0),
        (-5.0, 0.0, 5.0, 0.0),
    ],
)
def test_flight_path_near_at_hover_and_reversal(u0: float, w0: float, u: float, w: float) -> None:
    """A nearby velocity at or under flight_path's floor (its gamma is 0 by convention, not
    the velocity's direction) or pointing the other way: atan2 itself, no division."""
    gamma0 = flight_path(u0, w0, PARAMS)[2]
    assert flight_path_near(u, w, u0, w0, gamma0, PARAMS) == flight_path(u, w, PARAMS)


@pytest.mark.parametrize("variant", ["default", "paper"])
def test_fused_kernels_equal_the_reference_at_random_states(variant: str) -> None:
    """The fused kernels (:mod:`tiltcli.physics.fused`) against the reference physics at
    2,000 random states per model variant (every tilt to 97.5 deg, wind, disturbances,
    near hover and past stall: the generator of tests/test_optimize_model.py): one RK4
    step of the engine against RK4 built from :func:`derivatives` (the increment to 1e-12
    of its own size, or of the step's scale), and Eq. 1 with the trigonometry or the
    density given against :func:`tiltcli.physics.aero.aero_forces` (to the last bits)."""
    from test_optimize_model import _scales, random_states

    from tiltcli.config.loader import with_updates
    from tiltcli.physics.aero import aero_forces
    from tiltcli.physics.fused import aero_forces_trig
    from tiltcli.sim.flight import PAPER_MODEL

    config = load()[0]
    p = P.pack(with_updates(config, dict(PAPER_MODEL)) if variant == "paper" else config)
    states, inputs = random_states(p, 2000, seed=7)
    dt, work = 0.01, np.zeros((5, P.N_STATE))
    floor = _scales(p) * dt
    for x, u in zip(states, inputs, strict=True):
        ks = [derivatives(x, u, p)[0]]
        for c in (0.5, 0.5, 1.0):
            ks.append(derivatives(x + c * dt * ks[-1], u, p)[0])
        expected = dt / 6.0 * (ks[0] + 2.0 * ks[1] + 2.0 * ks[2] + ks[3])
        got = x.copy()
        rk4_step(got, u, p, dt, work)
        tol = 1e-12 * np.maximum(np.abs(expected), floor) + 4.0 * np.spacing(np.abs(x))
        assert np.all(np.abs(got - (x + expected)) <= tol)
        theta, q = x[P.THETA], x[P.Q]
        u_air, w_air, alt = x[P.U] - u[P.WIND_U], x[P.W] - u[P.WIND_W], -x[P.Z]
        ref = np.array(aero_forces(theta, q, u_air, w_air, alt, p))
        rho, iw = density_scalar(alt), p[P.INC_W]
        by_rho = np.array(aero_forces_rho(theta, q, u_air, w_air, rho, p))
        trig = (math.sin(theta), math.cos(theta), q, u_air, w_air, rho)
        by_trig = aero_forces_trig(theta, *trig, math.sin(iw), math.cos(iw), p)
        np.testing.assert_array_equal(by_rho, ref)
        np.testing.assert_array_equal(np.array(by_trig), ref)
