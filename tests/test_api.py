"""The Python API (tiltcli.api, issue 17 item 1): same results as the CLI, to the byte."""

from __future__ import annotations

import doctest
import json
import math
import runpy
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import tiltcli
from tiltcli.cli.main import app
from tiltcli.config import ConfigError

pd = pytest.importorskip("pandas")
runner = CliRunner()
ROOT = Path(__file__).resolve().parents[1]


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="tiltcli", env={"COLUMNS": "200"})


def test_import_is_light():
    """``import tiltcli`` and ``tiltcli.load_config`` import no numba, scipy, pandas,
    python-control or matplotlib (the CLI's start-up stays fast)."""
    code = (
        "import sys, tiltcli; tiltcli.load_config; tiltcli.simulate; "
        "print(','.join(m for m in ('numba', 'scipy', 'pandas', 'control', 'matplotlib') "
        "if m in sys.modules))"
    )
    env = {"PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    )
    assert out.stdout.strip() == ""
    assert set(tiltcli.API) <= set(dir(tiltcli))
    with pytest.raises(AttributeError):
        _ = tiltcli.no_such_thing


def test_doctests():
    import importlib

    from tiltcli import api
    from tiltcli.sim import linear_model

    commands = ("campaign", "config", "corridor", "export", "linearise", "simulate")
    apps = [importlib.import_module(f"tiltcli.app.{name}") for name in (*commands, "sweep", "tune")]
    for mod in (api, linear_model, *apps):
        res = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
        assert res.failed == 0, mod.__name__
        assert res.attempted > 0


SAME_BYTES = ("config.toml", "metrics.json", "timeseries.csv")


@pytest.mark.parametrize(
    ("kind", "api_kw", "cli_args"),
    [
        ("transition", {}, []),
        ("helicopter", {"model": "paper"}, ["--model", "paper"]),
        ("transition", {"direction": "back"}, ["--direction", "back"]),
        (
            "fixed-wing",
            {"estimator": "ekf", "seed": 3},
            ["--estimator", "ekf", "--sensor-seed", "3"],
        ),
    ],
)
def test_run_save_is_byte_identical_to_the_command(tmp_path, kind, api_kw, cli_args):
    """Run.save writes the files of `tiltcli simulate`: config.toml, metrics.json and
    timeseries.csv to the byte; run.json differs only in its creation time stamp."""
    run = tiltcli.simulate(kind, **api_kw)
    a = run.save(tmp_path / "api")
    res = invoke("simulate", kind, *cli_args, "--out", str(tmp_path / "cli"), "--quiet")
    assert res.exit_code in (0, 1), res.stderr  # 1: a claim of the run fails (same files)
    b = tmp_path / "cli"
    assert sorted(p.name for p in a.iterdir()) == sorted(p.name for p in b.iterdir())
    for name in SAME_BYTES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    ja, jb = (json.loads((d / "run.json").read_text()) for d in (a, b))
    for d in (ja, jb):
        d.pop("created_utc")
    assert ja == jb
    assert run.metrics == json.loads((b / "metrics.json").read_text())


def test_to_pandas_columns_dtypes_units():
    from tiltcli.sim import columns as COL

    run = tiltcli.simulate("helicopter")
    df = run.to_pandas()
    assert df.columns.tolist() == ["run", *COL.NAMES]
    assert df["run"].dtype == np.int64
    assert all(df[c].dtype == np.float64 for c in COL.NAMES if c != "mode")
    assert set(df["mode"].unique()) <= {"helicopter", "transition", "aeroplane"}
    assert df.attrs["units"]["time_s"] == "s" and df.attrs["units"]["pitch_deg"] == "deg"
    for k, tb in enumerate(run.tables):
        part = df[df["run"] == k]
        np.testing.assert_array_equal(part["time_s"].to_numpy(), tb["time_s"])
        np.testing.assert_array_equal(part["f1_n"].to_numpy(), tb["f1_n"])
    assert df.loc[df["run"] == 1, "time_s"].iloc[0] == 0.0  # each run from its start


def test_estimator_columns_follow():
    df = tiltcli.simulate("fixed-wing", estimator="ukf").to_pandas()
    cols = df.columns.tolist()
    assert cols.index("mode") < cols.index("est_altitude_m")
    assert df.attrs["units"]["est_altitude_m"] == "m"


def test_claims_and_status():
    run = tiltcli.simulate("transition")
    assert run.status == "ok" and run.ok
    assert {c["metric"] for c in run.claims} >= {"transition_time_s", "peak_f1_ratio"}
    # the API judges a run by the claims the CLI prints (the step claims too; the back
    # conversion by its own), from the one claims module
    from tiltcli.sim.claims import judge

    heli = tiltcli.simulate("helicopter")
    assert heli.claims == judge(heli.raw_metrics, "step")
    assert {c["metric"] for c in heli.claims} >= {"altitude.settling_time_s", "f1_at_zero_s"}
    back = tiltcli.simulate("transition", direction="back")
    assert back.claims == judge(back.raw_metrics, "transition", "back") != run.claims


def test_diverged_run_is_returned_not_raised():
    setup = tiltcli.load_config(
        overrides=["divergence.pitch_limit_deg=3", "scenario.duration_s=30"],
        scenario="helicopter",
    )
    run = tiltcli.simulate("helicopter", setup)
    assert run.status == "diverged" and not run.ok
    assert "pitch exceeded" in run.metrics["diverged_reason"]


@pytest.mark.parametrize(
    ("call", "exc", "msg"),
    [
        (lambda: tiltcli.simulate("hover"), ValueError, "unknown kind 'hover'"),
        (lambda: tiltcli.simulate("transition", model="x"), ValueError, "unknown model 'x'"),
        (
            lambda: tiltcli.simulate("helicopter", direction="back"),
            ValueError,
            "direction applies to the transition",
        ),
        (
            lambda: tiltcli.load_config(overrides=["aircraft.nope=1"]),
            ConfigError,
            "aircraft.nope: unknown key",
        ),
        (
            lambda: tiltcli.load_config("/no/such.toml"),
            ConfigError,
            "/no/such.toml: file not found",
        ),
        (
            lambda: tiltcli.simulate("transition", tiltcli.load_config(scenario="helicopter")),
            ValueError,
            "scenario.kind is 'step' but this command flies 'transition'",
        ),
        (
            lambda: tiltcli.corridor(altitude_m=math.nan),
            ValueError,
            r"--altitude-m must be within 0-20000 m \(got nan\)",
        ),
        (
            lambda: tiltcli.linearise(speed_m_s=50.0, tilt_deg=120.0, altitude_m=0.0),
            ValueError,
            r"--tilt-deg must be within 0-97.5 deg, the aircraft\'s tilt range \(got 120.0\)",
        ),
        (lambda: tiltcli.campaign(runs=0), ValueError, r"--runs must be between 1 and 1000000"),
        (lambda: tiltcli.sweep(count=0), ValueError, r"need 0 < --min <= --max"),
        (
            lambda: tiltcli.simulate("transition", estimator="ukf", seed=-1),
            ValueError,
            r"--sensor-seed: a seed is at least 0 \(got -1\)",
        ),
    ],
)
def test_errors_carry_the_cli_message(call, exc, msg):
    with pytest.raises(exc, match=msg):
        call()


def test_cli_prints_the_same_message():
    res = invoke("linearise", "--speed-m-s", "50", "--tilt-deg", "120")
    assert res.exit_code == 2
    assert (
        res.stderr.strip()
        == "error: --tilt-deg must be within 0-97.5 deg, the aircraft's tilt range (got 120.0)"
    )


def test_tune_check_equals_the_command():
    tc = tiltcli.tune_check()
    res = invoke("tune-check", "--format", "json")
    assert res.exit_code == tc.exit_code == 0
    from tiltcli.outputs.formats import dumps_json

    assert dumps_json(tc.entries) == res.stdout
    closed = [e for e in tc.entries if e["kind"] == "closed-loop"]
    assert all("margins" in e for e in closed if e["design_point"].get("direction") != "back")


def test_sweep_equals_the_command(tmp_path):
    res = tiltcli.sweep(rate_min_deg_s=6.0, rate_max_deg_s=12.0, count=3)
    out = invoke(
        *shlex.split("sweep tilt-rate --min 6 --max 12 --runs 3 --quiet -o"), str(tmp_path / "s")
    )
    assert out.exit_code == 0, out.stderr
    data = json.loads((tmp_path / "s" / "sweep.json").read_text())
    from tiltcli.outputs.formats import dumps_json

    rows = json.loads(dumps_json(res.rows))
    assert rows == data["rows"]
    assert len(res.to_pandas()) == 3


def test_campaign_equals_the_command(tmp_path):
    res = tiltcli.campaign(amplitudes_m_s=[2.0, 5.0], onsets_s=[6.0])
    out = invoke(
        "gust", "--amplitudes", "2,5", "--onsets", "6", "--out", str(tmp_path / "g"), "--quiet"
    )
    summary = json.loads((tmp_path / "g" / "summary.json").read_text())
    assert out.exit_code == (1 if summary["p_fails"] else 0), out.stderr
    from tiltcli.outputs.formats import dumps_json

    ours = json.loads(dumps_json(res.summary))
    assert ours["metrics"] == summary["metrics"]
    assert ours["runs"] == summary["runs"] == 2
    df = res.to_pandas()
    assert df["run"].tolist() == [0, 1]


def test_linearise_json_equals_the_command(tmp_path):
    lm = tiltcli.linearise(speed_m_s=0.0, tilt_deg=90.0, altitude_m=300.0)
    res = invoke(
        *shlex.split("linearise --speed-m-s 0 --tilt-deg 90 -f json -o"), str(tmp_path / "lm")
    )
    assert res.exit_code == 0, res.stderr
    printed = json.loads(res.stdout)
    assert printed.pop("run_directory") == str(tmp_path / "lm")  # -o written: named (issue 32)
    assert printed == json.loads(json.dumps(lm.to_dict()))
    names = sorted(p.name for p in (tmp_path / "lm").iterdir())
    assert names == [
        "config.toml",
        "linear-model.json",
        "linear-model.mat",
        "metrics.json",
        "run.json",
    ]


def test_quickstart_example_runs(capsys):
    runpy.run_path(str(ROOT / "examples" / "quickstart.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert "status: ok" in out and "smallest phase margin" in out


def test_corridor_equals_the_command(tmp_path):
    res = tiltcli.corridor(altitude_m=500.0)
    out = invoke("corridor", "--altitude-m", "500", "--out", str(tmp_path / "c"))
    assert out.exit_code == 0, out.stderr
    assert res.to_dict() == json.loads((tmp_path / "c" / "corridor.json").read_text())


def test_api_names_are_the_api():
    """``tiltcli.<name>`` (the package's lazy names) reaches exactly the API's ``__all__``."""
    from tiltcli import api
    from tiltcli._api_names import API_NAMES

    assert sorted(API_NAMES) == sorted(api.__all__)
    assert all(hasattr(api, name) for name in api.__all__)


def test_the_library_runs_without_typer_and_rich(tmp_path):
    """``import tiltcli`` and every API call work with typer and rich unimportable (the
    commands are a library, :mod:`tiltcli.app`; only the CLI needs them)."""
    code = f"""
import sys
class Refuse:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("typer", "rich", "click"):
            raise ImportError("refused: " + name)
        return None
sys.meta_path.insert(0, Refuse())
import tiltcli
run = tiltcli.simulate("helicopter")
run.save({str(tmp_path / "run")!r})
tiltcli.export({str(tmp_path / "run")!r}, "csv-per-run")
tiltcli.corridor()
tiltcli.tune_check(ideal_only=True)
tiltcli.campaign(amplitudes_m_s=[2.0])
tiltcli.sweep(rate_min_deg_s=8.0, rate_max_deg_s=8.0, count=1)
tiltcli.linearise(speed_m_s=0.0, tilt_deg=90.0, altitude_m=300.0)
tiltcli.load_config(scenario="transition")
print(sorted(m for m in sys.modules if m.split(".")[0] in ("typer", "rich", "click")))
"""
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=600, cwd=tmp_path
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "[]"
