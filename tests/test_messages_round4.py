"""Issues 31 and 32, round four: the findings left from round three, each with the input
that showed it.

- a settling time on a run cut short is no settling time (the claim does not pass);
- a campaign's verdict is one count of failing runs with its reasons;
- an unknown key names itself in full and the key it probably meant ("did you mean");
- a partial config file without ``extends`` says so in one line, not one per missing key;
- a hopeless trim (mass 1e-300) prints no numpy warnings before its error.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from tiltcli.cli.main import app
from tiltcli.config.loader import ConfigError, load
from tiltcli.sim import claims as CL
from tiltcli.sim.metrics import CONFIRM_FRACTION, step_metrics

runner = CliRunner()


def _second_order(t: np.ndarray, zeta: float = 0.3, wn: float = 0.5) -> np.ndarray:
    """Unit step response of wn^2 / (s^2 + 2 zeta wn s + wn^2), written out."""
    wd = wn * np.sqrt(1 - zeta**2)
    phi = np.arccos(zeta)
    return 1 - np.exp(-zeta * wn * t) * np.sin(wd * t + phi) / np.sqrt(1 - zeta**2)


def test_a_run_cut_short_has_no_settling_time() -> None:
    """The full response settles (python-control's definition: last exit from the 2 %
    band); the same response cut just after it first enters the band, still rising to
    its overshoot, gives None, and the step claim fails instead of passing."""
    control = pytest.importorskip("control")
    t = np.arange(0.0, 60.0, 0.01)
    y = _second_order(t)
    full = step_metrics(t, y, 0.0, 1.0, 0.0)
    info = control.step_info(y, t, SettlingTimeThreshold=0.02)
    assert full["settling_time_s"] == pytest.approx(info["SettlingTime"], abs=0.011)
    first_inside = t[np.argmax(np.abs(y - 1) <= 0.02)]  # on the way up, before the peak
    cut = t <= first_inside + 0.5
    short = step_metrics(t[cut], y[cut], 0.0, 1.0, 0.0)
    assert short["settling_time_s"] is None
    claim = CL.STEP_CLAIMS[0]
    verdict = CL.check_claims({"altitude": short}, (claim,))[0]
    assert verdict["pass"] is False
    # and one that stays inside long enough is kept: a quarter of the settling time after
    settled = full["settling_time_s"]
    assert settled is not None
    keep = t <= settled * (1 + CONFIRM_FRACTION) + 0.05
    assert step_metrics(t[keep], y[keep], 0.0, 1.0, 0.0)["settling_time_s"] == settled


def test_campaign_verdict_is_one_count_with_reasons() -> None:
    ok = {"status": "ok", "max_altitude_deviation_m": 1.0, "peak_f1_ratio": 0.9}
    ok |= {"peak_f2_ratio": 0.9, "f1_saturated_s": 0.0}
    rows = [dict(ok) for _ in range(4)]
    rows[0]["max_altitude_deviation_m"] = 12.0  # outside
    rows[1]["f1_saturated_s"] = 0.5  # held
    code, line = CL.campaign_verdict(rows)
    assert code == 1
    assert line.startswith(f"{sum(not CL.run_holds(r) for r in rows)} of 4 run(s) fail: ")
    assert "1 outside limits" in line and "1 within them but held" in line


@pytest.mark.parametrize(
    ("overrides", "words"),
    [
        (["scenario.speed_m_s=100"], ["--set scenario.speed_m_s:", "did you mean"]),
        (["aircraft.mas_kg=1"], ["--set aircraft.mas_kg:", "did you mean 'mass_kg'?"]),
        (["aircraft.wingg.span_m=1"], ["aircraft.wingg is not a table", "did you mean 'wing'?"]),
    ],
)
def test_unknown_set_keys_name_themselves_and_a_near_key(
    overrides: list[str], words: list[str]
) -> None:
    with pytest.raises(ConfigError) as err:
        load(None, "transition", overrides)
    (line,) = err.value.lines
    assert all(w in line for w in words), line


def test_a_partial_config_file_says_so_once(tmp_path: Path) -> None:
    path = tmp_path / "mine.toml"
    path.write_text("[aircraft]\nmas_kg = 1\n", encoding="utf-8")
    res = runner.invoke(app, ["simulate", "transition", "--config", str(path)])
    assert res.exit_code == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 2, res.stderr
    assert "aircraft.mas_kg: unknown key (got 1); did you mean 'mass_kg'?" in lines[0]
    assert "required keys missing" in lines[1] and 'extends = "kirst-wang-12t"' in lines[1]
    assert not (tmp_path / "runs").exists()


def test_a_hopeless_trim_prints_no_numpy_warnings() -> None:
    res = runner.invoke(app, ["simulate", "transition", "--set", "aircraft.mass_kg=1e-300"])
    assert res.exit_code == 2
    assert "RuntimeWarning" not in res.stderr, res.stderr
    assert [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]


def _one_error(res: object, *words: str) -> None:
    """A clean refusal: exit 2, one ``error:`` line holding ``words``, no traceback."""
    assert res.exit_code == 2, res.output  # type: ignore[attr-defined]
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]  # type: ignore[attr-defined]
    assert len(lines) == 1 and lines[0].startswith("error:"), lines
    assert all(w in lines[0] for w in words), lines[0]


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--decision-speed", "-3", "--policy", "auto"], ["--decision-speed", "(got -3)"]),
        (["--decision-speed", "30"], ["--decision-speed is the auto policy's"]),
        (["--altimeter-step", "1e6"], ["--altimeter-step", "10000 m", "(got 1e+06)"]),
    ],
)
def test_fault_refuses_numbers_it_cannot_fly(
    args: list[str], words: list[str], tmp_path: Path
) -> None:
    out = tmp_path / "f"
    res = runner.invoke(
        app, ["fault", "--unit", "altimeter", "--at", "5", *args, "--out", str(out)]
    )
    _one_error(res, *words)
    assert not out.exists()


def test_model_paper_and_a_set_of_its_keys_are_refused() -> None:
    res = runner.invoke(
        app, ["simulate", "transition", "--model", "paper", "--set", "model.lever_arms=exact"]
    )
    _one_error(res, "--model paper sets model.lever_arms", "leave out --set model.lever_arms")


def test_report_refuses_a_corridor_file_tiltcli_did_not_write(tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert runner.invoke(app, ["simulate", "transition", "--out", str(run), "-q"]).exit_code == 0
    other = tmp_path / "other.json"
    other.write_text('{"a": 1}', encoding="utf-8")
    res = runner.invoke(app, ["report", str(run), "--corridor", str(other)])
    _one_error(res, "other.json is not a corridor.json", "speed_m_s")
    assert not (run / "report.html").exists()


def test_an_ascii_terminal_gets_escapes_not_a_traceback(tmp_path: Path) -> None:
    """PYTHONIOENCODING=ascii and a non-ASCII aircraft name: exit 0, the name escaped."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "PYTHONIOENCODING": "ascii", "COLUMNS": "100"}
    cmd = [sys.executable, "-m", "tiltcli", "simulate", "transition", "--out", str(tmp_path / "u")]
    cmd += ["--set", 'aircraft.name="Tiltrötor"']
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "Tiltr\\xf6tor" in proc.stdout and "Traceback" not in proc.stderr


