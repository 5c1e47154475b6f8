"""What the commands print, as a reader or a script sees it (issue 32): JSON mode names the
run directory it wrote; the top-level help does not cut command summaries; a polynomial
tune-check answers bad or marginal input in strict JSON or one line."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from tiltcli.cli.main import app

runner = CliRunner()


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="tiltcli", env={"COLUMNS": "80"})


def test_tune_check_json_names_its_run_directory(tmp_path: Path) -> None:
    res = invoke("tune-check", "--ideal-only", "-f", "json", "--out", str(tmp_path / "tc"))
    data = json.loads(res.stdout)
    assert data["run_directory"] == str(tmp_path / "tc")
    assert (tmp_path / "tc" / "tune-check.json").is_file() and data["entries"]
    plain = json.loads(invoke("tune-check", "--ideal-only", "-f", "json").stdout)
    assert isinstance(plain, list) and plain == data["entries"]  # no directory: the entries


def test_linearise_json_names_its_run_directory(tmp_path: Path) -> None:
    args = ["linearise", "--speed-m-s", "0", "--tilt-deg", "90", "-f", "json"]
    res = invoke(*args, "--out", str(tmp_path / "lin"))
    data = json.loads(res.stdout)
    assert data["run_directory"] == str(tmp_path / "lin")
    assert (tmp_path / "lin" / "linear-model.json").is_file()
    assert "run_directory" not in json.loads(invoke(*args).stdout)


def test_marginal_polynomial_json_is_strict() -> None:
    """``Infinity`` is not JSON: an infinite time constant (a pole on the axis) is null."""
    res = invoke("tune-check", "--poly", "1,0,1", "-f", "json")
    assert "Infinity" not in res.stdout
    entry = json.loads(res.stdout)[0]
    assert entry["marginal"] is True and entry["slowest_time_constant_s"] is None


def test_polynomial_that_overflows_is_one_line_exit_2() -> None:
    res = invoke("tune-check", "--poly", "1e-320,1,1")
    assert res.exit_code == 2
    assert res.stderr.strip().splitlines()[-1].startswith("error: --poly: the coefficients")


def test_top_level_help_shows_every_summary_whole() -> None:
    """The command list at 80 columns: no summary cut with an ellipsis."""
    res = invoke("--help")
    assert res.exit_code == 0
    commands = res.stdout.split("Commands")[1]
    assert "…" not in commands and "..." not in commands


def test_sweep_altitude_prints_the_ceiling_and_what_binds() -> None:
    """Issue 27 item 6: the conversion ceiling from the command line, its JSON the same
    result (tiltcli.sim.ceiling)."""
    res = invoke("sweep", "altitude", "--step", "500", "--top", "1300", "-f", "json")
    assert res.exit_code in (0, 1), res.stderr
    data = json.loads(res.stdout)
    assert data["points"][0]["altitude_m"] == 300.0
    if data["ceiling_m"] is not None:
        assert res.exit_code == 0
        held = [p["altitude_m"] for p in data["points"] if p["holds"]]
        assert data["ceiling_m"] == max(held)
        assert data["next_failure_m"] is None or data["binding"] in (
            "power",
            "thrust",
            "stall",
            "claim",
        )
    bad = invoke("sweep", "altitude", "--top", "100")
    assert bad.exit_code == 2 and "--top must be above" in bad.stderr
    for flag in ("--step", "--tolerance", "--top"):
        for value in ("nan", "inf", "-inf"):
            res = invoke("sweep", "altitude", flag, value)
            assert res.exit_code == 2, (flag, value, res.stderr)
            assert "error" in res.stderr.lower(), (flag, value)  # one line via the script
