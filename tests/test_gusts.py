"""Gusts and turbulence (tiltcli.physics.gusts) against the standards' formulas.

References
----------
[CS25]   EASA CS-25 / 14 CFR 25.341(a): 1-cosine gust (a)(1), gradient distances (a)(2),
         U_ds = U_ref F_g (H / 107)^(1/6) (a)(4), U_ref (a)(5), F_g (a)(6).
[8785C]  MIL-F-8785C section 3.7: Dryden spectra, low-altitude scales and intensities
         (L_w = h, L_u = h / (0.177 + 0.000823 h)^1.2, sigma_w = 0.1 W_20,
         sigma_u = sigma_w / (0.177 + 0.000823 h)^0.4, h in ft), L = 1750 ft and
         Figure 7 intensities above 2000 ft.

The statistical tests share one long batch (64 runs x 32768 samples at 20 Hz, 60 m/s,
h = 100 ft, moderate): about 1.6 million samples, 40,000 longitudinal correlation times.
"""

from __future__ import annotations

import math

import _reference_gusts as R
import numpy as np
import pytest
from scipy import integrate, signal

from tiltcli.physics import gusts as G

FT = 0.3048
KT = 1852.0 / 3600.0


# ---------------------------------------------------------------------------------
# CS-25.341(a): 1-cosine gust
# ---------------------------------------------------------------------------------


def test_one_minus_cosine_closed_form() -> None:
    h, amp = 30.0, 12.0
    s = np.linspace(-10.0, 70.0, 8001)
    u = R.one_minus_cosine(s, h, amp)
    inside = (s >= 0) & (s <= 2 * h)
    np.testing.assert_allclose(u[inside], 0.5 * amp * (1 - np.cos(np.pi * s[inside] / h)))
    assert np.all(u[~inside] == 0.0)
    assert R.one_minus_cosine(h, h, amp) == pytest.approx(amp, rel=1e-15)  # peak at s = H
    assert R.one_minus_cosine(0.0, h, amp) == 0.0
    assert R.one_minus_cosine(2 * h, h, amp) == pytest.approx(0.0, abs=1e-14)
    x = np.linspace(0.0, h, 101)
    np.testing.assert_allclose(  # symmetric about s = H
        R.one_minus_cosine(h - x, h, amp), R.one_minus_cosine(h + x, h, amp), atol=1e-13
    )
    area = integrate.quad(lambda q: float(R.one_minus_cosine(q, h, amp)), 0.0, 2 * h)[0]
    assert area == pytest.approx(amp * h, rel=1e-10)  # integral = U H


def test_one_minus_cosine_rejects_bad_gradient() -> None:
    with pytest.raises(ValueError):
        R.one_minus_cosine(1.0, 0.0, 1.0)


def test_reference_gust_velocity() -> None:
    # (a)(5)(i): 17.07 m/s EAS at sea level, 13.41 m/s at 4572 m, 6.36 m/s at 18288 m
    got = G.reference_gust_velocity_m_s(np.array([0.0, 2286.0, 4572.0, 11430.0, 18288.0]))
    np.testing.assert_allclose(got, [17.07, 15.24, 13.41, 9.885, 6.36], rtol=1e-12)
    # (a)(5)(ii): half at V_D
    assert G.reference_gust_velocity_m_s(0.0, "VD") == pytest.approx(8.535)
    # ft/s text of the same paragraph: 56.0 / 44.0 / 20.86 ft/s
    np.testing.assert_allclose(
        G.reference_gust_velocity_m_s(np.array([0.0, 4572.0, 18288.0])),
        np.array([56.0, 44.0, 20.86]) * FT,
        rtol=3e-4,
    )
    with pytest.raises(ValueError):
        G.reference_gust_velocity_m_s(19000.0)


