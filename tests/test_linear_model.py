"""Linear models and loop margins (tiltcli.sim.linear_model, issue 17 item 3)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tiltcli.config import load
from tiltcli.config.loader import with_updates
from tiltcli.physics import params as P
from tiltcli.physics import trim as T
from tiltcli.sim import linear_model as LM

control = pytest.importorskip("control")
ALT = 300.0


@pytest.fixture(scope="module")
def cfg():
    return load()[0]


@pytest.fixture(scope="module")
def v_aero(cfg):
    return T.zero_pitch_trim_speed(cfg, ALT)


@pytest.fixture(scope="module")
def aeroplane(cfg, v_aero):
    return LM.linearise(cfg, v_aero, 0.0, ALT)


def test_law_sample_unbroken_is_the_control_step(cfg, v_aero):
    """The composition the loops are broken in is the law's control_step, to the bit."""
    from tiltcli.controllers import law

    tr = T.trim_level(cfg, 60.0, ALT, 20.0)
    s = LM._setup(cfg, tr)
    rng = np.random.default_rng(1)
    meas = tr.state + rng.normal(0.0, 1e-3, P.N_STATE)
    cs_a, cs_b = s.cs0.copy(), s.cs0.copy()
    cs_a[: law.CS_TAU_C] += rng.normal(0.0, 1e-3, law.CS_TAU_C)
    cs_b[:] = cs_a
    ctl_a, ctl_b = np.zeros(P.N_INPUT), np.zeros(P.N_INPUT)
    LM.law_sample(s, meas, cs_a, ctl_a, "", 0.0)
    airspeed = math.hypot(meas[P.U], meas[P.W])
    law.control_step(
        meas,
        airspeed,
        math.nan,
        s.cmd,
        s.sched,
        cs_b,
        s.p,
        np.zeros(9),
        ctl_b,
        np.zeros(law.N_DIAG),
    )
    np.testing.assert_array_equal(ctl_a[:3], ctl_b[:3])
    keep = [i for i in range(law.N_CS) if i not in (law.CS_MODE, law.CS_SAT_S)]
    np.testing.assert_array_equal(cs_a[keep], cs_b[keep])


def test_closing_each_loop_gives_the_tune_check_closed_loop(cfg):
    """Phi + Gamma C of every broken loop is the Jacobian of the sampled closed loop that
    tune-check analyses (tiltcli.sim.linearise), at a design point off the tilt clip."""
    from tiltcli.sim import linearise as L

    pt = next(p for p in L.design_points(cfg, ALT) if p.mode == "transition")
    step, x0, _, _, _ = L.closed_loop_map(cfg, pt)
    n = len(x0)
    ref = np.empty((n, n))
    for j in range(n):
        h = 1e-6 * max(abs(x0[j]), 1.0)
        xp, xm = x0.copy(), x0.copy()
        xp[j] += h
        xm[j] -= h
        ref[:, j] = (step(xp) - step(xm)) / (2 * h)
    tr = T.trim_level(cfg, pt.speed_m_s, ALT, pt.tilt_deg)
    for loop in LM.LOOPS:
        phi, gamma, c, d, _ = LM.broken_loop(cfg, tr, loop)
        closed = phi + gamma @ c / (1.0 - d[0, 0])
        np.testing.assert_allclose(closed, ref, atol=2e-6, err_msg=loop)


