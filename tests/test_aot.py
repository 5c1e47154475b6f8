"""The ahead-of-time engine (tiltcli.sim.aot) and numba deferred until it is needed
(tiltcli._runtime.jit): the same flights, bit for bit, without numba's start-up."""

from __future__ import annotations

import inspect
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tiltcli._runtime import aot_build, jit
from tiltcli._runtime import cache as _numba_cache
from tiltcli._runtime import exports as X
from tiltcli.config import load
from tiltcli.controllers.law import Command, ScheduleArrays
from tiltcli.sim import aot
from tiltcli.sim import campaign as C
from tiltcli.sim import faults as F
from tiltcli.sim import scenarios as S
from tiltcli.sim.step import BatchInputs, Recording
from tiltcli.sim.summary import CorridorArrays


@pytest.fixture(scope="module")
def engine():
    """The ahead-of-time engine of these sources (built here on a fresh cache)."""
    module = aot.engine()
    if module is None:
        path = _numba_cache.aot_path()
        note = _numba_cache.aot_failure_note(path) if path is not None else None
        reason = note.read_text() if note is not None and note.exists() else "no cache dir"
        pytest.fail(f"the ahead-of-time engine was not built: {reason}")
    return module


def _both(config, batch, corridor=None):
    """``batch`` flown by the ahead-of-time engine and by numba's JIT engine."""
    inputs = batch.inputs()
    schedule = S.law_schedule(config, batch)
    from tiltcli.sim import summary as SM
    from tiltcli.sim.engine import run_batch

    corr = SM.corridor_arrays(corridor)
    recordings = []
    for fly in ("aot", "jit"):
        rec = S.new_recording(batch)
        if fly == "aot":
            aot.engine().fly_batch(*inputs, *schedule, *corr, *rec[:4], rec.n_steps, 1)
        else:
            run_batch(inputs, schedule, corr, rec)
        recordings.append(rec)
    return recordings


