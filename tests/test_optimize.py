"""``tiltcli optimize``: the transcription, the bound against an independent computation,
the re-flight, the run directory, the command's exit codes (issue 28).

The default run solves one coarse forward problem (a module fixture, a few seconds); the
back problem, the mesh-refinement check and the Pareto front are ``slow``. The numbers
the issue asks for are measured by ``benchmarks/bench_optimize.py``.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from typer.testing import CliRunner

from tiltcli.app import optimize as AO
from tiltcli.cli.main import app
from tiltcli.config.loader import load
from tiltcli.optimal import problem as OP
from tiltcli.optimal import refly as RF
from tiltcli.outputs.rundir import read_run_dir
from tiltcli.physics import params as P
from tiltcli.physics.propulsion import lever_arms

ENV = {"COLUMNS": "200"}


@pytest.fixture(scope="module")
def config():
    return load(None)[0]


@pytest.fixture(scope="module")
def forward(config):
    """The default forward problem on a coarse mesh (20 intervals), re-flown."""
    return AO.optimize(config, "forward", mesh=OP.Mesh(intervals=20), refine=False)


def servo_ramp_time(config) -> float:
    """Independent of tiltcli.optimal: the tilt command ramped at the rate limit from 90
    to 0 deg and held there, the second-order servo integrated by solve_ivp at tight
    tolerance; the time from the tilt leaving 89.5 deg to reaching 0.5 deg."""
    tl = config.aircraft.tilt
    wn, zeta, rate = tl.servo_natural_frequency_rad_s, tl.servo_damping_ratio, tl.rate_max_deg_s
    rate = math.radians(rate)

    def rhs(t, y):
        cmd = max(math.pi / 2 - rate * t, 0.0)
        return [y[1], wn * wn * (cmd - y[0]) - 2 * zeta * wn * y[1]]

    def leave(t, y):
        return y[0] - math.radians(89.5)

    def reach(t, y):
        return y[0] - math.radians(0.5)

    sol = solve_ivp(rhs, (0, 30), [math.pi / 2, 0.0], events=(leave, reach), rtol=1e-11,
                    atol=1e-13, max_step=0.01)  # fmt: skip
    return float(sol.t_events[1][0] - sol.t_events[0][0])


def test_radau_differentiation_matrix_is_exact_on_polynomials():
    """C (the derivative of the Lagrange basis on 0, tau_1..tau_d) differentiates every
    polynomial of degree <= d exactly at the collocation points."""
    for d in (2, 3, 4):
        tau, c = OP.collocation_matrices(d)
        pts = np.concatenate(([0.0], tau))
        assert tau[-1] == pytest.approx(1.0)  # Radau: the interval's end is a point
        for k in range(d + 1):
            vals = pts**k
            deriv = vals @ c[:, 1:]
            assert np.allclose(deriv, k * tau ** max(k - 1, 0) if k else 0.0, atol=1e-10)


def test_default_limits_come_from_config_and_claims(config):
    fwd = OP.Limits.defaults(config, "forward")
    back = OP.Limits.defaults(config, "back")
    assert fwd.tilt_rate_deg_s == config.aircraft.tilt.rate_max_deg_s
    assert fwd.tilt_range_deg == (config.aircraft.tilt.min_deg, config.aircraft.tilt.max_deg)
    assert fwd.altitude_band_m == 2.0 and fwd.pitch_band_deg == (-0.1, 0.1)
    assert back.altitude_band_m == 5.0 and back.pitch_band_deg == (-5.0, 12.0)
    for lim in (fwd, back):
        assert lim.corridor and lim.stall and lim.thrust_ratio == 1.0
        assert lim.pitch_rate_deg_s is None and lim.load_factor_g is None  # ride off
    ride = back.with_ride()
    assert (ride.pitch_rate_deg_s, ride.load_factor_g) == (5.0, 0.3)


def test_smoothed_corridor_follows_the_velocity_table(config):
    env = config.aircraft.envelope
    tilt = np.radians(np.linspace(0.0, 97.5, 400))
    exact = OP.corridor_speed(tilt, config, smooth=False)
    import casadi as ca

    x = ca.SX.sym("x")
    f = ca.Function("vmax", [x], [OP.corridor_speed(x, config)])
    smooth = np.array([float(f(t)) for t in tilt])
    # 0.5 (x + sqrt(x^2 + w^2)) departs from max(x, 0) by at most w / 2, at the knot: the
    # table's slope change there times w / 2 (the table held flat beyond its ends)
    slopes = np.diff(env.max_speed_m_s) / np.diff(np.radians(env.max_speed_tilt_deg))
    change = np.abs(np.diff(np.concatenate(([0.0], slopes, [0.0]))))
    assert np.max(np.abs(smooth - exact)) <= np.max(change) * OP.CORRIDOR_KNOT_RAD / 2 + 1e-9
    assert np.max(np.abs(smooth - exact)) < 0.2
    assert exact[-1] == env.max_speed_m_s[-1]  # held past the table's end (97.5 deg)


def test_pitch_priority_keeps_the_moment_within_the_limits(config):
    p = P.pack(config)
    g, h = lever_arms(math.radians(30.0), p)
    fmax = np.array([p[P.F1_MAX], p[P.F2_MAX]])
    for demand in ([-5000.0, 20000.0], [50000.0, -3000.0], [1.1 * fmax[0], 30000.0]):
        f = RF._pitch_priority(np.array(demand), np.array([g, h]), fmax)
        assert np.all(f >= 0.0) and np.all(f <= fmax)
        assert f[0] * g - f[1] * h == pytest.approx(demand[0] * g - demand[1] * h, rel=1e-12)
    # a moment beyond both groups: within the limits all the same
    f = RF._pitch_priority(np.array([1.3 * fmax[0], 1000.0]), np.array([g, h]), fmax)
    assert np.all(f >= 0.0) and np.all(f <= fmax)


def test_forward_bound_is_the_servo_ramp(config, forward):
    """At the shipped limits the forward optimum is the tilt servo on a full-rate ramp
    with every other constraint slack (issue 29's finding): the bound equals the ramp's
    time computed above without tiltcli.optimal, within 0.05 %; what binds is the tilt
    rate and the command's stop at 0 deg."""
    sol = forward.solution
    assert sol.converged, sol.status
    ramp = servo_ramp_time(config)
    assert ramp == pytest.approx(11.2255, abs=5e-4)
    assert sol.bound_s == pytest.approx(ramp, rel=5e-4)
    binding = {(b["constraint"], b["bound"]) for b in sol.binding}
    assert ("tilt rate", "lower") in binding
    assert ("tilt range (command)", "lower") in binding
    # solved with the power limit (the shipped model.power_limit = "on"): the ramp's last
    # seconds, near 60 m/s, come within 0.1 % of the power the engines have (the re-flown
    # check below), and the bound is still the ramp's
    assert forward.limits.power


def test_forward_reflown_meets_every_constraint(forward):
    rf = forward.reflight
    assert rf is not None and rf.status == "ok"
    assert rf.ok, rf.failed()
    names = {c["constraint"] for c in rf.checks}
    assert {"tilt rate", "altitude band", "pitch band", "F1 limit", "F2 limit", "wing stall",
            "corridor", "F1 power", "F2 power", "end condition"} <= names  # fmt: skip
    # the flown metric (the simulator's own summary kernel, 100 Hz) within a sample
    assert rf.flown_time_s == pytest.approx(forward.bound_s, abs=0.011)
    # the tracking feedback, in units of the weight: 0.64 % when the solve was warm-started
    # from the old tilt law's run, 1.03 % from the full-rate one (issue 29: the same optimal
    # time, 11.2255 s, reached along another trajectory); the issue asks for it to be small
    # and said: under 2 %
    assert rf.feedback_peak_weight < 0.02
    assert rf.metrics["max_pitch_deviation_deg"] <= 0.1 * 1.02
    assert forward.exit_code == 0 and forward.problems() == []


def test_reflight_check_fails_on_a_limit_the_solution_breaks(config, forward):
    """The re-flown checks can fail: the same solution checked against a 1 m altitude
    band (it flies nearly 2 m) names the altitude band."""
    import dataclasses

    tight = dataclasses.replace(forward.limits, altitude_band_m=1.0)
    rf = RF.fly(config, forward.solution, tight)
    failed = [c["constraint"] for c in rf.failed()]
    assert failed == ["altitude band"]


def test_run_directory_reads_back_and_reports(forward, tmp_path):
    path = forward.write(tmp_path / "opt", command="test")
    run = read_run_dir(path)
    assert run.kind == "transition" and run.meta["direction"] == "forward"
    ts = run.timeseries
    assert ts is not None
    from tiltcli.sim import columns as COL

    assert set(COL.NAMES) - {"mode"} <= set(ts)  # the column table's form
    assert run.metrics is not None
    assert run.metrics["transition_time_s"] == pytest.approx(forward.reflight.flown_time_s)
    data = json.loads((path / "optimize.json").read_text())
    assert data["bound_s"] == pytest.approx(forward.bound_s)
    assert data["solver_status"] == forward.solution.status
    assert data["iterations"] == forward.solution.iterations and data["solve_time_s"] > 0
    assert data["binding"] and data["reflown"]["ok"]


@pytest.mark.slow
def test_report_and_export_read_the_run_directory(forward, tmp_path):
    path = forward.write(tmp_path / "opt", command="test")
    result = CliRunner().invoke(app, ["report", str(path)], env=ENV, prog_name="tiltcli")
    # the report judges the flown run by the conversion's claims: the optimum's thrust
    # steps fail "no thrust discontinuity", so 1 is a fair exit too
    assert result.exit_code in (0, 1), result.output
    assert (path / "report.html").is_file()
    result = CliRunner().invoke(app, ["export", str(path), "--to", "parquet"], env=ENV,
                                prog_name="tiltcli")  # fmt: skip
    assert result.exit_code == 0, result.output
    assert (path / "timeseries.parquet").is_file()


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--intervals", "3"], "--intervals"),
        (["--tilt-rate-deg-s", "-2"], "--tilt-rate-deg-s"),
        (["--pitch-min-deg", "5", "--pitch-max-deg", "1"], "pitch band"),
        (["--hold-s", "0"], "--hold-s"),
        (["--direction", "sideways"], "direction"),
        (["--set", "aircraft.mass_kg=-5"], "aircraft.mass_kg"),
    ],
)
def test_bad_input_exits_2_with_one_line(args, says, tmp_path):
    out = tmp_path / "never"
    result = CliRunner().invoke(app, ["optimize", *args, "--out", str(out)], env=ENV,
                                prog_name="tiltcli")  # fmt: skip
    assert result.exit_code == 2, result.output
    assert says in result.output
    assert not out.exists()


