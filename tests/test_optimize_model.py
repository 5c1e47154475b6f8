"""One physics, two expressions: the CasADi model of :mod:`tiltcli.optimal.model` against
the reference ``derivatives`` of :mod:`tiltcli.physics.dynamics` (issue 28, deliver 2).

10,000 random states per model variant (the default and ``--model paper``: the linear
lever arms and the zero-flight-path angle of attack), every tilt 0-97.5 deg, with wind and
the Eq. 4 disturbance terms, near hover and past stall included. Each component is held
to 1e-9 of its own size; where a component is itself near zero (a cancellation of large
forces) its size is taken as that of the largest term that produces it (the weight, the
force scale g, or the moment of the weight at a metre).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from tiltcli.config.loader import load, with_updates
from tiltcli.optimal import model as M
from tiltcli.physics import params as P
from tiltcli.physics.dynamics import derivatives as reference_derivatives
from tiltcli.sim.flight import PAPER_MODEL

N_STATES = 10_000
RTOL = 1e-9


def _configs():
    config, _ = load(None)
    return {"default": config, "paper": with_updates(config, dict(PAPER_MODEL))}


def random_states(p: np.ndarray, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """n random (state, inputs): altitude 0-6 km, speeds forward -10..160 m/s and
    vertical +-25 m/s (a tenth within 2 m/s of still air), pitch +-35 deg, tilt 0-97.5
    deg, thrust 0 to the group limits, wind +-15 m/s, disturbances."""
    rng = np.random.default_rng(seed)
    x = np.zeros((n, P.N_STATE))
    x[:, P.X] = rng.uniform(-100, 3000, n)
    x[:, P.Z] = -rng.uniform(0.0, 6000.0, n)
    x[:, P.U] = rng.uniform(-10.0, 160.0, n)
    x[:, P.W] = rng.uniform(-25.0, 25.0, n)
    x[:, P.THETA] = np.radians(rng.uniform(-35.0, 35.0, n))
    x[:, P.Q] = rng.uniform(-0.6, 0.6, n)
    x[:, P.TAU] = np.radians(rng.uniform(0.0, 97.5, n))
    x[:, P.TAU_DOT] = rng.uniform(-0.3, 0.3, n)
    u = np.zeros((n, P.N_INPUT))
    u[:, P.F1] = rng.uniform(0.0, p[P.F1_MAX], n)
    u[:, P.F2] = rng.uniform(0.0, p[P.F2_MAX], n)
    u[:, P.TAU_CMD] = np.radians(rng.uniform(0.0, 97.5, n))
    u[:, P.DELTA_X] = rng.normal(0.0, 2000.0, n)
    u[:, P.DELTA_Z] = rng.normal(0.0, 2000.0, n)
    u[:, P.DELTA_THETA] = rng.normal(0.0, 5000.0, n)
    u[:, P.WIND_U] = rng.uniform(-15.0, 15.0, n)
    u[:, P.WIND_W] = rng.uniform(-15.0, 15.0, n)
    # a tenth near still air (hover, the tail damping's 1 m/s switch), still with wind
    near = rng.random(n) < 0.1
    x[near, P.U] = u[near, P.WIND_U] + rng.uniform(-2.0, 2.0, near.sum())
    x[near, P.W] = u[near, P.WIND_W] + rng.uniform(-2.0, 2.0, near.sum())
    return x, u


def _scales(p: np.ndarray) -> np.ndarray:
    """The size of the largest term of each derivative (for components near zero)."""
    g = p[P.GRAV]
    moment = p[P.MASS] * g * 1.0 / p[P.IYY]  # the weight at a metre
    wn2 = p[P.WN_TAU] ** 2
    return np.array([1.0, 1.0, g, g, 0.1, moment, 0.1, wn2 * 0.1])


def _casadi_derivatives(p: np.ndarray, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    f = M.derivatives_function(p).map(x.shape[0])
    return np.asarray(f(x.T, u.T)).T


@pytest.mark.parametrize("variant", ["default", "paper"])
def test_casadi_model_equals_reference(variant):
    config = _configs()[variant]
    p = P.pack(config)
    assert (p[P.LINEAR_ARMS], p[P.PAPER_AOA]) == ((1.0, 1.0) if variant == "paper" else (0, 0))
    x, u = random_states(p, N_STATES, seed=28 if variant == "default" else 29)
    assert np.degrees(x[:, P.TAU]).min() < 0.1 and np.degrees(x[:, P.TAU]).max() > 97.4
    ref = reference_derivatives(x, u, p)
    got = _casadi_derivatives(p, x, u)
    assert np.all(np.isfinite(ref)) and np.all(np.isfinite(got))
    size = np.maximum(np.abs(ref), _scales(p) * 1e-3)
    rel = np.abs(got - ref) / size
    worst = np.unravel_index(np.argmax(rel), rel.shape)
    assert rel.max() <= RTOL, (
        f"{variant}: component {P.STATE_NAMES[worst[1]]} at state {worst[0]} differs by "
        f"{rel.max():.3g} relative (reference {ref[worst]:.6g}, CasADi {got[worst]:.6g})"
    )


def test_states_cover_stall_and_both_flow_directions():
    """The random states reach past stall on the wing (both signs) and near still air, so
    the blend, the flat-plate terms and the low-speed branches are all compared."""
    p = P.pack(_configs()["default"])
    x, u = random_states(p, N_STATES, seed=28)
    ua, wa = x[:, P.U] - u[:, P.WIND_U], x[:, P.W] - u[:, P.WIND_W]
    alpha_w = x[:, P.THETA] - np.arctan2(-wa, ua) + p[P.INC_W]
    alpha_w = (alpha_w + math.pi) % (2 * math.pi) - math.pi
    stall = p[P.ASTALL_W]
    assert np.sum(alpha_w > stall) > 500 and np.sum(alpha_w < -stall) > 500
    assert np.sum(ua * ua + wa * wa < 1.0) > 50


def test_smoothed_model_is_close_above_a_few_metres_per_second():
    """The optimiser's smoothed expression (:class:`tiltcli.optimal.model.Smoothing`) stays
    within 1e-3 of the force scale of the reference where the airspeed is over 10 m/s and
    the flow attached on both surfaces of the wing."""
    p = P.pack(_configs()["default"])
    x, u = random_states(p, 2000, seed=7)
    ua, wa = x[:, P.U] - u[:, P.WIND_U], x[:, P.W] - u[:, P.WIND_W]
    keep = (ua > 10.0) & (np.abs(np.arctan2(-wa, ua)) < 0.5)
    x, u = x[keep], u[keep]
    f = M.derivatives_function(p, M.Smoothing()).map(x.shape[0])
    got = np.asarray(f(x.T, u.T)).T
    ref = reference_derivatives(x, u, p)
    err = np.abs(got - ref) / _scales(p)
    assert err.max() < 1e-3


def reference_power_limited_thrust(x: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    """One rotor's power-limited thrust [N] and its induced velocity [m/s] at each state,
    as the engine's sample step takes it (:func:`tiltcli.sim.step.sample_step`: ISA
    density, inflow through the disk at phi = theta + tau, the engine's power at that
    density, a cold inflow solve)."""
    from tiltcli.physics import propulsion as PR
    from tiltcli.physics.atmosphere import density_scalar

    out = np.empty((x.shape[0], 2))
    for i in range(x.shape[0]):
        rho = density_scalar(-x[i, P.Z])
        sphi, cphi = PR.thrust_line(
            math.sin(x[i, P.THETA]),
            math.cos(x[i, P.THETA]),
            math.sin(x[i, P.TAU]),
            math.cos(x[i, P.TAU]),
        )
        axial, edge = PR.inflow_components(
            x[i, P.U] - u[i, P.WIND_U], x[i, P.W] - u[i, P.WIND_W], sphi, cphi
        )
        power = PR.rotor_power_available(rho, p)
        out[i] = PR.rotor_thrust_at_power(power, axial, edge, rho, p, math.nan)
    return out


@pytest.mark.parametrize("variant", ["default", "paper"])
def test_casadi_power_limit_equals_reference(variant):
    """The power-limited thrust of the problem's expression (:func:`power_limited_rotor`, the
    residual the problem constrains, solved in closed form) equals the plant's to 1e-9
    relative at 10,000 random states (descent through the disks, edgewise flow and
    altitude to 6 km included)."""
    p = P.pack(_configs()[variant])
    x, u = random_states(p, N_STATES, seed=30 if variant == "default" else 31)
    ref, vi = reference_power_limited_thrust(x, u, p).T
    got = np.asarray(M.thrust_at_power_function(p).map(N_STATES)(x.T, u.T)).ravel()
    assert np.all(ref > 0.0) and np.all(np.isfinite(got))
    rel = np.abs(got - ref) / ref
    worst = int(np.argmax(rel))
    assert rel.max() <= RTOL, (
        f"{variant}: the power-limited thrust at state {worst} differs by {rel.max():.3g} "
        f"relative (reference {ref[worst]:.6g} N, CasADi {got[worst]:.6g} N)"
    )
    # the states reach both signs of the axial inflow and a range of thrusts
    axial, thrust, residual, spare = (np.asarray(v).ravel() for v in _terms(p, x, u, vi))
    assert axial.min() < -10.0 and axial.max() > 50.0 and ref.max() > 2 * ref.min()
    # the residual the problem constrains is zero at the reference's induced velocity
    # (to the reference's Newton tolerance), and gives the reference's thrust there
    assert np.max(np.abs(residual) / spare) <= RTOL
    assert np.max(np.abs(thrust - ref) / ref) <= RTOL


def _terms(p, x, u, vi):
    """(axial inflow, thrust, residual, spare power) of the problem's expression at the
    given induced velocities."""
    xs, us, vs = ca.SX.sym("x", P.N_STATE), ca.SX.sym("u", P.N_INPUT), ca.SX.sym("v")
    rho, axial, edge2 = M.rotor_inflow(xs, us)
    thrust, residual, _, spare = M.rotor_power_terms(vs, axial, edge2, rho, p)
    f = ca.Function("terms", [xs, us, vs], [axial, thrust, residual, spare])
    return f.map(x.shape[0])(x.T, u.T, vi[None, :])