def test_plant_step_linear_matches_nonlinear(cfg, v_aero):
    """A small input step through the linear and the nonlinear plant agrees within 2 % of
    its peak (every state that moves), in hover and in aeroplane flight. The tilt step is
    0.05 deg: at tilt 0 the forward thrust goes as cos(tau), so the speed's response to a
    tilt step is second order in its size (0.5 deg gives 8 % on u, 0.05 deg 0.8 %)."""
    from scipy.linalg import expm

    from tiltcli.physics.fused import rk4_step

    dt, n_steps = 0.01, 300
    cases = ((0.0, 90.0, 0, 0.002), (v_aero, 0.0, 1, 0.01), (v_aero, 0.0, 2, math.radians(0.05)))
    for speed, tilt, j_in, size in cases:
        lm = LM.linearise(cfg, speed, tilt, ALT, loops=())
        tr, p = lm.trim, P.pack(cfg)
        u_trim = np.array([tr.f1_n, tr.f2_n, tr.state[P.TAU]])
        du = np.zeros(3)
        du[j_in] = size * u_trim[j_in] if j_in < 2 else size
        inputs = np.zeros(P.N_INPUT)
        inputs[[P.F1, P.F2, P.TAU_CMD]] = u_trim + du
        state, work = tr.state.copy(), np.zeros((5, P.N_STATE))
        m = expm(np.block([[lm.a, lm.b], [np.zeros((3, 10))]]) * dt)
        ad, bd = m[:7, :7], m[:7, 7:]
        x_lin = np.zeros(7)
        nl, li = [], []
        for _ in range(n_steps):
            rk4_step(state, inputs, p, dt, work)
            x_lin = ad @ x_lin + bd @ du
            nl.append(state[list(LM.STATES)] - tr.state[list(LM.STATES)])
            li.append(x_lin.copy())
        nl_a, li_a = np.array(nl), np.array(li)
        for k, name in enumerate(LM.STATE_NAMES):
            peak = np.max(np.abs(nl_a[:, k]))
            if peak < 1e-9:
                continue
            err = np.max(np.abs(nl_a[:, k] - li_a[:, k])) / peak
            assert err < 0.02, (speed, name, err)


def test_margins_agree_with_an_independent_python_control_model(aeroplane):
    """From the exported matrices alone: python-control's own state-space model, its own
    frequency grid, its own stability_margins."""
    data = json.loads(json.dumps(aeroplane.to_dict()))
    for name, loop in data["loops"].items():
        m = loop["margins"]
        if not m["active"]:
            continue
        sys = control.ss(
            np.array(loop["Phi"]),
            np.array(loop["Gamma"]),
            -np.array(loop["C"]),
            -np.array(loop["D"]),
            loop["sample_time_s"],
        )
        w = np.logspace(-3, math.log10(0.99 * math.pi / loop["sample_time_s"]), 20000)
        gm, pm, _, _, wgc, _ = control.stability_margins(control.frd(sys, w))
        assert pm == pytest.approx(m["phase_margin_deg"], rel=2e-3, abs=0.05), name
        assert wgc == pytest.approx(m["gain_crossover_rad_s"], rel=2e-3), name
        if m["gain_reduction_margin"] is None:
            expect = m["gain_margin"]
        else:  # python-control's single gm is the crossing nearest 0 dB
            expect = m["gain_reduction_margin"]
        if expect is None or not math.isfinite(gm):
            assert expect is None or math.isinf(gm)
        else:
            assert gm == pytest.approx(expect, rel=2e-3), name


def _control_margins(loop):
    """python-control's margins of one loop, the route linear_model took before it computed
    them itself: ``control.ss(...).frequency_response`` on a 3000-point grid (3x the
    module's), an interpolating FRD, ``stability_margins(returnall=True)``."""
    om = LM.frequency_grid(loop.dt_s, 3000)
    sys = control.ss(loop.phi, loop.gamma, -loop.c, -loop.d, loop.dt_s)
    resp = np.asarray(sys.frequency_response(om).complex).reshape(-1)
    frd = control.frd(resp, om, dt=loop.dt_s, smooth=True)
    return resp, control.stability_margins(frd, returnall=True)


