"""Gust and turbulence campaigns (paper section 7.9: what disturbance does, and where
stability is lost).

A campaign is a list of runs, each a disturbance realisation of one scenario: Dryden
turbulence seeds, or a grid of 1-cosine gust amplitudes, gradient distances and onset
times. Runs are numbered; run ``i``'s seed is derived from the campaign seed and ``i``
alone (:func:`tiltcli.physics.gusts.run_seeds`), so the numbers do not depend on how the
runs are chunked or how many workers fly them, and any run can be re-flown alone.

A chunk of runs is one engine call (:func:`fly_chunk`); it is a pure function of
plain data, so it can be shipped to a Dask worker as it is.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Literal, overload

import numpy as np

from tiltcli._runtime import jit
from tiltcli.config.schema import Config, Scenario
from tiltcli.physics import gusts as G
from tiltcli.sim import aot
from tiltcli.sim import claims as CL
from tiltcli.sim import scenarios as S
from tiltcli.sim import summary as SM
from tiltcli.sim.claims import ALTITUDE_LIMIT_M
from tiltcli.sim.metrics import THRUST_KEYS

__all__ = [
    "ALTITUDE_LIMIT_M",
    "SETTINGS_TABLE",
    "Campaign",
    "CampaignSpec",
    "Disturbance",
    "prepare",
    "settings",
]


@dataclass(frozen=True)
class Disturbance:
    """One disturbance, or the template of a campaign's disturbances."""

    kind: Literal["none", "discrete", "dryden"] = "discrete"
    direction: Literal["vertical", "horizontal"] = "vertical"
    amplitude_m_s: float = 5.0
    gradient_m: float = 30.0
    onset_s: float = 8.0
    severity: str | None = None
    w20_m_s: float | None = None


@dataclass(frozen=True)
class CampaignSpec:
    """Everything a worker needs, as plain data (JSON-able)."""

    config: dict[str, Any]
    scenario: dict[str, Any]
    disturbance: dict[str, Any]
    seed: int = 0
    n_runs: int = 1
    amplitudes_m_s: tuple[float, ...] = ()
    gradients_m: tuple[float, ...] = ()
    onsets_s: tuple[float, ...] = ()
    signs: tuple[float, ...] = field(default_factory=lambda: (1.0,))
    estimator: str | None = None  # "ekf" / "ukf": every run flies on noisy measured states
    estimator_backend: str = "compiled"  # "compiled" (numba) or "filterpy" (the reference)

    @property
    def is_grid(self) -> bool:
        return self.disturbance["kind"] == "discrete" and bool(
            self.amplitudes_m_s or self.gradients_m or self.onsets_s or len(self.signs) > 1
        )

    def grid(self) -> list[tuple[float, float, float]]:
        """(amplitude, gradient, onset) of every run of a discrete grid campaign."""
        d = self.disturbance
        amps = self.amplitudes_m_s or (d["amplitude_m_s"],)
        grads = self.gradients_m or (d["gradient_m"],)
        onsets = self.onsets_s or (d["onset_s"],)
        return [(s * a, h, t) for a, h, t, s in itertools.product(amps, grads, onsets, self.signs)]

    @property
    def total_runs(self) -> int:
        return len(self.grid()) if self.is_grid else self.n_runs


def make_spec(
    config: Config, scenario: Scenario, disturbance: Disturbance, **kw: Any
) -> CampaignSpec:
    """The campaign of ``disturbance`` on ``scenario``, validated as the CLI validates it
    (:func:`tiltcli.sim.requests.validate_campaign`: ``ValueError`` with the CLI's
    message). ``kw``: ``seed``, ``n_runs``, ``amplitudes_m_s``, ``gradients_m``,
    ``onsets_s``, ``signs``, ``estimator``."""
    from tiltcli.sim.requests import validate_campaign

    checked = {k: v for k, v in kw.items() if k != "estimator_backend"}
    backend = kw.get("estimator_backend", "compiled")
    if backend not in ("compiled", "filterpy"):
        raise ValueError(f"--estimator-backend must be compiled or filterpy (got {backend!r})")
    validate_campaign(disturbance, duration_s=scenario.duration_s, **checked)
    d = asdict(disturbance)
    for key, values in _GRID_KEYS.items():  # the grid gives them: the template's are unflown
        if kw.get(values):
            d[key] = None
    return CampaignSpec(
        config=config.model_dump(mode="json"),
        scenario=scenario.model_dump(mode="json"),
        disturbance=d,
        **kw,
    )


_GRID_KEYS = {"amplitude_m_s": "amplitudes_m_s", "gradient_m": "gradients_m", "onset_s": "onsets_s"}
"""Disturbance field -> the campaign option that gives a grid of it."""


