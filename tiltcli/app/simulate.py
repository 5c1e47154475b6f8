"""``simulate helicopter | fixed-wing | transition`` as a library: fly a scenario, judge it,
write its run directory.

:func:`simulate` is the Python API's entry (names, not files); :func:`fly_run` flies a
loaded config and scenario (the CLI's path); both return a :class:`Run`, whose
:meth:`Run.write` writes the run directory the command writes.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tiltcli.app.common import run_identity, settings_toml, write_identity
from tiltcli.app.errors import UsageError

if TYPE_CHECKING:
    import pandas as pd

    from tiltcli.config.schema import Config, Scenario

KINDS = {"helicopter": "step", "fixed-wing": "step", "transition": "transition"}
MODELS = ("exact", "paper")
DIRECTIONS = ("forward", "back")
ESTIMATORS = (None, "none", "ekf", "ukf")
BACKENDS = ("compiled", "filterpy")

TABLE = "simulate"
"""config.toml table of a simulate run's own settings (written for an --estimator run)."""


def check_choice(name: str, value: Any, choices: Sequence[Any]) -> None:
    """Refuse ``value`` unless it is one of ``choices`` (one line naming both)."""
    if value not in choices:
        shown = ", ".join(str(c) for c in choices if c is not None)
        raise UsageError(f"unknown {name} {value!r} (expected one of {shown})")


def settings_text(estimator: str, backend: str, sensor_seed: int) -> str:
    """The ``[simulate]`` table of config.toml: what an --estimator run was flown with, so
    ``--config RUN/config.toml`` flies it again (none for a run fed the true state)."""
    if estimator == "none":
        return ""
    table = {"estimator": estimator, "estimator_backend": backend, "sensor_seed": sensor_seed}
    return "\n" + settings_toml(TABLE, table)