@pytest.mark.parametrize("condition", ["hover", "design30", "aeroplane"])
def test_margins_match_python_control_tightly(cfg, v_aero, condition):
    """Every crossover python-control finds on a 3000-point grid is found from the module's
    1000-point grid, at the same frequency and with the same gain and phase, to 1e-7
    relative (the residue is python-control's spline between grid points: tiltcli refines
    on the exact response); the frequency response itself agrees with python-control's to
    1e-9."""
    from tiltcli.sim import linearise as L

    if condition == "design30":
        pt = next(p for p in L.design_points(cfg, ALT) if p.name == "design point 30 deg")
        speed, tilt = pt.speed_m_s, pt.tilt_deg
    else:
        speed, tilt = (0.0, 90.0) if condition == "hover" else (v_aero, 0.0)
    lm = LM.linearise(cfg, speed, tilt, ALT)
    for name, loop in lm.loops.items():
        resp, (gms, pms, _, wpcs, wgcs, _) = _control_margins(loop)
        om = LM.frequency_grid(loop.dt_s, 3000)
        mine = LM.loop_response(loop.phi, loop.gamma, loop.c, loop.d, loop.dt_s, om)
        np.testing.assert_allclose(mine, resp, rtol=1e-9, atol=1e-12, err_msg=name)
        m = loop.margins
        if not m.active:
            assert np.max(np.abs(resp)) < 1e-9, name
            continue
        response = LM.LoopResponse(loop.phi, loop.gamma, loop.c, loop.d, loop.dt_s)
        grid = LM.frequency_grid(loop.dt_s)  # the module's own, coarser grid
        w180, l180, wc, lc = LM.crossings(response, grid, response(grid))
        np.testing.assert_allclose(w180, wpcs, rtol=1e-7, err_msg=name)
        np.testing.assert_allclose(1.0 / np.abs(l180), gms, rtol=1e-7, err_msg=name)
        np.testing.assert_allclose(wc, wgcs, rtol=1e-7, err_msg=name)
        pm = np.remainder(np.angle(lc, deg=True), 360.0) - 180.0
        np.testing.assert_allclose(pm, pms, rtol=1e-7, atol=1e-9, err_msg=name)
        i = int(np.argmin(np.abs(pms)))  # python-control's own pick of the phase margin
        assert m.phase_margin_deg == pytest.approx(pms[i], rel=1e-7), name
        assert m.gain_crossover_rad_s == pytest.approx(wgcs[i], rel=1e-7), name


def test_aeroplane_loops_stable_with_positive_margins(aeroplane):
    for name, lm in aeroplane.loops.items():
        m = lm.margins
        assert m.active and m.closed_loop_stable, name
        assert m.phase_margin_deg > 0 and m.delay_margin_s > 0, name
        assert m.gain_margin > 1.0, name


def test_hover_has_no_speed_loop(cfg):
    lm = LM.linearise(cfg, 0.0, 90.0, ALT)
    assert not lm.loops["speed"].margins.active
    assert all(lm.loops[n].margins.closed_loop_stable for n in ("altitude", "pitch", "tilt"))


#: the paper's tilt loop (5.1: K_tau on the tilt alone), whose gain margin is finite; the
#: shipped loop's tilt-rate lead (issue 29) leaves it without one (gain margin inf)
PAPER_TILT = {"control.tilt_rate_feedback_s": 0.0, "control.tilt_gain_per_s": 1.0}


def test_gain_beyond_the_margin_goes_unstable_with_negative_margins(cfg, v_aero):
    """The tilt loop's gain is K_tau (5.1): scaled past its gain margin the loop is lost,
    and the margins say so (negative in dB and degrees); just inside, it holds."""
    cfg = with_updates(cfg, PAPER_TILT)
    gm = LM.linearise(cfg, v_aero, 0.0, ALT, loops=("tilt",)).loops["tilt"].margins.gain_margin
    k = cfg.control.tilt_gain_per_s
    inside = with_updates(cfg, {"control.tilt_gain_per_s": 0.9 * gm * k})
    outside = with_updates(cfg, {"control.tilt_gain_per_s": 1.1 * gm * k})
    m_in = LM.linearise(inside, v_aero, 0.0, ALT, loops=("tilt",)).loops["tilt"].margins
    m_out = LM.linearise(outside, v_aero, 0.0, ALT, loops=("tilt",)).loops["tilt"].margins
    assert m_in.closed_loop_stable and m_in.gain_margin_db > 0 and m_in.phase_margin_deg > 0
    assert not m_out.closed_loop_stable
    assert m_out.gain_margin_db < 0 and m_out.phase_margin_deg < 0


def test_exports(aeroplane, tmp_path):
    from scipy.io import loadmat

    ss = aeroplane.to_control()
    assert isinstance(ss, control.StateSpace) and ss.nstates == 7
    assert list(ss.input_labels) == list(LM.INPUT_NAMES)
    np.testing.assert_allclose(np.sort_complex(ss.poles()), np.sort_complex(aeroplane.poles))
    aeroplane.save_json(tmp_path / "lm.json")
    back = json.loads((tmp_path / "lm.json").read_text())  # strict JSON: no NaN/Infinity
    np.testing.assert_array_equal(np.array(back["plant"]["A"]), aeroplane.a)
    aeroplane.save_mat(tmp_path / "lm.mat")
    mat = loadmat(tmp_path / "lm.mat", squeeze_me=True)
    np.testing.assert_array_equal(mat["A"], aeroplane.a)
    assert float(mat["loops"]["pitch"].item()["phase_margin_deg"]) == pytest.approx(
        aeroplane.loops["pitch"].margins.phase_margin_deg
    )