def test_back_with_a_pitch_band_too_narrow_exits_1_naming_what_binds(tmp_path):
    """A pitch band of 0.5 .. 1 deg: the aeroplane trim the back-conversion starts from
    (pitch 0) and the steady hover it must end in (the problem's hold: tilt within 0.25 deg of 90,
    so pitch within 0.25 deg of 0) both lie outside it: no conversion exists. The command exits 1
    and names the pitch band, before any solve."""
    result = CliRunner().invoke(
        app,
        ["optimize", "--direction", "back", "--pitch-min-deg", "0.5", "--pitch-max-deg", "1",
         "-q", "--out", str(tmp_path / "narrow")],
        env=ENV,
        prog_name="tiltcli",
    )  # fmt: skip
    assert result.exit_code == 1, result.output
    assert "infeasible" in result.output
    assert "outside the pitch band 0.5 .. 1 deg" in result.output
    data = json.loads((tmp_path / "narrow" / "optimize.json").read_text())
    assert not data["converged"] and data["problems"]


@pytest.mark.slow
def test_forward_mesh_refinement_changes_the_bound_under_a_tenth_of_a_percent(config):
    result = AO.optimize(config, "forward", mesh=OP.Mesh(intervals=30), reflight=False)
    assert result.solution.converged and result.refined is not None
    assert result.refinement_change is not None and result.refinement_change < 1e-3


