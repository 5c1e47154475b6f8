"""Exit codes that tell the truth (issue 13.1): 0 done and every claim holds, 1 done and a
claim fails, 2 bad input, 3 diverged; each kind of run judged by its own claim set."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from tiltcli.cli.main import app
from tiltcli.sim import claims as CL

runner = CliRunner()
ENV = {"COLUMNS": "200"}


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="tiltcli", env=ENV)


FORWARD_OK = {
    "status": "ok",
    "transition_time_s": 12.45,
    "max_altitude_deviation_m": 0.09,
    "max_pitch_deviation_deg": 0.08,
    "peak_f1_ratio": 0.85,
    "peak_f2_ratio": 0.85,
    "max_thrust_step_ratio": 0.004,
    "f1_saturated_s": 0.0,
    "f2_saturated_s": 0.0,
    "f1_at_zero_s": 0.0,
    "f2_at_zero_s": 0.0,
    "peak_f1_power_ratio": 0.98,
    "peak_f2_power_ratio": 0.98,
    "final_airspeed_m_s": 70.4,
}


def test_forward_claims_pass_and_a_clipped_group_fails():
    assert CL.exit_code(False, CL.judge(FORWARD_OK, "transition")) == 0
    held = {**FORWARD_OK, "f1_saturated_s": 24.4}
    rows = CL.judge(held, "transition")
    failed = [r["metric"] for r in rows if not r["pass"]]
    assert failed == ["f1_saturated_s"]
    assert CL.exit_code(False, rows) == 1
    assert CL.exit_code(True, rows) == 3
    # zero thrust is a limit too, and so is the power the engines have (issue 27)
    for key, value in (("f2_at_zero_s", 21.9), ("peak_f1_power_ratio", 1.4)):
        rows = CL.judge({**FORWARD_OK, key: value}, "transition")
        assert [r["metric"] for r in rows if not r["pass"]] == [key]
    assert not CL.within_limits({**FORWARD_OK, "peak_f2_power_ratio": 1.01})
    assert CL.clipped({**FORWARD_OK, "f1_at_zero_s": 17.8})
    assert CL.held_time_s({**FORWARD_OK, "f1_at_zero_s": 17.8, "f2_saturated_s": 0.2}) == 17.8


def test_back_conversion_has_its_own_claims():
    back = {**FORWARD_OK, "transition_time_s": 76.6, "max_pitch_deviation_deg": 5.7}
    back.update(
        final_airspeed_m_s=0.003, time_to_hover_s=35.0, min_pitch_deg=-3.0, max_pitch_deg=9.0
    )
    rows = CL.judge(back, "transition", "back")
    assert all(r["pass"] for r in rows), rows  # 76.6 s and 5.7 deg are not forward claims
    assert not any("14 s" in str(r["claim"]) for r in rows)
    still_moving = CL.judge({**back, "final_airspeed_m_s": 3.0}, "transition", "back")
    assert [r["metric"] for r in still_moving if not r["pass"]] == ["final_airspeed_m_s"]
    never_hover = CL.judge({**back, "time_to_hover_s": None}, "transition", "back")
    assert [r["metric"] for r in never_hover if not r["pass"]] == ["time_to_hover_s"]
    slow = CL.judge({**back, "time_to_hover_s": 40.5}, "transition", "back")
    assert [r["metric"] for r in slow if not r["pass"]] == ["time_to_hover_s"]
    nose_down = CL.judge({**back, "min_pitch_deg": -5.1}, "transition", "back")
    assert [r["metric"] for r in nose_down if not r["pass"]] == ["min_pitch_deg"]
    dip = CL.judge({**back, "max_altitude_deviation_m": 5.0}, "transition", "back")
    assert [r["metric"] for r in dip if not r["pass"]] == ["max_altitude_deviation_m"]


def test_step_claims_read_nested_metrics():
    step = {
        "status": "ok",
        "altitude": {"settling_time_s": 40.0},
        "pitch": {"settling_time_s": None},
        "f1_saturated_s": 0.0,
        "f2_saturated_s": 0.0,
        "f1_at_zero_s": 0.0,
        "f2_at_zero_s": 0.0,
    }
    rows = CL.judge(step, "step")
    assert [r["metric"] for r in rows if not r["pass"]] == ["pitch.settling_time_s"]
    assert CL.judge(step, "corridor") == []


def test_nan_never_passes():
    rows = CL.judge({**FORWARD_OK, "max_altitude_deviation_m": float("nan")}, "transition")
    assert not all(r["pass"] for r in rows)


def test_campaign_verdict():
    ok = {"status": "ok", **{k: FORWARD_OK[k] for k in FORWARD_OK if k != "status"}}
    assert CL.campaign_verdict([ok, ok])[0] == 0
    code, line = CL.campaign_verdict([ok, {**ok, "status": "diverged"}])
    assert code == 1 and "1 of 2" in line and "1 diverged" in line
    code, line = CL.campaign_verdict([ok, {**ok, "f2_saturated_s": 0.5}])
    assert code == 1 and "held a thrust group" in line


def test_readme_main_command_exits_0(tmp_path: Path):
    res = invoke("simulate", "transition", "--out", str(tmp_path / "run"))
    assert res.exit_code == 0, res.stderr
    assert "FAIL" not in res.stdout


def test_saturated_thrust_fails_its_claim_and_exits_1(tmp_path: Path):
    out = tmp_path / "sat"
    res = invoke(
        "simulate",
        "transition",
        "--set",
        "aircraft.propulsion.thrust_safety_factor=1.02",
        "--set",  # the tilt not eased at the limit (it would wait instead: the 14 s fails)
        "control.tilt_slow_thrust_ratio=1.0",
        "--out",
        str(out),
    )
    assert res.exit_code == 1, (res.stdout, res.stderr)
    assert "F1 never held at its limit" in res.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["f1_saturated_s"] > 1.0  # the run directory is complete all the same


def test_help_states_the_exit_codes():
    for cmd in (
        ["simulate", "transition"],
        ["simulate", "helicopter"],
        ["gust"],
        ["sweep", "tilt-rate"],
    ):
        text = " ".join(invoke(*cmd, "--help").stdout.split())
        assert "0 done and" in text and "1 done and" in text and "2 bad input" in text, cmd


def test_step_campaign_verdict_does_not_judge_the_step_as_altitude_deviation():
    step = {
        "status": "ok",
        "max_altitude_deviation_m": 100.0,  # from the stepped reference: the step itself
        "peak_f1_ratio": 0.9,
        "peak_f2_ratio": 0.9,
        "f1_saturated_s": 0.0,
        "f2_saturated_s": 0.0,
    }
    assert CL.campaign_verdict([step], "step")[0] == 0
    assert CL.campaign_verdict([step], "transition")[0] == 1
    assert CL.campaign_verdict([{**step, "f1_saturated_s": 0.01}], "step")[0] == 1
    assert CL.campaign_verdict([{**step, "f2_at_zero_s": 0.01}], "step")[0] == 1