def test_api_overrides_as_one_string_is_one_clear_type_error() -> None:
    import tiltcli

    with pytest.raises(
        TypeError, match=r"overrides must be a list .* give \['aircraft.mass_kg=1'\]"
    ):
        tiltcli.load_config(overrides="aircraft.mass_kg=1")


@pytest.mark.parametrize(
    "args",
    [
        ["fault", "--map", "--seed", "3"],
        ["fault", "--map", "--runs", "5"],
        ["fault", "--unit", "tail-engine", "--at", "9", "--seed", "1"],
    ],
)
def test_fault_refuses_a_seed_or_runs_without_turbulence(tmp_path: Path, args: list[str]):
    """A calm fault run flies nothing random: a --seed or --runs given without --map
    --turbulence would be silently ignored. One line, exit 2, nothing written, before
    anything is flown."""
    out = tmp_path / "run"
    res = runner.invoke(app, [*args, "--out", str(out)])
    lines = res.stderr.strip().splitlines()
    assert res.exit_code == 2 and len(lines) == 1, res.stderr
    assert "--turbulence" in lines[0] and "nothing random" in lines[0]
    assert not out.exists()


def test_fault_map_turbulence_refuses_a_bad_seed_before_flying(monkeypatch: pytest.MonkeyPatch):
    """The replicates' --seed is checked before the calm map is flown (it waited 20 s for
    the map, then refused): the map is never called."""
    from tiltcli.sim import faults as F

    def never(*args: object, **kw: object) -> None:
        raise AssertionError("the calm map was flown before the seed was checked")

    monkeypatch.setattr(F, "run_map", never)
    res = runner.invoke(app, ["fault", "--map", "--turbulence", "light", "-n", "2", "--seed", "-1"])
    assert res.exit_code == 2 and "--seed must be within" in res.stderr, res.stderr