def test_design_gust_velocity_hand_case() -> None:
    # H = 107 m, sea level, F_g = 1: U_ds = U_ref = 17.07 m/s EAS
    assert G.design_gust_velocity_m_s(107.0, 0.0, 1.0) == pytest.approx(17.07, rel=1e-12)
    # H = 30 m at 2286 m (7500 ft), F_g = 1, by hand:
    # U_ref = (17.07 + 13.41) / 2 = 15.24 m/s; (30 / 107)^(1/6) = exp(ln(0.280374) / 6)
    # = exp(-1.271630 / 6) = exp(-0.211938) = 0.809014; U_ds = 15.24 x 0.809014 = 12.3294
    assert G.design_gust_velocity_m_s(30.0, 2286.0, 1.0) == pytest.approx(12.3294, rel=1e-5)
    # the same in the 14 CFR units: 50 ft/s x (98.43 ft / 350 ft)^(1/6), within 0.1 %
    imperial_ft_s = 0.5 * (56.0 + 44.0) * ((30.0 / FT) / 350.0) ** (1.0 / 6.0)
    assert G.design_gust_velocity_m_s(30.0, 2286.0, 1.0) == pytest.approx(
        imperial_ft_s * FT, rel=1e-3
    )
    # linear in F_g, VD halves it
    assert G.design_gust_velocity_m_s(30.0, 2286.0, 0.9, "VD") == pytest.approx(
        0.45 * 12.3294, rel=1e-5
    )
    for bad in (8.0, 110.0):
        with pytest.raises(ValueError):
            G.design_gust_velocity_m_s(bad, 0.0, 1.0)


def test_flight_profile_alleviation_hand_case() -> None:
    # MTOW 12000 kg (paper Table 1), MLW 11400 kg (R1 = 0.95), MZFW 10200 kg (R2 = 0.85),
    # Z_mo = 7620 m (25,000 ft, the paper's design altitude). By hand:
    # F_gz = 1 - 7620 / 76200 = 0.9
    # tan(pi 0.95 / 4) = tan(pi/4 - b), b = 0.05 pi / 4 = 0.0392699, tan b = 0.0392901:
    #   (1 - tan b) / (1 + tan b) = 0.960710 / 1.039290 = 0.924390
    # F_gm = sqrt(0.85 x 0.924390) = sqrt(0.785732) = 0.886415
    # F_g(sea level) = (0.9 + 0.886415) / 2 = 0.893208; at Z_mo / 2: 0.893208 + 0.106792 / 2
    fg = R.flight_profile_alleviation(
        11400.0, 12000.0, 10200.0, 7620.0, np.array([-50.0, 0.0, 3810.0, 7620.0, 9000.0])
    )
    np.testing.assert_allclose(fg, [0.893208, 0.893208, 0.946604, 1.0, 1.0], rtol=2e-6)
    with pytest.raises(ValueError):
        R.flight_profile_alleviation(13000.0, 12000.0, 10200.0, 7620.0)


def test_eas_to_tas() -> None:
    assert G.eas_to_tas(17.07, 0.0) == pytest.approx(17.07, rel=1e-4)
    # ISA sigma at 3000 m: 0.909254 / 1.225 = 0.742248; 17.07 / sqrt(0.742248) = 19.8136
    assert G.eas_to_tas(17.07, 3000.0) == pytest.approx(19.8136, rel=1e-4)


def test_discrete_gust_wind_vertical_and_horizontal() -> None:
    rate, v, onset, h, amp = 100.0, 50.0, 1.0, 25.0, 10.0
    t = np.arange(501) / rate
    wind = R.discrete_gust_wind(t, v, onset, h, amp, "vertical")
    assert wind.shape == (1, 501, 2)
    assert np.all(wind[..., 0] == 0.0)
    s = v * (t - onset)
    expected = np.where((s >= 0) & (s <= 2 * h), 0.5 * amp * (1 - np.cos(np.pi * s / h)), 0.0)
    np.testing.assert_allclose(wind[0, :, 1], -expected, atol=1e-9)  # upward: wind_down < 0
    k_peak = round((onset + h / v) * rate)  # t = 1.5 s
    assert wind[0, k_peak, 1] == pytest.approx(-amp, rel=1e-9)
    assert np.all(wind[0, t > onset + 2 * h / v + 1e-9, 1] == 0.0)
    assert np.all(wind[0, t < onset, 1] == 0.0)

    head = R.discrete_gust_wind(t, v, onset, h, amp, "horizontal")
    np.testing.assert_array_equal(head[..., 0], wind[..., 1])
    assert np.all(head[..., 1] == 0.0)
    # sign against the engine's relative wind: airspeed = |(u - wind_u, w - wind_w)|
    # (tiltcli/sim/engine.py): a head-on gust raises the airspeed of an aircraft at +u
    assert math.hypot(v - head[0, k_peak, 0], 0.0) == pytest.approx(v + amp)
    # an upward gust gives a relative wind from below: w - wind_w = +amp for w = 0
    assert 0.0 - wind[0, k_peak, 1] == pytest.approx(amp)


