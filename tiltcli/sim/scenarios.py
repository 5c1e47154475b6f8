"""Scenarios: from a config and a scenario to a batch for the engine, and back to tables.

Step simulations (paper 6.1) fly two runs in one batch, run 0 the altitude step and run 1
the pitch step, from the trim of their mode. The conversion (7.3) starts in trimmed hover
and flies to trimmed aeroplane flight at the zero-pitch trim speed; the back-conversion
flies the reverse.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, make_dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from tiltcli.config.schema import Config, Scenario
from tiltcli.controllers.law import MODE_NAMES, ScheduleArrays
from tiltcli.physics import gusts as G
from tiltcli.physics import params as P
from tiltcli.physics import trim as trim_mod
from tiltcli.sim import aot
from tiltcli.sim import columns as COL
from tiltcli.sim import engine as E
from tiltcli.sim import summary as SM
from tiltcli.sim.step import NO_FAULT, BatchInputs, Recording

#: the arrays a batch may leave out, and what the engine then flies (no wind, no forces,
#: no fault, no gust, no turbulence)
OPTIONAL_INPUTS: dict[str, Callable[[], np.ndarray]] = {
    "wind": lambda: np.zeros((1, 1, 2)),
    "delta": lambda: np.zeros((1, 1, 3)),
    "fault": lambda: np.array([NO_FAULT]),
    "gust": lambda: np.array([G.NO_GUST]),
    "turbulence": lambda: np.array([G.NO_TURBULENCE]),
    "noise": lambda: np.zeros((1, 1, 3)),
}


class _BatchMethods:
    """Everything the engine needs for one call: one field per array of
    :class:`tiltcli.sim.step.BatchInputs` (same name, same layout; those of
    :data:`OPTIONAL_INPUTS` default to none), then ``labels`` (one per run) and
    ``n_steps``. The fields are made from ``BatchInputs._fields``, so an input added
    there is a field here."""

    def inputs(self) -> BatchInputs:
        """The arrays of the batch as the sample step takes them (float64, contiguous)."""
        return BatchInputs(
            *(
                np.ascontiguousarray(getattr(self, name), dtype=float)
                for name in BatchInputs._fields
            )
        )

    @property
    def n_runs(self) -> int:
        return int(getattr(self, "x0").shape[0])  # noqa: B009 (a generated field)

    @property
    def backward(self) -> bool:
        """Whether the batch flies a back-conversion (its tilt schedule is the back one)."""
        return bool(np.any(np.asarray(getattr(self, "conversion_dir")) < 0))  # noqa: B009


def _batch_fields() -> list[Any]:
    required = [name for name in BatchInputs._fields if name not in OPTIONAL_INPUTS]
    return [
        *((name, np.ndarray) for name in required),
        ("labels", list[str]),
        ("n_steps", int),
        *((name, np.ndarray, field(default_factory=f)) for name, f in OPTIONAL_INPUTS.items()),
    ]


if TYPE_CHECKING:  # what mypy sees: the generated array fields typed by __getattr__

    class Batch(_BatchMethods):
        __dataclass_fields__: ClassVar[dict[str, Any]]
        labels: list[str]
        n_steps: int

        def __init__(self, **fields: Any) -> None: ...
        def __getattr__(self, name: str) -> np.ndarray: ...
        def __setattr__(self, name: str, value: Any) -> None: ...

else:
    Batch = make_dataclass(
        "Batch", _batch_fields(), bases=(_BatchMethods,), namespace={"__module__": __name__}
    )
    Batch.__doc__ = _BatchMethods.__doc__


@dataclass
class SimResult:
    """Recorded series of every run: ``data[run, sample, slot]`` (the record layout of
    :data:`tiltcli.sim.columns.RECORDED`, SI units)."""

    data: np.ndarray
    status: np.ndarray
    t_stop_s: np.ndarray
    labels: list[str]
    f1_max_n: float
    f2_max_n: float
    summary: np.ndarray | None = None  # [run, summary.S_*]: folded in at every sample

    def ok(self, run: int) -> bool:
        return int(self.status[run]) == E.OK

    def reason(self, run: int) -> str | None:
        code = int(self.status[run])
        return None if code == E.OK else f"{E.REASONS[code]} at t = {self.t_stop_s[run]:.2f} s"

    def rows(self, run: int) -> np.ndarray:
        """Recorded rows of one run up to where it stopped (record layout, SI units)."""
        d = self.data[run]
        # rows after a stop are NaN and only ever trail: slice (a view), do not mask (a copy)
        return d[: int(np.count_nonzero(np.isfinite(d[:, COL.R_TIME])))]

    def table(self, run: int, with_mode: bool = True) -> dict[str, np.ndarray]:
        """Columns of one run (rows up to where it stopped), in output units (the table
        of :mod:`tiltcli.sim.columns`); ``mode`` as strings unless ``with_mode`` is False."""
        d = self.rows(run)
        out: dict[str, np.ndarray] = {}
        for col in COL.COLUMNS:
            values = d[:, COL.SLOT[col.name]]
            if col.name == "mode" and with_mode:
                out[col.name] = np.array([MODE_NAMES[int(m)] for m in values])
            elif col.scale == -1.0:
                out[col.name] = -values
            elif col.scale != 1.0:
                out[col.name] = values * col.scale
            else:
                out[col.name] = values
        return out


def _steps(duration_s: float, config: Config) -> int:
    return round(duration_s * config.control.rate_hz)


def _times(n_steps: int, config: Config) -> np.ndarray:
    return np.arange(n_steps + 1) / config.control.rate_hz


def final_speed(config: Config, scenario: Scenario) -> float:
    """The conversion's end speed: the scenario's, or the zero-pitch aeroplane trim speed."""
    if scenario.final_speed_m_s > 0:
        return scenario.final_speed_m_s
    return trim_mod.zero_pitch_trim_speed(config, scenario.altitude_m)


def step_batch(config: Config, scenario: Scenario) -> Batch:
    """Two runs from the trim of the scenario's mode: altitude step, then pitch step."""
    if scenario.mode == "helicopter":
        tr = trim_mod.trim_hover(config, scenario.altitude_m)
        if scenario.speed_m_s != 0:
            raise ValueError("helicopter step starts from hover: scenario.speed_m_s must be 0")
        hold = np.array([1.0, 1.0])
    else:
        tr = trim_mod.trim_level(config, scenario.speed_m_s, scenario.altitude_m)
        hold = np.array([1.0, 0.0])  # pitch step flown in pitch-attitude mode (no altitude hold)
    n = _steps(scenario.duration_s, config)
    t = _times(n, config)
    stepped = (t >= scenario.step_time_s).astype(float)
    h0, th0 = scenario.altitude_m, tr.state[P.THETA]
    ref_alt = np.vstack([h0 + scenario.altitude_step_m * stepped, np.full_like(t, h0)])
    ref_theta = np.vstack(
        [np.full_like(t, th0), th0 + math.radians(scenario.pitch_step_deg) * stepped]
    )
    ref_speed = np.full((1, n + 1), tr.speed_m_s)
    return Batch(
        x0=np.vstack([tr.state, tr.state]),
        params=P.pack(config)[None, :],
        ref_alt=ref_alt,
        ref_theta=ref_theta,
        ref_speed=ref_speed,
        conversion_dir=np.zeros(1),
        conversion_start_s=np.zeros(1),
        altitude_hold=hold,
        labels=["altitude step", "pitch step"],
        n_steps=n,
    )


