"""Start-up: the trim cache (same values as a solve, keyed on what a trim depends on,
robust to a corrupt file), and commands that import only what they use."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tiltcli._runtime.state import clear_memos
from tiltcli.config import load
from tiltcli.physics import trim as TR


@pytest.fixture
def trim_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty on-disk trim cache and an empty in-process memo."""
    directory = tmp_path / "tiltcli-trims"
    monkeypatch.setattr(TR, "side_cache_dir", lambda kind: directory)
    clear_memos()
    return directory


@pytest.fixture(scope="module")
def config():
    return load()[0]


def _no_solver(monkeypatch: pytest.MonkeyPatch) -> None:
    def fail(*args, **kwargs):
        raise AssertionError("solved although cached")

    for name in ("_trim_level", "_trim_hover", "_zero_pitch", "_trim_free_tilt"):
        monkeypatch.setattr(TR, name, fail)


def test_cached_trims_equal_solved_ones(trim_cache: Path, config, monkeypatch):
    solved_v = TR.zero_pitch_trim_speed(config, 300.0)
    solved_level = TR.trim_level(config, solved_v, 300.0)
    solved_hover = TR.trim_hover(config, 300.0)
    assert len(list(trim_cache.glob("*.json"))) == 3
    clear_memos()  # a new process: only the disk
    _no_solver(monkeypatch)
    v = TR.zero_pitch_trim_speed(config, 300.0)
    level = TR.trim_level(config, solved_v, 300.0)
    hover = TR.trim_hover(config, 300.0)
    assert abs(v - solved_v) <= 1e-12 * abs(solved_v)
    for got, want in ((level, solved_level), (hover, solved_hover)):
        np.testing.assert_allclose(got.state, want.state, rtol=1e-12, atol=1e-12)
        for name in ("f1_n", "f2_n", "residual"):
            assert abs(getattr(got, name) - getattr(want, name)) <= 1e-12 * max(
                1.0, abs(getattr(want, name))
            )


def test_free_tilt_trims_and_their_failures_are_cached(trim_cache: Path, config, monkeypatch):
    solved = TR.trim_free_tilt(config, 40.0, 0.0, 2.0)
    with pytest.raises(TR.TrimError) as failed:
        TR.trim_free_tilt(config, 400.0, 0.0, 2.0)  # far past the power limit: no trim
    clear_memos()
    _no_solver(monkeypatch)
    again = TR.trim_free_tilt(config, 40.0, 0.0, 2.0)
    np.testing.assert_array_equal(again.state, solved.state)
    with pytest.raises(TR.TrimError) as cached_failure:
        TR.trim_free_tilt(config, 400.0, 0.0, 2.0)
    assert str(cached_failure.value) == str(failed.value)


def test_a_changed_config_or_argument_misses_the_cache(trim_cache: Path, config, monkeypatch):
    TR.trim_level(config, 80.0, 300.0)
    heavier = load(overrides=["aircraft.mass_kg=12500.0"])[0]
    calls: list[tuple] = []
    solve = TR._trim_level

    def counting(*args):
        calls.append(args[1:])
        return solve(*args)

    monkeypatch.setattr(TR, "_trim_level", counting)
    TR.trim_level(config, 80.0, 300.0)
    assert calls == []  # same config and arguments: a hit
    tr = TR.trim_level(heavier, 80.0, 300.0)
    TR.trim_level(config, 80.0, 400.0)
    TR.trim_level(config, 80.0, 300.0, tilt_deg=1.0)
    assert calls == [(80.0, 300.0, 0.0), (80.0, 400.0, 0.0), (80.0, 300.0, 1.0)]
    assert tr.f1_n + tr.f2_n > 0 and len(list(trim_cache.glob("*.json"))) == 4
    assert TR.cache_key("level", config, (80.0, 300.0, 0.0)) != TR.cache_key(
        "level", heavier, (80.0, 300.0, 0.0)
    )