@pytest.mark.slow
def test_pareto_front_slows_with_the_tilt_rate(config, tmp_path):
    front = AO.pareto(config, "forward", mesh=OP.Mesh(intervals=20),
                      tilt_rates_deg_s=(4.0, 8.0, 12.0), thrust_ratios=(1.0,),
                      altitude_bands_m=(2.0,))  # fmt: skip
    rates = [p for p in front.points if p.sweep == "tilt_rate_deg_s"]
    assert all(p.converged for p in rates)
    times = [p.bound_s for p in rates]
    assert times[0] > times[1] > times[2]
    # no faster than the tilt servo can turn 89 deg at the rate
    for p in rates:
        assert p.bound_s >= 89.0 / p.value - 0.05
    path = front.write(tmp_path / "pareto")
    assert (path / "pareto.png").is_file() and (path / "pareto.json").is_file()


def test_solution_thrust_within_the_plants_power_limit(config, forward):
    """At every collocation node of the forward optimum each group's thrust is within
    what the engines' power gives at that node's state, computed by the plant's own
    momentum-theory solve (:func:`tiltcli.physics.propulsion.rotor_thrust_at_power`, via
    the re-flight's ``engine_limits``), not by the problem's expression; the power is
    what limits (below the thrust rating) at many of the nodes, so the check is not
    empty."""
    p = P.pack(config)
    rating = np.array([p[P.F1_MAX], p[P.F2_MAX]])
    worst, power_limited = -math.inf, 0
    for ph in forward.solution.phases:
        states = RF._plant_state(ph.x_colloc.T, 300.0)
        thrust = ph.node_controls()[:2].T
        for x, f in zip(states, thrust, strict=True):
            limit = RF.engine_limits(x, p)
            worst = max(worst, float(np.max((f - limit) / limit)))
            power_limited += int(np.any(limit < rating * (1 - 1e-9)))
    assert worst <= 1e-6
    assert power_limited >= 10