def transition_batch(config: Config, scenario: Scenario, n_runs: int = 1) -> Batch:
    """The conversion (forward: hover -> aeroplane; back: aeroplane -> hover)."""
    n = _steps(scenario.duration_s, config)
    t = _times(n, config)
    v_end = final_speed(config, scenario)
    ramp = np.clip((t - scenario.transition_start_s) * scenario.accel_ref_m_s2, 0.0, None)
    if scenario.direction == "forward":
        tr = trim_mod.trim_hover(config, scenario.altitude_m)
        speed = np.minimum(ramp, v_end)
        direction = 1.0
    else:
        tr = trim_mod.trim_level(config, v_end, scenario.altitude_m)
        speed = np.maximum(v_end - ramp, 0.0)
        direction = -1.0
    return Batch(
        x0=np.repeat(tr.state[None, :], n_runs, axis=0),
        params=P.pack(config)[None, :],
        ref_alt=np.full((1, n + 1), scenario.altitude_m),
        ref_theta=np.zeros((1, n + 1)),
        ref_speed=speed[None, :],
        conversion_dir=np.array([direction]),
        conversion_start_s=np.array([scenario.transition_start_s]),
        altitude_hold=np.ones(1),
        labels=[scenario.name] * n_runs,
        n_steps=n,
    )


