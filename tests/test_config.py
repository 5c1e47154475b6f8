"""Configuration loading, validation, ``--set`` overrides and the TOML round trip.

Contract (tiltcli/config/loader.py): bad input never gives a traceback; every problem
becomes a ConfigError whose ``lines`` hold one line per problem naming the key and the
offending value. Override values are parsed as TOML literals, never evaluated.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltcli.config import Config, ConfigError, Scenario, config_hash, load, to_toml
from tiltcli.config.loader import parse_override


def _error_lines(overrides: list[str], scenario: str | None = None) -> list[str]:
    with pytest.raises(ConfigError) as info:
        load(scenario=scenario, overrides=overrides)
    assert str(info.value) == "\n".join(info.value.lines)
    return info.value.lines


# --- loading the default ----------------------------------------------------------------


def test_default_config_loads_with_paper_values():
    """The shipped aircraft: Table 1 mass, span, rotor; F1max = 2 F2max; 1.5 W total."""
    config, scenario = load()
    assert isinstance(config, Config) and scenario is None
    a = config.aircraft
    assert a.mass_kg == 12000.0 and a.wing.span_m == 26.0
    assert a.propulsion.rotor_diameter_m == 5.4
    assert a.f1_max_n == pytest.approx(2 * a.f2_max_n, rel=1e-12)
    assert a.f1_max_n + a.f2_max_n == pytest.approx(1.5 * a.weight_n, rel=1e-12)
    assert config.model.lever_arms == "exact" and config.model.angle_of_attack == "relaxed"


@pytest.mark.parametrize("name", ["helicopter", "fixed-wing", "transition", "back-transition"])
def test_shipped_scenarios_load(name):
    _, scenario = load(scenario=name)
    assert isinstance(scenario, Scenario)


# --- validation errors --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("override", "key", "value"),
    [
        ("aircraft.mass_kg='heavy'", "aircraft.mass_kg", "heavy"),  # string for a number
        ("aircraft.mass_kg=heavy", "aircraft.mass_kg", "heavy"),  # bare word -> string
        ("aircraft.mass_kg=0", "aircraft.mass_kg", "0"),
        ("aircraft.mass_kg=-5.0", "aircraft.mass_kg", "-5.0"),
        ("aircraft.tilt.max_deg=125", "aircraft.tilt.max_deg", "125"),
        ("aircraft.mass_kg=nan", "aircraft.mass_kg", "nan"),
        ("aircraft.mass_kg=inf", "aircraft.mass_kg", "inf"),
        ("aircraft.propulsion.wing_engines=4.5", "aircraft.propulsion.wing_engines", "4.5"),
        ("model.lever_arms=cubic", "model.lever_arms", "cubic"),
        # the back-conversion's altitude plan (issue 29)
        ("control.back_altitude_dip_m=nan", "control.back_altitude_dip_m", "nan"),
        ("control.back_altitude_end_m=11", "control.back_altitude_end_m", "11"),
        ("control.back_dip_speed_m_s=inf", "control.back_dip_speed_m_s", "inf"),
        ("control.back_dip_speed_m_s=1e9", "control.back_dip_speed_m_s", "1000000000.0"),
        ("control.back_end_speed_m_s=0", "control.back_end_speed_m_s", "0"),
    ],
)
def test_bad_value_gives_one_line_naming_key_and_value(override, key, value):
    """Wrong type, mass <= 0, tilt limit 125 > 120, NaN/inf, non-integer engine count,
    unknown literal: one ConfigError line, naming the dotted key and the value."""
    lines = _error_lines([override])
    assert len(lines) == 1, lines
    line = lines[0]
    assert line.startswith(key + ":"), line
    assert "(got " in line and value in line.split("(got ", 1)[1], line


def test_two_bad_values_give_two_lines():
    lines = _error_lines(["aircraft.mass_kg=-1.0", "aircraft.tilt.max_deg=125"])
    assert len(lines) == 2
    assert lines[0].startswith("aircraft.mass_kg:") and "(got -1.0)" in lines[0]
    assert lines[1].startswith("aircraft.tilt.max_deg:") and "(got 125)" in lines[1]


def test_unknown_override_keys_give_one_line_each():
    lines = _error_lines(["aircraft.bogus=1", "control.gains.helicopter.kp_q=2"])
    assert len(lines) == 2
    assert "aircraft.bogus" in lines[0] and "unknown key" in lines[0]
    assert "control.gains.helicopter.kp_q" in lines[1] and "unknown key" in lines[1]


def test_unknown_override_key_line_names_the_value():
    lines = _error_lines(["aircraft.bogus=12345"])
    assert "12345" in lines[0]


def test_unknown_key_and_bad_value_together_give_two_lines():
    lines = _error_lines(["aircraft.bogus=1", "aircraft.mass_kg=-1.0"])
    assert len(lines) == 2


def test_unknown_key_and_nan_in_a_file(tmp_path: Path):
    """The same checks for a config FILE: an unknown key and a NaN (TOML ``nan``) each give
    their own line with key and value."""
    text = load_default_text().replace("\nmass_kg = 12000.0", "\nmass_kg = nan\nbogus_key = 7", 1)
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load(config_path=path)
    lines = info.value.lines
    assert len(lines) == 2, lines
    assert any("aircraft.mass_kg" in s and "nan" in s for s in lines)
    assert any("aircraft.bogus_key" in s and "unknown key" in s and "7" in s for s in lines)


def test_cross_field_validation_names_the_table():
    """Schedule tables of unequal length, tilt min >= max: model-level checks explain."""
    lines = _error_lines(["schedule.speed_m_s=[0.0, 10.0]"])
    assert len(lines) == 1 and "schedule" in lines[0] and "differ in length" in lines[0]
    lines = _error_lines(["aircraft.tilt.min_deg=90.0"])
    assert len(lines) == 1 and "min_deg" in lines[0] and "90" in lines[0]


def test_missing_and_malformed_files(tmp_path: Path):
    """A missing file names its path; malformed TOML says so (no traceback)."""
    missing = tmp_path / "nope.toml"
    with pytest.raises(ConfigError) as info:
        load(config_path=missing)
    assert info.value.lines == [f"{missing}: file not found"]
    with pytest.raises(ConfigError) as info:
        load(scenario=str(tmp_path / "nope-scenario.toml"))
    assert "nope-scenario.toml" in info.value.lines[0]
    assert "no such file, and not a shipped scenario" in info.value.lines[0]
    broken = tmp_path / "broken.toml"
    broken.write_text("[aircraft\nmass_kg = 1\n", encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load(config_path=broken)
    assert len(info.value.lines) == 1 and "malformed TOML" in info.value.lines[0]


# --- override parsing ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("item", "path", "value"),
    [
        ("a.b=1.5", ["a", "b"], 1.5),
        ("a.b=3", ["a", "b"], 3),
        ("a.b = 3", ["a", "b"], 3),
        ("a.b=1e3", ["a", "b"], 1000.0),
        ("a.b=true", ["a", "b"], True),
        ("a.b='quoted'", ["a", "b"], "quoted"),
        ('a.b="x=y"', ["a", "b"], "x=y"),
        ("a.b=bare words", ["a", "b"], "bare words"),
        ("a.b=[1, 2.5]", ["a", "b"], [1, 2.5]),
        ("a.b=['x', 'y']", ["a", "b"], ["x", "y"]),
        ("scenario.duration_s=10", ["scenario", "duration_s"], 10),
    ],
)
def test_parse_override_reads_toml_literals(item, path, value):
    assert parse_override(item) == (path, value)


def test_parse_override_nan_is_a_float():
    path, value = parse_override("a.b=nan")
    assert path == ["a", "b"] and isinstance(value, float) and math.isnan(value)


@pytest.mark.parametrize("item", ["nokey", "=5", "a..b=1", ".a=1", "a.=1"])
def test_parse_override_rejects_malformed_items(item):
    with pytest.raises(ConfigError) as info:
        parse_override(item)
    assert len(info.value.lines) == 1 and "dotted.key=value" in info.value.lines[0]


def test_overrides_are_never_evaluated(tmp_path: Path):
    """Python in a value stays text: a string field keeps it verbatim, a number field
    rejects it, and nothing runs (the side effect file is never created)."""
    marker = tmp_path / "pwned"
    code = f"__import__('pathlib').Path({str(marker)!r}).touch()"
    config, _ = load(overrides=[f"aircraft.name={code}"])
    assert config.aircraft.name == code
    assert parse_override("a.b=__import__('os')") == (["a", "b"], "__import__('os')")
    lines = _error_lines([f"aircraft.mass_kg={code}"])
    assert len(lines) == 1 and "aircraft.mass_kg" in lines[0] and "__import__" in lines[0]
    assert not marker.exists()


def test_scenario_override():
    """``scenario.duration_s=10`` reaches the scenario, leaves the config alone; without a
    scenario it is an error line."""
    config, scenario = load(scenario="transition", overrides=["scenario.duration_s=10"])
    assert scenario.duration_s == 10.0
    assert config == load()[0]
    lines = _error_lines(["scenario.duration_s=10"])
    assert len(lines) == 1 and "no scenario" in lines[0]
    lines = _error_lines(["scenario.duration_s=-1"], scenario="transition")
    assert len(lines) == 1 and "scenario.duration_s" in lines[0] and "-1" in lines[0]


# --- round trip ------------------------------------------------------------------------


def load_default_text() -> str:
    from importlib import resources

    return (
        resources.files("tiltcli")
        .joinpath("data", "aircraft", "kirst-wang-12t.toml")
        .read_text("utf-8")
    )


def test_to_toml_round_trip_default(tmp_path: Path):
    """to_toml -> tomllib -> validate gives an equal Config; also through load(path), and
    the hash is stable; with a scenario the extra table validates as that Scenario."""
    config, scenario = load(scenario="transition")
    text = to_toml(config)
    assert Config.model_validate(tomllib.loads(text)) == config
    path = tmp_path / "resolved.toml"
    path.write_text(text, encoding="utf-8")
    assert load(config_path=path)[0] == config
    assert config_hash(load(config_path=path)[0]) == config_hash(config)
    data = tomllib.loads(to_toml(config, scenario))
    assert Scenario.model_validate(data.pop("scenario")) == scenario
    assert Config.model_validate(data) == config


@settings(max_examples=40, deadline=None)
@given(
    mass=st.floats(100.0, 1e6, allow_nan=False),
    cd0=st.floats(0.0, 0.5, allow_nan=False),
    rate=st.floats(1.0, 2000.0, allow_nan=False),
    substeps=st.integers(1, 100),
)
def test_round_trip_with_overrides(mass, cd0, rate, substeps):
    """--set values (repr of any float) survive to_toml/tomllib/validate exactly."""
    config, _ = load(
        overrides=[
            f"aircraft.mass_kg={mass!r}",
            f"aircraft.wing.cd0={cd0!r}",
            f"control.rate_hz={rate!r}",
            f"control.plant_substeps={substeps}",
        ]
    )
    assert config.aircraft.mass_kg == mass and config.aircraft.wing.cd0 == cd0
    assert config.control.rate_hz == rate and config.control.plant_substeps == substeps
    assert Config.model_validate(tomllib.loads(to_toml(config))) == config
