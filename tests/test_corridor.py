"""Conversion corridor (paper section 4, Figure 2) and ``tiltcli corridor``.

The physics is checked against closed forms recomputed by hand from the parameters the
command writes; the CLI through typer's CliRunner on a small app that registers the
command exactly as main.py will (``app.command("corridor")(corridor)``).
"""

from __future__ import annotations

import itertools
import json
import math
import re
import tomllib

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from tiltcli.cli.corridor import corridor as corridor_command
from tiltcli.config import load
from tiltcli.config.loader import with_updates
from tiltcli.physics import params
from tiltcli.physics.aero import aero_forces, lift_drag_coefficients
from tiltcli.physics.corridor import (
    compute_corridor,
    derive_schedule,
    drag_n,
    lift_n,
    schedule_inside,
    schedule_tilt_deg,
    schedule_violations,
    wing_coefficient_args,
)

app = typer.Typer()
app.command("corridor")(corridor_command)


@app.callback()
def _root() -> None:
    """Keep a multi-command app, like tiltcli's."""


runner = CliRunner()
ENV = {"COLUMNS": "200"}
MSG = re.compile(
    r"^verdict: schedule leaves the conversion corridor at \d+\.\d m/s "
    r"\(tilt \d+\.\d deg outside \[\d+\.\d, \d+\.\d\]\)",
    re.M,
)


def invoke(*args: str):
    return runner.invoke(app, ["corridor", *args], env=ENV)


@pytest.fixture(scope="module")
def config():
    return load()[0]


@pytest.fixture(scope="module")
def cor(config):
    return compute_corridor(config)


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "run"
    res = invoke("--out", str(out), "--format", "json")
    return res, out


# --------------------------------------------------------------------------------------
# Physics
# --------------------------------------------------------------------------------------


def test_stall_boundary_matches_closed_form_from_json_parameters(cli_run):
    res, out = cli_run
    assert res.exit_code == 0, res.stderr
    data = json.loads((out / "corridor.json").read_text())
    p = data["parameters"]
    k = 1.0 - p["safety_margin"]
    t_eff = k * p["max_thrust_n"]
    tau = np.array(data["boundaries"]["tilt_deg"])
    phi = np.radians(p["design_pitch_deg"] + tau)
    num = p["weight_n"] - t_eff * np.sin(phi)
    expect = np.sqrt(
        np.maximum(2 * num, 0) / (p["air_density_kg_m3"] * p["wing_area_m2"] * k * p["cl_max"])
    )
    got = np.array(data["boundaries"]["stall_min_speed_m_s"])
    np.testing.assert_allclose(got, expect, rtol=1e-12, atol=1e-12)
    raw = np.sqrt(
        np.maximum(2 * (p["weight_n"] - p["max_thrust_n"] * np.sin(phi)), 0)
        / (p["air_density_kg_m3"] * p["wing_area_m2"] * p["cl_max"])
    )
    np.testing.assert_allclose(data["boundaries"]["stall_min_speed_no_margin_m_s"], raw, rtol=1e-12)
    # the margined boundary is the more restrictive one
    assert np.all(got >= raw - 1e-12)
    # where the stall binds the refined tilt_min is Eq. 5 solved for the tilt
    v = np.array(data["speed_m_s"])
    q = 0.5 * p["air_density_kg_m3"] * v**2
    x = (p["weight_n"] - q * p["wing_area_m2"] * k * p["cl_max"]) / t_eff
    tau_stall = np.degrees(np.arcsin(np.clip(x, -1, 1))) - p["design_pitch_deg"]
    lo = np.array([np.nan if t is None else t for t in data["tilt_min_deg"]])
    low_speed = v <= 30.0
    np.testing.assert_allclose(lo[low_speed], tau_stall[low_speed], atol=1e-6)
    # elsewhere the other constraints only raise it
    assert np.all(lo[np.isfinite(lo)] >= np.clip(tau_stall, 0, 90)[np.isfinite(lo)] - 1e-6)


def test_cl_max_is_the_lift_curve_peak_plus_tail(config, cor):
    w = config.aircraft.wing
    p = cor.parameters
    alpha = np.radians(np.linspace(-30, 60, 9001))
    args = (w.cl0, w.cl_alpha_per_rad, math.radians(w.alpha_stall_deg))
    args += (w.stall_sharpness_per_rad, w.cd0, w.oswald_efficiency, w.aspect_ratio)
    assert wing_coefficient_args(params.pack(config)) == args
    cl = np.array([lift_drag_coefficients(float(a), *args)[0] for a in alpha])
    assert p["cl_max_wing"] >= cl.max() - 1e-9
    assert p["cl_max_wing"] == pytest.approx(cl.max(), abs=1e-4)
    # total lift of aero_forces at the wing's stall angle, over q S, is the effective C_Lmax
    theta = math.radians(p["wing_alpha_at_cl_max_deg"] - w.incidence_deg)
    lift = aero_forces(theta, 0.0, 40.0, 0.0, 0.0, params.pack(config))[3]
    assert lift / (0.5 * p["air_density_kg_m3"] * 40.0**2 * w.area_m2) == pytest.approx(
        p["cl_max"], rel=1e-9
    )
    assert p["cl_max"] > p["cl_max_wing"]