@dataclass
class Run:
    """One ``tiltcli simulate`` run: tables, metrics and the claims judged against them.

    Attributes
    ----------
    kind : helicopter, fixed-wing or transition
    config, scenario : what was flown (the paper model applied when ``model="paper"``)
    tables : one dict of column arrays per run (output units: :mod:`tiltcli.sim.columns`)
    labels : the label of each run (a step scenario flies two: altitude, pitch)
    metrics : the dict ``metrics.json`` holds (non-finite numbers as None)
    ok : False when a run diverged
    estimator, estimator_backend, sensor_seed : how the controller saw the state
    """

    kind: str
    config: Config
    scenario: Scenario
    tables: list[dict[str, Any]]
    labels: list[str]
    metrics: dict[str, Any]
    ok: bool
    estimator: str = "none"
    sensor_seed: int = 0
    estimator_backend: str = "compiled"
    raw_metrics: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def status(self) -> str:
        """``ok`` or ``diverged`` (the CLI exits 3 on ``diverged``)."""
        return str(self.metrics["status"])

    @property
    def claims(self) -> list[dict[str, Any]]:
        """The claims this run is judged by (:func:`tiltcli.sim.claims.judge`: the steps',
        the forward or the back conversion's), each with its value and verdict."""
        from tiltcli.sim.claims import judge

        return judge(self.raw_metrics or self.metrics, self.scenario.kind, self.scenario.direction)

    @property
    def exit_code(self) -> int:
        """The command's exit code: 3 diverged, 1 a claim fails, else 0."""
        from tiltcli.sim.claims import exit_code

        return exit_code(not self.ok, self.claims)

    def to_pandas(self) -> pd.DataFrame:
        """All runs in one DataFrame: a ``run`` column (int), then the columns of
        :mod:`tiltcli.sim.columns` in their order (``time_s`` in seconds from each run's
        start, ``mode`` as a string), then any estimator columns. Units (and the run
        labels) are in ``df.attrs["units"]`` (``attrs["labels"]``). Needs pandas.

        Examples
        --------
        >>> import tiltcli
        >>> df = tiltcli.simulate("helicopter").to_pandas()
        >>> df.columns[:4].tolist(), df.attrs["units"]["altitude_m"]
        (['run', 'time_s', 'x_m', 'altitude_m'], 'm')
        >>> sorted(df["run"].unique().tolist()), df.attrs["labels"]
        ([0, 1], ['altitude step', 'pitch step'])
        """
        return tables_to_pandas(self.tables, self.labels)

    def write(self, rd: Any, label: str | None = None, parquet: bool = False) -> None:
        """Write the run's files into the open run directory ``rd``
        (:class:`tiltcli.outputs.rundir.RunDir`): run.json, config.toml, timeseries.csv
        (Parquet too with ``parquet``) and metrics.json, as ``tiltcli simulate`` does."""
        from tiltcli.app.common import parquet_beside
        from tiltcli.config import to_toml
        from tiltcli.outputs.formats import timeseries_csv_parts

        runs = [{"run": k, "label": lab} for k, lab in enumerate(self.labels)]
        ident = run_identity(self.scenario.kind, self.config, self.scenario, runs=runs)
        if label is not None:
            ident["label"] = label
        settings = settings_text(self.estimator, self.estimator_backend, self.sensor_seed)
        write_identity(rd, ident, to_toml(self.config, self.scenario) + settings)
        extra = [c for c in self.tables[0] if c.startswith("est_")]
        rd.write_text("timeseries.csv", timeseries_csv_parts(self.tables, extra=extra))
        parquet_beside(parquet, rd, self.labels)
        rd.write_json("metrics.json", self.raw_metrics or self.metrics)

    def save(self, path: str | Path) -> Path:
        """Write the run directory ``tiltcli simulate`` writes (run.json, config.toml,
        timeseries.csv, metrics.json) at ``path`` (a new folder, or one tiltcli wrote):
        config.toml, metrics.json and timeseries.csv are byte-identical to the command's;
        run.json differs in ``created_utc`` (and ``command`` is taken from ``sys.argv`` as
        the CLI does). Rerun and report outputs are not written. Returns the directory."""
        from tiltcli.outputs.rundir import RunDir

        with RunDir(Path(path)) as rd:
            self.write(rd)
        return Path(rd.path)


def tables_to_pandas(tables: Sequence[dict[str, Any]], labels: Sequence[str]) -> pd.DataFrame:
    """Stack per-run column tables into one DataFrame (see :meth:`Run.to_pandas`)."""
    import numpy as np
    import pandas as pd

    from tiltcli.sim import columns

    order = [c.name for c in columns.COLUMNS] + [c.name for c in columns.ESTIMATE_COLUMNS]
    names = [n for n in order if n in tables[0]]
    parts = []
    for k, tb in enumerate(tables):
        n = len(tb["time_s"])
        data: dict[str, Any] = {"run": np.full(n, k, dtype=np.int64)}
        for name in names:
            col = np.asarray(tb[name])
            data[name] = col.astype(str) if name == "mode" else col.astype(float)
        parts.append(pd.DataFrame(data))
    df = pd.concat(parts, ignore_index=True)
    df.attrs["units"] = {"run": "-", **{n: columns.unit_of(n) for n in names}}
    df.attrs["labels"] = list(labels)
    return df


