"""The power-limited plant (issue 27), checked against momentum theory written here.

Nothing of ``tiltcli.physics.propulsion`` is imported: the induced velocity is solved
from Glauert's forward-flight momentum equation (Leishman 2006, Eq. 3.21),
T = 2 rho A v_i sqrt((V_ax + v_i)^2 + V_ed^2), with scipy's ``brentq``; the shaft power
is kappa T v_i + T V_ax + (sigma C_d0 / 8) rho A (Omega R)^3 (1 + 4.65 mu^2); the power
available P_TO eta sigma^n with the ISA troposphere density written out. The inflow is
the recorded air-relative velocity resolved on the recorded thrust line theta + tau.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from tiltcli.config import load
from tiltcli.sim import claims as CL
from tiltcli.sim.flight import fly

G0, R_AIR, LAPSE, T0, P0 = 9.80665, 287.05287, 0.0065, 288.15, 101325.0


def isa_density(altitude_m: float) -> float:
    """ISA troposphere density [kg/m^3] (ICAO Doc 7488)."""
    temp = T0 - LAPSE * altitude_m
    pressure = P0 * (temp / T0) ** (G0 / (R_AIR * LAPSE))
    return pressure / (R_AIR * temp)


def momentum_power_w(thrust_rotor_n, v_axial, v_edge, rho, pr) -> float:
    """Shaft power [W] of one rotor by Glauert momentum theory (solved here)."""
    area = math.pi * (0.5 * pr.rotor_diameter_m) ** 2
    if thrust_rotor_n <= 0.0:
        v_i = 0.0
    else:

        def residual(v_i: float) -> float:
            return 2 * rho * area * v_i * math.hypot(v_axial + v_i, v_edge) - thrust_rotor_n

        v_i = brentq(residual, max(-v_axial, 0.0), 500.0, xtol=1e-14, rtol=1e-14)
    mu = v_edge / pr.tip_speed_m_s
    profile = (
        pr.rotor_solidity / 8 * pr.blade_cd0 * rho * area * pr.tip_speed_m_s**3 * (1 + 4.65 * mu**2)
    )
    return pr.induced_power_factor * thrust_rotor_n * v_i + thrust_rotor_n * v_axial + profile


def inflow(table, i):
    """(axial, edgewise) inflow [m/s] of the disks at sample ``i`` of a recorded table."""
    u = table["u_m_s"][i] - table["gust_u_m_s"][i]
    w = table["w_m_s"][i] - table["gust_w_m_s"][i]
    phi = math.radians(table["pitch_deg"][i] + table["tilt_deg"][i])
    return u * math.cos(phi) - w * math.sin(phi), abs(u * math.sin(phi) + w * math.cos(phi))


def power_available_w(altitude_m, engines, pr) -> float:
    sigma = isa_density(altitude_m) / 1.225
    return (
        engines
        * pr.engine_power_kw
        * 1e3
        * pr.transmission_efficiency
        * sigma**pr.power_lapse_exponent
    )


@pytest.fixture(scope="module")
def conversion():
    cfg, scenario = load(scenario="transition")
    return cfg, fly(cfg, scenario)


@pytest.fixture(scope="module")
def weak_engines():
    """The conversion with engines that cannot give what the law asks at speed."""
    cfg, scenario = load(
        scenario="transition",
        # the tilt rate not eased at the limit (issue 29's law would hold F2 off it)
        overrides=[
            "aircraft.propulsion.engine_power_kw=1150",
            "control.tilt_slow_thrust_ratio=1.0",
        ],
    )
    return cfg, fly(cfg, scenario)


def _check_power(cfg, table, samples, rel=0.01):
    pr = cfg.aircraft.propulsion
    for i in samples:
        rho = isa_density(table["altitude_m"][i])
        vax, ved = inflow(table, i)
        for group, n in (("f1", pr.wing_engines), ("f2", pr.tail_engines)):
            expected = n * momentum_power_w(table[f"{group}_n"][i] / n, vax, ved, rho, pr)
            assert table[f"{group}_power_w"][i] == pytest.approx(expected, rel=rel), (group, i)
            avail = power_available_w(table["altitude_m"][i], n, pr)
            assert table[f"{group}_power_available_w"][i] == pytest.approx(avail, rel=rel)


def test_recorded_power_agrees_with_momentum_theory_to_1_percent(conversion):
    cfg, flight = conversion
    table = flight.tables[0]
    t = table["time_s"]
    samples = np.searchsorted(t, np.linspace(0.0, t[-1], 41))
    samples = np.append(
        samples, int(np.argmax(table["f1_power_w"] / table["f1_power_available_w"]))
    )
    _check_power(cfg, table, samples)
    # issue 27 measured 0.98 of the power available during the acceleration; issue 29's
    # tilt loop eases the tilt rate from 0.98 of the limit, so it rides 0.99
    assert flight.metrics["peak_f1_power_ratio"] == pytest.approx(0.99, abs=0.01)


def test_power_limit_binds_and_is_never_exceeded(weak_engines):
    cfg, flight = weak_engines
    table = flight.tables[0]
    m = flight.metrics
    assert m["f1_power_limited_s"] > 0.0 and m["f2_power_limited_s"] > 0.0
    for group in ("f1", "f2"):
        ratio = table[f"{group}_power_w"] / table[f"{group}_power_available_w"]
        assert np.nanmax(ratio) <= 1.0 + 1e-9
        # where held at the limit it is the power: the thrust's power is the power available
        held = table[f"{group}_n"] >= table[f"{group}_max_n"] * (1 - 1e-9)
        limited = held & (table[f"{group}_max_n"] < getattr(cfg.aircraft, f"{group}_max_n") - 1.0)
        assert limited.sum() > 10
        idx = np.flatnonzero(limited)
        _check_power(cfg, table, idx[:: max(len(idx) // 15, 1)])
        assert np.allclose(ratio[idx], 1.0, rtol=0, atol=1e-9)
    # clipped by power is clipped: the held-at-limit claims fail, and are reported
    rows = {r["metric"]: r for r in CL.judge(m, "transition")}
    assert not rows["f1_saturated_s"]["pass"]
    assert m["f1_saturated_s"] >= m["f1_power_limited_s"]


def test_power_off_flies_the_thrust_limits_and_judges_the_power():
    cfg, scenario = load(
        scenario="transition",
        overrides=["aircraft.propulsion.engine_power_kw=1150", 'model.power_limit="off"'],
    )
    flight = fly(cfg, scenario)
    m = flight.metrics
    assert m["f1_power_limited_s"] == 0.0
    assert m["peak_f1_power_ratio"] > 1.0  # the engines would have to give more than they have
    rows = {r["metric"]: r for r in CL.judge(m, "transition")}
    assert not rows["peak_f1_power_ratio"]["pass"]
    assert not CL.within_limits(m)


def test_one_kilowatt_engines_cannot_fly_the_conversion():
    """The issue's finding: with 1 kW engines the conversion flew as with 1447 kW."""
    cfg, scenario = load(scenario="transition", overrides=["aircraft.propulsion.engine_power_kw=1"])
    flight = fly(cfg, scenario)
    assert not flight.ok
    assert float(np.nanmax(flight.tables[0]["f1_n"])) == 0.0  # profile power takes it all