@pytest.mark.parametrize(
    ("kw", "msg"),
    [
        ({"speed_m_s": math.nan}, "--speed-m-s must be finite and >= 0 (got nan)"),
        (
            {"tilt_deg": 99.0},
            "--tilt-deg must be within 0-97.5 deg, the aircraft's tilt range (got 99.0)",
        ),
        ({"altitude_m": -1.0}, "--altitude-m must be within 0-20000 m (got -1.0)"),
    ],
)
def test_bad_condition(cfg, kw, msg):
    args = {"speed_m_s": 60.0, "tilt_deg": 10.0, "altitude_m": ALT, **kw}
    with pytest.raises(ValueError, match=msg.replace("(", r"\(").replace(")", r"\)")):
        LM.linearise(cfg, **args)


def test_gain_margin_holds_in_the_flying_sample_step(cfg):
    """The tilt loop's gain margin, checked in the engine's own sample step (the
    nonlinear closed loop of tune-check, not the composition the loop is broken in):
    K_tau at 0.9 x the margin decays a small tilt-command offset, at 1.1 x it grows."""
    from tiltcli.sim import linearise as L

    cfg = with_updates(cfg, PAPER_TILT)

    pt = next(p for p in L.design_points(cfg, ALT) if p.name == "design point 30 deg")
    tr = LM.trim_at(cfg, pt.speed_m_s, pt.tilt_deg, ALT)
    gm = LM.linearise(cfg, pt.speed_m_s, pt.tilt_deg, ALT, loops=("tilt",)).loops["tilt"]
    gm_factor = gm.margins.gain_margin
    assert tr.tilt_deg == pytest.approx(30.0)
    growth = {}
    for f in (0.9, 1.1):
        k = f * gm_factor * cfg.control.tilt_gain_per_s
        step, x0, names, _, _ = L.closed_loop_map(
            with_updates(cfg, {"control.tilt_gain_per_s": k}), pt
        )
        i = names.index("tilt_command")
        x = x0.copy()
        x[i] += 1e-5
        tail = []
        for n in range(2000):
            x = step(x)
            if n >= 1900:
                tail.append(abs(x[i] - x0[i]))
        growth[f] = max(tail) / 1e-5
    assert growth[0.9] < 0.1 and growth[1.1] > 5.0, growth


def test_linearise_command_exit_codes():
    from typer.testing import CliRunner

    from tiltcli.cli.main import app

    def run(*args: str):
        return CliRunner().invoke(
            app, ["linearise", *args], prog_name="tiltcli", env={"COLUMNS": "200"}
        )

    ok = run("--speed-m-s", "0", "--tilt-deg", "90")
    assert ok.exit_code == 0 and "PM" in ok.stdout and "not flown" in ok.stdout
    paper_tilt = ("--set", "control.tilt_rate_feedback_s=0")  # a finite gain margin
    bad = run(
        "--speed-m-s", "0", "--tilt-deg", "90", *paper_tilt, "--set", "control.tilt_gain_per_s=30"
    )
    assert bad.exit_code == 1 and "UNSTABLE" in bad.stdout
    assert run("--speed-m-s", "0", "--tilt-deg", "45").exit_code == 2


def test_margins_do_not_import_python_control():
    """python-control is the tests' reference, not a run-time cost: linearising with every
    loop's margins leaves it (and its scipy.signal and matplotlib imports) unimported;
    importing it cost tune-check 2 of its 4.9 s."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from tiltcli.config import load\n"
        "from tiltcli.sim import linear_model as LM\n"
        "lm = LM.linearise(load()[0], 0.0, 90.0, 300.0)\n"
        "assert lm.loops['pitch'].margins.active\n"
        "print(sorted(m for m in ('control', 'scipy.signal', 'matplotlib') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