def fly_run(kind: str, config: Config, scenario: Scenario, **options: Any) -> Run:
    """Fly a loaded ``scenario`` of the command ``kind`` (``step`` or ``transition``) with
    :func:`tiltcli.sim.flight.fly` and its ``options`` (``estimator``, ``sensor_seed``,
    ``estimator_backend``, ``progress``): a scenario of another kind, a trim that does not
    exist or a bad scenario value is a :class:`~tiltcli.app.errors.UsageError`. Diverged
    runs are returned (``ok`` False)."""
    from tiltcli.outputs.formats import dumps_json
    from tiltcli.physics.trim import TrimError
    from tiltcli.sim.flight import fly

    if scenario.kind != kind:
        raise UsageError(f"scenario.kind is {scenario.kind!r} but this command flies {kind!r}")
    try:
        flight = fly(config, scenario, **options)
    except (TrimError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    metrics = json.loads(dumps_json(flight.metrics))
    return Run(
        kind,
        config,
        scenario,
        flight.tables,
        flight.labels,
        metrics,
        flight.ok,
        options.get("estimator", "none"),
        options.get("sensor_seed", 0),
        options.get("estimator_backend", "compiled"),
        raw_metrics=flight.metrics,
    )


def scenario_name(kind: str, direction: str) -> str:
    """The shipped scenario ``simulate KIND --direction DIRECTION`` flies."""
    if kind == "transition":
        return "transition" if direction == "forward" else "back-transition"
    return kind


def paper_overrides() -> list[str]:
    """``--set`` lines of the paper-faithful model (:data:`tiltcli.sim.flight.PAPER_MODEL`)."""
    from tiltcli.sim.flight import PAPER_MODEL

    return [f'{k}="{v}"' for k, v in PAPER_MODEL]


def simulate(
    kind: str,
    config: Any = None,
    *,
    model: str = "exact",
    direction: str = "forward",
    estimator: str | None = None,
    seed: int = 0,
    estimator_backend: str = "compiled",
) -> Run:
    """Fly a scenario, as ``tiltcli simulate KIND`` does.

    Parameters
    ----------
    kind : ``helicopter`` (tilt 90 deg: 100 m altitude step, 6 deg pitch step, paper
        6.1), ``fixed-wing`` (tilt 0 deg, the same steps) or ``transition`` (the
        conversion, 7.3)
    config : a ``Config``, a :class:`~tiltcli.app.config.Setup` (its scenario is flown,
        ``direction`` is not used), a TOML path, or None (the shipped aircraft and the
        kind's shipped scenario)
    model : ``exact`` or ``paper`` (the paper's linear g(tau), h(tau) and zero
        flight-path angle: :data:`tiltcli.sim.flight.PAPER_MODEL`)
    direction : ``forward`` (hover to aeroplane) or ``back``; transitions only
    estimator : None, ``ekf`` or ``ukf``: feed the controller an estimate from noisy
        sensors; ``seed`` is the sensor-noise seed (``--sensor-seed``)

    Returns
    -------
    Run
        Diverged runs are returned, not raised: check ``run.status`` (the CLI exits 3).

    Examples
    --------
    >>> import tiltcli
    >>> run = tiltcli.simulate("transition")
    >>> [c["metric"] for c in run.claims if not c["pass"]]
    []
    >>> tiltcli.simulate("hover")  # doctest: +IGNORE_EXCEPTION_DETAIL
    Traceback (most recent call last):
    ...
    tiltcli.app.errors.UsageError: unknown kind 'hover' (expected one of ...)
    """
    from tiltcli.app.config import Setup, as_config, load_config
    from tiltcli.config.loader import with_updates
    from tiltcli.sim.flight import PAPER_MODEL

    check_choice("kind", kind, tuple(KINDS))
    check_choice("model", model, MODELS)
    check_choice("direction", direction, DIRECTIONS)
    check_choice("estimator", estimator, ESTIMATORS)
    check_choice("estimator_backend", estimator_backend, BACKENDS)
    if direction != "forward" and kind != "transition":
        raise UsageError(f"direction applies to the transition, not to {kind!r}")
    if isinstance(config, Setup):
        cfg, scn = config.config, config.scenario
    else:
        cfg = as_config(config)
        scn = load_config(scenario=scenario_name(kind, direction)).scenario
    if model == "paper":
        cfg = with_updates(cfg, dict(PAPER_MODEL))
    run = fly_run(
        KINDS[kind],
        cfg,
        scn,
        estimator=estimator or "none",
        sensor_seed=seed,
        estimator_backend=estimator_backend,
    )
    run.kind = kind
    return run