@pytest.mark.parametrize(
    "content",
    ["", "{not json", '{"key": "other", "value": {"value": 1.0}}', '{"key": "KEY", "value": {}}'],
)
def test_a_corrupt_or_foreign_cache_file_is_solved_again(
    trim_cache: Path, config, monkeypatch, content: str
):
    solved = TR.trim_hover(config, 300.0)
    (path,) = trim_cache.glob("*.json")
    path.write_text(content.replace("KEY", path.stem))
    clear_memos()
    again = TR.trim_hover(config, 300.0)
    np.testing.assert_array_equal(again.state, solved.state)
    assert again.f1_n == solved.f1_n
    assert json.loads(path.read_text())["key"] == path.stem  # rewritten whole
    assert [p.name for p in trim_cache.iterdir()] == [path.name]  # no temporary left


def test_an_unwritable_cache_still_solves(tmp_path: Path, config, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setattr(TR, "side_cache_dir", lambda kind: blocker / "trims")
    clear_memos()
    assert TR.trim_hover(config, 300.0).f1_n > 0


def _imports(args: list[str], tmp_path: Path) -> set[str]:
    """Modules a fresh ``python -X importtime -m tiltcli ARGS`` imports."""
    env = dict(os.environ)
    argv = [sys.executable, "-X", "importtime", "-m", "tiltcli", *args]
    proc = subprocess.run(argv, capture_output=True, text=True, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return {
        line.split("|")[-1].strip()
        for line in proc.stderr.splitlines()
        if line.startswith("import time:")
    }


def test_simulate_with_cached_trims_does_not_import_scipy_optimize(tmp_path: Path):
    first = [*("simulate", "transition", "--quiet", "--out"), str(tmp_path / "a")]
    _imports(first, tmp_path)  # fills the trim cache (and the compile cache)
    again = _imports([*first[:-1], str(tmp_path / "b")], tmp_path)
    assert "tiltcli.sim.engine" in again
    assert "scipy.optimize" not in again


@pytest.mark.parametrize("args", [["--help"], ["config", "show"], ["report", "--help"]])
def test_commands_that_do_not_fly_do_not_import_numba(tmp_path: Path, args: list[str]):
    modules = _imports(args, tmp_path)
    assert "typer" in modules
    assert not {"numba", "scipy", "matplotlib"} & modules


def test_timeseries_csv_bytes_equal_formatting_each_value():
    """The row-at-a-time formatting writes what formatting each value with ``%.10g``
    writes, including NaN, infinities, -0.0, integers and extreme magnitudes."""
    from tiltcli.outputs.formats import NUMERIC_NAMES, timeseries_csv

    rng = np.random.default_rng(16)
    special = np.array([np.nan, np.inf, -np.inf, -0.0, 0.0, 1.0, 123456789012.0, 1e-300, 5e-324])
    tables = []
    for n in (7, 3):
        tb = {c: rng.normal(size=n) * 10.0 ** rng.integers(-12, 12, size=n) for c in NUMERIC_NAMES}
        tb[NUMERIC_NAMES[1]][: min(n, special.size)] = special[:n]
        tb[NUMERIC_NAMES[2]] = np.arange(n)  # integers
        tb["est_altitude_m"] = rng.normal(size=n)
        tb["mode"] = np.array(["helicopter", "conversion", "aeroplane"] * 3)[:n]
        tables.append(tb)
    cols = [*NUMERIC_NAMES, "est_altitude_m"]
    lines = [",".join(["run", *cols, "mode"])]
    for k, tb in enumerate(tables):
        for i in range(len(tb["mode"])):
            values = [format(float(tb[c][i]), ".10g") for c in cols]
            cells = [str(k), *values, str(tb["mode"][i])]
            lines.append(",".join(cells))
    assert timeseries_csv(tables, extra=["est_altitude_m"]) == "\n".join(lines) + "\n"
