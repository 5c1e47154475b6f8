"""Campaign and sweep requests are validated in the library, with the CLI's very messages."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tiltcli.cli.main import app
from tiltcli.sim.campaign import Disturbance
from tiltcli.sim.requests import (
    GustRequest,
    parse_numbers,
    validate_campaign,
    validate_sweep,
)

runner = CliRunner()
NAN, INF = math.nan, math.inf


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="tiltcli", env={"COLUMNS": "200"})


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"runs": 0}, "--runs must be between 1 and 1000000 (got 0)"),
        ({"chunk_size": 0}, "--chunk-size must be within 1-1000000 (got 0)"),
        ({"workers": 0}, "--workers must be within 1-1024 (got 0)"),
        ({"gradient_m": 8.0}, "--gradient must be within 9-107 m (CS-25.341) (got 8.0)"),
        ({"gradient_m": NAN}, "--gradient must be within 9-107 m (CS-25.341) (got nan)"),
        ({"amplitude_m_s": INF}, "--amplitude must be finite and within +-100 m/s (got inf)"),
        ({"amplitude_m_s": -101.0}, "--amplitude must be finite and within +-100 m/s"),
        ({"w20_m_s": NAN}, "--w20 must be within 0-60 m/s (got nan)"),
        ({"w20_m_s": 0.0}, "--w20 must be within 0-60 m/s (got 0.0)"),
        ({"seed": -1}, "--seed must be within 0-9223372036854775807 (got -1)"),
        ({"gradients_m": (30.0, 200.0)}, "--gradients must all be within 9-107 m (CS-25.341)"),
        ({"amplitudes_m_s": (2.0, 150.0)}, "--amplitudes must all be finite and within +-100"),
        ({"turbulence": "light", "onsets_s": (5.0,)}, "do not combine with --turbulence"),
        ({"max_gust": True, "runs": 3}, "--max-gust searches a discrete gust alone"),
        ({"max_gust": True, "estimator": "ekf"}, "drop --estimator"),
        ({"estimator": "ukf", "rerun": True, "runs": 4}, "add --run-index K"),
        ({"run_index": -1}, "--run-index must be within 0-999999 (got -1)"),
        ({"turbulence": "extreme"}, "--turbulence must be light, moderate or severe"),
    ],
)
def test_gust_request_refuses(fields: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError) as info:
        GustRequest(**fields)  # type: ignore[arg-type]
    assert message in str(info.value)


def test_gust_request_accepts_the_defaults_and_a_refly() -> None:
    GustRequest()
    GustRequest(estimator="ukf", rerun=True, runs=4, run_index=2)  # a single run re-flown


def test_scenario_and_grid_checks() -> None:
    request = GustRequest(onset_s=NAN)
    with pytest.raises(ValueError, match=r"--onset must be within the run, 0-60 s \(got nan\)"):
        request.check_scenario(60.0)
    with pytest.raises(ValueError, match=r"--onsets must all be within the run, 0-60 s"):
        GustRequest(onsets_s=(5.0, 61.0)).check_scenario(60.0)
    with pytest.raises(ValueError, match=r"--run-index must be within 0-3 for this grid"):
        GustRequest(run_index=4, amplitudes_m_s=(1.0, 2.0)).check_run_index(4, True)
    GustRequest(run_index=400).check_run_index(1, False)  # Dryden run K exists for any K


def test_validate_campaign_is_the_make_spec_entry() -> None:
    dist = Disturbance(kind="discrete", amplitude_m_s=5.0, gradient_m=30.0, onset_s=8.0)
    with pytest.raises(ValueError, match=r"same deterministic gust 10 times.*--turbulence"):
        validate_campaign(dist, duration_s=60.0, n_runs=10)  # nothing random in it
    assert validate_campaign(dist, duration_s=60.0, n_runs=10, estimator="ekf").runs == 10
    with pytest.raises(ValueError, match="--gradients must all be within 9-107 m"):
        validate_campaign(dist, duration_s=60.0, gradients_m=(300.0,))
    with pytest.raises(ValueError, match="--onset must be within the run"):
        validate_campaign(Disturbance(onset_s=99.0), duration_s=60.0)
    with pytest.raises(ValueError, match="needs a severity or a W20"):
        validate_campaign(Disturbance(kind="dryden"), duration_s=60.0)
    with pytest.raises(ValueError, match="signs must each be"):
        validate_campaign(dist, duration_s=60.0, signs=(1.0, 0.5))
    validate_campaign(Disturbance(kind="dryden", severity="light"), duration_s=60.0, n_runs=5)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((0.0, 20.0, 25), "need 0 < --min <= --max and 1 <= --runs <= 10000"),
        ((2.0, INF, 25), "(got --min 2.0, --max inf, --runs 25)"),
        ((NAN, 20.0, 25), "--min nan"),
        ((5.0, 2.0, 25), "need 0 < --min <= --max"),
        ((2.0, 20.0, 0), "--runs 0"),
    ],
)
def test_sweep_request_refuses(args: tuple[float, float, int], message: str) -> None:
    with pytest.raises(ValueError) as info:
        validate_sweep(*args)
    assert message in str(info.value)


def test_parse_numbers() -> None:
    assert parse_numbers("2, 4,6", "--amplitudes") == (2.0, 4.0, 6.0)
    assert parse_numbers(None, "--amplitudes") == ()
    with pytest.raises(ValueError, match="--onsets: expected comma-separated numbers"):
        parse_numbers("1,x", "--onsets")
    with pytest.raises(ValueError, match="--onsets: expected finite comma-separated numbers"):
        parse_numbers("1,nan", "--onsets")


@pytest.mark.parametrize(
    ("args", "request_fields"),
    [
        (["--runs", "0"], {"runs": 0}),
        (["--amplitude", "nan"], {"amplitude_m_s": NAN}),
        (["--gradient", "inf"], {"gradient_m": INF}),
        (["--amplitudes", "2,400"], {"amplitudes_m_s": (2.0, 400.0)}),
        (["--max-gust", "--runs", "3"], {"max_gust": True, "runs": 3}),
    ],
)
def test_cli_prints_the_library_message(
    tmp_path: Path, args: list[str], request_fields: dict[str, object]
) -> None:
    with pytest.raises(ValueError) as info:
        GustRequest(**request_fields)  # type: ignore[arg-type]
    res = invoke("gust", "--out", str(tmp_path / "never"), *args)
    assert res.exit_code == 2
    assert res.stderr.strip() == f"error: {info.value}"
    assert list(tmp_path.iterdir()) == []


def test_cli_refuses_onsets_outside_the_run_and_infinite_sweeps(tmp_path: Path) -> None:
    res = invoke("gust", "--onsets", "5,500", "--out", str(tmp_path / "g"))
    assert res.exit_code == 2 and "--onsets must all be within the run" in res.stderr
    res = invoke("gust", "--onset", "nan", "--out", str(tmp_path / "g"))
    assert res.exit_code == 2 and "--onset must be within the run" in res.stderr
    res = invoke("sweep", "tilt-rate", "--max", "inf", "--out", str(tmp_path / "s"))
    assert res.exit_code == 2 and res.stderr.startswith("error: need 0 < --min <= --max")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("given", "message"),
    [
        ({"turbulence", "amplitude"}, "--turbulence and --amplitude contradict each other"),
        ({"w20", "onset"}, "--w20 and --onset contradict each other"),
        ({"turbulence", "w20"}, "--turbulence and --w20 contradict each other"),
        ({"amplitude", "amplitudes"}, "--amplitude and --amplitudes contradict each other"),
        ({"max_gust", "amplitude"}, "--max-gust and --amplitude contradict each other"),
        ({"amplitude", "design_gust"}, "--amplitude and --design-gust contradict each other"),
    ],
)
def test_conflicting_options_are_refused_naming_both(given: set[str], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        GustRequest(
            turbulence="moderate" if "turbulence" in given else None, given=frozenset(given)
        )


def test_a_monte_carlo_of_nothing_random_is_refused() -> None:
    with pytest.raises(ValueError, match=r"--runs 2000 would fly the same deterministic gust"):
        GustRequest(runs=2000, seed=1)
    GustRequest(runs=2000, turbulence="light")
    GustRequest(runs=3, w20_m_s=10.0)
    GustRequest(runs=3, estimator="ukf")