def test_reflight_imports_no_numba(config, forward, tmp_path):
    """The re-flight calls only what the engine's ahead-of-time extension exports (and
    pure bodies): in a fresh interpreter, flying the forward optimum leaves numba
    unimported (it used to compile the engine's functions again, 87 s of CPU on a fresh
    cache), and flies the same run as here."""
    import pickle
    import subprocess
    import sys
    from pathlib import Path

    from tiltcli._runtime import jit

    if jit.aot_module(build=False) is None:
        pytest.skip("no ahead-of-time engine in this cache")
    (tmp_path / "in.pkl").write_bytes(pickle.dumps((config, forward.solution, forward.limits)))
    code = (
        "import pickle, sys\n"
        "import numpy as np\n"
        "from tiltcli.optimal import refly\n"
        f"cfg, sol, lim = pickle.loads(open({str(tmp_path / 'in.pkl')!r}, 'rb').read())\n"
        "rf = refly.fly(cfg, sol, lim)\n"
        f"np.save({str(tmp_path / 'rows.npy')!r}, rf.rows)\n"
        "print('numba' in sys.modules, rf.ok)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).parents[1],
                         capture_output=True, text=True, timeout=300, check=True)  # fmt: skip
    assert out.stdout.split() == ["False", "True"], out.stderr[-2000:]
    assert np.allclose(np.load(tmp_path / "rows.npy"), forward.reflight.rows, rtol=1e-12, atol=1e-9)


def test_group_power_is_the_engines_rotor_power(config, forward):
    """The re-flight's recorded shaft power (batched) equals the engine's one-rotor
    :func:`tiltcli.physics.propulsion.rotor_power` called sample by sample, times the
    rotors of each group, and the power available its own formula."""
    from tiltcli.physics import propulsion as PR
    from tiltcli.physics.atmosphere import density_scalar

    p = P.pack(config)
    rows = forward.reflight.rows[::40]
    states, inputs = np.zeros((len(rows), P.N_STATE)), np.zeros((len(rows), P.N_INPUT))
    for col in RF.COL.RECORDED:
        if col.source in ("state", "input"):
            (states if col.source == "state" else inputs)[:, col.index] = rows[
                :, RF.COL.SLOT[col.name]
            ]
    got = RF.group_power(states, inputs, p)
    recorded = np.column_stack([rows[:, RF.COL.SLOT[f"f{g}_power_w"]] for g in (1, 2)])
    assert np.array_equal(recorded, got[:, :2])  # what the run directory holds
    for x, u, row in zip(states, inputs, got, strict=True):
        rho = density_scalar(-x[P.Z])
        axial, edge = RF._inflow(x)
        for g, (n, f) in enumerate(((p[P.N_WING], P.F1), (p[P.N_TAIL], P.F2))):
            need = n * PR.rotor_power(u[f] / n, axial, edge, rho, p, math.nan)[0]
            assert row[g] == pytest.approx(need, rel=1e-12)
            assert row[2 + g] == pytest.approx(n * PR.rotor_power_available(rho, p), rel=1e-12)
    assert np.all(got[:, :2] > 0.0)


def test_regularisation_continuation_ends_at_the_direct_solve(config, forward):
    """The continuation in the regularisation weight (1e-2 then the default 1e-4 s^2, each
    from the last) ends at the forward optimum the direct solve finds (it is unique: the
    servo ramp), reports the weight it ended with and counts every stage's iterations."""
    from dataclasses import replace

    from tiltcli.optimal.guess import closed_loop_guess

    guess = closed_loop_guess(config, "forward", 3.0)
    problem = OP.Problem(config, "forward", forward.limits, OP.Mesh(intervals=20))
    heavy = OP.solve(replace(problem, regularisation=1e-2), guess)
    sol = OP.solve_continued(problem, guess, (1e-2, OP.REGULARISATION_S2))
    assert heavy.converged and sol.converged
    assert sol.regularisation_s2 == OP.REGULARISATION_S2 and heavy.regularisation_s2 == 1e-2
    assert sol.bound_s == pytest.approx(forward.bound_s, rel=1e-6)
    assert sol.iterations > heavy.iterations
    # the heavier weight costs more of the objective
    assert heavy.regularisation_s > sol.regularisation_s > 0.0