def disturb(spec: CampaignSpec, batch: S.Batch, config: Config, indices: np.ndarray) -> None:
    """Set the disturbance of the campaign's runs ``indices`` on ``batch`` (whose runs
    they are, in order): a 1-cosine gust per run or Dryden turbulence with each run's own
    noise stream. Both are fields frozen in the air mass that the sample step moves the
    aircraft through at its own true airspeed (floored at ``model.gust_airspeed_floor_m_s``)."""
    d = spec.disturbance
    floor = config.model.gust_airspeed_floor_m_s
    n = batch.n_steps + 1
    if d["kind"] == "dryden":
        par = G.dryden_parameters(float(batch.ref_alt[0, 0]), d["severity"], w20_m_s=d["w20_m_s"])
        batch.turbulence = np.array(
            [[par.sigma_u_m_s, par.sigma_w_m_s, par.length_u_m, par.length_w_m, floor]], float
        )
        noise = np.empty((len(indices), n, 3))
        draw_noise(spec.seed, indices, noise)
        batch.noise = noise
    elif d["kind"] == "discrete":
        cases = spec.grid() if spec.is_grid else None
        rows = []
        for i in indices:
            amp, grad, onset = (
                cases[int(i)]
                if cases is not None
                else (d["amplitude_m_s"], d["gradient_m"], d["onset_s"])
            )
            axis = 1.0 if d["direction"] == "horizontal" else 0.0
            rows.append((onset, grad, amp, axis, floor))
        batch.gust = np.array(rows, float)


def draw_noise(campaign_seed: int, indices: np.ndarray, noise: np.ndarray) -> None:
    """Run ``indices[r]``'s unit normals (:func:`tiltcli.physics.gusts.gust_noise`, its own
    stream from :func:`~tiltcli.physics.gusts.run_seeds`) into ``noise[r]``, on two
    threads where there are two cores: numpy draws without holding the GIL, and the
    numbers do not depend on which thread draws them (test)."""

    def draw(rows: range) -> None:
        for r in rows:
            seed = G.run_seeds(campaign_seed, 1, start_index=int(indices[r]))[0]
            G.gust_noise(seed, noise[r])

    n = len(indices)
    workers = min(2, os.cpu_count() or 1, n)
    if workers < 2:
        draw(range(n))
        return
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(workers) as pool:
        list(pool.map(draw, [range(w, n, workers) for w in range(workers)]))


SETTINGS_TABLE = "gust"
"""Table of a run directory's ``config.toml`` that holds the gust or turbulence settings
(:func:`settings`), so that the file alone flies the run again."""


def settings(spec: CampaignSpec) -> dict[str, Any]:
    """The campaign's disturbance and campaign options as the ``[gust]`` table of a
    run directory's ``config.toml`` (TOML has no null: unset values are left out; the
    options of the other disturbance kind too)."""
    d = spec.disturbance
    out: dict[str, Any] = {"kind": d["kind"]}
    if d["kind"] == "dryden":
        keys: tuple[str, ...] = ("severity", "w20_m_s")
    else:
        grid = {"amplitude_m_s": "amplitudes_m_s", "gradient_m": "gradients_m"}
        grid["onset_s"] = "onsets_s"
        keys = ("direction", *(k for k in grid if not getattr(spec, grid[k])))
    out.update({k: d[k] for k in keys if d.get(k) is not None})
    if d["kind"] == "dryden" or spec.estimator is not None:  # else nothing is random
        out["seed"] = int(spec.seed)
    if spec.n_runs != 1:
        out["runs"] = int(spec.n_runs)
    for key in ("amplitudes_m_s", "gradients_m", "onsets_s"):
        if getattr(spec, key):
            out[key] = [float(v) for v in getattr(spec, key)]
    if spec.estimator is not None:
        out["estimator"] = spec.estimator
        out["estimator_backend"] = spec.estimator_backend
    return out


def _spec_of(spec: CampaignSpec | Campaign) -> CampaignSpec:
    return spec.spec if isinstance(spec, Campaign) else spec


def run_seed(spec: CampaignSpec | Campaign, index: int) -> int | None:
    """Seed of run ``index``'s turbulence (None: the run draws no random numbers)."""
    spec = _spec_of(spec)
    if spec.disturbance["kind"] != "dryden":
        return None
    return int(G.run_seeds(spec.seed, 1, start_index=index)[0])


