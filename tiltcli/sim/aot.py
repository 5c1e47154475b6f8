"""The flight engine compiled ahead of time: a single flight without numba's start-up.

A cached ``tiltcli simulate transition`` spent about 0.25 s of its 0.65 s in numba
before flying: ``import numba`` (0.15-0.2 s) and loading the cached engine (0.08 s),
against 5 ms of flight. Here the same engine (:func:`tiltcli.sim.step.fly_run` and all it
calls, unchanged) is compiled once by ``numba.pycc`` into a small CPython extension in the
compile cache (:func:`tiltcli._runtime.cache.aot_path`: per source version, per CPU), which
later processes import in about 10 ms without importing numba at all
(:mod:`tiltcli._runtime.jit` defers numba until a compiled function is called from Python).

It flies the runs of a batch one after the other, so it is used for small batches
(:data:`MAX_RUNS` or fewer: single flights, the step responses, a one-run gust); larger
ones go to the parallel JIT engine, :func:`tiltcli.sim.engine.run_batch`. Both compile
the same functions for the same CPU ("host"), and fly bit-identical results (a test flies
the conversion, the back-conversion, the step responses, a gust and an engine failure both
ways and compares every recorded value).

The extension is built (by :mod:`tiltcli._runtime.aot_build`, from the export table
:mod:`tiltcli._runtime.exports`, which names this module's :func:`fly_batch` as the
engine) the first time a process that has not imported numba flies a small
batch or calls an exported function (:mod:`tiltcli._runtime.exports`) with no extension for
this source version (about 15-50 s, what numba's JIT compile took before; the
per-function numba cache is filled on the way, so the JIT engine compiles faster later).
A process that has imported numba already (a campaign, the fault map) flies its small
batches on the JIT engine rather than build it then. When it cannot be
built (no C compiler, no setuptools), the reason is kept next to it (``*.failed``), the
JIT engine flies instead, and the build is not tried again for this source version.
``TILTCLI_AOT=0`` switches it off.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

from tiltcli._runtime import cache as _numba_cache
from tiltcli._runtime import exports as X
from tiltcli._runtime import jit
from tiltcli.controllers.law import ScheduleArrays
from tiltcli.sim import engine as E
from tiltcli.sim.step import (
    OK,
    BatchInputs,
    Recording,
    finish_run,
    fly_run,
    fly_steps,
    new_run_state,
    start_run,
)
from tiltcli.sim.summary import CorridorArrays

MAX_RUNS = _numba_cache.AOT_MAX_RUNS

#: what :func:`fly_batch` takes: the batch, the law's schedule, the corridor, the recording
FLY_BATCH = X.ENGINE[1]


def fly_batch(
    x0: Any,
    params: Any,
    ref_alt: Any,
    ref_theta: Any,
    ref_speed: Any,
    conversion_dir: Any,
    conversion_start_s: Any,
    altitude_hold: Any,
    wind: Any,
    delta: Any,
    fault: Any,
    gust: Any,
    turbulence: Any,
    noise: Any,
    knot_tilt: Any,
    knot_gains: Any,
    schedule_speed: Any,
    schedule_tilt: Any,
    corridor_speed: Any,
    corridor_lo: Any,
    corridor_hi: Any,
    out: Any,
    status: Any,
    t_stop: Any,
    summary: Any,
    n_steps: int,
    record_every: int,
) -> None:
    """Every run of a batch, one after the other (:func:`tiltcli.sim.engine.run_batch`
    flattened to arrays and integers, the only arguments an exported function takes)."""
    run = BatchInputs(
        x0,
        params,
        ref_alt,
        ref_theta,
        ref_speed,
        conversion_dir,
        conversion_start_s,
        altitude_hold,
        wind,
        delta,
        fault,
        gust,
        turbulence,
        noise,
    )
    schedule = ScheduleArrays(knot_tilt, knot_gains, schedule_speed, schedule_tilt)
    corr = CorridorArrays(corridor_speed, corridor_lo, corridor_hi)
    rec = Recording(out, status, t_stop, summary, n_steps, record_every)
    for k in range(x0.shape[0]):
        fly_run(k, run, schedule, corr, new_run_state(), rec)


def engine() -> ModuleType | None:
    """The ahead-of-time engine of this source version and CPU, built first if missing
    (:func:`tiltcli._runtime.jit.aot_module`); None when switched off (``TILTCLI_AOT=0``), when
    there is no cache directory, or when it cannot be built (the reason kept in
    ``<extension>.failed``)."""
    return jit.aot_module()


PART_STEPS = 50_000
"""Samples of one engine call when a long run is flown in parts (about 0.15 s here): a
signal (Ctrl-C, SIGTERM) is handled between calls, and a compiled call cannot be stopped."""


def fly_in_parts(run: BatchInputs, schedule: Any, corr: Any, rec: Recording) -> None:
    """Each run of a small batch flown :data:`PART_STEPS` samples at a time, its state kept
    between the calls (:func:`tiltcli.sim.step.fly_steps`): the same samples as one call of
    :func:`tiltcli.sim.step.fly_run`, bit for bit (a test compares them)."""
    for k in range(run.x0.shape[0]):
        rs = new_run_state()
        start_run(k, run, rs)
        first, code, step = 0, OK, 0
        while code == OK and first <= rec.n_steps:
            last = min(first + PART_STEPS, rec.n_steps + 1)
            code, step = fly_steps(k, first, last, run, schedule, corr, rs, rec)
            first = last
        finish_run(k, step, code, run, rs, rec)


def fly(run: BatchInputs, schedule: Any, corr: Any, rec: Recording) -> None:
    """Fly a batch: small ones through the ahead-of-time engine when it is there and the
    arrays are as it was compiled for, everything else through the JIT engine."""
    if run.x0.shape[0] <= MAX_RUNS and rec.n_steps >= PART_STEPS:
        fly_in_parts(run, schedule, corr, rec)
        return
    if run.x0.shape[0] <= MAX_RUNS:
        flat = jit.flatten((run, schedule, corr, rec), FLY_BATCH)
        if flat is not None:
            # a process that has imported numba already (a campaign, the fault map) flies
            # the JIT engine rather than build this one now; one that has not, builds it
            module = jit.aot_module(build=not jit.active())
            if module is not None:
                module.fly_batch(*flat)
                return
    E.run_batch(run, schedule, corr, rec)