def test_discrete_gust_wind_per_run_and_variable_speed() -> None:
    t = np.arange(801) / 100.0
    grads = np.array([10.0, 50.0, 100.0])
    wind = R.discrete_gust_wind(t, 40.0, 2.0, grads, 5.0)
    assert wind.shape == (3, 801, 2)
    for r, h in enumerate(grads):
        k = round((2.0 + h / 40.0) * 100)
        assert wind[r, k, 1] == pytest.approx(-5.0, rel=1e-9)
    # speed ramp, held over each sample: distance is the cumulative sum of V dt
    v = 10.0 + 2.0 * t
    w2 = R.discrete_gust_wind(t, v, 1.0, 30.0, 4.0)
    dist = np.concatenate([[0.0], np.cumsum(v[:-1] * 0.01)])
    s = dist - dist[100]  # onset at t[100] = 1 s
    np.testing.assert_allclose(w2[0, :, 1], -R.one_minus_cosine(s, 30.0, 4.0), atol=1e-12)
    # hover: the documented 5 m/s floor, not a gust that never arrives
    np.testing.assert_array_equal(
        R.discrete_gust_wind(t, 0.0, 1.0, 10.0, 3.0),
        R.discrete_gust_wind(t, G.HOVER_AIRSPEED_FLOOR_M_S, 1.0, 10.0, 3.0),
    )
    assert np.min(R.discrete_gust_wind(t, 0.0, 1.0, 10.0, 3.0)) == pytest.approx(-3.0)


def test_zero_amplitude_gust_is_all_zero() -> None:
    t = np.arange(1001) / 100.0
    for direction in ("vertical", "horizontal"):
        wind = R.discrete_gust_wind(t, 60.0, 2.0, 50.0, 0.0, direction)
        assert wind.shape == (1, 1001, 2)
        assert np.all(wind == 0.0)
        assert not np.any(np.signbit(wind))  # no negative zeros either
    assert np.all(R.dryden_wind(2, 100, 0.01, 50.0, 100.0, w20_m_s=0.0, seeds=[1, 2]) == 0.0)


# ---------------------------------------------------------------------------------
# MIL-F-8785C 3.7: Dryden
# ---------------------------------------------------------------------------------


def test_w20_presets() -> None:
    assert {k: round(v, 2) for k, v in G.DRYDEN_W20_M_S.items()} == {
        "light": 7.72,
        "moderate": 15.43,
        "severe": 23.15,
    }


def test_low_altitude_scales_and_intensities_hand_values() -> None:
    # moderate: W_20 = 30 kt = 15.4333 m/s, sigma_w = 1.54333 m/s at every low altitude
    # h = 100 ft: k = 0.177 + 0.0823 = 0.2593; ln k = -1.349822
    #   k^0.4 = exp(-0.539929) = 0.582802 -> sigma_u = 1.54333 / 0.582802 = 2.64813 m/s
    #   k^1.2 = exp(-1.619786) = 0.197953 -> L_u = 505.17 ft = 153.976 m; L_w = 30.48 m
    # h = 500 ft: k = 0.5885; ln k = -0.530178
    #   k^0.4 = exp(-0.212071) = 0.808907 -> sigma_u = 1.90792 m/s
    #   k^1.2 = exp(-0.636214) = 0.529293 -> L_u = 944.66 ft = 287.932 m; L_w = 152.4 m
    p = G.dryden_parameters(np.array([100.0, 500.0]) * FT, "moderate")
    np.testing.assert_allclose(p.sigma_w_m_s, [1.54333, 1.54333], rtol=1e-5)
    np.testing.assert_allclose(p.sigma_u_m_s, [2.64813, 1.90792], rtol=2e-5)
    np.testing.assert_allclose(p.length_u_m, [153.976, 287.932], rtol=1e-5)
    np.testing.assert_allclose(p.length_w_m, [30.48, 152.4], rtol=1e-12)
    # clamp at 10 ft: the ground gives the 10 ft values
    p0, p10 = G.dryden_parameters(0.0, "light"), G.dryden_parameters(10 * FT, "light")
    assert p0 == p10
    # W_20 given directly equals the preset
    pw = G.dryden_parameters(100 * FT, w20_m_s=30 * KT)
    assert pw.sigma_u_m_s == pytest.approx(float(p.sigma_u_m_s[0]), rel=1e-12)