def test_mass_changes_keep_the_engines():
    base, _ = load(scenario="transition")
    heavy, scenario = load(scenario="transition", overrides=["aircraft.mass_kg=13000"])
    assert heavy.aircraft.f1_max_n == base.aircraft.f1_max_n
    assert heavy.aircraft.f2_max_n == base.aircraft.f2_max_n
    assert base.aircraft.f1_max_n == pytest.approx(1.5 * 12000 * G0 * 4 / 6)
    # without a design mass the engines follow the flown mass (the paper's sizing rule)
    resized, _ = load(
        scenario="transition", overrides=["aircraft.mass_kg=13000", "aircraft.design_mass_kg=13000"]
    )
    assert resized.aircraft.f1_max_n == pytest.approx(1.5 * 13000 * G0 * 4 / 6)
    light = fly(base, load(scenario="transition")[1]).metrics
    flown = fly(heavy, scenario).metrics
    # the hover trim alone: W / (1.5 W_design) per group, so the ratio rises with the mass
    assert flown["peak_f1_ratio"] > light["peak_f1_ratio"] * 1.05


def _run_503(overrides: list[str]):
    from tiltcli.sim import campaign as C

    cfg, scenario = load(scenario="transition", overrides=overrides)
    spec = C.make_spec(
        cfg, scenario, C.Disturbance(kind="dryden", severity="moderate"), seed=7, n_runs=1000
    )
    rows = C.fly_chunk(spec, [503])
    assert rows[0]["run"] == 503
    return rows, spec


