"""The batched fixed-step engine (numba): every run of a batch, one thread each, each
control sample one call of :func:`tiltcli.sim.step.sample_step`.

Plant: classical RK4 on :func:`tiltcli.physics.dynamics.derivatives_into`, ``plant_substeps``
steps per control sample. Controller: :func:`tiltcli.controllers.law.control_step`,
sampled and held at ``rate_hz`` (a digital controller, as flown). Every run of a batch has
its own parameter vector, references, disturbances and initial state; one compiled call
flies them all. A run that diverges stops; what it computed is kept and the remaining
rows are NaN.
"""

from __future__ import annotations

from tiltcli._runtime.jit import njit, prange
from tiltcli.controllers import law
from tiltcli.sim import summary as SM
from tiltcli.sim.step import (
    GROUND,
    NAN,
    OK,
    PITCH,
    REASONS,
    SATURATION,
    BatchInputs,
    Recording,
    fly_run,
    new_run_state,
)

__all__ = ["GROUND", "NAN", "OK", "PITCH", "REASONS", "SATURATION", "run_batch"]


@njit(cache=True)
def _fly_run(
    k: int, run: BatchInputs, sched: law.ScheduleArrays, corr: SM.CorridorArrays, rec: Recording
) -> None:
    """Fly run ``k`` of the batch (its working arrays allocated here, per thread)."""
    rs = new_run_state()
    fly_run(k, run, sched, corr, rs, rec)


@njit(cache=True, parallel=True)
def run_batch(
    run: BatchInputs, schedule: law.ScheduleArrays, corr: SM.CorridorArrays, rec: Recording
) -> None:
    """Fly ``run.x0.shape[0]`` runs for ``rec.n_steps`` control samples into ``rec``
    (shapes: :class:`tiltcli.sim.step.BatchInputs`, :class:`tiltcli.sim.step.Recording`).

    The schedule's parameter must not be called ``sched``: numba's parfor lowering names
    its own chunk bounds ``sched`` in the code it generates for the loop body, and a
    captured variable of that name breaks it (``range(array, array)`` typing errors,
    numba 0.68). That collision, not the tuples, was why earlier versions unpacked every
    named tuple here and rebuilt it per run."""
    for k in prange(run.x0.shape[0]):  # runs are independent: one thread each
        _fly_run(k, run, schedule, corr, rec)