def _identical(a: Recording, b: Recording) -> None:
    for name in ("out", "status", "t_stop", "summary"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape
        assert np.array_equal(x, y, equal_nan=True), f"{name} differs"


@pytest.mark.parametrize(
    ("scenario", "sets"),
    [
        ("transition", []),
        ("transition", ['scenario.direction="back"']),
        ("helicopter", []),
        ("fixed-wing", []),
    ],
)
def test_the_paper_flights_are_bit_identical_to_the_jit_engine(engine, scenario, sets):
    config, sc = load(None, scenario, sets)
    batch = S.build_batch(config, sc)
    flown = _both(config, batch)
    _identical(*flown)
    assert np.isfinite(flown[0].out[0, -1, :3]).all()  # a flight, not an empty table


@pytest.mark.parametrize(
    "disturbance",
    [
        C.Disturbance(kind="discrete", amplitude_m_s=8.0, onset_s=6.0),
        C.Disturbance(kind="dryden", severity="severe"),
    ],
)
def test_gusts_turbulence_and_the_corridor_check_are_bit_identical(engine, disturbance):
    config, scenario = load(None, "transition", [])
    grid = {"amplitudes_m_s": [4.0, 8.0, -6.0]} if disturbance.kind == "discrete" else {}
    runs = 1 if grid else 3  # a grid: one run per amplitude
    spec = C.make_spec(config, scenario, disturbance, seed=7, n_runs=runs, **grid)
    camp = C.prepare(spec)
    import dataclasses

    idx = np.arange(3)
    batch = dataclasses.replace(camp.base, x0=np.repeat(camp.base.x0[:1], 3, axis=0))
    batch.labels = [f"run {i}" for i in idx]
    C.disturb(camp.spec, batch, camp.config, idx)
    assert camp.limits is not None
    flown = _both(camp.config, batch, camp.limits)
    _identical(*flown)
    assert not np.array_equal(flown[0].out[0], flown[0].out[1])  # the runs differ


def test_an_engine_failure_and_its_abort_are_bit_identical(engine):
    config, scenario = load(None, "transition", [])
    fault = F.Fault("wing-engine", 6.0)
    cases = [F.Case(fault, "continue"), F.Case(fault, "abort"), F.Case(None, "continue")]
    batch = F.fault_batch(config, scenario, cases)
    _identical(*_both(config, batch))


@pytest.mark.parametrize(
    ("scenario", "sets", "diverges"),
    [("transition", [], False), ("helicopter", ["divergence.pitch_limit_deg=3"], True)],
)
def test_a_run_flown_in_parts_is_the_run_flown_in_one_call(
    engine, monkeypatch, scenario, sets, diverges
):
    """A long run is flown PART_STEPS samples at a time (signals handled between the
    calls, issue 31): the same recording bit for bit, a run that stops included."""
    config, sc = load(None, scenario, sets)
    batch = S.build_batch(config, sc)
    schedule = S.law_schedule(config, batch)
    from tiltcli.sim import summary as SM

    corr = SM.corridor_arrays(None)
    whole, parts = S.new_recording(batch), S.new_recording(batch)
    engine.fly_batch(*batch.inputs(), *schedule, *corr, *whole[:4], whole.n_steps, 1)
    calls: list[int] = []
    real = aot.fly_steps
    monkeypatch.setattr(aot, "PART_STEPS", 997)  # a prime: parts end anywhere
    monkeypatch.setattr(aot, "fly_steps", lambda *a: calls.append(a[1]) or real(*a))
    aot.fly(batch.inputs(), schedule, corr, parts)
    _identical(whole, parts)
    assert bool((whole.status != 0).any()) == diverges
    if not diverges:  # one call per part; a run that stops makes no more calls
        assert len(calls) == whole.n_steps // 997 + 1
    assert len(calls) > 3 and calls[:3] == [0, 997, 1994]


def test_small_batches_fly_ahead_of_time_and_large_ones_on_the_jit(engine, monkeypatch):

    config, scenario = load(None, "transition", [])
    asked: list[bool] = []
    monkeypatch.setattr(jit, "aot_module", lambda build=True: asked.append(build) or engine)
    S.run(config, S.build_batch(config, scenario))
    assert asked == [not jit.active()]  # numba imported already: no build asked for
    asked.clear()
    S.run(config, S.transition_batch(config, scenario, n_runs=aot.MAX_RUNS + 1))
    assert asked == []
    monkeypatch.undo()
    monkeypatch.setenv("TILTCLI_AOT", "0")
    assert aot.engine() is None  # switched off: the JIT flies


def test_the_flat_entry_point_takes_the_named_tuples_fields_in_order():
    params = list(inspect.signature(aot.fly_batch).parameters)
    expected = [
        *BatchInputs._fields,
        *(f"schedule_{f}" if f in ("speed", "tilt") else f for f in ScheduleArrays._fields),
        *(f"corridor_{f}" for f in CorridorArrays._fields),
        *Recording._fields,
    ]
    assert params == expected
    assert len(X.flat_kinds(aot.FLY_BATCH)) == len(expected)


def _layouts(kinds):
    for kind in kinds:
        if isinstance(kind, tuple):
            yield kind
            yield from _layouts(kind[1:])


def test_every_named_tuple_layout_is_the_named_tuple_s_and_fits_what_is_passed():
    """Each layout names its class and one kind per field; the objects a batch, a run
    state and a command really are fit them (what the exports are called with)."""
    import importlib

    from tiltcli.sim import step

    layouts = {k[0]: k for kinds, _ in X.EXPORTS.values() for k in _layouts(kinds)}
    layouts.update({k[0]: k for k in aot.FLY_BATCH})
    for name, layout in layouts.items():
        module, cls = name.split(":")
        assert len(getattr(importlib.import_module(module), cls)._fields) == len(layout) - 1
    config, scenario = load(None, "transition", [])
    batch = S.build_batch(config, scenario)
    rec = S.new_recording(batch)
    real = {
        X.BATCH_INPUTS: batch.inputs(),
        X.SCHEDULE: S.law_schedule(config, batch),
        X.CORRIDOR: CorridorArrays(*[np.zeros(0)] * 3),
        X.RECORDING: rec,
        X.RUN_STATE: step.new_run_state(),
        X.COMMAND: Command(300.0, 0.0, 0.0, 1.0, 1.0, 1.0e5, 1.0e5),
    }
    for layout, obj in real.items():
        assert jit.flatten((obj,), (layout,)) is not None, layout[0]
    assert jit.flatten((rec,), (X.BATCH_INPUTS,)) is None  # and a wrong one does not


def test_a_failed_build_is_noted_and_the_jit_flies(tmp_path, monkeypatch, capsys):
    """No C compiler (here: the build raises): the reason is kept and said once on stderr,
    nothing is retried, and the flight is the JIT engine's."""
    target = tmp_path / "tiltcli_engine_test.so"
    monkeypatch.setattr(_numba_cache, "aot_path", lambda: target)

    def broken(path: Path, activate: object) -> None:
        raise OSError("no C compiler here")

    monkeypatch.setattr(aot_build, "build", broken)
    jit.forget_aot()
    try:
        assert aot.engine() is None
        note = _numba_cache.aot_failure_note(target)
        assert "no C compiler here" in note.read_text()
        said = capsys.readouterr().err.splitlines()
        assert len(said) == 1 and "no C compiler here" in said[0] and str(note) in said[0]
        monkeypatch.setattr(aot_build, "build", lambda p, a: pytest.fail("build retried"))
        jit.forget_aot()
        assert aot.engine() is None
        assert capsys.readouterr().err == ""  # said once, not on every run
        config, scenario = load(None, "transition", [])
        result = S.run(config, S.build_batch(config, scenario))
        assert result.ok(0)
    finally:
        jit.forget_aot()


def _python(code: str, tmp_path: Path, **env_vars: str) -> str:
    env = {**os.environ, **env_vars}
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_importing_tiltcli_and_flying_a_cached_single_flight_never_imports_numba(engine, tmp_path):
    code = (
        "import sys\n"
        "from tiltcli.config import load\n"
        "from tiltcli.sim import flight\n"
        "print('numba' in sys.modules)\n"
        "c, s = load(None, 'transition', [])\n"
        "f = flight.fly(c, s)\n"
        "print('numba' in sys.modules, f.metrics['status'])\n"
    )
    out = _python(code, tmp_path).split("\n")
    assert out[0] == "False"
    assert out[1] == "False ok"


def test_a_deferred_function_becomes_its_dispatcher_everywhere_on_first_call(tmp_path):
    """(Without the ahead-of-time exports, which would answer the call without numba.)"""
    code = (
        "import sys\n"
        "from tiltcli.physics import atmosphere, aero\n"
        "from tiltcli._runtime import jit\n"
        "before = type(atmosphere.density_scalar).__name__\n"
        "rho = atmosphere.density_scalar(0.0)\n"
        "after = type(atmosphere.density_scalar).__name__\n"
        "print(before, after, 'numba' in sys.modules, jit.active(), round(rho, 4))\n"
        "print(type(aero.aero_forces).__name__)\n"
    )
    out = _python(code, tmp_path, TILTCLI_AOT="0").split("\n")
    assert out[0] == "Deferred CPUDispatcher True True 1.225"  # ISA sea level, kg/m^3
    assert out[1] == "CPUDispatcher"


def test_the_scalar_exports_return_what_numba_s_dispatchers_return(engine):
    from tiltcli.physics import aero, atmosphere, params

    jit.activate()  # the module globals are dispatchers from here on
    config, _ = load(None, "transition", [])
    p = params.pack(config)
    rng = np.random.default_rng(3)
    for _ in range(200):
        theta, q, u, w = rng.normal([0.0, 0.0, 40.0, 0.0], [0.3, 0.2, 30.0, 8.0])
        altitude = float(rng.uniform(-100.0, 6000.0))
        args = (float(theta), float(q), float(u), float(w), altitude)
        assert engine.aero_forces(*args, p) == aero.aero_forces(*args, p)
        assert engine.density_scalar(altitude) == atmosphere.density_scalar(altitude)
        coefficients = (float(theta) * 3, 0.2, 5.5, 0.25, 40.0, 0.02, 0.8, 9.0)
        got = engine.lift_drag_coefficients(*coefficients)
        assert got == aero.lift_drag_coefficients(*coefficients)


@pytest.mark.parametrize(
    ("command", "files"),
    [
        (["corridor"], ["corridor.json"]),
        (["tune-check"], ["tune-check.json"]),
        (["linearise", "--speed-m-s", "30", "--tilt-deg", "70"], ["linear-model.json"]),
        (["simulate", "helicopter"], ["timeseries.csv", "metrics.json"]),
    ],
)
def test_a_cached_command_is_the_same_without_numba(engine, tmp_path, command, files):
    """Every compiled function these commands call from Python is answered by the
    ahead-of-time extension (numba never imported), with the bytes numba's JIT writes."""
    code = (
        "import sys\n"
        "from tiltcli.cli.main import main\n"
        "sys.argv = ['tiltcli', *sys.argv[2:], '-q', '-o', sys.argv[1]]\n"
        "try:\n"
        "    main()\n"
        "except SystemExit as exc:\n"
        "    assert exc.code in (None, 0, 1), exc.code\n"
        "print('numba' in sys.modules)\n"
    )
    outputs = {}
    for run, aot_on in (("warm", "1"), ("aot", "1"), ("jit", "0")):  # warm: the trims
        out_dir = tmp_path / run
        env = {**os.environ, "TILTCLI_AOT": aot_on}
        done = subprocess.run(
            [sys.executable, "-c", code, str(out_dir), *command],
            capture_output=True,
            text=True,
            env=env,
            cwd=tmp_path,
        )
        assert done.returncode == 0, done.stderr
        outputs[run] = (done.stdout.split()[-1], [(out_dir / f).read_bytes() for f in files])
    assert outputs["aot"][0] == "False"  # flown ahead of time: numba never imported
    assert outputs["jit"][0] == "True"
    assert outputs["aot"][1] == outputs["jit"][1]


def test_the_build_leaves_nothing_in_the_temporary_directory(tmp_path, monkeypatch):
    """pycc's compiler probe leaves a directory behind in the system's temporary
    directory (numba 0.68); a build keeps everything pycc makes in its own directory,
    removed after. (A stand-in compiler that leaks the same way; the real build is the
    module fixture's.)"""
    import tempfile
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pycc's pending deprecation
        import numba.pycc

    system_tmp = tmp_path / "system-tmp"
    system_tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(system_tmp))

    class LeakyCC:
        def __init__(self, name: str) -> None:
            tempfile.mkdtemp()  # the compiler probe, never removed
            self.output_file = name + ".so"
            self.output_dir = ""

        def export(self, name, signature):
            return lambda fn: fn

        def compile(self) -> None:
            tempfile.mkdtemp()
            (Path(self.output_dir) / self.output_file).write_bytes(b"not really")

    monkeypatch.setattr(numba.pycc, "CC", LeakyCC)
    target = tmp_path / "cache" / "tiltcli_engine_x.so"
    aot_build.build(target, jit.activate)
    assert target.read_bytes() == b"not really"
    assert list(system_tmp.iterdir()) == []
    assert [p.name for p in target.parent.iterdir()] == [target.name]