def test_zero_speed_needs_asin_w_over_t_eff(config, cor):
    p = cor.parameters
    tau_min = math.degrees(math.asin(p["weight_n"] / p["max_thrust_eff_n"]))
    assert tau_min == pytest.approx(47.79, abs=0.01)
    assert cor.speed_m_s[0] == 0.0
    below = cor.tilt_deg < tau_min
    assert not cor.safe[0, below].any()
    assert cor.safe[0, ~below].all()
    assert cor.safe[0, -1] and cor.tilt_deg[-1] == 90.0
    assert cor.tilt_min_deg[0] == pytest.approx(tau_min, abs=1e-6)
    assert cor.tilt_max_deg[0] == 90.0


def test_helicopter_and_aeroplane_modes_inside(config, cor):
    assert cor.safe[0, -1]  # hover, tilt 90 deg
    cfg = with_updates(config, {"corridor.speed_max_m_s": 140.0, "corridor.speed_points": 281})
    wide = compute_corridor(cfg)
    cruise = config.aircraft.envelope.cruise_speed_m_s
    i = int(np.argmin(np.abs(wide.speed_m_s - cruise)))
    assert wide.speed_m_s[i] == pytest.approx(cruise)
    assert wide.safe[i, 0]
    assert wide.tilt_min_deg[i] == 0.0


def test_aeroplane_mode_at_cruise_through_the_cli(tmp_path):
    res = invoke(
        "--out",
        str(tmp_path / "r"),
        "--format",
        "json",
        "--set",
        "corridor.speed_max_m_s=140",
        "--set",
        "corridor.speed_points=281",
    )
    assert res.exit_code == 0, res.stderr
    data = json.loads(res.stdout)
    i = data["speed_m_s"].index(125.0)
    assert data["tilt_min_deg"][i] == 0.0 and data["tilt_max_deg"][i] > 0.0


def test_shipped_schedule_inside_at_every_speed(config, cor):
    assert schedule_inside(cor, config) == []
    sch = config.schedule
    v = cor.speed_m_s[cor.speed_m_s <= sch.speed_m_s[-1]]
    tau = schedule_tilt_deg(sch.speed_m_s, sch.tilt_deg, v)
    lo, hi = cor.tilt_min_deg[: v.size], cor.tilt_max_deg[: v.size]
    assert np.all(np.isfinite(lo)) and np.all(lo <= tau) and np.all(tau <= hi)


def test_margin_shrinks_the_region_monotonically(config):
    masks, areas = [], []
    for m in (0.0, 0.1, 0.2, 0.3):
        c = compute_corridor(with_updates(config, {"corridor.safety_margin": m}))
        masks.append(c.safe)
        areas.append(c.safe_area_m_s_deg)
    for prev, nxt, a_prev, a_nxt in zip(masks, masks[1:], areas, areas[1:], strict=False):
        assert not np.any(nxt & ~prev)  # subset
        assert nxt.sum() < prev.sum()
        assert a_nxt < a_prev


def test_trim_line_is_the_force_balance(config, cor):
    v = cor.speed_m_s
    w = config.aircraft.weight_n
    expect = np.degrees(np.arctan2(w - lift_n(config, v, 0.0, 0.0), drag_n(config, v, 0.0, 0.0)))
    has = np.isfinite(cor.trim_tilt_deg)
    assert has[0] and cor.trim_tilt_deg[0] == pytest.approx(90.0)
    np.testing.assert_allclose(cor.trim_tilt_deg[has], expect[has], atol=1e-5)
    # no trim once the wing at zero pitch carries the weight
    v0 = cor.parameters["trim_zero_tilt_speed_m_s"]
    assert np.all(~has[v > v0])
    assert 60.0 < v0 < 80.0


def test_power_line_near_hover_is_the_drag_balance(cor):
    """At tilt 90 deg, pitch 0, no thrust is left to balance drag (T_h = D / cos 90)."""
    assert cor.power_max_speed_m_s[-1] == 0.0
    # an interior point: T_h = T_eff at the refined tilt_max of a low speed
    assert cor.tilt_max_deg[10] < 90.0
    assert np.all(np.diff(cor.power_max_speed_m_s[-8:]) <= 0)