def sensor_seed(spec: CampaignSpec | Campaign, index: int) -> int:
    """Seed of run ``index``'s sensor noise: its own stream, derived like the wind seed
    from the campaign seed and the run index alone (``spawn_key=(index, 1)``)."""
    spec = _spec_of(spec)
    ss = np.random.SeedSequence(int(spec.seed), spawn_key=(int(index), 1))
    return int(ss.generate_state(1, dtype=np.uint64)[0])


def corridor_limits(config: Config, altitude_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The margined safe corridor: (speed [m/s], lowest, highest safe tilt [deg])."""
    from tiltcli.physics.corridor import compute_corridor

    cor = compute_corridor(config, altitude_m)
    return (
        np.asarray(cor.speed_m_s),
        np.asarray(cor.tilt_min_deg, float),
        np.asarray(cor.tilt_max_deg, float),
    )


@dataclass(frozen=True)
class Campaign:
    """A campaign spec with what every one of its runs starts from, prepared once: the
    validated config and scenario, the one-run batch (trim and references) and the
    corridor a conversion is checked against. Plain picklable data: it is what a chunk of
    work ships to a worker (preparing costs more than flying a chunk of runs)."""

    spec: CampaignSpec
    config: Config
    scenario: Scenario
    base: S.Batch
    limits: tuple[np.ndarray, np.ndarray, np.ndarray] | None


def prepare(spec: CampaignSpec | Campaign) -> Campaign:
    """The :class:`Campaign` of ``spec`` (a prepared campaign is returned as it is)."""
    if isinstance(spec, Campaign):
        return spec
    if spec.total_runs > aot.MAX_RUNS or spec.estimator is not None:
        # flown by numba's JIT engine: import numba now, so that the corridor below is
        # not the call that builds the ahead-of-time engine this campaign does not fly
        jit.activate()
    config = Config.model_validate(spec.config)
    scenario = Scenario.model_validate(spec.scenario)
    if scenario.kind == "transition":
        base = S.transition_batch(config, scenario, n_runs=1)
        limits = corridor_limits(config, scenario.altitude_m)
    else:
        step = S.step_batch(config, scenario)
        # a step scenario under gusts flies its altitude-step run (run 0) for every case
        base = dataclasses.replace(
            step,
            x0=step.x0[:1],
            ref_alt=step.ref_alt[:1],
            ref_theta=step.ref_theta[:1],
            altitude_hold=step.altitude_hold[:1],
            labels=step.labels[:1],
        )
        limits = None
    return Campaign(spec, config, scenario, base, limits)


def fly_indices(
    spec: CampaignSpec | Campaign,
    indices: Sequence[int],
    buffer: np.ndarray | None = None,
    record: bool = True,
) -> tuple[S.SimResult, Config, Scenario]:
    """Fly the given runs of the campaign in one engine call: full-rate records, or
    (``record=False``) only the per-run summary the campaign's metrics need."""
    camp = prepare(spec)
    idx = np.asarray(indices, dtype=np.int64)
    base = camp.base
    batch = dataclasses.replace(
        base,
        x0=np.repeat(base.x0[:1], len(idx), axis=0),
        labels=[f"run {i}" for i in idx],
    )
    disturb(camp.spec, batch, camp.config, idx)
    every = 1 if record else batch.n_steps + 1
    result = S.run(camp.config, batch, record_every=every, buffer=buffer, corridor=camp.limits)
    return result, camp.config, camp.scenario


def run_metrics(
    spec: CampaignSpec | Campaign,
    result: S.SimResult,
    k: int,
    index: int,
) -> dict[str, Any]:
    """The campaign row of run ``index`` (flown as run ``k`` of ``result``), from the
    run's summary (:mod:`tiltcli.sim.summary`: the same kernel as a recorded run's
    metrics)."""
    camp = prepare(spec)
    if result.summary is None:
        raise ValueError("this result has no summary")
    sm = result.summary[k]
    kind = "transition" if camp.scenario.kind == "transition" else "step"
    m = SM.summary_metrics(sm, kind, result.f1_max_n, result.f2_max_n)
    row: dict[str, Any] = {"run": int(index), "seed": run_seed(camp.spec, index)}
    if camp.spec.is_grid:
        a, h, t = camp.spec.grid()[index]
        row.update({"amplitude_m_s": a, "gradient_m": h, "onset_s": t})
    row.update(
        {"status": "ok" if result.ok(k) else "diverged", "diverged_reason": result.reason(k), **m}
    )
    row["exceeds_altitude_limit"] = CL.exceeds_altitude_limit(m, result.ok(k))
    row["left_corridor"] = SM.left_corridor(sm)
    row["max_gust_m_s"] = SM.max_gust_m_s(sm)
    return row


def _threads_as_asked() -> None:
    """Hold this thread's numba parallelism to ``NUMBA_NUM_THREADS`` when the environment
    asks for fewer threads than numba started with. A Dask worker gets its environment
    after its process has imported numba (measured: ``NUMBA_NUM_THREADS=1`` in the
    worker's environment, 2 threads in numba's config), so without this each of two
    workers took both cores and two workers flew no faster than one (1.04x)."""
    import os

    asked = os.environ.get("NUMBA_NUM_THREADS", "")
    if not asked.isdigit() or int(asked) < 1:
        return
    import numba

    if int(asked) < numba.get_num_threads():
        numba.set_num_threads(int(asked))


def fly_chunk(spec: CampaignSpec | Campaign, indices: Sequence[int]) -> list[dict[str, Any]]:
    """Metrics rows of the given runs (the unit of work shipped to a worker): engine calls
    of about :data:`PART_S` each (:func:`in_parts`: a Ctrl-C is answered between two)
    that record nothing but the per-run summary; with an estimator, the runs one by
    one through the filter, each row with the estimation RMSE (compiled backend: the
    chunk as batches flown on every core)."""
    _threads_as_asked()
    camp = prepare(spec)
    if camp.spec.estimator is not None:
        return in_parts(lambda part: estimated_row(camp, part), [int(i) for i in indices])

    def fly(part: list[int]) -> list[dict[str, Any]]:
        result, _, _ = fly_indices(camp, part, record=False)
        return [run_metrics(camp, result, k, int(i)) for k, i in enumerate(part)]

    return in_parts(fly, list(indices))


@overload
def estimated_row(
    spec: CampaignSpec | Campaign, index: int, backend: str | None = None
) -> dict[str, Any]: ...
@overload
def estimated_row(
    spec: CampaignSpec | Campaign, index: Sequence[int], backend: str | None = None
) -> list[dict[str, Any]]: ...
def estimated_row(
    spec: CampaignSpec | Campaign, index: int | Sequence[int], backend: str | None = None
) -> dict[str, Any] | list[dict[str, Any]]:
    """The campaign row of run ``index`` flown with ``spec.estimator`` in the loop, or the
    rows of a sequence of runs (with the compiled backend, one batched call per 64 runs:
    every core flies; the same rows as one run at a time). ``backend``: "compiled" or
    "filterpy" (:func:`tiltcli.sim.estimated.run_with_estimator`); None: the spec's
    ``estimator_backend`` if it has one, else "compiled"."""
    camp = prepare(spec)
    if camp.spec.estimator is None:
        raise ValueError("this campaign flies no estimator")
    if backend is None:
        backend = camp.spec.estimator_backend
    indices = [int(index)] if isinstance(index, int | np.integer) else [int(i) for i in index]
    seeds = [sensor_seed(camp.spec, i) for i in indices]
    per_call = 64 if backend == "compiled" else 1  # bounds the per-sample logs' memory
    rows = []
    for start in range(0, len(indices), per_call):
        part, part_seeds = indices[start : start + per_call], seeds[start : start + per_call]
        result, extras = fly_with_estimator(
            camp, part, camp.spec.estimator, part_seeds, backend, record=False
        )
        for k, (i, seed, extra) in enumerate(zip(part, part_seeds, extras, strict=True)):
            row = run_metrics(camp, result, k, i)
            row["sensor_seed"] = seed
            row.update(extra["metrics"])
            rows.append(row)
    return rows[0] if isinstance(index, int | np.integer) else rows


def chunks(n_runs: int, chunk_size: int) -> list[list[int]]:
    return [list(range(i, min(i + chunk_size, n_runs))) for i in range(0, n_runs, chunk_size)]


def _todo(spec: CampaignSpec, only: Sequence[int] | None) -> list[int]:
    """The runs to fly: ``only`` (a resumed campaign's missing runs) or all of them."""
    return list(range(spec.total_runs)) if only is None else sorted(int(i) for i in only)


def index_chunks(indices: Sequence[int], chunk_size: int) -> list[list[int]]:
    """``indices`` cut into chunks of ``chunk_size`` runs (in order)."""
    idx = list(indices)
    return [idx[i : i + chunk_size] for i in range(0, len(idx), chunk_size)]


#: seconds of flying between two looks at Ctrl-C and SIGTERM: Python runs a signal handler
#: only between two engine calls, so :func:`run_local` flies a chunk in parts of about this
#: length (sized from the last part's time; the rows do not depend on the parts)
PART_S = 0.25


def next_part_size(size: int, elapsed_s: float, threads: int, largest: int) -> int:
    """The next part's run count from the last part's (``size`` runs in ``elapsed_s``):
    about :data:`PART_S` of flying, at least one run per thread, at most ``largest``,
    and at most twice the last (one quick part does not make the next one long)."""
    want = size * PART_S / max(elapsed_s, 1e-6)
    return int(max(1, min(threads, largest), min(largest, 2 * size, math.floor(want))))


def in_parts(
    fly: Callable[[list[Any]], list[Any]],
    items: Sequence[Any],
    largest: int | None = None,
    progress: Callable[[int], None] | None = None,
    collect: list[Any] | None = None,
) -> list[Any]:
    """``fly(part)`` over consecutive parts of ``items``, each sized to fly in about
    :data:`PART_S` (:func:`next_part_size`; at most ``largest`` items), the results joined
    in order: work that one engine call would do, cut so that Python's signal handlers
    (Ctrl-C, SIGTERM) run between parts. ``fly`` must give each item's result whatever
    else is in its part (every engine run is independent of the others in its batch).
    ``progress(n)`` is told of each part; ``collect`` gets each part's results as they
    land."""
    import time

    import numba

    threads = numba.get_num_threads()
    items = list(items)
    largest = len(items) if largest is None else largest
    out: list[Any] = []
    size = max(1, min(threads, largest))
    while len(out) < len(items):
        part = items[len(out) : len(out) + size]
        t0 = time.perf_counter()
        got = fly(part)
        size = next_part_size(len(part), time.perf_counter() - t0, threads, largest)
        out.extend(got)
        if collect is not None:
            collect.extend(got)
        if progress is not None:
            progress(len(part))
    return out


def _landing(
    collect: list[dict[str, Any]] | None,
    progress: Callable[[int], None] | None,
    on_chunk: Callable[[list[dict[str, Any]]], None] | None,
) -> tuple[list[dict[str, Any]], Callable[[list[dict[str, Any]]], None]]:
    """The rows so far (``collect`` itself when given) and the function that lands one
    flown chunk: its rows appended, the progress advanced, ``on_chunk`` told."""
    rows: list[dict[str, Any]] = [] if collect is None else collect

    def land(part: list[dict[str, Any]]) -> None:
        rows.extend(part)
        if progress is not None:
            progress(len(part))
        if on_chunk is not None:
            on_chunk(part)

    return rows, land


def run_local(
    spec: CampaignSpec,
    chunk_size: int,
    workers: int,
    progress: Callable[[int], None] | None = None,
    only: Sequence[int] | None = None,
    collect: list[dict[str, Any]] | None = None,
    on_chunk: Callable[[list[dict[str, Any]]], None] | None = None,
) -> list[dict[str, Any]]:
    """Fly the campaign here: chunks in sequence, the runs of a chunk on ``workers``
    threads (the engine's numba prange; also the compiled estimator loop's), each chunk in
    parts of about :data:`PART_S` (:func:`fly_chunk`: Ctrl-C and SIGTERM are answered
    within that). The result is sorted by run. filterpy estimator campaigns fly on worker
    processes (Python threads cannot run filterpy in parallel).

    ``only``: fly just these runs (a resumed campaign's missing ones). ``collect``: a list
    the rows are appended to as each chunk lands (whole chunks only), so that a caller
    interrupted by Ctrl-C, SIGTERM or an error still holds the rows flown so far (the
    exception itself goes on unchanged). ``on_chunk``: called with the rows of each
    finished chunk (the campaign's journal, :class:`tiltcli.app.campaign.Journal`)."""
    if spec.estimator is not None and spec.estimator_backend == "filterpy" and workers > 1:
        return _run_processes(spec, chunk_size, workers, progress, only, collect, on_chunk)
    import numba

    previous = numba.get_num_threads()
    max_threads = int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
    numba.set_num_threads(max(1, min(workers, max_threads)))
    rows, land = _landing(collect, progress, on_chunk)
    try:
        camp = prepare(spec)
        for chunk in index_chunks(_todo(spec, only), chunk_size):
            land(fly_chunk(camp, chunk))
    finally:
        numba.set_num_threads(previous)
    return sorted(rows, key=lambda r: r["run"])


def _run_processes(
    spec: CampaignSpec,
    chunk_size: int,
    workers: int,
    progress: Callable[[int], None] | None,
    only: Sequence[int] | None = None,
    collect: list[dict[str, Any]] | None = None,
    on_chunk: Callable[[list[dict[str, Any]]], None] | None = None,
) -> list[dict[str, Any]]:
    """Chunks on a pool of worker processes: the filter runs in Python (filterpy), which
    threads cannot run in parallel. Processes are spawned, not forked (numba's threads)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    rows, land = _landing(collect, progress, on_chunk)
    todo = _todo(spec, only)
    # a run takes ~1 s here: small chunks keep every worker busy and the progress moving
    per_chunk = max(1, min(chunk_size, math.ceil(len(todo) / (4 * workers))))
    parts = index_chunks(todo, per_chunk)
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=max(1, min(workers, len(parts))), mp_context=context)
    try:
        camp = prepare(spec)
        futures = [pool.submit(fly_chunk, camp, part) for part in parts]
        for fut in as_completed(futures):
            land(fut.result())
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in list(getattr(pool, "_processes", {}).values()):
            proc.terminate()  # a running part would hold the exit until it ends
        raise
    pool.shutdown()
    return sorted(rows, key=lambda r: r["run"])


class CampaignError(RuntimeError):
    """A chunk could not be flown (after the scheduler's retries)."""


def run_dask(
    spec: CampaignSpec,
    chunk_size: int,
    address: str,
    progress: Callable[[int], None] | None = None,
    retries: int = 3,
    connect_timeout_s: float = 10.0,
    only: Sequence[int] | None = None,
    collect: list[dict[str, Any]] | None = None,
    on_chunk: Callable[[list[dict[str, Any]]], None] | None = None,
) -> list[dict[str, Any]]:
    """Fly the campaign on a Dask distributed cluster: one task per chunk, results streamed
    back as they complete; a chunk whose worker is lost is retried (``retries``), and a
    chunk that still fails raises :class:`CampaignError`: runs are never silently dropped.
    ``only``, ``collect`` and ``on_chunk`` as for :func:`run_local`."""
    from distributed import Client, as_completed

    try:
        client = Client(address, timeout=connect_timeout_s)
    except (OSError, TimeoutError) as exc:
        raise CampaignError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    rows, land = _landing(collect, progress, on_chunk)
    todo = _todo(spec, only)
    try:
        parts = index_chunks(todo, chunk_size)
        camp = client.scatter(prepare(spec), broadcast=True)
        futures = client.map(fly_chunk, [camp] * len(parts), parts, retries=retries, pure=False)
        for fut in as_completed(futures):
            try:
                part = fut.result()
            except Exception as exc:  # a task that failed after its retries
                raise CampaignError(f"a chunk failed after {retries} retries: {exc}") from exc
            land(part)
    finally:
        client.close()
    expected = set(todo)
    got = {r["run"] for r in rows}
    if got != expected:
        raise CampaignError(f"{len(expected - got)} runs missing from the cluster's results")
    return sorted(rows, key=lambda r: r["run"])


def local_cluster(n_workers: int, **kw: Any) -> Any:
    """A Dask ``LocalCluster`` for campaigns: ``n_workers`` processes of one thread each,
    each worker's numba held to one thread (``NUMBA_NUM_THREADS=1`` in its environment:
    otherwise every worker's prange takes every core and two workers fight over them).
    Use as a context manager; its ``scheduler_address`` is what :func:`run_dask` takes."""
    from distributed import LocalCluster

    env = {"NUMBA_NUM_THREADS": "1", **kw.pop("env", {})}
    return LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, env=env, **kw)


def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


SUMMARY_METRICS = (
    "max_altitude_deviation_m",
    "max_pitch_deviation_deg",
    *THRUST_KEYS,
    "transition_time_s",
    "final_airspeed_m_s",
)


def disturbance_fields(d: dict[str, Any]) -> dict[str, Any]:
    """The fields that shape a disturbance of its kind: a Dryden field's severity or
    wind at 20 ft, a 1-cosine gust's direction, amplitude, gradient and onset (the other
    kind's defaults are not part of it and are left out)."""
    keys: tuple[str, ...] = {
        "dryden": ("severity", "w20_m_s"),
        "discrete": ("direction", "amplitude_m_s", "gradient_m", "onset_s"),
    }.get(d["kind"], ())
    return {"kind": d["kind"], **{k: d[k] for k in keys if d.get(k) is not None}}


def _probability(out: dict[str, Any], name: str, flags: Sequence[bool]) -> None:
    """``out[name]``: the share of true ``flags``, and ``name_ci95`` its Wilson interval."""
    k = sum(flags)
    out[name] = k / len(flags) if flags else None
    out[name + "_ci95"] = list(_wilson(k, len(flags))) if flags else None


def summarise(
    rows: Sequence[dict[str, Any]],
    spec: CampaignSpec,
    worst: int = 5,
    command_prefix: str = "tiltcli gust",
) -> dict[str, Any]:
    """Distribution of each metric, exceedance probabilities, the worst runs; ``complete``
    says whether ``rows`` are every run of the campaign (an interrupted campaign's partial
    result says false, ``runs`` of ``runs_total``)."""
    n = len(rows)
    out: dict[str, Any] = {
        "runs": n,
        "runs_total": spec.total_runs,
        "complete": n == spec.total_runs,
        "seed": spec.seed,
        "disturbance": disturbance_fields(spec.disturbance),
        "metrics": {},
    }
    est = ("rmse_", "meas_rmse_", "nis_", "nees_")  # the estimator's (issue 30)
    rmse_keys = sorted({k for r in rows for k in r if k.startswith(est)})
    for key in (*SUMMARY_METRICS, *rmse_keys):
        vals = np.array([r[key] for r in rows if r.get(key) is not None], float)
        if len(vals) == 0:
            continue
        out["metrics"][key] = {
            "mean": float(np.mean(vals)),
            "std": float(np.std(vals)),
            "min": float(np.min(vals)),
            "p05": float(np.percentile(vals, 5)),
            "p50": float(np.percentile(vals, 50)),
            "p95": float(np.percentile(vals, 95)),
            "max": float(np.max(vals)),
            "count": len(vals),
        }
    for flag, name in (
        ("exceeds_altitude_limit", "p_exceed_altitude_10m"),
        ("left_corridor", "p_left_corridor"),
    ):
        _probability(out, name, [bool(r[flag]) for r in rows if r.get(flag) is not None])
    _probability(out, "p_thrust_held", [CL.clipped(r) for r in rows])
    _probability(out, "p_power_limited", [CL.power_limited(r) for r in rows])
    out["power_limited"] = _power_summary(rows)
    held = sorted((r for r in rows if CL.clipped(r)), key=lambda r: -CL.held_time_s(r))
    out["held_runs"] = [
        {key: r.get(key) for key in ("run", "seed", "status", *CL.HELD_METRICS)}
        | {"held_s": CL.held_time_s(r), "refly": f"{command_prefix} --run-index {r['run']}"}
        for r in held[:HELD_LISTED]
    ]
    nis = [float(r["nis_inside_95"]) for r in rows if r.get("nis_inside_95") is not None]
    if nis:  # ESTIMATOR_CLAIMS judged on the run furthest from 95 % inside (as one run's)
        worst_nis = {"nis_inside_95": max(nis, key=lambda v: abs(v - 0.95))}
        out["estimator_claims"] = CL.check_claims(worst_nis, CL.ESTIMATOR_CLAIMS)
    kind = str(spec.scenario.get("kind", "transition"))
    _probability(out, "p_fails", [not CL.run_holds(r, kind) for r in rows])
    k_div = sum(r["status"] != "ok" for r in rows)
    out["p_diverged"] = k_div / n if n else None
    ranked = sorted(rows, key=lambda r: -r["max_altitude_deviation_m"])[:worst]
    out["worst_runs"] = [
        {
            key: r.get(key)
            for key in (
                "run",
                "seed",
                "amplitude_m_s",
                "gradient_m",
                "onset_s",
                "status",
                "max_altitude_deviation_m",
                "max_pitch_deviation_deg",
                "left_corridor",
            )
            if key in r
        }
        | {"refly": f"{command_prefix} --run-index {r['run']}"}
        for r in ranked
    ]
    return out


#: the runs held longest at a limit that a campaign summary lists
HELD_LISTED = 20


def _power_summary(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """How many runs were held at the thrust their engines' power gives, for how long
    (per group, over those runs), and how many of them still held every limit; how
    many drew more than the power available (a run flown with ``model.power_limit =
    "off"``)."""
    limited = [r for r in rows if CL.power_limited(r)]
    out: dict[str, Any] = {"runs": len(limited), "runs_holding": 0}
    for group in ("f1", "f2"):
        times = [float(r.get(f"{group}_power_limited_s") or 0.0) for r in limited]
        out[f"{group}_time_s_total"] = float(sum(times))
        out[f"{group}_time_s_max"] = float(max(times)) if times else 0.0
    out["runs_holding"] = sum(1 for r in limited if CL.run_holds(r))
    out["runs_over_power"] = sum(
        1
        for r in rows
        if max(r.get("peak_f1_power_ratio") or 0.0, r.get("peak_f2_power_ratio") or 0.0) > 1.0
    )
    return out


def survives(row: dict[str, Any]) -> bool:
    """Within the limits (:func:`tiltcli.sim.claims.within_limits`)."""
    return CL.within_limits(row)


def max_gust(
    config: Config,
    scenario: Scenario,
    template: Disturbance,
    onsets_s: Iterable[float],
    high_m_s: float = 40.0,
    tol_m_s: float = 0.05,
) -> dict[str, Any]:
    """Largest 1-cosine gust amplitude the scenario survives for every onset time and both
    signs (up and down, or head and tail), by bisection; each step flies all cases in one
    engine call."""
    onsets = tuple(float(t) for t in onsets_s)

    def fly(amplitude: float) -> list[dict[str, Any]]:
        spec = make_spec(
            config,
            scenario,
            template,
            amplitudes_m_s=(amplitude,),
            onsets_s=onsets,
            signs=(1.0, -1.0),
        )
        return fly_chunk(spec, list(range(spec.total_runs)))

    lo, hi = 0.0, high_m_s
    hi_rows = fly(hi)
    if all(survives(r) for r in hi_rows):
        return {
            "max_amplitude_m_s": None,
            "note": f"survives even {high_m_s} m/s",
            "evaluations": 1,
        }
    evaluations = 1
    limiting = hi_rows
    while hi - lo > tol_m_s:
        mid = 0.5 * (lo + hi)
        rows = fly(mid)
        evaluations += 1
        if all(survives(r) for r in rows):
            lo = mid
        else:
            hi, limiting = mid, rows
    failed = [r for r in limiting if not survives(r)]
    worst = max(failed, key=lambda r: r["max_altitude_deviation_m"])
    return {
        "max_amplitude_m_s": lo,
        "first_failing_amplitude_m_s": hi,
        "gradient_m": template.gradient_m,
        "direction": template.direction,
        "onsets_s": list(onsets),
        "evaluations": evaluations,
        "limiting_case": {
            k: worst.get(k)
            for k in (
                "amplitude_m_s",
                "onset_s",
                "status",
                "diverged_reason",
                "max_altitude_deviation_m",
                "peak_f1_ratio",
                "peak_f2_ratio",
            )
        },
    }


@overload
def fly_with_estimator(
    spec: CampaignSpec | Campaign,
    index: int,
    kind: str,
    sensor_seed: int = 0,
    backend: str = "compiled",
    record: bool = True,
) -> tuple[S.SimResult, dict[str, Any]]: ...
@overload
def fly_with_estimator(
    spec: CampaignSpec | Campaign,
    index: Sequence[int],
    kind: str,
    sensor_seed: Sequence[int],
    backend: str = "compiled",
    record: bool = True,
) -> tuple[S.SimResult, list[dict[str, Any]]]: ...
def fly_with_estimator(
    spec: CampaignSpec | Campaign,
    index: int | Sequence[int],
    kind: str,
    sensor_seed: int | Sequence[int] = 0,
    backend: str = "compiled",
    record: bool = True,
) -> tuple[S.SimResult, dict[str, Any] | list[dict[str, Any]]]:
    """Fly run ``index`` of the campaign with an EKF/UKF between noisy sensors and the
    controller (:mod:`tiltcli.sim.estimated`; ``backend`` "compiled" or "filterpy").
    Returns the result and ``{"columns": est_* series, "metrics": rmse_*,
    meas_rmse_* and the consistency metrics (nis_*, nees_*, isolated_*)}``. A sequence
    of runs (with one sensor seed each) is one batch, run ``k`` of the result being
    ``index[k]``, and one such dict per run. Run ``i``'s sensor
    noise comes from ``default_rng([sensor_seed, 0])`` either way (the numbers of a run
    flown alone). ``record=False``: only the summary (the metrics need nothing else)."""
    from tiltcli.estimation.sensors import SensorSuite
    from tiltcli.sim.estimated import run_with_estimator

    camp = prepare(spec)
    single = isinstance(index, int | np.integer)
    idx = np.atleast_1d(np.asarray(index, dtype=np.int64))
    seeds = np.atleast_1d(np.asarray(sensor_seed, dtype=np.uint64))
    if len(seeds) != len(idx):
        raise ValueError(f"one sensor seed per run: {len(idx)} runs, {len(seeds)} seeds")
    batch = dataclasses.replace(camp.base)
    if not single:
        batch.x0 = np.repeat(camp.base.x0[:1], len(idx), axis=0)
        batch.labels = [f"run {i}" for i in idx]
    disturb(camp.spec, batch, camp.config, idx)
    result, estimates = run_with_estimator(
        camp.config,
        batch,
        kind,
        SensorSuite.from_mapping(camp.config.estimation.sensors),
        0,
        record_every=1 if record else batch.n_steps + 1,
        corridor=camp.limits,
        backend=backend,
        noise_seeds=[[int(s), 0] for s in seeds],
    )
    extras = [
        {
            "columns": dict(est.columns),
            "metrics": {**est.rmse, **est.measurement_rmse, **est.consistency},
        }
        for est in estimates
    ]
    return result, extras[0] if single else extras