def test_medium_altitude_and_transition_band() -> None:
    # 1000 ft: isotropic (0.177 + 0.823 = 1): L_u = L_w = 1000 ft, sigma_u = sigma_w
    p = G.dryden_parameters(1000 * FT, "moderate")
    assert float(p.length_u_m) == pytest.approx(1000 * FT)
    assert float(p.sigma_u_m_s) == pytest.approx(float(p.sigma_w_m_s))
    # 2000 ft: L = 1750 ft, sigma from Figure 7 (moderate 1e-3 curve): 9.6 ft/s at
    # 1750 ft, 10.6 ft/s at 3750 ft -> 9.6 + 250 / 2000 x 1.0 = 9.725 ft/s
    p = G.dryden_parameters(2000 * FT, "moderate")
    assert float(p.length_w_m) == pytest.approx(1750 * FT)
    assert float(p.sigma_w_m_s) == pytest.approx(9.725 * FT)
    # 1500 ft: midway between 1000 ft (3 kt = 5.06343 ft/s, L 1000 ft) and 2000 ft
    p = G.dryden_parameters(1500 * FT, "moderate")
    assert float(p.length_u_m) == pytest.approx(1375 * FT)
    assert float(p.sigma_u_m_s) == pytest.approx(0.5 * (5.06343 + 9.725) * FT, rel=1e-5)
    with pytest.raises(ValueError):  # Figure 7 is indexed by probability, not W_20
        G.dryden_parameters(1500 * FT, w20_m_s=10.0)
    with pytest.raises(ValueError):
        G.dryden_parameters(100.0, "extreme")


@pytest.mark.parametrize("length_m", [30.48, 153.976, 533.4])
def test_analytic_psd_integrates_to_variance(length_m: float) -> None:
    sigma = 1.7
    for psd in (R.dryden_psd_u, R.dryden_psd_w):
        val = integrate.quad(
            lambda om, f=psd: float(f(om, sigma, length_m)), 0.0, np.inf, limit=400
        )[0]
        assert val == pytest.approx(sigma**2, rel=1e-6)


def test_forming_filters_match_the_spectra_and_need_pi_noise() -> None:
    sig_u, l_u, sig_w, l_w, v = 2.6, 154.0, 1.5, 30.5, 60.0
    flt = R.dryden_forming_filters(sig_u, l_u, sig_w, l_w, v)
    om = np.logspace(-3, 2, 60)  # rad/s
    cases = (("u", R.dryden_psd_u, sig_u, l_u), ("w", R.dryden_psd_w, sig_w, l_w))
    for key, psd, sig, ell in cases:
        _, h = signal.freqs(*flt[key], worN=om)
        np.testing.assert_allclose(np.abs(h) ** 2, psd(om / v, sig, ell) / v, rtol=1e-10)
    # driven by held noise of variance pi / dt (not 1 / dt) they give sigma^2
    dt, n = 0.01, 400_000
    num, den, _ = signal.cont2discrete(flt["u"], dt, method="zoh")
    e = np.random.default_rng(5).standard_normal(n) * math.sqrt(math.pi / dt)
    y = signal.lfilter(num.ravel(), den, e)[20_000:]
    assert np.var(y) / sig_u**2 == pytest.approx(1.0, abs=0.08)


V_TEST, DT_TEST, H_TEST = 60.0, 0.05, 100 * FT


@pytest.fixture(scope="module")
def batch() -> np.ndarray:
    return R.dryden_wind(
        64, 32768, DT_TEST, V_TEST, H_TEST, "moderate", seeds=G.run_seeds(2024, 64)
    )