def test_seed_7_run_503_is_held_at_zero_and_reported_so():
    """The issue's run: F1 held at 0 N for about 18 s in moderate turbulence, which the
    thrust claims did not see (f1_saturated_s 0); now held at a limit, with its time.
    Issue 29's thrust floor keeps both groups off zero there; without it (floor 0) a
    group is held at zero again (F2, 4.0 s with issue 29's tilt loop) and reported so."""
    from tiltcli.sim import campaign as C

    floored, _ = _run_503([])
    assert floored[0]["f1_at_zero_s"] == 0.0 == floored[0]["f2_at_zero_s"]
    rows, spec = _run_503(["control.thrust_floor_ratio=0.0"])
    row = rows[0]
    assert row["f2_at_zero_s"] > 2.0  # long at zero
    assert CL.clipped(row) and not CL.run_holds(row)
    summary = C.summarise(rows, spec)
    assert summary["p_thrust_held"] == 1.0
    assert summary["held_runs"][0]["run"] == 503
    assert summary["held_runs"][0]["held_s"] == CL.held_time_s(row)
    assert max(row["peak_f1_power_ratio"], row["peak_f2_power_ratio"]) <= 1.0 + 1e-9


def test_ceiling_binds_on_power_just_above_the_conversion_altitude():
    from tiltcli.sim.ceiling import conversion_ceiling

    cfg, scenario = load(scenario="transition")
    result = conversion_ceiling(cfg, scenario, altitudes_m=[300.0, 600.0], tolerance_m=50.0)
    assert result.points[0].holds  # the shipped conversion at 300 m holds every claim
    assert result.ceiling_m is not None and 300.0 <= result.ceiling_m < 600.0
    assert result.next_failure_m - result.ceiling_m <= 50.0
    assert result.binding == "power"
    above = next(p for p in result.points if p.altitude_m == result.next_failure_m)
    assert above.metrics["f1_power_limited_s"] + above.metrics["f2_power_limited_s"] > 0.0
    # with unlimited power the same aircraft is not held by power there
    off, _ = load(scenario="transition", overrides=['model.power_limit="off"'])
    from tiltcli.sim.ceiling import fly_at

    flown = fly_at(off, scenario, result.next_failure_m)
    assert flown.metrics["f1_power_limited_s"] == 0.0 == flown.metrics["f2_power_limited_s"]
    assert flown.metrics["peak_f1_power_ratio"] > 1.0  # it draws more than the engines have


def test_the_design_altitude_is_flown_and_judged():
    """7620 m (Table 1): the conversion flies, is held by the power and fails the paper's
    14 s (issue 29's law slows the tilt where the power runs out: 28.7 s; altitude and
    pitch now held; issue 27's law failed those instead)."""
    cfg, scenario = load(scenario="transition", overrides=["scenario.altitude_m=7620"])
    flight = fly(cfg, scenario)
    m = flight.metrics
    assert flight.ok
    assert m["f1_power_limited_s"] > 1.0
    assert m["peak_f1_power_ratio"] <= 1.0
    table = flight.tables[0]
    _check_power(cfg, table, np.searchsorted(table["time_s"], [0.0, 5.0, 10.0, 20.0, 40.0]))
    failed = {r["metric"] for r in CL.judge(m, "transition") if not r["pass"]}
    assert {"transition_time_s", "f1_saturated_s"} <= failed
