"""Gusts and turbulence frozen in the air mass (Taylor's hypothesis), met at the aircraft's
own true airspeed inside the sample step (tiltcli.physics.gusts.field_wind /
advance_fields), in every path that flies through tiltcli.sim.step.

* A 1-cosine gust of gradient H lasts 2 H / V in a recorded run, V the aircraft's mean
  true airspeed over the gust (floored at model.gust_airspeed_floor_m_s in hover), at
  onsets in hover, mid-conversion and aeroplane mode, within 2 %.
* At a steady airspeed the step's Dryden recursion is the exact discretisation of
  tiltcli.physics.gusts.dryden_wind to the last bits, so the standard's variance,
  autocorrelation and PSD checks of test_gusts.py hold for the new path too.
"""

from __future__ import annotations

import _reference_gusts as R
import numpy as np
import pytest
from numba import njit

from tiltcli.config import load
from tiltcli.physics import gusts as G
from tiltcli.sim import campaign as C

H_M = 30.0


@pytest.fixture(scope="module")
def gust_runs():
    config, scenario = load(scenario="transition", overrides=["scenario.duration_s=50.0"])
    onsets = (1.0, 9.0, 40.0)  # hover (conversion starts later), mid-conversion, aeroplane
    spec = C.make_spec(
        config,
        scenario,
        C.Disturbance(kind="discrete", gradient_m=H_M, amplitude_m_s=3.0),
        onsets_s=onsets,
    )
    result, config, _ = C.fly_indices(spec, list(range(len(onsets))), record=True)
    return result, config, onsets


@pytest.mark.parametrize("k", [0, 1, 2], ids=["hover", "mid-conversion", "aeroplane"])
def test_one_minus_cosine_lasts_2h_over_the_true_airspeed(gust_runs, k):
    result, config, onsets = gust_runs
    table = result.table(k)
    t, w = table["time_s"], table["gust_w_m_s"]
    inside = np.nonzero(w != 0.0)[0]
    assert len(inside) > 20 and t[inside[0]] >= onsets[k]
    dt = t[1] - t[0]
    duration_s = (inside[-1] - inside[0] + 1) * dt
    floor = config.model.gust_airspeed_floor_m_s
    v = np.maximum(table["airspeed_m_s"][inside], floor)
    expected_s = 2.0 * H_M / float(np.mean(v))
    assert duration_s == pytest.approx(expected_s, rel=0.02)
    assert -w.min() == pytest.approx(3.0, rel=1e-3)  # the peak, upward (z down)


def test_steady_airspeed_recursion_is_the_exact_discretisation():
    n, dt, v, h = 4096, 0.01, 55.0, 300.0
    seeds = G.run_seeds(11, 2)
    ref = R.dryden_wind(2, n, dt, v, h, "moderate", seeds=seeds)
    par = G.dryden_parameters(h, "moderate")
    turb = np.array(
        [par.sigma_u_m_s, par.sigma_w_m_s, par.length_u_m, par.length_w_m, 5.0], dtype=float
    )
    no_gust = np.array(G.NO_GUST)
    for r, seed in enumerate(seeds):
        noise = np.empty((n, 3))
        G.gust_noise(seed, noise)
        env = np.zeros(G.N_ENV)
        G.dryden_start(env, *noise[0])
        wind = np.empty((n, 2))
        for k in range(n):
            wind[k] = G.field_wind(env, k * dt, no_gust, turb)
            if k + 1 < n:
                G.advance_fields(env, k * dt, dt, v, no_gust, turb, *noise[k + 1])
        np.testing.assert_allclose(wind, ref[r], rtol=1e-12, atol=1e-14)


def test_turbulence_in_hover_drifts_past_at_the_floor():
    """Below the floor the field is convected at the floor speed: the hover recursion
    equals the steady-airspeed one at the floor speed."""
    n, dt, h = 512, 0.01, 300.0
    seed = G.run_seeds(3, 1)
    ref = R.dryden_wind(1, n, dt, 5.0, h, "light", seeds=seed)[0]
    par = G.dryden_parameters(h, "light")
    turb = np.array([par.sigma_u_m_s, par.sigma_w_m_s, par.length_u_m, par.length_w_m, 5.0])
    noise = np.empty((n, 3))
    G.gust_noise(seed[0], noise)
    env = np.zeros(G.N_ENV)
    G.dryden_start(env, *noise[0])
    got = np.empty((n, 2))
    for k in range(n):
        got[k] = G.field_wind(env, k * dt, np.array(G.NO_GUST), turb)
        if k + 1 < n:
            G.advance_fields(env, k * dt, dt, 0.3, np.array(G.NO_GUST), turb, *noise[k + 1])
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-14)


@njit(cache=False)
def _g012_thirty_terms(a: float) -> tuple[float, float, float]:
    """The series of :func:`tiltcli.physics.gusts.g012` summed to all 30 terms, in the
    same order and compiled the same way (the reference its early stop must reproduce
    to the bit; Python's own ``a**3`` differs from numba's in the last bit)."""
    term, s0, s1, s2 = 1.0, 0.0, 0.0, 0.0
    for k in range(30):
        if k:
            term = term * (-2.0 * a) / k
        s0 = s0 + term / (k + 1)
        s1 = s1 + term / (k + 2)
        s2 = s2 + term / (k + 3)
    return a * s0, a * a * s1, a**3 * s2


def test_compiled_g012_stops_its_series_early_without_changing_a_bit() -> None:
    """The in-engine g012 stops at the first negligible term; over every step a flight
    meets (1e-7 to 0.5 scale lengths) it equals the 30-term sum exactly, and it agrees
    with the vectorised closed form / series of the precomputed path to 1e-13."""
    rng = np.random.default_rng(4)
    steps = np.concatenate([10.0 ** rng.uniform(-7, np.log10(0.4999), 2000), [0.4999999]])
    for a in steps:
        assert G.g012(float(a)) == _g012_thirty_terms(float(a)), a
    vec = np.array(R._g012(steps))
    np.testing.assert_allclose(np.array([G.g012(float(a)) for a in steps]).T, vec, rtol=1e-13)
