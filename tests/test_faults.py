"""Single failures in the conversion (tiltcli.sim.faults, the fault columns of the step,
``tiltcli fault``).

Checked against things the failure model does not compute itself: the unfailed run (a
failure that leaves ample thrust changes nothing but the group's limit), the hover-hold
run (a tilt actuator jammed at 90 deg is helicopter flight), the first-order decay's
closed form, the engine counts of the config, and the thread count (outcomes of a small
map are the same on one thread and two).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from tiltcli.cli.main import app
from tiltcli.config import load
from tiltcli.sim import faults as F
from tiltcli.sim import scenarios as S

CONFIG, SCENARIO = load(scenario="transition", overrides=["scenario.duration_s=30.0"])
#: the thrust-limit fault model alone (the power limit, issue 27, off): its limits are the
#: group maxima times the fraction left, exactly
THRUST_ONLY, _ = load(
    scenario="transition", overrides=["scenario.duration_s=30.0", 'model.power_limit="off"']
)
runner = CliRunner()


def _table(config, fault: F.Fault | None, policy: str = "continue", scenario=SCENARIO):
    flown = F.fly_cases(config, scenario, [F.Case(fault, policy)], record_every=1)
    return flown.result.table(0), flown.rows[0]


def test_ample_thrust_engine_failure_changes_only_the_group_limit():
    # thrust_safety_factor 3: three wing engines give 1.5 W, above the conversion's peak
    cfg, _ = load(
        overrides=["aircraft.propulsion.thrust_safety_factor=3.0", 'model.power_limit="off"']
    )
    t_fail = 6.0
    failed, row = _table(
        cfg, F.Fault("wing-engine", t_fail, detection_delay_s=0.0, decay_time_s=0.0)
    )
    clean, _ = _table(cfg, None)
    for name in failed:
        if name in ("f1_max_n", "f1_power_w", "f1_power_available_w"):
            continue  # the group's limit, and its power: three rotors carry the thrust
        np.testing.assert_array_equal(failed[name], clean[name], err_msg=name)
    after = failed["time_s"] >= t_fail
    f1_max = cfg.aircraft.f1_max_n
    assert np.all(failed["f1_max_n"][after] == 0.75 * f1_max)
    assert np.all(failed["f1_max_n"][~after] == f1_max)
    assert np.max(failed["f1_n"]) < 0.75 * f1_max  # never near the reduced limit
    assert row["outcome"] == "held" and row["time_at_thrust_limit_s"] == 0.0


def test_thrust_decays_first_order_with_its_time_constant():
    tau_s, t_fail = 0.8, 6.0
    table, _ = _table(THRUST_ONLY, F.Fault("tail-engine", t_fail, decay_time_s=tau_s))
    f2_max = CONFIG.aircraft.f2_max_n
    t = table["time_s"]
    after = t >= t_fail
    expected = f2_max * (0.5 + 0.5 * np.exp(-(t[after] - t_fail) / tau_s))
    np.testing.assert_allclose(table["f2_max_n"][after], expected, rtol=1e-12)
    assert np.all(table["f2_n"][after] <= table["f2_max_n"][after])


def test_group_fractions_follow_the_engine_counts_and_momentum_theory():
    pr = CONFIG.aircraft.propulsion
    n_w, n_t = pr.wing_engines, pr.tail_engines
    assert F.group_fractions(CONFIG, F.Fault("wing-engine", 1.0)) == ((n_w - 1) / n_w, 1.0)
    assert F.group_fractions(CONFIG, F.Fault("tail-engine", 1.0, lateral="shed-partner")) == (
        1.0,
        (n_t - 2) / n_t,
    )
    # cross-shafted, power limit on: every rotor turns (thrust limits kept), each on 5/6
    # of an engine's power (the plant solves the thrust that power gives, every sample)
    crossed = F.Fault("tail-engine", 1.0, cross_shaft=True)
    n = n_w + n_t
    assert CONFIG.model.power_limit == "on"
    assert F.group_fractions(CONFIG, crossed) == (1.0, 1.0)
    from tiltcli.sim.fault_rows import power_share

    assert power_share(CONFIG, crossed) == pytest.approx((n - 1) / n, rel=1e-15)
    assert power_share(CONFIG, F.Fault("tail-engine", 1.0)) == 1.0
    # power limit off: ideal hover power P = T^1.5 / sqrt(2 rho A) inverted at 5/6 of it
    off = CONFIG.model_copy(
        update={"model": CONFIG.model.model_copy(update={"power_limit": "off"})}
    )
    f1, f2 = F.group_fractions(off, crossed)
    t_ratio = ((n - 1) / n) ** (1 / 1.5)
    assert f1 == pytest.approx(t_ratio, rel=1e-12) and f2 == f1
    assert F.group_fractions(CONFIG, F.Fault("pitot", 1.0)) == (1.0, 1.0)


def test_tilt_jammed_at_90_deg_flies_as_the_hover_hold():
    # jammed before the conversion starts (2 s): the aircraft stays a helicopter
    jammed, _ = _table(CONFIG, F.Fault("tilt-actuator", 1.0, tilt_rate_fraction=0.0))
    batch = S.transition_batch(CONFIG, SCENARIO)
    batch.conversion_dir = np.zeros(1)  # tilt held: hover
    hover = S.run(CONFIG, batch).table(0)
    assert np.all(jammed["tilt_deg"] == 90.0)
    assert set(jammed["mode"]) == {"helicopter"}
    assert np.max(np.abs(jammed["altitude_m"] - hover["altitude_m"])) < 1e-3
    assert np.max(np.abs(jammed["pitch_deg"] - hover["pitch_deg"])) < 1e-3
    assert np.max(jammed["airspeed_m_s"]) < 0.01
    weight = CONFIG.aircraft.weight_n
    assert np.max(np.abs(jammed["f1_n"] - hover["f1_n"])) < 1e-2 * weight


def test_slowed_tilt_actuator_moves_at_the_fraction_of_its_rate():
    table, _ = _table(CONFIG, F.Fault("tilt-actuator", 3.0, tilt_rate_fraction=0.25))
    after = table["time_s"] > 3.0
    limit = 0.25 * CONFIG.aircraft.tilt.rate_max_deg_s
    assert np.max(np.abs(table["tilt_rate_deg_s"][after])) <= limit * (1 + 1e-9)


def test_abort_turns_back_to_hover():
    scn = SCENARIO.model_copy(update={"duration_s": 80.0})
    table, row = _table(CONFIG, F.Fault("wing-engine", 6.0), "abort", scn)
    assert row["reaction"] == "abort" and row["outcome"] == "held", row["reason"]
    assert table["tilt_deg"][-1] > 89.5 and table["airspeed_m_s"][-1] < 1.0
    assert table["mode"][-1] == "helicopter"


def _small_map(threads: int, fly_auto: bool = False):
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        scn = SCENARIO.model_copy(update={"duration_s": 60.0})
        return F.run_map(
            CONFIG,
            scn,
            F.Fault("wing-engine", 1.0),
            ["wing-engine", "tail-engine"],
            every_s=3.0,
            after_s=2.0,
            fly_auto=fly_auto,
        )
    finally:
        numba.set_num_threads(before)


@pytest.mark.skipif(
    __import__("numba").config.NUMBA_NUM_THREADS < 2, reason="needs two numba threads"
)
def test_small_map_outcomes_do_not_depend_on_the_thread_count():
    rows1, sum1 = _small_map(1)
    rows2, sum2 = _small_map(2)
    assert rows1 == rows2
    assert sum1["units"] == sum2["units"]


def test_auto_rows_taken_from_the_map_are_the_flown_ones():
    rows, _ = _small_map(1, fly_auto=False)
    flown, _ = _small_map(1, fly_auto=True)
    key = lambda r: (r["unit"], r["failure_time_s"])  # noqa: E731
    derived = sorted((r for r in rows if r["policy"] == "auto"), key=key)
    real = sorted((r for r in flown if r["policy"] == "auto"), key=key)
    assert len(derived) == len(real) > 0
    for d, f in zip(derived, real, strict=True):
        assert d["outcome"] == f["outcome"] and d["reaction"] == f["reaction"]
        assert d["max_altitude_deviation_m"] == f["max_altitude_deviation_m"]


def test_trim_table_hover_against_the_moment_balance():
    rows = {(r["point"], r["unit"]): r for r in F.trim_table(CONFIG, 300.0)}
    pr = CONFIG.aircraft.propulsion
    g, h = pr.wing_pivot_x_m, -pr.tail_pivot_x_m  # lever arms at tilt 90 deg
    wing, tail = rows[("hover", "wing-engine")], rows[("hover", "tail-engine")]
    assert wing["f1_need_w"] == pytest.approx(h / (g + h)) and tail["f2_need_w"] == pytest.approx(
        g / (g + h)
    )
    share = pr.thrust_safety_factor / (pr.wing_engines + pr.tail_engines)  # per engine, in W
    assert wing["f1_left_w"] == pytest.approx((pr.wing_engines - 1) * share)
    assert wing["trimmable"] and not tail["trimmable"]
    assert tail["margin"] == pytest.approx((pr.tail_engines - 1) * share / (g / (g + h)) - 1)


def _invoke(*args: str):
    return runner.invoke(app, ["fault", *args], prog_name="tiltcli", env={"COLUMNS": "200"})


@pytest.mark.parametrize("at", ["0", "-1.0"])
def test_failure_before_the_run_starts_is_refused(tmp_path: Path, at: str):
    out = tmp_path / "run"
    res = _invoke("--unit", "wing-engine", "--at", at, "--out", str(out))
    assert res.exit_code == 2, res.output
    assert "after the run starts" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_bad_unit_name_is_refused(tmp_path: Path):
    out = tmp_path / "run"
    res = _invoke("--unit", "rotor-blade", "--at", "6", "--out", str(out))
    assert res.exit_code == 2 and "unknown unit 'rotor-blade'" in res.stderr
    res = _invoke("--map", "--units", "wing-engine,bogus", "--out", str(out))
    assert res.exit_code == 2 and "bogus" in res.stderr
    assert not out.exists()


def test_scenario_fault_after_the_run_ends_is_refused(tmp_path: Path):
    scn = tmp_path / "scn.toml"
    scn.write_text(
        '[scenario]\nname = "x"\nkind = "transition"\nmode = "helicopter"\n'
        "duration_s = 20.0\naltitude_m = 300.0\n"
        '[[scenario.faults]]\nunit = "wing-engine"\ntime_s = 25.0\n'
    )
    res = _invoke("--scenario", str(scn), "--duration", "20", "--out", str(tmp_path / "r"))
    assert res.exit_code == 2 and "after the run ends" in res.stderr


def test_single_failure_writes_its_run_directory(tmp_path: Path):
    out = tmp_path / "run"
    res = _invoke("--unit", "wing-engine", "--at", "6", "--duration", "30", "--out", str(out))
    assert res.exit_code == 0, res.output
    for name in ("run.json", "config.toml", "timeseries.csv", "metrics.json"):
        assert (out / name).is_file()
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["outcome"] == "held" and metrics["unit"] == "wing-engine"


@pytest.mark.parametrize("flag", ["--decision-speed", "--at", "--delay", "--decay"])
def test_non_finite_numbers_are_refused_with_nothing_written(tmp_path: Path, flag: str):
    out = tmp_path / "run"
    args = ["--unit", "wing-engine", "--at", "6", "--duration", "20", flag, "nan"]
    res = _invoke(*args, "--out", str(out))
    assert res.exit_code == 2 and "finite" in res.stderr, res.output
    assert not out.exists()


def test_format_json_prints_the_metrics_file_alone(tmp_path: Path):
    out = tmp_path / "run"
    args = ("--unit", "wing-engine", "--at", "6", "--duration", "30", "-f", "json")
    res = _invoke(*args, "--out", str(out))
    assert res.exit_code == 0, res.output
    printed = json.loads(res.stdout)  # stdout is the JSON and nothing else
    assert printed["run_directory"] == str(out)
    assert printed["metrics"] == json.loads((out / "metrics.json").read_text())


def test_faults_csv_has_one_plain_cell_per_column():
    import csv
    import io

    from tiltcli.app.fault import COLUMNS, faults_csv

    rows, _ = _small_map(1)
    parsed = list(csv.DictReader(io.StringIO(faults_csv(rows))))
    assert len(parsed) == len(rows) and list(parsed[0]) == list(COLUMNS)
    assert parsed[0]["unit"] == "none" and parsed[0]["failure_time_s"] == ""  # the reference
    for got, row in zip(parsed[1:], rows[1:], strict=True):
        assert float(got["failure_time_s"]) == row["failure_time_s"]
        assert got["outcome"] in F.OUTCOMES and got["reason"] == row["reason"]


def test_map_carries_the_unfailed_reference_run():
    rows, summary = _small_map(1)
    ref = rows[0]
    assert ref["unit"] == "none" and ref["failure_time_s"] is None
    assert sum(r["unit"] == "none" for r in rows) == 1
    # the same run flown alone, with the map's recording
    scn = SCENARIO.model_copy(update={"duration_s": 60.0})
    alone = F.fly_cases(CONFIG, scn, [F.Case(None)]).rows[0]
    assert ref == alone
    assert summary["reference"] == alone
    assert ref["outcome"] == "held" and ref["reaction"] == "continue"
    # a failed cell reads against it: a wing engine out loses more height than none
    worst = max(r["altitude_loss_m"] for r in rows if r["unit"] == "wing-engine")
    assert worst > ref["altitude_loss_m"]


def test_scenario_faults_fly_in_simulate_batches(tmp_path: Path):
    scn_file = tmp_path / "scn.toml"
    scn_file.write_text(
        '[scenario]\nname = "x"\nkind = "transition"\nmode = "helicopter"\n'
        "duration_s = 30.0\naltitude_m = 300.0\ntransition_start_s = 2.0\n"
        "accel_ref_m_s2 = 8.0\n"
        '[[scenario.faults]]\nunit = "wing-engine"\ntime_s = 5.0\ndecay_time_s = 0.0\n'
    )
    cfg, scn = load(scenario=scn_file, overrides=['model.power_limit="off"'])
    table = S.run(cfg, S.build_batch(cfg, scn)).table(0)
    after = table["time_s"] >= 5.0
    assert np.all(table["f1_max_n"][after] == 0.75 * cfg.aircraft.f1_max_n)
    assert np.all(table["f1_max_n"][~after] == cfg.aircraft.f1_max_n)
    # with the power limit on, the failed engine's power goes too: never more than
    # three engines' power gives, and its rotor's thrust limit as before
    on, scn = load(scenario=scn_file)
    powered = S.run(on, S.build_batch(on, scn)).table(0)
    assert np.all(powered["f1_max_n"][after] <= 0.75 * on.aircraft.f1_max_n)
    assert np.all(powered["f1_power_w"] <= powered["f1_power_available_w"] * (1 + 1e-9))


def test_turbulence_map_probabilities_are_repeatable_and_complete():
    scn = SCENARIO.model_copy(update={"duration_s": 40.0})
    args = (CONFIG, scn, F.Fault("wing-engine", 1.0), ["wing-engine"], [4.0, 12.0])
    first = F.turbulence_map(*args, "moderate", 2, seed=7)
    again = F.turbulence_map(*args, "moderate", 2, seed=7)
    assert first == again  # seeded: the same numbers
    assert {(c["unit"], c["policy"]) for c in first} >= {
        ("wing-engine", "continue"),
        ("none", "continue"),
    }
    for c in first:
        assert c["runs"] == 2
        assert c["p_held"] + c["p_degraded"] + c["p_lost"] == pytest.approx(1.0)


def test_auto_in_turbulence_is_its_twin_run_by_run():
    # the three policies of a cell share the turbulence (common random numbers): up to the
    # detection they fly the same; auto then latches abort or continue from the airspeed
    # that run meets, and flies on as that twin
    scn = SCENARIO.model_copy(update={"duration_s": 40.0})
    for t_fail in (4.0, 12.0):
        fault = F.Fault("wing-engine", t_fail)
        cases = [F.Case(fault, "continue"), F.Case(fault, "abort"), F.Case(fault, "auto", 20.0)]
        turb = F.Turbulence("moderate", (11, 11, 11))
        cont, abort, auto = F.fly_cases(CONFIG, scn, cases, turbulence=turb).rows
        twin = abort if auto["reaction"] == "abort" else cont
        assert auto["reaction"] == ("abort" if t_fail == 4.0 else "continue")
        for key in ("outcome", "max_altitude_deviation_m", "max_pitch_deviation_deg"):
            assert auto[key] == twin[key], key


def test_turbulence_map_flies_auto_from_the_calm_decision_point():
    scn = SCENARIO.model_copy(update={"duration_s": 40.0})
    args = (CONFIG, scn, F.Fault("wing-engine", 1.0), ["wing-engine"], [4.0, 12.0])
    cells = F.turbulence_map(*args, "moderate", 3, seed=5, decisions={"wing-engine": 20.0})
    by = {(c["failure_time_s"], c["policy"]): c for c in cells if c["unit"] == "wing-engine"}
    assert {p for _, p in by} == {"continue", "abort", "auto"}
    for c in cells:
        assert c["p_held"] + c["p_degraded"] + c["p_lost"] == pytest.approx(1.0)
    # at 4 s (about 1 m/s at detection) auto aborts in every run and is the abort twin; at
    # 12 s (about 45 m/s) it continues in every run
    assert by[4.0, "auto"]["p_abort"] == 1.0 and by[12.0, "auto"]["p_abort"] == 0.0
    assert by[4.0, "abort"]["p_abort"] == 1.0 and by[4.0, "continue"]["p_abort"] == 0.0
    for key in ("p_held", "p_degraded", "p_lost"):
        assert by[4.0, "auto"][key] == by[4.0, "abort"][key]
        assert by[12.0, "auto"][key] == by[12.0, "continue"][key]
    # the fixed policies' numbers do not change when auto is flown beside them
    fixed = F.turbulence_map(*args, "moderate", 3, seed=5)
    plain = {(c["unit"], c["failure_time_s"], c["policy"]): c for c in fixed}
    for c in cells:
        if c["policy"] != "auto":
            assert plain[c["unit"], c["failure_time_s"], c["policy"]] == c
    summary = {
        "conversion": {"start_s": 2.0, "end_s": 20.0},
        "units": {"wing-engine": {"decision_speed_m_s": 20.0}},
    }
    ts = F.turbulence_summary(cells, summary, "moderate", 3, 5)["units"]["wing-engine"]
    assert ts["min_p_held_auto"] == min(by[t, "auto"]["p_held"] for t in (4.0, 12.0))
    assert F.auto_thresholds({"units": {"a": {"decision_speed_m_s": None}}}) == {"a": 1e9}