def build_batch(config: Config, scenario: Scenario) -> Batch:
    batch = (
        step_batch(config, scenario)
        if scenario.kind == "step"
        else transition_batch(config, scenario)
    )
    if scenario.faults:  # [[scenario.faults]]: the failure flies in every run of the batch
        from tiltcli.sim.fault_rows import scenario_fault_rows

        batch.fault = scenario_fault_rows(config, scenario)
    return batch


def run(
    config: Config,
    batch: Batch,
    record_every: int = 1,
    buffer: np.ndarray | None = None,
    corridor: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> SimResult:
    """Fly a batch through the compiled engine.

    ``record_every`` samples per recorded row (larger than the run: row 0 only; the
    summary is folded in at every sample whatever is recorded). ``buffer`` (optional) is
    a reusable float64 array of at least the recorded size; the result then views into
    it: take what is needed before the next call. ``corridor`` (speed [m/s], lowest and
    highest safe tilt [deg], NaN where none) lets the engine check every sample against the
    conversion corridor (summary column ``S_LEFT_CORRIDOR``)."""
    rec = new_recording(batch, record_every, buffer)
    aot.fly(batch.inputs(), law_schedule(config, batch), SM.corridor_arrays(corridor), rec)
    return result_of(config, batch, rec)


def law_schedule(
    config: Config, batch: Batch | None = None, direction: str | None = None
) -> ScheduleArrays:
    """The gain and tilt schedules the law flies a batch with (the back tilt schedule for
    a back-conversion)."""
    knot_tilt, knot_gains = P.gain_table(config)
    if direction is None:
        direction = "back" if batch is not None and batch.backward else "forward"
    speed, tilt = P.schedule_table(config, direction)
    return ScheduleArrays(knot_tilt, knot_gains, speed, tilt)


def new_recording(batch: Batch, record_every: int = 1, buffer: np.ndarray | None = None):
    """Empty output arrays for ``batch`` (``buffer``: reuse its memory for the table)."""
    if record_every < 1:
        raise ValueError(f"record_every must be >= 1 (got {record_every})")
    n_runs = batch.n_runs
    n_rec = batch.n_steps // record_every + 1
    size = n_runs * n_rec * COL.N_REC
    if buffer is not None and buffer.size >= size and buffer.dtype == np.float64:
        out = buffer.reshape(-1)[:size].reshape(n_runs, n_rec, COL.N_REC)
    else:
        out = np.empty((n_runs, n_rec, COL.N_REC))
    return Recording(
        out,
        np.zeros(n_runs, dtype=np.int64),
        np.zeros(n_runs),
        np.empty((n_runs, SM.N_SUM)),
        int(batch.n_steps),
        int(record_every),
    )


def result_of(config: Config, batch: Batch, rec: Recording) -> SimResult:
    a = config.aircraft
    return SimResult(
        rec.out, rec.status, rec.t_stop, batch.labels, a.f1_max_n, a.f2_max_n, rec.summary
    )