def test_dryden_variance(batch: np.ndarray) -> None:
    p = G.dryden_parameters(H_TEST, "moderate")
    ratio_u = np.mean(np.var(batch[..., 0], axis=1)) / float(p.sigma_u_m_s) ** 2
    ratio_w = np.mean(np.var(batch[..., 1], axis=1)) / float(p.sigma_w_m_s) ** 2
    assert ratio_u == pytest.approx(1.0, abs=0.03)  # measured 1.005 (seed 2024 batch)
    assert ratio_w == pytest.approx(1.0, abs=0.03)
    assert abs(np.mean(batch)) < 0.02  # zero mean
    # u and w independent
    c = np.corrcoef(batch[..., 0].ravel(), batch[..., 1].ravel())[0, 1]
    assert abs(c) < 0.02


def test_dryden_autocorrelation(batch: np.ndarray) -> None:
    # R_u(r) = exp(-r / L_u), R_w(r) = (1 - r / (2 L_w)) exp(-r / L_w) (normalised), the
    # correlation functions of the Dryden spectra; r = V dt lag
    p = G.dryden_parameters(H_TEST, "moderate")
    step = V_TEST * DT_TEST
    for comp, ell, lags in (
        (0, float(p.length_u_m), (25, 50, 100)),
        (1, float(p.length_w_m), (5, 10, 20, 30)),
    ):
        x = batch[..., comp]
        var = np.mean(x * x)
        for k in lags:
            r = k * step / ell
            expected = math.exp(-r) if comp == 0 else (1 - r / 2) * math.exp(-r)
            got = np.mean(x[:, :-k] * x[:, k:]) / var
            assert got == pytest.approx(expected, abs=0.03)


def _aliased(psd, f: np.ndarray, fs: float, sig: float, ell: float) -> np.ndarray:
    k = np.arange(-400, 401)
    fa = np.abs(f[:, None] + k[None, :] * fs)
    return psd(2 * np.pi * fa / V_TEST, sig, ell).sum(axis=1)


@pytest.mark.parametrize("comp", [0, 1])
def test_dryden_welch_psd(batch: np.ndarray, comp: int) -> None:
    p = G.dryden_parameters(H_TEST, "moderate")
    sig, ell, psd = (
        (float(p.sigma_u_m_s), float(p.length_u_m), R.dryden_psd_u)
        if comp == 0
        else (float(p.sigma_w_m_s), float(p.length_w_m), R.dryden_psd_w)
    )
    fs = 1.0 / DT_TEST
    # one-sided density per Hz, integral over 0..fs/2 = variance
    f, pxx = signal.welch(batch[..., comp], fs=fs, nperseg=8192, axis=-1, scaling="density")
    pxx = pxx.mean(axis=0)
    # per Hz -> per rad/m: Phi(Omega) dOmega = P(f) df with Omega = 2 pi f / V
    est = pxx * V_TEST / (2 * np.pi)
    f_lo = max(0.05 * V_TEST / ell / (2 * np.pi), 4 * f[1])  # omega = 0.05 V / L
    band = (f >= f_lo) & (f <= 0.3 * fs / 2)
    ratio = est[band] / psd(2 * np.pi * f[band] / V_TEST, sig, ell)
    assert ratio.mean() == pytest.approx(1.0, abs=0.15)  # measured 1.02 (u), 1.03 (w)
    # against the exactly sampled (aliased) spectrum the match is much tighter
    ratio_alias = est[band] / _aliased(psd, f[band], fs, sig, ell)
    assert ratio_alias.mean() == pytest.approx(1.0, abs=0.03)  # measured 1.00
    # and the low-frequency plateau, log-spaced bins below the corner, is right too
    low = (f >= f_lo) & (f <= V_TEST / ell / (2 * np.pi))
    assert np.mean(est[low] / psd(2 * np.pi * f[low] / V_TEST, sig, ell)) == pytest.approx(
        1.0, abs=0.15
    )