def test_power_binds_at_altitude(config):
    c = compute_corridor(config, altitude_m=7620.0)
    p = c.parameters
    stall_tau = math.degrees(math.asin(p["weight_n"] / p["max_thrust_eff_n"]))
    assert p["air_density_kg_m3"] == pytest.approx(0.549, abs=1e-3)
    assert c.tilt_min_deg[0] > stall_tau + 10.0  # hover power, not thrust, limits


def test_design_pitch_lift_model_puts_the_trim_end_on_the_margin(config):
    c = compute_corridor(config, lift_model="design_pitch")
    p = c.parameters
    v0 = p["trim_zero_tilt_speed_m_s"]
    assert c.stall_min_speed_raw_m_s[0] == pytest.approx(v0, rel=1e-9)
    assert c.stall_min_speed_m_s[0] == pytest.approx(
        v0 / math.sqrt(1 - p["safety_margin"]), rel=1e-9
    )
    with pytest.raises(ValueError, match="lift_model"):
        compute_corridor(config, lift_model="bogus")


def test_derive_schedule_lies_inside_and_ends_at_zero(cor):
    for segments in (1, 3, 7, 12):
        for fraction in (0.0, 0.3, 0.5, 0.9):
            sv, st = derive_schedule(cor, segments, fraction)
            assert len(sv) == segments + 1 and sv[0] == 0.0 and st[-1] == 0.0
            assert all(b <= a for a, b in itertools.pairwise(st))
            assert schedule_violations(cor, sv, st) == []
    with pytest.raises(ValueError):
        derive_schedule(cor, 0, 0.5)


def test_bad_altitude_is_refused(config):
    with pytest.raises(ValueError, match="altitude"):
        compute_corridor(config, altitude_m=-5.0)


# --------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------