def test_the_compile_notice_asks_for_the_engine_the_command_flies(tmp_path, monkeypatch):
    """A single flight (and corridor, tune-check, linearise) needs the ahead-of-time
    engine; a campaign of more than 8 runs, a sweep and the fault map need numba's JIT
    one. The notice is shown when that one is missing, and only then."""
    from tiltcli.cli.main import _flies_jit

    assert not _flies_jit("simulate", ["simulate", "transition"])
    assert not _flies_jit("tune-check", ["tune-check"])
    assert not _flies_jit("gust", ["gust", "--runs", "8"])
    assert _flies_jit("gust", ["gust", "--turbulence", "moderate", "-n", "1000"])
    assert _flies_jit("fault", ["fault", "--map"])
    assert _flies_jit("sweep", ["sweep", "tilt-rate"])

    cache = tmp_path / "numba-cache"
    cache.mkdir()
    extension = cache / "tiltcli-aot" / "tiltcli_engine_x.so"
    monkeypatch.setattr(_numba_cache, "aot_path", lambda: extension)
    monkeypatch.delenv("TILTCLI_AOT", raising=False)
    assert _numba_cache.engine_cached(cache) is False  # nothing compiled yet
    extension.parent.mkdir()
    extension.write_bytes(b"")
    assert _numba_cache.engine_cached(cache) is True
    assert _numba_cache.engine_cached(cache, jit=True) is False  # the JIT engine is not
    (cache / "engine.run_batch-43.py311.nbi").write_bytes(b"")
    assert _numba_cache.engine_cached(cache, jit=True) is True
    extension.unlink()
    _numba_cache.aot_failure_note(extension).write_text("no compiler")
    assert _numba_cache.engine_cached(cache) is True  # it cannot be built: the JIT flies
    assert _numba_cache.engine_cached(None) is None  # the user's NUMBA_CACHE_DIR