def test_dryden_small_and_large_steps_keep_the_variance() -> None:
    # exact discretisation: a = V dt / L from 1e-4 (hover floor at 1750 ft) to 33 (10 ft,
    # 100 m/s, 1 s steps). The initial state is stationary, so the ensemble variance of
    # 4000 runs is sigma^2 at the first sample and stays there (no start-up transient).
    for v, dt, h in ((5.0, 0.01, 1750 * FT), (100.0, 1.0, 10 * FT)):
        w = R.dryden_wind(4000, 50, dt, v, h, "severe", seeds=G.run_seeds(7, 4000))
        p = G.dryden_parameters(h, "severe")
        sig2 = np.array([float(p.sigma_u_m_s), float(p.sigma_w_m_s)]) ** 2
        ens = np.var(w[:, [0, 49], :], axis=0) / sig2  # measured 0.97-1.01
        np.testing.assert_allclose(ens, 1.0, atol=0.1)
    a = np.array([1e-6, 1e-4, 0.1, 0.4999, 0.5, 3.0])
    g0, g1, g2 = R._g012(a)
    for n, g in enumerate((g0, g1, g2)):
        ref = [integrate.quad(lambda t, n=n: t**n * math.exp(-2 * t), 0, x)[0] for x in a]
        np.testing.assert_allclose(g, ref, rtol=1e-12)


# ---------------------------------------------------------------------------------
# reproducibility
# ---------------------------------------------------------------------------------


def test_same_seed_bit_identical_alone_or_in_a_batch() -> None:
    seeds = G.run_seeds(99, 5)
    batch = R.dryden_wind(5, 2000, 0.01, 40.0, 90.0, "moderate", seeds=seeds)
    alone = R.dryden_wind(1, 2000, 0.01, 40.0, 90.0, "moderate", seeds=seeds[3:4])
    np.testing.assert_array_equal(batch[3], alone[0])
    # a per-sample schedule equal to the constant gives the same bits
    sched = R.dryden_wind(1, 2000, 0.01, np.full(2000, 40.0), 90.0, "moderate", seeds=seeds[3:4])
    np.testing.assert_array_equal(sched, alone)
    # per-run speeds: run 3 at 40 m/s among others at other speeds
    v = np.array([[10.0], [20.0], [30.0], [40.0], [50.0]])
    mixed = R.dryden_wind(5, 2000, 0.01, v, 90.0, "moderate", seeds=seeds)
    np.testing.assert_array_equal(mixed[3], alone[0])
    # different seeds differ
    assert not np.array_equal(batch[0], batch[1])
    # Generators are accepted (one per run)
    gens = [np.random.default_rng(int(s)) for s in seeds]
    np.testing.assert_array_equal(
        R.dryden_wind(5, 2000, 0.01, 40.0, 90.0, "moderate", seeds=gens), batch
    )
    with pytest.raises(ValueError):
        R.dryden_wind(5, 10, 0.01, 40.0, 90.0, "moderate", seeds=seeds[:4])


def test_run_seeds_chunk_invariant() -> None:
    full = G.run_seeds(12345, 100)
    chunks = np.concatenate([G.run_seeds(12345, 50), G.run_seeds(12345, 50, start_index=50)])
    assert full.dtype == np.uint64
    np.testing.assert_array_equal(full, chunks)
    assert len(set(full.tolist())) == 100
    # SeedSequence.spawn semantics
    kids = np.random.SeedSequence(12345).spawn(100)
    assert [int(k.generate_state(1, np.uint64)[0]) for k in kids] == full.tolist()
    assert not np.array_equal(G.run_seeds(12346, 100), full)


def test_dryden_hover_floor_and_shapes() -> None:
    seeds = G.run_seeds(3, 2)
    hover = R.dryden_wind(2, 500, 0.01, 0.0, 50.0, "light", seeds=seeds)
    floor = R.dryden_wind(2, 500, 0.01, G.HOVER_AIRSPEED_FLOOR_M_S, 50.0, "light", seeds=seeds)
    np.testing.assert_array_equal(hover, floor)
    assert hover.shape == (2, 500, 2)
    assert np.all(np.isfinite(hover))
    with pytest.raises(ValueError):
        R.dryden_wind(2, 500, 0.01, np.ones(499), 50.0, "light", seeds=seeds)