def test_cli_writes_the_run_directory(cli_run, tmp_path):
    res, out = cli_run
    assert res.exit_code == 0, res.stderr
    for name in ("corridor.json", "corridor.png", "corridor.svg", "run.json", "config.toml"):
        assert (out / name).is_file(), name
    assert not out.with_name(out.name + ".partial").exists()
    ident = json.loads((out / "run.json").read_text())
    assert ident["kind"] == "corridor" and ident["mode"] is None and ident["runs"] == []
    assert len(ident["config_hash"]) == 12
    for key in ("command", "tiltcli_version", "created_utc", "aircraft_name"):
        assert key in ident
    data = json.loads((out / "corridor.json").read_text())
    for key in (
        "speed_m_s",
        "tilt_min_deg",
        "tilt_max_deg",
        "boundaries",
        "trim_tilt_deg",
        "schedule",
        "schedule_inside",
        "violations",
        "parameters",
    ):
        assert key in data
    for key in ("stall_min_speed_m_s", "power_max_speed_m_s", "velocity_max_speed_m_s"):
        assert len(data["boundaries"][key]) == len(data["boundaries"]["tilt_deg"]) == 91
    assert len(data["speed_m_s"]) == 201
    assert data["schedule_inside"] is True and data["violations"] == []
    assert data["schedule"][0] == {"speed_m_s": 0.0, "tilt_deg": 58.0}
    for key in (
        "weight_n",
        "max_thrust_n",
        "wing_area_m2",
        "cl_max",
        "cl_max_wing",
        "air_density_kg_m3",
        "safety_margin",
        "design_pitch_deg",
        "power_available_w",
    ):
        assert isinstance(data["parameters"][key], float)
    assert tomllib.loads((out / "config.toml").read_text())["corridor"]["safety_margin"] == 0.1
    assert (out / "corridor.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in (out / "corridor.svg").read_bytes()[:400]


def test_cli_json_on_stdout(cli_run):
    res, out = cli_run
    data = json.loads(res.stdout)
    assert data == json.loads((out / "corridor.json").read_text())


def test_cli_table_summary_and_identical_figures(tmp_path, cli_run):
    res = invoke("--out", str(tmp_path / "t"))
    assert res.exit_code == 0, res.stderr
    assert "conversion corridor" in res.stdout and "schedule inside" in res.stdout
    assert "47.79 deg" in res.stdout
    _, first = cli_run
    for name in ("corridor.png", "corridor.svg"):
        assert (tmp_path / "t" / name).read_bytes() == (first / name).read_bytes(), name


@pytest.mark.parametrize("value", ["1.0", "-0.1", "1.5"])
def test_cli_bad_margin_exits_2(tmp_path, value):
    out = tmp_path / "bad"
    res = invoke("--out", str(out), "--set", f"corridor.safety_margin={value}")
    assert res.exit_code == 2
    assert re.search(r"^error: corridor\.safety_margin: ", res.stderr, re.M), res.stderr
    assert not out.exists() and not out.with_name("bad.partial").exists()


def test_cli_empty_speed_range_exits_2(tmp_path):
    res = invoke("--out", str(tmp_path / "z"), "--set", "corridor.speed_max_m_s=0")
    assert res.exit_code == 2 and "error: corridor.speed_max_m_s" in res.stderr
    res = invoke(
        "--out",
        str(tmp_path / "z"),
        "--set",
        "corridor.speed_max_m_s=10",
        "--set",
        "corridor.safety_margin=0.5",
    )
    assert res.exit_code == 2
    assert "error: the conversion corridor is empty" in res.stderr
    assert not (tmp_path / "z").exists() and not (tmp_path / "z.partial").exists()


def test_cli_schedule_outside_draws_the_corridor_and_exits_1(tmp_path):
    out = tmp_path / "sched"
    res = invoke(
        "--out",
        str(out),
        "--set",
        "schedule.speed_m_s=[0.0, 12.0, 68.0]",
        "--set",
        "schedule.tilt_deg=[58.0, 40.0, 0.0]",
    )
    # done, and the claim "the schedule stays inside the corridor" fails: exit 1, the
    # corridor drawn all the same (issue 13.1, 13.5)
    assert res.exit_code == 1
    assert MSG.search(res.stderr), res.stderr
    for name in ("corridor.json", "corridor.png", "corridor.svg", "run.json"):
        assert (out / name).is_file(), name
    assert not out.with_name("sched.partial").exists()


def test_cli_schedule_outside_message_names_the_first_speed(tmp_path):
    res = invoke(
        "--out",
        str(tmp_path / "s"),
        "--set",
        "schedule.speed_m_s=[0.0, 68.0]",
        "--set",
        "schedule.tilt_deg=[40.0, 0.0]",
    )
    assert res.exit_code == 1
    first = res.stderr.splitlines()[-1]
    assert first.startswith(
        "verdict: schedule leaves the conversion corridor at 0.0 m/s "
        "(tilt 40.0 deg outside [47.8, 90.0])"
    ), first


def test_cli_derive_schedule_prints_a_pasteable_block(tmp_path):
    res = invoke(
        "--out",
        str(tmp_path / "d"),
        "--derive-schedule",
        "7",
        "--set",
        "schedule.speed_m_s=[0.0, 68.0]",
        "--set",
        "schedule.tilt_deg=[40.0, 0.0]",
    )
    assert res.exit_code == 0, res.stderr
    assert "warning: schedule leaves the conversion corridor" in res.stderr
    block = res.stdout[res.stdout.index("[schedule]") :]
    table = tomllib.loads(block)["schedule"]
    assert len(table["speed_m_s"]) == 8 and table["tilt_deg"][-1] == 0.0
    cfg, _ = load(
        overrides=[
            f"schedule.speed_m_s={table['speed_m_s']}",
            f"schedule.tilt_deg={table['tilt_deg']}",
        ]
    )
    assert schedule_inside(compute_corridor(cfg), cfg) == []
    data = json.loads((tmp_path / "d" / "corridor.json").read_text())
    assert data["schedule_inside"] is False and data["violations"]
    assert [p["tilt_deg"] for p in data["derived_schedule"]] == table["tilt_deg"]


def test_cli_bad_altitude_exits_2(tmp_path):
    res = invoke("--out", str(tmp_path / "a"), "--altitude-m", "30000")
    assert res.exit_code == 2 and "error: --altitude-m" in res.stderr
    assert not (tmp_path / "a").exists()


def test_corridor_json_feeds_the_report_plot(cli_run):
    """The report layer draws corridor.json under flown paths: the keys it reads exist."""
    from tiltcli.outputs.plots import corridor_plot

    _, out = cli_run
    plot = corridor_plot(json.loads((out / "corridor.json").read_text()), [])
    assert plot is not None


def test_help_lists_the_options():
    res = invoke("--help")
    assert res.exit_code == 0
    for opt in ("--config", "--set", "--out", "--format", "--derive-schedule", "--altitude-m"):
        assert opt in res.stdout


def test_module_has_no_top_level_heavy_imports():
    import subprocess
    import sys

    code = (
        "import sys, tiltcli.cli.corridor; "
        "print(any(m.startswith(('matplotlib', 'scipy', 'numba')) for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
